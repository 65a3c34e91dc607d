"""RK4's step against the loop's stiffness along the trajectory: every component's local bound,
the ``step_unstable`` flag, the automatic re-run with a smaller step, and the paper's observer
property ``d|e|²/dt = -2α e1² ≤ 0`` along the runs that come out."""

from __future__ import annotations

import importlib
import logging
import math

import numpy as np
import pytest

import loiter
from loiter import engine, observers
from loiter._jit import jit
from loiter.batch import Batch
from loiter.guidance import SmoothLaw, loop_rate
from loiter.guidance import control as law_control
from loiter.observers import EKFObserver, KalmanLikeObserver, LuenbergerObserver

simulate_mod = importlib.import_module("loiter.simulate")  # the module (loiter.simulate is the function)
HALE = loiter.Scenario()
NORM = HALE.normalisation()


def _rk4_amp(z):
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def test_step_limit_is_the_half_disk_radius_of_rk4s_region():
    """STEP_LIMIT: every z with Re z <= 0 and |z| <= STEP_LIMIT is in RK4's region, and a little
    farther out some direction of the left half plane is not."""
    phi = np.linspace(0.5 * np.pi, 1.5 * np.pi, 20001)
    r = engine.STEP_LIMIT
    assert _rk4_amp(r * np.exp(1j * phi)).max() <= 1.0 + 1e-12
    assert _rk4_amp(np.linspace(0.0, r, 2001)[:, None] * np.exp(1j * phi[::50])[None, :]).max() <= 1.0 + 1e-12
    assert _rk4_amp(1.0005 * r * np.exp(1j * phi)).max() > 1.0
    # on the negative real axis the region reaches further: the limit is conservative there
    assert _rk4_amp(-2.78) <= 1.0 < _rk4_amp(-2.79)


@jit(hot=False)
def _obs(kind, p, e, s, u, t):
    return observers.rates(kind, p, e, s, u, t), observers.stiffness(kind, p, e, u, t)


def _observer_jacobian(kind, p, e, s, u, t, n):
    h = 1e-6
    J = np.empty((n, n))
    for j in range(n):
        ep_, em_ = e.copy(), e.copy()
        step = h * max(1.0, abs(e[j]))
        ep_[j] += step
        em_[j] -= step
        J[:, j] = (np.array(_obs(kind, p, ep_, s, u, t)[0][:n]) - np.array(_obs(kind, p, em_, s, u, t)[0][:n])) / (2 * step)
    return J


@pytest.mark.parametrize("cfg", [LuenbergerObserver(alpha=0.1), LuenbergerObserver(alpha=30.0),
                                 LuenbergerObserver(alpha=3.0, alpha_final=50.0, schedule_time=1.0),
                                 KalmanLikeObserver(), KalmanLikeObserver(theta=2.0, floor=0.05),
                                 EKFObserver(), EKFObserver(measurement_std=300.0, process_std=0.5)],
                         ids=lambda c: f"{c.kind}")
def test_each_observers_local_stiffness_bounds_its_jacobian(cfg):
    """The compiled per-step bound is >= the spectral radius of the observer's Jacobian block at
    random states along which its covariance / information matrix is positive definite."""
    kind, p = cfg.pack(NORM)
    n = cfg.n_states
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(200):
        z = rng.uniform(-10, 10, 3)
        e = cfg.initial_state(np.array([abs(z[0]) * 10, z[1], z[2]]))
        if n == 9:  # a random positive definite matrix in place of S or X
            A = rng.normal(size=(3, 3))
            M = A @ A.T + rng.uniform(0.01, 2.0) * np.eye(3)
            e[3:] = M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2]
        u, t = rng.uniform(-1.5, 1.5), rng.uniform(0.0, 3.0)
        J = _observer_jacobian(kind, p, e, 5.0, u, t, n)
        rho = np.abs(np.linalg.eigvals(J)).max()
        bound = _obs(kind, p, e, 5.0, u, t)[1]
        assert rho <= bound * (1 + 1e-6) + 1e-6, (rho, bound)
        worst = max(worst, rho / bound)
    assert worst > 0.2  # a bound, but not a vacuous one


