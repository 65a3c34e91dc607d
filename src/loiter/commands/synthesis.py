"""``loiter synthesis``: the paper's Figure 1 and the checks of the closed form."""

from __future__ import annotations

import click

from ._common import OutDir, out_options, verbosity_options, wrote


@click.command(name="synthesis")
@click.option("-n", "--grid", "n", type=click.IntRange(51, 2001), default=401, show_default=True,
              help="Grid points per axis of the region map.")
@click.option("--extent", type=click.FloatRange(1.0, 100.0), default=6.0, show_default=True,
              help="Half-width of the plotted reduced plane, in loiter radii (a ratio).")
@click.option("--check", "n_check", type=click.IntRange(0, 100_000), default=2000, show_default=True,
              help="Random points on which the closed form is checked against the Dubins minimisation (0: skip).")
@out_options("loiter-out/synthesis", "Folder for synthesis.png/.pdf.")
@verbosity_options
def command(n, extent, n_check, out, force):
    """Draw the time-optimal synthesis of the reduced system (the paper's Figure 1).

    Regions coloured by optimal control word, switching curves, cut locus, level sets of the
    minimum time to join the loiter circle, and a few optimal trajectories. Also checks the closed
    form against an independent minimisation of the Dubins distance over the merge point.
    """
    guard = OutDir(out, force=force)
    from ..products.synthesis import CHECK_BOX, dubins_check, synthesis_figure

    with guard:
        paths = synthesis_figure(out, n=n, extent=extent)
    wrote(*paths)
    if n_check:
        check = dubins_check(n_check)
        click.echo(f"closed form vs Dubins minimisation on {n_check} random points in "
                   f"[{CHECK_BOX[0]:g}, {CHECK_BOX[1]:g}]^2: max |dT| = {check.dubins_max_abs_dT:.2e} (R/v)")
