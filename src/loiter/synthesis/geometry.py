"""Constants, angles, input normalisation and the RLR switching curve ``C1`` (normalised CCW).

The pieces shared by the closed form (:mod:`loiter.synthesis.closed_form`) and the feedback
(:mod:`loiter.synthesis.feedback`); the construction of ``C1`` is in the package docstring
(:mod:`loiter.synthesis`). The scalar functions are compiled (numba) and callable from kernels.
"""

from __future__ import annotations

import math

import numpy as np

from loiter._jit import jit
from loiter.dynamics import direction_sign
from loiter.errors import ConfigError

TWO_PI = 2.0 * math.pi
SQRT3 = math.sqrt(3.0)
#: Tolerance (normalised units) for "on Γ" and for dropping zero-length arcs.
_TOL = 1e-12
#: Inside the disks, a candidate word replaces the current best only if faster by more than this.
#: Exact ties (the triple points on the axis, C1, K) are then broken by a fixed priority rather
#: than by the last bit of a libm call, so the numpy and numba laws agree everywhere.
_TIE = 1e-9
#: Newton steps for the RLR switching time, started from a 64-interval table (error < 1e-14).
_NEWTON = 3


def _py(fn):
    """The Python function behind a compiled one (itself when numba's JIT is disabled)."""
    return getattr(fn, "py_func", fn)


# --------------------------------------------------------------------------------------------
# The switching curve C1 of the RLR extremals (scalar, numba-compatible).
# --------------------------------------------------------------------------------------------
@jit
def _c1_scalar(s):
    """Return ``(x1, y1, tau)``: the R->L switching point ``P1(s)`` and the L-arc time ``τ(s)``."""
    gam = math.atan2(2.0 * math.cos(s) - 1.0, 2.0 * math.sin(s))
    ang = 0.5 * s + 2.0 * gam
    rho = 4.0 * math.sin(0.5 * s)
    return -rho * math.cos(ang), rho * math.sin(ang) - 1.0, TWO_PI - 2.0 * gam


@jit(hot=False)
def _c1_array(s):
    x, y, tau = np.empty(s.size), np.empty(s.size), np.empty(s.size)
    for i in range(s.size):
        x[i], y[i], tau[i] = _c1_scalar(s[i])
    return x, y, tau


def _c1(s):
    """:func:`_c1_scalar` over an array of any shape (the same compiled code, not a copy)."""
    s = np.asarray(s, float)
    return tuple(a.reshape(s.shape) for a in _c1_array(s.ravel()))


@jit
def _g2_scalar(s):
    """``g2(s) = |P1(s) - (0, 1)|² = ρ² - 4ρ sin(s/2 + 2γ) + 4`` (``ρ = 4 sin(s/2)``) and ``dg2/ds``.

    ``γ' = (2 cos s - 4)/(5 - 4 cos s)``.
    """
    rho, drho, cs = 4.0 * math.sin(0.5 * s), 2.0 * math.cos(0.5 * s), math.cos(s)
    ang = 0.5 * s + 2.0 * math.atan2(2.0 * cs - 1.0, 2.0 * math.sin(s))
    dang = 0.5 + 2.0 * (2.0 * cs - 4.0) / (5.0 - 4.0 * cs)
    sa = math.sin(ang)
    slope = 2.0 * rho * drho - 4.0 * drho * sa - 4.0 * rho * math.cos(ang) * dang
    return rho * (rho - 4.0 * sa) + 4.0, slope


def _c1_apex():
    """Golden-section minimum of ``g2`` on ``(0, π/3)``: returns ``(s*, g_min²)``."""
    def g2(s):
        return _py(_g2_scalar)(s)[0]

    k = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = 0.1, 1.0
    for _ in range(80):
        c, d = b - k * (b - a), a + k * (b - a)
        if g2(c) < g2(d):
            b = d
        else:
            a = c
    s = 0.5 * (a + b)
    return s, g2(s)


_S_STAR, _G2_MIN = _c1_apex()
_G2_SPAN = 4.0 - _G2_MIN


