"""Results: the dataset, its netCDF file (written atomically) and its provenance."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import loiter
from loiter import Scenario, open_result, scenario_from_dict, write_netcdf

NAMED = ("x", "y", "theta", "xt", "yt", "zhat", "u", "s", "err_norm", "circle_dist", "status")


@pytest.fixture
def batch(unit_scenario):
    sc = unit_scenario(**{"initial.position": [[-3.0, 2.0], [1.0, 1.0], [2.0, -4.0]],
                          "initial.heading": [0.0, 30.0, -45.0], "run.horizon": 2.0, "run.stride": 10,
                          "run.seed": 42, "observer.alpha": 3.0})
    return sc, loiter.simulate(sc)


def test_netcdf_round_trip_has_the_named_variables_and_provenance(tmp_path, batch):
    sc, ds = batch
    path = write_netcdf(ds, tmp_path / "out" / "run.nc")  # the folder is created
    assert path.exists()
    res = open_result(path)
    for name in NAMED:
        assert name in res.variables, name
    assert res.sizes["run"] == 3 and res.sizes["time"] == 21
    assert res.zhat.dims == ("run", "time", "component") and res.sizes["component"] == 3
    assert list(res.component.values) == ["z1", "z2", "z3"]
    assert res.status.dims == ("run",)
    assert list(res.status.attrs["flag_meanings"].split()) == ["converged", "not_converged", "diverged",
                                                               "non_finite", "step_unstable",
                                                               "not_step_converged"]
    for name in NAMED:
        np.testing.assert_array_equal(res[name].values, ds[name].values, err_msg=name)
    np.testing.assert_array_equal(res.time.values, ds.time.values)
    assert res.x.attrs["units"] == "m" and res.time.attrs["units"] == "s"
    # provenance
    assert res.attrs["loiter_version"] == loiter.__version__
    assert int(res.attrs["seed"]) == 42
    assert res.attrs["integrator"] == "rk4"
    assert scenario_from_dict(tomllib.loads(res.attrs["scenario_toml"])) == sc


def test_dataset_values_are_in_the_documented_units(hale):
    R, T = hale.loiter_radius, hale.normalisation().time
    ds = loiter.simulate(hale.replace(**{"run.horizon": 20.0, "run.stride": 4}))
    assert ds.attrs["loiter_radius_m"] == pytest.approx(R) and ds.attrs["time_scale_s"] == pytest.approx(T)
    # world positions in metres, reduced ones in loiter radii (the default start is (-1000, 400) m)
    assert ds.x.values[0, 0] == pytest.approx(-1000.0) and ds.y.values[0, 0] == pytest.approx(400.0)
    assert ds.xt.values[0, 0] == pytest.approx(-1000.0 / R) and ds.yt.values[0, 0] == pytest.approx(400.0 / R)
    rho = np.hypot(ds.x.values - ds.target_x.values, ds.y.values - ds.target_y.values)
    np.testing.assert_allclose(ds.circle_dist.values, rho - R, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(ds.z.values[..., 0], (rho / R) ** 2, rtol=1e-12)
    np.testing.assert_allclose(ds.time.values, ds.time_norm.values * T, rtol=1e-12)
    assert ds.time.values[-1] == pytest.approx(20.0)


def test_write_is_atomic(tmp_path, batch):
    _, ds = batch
    path = write_netcdf(ds, tmp_path / "run.nc")
    before = path.read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ["run.nc"]  # no temporary file left behind
    bad = ds.copy()
    bad.attrs["not_serialisable"] = {"a": 1}
    with pytest.raises(Exception):
        write_netcdf(bad, path)
    # a failed write leaves the previous file untouched, and no temporary file
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run.nc"]
    # overwriting with a good dataset replaces it
    write_netcdf(ds.isel(run=[0]), path)
    assert open_result(path).sizes["run"] == 1


def test_a_batch_gives_one_run_per_initial_condition(unit_scenario, batch):
    sc, ds = batch
    assert sc.n_runs == 3 and ds.sizes["run"] == 3
    assert list(ds.run.values) == [0, 1, 2]
    assert ds.status.shape == (3,) and ds.final_reduced_distance.shape == (3,)
    pos, head = sc.initial.arrays()
    for i in range(3):
        single = loiter.simulate(sc.replace(**{"initial.position": pos[i].tolist(),
                                               "initial.heading": float(np.degrees(head[i]))}))
        assert single.sizes["run"] == 1
        for name in ("x", "y", "theta", "u", "err_norm"):
            np.testing.assert_allclose(ds[name].values[i], single[name].values[0], rtol=0, atol=1e-12,
                                       err_msg=name)
    # the runs really are different
    assert np.abs(ds.x.values[0] - ds.x.values[1]).max() > 0.1
    # a single position with several headings is broadcast
    fan = loiter.simulate(sc.replace(**{"initial.position": [-3.0, 2.0], "initial.heading": [0.0, 90.0]}))
    assert fan.sizes["run"] == 2
    np.testing.assert_allclose(fan.x.values[:, 0], -3.0)
    np.testing.assert_allclose(fan.theta.values[:, 0], [0.0, np.pi / 2])


@pytest.mark.parametrize("over", [
    {},
    {"initial.position": [[1.0, 2.0], [3.0, 4.0]], "initial.heading": [10.0, 20.0], "observer.alpha": 3.0,
     "guidance.direction": "cw", "sensor": {"rate": 10.0, "noise_std": 1.0, "latency": 2}, "run.dt": 0.1},
    {"vehicle": {"speed": "30 kn", "turn_radius": "0.2 km"}, "estimate": {"mode": "value", "z": [1e4, 10.0, -20.0]},
     "observer": {"kind": "luenberger", "alpha": 30.0, "alpha_final": 3.0, "schedule_time": "2 min"}},
], ids=["default", "batch-cw-sampled", "units-schedule"])
def test_scenario_toml_loads_back_to_an_equal_scenario(over):
    sc = Scenario().replace(**over)
    back = scenario_from_dict(tomllib.loads(sc.to_toml()))
    assert back == sc


def test_scenario_toml_round_trip_is_exact_for_any_heading():
    sc = Scenario().replace(**{"initial.heading": 84.93249596327121})
    assert scenario_from_dict(tomllib.loads(sc.to_toml())) == sc


def test_turn_rate_limit_survives_toml_and_replace():
    sc = Scenario().replace(vehicle={"speed": 22.352, "bank_limit": 25.0, "turn_rate_limit": "10 deg/s^2"})
    assert sc.vehicle.turn_rate_limit == pytest.approx(np.radians(10.0))
    assert sc.replace(**{"run.seed": 1}).vehicle.turn_rate_limit == pytest.approx(np.radians(10.0))
    assert scenario_from_dict(tomllib.loads(sc.to_toml())) == sc


def test_recording_metrics_equal_the_engine_metrics_at_stride_one():
    """The reference path's metrics (metrics.from_recording) and the engine's per-step metrics are
    two implementations of one definition; at stride 1 they agree (dropped/outliers and the step
    check's max_stiffness_dt/dt_used are the engine's only)."""
    from loiter import engine, metrics
    from loiter.simulate import Prepared

    sc = Scenario().replace(**{"run.horizon": 400.0, "run.stride": 1, "run.tolerance": 0.15,
                               "initial.position": [[-1000.0, 400.0], [300.0, -200.0]],
                               "initial.heading": [0.0, 90.0]})
    pre = Prepared(sc)
    n = pre.y0.shape[0]
    rec = np.full((n, pre.n_steps + 1, engine.N_REC), np.nan)
    met = np.full((n, engine.N_MET), np.nan)
    status = np.zeros(n, np.int8)
    engine.run_batch(pre.args(pre.y0, np.arange(n)), rec, met, status)
    met2, status2 = metrics.from_recording(rec, pre)
    np.testing.assert_array_equal(status, status2)
    assert set(status) == {engine.CONVERGED, engine.NOT_CONVERGED}  # both branches exercised
    keep = [j for j, f in enumerate(engine.MET_FIELDS)
            if f not in ("dropped", "outliers", "max_stiffness_dt", "dt_used")]
    np.testing.assert_allclose(met[:, keep], met2[:, keep], rtol=1e-12, atol=1e-12)


def test_settle_time_of_the_recording_is_the_engine_settle_time():
    """metrics.settle_time (from a dataset) uses the one Python definition of convergence
    (metrics.on_loiter, metrics.settled); at stride 1 it is the engine's per-step settle time."""
    from loiter import metrics, simulate

    sc = Scenario().replace(**{"run.horizon": 400.0, "run.stride": 1, "run.tolerance": 0.15,
                               "initial.position": [[-1000.0, 400.0], [300.0, -200.0], [0.0, 50.0]],
                               "initial.heading": [0.0, 90.0, 180.0]})
    ds = simulate(sc)
    engine_t = ds.settle_time.values
    assert np.isfinite(engine_t).any() and np.isnan(engine_t).any()  # both outcomes exercised
    np.testing.assert_allclose(metrics.settle_time(ds, 0.15), engine_t, rtol=0, atol=1e-9, equal_nan=True)


