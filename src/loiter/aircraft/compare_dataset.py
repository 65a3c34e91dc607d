"""The 6-DOF comparison's dataset: the per-run records of every cell and model assembled, with
the per-cell summaries of the Dubins suite (part of :mod:`loiter.aircraft.compare`).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from .. import engine
from ..analysis.quantile import failure_quantile
from .compare_cells import MODELS
from .compare_runs import _AIRCRAFT_FIELDS, _RUN_FIELDS, TRACK_EVERY, _key

SUMMARY_FIELDS = ("failed", "flown", "settle_time_median", "capture_failed", "capture_time_median",
                  "steady_mean_error", "steady_max_error", "steady_worst_error", "u_rms_ratio",
                  "saturated_fraction", "sign_changes_per_min", "not_step_converged")


def _summary(runs: dict[str, np.ndarray]) -> dict[str, float]:
    st = runs["status"]
    ok = st == engine.CONVERGED
    # a Dubins run of a discontinuous component flagged not_step_converged (docs/theory.md §6.1)
    # flew to the end but has no step-converged outcome: neither converged nor failed, left out of
    # the settle-time median (as in the kinematic comparison)
    known = st != engine.NOT_STEP_CONVERGED
    flown = (st == engine.CONVERGED) | (st == engine.NOT_CONVERGED) | ~known
    cap = np.isfinite(runs["capture_time"])

    def over(name, fn):
        v = runs[name][flown]
        v = v[np.isfinite(v)]
        return float(fn(v)) if v.size else math.nan

    settle = np.where(ok, runs["settle_time"], np.inf)[known]
    return {"failed": float(np.mean(~ok & known)), "flown": float(flown.mean()),
            "settle_time_median": failure_quantile(settle, 0.5),
            "capture_failed": float(1 - cap.mean()),
            "capture_time_median": failure_quantile(np.where(cap, runs["capture_time"], np.inf), 0.5),
            "steady_mean_error": over("steady_mean_error", np.median),
            "steady_max_error": over("steady_max_error", np.median),
            "steady_worst_error": over("steady_max_error", np.max),
            "u_rms_ratio": over("u_rms_ratio", np.mean), "saturated_fraction": over("saturated_fraction", np.mean),
            "sign_changes_per_min": over("sign_changes_per_min", np.mean),
            "not_step_converged": float(np.mean(~known))}


_ATTRS = {
    "status": {"long_name": f"run status at the tolerance ({', '.join(f'{k}: {v}' for k, v in engine.STATUS.items())})"},
    "settle_time": {"units": "s", "long_name": "time from which the run stays within tolerance (NaN: never)"},
    "capture_time": {"units": "s", "long_name": "time from which the run stays within the capture tolerance"},
    "steady_mean_error": {"units": "m", "long_name": "mean |range - R| over the last revolutions"},
    "steady_max_error": {"units": "m", "long_name": "max |range - R| over the last revolutions"},
    "final_radius_error": {"units": "m", "long_name": "range - R at the end of the horizon"},
    "u_rms_ratio": {"units": "1", "long_name": "RMS commanded turn rate / loiter turn rate v/R"},
    "saturated_fraction": {"units": "1", "long_name": "fraction of the recording with |u| at the turn limit"},
    "sign_changes_per_min": {"units": "min-1", "long_name": "sign changes of the turn command per minute (recorded)"},
    "roll_error_rms": {"units": "deg", "long_name": "RMS of roll - bank commanded over the steady window"},
    "altitude_error_max": {"units": "m", "long_name": "max |altitude - commanded| over the steady window"},
    "airspeed_error_max": {"units": "m/s", "long_name": "max |airspeed - commanded| over the steady window"},
}


def _assemble(cells, suite, results: dict[str, list[dict]], n: int) -> xr.Dataset:
    nc = len(cells)
    per = {f: np.full((nc, len(MODELS), n), np.nan) for f in _RUN_FIELDS}
    air = {f: np.full((nc, n), np.nan) for f in _AIRCRAFT_FIELDS}
    tracks = {}
    for k in range(nc):
        for m, model in enumerate(MODELS):
            recs = results[_key(model, k, None)] if model == "dubins" else \
                [results[_key(model, k, i)][0] for i in range(n)]
            for i, r in enumerate(recs):
                for f in _RUN_FIELDS:
                    per[f][k, m, i] = r[f]
                if model == "jsbsim":
                    for f in _AIRCRAFT_FIELDS:
                        air[f][k, i] = r[f]
            tracks[(k, m)] = (recs[0]["track_x"], recs[0]["track_y"])
    n_track = max(len(v[0]) for v in tracks.values())
    tx = np.full((nc, len(MODELS), n_track), np.nan)
    ty = np.full_like(tx, np.nan)
    for (k, m), (x, y) in tracks.items():
        tx[k, m, :len(x)], ty[k, m, :len(y)] = x, y
    summary = {f: np.full((nc, len(MODELS)), np.nan) for f in SUMMARY_FIELDS}
    for k in range(nc):
        for m in range(len(MODELS)):
            s = _summary({f: per[f][k, m] for f in _RUN_FIELDS})
            for f in SUMMARY_FIELDS:
                summary[f][k, m] = s[f]
    ratio = summary["steady_mean_error"][:, 1] / summary["steady_mean_error"][:, 0]
    data = {f: (("cell", "model", "run"), v if f != "status" else v.astype(np.int8), _ATTRS[f])
            for f, v in per.items()}
    data.update({f"aircraft_{f}": (("cell", "run"), v, _ATTRS[f]) for f, v in air.items()})
    data.update({f"summary_{f}": (("cell", "model"), v) for f, v in summary.items()})
    data["error_ratio"] = ("cell", ratio, {"units": "1", "long_name": "median steady |range - R| on the aircraft "
                                                                        "/ on the Dubins model"})
    data["track_x"] = (("cell", "model", "track_time"), tx, {"units": "m", "long_name": "first run, east"})
    data["track_y"] = (("cell", "model", "track_time"), ty, {"units": "m", "long_name": "first run, north"})
    coords = {"cell": np.arange(nc), "model": list(MODELS), "run": np.arange(n),
              "track_time": ("track_time", np.arange(n_track) * TRACK_EVERY, {"units": "s"}),
              "scenario": ("cell", [c["scenario"] for c in cells]), "law": ("cell", [c["law"] for c in cells]),
              "observer": ("cell", [c["observer"] for c in cells]),
              "loiter_radius": ("cell", [c["sc"].loiter_radius for c in cells], {"units": "m"}),
              "horizon": ("cell", [c["sc"].run.horizon for c in cells], {"units": "s"})}
    return xr.Dataset(data, coords=coords)
