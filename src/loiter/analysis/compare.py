"""The comparison suite: every guidance law against every observer that can feed it, on the
flight conditions practitioners complain about (docs/theory.md §11.8), on the batch engine.

A suite file (``loiter/suites/compare.toml``) lists scenarios, laws, observers and which observers each
law is paired with; a *cell* is one ``(scenario, law, observer)`` triple, flown from the same
seeded starts — and, with a noisy sensor, the same noise (the runs' ids key every draw) — as every
other cell of its scenario, so differences between cells are differences between methods, not
between draws. :func:`run_compare` flies every cell with :class:`loiter.batch.Batch` (metrics only,
no trajectories) and returns a labelled dataset; :func:`format_markdown` and :func:`to_dataframe`
turn it into the table of ``docs/compare.md``.

Definitions (all in physical units):

* **converged** — from the settle time to the end of the horizon (and for at least one revolution)
  the drone stays within ``tolerance · R`` of the loiter circle, flying it in the loiter direction
  (the engine's band check). ``settle_time`` is that time; ``failed`` the fraction of runs that
  do not converge (including diverged and non-finite runs; a run of a discontinuous component
  flagged ``not_step_converged``, docs/theory.md §6.1, is neither converged nor failed, is left out
  of the settle-time quantiles and is counted in ``not_step_converged``). The same with ``capture_tolerance``
  gives ``capture_time`` / ``capture_failed``: a coarse "did it reach the circle at all".
* **settle-time quantiles** are over *all* runs, a failed run counting as never: the median is
  ``inf`` ("not reached") when more than half the runs fail, the 90th percentile when more than
  10 % fail. A law that converges in one run of 32 does not look fast.
* **steady radius error** — ``|ρ - R|`` over the last ``run.steady_revolutions`` revolutions of the
  horizon (converged or not). Per run: its mean and its maximum over that window. Per cell:
  ``steady_mean_error`` and ``steady_max_error`` are the medians over the runs of those (the
  typical run: a run that has not arrived yet does not swamp the error of those that orbit), and
  ``steady_worst_error`` the maximum over the runs (the worst run). Diverged and non-finite runs
  are left out (they are counted in ``failed`` and ``diverged``).
* **control effort** — ``u_rms_ratio``: the RMS of the commanded turn rate over the horizon divided
  by the loiter turn rate ``v/R`` (1 = exactly the turn the loiter needs; ``umax/(v/R)`` = saturated
  all the time); ``effort`` is ``∫ u² dt`` [rad²/s] per run.
* **saturated** — the fraction of the horizon with ``|u| ≥ umax``.
* **moving target, wind** — ``target_speed`` / ``wind_speed`` are fractions of the airspeed; the
  direction is drawn per run (``motion_direction``): the target moves towards it, the wind comes
  from it. A steady wind ``w`` is exactly a target moving at ``-w`` (:mod:`loiter.wind`), so a wind
  scenario flies the same relative motion as the target scenario of the same speed and start set.
* **sign changes per minute** of the commanded turn rate, counted at the integration steps (the
  engine undercounts chattering that happens between RK4 stages, see
  :mod:`loiter.guidance.sliding_mode`).

The default suite (``loiter compare``) is ``compare.toml`` shipped with the package
(:func:`default_suite_path`).

The module is in three parts: the suite file (:mod:`loiter.analysis.compare_suite`), running the
cells (here) and the tables (:mod:`loiter.analysis.compare_tables`); this module re-exports the
public names of the other two.
"""

from __future__ import annotations

import math
import time
import zlib
from pathlib import Path

import numpy as np
import xarray as xr

from .. import _kernels
from . import _pool
from ..engine import layout
from .._version import version
from ..batch import Batch
from ..simulate import Prepared
from .compare_suite import (
    CompareSuite,
    ScenarioEntry,
    _Cell,
    _load,
    default_suite_path,
    load_suite,
    suite_from_dict,
)
from .compare_tables import (
    KEY_COLUMNS,
    SUMMARY_FIELDS,
    compare_document,
    format_markdown,
    to_dataframe,
    write_outputs,
)
from .quantile import failure_quantile

