"""`loiter compare`: the suite file, the quick run, the table, and what the comparison must show.

One quick run (2 starts per cell, the full horizon) of five of the shipped suite's scenarios, the
ones the content checks read (about a minute on one core, warm), is shared by the tests of the
table and by the sanity checks of its content; the quick run of every scenario (about three
minutes, the switching laws' step refinement most of it) is the slow test of the same checks.
"""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from loiter import ConfigError, engine
from loiter.analysis import compare
from loiter.cli import main

SUITE = compare.default_suite_path()
DATA = tomllib.loads(SUITE.read_text())


#: the scenarios of the shared quick run: those the content checks below read
QUICK_SCENARIOS = ("far", "target-0.1", "target-0.2", "target-0.3", "wind-0.2")


@pytest.fixture(scope="module")
def quick():
    return compare.run_compare(quick=True, scenarios=QUICK_SCENARIOS)


def _cell(ds, scenario, law, observer):
    idx = np.flatnonzero((ds.scenario.values == scenario) & (ds.law.values == law)
                         & (ds.observer.values == observer))
    assert idx.size == 1, (scenario, law, observer)
    return ds.isel(cell=int(idx[0]))


# --- the suite file -------------------------------------------------------------------------------

def test_default_suite_is_the_repo_file_and_parses():
    assert SUITE.parts[-2:] == ("suites", "compare.toml")
    suite = compare.load_suite()
    assert suite == compare.load_suite(SUITE) == compare.suite_from_dict(DATA)
    assert {"smooth", "sliding_mode", "tangent", "pd_like", "l1", "vector_field", "gvf"} <= set(suite.laws)
    assert [s.name for s in suite.scenarios] == ["far", "inside", "tight-radius", "range-sensor",
                                                 "target-0.1", "target-0.2", "target-0.3", "wind-0.2",
                                                 "target-0.1-sensor", "target-0.2-sensor", "target-0.3-sensor",
                                                 "wind-0.2-sensor"]
    pairs = suite.pairs()
    # range-only laws with every range-only observer, full-state laws with the truth, the paper's
    # law with its observer at both gains and with every other observer
    for law in ("sliding_mode", "tangent", "pd_like"):
        assert {ob for lw, ob in pairs if lw == law} == {"luenberger", "differentiator", "kalman_like", "ekf"}
    for law in ("l1", "vector_field", "gvf"):
        assert {ob for lw, ob in pairs if lw == law} == {"truth"}
    assert {ob for lw, ob in pairs if lw == "smooth"} == {"luenberger_a30", "luenberger", "differentiator",
                                                           "kalman_like", "ekf", "truth"}
    assert suite.observers["luenberger"]["alpha"] == 3.0 and suite.observers["luenberger_a30"]["alpha"] == 30.0
    assert suite.modes["quick"].starts < suite.modes["full"].starts


def test_a_law_is_one_line():
    data = copy.deepcopy(DATA)
    data["laws"]["tangent_k3"] = {"law": "tangent", "params": {"k": 3.0}, "observers": ["differentiator"]}
    suite = compare.suite_from_dict(data)
    assert ("tangent_k3", "differentiator") in suite.pairs()


def _with(path, value):
    data = copy.deepcopy(DATA)
    node = data
    for p in path[:-1]:
        node = node[p]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


_DELETE = object()


