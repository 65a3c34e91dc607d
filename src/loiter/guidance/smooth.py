"""The smooth stabilizing feedback of the paper's reference [3] (docs/theory.md §4).

Maillot, Boscain, Gauthier & Serres, "Lyapunov and minimum-time path planning for drones",
J. Dyn. Control Syst. 21 (2015). The law depends on ``x~`` only::

    k(x~) = umax                                          for x~ ≥ 0
          = a + (umax - a) / (1 + exp(1/(x~ + ε) + 1/x~))  for -ε < x~ < 0   (C∞ blend)
          = a                                             for x~ ≤ -ε

with ``ε > 0`` and ``a ∈ [-umax, umax)``; CCW: ``u = k(x~)``, CW: ``u = -k(x~)``. With
``V = x~² + (y~ + σ r)²``, ``V' = 2 x~ (1 - σ r u) ≤ 0``; equality holds exactly on ``x~ ≥ 0``, where
the flow rotates out of that half plane in finite time, and LaSalle gives global asymptotic
stability of the loiter. The exact blend is reconstructed (docs/theory.md §4), not copied from [3]; the tests
check the Lyapunov property it must have.

Caveat: the law is flat at the target and its linearisation there is a centre, so the distance to
the loiter decays only like ``1/ln t`` — do not expect exponential convergence from it.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from .._jit import jit
from .._vmath import exp
from ..units import Normalisation
from .base import LawBase
from .contract import LawKind, register

SMOOTH = 1


class SmoothLaw(LawBase):
    """The law of [3]: ``eps`` (normalised, > 0) and ``a`` (normalised turn rate in [-1, 1))."""

    law: Literal["smooth"] = "smooth"
    eps: float = Field(0.5, gt=0.0, allow_inf_nan=False)
    a: float = Field(-1.0, ge=-1.0, lt=1.0)

    def pack(self, norm: Normalisation, umax: float) -> tuple[int, np.ndarray]:
        p = self.base_params(umax)
        p[4], p[5] = self.eps, self.a
        return SMOOTH, p


@jit
def blend(x, eps, a, umax):
    """``k(x~)`` of [3] for the CCW loiter."""
    if x >= 0.0:
        return umax
    if x <= -eps:
        return a
    expo = (2.0 * x + eps) / (x * (x + eps))  # 1/(x + ε) + 1/x with one division
    if expo > 700.0:
        return a
    return a + (umax - a) / (1.0 + exp(expo))


@jit
def blend_slope(x, k, eps, a, umax):
    """``k'(x~)`` given the value ``k = k(x~)`` (no second exponential): with
    ``q = (k - a)/(umax - a) = 1/(1 + e^E)``, ``k' = (umax - a) q (1 - q) (1/(x~ + ε)² + 1/x~²)`` on the
    blend, 0 outside it — written with one division. Its maximum is ``2 (umax - a)/ε²`` (at
    ``x~ = -ε/2``). Branch-free."""
    inside = -eps < x < 0.0
    xs = x if inside else -0.5 * eps  # keeps the unused branch finite
    d = xs + eps
    x2 = xs * xs
    d2 = d * d
    val = (k - a) * (umax - k) * (x2 + d2) / ((umax - a) * (x2 * d2))
    return val if inside else 0.0


@jit
def loop_rate(p, z2, z3, u):
    """``|∂ẑ2'/∂ẑ2|`` through the law, ``k'(ẑ2) |ẑ3|``: the estimate's along-track rate is
    ``ẑ2' = u ẑ3 + ...`` with ``u = σ k(ẑ2)``, so this is the eigenvalue of the law's (rank-one) block
    of the loop's Jacobian — the stiffness the law adds (``u``: the law's command at ``ẑ``)."""
    a = p[5] * p[1]
    return blend_slope(z2, p[0] * u, p[4], a, p[1]) * abs(z3)


@jit
def control(p, z2):
    """``u = σ k(ẑ2)`` with ``p = [σ, u_loiter, ·, ·, ε, a, ...]``; the law's ``umax`` is the loiter
    turn rate (it flies the loiter circle at its own full turn)."""
    return p[0] * blend(z2, p[4], p[5] * p[1], p[1])


register(LawKind(SMOOTH, "smooth", "estimate", control, ("z2",), loop_rate, ("z2", "z3"), config=SmoothLaw))
