"""The comparison on the 6-DOF aircraft: range-only laws on JSBSim's J3Cub, side by side with the
same cases on the Dubins model.

The suite is a file of ``loiter compare``'s schema (:mod:`loiter.analysis.compare`) whose
``[base.vehicle]`` is a JSBSim airframe; the shipped one is ``suites/compare-6dof.toml``
(:func:`default_suite_path`). Every cell, one ``(scenario, law, observer)`` triple, is flown from
the suite's seeded starts twice: on the aircraft (:func:`loiter.aircraft.flight.fly`: the online
:class:`loiter.Controller`, loiter's inner loop, JSBSim's turbulence) and on the Dubins model (the
same scenario without the airframe and without turbulence, on the batch engine). The range noise of
run ``i`` is the same draw on both models (the sensor model is keyed by the seed, the run and the
sample), so the two columns differ by the airframe and the turbulence only.

* :func:`compare_6dof` flies the suite — the flights in a process pool, each finished flight
  written to ``out_dir/parts/`` when an ``out_dir`` is given, so that a rerun into the same folder
  resumes — and returns an :class:`xarray.Dataset` (documented there);
* :func:`render_markdown` turns it into the tables of docs/compare.md, :func:`figure` into its
  figure; :func:`write_outputs` writes ``compare-6dof.{nc,csv,md,png}``.

Definitions per run (physical units; both models alike): ``status`` and ``settle_time`` at the
suite's tolerance and ``steady_mean_error`` / ``steady_max_error`` (``|range - R|`` over the last
``run.steady_revolutions`` revolutions) are the flight's own metrics (:mod:`loiter.metrics`);
``capture_time`` is the same band check at ``capture_tolerance`` on the recording (every
``run.dt * run.stride``); ``u_rms_ratio`` the RMS command over the loiter rate, ``saturated`` the
fraction of the recording at the turn limit, ``sign_changes_per_min`` those of the command (at
the recorded samples). On the aircraft only: the RMS bank error (roll minus
the bank commanded) and the largest altitude and airspeed deviations over the steady window. Per
cell and model the summaries are those of the Dubins suite: ``failed`` (not converged, including
runs that did not fly to the end), settle-time median over all runs (``inf`` when more than half
fail), median steady errors over the runs that flew to the end, the worst run's steady maximum.

``python -m loiter.aircraft.compare --bias`` prints :func:`turn_rate_bias` (why the fast law
keeps a small error on the aircraft in calm air).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import xarray as xr

from .. import __version__, engine
from .._config import read_toml
from ..errors import ConfigError
from ..scenario import Scenario, scenario_from_dict

__all__ = ["MANIFEST", "MODELS", "compare_6dof", "default_suite_path", "figure", "render_markdown",
           "turn_rate_bias", "write_outputs"]

#: the two models every cell is flown on, in the dataset's ``model`` order
MODELS = ("dubins", "jsbsim")
#: the file :func:`compare_6dof` keeps in its ``out_dir``: a folder holding it is resumed
MANIFEST = "compare-6dof.json"
#: recorded track of the first run, every this many seconds (for the figure)
TRACK_EVERY = 1.0

_RUN_FIELDS = ("status", "settle_time", "capture_time", "steady_mean_error", "steady_max_error",
               "final_radius_error", "u_rms_ratio", "saturated_fraction", "sign_changes_per_min")
_AIRCRAFT_FIELDS = ("roll_error_rms", "altitude_error_max", "airspeed_error_max")
SUMMARY_FIELDS = ("failed", "flown", "settle_time_median", "capture_failed", "capture_time_median",
                  "steady_mean_error", "steady_max_error", "steady_worst_error", "u_rms_ratio",
                  "saturated_fraction", "sign_changes_per_min")


def default_suite_path() -> Path:
    """The shipped 6-DOF suite, ``suites/compare-6dof.toml``."""
    from ..shipped import suite_path

    return suite_path("compare-6dof")


# --- the cells ------------------------------------------------------------------------------------

def _merge(a: dict, b: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in a.items()}
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def dubins_twin(sc: Scenario) -> Scenario:
    """The same scenario on the Dubins model: no airframe, no turbulence (which that model lacks)."""
    data = sc.to_dict()
    data["vehicle"] = {k: v for k, v in data["vehicle"].items() if k not in ("model", "aircraft", "altitude")}
    data["wind"] = {k: v for k, v in data["wind"].items() if k not in ("turbulence", "turbulence_model")}
    return scenario_from_dict(data)


def _starts(seed: int, name: str, lo: float, hi: float, n: int, radius: float):
    """``n`` starts [m] uniform in area over the annulus ``[lo, hi]`` R, bearing uniform, from a stream
    keyed by the suite's seed and the start set's name (the first starts do not depend on ``n``)."""
    import zlib

    u = np.random.default_rng([seed, zlib.crc32(name.encode())]).random((n, 2))
    r = radius * np.sqrt(lo * lo + u[:, 0] * (hi * hi - lo * lo))
    b = 2.0 * np.pi * u[:, 1]
    return [[float(x), float(y)] for x, y in zip(r * np.cos(b), r * np.sin(b))]


def _cells(path: Path, n: int) -> tuple[list[dict], object]:
    """Read the suite and build every cell's scenario (errors name the field)."""
    from ..analysis.compare import load_suite

    suite = load_suite(path)
    model = suite.base.get("vehicle", {}).get("model", "dubins")
    if model != "jsbsim":
        raise ConfigError(f"base.vehicle.model: the 6-DOF comparison needs a suite with [base.vehicle] model = "
                          f"'jsbsim' (got {model!r}); the shipped one is {default_suite_path()}")
    cells = []
    for i, s in enumerate(suite.scenarios):
        for key in ("target_speed", "wind_speed"):
            if getattr(s, key) > 0:
                raise ConfigError(f"scenarios.{i}.{key}: the 6-DOF comparison flies one wind and one target per "
                                  "scenario; give them as sections (wind.velocity, [target])")
        data = _merge(suite.base, s.sections)
        data.setdefault("run", {})["tolerance"] = suite.tolerance
        data["run"]["seed"] = suite.seed
        radius = suite.radius if s.radius is None else s.radius
        lo, hi = suite.starts[s.starts].range
        data["initial"] = {"position": _starts(suite.seed, s.starts, lo, hi, n, radius), "heading": [0.0] * n}
        for law, ob in suite.pairs():
            entry = suite.laws[law]
            cell = dict(data, name=f"{s.name}-{law}-{ob}", description=s.description,
                        guidance={"law": entry.law or law, **entry.params, "radius": radius},
                        observer=suite.observers[ob])
            try:
                sc = scenario_from_dict(cell)
            except ConfigError as exc:
                raise ConfigError(f"scenarios.{i} ({s.name}) with laws.{law} and observers.{ob}: {exc}") from None
            cells.append({"scenario": s.name, "law": law, "observer": ob, "sc": sc})
    return cells, suite


