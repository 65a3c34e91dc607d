"""Simulation results as a labelled dataset (xarray), written to netCDF atomically.

Dimensions: ``run`` (one per initial condition) and ``time``. World positions are in metres;
reduced-frame quantities are normalised by the loiter radius ``R`` (as in the paper's figures) and
say so in their ``units`` attribute. Per-run outcomes: ``status`` (CF flag values, see
:data:`loiter.engine.layout.STATUS`) and the metrics of :data:`loiter.engine.layout.MET_FIELDS`. Provenance in the
global attributes: package version, the full scenario (TOML), seed, integrator.
"""

from __future__ import annotations

import importlib.util
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import xarray as xr

from .engine import layout
from ._version import version
from ._io import atomic_write
from .metrics import reduced_from_recording


class _DaskArrayCheck(type):
    """``isinstance(x, _DaskArray)``: whether ``x`` is a dask array, answered without importing
    dask.array: no dask array can exist before that module is imported, so until then the answer
    is no; afterwards it is dask's own class that answers."""

    def __instancecheck__(cls, obj):
        mod = sys.modules.get("dask.array")
        return mod is not None and isinstance(obj, mod.Array)

    def __subclasscheck__(cls, sub):
        mod = sys.modules.get("dask.array")
        return mod is not None and issubclass(sub, mod.Array)


class _DaskArray(metaclass=_DaskArrayCheck):
    pass


def _defer_dask_array_import() -> None:
    """Let xarray wrap numpy arrays without importing dask.array.

    xarray asks of every array it wraps (building a dataset, indexing it, encoding it for netCDF)
    whether it is a dask array, and its answer imports dask.array first: 0.4 s of CPU, a sixth of
    a warm ``loiter simulate`` (``benchmarks/startup.py``). Its answer is cached per module name in
    ``xarray.namedarray.pycompat``; this puts there, before xarray's first question, an entry that
    answers with :class:`_DaskArray` (exact, see there) and imports dask (the package, not its
    array module) only if asked for its version. Nothing changes once dask.array is imported (a
    sweep on a Dask cluster), nor when xarray has no such cache (another version: its own
    answer then, dask.array imported as before)."""
    try:
        from xarray.namedarray import pycompat
    except ImportError:  # pragma: no cover - another layout of xarray: its own answer
        return
    cache = getattr(pycompat, "_cached_duck_array_modules", None)
    base = getattr(pycompat, "DuckArrayModule", None)
    if (not isinstance(cache, dict) or base is None or "dask" in cache or "dask.array" in sys.modules
            or importlib.util.find_spec("dask") is None):
        return

    class _LazyDask(base):
        def __init__(self):  # nothing imported here (the base class imports the module)
            pass

        module = property(lambda self: importlib.import_module("dask"))
        version = property(lambda self: pycompat.Version(self.module.__version__))
        type = (_DaskArray,)
        available = True

    cache["dask"] = _LazyDask()


def _defer_dask_import() -> None:
    """Let xarray wrap and index numpy arrays without importing dask at all.

    Besides its cached dask.array check (above), xarray asks of every array it wraps whether it is
    a dask collection (``xarray.namedarray.utils.is_dask_collection``), and its answer imports the
    ``dask`` package first (0.25 s of CPU: dask's own imports, jinja2 and yaml among them). By
    dask's definition of a collection (an object with a callable ``__dask_graph__`` that is not a
    class; ``dask.base.is_dask_collection``, whose first test this is) the answer for anything else
    is no whatever dask would say, so only such objects are passed on to xarray's own check."""
    try:
        from xarray.namedarray import utils
    except ImportError:  # pragma: no cover - another layout of xarray: its own answer
        return
    ask = getattr(utils, "is_dask_collection", None)
    if ask is None or getattr(ask, "_loiter_deferred", False):
        return

    def is_dask_collection(x) -> bool:
        if isinstance(x, type) or not callable(getattr(x, "__dask_graph__", None)):
            return False
        return ask(x)

    is_dask_collection._loiter_deferred = True
    is_dask_collection.__doc__ = ask.__doc__
    utils.is_dask_collection = is_dask_collection


_defer_dask_array_import()
_defer_dask_import()


