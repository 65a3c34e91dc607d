"""``loiter reproduce``: the paper's Figures 1-4 and the extended results, a manifest and a report."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ._common import OutDir, log, out_options, verbosity_options


class _StepChoice(click.Choice):
    """The step names of :mod:`loiter.reproduce`, read when click first needs them (this command's
    help, or checking --only/--skip), so that listing the commands does not import that module."""

    def __init__(self):
        super().__init__((), case_sensitive=True)

    @property
    def choices(self):
        from ..reproduce import STEP_NAMES

        return STEP_NAMES

    @choices.setter
    def choices(self, _value):  # click.Choice.__init__ assigns it
        pass


@click.command(name="reproduce")
@click.option("--quick", is_flag=True,
              help="Small grids, few animation frames, the quick law and comparison tables (about 6 minutes the "
                   "first time on 2 cores, 4 after; docs/reproduce.md).")
@click.option("--only", "only", type=_StepChoice(), multiple=True,
              help="Run only this step (repeat for several).")
@click.option("--skip", "skip", type=_StepChoice(), multiple=True, help="Leave this step out (repeatable).")
@click.option("--scenarios", "scenarios_dir", type=click.Path(file_okay=False, exists=True, path_type=Path),
              default=None, help="Folder holding the paper's scenario TOML files (default: the scenarios "
                                 "shipped with the package).")
@click.option("--no-report", is_flag=True, help="Write the manifest only.")
@out_options("loiter-out", "Folder for every output, manifest.json and report.html.")
@verbosity_options
def command(quick, only, skip, scenarios_dir, no_report, out, force):
    """Regenerate the paper's Figures 1-4 and this project's extended results into OUT.

    Steps: figure1 (synthesis, closed form vs Dubins), hjb (HJB observed order), figure2-4 (the
    paper's flights), animation (GIF of Figure 4), basin (basin fraction against α, Theorem 1),
    linearize (centre manifold), disturbance (bias against target and wind speed), laws and
    compare (the law and baseline tables). Progress goes to standard error. Writes
    OUT/manifest.json (per step: equivalent command, parameters, seeds, wall time, outputs, key
    numbers; package versions) and OUT/report.html (self-contained). Exits with 1 if a step
    failed (a step whose module is not installed is skipped, not failed).
    """
    guard = OutDir(out, force=force)
    from ..reproduce import reproduce

    with guard:
        m = reproduce(out, quick=quick, only=only or None, skip=skip, scenarios_dir=scenarios_dir,
                      report=not no_report, progress=log.info)
    for s in m["steps"]:
        extra = {"ok": "", "skipped": f": {s.get('reason')}", "failed": f": {s.get('error')}"}[s["status"]]
        click.echo(f"{s['name']:<12} {s['status']}{extra} ({s['wall_time_s']:.1f} s)")
    click.echo(f"total {m.get('total_wall_time_s', m['wall_time_s']):.1f} s; wrote {out / 'manifest.json'}"
               + ("" if no_report else f" and {out / 'report.html'}"))
    if m["failed_steps"]:
        sys.exit(1)
