"""The comparison suite's file: its schema (scenarios, start sets, laws, observers, pairs, modes),
its validation into cells and the default suite (see :mod:`loiter.analysis.compare`)."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from pydantic import Field, field_validator, model_validator

from .._config import Frozen, Length, build, read_toml
from ..errors import ConfigError
from ..scenario import Scenario, scenario_from_dict

__all__ = ["CompareSuite", "LawEntry", "Mode", "ScenarioEntry", "StartSet", "default_suite_path", "load_suite",
           "suite_from_dict"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")

def _check_name(v: str) -> str:
    if not _NAME.match(v):
        raise ValueError(f"names are letters, digits, '_', '-', '.' (got {v!r})")
    return v


class Mode(Frozen):
    """A run mode: ``starts`` runs per cell (the first ``starts`` of the scenario's draws)."""

    starts: int = Field(ge=1, le=100_000)


class StartSet(Frozen):
    """Starts drawn uniformly in area over the annulus ``range = [lo, hi]`` (loiter radii), with a
    uniform bearing and a uniform heading relative to the line of sight."""

    range: tuple[float, float]

    @field_validator("range")
    @classmethod
    def _ordered(cls, v):
        lo, hi = v
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            raise ValueError(f"expected [lo, hi] with 0 <= lo <= hi, finite (got {list(v)})")
        if hi <= 0.0:
            raise ValueError("hi must be > 0")
        return v


class LawEntry(Frozen):
    """One law of the suite: the guidance ``law`` kind (default: the entry's name), its ``params``
    and the ``observers`` it is paired with (an observer set's name or a list of observers)."""

    law: str | None = None
    params: dict[str, Any] = {}
    observers: str | list[str]

    @field_validator("params")
    @classmethod
    def _no_reserved(cls, v):
        for key in ("law", "radius"):
            if key in v:
                raise ValueError(f"{key!r} is set by the suite (the entry's law / the scenario's radius), "
                                 "not in params")
        return v

    @field_validator("observers")
    @classmethod
    def _non_empty(cls, v):
        if isinstance(v, list) and not v:
            raise ValueError("give at least one observer")
        return v


class ScenarioEntry(Frozen):
    """One flight condition: the ``starts`` set, an optional loiter ``radius``, a target moving at
    ``target_speed`` or a steady wind of ``wind_speed`` (fractions of the airspeed; the direction
    is drawn per run), and scenario ``sections`` merged over the suite's ``[base]``."""

    name: str
    description: str = ""
    starts: str
    radius: Length | None = Field(None, gt=0.0)
    target_speed: float = Field(0.0, ge=0.0, lt=1.0)
    wind_speed: float = Field(0.0, ge=0.0, lt=1.0)
    sections: dict[str, dict[str, Any]] = {}

    @field_validator("name")
    @classmethod
    def _valid_name(cls, v):
        return _check_name(v)

    @field_validator("sections")
    @classmethod
    def _known_sections(cls, v):
        allowed = set(Scenario.model_fields) - {"name", "description", "guidance", "observer", "initial"}
        for key in v:
            if key not in allowed:
                raise ValueError(f"section {key!r} cannot be set here; allowed: {', '.join(sorted(allowed))} "
                                 "(guidance and observer come from [laws] and [observers], the starts "
                                 "from [starts])")
        return v


class CompareSuite(Frozen):
    """A comparison suite (see ``loiter/suites/compare.toml`` for the annotated default)."""

    name: str = "compare"
    description: str = ""
    seed: int = Field(0, ge=0, lt=2**63)
    tolerance: float = Field(0.05, gt=0.0, lt=1.0)
    capture_tolerance: float = Field(0.2, gt=0.0, lt=1.0)
    radius: Length = Field(gt=0.0)
    modes: dict[str, Mode]
    base: dict[str, dict[str, Any]] = {}
    starts: dict[str, StartSet]
    observers: dict[str, dict[str, Any]]
    observer_sets: dict[str, list[str]] = {}
    laws: dict[str, LawEntry]
    scenarios: list[ScenarioEntry]

    @field_validator("modes")
    @classmethod
    def _both_modes(cls, v):
        missing = [m for m in ("full", "quick") if m not in v]
        if missing:
            raise ValueError(f"needs [modes.full] and [modes.quick] (missing: {', '.join(missing)})")
        return v

    @field_validator("laws", "observers", "starts", "observer_sets")
    @classmethod
    def _names(cls, v):
        for key in v:
            _check_name(key)
        return v

    @field_validator("laws", "scenarios", "observers")
    @classmethod
    def _non_empty(cls, v):
        if not v:
            raise ValueError("must not be empty")
        return v

    @field_validator("base")
    @classmethod
    def _base_sections(cls, v):
        for key in ("guidance", "observer", "initial"):
            if key in v:
                raise ValueError(f"[base.{key}] is not allowed: guidance comes from [laws], the observer "
                                 "from [observers], the starts from [starts]")
        return v

    @model_validator(mode="after")
    def _suite_owned_fields(self):
        for where, sections in [("base", self.base)] + [(f"scenarios.{i}.sections", s.sections)
                                                        for i, s in enumerate(self.scenarios)]:
            for key in ("tolerance", "seed"):
                if key in sections.get("run", {}):
                    raise ValueError(f"{where}.run.{key}: set by the suite's top-level {key}")
        return self

    @model_validator(mode="after")
    def _unique_scenarios(self):
        seen = set()
        for s in self.scenarios:
            if s.name in seen:
                raise ValueError(f"scenario name {s.name!r} is used twice")
            seen.add(s.name)
        return self

    # --- derived ------------------------------------------------------------------------------
    def law_observers(self, law: str) -> list[str]:
        """The observers the law ``law`` is paired with (its set resolved)."""
        obs = self.laws[law].observers
        return list(self.observer_sets[obs]) if isinstance(obs, str) else list(obs)

    def pairs(self) -> list[tuple[str, str]]:
        """Every ``(law, observer)`` pair, in the file's order."""
        return [(law, ob) for law in self.laws for ob in self.law_observers(law)]


def _deep_merge(a: dict, b: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in a.items()}
    for k, v in b.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _reprefix(exc: ConfigError, section: str, prefix: str) -> ConfigError:
    """``exc`` with ``section.`` at the start of each line replaced by ``prefix``."""
    lines = []
    for line in str(exc).splitlines():
        if line.startswith(section + ".") or line.startswith(section + ":"):
            line = prefix + line[len(section):]
        lines.append(line)
    return ConfigError("\n".join(lines))


class _Cell:
    __slots__ = ("scenario", "law", "observer", "sc", "index")

    def __init__(self, scenario: str, law: str, observer: str, sc: Scenario, index: int):
        self.scenario, self.law, self.observer, self.sc, self.index = scenario, law, observer, sc, index


def _validate(suite: CompareSuite) -> list[_Cell]:
    """Cross-check the suite's references and build every cell's scenario (errors name the field)."""
    for name, members in suite.observer_sets.items():
        for j, ob in enumerate(members):
            if ob not in suite.observers:
                raise ConfigError(f"observer_sets.{name}.{j}: unknown observer {ob!r}; known: "
                                  f"{', '.join(suite.observers)}")
    for law, entry in suite.laws.items():
        obs = entry.observers
        if isinstance(obs, str):
            if obs not in suite.observer_sets:
                raise ConfigError(f"laws.{law}.observers: {obs!r} is not an observer set; known sets: "
                                  f"{', '.join(suite.observer_sets) or '(none)'}")
        else:
            for j, ob in enumerate(obs):
                if ob not in suite.observers:
                    raise ConfigError(f"laws.{law}.observers.{j}: unknown observer {ob!r}; known: "
                                      f"{', '.join(suite.observers)}")
    for i, s in enumerate(suite.scenarios):
        if s.starts not in suite.starts:
            raise ConfigError(f"scenarios.{i}.starts: unknown start set {s.starts!r}; known: "
                              f"{', '.join(suite.starts)}")
        if s.target_speed > 0 and "target" in s.sections:
            raise ConfigError(f"scenarios.{i}.target_speed: give either target_speed or a [target] section")
        if s.wind_speed > 0 and "velocity" in s.sections.get("wind", {}):
            raise ConfigError(f"scenarios.{i}.wind_speed: give either wind_speed or wind.velocity")

    try:
        base = scenario_from_dict(suite.base)
    except ConfigError as exc:
        raise ConfigError(f"base: {exc}") from None
    # each observer and each law alone on the base scenario (their own parameter errors; an observer
    # that updates at the range samples is checked on a sampled range, the cells say where it has none)
    sampled = base if not base.sensor.continuous else base.replace(sensor={"kind": "range", "rate": 10.0})
    for name, section in suite.observers.items():
        on = sampled if isinstance(section, dict) and section.get("form") == "continuous_discrete" else base
        try:
            on.replace(observer=section)
        except ConfigError as exc:
            raise _reprefix(exc, "observer", f"observers.{name}") from None
    for name, entry in suite.laws.items():
        try:
            base.replace(guidance={"law": entry.law or name, **entry.params, "radius": suite.radius})
        except ConfigError as exc:
            msg = str(exc)
            if msg.startswith("guidance.radius ("):
                raise ConfigError(f"radius: {msg.split(' ', 1)[1]}") from None
            if msg.startswith("guidance: Input tag"):
                raise ConfigError(f"laws.{name}.law: unknown guidance law {entry.law or name!r} "
                                  f"({msg.split(': ', 1)[1]})") from None
            raise _reprefix(exc, "guidance", f"laws.{name}.params") from None

    cells = []
    for i, s in enumerate(suite.scenarios):
        data = _deep_merge(suite.base, s.sections)
        data.setdefault("run", {})["tolerance"] = suite.tolerance
        data["run"]["seed"] = suite.seed
        data["name"] = s.name
        data["description"] = s.description
        try:
            sc0 = scenario_from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"scenarios.{i} ({s.name}): {exc}") from None
        v = sc0.vehicle.speed
        if s.target_speed > 0:
            data["target"] = {"kind": "constant_velocity", "velocity": [s.target_speed * v, 0.0]}
        if s.wind_speed > 0:
            data["wind"] = {**data.get("wind", {}), "velocity": [s.wind_speed * v, 0.0]}
        radius = suite.radius if s.radius is None else s.radius
        for law, ob in suite.pairs():
            entry = suite.laws[law]
            cell = dict(data, guidance={"law": entry.law or law, **entry.params, "radius": radius},
                        observer=suite.observers[ob])
            try:
                sc = scenario_from_dict(cell)
            except ConfigError as exc:
                raise ConfigError(f"scenarios.{i} ({s.name}) with laws.{law} and observers.{ob}: {exc}") from None
            cells.append(_Cell(s.name, law, ob, sc, i))
    return cells


