"""Product: the moving target estimated from the range alone (docs/moving-target.md).

Two figures. **The steady error against target speed**, read from the comparison's dataset (the
step ``compare`` runs first): the paper's law, the best range-only and full-state baselines and the
fast law behind the moving-target observer, on the suite's target-speed scenarios (exact range) and
with its 10 Hz range sensor. **The estimated target velocity against the truth over time**: the
suite's cell ``target-0.3-sensor`` / ``fast`` / ``moving_target`` flown again from the same starts
with a recording (1 s), its estimate, its velocity information and the turn rate.

:func:`moving_target_flights` is what the step ``moving_target`` calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_write
from ._base import (
    Context,
    Numbers,
    Product,
    Section,
    Step,
    StepSkipped,
    Table,
    py_command,
)

__all__ = ["MovingTargetNumbers", "MovingTargetProduct", "error_curves", "moving_target_flights",
           "velocity_numbers"]

#: the suite's cell the velocity figure flies again
SCENARIO, LAW, OBSERVER = "target-0.3-sensor", "fast", "moving_target"
#: recording interval of those flights [s]
RECORD_S = 1.0
#: the target-speed scenarios of the error figure: (exact range, with the range sensor) per speed
SPEEDS = ((0.0, "far", "range-sensor"), (0.1, "target-0.1", "target-0.1-sensor"),
          (0.2, "target-0.2", "target-0.2-sensor"), (0.3, "target-0.3", "target-0.3-sensor"))


@dataclass(frozen=True)
class MovingTargetNumbers(Numbers):
    runs: int
    converged: int
    settle_time_median_s: float
    revolution_s: float
    velocity_error_after_revolution_max_m_per_s: float
    velocity_error_after_revolution_median_m_per_s: float
    velocity_error_final_max_m_per_s: float
    velocity_error_after_two_revolutions_max_m_per_s: float
    info_after_revolution_median: float
    info_after_revolution_of_worst: float
    info_straight_median: float
    info_turning_median: float
    speeds: list[float]
    curves: dict


def _cell(ds, scenario: str, law: str, observer: str):
    idx = np.flatnonzero((ds["scenario"].values == scenario) & (ds["law"].values == law)
                         & (ds["observer"].values == observer))
    return int(idx[0]) if idx.size else None


def error_curves(ds) -> dict:
    """``{label: [steady mean error per speed of SPEEDS (m; NaN: no such cell)]}`` for the paper's
    law, the best range-only and full-state baselines at 0.3 v (the smallest steady error among the
    cells that converge in every run, the moving-target observer left out), and the fast law behind
    the moving-target observer with the exact range and with the range sensor."""
    err = ds["summary_steady_mean_error"].values
    fail = ds["summary_failed"].values
    obs, law, info = ds["observer"].values, ds["law"].values, ds["information"].values
    scen = ds["scenario"].values

    def best(kind):
        cand = [i for i in range(ds.sizes["cell"]) if scen[i] == "target-0.3" and info[i] == kind
                and obs[i] != OBSERVER and fail[i] == 0 and np.isfinite(err[i])]
        return (str(law[min(cand, key=lambda i: err[i])]), str(obs[min(cand, key=lambda i: err[i])])) if cand else None

    pairs = {"paper: smooth / luenberger_a30": ("smooth", "luenberger_a30", 1)}
    for kind, name in (("range-only", "best range-only"), ("full-state", "best full-state")):
        b = best(kind)
        if b:
            pairs[f"{name}: {b[0]} / {b[1]}"] = (b[0], b[1], 1)
    pairs[f"{LAW} / {OBSERVER} (exact range)"] = (LAW, OBSERVER, 1)
    pairs[f"{LAW} / {OBSERVER} (10 Hz, 2 m range sensor)"] = (LAW, OBSERVER, 2)
    out = {}
    for label, (lw, ob, col) in pairs.items():
        vals = []
        for row in SPEEDS:
            i = _cell(ds, row[col], lw, ob)
            vals.append(float(err[i]) if i is not None else math.nan)
        out[label] = vals
    return out


def moving_target_flights(suite_path, out_dir: str | Path, *, quick: bool = False, compare_nc: Path | None = None,
                          noise_offset: int = 0):
    """Fly the suite's cell ``target-0.3-sensor`` / ``fast`` / ``moving_target`` from its starts
    (``quick``: the quick mode's) with a recording every :data:`RECORD_S` (start ``i`` as run
    ``i + noise_offset`` of the cell: 0, the comparison's noise draws; another offset, other draws
    from the same starts); write
    ``moving_target_flights.nc``, ``moving_target_velocity.png`` and, given the comparison's dataset
    ``compare_nc``, ``moving_target_error.png``. Returns ``(flights dataset, curves or None, paths)``."""
    import xarray as xr

    from ..analysis import compare as cmp
    from ..analysis.compare_suite import _load, default_suite_path
    from ..figures.moving_target import plot_error_curves, plot_velocity
    from ..results import open_result, write_netcdf

    path = default_suite_path() if suite_path is None else Path(suite_path)
    suite, cells, _ = _load(path)
    entry = next((s for s in suite.scenarios if s.name == SCENARIO), None)
    cell = next((c for c in cells if (c.scenario, c.law, c.observer) == (SCENARIO, LAW, OBSERVER)), None)
    if entry is None or cell is None:
        raise StepSkipped(f"the suite has no cell {SCENARIO} / {LAW} / {OBSERVER}")
    n = suite.modes["quick" if quick else "full"].starts
    xt0, yt0, direction = cmp._starts(suite, entry, n)
    sc = cell.sc
    R, v = sc.loiter_radius, sc.vehicle.speed
    stride = max(1, round(RECORD_S / sc.run.dt))
    flights = []
    for i in range(n):
        tv = (entry.target_speed * v * math.cos(direction[i]), entry.target_speed * v * math.sin(direction[i]))
        si = sc.replace(**{"initial.position": [[xt0[i] * R, yt0[i] * R]], "initial.heading": [0.0],
                           "target": {"kind": "constant_velocity", "velocity": list(tv)}, "run.stride": stride})
        ds = _fly(si, i + noise_offset)
        keep = ["x", "y", "target_x", "target_y", "circle_dist", "w", "target_vx_est", "target_vy_est",
                "velocity_information", "settle_time", "status"]
        d = ds[keep].isel(run=0).drop_vars("run")
        d["target_vx"] = ("time", np.full(ds.sizes["time"], tv[0]), {"units": "m s-1"})
        d["target_vy"] = ("time", np.full(ds.sizes["time"], tv[1]), {"units": "m s-1"})
        flights.append(d)
    fl = xr.concat(flights, dim="run")
    fl.attrs.update({"title": f"loiter: the suite's cell {SCENARIO} / {LAW} / {OBSERVER} with a recording",
                     "suite_path": str(path), "loiter_radius_m": R, "airspeed_m_per_s": v,
                     "revolution_s": 2.0 * math.pi * R / v, "turn_limit_ratio": float(_umax_ratio(sc))})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_netcdf(fl, out / "moving_target_flights.nc")]
    fig = plot_velocity(fl)
    paths.append(atomic_write(out / "moving_target_velocity.png", lambda tmp: fig.savefig(tmp, dpi=110)))
    curves = None
    if compare_nc is not None and Path(compare_nc).is_file():
        curves = error_curves(open_result(compare_nc))
        fig = plot_error_curves(curves, [s[0] for s in SPEEDS], R)
        paths.append(atomic_write(out / "moving_target_error.png", lambda tmp: fig.savefig(tmp, dpi=110)))
    return fl, curves, paths


def _fly(sc, run_id: int):
    """:func:`loiter.simulate` of the scenario's one start as run ``run_id`` of the batch (its id keys
    the sensor's noise and dropouts: the same draws as that run of the comparison's cell)."""
    from ..simulate import simulate

    return simulate(sc, first_run=run_id)


def _umax_ratio(sc) -> float:
    from ..simulate import Prepared

    return float(Prepared(sc).veh[0, 0])


def velocity_numbers(fl) -> dict:
    """From the flights: how many converged, their median settle time, the velocity error one
    revolution after the settle time (max and median over the converged runs), two revolutions after
    it (max) and at the end, the velocity information one revolution after the settle time (median
    over the converged runs, and in the run of the largest error there), and the velocity information
    on straight flight (|turn rate| below 5 % of the loiter rate) and in turns (above half of it),
    median over the recorded samples of every run."""
    t = fl["time"].values
    rev = float(fl.attrs["revolution_s"])
    err = np.hypot(fl["target_vx_est"].values - fl["target_vx"].values,
                   fl["target_vy_est"].values - fl["target_vy"].values)
    settle = fl["settle_time"].values
    ok = np.isfinite(settle)
    at = lambda i, k: int(np.searchsorted(t, settle[i] + k * rev))  # noqa: E731
    runs = [i for i in np.flatnonzero(ok) if settle[i] + rev <= t[-1]]
    after = [float(err[i, at(i, 1)]) for i in runs]
    after2 = [float(err[i, at(i, 2)]) for i in runs if settle[i] + 2.0 * rev <= t[-1]]
    info_after = [float(fl["velocity_information"].values[i, at(i, 1)]) for i in runs]
    w = np.abs(fl["w"].values)
    info = fl["velocity_information"].values
    straight, turning = info[w < 0.05], info[w > 0.5]
    med = lambda a: float(np.median(a)) if a.size else math.nan
    return {"runs": int(fl.sizes["run"]), "converged": int(ok.sum()),
            "settle_time_median_s": med(np.where(ok, settle, np.inf)) if ok.sum() * 2 > ok.size else math.inf,
            "revolution_s": rev,
            "velocity_error_after_revolution_max_m_per_s": max(after) if after else math.nan,
            "velocity_error_after_revolution_median_m_per_s": med(np.asarray(after)),
            "velocity_error_final_max_m_per_s": float(np.nanmax(err[:, -1])),
            "velocity_error_after_two_revolutions_max_m_per_s": max(after2) if after2 else math.nan,
            "info_after_revolution_median": med(np.asarray(info_after)),
            "info_after_revolution_of_worst": info_after[int(np.argmax(after))] if after else math.nan,
            "info_straight_median": med(straight), "info_turning_median": med(turning)}


def _step(ctx: Context, rec: dict) -> MovingTargetNumbers:
    quick = bool(ctx.settings.compare_kwargs.get("quick"))
    code = ("from loiter.products.moving_target import moving_target_flights; "
            f"moving_target_flights(None, {ctx.sub('moving_target')!r}, quick={quick}, "
            f"compare_nc={ctx.sub('compare') + '/compare.nc'!r})")
    rec["command"] = py_command(code)
    rec["params"] = {"suite_path": None, "cell": [SCENARIO, LAW, OBSERVER], "quick": quick, "record_s": RECORD_S}
    rec["seeds"] = {"note": "the suite's own seed (the starts of its far set)"}
    from .tables import _optional_module

    _optional_module("loiter.analysis.compare")  # the suite's starts and its dataset: skipped without it
    nc = ctx.out / "compare" / "compare.nc"
    fl, curves, paths = moving_target_flights(None, ctx.out / "moving_target", quick=quick,
                                              compare_nc=nc if nc.is_file() else None)
    rec["outputs"] = [ctx.rel(p) for p in paths]
    nums = velocity_numbers(fl)
    speeds = [s[0] for s in SPEEDS]
    if curves:
        rows = tuple((label, *[float(x) for x in vals]) for label, vals in curves.items())
        rec["tables"] = {"moving_target_error": Table(
            "steady mean |range - R| [m] against target speed (median over the runs)",
            ("law / observer", *[f"{s:g} v" for s in speeds]), rows).to_json()}
    return MovingTargetNumbers(**nums, speeds=speeds, curves=curves or {})


_SECTION = """
<section id="moving_target"><h2>A moving target, estimated from the range alone</h2>
{{ page.status_note("moving_target") }}
{% set n = r.moving_target %}
{% if n %}
{% if n.curves %}
{{ page.img(page.output("moving_target", "_error.png"), "steady loiter error against target speed") }}
{{ page.step_table("moving_target", "moving_target_error", None, 3) }}
{% endif %}
{{ page.img(page.output("moving_target", "_velocity.png"), "estimated target velocity against the truth") }}
<p>The suite's cell target-0.3-sensor / fast / moving_target flown again from its {{ n.runs }} starts with a recording: {{ n.converged }} of {{ n.runs }} runs converge (median settle time {{ n.settle_time_median_s | fmt }} s); one revolution ({{ n.revolution_s | fmt }} s) after the settle time the estimated target velocity is within {{ n.velocity_error_after_revolution_max_m_per_s | fmt(2) }} m/s of the truth in the worst run (median {{ n.velocity_error_after_revolution_median_m_per_s | fmt(2) }} m/s; the velocity information there is {{ n.info_after_revolution_of_worst | fmt(2) }} against a median of {{ n.info_after_revolution_median | fmt(2) }}), two revolutions after it within {{ n.velocity_error_after_two_revolutions_max_m_per_s | fmt(3) }} m/s in every run, at the end within {{ n.velocity_error_final_max_m_per_s | fmt(3) }} m/s. The velocity information is {{ n.info_straight_median | fmt(2) }} (median) on straight flight and {{ n.info_turning_median | fmt(2) }} in turns: straight flight leaves the target's velocity unobservable.</p>
{{ page.command("moving_target") }}
{% endif %}
</section>
"""


class MovingTargetProduct(Product):
    steps = (Step("moving_target", "A moving target estimated from the range alone", _step,
                  lambda s: f"the suite's {'quick' if s.compare_kwargs.get('quick') else 'full'} mode's starts"),)
    results = {"moving_target": MovingTargetNumbers}
    sections = (Section(75, _SECTION),)
