"""What a product is: its steps, its typed results and its report sections (see :mod:`loiter.products`)."""

from __future__ import annotations

import dataclasses
import math
import os
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ClassVar

import numpy as np

from ..document import Block, Document, Table

__all__ = ["Block", "Claim", "Context", "Document", "Numbers", "Product", "Section", "Step", "StepSkipped",
           "Table", "clean", "py_command", "relpath"]


class StepSkipped(Exception):
    """Raised inside a step that cannot run (e.g. its module is not available); not an error."""


def clean(v):
    """JSON-safe copy: numpy scalars to Python, non-finite floats to None, tuples to lists."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return clean(v.to_json() if hasattr(v, "to_json") else dataclasses.asdict(v))
    if isinstance(v, dict):
        return {str(k): clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return clean(v.tolist())
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, Path):
        return v.as_posix()
    return v


def relpath(p: Path) -> str:
    """``p`` relative to the working directory when it is below it (for readable commands)."""
    try:
        return Path(os.path.relpath(p)).as_posix() if Path(p).resolve().is_relative_to(Path.cwd()) else str(p)
    except ValueError:
        return str(p)


def py_command(code: str) -> str:
    """The ``python -c CODE`` equivalent of a step that has no ``loiter`` sub-command."""
    return shlex.join(["python", "-c", code])


@dataclass(frozen=True)
class Numbers:
    """Base of a product's typed key numbers: a frozen dataclass whose fields are the manifest's
    ``numbers`` of its step. :meth:`to_json` is what the manifest stores, :meth:`from_json` what
    the report reads back (a missing or unknown field is an error, never a silent default)."""

    def to_json(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_json(cls, data: dict):
        names = {f.name for f in dataclasses.fields(cls)}
        missing, unknown = names - set(data), set(data) - names
        if missing or unknown:
            raise ValueError(f"{cls.__name__}: numbers do not match the fields (missing: "
                             f"{', '.join(sorted(missing)) or 'none'}; unknown: {', '.join(sorted(unknown)) or 'none'})")
        return cls(**data)


@dataclass
class Context:
    """What a step sees: the output folder, the sizes, the scenarios and the records so far."""

    out: Path
    out_arg: str
    settings: Any
    scenarios: Path
    records: dict = field(default_factory=dict)
    #: progress bars of the library (tqdm) inside long steps: only on a terminal
    bars: bool = False

    def rel(self, p: Path) -> str:
        return Path(p).relative_to(self.out).as_posix()

    def sub(self, name: str) -> str:
        """The folder ``OUT/name`` as written in commands."""
        return (Path(self.out_arg) / name).as_posix()


@dataclass(frozen=True)
class Step:
    """One step of ``loiter reproduce``: ``run(ctx, rec)`` fills the record (command, params,
    seeds, outputs, ``numbers``...) and returns the typed result; ``sizes(settings)`` says which
    sizes produced its numbers (``None``: the same in both modes)."""

    name: str
    title: str
    run: Callable[[Context, dict], Any]
    sizes: Callable[[Any], str] | None = None


@dataclass(frozen=True)
class Section:
    """A section of the report: ``order`` places it on the page, ``template`` (Jinja) renders it."""

    order: int
    template: str


@dataclass(frozen=True)
class Claim:
    """An item of the summary list at the top of the report (``order`` places it)."""

    order: int
    template: str


class Product:
    """A result the report shows. Subclasses set :attr:`steps`, :attr:`sections` and :attr:`claims`
    and map each step's manifest record back to its typed result in :meth:`load`."""

    steps: ClassVar[tuple[Step, ...]] = ()
    sections: ClassVar[tuple[Section, ...]] = ()
    claims: ClassVar[tuple[Claim, ...]] = ()
    #: step name -> the :class:`Numbers` class of its ``numbers`` (steps not listed: none)
    results: ClassVar[dict[str, type]] = {}

    @classmethod
    def load(cls, rec: dict):
        """The typed result of an ``ok`` step record (what the report renders)."""
        kind = cls.results.get(rec["name"])
        return None if kind is None else kind.from_json(rec.get("numbers") or {})
