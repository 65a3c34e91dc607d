"""``loiter linearize``: eigenvalues of the coupled loop at the target point against α."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import OutDir, load_scenario_arg, scenario_argument, verbosity_options, wrote


@click.command(name="linearize")
@scenario_argument
@click.option("--alpha", "alphas", type=float, multiple=True,
              help="Observer gain; repeat for several (default 0.1 0.3 1 3 10 30).")
@click.option("--out", "out", type=click.Path(path_type=Path), default=None, metavar="DIR",
              help="Also write OUT/linearize.nc (default: print only).")
@click.option("--force", is_flag=True, help="Write into --out even if it already holds files.")
@verbosity_options
def command(scenario, alphas, out, force):
    """Eigenvalues of the coupled loop at the target point P* against α (paper §3), for the
    guidance law of SCENARIO (default: the law of [3]).

    Reports the slowest decay rate of the observer error block M(u*), of the state-feedback block,
    and whether a centre manifold governs convergence (eigenvalues on the imaginary axis).
    """
    guard = OutDir(out, force=force) if out is not None else None
    sc = load_scenario_arg(scenario)
    import contextlib

    from ..products.linearisation import linearisation

    with guard if guard is not None else contextlib.nullcontext():
        ds, paths = linearisation(sc, alphas, out if guard is not None else None)
    click.echo(f"linearisation at P* of law {ds.attrs['guidance']!r} ({ds.attrs['direction']}); rates in 1/(R/v)")
    click.echo(f"{'alpha':>8}  {'error rate':>10}  {'feedback rate':>13}  centre  eigenvalues")
    for a in ds.alpha.values:
        d = ds.sel(alpha=a)
        ev = "  ".join(f"{z.real:+.4f}{z.imag:+.4f}j" for z in d.eigenvalues.values)
        click.echo(f"{a:8.3g}  {float(d.error_rate):10.4f}  {abs(float(d.feedback_rate)):13.4f}  "
                   f"{int(d.centre_dim):6d}  {ev}")
    if int(ds.centre_dim.max()) > 0:
        click.echo("centre manifold: eigenvalues on the imaginary axis -> the linearisation is inconclusive and "
                   "convergence is slower than exponential (like 1/ln t for the law of [3]; docs/theory.md §4)")
    if not bool(ds.smooth.all()):
        click.echo("warning: the law is not differentiable at P*; these eigenvalues are not meaningful")
    if paths:
        wrote(*paths)
