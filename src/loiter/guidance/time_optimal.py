"""The time-optimal feedback ``u*(x~, y~)`` of the reduced system as a guidance law (paper §4).

The synthesis itself (the paper's Figure 1, docs/theory.md §6) lives in :mod:`loiter.synthesis`; this law
flies its compiled scalar form :func:`loiter.synthesis.feedback.u_star_scalar` on the estimate
``(ẑ2, ẑ3) = (x̂~, ŷ~)``: the first control of the minimum-time word from the estimated state,
``+umax`` (L), ``0`` (S, the singular arc: straight at the target) or ``-umax`` (R). CCW:
``u = u*(x~, y~)``; CW is the mirror ``u = -u*(x~, -y~)``.

The turn limit of the synthesis is the **loiter rate** ``p[1]`` (1 normalised), not the vehicle's:
the synthesis of [3] is the minimum time to join a circle whose radius *is* the minimum turn
radius. With a loiter radius larger than the vehicle's minimum turn radius (``umax > 1``) the law
is time-optimal among commands ``|u| ≤ 1`` only (the minimum-time problem to a wider circle with a
tighter turn is a different synthesis).

Regularisation ``delta`` (loiter radii, ``≥ 0``): the boundary layers of
:func:`loiter.synthesis.optimal_feedback` — ``u = -clip(y~/δ)`` across the singular arc, linear
blends across the arcs of ``Γ`` on which the exact closed loop slides, and a plain R arc just inside
the barrier. ``delta = 0`` is the exact, discontinuous law.

What it does in the loop (measured, see docs/laws.md and :mod:`loiter.analysis.laws`):

* it *reaches* the loiter point in ``min_time`` (tested to ``3 dt`` at ``dt = 1e-3``), but it is
  not a loiter law. ``T`` is discontinuous at the loiter point (points beside it need up to
  ``2π``), so the miss of a fixed-step arrival (a few hundredths of R at ``dt ≈ 0.01``: the last R
  arc closes at speed 2 and slides on ``Γ``) is corrected by flying an offset circle and another R
  arc, up to a revolution later, and the drone ends on a slightly offset orbit; with ``delta`` the
  offset is about ``delta``. Whether it then holds a 1 % band depends on ``dt`` and ``delta``;
* on the singular arc and on ``Γ`` the exact law chatters (a sign change per step); with the
  observer the switching happens on the *estimated* curves, and range noise makes it chatter
  everywhere near them.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from .._config import Frequency
from .._jit import jit
from ..synthesis.feedback import u_star_scalar
from ..units import Normalisation
from ._util import ROTATION_STEP, rotation_slope
from .base import I_SAMPLE, LawBase
from .contract import LawKind, register

TIME_OPTIMAL = 40


class TimeOptimalLaw(LawBase):
    """The time-optimal feedback of the reduced system (paper §4, Figure 1).

    Parameters
    ----------
    delta : float
        Boundary-layer width (normalised: loiter radii), ``≥ 0``; ``0`` is the exact law. See
        :func:`loiter.synthesis.optimal_feedback` for the four layers.
    rate : frequency [Hz] ≥ 0
        The guidance rate: the command is computed from the estimate every ``1/rate`` seconds and
        held in between (an autopilot's guidance loop); the sample period must be a whole multiple
        of ``run.dt`` (dt and dt/2 then fly the same sampled system). ``0`` (default) evaluates
        the law at every RK4 stage, where a switch falls where the step puts it. Neither makes the
        law's settle times step-converged (measured, docs/theory.md §6.1: the sampled boundary
        layers are unstable discrete loops; the exact law at 20 Hz never holds a 1 % band), so the
        law table and the compare suite fly it per stage, with the engine's step refinement of
        discontinuous components (:attr:`discontinuous`).

    Notes
    -----
    Reads ``(ẑ2, ẑ3)``, the estimate of ``(x~, y~)`` (the truth with the ``state_feedback``
    observer). Its turn limit is the loiter rate, see the module doc.
    """

    law: Literal["time_optimal"] = "time_optimal"
    delta: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    rate: Frequency = Field(0.0, ge=0.0)

    @property
    def discontinuous(self) -> bool:
        """Always: the exact law jumps on the switching curves, and its boundary layers (``delta >
        0``) keep the jumps of the cut loci and the plain R arc inside the barrier; its runs' settle
        times are refined over the step (:func:`loiter.simulate.refine_discontinuous`,
        docs/theory.md §6.1)."""
        return True

    @property
    def sample_period(self) -> float:
        """The guidance sample period [s] (``0``: the command is evaluated at every RK4 stage)."""
        return 1.0 / self.rate if self.rate > 0.0 else 0.0

    def pack(self, norm: Normalisation, umax: float) -> tuple[int, np.ndarray]:
        p = self.base_params(umax)
        p[4] = self.delta
        p[I_SAMPLE] = self.sample_period / norm.time
        return TIME_OPTIMAL, p


@jit
def control(p, z2, z3):
    """``u = σ u*(ẑ2, σ ẑ3)`` with ``p = [σ, u_loiter, ·, ·, δ, ...]`` (the synthesis at the loiter rate)."""
    s = p[0]
    return s * u_star_scalar(z2, s * z3, p[1], p[4])


@jit
def loop_rate(p, z2, z3, u):
    """The stiffness the law adds through the estimate. The exact law (``δ = 0``) is piecewise
    constant: its derivative is 0 wherever it is defined, and its switches are jumps (chattering
    whose size the step sets), not eigenvalues — 0. With ``δ > 0`` the boundary layers are linear
    ramps of width ``δ`` (across the singular arc ``u = -clip(y~/δ)``, slope ``|x~|/δ`` along the
    rotation; across ``Γ``, ``2 |x~| / (δ |(x~, y~ ∓ 1)|)``): their slope along the rotation of
    ``(ẑ2, ẑ3)`` that the command drives, by :func:`~loiter.guidance._util.rotation_slope`, which reads
    the ramp inside a layer and 0 on the constant pieces and across the jumps between them."""
    if not p[4] > 0.0:
        return 0.0
    d = ROTATION_STEP
    return rotation_slope(control(p, z2 - d * z3, z3 + d * z2), u, control(p, z2 + d * z3, z3 - d * z2))


register(LawKind(TIME_OPTIMAL, "time_optimal", "estimate", control,
                  ("z2", "z3"), loop_rate, ("z2", "z3"), config=TimeOptimalLaw, sampled=True))
