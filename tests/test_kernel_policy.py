"""The kernel policy (loiter._kernels): which kernel runs a batch, what is announced while one
compiles, the disk cache read without loading, and the background compile for the next run.
No timings here: the speed is measured by benchmarks/batch.py."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from loiter import _kernels, engine
from loiter.batch import Batch


def _paper_batch(n=4):
    from loiter import Scenario

    sc = Scenario().replace(vehicle={"speed": 1.0, "turn_radius": 1.0},
                            guidance={"law": "smooth", "eps": 0.5, "a": -1.0},
                            **{"observer.alpha": 30.0, "run.dt": 0.01, "run.horizon": 2.0, "run.stride": 200})
    rng = np.random.default_rng(3)
    return Batch(sc, rng.uniform(-5, 5, n), rng.uniform(-5, 5, n))


class _Fake:
    """A stand-in dispatcher: records compile requests."""

    def __init__(self):
        self.compiled = []

    def typeof_pyval(self, value):
        return type(value).__name__

    def compile(self, sig):
        self.compiled.append(sig)


@pytest.fixture
def fakes(monkeypatch):
    generic, fixed, serial_ = _Fake(), _Fake(), _Fake()
    ready: set = set()
    started: list = []
    monkeypatch.setattr(engine, "generic_kernel", lambda width: generic)
    monkeypatch.setattr(engine, "kernel_for",
                        lambda tk, ek, lk, width=None, wk=None, serial=False: serial_ if serial else fixed)
    monkeypatch.setattr(_kernels, "is_ready", lambda d, args: id(d) in ready)
    monkeypatch.setattr(_kernels, "compile_in_background", lambda *a: started.append(a[:3]))
    monkeypatch.setattr(_kernels, "compile_generic_in_background", lambda *a: started.append("generic"))
    monkeypatch.setattr(_kernels, "_record", lambda name, cpu_s: None)
    monkeypatch.setattr(_kernels, "compile_halves", lambda key, sig: None)
    return generic, fixed, ready, started, serial_


def _runs(n):
    """Kernel arguments for a batch of ``n`` runs, as the policy reads them (the packed RunArgs first)."""
    import types

    return (types.SimpleNamespace(y0=np.zeros((n, 3))),)


def test_a_cached_fixed_kinds_kernel_runs_at_every_size(fakes):
    generic, fixed, ready, started, _serial = fakes
    ready.update({id(generic), id(fixed)})
    assert _kernels.choose(0, 1, 1, 1.0, (1.0,)) is fixed
    assert _kernels.choose(0, 1, 1, 1e12, (1.0,)) is fixed
    assert not fixed.compiled and not started


def test_a_small_job_runs_the_generic_kernel_and_compiles_the_other_in_the_background(fakes):
    generic, fixed, ready, started, _serial = fakes
    ready.add(id(generic))
    assert _kernels.choose(0, 1, 1, _kernels.COMPILE_NOW_WORK - 1, (1.0,)) is generic
    assert started == [(0, 1, 1)] and not generic.compiled and not fixed.compiled


def test_a_large_job_compiles_the_fixed_kinds_kernel_now_and_says_so(fakes, caplog):
    generic, fixed, _ready, started, _serial = fakes
    with caplog.at_level(logging.INFO, logger="loiter"):
        assert _kernels.choose(0, 1, 1, _kernels.COMPILE_NOW_WORK, (1.0, 2)) is fixed
    assert fixed.compiled == [("float", "int")] and not generic.compiled and not started
    lines = [r.getMessage() for r in caplog.records if "compiling" in r.getMessage()]
    assert len(lines) == 1 and "component kinds" in lines[0] and "s of CPU time" in lines[0]


def test_with_nothing_compiled_the_fixed_kinds_kernel_is_compiled_first(fakes):
    """From nothing it is the cheapest compile (only its own components); the generic kernel, which
    serves every other combination of kinds, compiles in the background meanwhile."""
    generic, fixed, _ready, started, _serial = fakes
    assert _kernels.choose(0, 1, 1, 1.0, (1.0,)) is fixed
    assert fixed.compiled and not generic.compiled and started == ["generic"]


def test_a_kernel_for_kinds_from_nothing_compiles_its_lane_loop_on_both_cores(fakes, monkeypatch):
    """The lane loop is the same for both twins: it is split across two processes only when neither
    twin is ready, and never for the generic kernel."""
    generic, fixed, ready, _started, serial = fakes
    halves = []
    monkeypatch.setattr(_kernels, "compile_halves", lambda key, sig: halves.append(key))
    assert _kernels.choose(0, 1, 1, 1.0, _runs(1)) is serial and halves == [engine.kernels.fixed_key(0, 1, 1)]
    ready.add(id(serial))
    assert _kernels.choose(0, 1, 1, 1.0, _runs(40)) is fixed and len(halves) == 1  # the twin's lane loop is on disk
    ready.clear()
    assert _kernels.choose(0, 1, 1, 1.0, (1.0,), fixed_kinds=False) is generic and len(halves) == 1


def test_a_job_of_one_group_compiles_the_serial_kernel_for_its_kinds(fakes, caplog):
    """A first simulate (one run, one group of lanes) compiles the kernel without numba's parallel
    loop, a quarter less to compile, and starts nothing in the background."""
    generic, fixed, ready, started, serial = fakes
    with caplog.at_level(logging.INFO, logger="loiter"):
        assert _kernels.choose(0, 1, 1, 1.0, _runs(engine.LANES)) is serial
    assert serial.compiled and not fixed.compiled and not generic.compiled and not started
    assert any("component kinds" in r.getMessage() for r in caplog.records)
    serial.compiled.clear()
    ready.add(id(serial))
    assert _kernels.choose(0, 1, 1, 1.0, _runs(1)) is serial and not serial.compiled
    # a batch of more than one group takes the parallel kernel
    assert _kernels.choose(0, 1, 1, 1.0, _runs(engine.LANES + 1)) is fixed and fixed.compiled
    # and a job of one group takes a ready parallel kernel rather than compile the serial one
    ready.discard(id(serial))
    ready.add(id(fixed))
    serial.compiled.clear()
    assert _kernels.choose(0, 1, 1, 1.0, _runs(1)) is fixed and not serial.compiled


def _estimates(monkeypatch, generic=55.0, fixed=15.0):
    est = {"generic": generic, "fixed_kinds": fixed + 2.0, "fixed_kinds_serial": fixed}
    monkeypatch.setattr(_kernels, "estimate_cpu_s", lambda name: est[name])


def test_a_job_expecting_many_kinds_compiles_the_generic_kernel_once_instead_of_one_each(fakes, monkeypatch,
                                                                                        caplog):
    """loiter compare's small cells meet some sixty combinations of kinds: from nothing, one compile
    of the generic kernel (about 55 s) in place of one of about 15 s per combination."""
    generic, fixed, _ready, started, serial = fakes
    _estimates(monkeypatch)
    many = [(0, 1, lk, None, 0) for lk in range(5)]  # 5 × 15 s > 55 s
    with caplog.at_level(logging.INFO, logger="loiter"), _kernels.expecting(many):
        assert _kernels.choose(0, 1, 1, 1.0, _runs(2)) is generic
    assert generic.compiled and not serial.compiled and not fixed.compiled
    assert started == [(0, 1, 1)]  # this combination's own kernel, for a later run, in the background
    line = next(r.getMessage() for r in caplog.records if "compiling" in r.getMessage())
    assert "generic kernel" in line and "all 5 combinations" in line
    # outside the block the policy is the ordinary one: the serial kernel for one group
    generic.compiled.clear()
    started.clear()
    assert _kernels.choose(0, 1, 1, 1.0, _runs(2)) is serial and not generic.compiled
    # a job of more than one group fills the fixed-kinds kernel's lanes: its kernel, as outside the block
    with _kernels.expecting(many):
        assert _kernels.choose(0, 1, 1, 1.0, _runs(engine.LANES + 1)) is fixed
    assert not generic.compiled and started == ["generic"]


@pytest.mark.parametrize("count, generic_s, pays", [(3, 55.0, False), (4, 55.0, True), (1, 5.0, False),
                                                     (60, 55.0, True)])
def test_the_generic_kernel_is_compiled_for_a_job_only_where_it_costs_less(fakes, monkeypatch, count, generic_s,
                                                                           pays):
    generic, _fixed, _ready, _started, serial = fakes
    _estimates(monkeypatch, generic=generic_s)
    with _kernels.expecting([(0, 1, lk, None, 0) for lk in range(count)]):
        assert _kernels.generic_pays(None) is pays
        kernel = _kernels.choose(0, 1, 1, 1.0, _runs(2))
    assert (kernel is generic) is pays and (kernel is serial) is not pays


def test_expected_kinds_count_per_state_width_and_a_large_job_still_compiles_its_own(fakes, monkeypatch):
    """The generic kernel is compiled per state width: the moving-target observer's wider state has
    a generic kernel of its own, which pays only for its own combinations. A large job compiles
    its kinds' kernel as always."""
    generic, fixed, _ready, _started, serial = fakes
    _estimates(monkeypatch)
    wide = engine.kernels.DEFAULT_WIDTH + 27  # the moving-target observer's state (42)
    many = [(0, 1, lk, None, 0) for lk in range(5)] + [(0, 9, 1, wide, 0)]
    with _kernels.expecting(many):
        assert _kernels.generic_pays(None) and not _kernels.generic_pays(wide)
        assert _kernels.choose(0, 9, 1, 1.0, _runs(2), width=wide) is serial
        assert _kernels.choose(0, 1, 1, _kernels.COMPILE_NOW_WORK, _runs(40)) is fixed
    assert not generic.compiled


