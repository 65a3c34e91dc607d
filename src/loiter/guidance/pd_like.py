"""The PD-like range/range-rate law of Dong, You, Xie & Hu (a baseline).

Dong, You, Xie & Hu, arXiv:2002.06507 (2020; reference as listed in docs/theory.md §11.3, not re-read here).
**Reconstructed form** (docs/theory.md §11.3: a reconstruction; the tests check that it converges)::

    u = σ sat(v/R0 + k_d ρ' + sat(k_p (ρ - R0), c), umax)

(normalised: ``v = R0 = 1``). The feed-forward ``v/R0`` flies the loiter circle; the PD terms pull
the range onto it. Only the proportional term is saturated: saturating the whole PD term instead
gives a far-field limit cycle once ``u`` saturates (docs/theory.md §11.3).

Near the circle, with ``e = ρ - 1``: ``e'' + k_d e' + (1 + k_p) e = 0``. Far away the vehicle
closes at the range rate ``ρ' = -(1 + c)/k_d``, which exists only for ``k_d > 1 + c`` (checked on
creation); otherwise the vehicle circles far away for ever.

What it measures: ``ρ`` and ``ρ'`` only, read from the estimate (``ρ = sqrt(ẑ1)``, ``ρ' = ẑ2/ρ``),
so it runs with any observer. CW is the mirror ``u -> -u``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from .._jit import jit
from ..units import Normalisation
from ._util import range_and_rate, range_rate_slope, sat
from .base import LawBase
from .contract import LawKind, register

PD_LIKE = 12


class PDLikeLaw(LawBase):
    """Dong–You–Xie–Hu PD-like law (range and range rate only; reconstructed).

    Parameters
    ----------
    kd : float
        Range-rate gain ``k_d`` (normalised, per loiter radius), > 0; must exceed ``1 + c``.
    kp : float
        Range gain ``k_p`` (normalised, ``v/R²``), > 0.
    c : float
        Saturation of the proportional term (normalised turn rate, in loiter rates), in (0, 1].

    Notes
    -----
    The form is reconstructed from the literature (docs/theory.md §11.3, unverified): Dong, You, Xie & Hu,
    arXiv:2002.06507.
    """

    law: Literal["pd_like"] = "pd_like"
    kd: float = Field(2.0, gt=0.0, allow_inf_nan=False)
    kp: float = Field(1.0, gt=0.0, allow_inf_nan=False)
    c: float = Field(0.5, gt=0.0, le=1.0)

    @model_validator(mode="after")
    def _far_field_capture(self):
        if self.kd <= 1.0 + self.c:
            raise ValueError(f"kd ({self.kd:g}) must exceed 1 + c ({1.0 + self.c:g}): otherwise the "
                             "vehicle never closes on the target from far away")
        return self

    def pack(self, norm: Normalisation, umax: float) -> tuple[int, np.ndarray]:
        p = self.base_params(umax)
        p[4], p[5], p[6] = self.kd, self.kp, self.c
        return PD_LIKE, p


@jit
def control(p, z1, z2):
    """``u = σ sat(1 + k_d ρ' + sat(k_p (ρ - 1), c), umax)``;
    ``p = [σ, 1, umax, ·, k_d, k_p, c, ...]``."""
    rho, drho = range_and_rate(z1, z2)
    return p[0] * sat(p[1] + p[4] * drho + sat(p[5] * (rho - 1.0), p[6]), p[2])


@jit
def loop_rate(p, z1, z2, z3, u):
    """The stiffness the law adds through the estimate (module :mod:`loiter.guidance`,
    ``loop_rate``): ``k_d |ẑ3| / ρ`` where the command is not saturated, else 0 (``u``: the
    command here, unused)."""
    rho, drho = range_and_rate(z1, z2)
    inner = p[1] + p[4] * drho + sat(p[5] * (rho - 1.0), p[6])
    return p[4] * range_rate_slope(z1, z3) if abs(inner) < p[2] else 0.0


register(LawKind(PD_LIKE, "pd_like", "estimate", control,
                  ("z1", "z2"), loop_rate, ("z1", "z2", "z3"), config=PDLikeLaw))
