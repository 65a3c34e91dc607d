"""Batch-engine benchmark: trajectory-steps per second on the paper's closed loop.

Problem: normalised r = 1, the paper's observer at α = 30, the law of [3] with ε = 0.5, a = -1,
RK4 with dt = 0.01 for 5000 steps; reduced starts uniform in [-10, 10]², the estimate starting at
(ρ0², 0, 0). Measured side by side in one run, the tools taking turns at every N:

* ``loiter`` — ``Batch.run`` on all cores, with the kernel loiter's policy picks
  (``loiter._kernels``; the benchmark compiles or loads both kernels first, so this is the steady
  state: the kernel compiled for the run's component kinds, vectorised across runs, at every N);
  the ``kernel`` column says which one ran;
* ``generic`` — the generic kernel at every N, for comparison;
* ``C`` — the same loop in C (``benchmarks/c/paper_loop.c``: the engine's arithmetic operation for
  operation, its exponential, lanes that gcc vectorises, OpenMP over 2 threads), built with the
  system's C compiler; its final states and metrics equal the engine's bit for bit
  (``tests/test_benchmark_c.py``). Skipped, with one line saying why, without a C compiler;
* ``solve_ivp`` — ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-8) on a plain NumPy right-hand side,
  one trajectory at a time, as a user would write it; steps are counted as the same 5000
  trajectory-steps per trajectory (the same simulated time);
* ``python-control`` — ``control.input_output_response`` of a ``control.nlsys`` with the same
  right-hand side, one trajectory at a time.

The slow tools are timed on a few trajectories at every N (their cost is linear in N); the ratios
are loiter's speed over theirs, and over the C reference's. The header names the CPU, what LLVM
and numba compile for, and the vector width of both kernels read off their assembly.

``--sweep``: instead of the table, a basin sweep (``loiter.analysis.basin.BasinSpec`` through
``loiter.sweep.run_sweep``, α = 30, the same loop and horizon, a √N × √N grid of starts in
[-10, 10]², early stop as in ``loiter basin``) of ``--sweep-size`` trajectories (default 1e6) on
two local processes and then on a Dask ``LocalCluster`` of two workers; wall time,
trajectory-steps per second, and whether the two results are bitwise identical.

``--breakdown``: instead of the table, where ``Batch.run``'s time goes at every N: preparing the
initial states, the generic kernel, the fixed-kinds kernel (already compiled) and the C reference.

``--compile-times``: the cold compile of the generic and the fixed-kinds kernels, in a fresh
process with an empty cache (wall and CPU seconds).

``--json`` prints ``{"steps_per_s": {method: {N: value}}, "kernel": {N: name}, "ratio_engine_over": {...},
"ratio_engine_over_c": {N: value}, "info": {...}}`` (plus ``"sweep"`` / ``"compile_times"``).

Run: ``python benchmarks/batch.py`` (a few minutes), ``--quick`` (N up to 1e4), ``--sizes 1,1e3``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import loiter
from loiter import _cpu, engine
from loiter.batch import Batch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import c_reference

DT, STEPS, ALPHA, EPS, A = 0.01, 5000, 30.0, 0.5, -1.0
SIZES = [1, 100, 1_000, 10_000, 100_000]
C_THREADS = 2


def scenario() -> loiter.Scenario:
    # unit speed and unit turn radius: SI numbers are the normalised ones
    return loiter.Scenario().replace(vehicle={"speed": 1.0, "turn_radius": 1.0},
                                     guidance={"law": "smooth", "eps": EPS, "a": A},
                                     **{"observer.alpha": ALPHA, "run.dt": DT, "run.horizon": DT * STEPS,
                                        "run.stride": STEPS})


def starts(n: int, seed: int = 0):
    xy = np.random.default_rng(seed).uniform(-10.0, 10.0, (2, n))
    return xy[0], xy[1]


def _repeats(n: int) -> int:
    """Timed runs per size, the best kept: a run of N = 100 lasts milliseconds, so one scheduling
    hiccup of the shared machine would set its figure."""
    return 10 if n <= 1_000 else 3 if n <= 10_000 else 1


def bench_engine(b: Batch, fixed_kinds: bool | None = None) -> tuple[float, str]:
    """Trajectory-steps per second of ``Batch.run`` and the kernel it ran (``fixed_kinds=None``: the
    kernel loiter's policy picks for this job, ``loiter._kernels``; ``False``: the generic kernel)."""
    n = b.n
    b.run(np.arange(min(n, 2)), early_stop=False, fixed_kinds=fixed_kinds)  # compile / load the cache
    best = math.inf
    for _ in range(_repeats(n)):
        t = time.perf_counter()
        b.run(early_stop=False, fixed_kinds=fixed_kinds)
        best = min(best, time.perf_counter() - t)
    return n * STEPS / best, b.last_kernel


def bench_c(lib: c_reference.PaperLoop, b: Batch) -> float:
    """Trajectory-steps per second of the C reference on the same starts (states prepared once)."""
    y0 = b.initial_states(np.arange(b.n))
    kw = c_reference.batch_args(b, early_stop=False)
    lib.run(y0[:1], **kw, threads=C_THREADS)
    best = math.inf
    for _ in range(_repeats(b.n)):
        t = time.perf_counter()
        lib.run(y0, **kw, threads=C_THREADS)
        best = min(best, time.perf_counter() - t)
    return b.n * STEPS / best


def _blend(x):
    if x >= 0.0:
        return 1.0
    if x <= -EPS:
        return A
    return A + (1.0 - A) / (1.0 + math.exp(1.0 / (x + EPS) + 1.0 / x))


def rhs(t, y):
    """World-frame coupled loop, NumPy/Python: (x, y, θ, ẑ1, ẑ2, ẑ3)."""
    x, yy, th, z1, z2, z3 = y
    u = _blend(z2)
    innov = z1 - (x * x + yy * yy)
    return [math.cos(th), math.sin(th), u, 2.0 * z2 - ALPHA * innov, u * z3 + 1.0 - 2.0 * innov, -u * z2]


def bench_solve_ivp(n: int = 3) -> float:
    from scipy.integrate import solve_ivp

    xs, ys = starts(n)
    t = time.perf_counter()
    for x0, y0 in zip(xs, ys):
        solve_ivp(rhs, (0.0, DT * STEPS), [x0, y0, 0.0, x0 * x0 + y0 * y0, 0.0, 0.0], method="RK45", rtol=1e-8,
                  atol=1e-10)
    return n * STEPS / (time.perf_counter() - t)


def bench_control(n: int = 2) -> float:
    import control as ct

    sys_ = ct.nlsys(lambda t, x, u, params: np.asarray(rhs(t, x)), None, states=6, inputs=0, outputs=6)
    tt = np.linspace(0.0, DT * STEPS, STEPS + 1)
    xs, ys = starts(n)
    t = time.perf_counter()
    for x0, y0 in zip(xs, ys):
        ct.input_output_response(sys_, tt, 0, X0=[x0, y0, 0.0, x0 * x0 + y0 * y0, 0.0, 0.0],
                                 solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})
    return n * STEPS / (time.perf_counter() - t)


