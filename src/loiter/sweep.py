"""Sweeps that survive: chunked, each chunk written atomically and checksummed, resumable, runnable
on Dask.

A sweep is a function of its specification. :func:`run_sweep` splits the runs into fixed chunks;
each chunk is computed by the pure function ``spec.compute_chunk(index)`` and written atomically to
``OUT/chunks/chunk-NNNNNN.nc``, then its SHA-256 to ``chunk-NNNNNN.nc.sha256`` (the format of
``sha256sum``; ``cd OUT/chunks && sha256sum -c *.sha256`` checks them by hand). A chunk counts as
finished only when its record exists and matches its bytes: a rerun of the same sweep into the same
folder skips those, and recomputes — with a logged warning, never reading it — a chunk that is
damaged, truncated, empty or has no record (a kill between the chunk and its record). Temporary
files of writes killed before their rename are deleted when the sweep starts. A folder holding a
different sweep is refused. The final result concatenates the verified chunks in index order, so it
is bitwise identical whether the sweep ran in one go, was interrupted and resumed, or ran on a Dask
cluster (every random draw is keyed by the global run id, see :mod:`loiter.rng`).

Everything that can refuse the sweep is checked before ``sweep.json`` is written: the spec's own
``check()`` (when it has one), the folder, and the Dask scheduler's address and reachability — a
refused sweep leaves nothing behind, so the corrected command can use the same ``--out``.

Execution: in this process by default (the engine already uses every core through its threads);
``workers=N`` uses a local pool of N processes; ``scheduler="tcp://host:port"`` submits the chunks
to an existing Dask distributed cluster (a lost worker's chunks are recomputed by Dask: a chunk is
a pure task).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import xarray as xr
from tqdm.auto import tqdm

from ._io import atomic_write, remove_stale_temporaries
from .errors import ConfigError
from .results import write_netcdf

MANIFEST = "sweep.json"
#: seconds to wait for a Dask scheduler to answer before refusing ``--scheduler``
CONNECT_TIMEOUT = 5.0

log = logging.getLogger(__name__)


def fingerprint(spec) -> str:
    """A hash of the sweep's full specification (its JSON form) and the package version."""
    from ._version import version

    text = json.dumps({"spec": spec.model_dump(mode="json"), "kind": type(spec).__name__,
                       "version": version()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def chunk_path(out_dir: Path, index: int) -> Path:
    return Path(out_dir) / "chunks" / f"chunk-{index:06d}.nc"


def checksum_path(out_dir: Path, index: int) -> Path:
    """The chunk's checksum record (``sha256sum`` format: ``<hex>  <file name>``)."""
    path = chunk_path(out_dir, index)
    return path.with_name(path.name + ".sha256")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def chunk_problem(out_dir: Path, index: int) -> str | None:
    """Why chunk ``index`` cannot be used (``"missing"``, ``"empty"``, ``"no checksum record"``,
    ``"checksum mismatch"``, ...), or ``None`` when its bytes match its record."""
    path, rec = chunk_path(out_dir, index), checksum_path(out_dir, index)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        return "missing"
    if size == 0:
        return "empty (0 bytes)"
    try:
        expected = rec.read_text().split()
    except FileNotFoundError:
        return "no checksum record (its write was interrupted)"
    except (OSError, UnicodeDecodeError):
        return "unreadable checksum record"
    if len(expected) != 2 or expected[1] != path.name or len(expected[0]) != 64:
        return "malformed checksum record"
    if _sha256(path) != expected[0]:
        return f"checksum mismatch ({size} bytes: damaged or truncated)"
    return None


def finished_chunks(spec, out_dir) -> list[int]:
    """Indices of the chunks of ``out_dir`` that pass their checksum."""
    return [i for i in range(spec.n_chunks) if chunk_problem(Path(out_dir), i) is None]


def store_chunk(ds: xr.Dataset, out_dir, index: int) -> Path:
    """Write chunk ``index`` atomically, then its checksum record (atomically too). A kill between
    the two leaves a chunk without a record, which a resume recomputes."""
    path, rec = chunk_path(Path(out_dir), index), checksum_path(Path(out_dir), index)
    rec.unlink(missing_ok=True)  # a stale record must never vouch for the new bytes
    digest = []

    def write(tmp: Path) -> None:
        ds.to_netcdf(tmp, engine="netcdf4")
        digest.append(_sha256(tmp))

    atomic_write(path, write)
    atomic_write(rec, f"{digest[0]}  {path.name}\n")
    return path


def _worker_threads(threads: int) -> None:
    """A pool process runs the engine on ``threads`` threads (a run's numbers do not depend on them):
    N processes of all-core engines would put N times the cores' threads on the cores."""
    import numba

    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def _compute(spec, index: int) -> xr.Dataset:
    return spec.compute_chunk(index)


def _compute_and_write(spec, index: int, out_dir: str) -> int:
    store_chunk(spec.compute_chunk(index), out_dir, index)
    return index


def _check_folder(out_dir: Path, fp: str) -> None:
    path = out_dir / MANIFEST
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out {str(out_dir)!r} is a file, not a folder")
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"--out {str(out_dir)!r}: its {MANIFEST} is unreadable ({exc}); "
                          "use another folder or delete it") from None
    if not isinstance(old, dict) or old.get("fingerprint") != fp:
        got = old.get("fingerprint") if isinstance(old, dict) else None
        raise ConfigError(f"--out {str(out_dir)!r} holds a different sweep (fingerprint "
                          f"{got}, this one {fp}); use another folder or delete it")


def _write_manifest(out_dir: Path, spec, fp: str) -> None:
    path = out_dir / MANIFEST
    if path.exists():
        return
    atomic_write(path, json.dumps({"fingerprint": fp, "kind": type(spec).__name__, "n_chunks": spec.n_chunks,
                                   "spec": spec.model_dump(mode="json")}, indent=2))


def connect(scheduler: str, timeout: float = CONNECT_TIMEOUT):
    """A Dask ``Client`` of the scheduler at ``scheduler``; a malformed address, or one where no
    scheduler answers within ``timeout`` seconds, is a :class:`ConfigError` naming ``--scheduler``."""
    from distributed import Client
    from distributed.comm import parse_address, parse_host_port

    where = f"--scheduler {scheduler!r}"
    try:
        scheme, loc = parse_address(scheduler, strict=False)
        if scheme in ("tcp", "tls"):
            host, port = parse_host_port(loc)
            if not host or port is None or not 0 < int(port) < 65536:
                raise ValueError("needs a host and a port")
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: not a Dask scheduler address ({exc}); expected e.g. "
                          "tcp://10.0.0.5:8786") from None
    try:
        return Client(scheduler, timeout=f"{timeout}s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"{where}: no Dask scheduler answered within {timeout:g} s "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no answer'})") from None
    except ValueError as exc:  # e.g. an unknown protocol
        raise ConfigError(f"{where}: not a Dask scheduler address ({exc}); expected e.g. "
                          "tcp://10.0.0.5:8786") from None


