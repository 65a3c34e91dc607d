"""``loiter disturbance``: steady loiter-radius error against target speed and wind speed."""

from __future__ import annotations

import click

from ._common import OutDir, load_scenario_arg, out_options, scenario_argument, show_progress, verbosity_options, wrote


@click.command(name="disturbance")
@scenario_argument
@click.option("--kind", type=click.Choice(["target", "wind", "both"]), default="both", show_default=True,
              help="Move the target, blow the wind, or both (two curves).")
@click.option("--max-fraction", type=click.FloatRange(0.0, 1.0, max_open=True), default=0.3, show_default=True,
              help="Largest disturbance speed, as a fraction of the airspeed.")
@click.option("--points", type=click.IntRange(2, 200), default=7, show_default=True,
              help="Number of speeds from 0 to --max-fraction.")
@out_options("loiter-out/disturbance", "Folder for disturbance_<kind>.nc/.csv and disturbance.png.")
@verbosity_options
def command(scenario, kind, max_fraction, points, out, force):
    """Steady loiter-radius error against target speed and wind speed.

    For each speed from 0 to --max-fraction of the airspeed, flies SCENARIO (default: the paper's
    HALE example) from four initial headings and records the mean and max of |range - R| over the
    last revolutions. Writes the curves (netCDF and CSV) and a figure.
    """
    guard = OutDir(out, force=force)
    sc = load_scenario_arg(scenario)
    with guard:
        import numpy as np

        from ..products.disturbance import disturbance

        fractions = np.linspace(0.0, max_fraction, points)
        kinds = ("target", "wind") if kind == "both" else (kind,)
        curves, written = disturbance(sc, out, kinds=kinds, fractions=fractions, progress=show_progress())
    for k, ds in zip(kinds, curves):
        R = ds.attrs["loiter_radius_m"]
        click.echo(f"{k}: speed/airspeed -> steady |range - R| mean / max [m]")
        for f, m, x in zip(fractions, ds["mean_error"].values * R, ds["max_error"].values * R):
            click.echo(f"  {f:5.3f}  {m:9.2f}  {x:9.2f}")
    wrote(*written)
