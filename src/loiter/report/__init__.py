"""``report.html``: the reproduction as one self-contained page, rendered from the typed results.

:func:`render_report` builds the page from a manifest of :func:`loiter.reproduce.reproduce` and
the files it lists, and from nothing else. Each step's ``numbers`` are read back into the typed
result of its product (:mod:`loiter.products`: a frozen dataclass, or a :class:`~loiter.products.Document`
of prose and tables) and each product renders its own sections with a Jinja template; the page
around them is ``templates/page.html.j2``. Prose that carries Markdown (the law table's and the
comparison's notes) goes through markdown-it-py (CommonMark); tables are HTML built from the typed
tables, never parsed back from Markdown.

The page needs no network: the figures are embedded as base64 ``data:`` URIs (PNG, the animation
GIF), the style and a short script are inline, and a Content-Security-Policy forbids every other
source. The script marks the page when it has loaded: ``<html data-report-check="ok">`` when every
image decoded (``naturalWidth > 0``) and every table is present, ``"error: ..."`` otherwise, so a
headless browser's ``--dump-dom`` shows the result (the tests drive Chromium to check it).
"""

from __future__ import annotations

import base64
import json
import math
from functools import cache
from pathlib import Path

from .._io import atomic_write

__all__ = ["fmt", "render_report", "write_report"]

_MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}