def run_sweep(spec, out_dir, *, scheduler: str | None = None, workers: int = 1,
              progress: bool | None = None, max_chunks: int | None = None) -> xr.Dataset | None:
    """Run (or resume) the sweep ``spec`` into ``out_dir`` and return its final dataset.

    Parameters
    ----------
    spec
        A sweep specification with ``n_chunks``, ``compute_chunk(i) -> Dataset``,
        ``finalize(Dataset) -> Dataset`` and ``model_dump`` (a pydantic model), and optionally
        ``check()``, which raises :class:`ConfigError` for a spec that cannot run.
    out_dir : path
        Folder for ``sweep.json``, ``chunks/`` and ``result.nc``.
    scheduler : str, optional
        Address of a Dask distributed scheduler; default: run locally.
    workers : int
        Local processes (1: in this process).
    progress : bool, optional
        Show a progress bar (default: only when standard error is a terminal).
    max_chunks : int, optional
        Compute at most this many missing chunks, then stop without finalising (returns None).

    Raises
    ------
    ConfigError
        Before anything is written: the spec's ``check()`` fails, ``out_dir`` holds another sweep,
        or the scheduler address is malformed or does not answer.
    """
    out_dir = Path(out_dir)
    check = getattr(spec, "check", None)
    if callable(check):
        check()
    fp = fingerprint(spec)
    _check_folder(out_dir, fp)
    client = connect(scheduler) if scheduler else None
    try:
        _write_manifest(out_dir, spec, fp)
        for folder in (out_dir, out_dir / "chunks"):
            for p in remove_stale_temporaries(folder):
                log.info("removed %s (left by an interrupted write)", p)
        missing = []
        for i in range(spec.n_chunks):
            problem = chunk_problem(out_dir, i)
            if problem is None:
                continue
            if problem != "missing":
                log.warning("chunk %d (%s): %s; recomputing it", i, chunk_path(out_dir, i), problem)
                chunk_path(out_dir, i).unlink(missing_ok=True)
                checksum_path(out_dir, i).unlink(missing_ok=True)
            missing.append(i)
        if max_chunks is not None:
            missing = missing[:max_chunks]
        show = progress if progress is not None else _isatty()
        bar = tqdm(total=spec.n_chunks, initial=spec.n_chunks - len(missing) if max_chunks is None else 0,
                   desc=type(spec).__name__, unit="chunk", disable=not show)
        try:
            if client is not None:
                _run_dask(client, spec, missing, out_dir, bar)
            elif workers > 1:
                threads = max(1, (os.cpu_count() or 1) // workers)  # the pool's processes share the cores
                with ProcessPoolExecutor(max_workers=workers, initializer=_worker_threads,
                                         initargs=(threads,)) as pool:
                    futs = [pool.submit(_compute_and_write, spec, i, str(out_dir)) for i in missing]
                    for fut in as_completed(futs):
                        fut.result()
                        bar.update()
            else:
                for i in missing:
                    store_chunk(spec.compute_chunk(i), out_dir, i)
                    bar.update()
        finally:
            bar.close()
    finally:
        if client is not None:
            client.close()
    if any(not chunk_path(out_dir, i).exists() for i in range(spec.n_chunks)):
        return None
    return finalize(spec, out_dir)


def _run_dask(client, spec, missing, out_dir: Path, bar) -> None:
    from distributed import as_completed as dask_completed

    futures = {client.submit(_compute, spec, i, pure=True, retries=3, key=f"loiter-chunk-{i}"): i
               for i in missing}
    for fut in dask_completed(futures, loop=client.loop):
        store_chunk(fut.result(), out_dir, futures[fut])
        bar.update()


def finalize(spec, out_dir) -> xr.Dataset:
    """Concatenate the chunks in index order (each verified against its checksum just before it is
    read; one that fails is recomputed here, with a warning), let the spec shape the result, write
    ``result.nc``."""
    out_dir = Path(out_dir)
    parts = []
    for i in range(spec.n_chunks):
        problem = chunk_problem(out_dir, i)
        if problem is not None:
            log.warning("chunk %d (%s): %s; recomputing it", i, chunk_path(out_dir, i), problem)
            store_chunk(spec.compute_chunk(i), out_dir, i)
        with xr.open_dataset(chunk_path(out_dir, i), engine="netcdf4") as ds:
            parts.append(ds.load())
    ds = spec.finalize(xr.concat(parts, dim="run"))
    ds.attrs["sweep_fingerprint"] = fingerprint(spec)
    write_netcdf(ds, out_dir / "result.nc")
    return ds


def _isatty() -> bool:
    import sys

    return sys.stderr.isatty()
