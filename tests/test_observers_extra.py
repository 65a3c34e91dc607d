"""Observers beyond the paper: the Kalman-like observer with its information floor, the
continuous-time EKF, and a gain schedule for the paper's observer (docs/theory.md §3, §7).

Closed-loop runs use the default (HALE) scenario with the law of [3] and the paper's starts: a
5 x 5 grid over [-10, 10]² loiter radii without the centre, heading 0 (then the world position
relative to the target at the origin is ``(x~, y~)``). Numbers quoted in comments were measured
with RK4 at the default ``dt = 0.05 s`` (``dt_n = 0.0102``); the observer error's floor from the
integration is ~2e-9.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_lyapunov

from loiter import ConfigError, Scenario, simulate
from loiter import observers
from loiter.guidance import SmoothLaw, smooth
from loiter.observers import ekf, kalman_like
from loiter.observers.ekf import EKFObserver
from loiter.observers.kalman_like import KalmanLikeObserver

HALE = Scenario()
R = HALE.loiter_radius
NORM = HALE.normalisation()
GRID = [(x, y) for x in np.linspace(-10, 10, 5) for y in np.linspace(-10, 10, 5) if (x, y) != (0, 0)]
STARTS_M = [[x * R, y * R] for x, y in GRID]


def batch(observer: dict, horizon: float = 300.0, **over):
    """The 24 paper starts in one simulate() call."""
    sc = HALE.replace(observer=observer, **{"initial.position": STARTS_M, "initial.heading": 0.0,
                                            "run.horizon": horizon}, **over)
    return simulate(sc)


def time_below(ds, level: float) -> np.ndarray:
    """Per run, the first normalised time at which ``|ẑ - z| < level`` (inf if never)."""
    tn = ds.time_norm.values
    e = ds.err_norm.values
    return np.array([tn[np.argmax(row < level)] if np.any(row < level) else np.inf for row in e])


def sym(v) -> np.ndarray:
    a11, a12, a13, a22, a23, a33 = v
    return np.array([[a11, a12, a13], [a12, a22, a23], [a13, a23, a33]])


def a_matrix(u: float) -> np.ndarray:
    return np.array([[0.0, 2.0, 0.0], [0.0, 0.0, u], [0.0, -u, 0.0]])


def closed_loop_rhs(obs_cfg, law=SmoothLaw()):
    """Exact embedded plant ``z' = A(u) z + b`` + observer + the law of [3] on ``ẑ2`` (CCW), as one
    right-hand side of ``(z, observer state)``; normalised units (the HALE normalisation)."""
    ek, ep = obs_cfg.pack(NORM)
    _, lp = law.pack(NORM, 1.0)
    ne = obs_cfg.n_states

    def rhs(t, y):
        z, e = y[:3], y[3:]
        u = smooth.control(lp, e[1])
        out = np.empty(3 + ne)
        out[0], out[1], out[2] = 2.0 * z[1], u * z[2] + 1.0, -u * z[1]
        de = np.empty(ne)
        observers.derivative(ek, ep, e, z[0], u, t, de)
        out[3:] = de
        return out

    return rhs, ep


def start_state(obs_cfg, xt: float, yt: float) -> np.ndarray:
    z0 = np.array([xt * xt + yt * yt, xt, yt])
    return np.concatenate([z0, obs_cfg.initial_state(np.array([z0[0], 0.0, 0.0]))])


def rk4(rhs, y0, t_end: float, dt: float) -> np.ndarray:
    n = int(round(t_end / dt))
    out = np.empty((n + 1, len(y0)))
    y = np.array(y0, float)
    out[0] = y
    for k in range(n):
        t = k * dt
        k1 = rhs(t, y)
        k2 = rhs(t + dt / 2, y + dt / 2 * k1)
        k3 = rhs(t + dt / 2, y + dt / 2 * k2)
        k4 = rhs(t + dt, y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = y
    return out


# --- the Kalman-like observer: equations ------------------------------------------------------

def test_kalman_like_derivative_is_the_matrix_equation():
    """The compiled scalar code is ``S' = -θS - AᵀS - SA + CᵀC + (θ+2) f I`` and
    ``ẑ' = Aẑ + b - S⁻¹Cᵀ(ẑ1 - s)``."""
    rng = np.random.default_rng(1)
    cfg = KalmanLikeObserver(theta=0.7, floor=0.05)
    _, p = cfg.pack(NORM)
    C = np.array([1.0, 0.0, 0.0])
    for _ in range(5):
        M = rng.normal(size=(3, 3))
        S = M @ M.T + 0.1 * np.eye(3)
        e = np.concatenate([rng.normal(size=3), S[np.triu_indices(3)]])
        s, u = rng.normal(), rng.uniform(-1, 1)
        de = np.array(kalman_like.rates(p, e, s, u, 0.0))
        A = a_matrix(u)
        S_dot = -0.7 * S - A.T @ S - S @ A + np.outer(C, C) + (0.7 + 2.0) * 0.05 * np.eye(3)
        z_dot = A @ e[:3] + np.array([0.0, 1.0, 0.0]) - np.linalg.solve(S, C) * (e[0] - s)
        np.testing.assert_allclose(de[3:], S_dot[np.triu_indices(3)], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(de[:3], z_dot, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("theta", [0.5, 1.0, 3.0])
def test_kalman_like_rate_on_the_loiter_is_theta(theta):
    """At constant u the steady S solves θS + AᵀS + SA = CᵀC, and A - S⁻¹CᵀC = -θI - S⁻¹AᵀS:
    the error eigenvalues are -θ and -θ ± iu."""
    u = 1.0
    A = a_matrix(u)
    S = solve_continuous_lyapunov(-(A + 0.5 * theta * np.eye(3)).T, -np.diag([1.0, 0.0, 0.0]))
    K = np.linalg.solve(S, [1.0, 0.0, 0.0])
    lam = np.linalg.eigvals(A - np.outer(K, [1.0, 0.0, 0.0]))
    lam = lam[np.argsort(np.round(lam.imag, 6))]
    np.testing.assert_allclose(lam, [-theta - 1j * u, -theta + 0j, -theta + 1j * u], atol=1e-9)


def _integrate_s(cfg, S0, u_of_t, t_end, breaks=(), n_eval=4001):
    """The S-equation of the compiled observer (ẑ is irrelevant to it), tight tolerance, restarted
    at the input's discontinuities ``breaks``."""
    _, p = cfg.pack(NORM)

    def rhs(t, y):
        e = np.concatenate([np.zeros(3), y])
        return np.array(kalman_like.rates(p, e, 0.0, u_of_t(t), t))[3:]

    ts = np.linspace(0.0, t_end, n_eval)
    edges = [0.0, *breaks, t_end]
    y = S0[np.triu_indices(3)]
    cols = []
    for a, b in zip(edges[:-1], edges[1:]):
        inside = ts[(ts >= a) & (ts < b)] if b < t_end else ts[ts >= a]
        sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=inside,
                        max_step=0.05)
        assert sol.success, sol.message
        cols.append(sol.y)
        y = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-11, atol=1e-13, max_step=0.05).y[:, -1]
    S = np.array([sym(col) for col in np.concatenate(cols, axis=1).T])
    K = np.linalg.solve(S, np.tile([1.0, 0.0, 0.0], (len(ts), 1))[..., None])[..., 0]
    return ts, S, K


