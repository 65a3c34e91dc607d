"""The range sensor: what is measured, its noise, sampling, latency, dropouts and outliers.

The observer needs the horizontal squared range ``s = ρ²`` (paper eq. 6). The sensor measures one
of

* ``squared_range``: ``ρ²`` itself (the paper's idealisation);
* ``range``: ``ρ``; then ``s = ρ_m²`` (note ``E[s] = ρ² + σ²``);
* ``slant_range``: ``ρ_s = sqrt(ρ² + h²)`` from a known altitude ``h`` above a ground target;
  then ``s = ρ_s,m² - h²`` (docs/theory.md §1). From high altitude this is a poor sensor of the horizontal
  position: ``ds ≈ 2 h dρ_s``, so 1 m of slant noise at 4.8 km is ~10⁴ m² of noise on ``s``.

Noise is additive Gaussian on the measured quantity. With ``rate = 0`` (default) the measurement
is continuous and exact (noise needs a sample rate). Otherwise it is sampled at ``rate`` and held
(zero-order hold); ``latency`` delays every sample by whole sample periods; a ``dropout`` fraction
of samples never arrives and an ``outlier_fraction`` arrives with an extra error of standard
deviation ``outlier_std``. **The observer always runs on the last measurement that arrived**: a
dropped sample keeps the previous value held, and until the first (delayed) sample arrives the
observer sees no innovation (the held value is its own prediction ``ẑ1(0)``). An observer in
continuous–discrete form (``moving_target``'s ``form = "continuous_discrete"``) also takes an
update at each sample that arrives, at the tick it arrives (:func:`loiter.observers.sample_update`).
All draws are seeded and counter-based (:mod:`loiter.rng`).

The measurement model (what ``kind`` names) is a component kind: a :class:`MeasurementKind` (kind,
name, compiled ``measure(p, ρ²) -> m`` and its inverse ``squared_range(p, m) -> s``, the unit of
``m``) registered in :data:`SENSORS` with :func:`register`, and a dispatch generated over the
registered kinds as the targets' is (docs/theory.md §12); :class:`RangeSensor` packs any registered
kind, its sampling, noise, latency, dropouts and outliers apply to every one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba.extending import overload
from pydantic import Field, field_validator, model_validator

from . import _jit, rng
from ._config import Frequency, Frozen, Integer, Length
from ._jit import jit
from ._registry import DISPATCH_JIT_OPTIONS, Dispatch, Registry
from .units import Normalisation

SQUARED_RANGE, RANGE, SLANT_RANGE = 0, 1, 2
#: the built-in measurement kinds
KINDS = {"squared_range": SQUARED_RANGE, "range": RANGE, "slant_range": SLANT_RANGE}
N_PARAMS = 8
I_KIND = 1  # column of the measurement kind in the packed row
I_ALTITUDE = 3  # column of the altitude (normalised) in the packed row
I_CONTINUOUS = 0  # column of the continuous-measurement flag (1.0: continuous and exact) in the packed row
I_LATENCY = 7  # column of the latency (whole sample periods) in the packed row


class RangeSensor(Frozen):
    """A range sensor. ``noise_std`` and ``outlier_std`` are in the measured quantity's unit
    (metres, or square metres for ``squared_range``; a bare number is SI)."""

    kind: str = "squared_range"
    altitude: Length = Field(0.0, ge=0.0)
    rate: Frequency = Field(0.0, ge=0.0)
    noise_std: float = Field(0.0, ge=0.0)
    latency: Integer(0) = 0
    dropout: float = Field(0.0, ge=0.0, lt=1.0)
    outlier_fraction: float = Field(0.0, ge=0.0, lt=1.0)
    outlier_std: float = Field(0.0, ge=0.0)

    @field_validator("kind")
    @classmethod
    def _registered(cls, v):
        if SENSORS.by_name(v) is None:
            raise ValueError(f"must be one of {', '.join(repr(e.name) for e in SENSORS)}")
        return v

    @model_validator(mode="after")
    def _consistent(self):
        model = SENSORS.by_name(self.kind)
        if model.uses_altitude and self.altitude <= 0.0:
            raise ValueError(f"altitude must be > 0 m for a {self.kind} sensor")
        if not model.uses_altitude and self.altitude != 0.0:
            users = " or ".join(repr(e.name) for e in SENSORS if e.uses_altitude)
            raise ValueError(f"altitude is only used by kind = {users}")
        if self.rate == 0.0 and (self.noise_std > 0 or self.latency > 0 or self.dropout > 0
                                 or self.outlier_fraction > 0):
            raise ValueError("noise_std, latency, dropout and outliers need a sample rate > 0 Hz "
                             "(rate = 0 is the continuous, exact measurement)")
        if self.outlier_fraction > 0 and self.outlier_std <= 0:
            raise ValueError("outlier_std must be > 0 when outlier_fraction > 0")
        return self

    @property
    def continuous(self) -> bool:
        return self.rate == 0.0

    @property
    def period(self) -> float:
        """Sample period [s] (``inf`` for the continuous sensor)."""
        return math.inf if self.continuous else 1.0 / self.rate

    def pack(self, norm: Normalisation) -> np.ndarray:
        model = SENSORS.by_name(self.kind)
        scale = norm.length**model.length_power
        return np.array([float(self.continuous), model.kind, self.noise_std / scale,
                         self.altitude / norm.length, self.dropout, self.outlier_fraction,
                         self.outlier_std / scale, self.latency])


@dataclass(frozen=True)
class MeasurementKind:
    """A range sensor's measurement model: its integer ``kind`` (what :class:`RangeSensor` packs at
    :data:`I_KIND`) and ``name`` (its ``kind`` string); compiled ``measure(p, rho2) -> m``, the
    measured quantity for the true horizontal squared range (normalised; the noise is added to
    ``m``), and ``squared_range(p, m) -> s``, the horizontal squared range the observer is given
    for a measured ``m``; ``length_power``: ``m`` is in metres to that power (the noise's unit:
    ``noise_std`` is normalised by ``R**length_power``); ``uses_altitude``: it reads
    ``p[I_ALTITUDE]`` (the sensor's ``altitude``, then required > 0)."""

    kind: int
    name: str
    measure: Callable
    squared_range: Callable
    length_power: int = 1
    uses_altitude: bool = False


#: the measurement models of the range sensor (one config class, :class:`RangeSensor`, packs them by
#: its ``kind`` field); a model registered from outside the package is flown like a built-in one
SENSORS: Registry[MeasurementKind] = Registry("sensor", functions=("measure", "squared_range"))


def register(entry: MeasurementKind) -> MeasurementKind:
    """Add a measurement model to the engine's dispatch and to the ``[sensor]`` section's ``kind`` (a
    ``ValueError`` for a kind or name taken; a ``RuntimeError`` once the dispatch was compiled)."""
    if not (callable(entry.measure) and callable(entry.squared_range)):
        raise ValueError(f"sensor {entry.name!r}: measure and squared_range must be compiled functions")
    if not isinstance(entry.length_power, int) or isinstance(entry.length_power, bool):
        raise ValueError(f"sensor {entry.name!r}: length_power must be an int, got {entry.length_power!r}")
    return SENSORS.add(entry)


@jit
def _measure_squared_range(p, rho2):
    return rho2


@jit
def _measure_range(p, rho2):
    return math.sqrt(rho2)


@jit
def _measure_slant_range(p, rho2):
    h = p[I_ALTITUDE]
    return math.sqrt(rho2 + h * h)


@jit
def _from_squared_range(p, m):
    return m


@jit
def _from_range(p, m):
    return m * m


@jit
def _from_slant_range(p, m):
    h = p[I_ALTITUDE]
    return m * m - h * h


register(MeasurementKind(SQUARED_RANGE, "squared_range", _measure_squared_range, _from_squared_range, 2))
register(MeasurementKind(RANGE, "range", _measure_range, _from_range, 1))
register(MeasurementKind(SLANT_RANGE, "slant_range", _measure_slant_range, _from_slant_range, 1,
                         uses_altitude=True))


def measure(kind, p, rho2):
    """The measured quantity of the model ``kind`` for the true squared range ``rho2`` (NaN for an
    unknown kind); compiled, a dispatch generated over the registered kinds."""
    return _DISPATCH["measure"].plain()(kind, p, rho2)


def squared_range_of(kind, p, m):
    """The horizontal squared range of the model ``kind`` for the measured quantity ``m`` (NaN for
    an unknown kind); compiled, a dispatch generated over the registered kinds."""
    return _DISPATCH["squared_range_of"].plain()(kind, p, m)


_DISPATCH = {
    "measure": Dispatch(SENSORS, "measure", "kind, p, rho2",
                        lambda e, bind: f"return {bind(f'measure_{e.kind}', e.measure)}(p, rho2)",
                        "nan", {"nan": math.nan}, label="loiter.sensor.measure"),
    "squared_range_of": Dispatch(SENSORS, "squared_range_of", "kind, p, m",
                                 lambda e, bind: f"return {bind(f'inverse_{e.kind}', e.squared_range)}(p, m)",
                                 "nan", {"nan": math.nan}, label="loiter.sensor.squared_range_of")}
SENSORS.freeze_when(lambda: any(d.generated for d in _DISPATCH.values()) or _jit.engine_compiled())


@overload(measure, jit_options=DISPATCH_JIT_OPTIONS, prefer_literal=True)
def _measure(kind, p, rho2):
    return _DISPATCH["measure"].compiled_body(kind=kind)


@overload(squared_range_of, jit_options=DISPATCH_JIT_OPTIONS, prefer_literal=True)
def _squared_range_of(kind, p, m):
    return _DISPATCH["squared_range_of"].compiled_body(kind=kind)


@jit
def sample(p, rho2, seed, run, k):
    """Sample ``k`` of the sensor ``p`` for the true squared range ``rho2``.

    Returns ``(s, arrived, outlier)``: the horizontal squared range the observer is given, whether
    the sample arrives at all, and whether it is an outlier.
    """
    m = measure(p[I_KIND], p, rho2)
    if p[2] > 0.0:
        m += p[2] * rng.normal(seed, run, k, rng.NOISE_A, rng.NOISE_B)
    outlier = p[5] > 0.0 and rng.uniform(seed, run, k, rng.OUTLIER) < p[5]
    if outlier:
        m += p[6] * rng.normal(seed, run, k, rng.OUTLIER_A, rng.OUTLIER_B)
    arrived = not (p[4] > 0.0 and rng.uniform(seed, run, k, rng.DROP) < p[4])
    return squared_range(p, m), arrived, outlier


@jit
def squared_range(p, m):
    """The horizontal squared range ``s`` the observer is given for the measured quantity ``m`` of
    the sensor ``p`` (``ρ²``, ``ρ``, the slant range, or a registered model's; normalised)."""
    return squared_range_of(p[I_KIND], p, m)