# --------------------------------------------------------------------------------------------
# Formatting (the filters of the templates)
# --------------------------------------------------------------------------------------------
def fmt(v, digits: int = 4) -> str:
    """A manifest value for the page: ``None`` (a non-finite number) as "n/a", floats to ``digits``
    significant digits, lists joined."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "n/a"
        if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e6):
            return f"{v:.{max(digits - 1, 1)}e}"
        return f"{v:.{digits}g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(fmt(x, digits) for x in v)
    return str(v)


def pct(v, digits=3) -> str:
    """A fraction as a percentage (``None``: "n/a")."""
    return "n/a" if v is None else f"{fmt(100.0 * v, digits)} %"


def duration(v) -> str:
    """A time in seconds, or "not reached within the horizon" for ``None``."""
    return "not reached within the horizon" if v is None else f"{fmt(v, 4)} s"


@cache
def _env():
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("loiter.report", "templates"),
                             autoescape=jinja2.select_autoescape(default=True, default_for_string=True),
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                             keep_trailing_newline=True)
    env.filters.update(fmt=fmt, pct=pct, duration=duration)
    return env


@cache
def _markdown():
    from markdown_it import MarkdownIt

    return MarkdownIt("commonmark", {"html": False})


class _Results(dict):
    """Step name -> typed result; a step that did not run ``ok`` reads as ``None``."""

    def __missing__(self, key):
        return None


class Page:
    """What the templates call: the step records, the typed results, and the embedding helpers,
    which count the images and tables the page holds (for the page's own check)."""

    def __init__(self, out_dir: Path, manifest: dict):
        from ..products import PRODUCTS

        self.out = Path(out_dir)
        self.m = manifest
        self.images = 0
        self.tables = 0
        self.steps = {s["name"]: s for s in manifest.get("steps", [])}
        self.results = _Results()
        for product in PRODUCTS:
            for st in product.steps:
                rec = self.steps.get(st.name)
                if rec and rec.get("status") == "ok":
                    self.results[st.name] = product.load(rec)

    # -- records ------------------------------------------------------------------------------
    def step(self, name):
        s = self.steps.get(name)
        return s if s and s.get("status") == "ok" else None

    def result(self, name):
        """The typed result of step ``name`` when it ran ``ok``, else ``None``."""
        return self.results.get(name)

    def step_rows(self) -> list[list]:
        """The provenance table: per step its status, wall time, command and outputs."""
        return [[s["name"], s["status"] + (f": {s.get('reason') or s.get('error')}" if s["status"] != "ok" else ""),
                 s.get("wall_time_s"), s.get("command") or "", ", ".join(s.get("outputs", []))]
                for s in self.m.get("steps", [])]

    def package_rows(self) -> list[list]:
        return [[k, v or "not installed"] for k, v in self.m.get("packages", {}).items()]

    # -- HTML pieces (Markup: already escaped) ---------------------------------------------------
    def _render(self, template: str, **kw):
        from markupsafe import Markup

        return Markup(_env().get_template(template).render(page=self, **kw).strip())

    def status_note(self, name):
        return self._render("status_note.html.j2", name=name, s=self.steps.get(name))

    def size_tag(self, name):
        """`` (sizes; not the README's full-size numbers)`` after a claim of a run at other sizes, else empty."""
        from markupsafe import Markup

        tag = self._render("size_tag.html.j2", z=(self.steps.get(name) or {}).get("sizes"))
        return Markup(" ") + tag if tag else tag

    def img(self, rel: str | None, alt: str, cls: str = "fig"):
        from markupsafe import Markup, escape

        if rel is None:
            return Markup("")
        path = self.out / rel
        if not path.is_file():
            return Markup(f'<p class="note failed">missing figure {escape(rel)}</p>')
        mime = _MIME.get(path.suffix.lower(), "application/octet-stream")
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        self.images += 1
        return Markup(f'<img class="{escape(cls)}" alt="{escape(alt)}" data-file="{escape(rel)}" '
                      f'src="data:{mime};base64,{data}">')

    def output(self, name: str, suffix: str) -> str | None:
        """The first output of step ``name`` ending in ``suffix``."""
        return next((o for o in (self.steps.get(name) or {}).get("outputs", []) if o.endswith(suffix)), None)

    def table(self, name: str, columns, rows, caption: str = "", digits: int = 4):
        self.tables += 1
        cells = [[v if isinstance(v, str) else fmt(v, digits) for v in r] for r in rows]
        return self._render("table.html.j2", name=name, columns=columns, rows=cells, caption=caption)

    def step_table(self, step: str, key: str, headers=None, digits=4):
        from markupsafe import Markup

        t = ((self.steps.get(step) or {}).get("tables") or {}).get(key)
        if not t:
            return Markup("")
        return self.table(f"{step}.{key}", headers or t["columns"], t["rows"], t.get("caption", ""), digits)

    def command(self, step: str):
        return self._render("command.html.j2", s=self.steps.get(step) or {})

    def document(self, name: str, doc):
        """A :class:`~loiter.products.Document`: headings, prose through markdown-it, tables as HTML."""
        from markupsafe import Markup, escape

        parts = []
        for b in doc.blocks:
            if b.kind == "heading":
                parts.append(Markup(f"<h5>{escape(b.text)}</h5>"))
            elif b.kind == "prose":
                parts.append(Markup(_markdown().render(b.text).strip()))
            else:
                parts.append(self.table(f"{name}.{self.tables + 1}", b.table.columns, b.table.rows))
        return Markup("\n").join(parts)


def render_report(manifest: dict, out_dir: str | Path) -> str:
    """The HTML text of the report of ``manifest`` (figures read from ``out_dir``)."""
    from ..products import PRODUCTS

    p = Page(Path(out_dir), manifest)
    env = _env()
    sections = sorted(((s.order, s.template) for prod in PRODUCTS for s in prod.sections), key=lambda x: x[0])
    claims = sorted(((c.order, c.template) for prod in PRODUCTS for c in prod.claims), key=lambda x: x[0])
    from markupsafe import Markup

    body = [Markup(env.from_string(t).render(page=p, r=p.results).strip()) for _, t in sections]
    items = [Markup(env.from_string(t).render(page=p, r=p.results).strip()) for _, t in claims]
    body += [p._render("scenarios.html.j2"), p._render("provenance.html.j2", m=manifest)]
    return env.get_template("page.html.j2").render(page=p, m=manifest, body=[b for b in body if b],
                                                   claims=[i for i in items if i])


def write_report(out_dir: str | Path, manifest: dict | None = None) -> Path:
    """Write ``OUT/report.html`` from ``manifest`` (default: ``OUT/manifest.json``); returns its path."""
    out = Path(out_dir)
    if manifest is None:
        manifest = json.loads((out / "manifest.json").read_text())
    text = render_report(manifest, out)
    return atomic_write(out / "report.html", text)