def _loiter_s(theta):
    A = a_matrix(1.0)
    return solve_continuous_lyapunov(-(A + 0.5 * theta * np.eye(3)).T, -np.diag([1.0, 0.0, 0.0]))


def test_straight_flight_without_floor_the_gain_blows_up_at_the_next_turn():
    """docs/theory.md §7 on the observer equations, u = 0 (straight) for T then u = 1 for 10 time units,
    from the loiter's steady S, θ = 1, no floor.

    Measured: λmin(S) at the end of the straight segment 1.5e-2 / 1.1e-4 / 7.3e-7 for T = 5 / 10 /
    15 (≈ e^{-θT}); |S⁻¹Cᵀ| *during* the straight segment only grows from 3 to 6 (linearly), but at
    the next turn it peaks at 16 / 254 / 4.8e3.
    """
    cfg = KalmanLikeObserver(theta=1.0, floor=0.0)
    lam_end, k_straight, k_turn = [], [], []
    for T in (5.0, 10.0, 15.0):
        ts, S, K = _integrate_s(cfg, _loiter_s(1.0), lambda t, T=T: 0.0 if t < T else 1.0, T + 10.0,
                                breaks=(T,))
        straight = ts < T
        lam_end.append(np.linalg.eigvalsh(S[straight][-1])[0])
        k_straight.append(np.linalg.norm(K[straight], axis=1).max())
        k_turn.append(np.linalg.norm(K[~straight], axis=1).max())
    lam_end, k_straight, k_turn = map(np.array, (lam_end, k_straight, k_turn))
    # λmin decays like e^{-θT}: a factor e^5 = 148 per 5 time units (± 30 %)
    np.testing.assert_allclose(lam_end[:-1] / lam_end[1:], math.exp(5.0), rtol=0.3)
    assert np.all(k_straight < 10.0), k_straight
    # the peak after the turn grows by more than 10x per 5 extra time units of straight flight
    assert np.all(k_turn[1:] > 10.0 * k_turn[:-1]), k_turn
    assert k_turn[-1] > 1e3, k_turn