def kernel_widths() -> dict:
    """Vector width of the fixed-kinds kernel (compiled or loaded if need be) and of the generic one."""
    b = Batch(scenario(), *starts(2))
    b.run(early_stop=False, fixed_kinds=True)
    b.run(early_stop=False, fixed_kinds=False)
    return {"fixed_kinds": _cpu.vector_width(engine.kernel_for(b.pre.tk, b.pre.ek, b.pre.lk)),
            "generic": _cpu.vector_width(engine.run_batch)}


def _load_c():
    lib, desc = c_reference.load()
    info = {"built": lib is not None, "threads": C_THREADS, "lanes": c_reference.LANES}
    info.update({"compiler": desc, "flags": " ".join(c_reference.FLAGS)} if lib else {"skipped": desc})
    return lib, info


def run_table(sizes: list[int]) -> tuple[dict, dict]:
    lib, c_info = _load_c()
    res: dict = {"engine": {}, "engine_generic": {}, "solve_ivp": {}, "python-control": {}, "kernel": {}}
    if lib is not None:
        res["c_reference"] = {}
    for n in sizes:  # the tools take turns at every N, so that a change in load hits them all
        b = Batch(scenario(), *starts(n))
        res["engine"][n], res["kernel"][n] = bench_engine(b)
        res["engine_generic"][n] = bench_engine(b, fixed_kinds=False)[0]
        if lib is not None:
            res["c_reference"][n] = bench_c(lib, b)
        res["solve_ivp"][n] = bench_solve_ivp()
        res["python-control"][n] = bench_control()
    return res, c_info


