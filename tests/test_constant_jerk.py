"""The constant-jerk lift and its covariance-form Kalman filter (``target_model = "constant_jerk"``,
docs/theory.md §9.1, docs/moving-target.md "The circling target"): the lift against the relative
motion written out vector by vector, the generated prediction and update against NumPy, the
velocity's marginal information, the configuration's refusals, and (slow) the engine against its
``solve_ivp`` reference path and the online controller against the engine."""

from __future__ import annotations

import math

import numpy as np
import pytest

import loiter
from loiter import Scenario
from loiter._config import build
from loiter.errors import ConfigError
from loiter.observers import _moving_target_kernels as K
from loiter.observers import moving_target as mt
from test_moving_target_observer import pack_state, unpack_S

N = 15


def lifted(d, w, a, j):
    """``z = (ρ², d, w, a, j, d·w, |w|² - d·a, 3 w·a - d·j, 3|a|² + 4 w·j, a·j, |j|²)`` (body axes)."""
    return np.r_[d @ d, d, w, a, j, d @ w, w @ w - d @ a, 3 * w @ a - d @ j, 3 * a @ a + 4 * w @ j, a @ j, j @ j]


def lifted_rate(d, w, a, j, u):
    """``dz/dt`` from the relative motion in the drone's axes, which turn at ``u``: ``d' = e1 - w + u J d``,
    ``w' = a + u J w``, ``a' = j + u J a``, ``j' = u J j`` (``J (x, y) = (y, -x)``; a constant jerk in
    the world), differentiated product by product (the rotation drops out of every dot product)."""
    rot = lambda x: u * np.array([x[1], -x[0]])  # noqa: E731
    e1 = np.array([1.0, 0.0])
    dd, dw, da, dj = e1 - w + rot(d), a + rot(w), j + rot(a), rot(j)
    return np.r_[2 * d @ dd, dd, dw, da, dj, dd @ w + d @ dw, 2 * w @ dw - dd @ a - d @ da,
                 3 * (dw @ a + w @ da) - dd @ j - d @ dj, 6 * a @ da + 4 * (dw @ j + w @ dj),
                 da @ j + a @ dj, 2 * j @ dj]


def pack(z, P):
    return pack_state(z, P)  # P sits where the information form keeps S


def unpack(e):
    return unpack_S(e, N)


def test_the_lift_is_exact_for_a_constant_jerk():
    """``z' = A(u) z + b`` with the generator's table equals the derivative of the lifted state of the
    relative motion, at random states and turn rates: the lift is closed and linear in ``z``."""
    rng = np.random.default_rng(15)
    for _ in range(20):
        d, w, a, j = (rng.normal(0, s, 2) for s in (3.0, 0.3, 0.05, 0.01))
        u = rng.uniform(-2, 2)
        A, b = mt.lift_matrices("cj_body", u=u)
        z = lifted(d, w, a, j)
        np.testing.assert_allclose(A @ z + b, lifted_rate(d, w, a, j, u), rtol=1e-12, atol=1e-12)