@contextmanager
def _as_if_without_dask():
    """While the block runs, ``import dask`` (and ``distributed``) fails, as if dask were not
    installed — when dask is not imported yet, so that no dask array can be in a dataset.

    xarray's netCDF writer asks dask which scheduler is active (whether to close the file between
    chunked writes, which lock to take) even for a dataset of numpy arrays, and dask's answer
    imports ``distributed`` to look for a client: 0.5 s of CPU, more than the write. Without dask
    xarray writes such a dataset the same way (the same bytes; ``tests/test_startup_imports.py``).
    An ``import dask`` in another thread during the block fails too, and a module imported for the
    first time in the block would find no dask: :func:`write_netcdf` imports the engine's library
    before it (xarray looks for dask inside its functions only)."""
    if "dask" in sys.modules:
        yield
        return
    blocked = [name for name in ("dask", "distributed") if name not in sys.modules]
    for name in blocked:
        sys.modules[name] = None  # the import system's "not available" (ModuleNotFoundError)
    try:
        yield
    finally:
        for name in blocked:
            if name in sys.modules and sys.modules[name] is None:
                del sys.modules[name]


_MET_UNITS = {"settle_time": ("s", "time"), "final_radius_error": ("m", "length"),
              "final_reduced_distance": ("R", None), "final_err_norm": ("1", None),
              "max_abs_u": ("1", None), "sign_changes": ("1", None), "saturated_time": ("s", "time"),
              "effort": ("1", None), "dropped": ("1", None), "outliers": ("1", None),
              "steady_mean_abs_radius_error": ("m", "length"),
              "steady_max_abs_radius_error": ("m", "length"), "t_end": ("s", "time"),
              "max_stiffness_dt": ("1", None), "dt_used": ("s", "time"),
              "final_target_vx_est": ("m s-1", "speed"), "final_target_vy_est": ("m s-1", "speed"),
              "final_velocity_information": ("1", None)}
_MET_LONG = {"max_stiffness_dt": "largest |lambda|*dt seen (bound on the loop's local stiffness times the "
                                 f"step; RK4 is flagged step_unstable above {layout.STEP_LIMIT:.4f})",
             "dt_used": "the RK4 step this run was integrated with (run.dt, or a halving of it after a "
                        "step_unstable run was re-run; NaN on the reference path)",
             "final_target_vx_est": "a moving-target observer's estimated target velocity at the end, east "
                                    "(NaN: the observer estimates no target motion)",
             "final_target_vy_est": "the same, north",
             "final_velocity_information": "a moving-target observer's velocity information at the end: "
                                           "lambda_min of the information on the target velocity, the other "
                                           "states marginalised out (normalised; NaN for other observers)"}


