"""Product: the paper's flights (Figures 2-4) and the animation of the Figure 4 flight.

:func:`fly` is what ``loiter simulate`` and the steps ``figure2``..``figure4`` call (simulate,
write ``result.nc``, draw ``flight.png``); :func:`flight_numbers` the key numbers of one flight.
The step ``animation`` calls :func:`loiter.figures.animate.animate_flight`, as ``loiter animate``.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._base import Claim, Context, Numbers, Product, Section, Step, StepSkipped, relpath

__all__ = ["FLIGHTS", "AnimationNumbers", "FlightNumbers", "FlightsProduct", "flight_numbers", "fly"]

#: The paper's flights: (step, scenario file, paper figure).
FLIGHTS = (("figure2", "paper-fig2-alpha30.toml", 2), ("figure3", "paper-fig3-alpha0.1.toml", 3),
           ("figure4", "paper-fig4-moving-target.toml", 4))
#: the coarse band (fraction of R) whose settle time is reported beside the scenario's tolerance
COARSE_TOLERANCE = 0.10
#: the observer error (normalised) whose first lasting crossing is reported
OBSERVER_THRESHOLD = 1e-2


@dataclass(frozen=True)
class FlightNumbers(Numbers):
    """Key numbers of one flight (run 0 of a result of :func:`loiter.simulate`); times in seconds,
    lengths in metres, ``None`` for "not reached"."""

    status: str
    alpha: float | None
    loiter_radius_m: float
    airspeed_m_per_s: float
    time_scale_s: float
    horizon_s: float
    tolerance: float
    settle_time_s: float | None
    coarse_tolerance: float
    settle_time_10pct_s: float | None
    final_radius_error_m: float
    steady_mean_abs_radius_error_m: float
    steady_max_abs_radius_error_m: float
    steady_revolutions: float
    final_err_norm: float
    max_abs_u: float
    observer_error_threshold: float
    observer_error_below_threshold_after_s: float | None
    target_speed_m_per_s: float
    target_speed_fraction: float


@dataclass(frozen=True)
class AnimationNumbers(Numbers):
    frames: int
    width_px: int
    height_px: int
    bytes: int


def fly(scenario, out_dir: str | Path, *, integrator: str | None = None, figure: bool = True, painter=None):
    """Simulate ``scenario``, write ``OUT/result.nc`` and (``figure``) ``OUT/flight.png``.

    ``painter``: a started :class:`loiter.figures.flight.FlightFigureProcess` for ``out_dir``
    that draws the figure in its own process (a command starts it first thing; the same file).
    Returns ``(dataset, paths written)``.
    """
    from ..figures.flight import save_flight
    from ..results import write_netcdf
    from ..simulate import simulate

    ds = simulate(scenario, integrator=integrator)
    if painter is not None:
        painter.draw(ds)
    paths = [write_netcdf(ds, Path(out_dir) / "result.nc")]
    if figure:
        paths.append(painter.wait() if painter is not None else save_flight(ds, out_dir))
    return ds, paths


def flight_numbers(ds, sc) -> FlightNumbers:
    """The key numbers of run 0 of ``ds`` (a result of scenario ``sc``)."""
    from ..metrics import settle_time
    from ..results import status_names

    d = ds.isel(run=0)
    R = float(ds.attrs["loiter_radius_m"])
    v = float(ds.attrs["airspeed_m_per_s"])
    t = ds.time.values
    tx, ty = d.target_x.values, d.target_y.values
    ok = np.isfinite(tx) & np.isfinite(ty)
    last = np.flatnonzero(ok)[-1]
    tspeed = float(np.hypot(tx[last] - tx[0], ty[last] - ty[0]) / (t[last] - t[0])) if last > 0 else 0.0
    err = d.err_norm.values

    def stays_below(x, thr):
        bad = np.flatnonzero(~(x <= thr))
        if bad.size == 0:
            return float(t[0])
        return float(t[bad[-1] + 1]) if bad[-1] + 1 < t.size else None

    return FlightNumbers(
        status=status_names(ds)[0],
        alpha=float(getattr(sc.observer, "alpha", float("nan"))),
        loiter_radius_m=R, airspeed_m_per_s=v, time_scale_s=float(ds.attrs["time_scale_s"]),
        horizon_s=float(t[-1]), tolerance=float(ds.attrs["tolerance"]),
        settle_time_s=float(d.settle_time), coarse_tolerance=COARSE_TOLERANCE,
        settle_time_10pct_s=float(settle_time(ds, COARSE_TOLERANCE)[0]),
        final_radius_error_m=float(d.final_radius_error),
        steady_mean_abs_radius_error_m=float(d.steady_mean_abs_radius_error),
        steady_max_abs_radius_error_m=float(d.steady_max_abs_radius_error),
        steady_revolutions=float(sc.run.steady_revolutions),
        final_err_norm=float(d.final_err_norm), max_abs_u=float(d.max_abs_u),
        observer_error_threshold=OBSERVER_THRESHOLD,
        observer_error_below_threshold_after_s=stays_below(err, OBSERVER_THRESHOLD),
        target_speed_m_per_s=tspeed, target_speed_fraction=tspeed / v,
    )


def _step_flight(name: str, toml_name: str, figure: int):
    def step(ctx: Context, rec: dict) -> FlightNumbers:
        from ..scenario import load_scenario
        from ..shipped import scenarios_dir

        path = ctx.scenarios / toml_name
        sub = f"fig{figure}"
        # a shipped scenario by its name, which works from any folder
        arg = path.stem if path.parent.resolve() == scenarios_dir().resolve() else relpath(path)
        rec["command"] = shlex.join(["loiter", "simulate", arg, "--out", ctx.sub(sub)])
        text = path.read_text()
        sc = load_scenario(path)
        rec["params"] = {"scenario_file": toml_name, "scenario_name": sc.name, "paper_figure": figure,
                         "integrator": sc.run.integrator, "scenario_toml": text}
        rec["seeds"] = {"run.seed": int(sc.run.seed)}
        ds, paths = fly(sc, ctx.out / sub)
        rec["outputs"] = [ctx.rel(p) for p in paths]
        return flight_numbers(ds, sc)

    step.__name__ = f"_step_{name}"
    return step


def _step_animation(ctx: Context, rec: dict) -> AnimationNumbers:
    s = ctx.settings
    src = ctx.out / "fig4" / "result.nc"
    gif = ctx.out / "fig4" / "flight.gif"
    rec["command"] = shlex.join(["loiter", "animate", ctx.sub("fig4/result.nc"), "--out", ctx.sub("fig4/flight.gif"),
                                 "--frames", str(s.animation_frames), "--fps", str(s.animation_fps)])
    rec["params"] = {"result": "fig4/result.nc", "frames": s.animation_frames, "fps": s.animation_fps}
    rec["seeds"] = {}
    if ctx.records.get("figure4", {}).get("status") != "ok" or not src.exists():
        raise StepSkipped("needs the result of step figure4")
    from PIL import Image

    from ..figures.animate import animate_flight

    animate_flight(src, gif, frames=s.animation_frames, fps=s.animation_fps)
    rec["outputs"] = [ctx.rel(gif)]
    with Image.open(gif) as im:
        return AnimationNumbers(frames=int(im.n_frames), width_px=im.size[0], height_px=im.size[1],
                                bytes=gif.stat().st_size)


_FLIGHTS = """
{% set a, b = r.figure2, r.figure3 %}
<section id="flights"><h2>Figures 2 and 3: the paper's observer{% if a or b %} with {% for x in [a, b] if x %}α = {{ x.alpha | fmt }}{{ " and " if not loop.last }}{% endfor %}{% endif %}</h2>
{% for name in ("figure2", "figure3") %}
{{ page.status_note(name) }}
{% set s = page.step(name) %}
{% if s %}
<h3>{{ s.title }}</h3>
{{ page.img(page.output(name, ".png"), s.title) }}
{{ page.command(name) }}
{% endif %}
{% endfor %}
{% if a and b %}
{% macro band(x) %}{% if x.settle_time_s is not none %}reached after {{ x.settle_time_s | duration }}{% else %}not reached{% endif %}{% endmacro %}
<p>As in the paper's Figures 2 and 3, the drone starts far from the target, knows only the range, and the observer (eq. 8) recovers the reduced state while the law of [3] steers on the estimate. With α = {{ a.alpha | fmt }} the observer error stays below {{ a.observer_error_threshold | fmt }} (normalised) after {{ a.observer_error_below_threshold_after_s | duration }}; with α = {{ b.alpha | fmt }} after {{ b.observer_error_below_threshold_after_s | duration }}. In both flights the drone closes in on the loiter circle of radius {{ a.loiter_radius_m | fmt }} m, but slowly: it stays within {{ a.coarse_tolerance | pct }} of R after {{ a.settle_time_10pct_s | duration }} (α = {{ a.alpha | fmt }}) and {{ b.settle_time_10pct_s | duration }} (α = {{ b.alpha | fmt }}), while the {{ a.tolerance | pct }} band is {{ band(a) }} (α = {{ a.alpha | fmt }}, horizon {{ a.horizon_s | fmt }} s) and {{ band(b) }} (α = {{ b.alpha | fmt }}, horizon {{ b.horizon_s | fmt }} s). The final distance to the circle is {{ a.final_radius_error_m | fmt(3) }} m (α = {{ a.alpha | fmt }}) and {{ b.final_radius_error_m | fmt(3) }} m (α = {{ b.alpha | fmt }}). The slowness is the law of [3], not the observer: the observer error has long decayed when the drone is still off the circle (see the linearisation below).</p>
{% endif %}
{% set rows = [] %}
{% for name in ("figure2", "figure3", "figure4") if r[name] %}
{% set x = r[name] %}
{% set _ = rows.append([page.step(name).params.get("scenario_name", name), x.alpha, x.target_speed_m_per_s, x.horizon_s, x.settle_time_s, x.settle_time_10pct_s, x.final_radius_error_m, x.steady_mean_abs_radius_error_m, x.steady_max_abs_radius_error_m, x.observer_error_below_threshold_after_s, x.final_err_norm]) %}
{% endfor %}
{% if rows %}
{% set n0 = a or b or r.figure4 %}
{{ page.table("flights", ["scenario", "α", "target speed [m/s]", "horizon [s]", "stays within " ~ (n0.tolerance | pct) ~ " of R after [s]", "stays within " ~ (n0.coarse_tolerance | pct) ~ " of R after [s]", "final range − R [m]", "steady mean |range − R| [m]", "steady max |range − R| [m]", "observer error below threshold after [s]", "final |ẑ − z|"], rows, "key numbers of the paper flights (n/a: not reached within the horizon; observer threshold " ~ (n0.observer_error_threshold | fmt) ~ ", normalised)", 4) }}
{% endif %}
</section>
"""

_MOVING = """
<section id="moving"><h2>Figure 4: a slowly moving target leaves a bias</h2>
{{ page.status_note("figure4") }}
{% set n = r.figure4 %}
{% if n %}
{% set s = page.step("figure4") %}
{{ page.img(page.output("figure4", ".png"), s.title) }}
{% set f2 = r.figure2 %}
<p>The target moves at {{ n.target_speed_m_per_s | fmt(3) }} m/s ({{ n.target_speed_fraction | pct }} of the airspeed) while the observer keeps the paper's fixed-target model. The drone follows the target but settles on a biased, drifting orbit: the steady |range − R| over the last {{ n.steady_revolutions | fmt }} revolutions is <b>{{ n.steady_mean_abs_radius_error_m | fmt(3) }} m</b> on average (max {{ n.steady_max_abs_radius_error_m | fmt(3) }} m){% if f2 %}, against {{ f2.steady_mean_abs_radius_error_m | fmt(3) }} m for the fixed target of Figure 2 (α = {{ f2.alpha | fmt }}, horizon {{ f2.horizon_s | fmt }} s){% endif %}, and the estimate of the reduced state stays off (final |ẑ − z| = {{ n.final_err_norm | fmt(3) }}). The paper shows this run qualitatively; the bias is the price of the fixed-target model, and the curve below shows how it grows with the speed of the target or of the wind.</p>
{{ page.command("figure4") }}
{% endif %}
{{ page.status_note("animation") }}
{% if r.animation %}
{% set gif = page.output("animation", ".gif") %}
{% if gif %}
<h3>Animation</h3>
{{ page.img(gif, "animation of the Figure 4 flight", "anim") }}
<p>{{ r.animation.frames | fmt }} frames. Orange circle: the drone position implied by the estimate (ẑ2, ẑ3) and the true heading; right: the reduced plane following the trail.</p>
{% endif %}
{{ page.command("animation") }}
{% endif %}
</section>
"""

_CLAIM_FIG2 = """
{% set n = r.figure2 %}
{% if n %}<a href="#flights">Figure 2</a> (α = {{ n.alpha | fmt }}): {{ n.final_radius_error_m | fmt(3) }} m off the circle after {{ n.horizon_s | fmt }} s; within {{ n.coarse_tolerance | pct }} of R after {{ n.settle_time_10pct_s | duration }}.{% endif %}
"""

_CLAIM_FIG4 = """
{% set n = r.figure4 %}
{% if n %}<a href="#moving">Figure 4, moving target</a>: a steady bias of {{ n.steady_mean_abs_radius_error_m | fmt(3) }} m (mean |range − R|) at {{ n.target_speed_fraction | pct }} of the airspeed.{% endif %}
"""


class FlightsProduct(Product):
    steps = (
        *(Step(n, f"Figure {k}: {f.removesuffix('.toml')}", _step_flight(n, f, k)) for n, f, k in FLIGHTS),
        Step("animation", "Animation of the Figure 4 flight", _step_animation,
             lambda s: f"{s.animation_frames} frames at {s.animation_fps} fps"),
    )
    results = {"figure2": FlightNumbers, "figure3": FlightNumbers, "figure4": FlightNumbers,
               "animation": AnimationNumbers}
    sections = (Section(20, _FLIGHTS), Section(50, _MOVING))
    claims = (Claim(30, _CLAIM_FIG2), Claim(40, _CLAIM_FIG4))