def test_straight_flight_from_s0_identity_keeps_a_bounded_gain():
    """With S(0) = s0 I and u = 0 throughout, S13 = S23 = 0 stay zero: the gain has no y~ component
    and settles (the gain blow-up needs a turn after forgetting, as measured above)."""
    cfg = KalmanLikeObserver(theta=1.0, floor=0.0)
    ts, S, K = _integrate_s(cfg, np.eye(3), lambda t: 0.0, 20.0)
    assert np.linalg.eigvalsh(S[-1])[0] < 1e-8  # S33 = e^{-20}
    assert np.max(np.abs(K[:, 2])) < 1e-9
    assert np.linalg.norm(K, axis=1).max() < 5.0


def test_floor_bounds_the_information_and_the_gain_for_any_input():
    """λ' ≥ (θ+2)(f - λ) for λ = λmin(S) whatever u: λmin(S) ≥ min(s0, f), |S⁻¹Cᵀ| ≤ 1/min(s0, f).

    Input: full turns, straight segments and reversals. Measured with f = 0.01 after the
    straight-then-turn case above: λmin ≥ 0.03, peak gain 8.1 (bound 100).
    """
    u_mix = lambda t: math.sin(0.4 * t) ** 3  # turns both ways, nearly straight around each zero
    for cfg, S0 in [(KalmanLikeObserver(theta=1.0, floor=0.01), _loiter_s(1.0)),
                    (KalmanLikeObserver(theta=3.0, floor=0.02, s0=0.5), 0.5 * np.eye(3)),
                    (KalmanLikeObserver(theta=0.3, s0=1e-3, floor=0.01), 1e-3 * np.eye(3))]:
        for u_of_t, breaks in ((u_mix, ()), (lambda t: 0.0 if t < 15 else 1.0, (15.0,))):
            ts, S, K = _integrate_s(cfg, S0, u_of_t, 30.0, breaks)
            lo = min(cfg.s0, cfg.floor)
            assert np.linalg.eigvalsh(S)[:, 0].min() >= lo * (1 - 1e-9)
            assert np.linalg.norm(K, axis=1).max() <= cfg.gain_bound * (1 + 1e-9)
    # the straight-then-turn case of the previous test, now with the floor
    ts, S, K = _integrate_s(KalmanLikeObserver(floor=0.01), _loiter_s(1.0),
                            lambda t: 0.0 if t < 15 else 1.0, 25.0, (15.0,))
    assert np.linalg.eigvalsh(S)[:, 0].min() > 0.02
    assert np.linalg.norm(K, axis=1).max() < 10.0


