"""``loiter compare``: every law against every observer that can feed it, on the suite's flight
conditions; writes the table (Markdown, CSV) and the per-run data (netCDF)."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import OutDir, out_options, show_progress, verbosity_options, wrote


@click.command(name="compare")
@click.argument("suite_path", metavar="[SUITE]", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--quick", is_flag=True, help="A few starts per cell (the suite's [modes.quick]) instead of the full mode.")
@click.option("--no-progress", is_flag=True, help="Do not show the progress bar (it is shown only on a terminal).")
@out_options("loiter-out/compare", "Folder for compare.md, compare.csv and compare.nc.")
@verbosity_options
def command(suite_path, quick, no_progress, out, force):
    """Compare the paper's range-only method with the competing loiter laws on SUITE (a TOML file;
    default: the compare.toml shipped with the package, src/loiter/suites/ in a source tree).

    Flies every (scenario, law, observer) cell of the suite from the same seeded starts on the
    batch engine and tabulates, per cell: the fraction of runs that fail to stay within the
    tolerance of the circle, the median and 90th-percentile time to do so, the same at the coarse
    capture tolerance, the steady radius error (mean and max over the last revolutions, metres),
    the RMS turn rate relative to the loiter's, the fraction of time saturated and the sign changes
    of the turn command per minute. Prints the Markdown table.
    """
    guard = OutDir(out, force=force)
    from ..analysis.compare import default_suite_path
    from ..products.tables import compare

    path = default_suite_path() if suite_path is None else suite_path
    with guard:
        ds, doc, written = compare(path, out, quick=quick, progress=show_progress() and not no_progress)
    click.echo(doc.to_markdown() + "\n")
    wrote(*written)
    click.echo(f"{ds.sizes['cell']} cells x {ds.sizes['run']} starts in {ds.attrs['runtime_s']:.1f} s "
               f"({ds.attrs['mode']} mode, suite {path})")
