"""Scenarios: everything one simulation needs, frozen and validated, loadable from TOML.

A scenario file has the sections ``[vehicle]``, ``[target]``, ``[wind]``, ``[sensor]``,
``[observer]``, ``[guidance]``, ``[initial]``, ``[estimate]`` and ``[run]``, plus optional
``name`` and ``description``. Quantities are in physical units (see :mod:`loiter.units`): a bare
number is SI (metres, seconds, m/s; angles in degrees), a string names its unit (``"50 mph"``).
Unknown keys are refused. Inside, the models are normalised by the loiter radius and the airspeed
(:meth:`Scenario.normalisation`).

The default scenario is the paper's HALE example: 50 mph at 3 miles altitude, with a 25° bank limit
(minimum turn radius 109 m — long-endurance aircraft fly gentle turns), an exact squared-range
measurement, the paper's observer at α = 30 and the law of [3].
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from ._config import Area, Frozen, Integer, Length, Quantity, Time, as_data, build, explicit_unit, read_toml
from .errors import ConfigError
from .guidance import Guidance, SmoothLaw
from .observers import LuenbergerObserver, Observer
from .sensor import RangeSensor
from .targets import FixedTarget, Target
from .units import Normalisation, to_si
from .vehicle import Vehicle
from .wind import Wind, WindModel


def _quantities(value, dimension: str, field: str, vector: bool):
    """A quantity, a list of them, or (``vector``) an ``[x, y]`` pair or a list of pairs, to SI."""
    def one(v):
        try:
            return to_si(v, dimension, field)
        except ConfigError as exc:
            raise ValueError(str(exc).split(": ", 1)[-1]) from None

    if vector:
        if isinstance(value, (list, tuple)) and len(value) == 2 and not isinstance(value[0], (list, tuple)):
            return (one(value[0]), one(value[1]))
        if isinstance(value, (list, tuple)) and value and all(isinstance(p, (list, tuple)) and len(p) == 2
                                                             for p in value):
            return [(one(p[0]), one(p[1])) for p in value]
        raise ValueError("expected [x, y] or a list of [x, y] pairs")
    if isinstance(value, (list, tuple)):
        if not value:
            raise ValueError("expected a value or a non-empty list")
        return [one(v) for v in value]
    return one(value)


class Initial(Frozen):
    """Initial drone state(s): world ``position`` [m] and ``heading`` [deg, from +x, CCW].

    Either may be a list, for a batch of runs (one run per row; a single value is broadcast).
    """

    position: Annotated[tuple[float, float] | list[tuple[float, float]], Quantity("length")] = (-1000.0, 400.0)
    heading: Annotated[float | list[float], Quantity("angle"), explicit_unit("angle")] = 0.0

    @field_validator("position", mode="before")
    @classmethod
    def _position(cls, v):
        return _quantities(v, "length", "position", vector=True)

    @field_validator("heading", mode="before")
    @classmethod
    def _heading(cls, v):
        return _quantities(v, "angle", "heading", vector=False)

    @model_validator(mode="after")
    def _finite_and_sized(self):
        pos = np.atleast_2d(np.asarray(self.position, float))
        head = np.atleast_1d(np.asarray(self.heading, float))
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(head))):
            raise ValueError("position and heading must be finite numbers")
        if len(pos) > 1 and len(head) > 1 and len(pos) != len(head):
            raise ValueError(f"position has {len(pos)} rows but heading has {len(head)}")
        return self

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(positions (n, 2) [m], headings (n,) [rad])`` broadcast to the batch size."""
        pos = np.atleast_2d(np.asarray(self.position, float))
        head = np.atleast_1d(np.asarray(self.heading, float))
        n = max(len(pos), len(head))
        return np.broadcast_to(pos, (n, 2)).copy(), np.broadcast_to(head, (n,)).copy()


