"""A user's own guidance law, run exactly like the built-in ones.

Theorem 1 holds for *any* smooth stabilizing feedback, so loiter lets you bring yours::

    def my_law(z1, z2, z3):          # the estimate ẑ = (ρ², x~, y~), normalised units
        return ...                   # commanded turn rate, normalised (1 flies the loiter circle)

    simulate(scenario, guidance=CustomLaw(my_law))

Signature and restrictions:

* ``fn(z1, z2, z3) -> float`` on scalars, in normalised units (lengths in loiter radii, airspeed 1,
  turn rate 1 = the loiter circle's). Write it for the **counter-clockwise** loiter (target point
  ``x~ = 0, y~ = -1``); with ``direction="cw"`` loiter applies its mirror ``u = -fn(z1, z2, -z3)``.
* The loiter radius is the scenario's ``guidance.radius`` (default: the minimum turn radius).
* The result is saturated at the vehicle's turn limit, like every law's.
* The function is compiled with ``numba.njit`` so that it runs inside the batch engine at full
  speed: use ``math`` / scalar NumPy operations, no Python objects. A function numba cannot compile
  runs in the interpreter instead (same results, ~1000× slower) with a warning saying why. A law
  that is already a numba dispatcher is used as it is. Kernels with a custom law are compiled per
  law (and target and observer kind) and not cached on disk (about 7 s of compile time). Plain
  arithmetic and selects vectorise across the engine's lanes; a ``math.exp`` or similar library
  call does not (it still runs compiled, one lane at a time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from .._jit import jit
from ..errors import ConfigError
from ..units import Normalisation
from .base import base_params

CUSTOM = 99


@jit
def custom_law(z1, z2, z3):
    """Placeholder bound to the user's function when a custom kernel is built (NaN otherwise)."""
    return math.nan


@dataclass(frozen=True)
class CustomLaw:
    """A guidance law given as a plain function ``fn(z1, z2, z3) -> u`` (see the module doc)."""

    fn: Callable[[float, float, float], float]
    direction: str = "ccw"
    name: str = field(default="")
    law = "custom"

    def __post_init__(self):
        if not callable(self.fn):
            raise ConfigError(f"guidance.fn: expected a callable fn(z1, z2, z3) -> u, got {type(self.fn).__name__}")
        if self.direction not in ("ccw", "cw"):
            raise ConfigError(f"guidance.direction: must be 'ccw' or 'cw', got {self.direction!r}")

    @property
    def sign(self) -> float:
        return 1.0 if self.direction == "ccw" else -1.0

    @property
    def label(self) -> str:
        return self.name or getattr(self.fn, "__name__", "custom")

    def pack(self, norm: Normalisation, umax: float) -> tuple:
        return CUSTOM, base_params(self.sign, umax)

    def model_dump(self, **_):
        return {"law": "custom", "name": self.label, "direction": self.direction}
