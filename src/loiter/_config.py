"""Base of the frozen, validated configuration objects, and quantity fields with units.

Every component (vehicle, target, wind, sensor, observer, guidance law, run) is a frozen pydantic
model that rejects unknown keys. Quantity fields accept a bare number or ``"<number> <unit>"``
(see :mod:`loiter.units`: bare numbers are SI, except angles, in degrees) and store SI floats
(angles in radians).

**One data form.** A config object has exactly one plain-data form, its pydantic serialisation
(:meth:`Frozen.to_data`, the same as ``model_dump(by_alias=True)`` without the ``None`` fields):
SI numbers, with every angle written as an exact ``"<radians> rad"`` string, since a bare angle
would be read back as degrees. Validating that form gives back an equal object, whichever way it
travels (dicts, TOML, JSON, ``Scenario.replace``); nothing re-reads an SI number in another unit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, PlainSerializer,
                      ValidationError, ValidationInfo)

from .errors import ConfigError
from .units import to_si

#: the largest value of an integer field: the engine counts in signed 64-bit integers
INT64_MAX = 2**63 - 1


class Frozen(BaseModel):
    """A frozen configuration object: unknown keys are refused, values validated on creation;
    no float field accepts ``inf`` or ``nan``."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True, allow_inf_nan=False)

    def to_data(self) -> dict:
        """The plain data (JSON/TOML types) that validates back to an equal object, exactly: SI
        numbers, angles as ``"<radians> rad"`` strings, unset (``None``) fields left out."""
        return _drop_none(self.model_dump(mode="json", by_alias=True))


def _drop_none(d: dict) -> dict:
    return {k: _drop_none(v) if isinstance(v, dict) else v for k, v in d.items() if v is not None}


