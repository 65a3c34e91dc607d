"""What every guidance law shares: the loiter direction and radius, and the parameter layout."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from .._config import Frozen, Length

N_PARAMS = 16


class LawBase(Frozen):
    """``direction``: ``"ccw"`` (target on the left, the paper's case) or ``"cw"``.
    ``radius``: the loiter radius [m]; default the vehicle's minimum turn radius (the paper's)."""

    direction: Literal["ccw", "cw"] = "ccw"
    radius: Length | None = Field(None, gt=0.0)

    @property
    def sign(self) -> float:
        return 1.0 if self.direction == "ccw" else -1.0

    def base_params(self, umax: float) -> np.ndarray:
        """The parameter row every law starts from (see :data:`FIRST_LAW_PARAM`)."""
        return base_params(self.sign, umax)


#: layout of a law's parameter row: ``p[0]`` direction sign σ, ``p[1]`` the loiter turn rate (1 in
#: normalised units), ``p[2]`` the vehicle's turn limit ``umax`` (normalised, ≥ 1), ``p[3]``
#: (:data:`I_SAMPLE`) the guidance sample period (normalised; 0: the law is evaluated at every RK4
#: stage); a law's own parameters start at ``p[FIRST_LAW_PARAM]``.
FIRST_LAW_PARAM = 4
#: the slot of the guidance sample period: a law that sets it is sampled and held by the engine
#: (docs/theory.md, "Switching laws in a fixed-step engine")
I_SAMPLE = 3


def base_params(sign: float, umax: float) -> np.ndarray:
    p = np.zeros(N_PARAMS)
    p[0], p[1], p[2] = sign, 1.0, umax
    return p
