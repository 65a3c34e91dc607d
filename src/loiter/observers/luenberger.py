"""The paper's Luenberger-type observer.

* :class:`LuenbergerObserver` — eq. (8): ``ẑ' = A ẑ + u B ẑ + b - K (C ẑ - s)``,
  ``K = (α, 2, 0)ᵀ``, ``α > 0``. The error ``e = ẑ - z`` obeys ``e' = M(u) e`` with
  ``M + Mᵀ = diag(-2α, 0, 0)``, so ``d|e|²/dt = -2α e1² ≤ 0`` for every input (docs/theory.md §3).
  An optional gain schedule flies ``alpha`` until ``schedule_time`` and ``alpha_final`` after it
  (large α first for the basin, then the α with the fastest local rate).
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from .._config import Frozen, Time
from .._jit import jit
from ..units import Normalisation
from .base import N_PARAMS, prediction

LUENBERGER = 1


class LuenbergerObserver(Frozen):
    """The paper's observer, eq. (8), with gain ``K = (α, 2, 0)`` (α is in normalised time)."""

    kind: Literal["luenberger"] = "luenberger"
    alpha: float = Field(30.0, gt=0.0, allow_inf_nan=False)
    alpha_final: float | None = Field(None, gt=0.0, allow_inf_nan=False)
    schedule_time: Time = Field(0.0, ge=0.0)

    n_states: ClassVar[int] = 3

    def pack(self, norm: Normalisation) -> tuple[int, np.ndarray]:
        final = self.alpha if self.alpha_final is None else self.alpha_final
        p = np.zeros(N_PARAMS)
        p[:3] = self.alpha, final, self.schedule_time / norm.time
        return LUENBERGER, p

    def initial_state(self, zhat0: np.ndarray) -> np.ndarray:
        return np.asarray(zhat0, float)

    def stiffness(self, umax: float, norm: Normalisation | None = None) -> np.ndarray:
        """Eigenvalues of the error matrix ``M(u)`` over ``|u| ≤ umax`` (for the step-size check)."""
        eig = []
        for alpha in {self.alpha, self.alpha if self.alpha_final is None else self.alpha_final}:
            for u in np.linspace(-umax, umax, 9):
                eig.append(np.linalg.eigvals(error_matrix(alpha, u)))
        return np.concatenate(eig)


def error_matrix(alpha: float, u: float) -> np.ndarray:
    """``M(u) = A + u B - K C`` of the paper's eq. (11): ``e' = M(u) e``."""
    return np.array([[-alpha, 2.0, 0.0], [-2.0, 0.0, u], [0.0, -u, 0.0]])


@jit
def luenberger_alpha(p, t):
    """The gain at normalised time ``t`` (``p = [α, α_final, t_switch, ·]``)."""
    first = p[0]  # both read unconditionally: a select, not a branch, so that lanes vectorise
    final = p[1]
    return first if t < p[2] else final


@jit
def rates(p, e, s, u, t):
    """Paper eq. (8): ``ẑ' = A ẑ + u B ẑ + b - K (ẑ1 - s)``, ``K = (α, 2, 0)``."""
    alpha = luenberger_alpha(p, t)
    innov = e[0] - s
    f1, f2, f3 = prediction(e[0], e[1], e[2], u)
    return f1 - alpha * innov, f2 - 2.0 * innov, f3


@jit
def local_stiffness(p, e, u, t):
    """A bound on ``|λ|`` of the error matrix ``M(u)`` at time ``t`` (the observer's Jacobian block):
    its largest absolute row sum (Gershgorin), ``max(α, |u|) + 2``."""
    return max(luenberger_alpha(p, t), abs(u)) + 2.0


from . import ObserverKind, register  # noqa: E402 — the registry is defined before this module is imported

register(ObserverKind(LUENBERGER, "luenberger", LuenbergerObserver.n_states, rates,
                      local_stiffness=local_stiffness, config=LuenbergerObserver))
