"""The time-optimal feedback ``u*(x~, y~)``: the control of the first arc of the optimal word.

:func:`optimal_feedback` on arrays (through the closed form) and :func:`u_star_scalar`, its compiled
scalar form with the same decision logic, which the guidance law
(:mod:`loiter.guidance.time_optimal`) flies. Neither check of the synthesis (Dubins, HJB) is
imported here.
"""

from __future__ import annotations

import math

import numpy as np

from loiter._jit import jit
from loiter.errors import ConfigError

from .closed_form import _compact, _plan_ccw
from .geometry import (
    _G2_MIN,
    _TIE,
    _TOL,
    SQRT3,
    TWO_PI,
    _c1_scalar,
    _normalise,
    _rlr_switch_scalar,
)

__all__ = ["optimal_feedback", "u_star_scalar"]


def _layers(x, y, delta):
    """Boundary-layer controls (units of umax) and where they apply, normalised CCW (see feedback)."""
    d = np.hypot(x, y - 1.0) - 2.0
    u = np.full(x.shape, np.nan)
    rules = (
        ((x < -SQRT3) & (np.abs(y) < delta), -np.clip(y / delta, -1.0, 1.0)),
        ((x >= -SQRT3) & (x < 0.0) & (y < 0.0) & (d >= 0.0) & (d < delta), 2.0 * d / delta - 1.0),
        ((x < 0.0) & (d < 0.0) & (d > -delta), -np.ones_like(x)),
        ((x >= 0.0) & (y > 0.0) & (d < 0.0) & (d > -delta), -1.0 - 2.0 * d / delta),
    )
    for where, value in rules:
        take = where & np.isnan(u)
        u[take] = value[take]
    return u


def optimal_feedback(xt, yt, r=1.0, direction="ccw", delta=0.0) -> np.ndarray:
    """Time-optimal feedback ``u*(x~, y~)``: the control of the first arc of the optimal word.

    Parameters
    ----------
    xt, yt : array_like
        Moving-frame position.
    r, direction
        As in :func:`loiter.synthesis.min_time`; the result is in ``{-1/r, 0, 1/r}`` and changes sign for CW.
    delta : float
        Boundary-layer width (length units). ``0`` (default) is the exact law. With ``delta > 0``,
        in normalised CCW coordinates (``d = R1 - 2``; the first rule that applies wins):

        1. singular arc, ``x~ < -√3``, ``|y~| < δ``: ``u = -clip(y~/δ, -1, 1)`` (the flow then
           contracts onto ``y~ = 0`` at rate ``|x~|/δ`` instead of chattering);
        2. outside the lower-left arc of ``Γ``, ``-√3 ≤ x~ < 0``, ``y~ < 0``, ``0 ≤ d < δ``:
           ``u = 2d/δ - 1`` (blends L into the final R; ``Γ`` attracts from outside);
        3. inside the left half of ``Γ``, ``x~ < 0``, ``-δ < d < 0``: ``u = -1`` (ride an arc parallel to
           ``Γ`` that passes within ``δ`` of the target, rather than the long loop that is exactly
           optimal just inside the barrier);
        4. inside the upper right arc of ``Γ``, ``x~ ≥ 0``, ``y~ > 0``, ``-δ < d < 0``: ``u = -1 - 2d/δ``
           (``Γ`` attracts from inside).

        The law is then continuous across the singular arc and the arcs of ``Γ`` on which the exact
        closed loop slides; it steers to within about ``δ`` of the loiter point, the meaning of
        arrival in a simulation. The cut loci and ``C1`` are crossed or left transversally and are
        not regularised.

    Returns
    -------
    ndarray
        ``u*``; ``+umax`` at the loiter point (stay on the circle).
    """
    if not (delta >= 0.0 and np.isfinite(delta)):
        raise ConfigError(f"delta must be a finite length >= 0, got {delta!r}")
    x, y, shape, sign = _normalise(xt, yt, r, direction)
    _, c, count = _compact(*_plan_ccw(x, y)[:2])
    u = np.where(count > 0, c[:, 0], 1.0)
    if delta > 0.0:
        layer = _layers(x, y, delta / r)
        u = np.where(np.isnan(layer), u, layer)
    return (sign * u * (1.0 / r) + 0.0).reshape(shape)


