"""The fixed-kinds kernel on the moving-target observers against the paper's loop, side by side.

Trajectory-steps per second of ``Batch.run`` (the fixed-kinds kernel, vectorised across runs, on all
cores) for the same N starts and the same number of RK4 steps (the compare suite's step, 0.0028 R/v) on

* ``paper`` — the paper's loop of ``benchmarks/batch.py`` (its observer at α = 30 and the law of [3]);
* ``moving_target_cv`` — a target moving at 0.3 of the airspeed, the moving-target observer on the
  7-state lift (36 observer states) and the fast law flown relative to the estimated target, the
  weave on (the compare suite's settings: ``src/loiter/suites/compare.toml``);
* ``moving_target_ca`` — the same with the 11-state constant-acceleration lift (78 observer states);
* ``moving_target_cj`` — the same with the 15-state constant-jerk lift's Kalman filter (136 observer
  states), which updates at range samples: a noise-free range sampled every 4 steps (the compare
  suite's 10 Hz at its step), the others flying the exact range.

The starts are the paper benchmark's distribution (``benchmarks/batch.py``), kept where both
moving-target loops fly at the step itself (:func:`stable_starts`). The three take turns at every
repeat (best of ``--repeats``), after each kernel is compiled or loaded from the cache; the fractions are each moving-target loop's speed over the paper loop's. The machine
may be shared: the load average is printed at the start and the end.

Run: ``python benchmarks/moving_target.py`` (N = 1024, 5000 steps), ``--n 256 --steps 1000``, ``--json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

import loiter
from loiter import _cpu
from loiter.engine import layout
from loiter.batch import Batch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import batch as paper_bench  # noqa: E402  (the paper's loop and its starts)

#: the compare suite's step (0.025 s at R = 200 m, 50 mph: 0.0028 R/v), for all three loops: at the
#: paper benchmark's 0.01 R/v the moving-target observer's initial gain (``1/s0`` = 100) sends runs
#: out of RK4's region and ``Batch.run`` re-flies them at smaller steps, work the count would not see
DT = 0.025 / (200.0 / 22.352)
#: the compare suite's moving-target observer settings (docs/moving-target.md)
OBSERVER = {"kind": "moving_target", "s0": 0.01, "weave_amplitude": 1.0, "weave_period": 4.0, "weave_below": 3.0}


def moving_target_scenario(model: str, steps: int) -> loiter.Scenario:
    """Unit airspeed and turn radius (SI numbers are normalised ones), turn limit 1.83 loiter rates as
    in the compare suite, a target at 0.3 of the airspeed, the fast law; the constant-jerk filter
    on a range sampled every 4 steps (continuous–discrete: it has no other form)."""
    extra = {}
    observer = {**OBSERVER, "target_model": model}
    if model == "constant_jerk":
        extra = {"sensor.kind": "squared_range", "sensor.rate": 1.0 / (4 * DT)}
        observer["form"] = "continuous_discrete"
    return loiter.Scenario().replace(
        vehicle={"speed": 1.0, "turn_radius": 1.0 / 1.83},
        target={"kind": "constant_velocity", "velocity": [0.3, 0.0]},
        observer=observer, guidance={"law": "fast", "radius": 1.0},
        **{"run.dt": DT, "run.horizon": DT * steps, "run.stride": steps, **extra})


def stable_starts(n: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` starts of the paper benchmark's start distribution that both moving-target loops fly at
    the step itself: from ``2n`` candidates, run once each (untimed; this also compiles or loads the
    kernels), the first ``n`` that no loop re-flew at a smaller step (``Batch.run`` re-flies a run
    that leaves RK4's region: more steps than the count says, so the speed would be understated)."""
    xt0, yt0 = paper_bench.starts(2 * n)
    ok = np.ones(2 * n, bool)
    for name, b in batches_at(xt0, yt0, steps).items():
        if name != "paper":
            met, _ = b.run(early_stop=False, fixed_kinds=True)
            ok &= met[:, layout.MET_DT_USED] >= b.pre.dt * (1 - 1e-12)
    idx = np.flatnonzero(ok)[:n]
    return xt0[idx], yt0[idx]