def test_a_ready_kernel_for_the_kinds_is_taken_first_when_many_kinds_are_expected(fakes, monkeypatch):
    generic, _fixed, ready, started, serial = fakes
    _estimates(monkeypatch)
    ready.add(id(serial))
    with _kernels.expecting([(0, 1, lk, None, 0) for lk in range(10)]):
        assert _kernels.choose(0, 1, 1, 1.0, _runs(2)) is serial
    assert not generic.compiled and not started


class _OneCell(Exception):
    """Raised by a spy to stop a comparison after its first cell."""


def test_the_comparison_tells_the_engine_every_combination_of_kinds_it_flies(monkeypatch):
    from loiter.analysis import compare

    _suite, cells, _ = compare._load_cells(compare.default_suite_path(), None)
    kinds = compare._kinds(cells)
    from loiter.simulate import Prepared

    assert kinds == {Prepared(c.sc).kinds for c in cells}
    # the laws x observers x target and wind kinds of the suite, at two state widths
    widths = {k[3] for k in kinds}
    assert len(widths) == 2 and len(kinds) > 20
    seen = []

    def spy(cell, *a):
        seen.append(_kernels._expected_count(Prepared(cell.sc).width))
        raise _OneCell  # one cell is enough

    monkeypatch.setattr(compare, "_run_cell", spy)
    with pytest.raises(_OneCell):
        compare.run_compare(quick=True, scenarios=["far"])
    assert seen and seen[0] > 4
    assert not _kernels._EXPECTED  # the block ended with the run


