"""The online Controller against the batch engine: same compiled laws and observers, same commands."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from loiter import ConfigError, CustomLaw, Scenario, simulate
from loiter.controller import Command, Controller
from loiter.units import G0

#: the paper's HALE example with a sampled, noise-free range sensor (10 Hz), engine step 0.05 s
BASE = {"sensor.kind": "range", "sensor.rate": 10.0, "run.horizon": 300.0, "run.dt": 0.05,
        "run.stride": 2, "initial.position": [-700.0, 300.0], "initial.heading": 30.0}

CASES = {
    "smooth-luenberger30": {},
    "fast-luenberger3": {"guidance": {"law": "fast"}, "observer": {"kind": "luenberger", "alpha": 3.0}},
    "sliding_mode-differentiator": {"guidance": {"law": "sliding_mode", "radius": 200.0},
                                    "observer": {"kind": "differentiator"}},
    "tangent-kalman_like-lag": {"guidance": {"law": "tangent", "radius": 200.0},
                                "observer": {"kind": "kalman_like"},
                                "vehicle.turn_time_constant": 1.0},
    # the EKF: its covariance advanced by the engine's positive-definite step (docs/theory.md §7.1)
    "smooth-ekf": {"observer": {"kind": "ekf"}},
    # the moving-target observer (docs/theory.md §9; both lifts, the body frame's continuous form the
    # engine flies): the law flown relative to the estimated target, with the approach weave
    "fast-moving_target-cv": {"guidance": {"law": "fast", "radius": 200.0},
                              "observer": {"kind": "moving_target"},
                              "target": {"kind": "constant_velocity", "velocity": [4.0, 2.0]}},
    # its continuous–discrete form: the update at each sample, in the controller as in the engine
    "fast-moving_target-cd": {"guidance": {"law": "fast", "radius": 200.0},
                              "observer": {"kind": "moving_target", "form": "continuous_discrete"},
                              "target": {"kind": "constant_velocity", "velocity": [4.0, 2.0]}},
    # the constant-jerk lift's covariance-form Kalman filter (continuous–discrete only)
    "fast-moving_target-cj": {"guidance": {"law": "fast", "radius": 200.0},
                              "observer": {"kind": "moving_target", "target_model": "constant_jerk",
                                           "form": "continuous_discrete"},
                              "target": {"kind": "circle", "radius": 500.0, "speed": 4.0}},
    "tangent-moving_target-ca": {"guidance": {"law": "tangent", "radius": 200.0},
                                 "observer": {"kind": "moving_target", "target_model": "constant_acceleration"},
                                 "target": {"kind": "constant_velocity", "velocity": [-3.0, 0.0]}},
}


def _scenario(case: str) -> Scenario:
    return Scenario().replace(**{**BASE, **CASES[case]})


def _true_range(ds, j):
    return float(np.hypot(ds.x.values[0, j] - ds.target_x.values[0, j], ds.y.values[0, j] - ds.target_y.values[0, j]))


#: slow: the 12-state and the constant-jerk lifts' cases replay the flight three times (the one-ulp
#: sensitivity), the latter on a kernel of its own
@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow)
                                  if c in ("tangent-moving_target-ca", "fast-moving_target-cj") else c for c in CASES])
def test_replayed_ranges_give_the_engines_commands_to_round_off(case, monkeypatch):
    """Fed the ranges of simulate()'s own flight at the sensor instants, the controller's observer
    and law reproduce the engine's estimate and command at those instants: between samples both
    integrate the same right-hand side with the same RK4 step on the same held sample (the observer
    and a range-only law do not see the position). Only the metres <-> loiter radii conversion of
    the range differs (a few ulps), which the contracting observer does not amplify. The law behind
    the 12-state lift also reads the estimated acceleration, the most sensitive part of the estimate:
    there "round-off" is measured, as the command's change when every range is moved by one ulp
    (relative 2.2e-16; measured 2.8e-9 on tangent-moving_target-ca, against its engine difference of
    1.6e-9; the estimate likewise), and the bound is twice that where it exceeds 1e-9."""
    sc = _scenario(case)
    # the engine at the controller's step: simulate() would otherwise refine the runs of a
    # discontinuous component over the step (docs/theory.md §6.1), which an online controller cannot
    monkeypatch.setattr(sys.modules["loiter.simulate"], "MAX_REFINEMENTS", 0)
    ds = simulate(sc)
    times = ds.time.values

    def replay(scale_range):
        c = Controller(sc)
        rate, L = c.norm.rate, c.norm.length
        scale = np.array([L * L, L, L])
        u, z = [], []
        for j in range(len(times)):
            cmd = c.update(float(times[j]), _true_range(ds, j) * scale_range)
            u.append(cmd.turn_rate_law / rate)
            z.append(np.array(cmd.estimate) / scale)
        return np.array(u), np.array(z)

    def rel(z, zref):
        return float(np.max(np.abs(z - zref) / (1 + np.abs(zref))))

    u, z = replay(1.0)
    zhat = ds.zhat.values[0]
    worst_u, worst_z = float(np.max(np.abs(u - ds.u.values[0]))), rel(z, zhat)
    bound_u = bound_z = 1e-9
    if sc.observer.kind == "moving_target" and sc.observer.target_model in ("constant_acceleration", "constant_jerk"):
        moved = [replay(1.0 + s * 2.2e-16) for s in (1.0, -1.0)]
        ulp_u = max(float(np.max(np.abs(m[0] - u))) for m in moved)
        ulp_z = max(rel(m[1], z) for m in moved)
        # round-off, not a sensitivity hiding a difference; the constant-jerk filter's is larger (it
        # weighs each sample by the inverse of the range noise it assumes: measured 4.3e-7 on the command)
        sane = 1e-6 if sc.observer.target_model == "constant_jerk" else 1e-8
        assert ulp_u < sane and ulp_z < sane, (ulp_u, ulp_z)
        bound_u, bound_z = max(bound_u, 2.0 * ulp_u), max(bound_z, 2.0 * ulp_z)
    assert worst_u < bound_u, (worst_u, bound_u)
    assert worst_z < bound_z, (worst_z, bound_z)


def _fly_dubins(sc, update_dt, n_steps_per_update):
    """A kinematic Dubins aircraft (exact arcs under a held turn rate, with the scenario's steady
    wind) driven by the controller's commands; the true range is given at the sensor's instants and
    ``None`` between. Returns (times, commands, x, y)."""
    c = Controller(sc)
    v = sc.vehicle.speed
    (x, y), = sc.initial.arrays()[0]
    th = float(sc.initial.arrays()[1][0])
    period = sc.sensor.period
    h = update_dt / n_steps_per_update
    n = round(sc.run.horizon / update_dt)
    out_t, out_u, out_x, out_y = [], [], [], []
    for i in range(n + 1):
        t = i * update_dt
        sample = abs(t / period - round(t / period)) < 1e-9
        cmd = c.update(t, math.hypot(x, y) if sample else None)
        out_t.append(t), out_u.append(cmd.turn_rate_law), out_x.append(x), out_y.append(y)
        w = cmd.turn_rate
        for _ in range(n_steps_per_update):  # the arc flown at the held rate w for h seconds
            if abs(w) > 1e-12:
                x += v / w * (math.sin(th + w * h) - math.sin(th))
                y -= v / w * (math.cos(th + w * h) - math.cos(th))
            else:
                x += v * h * math.cos(th)
                y += v * h * math.sin(th)
            th += w * h
    return np.array(out_t), np.array(out_u), np.array(out_x), np.array(out_y)


def test_closed_loop_on_a_dubins_aircraft_matches_simulate_as_the_command_hold_shrinks():
    """The brief's loop: the controller flies a kinematic Dubins aircraft that holds each command
    until the next update, fed the true range at the scenario's sensor rate (10 Hz). The engine
    instead re-evaluates the command inside every RK4 stage; the controller, like the engine,
    models the flown rate as the command itself. So the two flights differ by the command hold only,
    not by round-off: measured (default scenario, engine step 0.01 s, 100 s), holding each command
    for 0.1 s (updates at the sensor instants) the paths differ by up to 37 m during the first turn
    and the commands by 0.016 of the loiter turn rate; updating every 0.01 s (the range still at
    10 Hz) by 0.58 m and 2.6e-4 (the gap shrinks like hold^1.8). The test asserts the small gap at
    the short hold and that it shrinks by more than 20x with the hold (the replay test above is the
    round-off comparison)."""
    sc = Scenario().replace(**{**BASE, "run.dt": 0.01, "run.stride": 10, "run.horizon": 100.0})
    ds = simulate(sc)
    rate = Controller(sc).norm.rate
    gaps = []
    for hold in (0.1, 0.01):
        t, u, x, y = _fly_dubins(sc, hold, 2)
        keep = np.isin(np.round(t, 9), np.round(ds.time.values, 9))
        assert keep.sum() == ds.time.size
        gaps.append((np.max(np.abs(u[keep] / rate - ds.u.values[0])),
                     np.max(np.hypot(x[keep] - ds.x.values[0], y[keep] - ds.y.values[0]))))
    (du1, dx1), (du2, dx2) = gaps
    assert du2 < 1e-3 and dx2 < 1.0, gaps          # normalised turn rate; metres
    assert du1 / du2 > 20 and dx1 / dx2 > 20, gaps
    # the documented numbers (docs/aircraft.md)
    assert dx1 == pytest.approx(37.2, rel=0.05) and dx2 == pytest.approx(0.58, rel=0.1), gaps
    assert du1 == pytest.approx(0.016, rel=0.1) and du2 == pytest.approx(2.6e-4, rel=0.1), gaps


def test_state_round_trips_through_json_and_continues_identically():
    sc = _scenario("fast-luenberger3")
    a = Controller(sc)
    rng = np.random.default_rng(3)
    ranges = 600 + 50 * np.sin(np.arange(400) * 0.05) + rng.normal(0, 2, 400)
    for k in range(200):
        a.update(0.1 * k, float(ranges[k]) if k % 7 else None, 0.1 * math.sin(0.01 * k))
    text = json.dumps(a.to_dict(), allow_nan=False)
    b = Controller.from_dict(json.loads(text))
    assert b.state == a.state
    for k in range(200, 400):
        ca = a.update(0.1 * k, float(ranges[k]))
        cb = b.update(0.1 * k, float(ranges[k]))
        assert ca == cb
    assert a.to_dict() == b.to_dict()


def test_state_is_named_and_in_physical_units():
    sc = _scenario("smooth-luenberger30")
    c = Controller(sc)
    first = c.update(0.0, None)
    assert not first.valid and first.turn_rate == 0.0 and not c.state.initialised
    c.update(0.1, 500.0)
    s = c.state
    assert s.initialised and s.samples == 1 and s.missing == 1
    assert s.estimate_range == pytest.approx(500.0) and s.estimate_range_sq == pytest.approx(500.0**2)
    assert s.estimate_xt == 0.0 and s.estimate_yt == 0.0 and s.held_range_sq == pytest.approx(500.0**2)
    cmd = c.update(0.2, 499.0, turn_rate_measured=0.05)
    assert c.state.measured_turn_rate == pytest.approx(0.05) and c.state.flown_turn_rate == pytest.approx(0.05)
    assert cmd.bank == pytest.approx(math.atan(sc.vehicle.speed * cmd.turn_rate / G0), rel=1e-15)
    assert abs(cmd.turn_rate) <= sc.vehicle.max_turn_rate * (1 + 1e-15)


def test_a_saturated_command_banks_at_the_bank_limit():
    sc = _scenario("sliding_mode-differentiator")
    c = Controller(sc)
    cmds = [c.update(0.1 * k, 900.0 - 20.0 * k) for k in range(30)]
    sat = [m for m in cmds if m.saturated]
    assert sat, "the sliding-mode law saturates on a fast-closing range"
    for m in sat:
        assert abs(m.bank) == pytest.approx(sc.vehicle.bank_limit, rel=1e-12)


def test_a_measured_turn_rate_is_the_observers_input():
    """Same samples, different flown turn rate: the estimate differs, and matches a controller whose
    scenario flies that rate (a measured rate equal to the held model rate changes nothing)."""
    sc = _scenario("smooth-luenberger30")
    a, b = Controller(sc), Controller(sc)
    for k in range(50):
        r = 600.0 - 3.0 * k
        ca = a.update(0.1 * k, r)
        b.update(0.1 * k, r, turn_rate_measured=0.0)
    assert a.state.estimate_xt != b.state.estimate_xt
    assert b.state.flown_turn_rate == 0.0 and ca.valid


@pytest.mark.parametrize("over, words", [
    ({"guidance": {"law": "l1", "radius": 200.0}}, "guidance.law = 'l1'"),
    ({"guidance": {"law": "gvf", "radius": 200.0}}, "guidance.law = 'gvf'"),
    ({"observer": {"kind": "state_feedback"}}, "observer.kind = 'state_feedback'"),
    ({"estimate": {"mode": "truth"}}, "estimate.mode = 'truth'"),
    ({"sensor.rate": 0.0, "sensor.kind": "squared_range"}, "sensor.rate"),
    ({"observer": {"kind": "moving_target", "frame": "world"}}, "observer.frame"),
])
def test_refuses_what_it_cannot_run_in_one_line(over, words):
    sc = Scenario().replace(**{**BASE, **over})
    with pytest.raises(ConfigError) as exc:
        Controller(sc)
    msg = str(exc.value)
    assert words in msg and "\n" not in msg


def test_refuses_a_custom_law_and_bad_updates():
    with pytest.raises(ConfigError, match="custom guidance law"):
        Controller(Scenario().replace(**BASE), guidance=CustomLaw(lambda z1, z2, z3: 0.0))
    c = Controller(Scenario().replace(**BASE))
    c.update(1.0, 500.0)
    with pytest.raises(ConfigError, match="must not decrease"):
        c.update(0.5, 500.0)
    with pytest.raises(ConfigError, match="range_m"):
        c.update(2.0, -1.0)
    with pytest.raises(ConfigError, match="range_m"):
        c.update(2.0, float("nan"))
    assert isinstance(c.update(2.0, 500.0), Command)
