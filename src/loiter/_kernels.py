"""Which compiled kernel runs a batch, and what happens while a kernel compiles.

The kernels give the same numbers bit for bit (``tests/test_lanes.py``): the generic
:func:`loiter.engine.run_batch`, one compilation for every combination of component kinds, and
:func:`loiter.engine.kernel_for` the kinds, the same source with the kinds as constants, which
compiles only the components it runs and vectorises across runs (and its ``serial`` twin without
numba's parallel loop, for a batch of one group of lanes). All are cached on disk (numba
``cache=True``, :mod:`loiter._jit`); a cached kernel loads in a fraction of a second. The policy
(:func:`choose`), in order:

1. ``fixed_kinds=True`` / ``False`` asked for: that kernel (the parallel one for ``True``);
2. a kernel for these kinds is compiled in this process or in the disk cache for these argument
   types (the serial one first, for a batch of at most :data:`loiter.engine.LANES` runs): it, at
   every batch size;
3. the generic kernel is ready (compiled or on disk) and the job is small (``work`` below
   :data:`COMPILE_NOW_WORK` trajectory-steps, which the generic kernel integrates in about the time
   the kinds' kernel takes to compile): the generic kernel runs now, and a background process
   compiles the kinds' kernel into the disk cache for the next run (:func:`compile_in_background`,
   at low priority, one at a time; ``LOITER_BACKGROUND_COMPILE=0`` turns it off). The same for a
   small job of one group inside :func:`expecting` a command's many combinations of kinds (the
   quick ``loiter compare``'s cells of two runs), when compiling the generic kernel of their state
   width costs less than compiling the kernels of those combinations: the generic kernel is then
   compiled now, once, in place of them (a group of a few runs leaves the fixed-kinds kernel's
   lanes mostly empty, so the generic kernel, which does not vectorise across runs, loses little
   on it);
4. otherwise (a fresh install, an edited component, a large job): the kernel for these kinds is
   compiled now, one line saying so — the cheapest compile there is, since it holds only these
   components (about 15 s of one core from nothing on a 2-core AMD EPYC for the default
   simulate's serial kernel, 12 s of wall with the lane loop compiled on both cores,
   :func:`compile_halves`; about 55 s for the generic kernel, which holds them all). A small job of more than one
   group also starts the generic kernel's compile in the background: a command that meets many
   combinations of kinds (``loiter compare``) compiles each one's kernel only until then.

A compile longer than a moment says so in one line on the ``loiter`` logger (what it compiles,
roughly how long it takes here — from the last compile on this machine, else a default), with a
progress bar on a terminal (:func:`announce`).
"""

from __future__ import annotations

import base64
import json
import logging
import os
import pickle
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from numba.core.event import Listener

log = logging.getLogger("loiter")

#: trajectory-steps from which a job compiles the kernel for its kinds at once rather than run the
#: generic one (when that is ready): such a compile takes some 10–15 s on a 2-core AMD EPYC, in which
#: the generic kernel integrates 1e8–2e8 trajectory-steps (1.3–1.6e7 per second there), so the
#: threshold errs towards compiling: the kinds' kernel serves every later run of these kinds
COMPILE_NOW_WORK = 5e7

#: CPU seconds a compile takes from nothing when this machine has no record of it yet (2-core AMD
#: EPYC, docs/batch-engine.md "Where the time goes"); a kernel for other kinds after a first one
#: takes somewhat less (the functions that do not depend on the kinds are in the disk cache)
DEFAULT_COMPILE_CPU_S = {"generic": 55.0, "fixed_kinds": 17.0, "fixed_kinds_serial": 15.0}

_BACKGROUND: dict = {}


# --- what is compiled or cached -------------------------------------------------------------------

def signature(dispatcher, args) -> tuple:
    """The numba argument types of a call of ``dispatcher`` with ``args``."""
    return tuple(dispatcher.typeof_pyval(a) for a in args)