# --- one job --------------------------------------------------------------------------------------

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


# --- the comparison -------------------------------------------------------------------------------

def compare_6dof(suite_path: str | Path | None = None, *, quick: bool = False, workers: int = 2,
                 out_dir: str | Path | None = None, progress: bool = False) -> xr.Dataset:
    """Fly every cell of a 6-DOF suite on the aircraft and on the Dubins model.

    Parameters
    ----------
    suite_path : path, optional
        A suite file with ``[base.vehicle] model = "jsbsim"`` (default :func:`default_suite_path`).
    quick : bool
        Fly ``[modes.quick]`` (the first starts of the full mode) instead of ``[modes.full]``.
    workers : int
        Processes of the pool (1: in this process).
    out_dir : path, optional
        Where finished flights are kept (``parts/``, with :data:`MANIFEST`): a rerun into the same
        folder flies only what is missing; a folder holding another suite's or mode's parts is
        refused.
    progress : bool
        A progress bar over the flights (on stderr).

    Returns
    -------
    xarray.Dataset
        Dimensions ``cell`` (coordinates ``scenario``, ``law``, ``observer``, ``loiter_radius``,
        ``horizon``), ``model`` (:data:`MODELS`), ``run`` and ``track_time``. Per run ``(cell,
        model, run)``: the fields of the module doc; on the aircraft only ``(cell, run)``:
        ``aircraft_roll_error_rms`` [deg], ``aircraft_altitude_error_max`` [m],
        ``aircraft_airspeed_error_max`` [m/s]; per cell and model ``summary_<field>``
        (:data:`SUMMARY_FIELDS`); ``error_ratio`` (cell): the aircraft's median steady error over
        the Dubins model's; ``track_x`` / ``track_y`` (cell, model, track_time): the first run's
        flight. The suite's text, the mode, the tolerances and the package version are attributes.
    """
    if not (isinstance(workers, int) and 1 <= workers <= 256):
        raise ConfigError(f"workers: must be an integer in [1, 256] (got {workers!r})")
    t0 = time.perf_counter()
    path = default_suite_path() if suite_path is None else Path(suite_path)
    _, text = read_toml(path, "suite file")
    from ..analysis.compare import load_suite

    mode = "quick" if quick else "full"
    n = load_suite(path).modes[mode].starts
    cells, suite = _cells(path, n)
    jobs = []
    for k, c in enumerate(cells):
        data = c["sc"].to_dict()
        jobs.append(("dubins", k, None, data, suite.capture_tolerance))
        jobs += [("jsbsim", k, i, data, suite.capture_tolerance) for i in range(n)]
    results = _run_jobs(jobs, text, mode, out_dir, workers, progress)
    ds = _assemble(cells, suite, results, n)
    ds.attrs.update({"title": f"loiter compare, 6-DOF: suite {suite.name!r} ({mode} mode)", "suite_name": suite.name,
                     "suite_description": suite.description, "suite_path": str(path), "suite_toml": text,
                     "mode": mode, "starts_per_cell": n, "tolerance": suite.tolerance,
                     "capture_tolerance": suite.capture_tolerance, "seed": suite.seed,
                     "aircraft": cells[0]["sc"].vehicle.aircraft,
                     "scenario_descriptions": "\n".join(f"{s.name}: {s.description}" for s in suite.scenarios),
                     "loiter_version": __version__, "runtime_s": time.perf_counter() - t0})
    return ds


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


