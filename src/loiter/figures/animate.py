"""Animated GIF of one flight of a :func:`loiter.simulate` result (``loiter animate``).

Left: the drone in the plane (metres) with a fading trail, its heading, the (moving) target and
its path, the loiter circle of radius ``R`` about the target's *current* position, and the drone
position implied by the observer's estimate. The estimate ``(ẑ2, ẑ3)`` of paper eq. (8) is the
target seen from the drone in the drone's own frame (eq. 3: ``x~`` along the heading, ``y~`` to
the left), so with the true heading ``θ`` the estimated drone position is

    p̂ = p_target + R (cos θ ẑ2 - sin θ ẑ3,  sin θ ẑ2 + cos θ ẑ3),

which coincides with the drone once the observer has converged. Right: the reduced plane
``(x~, y~)`` (eq. 4) with the estimate and the loiter point ``(0, -σ)``; the loiter is reached when
both trails end on that point.

The GIF is written by matplotlib's :class:`~matplotlib.animation.PillowWriter` (Pillow's own
encoder: no ffmpeg). Matplotlib is used without pyplot (no global state), as in
:mod:`loiter.figures`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..dynamics import rotate
from ..errors import ConfigError

__all__ = ["animate_flight", "frame_indices", "open_flight"]

_REQUIRED = ("x", "y", "theta", "target_x", "target_y", "xt", "yt", "zhat", "circle_dist")
_REQUIRED_ATTRS = ("loiter_radius_m", "time_scale_s")

#: what reading a file that is not (or no longer) a readable netCDF can raise, by library
_READ_ERRORS = (OSError, ValueError, RuntimeError, KeyError, IndexError, TypeError, EOFError)


def open_flight(path) -> "xarray.Dataset":  # noqa: F821
    """Read a ``result.nc`` of ``loiter simulate`` and check it is one.

    Raises
    ------
    ConfigError
        One line naming the file: missing, a folder, empty, not netCDF (text, truncated, ...), or
        a netCDF that is not a simulation result (missing variables or attributes).
    """
    from ..results import open_result

    path = Path(path)
    label = f"RESULT {str(path)!r}"
    if not path.exists():
        raise ConfigError(f"{label}: no such file")
    if path.is_dir():
        raise ConfigError(f"{label}: is a folder, not a result.nc of loiter simulate")
    if path.stat().st_size == 0:
        raise ConfigError(f"{label}: the file is empty, not a result.nc of loiter simulate")
    try:
        ds = open_result(path)
    except _READ_ERRORS as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"{label}: not a readable netCDF file ({reason}); expected a result.nc of "
                          "loiter simulate") from None
    check_flight(ds, label)
    return ds


def check_flight(ds, label: str = "result") -> None:
    """Refuse a dataset that is not a :func:`loiter.simulate` result (:class:`ConfigError`)."""
    missing = [v for v in _REQUIRED if v not in ds.variables]
    if missing:
        raise ConfigError(f"{label}: not a result of loiter simulate (missing {', '.join(missing)})")
    missing = [a for a in _REQUIRED_ATTRS if a not in ds.attrs]
    if missing:
        raise ConfigError(f"{label}: not a result of loiter simulate (missing the attribute(s) {', '.join(missing)})")
    if set(ds["x"].dims) != {"run", "time"} or ds.sizes.get("time", 0) < 1:
        raise ConfigError(f"{label}: not a result of loiter simulate (x must have the dimensions run and time)")


def frame_indices(n_samples: int, *, frames: int | None = None, stride: int | None = None) -> np.ndarray:
    """Indices of the recorded samples shown as frames.

    Parameters
    ----------
    n_samples : int
        Number of usable (finite) samples, ``>= 1``.
    frames : int, optional
        Number of frames, evenly spread over the flight (first and last sample included).
    stride : int, optional
        Every ``stride``-th sample instead (the last sample is always added). Give at most one of
        ``frames`` and ``stride``; default ``frames = 120``.
    """
    if frames is not None and stride is not None:
        raise ConfigError("give either frames or stride, not both")
    if n_samples < 1:
        raise ConfigError("the result holds no finite sample to animate")
    if stride is not None:
        if stride < 1:
            raise ConfigError(f"stride must be >= 1, got {stride!r}")
        idx = np.arange(0, n_samples, stride)
        if idx[-1] != n_samples - 1:
            idx = np.append(idx, n_samples - 1)
        return idx
    frames = 120 if frames is None else frames
    if frames < 2:
        raise ConfigError(f"frames must be >= 2, got {frames!r}")
    return np.unique(np.round(np.linspace(0, n_samples - 1, min(frames, n_samples))).astype(int))


def _limits(*pairs, pad=0.06):
    xs = np.concatenate([np.ravel(p[0]) for p in pairs])
    ys = np.concatenate([np.ravel(p[1]) for p in pairs])
    ok = np.isfinite(xs) & np.isfinite(ys)
    x0, x1, y0, y1 = xs[ok].min(), xs[ok].max(), ys[ok].min(), ys[ok].max()
    span = max(x1 - x0, y1 - y0, 1e-9)
    cx, cy, h = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * span * (1 + 2 * pad)
    return (cx - h, cx + h), (cy - h, cy + h)


def animate_flight(result, out_path, *, run: int = 0, fps: int = 15, frames: int | None = None,
                   stride: int | None = None, trail_s: float | None = None, dpi: int = 80) -> Path:
    """Write a GIF of run ``run`` of a simulation result and return its path.

    Parameters
    ----------
    result : xarray.Dataset or path
        A dataset of :func:`loiter.simulate`, or a ``result.nc`` written by ``loiter simulate``.
    out_path : path
        The GIF to write (its folder is created).
    run : int
        Index along the ``run`` dimension.
    fps : int
        Frames per second of the GIF.
    frames, stride
        See :func:`frame_indices`.
    trail_s : float, optional
        Length of the highlighted trail in seconds (default: a fifth of the flight).
    dpi : int
        Resolution (the figure is 10 x 4.6 inches).

    Raises
    ------
    ConfigError
        Not a simulation result, ``run`` out of range, or bad frame options.
    """
    from matplotlib.animation import PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if isinstance(result, (str, Path)):
        ds = open_flight(result)
    else:
        ds = result
        check_flight(ds)
    n_runs = ds.sizes.get("run", 0)
    if not 0 <= run < n_runs:
        raise ConfigError(f"run must be in [0, {n_runs - 1}], got {run!r}")
    if fps < 1:
        raise ConfigError(f"fps must be >= 1, got {fps!r}")
    if trail_s is not None and not trail_s > 0:
        raise ConfigError(f"trail must be > 0 seconds, got {trail_s!r}")
    d = ds.isel(run=run)
    R = float(ds.attrs["loiter_radius_m"])
    sigma = 1.0 if ds.attrs.get("direction", "ccw") == "ccw" else -1.0
    t = d.time.values
    x, y, th = d.x.values, d.y.values, d.theta.values
    tx, ty = d.target_x.values, d.target_y.values
    xt, yt = d.xt.values, d.yt.values
    z2, z3 = d.zhat.sel(component="z2").values, d.zhat.sel(component="z3").values
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(tx) & np.isfinite(ty)
    n_ok = int(np.flatnonzero(ok)[-1]) + 1 if ok.any() else 0
    idx = frame_indices(n_ok, frames=frames, stride=stride)
    c, s = np.cos(th), np.sin(th)
    mx, my = rotate(c, -s, z2, z3)  # the inverse of paper eq. (3): R(θ)ᵀ (ẑ2, ẑ3)
    ex, ey = tx + R * mx, ty + R * my  # estimate-implied position
    dist = d.circle_dist.values
    dt_rec = float(t[1] - t[0]) if t.size > 1 else 1.0
    if trail_s is None:  # two loiter revolutions
        trail_s = 2 * 2 * np.pi * float(ds.attrs.get("time_scale_s", 0.1 * t[n_ok - 1]))
    trail = max(1, int(round(trail_s / dt_rec)))

    fig = Figure(figsize=(10, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax, axr = fig.subplots(1, 2)
    ang = np.linspace(0, 2 * np.pi, 181)
    xl, yl = _limits((x[:n_ok], y[:n_ok]), (tx[:n_ok] + R, ty[:n_ok] + R), (tx[:n_ok] - R, ty[:n_ok] - R))
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_aspect("equal")
    ax.plot(x[:n_ok], y[:n_ok], color="0.85", lw=0.8, zorder=1)
    tpath, = ax.plot([], [], "--", color="C3", lw=1.0, label="target path")
    circle, = ax.plot([], [], ":", color="k", lw=1.0, label=f"loiter circle (R = {R:.0f} m)")
    target, = ax.plot([], [], "x", color="C3", ms=8, mew=2, label="target")
    dtrail, = ax.plot([], [], color="C0", lw=1.6, label="drone")
    drone, = ax.plot([], [], "o", color="C0", ms=6)
    est, = ax.plot([], [], "o", mfc="none", mec="C1", mew=1.6, ms=9, label="drone implied by the estimate")
    heading = ax.quiver([x[0]], [y[0]], [1.0], [0.0], color="C0", angles="xy", scale_units="xy",
                        scale=1.0, width=0.006, zorder=5)
    arrow = 0.06 * (xl[1] - xl[0])
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.legend(loc="upper right", fontsize=7)
    info = ax.text(0.02, 0.02, "", transform=ax.transAxes, fontsize=8, va="bottom",
                   bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"})

    axr.set_aspect("equal")
    axr.plot(np.cos(ang), np.sin(ang), ":", color="0.6", lw=0.8)
    axr.plot(0.0, -sigma, "*", color="k", ms=12, label="loiter point")
    rtrue, = axr.plot([], [], color="C0", lw=1.2, label="true (x~, y~)")
    rest, = axr.plot([], [], color="C1", lw=1.2, alpha=0.85, label="estimate (ẑ2, ẑ3)")
    rdot, = axr.plot([], [], "o", color="C0", ms=5)
    redot, = axr.plot([], [], "o", mfc="none", mec="C1", mew=1.5, ms=7)
    axr.set_xlabel("x~ [R]")
    axr.set_ylabel("y~ [R]")
    axr.set_title("reduced plane (eqs. 4, 8), following the trail", fontsize=10)
    axr.legend(loc="upper right", fontsize=7)
    fig.suptitle(ds.attrs.get("title", "loiter"), fontsize=11)

    def zoom(sl):
        # the reduced panel follows the trail (it shrinks onto the loiter point as the flight converges)
        xl, yl = _limits((xt[sl], yt[sl]), (z2[sl], z3[sl]), ([0.0, -1.5, 1.5], [-sigma, -1.5, 1.5]))
        axr.set_xlim(*xl)
        axr.set_ylim(*yl)

    zoom(slice(0, min(trail, n_ok)))
    fig.canvas.draw()  # lay out once: constrained layout at every frame would double the cost
    fig.set_layout_engine("none")

    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(out), dpi):
        for k in idx:
            lo = max(0, k - trail)
            sl = slice(lo, k + 1)
            tpath.set_data(tx[: k + 1], ty[: k + 1])
            circle.set_data(tx[k] + R * np.cos(ang), ty[k] + R * np.sin(ang))
            target.set_data([tx[k]], [ty[k]])
            dtrail.set_data(x[sl], y[sl])
            drone.set_data([x[k]], [y[k]])
            est.set_data([ex[k]], [ey[k]])
            heading.set_offsets([[x[k], y[k]]])
            heading.set_UVC([arrow * c[k]], [arrow * s[k]])
            err = np.hypot(ex[k] - x[k], ey[k] - y[k])
            info.set_text(f"t = {t[k]:7.1f} s   range - R = {dist[k]:+8.1f} m\n"
                          f"estimate off by {err:8.1f} m")
            rtrue.set_data(xt[sl], yt[sl])
            rest.set_data(z2[sl], z3[sl])
            rdot.set_data([xt[k]], [yt[k]])
            redot.set_data([z2[k]], [z3[k]])
            zoom(sl)
            writer.grab_frame()
    return out
