"""Start-up and warm-run times of the command line, as whole processes (median of several runs).

    python benchmarks/startup.py [--runs 10] [--baseline OTHER_PYTHON]

Prints, for each command, the median / min / max wall time and the median CPU time (user + system
of the child), and the CPU model and load average it ran on: `loiter --help`, an argument error,
and a warm `loiter simulate` of the default scenario, with and without its figure (its compile
cache and its bytecode warmed by a first, untimed run: the commands run with Python's bytecode
cache in a temporary folder, as an installed package has its modules compiled once, even where
``PYTHONDONTWRITEBYTECODE`` is set; ``--no-bytecode-cache`` runs them as the environment says).
``--baseline PYTHON`` also times the two warm simulates with another interpreter (another
checkout's virtual environment, e.g. the code before a change), alternated run by run with this
one, and prints both medians side by side. ``--cold`` also times the first `loiter simulate` on an
empty compile cache (a fresh ``LOITER_CACHE_DIR``; one run: it compiles for about 40 s of CPU)
and prints the line it announced the compile with. ``--phases`` prints where a warm simulate's
time goes, step by step in one fresh process (CPU and wall per step: each import, the first call of
a compiled function — numba's target set-up and cache load —, the kernel's cache load, the run,
the dataset, the netCDF write, the figure). ``--compile-profile`` compiles the default simulate's kernel on an
empty cache in a fresh process and lists the compiled functions by compile time (numba's own
per-function timers: the time in its compiler lock and, within it, in LLVM, each including the
functions it compiled on its way; wall seconds) and every function compiled for more than one
signature. The CPU times are the numbers to compare on a
busy machine. Timings are not tests: nothing here fails a build.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))


def _time(cmd: list[str], env: dict | None = None) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=False, capture_output=True, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


#: the warm `loiter simulate` of the default scenario taken apart, in one fresh process (--phases)
_PHASES = r"""
import sys, time
T = [("start", time.process_time(), time.perf_counter())]
def mark(name):
    T.append((name, time.process_time(), time.perf_counter()))
