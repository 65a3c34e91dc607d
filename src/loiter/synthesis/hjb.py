"""Independent check (b) of the synthesis: a semi-Lagrangian HJB solver on a polar grid about ``(0, 1)``.

:func:`min_time_hjb` solves ``min_u [(u y~ + 1) T_x~ - u x~ T_y~] + 1 = 0`` with a semi-Lagrangian
Gauss-Seidel scheme on a polar grid about ``(0, 1)``, so that R arcs and the barrier ``Γ`` are grid
lines (see there why). Errors against the closed form (:func:`loiter.synthesis.min_time`) on the
nodes whose optimal paths stay in the domain (``L = 6``), away from the target (``R0 ≥ 0.3``);
area-weighted mean and max of ``|T_hjb - T|``, times on a shared 2-core machine after compilation:

=====  =========  ======  =======  =======  =======  ==============
``n``  nodes      sweeps  time     mean     max      order mean/max
=====  =========  ======  =======  =======  =======  ==============
5      31x63      18      0.002 s  0.0845   0.737
10     61x126     24      0.01 s   0.0411   0.554    1.04 / 0.41
20     121x252    36      0.07 s   0.0188   0.290    1.12 / 0.93
40     241x503    52      0.4 s    0.00886  0.0891   1.09 / 1.70
80     481x1006   72      3.0 s    0.00437  0.0296   1.02 / 1.59
=====  =========  ======  =======  =======  =======  ==============

The mean error is first order, as the scheme; the max sits next to the cut loci (on the half line
``y~ = 0`` for ``n ≤ 40``, at the corner of ``K`` for ``n = 80``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from loiter._jit import jit
from loiter.errors import ConfigError

from .closed_form import min_time
from .geometry import TWO_PI

__all__ = ["HJBSolution", "min_time_hjb"]

_BIG = 1.0e3  # "unreached": larger than any time in the domain, finite so interpolation stays finite


@jit
def _hjb_stencils(n_r, n_b, dr, db, h, idx, w, ok):
    """Fill the feet of the L and S steps of every node: step time, 4 bilinear nodes and weights.

    R steps need no stencil: on the polar grid about (0, 1) an R step of time ``db`` moves a node
    exactly onto its neighbour on the same ring. L and S steps use the exact flow for a time chosen
    so that the foot moves at most one ring radially, capped at ``db``: the foot of a node outside
    ``Γ`` then never interpolates values from inside the disk, across the barrier.
    """
    b0 = -0.5 * math.pi
    for i in range(n_r):
        for j in range(n_b):
            k = i * n_b + j
            px = i * dr * math.cos(b0 + j * db)
            py = 1.0 + i * dr * math.sin(b0 + j * db)
            for q in range(2):
                if q == 0:  # L: clockwise rotation about (0, -1), speed R0
                    r0 = math.hypot(px, py + 1.0)
                    t = db if r0 * db <= dr else dr / r0
                    c, s = math.cos(t), math.sin(t)
                    fx, fy = c * px + s * (py + 1.0), -s * px + c * (py + 1.0) - 1.0
                else:  # S: translation at unit speed
                    t = min(dr, db)
                    fx, fy = px + t, py
                h[q, k] = t
                fi = math.hypot(fx, fy - 1.0) / dr
                if fi > n_r - 1:
                    continue
                fj = (math.atan2(fy - 1.0, fx) - b0) / db
                fj -= n_b * math.floor(fj / n_b)
                i0 = min(int(fi), n_r - 2)
                j0 = min(int(fj), n_b - 1)
                j1 = 0 if j0 + 1 == n_b else j0 + 1
                a, b = fi - i0, fj - j0
                idx[q, k, 0], w[q, k, 0] = i0 * n_b + j0, (1.0 - a) * (1.0 - b)
                idx[q, k, 1], w[q, k, 1] = i0 * n_b + j1, (1.0 - a) * b
                idx[q, k, 2], w[q, k, 2] = (i0 + 1) * n_b + j0, a * (1.0 - b)
                idx[q, k, 3], w[q, k, 3] = (i0 + 1) * n_b + j1, a * b
                ok[q, k] = True


@jit
def _hjb_sweep(T, fixed, h, idx, w, ok, n_r, n_b, db, tol, max_sweeps):
    """Gauss-Seidel value iteration ``T = min_u [h_u + T(foot_u)]`` in four orderings until converged.

    When a node's own value enters its interpolated foot value with weight ``ws`` the update is solved
    for it, ``T = (h + Σ_others) / (1 - ws)``, which removes the slow self-referencing convergence.
    Returns the number of sweeps (each sweep = four orderings).
    """
    for sweep in range(max_sweeps):
        change = 0.0
        for order in range(4):
            for ii in range(n_r):
                i = ii if order < 2 else n_r - 1 - ii
                for jj in range(n_b):
                    j = jj if order % 2 == 0 else n_b - 1 - jj
                    k = i * n_b + j
                    if fixed[k]:
                        continue
                    best = min(T[k], db + T[i * n_b + (0 if j + 1 == n_b else j + 1)])
                    for q in range(2):
                        if not ok[q, k]:
                            continue
                        acc, ws = h[q, k], 0.0
                        for m in range(4):
                            if idx[q, k, m] == k:
                                ws += w[q, k, m]
                            else:
                                acc += w[q, k, m] * T[idx[q, k, m]]
                        if ws < 1.0:
                            v = acc / (1.0 - ws)
                            if v < best:
                                best = v
                    if best < T[k]:
                        change = max(change, T[k] - best)
                        T[k] = best
        if change < tol:
            return sweep + 1
    return max_sweeps


@dataclass(frozen=True)
class HJBSolution:
    """Grid solution of the HJB equation (normalised, CCW).

    Attributes
    ----------
    radius, angle : ndarray
        Polar grid about ``(0, 1)``: ``R1 = i/n``, angle ``-π/2 + j Δβ`` (``j = 0`` points at the target).
    xt, yt, T : ndarray, shape ``(len(radius), len(angle))``
        Node coordinates and minimum time (``_BIG = 1e3`` where unreached).
    sweeps : int
        Gauss-Seidel sweeps to convergence.
    L : float
        Outer radius of the domain.
    """

    radius: np.ndarray
    angle: np.ndarray
    xt: np.ndarray
    yt: np.ndarray
    T: np.ndarray
    sweeps: int
    L: float

    def error(self, exclude_target=0.3) -> tuple[float, float]:
        """``(mean, max)`` of ``|T - min_time|`` on the nodes whose optimal paths stay in the domain.

        The optimal path from a node stays within ``max(R1, R0 + 2)`` of ``(0, 1)``; nodes within
        0.5 of the outer boundary by that bound, and nodes with ``R0 < exclude_target``, are left
        out. The mean is area-weighted (polar cell area ``R1 ΔR Δβ``).
        """
        r0 = np.hypot(self.xt, self.yt + 1.0)
        r1 = np.broadcast_to(self.radius[:, None], self.T.shape)
        mask = (np.maximum(r1, r0 + 2.0) <= self.L - 0.5) & (r0 >= exclude_target)
        err = np.abs(self.T - min_time(self.xt, self.yt))[mask]
        area = r1[mask]
        return float(np.sum(err * area) / np.sum(area)), float(err.max())


def min_time_hjb(n=20, L=6.0, *, tol=1e-10, max_sweeps=1000) -> HJBSolution:
    """Independent check (b): solve ``min_u [(u y~ + 1) T_x~ - u x~ T_y~] + 1 = 0``, ``T(0, -1) = 0``.

    Semi-Lagrangian discretisation ``T(p) = min_{u ∈ {-1, 0, 1}} [h_u + T(Φ_u(p, h_u))]`` with the exact
    flow ``Φ_u`` of constant controls and bilinear interpolation, solved by Gauss-Seidel sweeps
    (:func:`_hjb_sweep`) from ``T = _BIG``. The grid is polar about ``(0, 1)`` -- radial step ``1/n``,
    angular step ``1/(2n)`` -- so that the R flow maps nodes onto nodes and ``Γ`` (the ring of radius 2)
    and the target (a node of it) are resolved exactly; only the dynamics is used, no knowledge of
    the synthesis. On a Cartesian grid (with a small target disk) the final approach, which rides
    the barrier ``Γ``, is smeared by interpolation and the mean error stalled near 0.1-0.2.

    Parameters
    ----------
    n : int
        Radial cells per unit length (the module docstring tabulates ``n = 5 ... 80``).
    L : float
        Radius of the domain about ``(0, 1)``; paths leaving it are not admissible.
    tol : float
        Stop when a sweep lowers no value by more than this.
    max_sweeps : int
        Safety limit.

    Returns
    -------
    HJBSolution
        Use :meth:`HJBSolution.error` for the comparison with :func:`min_time`; the mean error is
        first order in ``1/n`` (0.0845, 0.0411, 0.0188, 0.00886 for ``n = 5, 10, 20, 40``).
    """
    if n < 2 or L <= 3.0:
        raise ConfigError(f"min_time_hjb needs n >= 2 and L > 3, got n={n!r}, L={L!r}")
    dr = 1.0 / n
    n_r = int(round(L * n)) + 1
    n_b = int(math.ceil(TWO_PI / (0.5 * dr)))
    db = TWO_PI / n_b
    n_nodes = n_r * n_b
    h = np.zeros((2, n_nodes))
    idx = np.zeros((2, n_nodes, 4), dtype=np.int64)
    w = np.zeros((2, n_nodes, 4))
    ok = np.zeros((2, n_nodes), dtype=np.bool_)
    _hjb_stencils(n_r, n_b, dr, db, h, idx, w, ok)
    T = np.full(n_nodes, _BIG)
    fixed = np.zeros(n_nodes, dtype=np.bool_)
    target = 2 * n * n_b  # ring R1 = 2, angle -π/2
    T[target], fixed[target] = 0.0, True
    sweeps = _hjb_sweep(T, fixed, h, idx, w, ok, n_r, n_b, db, tol, max_sweeps)
    radius = np.arange(n_r) * dr
    angle = -0.5 * math.pi + np.arange(n_b) * db
    xt = radius[:, None] * np.cos(angle)[None, :]
    yt = 1.0 + radius[:, None] * np.sin(angle)[None, :]
    return HJBSolution(radius, angle, xt, yt, T.reshape(n_r, n_b), int(sweeps), float(L))
