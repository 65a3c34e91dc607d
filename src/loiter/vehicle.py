"""The aircraft: airspeed, turn limit (from a turn radius or a bank-angle limit) and turn dynamics.

A coordinated turn at bank angle φ and airspeed v has turn rate ``g tan φ / v`` and radius
``v² / (g tan φ)`` (docs/theory.md §1). The commanded turn rate is saturated at ``umax``; optionally the
flown turn rate ``w`` follows it through a first-order lag ``w' = (sat(u) - w)/τ`` whose rate is
limited to ``|w'| ≤ ω̇max``. With a rate limit but no lag, the lag is a stiff servo with
``τ = 0.1 s``.
"""

from __future__ import annotations

import math

import numpy as np
from typing import Literal

from pydantic import Field, field_validator, model_validator

from ._config import Angle, AngularAcceleration, Frozen, Length, Speed, Time
from ._jit import jit
from ._registry import ComponentKind, Registry
from .units import G0, Normalisation

SERVO_TIME_CONSTANT = 0.1  # [s], used when only a rate limit is given
MIN_TIME_CONSTANT = 1e-6  # [s], the shortest turn lag accepted (0 is no lag)
N_PARAMS = 4
#: columns of the packed row (see :meth:`Vehicle.pack`): turn limit umax, turn time constant τ
I_UMAX, I_TAU = 0, 1


class Vehicle(Frozen):
    """Airspeed [m/s] and either ``turn_radius`` [m] or ``bank_limit`` [deg] (not both); an optional
    turn lag ``turn_time_constant`` [s] (0: none, otherwise at least 1 µs) and rate limit
    ``turn_rate_limit`` [deg/s²]."""

    speed: Speed = Field(gt=0.0)
    turn_radius: Length | None = Field(None, gt=0.0)
    bank_limit: Angle | None = None
    turn_time_constant: Time = Field(0.0, ge=0.0)
    turn_rate_limit: AngularAcceleration | None = Field(None, gt=0.0)
    #: ``"dubins"``: the kinematic model above; ``"jsbsim"``: a 6-DOF JSBSim airframe
    #: (``aircraft``) flying at ``altitude`` above the target with loiter's inner loop
    #: (:mod:`loiter.aircraft`)
    model: Literal["dubins", "jsbsim"] = "dubins"
    aircraft: str | None = None
    altitude: Length | None = Field(None, gt=0.0)

    @field_validator("aircraft")
    @classmethod
    def _shipped_aircraft(cls, v):
        from .aircraft import SHIPPED

        if v is not None and v not in SHIPPED:
            raise ValueError(f"unknown aircraft {v!r}; shipped: {', '.join(SHIPPED)}")
        return v

    @field_validator("bank_limit")
    @classmethod
    def _bank_range(cls, v):
        if v is not None and not 0.0 < v < math.pi / 2:
            raise ValueError(f"must be in (0, 90) deg ({math.degrees(v):g} deg given)")
        return v

    @field_validator("turn_time_constant")
    @classmethod
    def _lag_range(cls, v):
        if 0.0 < v < MIN_TIME_CONSTANT:
            raise ValueError(f"must be 0 (no lag) or at least {MIN_TIME_CONSTANT:g} s")
        return v

    @model_validator(mode="after")
    def _one_turn_limit(self):
        if (self.turn_radius is None) == (self.bank_limit is None):
            raise ValueError("give exactly one of turn_radius (> 0 m) or bank_limit (in (0, 90) deg)")
        r = self.min_turn_radius
        if not (0.0 < r < math.inf and 0.0 < self.speed / r < math.inf):
            raise ValueError(f"speed ({self.speed:g} m/s) and the turn limit give a minimum turn radius of "
                             f"{r:g} m: the radius and the turn rate speed/radius must be finite and > 0")
        if self.model == "dubins":
            if self.aircraft is not None or self.altitude is not None:
                raise ValueError("aircraft and altitude are only used by model = 'jsbsim'")
            return self
        from .aircraft import SHIPPED

        if self.aircraft is None:
            raise ValueError(f"model = 'jsbsim' needs an aircraft; shipped: {', '.join(SHIPPED)}")
        info = SHIPPED[self.aircraft]
        if not info.min_speed <= self.speed <= info.max_speed:
            raise ValueError(f"speed: the {self.aircraft}'s inner loop is tuned for {info.min_speed:g}-"
                             f"{info.max_speed:g} m/s ({self.speed:g} m/s given)")
        bank = math.atan(self.speed**2 / (G0 * self.min_turn_radius))
        if bank > info.max_bank * (1 + 1e-12):
            raise ValueError(f"bank_limit: the {self.aircraft}'s inner loop is tuned up to "
                             f"{math.degrees(info.max_bank):.0f} deg ({math.degrees(bank):.1f} deg given)")
        if self.has_turn_dynamics:
            raise ValueError("turn_time_constant and turn_rate_limit are the kinematic model's; a JSBSim "
                             "aircraft has its own roll dynamics")
        return self

    @property
    def min_turn_radius(self) -> float:
        """Minimum turn radius [m]."""
        if self.turn_radius is not None:
            return self.turn_radius
        return self.speed * self.speed / (G0 * math.tan(self.bank_limit))  # inf, not an error, on overflow

    @property
    def max_turn_rate(self) -> float:
        """Maximum turn rate ``umax`` [rad/s]."""
        return self.speed / self.min_turn_radius

    @property
    def flight_altitude(self) -> float:
        """A JSBSim aircraft's altitude above the target [m] (default 150 m)."""
        return 150.0 if self.altitude is None else self.altitude

    @property
    def has_turn_dynamics(self) -> bool:
        return self.turn_time_constant > 0.0 or self.turn_rate_limit is not None

    def pack(self, norm: Normalisation) -> np.ndarray:
        """``[umax, τ, ω̇max, 1/τ]`` normalised (``τ = 0``: no lag, and ``1/τ`` is then 0;
        ``ω̇max = inf``: no rate limit)."""
        tau = self.turn_time_constant or (SERVO_TIME_CONSTANT if self.turn_rate_limit else 0.0)
        rate = np.inf if self.turn_rate_limit is None else self.turn_rate_limit / norm.rate * norm.time
        tau_n = tau / norm.time
        return np.array([self.max_turn_rate / norm.rate, tau_n, rate, 1.0 / tau_n if tau_n > 0 else 0.0])


@jit
def turn_rate(p, u_cmd, w):
    """Flown turn rate and its derivative: ``(w_flown, w')`` for the packed vehicle ``p``."""
    u = min(max(u_cmd, -p[0]), p[0])
    lag = p[1] > 0.0
    limit = p[2]
    # (u - w) / τ as a product with the packed 1/τ: no division where there is no lag, even when
    # the compiler evaluates both branches for a block of lanes
    dw = min(max((u - w) * p[3], -limit), limit)
    return (w, dw) if lag else (u, 0.0)


@jit
def stiffness(p):
    """A bound on ``|λ|`` of the turn dynamics' Jacobian: ``1/τ`` with a lag (``w' = (u - w)/τ``; the
    rate limit only lowers it), 0 without."""
    return p[3]


#: the engine's vehicle model: one implementation (the Dubins/HALE model with turn lag and rate
#: limit, :func:`turn_rate`; the 6-DOF JSBSim airframes fly outside the engine, loiter.aircraft)
VEHICLE_MODELS: Registry[ComponentKind] = Registry("vehicle model", functions=("function",),
                                                   closed="the engine has one vehicle model")
VEHICLE_MODELS.add(ComponentKind(0, "dubins", Vehicle, turn_rate))