def _kernel_call(b: Batch, kernel):
    """A call of ``kernel`` on the whole batch as ``Batch.run`` makes it (no early stop)."""
    pre, n = b.pre, b.n
    y0 = b.initial_states(np.arange(n))
    rec = np.full((n, 1, engine.N_REC), np.nan)
    met = np.full((n, engine.N_MET), np.nan)
    status = np.zeros(n, np.int8)
    args = pre.args(y0, b.run_ids, b.rows, stride=pre.n_steps + 1)
    return lambda: kernel(args, rec, met, status)


def _best(fn, repeats: int) -> float:
    fn()
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def run_breakdown(sizes: list[int]) -> dict:
    """Where ``Batch.run``'s time goes at each N (best of 3, seconds): preparing the initial states,
    the generic kernel, the fixed-kinds kernel (already compiled) and the C reference."""
    lib, _ = _load_c()
    out = {}
    for n in sizes:
        b = Batch(scenario(), *starts(n))
        ids = np.arange(n)
        row = {"batch_run_s": _best(lambda b=b: b.run(early_stop=False, fixed_kinds=False), 3),
               "initial_states_s": _best(lambda b=b, ids=ids: b.initial_states(ids), 3),
               "generic_kernel_s": _best(_kernel_call(b, engine.run_batch), 3),
               "fixed_kinds_kernel_s": _best(_kernel_call(b, engine.kernel_for(b.pre.tk, b.pre.ek, b.pre.lk)), 3)}
        if lib is not None:
            y0, kw = b.initial_states(ids), c_reference.batch_args(b, early_stop=False)
            row["c_s"] = _best(lambda y0=y0, kw=kw: lib.run(y0, **kw, threads=C_THREADS), 3)
        out[n] = row
    return out


def print_breakdown(rows: dict) -> None:
    print(f"where the time goes (best of 3, ms; {STEPS} steps; Batch.run with the generic kernel)")
    print(f"{'N':>8}  {'Batch.run':>10}  {'init states':>11}  {'generic':>10}  {'fixed-kinds':>11}  {'C':>10}  "
          f"{'generic/fixed':>13}  {'fixed/C':>8}")
    for n, r in rows.items():
        c = r.get("c_s")
        print(f"{n:8d}  {1e3 * r['batch_run_s']:10.2f}  {1e3 * r['initial_states_s']:11.2f}  "
              f"{1e3 * r['generic_kernel_s']:10.2f}  {1e3 * r['fixed_kinds_kernel_s']:11.2f}  "
              f"{1e3 * c if c else math.nan:10.2f}  {r['generic_kernel_s'] / r['fixed_kinds_kernel_s']:13.2f}  "
              f"{r['fixed_kinds_kernel_s'] / c if c else math.nan:8.2f}")


# --- the sweep ---------------------------------------------------------------------------------------

_PREWARM = """
import sys
sys.path.insert(0, {bench!r})
import numpy as np, batch as B
from loiter.batch import Batch
Batch(B.scenario(), *B.starts(2)).run(fixed_kinds={fixed})
"""


