"""Wind: a wind field (by default steady) plus an optional first-order Gauss–Markov gust
(docs/theory.md §8, §12).

Over the ground the drone moves at ``v (cos θ, sin θ) + w``; a steady wind ``w`` is exactly a
target moving with ``-w``. The gust is a discrete first-order Gauss–Markov process per axis,
``g[k+1] = φ g[k] + σ sqrt(1 - φ²) n[k]`` with ``φ = exp(-Δ/τ)``, updated at every tick of the
discrete clock (the sensor's sample instants, or every step for a continuous sensor) and held in
between; its stationary standard deviation is ``σ`` whatever the tick.

The wind *field* is a component kind: a contract (:class:`~loiter._registry.ComponentKind`: kind,
name, config class, compiled ``velocity(p, x, y, t) -> (wx, wy)`` of its packed row, the drone's
world position and the time, normalised) registered in :data:`WIND_MODELS`, with a dispatch
generated over the registered kinds as the targets' is. The built-in kind is ``steady``
(:class:`Wind`: ``velocity`` everywhere, at all times); a field from outside the package subclasses
:class:`Wind` (it keeps the gust and the JSBSim turbulence fields), declares its own
``kind: Literal[name] = name``, packs its parameters from :data:`FIRST_WIND_PARAM` and is
registered with :func:`register`. The gust adds to any field.
"""

from __future__ import annotations

import math

import numpy as np
from typing import Literal

from numba.extending import overload
from pydantic import Field, model_validator

from . import _jit, rng
from ._config import Frozen, Speed, Time, Velocity2
from ._jit import jit
from ._registry import DISPATCH_JIT_OPTIONS, ComponentKind, Dispatch, Registry, config_field
from .units import Normalisation

#: columns of the packed row: the steady velocity, the gust's σ and τ, the wind field's kind, then
#: the field's own parameters (:data:`FIRST_WIND_PARAM` up to :data:`N_PARAMS`)
I_VX, I_VY, I_GUST_STD, I_GUST_TAU, I_KIND = 0, 1, 2, 3, 4
FIRST_WIND_PARAM = 5
N_PARAMS = 12
STEADY = 0


class Wind(Frozen):
    """Steady wind ``velocity`` [m/s] (the direction the air moves to) and a seeded gust model.

    The built-in wind field, ``kind = "steady"`` (the default of the ``[wind]`` section; left out of
    the section's data, as a scenario file leaves it out)."""

    kind: Literal["steady"] = Field("steady", exclude=True)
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
        """The packed row (normalised; see :data:`I_VX` ...): a field's own ``pack`` starts from it and
        sets its kind and its parameters."""
        p = np.zeros(N_PARAMS)
        p[:I_KIND] = (self.velocity[0] / norm.speed, self.velocity[1] / norm.speed, self.gust_std / norm.speed,
                      self.gust_time_constant / norm.time)
        p[I_KIND] = STEADY
        return p

    def speed(self) -> float:
        return float(np.hypot(*self.velocity))


@jit
def gust_update(p, gx, gy, tick_dt, seed, run, k):
    """Advance the gust ``(gx, gy)`` over one tick of length ``tick_dt`` (exact discretisation)."""
    sigma = p[I_GUST_STD]
    if sigma <= 0.0:
        return 0.0, 0.0
    if k == 0:  # start in the stationary distribution
        return (sigma * rng.normal(seed, run, 0, rng.GUST_XA, rng.GUST_XB),
                sigma * rng.normal(seed, run, 0, rng.GUST_YA, rng.GUST_YB))
    phi = math.exp(-tick_dt / p[I_GUST_TAU])
    q = sigma * math.sqrt(1.0 - phi * phi)
    return (phi * gx + q * rng.normal(seed, run, k, rng.GUST_XA, rng.GUST_XB),
            phi * gy + q * rng.normal(seed, run, k, rng.GUST_YA, rng.GUST_YB))


@jit
def steady_velocity(p, x, y, t):
    """The steady wind: its velocity, everywhere and at all times."""
    return p[I_VX], p[I_VY]


#: the wind fields: a contract each (``kind``, ``name``, its config class, a :class:`Wind` with
#: ``kind: Literal[name] = name`` and ``pack(norm)`` -> a row of :data:`N_PARAMS` numbers with its
#: kind at :data:`I_KIND`, and ``function``: its compiled ``velocity(p, x, y, t) -> (wx, wy)``)
WIND_MODELS: Registry[ComponentKind] = Registry("wind model", tag="kind", functions=("function",))


def register(entry: ComponentKind) -> ComponentKind:
    """Add a wind field to the engine's dispatch and to the scenario's ``[wind]`` section (a
    ``ValueError`` for a kind or name taken or a config that is not a :class:`Wind`; a
    ``RuntimeError`` once the dispatch was compiled)."""
    if not callable(entry.function):
        raise ValueError(f"wind model {entry.name!r}: function must be a compiled velocity(p, x, y, t) -> (wx, wy)")
    if entry.config is not None and not (isinstance(entry.config, type) and issubclass(entry.config, Wind)):
        raise ValueError(f"wind model {entry.name!r}: its config class must subclass loiter.wind.Wind "
                         "(the gust and turbulence fields every wind has)")
    return WIND_MODELS.add(entry)


register(ComponentKind(STEADY, "steady", Wind, steady_velocity))


def wind_velocity(kind, p, x, y, t):
    """The wind field ``kind``'s velocity ``(wx, wy)`` at the world position ``(x, y)`` and time ``t``
    (normalised; NaN for an unknown kind); compiled, a dispatch generated over the registered kinds."""
    return _DISPATCH.plain()(kind, p, x, y, t)


_DISPATCH = Dispatch(WIND_MODELS, "wind_velocity", "kind, p, x, y, t",
                     lambda e, bind: f"return {bind(f'velocity_{e.kind}', e.function)}(p, x, y, t)",
                     "nan, nan", {"nan": math.nan}, label="loiter.wind.wind_velocity")
WIND_MODELS.freeze_when(lambda: _DISPATCH.generated or _jit.engine_compiled())


@overload(wind_velocity, jit_options=DISPATCH_JIT_OPTIONS, prefer_literal=True)
def _wind_velocity(kind, p, x, y, t):
    return _DISPATCH.compiled_body(kind=kind)


#: the ``[wind]`` section: the config of a registered wind field, chosen by its ``kind`` string
#: (``steady`` when the section leaves it out)
WindModel = config_field(WIND_MODELS)
