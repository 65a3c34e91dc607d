"""Levant's super-twisting differentiator of the range: an observer of ``(ρ, ρ')``.

Levant, "Robust exact differentiation via sliding mode technique", Automatica 34(3) (1998). With
``f = ρ = sqrt(max(s, 0))`` from the squared-range measurement ``s`` (normalised)::

    w1' = -λ1 L^½ |w1 - f|^½ sgn(w1 - f) + w2,      w2' = -λ2 L sgn(w1 - f)

``w1 → ρ`` and ``w2 → ρ'`` in finite time, exactly, whenever ``|ρ''| ≤ L``; Levant's gains are
``λ1 = 1.5``, ``λ2 = 1.1``. For the Dubins vehicle ``ρ'' = y~²/ρ³ + u y~/ρ`` (normalised), so
``|ρ''| ≤ 1/ρ + umax``: on the loiter circle ``ρ'' = 0``, during the approach it is bounded by
``umax + 1`` for ``ρ ≥ 1`` and grows near the target. With noise of size ``ε`` on ``ρ`` the error is
``O(sqrt(L ε))`` on ``ρ'`` (Levant), so ``L`` should not be much larger than needed.

It knows nothing of the geometry: its estimate in the z-form the guidance laws read is
``ẑ = (w1², |w1| w2, 0)`` — ``ρ²``, ``x~ = ρρ'`` and no information on ``y~`` — so only laws of
the range and range rate (sliding mode, tangent, PD-like) can use it.

Numerics: the right-hand side is continuous but not Lipschitz at ``w1 = f`` (and ``w2'`` is
discontinuous), so there is no eigenvalue for the RK4 step check: :meth:`stiffness` returns an
empty array. A fixed step ``h`` (or a sampled measurement) leaves a chattering of size ``O(L h²)``
on ``w1`` and ``O(L h)`` on ``w2``, Levant's accuracy for discrete data — not an instability.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from .._config import Frozen
from .._jit import jit
from ..units import Normalisation
from .base import N_PARAMS

DIFFERENTIATOR = 10


class SuperTwistingDifferentiator(Frozen):
    """Levant's super-twisting differentiator of the range (states ``w1 ≈ ρ``, ``w2 ≈ ρ'``).

    Parameters
    ----------
    lambda1, lambda2 : float
        Levant's gains (defaults 1.5 and 1.1), > 0.
    lipschitz : float
        The bound ``L ≥ max |ρ''|`` (normalised: ``v²/R``, R the loiter radius), > 0. The default 4
        covers ``umax ≤ 3`` outside half the loiter radius (``|ρ''| ≤ 1/ρ + umax``); raise it for
        a vehicle that turns much tighter than the loiter.

    Notes
    -----
    The measurement is the squared range; the differentiator works on ``ρ = sqrt(max(s, 0))``.
    Its initial state is ``w1 = sqrt(ẑ1(0))``, ``w2 = ẑ2(0)/w1`` (zero with the default
    range-only initial estimate).
    """

    kind: Literal["differentiator"] = "differentiator"
    lambda1: float = Field(1.5, gt=0.0, allow_inf_nan=False)
    lambda2: float = Field(1.1, gt=0.0, allow_inf_nan=False)
    lipschitz: float = Field(4.0, gt=0.0, allow_inf_nan=False)

    n_states: ClassVar[int] = 2
    #: ``w2'`` is discontinuous at ``w1 = ρ``: the settle times of its runs are refined over the step
    #: (:func:`loiter.simulate.refine_discontinuous`, docs/theory.md §6.1)
    discontinuous: ClassVar[bool] = True

    def pack(self, norm: Normalisation) -> tuple[int, np.ndarray]:
        p = np.zeros(N_PARAMS)
        p[0] = self.lambda1 * math.sqrt(self.lipschitz)
        p[1] = self.lambda2 * self.lipschitz
        return DIFFERENTIATOR, p

    def initial_state(self, zhat0: np.ndarray) -> np.ndarray:
        zhat0 = np.asarray(zhat0, float)
        w1 = np.sqrt(np.maximum(zhat0[..., 0], 0.0))
        safe = np.where(w1 > 0.0, w1, 1.0)
        w2 = np.where(w1 > 0.0, zhat0[..., 1] / safe, 0.0)
        return np.stack([w1, w2], axis=-1)

    def stiffness(self, umax: float, norm: Normalisation | None = None) -> np.ndarray:
        """No eigenvalues: the right-hand side is not Lipschitz, the RK4 check does not apply (the
        step only sets the size of the chattering, see the module doc)."""
        return np.zeros(0)


@jit
def estimate(p, e):
    """``ẑ = (w1², |w1| w2, 0)``: the squared range and ``x~ = ρ ρ'``; nothing on ``y~``."""
    return e[0] * e[0], abs(e[0]) * e[1], 0.0


@jit
def rates(p, e, s, u, t):
    """Super-twisting on ``f = sqrt(max(s, 0))``, ``p = [λ1 L^½, λ2 L, ...]``."""
    d = e[0] - math.sqrt(max(s, 0.0))
    sg = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)
    return -p[0] * math.sqrt(abs(d)) * sg + e[1], -p[1] * sg


@jit
def local_stiffness(p, e, u, t):
    """No bound: the right-hand side is not Lipschitz at ``w1 = ρ`` (see the module doc); the step
    sets the size of the chattering, not the stability. Returns 0."""
    return 0.0


from . import ObserverKind, register  # noqa: E402 — the registry is defined before this module is imported

register(ObserverKind(DIFFERENTIATOR, "differentiator", SuperTwistingDifferentiator.n_states, rates, estimate,
                      feeds_back_input=False, config=SuperTwistingDifferentiator))