def _sweep_spec(size: int, chunk: int):
    from loiter.analysis.basin import BasinSpec

    n = max(2, round(math.sqrt(size)))
    return BasinSpec(scenario_toml=scenario().to_toml(), alphas=[ALPHA], extent=10.0, n=n, horizon_norm=DT * STEPS,
                     chunk_size=chunk)


def _bitwise_same(a, b) -> bool:
    if set(a.variables) != set(b.variables):
        return False
    return all(a[v].dtype == b[v].dtype and a[v].values.tobytes() == b[v].values.tobytes() for v in a.variables)


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and of its children that have ended."""
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


#: runs of the sweep timed in this process, engine and C loop alone (a 1-in-k sample of the grid)
LOOP_SAMPLE = 16384


def _sweep_loop_alone(spec) -> dict:
    """The sweep's loop without the sweep: ``Batch.run`` and the C reference on an evenly spaced
    sample of its runs (early stop as in the sweep), scaled to all runs — what the cores give."""
    stride = max(1, spec.n_runs // LOOP_SAMPLE)
    ids = np.arange(0, spec.n_runs, stride)
    _, xt0, yt0 = spec.runs(ids)
    b = Batch(spec.scenario, xt0, yt0, run_ids=ids)  # one alpha: the scenario's, one parameter row
    b.run(np.arange(2), fixed_kinds=True)  # load the kernel
    t = time.perf_counter()
    met, _ = b.run(fixed_kinds=True)
    engine_s = time.perf_counter() - t
    steps = float(np.sum(np.round(met[:, engine.MET_FIELDS.index("t_end")] / DT)))
    out = {"sample_runs": int(ids.size), "sample_stride": stride, "sample_integrated_steps": steps,
           "engine_s_all_runs": engine_s * spec.n_runs / ids.size, "engine_steps_per_s": steps / engine_s}
    lib, _ = _load_c()
    if lib is not None:
        y0, kw = b.initial_states(np.arange(b.n)), c_reference.batch_args(b, early_stop=True)
        t = time.perf_counter()
        lib.run(y0, **kw, threads=C_THREADS)
        c_s = time.perf_counter() - t
        out.update({"c_s_all_runs": c_s * spec.n_runs / ids.size, "c_steps_per_s": steps / c_s})
    return out


def run_sweep_bench(size: int, chunk: int, out: str | None) -> dict:
    """The basin sweep on two local processes, then on a Dask LocalCluster of two workers, into
    ``out`` (default: a temporary folder, removed afterwards)."""
    if out is None:
        with tempfile.TemporaryDirectory(prefix="loiter-sweep-bench-") as tmp:
            res = run_sweep_bench(size, chunk, tmp)
        res["out"] = None
        return res
    import distributed

    from loiter.sweep import run_sweep

    spec = _sweep_spec(size, chunk)
    # compile (or load) the fixed-kinds kernel in a separate process: the disk cache serves the
    # workers, and this process starts no OpenMP threads before its pool forks
    fixed = spec.n_runs * STEPS >= engine.FIXED_KINDS_MIN_WORK  # as BasinSpec.compute_chunk chooses
    subprocess.run([sys.executable, "-c", _PREWARM.format(bench=str(Path(__file__).resolve().parent), fixed=fixed)],
                   check=True)
    work = Path(out)
    res: dict = {"runs": spec.n_runs, "grid": spec.n, "chunks": spec.n_chunks, "chunk_size": spec.chunk_size,
                 "steps_per_run": STEPS, "alpha": ALPHA, "tolerance": spec.tolerance,
                 "kernel": "fixed_kinds" if fixed else "generic"}
    results = {}
    for name in ("processes", "dask"):
        folder = work / name
        if folder.exists():
            raise SystemExit(f"error: --sweep-out: {folder} exists; give an empty folder")
        start = 0.0
        cpu0 = _cpu_s()
        if name == "processes":
            t = time.perf_counter()
            ds = run_sweep(spec, folder, workers=2, progress=False)
            wall = time.perf_counter() - t
        else:
            t = time.perf_counter()
            with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                          silence_logs=logging.ERROR) as cluster:
                start = time.perf_counter() - t  # the cluster's start is not part of the sweep's time
                t = time.perf_counter()
                ds = run_sweep(spec, folder, scheduler=cluster.scheduler_address, progress=False)
                wall = time.perf_counter() - t
        steps = float(np.sum(np.round(ds["t_end"].values / DT)))
        results[name] = ds
        res[name] = {"wall_s": wall, "cpu_s": _cpu_s() - cpu0, "nominal_steps_per_s": spec.n_runs * STEPS / wall,
                     "integrated_steps": steps, "integrated_steps_per_s": steps / wall}
        if name == "dask":
            res[name]["cluster_start_s"] = start
    res["basin_fraction"] = float(results["processes"]["basin_fraction"].values[0])
    res["bitwise_identical"] = _bitwise_same(results["processes"], results["dask"])
    # last: running the engine here starts OpenMP threads, after which this process must not fork
    res["loop_alone"] = _sweep_loop_alone(spec)
    res["out"] = str(work)
    return res


# --- cold compile times ------------------------------------------------------------------------------

_COLD = """
import json, sys, time
t0, c0 = time.perf_counter(), time.process_time()
sys.path.insert(0, {bench!r})
import numpy as np, batch as B
from loiter import _cpu, engine
from loiter.batch import Batch
b = Batch(B.scenario(), *B.starts(2))
out = {{"import_s": time.perf_counter() - t0, "import_cpu_s": time.process_time() - c0}}
for name, fixed in (("generic", False), ("fixed_kinds", True)):
    t, c = time.perf_counter(), time.process_time()
    b.run(early_stop=False, fixed_kinds=fixed)
    out[name + "_s"], out[name + "_cpu_s"] = time.perf_counter() - t, time.process_time() - c
