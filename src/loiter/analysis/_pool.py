"""Cells of a table flown in a pool of processes (``loiter compare``, ``loiter laws``).

Each cell is flown whole in one process, so its numbers are those of a flight in the parent: the
table is the same, bit for bit, whatever the number of processes. The processes are spawned (the
engine's threads do not survive a fork), share the machine's cores among their engine threads, and
log as the parent does (a first compile in a pool process says so in one line; no progress bar
there under the parent's own).
"""

from __future__ import annotations

import logging
import os
import sys

#: processes of ``loiter compare`` and ``loiter laws`` (and of ``loiter reproduce``'s steps that fly
#: them): this machine's two cores
DEFAULT_WORKERS = 2


class _Format(logging.Formatter):
    """A pool process's log lines as the command line shows its own: the message, and the level in
    front of warnings and errors."""

    def format(self, record):
        msg = super().format(record)
        return f"{record.levelname.lower()}: {msg}" if record.levelno >= logging.WARNING else msg


def worker_logging(level: int) -> None:
    """The parent's ``loiter`` log level in a pool process, to standard error; no compile progress
    bars (:data:`loiter._kernels.BARS`)."""
    from .. import _kernels

    logger = logging.getLogger("loiter")
    logger.setLevel(level)
    if not logger.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(_Format("%(message)s"))
        logger.addHandler(handler)
    logger.propagate = False
    _kernels.BARS = False


def _init(threads: int, level: int, init, initargs) -> None:
    import numba

    worker_logging(level)
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    if init is not None:
        init(*initargs)


def check_workers(what: str, workers) -> int:
    """``workers`` as an integer, or :class:`loiter.ConfigError` naming ``what`` and the allowed range."""
    if int(workers) < 1:
        from ..errors import ConfigError

        raise ConfigError(f"{what}: workers: {workers!r} (allowed: an integer >= 1)")
    return int(workers)


def pooled(workers: int, n_cells: int) -> bool:
    """Whether ``n_cells`` cells go to a pool of ``workers`` processes: more than one of each, and no
    components registered from outside the package (a new process would not have them)."""
    from .._jit import components_from_outside

    return int(workers) > 1 and n_cells > 1 and not components_from_outside()


def spread(items: list, keys: list) -> list:
    """``items`` reordered round-robin over the groups of equal ``keys`` (first the first item of each
    group, then the second of each, ...), the order within a group kept. With the component kinds as
    keys, two processes taking cells in this order do not both compile the same kinds' kernel at once
    on a first run: the next cell of those kinds comes after the first of every other kind, by when
    the kernel is in the disk cache for both."""
    groups: dict = {}
    for item, key in zip(items, keys):
        groups.setdefault(key, []).append(item)
    queues = list(groups.values())
    out = []
    for rank in range(max((len(q) for q in queues), default=0)):
        out.extend(q[rank] for q in queues if rank < len(q))
    return out


def in_processes(fn, items, workers: int, init=None, initargs=()):
    """``fn(item)`` for each of ``items``, in order, from ``workers`` spawned processes (each first
    runs ``init(*initargs)``; ``fn`` and ``init`` module-level functions). A generator: the pool's
    processes end when it is closed or exhausted."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    items = list(items)
    workers = max(1, min(int(workers), len(items)))
    threads = max(1, (os.cpu_count() or 1) // workers)
    level = logging.getLogger("loiter").getEffectiveLevel()
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_init,
                             initargs=(threads, level, init, initargs)) as pool:
        yield from pool.map(fn, items)
