"""The time-optimal synthesis of the reduced system (the paper's Figure 1; :mod:`loiter.synthesis`).

Left: the whole plane -- regions coloured by the optimal word, level sets of the minimum time,
switching curves, cut loci, the barrier across which the minimum time jumps, the loiter point and a
few optimal paths. Right: the same around the two disks, where the LR and RLR words live.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from loiter.synthesis import closed_form, curves
from loiter._io import atomic_write

#: Fill colour of each word of :data:`loiter.synthesis.closed_form.WORDS`, in order.
_COLOURS = ("#ffffff", "#9e9e9e", "#404040", "#fdd9a8", "#f2a7c3", "#c7e9c0", "#c6dbef")
_STARTS_FULL = ((-5.0, 0.0), (-5.0, 3.0), (-4.5, -3.5), (-2.5, 4.0), (4.0, 1.0), (3.5, -2.5))
_STARTS_ZOOM = ((-1.2, -0.5), (-1.0, 0.3), (0.5, 1.5), (0.3, -1.5), (-1.5, 2.0), (1.2, 0.4))
_ZOOM = (-2.6, 1.6, -1.6, 3.2)


def _panel(ax, box, n, starts, level_step):
    x0, x1, y0, y1 = box
    xg, yg = np.linspace(x0, x1, n), np.linspace(y0, y1, n)
    ax.imshow(closed_form.region_map(xg, yg), origin="lower", extent=box, interpolation="nearest",
              cmap=ListedColormap(_COLOURS), vmin=-0.5, vmax=len(_COLOURS) - 0.5, aspect="equal")
    X, Y = np.meshgrid(xg, yg)
    T = closed_form.min_time(X, Y)
    levels = np.arange(level_step, T.max(), level_step)
    cs = ax.contour(X, Y, T, levels=levels, colors="k", linewidths=0.4, alpha=0.45)
    ax.clabel(cs, levels[1::2], fontsize=6, fmt="%g")

    ang = np.linspace(0.0, 2.0 * np.pi, 361)
    ax.plot(2 * np.cos(ang), 1 + 2 * np.sin(ang), color="0.35", lw=0.6, ls=":")
    ax.plot(2 * np.cos(ang), -1 + 2 * np.sin(ang), color="0.35", lw=0.6, ls=":")
    for name, pts in curves.switching_curves(extent=max(abs(x0), abs(x1))).items():
        ax.plot(pts[:, 0], pts[:, 1], color="k", lw=2.4 if name == "singular_arc" else 1.4)
    for pts in curves.cut_locus(extent=max(abs(x0), abs(x1))).values():
        ax.plot(pts[:, 0], pts[:, 1], color="#d62728", lw=1.5, ls="--")
    b = curves.barrier()
    ax.plot(b[:, 0], b[:, 1], color="#7b3294", lw=2.6, ls=(0, (1, 1.2)))
    for xs, ys in starts:
        path = closed_form.optimal_trajectory(xs, ys)
        ax.plot(path[:, 0], path[:, 1], color="#08519c", lw=1.1)
        ax.plot(xs, ys, "o", color="#08519c", ms=3.5)
    ax.plot(0.0, -1.0, "*", color="#ffbf00", mec="k", mew=0.7, ms=13, zorder=5)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("x~ / r")
    ax.set_ylabel("y~ / r")


def plot_synthesis(*, n: int = 401, extent: float = 6.0) -> Figure:
    """A :class:`matplotlib.figure.Figure` of the CCW synthesis (normalised, ``r = 1``).

    Parameters
    ----------
    n : int
        Grid points per axis for the region map and the level sets of each panel.
    extent : float
        Half width of the left panel, in turn radii.
    """
    fig = Figure(figsize=(14, 6.6), layout="constrained")
    left, right = fig.subplots(1, 2)
    _panel(left, (-extent, extent, -extent, extent), n, _STARTS_FULL, 1.0)
    left.set_title("time-optimal synthesis to the CCW loiter point (0, -r)")
    _panel(right, _ZOOM, n, _STARTS_ZOOM, 0.5)
    right.set_title("inside the disks |(x~, y~ ± r)| < 2r")
    handles = [Patch(facecolor=c, edgecolor="0.5", label=w) for w, c in zip(closed_form.WORDS, _COLOURS) if w][::-1]
    handles += [
        Line2D([], [], color="k", lw=2.4, label="singular arc (u = 0)"),
        Line2D([], [], color="k", lw=1.4, label="switching curves (Γ arcs, C1)"),
        Line2D([], [], color="#d62728", lw=1.5, ls="--", label="cut loci"),
        Line2D([], [], color="#7b3294", lw=2.6, ls=(0, (1, 1.2)), label="barrier: T jumps"),
        Line2D([], [], color="0.35", lw=0.6, ls=":", label="circles R0 = 2r, R1 = 2r (Γ)"),
        Line2D([], [], color="k", lw=0.4, alpha=0.6, label="level sets of T"),
        Line2D([], [], color="#08519c", lw=1.1, marker="o", ms=3.5, label="optimal paths"),
        Line2D([], [], color="#ffbf00", marker="*", mec="k", ls="", ms=11, label="loiter point"),
    ]
    fig.legend(handles=handles, loc="outside right center", fontsize=8, frameon=False)
    return fig


def draw_synthesis(out_dir, *, n: int = 401, extent: float = 6.0) -> list[Path]:
    """Write ``synthesis.png`` and ``synthesis.pdf`` to ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig = plot_synthesis(n=n, extent=extent)
    paths = [out / "synthesis.png", out / "synthesis.pdf"]
    atomic_write(paths[0], lambda tmp: fig.savefig(tmp, dpi=150))
    atomic_write(paths[1], lambda tmp: fig.savefig(tmp))
    return paths
