"""``loiter simulate``: one scenario (or a batch of starts); summary, netCDF, the paper's Figure 2-4
layout."""

from __future__ import annotations

import math

import click

from ._common import TIME, OutDir, load_scenario_arg, out_options, scenario_argument, verbosity_options, wrote


def _fmt_time(t: float) -> str:
    return "not reached" if not math.isfinite(t) else f"{t:8.1f} s"


@click.command(name="simulate")
@scenario_argument
@click.option("--alpha", type=float, help="Observer gain α of eq. (8) (normalised, > 0); overrides observer.alpha.")
@click.option("--horizon", type=TIME, help="Simulated time ('1000 s', '20 min', '200 R/v'; a bare number is "
                                           "seconds); overrides run.horizon.")
@click.option("--integrator", type=click.Choice(["rk4", "reference"]),
              help="rk4: compiled fixed step (default); reference: scipy solve_ivp at tight tolerance.")
@click.option("--direction", type=click.Choice(["ccw", "cw"]), help="Loiter direction; overrides guidance.direction.")
@click.option("--no-figure", is_flag=True, help="Write the netCDF result only.")
@out_options("loiter-out/simulate", "Folder for the result (result.nc) and the figure (flight.png).")
@verbosity_options
def command(scenario, alpha, horizon, integrator, direction, no_figure, out, force):
    """Simulate SCENARIO (a TOML file; default: the paper's HALE example) and summarise it.

    Prints, per run: the time until the drone stays within the tolerance (1 % of the loiter radius
    by default) of the circle, the final radius error, the final observer error and max |u|; writes
    OUT/result.nc (xarray/netCDF) and OUT/flight.png (the layout of the paper's Figures 2-4).
    """
    guard = OutDir(out, force=force)
    # the figure is drawn in a process of its own, started first: it imports matplotlib while this
    # one loads the scenario and simulates (loiter.figures.flight.FlightFigureProcess)
    from ..figures.flight import FlightFigureProcess

    painter = FlightFigureProcess.start(out) if not no_figure else None
    try:
        sc = load_scenario_arg(scenario)
        over = {}
        if alpha is not None:
            over["observer.alpha"] = alpha
        if horizon is not None:
            over["run.horizon"] = horizon.seconds(sc.normalisation().time)
        if direction is not None:
            over["guidance.direction"] = direction
        if over:
            sc = sc.replace(**over)
        with guard:
            from ..metrics import settle_time
            from ..products.flights import fly
            from ..results import status_names

            ds, paths = fly(sc, out, integrator=integrator, figure=not no_figure, painter=painter)
            painter = None
    finally:
        if painter is not None:  # no figure to draw (the scenario or the run was refused)
            painter.cancel()
    R = ds.attrs["loiter_radius_m"]
    rate = math.degrees(ds.attrs["airspeed_m_per_s"] / R)
    tol = ds.attrs["tolerance"]
    t10 = settle_time(ds, 0.10)
    click.echo(f"scenario {sc.name!r}: {ds.sizes['run']} run(s), loiter radius R = {R:.1f} m, "
               f"airspeed {ds.attrs['airspeed_m_per_s']:.2f} m/s, time unit R/v = {ds.attrs['time_scale_s']:.2f} s, "
               f"horizon {float(ds.time[-1]):.0f} s, integrator {ds.attrs['integrator']}")
    for i, st in enumerate(status_names(ds)):
        d = ds.isel(run=i)
        ts = float(d.settle_time)
        click.echo(
            f"run {i}: {st}\n"
            f"  time to stay within {100 * tol:g} % of R : {_fmt_time(ts)}"
            + (f"  ({ts / ds.attrs['time_scale_s']:.1f} R/v)" if math.isfinite(ts) else "") + "\n"
            f"  time to stay within 10 % of R : {_fmt_time(t10[i])}\n"
            f"  final radius error           : {float(d.final_radius_error):+9.2f} m ({100 * float(d.final_radius_error) / R:+.2f} % of R)\n"
            f"  steady |radius error|        : mean {float(d.steady_mean_abs_radius_error):.2f} m, max {float(d.steady_max_abs_radius_error):.2f} m (last revolutions)\n"
            f"  final observer error |ẑ-z|   : {float(d.final_err_norm):.3e} (normalised)\n"
            f"  max |u|                      : {float(d.max_abs_u):.3f} of the loiter rate ({float(d.max_abs_u) * rate:.2f} deg/s)")
    wrote(*paths)
