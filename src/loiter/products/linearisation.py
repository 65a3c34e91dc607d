"""Product: the eigenvalues of the coupled loop at the target point P* against α (the centre
manifold of the law of [3]).

:func:`linearisation` is what ``loiter linearize`` and the step ``linearize`` call.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

from ._base import Claim, Context, Numbers, Product, Section, Step, Table

__all__ = ["LinearisationNumbers", "LinearisationProduct", "linearisation", "linearisation_numbers"]


@dataclass(frozen=True)
class LinearisationNumbers(Numbers):
    guidance: str
    centre_dim: list[int]
    min_centre_dim: int
    feedback_rate: list[float]
    max_abs_feedback_rate: float
    error_rate: list[float]
    smooth: bool


def _eigen_text(values) -> str:
    return "  ".join(f"{z.real:+.4f}{z.imag:+.4f}j" for z in values)


def linearisation(scenario=None, alphas=None, out_dir: str | Path | None = None):
    """Linearise at P* for each α (default: those of :func:`loiter.analysis.linearize.linearize`);
    with ``out_dir``, write ``OUT/linearize.nc`` (eigenvalues split into real and imaginary parts).

    Returns ``(dataset, paths written)``.
    """
    from ..analysis.linearize import linearize

    ds = linearize(scenario, alphas) if alphas else linearize(scenario)
    paths = []
    if out_dir is not None:
        from ..results import write_netcdf

        ds2 = ds.assign(eigenvalues_real=ds.eigenvalues.real, eigenvalues_imag=ds.eigenvalues.imag).drop_vars(
            "eigenvalues")
        paths.append(write_netcdf(ds2, Path(out_dir) / "linearize.nc"))
    return ds, paths


def linearisation_numbers(ds) -> tuple[LinearisationNumbers, Table]:
    """The key numbers and the table (one row per α) of a linearisation dataset."""
    rows = []
    for i in range(ds.sizes["alpha"]):
        d = ds.isel(alpha=i)
        rows.append((float(d.alpha), float(d.error_rate), abs(float(d.feedback_rate)), int(d.centre_dim),
                     _eigen_text(d.eigenvalues.values)))
    table = Table(f"eigenvalues at P* of law {ds.attrs['guidance']!r}; rates in 1/(R/v)",
                  ("alpha", "error_rate", "feedback_rate", "centre_dim", "eigenvalues"), tuple(rows))
    return LinearisationNumbers(guidance=ds.attrs["guidance"], centre_dim=[r[3] for r in rows],
                                min_centre_dim=min(r[3] for r in rows), feedback_rate=[r[2] for r in rows],
                                max_abs_feedback_rate=max(r[2] for r in rows), error_rate=[r[1] for r in rows],
                                smooth=bool(ds.smooth.all())), table


def _step_linearize(ctx: Context, rec: dict) -> LinearisationNumbers:
    s = ctx.settings
    cmd = ["loiter", "linearize", "--out", ctx.sub("linearize")]
    for a in s.linearize_alphas:
        cmd += ["--alpha", f"{a:g}"]
    rec["command"] = shlex.join(cmd)
    rec["params"] = {"alphas": list(s.linearize_alphas), "scenario": "default (paper HALE example, law of [3])"}
    rec["seeds"] = {}
    ds, paths = linearisation(None, s.linearize_alphas, ctx.out / "linearize")
    rec["outputs"] = [ctx.rel(p) for p in paths]
    numbers, table = linearisation_numbers(ds)
    rec["tables"] = {"linearize": table.to_json()}
    return numbers


_SECTION = """
<section id="linearize"><h2>Centre manifold of the law of [3]: why convergence is slow</h2>
{{ page.status_note("linearize") }}
{% set n = r.linearize %}
{% if n %}
{% set al = page.step("linearize").params.alphas %}
{% set cd, er, fb = n.centre_dim or [], n.error_rate or [], n.max_abs_feedback_rate %}
{% set best = al[er.index(er | max)] if er else none %}
{% set interior = er and best not in [al | min, al | max] %}
{% set same = (cd | unique | list | length) == 1 %}
<p>Linearising the coupled loop (truth of eq. 4, estimate of eq. 8) at the target point P* for α = {{ al | fmt }}: the observer-error block is Hurwitz for every α (slowest decay rate from {{ (er | min if er else none) | fmt(3) }} to {{ (er | max if er else none) | fmt(3) }} per R/v{% if interior %}, fastest at α = {{ best | fmt }}: a larger gain does not make the error decay faster near P*{% endif %}), but {% if same and cd %}every α leaves {{ cd[0] | fmt }}{% else %}between {{ (cd | min if cd else none) | fmt }} and {{ (cd | max if cd else none) | fmt }}{% endif %} eigenvalues on the imaginary axis: the state-feedback block {% if fb is not none and fb < 1e-9 %}has no decay at all (rate {{ fb | fmt(3) }}). {% else %}decays at a rate of at most {{ fb | fmt(3) }}. {% endif %}{% if n.min_centre_dim > 0 %}A centre manifold therefore governs the convergence: it is slower than any exponential (the flights above), whatever the observer gain — the price of a law that is flat at the target.{% else %}No eigenvalue lies on the imaginary axis: the convergence is exponential near P*.{% endif %}</p>
{{ page.step_table("linearize", "linearize", ["α", "error decay rate", "feedback decay rate", "centre dimension", "eigenvalues"], 4) }}
{{ page.command("linearize") }}
{% endif %}
</section>
"""

_CLAIM = """
{% set n = r.linearize %}
{% if n %}{% if (n.min_centre_dim or 0) > 0 %}<a href="#linearize">The law of [3] converges slowly</a>: at least {{ n.min_centre_dim | fmt }} eigenvalues on the imaginary axis at P* for every α tested (a centre manifold).{% else %}<a href="#linearize">Linearisation at P*</a>: no eigenvalue on the imaginary axis.{% endif %}{% endif %}
"""


def _g(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


class LinearisationProduct(Product):
    steps = (Step("linearize", "Linearisation at P*: centre manifold", _step_linearize,
                  lambda s: "α = " + ", ".join(map(_g, s.linearize_alphas))),)
    results = {"linearize": LinearisationNumbers}
    sections = (Section(30, _SECTION),)
    claims = (Claim(20, _CLAIM),)