out["fixed_kinds_vector_width"] = _cpu.vector_width(engine.kernel_for(b.pre.tk, b.pre.ek, b.pre.lk))
print(json.dumps(out))
"""


def cold_compile_times() -> dict:
    """Compile both kernels in a fresh process with an empty cache (the generic one first)."""
    with tempfile.TemporaryDirectory(prefix="loiter-cold-") as cache:
        env = {**os.environ, "LOITER_CACHE_DIR": cache}
        env.pop("NUMBA_CACHE_DIR", None)
        out = subprocess.run([sys.executable, "-c", _COLD.format(bench=str(Path(__file__).resolve().parent))],
                             capture_output=True, text=True, env=env, check=True, timeout=1800).stdout
    return json.loads(out.strip().splitlines()[-1])


# --- output ------------------------------------------------------------------------------------------

def _info() -> dict:
    info = {"dt": DT, "steps": STEPS, "alpha": ALPHA, "loiter": loiter.__version__,
            "fixed_kinds_from_steps": engine.FIXED_KINDS_MIN_WORK, "load_average": list(os.getloadavg())}
    info.update(_cpu.engine_info())
    info["numba_threads"] = info["numba_target"]["threads"]
    info["cpu_features"] = info["numba_target"]["cpu_features"]
    return info


def _width_line(name: str, vw: dict) -> str:
    if vw.get("bits"):
        return (f"{name}: {vw['bits']}-bit vectors ({vw['registers']}, {vw['doubles']} runs per vector; packed double "
                f"ops xmm/ymm/zmm {vw['packed_ops']['xmm']}/{vw['packed_ops']['ymm']}/{vw['packed_ops']['zmm']})")
    if vw.get("bits") == 0:
        return f"{name}: scalar (no packed double arithmetic)"
    return f"{name}: vector width unknown ({vw.get('error')})"


def print_header(info: dict) -> None:
    host, tgt = info["host"], info["numba_target"]
    print(f"CPU: {info['cpu_model']}, {info['cores']} cores (load average {info['load_average'][0]:.1f} at the start); "
          f"LLVM host {host['name']} with {', '.join(host['vector_features'])}; numba target "
          f"{tgt['cpu_name']}/{tgt['cpu_features']}, {tgt['threads']} threads")
    for name, vw in info.get("vector_width", {}).items():
        print("  kernel " + _width_line(name.replace("_", "-"), vw))


def print_table(sizes, res, info) -> None:
    c = info["c_reference"]
    print(f"paper's closed loop, RK4 dt={DT}, {STEPS} steps; trajectory-steps per second")
    print("(loiter: the kernel loiter's policy picks, named in the 'kernel' column; 'generic': always the "
          "generic one)")
    if c["built"]:
        print(f"C reference: {c['compiler']} {c['flags']}, {c['lanes']} lanes, {c['threads']} OpenMP threads")
    else:
        print(f"C reference: skipped ({c['skipped']})")
    head = f"{'N':>8}  {'kernel':>11}  {'loiter':>10}  {'generic':>10}  "
    head += f"{'C':>10}  " if c["built"] else ""
    head += f"{'solve_ivp':>10}  {'python-control':>14}  "
    head += f"{'x C':>6}  " if c["built"] else ""
    print(head + f"{'x solve_ivp':>11}  {'x control':>9}")
    for n in sizes:
        e = res["engine"][n]
        line = f"{n:8d}  {res['kernel'][n].replace('_', '-'):>11}  {e:10.3e}  {res['engine_generic'][n]:10.3e}  "
        line += f"{res['c_reference'][n]:10.3e}  " if c["built"] else ""
        line += f"{res['solve_ivp'][n]:10.3e}  {res['python-control'][n]:14.3e}  "
        line += f"{e / res['c_reference'][n]:6.3g}  " if c["built"] else ""
        print(line + f"{e / res['solve_ivp'][n]:11.0f}  {e / res['python-control'][n]:9.0f}")


def print_sweep(s: dict) -> None:
    print(f"basin sweep: {s['runs']} trajectories ({s['grid']}x{s['grid']} starts in [-10, 10]^2, "
          f"alpha {s['alpha']:g}) "
          f"x up to {s['steps_per_run']} steps, early stop as loiter basin, {s['chunks']} chunks of {s['chunk_size']}")
    for name, label in (("processes", "2 local processes"), ("dask", "Dask LocalCluster, 2 workers")):
        r = s[name]
        print(f"  {label:30s} {r['wall_s']:8.1f} s ({r['cpu_s']:.0f} s CPU)  {r['nominal_steps_per_s']:.3e} "
              "trajectory-steps/s nominal "
              f"({r['integrated_steps']:.3e} integrated: {r['integrated_steps_per_s']:.3e}/s)"
              + (f"; cluster start {r['cluster_start_s']:.1f} s, not counted" if "cluster_start_s" in r else ""))
    threads = _cpu.numba_target()["threads"]
    print(f"  (each process loads the {s['kernel'].replace('_', '-')} kernel from the disk cache on its first chunk; "
          f"the local pool's processes run the engine on {max(1, (os.cpu_count() or 1) // 2)} thread(s) each, "
          f"the Dask workers on numba's {threads}; CPU: this process and its ended children)")
    la = s["loop_alone"]
    line = (f"  the loop alone on every {la['sample_stride']}th run ({la['sample_runs']}), scaled to all runs: loiter "
            f"{la['engine_s_all_runs']:.1f} s ({la['engine_steps_per_s']:.3e} integrated steps/s)")
    if "c_s_all_runs" in la:
        line += f", C reference {la['c_s_all_runs']:.1f} s ({la['c_steps_per_s']:.3e}/s)"
    print(line + " — the sweep's floor on this machine")
    print(f"  basin fraction {s['basin_fraction']:.4f} (converged: within {100 * s['tolerance']:g} % of R for a "
          f"revolution before {DT * s['steps_per_run']:g} R/v); results bitwise identical: "
          f"{'yes' if s['bitwise_identical'] else 'NO'}")


def _sizes(ap, text: str | None, quick: bool) -> list[int]:
    if not text:
        return [n for n in SIZES if not quick or n <= 10_000]
    try:
        sizes = [int(float(v)) for v in text.split(",") if v.strip()]
    except (ValueError, OverflowError):
        sizes = []
    if not sizes or min(sizes) < 1:
        ap.error(f"--sizes: comma-separated whole numbers >= 1 (got {text!r})")
    return sizes


def main() -> None:
    global STEPS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--quick", action="store_true", help="N up to 1e4 only")
    ap.add_argument("--steps", type=int, default=STEPS, help="RK4 steps per trajectory (default 5000)")
    ap.add_argument("--sizes", help="comma-separated N to measure (default 1,100,1e3,1e4,1e5)")
    ap.add_argument("--sweep", action="store_true", help="the basin sweep instead of the table")
    ap.add_argument("--sweep-size", type=float, default=1e6, help="trajectories in the sweep (default 1e6)")
    ap.add_argument("--sweep-chunk", type=int, default=32768, help="runs per sweep chunk (default 32768)")
    ap.add_argument("--sweep-out",
                    help="folder for the sweep's results (default: a temporary folder, removed afterwards)")
    ap.add_argument("--compile-times", action="store_true", help="also measure the cold compile of both kernels")
    ap.add_argument("--breakdown", action="store_true",
                    help="instead of the table: Batch.run's parts and each kernel's time at every N")
    args = ap.parse_args()
    if args.steps < 1:
        ap.error(f"--steps: an integer >= 1 (got {args.steps})")
    if not 4 <= args.sweep_size <= 2001**2:
        ap.error(f"--sweep-size: between 4 and {2001**2} trajectories (got {args.sweep_size:g})")
    if args.sweep_chunk < 1:
        ap.error(f"--sweep-chunk: an integer >= 1 (got {args.sweep_chunk})")
    STEPS = args.steps
    sizes = _sizes(ap, args.sizes, args.quick)
    info = _info()
    out: dict = {"info": info}
    if args.sweep:
        out["sweep"] = run_sweep_bench(int(args.sweep_size), args.sweep_chunk, args.sweep_out)
    elif args.breakdown:
        out["breakdown_s"] = {str(n): r for n, r in run_breakdown(sizes).items()}
    else:
        info["vector_width"] = kernel_widths()  # both kernels compiled or loaded before anything is timed
        res, info["c_reference"] = run_table(sizes)
        out["kernel"] = {str(n): k for n, k in res["kernel"].items()}
        out["steps_per_s"] = {m: {str(n): v for n, v in d.items()} for m, d in res.items() if m != "kernel"}
        out["ratio_engine_over"] = {m: {str(n): res["engine"][n] / v for n, v in res[m].items()}
                                    for m in ("engine_generic", "solve_ivp", "python-control")}
        if "c_reference" in res:
            out["ratio_engine_over_c"] = {str(n): res["engine"][n] / v for n, v in res["c_reference"].items()}
    if args.compile_times:
        out["compile_times"] = cold_compile_times()
    info["load_average_end"] = list(os.getloadavg())
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print_header(info)
    if args.sweep:
        print_sweep(out["sweep"])
    elif args.breakdown:
        print_breakdown({int(n): r for n, r in out["breakdown_s"].items()})
    else:
        print_table(sizes, res, info)
    if args.compile_times:
        ct = out["compile_times"]
        print(f"cold compile (fresh process, empty cache): generic kernel {ct['generic_s']:.1f} s "
              f"({ct['generic_cpu_s']:.1f} s CPU), then the fixed-kinds kernel {ct['fixed_kinds_s']:.1f} s "
              f"({ct['fixed_kinds_cpu_s']:.1f} s CPU); {_width_line('fixed-kinds', ct['fixed_kinds_vector_width'])}")
    print(f"load average at the end: {info['load_average_end'][0]:.1f} (the machine is shared: timings wander)")


if __name__ == "__main__":
    main()