@pytest.mark.parametrize("path, value, match", [
    (("tolerance",), 1.5, r"^tolerance: Input should be less than 1"),
    (("colour",), "red", r"^colour: unknown key"),
    (("radius",), "200 s", r"^radius: "),
    (("radius",), "50 m", r"^radius: \(50\.0 m\) must be at least the vehicle's minimum turn radius"),
    (("modes", "quick"), _DELETE, r"^modes: .*missing: quick"),
    (("modes", "full", "starts"), 0, r"^modes\.full\.starts: "),
    (("starts", "far", "range"), [10.0, 5.0], r"^starts\.far\.range: expected \[lo, hi\]"),
    (("observers", "luenberger", "alpha"), -1.0, r"^observers\.luenberger\.alpha: "),
    (("observer_sets", "paper"), ["luenberger", "nope"], r"^observer_sets\.paper\.1: unknown observer 'nope'"),
    (("laws", "tangent", "observers"), "nope", r"^laws\.tangent\.observers: 'nope' is not an observer set"),
    (("laws", "tangent", "observers"), ["ekf", "nope"], r"^laws\.tangent\.observers\.1: unknown observer"),
    (("laws", "tangent", "params"), {"k": 0.5}, r"^laws\.tangent\.params\.k: Input should be greater than 1"),
    (("laws", "tangent", "params"), {"gain": 2.0}, r"^laws\.tangent\.params\.gain: unknown key"),
    (("laws", "tangent", "params"), {"radius": 300.0}, r"^laws\.tangent\.params: .*set by the suite"),
    (("laws", "warp_drive"), {"observers": "paper"}, r"^laws\.warp_drive\.law: unknown guidance law 'warp_drive'"),
    (("laws", "tangent", "colour"), "red", r"^laws\.tangent\.colour: unknown key"),
    (("base", "guidance"), {"law": "l1"}, r"^base: .*not allowed"),
    (("base", "run", "horizon"), "-3 s", r"^base: run\.horizon: "),
    (("scenarios", 0, "starts"), "nowhere", r"^scenarios\.0\.starts: unknown start set 'nowhere'"),
    (("scenarios", 2, "radius"), "50 m", r"^scenarios\.2 \(tight-radius\) with laws\.smooth .*minimum turn radius"),
    (("scenarios", 3, "sections", "sensor", "rate"), "10 m",
     r"^scenarios\.3 \(range-sensor\): sensor\.rate: 'm' is a length, not a frequency; allowed: Hz"),
    (("scenarios", 4, "target_speed"), 1.2, r"^scenarios\.4\.target_speed: "),
    (("scenarios", 0, "sections"), {"guidance": {"law": "l1"}}, r"^scenarios\.0\.sections: .*cannot be set here"),
    (("scenarios", 1, "name"), "far", r"scenario name 'far' is used twice"),
    (("base", "run", "tolerance"), 0.01, r"base\.run\.tolerance: set by the suite's top-level tolerance"),
    (("scenarios", 1, "name"), "in side", r"^scenarios\.1\.name: names are"),
    # an observer that updates at the range samples: its own fields checked on a sampled range, and
    # the first cell that gives it the exact continuous range named
    (("observers", "moving_target", "form"), "continuous_discrete",
     r"^scenarios\.0 \(far\) with laws\.\w+ and observers\.moving_target: observer\.form: .*sensor\.rate > 0"),
])
def test_bad_suite_names_the_field(path, value, match):
    with pytest.raises(ConfigError, match=match):
        compare.suite_from_dict(_with(path, value))