def _rlr_table(m=64):
    """``s`` at ``θ = kπ/m``, where ``g2(s) = g_min² + (4 - g_min²)(1 + cos θ)/2`` (bisection).

    ``g2`` is quadratic in ``s`` at both ends of ``[0, s*]``, so ``s(θ)`` is smooth there and a
    linear interpolant of the table is a good start for Newton's method.
    """
    table = np.empty(m + 1)
    for k in range(m + 1):
        q = _G2_MIN + _G2_SPAN * 0.5 * (1.0 + math.cos(math.pi * k / m))
        lo, hi = 0.0, _S_STAR
        for _ in range(64):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _py(_g2_scalar)(mid)[0] > q else (lo, mid)
        table[k] = 0.5 * (lo + hi)
    table[0], table[m] = 0.0, _S_STAR
    return table


_S_TABLE = _rlr_table()
_N_TABLE = _S_TABLE.size - 1
_D_THETA = math.pi / _N_TABLE


@jit
def _rlr_switch_scalar(r1sq):
    """The ``s ∈ [0, s*]`` with ``g2(s) = r1sq``: Newton on ``θ(g2(s)) = θ(r1sq)`` from the table."""
    theta = math.acos(min(max(2.0 * (r1sq - _G2_MIN) / _G2_SPAN - 1.0, -1.0), 1.0))
    x = theta / _D_THETA
    k = min(int(x), _N_TABLE - 1)
    s = _S_TABLE[k] + (_S_TABLE[k + 1] - _S_TABLE[k]) * (x - k)
    for _ in range(_NEWTON):
        g, dg = _g2_scalar(s)
        c = min(max(2.0 * (g - _G2_MIN) / _G2_SPAN - 1.0, -1.0), 1.0)
        sn = math.sqrt(1.0 - c * c)
        if sn > 0.0 and dg < 0.0:  # dθ/ds = -(2/span) dg/sn
            s = min(max(s + (math.acos(c) - theta) * sn * _G2_SPAN / (2.0 * dg), 0.0), _S_STAR)
    return s


@jit(hot=False)
def _rlr_switch_array(r1sq):
    out = np.empty(r1sq.size)
    for i in range(r1sq.size):
        out[i] = _rlr_switch_scalar(r1sq[i])
    return out


def _rlr_switch(r1sq):
    """:func:`_rlr_switch_scalar` over an array of any shape (the same compiled code)."""
    r1sq = np.asarray(r1sq, float)
    return _rlr_switch_array(r1sq.ravel()).reshape(r1sq.shape)


# --------------------------------------------------------------------------------------------
# Angles and candidate plans (vectorised, normalised CCW).
# --------------------------------------------------------------------------------------------
def _ccw_angle(ax, ay, bx, by):
    """Counter-clockwise angle in ``[0, 2π)`` that turns vector ``a`` onto vector ``b``."""
    a = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
    return np.where(a < 0.0, a + TWO_PI, a)


def _cw_angle(ax, ay, bx, by):
    """Clockwise angle in ``[0, 2π)`` that turns vector ``a`` onto vector ``b``."""
    a = -np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
    return np.where(a < 0.0, a + TWO_PI, a)


# Kinds of candidate plans returned by _plan_ccw.


# --------------------------------------------------------------------------------------------
# Input handling.
# --------------------------------------------------------------------------------------------
def _normalise(xt, yt, r, direction):
    """Broadcast, scale by ``r`` and mirror CW to CCW; returns ``(x, y, shape, sign)``."""
    if not (np.isfinite(r) and r > 0.0):
        raise ConfigError(f"turn radius r must be a positive finite number, got {r!r}")
    sign = direction_sign(direction)
    x, y = np.broadcast_arrays(np.asarray(xt, dtype=float), np.asarray(yt, dtype=float))
    inv = 1.0 / r  # multiply (as u_star_scalar does with umax) so both laws see the same numbers
    return (x * inv).ravel(), (sign * y * inv).ravel(), x.shape, sign


def _mirror_word(word: str) -> str:
    return word.translate(str.maketrans("LR", "RL"))

