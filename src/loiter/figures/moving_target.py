"""The moving-target figures (see :mod:`loiter.products.moving_target`)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure


def plot_error_curves(curves: dict, speeds, R: float) -> Figure:
    """Steady mean |range - R| against the target speed, one line per ``label: values`` (log scale)."""
    fig = Figure(figsize=(7.0, 4.4), layout="constrained")
    ax = fig.subplots()
    for label, vals in curves.items():
        y = np.asarray(vals, float)
        ax.plot(np.asarray(speeds)[np.isfinite(y)], y[np.isfinite(y)], "o-" if "moving_target" in label else "s--",
                label=label, lw=2.0 if "moving_target" in label else 1.2)
    ax.set_yscale("log")
    ax.set_xlabel("target speed / airspeed")
    ax.set_ylabel("steady mean |range - R| [m]")
    ax.set_title(f"steady loiter error against target speed (R = {R:.0f} m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return fig


def plot_velocity(fl) -> Figure:
    """The estimated target velocity (east, north) against the truth over time, each run thin and the
    first run bold, and the velocity information with the flown turn rate of the first run."""
    t = fl["time"].values
    fig = Figure(figsize=(8.0, 7.0), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    for ax, est, true, name in ((ax1, "target_vx_est", "target_vx", "east"), (ax2, "target_vy_est", "target_vy", "north")):
        e, tr = fl[est].values, fl[true].values
        for i in range(1, e.shape[0]):
            ax.plot(t, e[i] - tr[i], color="0.7", lw=0.6)
        ax.plot(t, e[0] - tr[0], color="C0", lw=1.5, label="run 0")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylim(-3.0, 3.0)
        ax.set_ylabel(f"{name}: estimate - truth [m/s]")
        ax.grid(alpha=0.3)
    ax1.set_title(f"estimated target velocity against the truth ({fl.sizes['run']} runs; truth "
                  f"{np.hypot(fl['target_vx'].values[0, 0], fl['target_vy'].values[0, 0]):.1f} m/s)")
    ax1.legend(fontsize=8)
    ax3.semilogy(t, fl["velocity_information"].values[0], color="C1", label="velocity information (run 0)")
    ax3.set_ylabel("velocity information")
    ax3.set_xlabel("time [s]")
    ax3.grid(alpha=0.3, which="both")
    tw = ax3.twinx()
    tw.plot(t, fl["w"].values[0], color="C2", lw=0.7, label="turn rate / loiter rate")
    tw.set_ylabel("turn rate / loiter rate")
    ax3.legend(loc="lower right", fontsize=8)
    tw.legend(loc="upper right", fontsize=8)
    return fig
