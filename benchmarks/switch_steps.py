"""The settle times of the discontinuous components at dt, dt/2, ..., dt/2**K.

Flies the runs of the two step-convergence figures that involve a switching component — the
`loiter laws` time-optimal rows (δ = 0, 0.003, 0.01; its first starts, its quick horizon) and the
`loiter compare --quick` cells of the sliding-mode law, its boundary layer and the time-optimal law
— with the engine's automatic refinement switched off (every run at the one step given), at every
halving of the step up to ``--levels``, and prints per run: the status and settle time per step,
the differences of successive settle times (in recording samples), the first refinement from which
two successive steps agree within one sample, and the steady-state band margin
``1 - steady_max / tol`` (near 0: the loop grazes the band edge, so its last exit — the settle
time — is ill-conditioned).

    .venv/bin/python benchmarks/switch_steps.py --what laws --levels 5
    .venv/bin/python benchmarks/switch_steps.py --what compare --levels 5 --json out.json

Timings are not taken here (the runs are flown once per step).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
from contextlib import contextmanager

import numpy as np

from loiter.analysis import laws as laws_mod
from loiter.batch import Batch
from loiter.engine import layout

simulate_mod = importlib.import_module("loiter.simulate")
M = {n: i for i, n in enumerate(layout.MET_FIELDS)}


@contextmanager
def halved(k: int):
    """Every run prepared inside flies at ``run.dt / 2**k`` (same recording times and draws), with
    the automatic refinement of switching runs switched off."""
    orig = simulate_mod.Prepared.__init__
    refine = getattr(simulate_mod, "MAX_REFINEMENTS", None)

    def init(self, *args, **kwargs):
        orig(self, *args, **kwargs)
        for _ in range(k):
            self.__dict__.update(self.halved().__dict__)

    simulate_mod.Prepared.__init__ = init
    if refine is not None:
        simulate_mod.MAX_REFINEMENTS = 0
    try:
        yield
    finally:
        simulate_mod.Prepared.__init__ = orig
        if refine is not None:
            simulate_mod.MAX_REFINEMENTS = refine


def _levels(fly, K):
    """``fly()`` -> (met, status) at dt / 2**k, k = 0..K."""
    out = []
    for k in range(K + 1):
        with halved(k):
            out.append(fly())
    return out


def laws_cases(n_starts):
    x, y = laws_mod.starts(n_starts)
    for _, law in laws_mod.LAWS:
        if law["law"] != "time_optimal":
            continue
        for olab, obs in laws_mod.OBSERVERS:
            for nlab, sensor in laws_mod.NOISE:
                sc = laws_mod._scenario(law, obs, sensor, laws_mod.QUICK["horizon"], 0)
                sample = sc.run.stride * sc.run.dt / sc.normalisation().time  # R/v
                label = f"time_optimal δ={law['delta']} | {olab} | {nlab}"

                def fly(sc=sc):
                    return Batch(sc, x, y).run(early_stop=True, hold=2.0 * math.pi)

                yield label, fly, sample, sc.run.tolerance, sc.normalisation().time


def compare_cases(scenarios=None):
    from loiter.analysis.compare import cell_runs
    from loiter.analysis.compare_suite import _load, default_suite_path

    suite, cells, _ = _load(default_suite_path())
    entries = {s.name: s for s in suite.scenarios}
    n = suite.modes["quick"].starts
    for cell in cells:
        if cell.law not in ("sliding_mode", "sliding_mode_bl", "time_optimal"):
            continue
        if scenarios and cell.scenario not in scenarios:
            continue
        entry = entries[cell.scenario]
        sc = cell.sc
        xt0, yt0, _, fields = cell_runs(cell, suite, entry, n)
        T = sc.normalisation().time
        sample = sc.run.stride * sc.run.dt / T

        def fly(sc=sc, xt0=xt0, yt0=yt0, fields=fields):
            return Batch(sc, xt0, yt0, fields=fields, run_ids=np.arange(n)).run(early_stop=False, tol=suite.tolerance)

        yield f"{cell.scenario} | {cell.law} | {cell.observer}", fly, sample, suite.tolerance, T


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--what", choices=("laws", "compare"), default="laws")
    ap.add_argument("--levels", type=int, default=4)
    ap.add_argument("--starts", type=int, default=6, help="laws: starts per cell")
    ap.add_argument("--scenarios", nargs="*", default=None, help="compare: only these scenarios")
    ap.add_argument("--json", default=None)
    ap.add_argument("--all", action="store_true", help="print every run, not only those that disagree at dt")
    args = ap.parse_args()
    cases = laws_cases(args.starts) if args.what == "laws" else compare_cases(args.scenarios)
    rows = []
    n_bad0 = n_runs = 0
    first_ok_hist = {}
    for label, fly, sample, tol, T in cases:
        res = _levels(fly, args.levels)
        st = np.array([r[1] for r in res])  # (K+1, n)
        settle = np.array([np.where(r[1] == layout.CONVERGED, r[0][:, M["settle_time"]], np.nan) for r in res])
        smax = np.array([r[0][:, M["steady_max_abs_radius_error"]] for r in res])
        fre = np.array([r[0][:, M["final_radius_error"]] for r in res])
        for i in range(st.shape[1]):
            n_runs += 1
            agree = []
            for k in range(args.levels):
                same = st[k, i] == st[k + 1, i]
                a, b = settle[k, i], settle[k + 1, i]
                both_nan = math.isnan(a) and math.isnan(b)
                agree.append(bool(same and (both_nan or (abs(a - b) <= sample * (1 + 1e-9)))))
            first = next((k for k, ok in enumerate(agree) if ok and all(agree[k:])), None)
            first_ok_hist[first] = first_ok_hist.get(first, 0) + 1
            n_bad0 += not agree[0]
            row = {"case": label, "run": i, "status": [layout.STATUS[int(s)] for s in st[:, i]],
                   "settle_samples": [None if math.isnan(s) else s / sample for s in settle[:, i]],
                   "agree": agree, "first_agreeing_level": first,
                   "band_margin": [float(1 - m / tol) for m in smax[:, i]],
                   "final_radius_error": [float(f) for f in fre[:, i]]}
            rows.append(row)
            if args.all or not agree[0]:
                ss = " ".join("   nan" if s is None else f"{s:6.0f}" for s in row["settle_samples"])
                d = np.diff(settle[:, i]) / sample
                ds = " ".join(f"{x:+6.1f}" for x in d)
                print(f"{label:58s} run {i}: {''.join('y' if a else '.' for a in agree)} first={first} "
                      f"settle[samples] {ss} | diffs {ds} | margin "
                      + " ".join(f"{m:+.3f}" for m in row["band_margin"]), flush=True)
    print(f"\n{n_runs} runs; {n_bad0} disagree between dt and dt/2; first level from which every successive "
          f"pair agrees (None: not by dt/{2**args.levels}): {dict(sorted(first_ok_hist.items(), key=str))}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
