"""Product: the time-optimal synthesis (paper Figure 1) and its two independent checks.

Steps ``figure1`` (the figure and the closed form against a Dubins minimisation; ``loiter
synthesis`` calls the same functions) and ``hjb`` (the observed order of a semi-Lagrangian HJB
solution against the closed form).
"""

from __future__ import annotations

import math
import shlex
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_write
from ._base import Claim, Context, Numbers, Product, Section, Step, Table, py_command

__all__ = ["DubinsCheck", "HJBOrder", "SynthesisProduct", "dubins_check", "hjb_order", "synthesis_figure"]

#: the box of the random check points (reduced plane, loiter radii) and their seed
CHECK_BOX = (-8.0, 8.0)
CHECK_SEED = 0


@dataclass(frozen=True)
class DubinsCheck(Numbers):
    """The closed-form minimum time against an independent Dubins minimisation on random points."""

    dubins_max_abs_dT: float
    dubins_points: int
    dubins_check_time_s: float


@dataclass(frozen=True)
class HJBOrder(Numbers):
    """Observed order of the HJB solution's error against the closed form under grid refinement."""

    scheme_order: int
    observed_order_mean: float | None
    observed_order_max: float | None
    finest_n: int
    finest_mean_error: float
    finest_max_error: float
    coarsest_mean_error: float


def synthesis_figure(out_dir: str | Path, *, n: int = 401, extent: float = 6.0) -> list[Path]:
    """Draw Figure 1 into ``out_dir`` (``synthesis.png``/``.pdf``); returns the paths."""
    from ..figures.synthesis import draw_synthesis

    return draw_synthesis(out_dir, n=n, extent=extent)


def dubins_check(points: int, *, seed: int = CHECK_SEED, box=CHECK_BOX) -> DubinsCheck:
    """max |T_closed_form − T_dubins| on ``points`` uniform random points of ``box``² (R/v)."""
    from ..synthesis import min_time, min_time_dubins

    rng = np.random.default_rng(seed)
    x, y = rng.uniform(box[0], box[1], (2, points))
    t0 = time.perf_counter()
    err = float(np.max(np.abs(min_time(x, y) - min_time_dubins(x, y))))
    return DubinsCheck(dubins_max_abs_dT=err, dubins_points=points, dubins_check_time_s=time.perf_counter() - t0)


def hjb_order(ns, L: float = 6.0, exclude: float = 0.3) -> tuple[HJBOrder, Table]:
    """Solve the HJB equation on polar grids ``n`` in ``ns`` and measure the error's observed order."""
    from ..synthesis import min_time_hjb

    rows, prev = [], None
    for n in ns:
        t0 = time.perf_counter()
        sol = min_time_hjb(n, L)
        dt = time.perf_counter() - t0
        mean, mx = sol.error(exclude)
        om = math.log2(prev[0] / mean) if prev else None
        ox = math.log2(prev[1] / mx) if prev else None
        rows.append((n, f"{sol.T.shape[0]}x{sol.T.shape[1]}", sol.sweeps, dt, mean, mx, om, ox))
        prev = (mean, mx)
    table = Table("HJB (semi-Lagrangian, polar grid) against the closed form",
                  ("n", "nodes", "sweeps", "time_s", "mean_error", "max_error", "order_mean", "order_max"),
                  tuple(rows))
    return HJBOrder(scheme_order=1, observed_order_mean=rows[-1][6], observed_order_max=rows[-1][7],
                    finest_n=ns[-1], finest_mean_error=rows[-1][4], finest_max_error=rows[-1][5],
                    coarsest_mean_error=rows[0][4]), table


def _step_figure1(ctx: Context, rec: dict) -> DubinsCheck:
    s = ctx.settings
    rec["command"] = shlex.join(["loiter", "synthesis", "--out", ctx.sub("fig1"), "-n", str(s.synthesis_n),
                                 "--extent", "6", "--check", str(s.dubins_points)])
    rec["params"] = {"n": s.synthesis_n, "extent": 6.0, "check_points": s.dubins_points, "check_box": list(CHECK_BOX)}
    rec["seeds"] = {"check_points": CHECK_SEED}
    paths = synthesis_figure(ctx.out / "fig1", n=s.synthesis_n, extent=6.0)
    rec["outputs"] = [ctx.rel(p) for p in paths]
    return dubins_check(s.dubins_points)