@pytest.mark.parametrize("floor", [0.0, 0.02])
def test_lyapunov_function_along_a_closed_loop_trajectory(floor):
    """V = eᵀSe along the coupled loop (law of [3] on ẑ2), tight-tolerance integration:
    V' = -θV - (Ce)² + (θ+2) f |e|² (docs/theory.md §7 for f = 0, where V decreases monotonically).

    The right-hand side's integral is carried as an extra state J, so the check is
    ``V(t) - V(0) = J(t)`` to the integrator's tolerance."""
    cfg = KalmanLikeObserver(theta=1.0, floor=floor)
    rhs, _ = closed_loop_rhs(cfg)
    c = (cfg.theta + 2.0) * floor

    def augmented(t, y):
        z, st = y[:3], y[3:12]
        e = st[:3] - z
        V = e @ sym(st[3:]) @ e
        return np.append(rhs(t, y[:12]), -cfg.theta * V - e[0] ** 2 + c * (e @ e))

    y0 = np.append(start_state(cfg, -6.0, 4.0), 0.0)
    ts = np.linspace(0.0, 8.0, 801)
    sol = solve_ivp(augmented, (0.0, 8.0), y0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=ts)
    assert sol.success
    z, st, J = sol.y[:3].T, sol.y[3:12].T, sol.y[12]
    e = st[:, :3] - z
    V = np.einsum("ti,tij,tj->t", e, np.array([sym(v) for v in st[:, 3:]]), e)
    np.testing.assert_allclose(V - V[0], J, atol=1e-8 * V[0])
    if floor == 0.0:
        assert np.all(np.diff(V) <= 1e-12 * V[0])
        assert V[-1] < 1e-3 * V[0]


def test_stiffness_of_kalman_like_covers_its_gain_bound():
    cfg = KalmanLikeObserver(theta=1.0, floor=0.01)
    lam = cfg.stiffness(1.0)
    assert np.all(lam.real <= 1e-9)
    assert np.abs(lam).max() == pytest.approx(math.sqrt(5.0) + 100.0)
    # the default dt is accepted; a floor whose gain bound RK4 cannot follow at that dt is refused
    HALE.replace(observer={"kind": "kalman_like"})
    with pytest.raises(ConfigError, match="run.dt"):
        HALE.replace(observer={"kind": "kalman_like", "floor": 0.001})
    HALE.replace(observer={"kind": "kalman_like", "floor": 0.001}, **{"run.dt": 0.005})


# --- the Kalman-like observer in the closed loop ---------------------------------------------

def test_kalman_like_converges_from_the_paper_starts():
    """Measured (θ = 1, s0 = 1, floor = 0.01, 300 s): every run finite, |e| < 1e-3 after at most 27
    time units (median 18), final |e| ≤ 2.5e-9; the paper's α = 30 ends at 0.32 (median 0.14)."""
    ds = batch({"kind": "kalman_like"})
    assert not np.any(np.isin(ds.status.values, [2, 3])), ds.status.values
    assert np.all(np.isfinite(ds.err_norm.values))
    assert np.all(ds.final_err_norm.values < 1e-7), ds.final_err_norm.values
    assert time_below(ds, 1e-3).max() < 40.0
    paper = batch({"kind": "luenberger", "alpha": 30.0})
    assert np.median(paper.final_err_norm.values) > 1e4 * np.median(ds.final_err_norm.values)


def test_safeguard_keeps_straight_flying_loops_finite():
    """The law of [3] with a = 0 flies straight while ẑ2 < -ε — the unobservable regime. Without the
    floor the gain spikes at the first turn, beyond RK4's region at the HALE step (before the step
    check along the trajectory: 2 of 24 runs reached |e| ~ 1e12, the starts (-10, -10) and (-10, 0)
    after 12 and 8 time units straight); now those runs are flagged and re-run with a smaller step
    (3 of 24, down to dt/8). With the floor every run converges at the HALE step (final
    |e| ≤ 2.3e-9)."""
    law = {"law": "smooth", "a": 0.0}
    safe = batch({"kind": "kalman_like"}, guidance=law)
    assert not np.any(np.isin(safe.status.values, [2, 3]))
    assert np.all(np.isfinite(safe.err_norm.values))
    assert np.all(safe.final_err_norm.values < 1e-7)
    assert np.all(safe.dt_used.values == safe.dt_used.values.max())  # no run needed a smaller step
    bare = batch({"kind": "kalman_like", "floor": 0.0}, guidance=law)
    dt = float(safe.dt_used.values.max())
    assert np.sum(bare.dt_used.values < 0.75 * dt) >= 2, bare.dt_used.values
    assert not np.any(bare.status.values == 4)  # step_unstable: none left after the re-runs