def _quantile_inf(values: np.ndarray, q: float) -> float:
    s = np.sort(values)
    if s.size == 0:
        return math.nan
    pos = q * (s.size - 1)
    lo, hi = math.floor(pos), math.ceil(pos)
    if not (math.isfinite(s[lo]) and math.isfinite(s[hi])):
        return math.inf
    return float(s[lo] + (pos - lo) * (s[hi] - s[lo]))


def _summary(runs: dict[str, np.ndarray]) -> dict[str, float]:
    st = runs["status"]
    ok = st == engine.CONVERGED
    flown = (st == engine.CONVERGED) | (st == engine.NOT_CONVERGED)
    cap = np.isfinite(runs["capture_time"])

    def over(name, fn):
        v = runs[name][flown]
        v = v[np.isfinite(v)]
        return float(fn(v)) if v.size else math.nan

    return {"failed": float(1 - ok.mean()), "flown": float(flown.mean()),
            "settle_time_median": _quantile_inf(np.where(ok, runs["settle_time"], np.inf), 0.5),
            "capture_failed": float(1 - cap.mean()),
            "capture_time_median": _quantile_inf(np.where(cap, runs["capture_time"], np.inf), 0.5),
            "steady_mean_error": over("steady_mean_error", np.median),
            "steady_max_error": over("steady_max_error", np.median),
            "steady_worst_error": over("steady_max_error", np.max),
            "u_rms_ratio": over("u_rms_ratio", np.mean), "saturated_fraction": over("saturated_fraction", np.mean),
            "sign_changes_per_min": over("sign_changes_per_min", np.mean)}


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


# --- rendering ------------------------------------------------------------------------------------

def _fmt(x: float, kind: str = "m") -> str:
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "—"
    if kind == "frac":
        return f"{x:.2f}"
    if kind == "s":
        return f"{x:.0f}"
    return f"{x:.2f}" if x < 10 else (f"{x:.1f}" if x < 100 else f"{x:.0f}")


