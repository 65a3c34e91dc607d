"""The EKF's covariance step (docs/theory.md, "The EKF's covariance step in the engine"): the engine
advances ``P`` by a Strang splitting of the Riccati equation whose two parts are exact, so ``P``
stays symmetric positive definite whatever the input does within a step; and the guidance
sample-and-hold of a law that states a rate (``time_optimal.rate``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import loiter
from loiter.observers import ekf
from loiter.observers.ekf import EKFObserver

NORM = loiter.Scenario().normalisation()


def _sym(x6):
    X = np.zeros((3, 3))
    X[np.triu_indices(3)] = x6
    return X + np.triu(X, 1).T


def _params(**kw):
    return EKFObserver(**kw).pack(NORM)[1]


def _riccati_exact(p, P, u, h):
    ri, q = p[0], p[1]
    A = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, u], [0.0, -u, 0.0]])

    def f(t, v):
        M = v.reshape(3, 3)
        return (A @ M + M @ A.T + np.diag([0.0, q, q]) - np.outer(M[:, 0], M[0, :]) * ri).ravel()

    return solve_ivp(f, (0.0, h), P.ravel(), method="DOP853", rtol=1e-12, atol=1e-15).y[:, -1].reshape(3, 3)


def _step_P(p, P, u, h):
    """covariance_step on ``P`` (the state holds ``X = D⁻¹ P D⁻¹``, ``D = diag(σ_n, 1, 1)``)."""
    d = np.array([p[2], 1.0, 1.0])
    X = P / np.outer(d, d)
    return _sym(ekf.covariance_step(p, *X[np.triu_indices(3)], u, h)) * np.outer(d, d)


def test_the_linear_part_is_the_exact_flow():
    """``_lyapunov`` is ``F P Fᵀ + ∫ e^{As} Q e^{Aᵀs} ds`` (Van Loan's block exponential), for turn
    rates from 0 (the series branch) to 2.5."""
    rng = np.random.default_rng(0)
    q = 0.3
    for u in (0.0, 1e-9, 0.03, 1.0, -2.5):
        M = rng.normal(size=(3, 3))
        P = M @ M.T + 0.1 * np.eye(3)
        for h in (1e-3, 1e-2, 0.1, 1.0):
            A = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, u], [0.0, -u, 0.0]])
            E = expm(np.block([[A, np.diag([0.0, q, q])], [np.zeros((3, 3)), -A.T]]) * h)
            F = E[:3, :3]
            ref = F @ P @ F.T + E[:3, 3:] @ F.T
            got = _sym(ekf._lyapunov(*P[np.triu_indices(3)], u, q, h))
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def test_the_step_is_the_riccati_flow_to_second_order():
    """Against the Riccati equation solved to 1e-12 with the input held: the local error falls 8-fold
    per halving of the step (third order locally, second order globally)."""
    rng = np.random.default_rng(1)
    p = _params()
    for u in (0.0, 0.7, -1.0):
        M = rng.normal(size=(3, 3))
        P = M @ M.T + 0.1 * np.eye(3)
        errs = []
        for h in (4e-3, 2e-3, 1e-3):
            ref = _riccati_exact(p, P, u, h)
            errs.append(np.abs(_step_P(p, P, u, h) - ref).max() / np.abs(ref).max())
        ratios = np.array(errs[:-1]) / np.array(errs[1:])
        assert np.all((ratios > 8 / 1.3) & (ratios < 8 * 1.3)), (u, errs)


@pytest.mark.parametrize("measurement_std", [1000.0, 50.0, 1.0])
def test_positive_definite_whatever_the_input_does(measurement_std):
    """10 000 steps whose held turn rate jumps at random between -1, 0 and +1 (a switching law on its
    curve) and whose length is drawn over four decades, from the compare suite's prior and from a
    nearly singular one: ``P`` stays symmetric and positive definite (Cholesky succeeds) at every
    step, also where the measurement is a thousand times stiffer than the engine's step resolves
    (1 m²: ``R_n`` ~ 1e-12). RK4 on the same Riccati equation, from the same start, with the same
    inputs and steps, leaves the cone (shown for the default noise)."""
    rng = np.random.default_rng(3)
    p = _params(measurement_std=measurement_std)
    for P0 in (_sym(EKFObserver().initial_state(np.array([100.0, 0.0, 0.0]))[3:]) * np.outer([p[2], 1, 1],
                                                                                              [p[2], 1, 1]),
               np.diag([1e-12, 1e4, 1e-8])):
        P = P0.copy()
        for k in range(10_000):
            u = rng.choice([-1.0, 0.0, 1.0])
            h = 10.0 ** rng.uniform(-4.0, 0.0)
            P = _step_P(p, P, u, h)
            assert np.all(np.isfinite(P)), k
            np.linalg.cholesky(P / np.sqrt(np.outer(np.diag(P), np.diag(P))))  # raises if not positive definite
    # RK4 of the same equation (what the engine did before): not positive definite
    if measurement_std == 1000.0:
        ri, q = p[0], p[1]
        rng = np.random.default_rng(3)

        def f(M, u):
            A = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, u], [0.0, -u, 0.0]])
            return A @ M + M @ A.T + np.diag([0.0, q, q]) - np.outer(M[:, 0], M[0, :]) * ri

        P = np.diag([1e-12, 1e4, 1e-8])
        lost = False
        for k in range(2_000):
            u = [rng.choice([-1.0, 0.0, 1.0]) for _ in range(4)]
            h = 10.0 ** rng.uniform(-4.0, 0.0)
            k1 = f(P, u[0])
            k2 = f(P + 0.5 * h * k1, u[1])
            k3 = f(P + 0.5 * h * k2, u[2])
            k4 = f(P + h * k3, u[3])
            P = P + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.all(np.isfinite(P)) or np.linalg.eigvalsh(P)[0] < 0:
                lost = True
                break
        assert lost


# --- the guidance sample-and-hold ------------------------------------------------------------------

def test_a_sampled_law_holds_its_command_over_the_sample_period_at_every_step():
    """``time_optimal.rate = 20`` at the HALE step 0.05 s (one step per sample) and at 0.025 s (two),
    every step recorded: at 0.025 s the command is constant over each 0.05 s period, and it is the
    command of the 0.05 s run at every sample instant — the two steps fly the same sampled system
    (over the first 5 R/v: the law switches, and chatters at the sample rate on the curves where
    the exact law slides)."""
    def run(dt):
        sc = loiter.Scenario().replace(guidance={"law": "time_optimal", "rate": 20.0},
                                       observer={"kind": "state_feedback"},
                                       **{"run.dt": dt, "run.horizon": 5.0 * NORM.time, "run.stride": 1})
        return loiter.simulate(sc)["u"].values[0]

    ua, ub = run(0.05), run(0.025)
    assert ub.size == 2 * ua.size - 1
    np.testing.assert_array_equal(ub[1::2], ub[0:-1:2])  # held between the sample instants
    assert len(np.unique(ua)) > 1  # the law switches
    np.testing.assert_array_equal(ua[:-1], ub[0:-1:2])  # the same command at every sample instant


def test_a_guidance_rate_the_step_does_not_divide_is_refused():
    with pytest.raises(ValueError, match=r"guidance\.rate: the guidance sample period \(0\.0333333 s\) must be a "
                                         r"whole multiple of run\.dt"):
        loiter.Scenario().replace(guidance={"law": "time_optimal", "rate": 30.0})
    assert loiter.Scenario().replace(guidance={"law": "time_optimal", "rate": 10.0}).guidance.sample_period == 0.1