def test_bad_suite_files(tmp_path):
    with pytest.raises(ConfigError, match="suite file .*missing.toml"):
        compare.load_suite(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        compare.load_suite(bad)


def test_default_suite_missing_gives_a_clear_error(monkeypatch, tmp_path):
    # an installed copy without its package data
    from loiter import shipped

    monkeypatch.setattr(shipped, "folder", lambda kind: tmp_path / kind)
    with pytest.raises(ConfigError, match=r"no default suite file: looked for .*suites/compare\.toml.*loiter compare SUITE\.toml"):
        compare.default_suite_path()


# --- the quick run and its table ----------------------------------------------------------------

def test_quick_run_has_every_cell_and_finite_numbers(quick):
    _check_every_cell(quick, QUICK_SCENARIOS)


@pytest.mark.slow
def test_the_quick_run_of_every_scenario_has_every_cell_and_finite_numbers():
    _check_every_cell(compare.run_compare(quick=True), None)


def test_scenarios_outside_the_suite_are_refused_with_its_names():
    with pytest.raises(ConfigError, match=r"^compare: scenarios: unknown 'nope' \(the suite 'compare' has: far, "):
        compare.run_compare(quick=True, scenarios=["far", "nope"])
    with pytest.raises(ConfigError, match=r"^compare: scenarios: none given"):
        compare.run_compare(quick=True, scenarios=[])


def _check_every_cell(ds, scenarios):
    """The quick run ``ds`` of ``scenarios`` (None: all) has every cell of those scenarios in the
    suite's order, and finite, consistent numbers."""
    suite = compare.load_suite()
    expected = [(s.name, law, ob) for s in suite.scenarios for law, ob in suite.pairs()
                if scenarios is None or s.name in scenarios]
    got = list(zip(ds.scenario.values, ds.law.values, ds.observer.values))
    assert got == expected
    assert ds.sizes["run"] == suite.modes["quick"].starts
    assert ds.attrs["mode"] == "quick" and ds.attrs["tolerance"] == suite.tolerance

    ok = ds.status.values == engine.CONVERGED
    finished = ds.status.values <= engine.NOT_CONVERGED
    assert np.all(np.isfinite(ds.settle_time.values[ok])) and np.all(ds.settle_time.values[ok] >= 0)
    assert np.all(np.isnan(ds.settle_time.values[~ok]))
    for name in ("steady_mean_error", "steady_max_error", "u_rms_ratio", "saturated_fraction",
                 "sign_changes_per_min", "effort"):
        assert np.all(np.isfinite(ds[name].values[finished])), name
    assert np.all(ds.steady_max_error.values[finished] >= ds.steady_mean_error.values[finished])

    failed = ds.summary_failed.values
    # a run flagged not_step_converged is neither converged nor failed (docs/theory.md §6.1)
    flagged = ds.status.values == engine.NOT_STEP_CONVERGED
    np.testing.assert_allclose(failed, 1.0 - ok.mean(axis=1) - flagged.mean(axis=1))
    np.testing.assert_allclose(ds.summary_not_step_converged.values, flagged.mean(axis=1))
    # the settle-time quantiles are over the runs with a step-converged outcome (a cell whose runs
    # are all flagged has none)
    known = 1.0 - flagged.mean(axis=1)
    some_known = known > 0
    fail_known = np.where(some_known, failed / np.where(some_known, known, 1.0), np.nan)
    assert np.all(np.isfinite(ds.summary_settle_time_median.values[some_known & (fail_known < 0.5)]))
    assert np.all(np.isinf(ds.summary_settle_time_median.values[some_known & (fail_known > 0.5)]))
    assert np.all(np.isfinite(ds.summary_settle_time_p90.values[some_known & (failed == 0)]))
    assert np.all(ds.summary_settle_time_p90.values[some_known] >= ds.summary_settle_time_median.values[some_known])
    some = finished.any(axis=1)
    for f in ("steady_mean_error", "steady_max_error", "steady_worst_error", "u_rms_ratio", "saturated_fraction",
              "sign_changes_per_min"):
        assert np.all(np.isfinite(ds[f"summary_{f}"].values[some])), f
    assert np.all((ds.summary_saturated_fraction.values >= 0) & (ds.summary_saturated_fraction.values <= 1 + 1e-9))
    # capture (20 %) is coarser than the tolerance (5 %): it never fails more often
    assert np.all(ds.summary_capture_failed.values <= failed + 1e-12)
    # the same starts in every cell of a start set
    far = ds.isel(cell=np.flatnonzero(ds.scenario.values == "far"))
    moving = ds.isel(cell=np.flatnonzero(ds.scenario.values == "target-0.2"))
    np.testing.assert_array_equal(far.start_x.values[0] / 200.0, moving.start_x.values[0] / 200.0)
    assert np.all(np.isnan(far.motion_direction.values)) and np.all(np.isfinite(moving.motion_direction.values))


def test_markdown_and_csv_columns(quick, tmp_path):
    md = compare.format_markdown(quick)
    header = ("| law | observer | fail 5% | t50 5% [s] | t90 5% [s] | fail 20% | t50 20% [s] | mean err [m] "
              "| max err [m] | worst err [m] | u_rms/(v/R) | saturated | sign ch./min |")
    assert md.count(header) == len(QUICK_SCENARIOS)
    for name in QUICK_SCENARIOS:
        assert f"### {name}\n" in md
    cells_md, motion_md = md.split("### The estimated target motion\n")  # then the moving-target cells' table
    rows = [ln for ln in cells_md.splitlines() if ln.startswith("| ") and not ln.startswith("| law ")]
    assert len(rows) == quick.sizes["cell"]
    motion = [ln for ln in motion_md.splitlines() if ln.startswith("| ") and not ln.startswith("| scenario ")]
    assert len(motion) == int(np.sum(quick.observer.values == "moving_target"))
    assert all(ln.count("|") == header.count("|") for ln in rows)
    assert "| l1 | truth (full state) | 0.00 |" in md

    paths = compare.write_outputs(quick, tmp_path)
    assert [p.name for p in paths] == ["compare.nc", "compare.csv", "compare.md"]
    back = xr.open_dataset(paths[0]).load()
    np.testing.assert_array_equal(back.summary_failed.values, quick.summary_failed.values)
    assert list(back.law.values) == list(quick.law.values)
    import pandas as pd

    table = pd.read_csv(paths[1])
    assert len(table) == quick.sizes["cell"]
    assert list(table.columns[:6]) == ["scenario", "law", "observer", "information", "loiter_radius_m", "runs"]
    assert {"failed", "settle_time_median_s", "settle_time_p90_s", "steady_mean_error_m",
            "steady_max_error_m", "u_rms_ratio", "saturated_fraction", "sign_changes_per_min"} <= set(table.columns)
    assert paths[2].read_text() == md


# --- what the comparison must show -----------------------------------------------------------------

def test_full_state_l1_converges_on_a_fixed_target_from_far(quick):
    c = _cell(quick, "far", "l1", "truth")
    assert c.summary_failed.item() == 0.0
    assert c.summary_settle_time_p90.item() < 200.0       # measured 78 s (quick: 2 starts), 91 s (full: 32)
    assert c.summary_steady_max_error.item() < 0.01 * 200.0


def test_range_only_laws_converge_on_a_fixed_target(quick):
    for law in ("tangent", "pd_like", "sliding_mode"):
        for ob in ("luenberger", "differentiator", "kalman_like", "ekf"):
            c = _cell(quick, "far", law, ob)
            assert c.summary_failed.item() == 0.0, (law, ob)
            assert c.summary_steady_max_error.item() < 2.0, (law, ob)


def test_paper_law_steady_error_grows_with_target_speed(quick):
    # the paper's pairing (law of [3], observer at alpha = 30): every start arrives within the
    # horizon, so the steady error is the orbit's, not an approach still under way (with alpha = 3
    # or the true state some far starts take longer than the 1500 s horizon, see docs/compare.md)
    fixed = _cell(quick, "far", "smooth", "luenberger_a30")
    err = [_cell(quick, f"target-{s}", "smooth", "luenberger_a30").summary_steady_mean_error.item()
           for s in ("0.1", "0.2", "0.3")]
    assert fixed.summary_capture_failed.item() == 0.0
    assert fixed.summary_steady_mean_error.item() < err[0] < err[1] < err[2], err
    assert err[0] > 0.5 * 200.0                            # measured 195 m at 0.1 v (quick), 197 m (full)


def test_sliding_mode_with_the_differentiator_holds_the_radius_under_target_motion(quick):
    # the model-free differentiator + bang-bang law rejects the target's motion; the paper's law
    # (with the paper's observer, which assumes a fixed target) does not
    for s in ("0.1", "0.2", "0.3"):
        sm = _cell(quick, f"target-{s}", "sliding_mode", "differentiator")
        assert sm.summary_failed.item() == 0.0
        assert sm.summary_steady_mean_error.item() < 0.02 * 200.0
        paper = _cell(quick, f"target-{s}", "smooth", "luenberger_a30")
        assert paper.summary_failed.item() == 1.0
        assert paper.summary_steady_mean_error.item() > 10 * sm.summary_steady_mean_error.item()


def test_paper_law_never_saturates_and_bang_bang_always_does(quick):
    smooth = quick.isel(cell=np.flatnonzero(quick.law.values == "smooth"))
    assert np.all(smooth.summary_saturated_fraction.values == 0.0)  # |u| <= v/R < umax
    assert np.all(smooth.summary_u_rms_ratio.values <= 1.0 + 1e-9)
    bang = quick.isel(cell=np.flatnonzero(quick.law.values == "sliding_mode"))
    finished = bang.summary_diverged.values == 0
    np.testing.assert_allclose(bang.summary_saturated_fraction.values[finished], 1.0, atol=1e-3)


# --- the command ------------------------------------------------------------------------------------

_TINY = """
name = "tiny"
radius = "200 m"
[modes.full]
starts = 2
[modes.quick]
starts = 1
[base.vehicle]
speed = "50 mph"
bank_limit = "25 deg"
[base.run]
horizon = "400 s"
dt = "0.05 s"
[starts.far]
range = [5.0, 6.0]
[observers]
truth = { kind = "state_feedback" }
differentiator = { kind = "differentiator" }
[laws]
l1 = { observers = ["truth"] }
tangent = { observers = ["differentiator"] }
[[scenarios]]
name = "far"
description = "Tiny."
starts = "far"
"""


def test_command_writes_the_table(tmp_path):
    suite = tmp_path / "tiny.toml"
    suite.write_text(_TINY)
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["compare", str(suite), "--out", str(out), "--quick"])
    assert res.exit_code == 0, res.output
    assert "%|" not in res.output and "cell/s" not in res.output  # no progress bar off a terminal
    assert "| l1 | truth (full state) | 0.00 |" in res.output
    assert "2 cells x 1 starts" in res.output
    for name in ("compare.md", "compare.csv", "compare.nc"):
        assert (out / name).is_file()
    ds = xr.open_dataset(out / "compare.nc").load()
    assert ds.attrs["suite_name"] == "tiny" and ds.sizes == {"cell": 2, "run": 1}
    assert math.isfinite(float(ds.summary_settle_time_median.values[0]))