# --- the EKF ----------------------------------------------------------------------------------

def test_ekf_noise_in_physical_units():
    cfg = EKFObserver(measurement_std="0.001 km^2", measurement_period="500 ms", process_std=1.5)
    r, q, sigma = cfg.noise(NORM)
    L, T = NORM.length, NORM.time
    assert sigma == pytest.approx(1000.0 / L**2)
    assert r == pytest.approx((1000.0 / L**2) ** 2 * 0.5 / T)
    assert q == pytest.approx(1.5**2 * T / L**2)
    # a vehicle with L = 1 m, v = 1 m/s: SI numbers are the normalised ones
    from loiter.units import Normalisation
    assert EKFObserver(measurement_std=0.2, measurement_period=0.5, process_std=3.0).noise(
        Normalisation(1.0, 1.0)) == pytest.approx((0.02, 9.0, 0.2))


def test_ekf_derivative_is_the_kalman_bucy_filter():
    """The state holds X = D⁻¹PD⁻¹; mapped back, the compiled code is the Riccati equation and the
    gain P Cᵀ R⁻¹."""
    rng = np.random.default_rng(2)
    cfg = EKFObserver(process_std=1.0)
    _, p = cfg.pack(NORM)
    ri, q = p[0], p[1]
    for _ in range(5):
        M = rng.normal(size=(3, 3))
        X = M @ M.T + 0.1 * np.eye(3)
        e = np.concatenate([rng.normal(size=3), X[np.triu_indices(3)]])
        s, u = rng.normal(), rng.uniform(-1, 1)
        de = np.array(ekf.rates(p, e, s, u, 0.0))
        P = ekf.covariance(p, e)
        A = a_matrix(u)
        ric = A @ P + P @ A.T + np.diag([0.0, q, q]) - np.outer(P[:, 0], P[0, :]) * ri
        np.testing.assert_allclose(ekf.covariance(p, de), ric, rtol=1e-10, atol=1e-12 * np.abs(ric).max())
        z_dot = A @ e[:3] + np.array([0.0, 1.0, 0.0]) - P[:, 0] * ri * (e[0] - s)
        np.testing.assert_allclose(de[:3], z_dot, rtol=1e-10, atol=1e-9)


def test_ekf_converges_from_the_paper_starts():
    """Measured (defaults: 1000 m², 1 s, 2 m/√s; 300 s): every run finite, |e| < 1e-3 after a median
    of 2.6 and at most 23 time units, final |e| ≤ 5.1e-5."""
    ds = batch({"kind": "ekf"})
    assert not np.any(np.isin(ds.status.values, [2, 3])), ds.status.values
    assert np.all(np.isfinite(ds.err_norm.values))
    assert np.all(ds.final_err_norm.values < 1e-3), ds.final_err_norm.values
    t3 = time_below(ds, 1e-3)
    assert np.median(t3) < 5.0 and t3.max() < 40.0, t3


@pytest.mark.parametrize("process_std", [0.0, 2.0])
def test_ekf_covariance_stays_symmetric_positive_definite(process_std):
    """Along closed-loop trajectories integrated with RK4 at the HALE step (the engine's
    integrator), from the four corner starts (the widest priors). Measured: λmin/λmax ≥ 3.3e-5."""
    cfg = EKFObserver(process_std=process_std)
    rhs, ep = closed_loop_rhs(cfg)
    for xt, yt in [(-10.0, -10.0), (-10.0, 10.0), (10.0, -10.0), (10.0, 10.0)]:
        out = rk4(rhs, start_state(cfg, xt, yt), 15.0, HALE.run.dt / NORM.time)
        P = ekf.covariance(ep, out[:, 3:])
        np.testing.assert_array_equal(P, np.swapaxes(P, -1, -2))
        lam = np.linalg.eigvalsh(P)
        assert np.all(lam[:, 0] > 1e-6 * lam[:, 2]), lam[:, 0].min()
        np.linalg.cholesky(P)  # raises if any is not positive definite
        assert np.linalg.norm(out[-1, 3:6] - out[-1, :3]) < 1e-2