class Estimate(Frozen):
    """The observer's initial estimate ``ẑ(0)``.

    ``mode = "range_only"`` (default): ``ẑ = (ρ²(0), 0, 0)`` — the first squared range, nothing
    known of the geometry (the paper's choice). ``"truth"``: the true ``z(0)``.
    ``"value"``: ``z = [ρ² (m²), x~ (m), y~ (m)]``.
    """

    mode: Literal["range_only", "truth", "value"] = "range_only"
    z: tuple[Area, Length, Length] | None = None

    @model_validator(mode="after")
    def _z_given(self):
        if (self.mode == "value") != (self.z is not None):
            raise ValueError("give z = [rho2 (m^2), xt (m), yt (m)] exactly when mode = 'value'")
        return self


class Run(Frozen):
    """Integration settings: ``horizon`` and step ``dt`` [s], recording ``stride`` [steps],
    ``integrator`` (``"rk4"`` fixed step, or ``"reference"`` = ``solve_ivp``), the convergence
    ``tolerance`` (fraction of the loiter radius), ``seed`` for every random draw.

    Bounds: ``horizon / dt`` (the number of steps) is below ``2**63``; ``stride`` is at least 1 and
    at most the number of steps; ``seed`` is in ``[0, 2**63 - 1]``."""

    horizon: Time = Field(1000.0, gt=0.0)
    dt: Time = Field(0.05, gt=0.0)
    stride: Integer(1) = 10
    integrator: Literal["rk4", "reference"] = "rk4"
    rtol: float = Field(1e-10, gt=0.0, lt=1.0)
    atol: float = Field(1e-12, gt=0.0)
    tolerance: float = Field(0.01, gt=0.0, lt=1.0)
    steady_revolutions: float = Field(3.0, gt=0.0)
    divergence_radius: float = Field(1000.0, gt=1.0)
    seed: Integer(0) = 0

    @model_validator(mode="after")
    def _dt_below_horizon(self):
        if self.dt >= self.horizon:
            raise ValueError(f"dt ({self.dt} s) must be smaller than the horizon ({self.horizon} s)")
        if not self.horizon / self.dt < 2.0**63:
            raise ValueError(f"horizon / dt ({self.horizon:g} s / {self.dt:g} s) must be below 2**63 steps")
        if self.stride > self.steps:
            raise ValueError(f"stride ({self.stride}) must be at most the number of steps in the horizon "
                             f"({self.steps} = horizon / dt)")
        return self

    @property
    def steps(self) -> int:
        """The number of steps that cover the horizon, ``ceil(horizon / dt)``."""
        return math.ceil(self.horizon / self.dt - 1e-9)


#: RK4 is stable on the imaginary axis up to |h λ| = 2√2: the longest normalised step that can
#: follow a turn at the loiter rate
RK4_TURN_LIMIT = 2.0 * math.sqrt(2.0)

_DEFAULT_KINDS = (("target", "kind", "fixed"), ("wind", "kind", "steady"), ("observer", "kind", "luenberger"),
                  ("guidance", "law", "smooth"))