def test_an_explicit_choice_is_kept(fakes, caplog):
    generic, fixed, ready, started, _serial = fakes
    ready.update({id(generic), id(fixed)})
    assert _kernels.choose(0, 1, 1, 1e12, (1.0,), fixed_kinds=False) is generic
    assert _kernels.choose(0, 1, 1, 1.0, (1.0,), fixed_kinds=True) is fixed
    ready.clear()
    with caplog.at_level(logging.INFO, logger="loiter"):
        assert _kernels.choose(0, 1, 1, 1.0, (1.0,), fixed_kinds=False) is generic
    assert generic.compiled and not started  # a forced choice starts no background compile
    assert any("generic kernel" in r.getMessage() for r in caplog.records)


def test_the_compile_estimate_comes_from_the_last_compile_on_this_machine(tmp_path, monkeypatch):
    monkeypatch.setattr(_kernels, "_times_path", lambda: tmp_path / "compile-times.json")
    assert _kernels.estimate_cpu_s("generic") == _kernels.DEFAULT_COMPILE_CPU_S["generic"]
    _kernels._record("generic", 12.34)
    assert _kernels.estimate_cpu_s("generic") == pytest.approx(12.3)
    (tmp_path / "compile-times.json").write_text("not json")
    assert _kernels.estimate_cpu_s("generic") == _kernels.DEFAULT_COMPILE_CPU_S["generic"]


