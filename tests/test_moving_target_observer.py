"""The moving-target observers (loiter.observers.moving_target): their compiled rates against an
independent NumPy computation on the lifts of tests/test_moving_target_theory.py, the information
floor, convergence along a true flight (body frame from the turn rate alone, world frame from the
heading), the continuous–discrete update and its gate, and the velocity's observability measure.
Normalised units (airspeed 1, lengths in loiter radii, time in R/v)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from loiter.errors import ConfigError
from loiter.observers import _moving_target_gen as gen
from loiter.observers import moving_target as mt
from loiter.observers._moving_target_gen import s_index
from test_moving_target_theory import A0_, D0, TH0, TIGHT, W0, body, heading, lift7, lift11, to_body, world7, world11

MODELS = [(mt.MT_CV_BODY, 7, "body"), (mt.MT_CV_WORLD, 7, "world"), (mt.MT_CA_BODY, 11, "body"),
          (mt.MT_CA_WORLD, 11, "world")]


def pack_state(z, S):
    n = len(z)
    e = np.zeros(mt.n_total(n))
    e[:n] = z
    for i in range(n):
        for j in range(i, n):
            e[s_index(n, i, j)] = S[i, j]
    return e


def unpack_S(e, n):
    S = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            S[i, j] = e[s_index(n, i, j)]
    return S


def reference_A(n, frame, u, theta):
    """The lift's matrices from the theory tests (written independently of the generator's table)."""
    if frame == "world":
        return (world7 if n == 7 else world11)(theta)
    A0, B, b0 = body(n)
    return A0 + u * B, b0


def params(theta=0.7, c=0.03, continuous=True, gate=0.0):
    p = np.zeros(16)
    p[mt.P_THETA], p[mt.P_FLOOR_RATE], p[mt.P_CONTINUOUS], p[mt.P_GATE] = theta, c, float(continuous), gate
    return p


def rates(kind, p, e, s, u, theta):
    f = mt.rates_cv if kind in (mt.MT_CV_BODY, mt.MT_CV_WORLD) else mt.rates_ca
    return np.array(f(kind, p, e, s, u, math.cos(theta), math.sin(theta)))


def update(kind, p, e, s, wgt):
    f = mt.update_cv if kind in (mt.MT_CV_BODY, mt.MT_CV_WORLD) else mt.update_ca
    return np.array(f(kind, p, e, s, wgt))


def test_committed_kernels_are_the_generators_output():
    assert gen.TARGET.read_text(encoding="utf-8") == gen.generate()


@pytest.mark.parametrize("kind, n, frame", MODELS)
def test_rates_against_an_independent_numpy_computation(kind, n, frame):
    """``ẑ' = A ẑ + b - g S⁻¹Cᵀ(ẑ1 - s)`` and ``S' = -θS - AᵀS - SA + g CᵀC + cI`` at random states,
    inputs and headings, for both forms (g = 1, 0), with the lift matrices of the theory tests."""
    rng = np.random.default_rng(n + len(frame))
    for _ in range(20):
        z = rng.normal(0, 2, n)
        M = rng.normal(size=(n, n))
        S = M @ M.T + 0.1 * np.eye(n)
        u, theta, s = rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi), rng.uniform(0, 30)
        for g in (1.0, 0.0):
            p = params(continuous=g > 0.5)
            e = pack_state(z, S)
            e[-1] = 3.0  # the reject count is carried, not integrated
            r = rates(kind, p, e, s, u, theta)
            A, b = reference_A(n, frame, u, theta)
            C = np.eye(n)[0]
            zdot = A @ z + b - g * np.linalg.solve(S, C) * (z[0] - s)
            Sdot = -0.7 * S - A.T @ S - S @ A + g * np.outer(C, C) + 0.03 * np.eye(n)
            scale = 1.0 + np.abs(S).max() * (1.0 + np.abs(A).max())
            np.testing.assert_allclose(r[:n], zdot, rtol=1e-9, atol=1e-10 * (1 + np.abs(zdot).max()))
            np.testing.assert_allclose(r[n:-1], unpack_S(np.r_[np.zeros(n), r[n:]], n)[np.triu_indices(n)],
                                       atol=0)
            np.testing.assert_allclose(unpack_S(np.r_[np.zeros(n), r[n:]], n), Sdot, atol=1e-12 * scale)
            assert r[-1] == 0.0
    # the generator's own table and the theory tests' matrices are the same lifts
    for u, theta in ((0.3, 1.1), (-1.7, -2.0)):
        A_gen, b_gen = mt.lift_matrices(mt.MODEL_OF_KIND[kind], u=u, theta=theta)
        A_ref, b_ref = reference_A(n, frame, u, theta)
        np.testing.assert_array_equal(A_gen, A_ref)
        np.testing.assert_array_equal(b_gen, b_ref)


@pytest.mark.parametrize("kind, n, frame", MODELS)
def test_sample_update_is_the_information_form_and_the_gate_rejects_outliers(kind, n, frame):
    rng = np.random.default_rng(7 * n)
    z = rng.normal(0, 2, n)
    z[0] = 9.0
    M = rng.normal(size=(n, n))
    S = M @ M.T + np.eye(n)
    e = pack_state(z, S)
    wgt, s = 0.02, 10.0
    out = update(kind, params(continuous=False), e, s, wgt)
    S1 = S.copy()
    S1[0, 0] += wgt
    np.testing.assert_allclose(out[:n], z - wgt * np.linalg.solve(S1, np.eye(n)[0]) * (z[0] - s), rtol=1e-12)
    np.testing.assert_allclose(unpack_S(out, n), S1, rtol=1e-15)
    assert out[-1] == 0.0
    # the continuous form is not updated at samples
    np.testing.assert_array_equal(update(kind, params(continuous=True), e, s, wgt), e)
    # the gate: a residual of |√10 - 3| = 0.162 passes a gate of 0.2 and fails one of 0.1, whose
    # threshold doubles with every consecutive rejection until the sample is accepted
    assert update(kind, params(continuous=False, gate=0.2), e, s, wgt)[-1] == 0.0
    rejected = update(kind, params(continuous=False, gate=0.1), e, s, wgt)
    np.testing.assert_array_equal(rejected[:-1], e[:-1])
    assert rejected[-1] == 1.0
    again = update(kind, params(continuous=False, gate=0.1), rejected, s, wgt)  # threshold 0.2: accepted
    assert again[-1] == 0.0
    np.testing.assert_allclose(again[:-1], out[:-1], rtol=1e-15)


@pytest.mark.parametrize("kind, n, frame", MODELS)
def test_velocity_information_is_the_marginal_information_on_w(kind, n, frame):
    rng = np.random.default_rng(3 * n)
    M = rng.normal(size=(n, n))
    S = M @ M.T + 0.5 * np.eye(n)
    e = pack_state(np.zeros(n), S)
    P = np.linalg.inv(S)
    info = np.linalg.eigvalsh(np.linalg.inv(P[3:5, 3:5])).min()
    assert mt.velocity_information(kind, e) == pytest.approx(info, rel=1e-10)
    # and it is the Schur complement of the other states' block
    o = [i for i in range(n) if i not in (3, 4)]
    schur = S[3:5, 3:5] - S[3:5][:, o] @ np.linalg.solve(S[np.ix_(o, o)], S[o][:, 3:5])
    assert mt.velocity_information(kind, e) == pytest.approx(np.linalg.eigvalsh(schur).min(), rel=1e-9)


def u_turning(t):
    """A turn-rate history that keeps turning, both gently and hard (the loiter excites the
    estimator; a straight approach does not, docs/theory.md §9.2)."""
    return 1.0 + 0.6 * math.sin(0.37 * t)


def integrate_observer(obs, x0, e0, T=40.0, n=401):
    """The observer's ODE integrated together with the true flight from ``x0 = (d, θ, w, a)`` (so that
    the measurement is the exact ρ²): the body form is given the turn rate, the world form the
    heading. Returns ``ts, X, E``."""
    kind, p = obs.pack(_unit_norm(), standalone=True)
    f = mt.rates_cv if obs.n_lift == 7 else mt.rates_ca

    def rhs(t, y):
        x, e = y[:7], y[7:]
        u = u_turning(t)
        dx = np.concatenate([heading(x[2]) - x[3:5], [u], x[5:7], [0.0, 0.0]])
        de = f(kind, p, e, x[0] ** 2 + x[1] ** 2, u, math.cos(x[2]), math.sin(x[2]))
        return np.concatenate([dx, de])

    ts = np.linspace(0.0, T, n)
    sol = solve_ivp(rhs, (0.0, T), np.concatenate([x0, e0]), t_eval=ts, **TIGHT)
    assert sol.success
    return ts, sol.y[:7], sol.y[7:]


class _unit_norm:
    length = 1.0
    speed = 1.0
    time = 1.0


def truth_lift(ts, X, n, frame):
    out = []
    for k in range(len(ts)):
        d, w, a = X[0:2, k], X[3:5, k], X[5:7, k]
        z = lift7(d, w) if n == 7 else lift11(d, w, a)
        out.append(to_body(z, X[2, k]) if frame == "body" else z)
    return np.array(out).T


@pytest.mark.parametrize("kind, n, frame", MODELS)
def test_observer_converges_along_a_turning_flight(kind, n, frame):
    """From ``ẑ = (ρ²(0), 0, …)`` (target velocity and acceleration unknown, 0) the observer's
    estimate of the whole lift converges (to 1e-4 in 80 R/v, with the default θ = 0.5 and floor) along a
    flight that keeps turning: the body form driven by the turn rate alone, the world form by the
    heading; the 11-state form with the target accelerating."""
    a0 = np.zeros(2) if n == 7 else A0_
    obs = mt.MovingTargetObserver(target_model="constant_velocity" if n == 7 else "constant_acceleration",
                                  frame=frame)
    e0 = obs.initial_state(np.array([D0 @ D0, 0.0, 0.0]))
    ts, X, E = integrate_observer(obs, np.concatenate([D0, [TH0], W0, a0]), e0, T=80.0, n=9)
    Z = truth_lift(ts, X, n, frame)
    err0 = np.abs(E[:n, 0] - Z[:, 0]).max()
    err = np.abs(E[:n, -1] - Z[:, -1])
    assert err0 > 1.0
    assert err.max() < 1e-4, err
    # the velocity estimate in particular
    assert np.hypot(*(E[3:5, -1] - Z[3:5, -1])) < 1e-5


def test_body_and_world_forms_estimate_the_same_velocity():
    """The body form's velocity, rotated to world axes with the true heading, is the world form's."""
    est = {}
    for frame in ("body", "world"):
        obs = mt.MovingTargetObserver(frame=frame)
        ts, X, E = integrate_observer(obs, np.concatenate([D0, [TH0], W0, [0.0, 0.0]]),
                                      obs.initial_state(np.array([D0 @ D0, 0.0, 0.0])), T=80.0, n=9)
        kind = obs.code
        est[frame] = np.array(mt.estimate(kind, E[:, -1], math.cos(X[2, -1]), math.sin(X[2, -1])))
    np.testing.assert_allclose(est["body"], est["world"], atol=1e-5)
    np.testing.assert_allclose(est["body"][3:5], to_body(lift7(X[0:2, -1], W0), X[2, -1])[3:5], atol=1e-5)


def test_floor_bounds_the_information_for_every_input():
    """``λmin(S) ≥ min(s0, f)`` along straight flight (where ``w`` is unobservable) and then turning
    flight, for both lifts; without the floor ``λmin`` collapses in straight flight. (``S'`` does not
    depend on the estimate or the measurement; RK4 at a step of 0.01 on the compiled rates.)"""
    for model in ("constant_velocity", "constant_acceleration"):
        for floor in (1e-3, 0.0):
            obs = mt.MovingTargetObserver(target_model=model, theta=1.0, s0=1.0, floor=floor)
            kind, p = obs.pack(_unit_norm(), standalone=True)
            n = obs.n_lift
            f = mt.rates_cv if n == 7 else mt.rates_ca

            def rhs(t, e):
                u = 0.0 if t < 20.0 else 1.2 * math.sin(t)
                return np.array(f(kind, p, e, 0.0, u, 1.0, 0.0))

            e = obs.initial_state(np.array([1.0, 0.0, 0.0]))
            h = 0.01
            lmin = []
            for k in range(3000):
                t = k * h
                k1 = rhs(t, e)
                k2 = rhs(t + h / 2, e + h / 2 * k1)
                k3 = rhs(t + h / 2, e + h / 2 * k2)
                k4 = rhs(t + h, e + h * k3)
                e = e + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                if k % 50 == 49:
                    lmin.append((t + h, np.linalg.eigvalsh(unpack_S(e, n)).min()))
            ts, lm = np.array(lmin).T
            if floor > 0:
                assert lm.min() >= floor * (1 - 1e-6)
            else:
                assert lm[ts <= 20.0].min() < 1e-6


def test_velocity_information_collapses_in_straight_flight_and_recovers_in_turns():
    """The observability measure along: a loiter (u = 1), then straight flight, then the loiter again."""
    obs = mt.MovingTargetObserver(theta=0.5, floor=1e-3)
    kind, p = obs.pack(_unit_norm(), standalone=True)

    def u_of(t):
        return 0.0 if 20.0 <= t < 40.0 else 1.0

    def rhs(t, e):
        return np.array(mt.rates_cv(kind, p, e, 0.0, u_of(t), 1.0, 0.0))

    ts = np.linspace(0, 60.0, 601)
    sol = solve_ivp(rhs, (0, 60.0), obs.initial_state(np.array([1.0, 0.0, 0.0])), t_eval=ts, method="DOP853",
                    rtol=1e-10, atol=1e-14, max_step=0.05)
    info = np.array([mt.velocity_information(kind, sol.y[:, k]) for k in range(len(ts))])
    on_loiter = info[np.searchsorted(ts, 19.9)]
    straight = info[np.searchsorted(ts, 39.9)]
    again = info[-1]
    assert straight < 0.05 * on_loiter
    assert again > 0.5 * on_loiter
    assert straight >= obs.floor * (1 - 1e-6)


def test_the_constant_acceleration_model_has_the_minimal_11_states():
    obs = mt.MovingTargetObserver(target_model="constant_acceleration")
    assert obs.n_lift == 11 and obs.size == 11 + 66 + 1
    assert mt.MovingTargetObserver().size == 7 + 28 + 1
    assert mt.n_states(mt.MT_CA_BODY) == obs.size and mt.n_states(mt.MT_CV_WORLD) == 36


@pytest.mark.parametrize("field, value", [("target_model", "constant_snap"), ("frame", "sky"),
                                          ("theta", 0.0), ("floor", -1.0), ("gate", "-1 m"),
                                          ("form", "discrete")])
def test_bad_parameters_are_refused_naming_the_field(field, value):
    from loiter._config import build

    with pytest.raises(ConfigError, match=field):
        build(mt.MovingTargetObserver, {field: value}, "observer.")


@pytest.mark.parametrize("kind, n, frame", MODELS)
def test_local_stiffness_bounds_the_spectral_radius_of_the_observers_jacobian(kind, n, frame):
    """The engine's step check reads :func:`moving_target.local_stiffness`: at random states (gains up
    to ~1e3, as the floor allows in directions the range does not see) it bounds ``|λ|`` of
    ``A - K C`` and of the linear equation for ``S``."""
    rng = np.random.default_rng(11 * n)
    p = params(theta=0.5)
    for _ in range(50):
        M = rng.normal(size=(n, n)) * rng.uniform(0.001, 3.0, n)
        S = M @ M.T + 1e-3 * np.eye(n)
        e = pack_state(rng.normal(size=n), S)
        u, theta = rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi)
        A, _ = reference_A(n, frame, u, theta)
        k = np.linalg.solve(S, np.eye(n)[0])
        rho_est = np.abs(np.linalg.eigvals(A - np.outer(k, np.eye(n)[0]))).max()
        ev = np.linalg.eigvals(A)
        rho_S = np.abs(-0.5 - ev[:, None] - ev[None, :]).max()
        bound = mt.local_stiffness(kind, p, e, u, math.cos(theta), math.sin(theta))
        assert rho_est <= bound * (1 + 1e-12) and rho_S <= bound * (1 + 1e-12)


def test_the_floor_constant_and_its_price_for_the_11_state_lift():
    """docs/theory.md §9.5: ``μ = λmax((A0 + A0ᵀ)/2)`` is 1.62 (7 states) and 1.86 (11 states); where
    ``S`` sits at the floor, ``V' ≤ 2μV`` is all that is left, and with θ = 1 and the default floor
    the 11-state error grows without bound along the same turning flight on which θ = 0.5 converges."""
    assert mt.symmetric_bound("cv_body") == pytest.approx(1.62, abs=0.005)
    assert mt.symmetric_bound("ca_body") == pytest.approx(1.86, abs=0.005)
    assert mt.symmetric_bound("cv_world") == mt.symmetric_bound("cv_body")
    obs = mt.MovingTargetObserver(target_model="constant_acceleration", theta=1.0, floor=1e-3)
    ts, X, E = integrate_observer(obs, np.concatenate([D0, [TH0], W0, A0_]),
                                  obs.initial_state(np.array([D0 @ D0, 0.0, 0.0])), T=80.0, n=9)
    Z = truth_lift(ts, X, 11, "body")
    err = np.abs(E[:11] - Z).max(axis=0)
    assert err[-1] > 100.0 * err[0]
