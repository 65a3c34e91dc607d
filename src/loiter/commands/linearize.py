"""``loiter linearize``: Jacobian and eigenvalues of the closed loop at the target point (against α
for the paper's observer)."""

from __future__ import annotations

import math
from pathlib import Path

import click

from ._common import OutDir, load_scenario_arg, scenario_argument, verbosity_options, wrote


@click.command(name="linearize")
@scenario_argument
@click.option("--alpha", "alphas", type=float, multiple=True,
              help="Gain of the paper's observer; repeat for several (default 0.1 0.3 1 3 10 30). "
                   "Other observers are linearised with their own parameters.")
@click.option("--out", "out", type=click.Path(path_type=Path), default=None, metavar="DIR",
              help="Also write OUT/linearize.nc (default: print only).")
@click.option("--force", is_flag=True, help="Write into --out even if it already holds files.")
@verbosity_options
def command(scenario, alphas, out, force):
    """Jacobian and eigenvalues of the closed loop at the target point P* (paper §3), for the
    observer and guidance law of SCENARIO (default: the paper's observer against α, the law of [3]).

    Any observer and any law: the Jacobian is taken of the engine's own right-hand side, gain states
    of the Kalman-like observer and the EKF included (at their stationary value on the circle).
    Reports the slowest decay rate of the observer error block, of the state-feedback block, and
    whether a centre manifold governs convergence (eigenvalues on the imaginary axis); --out also
    writes the Jacobian.
    """
    guard = OutDir(out, force=force) if out is not None else None
    sc = load_scenario_arg(scenario)
    import contextlib

    from ..products.linearisation import linearisation

    with guard if guard is not None else contextlib.nullcontext():
        ds, paths = linearisation(sc, alphas, out if guard is not None else None)
    click.echo(f"linearisation at P* of law {ds.attrs['guidance']!r} ({ds.attrs['direction']}), observer "
               f"{ds.attrs['observer']!r}; rates in 1/(R/v); states {', '.join(map(str, ds.row.values))}")
    click.echo(f"{'alpha':>8}  {'error rate':>10}  {'feedback rate':>13}  centre  eigenvalues")
    for i in range(ds.sizes["alpha"]):
        d = ds.isel(alpha=i)
        a = float(d.alpha)
        ev = "  ".join(f"{z.real:+.4f}{z.imag:+.4f}j" for z in d.eigenvalues.values)
        click.echo(f"{'-' if math.isnan(a) else f'{a:.3g}':>8}  {float(d.error_rate):10.4f}  "
                   f"{abs(float(d.feedback_rate)):13.4f}  {int(d.centre_dim):6d}  {ev}")
    if int(ds.centre_dim.max()) > 0:
        click.echo("centre manifold: eigenvalues on the imaginary axis -> the linearisation is inconclusive and "
                   "convergence is slower than exponential (like 1/ln t for the law of [3]; docs/theory.md §4)")
    if float(ds.equilibrium_residual.max()) > 1e-8:
        click.echo(f"warning: P* is not an equilibrium of this loop (max |q'| = {float(ds.equilibrium_residual.max()):.2g}); "
                   "the linearisation is about a point the loop does not rest at")
    if not bool(ds.smooth.all()):
        click.echo("warning: the loop is not differentiable at P*; these eigenvalues are not meaningful")
        if bool((abs(ds.command) >= ds.turn_limit).any()):
            click.echo("  the command at P* is the turn limit, where the saturation cuts the law (loiter radius = "
                       "minimum turn radius); a larger guidance.radius leaves the law room")
    if paths:
        wrote(*paths)
