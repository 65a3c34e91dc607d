"""6-DOF flight benchmark: simulated seconds per wall-clock second of a JSBSim range-only loiter.

Problem: the shipped scenarios ``jsbsim-j3cub`` and ``jsbsim-c172x`` (``src/loiter/scenarios/``: the
fast law behind the paper's observer at α = 3, a 10 Hz slant range with 2 m noise, 5 m/s wind,
light Dryden turbulence), one start each, flown by :func:`loiter.aircraft.flight.fly`: JSBSim at
60 Hz with loiter's inner loop at every step, the Controller at every sensor sample, the sensor
model, the recording.

Printed per aircraft: the real-time ratio from the wall clock and from the process's CPU time, the
share of a core the process got (CPU / wall) and the machine's load average while it ran (the
ratio from the wall clock falls when other processes share the cores; the CPU-time ratio is what
a flight runs at on a core of its own, and the one to compare between machines). Then where the
CPU time of the flight goes, from a second flight with timers around the two calls of the loop:

* ``inner loop``: the Python of :meth:`~loiter.aircraft.jsbsim.JSBSimAircraft.advance` (the bank,
  altitude and airspeed loops, their property reads and writes), timed by running the same loop as
  many steps with JSBSim's step replaced by a no-op;
* ``jsbsim``: JSBSim's own integration steps (``FGFDMExec::Run``): the rest of ``advance``;
* ``controller``: :meth:`loiter.Controller.update` (observer integration, the law);
* ``sensor + loop + recording``: everything else of the flight loop.

``--json`` prints the numbers as JSON. Run: ``python benchmarks/aircraft.py`` (about 15 s on an
idle 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import os
import time

from loiter import load_scenario
from loiter.aircraft.flight import fly
from loiter.aircraft.jsbsim import JSBSimAircraft
from loiter.controller import Controller
from loiter.shipped import resolve_scenario

SCENARIOS = {"J3Cub": "jsbsim-j3cub", "c172x": "jsbsim-c172x"}


def _timed(fn):
    load0 = os.getloadavg()[0]
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    w, c = time.perf_counter() - w0, time.process_time() - c0
    return w, c, 0.5 * (load0 + os.getloadavg()[0])


def _split(sc, name: str) -> dict:
    """CPU seconds of one flight by part (module doc), from timers around the loop's calls."""
    acc = {"advance": 0.0, "controller": 0.0}
    ac = JSBSimAircraft(name)
    advance, update = ac.advance, Controller.update
    clock = time.process_time

    def timed_advance(bank, n):
        c = clock()
        advance(bank, n)
        acc["advance"] += clock() - c

    def timed_update(self, *a, **k):
        c = clock()
        out = update(self, *a, **k)
        acc["controller"] += clock() - c
        return out

    ac.advance = timed_advance
    Controller.update = timed_update
    try:
        c0 = clock()
        fly(sc, 0, aircraft=ac)
        total = clock() - c0
    finally:
        Controller.update = update
    # the inner loop's Python alone: the same loop with JSBSim's step replaced by a no-op, as many
    # steps as the flight took; JSBSim's own share is the rest of advance()
    steps = round(sc.run.horizon / ac.dt)
    real = ac.fdm

    class _NoStep:
        def run(self):
            return True

    ac.fdm = _NoStep()
    try:
        c0 = clock()
        advance(0.3, steps)
        python_only = clock() - c0
    finally:
        ac.fdm = real
    return {"total": total, "jsbsim": acc["advance"] - python_only, "inner_loop": python_only,
            "controller": acc["controller"], "sensor_loop_recording": total - acc["advance"] - acc["controller"],
            "jsbsim_steps": steps}


def bench(name: str, horizon: float | None, split: bool = True) -> dict:
    sc = load_scenario(resolve_scenario(SCENARIOS[name]))
    if horizon is not None:
        sc = sc.replace(**{"run.horizon": horizon})
    fly(sc.replace(**{"run.horizon": 5.0}), 0)  # compile the controller's kernels, load JSBSim once
    t_sim = sc.run.horizon
    w, c, load = _timed(lambda: fly(sc, 0))
    out = {"aircraft": name, "simulated_s": t_sim, "cpus": os.cpu_count(),
           "flight": {"wall_s": w, "cpu_s": c, "x_real_time_wall": t_sim / w, "x_real_time_cpu": t_sim / c,
                      "core_share": c / w, "load_average": load}}
    if split:
        out["cpu_split_s"] = _split(sc, name)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", choices=list(SCENARIOS), nargs="*", default=list(SCENARIOS))
    ap.add_argument("--horizon", type=float, default=None, help="simulated seconds (default: the scenario's)")
    ap.add_argument("--no-split", action="store_true", help="skip the second, instrumented flight")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out = [bench(name, args.horizon, not args.no_split) for name in args.aircraft]
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"{os.cpu_count()} CPUs; ratios: simulated seconds per second (wall clock / CPU time of this process)")
    for r in out:
        f = r["flight"]
        print(f"{r['aircraft']:6s} flight {r['simulated_s']:.0f} s: {f['x_real_time_wall']:6.0f}x real time (wall), "
              f"{f['x_real_time_cpu']:6.0f}x (CPU); {f['core_share']:.2f} of a core, load average "
              f"{f['load_average']:.1f}")
        if "cpu_split_s" in r:
            s = r["cpu_split_s"]
            parts = (("jsbsim", "JSBSim's own steps"), ("inner_loop", "inner loop (Python)"),
                     ("controller", "controller"), ("sensor_loop_recording", "sensor + loop + recording"))
            print(f"{'':6s} CPU {s['total']:.3f} s: " + ", ".join(
                f"{label} {s[k]:.3f} s ({100 * s[k] / s['total']:.0f} %)" for k, label in parts))


if __name__ == "__main__":
    main()