def render_markdown(ds: xr.Dataset) -> str:
    """The comparison as Markdown: one table per scenario, a row per law and observer, the Dubins
    model and the aircraft side by side."""
    tol = f"{ds.attrs['tolerance'] * 100:g} %"
    cap = f"{ds.attrs['capture_tolerance'] * 100:g} %"
    ac = ds.attrs.get("aircraft", "aircraft")
    desc = dict(line.split(": ", 1) for line in ds.attrs.get("scenario_descriptions", "").splitlines() if ": " in line)
    lines = [(f"Suite `{ds.attrs['suite_name']}`, {ds.attrs['mode']} mode: {ds.sizes['run']} starts per cell on "
              f"each model, tolerance {tol} of R (capture {cap}), loiter {ds.attrs['loiter_version']}."), "",
             (f"fail: fraction of runs that do not hold {tol} of R to the end (capture: {cap}); t50: median time "
             "from which they do (— : more than half never do); err: |range - R| over the last revolutions, "
             "mean and max, median over the runs (worst: the worst run's max); ratio: "
             f"{ac} mean err / Dubins mean err; sign ch./min: sign changes of the turn command per minute; "
             "bank: RMS of the roll minus the bank commanded, "
             "alt: largest altitude deviation, over the same window."), ""]
    head = (f"| law | observer | Dubins fail {tol} | Dubins t50 [s] | Dubins err mean / max [m] | {ac} fail {tol} "
            f"| {ac} fail {cap} | {ac} t50 [s] | {ac} err mean / max [m] | {ac} worst [m] | ratio "
            f"| sign ch./min Dubins / {ac} | bank [deg] | alt [m] |")
    rule = "|:---|:---|" + "---:|" * 12
    scen = ds.scenario.values
    for name in dict.fromkeys(scen):
        idx = np.flatnonzero(scen == name)
        R, H = float(ds.loiter_radius.values[idx[0]]), float(ds.horizon.values[idx[0]])
        lines += [f"### {name}", "", f"{desc.get(name, '')} R = {R:g} m, horizon {H:g} s.".strip(), "", head, rule]
        for k in idx:
            s = {f: ds[f"summary_{f}"].values[k] for f in SUMMARY_FIELDS}
            d, j = 0, 1
            fail_d, fail_j = (_fmt(s["failed"][m], "frac") + ("" if s["flown"][m] == 1 else f" (†{1 - s['flown'][m]:.2f})")
                              for m in (d, j))
            row = [str(ds.law.values[k]), str(ds.observer.values[k]),
                   fail_d, _fmt(s["settle_time_median"][d], "s"),
                   f"{_fmt(s['steady_mean_error'][d])} / {_fmt(s['steady_max_error'][d])}",
                   fail_j, _fmt(s["capture_failed"][j], "frac"), _fmt(s["settle_time_median"][j], "s"),
                   f"{_fmt(s['steady_mean_error'][j])} / {_fmt(s['steady_max_error'][j])}",
                   _fmt(s["steady_worst_error"][j]), f"{float(ds.error_ratio.values[k]):.2f}",
                   f"{_fmt(s['sign_changes_per_min'][d])} / {_fmt(s['sign_changes_per_min'][j])}",
                   f"{np.nanmedian(ds.aircraft_roll_error_rms.values[k]):.1f}",
                   f"{np.nanmax(ds.aircraft_altitude_error_max.values[k]):.1f}"]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    lines.append("(†x): a fraction x of the runs did not fly to the end: diverged, non-finite, lost its altitude "
                 "(the aircraft) or left RK4's stability region even at dt/16 (the Dubins model's step check); "
                 "counted in fail, left out of the errors.")
    return "\n".join(lines)


