"""Wind: a steady vector plus an optional first-order Gauss–Markov gust (docs/theory.md §8).

Over the ground the drone moves at ``v (cos θ, sin θ) + w``; a steady wind ``w`` is exactly a
target moving with ``-w``. The gust is a discrete first-order Gauss–Markov process per axis,
``g[k+1] = φ g[k] + σ sqrt(1 - φ²) n[k]`` with ``φ = exp(-Δ/τ)``, updated at every tick of the
discrete clock (the sensor's sample instants, or every step for a continuous sensor) and held in
between; its stationary standard deviation is ``σ`` whatever the tick.
"""

from __future__ import annotations

import math

import numpy as np
from typing import Literal

from pydantic import Field, model_validator

from . import rng
from ._config import Frozen, Speed, Time, Velocity2
from ._jit import jit
from ._registry import ComponentKind, Registry
from .units import Normalisation

N_PARAMS = 4
I_VX, I_VY = 0, 1  # columns of the steady wind velocity in the packed row


class Wind(Frozen):
    """Steady wind ``velocity`` [m/s] (the direction the air moves to) and a seeded gust model."""

    velocity: Velocity2 = (0.0, 0.0)
    gust_std: Speed = Field(0.0, ge=0.0)
    gust_time_constant: Time = Field(10.0, gt=0.0)
    #: JSBSim's Dryden turbulence (MIL-F-8785C) by severity, for ``vehicle.model = "jsbsim"`` only;
    #: ``turbulence_model``: JSBSim's ``milspec`` or ``tustin`` discretisation of it
    turbulence: Literal["none", "light", "moderate", "severe"] = "none"
    turbulence_model: Literal["milspec", "tustin"] = "milspec"

    @model_validator(mode="after")
    def _finite(self):
        if not all(math.isfinite(v) for v in self.velocity):
            raise ValueError("velocity must be finite")
        return self

    def pack(self, norm: Normalisation) -> np.ndarray:
        return np.array([self.velocity[0] / norm.speed, self.velocity[1] / norm.speed,
                         self.gust_std / norm.speed, self.gust_time_constant / norm.time])

    def speed(self) -> float:
        return float(np.hypot(*self.velocity))


@jit
def gust_update(p, gx, gy, tick_dt, seed, run, k):
    """Advance the gust ``(gx, gy)`` over one tick of length ``tick_dt`` (exact discretisation)."""
    sigma = p[2]
    if sigma <= 0.0:
        return 0.0, 0.0
    if k == 0:  # start in the stationary distribution
        return (sigma * rng.normal(seed, run, 0, rng.GUST_XA, rng.GUST_XB),
                sigma * rng.normal(seed, run, 0, rng.GUST_YA, rng.GUST_YB))
    phi = math.exp(-tick_dt / p[3])
    q = sigma * math.sqrt(1.0 - phi * phi)
    return (phi * gx + q * rng.normal(seed, run, k, rng.GUST_XA, rng.GUST_XB),
            phi * gy + q * rng.normal(seed, run, k, rng.GUST_YA, rng.GUST_YB))


#: the wind model: one implementation (steady wind and Gauss–Markov gusts, :func:`gust_update`)
WIND_MODELS: Registry[ComponentKind] = Registry("wind model", functions=("function",),
                                                closed="the engine has one wind model")
WIND_MODELS.add(ComponentKind(0, "steady_and_gusts", Wind, gust_update))
