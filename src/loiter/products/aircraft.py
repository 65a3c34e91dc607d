"""Product: the range-only laws on the 6-DOF aircraft (JSBSim's J3Cub) beside the Dubins model.

:func:`compare_6dof` is what ``loiter compare --vehicle jsbsim`` and the step ``compare_6dof`` call
(the flights: :func:`loiter.aircraft.compare.compare_6dof`; the files: its ``write_outputs``).
The step runs in the full ``loiter reproduce`` only: its flights (every cell of the shipped suite,
four starts each on the aircraft) take minutes on two cores, and ``--quick`` must stay quick; the
quick report says so in one line. Its folder keeps the finished flights, so a rerun resumes.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._base import Claim, Context, Numbers, Product, Section, Step, StepSkipped

__all__ = ["SixDofNumbers", "SixDofProduct", "compare_6dof", "six_dof_numbers"]

#: processes of the step's pool (the machine the README's numbers come from has two cores)
WORKERS = 2


@dataclass(frozen=True)
class SixDofNumbers(Numbers):
    """One entry per cell (scenario, law, observer) in the dataset's order; lengths in metres,
    fractions of the runs; ``None`` where the manifest holds a non-finite number."""

    aircraft: str
    mode: str
    starts_per_cell: int
    tolerance: float
    capture_tolerance: float
    loiter_radius_m: float
    scenario: list[str]
    law: list[str]
    observer: list[str]
    dubins_failed: list[float]
    dubins_error_m: list[float]
    aircraft_failed: list[float]
    aircraft_capture_failed: list[float]
    aircraft_error_m: list[float]
    aircraft_worst_m: list[float]
    error_ratio: list[float]
    bank_error_deg: list[float]
    altitude_error_m: list[float]

    COLUMNS = ("scenario", "law", "observer", "Dubins fail", "Dubins err [m]", "aircraft fail",
               "aircraft fail (capture)", "aircraft err [m]", "aircraft worst [m]", "ratio", "bank [deg]",
               "alt [m]")

    def rows(self) -> list[list]:
        """The report's table: one row per cell, in :attr:`COLUMNS`' order."""
        cols = (self.scenario, self.law, self.observer, self.dubins_failed, self.dubins_error_m,
                self.aircraft_failed, self.aircraft_capture_failed, self.aircraft_error_m, self.aircraft_worst_m,
                self.error_ratio, self.bank_error_deg, self.altitude_error_m)
        return [list(r) for r in zip(*cols, strict=True)]

    def cell(self, scenario: str, law: str, observer: str) -> int | None:
        """The index of a cell, ``None`` when the suite has no such cell."""
        for k, key in enumerate(zip(self.scenario, self.law, self.observer)):
            if key == (scenario, law, observer):
                return k
        return None


def compare_6dof(suite_path: str | Path | None, out_dir: str | Path, *, quick: bool = False,
                 workers: int = WORKERS, progress: bool = False):
    """Fly the 6-DOF suite (default: the shipped ``compare-6dof.toml``) into ``out_dir`` (resumed
    when it holds the same suite's finished flights) and write ``compare-6dof.{nc,csv,md,png}``.
    Returns ``(dataset, paths written)``."""
    from ..aircraft import compare as c6

    ds = c6.compare_6dof(suite_path, quick=quick, workers=workers, out_dir=out_dir, progress=progress)
    return ds, c6.write_outputs(ds, out_dir)


def six_dof_numbers(ds) -> SixDofNumbers:
    """The typed result of a 6-DOF comparison dataset (the summaries of both models per cell)."""
    def s(f, m):
        return [float(v) for v in ds[f"summary_{f}"].sel(model=m).values]

    return SixDofNumbers(
        aircraft=str(ds.attrs["aircraft"]), mode=str(ds.attrs["mode"]), starts_per_cell=int(ds.sizes["run"]),
        tolerance=float(ds.attrs["tolerance"]), capture_tolerance=float(ds.attrs["capture_tolerance"]),
        loiter_radius_m=float(ds.loiter_radius.values[0]),
        scenario=[str(v) for v in ds.scenario.values], law=[str(v) for v in ds.law.values],
        observer=[str(v) for v in ds.observer.values],
        dubins_failed=s("failed", "dubins"), dubins_error_m=s("steady_mean_error", "dubins"),
        aircraft_failed=s("failed", "jsbsim"), aircraft_capture_failed=s("capture_failed", "jsbsim"),
        aircraft_error_m=s("steady_mean_error", "jsbsim"), aircraft_worst_m=s("steady_worst_error", "jsbsim"),
        error_ratio=[float(v) for v in ds.error_ratio.values],
        bank_error_deg=[float(v) for v in np.nanmedian(ds.aircraft_roll_error_rms.values, axis=1)],
        altitude_error_m=[float(v) for v in np.nanmax(ds.aircraft_altitude_error_max.values, axis=1)])


def _step(ctx: Context, rec: dict) -> SixDofNumbers:
    rec["command"] = shlex.join(["loiter", "compare", "--vehicle", "jsbsim", "--workers", str(WORKERS),
                                 "--out", ctx.sub("compare-6dof"), "--no-progress"])
    rec["params"] = {"suite_path": None, "mode": "full", "workers": WORKERS}
    rec["seeds"] = {"note": "the suite's own seed (see its dataset)"}
    if ctx.settings.quick:
        raise StepSkipped("full reproduce only (`loiter reproduce` without --quick): its JSBSim flights take "
                          "minutes on two cores")
    import importlib.util

    if importlib.util.find_spec("jsbsim") is None:
        raise StepSkipped("module not available (jsbsim: pip install 'loiter[aircraft]')")
    ds, paths = compare_6dof(None, ctx.out / "compare-6dof", workers=WORKERS, progress=ctx.bars)
    rec["outputs"] = [ctx.rel(p) for p in paths]
    rec["seeds"] = {"seed": int(ds.attrs["seed"])}
    return six_dof_numbers(ds)


def _sizes(s) -> str:
    from .._config import read_toml
    from ..errors import ConfigError
    from ..shipped import suite_path

    try:
        starts = read_toml(suite_path("compare-6dof"), "suite file")[0]["modes"]["full"]["starts"]
    except (ConfigError, KeyError, TypeError):
        return "the 6-DOF suite's full mode"
    return f"the 6-DOF suite's full mode, {starts} starts per cell on each model"


_SECTION = """
<section id="compare_6dof"><h2>The range-only laws on a 6-DOF aircraft</h2>
{{ page.status_note("compare_6dof") }}
{% set n = r.compare_6dof %}
{% if n %}
{{ page.img(page.output("compare_6dof", ".png"), "steady radius error of every law and observer on the 6-DOF aircraft and on the Dubins model") }}
<p>Every cell of the 6-DOF suite flown from the same {{ n.starts_per_cell | fmt }} starts and the same range-noise draws on JSBSim's {{ n.aircraft }} (loiter's inner loop holding bank, altitude and airspeed; the online controller flying the law) and on the Dubins model (R = {{ n.loiter_radius_m | fmt }} m). fail: the fraction of runs that do not hold {{ n.tolerance | pct }} of R to the end (capture: {{ n.capture_tolerance | pct }}); err: the median over the runs of the mean |range − R| over the last revolutions; worst: the worst run's largest; ratio: aircraft err / Dubins err; bank: the RMS of the roll minus the bank commanded, alt: the largest altitude deviation, on the aircraft over the same window. docs/compare.md ("On a 6-DOF aircraft") says what changes and why.</p>
{{ page.table("compare_6dof.cells", n.COLUMNS, n.rows(), "the 6-DOF comparison, per cell", 4) }}
{{ page.command("compare_6dof") }}
{% endif %}
</section>
"""

_CLAIM = """
{% set n = r.compare_6dof %}
{% if n %}{% set mt, lu = n.cell("wind-turbulence", "fast", "moving_target"), n.cell("wind-turbulence", "fast", "luenberger") %}{% if mt is not none and lu is not none %}<a href="#compare_6dof">On the 6-DOF {{ n.aircraft }}</a> in a 5 m/s wind with light turbulence, the fast law behind the moving-target observer holds {{ n.aircraft_error_m[mt] | fmt(3) }} m ({{ n.dubins_error_m[mt] | fmt(3) }} m on the Dubins model), behind the paper's observer {{ n.aircraft_error_m[lu] | fmt(3) }} m ({{ n.dubins_error_m[lu] | fmt(3) }} m){{ page.size_tag("compare_6dof") }}.{% endif %}{% endif %}
"""


class SixDofProduct(Product):
    steps = (Step("compare_6dof", "The range-only laws on the 6-DOF aircraft", _step, _sizes),)
    results = {"compare_6dof": SixDofNumbers}
    sections = (Section(75, _SECTION),)
    claims = (Claim(75, _CLAIM),)
