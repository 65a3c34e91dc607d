"""The closed-form synthesis (package docstring, :mod:`loiter.synthesis`): minimum time, words, plans.

Candidate plans are built on normalised CCW points (:func:`_plan_ccw`); the public functions scale
by the turn radius ``r`` and mirror the clockwise loiter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from loiter.dynamics import direction_sign

from .geometry import (
    _G2_MIN,
    _TIE,
    _TOL,
    SQRT3,
    _c1,
    _ccw_angle,
    _cw_angle,
    _normalise,
    _rlr_switch,
)

__all__ = [
    "WORDS",
    "SwitchingPlan",
    "min_time",
    "optimal_trajectory",
    "optimal_word",
    "region_map",
    "switching_times",
]

#: Optimal words; :func:`region_map` codes index this tuple ("" is the target itself). For the
#: clockwise loiter exchange L and R.
WORDS = ("", "R", "SR", "LR", "RLR", "LSR", "RSR")


_R, _LR, _RLR, _LSR, _RSR = range(5)


def _plan_ccw(x, y):
    """Optimal arcs for normalised CCW points (1-D arrays).

    Returns ``(dur, ctl, kind)``: ``dur`` and ``ctl`` are ``(N, 3)``, the arc durations and controls
    in units of ``umax`` (``+1`` L, ``0`` S, ``-1`` R) with the final R arc always in the last slot
    (unused leading slots have zero duration); ``kind`` is one of ``_R, _LR, _RLR, _LSR, _RSR``.
    Outside the disks the word follows from the region, inside it is the least of R, LR (left
    meeting point first), LR (right), RLR; a later candidate must be faster by ``_TIE`` to win.
    """
    n = x.size
    dur = np.zeros((n, 3))
    ctl = np.zeros((n, 3))
    kind = np.zeros(n, dtype=np.int8)
    q0 = x * x + y * (y + 2.0)  # R0² - 1
    q1 = x * x + y * (y - 2.0)  # R1² - 1

    lsr = (q0 >= 3.0) & (y <= 0.0)
    rsr = (q1 >= 3.0) & (y > 0.0)
    inside = ~(lsr | rsr)

    xs, ys, r = x[lsr], y[lsr], np.sqrt(q0[lsr])
    dur[lsr] = np.stack([_cw_angle(xs, ys + 1.0, -r, 1.0), r - SQRT3, np.full(r.shape, math.pi / 3)], -1)
    ctl[lsr] = (1.0, 0.0, -1.0)
    kind[lsr] = _LSR
    xs, ys, r = x[rsr], y[rsr], np.sqrt(q1[rsr])
    dur[rsr] = np.stack([_ccw_angle(xs, ys - 1.0, -r, -1.0), r - SQRT3, np.full(r.shape, math.pi / 3)], -1)
    ctl[rsr] = (-1.0, 0.0, -1.0)
    kind[rsr] = _RSR

    xs, ys, a0, a1 = x[inside], y[inside], q0[inside], q1[inside]
    zero = np.zeros(xs.size)
    # R: on Γ, ride it to the target.
    best = np.where(np.abs(a1 - 3.0) <= _TOL, _ccw_angle(xs, ys - 1.0, 0.0, -2.0), np.inf)
    bdur = np.stack([zero, zero, best], -1)
    bctl = np.tile((0.0, 0.0, -1.0), (xs.size, 1))
    bkind = np.full(xs.size, _R, dtype=np.int8)

    def offer(t, arcs, controls, k):
        take = t < best - _TIE
        bdur[take] = np.stack(arcs, -1)[take]
        bctl[take] = controls
        bkind[take] = k
        return np.where(take, t, best)

    # LR: L to a meeting point with Γ, then R along Γ.
    yi = 0.25 * (a0 - 3.0)
    disc = 4.0 - (yi - 1.0) ** 2
    xm = np.sqrt(np.maximum(disc, 0.0))
    for xi in (-xm, xm):
        tl = _cw_angle(xs, ys + 1.0, xi, yi + 1.0)
        tr = _ccw_angle(xi, yi - 1.0, 0.0, -2.0)
        best = offer(np.where(disc >= -_TOL, tl + tr, np.inf), (zero, tl, tr), (0.0, 1.0, -1.0), _LR)
    # RLR: R to C1, L for τ(s), R along Γ for s.
    r1sq = a1 + 1.0
    ok = (r1sq >= _G2_MIN) & (r1sq <= 4.0)
    s = _rlr_switch(np.where(ok, r1sq, 4.0))
    x1, y1, tau = _c1(s)
    t1 = _ccw_angle(xs, ys - 1.0, x1, y1 - 1.0)
    offer(np.where(ok, t1 + tau + s, np.inf), (t1, tau, s), (-1.0, 1.0, -1.0), _RLR)
    dur[inside] = bdur
    ctl[inside] = bctl
    kind[inside] = bkind
    return dur, ctl, kind


def _compact(dur, ctl):
    """Drop the zero-length arcs of ``_plan_ccw`` plans and merge equal neighbours.

    An arc is dropped when shorter than ``_TOL``, except the final R arc, which is kept unless the
    whole plan is that short (the start is the target). Unused slots get duration 0 and control NaN.
    Returns ``(durations, controls, count)``.
    """
    n = dur.shape[0]
    out_d = np.zeros((n, 3))
    out_c = np.full((n, 3), np.nan)
    count = np.zeros(n, dtype=np.intp)
    rows = np.arange(n)
    total = dur.sum(axis=1)
    for k in range(3):
        keep = dur[:, k] > _TOL if k < 2 else total > _TOL
        last = np.maximum(count - 1, 0)
        merge = keep & (count > 0) & (out_c[rows, last] == ctl[:, k])
        add = keep & ~merge
        out_d[rows[merge], last[merge]] += dur[merge, k]
        out_d[rows[add], count[add]] = dur[add, k]
        out_c[rows[add], count[add]] = ctl[add, k]
        count += add
    return out_d, out_c, count


def _word_lut():
    """Map ``Σ_k digit_k 4^(2-k)`` (digits L = 3, S = 2, R = 1, none = 0) to the index in :data:`WORDS`."""
    lut = np.full(64, -1, dtype=np.int8)
    for code, word in enumerate(WORDS):
        digits = [{"L": 3, "S": 2, "R": 1}[c] for c in word] + [0] * (3 - len(word))
        lut[(digits[0] * 4 + digits[1]) * 4 + digits[2]] = code
    return lut


_WORD_LUT = _word_lut()


def _codes(out_c, count):
    """Word codes (indices into :data:`WORDS`) of compacted control rows."""
    key = np.zeros(count.shape, dtype=np.intp)
    for k in range(3):
        key = key * 4 + np.where(k < count, np.nan_to_num(out_c[:, k], nan=-2.0).astype(np.intp) + 2, 0)
    return _WORD_LUT[key]



def _mirror_word(word: str) -> str:
    return word.translate(str.maketrans("LR", "RL"))


# --------------------------------------------------------------------------------------------
# Public API: the closed-form synthesis.
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SwitchingPlan:
    """Open-loop time-optimal plan from each start point.

    Attributes
    ----------
    word : ndarray of str, shape ``S``
        Optimal word (e.g. ``"LSR"``); ``""`` at the target itself.
    durations : ndarray, shape ``S + (3,)``
        Time spent on each arc; ``0`` past the last arc.
    controls : ndarray, shape ``S + (3,)``
        Control on each arc, in ``{-umax, 0, +umax}``; ``NaN`` past the last arc.
    switch_times : ndarray, shape ``S + (2,)``
        Time (from the start) of the first and second switch; ``NaN`` when there are fewer.
    """

    word: np.ndarray
    durations: np.ndarray
    controls: np.ndarray
    switch_times: np.ndarray

    @property
    def total_time(self) -> np.ndarray:
        """Arrival time at the loiter point, equal to :func:`min_time`."""
        return self.durations.sum(axis=-1)


def switching_times(xt, yt, r=1.0, direction="ccw") -> SwitchingPlan:
    """Time-optimal arcs, switching times and controls from each point (closed form, module docstring).

    Parameters
    ----------
    xt, yt : array_like
        Moving-frame position (paper eq. 3), broadcast together.
    r : float
        Minimum turn radius (``umax = 1/r``); the speed is 1.
    direction : {"ccw", "cw"}
        Loiter direction; CW is the mirror ``(x~, y~, u) -> (x~, -y~, -u)``.

    Returns
    -------
    SwitchingPlan
    """
    x, y, shape, sign = _normalise(xt, yt, r, direction)
    d, c, count = _compact(*_plan_ccw(x, y)[:2])
    switches = np.cumsum(d[:, :2], axis=1)
    switches[np.arange(2)[None, :] >= count[:, None] - 1] = np.nan
    words = np.asarray(WORDS if sign > 0 else [_mirror_word(w) for w in WORDS])[_codes(c, count)]
    return SwitchingPlan(
        word=words.reshape(shape),
        durations=(r * d).reshape(shape + (3,)),
        controls=(sign * c / r + 0.0).reshape(shape + (3,)),
        switch_times=(r * switches).reshape(shape + (2,)),
    )


def min_time(xt, yt, r=1.0, direction="ccw") -> np.ndarray:
    """Minimum time to reach the loiter point (``(0, -r)`` CCW, ``(0, r)`` CW) from ``(x~, y~)``.

    Parameters
    ----------
    xt, yt : array_like
        Moving-frame position, broadcast together.
    r : float
        Minimum turn radius; ``T(x, y; r) = r T(x/r, y/r; 1)``.
    direction : {"ccw", "cw"}
        Loiter direction.

    Returns
    -------
    ndarray
        ``T``, shape of the broadcast inputs; ``0`` at the loiter point.

    Notes
    -----
    Closed form of the module docstring (LSR, RSR, LR, R and the RLR construction through ``C1``),
    checked against :func:`min_time_dubins` and :func:`min_time_hjb`.
    """
    x, y, shape, _ = _normalise(xt, yt, r, direction)
    return (r * _plan_ccw(x, y)[0].sum(axis=1)).reshape(shape)


def optimal_word(xt, yt, r=1.0, direction="ccw") -> np.ndarray:
    """Optimal control word per point (``"LSR"``, ``"RSR"``, ``"SR"``, ``"LR"``, ``"RLR"``, ``"R"``, ``""``).

    Zero-length arcs are dropped, so the singular arc gives ``"SR"``, the points of ``Γ`` from which
    riding it is optimal give ``"R"`` and the target gives ``""``. On the cut half line
    ``y~ = 0, x~ > √3 r`` (LSR and RSR tie) the word is ``"LSR"`` (``"RSR"`` for CW). Parameters as
    in :func:`min_time`.
    """
    return switching_times(xt, yt, r, direction).word


def region_map(xt_grid, yt_grid, r=1.0, direction="ccw") -> np.ndarray:
    """Optimal-word code on a grid: ``WORDS[code]`` is the word (L and R exchanged for CW).

    Parameters
    ----------
    xt_grid, yt_grid : array_like, 1-D
        Grid coordinates.
    r, direction
        As in :func:`min_time`.

    Returns
    -------
    ndarray of int8, shape ``(len(yt_grid), len(xt_grid))``
        Image layout (rows are ``y~``), ready for ``imshow(origin="lower")``.
    """
    xg, yg = np.meshgrid(np.asarray(xt_grid, float), np.asarray(yt_grid, float))
    x, y, shape, _ = _normalise(xg, yg, r, direction)
    _, c, count = _compact(*_plan_ccw(x, y)[:2])
    return _codes(c, count).reshape(shape)


def optimal_trajectory(xt0, yt0, r=1.0, direction="ccw", *, points_per_arc=64) -> np.ndarray:
    """The time-optimal path from one start point, integrated exactly arc by arc.

    Parameters
    ----------
    xt0, yt0 : float
        Start point in the moving frame.
    r, direction
        As in :func:`min_time`.
    points_per_arc : int
        Samples per arc (the start point of each arc included).

    Returns
    -------
    ndarray, shape ``(m, 2)``
        Polyline ``(x~, y~)`` from the start to the loiter point.
    """
    plan = switching_times(float(xt0), float(yt0), r, direction)
    sign = direction_sign(direction)
    x, y = float(xt0) / r, sign * float(yt0) / r
    pieces = [np.array([[x, y]])]
    for t_arc, u in zip(plan.durations / r, plan.controls * r * sign):
        if not np.isfinite(u):
            break
        t = np.linspace(0.0, t_arc, points_per_arc + 1)[1:]
        if u == 0.0:
            px, py = x + t, np.full_like(t, y)
        else:  # rotation by -u t about (0, -u)
            cy = -u
            c, s = np.cos(u * t), np.sin(u * t)
            px, py = c * x + s * (y - cy), -s * x + c * (y - cy) + cy
        pieces.append(np.stack([px, py], -1))
        x, y = px[-1], py[-1]
    path = np.concatenate(pieces)
    return np.stack([r * path[:, 0], sign * r * path[:, 1]], -1)
