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
observer sees no innovation (the held value is its own prediction ``ẑ1(0)``). All draws are seeded
and counter-based (:mod:`loiter.rng`).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from . import rng
from ._config import Frequency, Frozen, Integer, Length
from ._jit import jit
from ._registry import ComponentKind, Registry
from .units import Normalisation

SQUARED_RANGE, RANGE, SLANT_RANGE = 0, 1, 2
KINDS = {"squared_range": SQUARED_RANGE, "range": RANGE, "slant_range": SLANT_RANGE}
N_PARAMS = 8
I_CONTINUOUS = 0  # column of the continuous-measurement flag (1.0: continuous and exact) in the packed row
I_LATENCY = 7  # column of the latency (whole sample periods) in the packed row


class RangeSensor(Frozen):
    """A range sensor. ``noise_std`` and ``outlier_std`` are in the measured quantity's unit
    (metres, or square metres for ``squared_range``; a bare number is SI)."""

    kind: Literal["squared_range", "range", "slant_range"] = "squared_range"
    altitude: Length = Field(0.0, ge=0.0)
    rate: Frequency = Field(0.0, ge=0.0)
    noise_std: float = Field(0.0, ge=0.0)
    latency: Integer(0) = 0
    dropout: float = Field(0.0, ge=0.0, lt=1.0)
    outlier_fraction: float = Field(0.0, ge=0.0, lt=1.0)
    outlier_std: float = Field(0.0, ge=0.0)

    @model_validator(mode="after")
    def _consistent(self):
        if self.kind == "slant_range" and self.altitude <= 0.0:
            raise ValueError("altitude must be > 0 m for a slant_range sensor")
        if self.kind != "slant_range" and self.altitude != 0.0:
            raise ValueError("altitude is only used by kind = 'slant_range'")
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
        scale = norm.length**2 if self.kind == "squared_range" else norm.length
        return np.array([float(self.continuous), KINDS[self.kind], self.noise_std / scale,
                         self.altitude / norm.length, self.dropout, self.outlier_fraction,
                         self.outlier_std / scale, self.latency])


@jit
def sample(p, rho2, seed, run, k):
    """Sample ``k`` of the sensor ``p`` for the true squared range ``rho2``.

    Returns ``(s, arrived, outlier)``: the horizontal squared range the observer is given, whether
    the sample arrives at all, and whether it is an outlier.
    """
    kind = int(p[1])
    h = p[3]
    if kind == SQUARED_RANGE:
        m = rho2
    elif kind == RANGE:
        m = math.sqrt(rho2)
    else:
        m = math.sqrt(rho2 + h * h)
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
    the sensor ``p`` (``ρ²``, ``ρ`` or the slant range; normalised)."""
    kind = int(p[1])
    if kind == SQUARED_RANGE:
        return m
    if kind == RANGE:
        return m * m
    h = p[3]
    return m * m - h * h


#: the sensor kinds (one config class, :class:`RangeSensor`, packs them by its ``kind`` field, and
#: :func:`sample` serves them all)
SENSORS: Registry[ComponentKind] = Registry("sensor", functions=("function",),
                                            closed="sample dispatches over them by hand")
for _name, _kind in KINDS.items():
    SENSORS.add(ComponentKind(_kind, _name, None, sample))
