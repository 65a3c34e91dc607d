"""What every observer shares, and the "no observer" case (state feedback)."""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np

from .._config import Frozen
from .._jit import jit
from ..units import Normalisation

N_PARAMS = 16


def floor_gain_bound(s0: float, floor: float) -> float:
    """Upper bound on the gain ``|S⁻¹Cᵀ|`` of a Kalman-like observer whose information ``S`` starts
    at ``s0 I`` and is held above ``floor`` (``inf`` without either)."""
    lo = min(s0, floor)
    return 1.0 / lo if lo > 0.0 else math.inf


@jit
def prediction(z1, z2, z3, u):
    """The embedding's own dynamics at ``ẑ`` with input ``u``: ``A(u) ẑ + b = (2 ẑ2, u ẑ3 + 1, -u ẑ2)``
    (``A(u) = [[0, 2, 0], [0, 0, u], [0, -u, 0]]``, ``b = (0, 1, 0)``; paper eq. 7), what every observer
    of the embedding predicts before its innovation term."""
    return 2.0 * z2, u * z3 + 1.0, -u * z2
STATE_FEEDBACK = 0


class StateFeedback(Frozen):
    """No observer: the guidance law reads the true ``z`` (an idealised upper bound)."""

    kind: Literal["state_feedback"] = "state_feedback"

    n_states: ClassVar[int] = 0

    def pack(self, norm: Normalisation) -> tuple[int, np.ndarray]:
        return STATE_FEEDBACK, np.zeros(N_PARAMS)

    def initial_state(self, zhat0: np.ndarray) -> np.ndarray:
        return np.zeros(zhat0.shape[:-1] + (0,))

    def stiffness(self, umax: float, norm: Normalisation | None = None) -> np.ndarray:
        """Eigenvalues the integrator must resolve (none)."""
        return np.zeros(0)


# the "no observer" case in the engine's dispatch (its estimate is the true z)
from . import ObserverKind, register  # noqa: E402 — the registry is defined before this module is imported

register(ObserverKind(STATE_FEEDBACK, "state_feedback", StateFeedback.n_states, truth=True, config=StateFeedback))
