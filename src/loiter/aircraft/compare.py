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

The parts, one idea each: :mod:`.compare_cells` (the suite and its cells, the Dubins twin),
:mod:`.compare_runs` (one flight job, its run records, the pool and the resume),
:mod:`.compare_dataset` (the summaries and the dataset), :mod:`.compare_tables` (tables, figure,
files); this module puts them together and re-exports their public names.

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
keeps a small error on the aircraft in calm air); ``--moving-target`` prints
:func:`moving_target_wind` (the moving-target observer in turbulence, steady wind and calm air).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import xarray as xr

from .. import __version__
from .._config import read_toml
from ..errors import ConfigError
from .compare_cells import MODELS, _cells, default_suite_path, dubins_twin
from .compare_dataset import SUMMARY_FIELDS, _assemble
from .compare_runs import MANIFEST, TRACK_EVERY, _run_jobs
from .compare_tables import figure, render_markdown, to_dataframe, write_outputs

__all__ = ["MANIFEST", "MODELS", "SUMMARY_FIELDS", "TRACK_EVERY", "compare_6dof", "default_suite_path",
           "dubins_twin", "figure", "moving_target_wind", "render_markdown", "to_dataframe", "turn_rate_bias",
           "write_outputs"]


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


# --- the moving-target observer in the wind: the wind against the turbulence ---------------------

#: the conditions :func:`moving_target_wind` flies: (name, scenario changes)
WIND_CASES = (("wind-turbulence", {}), ("steady-wind", {"wind.turbulence": "none"}),
              ("calm", {"wind.turbulence": "none", "wind.velocity": [0.0, 0.0]}))


def moving_target_wind(starts: int = 2, workers: int = 2) -> dict:
    """What the moving-target observer does with the wind on the aircraft: the first ``starts``
    starts of the shipped suite's wind-turbulence cell of the fast law behind it, flown as in the
    suite (5 m/s wind, light turbulence), in the same steady wind without turbulence, and in calm
    air, on the aircraft and on the Dubins model; and the same three on the aircraft behind the
    paper's observer (α = 3). Returns, per observer, condition and model, the per-run steady mean
    errors [m] and, on the aircraft, the largest airspeed deviation [m/s] over the steady window
    (the gusts' size)."""
    from .compare_runs import _job

    cells, suite = _cells(default_suite_path(), starts)
    pick = {c["observer"]: c["sc"] for c in cells
            if c["scenario"] == "wind-turbulence" and c["law"] == "fast" and c["observer"] in ("moving_target", "luenberger")}
    jobs, names = [], []
    for ob, base in pick.items():
        for name, change in WIND_CASES:
            data = base.replace(**change).to_dict()
            models = ("dubins", "jsbsim") if ob == "moving_target" else ("jsbsim",)
            for model in models:
                for i in ([None] if model == "dubins" else range(starts)):
                    jobs.append((model, 0, i, data, suite.capture_tolerance))
                    names.append((ob, name, model))
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            done = list(pool.map(_job, jobs))
    else:
        done = [_job(j) for j in jobs]
    out: dict = {}
    for (ob, name, model), (_, recs) in zip(names, done, strict=True):
        row = out.setdefault(ob, {}).setdefault(name, {}).setdefault(model, {"steady_mean_error_m": []})
        row["steady_mean_error_m"] += [r["steady_mean_error"] for r in recs]
        if model == "jsbsim":
            row.setdefault("airspeed_error_max_m_s", []).extend(r["airspeed_error_max"] for r in recs)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m loiter.aircraft.compare", description=__doc__.splitlines()[0])
    ap.add_argument("--bias", action="store_true", help="print the calm-air turn-rate bias of the fast law (JSON)")
    ap.add_argument("--moving-target", action="store_true",
                    help="print the moving-target observer's errors in turbulence, steady wind and calm air (JSON)")
    args = ap.parse_args(argv)
    if args.bias:
        print(json.dumps(turn_rate_bias(), indent=2))
    elif args.moving_target:
        print(json.dumps(moving_target_wind(), indent=2))
    else:
        ap.error("the comparison itself is `loiter compare --vehicle jsbsim --out DIR`; here only --bias "
                 "or --moving-target")


if __name__ == "__main__":
    main()
