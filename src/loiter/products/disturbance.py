"""Product: the steady loiter-radius error against target speed and wind speed.

:func:`disturbance` is what ``loiter disturbance`` and the step ``disturbance`` call.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_write
from ._base import Context, Numbers, Product, Section, Step, Table

__all__ = ["DisturbanceNumbers", "DisturbanceProduct", "disturbance", "disturbance_numbers"]

HEADINGS_DEG = (0.0, 90.0, 180.0, 270.0)


@dataclass(frozen=True)
class DisturbanceNumbers(Numbers):
    target_mean_error_m: list[float]
    target_max_error_m: list[float]
    loiter_radius_m: float
    wind_mean_error_m: list[float]
    wind_max_error_m: list[float]
    fractions: list[float]
    airspeed_m_per_s: float


def disturbance(scenario, out_dir: str | Path, *, kinds=("target", "wind"), fractions=np.linspace(0.0, 0.3, 7),
                progress: bool = False):
    """Fly ``scenario`` for each kind (``"target"``, ``"wind"``) and speed; write
    ``disturbance_<kind>.nc``/``.csv`` and ``disturbance.png`` into ``out_dir``.

    Returns ``(curves, paths written)``: one dataset of
    :func:`loiter.analysis.disturbance.disturbance_curve` per kind.
    """
    from ..analysis.disturbance import disturbance_curve
    from ..figures.disturbance import plot_disturbance
    from ..results import write_netcdf

    out = Path(out_dir)
    curves, paths = [], []
    for k in kinds:
        ds = disturbance_curve(scenario, kind=k, fractions=fractions, progress=progress)
        curves.append(ds)
        paths.append(write_netcdf(ds, out / f"disturbance_{k}.nc"))
        R = ds.attrs["loiter_radius_m"]
        table = ds[["speed", "mean_error", "max_error"]].to_dataframe()
        table["mean_error_m"], table["max_error_m"] = table["mean_error"] * R, table["max_error"] * R
        paths.append(atomic_write(out / f"disturbance_{k}.csv", lambda tmp, table=table: table.to_csv(tmp)))
    fig = plot_disturbance(curves)
    paths.append(atomic_write(out / "disturbance.png", lambda tmp: fig.savefig(tmp, dpi=110)))
    return curves, paths


def disturbance_numbers(curves, fractions, kinds=("target", "wind")) -> tuple[DisturbanceNumbers, Table]:
    """The key numbers of the target and the wind curves (in that order) and the table; lengths in metres."""
    rows, numbers = [], {}
    for k, ds in zip(kinds, curves, strict=True):
        R = ds.attrs["loiter_radius_m"]
        mean_m, max_m = ds["mean_error"].values * R, ds["max_error"].values * R
        for f, sp, m, x in zip(fractions, ds["speed"].values, mean_m, max_m):
            rows.append((k, float(f), float(sp), float(m), float(x)))
        numbers[f"{k}_mean_error_m"] = mean_m.tolist()
        numbers[f"{k}_max_error_m"] = max_m.tolist()
        numbers["loiter_radius_m"] = float(R)
    numbers["fractions"] = np.asarray(fractions).tolist()
    numbers["airspeed_m_per_s"] = float(curves[0].attrs["airspeed_m_per_s"])
    table = Table("steady |range - R| over the last revolutions, four initial headings",
                  ("kind", "fraction_of_airspeed", "speed_m_per_s", "mean_error_m", "max_error_m"), tuple(rows))
    return DisturbanceNumbers(**numbers), table


def _step_disturbance(ctx: Context, rec: dict) -> DisturbanceNumbers:
    s = ctx.settings
    rec["command"] = shlex.join(["loiter", "disturbance", "--kind", "both", "--max-fraction",
                                 f"{s.disturbance_max_fraction:g}", "--points", str(s.disturbance_points),
                                 "--out", ctx.sub("disturbance")])
    fractions = np.linspace(0.0, s.disturbance_max_fraction, s.disturbance_points)
    rec["params"] = {"kinds": ["target", "wind"], "fractions": fractions.tolist(),
                     "headings_deg": list(HEADINGS_DEG), "scenario": "default (paper HALE example)"}
    from ..scenario import Scenario

    sc = Scenario()
    rec["seeds"] = {"run.seed": int(sc.run.seed)}
    curves, paths = disturbance(sc, ctx.out / "disturbance", fractions=fractions, progress=ctx.bars)
    rec["outputs"] = [ctx.rel(p) for p in paths]
    numbers, table = disturbance_numbers(curves, fractions)
    rec["tables"] = {"disturbance": table.to_json()}
    return numbers


_SECTION = """
<section id="disturbance"><h2>Steady error against target and wind speed</h2>
{{ page.status_note("disturbance") }}
{% set n = r.disturbance %}
{% if n %}
{{ page.img(page.output("disturbance", ".png"), "steady loiter error against disturbance speed") }}
{% set fr, tm, wm = n.fractions, n.target_mean_error_m, n.wind_mean_error_m %}
{% if fr and tm and wm %}
<p>Flying the default scenario from {{ page.step("disturbance").params.get("headings_deg", []) | length | fmt }} initial headings for each speed: the steady mean |range − R| goes from {{ tm[0] | fmt(3) }} m with a fixed target to {{ tm[-1] | fmt(3) }} m for a target moving at {{ fr[-1] | pct }} of the airspeed, and from {{ wm[0] | fmt(3) }} m to {{ wm[-1] | fmt(3) }} m for a wind of the same speed (loiter radius {{ n.loiter_radius_m | fmt }} m). The bias grows with the unmodelled motion: beyond slow targets the drone no longer loiters at the commanded radius, and a target-velocity (or wind) estimate is needed.</p>
{% endif %}
{{ page.step_table("disturbance", "disturbance", ["disturbance", "speed / airspeed", "speed [m/s]", "mean |range − R| [m]", "max |range − R| [m]"], 4) }}
{{ page.command("disturbance") }}
{% endif %}
</section>
"""


def _g(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


class DisturbanceProduct(Product):
    steps = (Step("disturbance", "Steady error against target and wind speed", _step_disturbance,
                  lambda s: (f"{s.disturbance_points} speeds from 0 to {_g(s.disturbance_max_fraction)} of the "
                             "airspeed")),)
    results = {"disturbance": DisturbanceNumbers}
    sections = (Section(55, _SECTION),)