def test_first_run_flies_one_start_of_a_batch_again_with_the_batchs_draws():
    """``simulate(..., first_run=k)`` of start k alone is run k of the batch, bit for bit (the run id
    keys the sensor's noise and dropouts); a bad ``first_run`` is refused naming it."""
    import pytest

    from loiter import Scenario, simulate
    from loiter.errors import ConfigError

    sc = Scenario().replace(**{"sensor.kind": "range", "sensor.rate": 10.0, "sensor.noise_std": 2.0,
                               "sensor.dropout": 0.2, "run.horizon": "60 s",
                               "initial.position": [[-700.0, 300.0], [500.0, -400.0], [900.0, 900.0]],
                               "initial.heading": [30.0, 100.0, -60.0]})
    batch = simulate(sc)
    one = simulate(sc.replace(**{"initial.position": [[900.0, 900.0]], "initial.heading": [-60.0]}), first_run=2)
    for v in ("x", "y", "s", "zhat", "u"):
        np.testing.assert_array_equal(one[v].values[0], batch[v].values[2], err_msg=v)
    as_run_0 = simulate(sc.replace(**{"initial.position": [[900.0, 900.0]], "initial.heading": [-60.0]}))
    assert not np.array_equal(as_run_0["s"].values[0], batch["s"].values[2])  # other draws: the id matters
    for bad in (-1, 1.5, True):
        with pytest.raises(ConfigError, match="first_run: must be an integer >= 0"):
            simulate(sc, first_run=bad)
