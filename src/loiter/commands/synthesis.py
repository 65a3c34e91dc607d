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
    import numpy as np

    from ..figures.synthesis import draw_synthesis
    from ..synthesis.closed_form import min_time
    from ..synthesis.dubins import min_time_dubins

    with guard:
        paths = draw_synthesis(out, n=n, extent=extent)
    wrote(*paths)
    if n_check:
        rng = np.random.default_rng(0)
        x, y = rng.uniform(-8.0, 8.0, (2, n_check))
        err = np.max(np.abs(min_time(x, y) - min_time_dubins(x, y)))
        click.echo(f"closed form vs Dubins minimisation on {n_check} random points in [-8, 8]^2: "
                   f"max |dT| = {err:.2e} (R/v)")
