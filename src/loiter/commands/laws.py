"""``loiter laws``: the law table (law of [3], fast law, time-optimal feedback × observers × noise)."""

from __future__ import annotations

import click

from ..analysis._pool import DEFAULT_WORKERS
from ._common import OutDir, out_options, verbosity_options, wrote


@click.command(name="laws")
@click.option("--quick", is_flag=True, help="16 starts and a 200 R/v horizon instead of 64 starts and 600 R/v.")
@click.option("--seed", type=click.IntRange(0, None), default=0, show_default=True,
              help="Seed of the starts and of the noise draws.")
@click.option("--workers", type=click.IntRange(1, 256), default=DEFAULT_WORKERS, show_default=True,
              help="Processes to fly the table's cells in (each cell whole in one: the same table whatever the "
                   "number).")
@out_options("loiter-out/laws", "Folder for laws.md, laws.csv and laws.nc.")
@verbosity_options
def command(quick, seed, workers, out, force):
    """Compare the guidance laws on a fixed set of starts 2.5-10 R from the target.

    Time to stay within 1 % of R of the loiter circle (median, 90th percentile), its ratio to the
    minimum time of the time-optimal synthesis, failures and control sign changes, for the law of
    [3], the fast law and the time-optimal feedback (exact and regularised), in state feedback and
    behind the paper's observer (alpha = 1, 3, 30), with an exact and a noisy range.
    """
    guard = OutDir(out, force=force)
    from ..products.tables import laws

    with guard:
        ds, doc, paths = laws(out, quick=quick, seed=seed, workers=workers)
    click.echo(doc.to_markdown() + "\n")
    wrote(*paths)
    click.echo(f"law table in {ds.attrs['runtime_s']:.1f} s")
