"""The Lyapunov guidance vector field of Lawrence, Frew & Pisano (a full-state baseline).

Lawrence, Frew & Pisano, "Lyapunov vector fields for autonomous unmanned aircraft flight
control", J. Guid. Control Dyn. 31(5) (2008). **Reconstructed form** (docs/theory.md §11.6 marks it
unverified; the tests check that it converges). The desired velocity at relative position
``p = (x, y)``, ``ρ = |p|``::

    v_d = -(v/ρ) [x a + y b,  y a - x b],    a = (ρ² - R0²)/(ρ² + R0²),  b = 2ρR0/(ρ² + R0²)

(``a² + b² = 1``) has ``|v_d| = v`` everywhere and is the CCW tangent on the circle. Its direction
is a rotation of the line of sight: ``θ_d = ψ + π - φ(ρ)``, with ``ψ`` the bearing of the vehicle
seen from the target and ``φ(ρ) = atan2(2ρR0, ρ² - R0²) = 2 atan(R0/ρ)`` (π at the target, π/2 on
the circle, 0 far away). The heading command is tracked with a feed-forward of the field's turn rate::

    u = σ sat(θ_d' + k_θ wrap(θ_d - θ), umax),    θ_d' = ψ' + 2 R0 ρ' / (ρ² + R0²)

where ``θ_d'`` is the derivative of ``θ_d`` along the actual relative motion
(``ψ' = (p × ṗ)/ρ²``, ``ρ' = p·ṗ/ρ``), computed analytically from the true relative position and
velocity — no numerical differentiation.

Flyability: along the field the required turn rate is ``θ_d' = 4 R0³ v / (ρ² + R0²)²``, which is
``v/R0`` on the circle and ``4 v/R0`` at the target. So the field is **flyable everywhere only if
R0 ≥ 4 r_min** (``umax ≥ 4`` normalised); with a smaller radius it is flyable outside the circle
(where ``θ_d' ≤ v/R0``) and the turn command saturates inside it.

What it measures: **full state** (``xt, yt, va, vl``): an upper bound for range-only laws. CW is the
mirror ``y~ -> -y~, v_l -> -v_l, u -> -u``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from .._jit import jit
from ..units import Normalisation
from ._util import RHO_FLOOR, relative_range_rate, sat, wrap
from .base import LawBase
from .contract import LawKind, register

VECTOR_FIELD = 14


class VectorFieldLaw(LawBase):
    """Lawrence–Frew–Pisano Lyapunov guidance vector field (full state; reconstructed).

    Parameters
    ----------
    k_theta : float
        Heading-tracking gain ``k_θ`` (normalised, in loiter rates ``v/R`` per radian), > 0.

    Notes
    -----
    Flyable everywhere only if the loiter radius is at least 4 minimum turn radii (see the module
    doc). Reconstructed from the literature (docs/theory.md §11.6, unverified): Lawrence, Frew & Pisano,
    J. Guid. Control Dyn. 31(5), 2008.
    """

    law: Literal["vector_field"] = "vector_field"
    k_theta: float = Field(2.0, gt=0.0, allow_inf_nan=False)

    def pack(self, norm: Normalisation, umax: float) -> tuple[int, np.ndarray]:
        p = self.base_params(umax)
        p[4] = self.k_theta
        return VECTOR_FIELD, p


@jit
def heading_error_and_rate(xt, yt, va, vl):
    """``(wrap(θ_d - θ), θ_d')`` of the CCW field (R0 = 1) from the relative state."""
    rho, drho, vt = relative_range_rate(xt, yt, va, vl)
    if rho < RHO_FLOOR:
        return 0.0, 0.0
    err = wrap(math.atan2(yt, xt) + math.pi - 2.0 * math.atan(1.0 / rho))
    rate = vt / rho + 2.0 * drho / (rho * rho + 1.0)
    return err, rate


@jit
def control(p, xt, yt, va, vl):
    """``u = σ sat(θ_d' + k_θ wrap(θ_d - θ), umax)``; ``p = [σ, 1, umax, ·, k_θ, ...]``."""
    s = p[0]
    err, rate = heading_error_and_rate(xt, s * yt, va, s * vl)
    return s * sat(rate + p[4] * err, p[2])


register(LawKind(VECTOR_FIELD, "vector_field", "truth", control, ("xt", "yt", "va", "vl"),
                  config=VectorFieldLaw))