def test_the_prediction_and_the_update_against_numpy():
    """Generated scalar code against the matrix formulas: ``P' = A P + P Aᵀ + Q`` (``Q``: the
    intensity on the jerk's two states), and at a sample ``s`` with variance ``r = 4 ẑ1 σ² + 2σ⁴``,
    ``K = P Cᵀ/(C P Cᵀ + r)``, ``ẑ⁺ = ẑ + K (s - ẑ1)``, ``P⁺ = P - K C P``."""
    rng = np.random.default_rng(3)
    p = np.zeros(16)
    p[mt.P_QNOISE], p[mt.P_RSTD] = 3e-8, 0.01
    C = np.eye(N)[0]
    for _ in range(10):
        z = rng.normal(0, 1, N)
        z[0] = 25.0
        M = rng.normal(size=(N, N))
        P = M @ M.T + 0.1 * np.eye(N)
        u = rng.uniform(-2, 2)
        e = pack(z, P)
        e[-1] = 2.0  # the reject count: constant between samples
        r = np.array(mt.rates_cj(p, e, u))
        A, b = mt.lift_matrices("cj_body", u=u)
        Q = np.zeros((N, N))
        Q[7, 7] = Q[8, 8] = 3e-8
        np.testing.assert_allclose(r[:N], A @ z + b, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(unpack(r), A @ P + P @ A.T + Q, rtol=1e-12, atol=1e-12 * np.abs(P).max())
        assert r[-1] == 0.0
        s = 26.0
        out = np.array(mt.update_cj(p, e, s))
        var = 4.0 * z[0] * 1e-4 + 2e-8
        k = P @ C / (C @ P @ C + var)
        np.testing.assert_allclose(out[:N], z + k * (s - z[0]), rtol=1e-12)
        np.testing.assert_allclose(unpack(out), P - np.outer(k, C @ P), rtol=1e-10, atol=1e-12 * np.abs(P).max())
        assert out[-1] == 0.0  # accepted: the count of consecutive rejections restarts


def test_the_gate_and_the_velocity_information():
    """A residual beyond the gate leaves the state alone and counts the rejection (the threshold
    doubles with each); the velocity information is ``1/λmax`` of the covariance's velocity block."""
    rng = np.random.default_rng(4)
    M = rng.normal(size=(N, N))
    P = M @ M.T + np.eye(N)
    z = np.zeros(N)
    z[0] = 9.0  # 3 radii
    e = pack(z, P)
    p = np.zeros(16)
    p[mt.P_RSTD], p[mt.P_GATE] = 0.01, 0.1
    rejected = np.array(mt.update_cj(p, e, 10.0))  # |√10 - 3| = 0.162 > 0.1
    np.testing.assert_array_equal(rejected[:-1], e[:-1])
    assert rejected[-1] == 1.0
    assert np.array(mt.update_cj(p, rejected, 10.0))[-1] == 0.0  # threshold 0.2: accepted
    info = K.velocity_information_kf_cj_body(e)
    assert info == pytest.approx(1.0 / np.linalg.eigvalsh(P[3:5, 3:5]).max(), rel=1e-12)
    assert mt.velocity_information(mt.MT_CJ_BODY, e) == info


@pytest.mark.parametrize("over, field", [({}, "form"), ({"form": "continuous_discrete", "frame": "world"}, "frame"),
                                         ({"form": "continuous_discrete", "process_noise": -1.0}, "process_noise"),
                                         ({"form": "continuous_discrete", "range_std": "0 m"}, "range_std")])
def test_the_configuration_refuses_what_the_filter_is_not(over, field):
    with pytest.raises(ConfigError) as exc:
        build(mt.MovingTargetObserver, {"target_model": "constant_jerk", **over}, "observer.")
    assert field in str(exc.value) and "\n" not in str(exc.value)


def test_the_observer_states_and_its_start():
    """136 states (15 + 120 + the reject count) and the initial covariance of the table ``CJ_P0``."""
    obs = build(mt.MovingTargetObserver, {"target_model": "constant_jerk", "form": "continuous_discrete"}, "observer.")
    assert obs.size == obs.n_states == 136 == mt.n_states(mt.MT_CJ_BODY)
    e = obs.initial_state(np.array([[50.0, 1.0, -2.0]]))[0]
    assert tuple(e[:3]) == (50.0, 1.0, -2.0) and not e[3:N].any()
    P = unpack(e)
    assert np.count_nonzero(P - np.diag(np.diag(P))) == 0
    assert P[1, 1] == P[2, 2] == 25.0 and P[9, 9] == 5.0 and P[0, 0] == 1.0 and P[14, 14] == 1e-6


#: the engine tests' unit vehicle, a noise-free 10 Hz range, a target with a constant jerk-free
#: turn: a circle (its acceleration turns, which the lift's constant jerk follows to first order)
BASE = {"vehicle": {"speed": 1.0, "turn_radius": 1.0}, "run.dt": 1e-3, "run.horizon": 4.0, "run.stride": 4000,
        "run.rtol": 1e-12, "run.atol": 1e-12, "initial.position": [[-3.0, 1.5], [2.0, -2.5]],
        "initial.heading": [0.0, 114.59], "guidance": {"law": "fast"}, "sensor.kind": "squared_range",
        "sensor.rate": 10.0, "target": {"kind": "circle", "radius": 5.0, "speed": 0.2},
        "observer": {"kind": "moving_target", "target_model": "constant_jerk", "form": "continuous_discrete",
                     "weave_amplitude": 0.0}}


@pytest.mark.slow
def test_engine_and_solve_ivp_agree_on_the_constant_jerk_filter():
    """RK4 at 1e-3 R/v and DOP853 (rtol 1e-12) between the ticks, the update at the same ticks: the
    bound of the other moving-target observers' kinked right-hand sides, 1e-6."""
    sc = Scenario().replace(**BASE)
    R = sc.normalisation().length

    def final(ds):
        return np.concatenate([ds.x.values[:, -1:] / R, ds.y.values[:, -1:] / R, ds.theta.values[:, -1:],
                               ds.zhat.values[:, -1, :]], axis=1)

    a = final(loiter.simulate(sc, integrator="rk4"))
    b = final(loiter.simulate(sc, integrator="reference"))
    assert np.all(np.isfinite(a))
    assert np.max(np.abs(a - b) / (1.0 + np.abs(b))) < 1e-6


def test_the_shipped_manoeuvring_suite_is_valid_and_named_by_the_cli():
    """``loiter compare manoeuvring``: the shipped suite parses, every cell has the range sensor (the
    constant-jerk filter has no continuous form), and the command resolves the name; an unknown
    name lists the shipped suites in one line."""
    from click.testing import CliRunner

    from loiter.analysis.compare_suite import _load
    from loiter.cli import main
    from loiter.shipped import suite_path

    suite, cells, _ = _load(suite_path("manoeuvring"))
    assert {c.scenario for c in cells} == {"target-circle-0.2-sensor", "target-0.3-sensor", "range-sensor"}
    assert all(not c.sc.sensor.continuous for c in cells)
    assert {(c.law, c.observer) for c in cells} >= {("fast", "moving_target_cj"), ("sliding_mode", "differentiator")}
    res = CliRunner().invoke(main, ["compare", "no-such-suite", "--quick"])
    assert res.exit_code == 2 and "shipped: compare, compare-6dof, manoeuvring" in res.output
    assert len(res.output.strip().splitlines()) == 1


@pytest.mark.slow
def test_the_manoeuvring_suite_at_full_size():
    """docs/compare.md, "Targets that manoeuvre": ``loiter compare manoeuvring`` (32 starts a cell):
    only the constant-jerk filter holds the circling target's 5 % band (every run, 2.04 m of steady
    error), the 11-state model stays at 16.5 m, the main suite's constant-velocity observer at 60 m,
    and the best range-only baseline at 17.8 m; on the straight and the fixed target the
    constant-velocity observer is the better one."""
    from loiter.analysis.compare import run_compare
    from loiter.shipped import suite_path

    ds = run_compare(suite_path("manoeuvring"), workers=2)
    cell = {(str(s), str(o)): i for i, (s, o) in enumerate(zip(ds["scenario"].values, ds["observer"].values))}
    # (fail 5 %, steady mean error [m], t50 [s] or None)
    expected = {("target-circle-0.2-sensor", "differentiator"): (1.0, 17.8, None),
                ("target-circle-0.2-sensor", "moving_target"): (1.0, 60.1, None),
                ("target-circle-0.2-sensor", "moving_target_ca"): (1.0, 16.55, None),
                ("target-circle-0.2-sensor", "moving_target_cj"): (0.0, 2.04, 342.0),
                ("target-0.3-sensor", "moving_target"): (0.0, 0.196, 157.5),
                ("target-0.3-sensor", "moving_target_cj"): (0.0, 0.886, 324.2),
                ("range-sensor", "moving_target"): (0.0, 0.194, 156.7),
                ("range-sensor", "moving_target_cj"): (0.0, 0.472, 249.6)}
    for key, (fail, err, t50) in expected.items():
        S = lambda f: float(ds[f"summary_{f}"].values[cell[key]])  # noqa: E731
        assert S("failed") == fail, key
        assert S("steady_mean_error") == pytest.approx(err, rel=0.01), key
        if t50 is not None:
            assert S("settle_time_median") == pytest.approx(t50, abs=0.5), key


@pytest.mark.slow
def test_the_shipped_manoeuvring_target_scenario():
    """``loiter simulate manoeuvring-target`` (docs/moving-target.md): one far start, the target
    circling at 0.2 v, the noisy 10 Hz range: converged at the scenario's step, 352.1 s to the 5 %
    band, 1.97 m of mean steady error."""
    from loiter.scenario import load_scenario
    from loiter.shipped import resolve_scenario

    ds = loiter.simulate(load_scenario(resolve_scenario("manoeuvring-target")))
    assert ds["status"].attrs["flag_meanings"].split()[int(ds["status"].values[0])] == "converged"
    assert ds["dt_used"].values[0] == pytest.approx(0.025)
    assert ds["settle_time"].values[0] == pytest.approx(352.1, abs=0.1)
    assert ds["steady_mean_abs_radius_error"].values[0] == pytest.approx(1.97, abs=0.01)
