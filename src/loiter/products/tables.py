"""Products: the law table (law × observer × noise) and the comparison with the baselines.

Both results are an xarray Dataset (written to netCDF) and a :class:`~loiter.document.Document`
of prose and tables (:func:`loiter.analysis.laws.law_document`,
:func:`loiter.analysis.compare.compare_document`). :func:`laws` and :func:`compare` are what
``loiter laws`` / ``loiter compare`` and the steps ``laws`` / ``compare`` call.
"""

from __future__ import annotations

import importlib
import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_write
from ..document import Document
from ..errors import ConfigError
from ._base import Claim, Context, Product, Section, Step, StepSkipped

__all__ = ["CompareProduct", "DocumentResult", "LawsProduct", "compare", "dataset_summary", "laws"]


@dataclass(frozen=True)
class DocumentResult:
    """What the report reads back of a tabular step: the dataset's summary (the manifest's
    ``numbers``) and its document."""

    summary: dict
    document: Document

    def to_json(self) -> dict:
        return self.summary


def dataset_summary(ds) -> dict:
    """Dimensions, variables and the scalar numeric attributes (e.g. the law table's goal numbers)."""
    attrs = {str(k): v.item() if isinstance(v, np.generic) else v for k, v in ds.attrs.items()}
    return {"dims": {str(k): int(v) for k, v in ds.sizes.items()}, "data_vars": sorted(map(str, ds.data_vars)),
            "attrs": {k: v for k, v in attrs.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}}


def _optional_module(name: str):
    """Import ``name``; a missing module (not a missing dependency inside it) skips the step."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
            raise StepSkipped(f"module not available ({name})") from None
        raise


def laws(out_dir: str | Path, *, quick: bool = False, seed: int = 0, workers: int = 1):
    """The law table (its cells flown in ``workers`` processes): write ``laws.md`` (with a header
    naming the command), ``laws.csv`` and ``laws.nc`` into ``out_dir``. Returns ``(dataset,
    document, paths written)``."""
    from ..results import write_netcdf

    mod = importlib.import_module("loiter.analysis.laws")

    ds = mod.law_table(quick=quick, seed=seed, workers=workers)
    if seed:
        ds.attrs["command"] += f" --seed {seed}"
    doc = mod.law_document(ds)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header = (f"# loiter law table\n\nCommand: `{ds.attrs['command']}` (loiter {ds.attrs['loiter_version']}, "
              f"{ds.attrs['runtime_s']:.0f} s).\n\n")
    md = atomic_write(out / "laws.md", header + doc.to_markdown() + "\n")
    csv = out / "laws.csv"
    table = ds[list(mod.SUMMARY)].to_dataframe()
    atomic_write(csv, lambda tmp: table.to_csv(tmp))
    return ds, doc, [md, csv, write_netcdf(ds, out / "laws.nc")]


def compare(suite_path: str | Path | None, out_dir: str | Path, *, quick: bool = False, progress: bool = False,
            scenarios=None, workers: int = 1):
    """The comparison on ``suite_path`` (default: the shipped suite; ``scenarios``: only those of its
    scenarios; ``workers``: processes, see :func:`loiter.analysis.compare.run_compare`): write
    ``compare.nc``, ``compare.csv`` and ``compare.md`` into ``out_dir``. Returns ``(dataset,
    document, paths written)``."""
    mod = importlib.import_module("loiter.analysis.compare")
    ds = mod.run_compare(suite_path, quick=quick, progress=progress, scenarios=scenarios, workers=workers)
    return ds, mod.compare_document(ds), mod.write_outputs(ds, out_dir)


def _record(rec: dict, ds, doc: Document, prefix: str) -> DocumentResult:
    rec["markdown"] = doc.to_markdown() + "\n"
    rec["document"] = doc.to_json()
    rec["tables"] = {f"{prefix}_{i}": t.to_json() for i, t in enumerate(doc.captioned_tables())}
    return DocumentResult(dataset_summary(ds), doc)


def _step_laws(ctx: Context, rec: dict) -> DocumentResult:
    kw = dict(ctx.settings.laws_kwargs)
    if set(kw) - {"quick", "seed"}:
        raise ConfigError(f"laws_kwargs: unknown {', '.join(sorted(set(kw) - {'quick', 'seed'}))} "
                          "(allowed: quick, seed)")
    rec["command"] = shlex.join(["loiter", "laws", "--out", ctx.sub("laws")]
                                + (["--quick"] if kw.get("quick") else [])
                                + (["--seed", str(kw["seed"])] if kw.get("seed") else []))
    rec["params"] = kw
    rec["seeds"] = {"seed": kw.get("seed")}
    _optional_module("loiter.analysis.laws")
    # the recorded command's process count, loiter laws' default (the table does not depend on it)
    workers = importlib.import_module("loiter.analysis._pool").DEFAULT_WORKERS
    ds, doc, paths = laws(ctx.out / "laws", quick=bool(kw.get("quick")), seed=int(kw.get("seed") or 0),
                          workers=workers)
    rec["outputs"] = [ctx.rel(p) for p in paths]
    return _record(rec, ds, doc, "laws")


def _step_compare(ctx: Context, rec: dict) -> DocumentResult:
    kw = dict(ctx.settings.compare_kwargs)
    if set(kw) - {"quick"}:
        raise ConfigError(f"compare_kwargs: unknown {', '.join(sorted(set(kw) - {'quick'}))} (allowed: quick)")
    rec["command"] = shlex.join(["loiter", "compare", "--out", ctx.sub("compare"), "--no-progress"]
                                + (["--quick"] if kw.get("quick") else []))
    rec["params"] = {"suite_path": None, **kw}
    rec["seeds"] = {"note": "the suite's own seed (see its dataset)"}
    _optional_module("loiter.analysis.compare")
    # the recorded command's process count, loiter compare's default (the dataset does not depend on it)
    workers = importlib.import_module("loiter.analysis.compare").DEFAULT_WORKERS
    ds, doc, paths = compare(None, ctx.out / "compare", quick=bool(kw.get("quick")), progress=ctx.bars,
                             workers=workers)
    rec["outputs"] = [ctx.rel(p) for p in paths]
    found = {key: ds.attrs[key] for key in ("seed", "seeds") if key in ds.attrs}
    if found:
        rec["seeds"] = found
    return _record(rec, ds, doc, "compare")


def _laws_sizes(s) -> str:
    mode = "quick" if s.laws_kwargs.get("quick") else "full"
    try:
        m = getattr(importlib.import_module("loiter.analysis.laws"), mode.upper())
        return f"{mode} mode, {m['n_starts']} starts per law, horizon {m['horizon']:g} R/v"
    except (ImportError, AttributeError, KeyError, TypeError):  # a module without the sizes: say the mode
        return f"the law table's {mode} mode"


def _compare_sizes(s) -> str:
    from .._config import read_toml

    mode = "quick" if s.compare_kwargs.get("quick") else "full"
    try:
        path = importlib.import_module("loiter.analysis.compare").default_suite_path()
        starts = read_toml(path, "suite file")[0]["modes"][mode]["starts"]
    except (ImportError, AttributeError, ConfigError, KeyError, TypeError):
        return f"the suite's {mode} mode"
    return f"the suite's {mode} mode, {starts} starts per cell"


def _section(name: str, title: str, intro: str) -> str:
    return f"""
