"""Product: the basin fraction against the observer gain α (Theorem 1).

:func:`basin` runs (or resumes) the sweep and draws ``basin.png``; ``loiter basin`` and the step
``basin`` call it.
"""

from __future__ import annotations

import json
import shlex
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_write
from ._base import Claim, Context, Numbers, Product, Section, Step, Table

__all__ = ["BasinNumbers", "BasinProduct", "basin", "basin_numbers"]


@dataclass(frozen=True)
class BasinNumbers(Numbers):
    alphas: list[float]
    basin_fraction: list[float]
    median_settle_time_norm: list[float | None]
    min_fraction: float
    max_fraction: float
    fraction_at_largest_alpha: float
    fraction_at_smallest_alpha: float
    monotone_in_alpha: bool
    chunks_reused: int
    n_chunks: int


def basin(spec, out_dir: str | Path, *, scheduler: str | None = None, workers: int = 1, progress=None):
    """Run (or resume) the basin sweep ``spec`` into ``out_dir`` and draw ``basin.png``.

    Returns ``(dataset, paths written)``.
    """
    from ..figures.basin import plot_basin
    from ..sweep import run_sweep

    out = Path(out_dir)
    ds = run_sweep(spec, out, scheduler=scheduler, workers=workers, progress=progress)
    png = out / "basin.png"
    fig = plot_basin(ds)
    atomic_write(png, lambda tmp: fig.savefig(tmp, dpi=110))
    return ds, [out / "result.nc", png]


def basin_numbers(ds, *, chunks_reused: int, n_chunks: int) -> tuple[BasinNumbers, Table]:
    """The key numbers and the table of a basin dataset."""
    rows = [(float(a), float(f), float(m)) for a, f, m in
            zip(ds.alpha.values, ds.basin_fraction.values, ds.median_settle_time.values)]
    table = Table("basin fraction against the observer gain α",
                  ("alpha", "basin_fraction", "median_settle_time_R_per_v"), tuple(rows))
    al = [r[0] for r in rows]
    frac = [r[1] for r in rows]
    return BasinNumbers(alphas=al, basin_fraction=frac, median_settle_time_norm=[r[2] for r in rows],
                        min_fraction=min(frac), max_fraction=max(frac),
                        fraction_at_largest_alpha=frac[int(np.argmax(al))],
                        fraction_at_smallest_alpha=frac[int(np.argmin(al))],
                        monotone_in_alpha=bool(np.all(np.diff(np.asarray(frac)[np.argsort(al)]) >= 0)),
                        chunks_reused=chunks_reused, n_chunks=n_chunks), table


def _step_basin(ctx: Context, rec: dict) -> BasinNumbers:
    s = ctx.settings
    cmd = ["loiter", "basin", "--out", ctx.sub("basin"), "-n", str(s.basin_n), "--extent", f"{s.basin_extent:g}",
           "--horizon", f"{s.basin_horizon:g} R/v", "--tolerance", f"{s.basin_tolerance:g}"]
    for a in s.basin_alphas:
        cmd += ["--alpha", f"{a:g}"]
    rec["command"] = shlex.join(cmd)
    from ..analysis.basin import BasinSpec
    from ..scenario import Scenario
    from ..sweep import MANIFEST as SWEEP_JSON
    from ..sweep import fingerprint, finished_chunks

    sc = Scenario()
    spec = BasinSpec(scenario_toml=sc.to_toml(), alphas=list(s.basin_alphas), extent=s.basin_extent, n=s.basin_n,
                     horizon_norm=s.basin_horizon, tolerance=s.basin_tolerance)
    rec["params"] = {"alphas": list(s.basin_alphas), "extent": s.basin_extent, "n": s.basin_n,
                     "horizon_norm": s.basin_horizon, "tolerance": s.basin_tolerance, "runs": spec.n_runs,
                     "scenario": "default (paper HALE example)"}
    rec["seeds"] = {"run.seed": int(sc.run.seed)}
    out = ctx.out / "basin"
    reused = 0
    if (out / SWEEP_JSON).exists():  # our own folder: resume the same sweep, replace another one
        old = json.loads((out / SWEEP_JSON).read_text())
        if old.get("fingerprint") != fingerprint(spec):
            shutil.rmtree(out)
        else:
            reused = len(finished_chunks(spec, out))
    ds, paths = basin(spec, out, progress=ctx.bars)
    rec["outputs"] = [ctx.rel(p) for p in paths]
    numbers, table = basin_numbers(ds, chunks_reused=reused, n_chunks=spec.n_chunks)
    rec["tables"] = {"basin": table.to_json()}
    return numbers


