"""The 6-DOF aircraft (JSBSim): inner loop, frames, the flight loop and its results."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from loiter import ConfigError, load_scenario, scenario_from_dict, simulate
from loiter.aircraft import SHIPPED
from loiter.aircraft.flight import EXTRA, fly
from loiter.aircraft.jsbsim import JSBSimAircraft, _lat_lon, _north_east, bank_steps

SCENARIOS = Path(__file__).resolve().parents[1] / "src" / "loiter" / "scenarios"
SPEED = {"J3Cub": 27.0, "c172x": 50.0}


@pytest.mark.parametrize("aircraft", list(SHIPPED))
def test_inner_loop_holds_bank_steps_within_2_degrees_in_calm_air(aircraft):
    """Steady bank commands of +10, +25, -10, -25 deg (and back to level), 15 s each: after 6 s of
    settling the bank error stays under 2 deg (the brief; measured under 0.6 deg, documented as
    "under 1 deg"), altitude and airspeed are held (documented: 4 m, 1 m/s; measured 3.0 m, 0.4 m/s), and the turn is
    coordinated: over the 9 s the mean turn rate is 0.98-1.00 of g tan(phi)/V (measured 0.984-0.999;
    the instantaneous ratio swings by a few per cent with the lightly damped lateral modes)."""
    rows = bank_steps(aircraft, SPEED[aircraft])
    for r in rows:
        assert r["max_bank_error_deg"] < 1.0, r
        assert r["max_altitude_error_m"] < 4.0 and r["max_airspeed_error_m_s"] < 1.0, r
        if r["bank_deg"]:  # documented: 0.98-1.00, never above
            assert 0.98 < r["turn_rate_ratio"] < 1.0, r


def test_right_wing_down_turns_right():
    ac = JSBSimAircraft("J3Cub")
    ac.reset(altitude=300.0, airspeed=27.0)
    ac.advance(math.radians(20.0), round(8 / ac.dt))
    assert ac.state.roll > 0 and ac.state.turn_rate > 0


def test_position_from_latitude_and_longitude_is_signed_and_metric():
    for north, east in ((0.0, 0.0), (1500.0, -2500.0), (-3000.0, 800.0)):
        lat, lon = _lat_lon(north, east)
        n2, e2 = _north_east(lat, lon)
        assert n2 == pytest.approx(north, abs=1e-6) and e2 == pytest.approx(east, abs=1e-6)
    # one degree of latitude at the equator: 110574.3 m on WGS-84; of longitude: 111319.5 m
    assert _north_east(math.radians(1.0), 0.0)[0] == pytest.approx(110574.3, abs=0.1)
    assert _north_east(0.0, math.radians(1.0))[1] == pytest.approx(111319.5, abs=0.1)
    # flying heading 135 deg (south-east) from (100, -200): north decreases, east increases, at the airspeed
    ac = JSBSimAircraft("J3Cub")
    s0 = ac.reset(north=100.0, east=-200.0, altitude=150.0, heading=math.radians(135.0), airspeed=27.0)
    assert s0.north == pytest.approx(100.0, abs=1e-3) and s0.east == pytest.approx(-200.0, abs=1e-3)
    ac.advance(0.0, round(10 / ac.dt))
    s1 = ac.state
    d_n, d_e = s1.north - s0.north, s1.east - s0.east
    assert d_n < 0 < d_e
    assert math.hypot(d_n, d_e) == pytest.approx(270.0, rel=0.02)
    assert math.degrees(math.atan2(d_e, d_n)) == pytest.approx(135.0, abs=2.0)


def test_wind_drifts_the_aircraft_downwind():
    ac = JSBSimAircraft("J3Cub")
    s0 = ac.reset(altitude=150.0, heading=0.0, airspeed=27.0, wind_east=5.0)
    ac.advance(0.0, round(20 / ac.dt))
    s1 = ac.state
    # trimmed in the moving air: heading and airspeed as set, the ground track drifts east at the wind speed
    assert (s1.east - s0.east) / 20.0 == pytest.approx(5.0, abs=0.05)
    assert (s1.north - s0.north) / 20.0 == pytest.approx(27.0, abs=0.1)
    assert abs(math.remainder(s1.heading, 2 * math.pi)) < math.radians(0.5)


def _short(path, **over):
    base = {"run.horizon": 60.0}
    base.update(over)
    return load_scenario(SCENARIOS / path).replace(**base)


def test_simulate_writes_the_kinematic_schema_plus_the_aircraft_variables():
    sc = _short("jsbsim-j3cub.toml")
    ds = simulate(sc)
    kin = sc.to_dict()
    kin["vehicle"] = {k: v for k, v in kin["vehicle"].items() if k not in ("model", "aircraft", "altitude")}
    kin["wind"]["turbulence"] = "none"
    dk = simulate(scenario_from_dict(kin))
    assert set(dk.data_vars) | {name for name, _, _ in EXTRA} == set(ds.data_vars)
    assert ds.sizes == dk.sizes and np.array_equal(ds.time.values, dk.time.values)
    assert ds.attrs["integrator"] == "jsbsim" and ds.attrs["aircraft"] == "J3Cub"
    for name in ("x", "y", "theta", "u", "zhat", "altitude", "airspeed", "roll"):
        assert np.isfinite(ds[name].values).all(), name
    # the aircraft starts where the scenario says, at its altitude and airspeed
    assert ds.x.values[0, 0] == pytest.approx(-1200.0, abs=0.01) and ds.y.values[0, 0] == pytest.approx(500.0, abs=0.01)
    assert abs(ds.altitude.values[0] - 150.0).max() < 10.0
    assert abs(ds.airspeed.values[0] - 27.0).max() < 3.0
    # the command's bank is flown: the roll follows the bank commanded (which moves all the time
    # here, so it lags it by the roll response: median gap measured 4.5 deg over this minute)
    late = ds.time.values > 5.0
    roll, cmd = ds["roll"].values[0, late], ds["bank_cmd"].values[0, late]
    assert np.median(np.abs(roll - cmd)) < math.radians(6.0)
    assert int(ds.dropped.values[0]) == 0


def test_a_batch_in_the_process_pool_is_the_flights_one_by_one_and_deterministic():
    sc = _short("jsbsim-j3cub.toml", **{"run.horizon": 30.0, "initial.position": [[-1200.0, 500.0], [800.0, -900.0]],
                                        "initial.heading": [0.0, 90.0]})
    ds = simulate(sc)
    for i in range(2):
        one = fly(sc, i)
        assert np.array_equal(one["rec"][:, 0], ds.x.values[i] / ds.attrs["loiter_radius_m"], equal_nan=True)
    assert not np.array_equal(ds.x.values[0], ds.x.values[1])


@pytest.mark.parametrize("over, words", [
    ({"vehicle.aircraft": "Rascal"}, "vehicle.aircraft: unknown aircraft 'Rascal'; shipped: J3Cub, c172x"),
    ({"vehicle.speed": 60.0}, "vehicle: speed: the J3Cub's inner loop is tuned for 20-35 m/s (60 m/s given)"),
    ({"wind.gust_std": 1.0}, "wind.gust_std"),
    ({"sensor.altitude": 100.0, "vehicle.altitude": 150.0}, "sensor.altitude (100 m) must be the aircraft's altitude"),
    ({"guidance": {"law": "l1", "radius": 250.0}}, "guidance.law = 'l1'"),
    ({"vehicle.turn_time_constant": 1.0}, "own roll dynamics"),
])
def test_jsbsim_scenarios_refuse_what_they_cannot_fly_in_one_line(over, words):
    with pytest.raises(ConfigError) as exc:
        load_scenario(SCENARIOS / "jsbsim-j3cub.toml").replace(**over)
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_kinematic_scenarios_refuse_aircraft_fields_and_turbulence():
    sc = load_scenario(SCENARIOS / "steady-wind.toml")
    with pytest.raises(ConfigError, match="wind.turbulence needs vehicle.model = 'jsbsim'"):
        sc.replace(**{"wind.turbulence": "light"})
    with pytest.raises(ConfigError, match="only used by model = 'jsbsim'"):
        sc.replace(**{"vehicle.aircraft": "J3Cub"})
    with pytest.raises(ConfigError, match="needs an aircraft; shipped: J3Cub, c172x"):
        sc.replace(**{"vehicle.model": "jsbsim"})


def test_the_kinematic_analyses_refuse_a_jsbsim_scenario():
    from loiter.simulate import Prepared

    with pytest.raises(ConfigError, match="runs the kinematic model only"):
        Prepared(load_scenario(SCENARIOS / "jsbsim-j3cub.toml"))


def test_the_shipped_jsbsim_scenarios_load_and_round_trip():
    for name in ("jsbsim-j3cub.toml", "jsbsim-c172x.toml"):
        sc = load_scenario(SCENARIOS / name)
        assert sc.vehicle.model == "jsbsim" and sc.vehicle.aircraft in SHIPPED
        assert scenario_from_dict(sc.to_dict()) == sc


def test_the_fast_laws_calm_air_error_is_the_airframes_turn_rate_shortfall():
    """docs/aircraft.md: in calm air, noise-free (the first start of suites/compare-6dof.toml's calm
    scenario), the J3Cub turns 0.68 % slower than commanded on the loiter (commanded 1.0004, flown
    0.9936 loiter rates) with bank, altitude and airspeed held, and the fast law settles 1.9 m (0.65 %
    of 300 m) outside the circle; the observer's rho^2 is right."""
    from loiter.aircraft.compare import turn_rate_bias

    b = turn_rate_bias()
    assert b["commanded"] == pytest.approx(1.0004, abs=2e-4)
    assert b["flown"] == pytest.approx(0.9936, abs=2e-4)
    assert b["radius_error_m"] == pytest.approx(1.94, abs=0.1)
    assert b["radius_error_m"] == pytest.approx((b["commanded"] / b["flown"] - 1) * b["radius_m"], rel=0.1)
    assert b["rho2_relative_error"] < 2e-5
    assert b["bank_error_deg"] < 0.01 and b["altitude_error_m"] < 0.05 and b["airspeed_error_m_s"] < 0.01