def test_the_error_matrix_bound_holds_and_is_tight_where_the_row_sums_are_not():
    """``error_matrix_radius(k1, k2, k3, u)`` (the Kalman-like observer's and the EKF's bound on
    ``A(u) - K C``) is never below the spectral radius, over gains from 1e-2 to 1e4, and never above
    the row-sum bound it replaces; where the gain on ``y~`` is large (a filter reading ``y~`` off the
    first turn after a straight segment) it is the eigenvalue's size, not the gain's."""
    from loiter.observers.kalman_like import error_matrix_radius

    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(5000):
        k1, k2, k3 = rng.standard_normal(3) * 10.0 ** rng.uniform(-2, 4, 3)
        u = rng.uniform(-2, 2)
        M = np.array([[-k1, 2.0, 0.0], [-k2, 0.0, u], [-k3, -u, 0.0]])
        rho = np.abs(np.linalg.eigvals(M)).max()
        b = error_matrix_radius(k1, k2, k3, u)
        assert rho <= b * (1 + 1e-9), (k1, k2, k3, u, rho, b)
        assert b <= max(abs(k1) + 2, max(abs(k2), abs(k3)) + abs(u)) * (1 + 1e-12)
        worst = max(worst, b / rho)
    assert worst < 3.5  # measured 3.04: the Cauchy radius of the characteristic polynomial
    M = np.array([[-1.0, 2.0, 0.0], [-1.0, 0.0, 1.0], [-7500.0, -1.0, 0.0]])
    assert error_matrix_radius(1.0, 1.0, 7500.0, 1.0) == pytest.approx(np.abs(np.linalg.eigvals(M)).max(), rel=0.01)


@jit(hot=False)
def _law(kind, p, z1, z2, z3, xt, yt, va, vl):
    u = law_control(kind, p, z1, z2, z3, xt, yt, va, vl, 0.0)
    return u, loop_rate(kind, p, z1, z2, z3, xt, yt, va, vl, 0.0, u, 1.0)


def test_the_smooth_laws_loop_rate_is_k_prime_times_z3_and_peaks_at_16():
    """The law of [3] adds k'(ẑ2)|ẑ3| (ẑ2' ∋ u ẑ3): checked against a central difference of the law,
    for both directions; the blend's largest slope is 2(umax - a)/ε² = 16 at ẑ2 = -ε/2."""
    for direction in ("ccw", "cw"):
        kind, p = SmoothLaw(direction=direction).pack(NORM, 1.0)
        for z2 in np.linspace(-0.6, 0.1, 141):
            for z3 in (-17.0, -3.0, 0.5, 9.0):
                u, lam = _law(kind, p, 1.0, z2, z3, 0.0, 0.0, 0.0, 0.0)
                h = 1e-7
                slope = (_law(kind, p, 1.0, z2 + h, z3, 0, 0, 0, 0)[0] - _law(kind, p, 1.0, z2 - h, z3, 0, 0, 0, 0)[0]) / (2 * h)
                assert lam == pytest.approx(abs(slope * z3), rel=1e-5, abs=1e-6), (z2, z3)
    kind, p = SmoothLaw().pack(NORM, 1.0)
    peak = max(_law(kind, p, 1.0, z2, 1.0, 0, 0, 0, 0)[1] for z2 in np.linspace(-0.5, 0.0, 10001)[1:-1])
    assert peak == pytest.approx(16.0, rel=1e-6)
    # 17 R of |ẑ3| at the HALE step is past RK4's limit, as the issue measured
    assert 16.0 * 17.0 * (HALE.run.dt / NORM.time) > engine.STEP_LIMIT


@pytest.mark.parametrize("law", [{"law": "fast"}, {"law": "tangent"}, {"law": "pd_like"},
                                 {"law": "sliding_mode", "eps": 0.2}, {"law": "l1"}, {"law": "vector_field"},
                                 {"law": "gvf"}])