class Scenario(Frozen):
    """A complete scenario (see the module doc). All sections have defaults: ``Scenario()`` is the
    paper's HALE example."""

    name: str = "hale-paper"
    description: str = ""
    vehicle: Vehicle = Vehicle(speed="50 mph", bank_limit="25 deg")
    target: Target = FixedTarget()
    wind: WindModel = Wind()
    sensor: RangeSensor = RangeSensor()
    observer: Observer = LuenbergerObserver()
    guidance: Guidance = SmoothLaw()
    initial: Initial = Initial()
    estimate: Estimate = Estimate()
    run: Run = Run()

    @model_validator(mode="before")
    @classmethod
    def _default_kinds(cls, data):
        """A section may leave out its kind: ``[observer] alpha = 3`` is the paper's observer."""
        if isinstance(data, dict):
            data = dict(data)
            for section, tag, default in _DEFAULT_KINDS:
                if isinstance(data.get(section), dict) and tag not in data[section]:
                    data[section] = {tag: default, **data[section]}
        return data

    @model_validator(mode="after")
    def _consistent(self):
        r_min = self.vehicle.min_turn_radius
        if self.loiter_radius < r_min * (1 - 1e-12):
            raise ValueError(f"guidance.radius ({self.loiter_radius:.1f} m) must be at least the "
                             f"vehicle's minimum turn radius ({r_min:.1f} m)")
        norm = self.normalisation()
        if not self.run.dt < RK4_TURN_LIMIT * norm.time:
            raise ValueError(f"run.dt ({self.run.dt:g} s) must be below 2*sqrt(2) R/v = "
                             f"{RK4_TURN_LIMIT * norm.time:.4g} s: with a longer step RK4 cannot follow the "
                             "loiter turn (eigenvalues +-i v/R)")
        if not self.sensor.continuous:
            ratio = self.sensor.period / self.run.dt
            if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
                raise ValueError(f"sensor.rate: the sample period ({self.sensor.period:g} s) must be a "
                                 f"whole multiple of run.dt ({self.run.dt:g} s)")
            if self.sensor.latency * self.sensor.period >= self.run.horizon:
                raise ValueError(f"sensor.latency: {self.sensor.latency} samples "
                                 f"({self.sensor.latency * self.sensor.period:g} s) must be shorter than "
                                 f"run.horizon ({self.run.horizon:g} s)")
        if getattr(self.observer, "form", "continuous") == "continuous_discrete" and self.sensor.continuous:
            raise ValueError("observer.form: 'continuous_discrete' updates at the range sensor's samples; "
                             "it needs sensor.rate > 0 Hz (rate = 0 is the exact continuous range)")
        g_period = getattr(self.guidance, "sample_period", 0.0)  # a sampled law (time_optimal.rate)
        if g_period > 0.0:
            ratio = g_period / self.run.dt
            if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
                raise ValueError(f"guidance.rate: the guidance sample period ({g_period:g} s) must be a "
                                 f"whole multiple of run.dt ({self.run.dt:g} s)")
        _check_rk4_step(self.observer, self.vehicle, norm, self.run.dt)
        if self.vehicle.model == "dubins" and self.wind.turbulence != "none":
            raise ValueError("wind.turbulence needs vehicle.model = 'jsbsim' (the kinematic model has "
                             "gust_std for gusts)")
        if self.vehicle.model == "jsbsim" and self.wind.kind != "steady":
            raise ValueError(f"wind.kind: a JSBSim aircraft flies in a steady wind (and its turbulence); "
                             f"kind = {self.wind.kind!r} is a field of the kinematic engine")
        if self.vehicle.model == "jsbsim":
            from .aircraft.flight import check_scenario

            check_scenario(self)
        return self

    # --- derived quantities ---------------------------------------------------------------------
    @property
    def loiter_radius(self) -> float:
        """The loiter radius [m] (the guidance law's, default the minimum turn radius)."""
        r = getattr(self.guidance, "radius", None)
        return self.vehicle.min_turn_radius if r is None else r

    def normalisation(self) -> Normalisation:
        return Normalisation(length=self.loiter_radius, speed=self.vehicle.speed)

    @property
    def n_runs(self) -> int:
        return len(self.initial.arrays()[1])

    def replace(self, **changes) -> "Scenario":
        """A validated copy with whole sections or dotted fields replaced:
        ``s.replace(vehicle=Vehicle(...))``, ``s.replace(observer={"alpha": 3.0})``,
        ``s.replace(**{"observer.alpha": 3.0, "target.velocity.0": 5.0})``.

        A value may be a config object, plain data (as in a scenario file: bare angles in degrees),
        or plain data holding config objects; config objects enter as their exact data form
        (:meth:`Frozen.to_data`). Whole sections are applied before the dotted fields inside them,
        whatever the order of the arguments."""
        data = self.to_dict()
        for key in sorted(changes, key=lambda k: k.count(".")):
            parts = key.split(".")
            node = data
            for i, p in enumerate(parts[:-1]):
                node = _child(node, p, ".".join(parts[: i + 1]))
            _child(node, parts[-1], key)  # checks the path
            _set(node, parts[-1], as_data(changes[key]))
        return scenario_from_dict(data)

    def to_dict(self) -> dict:
        """The scenario as plain data (SI numbers; angles as exact ``"<radians> rad"`` strings) that
        :func:`scenario_from_dict` turns back into an equal scenario."""
        return self.to_data()

    def to_toml(self) -> str:
        """The scenario as TOML text that :func:`load_scenario` reads back to an equal scenario."""
        return _to_toml(self.to_dict())


