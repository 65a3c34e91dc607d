"""Per-run figures of merit, from a recording (for the reference path; the engine accumulates the
same quantities at every step, see :data:`loiter.layout.MET_FIELDS`). The convergence test and the
settle rule are defined once, :func:`on_loiter` and :func:`settled`, for both the recording metrics
and :func:`settle_time`.

Convergence: the drone is *on the loiter* when ``|ρ - R| ≤ tol R`` and the target is on the
loiter side (``σ y~ < 0``); it has *converged* once it stays there for at least one revolution
before the end; the settle time is the last time it was not on the loiter.
"""

from __future__ import annotations

import numpy as np

from .dynamics import rotate
from .engine import layout


def reduced_from_recording(rec: np.ndarray):
    """True ``(x~, y~, ρ²)`` from recorded world states and target positions (paper eq. 3), with the
    heading vector the engine flies (not ``cos``/``sin`` of the separately integrated ``θ``)."""
    f = {name: rec[..., j] for j, name in enumerate(layout.REC_FIELDS)}
    px, py = f["x"] - f["target_x"], f["y"] - f["target_y"]
    nrm = np.hypot(f["cos_theta"], f["sin_theta"])  # 1 up to the reference integrator's tolerance
    c, s = f["cos_theta"] / nrm, f["sin_theta"] / nrm
    xt, yt = rotate(c, s, px, py)
    return xt, yt, px**2 + py**2


def on_loiter(radius_error, yt, sigma: float, tol):
    """The convergence test, the one Python definition: ``|ρ - R| ≤ tol`` and the target on the loiter
    side (``σ y~ < 0``). ``radius_error`` and ``tol`` in one unit (the engine's compiled per-step test
    is the same test, evaluated at every step)."""
    return (np.abs(radius_error) <= tol) & (sigma * yt < 0)


def settled(t: np.ndarray, inside: np.ndarray, hold: float) -> tuple[float, bool]:
    """``(last_out, converged)`` of one run's samples: the last time it was not on the loiter (0 if
    never) and whether it stayed there for at least ``hold`` until the last sample ``t[-1]``."""
    out = np.flatnonzero(~inside)
    last_out = t[out[-1]] if out.size else 0.0
    return last_out, bool(t[-1] - last_out >= hold)


def from_recording(rec: np.ndarray, pre) -> tuple[np.ndarray, np.ndarray]:
    """``(met, status)`` with the layout of the engine's outputs, from recordings ``(n, n_rec, N_REC)``."""
    n, n_rec, _ = rec.shape
    dt_rec = pre.dt * pre.stride
    t = np.arange(n_rec) * dt_rec
    xt, yt, rho2 = reduced_from_recording(rec)
    u = rec[..., layout.REC_FIELDS.index("u")]
    zh = rec[..., layout.REC_FIELDS.index("zhat1"):layout.REC_FIELDS.index("zhat3") + 1]
    met = np.full((n, layout.N_MET), np.nan)
    status = np.full(n, layout.NOT_CONVERGED, dtype=np.int8)
    umax = pre.veh[0, 0]
    for i in range(n):
        ok = np.isfinite(rec[i, :, :3]).all(axis=1)
        last = np.flatnonzero(ok)[-1] if ok.any() else 0
        rho = np.sqrt(rho2[i, : last + 1])
        rad = rho - 1.0
        last_out, stays = settled(t[: last + 1], on_loiter(rad, yt[i, : last + 1], pre.sigma, pre.tol), pre.hold)
        t_end = t[last]
        if last < n_rec - 1:
            status[i] = (layout.DIVERGED if np.isfinite(rec[i, last, :layout.REC_VX_EST]).all() and rho[-1] > 1
                         else layout.NON_FINITE)  # the moving-target fields are NaN for other observers
        elif stays:
            status[i] = layout.CONVERGED
        ui = u[i, :last]
        err = np.sqrt((zh[i, last, 0] - rho2[i, last]) ** 2 + (zh[i, last, 1] - xt[i, last]) ** 2
                      + (zh[i, last, 2] - yt[i, last]) ** 2) if pre.ek != 0 else np.nan
        sg = np.sign(ui[np.abs(ui) > 1e-12])
        win = t[: last + 1] >= pre.window_start
        met[i, :layout.MET_CAPTURE_TIME] = (last_out if status[i] == layout.CONVERGED else np.nan, rad[-1],
                  np.hypot(xt[i, last], yt[i, last] + pre.sigma), err,
                  np.abs(ui).max(initial=0.0), np.count_nonzero(np.diff(sg)),
                  dt_rec * np.count_nonzero(np.abs(ui) >= umax), dt_rec * np.sum(ui**2), np.nan, np.nan,
                  np.abs(rad[win]).mean() if win.any() else np.nan,
                  np.abs(rad[win]).max() if win.any() else np.nan, t_end,
                  np.nan, np.nan,  # no fixed step: no stiffness ratio and no step to report
                  *rec[i, last, layout.REC_VX_EST:layout.REC_VINFO + 1])  # the moving-target estimate
    # one band, the tolerance's: the second band's metrics repeat it (the engine's with capture_tol = tol)
    met[:, layout.MET_CAPTURE_TIME] = met[:, layout.MET_SETTLE_TIME]
    met[:, layout.MET_CAPTURE_STATUS] = status
    return met, status


def settle_time(ds, tol: float) -> np.ndarray:
    """Per run: the time [s] after which the drone stays within ``tol`` (fraction of ``R``) of the
    loiter circle on the loiter side for a revolution, from the recording (:func:`on_loiter`,
    :func:`settled`); NaN if it does not by the end."""
    R = float(ds.attrs["loiter_radius_m"])
    sigma = 1.0 if ds.attrs.get("direction", "ccw") == "ccw" else -1.0
    t = ds["time"].values
    hold = 2 * np.pi * float(ds.attrs["time_scale_s"])
    inside = on_loiter(ds["circle_dist"].values, ds["yt"].values, sigma, tol * R)
    out = np.full(inside.shape[0], np.nan)
    for i, row in enumerate(inside):
        last_out, stays = settled(t, row, hold)
        if stays:
            out[i] = last_out
    return out