def test_other_laws_loop_rate_is_the_derivative_along_the_rotation(law):
    """The difference quotient in the engine agrees with a central difference along the rotation the
    command produces (away from the laws' corners)."""
    sc = HALE.replace(guidance=law, **{"guidance.radius": 300.0})
    norm = sc.normalisation()
    kind, p = sc.guidance.pack(norm, sc.vehicle.max_turn_rate / norm.rate)
    rng = np.random.default_rng(3)
    agree = 0
    for _ in range(100):
        xt, yt = rng.uniform(-5, 5, 2)
        z1, z2, z3 = xt * xt + yt * yt, xt, yt
        wa, wl = rng.uniform(-0.3, 0.3, 2)  # wind minus the target's velocity, in the body frame
        va, vl = 1.0 + wa, wl
        u, lam = _law(kind, p, z1, z2, z3, xt, yt, va, vl)
        d = 1e-5

        def rot(a):
            full = law["law"] in ("l1", "vector_field", "gvf")
            if full:  # the position and the world-fixed part of the velocity turn; the airspeed (1, 0) does not
                c, s = math.cos(a), math.sin(a)
                return _law(kind, p, z1, z2, z3, c * xt + s * yt, -s * xt + c * yt, 1.0 + c * wa + s * wl,
                            -s * wa + c * wl)[0]
            c, s = math.cos(a), math.sin(a)
            return _law(kind, p, z1, c * z2 + s * z3, -s * z2 + c * z3, xt, yt, va, vl)[0]

        ref = abs(rot(d) - rot(-d)) / (2 * d)
        agree += lam == pytest.approx(ref, rel=1e-3, abs=1e-4)
    assert agree >= 90


@pytest.mark.parametrize("law", [{"law": "time_optimal", "delta": 0.0}, {"law": "time_optimal", "delta": 0.01},
                                 {"law": "sliding_mode"}, {"law": "tangent"}, {"law": "vector_field"}])
def test_a_jump_of_the_command_is_not_read_as_stiffness(law):
    """Across a switch of the command (the exact time-optimal synthesis' singular arc, the bang-bang sliding
    surface, the tangent law's jump at r_s, the vector field's wrapped heading error) a difference
    quotient reads |jump| / 1e-6 ~ 1e6; the laws' stated stiffness stays at the slope of the piece the
    state is on: 0 for the piecewise-constant laws, ≤ |x~|/δ and 2|x~|/(δ |(x~, y~ ∓ 1)|) for the
    time-optimal boundary layers, and equal to |x~|/δ inside the layer across the singular arc."""
    sc = HALE.replace(guidance=law, **{"guidance.radius": 300.0} if law["law"] != "time_optimal" else {})
    norm = sc.normalisation()
    kind, p = sc.guidance.pack(norm, sc.vehicle.max_turn_rate / norm.rate)
    rng = np.random.default_rng(5)
    pts = np.concatenate([rng.uniform([-10, -3], [3, 3], (4000, 2)),  # and points on the curves themselves
                          np.stack([rng.uniform(-10, -2, 400), rng.uniform(-0.02, 0.02, 400)], 1),
                          np.stack([rng.uniform(-10, -2, 400), rng.uniform(-1e-7, 1e-7, 400)], 1)])
    jumps, lam_max, layer = 0, 0.0, 0
    for xt, yt in pts:
        z1 = xt * xt + yt * yt
        u, lam = _law(kind, p, z1, xt, yt, xt, yt, 1.0 + 0.1 * yt, 0.1 * xt)
        lam_max = max(lam_max, lam)
        if law["law"] == "time_optimal" and law["delta"] > 0:
            d = law["delta"]
            h = min(math.hypot(xt, yt - 1.0), math.hypot(xt, yt + 1.0))
            assert lam <= max(abs(xt) / d, 2 * abs(xt) / (d * h)) * (1 + 1e-3) + 1e-6, (xt, yt, lam)
            if xt < -math.sqrt(3) - 1e-3 and abs(yt) < 0.99 * d:
                assert lam == pytest.approx(abs(xt) / d, rel=1e-4)
                layer += 1
        # a switch within 1e-6 of the state on one side: the one-sided quotient there is ~|jump|/1e-6
        e = 1e-6
        c, s_ = math.cos(e), math.sin(e)
        up = _law(kind, p, z1, c * xt + s_ * yt, -s_ * xt + c * yt, xt, yt, 1.0, 0.0)[0]
        um = _law(kind, p, z1, c * xt - s_ * yt, s_ * xt + c * yt, xt, yt, 1.0, 0.0)[0]
        jumps += max(abs(up - u), abs(u - um)) > 1e-3
    if law["law"] == "time_optimal" and law["delta"] == 0.0 or law == {"law": "sliding_mode"}:
        assert lam_max == 0.0
    if law == {"law": "time_optimal", "delta": 0.0}:
        assert jumps > 100  # the points within 1e-7 of the singular arc were next to its switch
    if law["law"] == "time_optimal" and law["delta"] > 0:
        assert layer > 50
    assert lam_max < 1e4, lam_max  # never |jump| / 1e-6


