"""Real flight conditions (issue: moving targets, wind, realistic sensor, turn dynamics, units)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import loiter
from loiter import ConfigError, Scenario, load_scenario, simulate
from loiter.analysis.disturbance import disturbance_curve
from loiter.shipped import scenarios_dir
from loiter.targets import target_state
from loiter.wind import gust_update

SCENARIOS = scenarios_dir()  # the scenarios shipped with the package
V = Scenario().vehicle.speed


def short(**over) -> Scenario:
    base = {"run.horizon": 300.0, "run.stride": 5}
    base.update(over)
    return Scenario().replace(**base)


def traj(ds):
    """World position [R] and the estimate of x~ [R]."""
    R = ds.attrs["loiter_radius_m"]
    return np.stack([ds.x.values / R, ds.y.values / R, ds.zhat.values[..., 1]], axis=-1)


# --- limits: slow target, light wind, faint noise -> the fixed-target result --------------------

@pytest.mark.parametrize("make", [
    lambda f: {"target": {"kind": "constant_velocity", "velocity": [f * V, 0.5 * f * V]}},
    lambda f: {"wind": {"velocity": [0.0, f * V]}},
    lambda f: {"target": {"kind": "circle", "center": [-300.0, 0.0], "radius": 300.0, "speed": f * V}},
    lambda f: {"target": {"kind": "waypoints", "waypoints": [[0, 0], [400, 0], [400, 400]], "speed": f * V}},
], ids=["constant_velocity", "wind", "circle", "waypoints"])
def test_slow_disturbance_tends_to_fixed_target(make):
    ref = traj(simulate(short()))
    dev = []
    for f in (1e-2, 1e-3, 1e-4):
        d = traj(simulate(short(**make(f))))
        dev.append(np.nanmax(np.abs(d - ref)))
    dev = np.array(dev)
    # the deviation shrinks linearly with the disturbance speed (factor 10 per decade, ± slack)
    assert np.all(dev[1:] < dev[:-1] / 5), dev
    assert dev[-1] < 0.02, dev  # measured 0.0084 R at 1e-4 of the airspeed (constant velocity)


def test_noise_to_zero_tends_to_noise_free_sampled_result():
    clean = traj(simulate(short(sensor={"kind": "range", "rate": 10.0})))
    dev = []
    for sigma in (1.0, 0.1, 0.01):
        noisy = traj(simulate(short(sensor={"kind": "range", "rate": 10.0, "noise_std": sigma})))
        dev.append(np.nanmax(np.abs(noisy - clean)))
    assert dev[1] < dev[0] / 5 and dev[2] < dev[1] / 5, dev
    assert dev[-1] < 1e-2


def test_steady_wind_is_a_target_moving_with_minus_the_wind():
    w = np.array([0.15 * V, -0.05 * V])
    a = simulate(short(wind={"velocity": list(w)}))
    b = simulate(short(target={"kind": "constant_velocity", "velocity": list(-w)}))
    for name in ("xt", "yt", "u"):
        np.testing.assert_allclose(a[name].values, b[name].values, atol=1e-9)
    np.testing.assert_allclose(a.zhat.values, b.zhat.values, atol=1e-9)


# --- the measured curve -------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["target", "wind"])
def test_steady_error_grows_with_disturbance_speed_and_stays_bounded(kind):
    ds = disturbance_curve(kind=kind, fractions=[0.0, 0.1, 0.2, 0.29], headings_deg=(0.0, 180.0))
    mean = ds["mean_error"].values
    assert np.all(np.isfinite(ds["steady_max"].values))
    assert np.all(np.diff(mean) > 0), mean
    # no run leaves the neighbourhood of the target for speeds below 0.3 of the airspeed: the error
    # is bounded (measured: mean 0.06, 0.99, 2.3, 4.0 R; max below 5.7 R; see docs/flight-conditions.md)
    assert np.all(np.isin(ds["status"].values, [loiter.engine.CONVERGED, loiter.engine.NOT_CONVERGED]))
    assert ds["max_error"].values.max() < 8.0
    # the fixed-target error is the slow centre-manifold convergence of the law of [3] (docs/theory.md §4)
    assert mean[0] < 0.1


# --- sampling, latency, dropouts, outliers -------------------------------------------------------

def test_sampled_observer_error_stays_close_to_continuous():
    cont = simulate(short())
    sup, dev = {}, {}
    for rate in (2.0, 5.0, 10.0, 20.0):
        d = simulate(short(sensor={"rate": rate}))
        sup[rate] = float(np.nanmax(np.abs(d.err_norm.values - cont.err_norm.values)))
        dev[rate] = float(np.nanmax(np.abs(d.zhat.values[..., 1:] - cont.zhat.values[..., 1:])))
    # zero-order hold: the deviation of the estimate is first order in the sample period
    order = math.log(dev[5.0] / dev[20.0]) / math.log(4.0)
    assert 0.8 < order < 1.2, (dev, order)
    # stated bound (docs/flight-conditions.md): at 5 Hz the observer error |ẑ - z| stays within
    # 0.15 (normalised) of the continuous-measurement case over the whole flight, against an
    # initial error of 10 (measured: 0.31 at 2 Hz, 0.073 at 5 Hz, 0.029 at 10 Hz, 0.013 at 20 Hz)
    assert sup[5.0] < 0.15, sup
    assert sup[2.0] > sup[5.0] > sup[10.0] > sup[20.0]


def test_dropouts_and_outliers_stay_finite_and_are_counted():
    sc = short(sensor={"kind": "range", "rate": 5.0, "noise_std": 2.0, "latency": 3, "dropout": 0.5,
                       "outlier_fraction": 0.1, "outlier_std": 500.0},
               **{"initial.position": [[-1000.0, 400.0], [300.0, -200.0], [50.0, 50.0]],
                  "initial.heading": [0.0, 90.0, 200.0]})
    ds = simulate(sc)
    assert np.all(np.isfinite(ds.x.values)) and np.all(np.isfinite(ds.zhat.values))
    assert set(loiter.results.status_names(ds)) <= {"converged", "not_converged"}
    n = math.floor(ds.attrs["dt_s"] * 0 + float(ds.t_end[0]) * 5.0) + 1
    for frac, name in ((0.5, "dropped"), (0.1, "outliers")):
        counts = ds[name].values
        assert np.all(np.abs(counts - frac * n) < 5 * math.sqrt(n * frac * (1 - frac))), (name, counts, n)


def test_latency_delays_the_measurement_by_whole_samples():
    rate, lat = 4.0, 3
    a = simulate(short(sensor={"rate": rate}, **{"run.stride": 1}))
    b = simulate(short(sensor={"rate": rate, "latency": lat}, **{"run.stride": 1}))
    per = int(round(1 / rate / a.attrs["dt_s"]))
    # until the first delayed sample arrives the observer has its own prediction (no innovation)
    np.testing.assert_allclose(b.s.values[0, : lat * per], b.zhat.values[0, 0, 0])
    # afterwards the held value is the sample taken `lat` periods earlier — of b's own trajectory
    k = 10
    idx = (k + lat) * per
    z1_true_then = b.z.values[0, k * per, 0]
    assert b.s.values[0, idx] == pytest.approx(z1_true_then, rel=1e-12)


def test_gust_has_its_stationary_standard_deviation():
    p = np.array([0.0, 0.0, 0.3, 2.0])
    gx = gy = 0.0
    xs = []
    for k in range(40000):
        gx, gy = gust_update(p, gx, gy, 0.5, 7, 0, k)
        xs.append((gx, gy))
    xs = np.array(xs)
    assert np.std(xs[:, 0]) == pytest.approx(0.3, rel=0.05)
    assert np.std(xs[:, 1]) == pytest.approx(0.3, rel=0.05)
    lag1 = np.corrcoef(xs[:-1, 0], xs[1:, 0])[0, 1]
    assert lag1 == pytest.approx(math.exp(-0.5 / 2.0), abs=0.02)


def test_seeded_noise_is_reproducible_and_per_run():
    sc = short(sensor={"kind": "range", "rate": 5.0, "noise_std": 5.0},
               **{"initial.position": [[-1000.0, 400.0]] * 2, "initial.heading": [0.0, 0.0]})
    a, b = simulate(sc), simulate(sc)
    np.testing.assert_array_equal(a.s.values, b.s.values)
    assert not np.allclose(a.s.values[0], a.s.values[1])  # two runs, independent noise
    c = simulate(sc.replace(**{"run.seed": 5}))
    assert not np.allclose(a.s.values, c.s.values)


# --- turn dynamics ------------------------------------------------------------------------------

def test_turn_lag_makes_flown_rate_lag_the_command():
    sc = short(vehicle={"speed": "50 mph", "bank_limit": "25 deg", "turn_time_constant": "2 s"},
               **{"run.stride": 1})
    ds = simulate(sc)
    u = np.clip(ds.u.values[0], -ds.attrs["airspeed_m_per_s"], None)
    w = ds.w.values[0]
    assert np.max(np.abs(u - w)) > 0.1  # commanded and flown turn rates differ
    # w' = (u - w)/tau, checked by finite differences
    tau = 2.0
    dt = float(ds.time[1] - ds.time[0])
    dw = np.diff(w) / dt
    mid = 0.5 * ((u[:-1] - w[:-1]) + (u[1:] - w[1:])) / tau
    assert np.max(np.abs(dw - mid)) < 5e-3 * (np.max(np.abs(dw)) + 1e-12) + 1e-3


def test_turn_rate_limit_bounds_the_turn_acceleration():
    lim = 2.0  # deg/s^2
    sc = short(vehicle={"speed": "50 mph", "bank_limit": "25 deg", "turn_rate_limit": lim}, **{"run.stride": 1})
    ds = simulate(sc)
    scale = math.degrees(ds.u.attrs["scale_rad_per_s"])  # deg/s per normalised unit
    dt = float(ds.time[1] - ds.time[0])
    dw = np.diff(ds.w.values[0]) * scale / dt
    assert np.max(np.abs(dw)) <= lim * (1 + 1e-9)
    assert np.max(np.abs(dw)) > 0.9 * lim  # and the limit is actually reached


# --- targets and units --------------------------------------------------------------------------

def test_waypoint_target_moves_along_the_polyline_at_its_speed():
    tgt = loiter.targets.WaypointTarget(waypoints=[[0, 0], [3, 0], [3, 4]], speed=1.0, loop=True)
    kind, p = tgt.pack(loiter.units.Normalisation(1.0, 1.0))
    assert target_state(kind, p, 1.5)[:2] == pytest.approx((1.5, 0.0))
    assert target_state(kind, p, 5.0)[:2] == pytest.approx((3.0, 2.0))
    assert target_state(kind, p, 12.0 + 1.0)[:2] == pytest.approx((1.0, 0.0))  # perimeter 12, looped
    x, y, vx, vy = target_state(kind, p, 4.0)
    assert math.hypot(vx, vy) == pytest.approx(1.0)
    stop = loiter.targets.WaypointTarget(waypoints=[[0, 0], [3, 0]], speed=1.0)
    k2, p2 = stop.pack(loiter.units.Normalisation(1.0, 1.0))
    assert target_state(k2, p2, 10.0) == pytest.approx((3.0, 0.0, 0.0, 0.0))


def test_circle_target_flies_its_circle():
    tgt = loiter.targets.CircleTarget(center=[1.0, 2.0], radius=3.0, speed=1.5)
    kind, p = tgt.pack(loiter.units.Normalisation(1.0, 1.0))
    for t in (0.0, 1.0, 7.3):
        x, y, vx, vy = target_state(kind, p, t)
        assert math.hypot(x - 1.0, y - 2.0) == pytest.approx(3.0)
        assert math.hypot(vx, vy) == pytest.approx(1.5)


def test_imperial_units_are_converted():
    sc = load_scenario(SCENARIOS / "convoy-imperial.toml")
    assert sc.vehicle.speed == pytest.approx(45 * 1852 / 3600)
    assert sc.vehicle.turn_radius == pytest.approx(400 * 0.3048)
    assert sc.target.waypoints[1] == pytest.approx((3000 * 0.3048, 0.0))
    assert sc.run.horizon == pytest.approx(1200.0)


#: shipped scenarios whose kernel is a compile of its own of a minute or more (the constant-jerk
#: filter's 136 observer states): flown by the slow tests only
SLOW_SCENARIOS = {"manoeuvring-target"}


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if p.stem in SLOW_SCENARIOS else p
                                  for p in sorted(SCENARIOS.glob("*.toml"))], ids=lambda p: p.stem)
def test_shipped_scenarios_load_and_fly(path):
    sc = load_scenario(path).replace(**{"run.horizon": 60.0})
    ds = simulate(sc)
    assert np.all(np.isfinite(ds.x.values))


@pytest.mark.parametrize("section, value, words", [
    ("sensor", {"rate": -1.0}, ["sensor.rate", "greater than or equal to 0"]),
    ("sensor", {"rate": 5.0, "dropout": 1.0}, ["sensor.dropout", "less than 1"]),
    ("sensor", {"rate": 5.0, "dropout": -0.1}, ["sensor.dropout", "greater than or equal to 0"]),
    ("sensor", {"rate": 1.0, "latency": 2000}, ["sensor.latency", "shorter than run.horizon"]),
    ("sensor", {"noise_std": 1.0}, ["noise_std", "sample rate > 0 Hz"]),
    ("sensor", {"rate": "5 furlongs"}, ["sensor.rate", "unknown unit 'furlongs'", "Hz"]),
    ("sensor", {"rate": 3.0}, ["sensor.rate", "whole multiple of run.dt"]),
    ("sensor", {"kind": "slant_range"}, ["altitude must be > 0 m"]),
    ("wind", {"gust_std": -1.0}, ["wind.gust_std", "greater than or equal to 0"]),
    ("wind", {"velocity": ["3 mph", "2 parsec"]}, ["wind.velocity", "unknown unit 'parsec'"]),
    ("vehicle", {"speed": 20.0, "bank_limit": 30.0, "turn_time_constant": -1.0},
     ["vehicle.turn_time_constant", "greater than or equal to 0"]),
    ("target", {"kind": "waypoints", "waypoints": [[0, 0]], "speed": 1.0}, ["target.waypoints", "at least 2"]),
    ("target", {"kind": "teleporting"}, ["target", "teleporting"]),
])
def test_new_fields_are_validated(section, value, words):
    with pytest.raises(ConfigError) as info:
        Scenario().replace(**{section: value, "run.horizon": 1000.0})
    for w in words:
        assert w in str(info.value), str(info.value)


def test_documented_disturbance_numbers():
    """docs/flight-conditions.md quotes `loiter disturbance` (default headings, HALE example)."""
    R = Scenario().loiter_radius
    for kind, expected in (("target", {0.0: (6.93, 11.06), 0.1: (107.76, 201.92), 0.3: (447.64, 619.07)}),
                           ("wind", {0.1: (111.69, 201.92), 0.3: (453.11, 613.59)})):
        ds = disturbance_curve(kind=kind, fractions=list(expected))
        for f, (mean, mx) in expected.items():
            d = ds.sel(fraction=f)
            assert float(d.mean_error) * R == pytest.approx(mean, abs=0.01)
            assert float(d.max_error) * R == pytest.approx(mx, abs=0.01)


def test_documented_figure_4_numbers():
    ds = simulate(load_scenario(SCENARIOS / "paper-fig4-moving-target.toml"))
    assert float(ds.steady_mean_abs_radius_error[0]) == pytest.approx(33.12, abs=0.01)
    assert float(ds.steady_max_abs_radius_error[0]) == pytest.approx(55.38, abs=0.01)
    assert float(ds.final_err_norm[0]) == pytest.approx(0.304, abs=0.001)
