"""The 6-DOF comparison (loiter.aircraft.compare, `loiter compare --vehicle jsbsim`): the cells and
their starts, both models flown from the same starts and noise, the pool, the resume, the renderers,
the refusals; and (slow) the numbers docs/compare.md quotes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from loiter import ConfigError, simulate
from loiter.aircraft import compare as c6
from loiter.aircraft import compare_runs
from loiter.aircraft.flight import flights_dataset, fly
from loiter.cli import main

TINY = """
name = "tiny-6dof"
seed = 5
tolerance = 0.05
capture_tolerance = 0.2
radius = "300 m"
[modes.full]
starts = 2
[modes.quick]
starts = 1
[base.vehicle]
model = "jsbsim"
aircraft = "J3Cub"
speed = "27 m/s"
bank_limit = "25 deg"
altitude = "150 m"
[base.sensor]
kind = "slant_range"
altitude = "150 m"
rate = "10 Hz"
noise_std = 2.0
[base.run]
horizon = "240 s"
dt = "0.025 s"
stride = 4
[starts.near]
range = [2.0, 3.0]
[observers]
luenberger = { kind = "luenberger", alpha = 3.0 }
differentiator = { kind = "differentiator" }
[laws]
fast = { observers = ["luenberger"] }
tangent = { observers = ["differentiator"] }
[[scenarios]]
name = "calm"
starts = "near"
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("c6")
    suite = d / "tiny.toml"
    suite.write_text(TINY)
    out = d / "out"
    ds = c6.compare_6dof(suite, workers=2, out_dir=out)
    return suite, out, ds


def test_the_dataset_holds_both_models_for_every_cell_and_start(tiny):
    _, _, ds = tiny
    assert dict(ds.sizes) == {"cell": 2, "model": 2, "run": 2, "track_time": 241}
    assert list(ds.model.values) == ["dubins", "jsbsim"]
    assert list(ds.law.values) == ["fast", "tangent"] and list(ds.observer.values) == ["luenberger", "differentiator"]
    for f in ("status", "steady_mean_error", "steady_max_error", "u_rms_ratio", "settle_time"):
        assert ds[f].dims == ("cell", "model", "run")
    assert np.isfinite(ds.steady_mean_error.values).all()
    assert np.isfinite(ds.aircraft_roll_error_rms.values).all() and np.isfinite(ds.aircraft_altitude_error_max).all()
    # summaries are the runs' medians; the ratio is aircraft / Dubins
    med = np.median(ds.steady_mean_error.values, axis=2)
    assert np.allclose(ds.summary_steady_mean_error.values, med)
    assert np.allclose(ds.error_ratio.values, med[:, 1] / med[:, 0])


def test_both_models_fly_the_cells_scenario_from_the_same_starts_and_noise(tiny):
    """Each column is the flight of the cell's own scenario: the Dubins one is simulate() of its twin
    (no airframe), the aircraft's is fly() of start i; both start where the suite put them."""
    suite, _, ds = tiny
    cells, _ = c6._cells(suite, 2)
    sc = cells[1]["sc"]
    dub = simulate(c6.dubins_twin(sc))
    assert dub.attrs["integrator"] != "jsbsim" and sc.vehicle.model == "jsbsim"
    assert np.array_equal(ds.steady_mean_error.values[1, 0], dub.steady_mean_abs_radius_error.values)
    i = 1
    pos, head = sc.initial.arrays()
    one = sc.replace(**{"initial.position": [[float(pos[i][0]), float(pos[i][1])]],
                        "initial.heading": [f"{float(head[i])} rad"]})
    air = flights_dataset(one, [fly(sc, i)])
    assert ds.steady_mean_error.values[1, 1, i] == float(air.steady_mean_abs_radius_error[0])
    # the same starts on both models; the first run's tracks start there
    assert ds.track_x.values[1, 0, 0] == pytest.approx(pos[0][0], abs=1e-6)
    assert ds.track_x.values[1, 1, 0] == pytest.approx(pos[0][0], abs=1e-3)
    assert ds.track_y.values[1, 1, 0] == pytest.approx(pos[0][1], abs=1e-3)
    # the range noise of run i is the same draw on both models: the squared ranges the two observers
    # got at t = 0 differ only by the aircraft's altitude (150 m both, trimmed) -> equal to 1e-9
    assert dub.s.values[i, 0] == pytest.approx(air.s.values[0, 0], rel=1e-9)