# --- the α = 0.1 case of the issue -----------------------------------------------------------------

def _issue_case(**run):
    """α = 0.1, start (-9, -7) loiter radii, heading 150°, 300 R/v, every step recorded."""
    R, T = NORM.length, NORM.time
    return HALE.replace(**{"observer.alpha": 0.1, "initial.position": [-9 * R, -7 * R], "initial.heading": 150.0,
                           "run.horizon": 300 * T, "run.stride": 1, **{f"run.{k}": v for k, v in run.items()}})


def _error(ds):
    """``|e|`` and ``e1`` along the recording (normalised)."""
    e = ds["zhat"].values - ds["z"].values
    return np.linalg.norm(e, axis=-1), e[..., 0]


def test_the_issue_case_is_flagged_at_the_default_step_without_rerun(monkeypatch):
    """At run.dt = 0.05 s (0.0102 R/v) the estimate overshoots past 17 R of |ẑ3|, 16·17·dt > 2.62:
    flagged, and indeed the paper's error norm grows there (it never does in the ODE)."""
    monkeypatch.setattr(simulate_mod, "MAX_HALVINGS", 0)
    ds = loiter.simulate(_issue_case())
    assert loiter.results.status_names(ds) == ["step_unstable"]
    assert float(ds.max_stiffness_dt[0]) > engine.STEP_LIMIT
    assert float(ds.dt_used[0]) == pytest.approx(HALE.run.dt, rel=1e-12)
    assert np.abs(ds["zhat"].values[0, :, 2]).max() > 17.0
    en, _ = _error(ds)
    assert en[0, -1] / en[0, 0] > 1.05  # measured 1.09


def test_the_issue_case_is_rerun_at_half_the_step_and_keeps_the_observer_property(caplog):
    """With the automatic re-run: dt/2 used, the error norm never grows (beyond round-off) and the
    energy identity |e(T)|² - |e(0)|² = -2α ∫ e1² dt holds to integration accuracy."""
    with caplog.at_level(logging.WARNING, logger="loiter"):
        ds = loiter.simulate(_issue_case())
    assert "1 of 1 runs left RK4's stability region" in caplog.text and "dt / 2" in caplog.text
    assert loiter.results.status_names(ds) != ["step_unstable"]
    assert float(ds.dt_used[0]) == pytest.approx(HALE.run.dt / 2, rel=1e-12)
    assert float(ds.max_stiffness_dt[0]) <= engine.STEP_LIMIT
    assert np.abs(ds["zhat"].values[0, :, 2]).max() == pytest.approx(23.6, abs=0.05)  # the overshoot
    en, e1 = _error(ds)
    _assert_error_never_grows(en[0])
    _assert_energy_identity(en[0], e1[0], 0.1, ds["time_norm"].values)
    # the same numbers as asking for the half step from the start (bitwise)
    half = loiter.simulate(_issue_case(dt=HALE.run.dt / 2, stride=2))
    for v in ("x", "y", "zhat", "status", "settle_time", "t_end"):
        np.testing.assert_array_equal(ds[v].values, half[v].values)


def _assert_error_never_grows(en):
    """``|e|`` along the recording is non-increasing up to round-off of its size."""
    growth = en[1:] - np.minimum.accumulate(en)[:-1]
    assert growth.max() <= 1e-12 * en[0] + 1e-13, growth.max()


def _assert_energy_identity(en, e1, alpha, t):
    """``|e(T)|² - |e(0)|² = -2α ∫ e1² dt`` (trapezoid on the recording): to 1e-4 of the change."""
    lhs = en[-1] ** 2 - en[0] ** 2
    rhs = -2.0 * alpha * np.trapezoid(e1**2, t)
    assert lhs == pytest.approx(rhs, rel=1e-4), (lhs, rhs)