def test_one_background_compile_at_a_time(tmp_path, monkeypatch):
    """A live compile's lock keeps a second one from starting (for any kinds)."""
    lock = tmp_path / "compiling.lock"
    lock.write_text(f"{os.getpid()}\n")  # this process is alive
    monkeypatch.setenv("LOITER_BACKGROUND_COMPILE", "1")
    monkeypatch.setattr(_kernels, "_BACKGROUND", {})
    monkeypatch.setattr(_kernels, "_lock_path", lambda: lock)
    monkeypatch.setattr(_kernels, "signature", lambda d, args: ("float64",))
    started = []
    monkeypatch.setattr(_kernels.subprocess, "Popen", lambda *a, **k: started.append(a))
    assert _kernels.compile_in_background(0, 1, 1, (1.0,)) is None
    assert _kernels.compile_in_background(1, 2, 3, (1.0,)) is None
    assert not started


def test_background_compile_can_be_turned_off(monkeypatch):
    monkeypatch.setenv("LOITER_BACKGROUND_COMPILE", "0")
    monkeypatch.setattr(_kernels, "_BACKGROUND", {})
    assert _kernels.compile_in_background(0, 1, 1, (1.0,)) is None


_PROBE = textwrap.dedent("""
    import sys
    sys.path.insert(0, {where!r})
    import numba, numpy as np
    from loiter import _jit, _kernels
    import probe_mod
    x = np.arange(3.0)
    before = _kernels.is_ready(probe_mod.f, (x,))
    probe_mod.f(x)
    after = _kernels.is_ready(probe_mod.f, (x,))
    other = _kernels.is_ready(probe_mod.f, (np.arange(3),))  # another signature: not cached
    s = probe_mod.f.stats
    print(before, after, other, sum(s.cache_hits.values()), sum(s.cache_misses.values()))
""")


def test_is_ready_reads_the_disk_cache_without_loading(tmp_path):
    (tmp_path / "probe_mod.py").write_text("import numba\n\n@numba.njit(cache=True)\ndef f(x):\n    return x.sum()\n")
    env = {**os.environ, "LOITER_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)

    def probe():
        out = subprocess.run([sys.executable, "-c", _PROBE.format(where=str(tmp_path))], env=env, text=True,
                             capture_output=True, timeout=300, check=True).stdout.split()
        return out[:3], [int(v) for v in out[3:]]

    assert probe() == (["False", "True", "False"], [0, 1])  # compiled in the first process
    assert probe() == (["True", "True", "False"], [1, 0])  # on disk in the second: loaded, not compiled


_WORKER = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, {tests!r})
    from test_kernel_policy import _paper_batch
    from loiter import engine
    b = _paper_batch(8)
    b.run(fixed_kinds=True)
    k = engine.kernel_for(b.pre.tk, b.pre.ek, b.pre.lk)
    print(json.dumps([sum(k.stats.cache_hits.values()), sum(k.stats.cache_misses.values())]))
""")


def test_a_second_process_loads_the_fixed_kinds_kernel_instead_of_compiling_it():
    """What a sweep worker does on its first chunk: the kernel comes from the disk cache."""
    b = _paper_batch()
    b.run(fixed_kinds=True)  # compiled (or loaded) here, so it is on disk
    code = _WORKER.format(tests=os.path.dirname(__file__))
    out = subprocess.run([sys.executable, "-c", code], text=True, capture_output=True, timeout=600, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[1, 0]"


def test_the_background_compile_puts_the_kernel_in_the_disk_cache(monkeypatch):
    b = _paper_batch(engine.LANES + 1)  # more than one group: the parallel kernel's batch
    b.run(fixed_kinds=False)
    pre, n = b.pre, b.n
    y0 = b.initial_states(np.arange(n))
    args = (pre.args(y0, b.run_ids, b.rows, stride=pre.n_steps + 1, early_stop=True),
            np.full((n, 1, engine.N_REC), np.nan), np.full((n, engine.N_MET), np.nan), np.zeros(n, np.int8))
    monkeypatch.setenv("LOITER_BACKGROUND_COMPILE", "1")
    monkeypatch.setattr(_kernels, "_BACKGROUND", {})
    proc = _kernels.compile_in_background(pre.tk, pre.ek, pre.lk, args)
    if proc is None:  # another process is compiling these kinds right now: its lock is there
        assert _kernels._lock_path().exists()
        return
    assert proc.wait(timeout=900) == 0
    assert not _kernels._lock_path().exists()
    assert _kernels.is_ready(engine.kernel_for(pre.tk, pre.ek, pre.lk), args)
    # and the policy now picks it for a small job, with the same numbers as the generic kernel
    assert _kernels.choose(pre.tk, pre.ek, pre.lk, 1.0, args) is engine.kernel_for(pre.tk, pre.ek, pre.lk)
    generic, fixed = b.run(fixed_kinds=False), b.run()
    assert np.array_equal(generic[0], fixed[0], equal_nan=True) and np.array_equal(generic[1], fixed[1])


@pytest.mark.parametrize("n, size, groups", [(1, 1, 1), (16, 16, 1), (17, 16, 2), (100, 16, 7), (1000, 32, 32),
                                             (100_000, 1024, 98)])
def test_how_a_batch_is_split_across_the_threads(n, size, groups):
    """The split docs/batch-engine.md states: groups of at least one full set of lanes, so both
    threads work from N = 17 on."""
    assert engine.group_size(n) == size and -(-n // size) == groups


_NOTICE = textwrap.dedent("""
    import logging, sys
    sys.path.insert(0, {where!r})
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from loiter import _jit, _kernels  # loiter._jit installs the notice, as every compiled module imports it
    _kernels.NOTICE_AFTER = {after!r}
    import numba, loiter_probe_notice as m
    print(m.g(3.0), m.g(4.0))  # compiled once