def figure(ds: xr.Dataset, path: str | Path, *, track_cell: int | None = None) -> Path:
    """One panel per scenario: the median steady error of every law and observer on both models
    (log scale); the last panel: the first run of ``track_cell`` (default: the fast law behind the
    paper's observer in the first scenario) on both models."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scen = list(dict.fromkeys(ds.scenario.values))
    fig, axes = plt.subplots(1, len(scen) + 1, figsize=(6.2 * len(scen) + 5.5, 5.6),
                             gridspec_kw={"width_ratios": [1.6] * len(scen) + [1.0]})
    ac = ds.attrs.get("aircraft", "aircraft")
    for ax, name in zip(axes, scen):
        idx = np.flatnonzero(ds.scenario.values == name)
        x = np.arange(idx.size)
        for m, (model, label) in enumerate((("dubins", "Dubins model"), ("jsbsim", f"6-DOF {ac}"))):
            vals = ds.summary_steady_mean_error.sel(model=model).values[idx]
            ax.bar(x + (m - 0.5) * 0.4, np.maximum(vals, 1e-3), 0.4, label=label, color=f"C{m}",
                   alpha=0.6 if model == "dubins" else 1.0, hatch="//" if model == "dubins" else None)
            bad = ds.summary_failed.sel(model=model).values[idx] > 0.5
            for xi, v, b in zip(x, vals, bad):
                if not b and np.isfinite(v):
                    ax.text(xi + (m - 0.5) * 0.4, max(v, 1e-3) * 1.15, "✓", ha="center", fontsize=8, color=f"C{m}")
        ax.set_yscale("log")
        top = np.nanmax(ds.summary_steady_mean_error.values[idx])
        ax.set_ylim(0.05, 4 * top if np.isfinite(top) and top > 0.05 else 10.0)
        ax.set_xticks(x, [f"{ds.law.values[k]}\n{ds.observer.values[k]}" for k in idx], rotation=90, fontsize=7)
        ax.set_ylabel("steady |range - R| [m], median over the runs")
        ax.set_title(f"{name}  (✓: half the runs or more hold {ds.attrs['tolerance'] * 100:g} % of R)", fontsize=10)
        ax.legend(fontsize=8)
    if track_cell is None:
        hit = np.flatnonzero((ds.law.values == "fast") & (ds.observer.values == "luenberger")
                             & (ds.scenario.values == scen[0]))
        track_cell = int(hit[0]) if hit.size else 0
    ax = axes[-1]
    R = float(ds.loiter_radius.values[track_cell])
    for m, (model, style, label) in enumerate((("dubins", "--", "Dubins model"), ("jsbsim", "-", f"6-DOF {ac}"))):
        ax.plot(ds.track_x.values[track_cell, m], ds.track_y.values[track_cell, m], style, lw=1, label=label)
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(R * np.cos(t), R * np.sin(t), "k:", lw=1, label=f"loiter circle (R = {R:g} m)")
    ax.plot([0], [0], "rx")
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{ds.law.values[track_cell]} + {ds.observer.values[track_cell]}, "
                 f"{ds.scenario.values[track_cell]}: first start", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def to_dataframe(ds: xr.Dataset):
    """The summary as a :class:`pandas.DataFrame`, one row per cell and model (the CSV's content)."""
    import pandas as pd

    rows = []
    for k in range(ds.sizes["cell"]):
        for model in MODELS:
            row = {"scenario": str(ds.scenario.values[k]), "law": str(ds.law.values[k]),
                   "observer": str(ds.observer.values[k]), "model": model, "runs": ds.sizes["run"]}
            row.update({f: float(ds[f"summary_{f}"].sel(model=model).values[k]) for f in SUMMARY_FIELDS})
            row["error_ratio"] = float(ds.error_ratio.values[k])
            rows.append(row)
    return pd.DataFrame(rows)


def write_outputs(ds: xr.Dataset, out_dir: str | Path) -> list[Path]:
    """Write ``compare-6dof.nc``, ``.csv``, ``.md`` and ``.png`` to ``out_dir`` (each atomically but
    the figure)."""
    from .._io import atomic_write
    from ..results import write_netcdf

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    nc = write_netcdf(ds, out / "compare-6dof.nc")
    csv = out / "compare-6dof.csv"
    table = to_dataframe(ds)
    atomic_write(csv, lambda tmp: table.to_csv(tmp, index=False, float_format="%.6g"))
    md = atomic_write(out / "compare-6dof.md", render_markdown(ds))
    return [nc, csv, md, figure(ds, out / "compare-6dof.png")]


# --- the calm-air bias of the fast law ------------------------------------------------------------

def turn_rate_bias(window: float = 100.0) -> dict:
    """Why the fast law holds a small steady error on the aircraft in calm air: the first start of
    the shipped suite's calm scenario (fast law, the paper's observer at α = 3) with a noise-free
    sensor; over the last ``window`` s, the mean commanded and flown turn rates (loiter rates), the
    mean signed radius error [m], the relative error of the observer's ρ² and the largest altitude,
    airspeed and bank deviations."""
    from ..simulate import simulate

    cells, _ = _cells(default_suite_path(), 1)
    sc = next(c["sc"] for c in cells if c["scenario"] == "calm" and c["law"] == "fast" and c["observer"] == "luenberger")
    sc = sc.replace(**{"sensor.noise_std": 0.0})
    ds = simulate(sc)
    late = ds.time.values > ds.time.values[-1] - window
    z, zh = ds.z.values[0, late], ds.zhat.values[0, late]
    return {"commanded": float(ds.u.values[0, late].mean()), "flown": float(ds.w.values[0, late].mean()),
            "radius_error_m": float(ds.circle_dist.values[0, late].mean()), "radius_m": sc.loiter_radius,
            "rho2_relative_error": float(np.abs(zh[:, 0] / z[:, 0] - 1).max()),
            "altitude_error_m": float(np.abs(ds["altitude"].values[0, late] - sc.vehicle.flight_altitude).max()),
            "airspeed_error_m_s": float(np.abs(ds["airspeed"].values[0, late] - sc.vehicle.speed).max()),
            "bank_error_deg": float(np.degrees(np.abs(ds["roll"].values[0, late] - ds["bank_cmd"].values[0, late]).max()))}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m loiter.aircraft.compare", description=__doc__.splitlines()[0])
    ap.add_argument("--bias", action="store_true", help="print the calm-air turn-rate bias of the fast law (JSON)")
    args = ap.parse_args(argv)
    if args.bias:
        print(json.dumps(turn_rate_bias(), indent=2))
    else:
        ap.error("the comparison itself is `loiter compare --vehicle jsbsim --out DIR`; here only --bias")


if __name__ == "__main__":
    main()
