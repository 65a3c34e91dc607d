"""The tangent-seeking range/range-rate law of Cao, Muse, Casbeer & Kingston (a baseline).

Cao, Muse, Casbeer & Kingston, "Circumnavigation of an unknown target using UAVs with range and
range rate measurements", IEEE CDC 2013 (arXiv:1308.6250); Cao, "UAV circumnavigating an unknown
target under a GPS-denied environment with range-only measurements", arXiv:1404.3221 (2014), which
replaces the measured range rate by a sliding-mode estimate from the range alone.
**Reconstructed form** (docs/theory.md §11.2: a reconstruction; the tests check that it converges)::

    u = σ k (ρ' + sqrt(ρ² - r_s²)/ρ)   for ρ > r_s,     u = 0   for ρ ≤ r_s

(normalised: airspeed 1, lengths in loiter radii). ``sqrt(ρ² - r_s²)/ρ`` is the cosine of the angle
between the line of sight and a tangent to the circle of radius ``r_s``, and ``-ρ'`` the cosine of
the angle between the heading and the line of sight, so the law steers onto the tangent of that
circle. On a circle of radius ``ρ`` (``ρ' = 0``) it commands ``k sqrt(ρ² - r_s²)/ρ``, which equals the
circle's rate ``1/ρ`` at ``ρ² = r_s² + 1/k²``: the flown radius. Loiter picks ``r_s = sqrt(1 - 1/k²)``
so that this is the loiter radius, which needs ``k > 1``.

Near the circle, with ``e = ρ - 1``: ``e'' + k e' + k² e = 0`` (natural rate ``k``, damping ½).

What it measures: ``ρ`` and ``ρ'`` only, read from the estimate (``ρ = sqrt(ẑ1)``, ``ρ' = ẑ2/ρ``),
so it runs with any observer. CW is the mirror ``u -> -u``. The command is saturated at the
vehicle's ``umax``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from .._jit import jit
from ..units import Normalisation
from ._util import range_and_rate, range_rate_slope, sat
from .base import LawBase
from .contract import LawKind, register

TANGENT = 11


class TangentLaw(LawBase):
    """Cao–Muse–Casbeer–Kingston tangent-seeking law (range and range rate only; reconstructed).

    Parameters
    ----------
    k : float
        Gain (normalised, per loiter radius), > 1. It sets the inner radius
        ``r_s = R sqrt(1 - 1/k²)`` whose tangent the law seeks, and the local rate ``k v/R`` of the
        radius error (damping ratio ½).

    Notes
    -----
    The form is reconstructed from the literature (docs/theory.md §11.2, unverified): Cao, Muse, Casbeer &
    Kingston, IEEE CDC 2013, arXiv:1308.6250; range-only variant: Cao, arXiv:1404.3221.
    """

    law: Literal["tangent"] = "tangent"
    k: float = Field(2.0, gt=1.0, allow_inf_nan=False)

    def pack(self, norm: Normalisation, umax: float) -> tuple[int, np.ndarray]:
        p = self.base_params(umax)
        p[4] = self.k
        p[5] = math.sqrt(1.0 - 1.0 / self.k**2)  # r_s: the flown radius sqrt(r_s² + 1/k²) is 1
        return TANGENT, p


@jit
def control(p, z1, z2):
    """``u = σ sat(k (ρ' + sqrt(ρ² - r_s²)/ρ), umax)`` outside ``r_s``, else 0;
    ``p = [σ, 1, umax, ·, k, r_s, ...]``."""
    rho, drho = range_and_rate(z1, z2)
    rs = p[5]
    if rho <= rs:
        return 0.0
    return p[0] * sat(p[4] * (drho + math.sqrt(rho * rho - rs * rs) / rho), p[2])


@jit
def loop_rate(p, z1, z2, z3, u):
    """The stiffness the law adds through the estimate: ``k |ẑ3| / ρ`` outside ``r_s`` where the
    command is not saturated, else 0. (The jump of the command at ``ρ = r_s`` is in the range, which
    the body frame's rotation does not move: no eigenvalue.)"""
    rho, drho = range_and_rate(z1, z2)
    rs = p[5]
    if rho <= rs or abs(p[4] * (drho + math.sqrt(rho * rho - rs * rs) / rho)) >= p[2]:
        return 0.0
    return p[4] * range_rate_slope(z1, z3)


register(LawKind(TANGENT, "tangent", "estimate", control,
                  ("z1", "z2"), loop_rate, ("z1", "z2", "z3"), config=TangentLaw))
