"""The L1 loiter as flown by ArduPlane and legacy PX4 (a full-state baseline).

Park, Deyst & How, "A new nonlinear guidance logic for trajectory tracking", AIAA GNC 2004, with the
loiter modifications of the open-source autopilots. Written from the equations in docs/theory.md §11.5 only
(the autopilots' code is GPL and was not consulted); **reconstructed, unverified** against the
flight code. With period ``T`` and damping ``ζ``::

    ω = 2π/T,  Kx = ω²,  Kv = 2ζω,  K_L1 = 4ζ²,  L1 = ζ T V/π
    capture:  η = clip(atan2(v_t, -ρ'), ±π/2),      a_cap  = K_L1 V²/L1 sin η
    circle:   a_PD = Kx (ρ - R0) + Kv ρ'             (held ≥ 0 when outbound the wrong way:
                                                      ρ' > 0 and v_t < 0)
              a_circ = a_PD + v_t² / max(R0/2, ρ)
    a = min(a_cap, a_circ) outside the circle, a_circ inside;   u = σ sat(a / v_air, umax)

``V`` is the ground speed relative to the target, ``ρ'`` the range rate and ``v_t`` the tangential
speed (positive when circling in the loiter direction). The lateral acceleration ``a`` is flown as
a coordinated bank ``φ = atan(a/g)``, whose turn rate is ``g tan φ / v_air = a / v_air``.

What it measures: **full state** — the target's position and the vehicle's own velocity relative
to it (``xt, yt, va, vl``), i.e. more than the range-only laws: an upper bound for them. CW is the
mirror ``y~ -> -y~, v_l -> -v_l, u -> -u``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from .._config import Time
from .._jit import jit
from ..units import Normalisation
from ._util import relative_range_rate, sat
from .base import LawBase
from .contract import LawKind, register

L1 = 13


class L1Law(LawBase):
    """L1 loiter of ArduPlane / legacy PX4 (full state; reconstructed from docs/theory.md §11.5).

    Parameters
    ----------
    period : float
        L1 period ``T`` [s] (physical; ArduPlane's ``NAVL1_PERIOD``, default 17 s), > 0.
    damping : float
        L1 damping ratio ``ζ`` (default 0.75), in (0, 2].

    Notes
    -----
    Reconstructed from the equations of Park, Deyst & How (AIAA GNC 2004) and the loiter logic as
    summarised in docs/theory.md §11.5 (unverified against the autopilots' code, which is GPL and was not
    read). Needs the true relative position and velocity: an upper bound for range-only laws.
    """

    law: Literal["l1"] = "l1"
    period: Time = Field(17.0, gt=0.0)
    damping: float = Field(0.75, gt=0.0, le=2.0)

    def pack(self, norm: Normalisation, umax: float) -> tuple[int, np.ndarray]:
        p = self.base_params(umax)
        p[4] = self.period / norm.time
        p[5] = self.damping
        return L1, p


@jit
def lateral_acceleration(T, zeta, xt, yt, va, vl):
    """The L1 loiter's lateral-acceleration demand (normalised, CCW) from the relative state."""
    rho, drho, vt = relative_range_rate(xt, yt, va, vl)
    V = math.sqrt(va * va + vl * vl)
    omega = 2.0 * math.pi / T
    kx = omega * omega
    kv = 2.0 * zeta * omega
    # capture: K_L1 V² / L1 sin η with K_L1 = 4ζ², L1 = ζ T V / π
    eta = sat(math.atan2(vt, -drho), 0.5 * math.pi)
    a_cap = 4.0 * math.pi * zeta * V / T * math.sin(eta)
    a_pd = kx * (rho - 1.0) + kv * drho
    if drho > 0.0 and vt < 0.0:
        a_pd = max(a_pd, 0.0)
    a_circ = a_pd + vt * vt / max(0.5, rho)
    if rho > 1.0:
        return min(a_cap, a_circ)
    return a_circ


@jit
def control(p, xt, yt, va, vl):
    """``u = σ sat(a, umax)``; ``p = [σ, 1, umax, ·, T, ζ, ...]`` (airspeed 1: ``u = a``)."""
    s = p[0]
    return s * sat(lateral_acceleration(p[4], p[5], xt, s * yt, va, s * vl), p[2])


register(LawKind(L1, "l1", "truth", control, ("xt", "yt", "va", "vl"),
                  config=L1Law))