""")


@pytest.mark.parametrize("after, said", [(600.0, 0)])  # the line itself: the test below
def test_a_long_compile_of_any_of_loiters_functions_says_so_once(tmp_path, after, said):
    (tmp_path / "loiter_probe_notice.py").write_text(
        "import numba\n\n@numba.njit(cache=True)\ndef g(x):\n    return x * x + 1.0\n")
    env = {**os.environ, "LOITER_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", _NOTICE.format(where=str(tmp_path), after=after)], env=env,
                         text=True, capture_output=True, timeout=300, check=True)
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("compiling")]
    assert out.stdout.split() == ["10.0", "17.0"]
    assert len(lines) == said
    if said:
        assert "loiter_probe_notice.g" in lines[0] and "cached on disk afterwards" in lines[0]


def test_the_compile_notice_says_one_line_once_when_a_compile_outlasts_the_threshold(monkeypatch, caplog):
    """The listener on numba's compile events, fed events directly (no compile timing): a compile of
    a loiter function that outlasts NOTICE_AFTER says one line, once per process; a short one and a
    compile of another package's function say nothing."""
    import time
    import types

    monkeypatch.setattr(_kernels, "NOTICE_AFTER", 0.01)

    def event(module):
        fn = types.SimpleNamespace(__module__=module, __qualname__="g")
        return types.SimpleNamespace(data={"dispatcher": types.SimpleNamespace(py_func=fn)})

    notice = _kernels._CompileNotice()
    with caplog.at_level("INFO", logger=_kernels.log.name):
        notice.on_start(event("numpy.other"))
        time.sleep(0.2)
        notice.on_end(event("numpy.other"))
        assert not [r for r in caplog.records if r.getMessage().startswith("compiling")]
        for _ in range(2):
            notice.on_start(event("loiter.probe"))
            time.sleep(0.2)
            notice.on_end(event("loiter.probe"))
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("compiling")]
    assert len(lines) == 1 and "loiter.probe.g" in lines[0] and "cached on disk afterwards" in lines[0]


def test_the_lane_refill_is_not_compiled_again_for_a_literal_zero():
    """numba compiles a callee once more for every literal value it is called with, and for a loop
    counter's first value: the lane loop's refill (_load_run, the first clock tick it takes and the
    sensor/wind/target update under it) was compiled two or three times. It passes the lane count
    and the tick index as np.int64, so the disk cache of these functions holds no signature with a
    literal type except at a component kind (read from the cache's index after a run compiled or
    loaded them; other state widths are other, legitimate signatures): the kernels compiled for
    fixed kinds pass the kinds as literals on purpose (each component dispatch then keeps the one
    branch it takes). The stages keep their literal block index and flag: numba's copies for them
    vectorise better (382 packed ymm operations in the paper loop's fixed-kinds kernel against 232
    with np.int64 / np.bool_ there, measured)."""
    import importlib
    import inspect

    from numba.core import types as nbtypes

    lanes = importlib.import_module("loiter.engine.lanes")
    rhs = importlib.import_module("loiter.engine.rhs")  # the module (the package's `rhs` is its function)
    _paper_batch().run()
    kinds = {"tk", "wk", "ek", "lk"}
    for fn in (lanes._load_run, lanes._tick, rhs.tick_update):
        names = list(inspect.signature(fn.py_func).parameters)
        index = fn._cache._cache_file._load_index()  # numba internals: the signatures on disk
        sigs = [key[0] for key in index] + list(fn.overloads)
        assert sigs, f"{fn.py_func.__name__}: neither compiled nor on disk"
        for sig in sigs:
            literal = [names[i] for i, ty in enumerate(sig) if isinstance(ty, nbtypes.Literal)]
            assert set(literal) <= kinds, f"{fn.py_func.__name__} compiled for literal arguments {literal}"