def _step_hjb(ctx: Context, rec: dict) -> HJBOrder:
    s = ctx.settings
    ns = tuple(int(n) for n in s.hjb_ns)
    rec["command"] = py_command("from loiter.synthesis import min_time_hjb\n"
                                f"for n in {ns!r}: print(n, min_time_hjb(n, 6.0).error(0.3))")
    rec["params"] = {"n": list(ns), "L": 6.0, "exclude_target": 0.3}
    rec["seeds"] = {}
    result, table = hjb_order(ns, 6.0, 0.3)
    ctx.out.joinpath("hjb").mkdir(parents=True, exist_ok=True)
    csv = ctx.out / "hjb" / "hjb_order.csv"
    atomic_write(csv, ",".join(table.columns) + "\n"
                 + "\n".join(",".join("" if v is None else str(v) for v in r) for r in table.rows) + "\n")
    rec["outputs"] = [ctx.rel(csv)]
    rec["tables"] = {"hjb": table.to_json()}
    return result


_SECTION = """
<section id="synthesis"><h2>Figure 1: the time-optimal synthesis</h2>
{{ page.status_note("figure1") }}
{% set n = r.figure1 %}
{% if n %}
{% set s1 = page.step("figure1") %}
{{ page.img(page.output("figure1", ".png"), "Figure 1: time-optimal synthesis of the reduced system") }}
<p>The paper draws the time-optimal synthesis to the loiter point of the reduced system (eq. 4) in Figure 1 without formulas. Here it is computed in closed form (regions by the optimal control word, switching curves, cut loci, the barrier across which the minimum time jumps) and checked against an independent minimisation of the Dubins distance over the merge point: on <b>{{ n.dubins_points | fmt }}</b> random points of [{{ s1.params.check_box[0] | fmt }}, {{ s1.params.check_box[1] | fmt }}]² the two agree to max |ΔT| = <b>{{ n.dubins_max_abs_dT | fmt(3) }}</b> R/v{{ ", i.e. to rounding error" if (n.dubins_max_abs_dT if n.dubins_max_abs_dT is not none else 1.0) < 1e-9 else ": they disagree somewhere, the synthesis needs a look" }}.</p>
{{ page.command("figure1") }}
{% endif %}
<h3>HJB check</h3>
{{ page.status_note("hjb") }}
{% set h = r.hjb %}
{% if h %}
{% set om, order = h.observed_order_mean, h.scheme_order %}
{% set agree = om is not none and order is not none and (om - order) | abs <= 0.25 * order %}
<p>A second, independent check solves the Hamilton–Jacobi–Bellman equation of the minimum time on polar grids with a semi-Lagrangian scheme of order {{ order | fmt }}, from the dynamics only. The area-weighted mean error against the closed form falls from {{ h.coarsest_mean_error | fmt(3) }} to {{ h.finest_mean_error | fmt(3) }} at n = {{ h.finest_n | fmt }}; its observed order on the finest refinement is <b>{{ om | fmt(3) }}</b>{% if agree %}, the order of the scheme: the HJB solutions converge to the closed form.{% else %}, not the order {{ order | fmt }} of the scheme: a discrepancy to look into.{% endif %} The maximum error converges irregularly (observed order {{ h.observed_order_max | fmt(3) }}): it sits next to the cut loci, where the minimum time has a kink that interpolation smears.</p>
{{ page.step_table("hjb", "hjb", ["n", "nodes", "sweeps", "time [s]", "mean |T_hjb − T|", "max |T_hjb − T|", "order (mean)", "order (max)"], 3) }}
{{ page.command("hjb") }}
{% endif %}
</section>
"""

_CLAIM = """
{% if r.figure1 %}
<a href="#synthesis">Figure 1, time-optimal synthesis</a>: closed form = Dubins minimisation to {{ r.figure1.dubins_max_abs_dT | fmt(3) }} R/v{% if r.hjb %}; HJB mean error converges with observed order {{ r.hjb.observed_order_mean | fmt(3) }}{% endif %}{{ page.size_tag("figure1") }}.
{% endif %}
"""


class SynthesisProduct(Product):
    steps = (
        Step("figure1", "Figure 1: time-optimal synthesis (closed form vs Dubins minimisation)", _step_figure1,
             lambda s: (f"synthesis on a {s.synthesis_n} × {s.synthesis_n} grid, Dubins check on "
                        f"{s.dubins_points} random points")),
        Step("hjb", "Synthesis check: HJB observed order", _step_hjb,
             lambda s: "HJB grids n = " + ", ".join(map(str, s.hjb_ns))),
    )
    results = {"figure1": DubinsCheck, "hjb": HJBOrder}
    sections = (Section(10, _SECTION),)
    claims = (Claim(50, _CLAIM),)