def test_cells_in_processes_give_the_same_dataset(tmp_path):
    """``workers = 2``: the cells shared out among two spawned processes, each cell flown whole in one;
    every variable is bitwise the same as in this process, and ``loiter compare``'s default is the
    module's."""
    suite = tmp_path / "tiny.toml"
    suite.write_text(_TINY + '[[scenarios]]\nname = "moving"\ndescription = "Tiny, moving."\nstarts = "far"\n'
                     "target_speed = 0.2\n")
    one = compare.run_compare(suite, quick=True, workers=1)
    two = compare.run_compare(suite, quick=True, workers=2)
    assert one.sizes == two.sizes == {"cell": 4, "run": 1}
    for name in list(one.data_vars) + list(one.coords):
        np.testing.assert_array_equal(one[name].values, two[name].values, err_msg=name)
    with pytest.raises(ConfigError, match=r"compare: workers: 0 \(allowed: an integer >= 1\)"):
        compare.run_compare(suite, quick=True, workers=0)
    from loiter.commands.compare import command

    assert next(p for p in command.params if p.name == "workers").default == compare.DEFAULT_WORKERS


def test_a_pool_process_logs_as_the_command_line_does_and_draws_no_bar():
    """A pool process gets the parent's log level: a first compile there says so in one line, as in
    the parent (its INFO line would otherwise be dropped by logging's last-resort handler), warnings
    carry their level, and the compile's progress bar is left to the parent's own bar."""
    import subprocess
    import sys

    code = ("import logging; from loiter.analysis import _pool; from loiter import _kernels\n"
            "_pool.worker_logging(logging.INFO)\n"
            "log = logging.getLogger('loiter'); log.debug('hidden'); log.info('compiling x'); log.warning('odd')\n"
            "print(_kernels.BARS)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stderr.splitlines() == ["compiling x", "warning: odd"] and out.stdout.strip() == "False"
    quiet = subprocess.run([sys.executable, "-c", code.replace("logging.INFO", "logging.WARNING")],
                           capture_output=True, text=True, check=True)
    assert quiet.stderr.splitlines() == ["warning: odd"]


def test_command_flies_only_the_scenarios_named(tmp_path):
    suite = tmp_path / "tiny.toml"
    suite.write_text(_TINY + '[[scenarios]]\nname = "near"\ndescription = "Tiny too."\nstarts = "far"\n')
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["compare", str(suite), "--out", str(out), "--quick", "--scenario", "near"])
    assert res.exit_code == 0, res.output
    assert "### near" in res.output and "### far" not in res.output
    ds = xr.open_dataset(out / "compare.nc").load()
    assert list(ds.scenario.values) == ["near", "near"]
    res = CliRunner().invoke(main, ["compare", str(suite), "--out", str(tmp_path / "o2"), "--quick",
                                    "--scenario", "sideways"])
    assert res.exit_code == 2
    assert "error: compare: scenarios: unknown 'sideways' (the suite 'tiny' has: far, near)" in res.output