def test_ekf_stiffness_needs_the_normalisation():
    """Without the normalisation there is no estimate (a physical R says nothing in normalised
    time). With it the estimate separates the measured cases at the HALE step: 1000 m² (24/24 runs
    finite) accepted, 600 m² (4/24 runs non-finite when it was not checked) refused by the
    scenario's RK4 step check."""
    assert EKFObserver().stiffness(1.0).size == 0
    dt = HALE.run.dt / NORM.time

    def rk4_amp(lam):
        zz = lam * dt
        return np.max(np.abs(1 + zz + zz**2 / 2 + zz**3 / 6 + zz**4 / 24))

    assert rk4_amp(EKFObserver().stiffness(1.0, NORM)) <= 1.0 + 1e-12
    assert rk4_amp(EKFObserver(measurement_std=600.0).stiffness(1.0, NORM)) > 1.0
    with pytest.raises(ConfigError, match=r"run\.dt .* too large for the ekf observer"):
        batch({"kind": "ekf", "measurement_std": 600.0})
    batch({"kind": "ekf", "measurement_std": 1000.0})  # accepted


# --- a gain schedule for the paper's observer --------------------------------------------------

def test_gain_schedule_thirty_then_three():
    """α = 30 (large basin) for the first 75 s (15.3 R/v), then α = 3 (fastest local rate, docs/theory.md
    §3), against α = 30 throughout; 24 starts, 300 s.

    Measured final |e|: constant α = 30 median 0.14, max 0.32; scheduled median 2.8e-9 (the
    integration floor: a factor 5e7), but 6 of 24 runs end worse than with α = 30 (max 5.7): they
    fall into a slow, wide spiral (|u| ≈ 0.07–0.14, range 7–11 R) where ẑ2 sits in the law's blend
    region, the flight is nearly straight and every observer decays slowly. Constant α = 3: median
    0.30, 13 of 24 worse.
    """
    const = batch({"kind": "luenberger", "alpha": 30.0}).final_err_norm.values
    sched = batch({"kind": "luenberger", "alpha": 30.0, "alpha_final": 3.0,
                   "schedule_time": 75.0}).final_err_norm.values
    assert np.median(sched) < 1e-4 * np.median(const), (np.median(sched), np.median(const))
    assert 0.05 < np.median(const) < 0.5
    n_worse = int(np.sum(sched > const))
    assert n_worse <= 8, n_worse


# --- validation --------------------------------------------------------------------------------

@pytest.mark.parametrize("observer, field", [
    ({"kind": "kalman_like", "theta": 0.0}, "observer.theta"),
    ({"kind": "kalman_like", "theta": -1.0}, "observer.theta"),
    ({"kind": "kalman_like", "theta": float("nan")}, "observer.theta"),
    ({"kind": "kalman_like", "s0": 0.0}, "observer.s0"),
    ({"kind": "kalman_like", "floor": -0.01}, "observer.floor"),
    ({"kind": "kalman_like", "gain": 3.0}, "observer.gain"),
    ({"kind": "ekf", "measurement_std": 0.0}, "observer.measurement_std"),
    ({"kind": "ekf", "measurement_std": "10 m"}, "observer.measurement_std"),
    ({"kind": "ekf", "measurement_period": -1.0}, "observer.measurement_period"),
    ({"kind": "ekf", "process_std": -0.5}, "observer.process_std"),
    ({"kind": "ekf", "initial_std": 0.0}, "observer.initial_std"),
    ({"kind": "ekf", "R": 1.0}, "observer.R"),
])
def test_bad_parameters_name_the_field(observer, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        HALE.replace(observer=observer)


def test_states_fit_the_engine():
    for cfg in (KalmanLikeObserver(), EKFObserver()):
        assert cfg.n_states <= observers.max_states()
        kind, p = cfg.pack(NORM)
        assert observers.n_states(kind) == cfg.n_states == 9
        assert p.shape == (observers.N_PARAMS,)
        e = cfg.initial_state(np.array([[4.0, 0.0, 0.0], [9.0, 0.0, 0.0]]))
        assert e.shape == (2, 9)
        assert observers.estimate(kind, p, e[1], 0.0, 0.0, 0.0) == (9.0, 0.0, 0.0)
