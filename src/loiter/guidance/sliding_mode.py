"""The sliding-mode range-only law of Matveev, Teimoori & Savkin (a baseline).

Matveev, Teimoori & Savkin, Automatica 47 (2011) and IEEE CDC 2009 (range-only guidance of a
Dubins-car vehicle toward a target; references as listed in docs/theory.md §11.1, titles not checked here).
**Reconstructed form** (docs/theory.md §11.1: a reconstruction; the tests check that it converges)::

    u = σ umax sgn(ρ' + χ(ρ - R0)),   χ(z) = γ z for |z| ≤ δ,  γ δ sgn z beyond,

with the boundary-layer option ``sgn(·) -> sat(·/ε)``. Normalised (R0 = 1, airspeed 1): ``γ`` in
``v/R``, ``δ`` in loiter radii, ``ε`` in units of the airspeed.

What it measures: the range ``ρ`` and the range rate ``ρ'`` only — read from the estimate as
``ρ = sqrt(ẑ1)``, ``ρ' = ẑ2/ρ`` — so it runs with any observer (the super-twisting differentiator
:class:`~loiter.observers.SuperTwistingDifferentiator` is the natural one; the paper's observer
works too).

Why it works (CCW; CW is the mirror ``u -> -u``): with the target on the left (``y~ < 0``),
``ρ'' = y~²/ρ³ + u y~/ρ``, so a left turn lowers ``ρ'``: the surface ``S = ρ' + χ(ρ - R0) = 0`` is
attractive, and on it ``ρ`` tends to ``R0`` (exponentially, rate ``γ``, in the linear band; at the
constant closing speed ``γδ`` beyond it). With the target on the right the vehicle keeps turning
until the target is on its left. Conditions (normalised):

* ``γδ < 1`` — the commanded closing speed is below the airspeed (checked on creation);
* sliding needs the equivalent control (the ``u`` that keeps ``S' = 0``) to stay below ``umax``
  on the surface. At the circle it is the loiter rate 1, so there is no margin when the loiter
  radius is the minimum turn radius (``umax = 1``); use a larger radius. Outside the circle it is
  smaller; inside, at depth ``z ≤ δ``, it is ``sqrt(1 - γ²z²)/(1 - z) + γ² z / sqrt(1 - γ²z²)``,
  which bounds the useful ``γ, δ`` for a given ``umax``.

Limitations (measured, see tests/test_baselines.py):

* **A trap inside the circle.** On the circle of radius ``r_min = 1/umax`` about the target flown
  the *wrong* way at full turn, ``ρ' = 0`` and ``S = χ(r_min - 1) < 0``, so ``u = -σ umax`` for ever;
  an orbit whose centre is off by ``d`` has ``|ρ'| ≤ d`` and stays trapped while
  ``d < γ min(1 - r_min - d, δ)`` (``d < 0.23 R`` for the defaults at ``umax = 1.83``; measured:
  trapped at 0.2 R, escapes at 0.25 R). The PD-like law has no such orbit (its command is
  ``≥ 1 - c > 0`` wherever ``ρ' = 0`` inside the circle), nor has the tangent law (straight inside
  ``r_s``).
* **Chattering.** Bang-bang, it is saturated all the time. In the fixed-step engine most of the
  switching happens between the RK4 stages, so the per-step ``sign_changes`` metric undercounts
  it; the discrete sliding leaves a small outward bias (0.6 m at R = 200 m, dt = 0.05 s).
* **Noise.** Noise on ``ρ'`` averages ``sgn(S)`` like a boundary layer as wide as the noise, so the
  vehicle settles outside the circle: about 13 m (0.07 R) at R = 200 m with a 1 m, 10 Hz range
  and the default differentiator, where the smooth laws stay within 1 m on average.
* **Boundary layer.** ``ε > 0`` removes the chattering but leaves the steady offset ``e = ρ - 1``
  with ``e (1 + e) = ε / (γ umax)`` (on the circle ``umax S/ε = 1/ρ`` and ``ρ' = 0``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from .._jit import jit
from ..units import Normalisation
from ._util import range_and_rate, range_rate_slope, sat, sgn
from .base import LawBase
from .contract import LawKind, register

SLIDING_MODE = 10


class SlidingModeLaw(LawBase):
    """Matveev–Teimoori–Savkin sliding-mode law (range and range rate only; reconstructed).

    Parameters
    ----------
    gamma : float
        Slope ``γ`` of ``χ`` (normalised, ``v/R``), > 0: the exponential rate at which the range
        settles on the circle once on the sliding surface.
    delta : float
        Half-width ``δ`` of the linear band of ``χ`` (loiter radii), > 0; beyond it the vehicle
        closes at the constant speed ``γδ`` (must be < 1, the airspeed).
    eps : float
        Boundary layer ``ε ≥ 0`` (units of the airspeed): ``u = σ umax sat(S/ε)``; ``0`` is the
        pure bang-bang law ``σ umax sgn(S)``.

    Notes
    -----
    Needs a loiter radius larger than the minimum turn radius (``umax > 1`` normalised): on the
    circle the equivalent control is the loiter rate, and sliding needs a margin above it. The
    form is reconstructed from the literature (docs/theory.md §11.1, unverified): Matveev, Teimoori & Savkin,
    Automatica 47 (2011); CDC 2009.
    """

    law: Literal["sliding_mode"] = "sliding_mode"
    gamma: float = Field(1.0, gt=0.0, allow_inf_nan=False)
    delta: float = Field(0.5, gt=0.0, allow_inf_nan=False)
    eps: float = Field(0.0, ge=0.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _closing_speed_below_airspeed(self):
        if self.gamma * self.delta >= 1.0:
            raise ValueError(f"gamma*delta (the far-field closing speed, {self.gamma * self.delta:g} of "
                             "the airspeed) must be < 1: reduce gamma or delta")
        return self

    @property
    def discontinuous(self) -> bool:
        """The bang-bang law (``eps = 0``) switches: its runs' settle times are refined over the step
        (:func:`loiter.simulate.refine_discontinuous`, docs/theory.md §6.1); the boundary layer is
        continuous (its slope is stated to the step check instead)."""
        return self.eps == 0.0

    def pack(self, norm: Normalisation, umax: float) -> tuple[int, np.ndarray]:
        p = self.base_params(umax)
        p[4], p[5], p[6] = self.gamma, self.delta, self.eps
        return SLIDING_MODE, p


@jit
def chi(z, gamma, delta):
    """``χ(z) = γ z`` for ``|z| ≤ δ``, ``γ δ sgn z`` beyond."""
    return gamma * sat(z, delta)


@jit
def surface(p, z1, z2):
    """The sliding variable ``S = ρ' + χ(ρ - 1)`` from the estimate."""
    rho, drho = range_and_rate(z1, z2)
    return drho + chi(rho - 1.0, p[4], p[5])


@jit
def control(p, z1, z2):
    """``u = σ umax sgn(S)`` (or ``σ umax sat(S/ε)``) with ``p = [σ, 1, umax, ·, γ, δ, ε, ...]``."""
    s = surface(p, z1, z2)
    eps = p[6]
    if eps > 0.0:
        return p[0] * p[2] * sat(s / eps, 1.0)
    return p[0] * p[2] * sgn(s)


@jit
def loop_rate(p, z1, z2, z3, u):
    """The stiffness the law adds through the estimate: inside the boundary layer
    (``ε > 0``, ``|S| < ε``) its slope ``umax/ε · |∂S/∂θ| = umax/ε · |ẑ3|/ρ``; 0 elsewhere — in
    particular for the bang-bang law (``ε = 0``), whose switch is a jump of the command, not an
    eigenvalue (the step sets the size of its chattering, not its stability)."""
    eps = p[6]
    if not eps > 0.0 or not abs(surface(p, z1, z2)) < eps:
        return 0.0
    return p[2] / eps * range_rate_slope(z1, z3)


register(LawKind(SLIDING_MODE, "sliding_mode", "estimate", control,
                  ("z1", "z2"), loop_rate, ("z1", "z2", "z3"), config=SlidingModeLaw))