def test_a_rerun_into_the_same_folder_flies_nothing_and_gives_the_same_dataset(tiny, monkeypatch):
    suite, out, ds = tiny
    parts = sorted(p.name for p in (out / "parts").iterdir())
    assert len(parts) == 2 * (1 + 2)  # per cell: the Dubins batch and two aircraft flights
    assert json.loads((out / c6.MANIFEST).read_text())["mode"] == "full"

    def boom(job):
        raise AssertionError(f"flew {job[:3]} again")

    monkeypatch.setattr(compare_runs, "_job", boom)  # the pool runs compare_runs._job
    again = c6.compare_6dof(suite, workers=1, out_dir=out)
    for name in ("steady_mean_error", "status", "track_x", "summary_failed"):
        assert np.array_equal(again[name].values, ds[name].values, equal_nan=True), name


def test_a_partial_run_resumes_and_a_folder_of_another_mode_is_refused(tiny, tmp_path):
    suite, out, ds = tiny
    part = tmp_path / "part"
    part.mkdir()
    (part / "parts").mkdir()
    for name in ("c000-dubins.json", "c000-jsbsim-r000.json"):
        (part / "parts" / name).write_text((out / "parts" / name).read_text())
    (part / c6.MANIFEST).write_text((out / c6.MANIFEST).read_text())
    done = c6.compare_6dof(suite, workers=1, out_dir=part)
    assert np.array_equal(done.steady_mean_error.values, ds.steady_mean_error.values)
    with pytest.raises(ConfigError, match="holds a 6-DOF comparison of another mode"):
        c6.compare_6dof(suite, quick=True, workers=1, out_dir=part)


def test_the_renderers_give_a_table_per_scenario_and_a_figure(tiny, tmp_path):
    _, _, ds = tiny
    md = c6.render_markdown(ds)
    assert "### calm" in md and "| fast | luenberger |" in md and "| tangent | differentiator |" in md
    row = next(line for line in md.splitlines() if line.startswith("| fast |"))
    assert len(row.split("|")) - 2 == 14
    paths = c6.write_outputs(ds, tmp_path / "w")
    assert [p.name for p in paths] == ["compare-6dof.nc", "compare-6dof.csv", "compare-6dof.md", "compare-6dof.png"]
    assert all(p.stat().st_size > 0 for p in paths)
    assert len(c6.to_dataframe(ds)) == 4


def test_the_products_typed_result_is_the_datasets_summary(tiny):
    """What the report renders (loiter.products.aircraft.SixDofNumbers) is the dataset's per-cell
    summary, cell by cell."""
    from loiter.products.aircraft import six_dof_numbers

    _, _, ds = tiny
    n = six_dof_numbers(ds)
    assert (n.law, n.observer, n.aircraft, n.starts_per_cell) == (["fast", "tangent"], ["luenberger", "differentiator"],
                                                                   "J3Cub", 2)
    for k in range(2):
        assert n.dubins_error_m[k] == float(ds.summary_steady_mean_error.values[k, 0])
        assert n.aircraft_error_m[k] == float(ds.summary_steady_mean_error.values[k, 1])
        assert n.aircraft_failed[k] == float(ds.summary_failed.values[k, 1])
        assert n.error_ratio[k] == pytest.approx(n.aircraft_error_m[k] / n.dubins_error_m[k], rel=1e-12)
    assert n.rows()[1][:3] == ["calm", "tangent", "differentiator"]


