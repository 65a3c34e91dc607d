"""``loiter compare``: every law against every observer that can feed it, on the suite's flight
conditions; writes the table (Markdown, CSV) and the per-run data (netCDF). With ``--vehicle
jsbsim``: the range-only laws on the 6-DOF aircraft beside the Dubins model (loiter.aircraft.compare)."""

from __future__ import annotations

from pathlib import Path

import click

from ..analysis._pool import DEFAULT_WORKERS
from ._common import OutDir, out_options, show_progress, verbosity_options, wrote


@click.command(name="compare")
@click.argument("suite_path", metavar="[SUITE]", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--quick", is_flag=True, help="A few starts per cell (the suite's [modes.quick]) instead of the full mode.")
@click.option("--vehicle", type=click.Choice(["dubins", "jsbsim"]), default=None,
              help="jsbsim: fly the suite on the 6-DOF aircraft and on the Dubins model side by side (default "
                   "suite: compare-6dof.toml; resumable: rerun into the same --out); default: the model the "
                   "suite's [base.vehicle] names.")
@click.option("--scenario", "scenarios", multiple=True, metavar="NAME",
              help="Fly only this scenario of the suite (repeat for several; default: all). Dubins suites only.")
@click.option("--workers", type=click.IntRange(1, 256), default=DEFAULT_WORKERS, show_default=True,
              help="Processes: the cells of a Dubins suite are shared out among them (each cell flown whole in "
                   "one; the results do not depend on the number), the flights of --vehicle jsbsim likewise.")
@click.option("--no-progress", is_flag=True, help="Do not show the progress bar (it is shown only on a terminal).")
@out_options("loiter-out/compare", "Folder for compare.md, compare.csv and compare.nc (with --vehicle jsbsim: "
                                   "compare-6dof.{md,csv,nc,png} and parts/ of the finished flights).")
@verbosity_options
def command(suite_path, quick, vehicle, scenarios, workers, no_progress, out, force):
    """Compare the paper's range-only method with the competing loiter laws on SUITE (a TOML file,
    or the name of a shipped suite: compare, compare-6dof, manoeuvring; default: the compare.toml
    shipped with the package, src/loiter/suites/ in a source tree).

    Flies every (scenario, law, observer) cell of the suite from the same seeded starts on the
    batch engine and tabulates, per cell: the fraction of runs that fail to stay within the
    tolerance of the circle, the median and 90th-percentile time to do so, the same at the coarse
    capture tolerance, the steady radius error (mean and max over the last revolutions, metres),
    the RMS turn rate relative to the loiter's, the fraction of time saturated and the sign changes
    of the turn command per minute. Prints the Markdown table.

    With --vehicle jsbsim (or a suite whose [base.vehicle] is a JSBSim airframe) every cell is
    flown on the aircraft and on the Dubins model from the same starts and noise, in a process pool;
    the finished flights are kept in --out, and rerunning the same command into it resumes.
    """
    from ..analysis.compare import default_suite_path
    from ..shipped import resolve

    if suite_path is not None:  # a file, or the name of a shipped suite (manoeuvring, compare-6dof)
        suite_path = resolve("suites", suite_path)
    six_dof = vehicle == "jsbsim" or (suite_path is not None and vehicle is None and _is_6dof(suite_path))
    if six_dof and scenarios:
        from ..errors import ConfigError

        raise ConfigError("--scenario: the 6-DOF comparison (--vehicle jsbsim) flies its whole suite; "
                          "--scenario selects scenarios of a Dubins suite")
    if six_dof:
        from ..aircraft import compare as c6
        from ..products.aircraft import compare_6dof

        guard = OutDir(out, force=force, resume_marker=c6.MANIFEST)
        path = c6.default_suite_path() if suite_path is None else suite_path
        with guard:
            ds, written = compare_6dof(path, out, quick=quick, workers=workers,
                                       progress=show_progress() and not no_progress)
        click.echo(c6.render_markdown(ds))
        wrote(*written)
        click.echo(f"{ds.sizes['cell']} cells x {ds.sizes['run']} starts x 2 models in {ds.attrs['runtime_s']:.1f} s "
                   f"({ds.attrs['mode']} mode, suite {path})")
        return
    if vehicle == "dubins" and suite_path is not None and _is_6dof(suite_path):
        from ..errors import ConfigError

        raise ConfigError(f"--vehicle dubins: the suite {str(suite_path)!r} flies a JSBSim airframe ([base.vehicle] "
                          "model = 'jsbsim'; its comparison flies the Dubins model beside it); pass --vehicle jsbsim")
    guard = OutDir(out, force=force)
    from ..products.tables import compare

    path = default_suite_path() if suite_path is None else suite_path
    with guard:
        ds, doc, written = compare(path, out, quick=quick, progress=show_progress() and not no_progress,
                                   scenarios=scenarios or None, workers=workers)
    click.echo(doc.to_markdown() + "\n")
    wrote(*written)
    click.echo(f"{ds.sizes['cell']} cells x {ds.sizes['run']} starts in {ds.attrs['runtime_s']:.1f} s "
               f"({ds.attrs['mode']} mode, suite {path})")


def _is_6dof(path: Path) -> bool:
    """Whether the suite file flies a JSBSim airframe (its ``[base.vehicle] model``); a file that
    cannot be read is left to the suite reader, which names the problem."""
    from .._config import read_toml
    from ..errors import ConfigError

    try:
        data, _ = read_toml(path, "suite file")
    except ConfigError:
        return False
    base = data.get("base", {}) if isinstance(data, dict) else {}
    veh = base.get("vehicle", {}) if isinstance(base, dict) else {}
    return isinstance(veh, dict) and veh.get("model") == "jsbsim"
