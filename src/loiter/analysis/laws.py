"""The law table of issue "[4 of 6]": the law of [3], the fast law and the time-optimal feedback,
in state feedback and behind the paper's observer, with and without range noise.

Every cell flies the same fixed, seeded set of starts with :class:`loiter.batch.Batch` (metrics
only): reduced starts ``(x~, y~)`` at distances uniform in ``[2.5, 10]`` loiter radii and uniform
bearings (heading 0, so the world position relative to the target is ``R (x~, y~)``), the paper's
HALE vehicle (50 mph, 25° bank: ``umax = 1``, the loiter radius is the minimum turn radius, so the
synthesis' ``min_time`` is the true minimum), RK4 at the scenario's ``dt`` (0.05 s = 0.0102 R/v).
A noisy cell's runs see the same draws in every law (the run ids key them).

Definitions (normalised times, unit ``R/v``):

* **time-to-1 %** — the engine's settle time: from then on the drone stays within 1 % of ``R`` of
  the circle, on the loiter side, for at least one revolution (``early_stop``, ``hold = 2π``). A run
  that does not is a **failure** (not converged within the horizon).
* **quantiles** (median, 90th percentile) of the time and of the ratio are over *all* runs, a
  failure counting as never (``inf``); ``ratio_mean`` is over the converged runs only (read it with
  ``fail``).
* **ratio** — time-to-1 % divided by :func:`loiter.synthesis.min_time` of the start (the minimum
  time to *join* the circle; a law can come in a little below 1 because it is within 1 % before
  it is on the circle).
* **switches per unit time** — sign changes of the commanded turn rate per ``R/v``, over the flight
  until the run stopped, median over the runs. Counted at the steps: chattering between the RK4
  stages is not seen (:mod:`loiter.guidance.sliding_mode`).

The **goal** of the issue (the paper's §4 second question): the fast law's mean ratio over the
starts outside ``2R``, in state feedback, below 1.3, against the law of [3]'s. Because [3] never
holds 1 % within the horizon (it converges like ``1/ln t``, docs/theory.md §4), the same two numbers are
also given at a 10 % tolerance.
"""

from __future__ import annotations

import math
import time

import numpy as np
import xarray as xr

from ..engine import layout
from .._version import version
from ..batch import Batch
from ..document import Block, Document, Table
from ..scenario import Scenario
from ..simulate import Prepared
from ..synthesis import min_time
from . import _pool
from .quantile import failure_quantile

#: (label, guidance section) in table order
LAWS = (
    ("smooth [3]", {"law": "smooth"}),
    ("fast", {"law": "fast"}),
    ("time_optimal", {"law": "time_optimal", "delta": 0.0}),
    ("time_optimal δ=0.003", {"law": "time_optimal", "delta": 0.003}),
    ("time_optimal δ=0.01", {"law": "time_optimal", "delta": 0.01}),
)
#: (label, observer section)
OBSERVERS = (
    ("state feedback", {"kind": "state_feedback"}),
    ("observer α=1", {"kind": "luenberger", "alpha": 1.0}),
    ("observer α=3", {"kind": "luenberger", "alpha": 3.0}),
    ("observer α=30", {"kind": "luenberger", "alpha": 30.0}),
)
#: (label, sensor section or None for the exact continuous squared range)
NOISE = (
    ("none", None),
    ("range 2 m, 10 Hz", {"kind": "range", "rate": 10.0, "noise_std": 2.0}),
)
#: full and quick modes: number of starts (quick uses the first ones of the same set) and horizon
FULL = {"n_starts": 64, "horizon": 600.0}
QUICK = {"n_starts": 16, "horizon": 200.0}
R_MIN, R_MAX = 2.5, 10.0
GOAL_RATIO = 1.3
COARSE_TOL = 0.10

SUMMARY = ("time_median", "time_p90", "ratio_mean", "ratio_median", "ratio_p90", "fail",
           "switches_per_time", "not_step_converged")