<section id="{name}"><h2>{title}</h2>
{{{{ page.status_note("{name}") }}}}
{{% set res = r.{name} %}}
{{% if res %}}
<p>{intro}</p>
{{{{ page.document("{name}", res.document) }}}}
{{% for note in page.step("{name}").get("notes", []) %}}<p class="note">{{{{ note }}}}</p>{{% endfor %}}
{{{{ page.command("{name}") }}}}
{{% endif %}}
</section>
"""


def _claim(name: str) -> str:
    return f"""
{{% set s = page.steps.get("{name}") %}}
{{% if s and s.status != "ok" %}}<a href="#{name}">{{{{ s.title }}}}</a>: {{{{ s.status }}}}{{% if s.get("reason") or s.get("error") %}}: {{{{ s.get("reason") or s.get("error") }}}}{{% endif %}}{{% endif %}}
"""


class _DocumentProduct(Product):
    @classmethod
    def load(cls, rec: dict) -> DocumentResult:
        return DocumentResult(rec.get("numbers") or {}, Document.from_json(rec.get("document") or []))


class LawsProduct(_DocumentProduct):
    steps = (Step("laws", "Law x observer x noise table", _step_laws, _laws_sizes),)
    sections = (Section(60, _section(
        "laws", "Laws × observers × noise",
        "The smooth law of [3] against the time-optimal feedback and the other laws, each with several "
        "observers and sensor-noise levels (table produced by <code>loiter.analysis.laws</code>).")),)
    claims = (Claim(60, _claim("laws")),)


class CompareProduct(_DocumentProduct):
    steps = (Step("compare", "Comparison with the baselines", _step_compare, _compare_sizes),)
    sections = (Section(70, _section(
        "compare", "Comparison with the baselines",
        "The paper's method against published loiter laws, range-only and full-state, on a common suite "
        "of scenarios (table produced by <code>loiter.analysis.compare</code>, whose documentation "
        "defines the columns).")),)
    claims = (Claim(70, _claim("compare")),)