def test_documented_j3cub_flight():
    """README, "On a 6-DOF aircraft": the shipped J3Cub scenario (600 s) holds a loiter 62.7 m off the
    circle on average over the last revolutions; the aircraft stays at its altitude."""
    ds = simulate(load_scenario(SCENARIOS / "jsbsim-j3cub.toml"))
    assert float(ds.steady_mean_abs_radius_error[0]) == pytest.approx(62.7, rel=0.03)
    assert ds.status.values[0] == 1  # not converged (to 1 % of R): flown to the end, not diverged
    assert np.abs(ds["altitude"].values[0] - 150.0).max() < 15.0


@pytest.mark.parametrize("kind", ["range", "slant_range"])
def test_the_range_is_taken_from_the_true_position_of_the_aircraft_and_a_moving_target(kind):
    """Noise-free, no latency: the squared horizontal range the observer holds at each sample instant
    is the one between the recorded aircraft position and the moving target's (for a slant range,
    through the true altitude and back with the configured one, so the aircraft's altitude
    deviations appear as range errors, as they would on a real aircraft)."""
    sensor = {"kind": kind, "rate": 10.0}
    if kind == "slant_range":
        sensor["altitude"] = 150.0
    sc = _short("jsbsim-j3cub.toml", **{"run.horizon": 30.0, "sensor": sensor,
                                        "target": {"kind": "constant_velocity", "velocity": [2.0, -1.0]}})
    ds = simulate(sc)
    R = ds.attrs["loiter_radius_m"]
    assert ds.target_x.values[0, -1] == pytest.approx(60.0) and ds.target_y.values[0, -1] == pytest.approx(-30.0)
    rho2 = ((ds.x - ds.target_x) ** 2 + (ds.y - ds.target_y) ** 2).values[0] / R**2
    if kind == "range":
        assert np.allclose(ds.s.values[0], rho2, rtol=1e-12)
    else:
        h = ds["altitude"].values[0] / R
        assert np.allclose(ds.s.values[0], rho2 + h**2 - (150.0 / R) ** 2, rtol=1e-12)
        assert not np.allclose(ds.s.values[0], rho2, rtol=1e-9)