def starts(n: int = FULL["n_starts"], seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The fixed set of reduced starts: distance uniform in ``[2.5, 10]`` R, bearing uniform.

    The first ``m`` starts of ``starts(n, seed)`` are ``starts(m, seed)`` for every ``m ≤ n``.
    """
    rng = np.random.default_rng(seed)
    draws = rng.uniform(0.0, 1.0, (max(n, FULL["n_starts"]), 2))[:n]
    r = R_MIN + (R_MAX - R_MIN) * draws[:, 0]
    a = -math.pi + 2.0 * math.pi * draws[:, 1]
    return r * np.cos(a), r * np.sin(a)


def _scenario(guidance: dict, observer: dict, sensor: dict | None, horizon: float, seed: int) -> Scenario:
    base = Scenario()
    over = {"guidance": guidance, "observer": observer, "run.horizon": horizon * base.normalisation().time,
            "run.seed": seed}
    if sensor is not None:
        over["sensor"] = sensor
    return base.replace(**over)


def _fly(sc: Scenario, x: np.ndarray, y: np.ndarray, tol: float | None = None):
    met, status = Batch(sc, x, y).run(early_stop=True, hold=2.0 * math.pi, tol=tol)
    settle = np.where(status == layout.CONVERGED, met[:, 0], np.nan)
    switches = met[:, layout.MET_FIELDS.index("sign_changes")] / met[:, layout.MET_FIELDS.index("t_end")]
    return settle, status, switches


def _cell_scenario(item) -> Scenario:
    """The scenario of the cell ``((i, j, k), mode, seed)``: law ``i``, observer ``j``, noise ``k``."""
    (i, j, k), mode, seed = item
    return _scenario(LAWS[i][1], OBSERVERS[j][1], NOISE[k][1], mode["horizon"], seed)


def _cell(item) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One cell ``((i, j, k), mode, seed)`` of the table at the ``mode``'s sizes: ``(settle, status,
    switches)`` per start (a module-level function: a pool process flies it)."""
    _, mode, seed = item
    x, y = starts(mode["n_starts"], seed)
    return _fly(_cell_scenario(item), x, y)


def law_table(*, quick: bool = False, seed: int = 0, workers: int = 1) -> xr.Dataset:
    """Fly every law × observer × noise cell from the fixed starts; return the labelled table.

    Parameters
    ----------
    quick : bool
        16 starts and a 200 R/v horizon (under 40 s on 2 cores once the engine is compiled)
        instead of 64 starts and 600 R/v.
    seed : int
        Seed of the starts and of the noise draws.
    workers : int
        Processes to fly the cells in (default 1: this process; ``loiter laws`` uses
        :data:`loiter.analysis._pool.DEFAULT_WORKERS`). Each cell is flown whole in one process,
        so the table is the same, bit for bit, whatever the number.

    Returns
    -------
    xarray.Dataset
        Summary variables :data:`SUMMARY` on ``(law, observer, noise)``; per-run ``settle_time``,
        ``status``, ``switches_per_time`` and ``ratio`` on ``(law, observer, noise, start)``; the
        starts ``xt0, yt0`` and ``min_time`` on ``start``; the goal numbers and the provenance in
        ``attrs``.
    """
    t_start = time.perf_counter()
    workers = _pool.check_workers("laws", workers)
    mode = dict(QUICK if quick else FULL)
    x, y = starts(mode["n_starts"], seed)
    tmin = min_time(x, y)
    shape = (len(LAWS), len(OBSERVERS), len(NOISE), x.size)
    settle = np.full(shape, np.nan)
    status = np.zeros(shape, np.int8)
    switches = np.full(shape, np.nan)
    items = [(idx, mode, seed) for idx in np.ndindex(*shape[:3])]
    if _pool.pooled(workers, len(items)):
        # round-robin over the component kinds: the two processes' first compiles are of different kinds
        items = _pool.spread(items, [Prepared(_cell_scenario(item)).kinds for item in items])
        flown = _pool.in_processes(_cell, items, workers)
    else:
        flown = map(_cell, items)
    for (idx, _, _), (t, st, sw) in zip(items, flown):
        settle[idx], status[idx], switches[idx] = t, st, sw
    ratio = settle / tmin
    summary = {name: np.full(shape[:3], np.nan) for name in SUMMARY}
    for idx in np.ndindex(*shape[:3]):
        # a run flagged not_step_converged has no step-converged outcome: left out of every column
        known = status[idx] != layout.NOT_STEP_CONVERGED
        t, r = settle[idx][known], ratio[idx][known]
        ok = np.isfinite(t)
        summary["time_median"][idx] = failure_quantile(t, 0.5)  # NaN where every run is flagged
        summary["time_p90"][idx] = failure_quantile(t, 0.9)
        summary["ratio_mean"][idx] = float(np.mean(r[ok])) if ok.any() else math.nan
        summary["ratio_median"][idx] = failure_quantile(r, 0.5)
        summary["ratio_p90"][idx] = failure_quantile(r, 0.9)
        summary["fail"][idx] = float(np.sum(~ok)) / status[idx].size
        summary["switches_per_time"][idx] = float(np.median(switches[idx]))
        summary["not_step_converged"][idx] = float(np.mean(status[idx] == layout.NOT_STEP_CONVERGED))

    # the goal: fast vs [3], state feedback, exact range; also at the coarse tolerance
    i_fast = [lab for lab, _ in LAWS].index("fast")
    i_smooth = [lab for lab, _ in LAWS].index("smooth [3]")
    coarse = {}
    for name, i in (("fast", i_fast), ("smooth", i_smooth)):
        t10, _, _ = _fly(_scenario(LAWS[i][1], OBSERVERS[0][1], None, mode["horizon"], seed), x, y, tol=COARSE_TOL)
        ok = np.isfinite(t10)
        coarse[name] = (float(np.mean(t10[ok] / tmin[ok])) if ok.any() else math.nan, float(np.mean(~ok)))
    fast_ratio = float(summary["ratio_mean"][i_fast, 0, 0])
    fast_fail = float(summary["fail"][i_fast, 0, 0])
    base = Scenario()
    norm = base.normalisation()
    dims = ("law", "observer", "noise")
    ds = xr.Dataset(
        {**{name: (dims, summary[name]) for name in SUMMARY},
         "settle_time": (dims + ("start",), settle), "status": (dims + ("start",), status),
         "ratio": (dims + ("start",), ratio), "run_switches_per_time": (dims + ("start",), switches),
         "xt0": ("start", x), "yt0": ("start", y), "min_time": ("start", tmin)},
        coords={"law": [lab for lab, _ in LAWS], "observer": [lab for lab, _ in OBSERVERS],
                "noise": [lab for lab, _ in NOISE], "start": np.arange(x.size)},
        attrs={
            "title": "loiter law table: time to stay within 1 % of R of the loiter circle",
            "loiter_version": version(), "quick": int(quick), "seed": seed,
            "n_starts": int(x.size), "start_radius_min": R_MIN, "start_radius_max": R_MAX,
            "horizon": mode["horizon"], "dt": base.run.dt / norm.time, "tolerance": base.run.tolerance,
            "loiter_radius_m": norm.length, "time_scale_s": norm.time, "umax": 1.0,
            "time_unit": "R/v (normalised)", "goal_ratio": GOAL_RATIO,
            "goal_fast_ratio_mean": fast_ratio, "goal_fast_fail": fast_fail,
            "goal_smooth_ratio_mean": float(summary["ratio_mean"][i_smooth, 0, 0]),
            "goal_smooth_fail": float(summary["fail"][i_smooth, 0, 0]),
            "goal_met": int(fast_fail == 0.0 and fast_ratio < GOAL_RATIO),
            "coarse_tolerance": COARSE_TOL,
            "coarse_fast_ratio_mean": coarse["fast"][0], "coarse_fast_fail": coarse["fast"][1],
            "coarse_smooth_ratio_mean": coarse["smooth"][0], "coarse_smooth_fail": coarse["smooth"][1],
            "command": "loiter laws" + (" --quick" if quick else ""),
            "runtime_s": time.perf_counter() - t_start,
            "laws": "; ".join(f"{lab}: {law}" for lab, law in LAWS),
            "observers": "; ".join(f"{lab}: {obs}" for lab, obs in OBSERVERS),
            "noises": "; ".join(f"{lab}: {sen}" for lab, sen in NOISE),
        },
    )
    return ds


def _num(v: float, fmt: str = "{:.2f}") -> str:
    if isinstance(v, float) and math.isnan(v):
        return "—"
    if not math.isfinite(v):
        return "never"
    return fmt.format(v)


def _fail(c) -> str:
    """The fail cell: the fraction of the runs not converged, and (‡) the fraction whose outcome is
    not step-converged (a discontinuous law's runs flagged ``not_step_converged``, docs/theory.md
    §6.1: counted neither as converged nor as failed, left out of the times and ratios)."""
    text = f"{100 * float(c.fail):.0f} %"
    unresolved = float(c.not_step_converged) if "not_step_converged" in c else 0.0
    return text + (f" (‡{100 * unresolved:.0f} %)" if unresolved > 0 else "")


def law_document(ds: xr.Dataset) -> Document:
    """The table (one row per law × observer × noise; state feedback once, it ignores the sensor)
    between the description of the starts and the goal line."""
    a = ds.attrs
    intro = (
        f"Starts: {a['n_starts']} fixed (seed {a['seed']}), {a['start_radius_min']:g}–{a['start_radius_max']:g} R "
        f"from the target, any bearing; horizon {a['horizon']:g} R/v; HALE vehicle (R = {a['loiter_radius_m']:.1f} m, "
        f"R/v = {a['time_scale_s']:.3f} s, umax = 1); RK4, dt = {a['dt']:.4f} R/v. Times in R/v; "
        "quantiles count a failure as never; fail (‡x %): x % of the runs, of the time-optimal law, have no "
        "step-converged outcome (no three successive steps down to dt / 32 agree in status and settle time "
        "within a recording sample, docs/theory.md §6.1) and are left out of the times, the ratios and fail.")
    columns = ("observer", "noise", "law", "time-to-1 % median", "p90", "ratio mean", "ratio median", "ratio p90",
               "fail", "switches / (R/v)")
    rows = []
    for obs in ds.observer.values:
        for noise in ds.noise.values:
            if obs == "state feedback" and noise != ds.noise.values[0]:
                continue  # the truth: the sensor is not used
            for law in ds.law.values:
                c = ds.sel(law=law, observer=obs, noise=noise)
                rows.append((
                    str(obs), str(noise) if obs != "state feedback" else "(truth)", str(law),
                    _num(float(c.time_median), "{:.1f}"), _num(float(c.time_p90), "{:.1f}"),
                    _num(float(c.ratio_mean)), _num(float(c.ratio_median)),
                    _num(float(c.ratio_p90)), _fail(c),
                    _num(float(c.switches_per_time))))
    met = "met" if a["goal_met"] else "NOT met"
    goal = (
        f"Goal (state feedback, exact range, starts outside 2R): fast law mean ratio to min_time "
        f"{_num(a['goal_fast_ratio_mean'], '{:.3f}')} (goal < {a['goal_ratio']:g}: {met}; "
        f"{100 * a['goal_fast_fail']:.0f} % failed); law of [3]: "
        f"{_num(a['goal_smooth_ratio_mean'], '{:.3f}')} ({100 * a['goal_smooth_fail']:.0f} % failed at 1 %). "
        f"At a {100 * a['coarse_tolerance']:g} % tolerance: fast {_num(a['coarse_fast_ratio_mean'], '{:.3f}')} "
        f"({100 * a['coarse_fast_fail']:.0f} % failed), [3] {_num(a['coarse_smooth_ratio_mean'], '{:.3f}')} "
        f"({100 * a['coarse_smooth_fail']:.0f} % failed).")
    table = Table("", columns, tuple(rows), align=("",) * 3 + ("right",) * 7)
    return Document((Block("prose", intro), Block("table", table=table), Block("prose", goal)))


def format_markdown(ds: xr.Dataset) -> str:
    """:func:`law_document` as Markdown."""
    return law_document(ds).to_markdown() + "\n"
