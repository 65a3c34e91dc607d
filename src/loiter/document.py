"""Tables and documents of prose and tables: the typed form of a tabular result.

An analysis that tabulates (the law table, the comparison) returns its tables as a
:class:`Document`: the command line prints its Markdown (:meth:`Document.to_markdown`), the report
renders the blocks as HTML (prose through a Markdown library, tables from the cells), and the
manifest stores the tables as JSON. Cells are already formatted strings (or numbers the reader
formats).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

__all__ = ["Block", "Document", "Table"]


@dataclass(frozen=True)
class Table:
    """One table of a result: a caption, column titles and rows of already formatted cells."""

    caption: str
    columns: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]
    #: per column ``"left"``, ``"right"`` or ``""`` (the Markdown rule ``:---``, ``---:``, ``---``);
    #: empty tuple: ``---`` for every column
    align: tuple[str, ...] = ()

    def __post_init__(self):
        n = len(self.columns)
        if self.align and (len(self.align) != n or not set(self.align) <= {"left", "right", ""}):
            raise ValueError(f"table {self.caption!r}: align must give one of 'left', 'right', '' per column "
                             f"({n} columns), got {self.align!r}")
        bad = [i for i, r in enumerate(self.rows) if len(r) != n]
        if bad:
            raise ValueError(f"table {self.caption!r}: row {bad[0]} has {len(self.rows[bad[0]])} cells, not {n}")

    def to_json(self) -> dict:
        return {"caption": self.caption, "columns": list(self.columns), "rows": [list(r) for r in self.rows]}

    def to_markdown(self) -> str:
        rule = {"left": ":---", "right": "---:", "": "---"}
        head = "| " + " | ".join(self.columns) + " |"
        if self.align:
            sep = "|" + "|".join(rule[a] for a in self.align) + "|"
        else:
            sep = "|" + "|".join("---" for _ in self.columns) + "|"
        return "\n".join([head, sep] + ["| " + " | ".join(map(str, r)) + " |" for r in self.rows])


@dataclass(frozen=True)
class Block:
    """One block of a :class:`Document`: ``kind`` is ``"heading"`` (level 3), ``"prose"``
    (CommonMark text) or ``"table"`` (then ``table`` holds it)."""

    kind: str
    text: str = ""
    table: Table | None = None

    def to_json(self) -> dict:
        return {"kind": self.kind, "text": self.text, "table": None if self.table is None else self.table.to_json()}

    @classmethod
    def from_json(cls, d: dict) -> Block:
        t = d.get("table")
        return cls(d["kind"], d.get("text", ""),
                   None if t is None else Table(t["caption"], tuple(t["columns"]), tuple(map(tuple, t["rows"]))))


@dataclass(frozen=True)
class Document:
    """A result made of prose and tables (the law table, the comparison): rendered as Markdown for
    the command line and its ``.md`` file, and as HTML for the report (from the blocks, so the
    tables never go through Markdown)."""

    blocks: tuple[Block, ...]

    @property
    def tables(self) -> list[Table]:
        return [b.table for b in self.blocks if b.kind == "table"]

    def captioned_tables(self) -> list[Table]:
        """The tables, each captioned by the last line of the text block above it (emphasis
        markers stripped): what the manifest's ``tables`` hold."""
        out, caption = [], ""
        for b in self.blocks:
            if b.kind == "table":
                out.append(dataclasses.replace(b.table, caption=caption))
            elif b.text.strip():
                caption = b.text.strip().splitlines()[-1].strip().lstrip("#").strip().strip("*_").strip()
        return out

    def to_markdown(self) -> str:
        parts = []
        for b in self.blocks:
            if b.kind == "heading":
                parts.append(f"### {b.text}")
            elif b.kind == "prose":
                parts.append(b.text)
            else:
                parts.append(b.table.to_markdown())
        return "\n\n".join(parts)

    def to_json(self) -> list:
        return [b.to_json() for b in self.blocks]

    @classmethod
    def from_json(cls, data: list) -> Document:
        return cls(tuple(Block.from_json(b) for b in data))