@jit
def _ccw_scalar(ax, ay, bx, by):
    a = math.atan2(ax * by - ay * bx, ax * bx + ay * by)
    return a + TWO_PI if a < 0.0 else a


@jit
def _cw_scalar(ax, ay, bx, by):
    a = -math.atan2(ax * by - ay * bx, ax * bx + ay * by)
    return a + TWO_PI if a < 0.0 else a


@jit
def u_star_scalar(xt, yt, umax, delta=0.0):
    """Scalar numba version of :func:`optimal_feedback` for the CCW loiter (same decision logic).

    Plain branches on ``math`` calls, callable from other numba kernels: about 40 ns outside the
    disks ``R0, R1 < 2r``, a few hundred ns inside (three Newton steps for the RLR switching time
    when RLR can still win). Tested equal, bit for bit, to :func:`optimal_feedback` on dense grids.

    Parameters
    ----------
    xt, yt : float
        Moving-frame position (speed 1, turn radius ``1/umax``).
    umax : float
        Maximum turn rate.
    delta : float
        Boundary-layer width, as in :func:`optimal_feedback` (``0``: exact law).

    Returns
    -------
    float
        ``u*`` in ``[-umax, umax]``. CW loiter: ``-u_star_scalar(xt, -yt, umax, delta)``.
    """
    x, y = xt * umax, yt * umax
    if delta > 0.0:
        dn = delta * umax
        d = math.hypot(x, y - 1.0) - 2.0
        if x < -SQRT3 and abs(y) < dn:
            return -umax * min(max(y / dn, -1.0), 1.0)
        if -SQRT3 <= x < 0.0 and y < 0.0 and 0.0 <= d < dn:
            return umax * (2.0 * d / dn - 1.0)
        if x < 0.0 and -dn < d < 0.0:
            return -umax
        if x >= 0.0 and y > 0.0 and -dn < d < 0.0:
            return umax * (-1.0 - 2.0 * d / dn)
    q0 = x * x + y * (y + 2.0)
    q1 = x * x + y * (y - 2.0)
    if q0 >= 3.0 and y <= 0.0:  # LSR (and the singular arc, and the cut y = 0, x >= √3)
        r = math.sqrt(q0)
        if _cw_scalar(x, y + 1.0, -r, 1.0) > _TOL:
            return umax
        return 0.0 if r - SQRT3 > _TOL else -umax
    if q1 >= 3.0 and y > 0.0:  # RSR
        r = math.sqrt(q1)
        if _ccw_scalar(x, y - 1.0, -r, -1.0) > _TOL:
            return -umax
        return 0.0 if r - SQRT3 > _TOL else -umax
    # Inside: the least of R, LR (left meeting point first), LR (right), RLR, ties to _TIE keep the first.
    best = math.inf
    first = umax  # the target itself: stay on the loiter circle
    if abs(q1 - 3.0) <= _TOL:
        best = _ccw_scalar(x, y - 1.0, 0.0, -2.0)
        first = -umax if best > _TOL else umax
    yi = 0.25 * (q0 - 3.0)
    disc = 4.0 - (yi - 1.0) ** 2
    if disc >= -_TOL:
        xm = math.sqrt(max(disc, 0.0))
        for xi in (-xm, xm):
            tl = _cw_scalar(x, y + 1.0, xi, yi + 1.0)
            tr = _ccw_scalar(xi, yi - 1.0, 0.0, -2.0)
            if tl + tr < best - _TIE:
                best = tl + tr
                first = umax if tl > _TOL else (-umax if tl + tr > _TOL else umax)
    r1sq = q1 + 1.0
    if _G2_MIN <= r1sq <= 4.0 and best > math.pi:  # T_RLR > τ > π, so RLR cannot win otherwise
        s = _rlr_switch_scalar(r1sq)
        x1, y1, tau = _c1_scalar(s)
        t1 = _ccw_scalar(x, y - 1.0, x1, y1 - 1.0)
        if t1 + tau + s < best - _TIE:
            first = -umax if t1 > _TOL else umax
    return first