# --- the re-run mechanism -----------------------------------------------------------------------------

def test_batch_reruns_only_the_flagged_runs_and_leaves_the_others_bitwise():
    R = 1.0
    sc = HALE.replace(**{"observer.alpha": 0.1, "run.horizon": 300 * NORM.time})
    xt0, yt0 = np.array([-9.0, 3.0, -4.0, 6.0]), np.array([-7.0, 2.0, 5.0, -6.0])
    heads = np.radians([150.0, 0.0, 0.0, 0.0])
    # the batch's starts are at heading 0: rotate the issue case into its frame (same reduced state)
    c, s = np.cos(heads), np.sin(heads)
    bx, by = c * xt0 + s * yt0, -s * xt0 + c * yt0
    b = Batch(sc, bx * R, by * R)
    met, status = b.run(early_stop=False)
    j = engine.MET_FIELDS.index("dt_used")
    dt_n = HALE.run.dt / NORM.time
    assert met[0, j] == dt_n / 2 and np.all(met[1:, j] == dt_n)
    assert status[0] != engine.STEP_UNSTABLE
    alone, st_alone = Batch(sc, bx[1:] * R, by[1:] * R).run(early_stop=False)
    np.testing.assert_array_equal(met[1:], alone)
    np.testing.assert_array_equal(status[1:], st_alone)


def test_a_run_still_unstable_at_the_limit_keeps_the_flag(monkeypatch, caplog):
    monkeypatch.setattr(simulate_mod, "MAX_HALVINGS", 1)
    sc = _issue_case(dt=0.2, stride=1)  # 0.041 R/v: dt/2 is still too large
    with caplog.at_level(logging.WARNING, logger="loiter"):
        ds = loiter.simulate(sc)
    assert loiter.results.status_names(ds) == ["step_unstable"]
    assert float(ds.dt_used[0]) == pytest.approx(0.1)
    assert "1 still step_unstable at dt / 2" in caplog.text
    assert ds["status"].attrs["flag_meanings"].split()[engine.STEP_UNSTABLE] == "step_unstable"


def test_the_reference_path_has_no_step_check():
    sc = _issue_case(dt=0.5, stride=1, horizon=30 * NORM.time)
    ds = loiter.simulate(sc, integrator="reference")
    assert loiter.results.status_names(ds) != ["step_unstable"]
    assert np.isnan(ds.dt_used.values).all() and np.isnan(ds.max_stiffness_dt.values).all()


def test_the_static_check_still_refuses_a_step_unusable_from_the_start():
    with pytest.raises(loiter.ConfigError, match="run.dt .* too large for the luenberger observer"):
        HALE.replace(**{"observer.alpha": 300.0})


def _steep(z1, z2, z3):  # a custom law with a steep ramp: slope 400 across -1/200 < x~ < 0
    return 1.0 if z2 >= 0 else max(-1.0, 1.0 + 400.0 * z2)


def test_a_custom_laws_stiffness_is_measured_along_the_rotation_and_rerun():
    """A user's law states no stiffness: the engine differentiates it along the rotation (here
    400 |ẑ3| on the ramp), flags the run and re-runs it with a smaller step."""
    sc = _issue_case(horizon=60 * NORM.time, stride=10)
    sc = sc.replace(**{"observer.alpha": 30.0})
    ds = loiter.simulate(sc, guidance=loiter.CustomLaw(_steep))
    dt = HALE.run.dt
    assert float(ds.dt_used[0]) < dt / 2 * (1 + 1e-12)
    assert float(ds.max_stiffness_dt[0]) <= engine.STEP_LIMIT
    assert loiter.results.status_names(ds) != ["step_unstable"]
    gentle = loiter.simulate(sc, guidance=loiter.CustomLaw(lambda z1, z2, z3: 1.0 if z2 >= 0 else max(-1.0, 1.0 + 4.0 * z2)))
    assert float(gentle.dt_used[0]) == pytest.approx(dt, rel=1e-12)
    assert 0.0 < float(gentle.max_stiffness_dt[0]) < engine.STEP_LIMIT