def _g(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


_SECTION = """
<section id="basin"><h2>Theorem 1 (semi-global): basin of attraction against α</h2>
{{ page.status_note("basin") }}
{% set n = r.basin %}
{% if n %}
{% set par = page.step("basin").params %}
{{ page.img(page.output("basin", ".png"), "basin maps and basin fraction against α") }}
{% set al, fr = n.alphas, n.basin_fraction %}
{% set lo, hi = al | min, al | max %}
{% set f_lo, f_hi = n.fraction_at_smallest_alpha, n.fraction_at_largest_alpha %}
<p>Theorem 1 promises, for any compact set of starts, a gain α large enough that the coupled loop converges from all of it. Over a {{ par.n | fmt }} × {{ par.n | fmt }} grid of reduced starts in [−{{ par.extent | fmt }}, {{ par.extent | fmt }}]² loiter radii (estimate started from the range only), a run counts as converged when it stays within {{ par.tolerance | pct }} of R for a revolution within {{ par.horizon_norm | fmt }} R/v. The converging fraction is <b>{{ f_lo | pct }}</b> at α = {{ lo | fmt }} and <b>{{ f_hi | pct }}</b> at α = {{ hi | fmt }}; it {% if n.monotone_in_alpha %}grows with α{% else %}does not grow monotonically with α (lowest, {{ fr | min | pct }}, at α = {{ al[fr.index(fr | min)] | fmt }}), {% if (f_hi or 0) > (f_lo or 0) %}but it is higher at the largest α than at the smallest{% else %}and it is not higher at the largest α than at the smallest{% endif %}{% endif %}. At α = {{ hi | fmt }} {% if f_hi is not none and f_hi >= 1.0 %}every start of the grid converges, as the theorem predicts for a large enough gain{% else %}not every start converges yet: the gain the theorem asks for this set is larger, or the horizon too short{% endif %}. The median settle time is {{ n.median_settle_time_norm[0] | fmt(3) }} R/v at α = {{ al[0] | fmt }} and {{ n.median_settle_time_norm[-1] | fmt(3) }} R/v at α = {{ al[-1] | fmt }}. The tolerance is wide because the law of [3] converges slowly (centre manifold above).</p>
{{ page.step_table("basin", "basin", ["α", "basin fraction", "median settle time [R/v]"], 4) }}
{{ page.command("basin") }}
{% endif %}
</section>
"""

_CLAIM = """
{% set n = r.basin %}
{% if n %}<a href="#basin">Theorem 1, semi-global stabilisation</a>: the basin fraction goes from {{ n.fraction_at_smallest_alpha | pct }} at α = {{ n.alphas | min | fmt }} to {{ n.fraction_at_largest_alpha | pct }} at α = {{ n.alphas | max | fmt }}{{ page.size_tag("basin") }}.{% endif %}
"""


class BasinProduct(Product):
    steps = (Step("basin", "Theorem 1: basin fraction against α", _step_basin,
                  lambda s: (f"{s.basin_n} × {s.basin_n} starts in [−{_g(s.basin_extent)}, {_g(s.basin_extent)}]², "
                             f"α = {', '.join(map(_g, s.basin_alphas))}, horizon {_g(s.basin_horizon)} R/v")),)
    results = {"basin": BasinNumbers}
    sections = (Section(40, _SECTION),)
    claims = (Claim(10, _CLAIM),)