__all__ = ["KEY_COLUMNS", "SUMMARY_FIELDS", "CompareSuite", "compare_document", "default_suite_path",
           "format_markdown", "load_suite", "run_compare", "suite_from_dict", "to_dataframe", "write_outputs"]

_M = {name: i for i, name in enumerate(layout.MET_FIELDS)}

# --- running --------------------------------------------------------------------------------------

def _draws(suite: CompareSuite, scenario: ScenarioEntry, n: int) -> np.ndarray:
    """``(n, 3)`` uniform draws of a scenario's starts: the first rows do not depend on ``n`` (the
    quick mode flies the first starts of the full mode), and the stream is keyed by the name of the
    start set, so scenarios with the same set fly the same starts (in loiter radii) and the same
    directions of target motion / wind — they differ only in the flight condition — and adding or
    reordering scenarios changes nobody's starts."""
    rng = np.random.default_rng([suite.seed, zlib.crc32(scenario.starts.encode())])
    return rng.random((n, 3))


def _starts(suite: CompareSuite, scenario: ScenarioEntry, n: int):
    u = _draws(suite, scenario, n)
    lo, hi = suite.starts[scenario.starts].range
    r = np.sqrt(lo * lo + u[:, 0] * (hi * hi - lo * lo))
    bearing = 2.0 * np.pi * u[:, 1]
    direction = 2.0 * np.pi * u[:, 2]  # of the target's motion / where the wind comes from
    return r * np.cos(bearing), r * np.sin(bearing), direction


def cell_runs(cell: _Cell, suite: CompareSuite, entry: ScenarioEntry, n: int):
    """The first ``n`` starts of a cell and its per-run fields: ``(xt0, yt0, direction, fields)``
    (the target's velocity or the wind towards each run's drawn direction)."""
    xt0, yt0, direction = _starts(suite, entry, n)
    fields = {}
    v = cell.sc.vehicle.speed
    if entry.target_speed > 0:
        fields["target.velocity.0"] = entry.target_speed * v * np.cos(direction)
        fields["target.velocity.1"] = entry.target_speed * v * np.sin(direction)
    if entry.wind_speed > 0:
        # the wind blows *towards* direction + π: over the ground the drone then moves relative to
        # the target exactly as with a target moving towards ``direction`` at the same speed
        fields["wind.velocity.0"] = -entry.wind_speed * v * np.cos(direction)
        fields["wind.velocity.1"] = -entry.wind_speed * v * np.sin(direction)
    return xt0, yt0, direction, fields


def _run_cell(cell: _Cell, suite: CompareSuite, entry: ScenarioEntry, n: int) -> dict[str, np.ndarray]:
    xt0, yt0, direction, fields = cell_runs(cell, suite, entry, n)
    sc = cell.sc
    v = sc.vehicle.speed
    batch = Batch(sc, xt0, yt0, fields=fields, run_ids=np.arange(n))
    # one flight for both bands (the flight does not depend on the band it watches without an early stop)
    met, status = batch.run(early_stop=False, tol=suite.tolerance, capture_tol=suite.capture_tolerance)
    norm = batch.pre.norm
    R, T = norm.length, norm.time
    t_end = met[:, _M["t_end"]]
    umax = float(batch.pre.veh[0, 0])
    vx_est, vy_est = met[:, _M["final_target_vx_est"]] * v, met[:, _M["final_target_vy_est"]] * v
    tvx, tvy = _motion_truth(sc, fields, n)
    return {
        "status": status.astype(np.int8),
        "settle_time": met[:, _M["settle_time"]] * T,
        "capture_status": met[:, _M["capture_status"]].astype(np.int8),
        "capture_time": met[:, _M["capture_time"]] * T,
        "steady_mean_error": met[:, _M["steady_mean_abs_radius_error"]] * R,
        "steady_max_error": met[:, _M["steady_max_abs_radius_error"]] * R,
        "final_radius_error": met[:, _M["final_radius_error"]] * R,
        "u_rms_ratio": np.sqrt(met[:, _M["effort"]] / t_end),
        "effort": met[:, _M["effort"]] * v / R,  # ∫u² dt: (v/R)² per normalised u², T per time unit
        "saturated_fraction": met[:, _M["saturated_time"]] / t_end,
        "sign_changes_per_min": met[:, _M["sign_changes"]] / (t_end * T / 60.0),
        "start_x": xt0 * R,
        "start_y": yt0 * R,
        "motion_direction": np.degrees(direction) if fields else np.full(n, np.nan),
        "velocity_information": met[:, _M["final_velocity_information"]],
        "final_velocity_error": np.hypot(vx_est - tvx, vy_est - tvy),
        "_umax_ratio": np.full(n, umax),
    }