def is_ready(dispatcher, args) -> bool:
    """Whether a call with ``args`` needs no compilation: compiled in this process, or in numba's
    disk cache for these argument types (read from the cache's index, nothing is loaded)."""
    if not hasattr(dispatcher, "overloads"):  # the JIT is disabled: nothing to compile
        return True
    try:
        sig = signature(dispatcher, args)
        if sig in dispatcher.overloads:
            return True
        cache = dispatcher._cache  # numba internals, guarded: unknown means "not cached"
        key = cache._index_key(sig, dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # noqa: BLE001
        return False


def batch_size(args: tuple) -> int | None:
    """The number of runs in a kernel call's arguments (its packed :class:`loiter.engine.RunArgs`
    first), or None when they do not say."""
    try:
        return int(args[0].y0.shape[0])
    except (AttributeError, IndexError, TypeError):
        return None


def choose(tk: int, ek: int, lk: int, work: float, args: tuple, fixed_kinds: bool | None = None,
           width: int | None = None, wk: int | None = None):
    """The kernel for a batch of kinds ``(tk, ek, lk)`` and wind field ``wk`` (default: the steady
    wind), state ``width`` (default: the built-in observers') and ``work`` trajectory-steps, to
    be called with ``args`` (the full argument tuple: the packed :class:`loiter.engine.RunArgs` and
    the outputs); see the module's policy. The fixed-kinds kernel, its disk-cache check and its
    background compile are keyed on all four kinds."""
    from . import engine

    fixed = engine.kernel_for(tk, ek, lk, width, wk)
    serial = engine.kernel_for(tk, ek, lk, width, wk, serial=True)
    generic = engine.generic_kernel(engine.kernels.DEFAULT_WIDTH if width is None else width)
    n = batch_size(args)
    if fixed_kinds is None:
        one_group = n is not None and n <= engine.LANES
        for k in ((serial, fixed) if one_group else (fixed,)):
            if is_ready(k, args):
                return k
        generic_ready = is_ready(generic, args)
        small = work < COMPILE_NOW_WORK
        if small and (generic_ready or (one_group and generic_pays(width))):
            compile_in_background(tk, ek, lk, args, width, wk)
            kernel, name = generic, "generic"
        elif one_group:
            kernel, name = serial, "fixed_kinds_serial"
        else:
            kernel, name = fixed, "fixed_kinds"
            if not generic_ready and small:
                # a command that meets many combinations of kinds (loiter compare) compiles each one's
                # kernel until the generic kernel, which serves them all, is on disk
                compile_generic_in_background(args, width)
    elif fixed_kinds:
        kernel, name = fixed, "fixed_kinds"
    else:
        kernel, name = generic, "generic"
    if not is_ready(kernel, args):
        sig = signature(kernel, args)
        # a kernel for these kinds from nothing (its twin not on disk either): its lane loop on both cores
        halves = kernel is not generic and not any(is_ready(k, args) for k in (fixed, serial) if k is not kernel)
        what = f"the batch engine's {_LABEL[name]}"
        if kernel is generic and fixed_kinds is None:
            what += f" (it serves all {_expected_count(width)} combinations of component kinds of this job)"
        with announce(name, what):
            if halves:
                compile_halves(engine.kernels.fixed_key(tk, ek, lk, width, wk), sig)
            kernel.compile(sig)
    return kernel


# --- a job that meets many combinations of kinds ------------------------------------------------------

#: the combinations of kinds ``(tk, ek, lk, width, wk)`` the running command will fly, by the state
#: width of their generic kernel (:func:`expecting`)
_EXPECTED: dict = {}


def _generic_width(width: int | None) -> int:
    from .engine.kernels import DEFAULT_WIDTH

    return DEFAULT_WIDTH if width is None else int(width)


def _expected_count(width: int | None) -> int:
    return len(_EXPECTED.get(_generic_width(width), ()))


def generic_pays(width: int | None) -> bool:
    """Whether the combinations of kinds this command expects (:func:`expecting`) with the state
    ``width`` cost more to compile one by one than the generic kernel of that width, which serves
    them all (the estimates of :func:`estimate_cpu_s`: this machine's last compiles)."""
    count = _expected_count(width)
    return count > 1 and count * estimate_cpu_s("fixed_kinds_serial") > estimate_cpu_s("generic")


def expect(kinds) -> None:
    """Declare, for the rest of this process, the combinations of kinds ``(tk, ek, lk, width, wk)``
    it will fly (a pool process of ``loiter compare``; :func:`expecting` for a block)."""
    _EXPECTED.clear()
    for k in kinds:
        _EXPECTED.setdefault(_generic_width(k[3]), set()).add(tuple(k))


@contextmanager
def expecting(kinds):
    """Within the block, small batches of kinds this machine has no kernel for run the generic kernel
    where it pays (policy 3 of the module): a command that flies many combinations of kinds from
    small batches (``loiter compare``'s cells) compiles one kernel for all of them instead of one
    per combination. ``kinds``: the combinations ``(tk, ek, lk, width, wk)`` (e.g.
    :attr:`loiter.simulate.Prepared.kinds`)."""
    saved = {w: set(v) for w, v in _EXPECTED.items()}
    expect(kinds)
    try:
        yield
    finally:
        _EXPECTED.clear()
        _EXPECTED.update(saved)


# --- a first compile on two cores --------------------------------------------------------------------

def halves_enabled() -> bool:
    """Whether a kernel compiled from nothing has a second process compile part of its lane loop
    (``LOITER_COMPILE_HALVES=0`` turns it off); never with components registered from outside the
    package (a second process would not have them) or without the disk cache."""
    from . import _jit

    return _switched_on("LOITER_COMPILE_HALVES") and not (_jit.components_from_outside() or _jit._NO_DISK_CACHE)


def lane_signatures(key: tuple, sig: tuple) -> dict:
    """The argument types the lane loop (:func:`loiter.engine.lanes.run_group`) of the fixed-kinds
    kernel ``key`` called with the types ``sig`` calls its largest parts with: ``{name: [types,
    ...]}`` for ``stage1``, ``stage`` (twice: the literal block of k2 and of k3), ``stage4`` and
    ``_load_run``, ``_record`` and ``_finish`` (``tests/test_kernel_policy.py`` checks them against
    a compile of the kernel)."""
    from numba.core import types

    from .engine import layout

    tk, ek, lk, width, wk = key
    a = sig[0]
    i, f = types.int64, types.float64
    W = types.Array(f, 1, "C")
    zeros = types.UniTuple(f, width)
    kinds = (types.literal(tk), types.literal(wk), types.literal(ek), types.literal(lk))
    head = (i, W, a, zeros)
    return {"stage1": [head + kinds + (f,) * 5],
            "stage": [head + (types.literal(layout.B_K2), f, f) + kinds,
                      head + (types.literal(layout.B_K3), f, f) + kinds],
            "stage4": [head + kinds],
            "_load_run": [(i, i, W, i, a, zeros, i, types.literal(tk), types.literal(ek))],
            "_record": [head + (f, types.literal(tk), types.literal(ek), sig[1])],
            "_finish": [head + (f, i, i, types.literal(ek), i, sig[2], sig[3])]}


#: which parts the second process compiles (the others, here, in the meantime: about as long)
SECOND_PROCESS_PARTS = ("stage1", "_record", "_finish")


def compile_halves(key: tuple, sig: tuple) -> bool:
    """Compile the largest parts of the lane loop of the fixed-kinds kernel ``key`` (called with
    the types ``sig``) into the disk cache on both cores: :data:`SECOND_PROCESS_PARTS` in a second
    process, the others here meanwhile, then wait for it. The kernel's own compile afterwards loads
    them from the cache (numba looks there before it compiles) and compiles what is left: the same
    kernel, bit for bit, from a first compile some two thirds as long on two cores. Returns whether
    the second process ran to its end (if not, the kernel's compile does its part)."""
    if not halves_enabled():
        return False
    from .engine import lanes

    try:
        parts = lane_signatures(key, sig)
        payload = base64.b64encode(pickle.dumps({k: parts[k] for k in SECOND_PROCESS_PARTS})).decode()
        proc = subprocess.Popen([sys.executable, "-m", "loiter._kernels", "--parts", payload],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except Exception as exc:  # noqa: BLE001 -- the kernel's own compile does it all then
        log.debug("no second process for the first compile: %s", exc)
        return False
    try:
        for name in (n for n in parts if n not in SECOND_PROCESS_PARTS):
            for s in parts[name]:
                try:
                    getattr(lanes, name).compile(s)
                except Exception as exc:  # noqa: BLE001 -- types the kernel does not use: it compiles its own
                    log.debug("compile_halves: %s%s: %s", name, s, exc)
    finally:
        t0 = time.perf_counter()
        code = proc.wait()
        log.debug("compile_halves: waited %.2f s for the second process", time.perf_counter() - t0)
    return code == 0


_LABEL = {"generic": "generic kernel", "fixed_kinds": "kernel for this scenario's component kinds",
          "fixed_kinds_serial": "kernel for this scenario's component kinds"}


# --- saying what is compiled ------------------------------------------------------------------------

def _times_path() -> Path:
    import numba

    return Path(numba.config.CACHE_DIR).parent / "compile-times.json"


def _recorded() -> dict:
    try:
        return json.loads(_times_path().read_text())
    except (OSError, ValueError):
        return {}


def estimate_cpu_s(name: str) -> float:
    """CPU seconds the cold compile ``name`` took last time on this machine (else the default)."""
    value = _recorded().get(name)
    return float(value) if isinstance(value, (int, float)) and value > 0 else DEFAULT_COMPILE_CPU_S[name]


def _record(name: str, cpu_s: float) -> None:
    try:
        data = _recorded()
        data[name] = round(cpu_s, 1)
        path = _times_path()
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
        tmp.replace(path)
    except OSError:  # a read-only cache: estimates stay the defaults
        pass


#: seconds after which a compile that :func:`announce` does not cover (other compiled functions:
#: the reduced-frame models, the analyses' helpers) is said to be running
NOTICE_AFTER = 2.0
_ANNOUNCING = [0]


class _CompileNotice(Listener):
    """A numba event listener: once per process, when a compile of one of loiter's functions has
    run for :data:`NOTICE_AFTER` seconds, one line says so (the engine's kernels say more, up front)."""

    def __init__(self):
        self.depth = 0
        self.timer = None
        self.said = False

    def on_start(self, event):
        self.depth += 1
        if self.depth == 1 and not self.said and not _ANNOUNCING[0]:
            fn = getattr(event.data.get("dispatcher"), "py_func", None)
            mod = getattr(fn, "__module__", "") or ""
            if mod.startswith("loiter"):
                self.timer = threading.Timer(NOTICE_AFTER, self._say, (f"{mod}.{fn.__qualname__}",))
                self.timer.daemon = True
                self.timer.start()

    def on_end(self, event):
        self.depth = max(0, self.depth - 1)
        if self.depth == 0 and self.timer is not None:
            self.timer.cancel()
            self.timer = None

    def _say(self, name: str) -> None:
        if self.said or _ANNOUNCING[0]:
            return
        self.said = True
        log.info("compiling %s and what it calls for the first run on this machine (numba: up to a minute "
                 "of CPU time; cached on disk afterwards)", name)


def install_compile_notice() -> None:
    """Register :class:`_CompileNotice` for numba's compile events (once; loiter._jit does it)."""
    from numba.core import event

    if not any(isinstance(x, _CompileNotice) for x in getattr(event, "_registered", {}).get("numba:compile", ())):
        event.register("numba:compile", _CompileNotice())


#: whether :func:`announce` may draw a progress bar on a terminal (not in a pool process, whose
#: parent draws its own)
BARS = True


@contextmanager
def announce(name: str, what: str):
    """One line before a compile (what, and about how long, once per process and kernel), a
    progress bar while it runs when standard error is a terminal, and the time it took recorded
    for the next estimate."""
    est = estimate_cpu_s(name)  # numba compiles on one thread: on an idle core, about as many seconds
    log.info("compiling %s for the first run on this machine (about %.0f s of CPU time; cached on disk "
             "afterwards)", what, est)
    stop = threading.Event()
    bar_thread = None
    if BARS and sys.stderr.isatty() and log.getEffectiveLevel() <= logging.INFO:
        bar_thread = threading.Thread(target=_bar, args=(stop, est), daemon=True)
        bar_thread.start()
    c0 = time.process_time()
    _ANNOUNCING[0] += 1
    try:
        yield
    finally:
        _ANNOUNCING[0] -= 1
        stop.set()
        if bar_thread is not None:
            bar_thread.join()
    _record(name, time.process_time() - c0)


def _bar(stop: threading.Event, expected_s: float) -> None:
    """Seconds elapsed against the estimate, every half second, until ``stop``."""
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    with tqdm(total=max(1, round(expected_s)), desc="compiling", unit="s", leave=False,
              bar_format="{desc}: {bar} {n_fmt}/{total_fmt} s (estimate)") as bar:
        while not stop.wait(0.5):
            bar.n = min(bar.total, round(time.perf_counter() - t0))
            bar.refresh()


# --- compiling into the disk cache in the background ------------------------------------------------

def _lock_path() -> Path:
    """One background compile at a time per cache: a command that meets forty combinations of
    kinds (``loiter compare``) must not start forty compilers; the kinds it did not get to start
    one on a later run."""
    import numba

    return Path(numba.config.CACHE_DIR) / "compiling.lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _switched_on(variable: str) -> bool:
    """An on/off environment variable, on unless set to 0, false, no or off."""
    return os.environ.get(variable, "1").strip().lower() not in ("0", "false", "no", "off")


def background_enabled() -> bool:
    return _switched_on("LOITER_BACKGROUND_COMPILE")


def compile_in_background(tk: int, ek: int, lk: int, args: tuple, width: int | None = None,
                          wk: int | None = None):
    """Start a detached, low-priority process that compiles the fixed-kinds kernel (kinds ``tk, ek,
    lk``, wind field ``wk``) for ``args``' types into the disk cache — once per kinds and process,
    and only while no other runs (a lock file in the cache folder holds its pid). Returns the
    process, or None when none was started."""
    from .engine.kernels import fixed_key

    key = fixed_key(tk, ek, lk, width, wk)
    return _spawn(key, args, lambda engine: engine.kernel_for(*key))


def compile_generic_in_background(args: tuple, width: int | None = None):
    """As :func:`compile_in_background`, for the generic kernel of the state ``width`` (default:
    the built-in observers'), which serves every combination of kinds."""
    from .engine.kernels import DEFAULT_WIDTH

    key = ("generic", DEFAULT_WIDTH if width is None else int(width))
    return _spawn(key, args, lambda engine: engine.generic_kernel(key[1]))


def _spawn(key: tuple, args: tuple, kernel_of):
    if not background_enabled() or key in _BACKGROUND:
        return None
    from . import engine

    try:
        sig = signature(kernel_of(engine), args)
        lock = _lock_path()
        lock.parent.mkdir(parents=True, exist_ok=True)
        try:
            pid = int(lock.read_text().split()[0])
            if _alive(pid):  # another compile runs: this kernel's turn comes on a later run
                return None
        except (OSError, ValueError, IndexError):
            pass
        payload = base64.b64encode(pickle.dumps(sig)).decode()
        proc = subprocess.Popen([sys.executable, "-m", "loiter._kernels", str(lock), *map(str, key), payload],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True, close_fds=True)
        lock.write_text(f"{proc.pid}\n")
    except Exception as exc:  # noqa: BLE001 -- an optimisation for the next run must not fail this one
        log.debug("no background compile of the kernel %s: %s", key, exc)
        _BACKGROUND[key] = None
        return None
    _BACKGROUND[key] = proc
    log.debug("compiling the kernel %s in the background (pid %d) for the next run", key, proc.pid)
    return proc


def _main(argv: list[str]) -> int:
    """``python -m loiter._kernels LOCK TK EK LK WIDTH WK SIG`` (a fixed-kinds kernel) or ``LOCK
    generic WIDTH SIG``: compile into the disk cache, then remove LOCK; ``--parts SIGS``: the parts
    of a lane loop :func:`compile_halves` hands to a second process."""
    if argv[0] == "--parts":  # compile_halves' second process
        from .engine import lanes

        for name, sigs in pickle.loads(base64.b64decode(argv[1])).items():
            for s in sigs:
                getattr(lanes, name).compile(s)
        return 0
    lock, *key, payload = argv
    try:
        os.nice(10)
    except OSError:
        pass
    try:
        from . import engine

        sig = pickle.loads(base64.b64decode(payload))
        c0 = time.process_time()
        if key[0] == "generic":
            engine.generic_kernel(int(key[1])).compile(sig)
            _record("generic", time.process_time() - c0)
        else:
            engine.kernel_for(*map(int, key)).compile(sig)
            _record("fixed_kinds", time.process_time() - c0)
    finally:
        try:
            if Path(lock).read_text().split()[0] == str(os.getpid()):
                Path(lock).unlink()
        except (OSError, IndexError):
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
