"""The guiding vector field of Kapitanyuk, Proskurnikov & Cao, as flown by Paparazzi (a full-state
baseline).

Kapitanyuk, Proskurnikov & Cao, "A guiding vector-field algorithm for path-following control of
nonholonomic mobile robots", IEEE Trans. Control Syst. Technol. 26(4) (2018); the Paparazzi
autopilot's ``gvf`` module flies it. **Reconstructed form** (docs/theory.md §11.7: a reconstruction; the
tests check that it converges). For the circle as the level set ``φ(p) = |p|²/R0² - 1``, with
``n = ∇φ`` and ``E`` the rotation by +90° (CCW)::

    field = E n - k_e φ n

Its direction is the line of sight rotated by ``π/2 + atan(k_e φ)`` (the CCW tangent on the circle,
inward outside it, outward inside): ``θ_d = ψ + π/2 + atan(k_e φ)``. The heading is tracked with
the field's turn rate along the actual relative motion, computed analytically, and a term in the
sine of the heading error::

    u = σ sat(θ_d' + k_n sin(θ_d - θ), umax),    θ_d' = ψ' + k_e φ' / (1 + k_e² φ²),
    φ' = 2ρρ'/R0²

(``ψ' = (p × ṗ)/ρ²``). Unlike the Lyapunov field the GVF is singular at the target (``∇φ = 0``):
the turn rate it asks for grows without bound near the centre.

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

GVF = 15


class GVFLaw(LawBase):
    """Kapitanyuk guiding vector field for the circle (full state; reconstructed).

    Parameters
    ----------
    k_e : float
        Convergence gain of the field ``k_e`` (dimensionless: ``φ`` is normalised by ``R0²``), > 0.
    k_n : float
        Heading-tracking gain ``k_n`` (normalised, loiter rates), > 0.

    Notes
    -----
    Reconstructed from the literature (docs/theory.md §11.7, unverified): Kapitanyuk, Proskurnikov & Cao,
    IEEE TCST 26(4), 2018.
    """

    law: Literal["gvf"] = "gvf"
    k_e: float = Field(1.0, gt=0.0, allow_inf_nan=False)
    k_n: float = Field(2.0, gt=0.0, allow_inf_nan=False)

    def pack(self, norm: Normalisation, umax: float) -> tuple[int, np.ndarray]:
        p = self.base_params(umax)
        p[4], p[5] = self.k_e, self.k_n
        return GVF, p


@jit
def heading_error_and_rate(ke, xt, yt, va, vl):
    """``(wrap(θ_d - θ), θ_d')`` of the CCW field (R0 = 1) from the relative state."""
    rho, drho, vt = relative_range_rate(xt, yt, va, vl)
    if rho < RHO_FLOOR:
        return 0.0, 0.0
    phi = rho * rho - 1.0
    err = wrap(math.atan2(yt, xt) + 0.5 * math.pi + math.atan(ke * phi))
    rate = vt / rho + ke * 2.0 * rho * drho / (1.0 + (ke * phi) ** 2)
    return err, rate


@jit
def control(p, xt, yt, va, vl):
    """``u = σ sat(θ_d' + k_n sin(θ_d - θ), umax)``; ``p = [σ, 1, umax, ·, k_e, k_n, ...]``."""
    s = p[0]
    err, rate = heading_error_and_rate(p[4], xt, s * yt, va, s * vl)
    return s * sat(rate + p[5] * math.sin(err), p[2])


register(LawKind(GVF, "gvf", "truth", control, ("xt", "yt", "va", "vl"),
                  config=GVFLaw))