def batches(n: int, steps: int) -> dict[str, Batch]:
    return batches_at(*stable_starts(n, steps), steps)


def batches_at(xt0, yt0, steps: int) -> dict[str, Batch]:
    paper = paper_bench.scenario().replace(**{"run.dt": DT, "run.horizon": DT * steps, "run.stride": steps})
    return {"paper": Batch(paper, xt0, yt0),
            "moving_target_cv": Batch(moving_target_scenario("constant_velocity", steps), xt0, yt0),
            "moving_target_ca": Batch(moving_target_scenario("constant_acceleration", steps), xt0, yt0),
            "moving_target_cj": Batch(moving_target_scenario("constant_jerk", steps), xt0, yt0)}


def measure(n: int, steps: int, repeats: int) -> dict:
    bs = batches(n, steps)
    n = bs["paper"].n
    for b in bs.values():
        b.run(np.arange(min(n, 2)), early_stop=False, fixed_kinds=True)  # compile or load the kernel
    best = {name: math.inf for name in bs}
    rerun = {}
    for _ in range(repeats):
        for name, b in bs.items():
            t = time.perf_counter()
            met, _ = b.run(early_stop=False, fixed_kinds=True)
            best[name] = min(best[name], time.perf_counter() - t)
            assert b.last_kernel == "fixed_kinds"
            # runs flown again at a smaller step (more steps than counted): reported, not hidden
            rerun[name] = int(np.sum(met[:, layout.MET_DT_USED] < b.pre.dt * (1 - 1e-12)))
    sps = {name: n * steps / t for name, t in best.items()}
    return {"n": n, "steps_per_s": sps, "runs_rerun_at_a_smaller_step": rerun,
            "fraction_of_paper_loop": {k: v / sps["paper"] for k, v in sps.items() if k != "paper"},
            "observer_states": {name: b.scenario.observer.n_states for name, b in bs.items()}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1024, help="starts per batch (default 1024)")
    ap.add_argument("--steps", type=int, default=5000, help="RK4 steps per trajectory (default 5000)")
    ap.add_argument("--repeats", type=int, default=3, help="timed repeats, best taken (default 3)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args(argv)
    for name in ("n", "steps", "repeats"):
        if getattr(args, name) < 1:
            ap.error(f"--{name}: an integer >= 1 (got {getattr(args, name)})")
    info = {"cpu_model": _cpu.cpu_model(), "cores": os.cpu_count(), "load_average": list(os.getloadavg()),
            "n": args.n, "steps": args.steps, "dt": DT, "loiter": loiter.__version__}
    out = measure(args.n, args.steps, args.repeats)
    info["load_average_end"] = list(os.getloadavg())
    out["info"] = info
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"CPU: {info['cpu_model']}, {info['cores']} cores; load average {info['load_average'][0]:.1f} at the start, "
          f"{info['load_average_end'][0]:.1f} at the end (the machine is shared: timings wander)")
    print(f"N = {out['n']} (starts the moving-target loops fly at the step itself), {args.steps} RK4 steps each, "
          f"Batch.run with the fixed-kinds kernel, best of {args.repeats}")
    if any(out["runs_rerun_at_a_smaller_step"].values()):
        print(f"  runs re-flown at a smaller step (their extra steps are not counted): {out['runs_rerun_at_a_smaller_step']}")
    for name, v in out["steps_per_s"].items():
        frac = out["fraction_of_paper_loop"].get(name)
        print(f"  {name:18s} {out['observer_states'][name]:3d} observer states  {v:12.4g} trajectory-steps/s"
              + (f"  {frac:.3f} of the paper loop" if frac is not None else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
