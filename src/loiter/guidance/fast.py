r"""A fast stabilising loiter law: globally asymptotically stable, exponentially stable at the
circle, and close to time-optimal from far away (the paper's second question of §4).

Coordinates (CCW, normalised: loiter radius 1, airspeed 1). With ``x̄ = x~``, ``ȳ = y~ + 1``,
``ζ = (x̄, ȳ)`` are the body-frame coordinates of the centre ``c`` of the drone's *left* turning
circle (radius 1) relative to the target, and the loiter is ``ζ = 0``. With ``w = 1 - u``
(paper eq. 5)::

    x̄' = w + (1 - w) ȳ,     ȳ' = -(1 - w) x̄

(``c`` moves at speed ``w`` along the heading while the body frame turns at ``u``). ``V = x̄² + ȳ²
= |c - target|²`` is the Lyapunov function of [3] (docs/theory.md §4), ``V' = 2 x̄ (1 - u)``.

The law
-------
With ``k1 = λs + λf``, ``k2 = 1 - λs λf`` (``λs ≤ λf`` the local rates), ``b`` the capture offset,
``c1 = 1 + |k2| b``, ``x_t`` the turn-in distance and ``a`` the gain behind the target::

    L(x̄) = -b + (1 + b) clip((-x̄ - x_t/2) / (x_t/2), 0, 1)          the guidance line ȳ = L(x̄)
    s    = max(k1 x̄, -c1) + (c1 - 1) + k2 (ȳ - L(x̄)) / max(1, -x̄)
    g    = 1 + k1 x̄ (1 + x̄² + ȳ²)   if x̄ < 0,      1 + a x̄   if x̄ ≥ 0
    u    = clip(max(min(1, 1 + s), g), -umax, umax)                  (CW: u = -u_ccw(x~, -y~))

Only saturations (``min``/``max``) and one division: no ``exp``, ``tanh`` or ``atan2``.

What each piece does:

* **far ahead** (``x̄ < -x_t``): ``L = 1``, i.e. ``y~ = 0`` — straight at the target, the singular
  arc of the synthesis — and ``u = k2 (ȳ - 1)/|x̄|`` is a proportional law on the bearing of the
  target (gain ``|k2|``), saturated at ``±umax``: from a wrong heading the drone turns at full rate
  towards the target, as the optimal L or R arc does;
* **turn-in** (``x_t > -x̄ > x_t/2``): the line slides to ``ȳ = -b``, a tangent of the circle of
  radius ``1 + b``: the drone veers right, as the final R arc of the synthesis does from ``√3``;
* **capture** (``|x̄| < c1/k1``): ``s = k1 x̄ + k2 ȳ``: the inner linear law brakes ``c`` onto the
  target along the slow eigenvector of its linearisation (below); the offset ``b`` makes ``c``
  arrive on the side of the fast eigenvector from which that eigenvector attracts;
* **behind** (``x̄ > 0``): ``u = min(umax, 1 + a x̄) ≥ 1``: turn left, harder when the vehicle can
  (``umax > 1``). With ``umax = 1`` this is the full left turn of [3];
* ``g`` keeps the law continuous at ``x̄ = 0`` (``u → 1``) and forces ``u ≥ 1 + k1 x̄ (1 + D²)``
  in front; the factor ``1 + D²`` narrows, far from the target, the strip along ``x̄ = 0`` where
  this bound turns the drone left with the target abeam on the right.

Proof sketch
------------
*Bounded command.* The final ``clip`` gives ``|u| ≤ umax`` (the vehicle's, ``p[2]``).

*Lyapunov function.* ``V = x̄² + ȳ²``, ``V' = 2 x̄ (1 - u)``. For ``x̄ < 0`` both arguments of the
``max`` are ``≤ 1`` (``g < 1``), so ``u ≤ 1`` and ``V' ≤ 0``; for ``x̄ > 0``, ``g ≥ 1`` so
``u ≥ min(umax, 1) = 1`` and ``V' ≤ 0``; at ``x̄ = 0``, ``u = 1``. So ``V`` never increases,
whatever the parameters.

*Global asymptotic stability (LaSalle).* ``V`` is radially unbounded, so trajectories are bounded.
``V' = 0`` only where ``x̄ = 0`` or ``u = 1``; where ``u = 1`` the flow is the rotation
``ζ' = (ȳ, -x̄)``, so an invariant set inside ``{V' = 0}`` is a union of circles ``|ζ| = r`` on which
``u ≡ 1``. Every such circle has a point with ``x̄ < 0`` and ``u < 1``: for small ``r`` the point
``(-r, 0)``, where ``s = max(-k1 r, -c1) < 0`` (for ``r < min(1, x_t/2)``); for larger ``r`` the
point where the circle crosses the guidance line ``ȳ = L(x̄)`` with ``x̄ < -(c1 - 1)/k1`` (it
exists by continuity: ``x̄² + L(x̄)²`` goes from ``r*² < r²`` there to ``∞``), where
``s = max(k1 x̄, -c1) + c1 - 1 < 0``. So the only invariant set is ``ζ = 0``: the CCW loiter is
globally asymptotically stable. (The two cases cover every ``r > 0`` because the validator checks
``r* = ((c1 - 1)²/k1² + b²)^½ < min(1, x_t/2)``: circles with ``r ≤ r*`` use the first point,
those with ``r > r*`` the second.)

*Local exponential rate.* For ``|ζ|`` small (``|x̄| < min(c1/k1, x_t/2, 1)``) the law is, to first
order, positively homogeneous of degree 1 and piecewise linear: ``ζ' = A_i ζ`` on four sectors,

* ``S2`` (``ȳ < 0``, ``k1 x̄ + k2 ȳ < 0``, a wedge of the third quadrant next to the ray
  ``φ = π``): ``u = 1 + k1 x̄ + k2 ȳ``, ``A = [[-k1, 1 - k2], [-1, 0]]``, characteristic polynomial
  ``λ² + (λs + λf) λ + λs λf``: eigenvalues ``-λs, -λf``, eigenvectors ``x̄ = λ ȳ``
  (slopes ``ȳ/x̄ = 1/λs`` and ``1/λf``, both inside ``S2``);
* ``S1`` (``ȳ < 0``, ``k1 x̄ + k2 ȳ ≥ 0``) and ``x̄ > 0`` if ``umax = 1``: ``u = 1``, the rotation;
* second quadrant: ``u = 1 + k1 x̄``, ``A = [[-k1, 1], [-1, 0]]`` (no eigenvector there);
* ``x̄ > 0`` if ``umax > 1``: ``u = 1 + a x̄``, ``A = [[-a, 1], [-1, 0]]``, a damped rotation for
  ``a < 2`` (no invariant ray).

The polar angle of ``ζ`` turns clockwise everywhere except in ``S2`` between the two eigenvectors,
where it turns towards the slow one; so every trajectory near the loiter enters ``S2`` on the
attracting side within one revolution and then converges along the slow eigenvector:
``|ζ(t)| ~ C e^{-λs t}``. The local rate is ``λs`` (default 3 loiter rates, against ``1/ln t`` for
[3]); the radius error ``ρ - 1`` decays at the same rate.

Why the corner at the loiter (and not a C¹ law): with ``umax = 1`` the loiter needs the full turn,
``u(0) = umax``, so a C¹ law has a maximum there, ``∇u(0) = 0``, and its linearisation is the
rotation ``x̄' = ȳ, ȳ' = -x̄``: a centre, as for [3]. Exponential stability at the minimum turn
radius therefore needs a law that is only Lipschitz at the loiter; this one is piecewise linear
there. (Within the laws for which ``V`` decreases, a differentiable law has ``w = -x̄ h(ζ)`` and
rate ``≤ 1``; the sector structure is what buys ``λs > 1``.) With a loiter radius above the minimum
turn radius (``umax > 1``) the same law uses the margin behind the target (``1 + a x̄`` up to
``umax``).

Measured (``loiter laws``, docs/laws.md; HALE vehicle, ``umax = 1``, RK4 at the engine's ``dt``):
from 64 fixed starts 2.5–10 R away, in state feedback, the time to stay within 1 % of the circle
is on average 1.16 × the minimum time of the synthesis (median 1.04), where the law of [3] never
holds 1 % within 600 R/v. The price of ``V``-monotonicity: behind the target on the right the law
turns left (``V`` may not increase) where the optimum turns right, and in front of the target it
never turns left harder than the loiter rate, which leaves a moving target's error at about
1.5–1.8 ``|v_T|/v`` R (tests/test_laws.py).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from .._jit import jit
from ..units import Normalisation
from ._util import ROTATION_STEP, rotation_slope
from .base import LawBase
from .contract import LawKind, register

FAST = 41


class FastLaw(LawBase):
    """Fast stabilising law: GAS, exponentially stable at the circle, near time-optimal far away.

    Parameters
    ----------
    rate : float
        ``λs``, the local exponential rate of the distance to the loiter (normalised: loiter rates
        ``v/R``), > 0.
    rate_fast : float
        ``λf ≥ λs``, the second eigenvalue of the capture sector (``λs λf > 1``). The larger, the
        wider the set of directions captured without a revolution, and the higher the gains
        (``k1 = λs + λf``, ``|k2| = λs λf - 1``).
    offset : float
        ``b`` (loiter radii), > 0: the approach line is a tangent of the circle of radius ``1 + b``.
    turn_in : float
        ``x_t`` (loiter radii), > 0: fly straight at the target until the along-heading distance
        to the target is ``x_t``, then veer onto the approach line by ``x_t/2``.
    behind_gain : float
        ``a`` in ``[0, 2)``: with the target behind, ``u = min(umax, 1 + a x~)``; only matters when
        the vehicle can turn harder than the loiter rate (``umax > 1``). Below 2 the local flow
        behind the target is a damped rotation, with no slow invariant ray.

    Notes
    -----
    Design and proof sketch in the module doc and docs/laws.md. CW is the mirror
    ``u = -u_ccw(x~, -y~)``. Reads ``(ẑ2, ẑ3)``.
    """

    law: Literal["fast"] = "fast"
    rate: float = Field(3.0, gt=0.0, allow_inf_nan=False)
    rate_fast: float = Field(6.0, gt=0.0, allow_inf_nan=False)
    offset: float = Field(0.02, gt=0.0, lt=1.0, allow_inf_nan=False)
    turn_in: float = Field(2.0, gt=0.0, allow_inf_nan=False)
    behind_gain: float = Field(1.0, ge=0.0, lt=2.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _consistent(self):
        if self.rate_fast < self.rate:
            raise ValueError(f"rate_fast ({self.rate_fast:g}) must be >= rate ({self.rate:g})")
        if self.rate * self.rate_fast <= 1.0:
            raise ValueError(f"rate*rate_fast ({self.rate * self.rate_fast:g}) must be > 1 "
                             "(the capture sector needs k2 = 1 - rate*rate_fast < 0)")
        k1, k2, c1 = self.gains()
        reach = math.hypot((c1 - 1.0) / k1, self.offset)
        if reach >= 1.0:
            raise ValueError(f"offset ({self.offset:g}) too large for these rates: the capture zone "
                             f"(radius {reach:.3g}) must be smaller than the loiter radius")
        if self.turn_in / 2.0 <= reach:
            raise ValueError(f"turn_in ({self.turn_in:g}) must be > {2.0 * reach:.3g} (twice the size of "
                             "the capture zone) for the stability argument")
        return self

    def gains(self) -> tuple[float, float, float]:
        """``(k1, k2, c1)``."""
        k1 = self.rate + self.rate_fast
        k2 = 1.0 - self.rate * self.rate_fast
        return k1, k2, 1.0 + abs(k2) * self.offset

    def pack(self, norm: Normalisation, umax: float) -> tuple[int, np.ndarray]:
        p = self.base_params(umax)
        k1, k2, c1 = self.gains()
        half = 0.5 * self.turn_in
        p[4], p[5], p[6], p[7], p[8], p[9], p[10] = k1, k2, c1, self.offset, half, 1.0 / half, self.behind_gain
        return FAST, p


@jit
def u_ccw(xt, yt, p):
    """The CCW law at the reduced state ``(x~, y~)``; ``p = [σ, 1, umax, ·, k1, k2, c1, b, x_t/2,
    2/x_t, a, ...]``."""
    k1, k2, c1 = p[4], p[5], p[6]
    xb = xt
    yb = yt + 1.0
    line = -p[7] + (1.0 + p[7]) * min(max((-xb - p[8]) * p[9], 0.0), 1.0)
    s = max(k1 * xb, -c1) + (c1 - 1.0) + k2 * (yb - line) / max(1.0, -xb)
    if xb < 0.0:
        g = 1.0 + k1 * xb * (1.0 + xb * xb + yb * yb)
    else:
        g = 1.0 + p[10] * xb
    u = max(min(1.0, 1.0 + s), g)
    return min(max(u, -p[2]), p[2])


@jit
def control(p, z2, z3):
    """``u = σ u_ccw(ẑ2, σ ẑ3)``."""
    s = p[0]
    return s * u_ccw(z2, s * z3, p)


def lyapunov(xt, yt, sign=1.0):
    """``V = x~² + (y~ + σ)²`` (normalised), non-increasing along every state-feedback trajectory."""
    xt, yt = np.asarray(xt, float), np.asarray(yt, float)
    return xt**2 + (yt + sign) ** 2


def sector_matrix(law: FastLaw) -> np.ndarray:
    """The matrix ``A`` of the capture sector ``S2`` (``ζ' = A ζ``), eigenvalues ``-λs, -λf``."""
    k1, k2, _ = law.gains()
    return np.array([[-k1, 1.0 - k2], [-1.0, 0.0]])


@jit
def loop_rate(p, z2, z3, u):
    """The stiffness the law adds through the estimate: its slope along the rotation of
    ``(ẑ2, ẑ3)`` that the command drives (``ẑ2' ∋ u ẑ3``, ``ẑ3' ∋ -u ẑ2``), by
    :func:`~loiter.guidance._util.rotation_slope` (the law is continuous and piecewise smooth;
    ``u``: the command here)."""
    d = ROTATION_STEP
    return rotation_slope(control(p, z2 - d * z3, z3 + d * z2), u, control(p, z2 + d * z3, z3 - d * z2))


register(LawKind(FAST, "fast", "estimate", control, ("z2", "z3"), loop_rate, ("z2", "z3"), config=FastLaw))