def _motion_truth(sc, fields: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The target's velocity relative to the air [m/s], per run: what a moving-target observer
    estimates (a steady wind ``ω`` is a target moving at ``-ω``); NaN for a target whose velocity
    changes (the final error is then not defined by one number)."""
    t = sc.target
    if "target.velocity.0" in fields:
        tvx, tvy = fields["target.velocity.0"], fields["target.velocity.1"]
    elif t.kind == "constant_velocity":
        tvx, tvy = np.full(n, float(t.velocity[0])), np.full(n, float(t.velocity[1]))
    elif t.kind == "fixed":
        tvx, tvy = np.zeros(n), np.zeros(n)
    else:
        return np.full(n, np.nan), np.full(n, np.nan)
    wvx = fields.get("wind.velocity.0", np.full(n, float(sc.wind.velocity[0])))
    wvy = fields.get("wind.velocity.1", np.full(n, float(sc.wind.velocity[1])))
    return tvx - wvx, tvy - wvy


_RUN_ATTRS = {
    "status": {"long_name": f"run status at the tolerance ({', '.join(f'{k}: {v}' for k, v in layout.STATUS.items())})"},
    "settle_time": {"units": "s", "long_name": "time from which the run stays within tolerance (NaN: never)"},
    "capture_status": {"long_name": "run status at the capture tolerance"},
    "capture_time": {"units": "s", "long_name": "time from which the run stays within the capture tolerance"},
    "steady_mean_error": {"units": "m", "long_name": "mean |rho - R| over the last revolutions"},
    "steady_max_error": {"units": "m", "long_name": "max |rho - R| over the last revolutions"},
    "final_radius_error": {"units": "m", "long_name": "rho - R at the end of the horizon"},
    "u_rms_ratio": {"units": "1", "long_name": "RMS commanded turn rate / loiter turn rate v/R"},
    "effort": {"units": "rad2 s-1", "long_name": "integral of u^2 over the horizon"},
    "saturated_fraction": {"units": "1", "long_name": "fraction of the horizon with |u| >= umax"},
    "sign_changes_per_min": {"units": "min-1", "long_name": "sign changes of u per minute (at the steps)"},
    "start_x": {"units": "m", "long_name": "start position relative to the target, x (initial heading +x)"},
    "start_y": {"units": "m", "long_name": "start position relative to the target, y"},
    "motion_direction": {"units": "deg", "long_name": "direction of the target's motion, or the direction the "
                                                      "wind comes from (NaN: neither)"},
    "velocity_information": {"units": "1", "long_name": "a moving-target observer's information on the target "
                                                        "velocity at the end (lambda_min, other states marginalised; "
                                                        "NaN for other observers)"},
    "final_velocity_error": {"units": "m s-1", "long_name": "|estimated - true target velocity relative to the air| "
                                                            "at the end (NaN for other observers)"},
}

_SUMMARY_ATTRS = {
    "failed": {"units": "1", "long_name": "fraction of runs not converged at the tolerance (runs flagged "
                                          "not_step_converged excluded: see not_step_converged)"},
    "settle_time_median": {"units": "s", "long_name": "median settle time over all runs (inf: not reached)"},
    "settle_time_p90": {"units": "s", "long_name": "90th percentile of the settle time over all runs (inf: not reached)"},
    "capture_failed": {"units": "1", "long_name": "fraction of runs not converged at the capture tolerance"},
    "capture_time_median": {"units": "s", "long_name": "median capture time over all runs (inf: not reached)"},
    "steady_mean_error": {"units": "m", "long_name": "median over runs of the mean |rho - R| over the last revolutions"},
    "steady_max_error": {"units": "m", "long_name": "median over runs of the max |rho - R| over the last revolutions"},
    "steady_worst_error": {"units": "m", "long_name": "max over runs and the last revolutions of |rho - R|"},
    "u_rms_ratio": {"units": "1", "long_name": "mean over runs of RMS u / (v/R)"},
    "saturated_fraction": {"units": "1", "long_name": "mean over runs of the saturated fraction of the horizon"},
    "sign_changes_per_min": {"units": "min-1", "long_name": "mean over runs of sign changes of u per minute"},
    "diverged": {"units": "1", "long_name": "fraction of runs diverged or non-finite"},
    "not_step_converged": {"units": "1", "long_name": "fraction of runs whose outcome is not step-converged "
                                                      "(status not_step_converged; neither converged nor failed)"},
    "capture_not_step_converged": {"units": "1", "long_name": "fraction of runs whose outcome at the capture "
                                                              "tolerance is not step-converged (capture_status "
                                                              "not_step_converged; neither converged nor failed)"},
    "velocity_information": {"units": "1", "long_name": "median over runs of the final velocity information "
                                                        "(moving-target observers; NaN otherwise)"},
    "final_velocity_error": {"units": "m s-1", "long_name": "median over runs of the final target-velocity error "
                                                            "(moving-target observers; NaN otherwise)"},
}


def _summary(runs: dict[str, np.ndarray]) -> dict[str, float]:
    st = runs["status"]
    ok = st == layout.CONVERGED
    # a run flagged not_step_converged has no step-converged outcome: neither converged nor failed;
    # the settle-time quantiles are over the other runs
    known = st != layout.NOT_STEP_CONVERGED
    # flew the horizon (a run flagged not_step_converged did too: only its settle time is unresolved)
    finished = (st == layout.CONVERGED) | (st == layout.NOT_CONVERGED) | (st == layout.NOT_STEP_CONVERGED)
    settle = np.where(ok, runs["settle_time"], np.inf)[known]
    cap_ok = runs["capture_status"] == layout.CONVERGED
    cap_known = runs["capture_status"] != layout.NOT_STEP_CONVERGED
    capture = np.where(cap_ok, runs["capture_time"], np.inf)[cap_known]

    def over(name, fn):
        vals = runs[name][finished]
        vals = vals[np.isfinite(vals)]
        return float(fn(vals)) if vals.size else math.nan

    return {
        "failed": float(np.mean(~ok & known)),
        "settle_time_median": failure_quantile(settle, 0.5),
        "settle_time_p90": failure_quantile(settle, 0.9),
        "capture_failed": float(np.mean(~cap_ok & cap_known)),
        "capture_time_median": failure_quantile(capture, 0.5),
        "steady_mean_error": over("steady_mean_error", np.median),
        "steady_max_error": over("steady_max_error", np.median),
        "steady_worst_error": over("steady_max_error", np.max),
        "u_rms_ratio": over("u_rms_ratio", np.mean),
        "saturated_fraction": over("saturated_fraction", np.mean),
        "sign_changes_per_min": over("sign_changes_per_min", np.mean),
        "diverged": float(np.mean(~finished)),
        "velocity_information": over("velocity_information", np.median),
        "final_velocity_error": over("final_velocity_error", np.median),
        "not_step_converged": float(np.mean(st == layout.NOT_STEP_CONVERGED)),
        "capture_not_step_converged": float(np.mean(~cap_known)),
    }


def _only(suite, cells, scenarios) -> list:
    """The cells of the named scenarios (``scenarios``: names of the suite's ``[[scenarios]]``)."""
    from ..errors import ConfigError

    names = [s.name for s in suite.scenarios]
    wanted = [scenarios] if isinstance(scenarios, str) else list(scenarios)
    unknown = [w for w in wanted if w not in names]
    if unknown or not wanted:
        what = f"unknown {', '.join(repr(u) for u in unknown)}" if unknown else "none given"
        raise ConfigError(f"compare: scenarios: {what} (the suite {suite.name!r} has: {', '.join(names)})")
    keep = set(wanted)
    return [c for c in cells if c.scenario in keep]


def _load_cells(path: Path, scenarios) -> tuple:
    """The suite at ``path``, its cells (those of ``scenarios`` only, unless None) and its text."""
    suite, cells, text = _load(path)
    return suite, (cells if scenarios is None else _only(suite, cells, scenarios)), text


def _kinds(cells) -> set:
    """The combinations of component kinds the cells fly (what the engine compiles a kernel for)."""
    return {Prepared(c.sc).kinds for c in cells}


def _flown_here(cells, suite, entries, n):
    """The cells' runs, flown in this process, with the engine told which kinds are coming (the
    kernel policy then compiles the generic kernel once where that costs less than a kernel per
    combination: :func:`loiter._kernels.expecting`)."""
    with _kernels.expecting(_kinds(cells)):
        for c in cells:
            yield _run_cell(c, suite, entries[c.scenario], n)


# --- a pool of processes over the cells (run_compare(workers=...)) ---------------------------------
#: processes of ``loiter compare`` (and of ``loiter reproduce``'s comparison): this machine's two cores
DEFAULT_WORKERS = _pool.DEFAULT_WORKERS
_WORKER: dict = {}


def _worker_init(path: str, scenarios, n: int) -> None:
    """A pool process: the suite and its cells, read once (the same list, in the same order, as the
    parent's), and the kinds they fly told to the engine."""
    suite, cells, _ = _load_cells(Path(path), scenarios)
    _kernels.expect(_kinds(cells))
    _WORKER.update(suite=suite, cells=cells, entries={s.name: s for s in suite.scenarios}, n=n)


def _worker_cell(i: int) -> dict[str, np.ndarray]:
    w = _WORKER
    cell = w["cells"][i]
    return _run_cell(cell, w["suite"], w["entries"][cell.scenario], w["n"])


def _cells_in_processes(path: Path, scenarios, cells: list, n: int, workers: int):
    """The cells' runs (as :func:`_run_cell`), in order, from ``workers`` processes
    (:func:`loiter.analysis._pool.in_processes`: each cell flown whole in one process, so its
    numbers are those of a flight in this one)."""
    return _pool.in_processes(_worker_cell, range(len(cells)), workers, init=_worker_init,
                              initargs=(str(path), scenarios, n))


def run_compare(suite_path: str | Path | None = None, *, quick: bool = False,
                progress: bool = False, scenarios=None, workers: int = 1) -> xr.Dataset:
    """Fly every cell of the suite and return the per-run results and the per-cell summary.

    Parameters
    ----------
    suite_path : path, optional
        The suite file (default :func:`default_suite_path`).
    quick : bool
        Fly ``[modes.quick]`` (a few starts per cell, for smoke tests) instead of ``[modes.full]``.
    progress : bool
        Show a progress bar over the cells (on stderr).
    scenarios : sequence of str, optional
        Fly only the cells of these scenarios of the suite (in the suite's order; default: all).
        A name the suite does not have raises :class:`loiter.ConfigError` naming the suite's.
    workers : int
        Processes to fly the cells in (default 1: this process). Each cell is flown whole in one
        process, so the dataset is the same whatever the number; with components registered from
        outside the package (which a new process would not have) the cells are flown here.

    Returns
    -------
    xarray.Dataset
        Dimensions ``cell`` (one ``(scenario, law, observer)`` triple each, with those as
        coordinates plus ``information``, ``loiter_radius`` and ``horizon``) and ``run``. Per-run
        variables ``(cell, run)``: ``status``, ``settle_time``, ``capture_status``,
        ``capture_time``, ``steady_mean_error``, ``steady_max_error``, ``final_radius_error``,
        ``u_rms_ratio``, ``effort``, ``saturated_fraction``, ``sign_changes_per_min``, the start
        ``start_x``/``start_y`` and ``motion_direction``. Per-cell summaries
        (:data:`SUMMARY_FIELDS`) are named ``summary_<field>``. The suite's TOML text, the mode, the
        tolerances, the package version and the wall time are in the attributes.
    """
    t0 = time.perf_counter()
    workers = _pool.check_workers("compare", workers)
    path = default_suite_path() if suite_path is None else Path(suite_path)
    suite, cells, text = _load_cells(path, scenarios)
    mode = "quick" if quick else "full"
    n = suite.modes[mode].starts
    entries = {s.name: s for s in suite.scenarios}

    it = cells
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(cells, desc="compare", unit="cell", leave=False)
        it = bar
    per_run: dict[str, list] = {}
    summary: dict[str, list] = {f: [] for f in SUMMARY_FIELDS}
    pooled = _pool.pooled(workers, len(cells))
    flown = (_cells_in_processes(path, scenarios, cells, n, workers) if pooled
             else _flown_here(cells, suite, entries, n))
    for cell in it:
        if bar is not None:
            bar.set_postfix_str(f"{cell.scenario} {cell.law}/{cell.observer}")
        runs = next(flown)  # this cell's runs (flown now, or awaited from the pool)
        for k, v in runs.items():
            per_run.setdefault(k, []).append(v)
        for k, v in _summary(runs).items():
            summary[k].append(v)
    flown.close()  # the pool's processes end here, not when the generator is collected
    if bar is not None:
        bar.close()

    umax = np.array([v[0] for v in per_run.pop("_umax_ratio")])
    data = {k: (("cell", "run"), np.stack(v), _RUN_ATTRS[k]) for k, v in per_run.items()}
    data.update({f"summary_{k}": ("cell", np.asarray(v, float), _SUMMARY_ATTRS[k]) for k, v in summary.items()})
    coords = {
        "cell": np.arange(len(cells)),
        "run": np.arange(n),
        "scenario": ("cell", [c.scenario for c in cells]),
        "law": ("cell", [c.law for c in cells]),
        "observer": ("cell", [c.observer for c in cells]),
        "information": ("cell", ["full-state" if c.sc.observer.kind == "state_feedback" else "range-only"
                                 for c in cells]),
        "loiter_radius": ("cell", [c.sc.loiter_radius for c in cells], {"units": "m"}),
        "umax_ratio": ("cell", umax, {"units": "1", "long_name": "turn limit / loiter turn rate"}),
        "horizon": ("cell", [c.sc.run.horizon for c in cells], {"units": "s"}),
    }
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update({
        "title": f"loiter compare: suite {suite.name!r} ({mode} mode)",
        "suite_name": suite.name,
        "suite_description": suite.description,
        "suite_path": str(path),
        "suite_toml": text,
        "mode": mode,
        "starts_per_cell": n,
        "tolerance": suite.tolerance,
        "capture_tolerance": suite.capture_tolerance,
        "seed": suite.seed,
        "scenario_descriptions": "\n".join(f"{s.name}: {s.description}" for s in suite.scenarios),
        "loiter_version": version(),
        "runtime_s": time.perf_counter() - t0,
    })
    return ds
