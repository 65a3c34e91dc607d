"""Curves of the synthesis for figures: switching curves, cut (overlap) loci and the barrier.

Where the feedback is discontinuous (package docstring, :mod:`loiter.synthesis`), as ``(m, 2)``
polylines in ``(x~, y~)``.
"""

from __future__ import annotations

import math

import numpy as np

from loiter.dynamics import direction_sign

from .closed_form import _RLR, _plan_ccw
from .geometry import _G2_MIN, _S_STAR, SQRT3, _c1, _c1_scalar, _py, _rlr_switch

__all__ = ["barrier", "cut_locus", "switching_curves"]


def _gamma_arc(s0, s1, n):
    """Points of Γ at arc-time ``s ∈ [s0, s1]`` before the target (normalised)."""
    s = np.linspace(s0, s1, n)
    return np.stack([-2.0 * np.sin(s), 1.0 - 2.0 * np.cos(s)], -1)


def _scaled(curves, r, direction):
    sign = direction_sign(direction)
    return {k: np.stack([r * v[:, 0], sign * r * v[:, 1]], -1) for k, v in curves.items()}


def switching_curves(r=1.0, direction="ccw", *, n=200, extent=6.0) -> dict[str, np.ndarray]:
    """Switching curves of the synthesis as ``(m, 2)`` polylines in ``(x~, y~)``.

    Returns
    -------
    dict
        ``"singular_arc"``: ``y~ = 0`` from ``x~ = -extent r`` to ``-√3 r`` (u = 0 on it);
        ``"gamma_lower"``: ``Γ`` from the target to ``(-√3 r, 0)``, where L (or S) switches to the
        final R; ``"gamma_upper"``: ``Γ`` from ``(0, 3r)`` to ``(√3 r, 0)``, L->R switches of LR paths
        leaving the disk ``R1 < 2r``; ``"c1"``: the R->L switching curve ``C1`` of the RLR paths, from
        the target to its apex.
    """
    curves = {
        "singular_arc": np.array([[-extent, 0.0], [-SQRT3, 0.0]]),
        "gamma_lower": _gamma_arc(0.0, math.pi / 3, n),
        "gamma_upper": _gamma_arc(math.pi, 5 * math.pi / 3, n),
        "c1": np.stack(_c1(np.linspace(0.0, _S_STAR, n))[:2], -1),
    }
    return _scaled(curves, r, direction)


def _overlap_curve(n):
    """The overlap curve K (RLR ties LR), one point per R circle ``R1 ∈ (g_min, 2)`` (normalised).

    Going upstream along an R circle from ``C1``, RLR is optimal up to K: a coarse scan finds the
    first sample where it is not, bisection refines it.
    """
    g = math.sqrt(_G2_MIN)
    r1 = g + (2.0 - g) * 0.5 * (1.0 - np.cos(np.linspace(0.0, math.pi, n + 2)[1:-1]))
    x1, y1, tau = _c1(_rlr_switch(r1 * r1))
    beta1 = np.arctan2(y1 - 1.0, x1)

    def rlr(t):  # is RLR optimal at R-arc time t upstream of C1?
        px = r1[:, None] * np.cos(beta1[:, None] - t)
        py = 1.0 + r1[:, None] * np.sin(beta1[:, None] - t)
        return (_plan_ccw(px.ravel(), py.ravel())[2] == _RLR).reshape(t.shape)

    t = tau[:, None] * np.linspace(0.0, 1.0, 400)[None, 1:]
    first = np.argmax(~rlr(t), axis=1)
    rows = np.arange(n)
    lo = np.where(first > 0, t[rows, first - 1], 0.0)
    hi = t[rows, first]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        inside = rlr(mid[:, None])[:, 0]
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    tk = 0.5 * (lo + hi)
    pts = np.stack([r1 * np.cos(beta1 - tk), 1.0 + r1 * np.sin(beta1 - tk)], -1)
    apex = np.array(_py(_c1_scalar)(_S_STAR)[:2])
    return np.concatenate([apex[None], pts, [[-SQRT3, 2.0]]])


def cut_locus(r=1.0, direction="ccw", *, n=200, extent=6.0) -> dict[str, np.ndarray]:
    """Cut (overlap) loci: points with two optimal paths, as ``(m, 2)`` polylines.

    Returns
    -------
    dict
        ``"target_behind"``: ``y~ = 0`` from ``√3 r`` to ``extent r`` (LSR and RSR tie);
        ``"rlr_lr"``: the curve K where RLR and LR tie, from the apex of ``C1`` to ``(-√3 r, 2r)`` on
        ``Γ`` (computed numerically, ``n`` points).
    """
    curves = {"target_behind": np.array([[SQRT3, 0.0], [extent, 0.0]]), "rlr_lr": _overlap_curve(n)}
    return _scaled(curves, r, direction)


def barrier(r=1.0, direction="ccw", *, n=200) -> np.ndarray:
    """The left half of ``Γ`` (``x~ ≤ 0``), across which the minimum time jumps.

    No admissible velocity points out of the disk ``R1 < 2r`` there (``f·n = x~ (1 + u r)/2 ≤ 0``),
    so a point just inside needs a long loop while its neighbour outside rides ``Γ``. Returns an
    ``(n, 2)`` polyline from the target up to ``(0, 3r)``.
    """
    return _scaled({"b": _gamma_arc(0.0, math.pi, n)}, r, direction)["b"]