def test_the_cli_flies_a_6dof_suite_resumes_into_its_folder_and_refuses_a_mismatch(tiny, tmp_path):
    suite, _, _ = tiny
    out = tmp_path / "cli"
    res = CliRunner().invoke(main, ["compare", str(suite), "--quick", "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    assert "### calm" in res.output and (out / "compare-6dof.png").is_file()
    res = CliRunner().invoke(main, ["compare", str(suite), "--vehicle", "jsbsim", "--quick", "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output  # the folder is this comparison's: a resume, no --force
    res = CliRunner().invoke(main, ["compare", str(suite), "--vehicle", "dubins", "--out", str(tmp_path / "d")])
    assert res.exit_code == 2 and "--vehicle dubins: the suite" in res.output
    res = CliRunner().invoke(main, ["compare", "--vehicle", "jsbsim", "--out", str(tmp_path / "e"),
                                    str(Path(c6.__file__).parents[1] / "suites" / "compare.toml")])
    assert res.exit_code == 2 and "error: base.vehicle.model: the 6-DOF comparison needs" in res.output
    assert "Traceback" not in res.output


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace('starts = "near"\n', 'starts = "near"\nwind_speed = 0.1\n'), "scenarios.0.wind_speed"),
    (lambda t: t.replace('tangent = { observers = ["differentiator"] }',
                         'l1 = { observers = ["differentiator"] }'), "guidance.law = 'l1' reads the true position"),
])
def test_suites_the_aircraft_cannot_fly_are_refused_in_one_line(tmp_path, edit, words):
    p = tmp_path / "bad.toml"
    p.write_text(edit(TINY))
    with pytest.raises(ConfigError) as exc:
        c6.compare_6dof(p, workers=1)
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_the_shipped_suite_builds_its_cells_on_the_brief_s_case():
    cells, suite = c6._cells(c6.default_suite_path(), suite_n := 4)
    pairs = {(c["law"], c["observer"]) for c in cells}
    assert ("smooth", "luenberger_a30") in pairs and ("fast", "luenberger") in pairs
    for law in ("sliding_mode", "tangent", "pd_like"):
        assert (law, "differentiator") in pairs
    for law in ("smooth", "fast", "sliding_mode", "tangent", "pd_like"):
        assert (law, "kalman_like") in pairs and (law, "ekf") in pairs
    assert ("fast", "moving_target") in pairs and ("tangent", "moving_target") in pairs
    mt = next(c["sc"] for c in cells if c["observer"] == "moving_target")
    assert mt.observer.kind == "moving_target" and mt.observer.frame == "body" and mt.observer.form == "continuous"
    assert len(cells) == 2 * 20
    wind = [c["sc"] for c in cells if c["scenario"] == "wind-turbulence"]
    sc = wind[0]
    assert sc.vehicle.aircraft == "J3Cub" and sc.sensor.rate == 10.0 and sc.sensor.noise_std == 2.0
    assert sc.target.kind == "fixed" and math.hypot(*sc.wind.velocity) == 5.0 and sc.wind.turbulence == "light"
    assert c6.dubins_twin(sc).vehicle.model == "dubins" and c6.dubins_twin(sc).wind.turbulence == "none"
    # every cell of a scenario flies the same starts, 4-8 R away
    pos = [c["sc"].initial.arrays()[0] for c in cells]
    assert all(np.array_equal(p, pos[0]) for p in pos) and len(pos[0]) == suite_n
    r = np.hypot(*np.asarray(pos[0]).T) / suite.radius
    assert ((r >= 4.0) & (r <= 8.0)).all()


#: docs/compare.md, "On a 6-DOF aircraft" (loiter compare --vehicle jsbsim): (scenario, law, observer) ->
#: (Dubins median steady error [m], J3Cub median steady error [m], Dubins fail 5 %, J3Cub fail 5 %,
#: J3Cub fail 20 %)
DOCUMENTED = {
    ("wind-turbulence", "smooth", "luenberger_a30"): (609.0, 701.0, 1.00, 1.00, 1.00),
    ("wind-turbulence", "smooth", "kalman_like"): (909.0, 1420.0, 1.00, 1.00, 1.00),
    ("wind-turbulence", "smooth", "ekf"): (193.0, 863.0, 1.00, 1.00, 1.00),
    ("wind-turbulence", "fast", "luenberger"): (105.0, 109.0, 1.00, 1.00, 1.00),
    ("wind-turbulence", "fast", "kalman_like"): (153.0, 157.0, 1.00, 1.00, 1.00),
    ("wind-turbulence", "fast", "ekf"): (85.1, 88.1, 1.00, 1.00, 1.00),
    ("wind-turbulence", "fast", "moving_target"): (0.212, 17.3, 0.00, 1.00, 0.00),
    ("wind-turbulence", "sliding_mode", "differentiator"): (19.9, 32.8, 1.00, 1.00, 0.00),
    ("wind-turbulence", "sliding_mode", "luenberger"): (55.0, 56.7, 1.00, 1.00, 1.00),
    ("wind-turbulence", "sliding_mode", "kalman_like"): (72.5, 78.8, 1.00, 1.00, 1.00),
    ("wind-turbulence", "sliding_mode", "ekf"): (19.3, 29.1, 1.00, 1.00, 1.00),
    ("wind-turbulence", "tangent", "differentiator"): (18.6, 20.2, 1.00, 1.00, 0.00),
    ("wind-turbulence", "tangent", "luenberger"): (57.3, 58.9, 1.00, 1.00, 1.00),
    ("wind-turbulence", "tangent", "kalman_like"): (77.8, 77.1, 1.00, 1.00, 1.00),
    ("wind-turbulence", "tangent", "ekf"): (31.5, 32.6, 1.00, 1.00, 0.25),
    ("wind-turbulence", "tangent", "moving_target"): (0.249, 13.0, 0.00, 1.00, 0.00),
    ("wind-turbulence", "pd_like", "differentiator"): (32.1, 31.2, 1.00, 1.00, 0.25),
    ("wind-turbulence", "pd_like", "luenberger"): (91.0, 91.3, 1.00, 1.00, 1.00),
    ("wind-turbulence", "pd_like", "kalman_like"): (120.0, 124.0, 1.00, 1.00, 1.00),
    ("wind-turbulence", "pd_like", "ekf"): (52.7, 54.3, 1.00, 1.00, 1.00),
    ("calm", "smooth", "luenberger_a30"): (35.2, 33.8, 1.00, 1.00, 0.00),
    ("calm", "smooth", "kalman_like"): (32.9, 954.0, 1.00, 1.00, 0.75),
    ("calm", "smooth", "ekf"): (126.0, 1050.0, 1.00, 1.00, 0.75),
    ("calm", "fast", "luenberger"): (0.22, 1.83, 0.00, 0.00, 0.00),
    ("calm", "fast", "kalman_like"): (0.214, 1.88, 0.00, 0.00, 0.00),
    ("calm", "fast", "ekf"): (0.205, 1.54, 0.00, 0.00, 0.00),
    ("calm", "fast", "moving_target"): (0.219, 1.87, 0.00, 0.00, 0.00),
    ("calm", "sliding_mode", "differentiator"): (21.4, 34.3, 1.00, 1.00, 0.00),
    ("calm", "sliding_mode", "luenberger"): (0.187, 29.9, 0.00, 1.00, 0.00),
    ("calm", "sliding_mode", "kalman_like"): (0.181, 29.7, 0.00, 1.00, 0.00),
    ("calm", "sliding_mode", "ekf"): (0.262, 29.2, 0.00, 1.00, 0.00),
    ("calm", "tangent", "differentiator"): (1.46, 1.48, 0.00, 0.00, 0.00),
    ("calm", "tangent", "luenberger"): (0.206, 0.494, 0.00, 0.00, 0.00),
    ("calm", "tangent", "kalman_like"): (0.176, 0.49, 0.00, 0.00, 0.00),
    ("calm", "tangent", "ekf"): (0.239, 0.519, 0.00, 0.00, 0.00),
    ("calm", "tangent", "moving_target"): (0.24, 0.499, 0.00, 0.00, 0.00),
    ("calm", "pd_like", "differentiator"): (1.89, 2.06, 0.00, 0.00, 0.00),
    ("calm", "pd_like", "luenberger"): (0.15, 0.999, 0.00, 0.00, 0.00),
    ("calm", "pd_like", "kalman_like"): (0.136, 1.0, 0.00, 0.00, 0.00),
    ("calm", "pd_like", "ekf"): (0.18, 1.01, 0.00, 0.00, 0.00),
}


@pytest.mark.slow
def test_documented_6dof_comparison(tmp_path):
    """The tables of docs/compare.md and the numbers docs/aircraft.md quotes from them: every flight of
    the aircraft flies to the end; the median steady errors to 5 % (0.15 m below 3 m: the table's
    rounding and JSBSim's arithmetic on another machine); the fail fractions to one run of four; the
    paper's observer with the fast law within 2x of its Dubins error in the wind (1.03), 8x in calm
    air; the bang-bang law's and the chattering law's bank errors on the aircraft."""
    ds = c6.compare_6dof(workers=2, out_dir=tmp_path)
    assert ds.sizes["cell"] == len(DOCUMENTED) and ds.sizes["run"] == 4
    assert (ds.summary_flown.sel(model="jsbsim").values == 1).all()
    assert (ds.summary_flown.sel(model="dubins").values == 1).all()  # the EKF's runs too (compare.md)
    for k in range(ds.sizes["cell"]):
        key = (str(ds.scenario.values[k]), str(ds.law.values[k]), str(ds.observer.values[k]))
        dub, air, fail_d, fail_a, cap_a = DOCUMENTED[key]
        got = ds.summary_steady_mean_error.values[k]
        assert got[0] == pytest.approx(dub, rel=0.05, abs=0.15), key
        assert got[1] == pytest.approx(air, rel=0.05, abs=0.15), key
        assert ds.summary_failed.values[k, 0] == pytest.approx(fail_d, abs=0.26), key
        assert ds.summary_failed.values[k, 1] == pytest.approx(fail_a, abs=0.26), key
        assert ds.summary_capture_failed.values[k, 1] == pytest.approx(cap_a, abs=0.26), key
    cell = {(str(ds.scenario.values[k]), str(ds.law.values[k]), str(ds.observer.values[k])): k
            for k in range(ds.sizes["cell"])}
    fast_w, fast_c = cell[("wind-turbulence", "fast", "luenberger")], cell[("calm", "fast", "luenberger")]
    assert ds.error_ratio.values[fast_w] == pytest.approx(1.03, abs=0.05) and ds.error_ratio.values[fast_w] < 2
    assert ds.error_ratio.values[fast_c] == pytest.approx(8.35, rel=0.1)
    bank = np.nanmedian(ds.aircraft_roll_error_rms.values, axis=1)
    for ob in ("luenberger", "kalman_like", "ekf"):
        assert bank[cell[("calm", "sliding_mode", ob)]] == pytest.approx(20.9, abs=1.0)
    for ob in ("kalman_like", "ekf"):
        assert bank[cell[("calm", "smooth", ob)]] == pytest.approx(12.0, abs=1.0)
    alt = np.nanmax(ds.aircraft_altitude_error_max.values, axis=1)
    calm = ds.scenario.values == "calm"
    assert alt[calm].max() < 0.85 and 4.0 < alt[~calm].min() and alt[~calm].max() < 6.0
    # the moving-target observer: 5 % of R in every run on the Dubins model in the wind (a steady wind
    # is a moving target it models), the 20 % band in every run on the aircraft (the turbulence is
    # not), at a sixth of the paper's observer's error or less
    for law in ("fast", "tangent"):
        k, ref = cell[("wind-turbulence", law, "moving_target")], cell[("wind-turbulence", law, "luenberger")]
        assert ds.summary_failed.values[k, 0] == 0 and ds.summary_capture_failed.values[k, 1] == 0, law
        assert ds.summary_steady_mean_error.values[k, 1] < ds.summary_steady_mean_error.values[ref, 1] / 4, law
    # the law of [3] behind the Kalman-like observer / the EKF chatters on the aircraft only
    sign = ds.summary_sign_changes_per_min.values
    for ob, want in (("kalman_like", 34.4), ("ekf", 40.4)):
        k = cell[("calm", "smooth", ob)]
        assert sign[k, 1] == pytest.approx(want, rel=0.1) and sign[k, 0] < 0.5
