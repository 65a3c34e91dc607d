"""Batch-engine benchmark: trajectory-steps per second on the paper's closed loop.

Problem (issue "[3 of 6]"): normalised r = 1, the paper's observer at α = 30, the law of [3] with
ε = 0.5, a = -1, RK4 with dt = 0.01 for 5000 steps; reduced starts uniform in [-10, 10]², the
estimate starting at (ρ0², 0, 0). Measured side by side in one run:

* ``loiter`` — the compiled batch engine (all cores), N = 1, 100, 1e4, 1e5 trajectories, as
  ``Batch.run`` picks it: from ``engine.FIXED_KINDS_MIN_WORK`` trajectory-steps the kernel compiled
  for the run's component kinds (vectorised across runs), below it the one generic kernel;
* ``generic`` — the generic kernel at every N, for comparison;
* ``solve_ivp`` — ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-8) on a plain NumPy right-hand side,
  one trajectory at a time, as a user would write it; steps are counted as the same 5000
  trajectory-steps per trajectory (the same simulated time);
* ``python-control`` — ``control.input_output_response`` of a ``control.nlsys`` with the same
  right-hand side, one trajectory at a time.

The slow tools are timed on a few trajectories (their cost is linear in N); the ratios are engine
speed over theirs. ``--json`` prints ``{"steps_per_s": {method: {N: value}}, ...}``.

Run: ``python benchmarks/batch.py`` (about a minute) or ``--quick`` (N up to 1e4).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np

import loiter
from loiter import engine
from loiter.batch import Batch

DT, STEPS, ALPHA, EPS, A = 0.01, 5000, 30.0, 0.5, -1.0


def scenario() -> loiter.Scenario:
    # unit speed and unit turn radius: SI numbers are the normalised ones
    return loiter.Scenario().replace(vehicle={"speed": 1.0, "turn_radius": 1.0},
                                     guidance={"law": "smooth", "eps": EPS, "a": A},
                                     **{"observer.alpha": ALPHA, "run.dt": DT, "run.horizon": DT * STEPS,
                                        "run.stride": STEPS})


def starts(n: int, seed: int = 0):
    xy = np.random.default_rng(seed).uniform(-10.0, 10.0, (2, n))
    return xy[0], xy[1]


def bench_engine(n: int, fixed_kinds: bool | None = None, repeats: int = 3) -> float:
    """Trajectory-steps per second of ``Batch.run`` (``fixed_kinds=None``: the kernel loiter picks
    for this job size; ``False``: the one generic kernel)."""
    b = Batch(scenario(), *starts(n))
    fixed = n * STEPS >= engine.FIXED_KINDS_MIN_WORK if fixed_kinds is None else fixed_kinds
    b.run(np.arange(min(n, 2)), early_stop=False, fixed_kinds=fixed)  # compile / load the cache
    best = math.inf
    for _ in range(repeats if n <= 10_000 else 1):
        t = time.perf_counter()
        b.run(early_stop=False, fixed_kinds=fixed)
        best = min(best, time.perf_counter() - t)
    return n * STEPS / best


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

    sys = ct.nlsys(lambda t, x, u, params: np.asarray(rhs(t, x)), None, states=6, inputs=0, outputs=6)
    tt = np.linspace(0.0, DT * STEPS, STEPS + 1)
    xs, ys = starts(n)
    t = time.perf_counter()
    for x0, y0 in zip(xs, ys):
        ct.input_output_response(sys, tt, 0, X0=[x0, y0, 0.0, x0 * x0 + y0 * y0, 0.0, 0.0],
                                 solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})
    return n * STEPS / (time.perf_counter() - t)


def main() -> None:
    global STEPS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--quick", action="store_true", help="engine N up to 1e4 only")
    ap.add_argument("--steps", type=int, default=STEPS, help="RK4 steps per trajectory (default 5000)")
    ap.add_argument("--sizes", help="comma-separated N to measure (default 1,100,1e4,1e5)")
    args = ap.parse_args()
    STEPS = args.steps
    sizes = [1, 100, 10_000] + ([] if args.quick else [100_000])
    if args.sizes:
        sizes = [int(float(v)) for v in args.sizes.split(",")]
    res = {"engine": {n: bench_engine(n) for n in sizes},
           "engine_generic": {n: bench_engine(n, fixed_kinds=False) for n in sizes}}
    ivp, ctl = bench_solve_ivp(), bench_control()
    res["solve_ivp"] = {n: ivp for n in sizes}
    res["python-control"] = {n: ctl for n in sizes}
    info = {"cores": os.cpu_count(), "numba_threads": __import__("numba").get_num_threads(),
            "dt": DT, "steps": STEPS, "alpha": ALPHA, "loiter": loiter.__version__,
            "fixed_kinds_from_steps": engine.FIXED_KINDS_MIN_WORK,
            "cpu_features": __import__("numba").config.CPU_FEATURES or "host"}
    if args.json:
        print(json.dumps({"steps_per_s": {m: {str(n): v for n, v in d.items()} for m, d in res.items()},
                          "ratio_engine_over": {m: {str(n): res["engine"][n] / v for n, v in res[m].items()}
                                                for m in ("engine_generic", "solve_ivp", "python-control")},
                          "info": info}, indent=2))
        return
    print(f"paper's closed loop, RK4 dt={DT}, {STEPS} steps, {info['cores']} cores "
          f"({info['numba_threads']} numba threads); trajectory-steps per second")
    print(f"(loiter: the kernel compiled for the run's kinds from {engine.FIXED_KINDS_MIN_WORK:.0e} "
          "trajectory-steps, the generic one below; 'generic': always the generic one)")
    print(f"{'N':>8}  {'loiter':>10}  {'generic':>10}  {'solve_ivp':>10}  {'python-control':>14}  "
          f"{'x solve_ivp':>11}  {'x control':>9}")
    for n in sizes:
        e = res["engine"][n]
        print(f"{n:8d}  {e:10.3e}  {res['engine_generic'][n]:10.3e}  {ivp:10.3e}  {ctl:14.3e}  {e / ivp:11.0f}  "
              f"{e / ctl:9.0f}")


if __name__ == "__main__":
    main()