def as_data(value):
    """``value`` with every config object inside it (at any depth of dicts, lists and tuples)
    replaced by its :meth:`Frozen.to_data` form."""
    if isinstance(value, Frozen):
        return value.to_data()
    if isinstance(value, dict):
        return {k: as_data(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(as_data(v) for v in value)
    return value


class Quantity:
    """Annotation marker: the field is a physical quantity of ``dimension`` (stored in SI)."""

    def __init__(self, dimension: str):
        self.dimension = dimension


#: SI unit names written by the data form for dimensions whose bare number is not SI
_EXPLICIT = {"angle": "rad", "angular_rate": "rad/s", "angular_acceleration": "rad/s^2"}


def _quantity(dimension: str):
    def convert(value: Any, info: ValidationInfo):
        if isinstance(value, (list, tuple)):
            return [convert(v, info) for v in value]
        try:
            return to_si(value, dimension, info.field_name or "value")
        except ConfigError as exc:  # pydantic adds the location; keep the message
            raise ValueError(str(exc).split(": ", 1)[-1]) from None

    return BeforeValidator(convert)


def explicit_unit(dimension: str):
    """The serialiser of a quantity whose bare number is not SI (angles): ``"<SI repr> <SI unit>"``
    for every float (in lists and tuples too); ``None`` for the other dimensions."""
    unit = _EXPLICIT.get(dimension)
    if unit is None:
        return None

    def write(value):
        if isinstance(value, (list, tuple)):
            return [write(v) for v in value]
        return f"{float(value)!r} {unit}"

    return PlainSerializer(write)


def _q(dimension: str, tp=float):
    ser = explicit_unit(dimension)
    return Annotated[(tp, _quantity(dimension), Quantity(dimension)) + ((ser,) if ser else ())]


Length = _q("length")
Area = _q("area")
Speed = _q("speed")
Time = _q("time")
Angle = _q("angle")
Frequency = _q("frequency")
AngularRate = _q("angular_rate")
AngularAcceleration = _q("angular_acceleration")
Vector2 = _q("length", tuple[float, float])
Velocity2 = _q("speed", tuple[float, float])


@dataclass(frozen=True)
class IntegerRange:
    """The bounds of an :func:`Integer` field, readable as ``ge``/``le`` constraints by code that
    inspects a field's metadata (the Monte Carlo spec checks a distribution's support with them);
    the validation itself is :func:`Integer`'s, with its one-line message."""

    ge: int
    le: int


def Integer(lo: int = 0, hi: int = INT64_MAX):
    """An integer field in ``[lo, hi]`` (default up to the 64-bit limit); a boolean, a fraction or a
    value outside the range is refused with the range."""
    def no_bool(v):
        if isinstance(v, bool):  # pydantic reports a ValueError, with the field's location
            raise ValueError(f"must be an integer in [{lo}, {hi}]")  # noqa: TRY004
        if isinstance(v, float) and v.is_integer():
            return int(v)
        return v

    def in_range(v: int):
        if not lo <= v <= hi:
            raise ValueError(f"must be an integer in [{lo}, {hi}]")
        return v

    return Annotated[int, BeforeValidator(no_bool), AfterValidator(in_range), IntegerRange(lo, hi)]


def _dimension(metadata, annotation):
    """The :class:`Quantity` dimension of a field, looking inside ``Optional``/unions too."""
    import typing

    for m in metadata:
        if isinstance(m, Quantity):
            return m.dimension
    if typing.get_origin(annotation) is Annotated:
        args = typing.get_args(annotation)
        return _dimension(args[1:], args[0])
    for a in typing.get_args(annotation):
        d = _dimension((), a)
        if d:
            return d
    return None


_UNION_SECTIONS = {"target", "wind", "observer", "guidance"}


def _allowed_keys(model, loc) -> list[str]:
    """The keys a model accepts at location ``loc`` (following tagged unions by their tag)."""
    import typing

    node = model
    for part in loc:
        if typing.get_origin(node) in (dict, list):  # an entry of a table or a list: its value type
            node = typing.get_args(node)[-1]
            continue
        if isinstance(part, int) or node is None:
            return []
        fields = getattr(node, "model_fields", {})
        if part in fields:
            ann = fields[part].annotation
            registered = [m for m in fields[part].metadata if callable(getattr(m, "members", None))]
            if registered:  # a section validated through a component registry
                ann = Annotated[ann, registered[0]]
        else:  # a union tag: pick the member whose discriminator literal equals it
            ann = None
            for member in _members(node):
                for f in getattr(member, "model_fields", {}).values():
                    if typing.get_origin(f.annotation) is typing.Literal and part in typing.get_args(f.annotation):
                        ann = member
            if ann is None:
                return []
        node = ann
    members = _members(node)
    if len(members) != 1:
        return []
    return [f.alias or n for n, f in members[0].model_fields.items()]


def _members(tp) -> list:
    import typing

    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return [tp]
    if typing.get_origin(tp) is Annotated:  # a section validated through a component registry
        for m in typing.get_args(tp)[1:]:
            if callable(getattr(m, "members", None)):
                return m.members()
    out = []
    for a in typing.get_args(tp):
        out += _members(a)
    return out


def format_validation_error(exc: ValidationError, prefix: str = "", model=None) -> str:
    """One line per problem: ``field.path: message (got value)``; unknown keys first (a misspelt key
    is the likely cause of the "Field required" lines that follow it)."""
    lines = []
    for err in sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden"):
        parts = list(err["loc"])
        # a tagged union puts its tag in the location ("observer.luenberger.alpha"): drop it
        if len(parts) > 2 and parts[0] in _UNION_SECTIONS and isinstance(parts[1], str):
            del parts[1]
        loc = ".".join(str(p) for p in (prefix, *parts) if p != "")
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            allowed = _allowed_keys(model, err["loc"][:-1])
            msg = "unknown key" + (f"; allowed keys: {', '.join(allowed)}" if allowed else "")
        got = err.get("input")
        tail = "" if err["type"] in ("extra_forbidden", "missing") or isinstance(got, dict) else f" (got {got!r})"
        lines.append(f"{loc}: {msg}{tail}" if loc else f"{msg}{tail}")
    return "\n".join(lines)


def build(model: type[BaseModel], data: Any, prefix: str = ""):
    """Validate ``data`` into ``model``, turning pydantic errors into :class:`ConfigError`."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, prefix, model)) from None


def read_toml(path, what: str) -> tuple[dict, str]:
    """Read a TOML file: ``(data, text)``; a missing file or bad TOML is a :class:`ConfigError`
    naming ``what`` (``"scenario file"``, ``"suite file"``, ...) and the path."""
    import tomllib
    from pathlib import Path

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{what} {str(path)!r}: {exc.strerror}") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {str(path)!r}: not valid TOML ({exc})") from None