def _rk4_amplification(lam: np.ndarray) -> np.ndarray:
    return np.abs(1 + lam + lam**2 / 2 + lam**3 / 6 + lam**4 / 24)


def _largest_stable_dt(lam_unit: np.ndarray) -> float:
    """Largest ``h`` with every ``h λ`` inside RK4's stability region (bisection)."""
    lo, hi = 0.0, 1.0
    while np.max(_rk4_amplification(lam_unit * hi)) <= 1.0:
        lo, hi = hi, 2 * hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.max(_rk4_amplification(lam_unit * mid)) <= 1.0 else (lo, mid)
    return lo


def _check_rk4_step(observer, vehicle, norm, dt_s: float) -> None:
    """Refuse a step for which RK4 is unstable on the observer's error dynamics (docs/theory.md §3) or on
    the vehicle's turn lag (eigenvalue ``-1/τ``)."""
    dt_n = dt_s / norm.time
    gains = ", ".join(f"{k} = {v:g}" for k, v in observer.model_dump().items() if isinstance(v, float))
    checks = [(f"the {observer.kind} observer", gains or observer.kind,
               observer.stiffness(vehicle.max_turn_rate / norm.rate, norm))]
    tau = vehicle.pack(norm)[1]
    if tau > 0:
        checks.append(("the turn lag", f"vehicle.turn_time_constant = {tau * norm.time:g} s",
                       np.array([-1.0 / tau])))
    for what, name, lam in checks:
        if lam.size and np.max(_rk4_amplification(lam * dt_n)) > 1.0 + 1e-12:
            h = _largest_stable_dt(lam) * norm.time
            raise ConfigError(
                f"run.dt ({dt_s:g} s = {dt_n:.4g} normalised) is too large for {what} ({name}): RK4 is "
                f"unstable once |lambda|*dt exceeds about 2.79; use run.dt <= {0.95 * h:.4g} s (loiter "
                "refuses rather than silently sub-stepping)")


def _child(node, key: str, path: str):
    """``node[key]`` along a dotted path (a list is indexed by a number): a missing table is created
    empty, anything else that is not a table or list is a :class:`ConfigError` naming ``path``."""
    if isinstance(node, dict):
        if key not in node:
            node[key] = {}
        return node[key]
    if isinstance(node, list):
        if key.isdigit() and int(key) < len(node):
            return node[int(key)]
        raise ConfigError(f"{path}: no entry {key} in a list of {len(node)}")
    raise ConfigError(f"{path}: {path.rsplit('.', 1)[0]} is a value, not a section")


def _set(node, key: str, value) -> None:
    if isinstance(node, list):
        node[int(key)] = value
    else:
        node[key] = value


#: TOML escapes for the characters a basic string may not hold as they are
_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _toml_string(v: str) -> str:
    out = []
    for ch in v:
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def _to_toml(d: dict) -> str:
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def scenario_from_dict(data: dict) -> Scenario:
    """Validate a dict (as read from TOML) into a :class:`Scenario`; errors name the field."""
    if not isinstance(data, dict):
        raise ConfigError("scenario: expected a table of sections")
    return build(Scenario, data)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    data, _ = read_toml(path, "scenario file")
    return scenario_from_dict(data)