def default_suite_path() -> Path:
    """The suite file ``loiter compare`` reads by default: ``compare.toml`` shipped with the package
    (:func:`loiter.shipped.suite_path`; in a source tree ``src/loiter/suites/compare.toml``).
    Raises :class:`ConfigError` naming the place when it is missing."""
    from ..shipped import folder

    path = folder("suites") / "compare.toml"
    if not path.is_file():
        raise ConfigError(f"suite: no default suite file: looked for {path} (shipped with the package); "
                          "give the suite file: loiter compare SUITE.toml")
    return path


def load_suite(path: str | Path | None = None) -> CompareSuite:
    """Read and validate a suite file (default :func:`default_suite_path`); errors name the field."""
    path = default_suite_path() if path is None else Path(path)
    return _load(path)[0]


def suite_from_dict(data: dict) -> CompareSuite:
    """Validate a dict (as read from TOML) into a :class:`CompareSuite`, checking every reference
    and building every cell's scenario; errors name the field."""
    return _build(data)[0]


def _build(data: dict) -> tuple[CompareSuite, list[_Cell]]:
    if not isinstance(data, dict):
        raise ConfigError("suite: expected a table")
    suite = build(CompareSuite, data)
    return suite, _validate(suite)


def _load(path: Path) -> tuple[CompareSuite, list[_Cell], str]:
    data, text = read_toml(path, "suite file")
    return (*_build(data), text)