@pytest.mark.slow
def test_the_moving_target_observer_estimates_the_steady_wind_not_the_turbulence():
    """docs/aircraft.md, "The moving-target observer on the aircraft" (python -m
    loiter.aircraft.compare --moving-target): the first two starts of the 6-DOF suite's wind cell,
    fast law. Behind the moving-target observer: 0.18/0.21 m on the Dubins model, 2.9 m on the J3Cub
    in the steady 5 m/s wind (5 % of R = 15 m held), 16.6/19.8 m in light turbulence, 1.85/1.89 m in
    calm air; behind the paper's observer 96-109 m in either wind. The gusts: the airspeed strays by
    up to 3.7 m/s in turbulence, 0.08 m/s in the steady wind."""
    from loiter.aircraft.compare import moving_target_wind

    d = moving_target_wind()
    mt, lu = d["moving_target"], d["luenberger"]
    err = lambda row, model: row[model]["steady_mean_error_m"]
    assert err(mt["wind-turbulence"], "dubins") == pytest.approx([0.182, 0.205], abs=0.02)
    assert err(mt["steady-wind"], "dubins") == err(mt["wind-turbulence"], "dubins")  # no turbulence there
    assert err(mt["calm"], "dubins") == pytest.approx([0.182, 0.224], abs=0.02)
    assert err(mt["steady-wind"], "jsbsim") == pytest.approx([2.89, 2.90], abs=0.15)
    assert max(err(mt["steady-wind"], "jsbsim")) < 0.05 * 300.0
    assert err(mt["wind-turbulence"], "jsbsim") == pytest.approx([19.8, 16.6], rel=0.05)
    assert err(mt["calm"], "jsbsim") == pytest.approx([1.85, 1.89], abs=0.1)
    assert err(lu["wind-turbulence"], "jsbsim") == pytest.approx([96.0, 109.1], rel=0.05)
    assert err(lu["steady-wind"], "jsbsim") == pytest.approx([97.1, 106.5], rel=0.05)
    assert err(lu["calm"], "jsbsim") == pytest.approx([1.84, 1.83], abs=0.1)
    gust = mt["wind-turbulence"]["jsbsim"]["airspeed_error_max_m_s"]
    assert max(gust) == pytest.approx(3.66, abs=0.2)
    assert max(mt["steady-wind"]["jsbsim"]["airspeed_error_max_m_s"]) < 0.1
