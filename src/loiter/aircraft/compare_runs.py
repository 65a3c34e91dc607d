"""Running the 6-DOF comparison's flights: one job, its per-run records, and the pool that runs
the jobs and keeps each finished one, so that a rerun resumes (part of
:mod:`loiter.aircraft.compare`; the records' definitions are in its module doc).
"""

from __future__ import annotations

import hashlib
import json
import math
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import xarray as xr

from .. import __version__, engine
from ..errors import ConfigError
from ..scenario import Scenario, scenario_from_dict
from .compare_cells import dubins_twin

#: the file :func:`compare_6dof` keeps in its ``out_dir``: a folder holding it is resumed
MANIFEST = "compare-6dof.json"
#: recorded track of the first run, every this many seconds (for the figure)
TRACK_EVERY = 1.0

_RUN_FIELDS = ("status", "settle_time", "capture_time", "steady_mean_error", "steady_max_error",
               "final_radius_error", "u_rms_ratio", "saturated_fraction", "sign_changes_per_min")
_AIRCRAFT_FIELDS = ("roll_error_rms", "altitude_error_max", "airspeed_error_max")


def _records(ds: xr.Dataset, sc: Scenario, capture_tol: float, aircraft: bool) -> list[dict]:
    """The per-run record of every run of a flight dataset (module doc)."""
    R, v = sc.loiter_radius, sc.vehicle.speed
    t = ds.time.values
    umax = sc.vehicle.max_turn_rate / (v / R)
    sigma = 1.0 if ds.attrs["direction"] == "ccw" else -1.0
    hold = 2 * math.pi * R / v
    win = t >= max(t[-1] - sc.run.steady_revolutions * hold, 0.0)
    every = max(1, round(TRACK_EVERY / (t[1] - t[0])))
    out = []
    for i in range(ds.sizes["run"]):
        d = ds.isel(run=i)
        cd, yt, u = d.circle_dist.values, d.yt.values, d.u.values
        ok = np.isfinite(cd)
        last = int(np.flatnonzero(ok)[-1]) if ok.any() else 0
        status = int(d.status.values)
        on = (np.abs(cd[: last + 1]) <= capture_tol * R) & (sigma * yt[: last + 1] < 0)
        outside = np.flatnonzero(~on)
        last_out = float(t[outside[-1]]) if outside.size else 0.0
        flown = status in (engine.CONVERGED, engine.NOT_CONVERGED)
        captured = flown and t[last] - last_out >= hold
        uu = u[: last + 1]
        rec = {"status": status, "settle_time": float(d.settle_time.values),
               "capture_time": last_out if captured else math.nan,
               "steady_mean_error": float(d.steady_mean_abs_radius_error.values),
               "steady_max_error": float(d.steady_max_abs_radius_error.values),
               "final_radius_error": float(d.final_radius_error.values),
               "u_rms_ratio": float(np.sqrt(np.mean(uu**2))),
               "saturated_fraction": float(np.mean(np.abs(uu) >= umax * (1 - 1e-12))),
               "sign_changes_per_min": float(np.count_nonzero(np.diff(np.sign(uu[np.abs(uu) > 1e-12])))
                                             / (max(t[last], t[1]) / 60.0))}
        if aircraft:
            w = win & ok
            rec["roll_error_rms"] = float(np.degrees(np.sqrt(np.mean((d["roll"].values[w] - d["bank_cmd"].values[w]) ** 2))))
            rec["altitude_error_max"] = float(np.abs(d["altitude"].values[w] - sc.vehicle.flight_altitude).max())
            rec["airspeed_error_max"] = float(np.abs(d["airspeed"].values[w] - v).max())
        if i == 0:
            rec["track_x"] = [float(x) for x in d.x.values[::every]]
            rec["track_y"] = [float(y) for y in d.y.values[::every]]
        out.append(rec)
    return out


def _job(args) -> tuple[str, list[dict]]:
    """One job: ``("dubins", k, None)`` flies cell ``k``'s every start on the Dubins model,
    ``("jsbsim", k, i)`` start ``i`` on the aircraft. Returns the job's key and its run records."""
    model, k, i, data, capture_tol = args
    from ..simulate import simulate
    from .flight import flights_dataset, fly

    sc = scenario_from_dict(data)
    if model == "dubins":
        return _key(model, k, i), _records(simulate(dubins_twin(sc)), sc, capture_tol, False)
    pos, head = sc.initial.arrays()
    one = sc.replace(**{"initial.position": [[float(pos[i][0]), float(pos[i][1])]],
                        "initial.heading": [f"{float(head[i])} rad"]})
    ds = flights_dataset(one, [fly(sc, i)])
    rec = _records(ds, sc, capture_tol, True)[0]
    if i != 0:
        rec.pop("track_x"), rec.pop("track_y")
    return _key(model, k, i), [rec]


def _key(model: str, k: int, i: int | None) -> str:
    return f"c{k:03d}-{model}" + ("" if i is None else f"-r{i:03d}")



def _run_jobs(jobs, text: str, mode: str, out_dir, workers: int, progress: bool) -> dict[str, list[dict]]:
    from .._io import atomic_write

    results: dict[str, list[dict]] = {}
    parts = None
    if out_dir is not None:
        out = Path(out_dir)
        parts = out / "parts"
        stamp = {"suite_sha256": hashlib.sha256(text.encode()).hexdigest(), "mode": mode,
                 "loiter_version": __version__}
        man = out / MANIFEST
        if man.is_file():
            old = json.loads(man.read_text())
            if old != stamp:
                what = "mode" if old.get("mode") != mode and old.get("suite_sha256") == stamp["suite_sha256"] else \
                    "suite file" if old.get("suite_sha256") != stamp["suite_sha256"] else "loiter version"
                raise ConfigError(f"--out {str(out)!r}: holds a 6-DOF comparison of another {what} ({MANIFEST}); "
                                  "choose a new folder")
        parts.mkdir(parents=True, exist_ok=True)
        atomic_write(man, json.dumps(stamp, indent=1))
        for f in parts.glob("*.json"):
            results[f.stem] = json.loads(f.read_text())
    todo = [j for j in jobs if _key(j[0], j[1], j[2]) not in results]
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="compare 6-DOF", unit="flight", leave=False)

    def done(key, recs):
        results[key] = recs
        if parts is not None:
            atomic_write(parts / f"{key}.json", json.dumps(recs))
        if bar is not None:
            bar.update()

    # the aircraft's flights first: they are the long ones
    todo.sort(key=lambda j: j[0] != "jsbsim")
    try:
        if workers == 1 or len(todo) <= 1:
            for j in todo:
                done(*_job(j))
        else:
            # spawned, not forked: the parent may already run numba's OpenMP threads (forking then aborts)
            with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=get_context("spawn")) as pool:
                futures = [pool.submit(_job, j) for j in todo]
                for f in as_completed(futures):
                    done(*f.result())
    finally:
        if bar is not None:
            bar.close()
    return results