import numpy; mark("import numpy")
import numba; mark("import numba")
import xarray; mark("import xarray (pandas)")
import loiter.simulate; mark("import loiter.simulate (its modules)")
from loiter import Scenario, _kernels, engine
from loiter.simulate import Prepared
from loiter.targets import target_state
sc = Scenario(); mark("Scenario()")
target_state(0, numpy.zeros(8), 0.0); mark("first compiled call (numba's target set-up)")
pre = Prepared(sc); n = pre.y0.shape[0]; ids = numpy.arange(n)
rec = numpy.full((n, pre.n_steps // pre.stride + 1, engine.N_REC), numpy.nan)
met = numpy.full((n, engine.N_MET), numpy.nan); st = numpy.zeros(n, numpy.int8)
args = (pre.args(pre.y0, ids), rec, met, st); mark("prepare the run")
k = _kernels.choose(pre.tk, pre.ek, pre.lk, n * pre.n_steps, args, width=pre.width)
k.compile(_kernels.signature(k, args)); mark("load the kernel from the disk cache")
k(*args); mark("run (%d steps)" % pre.n_steps)
from loiter.results import build_dataset, write_netcdf
ds = build_dataset(sc, pre, rec, met, st, "rk4"); mark("build the dataset")
write_netcdf(ds, sys.argv[1] + "/result.nc"); mark("write result.nc")
import matplotlib.figure, matplotlib.backends.backend_agg; mark("import matplotlib")
from loiter.figures.flight import plot_flight
fig = plot_flight(ds); mark("lay out the figure")
fig.savefig(sys.argv[1] + "/flight.png", dpi=110); mark("draw and write flight.png")
for (_, c0, w0), (name, c1, w1) in zip(T, T[1:]):
    print(f"  {name:44s} {c1 - c0:7.3f} s CPU {w1 - w0:7.3f} s wall")
print(f"  {'total':44s} {T[-1][1]:7.3f} s CPU {T[-1][2] - T[0][2]:7.3f} s wall "
      f"({'fixed-kinds' if k is engine.kernel_for(pre.tk, pre.ek, pre.lk) else 'generic'} kernel)")
"""


#: a cold compile of the default simulate, per compiled function (--compile-profile)
_COMPILE_PROFILE = r"""
import time
c0, w0 = time.process_time(), time.perf_counter()
from loiter import Scenario, _jit, engine, simulate
simulate(Scenario())
rows, sigs = [], {}
for d in {id(d): d for d in _jit._DISPATCHERS + list(engine.kernels._FIXED_KINDS.values())}.values():
    name = f"{d.py_func.__module__}.{d.py_func.__qualname__}"
    for sig, cres in d.overloads.items():
        t = (getattr(cres, "metadata", None) or {}).get("timers", {})
        rows.append((t.get("compiler_lock", 0.0), t.get("llvm_lock", 0.0), name))
        sigs[name] = sigs.get(name, 0) + 1
rows.sort(reverse=True)
print(f"  {time.process_time() - c0:.1f} s CPU, {time.perf_counter() - w0:.1f} s wall for the process; "
      f"{len(rows)} compilations of {len(sigs)} functions")
print(f"  {'compile s':>10s} {'LLVM s':>8s}  function (wall seconds, each including what it compiled)")
for cl, ll, name in rows[:12]:
    print(f"  {cl:10.2f} {ll:8.2f}  {name}")
more = {k: v for k, v in sigs.items() if v > 1}
print("  compiled for more than one signature: " + (", ".join(f"{k.split('.')[-1]} x{v}" for k, v in
      sorted(more.items(), key=lambda kv: -kv[1])) or "none"))
"""


def _row(name: str, runs: list[tuple[float, float]]) -> str:
    walls, cpus = [w for w, _ in runs], [c for _, c in runs]
    return (f"{name:48s} {statistics.median(walls):11.3f}s {min(walls):7.3f}s {max(walls):7.3f}s "
            f"{statistics.median(cpus):10.3f}s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10, help="timed runs per command (default 10)")
    ap.add_argument("--baseline", metavar="PYTHON",
                    help="another interpreter with loiter installed: its warm simulates alternated with these")
    ap.add_argument("--no-bytecode-cache", action="store_true",
                    help="run the commands with the environment's bytecode setting (PYTHONDONTWRITEBYTECODE)")
    ap.add_argument("--cold", action="store_true", help="also time a first simulate on an empty compile cache")
    ap.add_argument("--phases", action="store_true", help="also take a warm simulate apart, step by step")
    ap.add_argument("--compile-profile", action="store_true",
                    help="also compile the default simulate on an empty cache and list its compiled functions")
    args = ap.parse_args(argv)
    if args.runs < 1:
        print("error: --runs: must be >= 1", file=sys.stderr)
        return 2
    if args.baseline is not None and not os.access(args.baseline, os.X_OK):
        print(f"error: --baseline: {args.baseline!r} is not an executable file", file=sys.stderr)
        return 2
    from loiter._cpu import cpu_model

    env = dict(os.environ)
    pyc = None
    if not args.no_bytecode_cache:
        pyc = tempfile.mkdtemp(prefix="loiter-startup-pyc-")
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = pyc
    loiter = [sys.executable, "-m", "loiter"]
    out = Path(tempfile.mkdtemp(prefix="loiter-startup-"))

    def simulates(python: str) -> dict[str, list[str]]:
        cmd = [python, "-m", "loiter", "simulate", "--force", "--out"]
        return {"loiter simulate (default scenario, warm)": cmd + [str(out)],
                "loiter simulate --no-figure (warm)": cmd + [str(out), "--no-figure"]}

    cases = {
        "loiter --help": loiter + ["--help"],
        "loiter simulate --alpha x (argument error)": loiter + ["simulate", "--alpha", "x"],
        **simulates(sys.executable),
    }
    subprocess.run(cases["loiter simulate (default scenario, warm)"], check=True, capture_output=True, env=env)
    subprocess.run(cases["loiter --help"], check=True, capture_output=True, env=env)
    print(f"CPU: {cpu_model()}; load average before: {os.getloadavg()[0]:.2f}; "
          + ("bytecode cached (a temporary PYTHONPYCACHEPREFIX)" if pyc else
             f"bytecode as the environment says (PYTHONDONTWRITEBYTECODE={os.environ.get('PYTHONDONTWRITEBYTECODE', '')!r})"))
    print(f"{'command':48s} {'wall median':>12s} {'min':>8s} {'max':>8s} {'CPU median':>11s}")
    for name, cmd in cases.items():
        print(_row(name, [_time(cmd, env) for _ in range(args.runs)]))
    if args.baseline is not None:
        base = simulates(args.baseline)
        subprocess.run(next(iter(base.values())), check=True, capture_output=True, env=env)
        mine = simulates(sys.executable)
        print(f"alternated with {args.baseline} ({args.runs} rounds, the order swapped every round):")
        for name in mine:
            runs = {"this": [], "baseline": []}
            loads = []
            for r in range(args.runs):
                order = [("this", mine[name]), ("baseline", base[name])]
                for who, cmd in (order if r % 2 == 0 else order[::-1]):
                    runs[who].append(_time(cmd, env))
                loads.append(os.getloadavg()[0])
            for who in ("baseline", "this"):
                print(_row(f"{name} [{who}]", runs[who]))
            print(f"  load average during these rounds: {min(loads):.2f}-{max(loads):.2f}")
    if args.phases:
        print("a warm simulate, step by step (one fresh process; the same work as `loiter simulate`):")
        print(subprocess.run([sys.executable, "-c", _PHASES, str(out)], capture_output=True, text=True,
                             env=env, check=True).stdout.rstrip())
    if args.compile_profile:
        print("a cold compile of the default simulate, per compiled function:")
        with tempfile.TemporaryDirectory(prefix="loiter-cold-cache-") as cache:
            cold_env = {**env, "LOITER_CACHE_DIR": cache, "LOITER_BACKGROUND_COMPILE": "0"}
            cold_env.pop("NUMBA_CACHE_DIR", None)
            print(subprocess.run([sys.executable, "-c", _COMPILE_PROFILE], capture_output=True, text=True,
                                 env=cold_env, check=True).stdout.rstrip())
    if args.cold:
        with tempfile.TemporaryDirectory(prefix="loiter-cold-cache-") as cache:
            cold_env = {**env, "LOITER_CACHE_DIR": cache, "LOITER_BACKGROUND_COMPILE": "0"}
            cold_env.pop("NUMBA_CACHE_DIR", None)
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            proc = subprocess.run(loiter + ["simulate", "--force", "--out", str(out)], capture_output=True, text=True,
                                  env=cold_env, check=True)
            wall = time.perf_counter() - t0
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        said = [ln for ln in proc.stderr.splitlines() if ln.startswith("compiling")]
        print(f"{'loiter simulate (first run, empty cache)':48s} {wall:11.3f}s {'':>8s} {'':>8s} {cpu:10.3f}s")
        print(f"  it said: {said[0] if said else '(nothing)'}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if pyc is not None:
        shutil.rmtree(pyc, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