_HALVES = textwrap.dedent("""
    import importlib, json
    from loiter import Scenario, _kernels, engine, simulate
    lanes = importlib.import_module("loiter.engine.lanes")
    seen = {{}}
    original = _kernels.compile_halves
    def spy(key, sig):
        seen["parts"] = _kernels.lane_signatures(key, sig)
        seen["ran"] = original(key, sig)
        return seen["ran"]
    _kernels.compile_halves = spy
    simulate(Scenario())
    out = {{"ran": seen.get("ran")}}
    for name, sigs in seen["parts"].items():
        fn = getattr(lanes, name)
        out[name] = {{"hits": sum(fn.stats.cache_hits.values()), "misses": sum(fn.stats.cache_misses.values()),
                     "asked": len(sigs), "exact": set(fn.overloads) == set(sigs)}}
    print(json.dumps(out))
""")


def test_a_first_compile_puts_half_the_lane_loop_in_a_second_process(tmp_path):
    """From an empty cache, the kernel of the default simulate is compiled with the lane loop's
    largest parts compiled beforehand for exactly the types the kernel calls them with: the second
    process's parts come from the disk cache (a hit each, no compile here), this process's parts
    were compiled once each, for the listed types only (a wrong type would add a second overload)."""
    import json

    env = {**os.environ, "LOITER_CACHE_DIR": str(tmp_path), "LOITER_COMPILE_HALVES": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", _HALVES.format()], env=env, text=True, capture_output=True,
                         timeout=900, check=True)
    parts = json.loads(out.stdout.strip().splitlines()[-1])
    assert parts.pop("ran") is True
    assert set(_kernels.SECOND_PROCESS_PARTS) < set(parts)
    for name, p in parts.items():
        assert p["exact"], (name, p)
        if name in _kernels.SECOND_PROCESS_PARTS:
            assert p["hits"] == p["asked"] and p["misses"] == 0, (name, p)
        else:
            assert p["hits"] == 0 and p["misses"] == p["asked"], (name, p)


def test_the_generic_kernels_background_compile_is_one_the_compiler_process_understands(tmp_path, monkeypatch):
    """The command line a background compile of the generic kernel starts, fed to the compiler
    process's own entry point (with the kernel faked: no 55 s compile here): it compiles the
    generic kernel of the width asked for, for the argument types, and removes its lock."""
    import types

    calls = []

    class _Proc:
        pid = os.getpid()

    def popen(argv, **kwargs):
        calls.append(argv)
        return _Proc()

    monkeypatch.setenv("LOITER_BACKGROUND_COMPILE", "1")
    monkeypatch.setattr(_kernels, "_BACKGROUND", {})
    monkeypatch.setattr(_kernels, "_lock_path", lambda: tmp_path / "compiling.lock")
    monkeypatch.setattr(_kernels.subprocess, "Popen", popen)
    monkeypatch.setattr(_kernels, "_alive", lambda pid: False)
    fake = _Fake()
    monkeypatch.setattr(engine, "generic_kernel", lambda width: types.SimpleNamespace(
        typeof_pyval=fake.typeof_pyval, compile=lambda sig: fake.compiled.append((width, sig))))
    monkeypatch.setattr(_kernels, "_record", lambda name, cpu_s: None)
    monkeypatch.setattr(_kernels.os, "nice", lambda inc: 0)  # the entry point renices its process
    assert _kernels.compile_generic_in_background((1.0, 2), width=21) is not None
    assert _kernels.compile_generic_in_background((1.0, 2), width=21) is None  # once per process and kernel
    argv = calls[0]
    assert argv[1:3] == ["-m", "loiter._kernels"] and argv[4:6] == ["generic", "21"]
    assert (tmp_path / "compiling.lock").read_text().split()[0] == str(os.getpid())
    assert _kernels._main(argv[3:]) == 0
    assert fake.compiled == [(21, ("float", "int"))] and not (tmp_path / "compiling.lock").exists()
