"""``loiter basin``: basins of attraction against the observer gain α (Theorem 1), resumable."""

from __future__ import annotations

import click

from . import _sweep
from ._common import TIME, Duration, load_scenario_arg, scenario_argument, verbosity_options, wrote


@click.command(name="basin")
@scenario_argument
@click.option("--alpha", "alphas", type=float, multiple=True, help="Observer gain; repeat for several (default 0.1 1 3 30).")
@click.option("--extent", type=float, default=10.0, show_default=True,
              help="Starts in [-L, L]^2, L in loiter radii (a ratio).")
@click.option("-n", "--grid", "n", type=click.IntRange(2, 2001), default=41, show_default=True, help="Grid points per axis.")
@click.option("--horizon", type=TIME, default="300 R/v", show_default=True,
              help="Horizon ('300 R/v', '25 min'; a bare number is seconds).")
@click.option("--tolerance", type=float, default=0.15, show_default=True,
              help="Converged: stays within this fraction of R of the circle for one revolution.")
@_sweep.sweep_options("loiter-out/basin")
@verbosity_options
def command(scenario, alphas, extent, n, horizon: Duration, tolerance, out, force, scheduler, workers, chunk_size):
    """Basins of attraction against the observer gain α (Theorem 1), for SCENARIO (default: the
    paper's HALE example).

    Flies every start of an n x n grid of reduced initial states (x~0, y~0) in [-L, L]^2, the
    estimate starting at (rho0^2, 0, 0), for each α; writes the basin fraction against α, the maps
    (OUT/basin.png) and OUT/result.nc.
    """
    guard = _sweep.out_dir(out, force)
    sc = load_scenario_arg(scenario)
    from ..analysis.basin import BasinSpec

    kw = {"alphas": list(alphas)} if alphas else {}
    if chunk_size:
        kw["chunk_size"] = chunk_size
    h = horizon.normalised(sc.normalisation().time)
    spec = _sweep.build_spec(BasinSpec, {"scenario_toml": sc.to_toml(), "extent": extent, "n": n,
                                         "horizon_norm": h, "tolerance": tolerance, **kw})
    from ..products.basin import basin

    with guard:
        ds, paths = basin(spec, guard.path, scheduler=scheduler, workers=workers, progress=_sweep.show_progress())
    click.echo(f"basin over [-{extent:g}, {extent:g}]^2, {n}x{n} starts, horizon {h:g} R/v, tolerance {100 * tolerance:g} % R")
    for a, f, t in zip(ds.alpha.values, ds.basin_fraction.values, ds.median_settle_time.values):
        click.echo(f"  alpha = {a:8.3g}: {100 * f:6.2f} % converge, median settle time {t:8.1f} R/v")
    wrote(*paths)