def test_command_reports_a_bad_suite_in_one_line(tmp_path):
    suite = tmp_path / "bad.toml"
    suite.write_text(_TINY.replace('observers = ["differentiator"]', 'observers = ["nope"]'))
    res = CliRunner().invoke(main, ["compare", str(suite), "--quick", "--out", str(tmp_path / "out")])
    assert res.exit_code == 2
    assert "error: laws.tangent.observers.0: unknown observer 'nope'" in res.output


def test_steady_wind_is_a_moving_target(quick):
    # the wind blows from the direction the target of target-0.2 moves to: the same relative motion,
    # so the same numbers up to round-off (bang-bang laws amplify round-off: compare the others)
    for law, ob in [("smooth", "luenberger_a30"), ("tangent", "differentiator"), ("pd_like", "ekf"),
                    ("l1", "truth"), ("gvf", "truth")]:
        wind = _cell(quick, "wind-0.2", law, ob)
        moving = _cell(quick, "target-0.2", law, ob)
        np.testing.assert_allclose(wind.steady_mean_error.values, moving.steady_mean_error.values,
                                   rtol=1e-3, atol=1e-3, err_msg=f"{law}/{ob}")


@pytest.mark.slow
def test_the_documented_table_is_the_full_runs_output():
    """docs/compare.md's measured table is the output of the full `loiter compare` (the shipped
    suite, 32 starts per cell), unedited: every cell's numbers, at the step each run used."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "compare.md").read_text()
    table = compare.format_markdown(compare.run_compare())
    start = doc.index("Suite `compare`, full mode")
    assert doc[start:].strip() == table[table.index("Suite `compare`, full mode"):].strip()