def build_dataset(sc, pre, rec, met, status, integrator: str, extra: dict | None = None) -> xr.Dataset:
    """Assemble the dataset of one :func:`loiter.simulate` call (see the module doc). ``extra``:
    optional further ``(run, time)`` variables, ``{name: (values, units, long_name)}`` (a 6-DOF
    flight's roll, pitch, altitude, airspeed)."""
    norm = pre.norm
    f = {name: rec[..., j] for j, name in enumerate(layout.REC_FIELDS)}
    n, n_rec = rec.shape[:2]
    t_n = np.arange(n_rec) * pre.dt * pre.stride
    xt, yt, rho2 = reduced_from_recording(rec)
    zhat = rec[..., 6:9]
    z = np.stack([rho2, xt, yt], axis=-1)
    dims = ("run", "time")
    L = norm.length
    ds = xr.Dataset(
        {
            "x": (dims, f["x"] * L, {"units": "m", "long_name": "drone east position"}),
            "y": (dims, f["y"] * L, {"units": "m", "long_name": "drone north position"}),
            "theta": (dims, f["theta"], {"units": "rad", "long_name": "heading (from east, CCW)"}),
            "target_x": (dims, f["target_x"] * L, {"units": "m", "long_name": "target east position"}),
            "target_y": (dims, f["target_y"] * L, {"units": "m", "long_name": "target north position"}),
            "xt": (dims, xt, {"units": "R", "long_name": "x~: position along the heading (eq. 3)"}),
            "yt": (dims, yt, {"units": "R", "long_name": "y~: position to the left of the heading (eq. 3)"}),
            "z": (dims + ("component",), z, {"units": "R^2, R, R", "long_name": "true embedded state (eq. 7)"}),
            "zhat": (dims + ("component",), zhat, {"units": "R^2, R, R", "long_name": "observer estimate of z"}),
            "err_norm": (dims, np.linalg.norm(zhat - z, axis=-1) if pre.ek != 0 else np.full((n, n_rec), np.nan),
                         {"units": "1", "long_name": "observer error norm |zhat - z| (normalised)"}),
            "u": (dims, f["u"], {"units": "1", "long_name": "commanded turn rate / loiter turn rate",
                                 "scale_rad_per_s": norm.rate}),
            "w": (dims, f["w"], {"units": "1", "long_name": "flown turn rate / loiter turn rate"}),
            "s": (dims, f["s"], {"units": "R^2", "long_name": "squared range given to the observer"}),
            "circle_dist": (dims, (np.sqrt(rho2) - 1.0) * L,
                            {"units": "m", "long_name": "distance to the loiter circle (range - R)"}),
            "reduced_dist": (dims, np.hypot(xt, yt + pre.sigma),
                             {"units": "R", "long_name": "distance to the loiter point in the reduced plane"}),
            "status": (("run",), status.astype(np.int8),
                       {"flag_values": np.array(list(layout.STATUS), np.int8),
                        "flag_meanings": " ".join(layout.STATUS.values())}),
        },
        coords={"run": np.arange(n), "time": ("time", t_n * norm.time, {"units": "s"}),
                "time_norm": ("time", t_n, {"units": "R/v", "long_name": "normalised time"}),
                "component": ["z1", "z2", "z3"]},
    )
    if np.isfinite(f["velocity_information"]).any():  # a moving-target observer: its estimate of the motion
        S = norm.speed
        ds["target_vx_est"] = (dims, f["target_vx_est"] * S, {"units": "m s-1", "long_name":
                                                             "estimated target velocity, east (air-relative in wind)"})
        ds["target_vy_est"] = (dims, f["target_vy_est"] * S, {"units": "m s-1", "long_name":
                                                             "estimated target velocity, north"})
        ds["velocity_information"] = (dims, f["velocity_information"], {
            "units": "1", "long_name": "lambda_min of the observer's information on the target velocity, the "
                                       "other states marginalised out (normalised)"})
    for name, (values, units, long_name) in (extra or {}).items():
        ds[name] = (dims, values, {"units": units, "long_name": long_name})
    for j, name in enumerate(layout.MET_FIELDS):
        if name in layout.CAPTURE_FIELDS:  # a simulation watches one band, run.tolerance's
            continue
        unit, dim = _MET_UNITS[name]
        scale = {"time": norm.time, "length": norm.length, "speed": norm.speed, None: 1.0}[dim]
        ds[name] = ("run", met[:, j] * scale, {"units": unit, **({"long_name": _MET_LONG[name]}
                                                                 if name in _MET_LONG else {})})
    ds.attrs.update({
        "title": f"loiter simulation: {sc.name}",
        "loiter_version": version(),
        "scenario_toml": sc.to_toml(),
        "seed": int(sc.run.seed),
        "integrator": integrator,
        "guidance": getattr(pre.guidance, "label", getattr(pre.guidance, "law", "")),
        "direction": "ccw" if pre.sigma > 0 else "cw",
        "loiter_radius_m": norm.length,
        "airspeed_m_per_s": norm.speed,
        "time_scale_s": norm.time,
        "dt_s": sc.run.dt,
        "tolerance": pre.tol,
        "Conventions": "CF-1.10",
    })
    return ds


def status_names(ds: xr.Dataset) -> list[str]:
    """The per-run status as strings."""
    return [layout.STATUS[int(c)] for c in ds["status"].values]


def write_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` to ``path`` atomically (:func:`loiter._io.atomic_write`)."""
    import netCDF4  # noqa: F401 -- the engine's library, imported before the block (nothing is imported in it)

    def write(tmp):
        with _as_if_without_dask():
            ds.to_netcdf(tmp, engine="netcdf4")

    return atomic_write(path, write)


def open_result(path: str | Path) -> xr.Dataset:
    """Open a result file written by :func:`write_netcdf` (loaded into memory)."""
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return ds.load()
