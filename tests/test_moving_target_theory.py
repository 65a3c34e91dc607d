"""The moving-target extension of the state-affine embedding, checked numerically (docs/theory.md §9).

Relative position ``d = p - q`` of the drone to a target moving at an unknown constant velocity
``w``; ``m = d·w``, ``s = |w|²``. The lifted state ``z = (ρ², d, w, m, s) ∈ R⁷`` obeys
``z' = A(θ) z + b(θ)`` in the world frame and ``z~' = (A0 + u B) z~ + b0`` in the body frame; a
constant target acceleration lifts to 12 states. Normalised units: airspeed ``v`` (default 1),
lengths in loiter radii. Nothing here touches the engine: these are the algebra and the
observability facts a moving-target observer will rest on.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from loiter import dynamics

#: ``R(θ)' = u J R(θ)`` for the world-to-body rotation ``R(θ)`` of paper eq. (3)
J = np.array([[0.0, 1.0], [-1.0, 0.0]])
TIGHT = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-12}


def heading(theta):
    return np.array([math.cos(theta), math.sin(theta)])


def rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s], [-s, c]])


# --- the lifts --------------------------------------------------------------------------------------------
# 7 states: 0 ρ², 1-2 d, 3-4 w, 5 m = d·w, 6 s = |w|²
# 12 states: 0 ρ², 1-2 d, 3-4 w, 5-6 a, 7 d·w, 8 d·a, 9 |w|², 10 w·a, 11 |a|²

def lift7(d, w):
    return np.array([d @ d, d[0], d[1], w[0], w[1], d @ w, w @ w])


def lift12(d, w, a):
    return np.array([d @ d, d[0], d[1], w[0], w[1], a[0], a[1], d @ w, d @ a, w @ w, w @ a, a @ a])


def lift11(d, w, a):
    return np.array([d @ d, d[0], d[1], w[0], w[1], a[0], a[1], d @ w, w @ w - d @ a, w @ a, a @ a])


def world7(theta, v=1.0):
    """``A(θ)``, ``b(θ)`` of the 7-state world-frame lift."""
    ve = v * heading(theta)
    A = np.zeros((7, 7))
    A[0, 1:3] = 2.0 * ve
    A[0, 5] = -2.0
    A[1, 3] = A[2, 4] = -1.0
    A[5, 3:5] = ve
    A[5, 6] = -1.0
    b = np.zeros(7)
    b[1:3] = ve
    return A, b


def world12(theta, v=1.0):
    """``A(θ)``, ``b(θ)`` of the 12-state world-frame lift (constant target acceleration)."""
    ve = v * heading(theta)
    A = np.zeros((12, 12))
    A[0, 1:3] = 2.0 * ve          # (ρ²)' = 2 v e·d - 2 d·w
    A[0, 7] = -2.0
    A[1, 3] = A[2, 4] = -1.0      # d' = v e - w
    A[3, 5] = A[4, 6] = 1.0       # w' = a
    A[7, 3:5] = ve                # (d·w)' = v e·w - |w|² + d·a
    A[7, 9] = -1.0
    A[7, 8] = 1.0
    A[8, 5:7] = ve                # (d·a)' = v e·a - w·a
    A[8, 10] = -1.0
    A[9, 10] = 2.0                # (|w|²)' = 2 w·a
    A[10, 11] = 1.0               # (w·a)' = |a|²
    b = np.zeros(12)
    b[1:3] = ve
    return A, b


def world11(theta, v=1.0):
    """``A(θ)``, ``b(θ)`` of the 11-state lift: the 12 states with ``d·a`` and ``|w|²`` merged into
    ``q = |w|² - d·a``, the only combination of the two that the range ever sees."""
    ve = v * heading(theta)
    A = np.zeros((11, 11))
    A[0, 1:3] = 2.0 * ve          # (ρ²)' = 2 v e·d - 2 d·w
    A[0, 7] = -2.0
    A[1, 3] = A[2, 4] = -1.0      # d' = v e - w
    A[3, 5] = A[4, 6] = 1.0       # w' = a
    A[7, 3:5] = ve                # (d·w)' = v e·w - q
    A[7, 8] = -1.0
    A[8, 9] = 3.0                 # q' = 3 w·a - v e·a
    A[8, 5:7] = -ve
    A[9, 10] = 1.0                # (w·a)' = |a|²
    b = np.zeros(11)
    b[1:3] = ve
    return A, b


MATS = {7: world7, 11: world11, 12: world12}
LIFTS = {7: lambda d, w, a: lift7(d, w), 11: lift11, 12: lift12}


def body_blocks(n):
    """Indices of the 2-vectors that rotate with the body frame (d, w and, for 12 states, a)."""
    return [(1, 2), (3, 4)] if n == 7 else [(1, 2), (3, 4), (5, 6)]


def body(n, v=1.0):
    """``A0``, ``B``, ``b0`` of the body-frame lift: the world lift at ``θ = 0`` plus ``u J`` on every
    vector block (``R(θ) e(θ) = (1, 0)`` and ``R' = u J R``); the scalars are frame invariant."""
    A0, b0 = MATS[n](0.0, v)
    B = np.zeros((n, n))
    for i, k in body_blocks(n):
        B[np.ix_([i, k], [i, k])] = J
    return A0, B, b0


def to_body(z, theta):
    """World-frame lifted state -> body-frame lifted state (rotate every vector block by ``R(θ)``)."""
    z = np.array(z, float)
    for i, k in body_blocks(len(z)):
        z[[i, k]] = rot(theta) @ z[[i, k]]
    return z


C7 = np.eye(7)[:1]
C12 = np.eye(12)[:1]


# --- a true flight ----------------------------------------------------------------------------------------

def u_program(t):
    """A turn-rate history with both signs and nearly straight stretches (|u| ≤ 1)."""
    return 0.9 * math.sin(0.5 * t) * math.cos(0.13 * t)


def true_rhs(t, x, v=1.0, wind=(0.0, 0.0)):
    """Drone relative to a target with constant acceleration: x = (d, θ, w_T, a)."""
    th, wt, a = x[2], x[3:5], x[5:7]
    return np.concatenate([v * heading(th) + np.asarray(wind) - wt, [u_program(t)], a, [0.0, 0.0]])


def fly(d0, th0, w0, a0=(0.0, 0.0), T=40.0, v=1.0, wind=(0.0, 0.0), n=401):
    x0 = np.concatenate([d0, [th0], w0, a0])
    ts = np.linspace(0.0, T, n)
    sol = solve_ivp(true_rhs, (0.0, T), x0, t_eval=ts, args=(v, wind), **TIGHT)
    assert sol.success
    return ts, sol.y


D0, TH0, W0, A0_ = np.array([-3.0, 2.0]), 0.4, np.array([0.25, -0.15]), np.array([0.01, 0.02])


# --- (a) the embedding is exact ---------------------------------------------------------------------------

@pytest.mark.parametrize("n", [7, 11, 12])
def test_lift_derivative_along_the_true_flow_is_affine(n):
    """At random states, the exact derivative of the lift along the true vector field (complex step:
    no truncation error) equals ``A(θ) z + b(θ)`` to round-off, in the world and the body frame."""
    rng = np.random.default_rng(1)
    h = 1e-30
    for _ in range(200):
        d, w, a = rng.normal(0, 3, 2), rng.normal(0, 0.5, 2), rng.normal(0, 0.2, 2)
        th, u, v = rng.uniform(-math.pi, math.pi), rng.uniform(-2, 2), rng.uniform(0.5, 2.0)
        if n == 7:
            a = np.zeros(2)
        lift = LIFTS[n]
        dd, dw, da = v * heading(th) - w, a, np.zeros(2)
        zdot = lift(d + 1j * h * dd, w + 1j * h * dw, a + 1j * h * da).imag / h
        z = lift(d, w, a)
        A, b = MATS[n](th, v)
        np.testing.assert_allclose(zdot, A @ z + b, rtol=1e-13, atol=1e-13 * (1 + np.abs(z).max()))
        # body frame: z~ = lift of the rotated vectors; d~' = u J d~ + R d'
        Rm = rot(th)
        zb = lift(Rm @ d, Rm @ w, Rm @ a)
        db, wb, ab = (u * J @ (Rm @ d) + Rm @ dd, u * J @ (Rm @ w) + Rm @ dw,
                      u * J @ (Rm @ a) + Rm @ da)
        zbdot = lift(Rm @ d + 1j * h * db, Rm @ w + 1j * h * wb, Rm @ a + 1j * h * ab).imag / h
        A0, B, b0 = body(n, v)
        np.testing.assert_allclose(zbdot, (A0 + u * B) @ zb + b0, rtol=1e-13,
                                   atol=1e-13 * (1 + np.abs(zb).max()))
        np.testing.assert_allclose(zb, to_body(z, th), atol=1e-14 * (1 + np.abs(z).max()))


@pytest.mark.parametrize("n", [7, 11, 12])
def test_linear_lift_integrated_alone_reproduces_the_true_flight(n):
    """Integrate the linear time-varying system ``z' = A(θ(t)) z + b(θ(t))`` next to the nonlinear
    flight from ``z(0) = lift(x(0))``: ``z(t) = lift(x(t))`` for 40 R/v; and its first component is
    the measured ``ρ²``."""
    a0 = np.zeros(2) if n == 7 else A0_
    ts, X = fly(D0, TH0, W0, a0)
    lift, mats = LIFTS[n], MATS[n]

    def rhs(t, y):
        x, z = y[:7], y[7:]
        A, b = mats(x[2])
        return np.concatenate([true_rhs(t, x), A @ z + b])

    y0 = np.concatenate([np.concatenate([D0, [TH0], W0, a0]), lift(D0, W0, a0)])
    sol = solve_ivp(rhs, (0.0, ts[-1]), y0, t_eval=ts, **TIGHT)
    Z = sol.y[7:]
    lifted = np.array([lift(X[0:2, k], X[3:5, k], X[5:7, k]) for k in range(len(ts))]).T
    scale = np.abs(lifted).max(axis=1, keepdims=True)
    assert np.abs(Z - lifted).max() / scale.max() < 1e-9
    np.testing.assert_allclose(Z[0], X[0] ** 2 + X[1] ** 2, rtol=1e-9)
    # the manifold z1 = z2² + z3², z6 = z2 z4 + z3 z5, z7 = z4² + z5² is invariant (7 states)
    if n == 7:
        np.testing.assert_allclose(Z[5], Z[1] * Z[3] + Z[2] * Z[4], atol=1e-9 * scale.max())


def test_body_frame_lift_needs_only_the_turn_rate():
    """The body-frame system, driven by ``u(t)`` alone (no heading), reproduces the range of the world
    flight; the world-frame system fed a heading off by 0.1 rad does not."""
    ts, X = fly(D0, TH0, W0)
    A0, B, b0 = body(7)
    zb0 = to_body(lift7(D0, W0), TH0)
    sol = solve_ivp(lambda t, z: (A0 + u_program(t) * B) @ z + b0, (0.0, ts[-1]), zb0, t_eval=ts,
                    **TIGHT)
    rho2 = X[0] ** 2 + X[1] ** 2
    np.testing.assert_allclose(sol.y[0], rho2, rtol=1e-9)

    def wrong(t, y):
        A, b = world7(y[0] + 0.1)
        return np.concatenate([[u_program(t)], A @ y[1:] + b])

    bad = solve_ivp(wrong, (0.0, ts[-1]), np.concatenate([[TH0], lift7(D0, W0)]), t_eval=ts, **TIGHT)
    assert np.abs(bad.y[1] - rho2).max() > 0.5


def test_wind_is_a_target_velocity():
    """A steady wind ``ω`` moves the drone relative to the air: ``d' = v e(θ) + ω - w_T``, so the lift
    with ``w = w_T - ω`` reproduces the range exactly."""
    wind = np.array([-0.1, 0.2])
    ts, X = fly(D0, TH0, W0, wind=wind)
    weff = W0 - wind

    def rhs(t, y):
        A, b = world7(y[0])
        return np.concatenate([[u_program(t)], A @ y[1:] + b])

    sol = solve_ivp(rhs, (0.0, ts[-1]), np.concatenate([[TH0], lift7(D0, weff)]), t_eval=ts, **TIGHT)
    np.testing.assert_allclose(sol.y[1], X[0] ** 2 + X[1] ** 2, rtol=1e-9)


def test_fixed_target_block_is_the_paper_embedding():
    """With ``w = 0`` the body-frame lift restricted to ``(ρ², x~, y~)`` is paper eq. (7)."""
    A0, B, b0 = body(7)
    np.testing.assert_array_equal(A0[:3, :3], dynamics.A)
    np.testing.assert_array_equal(B[:3, :3], dynamics.B)
    np.testing.assert_array_equal(b0[:3], dynamics.b)
    np.testing.assert_array_equal(C7[:, :3], dynamics.C)
    # and the w, m, s rows vanish on w = m = s = 0: that subspace is invariant
    z = np.array([5.0, 1.0, 2.0, 0.0, 0.0, 0.0, 0.0])
    for u in (-1.0, 0.0, 0.7):
        np.testing.assert_array_equal(((A0 + u * B) @ z + b0)[3:], 0.0)


# --- (b) observability ------------------------------------------------------------------------------------

def obs_matrix(A, C):
    n = A.shape[0]
    rows, r = [], C
    for _ in range(n):
        rows.append(r)
        r = r @ A
    return np.vstack(rows)


def rank(M, rtol=1e-10):
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > rtol * s[0]))


@pytest.mark.parametrize("n, straight, turning", [(7, 3, 7), (11, 5, 11), (12, 5, 11)])
def test_frozen_input_observability(n, straight, turning):
    """Body frame, frozen turn rate: straight flight (u = 0) observes 3 of 7 directions (5 of 11 with
    a constant acceleration); any turn observes all of the 7- and the 11-state lift. The 12-state
    lift is never observable: ``d·a`` and ``|w|²`` reach the range only through ``|w|² - d·a``."""
    A0, B, _ = body(n)
    C = np.eye(n)[:1]
    assert rank(obs_matrix(A0, C)) == straight
    for u in (0.3, 1.0, -1.0, 1.8):
        assert rank(obs_matrix(A0 + u * B, C)) == turning
    if n == 12:
        k = np.eye(12)[8] + np.eye(12)[9]  # δ(d·a) = δ|w|² = 1: invisible for every input
        for th in (0.0, 1.1, -2.5):
            A, _ = world12(th)
            np.testing.assert_array_equal(A @ k, 0.0)
        np.testing.assert_array_equal(B @ k, 0.0)
        assert k[0] == 0.0


def unobservable_straight(v=1.0):
    """Body-frame basis of the straight-flight unobservable subspace of the 7-state lift:
    ``y~``, ``w~2``, ``x~ + v m`` and ``w~1 + 2 v s``."""
    E = np.eye(7)
    return np.array([E[2], E[4], E[1] + v * E[5], E[3] + 2.0 * v * E[6]])


def test_straight_flight_unobservable_subspace_and_its_jordan_chains():
    """The kernel of the straight-flight observability matrix is spanned by the four directions of
    :func:`unobservable_straight`; on it ``A0`` is nilpotent with two Jordan chains of length 2:
    ``w~2 -> -y~`` and ``w~1 + 2 v s -> -(x~ + v m)`` (a velocity error drives a position error)."""
    for v in (1.0, 0.7):
        A0, _, _ = body(7, v)
        O = obs_matrix(A0, C7)
        N = unobservable_straight(v)
        np.testing.assert_allclose(O @ N.T, 0.0, atol=1e-14)
        assert np.linalg.matrix_rank(N) == 4
        E = np.eye(7)
        np.testing.assert_allclose(A0 @ E[4], -E[2], atol=0)
        np.testing.assert_allclose(A0 @ E[2], 0.0, atol=0)
        np.testing.assert_allclose(A0 @ N[3], -N[2], atol=1e-15)
        np.testing.assert_allclose(A0 @ N[2], 0.0, atol=1e-15)
    # the fixed-target embedding has a one-dimensional unobservable subspace (y~) with A e3 = 0:
    # no Jordan chain, so an unobserved error there stays constant instead of growing
    assert rank(obs_matrix(dynamics.A, dynamics.C)) == 2
    np.testing.assert_array_equal(dynamics.A @ np.eye(3)[2], 0.0)


def gramian(thetas_of_t, T, n=7, v=1.0):
    """Observability Gramian ``∫ Φᵀ Cᵀ C Φ dt`` of the world-frame LTV lift over ``[0, T]``."""
    mats = MATS[n]

    def rhs(t, y):
        Phi = y[: n * n].reshape(n, n)
        A, _ = mats(thetas_of_t(t), v)
        row = Phi[0]
        return np.concatenate([(A @ Phi).ravel(), np.outer(row, row).ravel()])

    y0 = np.concatenate([np.eye(n).ravel(), np.zeros(n * n)])
    sol = solve_ivp(rhs, (0.0, T), y0, **TIGHT)
    W = sol.y[n * n:, -1].reshape(n, n)
    return 0.5 * (W + W.T)


def sv(W):
    return np.linalg.svd(W, compute_uv=False)


def test_gramian_straight_flight_has_rank_3_and_the_predicted_kernel():
    """Straight flight for 2π R/v: rank 3 of 7 (the target's velocity is not observable), and the
    kernel is the body-frame subspace above rotated into the world frame."""
    th0 = 0.4
    W = gramian(lambda t: th0, 2 * math.pi)
    s = sv(W)
    assert s[3] / s[0] < 1e-13 and s[2] / s[0] > 1e-5
    # world-frame kernel: vectors k with to_body(k, θ0) in the body-frame kernel
    for nb in unobservable_straight():
        k = np.array(nb, float)
        for i, j in body_blocks(7):
            k[[i, j]] = rot(th0).T @ nb[[i, j]]
        np.testing.assert_allclose(to_body(k, th0), nb, atol=1e-15)
        assert np.linalg.norm(W @ k) < 1e-12 * s[0]


def test_gramian_turning_flight_is_full_rank_but_poorly_conditioned():
    """One revolution at u = 1 and a quarter turn followed by straight flight (same total time 2π):
    rank 7, with σ_min/σ_max 4.50e-7 and 6.27e-12 (the same to 1e-6 from a Gauss–Legendre quadrature
    of the regressors of ``ρ²(t)``, see :func:`regressor_gramian`); two revolutions: 6.64e-6."""
    rev = sv(gramian(lambda t: 0.4 + t, 2 * math.pi))
    quarter = sv(gramian(lambda t: 0.4 + min(t, math.pi / 2), 2 * math.pi))
    two = sv(gramian(lambda t: 0.4 + t, 4 * math.pi))
    assert rev[-1] / rev[0] == pytest.approx(4.50e-7, rel=0.01)
    assert quarter[-1] / quarter[0] == pytest.approx(6.27e-12, rel=0.01)  # full rank, barely
    assert two[-1] / two[0] == pytest.approx(6.64e-6, rel=0.01)


def E_of(th0, t, t_turn):
    """``E(t) = ∫₀ᵗ e(θ)``: a left turn at unit rate until ``t_turn``, then straight."""
    s = min(t, t_turn)
    E = np.array([math.sin(th0 + s) - math.sin(th0), math.cos(th0) - math.cos(th0 + s)])
    return E + max(t - t_turn, 0.0) * heading(th0 + t_turn)


def regressor_gramian(th0, t_turn, T, v=1.0, nodes=60):
    """The same Gramian from the closed form ``ρ²(t) = φ(t)·z(0) + v²|E(t)|²`` with
    ``φ = (1, 2vE, -2vtE, -2t, t²)``: ``∫ φ φᵀ``, Gauss–Legendre on the smooth pieces."""
    x, wq = np.polynomial.legendre.leggauss(nodes)
    W = np.zeros((7, 7))
    cuts = sorted({0.0, min(t_turn, T), T})
    for a, b in itertools.pairwise(cuts):
        for xi, wi in zip(x, wq):
            t = 0.5 * (b - a) * xi + 0.5 * (a + b)
            E = E_of(th0, t, t_turn)
            phi = np.array([1.0, 2 * v * E[0], 2 * v * E[1], -2 * v * t * E[0], -2 * v * t * E[1],
                            -2 * t, t * t])
            W += 0.5 * (b - a) * wi * np.outer(phi, phi)
    return W


@pytest.mark.parametrize("t_turn", [0.0, math.pi / 2, 2 * math.pi])
def test_gramian_from_the_closed_form_of_the_range(t_turn):
    """Two independent routes to the Gramian agree: the transition matrix of the lift, and the
    regressors of ``ρ²(t) = |d0 + v E(t) - w t|²`` (linear in ``z(0)`` on and off the manifold)."""
    W1 = gramian(lambda t: 0.4 + min(t, t_turn), 2 * math.pi)
    W2 = regressor_gramian(0.4, t_turn, 2 * math.pi)
    assert np.abs(W1 - W2).max() < 1e-11 * np.abs(W2).max()


def test_gramian_of_the_acceleration_lifts():
    """Constant acceleration: straight flight observes 5 directions; two revolutions observe all 11 of
    the reduced lift, and 11 of the 12 of the full one (the kernel is ``δ(d·a) = δ|w|²``)."""
    for n in (11, 12):
        s = sv(gramian(lambda t: 0.4, 2 * math.pi, n=n))
        assert s[5] / s[0] < 1e-13 and s[4] / s[0] > 1e-8
    s = sv(gramian(lambda t: 0.4 + t, 4 * math.pi, n=11))
    assert s[-1] / s[0] > 1e-13  # measured 2.3e-12: observable, very poorly conditioned
    W = gramian(lambda t: 0.4 + t, 4 * math.pi, n=12)
    s = sv(W)
    assert s[-1] / s[0] < 1e-20 and s[-2] / s[0] > 1e-13
    k = (np.eye(12)[8] + np.eye(12)[9]) / math.sqrt(2)
    assert np.linalg.norm(W @ k) < 1e-20 * s[0]


def test_mirror_pair_is_indistinguishable_in_straight_flight_and_drifts_apart():
    """The target and its mirror image across the flight line, with mirrored velocity, give the same
    range for ever in straight flight while the two relative positions drift apart linearly
    (|Δy~| = 2 |y~0 - w~2 t|); a turn separates their ranges. So *no* observer can keep its error
    from growing for every input once the target moves (docs/theory.md §9)."""
    th0 = 0.4
    db, wb = np.array([-3.0, 1.0]), np.array([0.1, 0.2])  # body frame: target ahead-left, drifting left
    Rt = rot(th0).T
    mirror = np.diag([1.0, -1.0])
    ts = np.linspace(0.0, 30.0, 301)
    ranges, gaps = [], []
    for d_body, w_body in ((db, wb), (mirror @ db, mirror @ wb)):
        d0, w0 = Rt @ d_body, Rt @ w_body
        d = d0[:, None] + (heading(th0)[:, None] - w0[:, None]) * ts  # straight: u = 0
        ranges.append(np.sum(d * d, axis=0))
        gaps.append(d)
    np.testing.assert_allclose(ranges[0], ranges[1], rtol=1e-14)
    sep = np.linalg.norm(gaps[0] - gaps[1], axis=0)
    np.testing.assert_allclose(sep, 2 * np.abs(db[1] - wb[1] * ts), rtol=1e-12, atol=1e-12)
    assert sep[-1] > 4 * sep[0]
    # with a turn (u = 1 for 1 R/v) the same two states give ranges that differ
    A0, B, b0 = body(7)
    outs = []
    for d_body, w_body in ((db, wb), (mirror @ db, mirror @ wb)):
        sol = solve_ivp(lambda t, z: (A0 + B) @ z + b0, (0.0, 1.0), lift7(d_body, w_body), **TIGHT)
        outs.append(sol.y[0, -1])
    assert abs(outs[0] - outs[1]) > 0.1


# --- (c) the structure of the paper's eq. (8) does not extend --------------------------------------------

def test_paper_observer_error_matrix_has_a_nonpositive_symmetric_part():
    """The fixed-target contrast: ``M + Mᵀ = diag(-2α, 0, 0)`` for every ``u`` with ``K = (α, 2, 0)``."""
    for alpha in (0.1, 3.0, 30.0):
        K = np.array([[alpha], [2.0], [0.0]])
        for u in (-1.0, 0.0, 0.5, 1.0):
            M = dynamics.A + u * dynamics.B - K @ dynamics.C
            np.testing.assert_allclose(M + M.T, np.diag([-2 * alpha, 0.0, 0.0]), atol=0)


def test_no_constant_gain_makes_the_7_state_error_norm_nonincreasing():
    """``e' = (A0 + u B - K C) e``: ``uB`` is skew, so the symmetric part does not depend on ``u``, and
    ``K C`` changes only the first column. The principal 2×2 block on ``(x~, w~1)`` is therefore
    ``[[0, -1/2], [-1/2, 0]]`` for every ``K`` and ``u``: the symmetric part has an eigenvalue
    ``≥ 1/2`` and ``|e|`` grows in some direction whatever the gain and the input."""
    A0, B, _ = body(7)
    rng = np.random.default_rng(2)
    Ks = [rng.normal(0, s, (7, 1)) for s in (0.1, 1.0, 10.0, 100.0) for _ in range(50)]
    Ks.append(np.array([[3.0], [2.0], [0, ], [0], [0], [0], [0]], float))  # eq. (8) padded with zeros
    for K in Ks:
        for u in (-1.0, 0.0, 0.4, 1.0):
            M = A0 + u * B - K @ C7
            S = 0.5 * (M + M.T)
            np.testing.assert_allclose(S[np.ix_([1, 3], [1, 3])], [[0.0, -0.5], [-0.5, 0.0]], atol=0)
            assert np.linalg.eigvalsh(S)[-1] >= 0.5 - 1e-12


def test_straight_flight_error_grows_linearly_for_every_gain():
    """Any output injection leaves the unobservable subspace alone: with ``N = A0 - K C`` (any ``K``),
    ``N w~2 = -y~`` and ``N y~ = 0``, so the series of ``exp(N t)`` stops after two terms and an error
    ``w~2 = 1`` becomes ``(y~, w~2) = (-t, 1)``, ``|e(t)| = sqrt(1 + t²)``, while ``C e = 0`` all
    along: no metric ``eᵀPe`` with a fixed ``P > 0`` can be non-increasing for every input. For the
    fixed-target embedding the unobserved error ``y~`` stays constant instead."""
    A0, _, _ = body(7)
    rng = np.random.default_rng(3)
    E = np.eye(7)
    for K in [rng.normal(0, s, (7, 1)) for s in (1.0, 30.0, 1e3) for _ in range(5)]:
        N = A0 - K @ C7
        np.testing.assert_array_equal(N @ E[4], -E[2])
        np.testing.assert_array_equal(N @ E[2], 0.0)
        np.testing.assert_array_equal(C7 @ E[2], [0.0])
        np.testing.assert_array_equal(C7 @ E[4], [0.0])
    for alpha in (0.1, 30.0):
        K = np.array([[alpha], [2.0], [0.0]])
        e = expm((dynamics.A - K @ dynamics.C) * 50.0) @ np.eye(3)[2]
        np.testing.assert_allclose(e, np.eye(3)[2], atol=1e-12)


# --- what survives: observers that rely on turning ----------------------------------------------------------

def kalman_like_error(u_of_t, e0, T, theta=1.0):
    """The Kalman-like observer of docs/theory.md §7 on the 7-state body-frame lift, in error form:
    ``e' = (A(u) - S⁻¹CᵀC) e``, ``S' = -θS - A(u)ᵀS - S A(u) + CᵀC``, ``S(0) = I`` (the true lifted
    state obeys the same affine system, so ``b`` cancels). Returns a dense solution of ``(e, S)``."""
    A0, B, _ = body(7)

    def rhs(t, y):
        e, S = y[:7], y[7:].reshape(7, 7)
        A = A0 + u_of_t(t) * B
        de = (A - np.linalg.solve(S, C7.T) @ C7) @ e
        dS = -theta * S - A.T @ S - S @ A + C7.T @ C7
        return np.concatenate([de, dS.ravel()])

    sol = solve_ivp(rhs, (0.0, T), np.concatenate([e0, np.eye(7).ravel()]), method="DOP853",
                    rtol=1e-10, atol=1e-12, dense_output=True)
    assert sol.success
    return sol


E0 = np.array([0.5, 0.3, -0.4, 0.05, 0.1, 0.2, 0.02])  # errors in ρ², x~, y~, w~, m, s


def _state(sol, t):
    y = sol.sol(t)
    return y[:7], 0.5 * (y[7:].reshape(7, 7) + y[7:].reshape(7, 7).T)


@pytest.mark.parametrize("u_of_t", [lambda t: 1.0, u_program], ids=["loiter", "mixed"])
def test_kalman_like_observer_on_the_7_state_lift_converges_while_turning(u_of_t):
    """Turning (the loiter's constant u = 1, or turns both ways): the error, target velocity included,
    decays to round-off in 40 R/v (measured |e| 6e-14 and 9e-12 from 0.74), and V = eᵀSe decreases
    monotonically, as the identity V' = -θV - (Ce)² says for every input."""
    sol = kalman_like_error(u_of_t, E0, 40.0)
    ts = np.linspace(0.0, 40.0, 81)
    V = []
    for t in ts:
        e, S = _state(sol, t)
        V.append(e @ S @ e)
    assert np.all(np.diff(V) <= 1e-12 * V[0])
    e_end, _ = _state(sol, 40.0)
    assert np.linalg.norm(e_end) < 1e-9 * np.linalg.norm(E0)


def test_kalman_like_observer_in_straight_flight_decreases_v_while_the_error_grows():
    """Straight flight for 12 R/v: V = eᵀSe still falls (by 3e5), but only because S collapses
    (λmin from 1 to 4e-8); the Euclidean error grows from 0.74 to 1.60 — §9.3 in action."""
    sol = kalman_like_error(lambda t: 0.0, E0, 12.0)
    e_end, S_end = _state(sol, 12.0)
    assert e_end @ S_end @ e_end < 1e-4 * (E0 @ E0)
    assert np.linalg.eigvalsh(S_end)[0] < 1e-6
    assert np.linalg.norm(e_end) > 1.5 * np.linalg.norm(E0)


def test_a_common_quadratic_lyapunov_function_holds_only_in_a_band_of_turn_rates():
    """Poles of ``A0 + B - KC`` placed at -1.0 ... -1.6 (u* = 1), ``P`` from ``NᵀP + PN = -I``: then
    ``M(u)ᵀP + P M(u) = -I + (u - 1)(BᵀP + PB) < 0`` for ``|u - 1| < δ = 1/‖BᵀP + PB‖`` (0.0947 for
    this gain), and it must fail at ``u = 0`` (§9.3, item 2)."""
    from scipy.linalg import solve_continuous_lyapunov
    from scipy.signal import place_poles

    A0, B, _ = body(7)
    K = place_poles((A0 + B).T, C7.T, [-1.0, -1.1, -1.2, -1.3, -1.4, -1.5, -1.6]).gain_matrix.T
    N = A0 + B - K @ C7
    P = solve_continuous_lyapunov(N.T, -np.eye(7))
    assert np.linalg.eigvalsh(P)[0] > 0
    G = B.T @ P + P @ B
    delta = 1.0 / np.abs(np.linalg.eigvalsh(G)).max()
    assert delta == pytest.approx(0.0947, rel=1e-2)

    def worst(u):
        M = A0 + u * B - K @ C7
        return np.linalg.eigvalsh(M.T @ P + P @ M)[-1]

    for u in (1.0 - 0.99 * delta, 1.0, 1.0 + 0.99 * delta):
        assert worst(u) < 0
    assert worst(0.0) > 1.0


def _range_histories(model, n_histories=60, seed=0):
    """``ρ²(t)`` on ``t ∈ [0, 20]`` in straight flight (``u = 0``, along x at unit speed) for random
    starts: ``"velocity"`` — a target at a constant velocity; ``"turn"`` — a target turning at an
    unknown constant rate ``ω ∈ [0.02, 0.5]`` (``w' = ω J w``), in closed form."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 20.0, 801)
    rows = []
    for _ in range(n_histories):
        d0, w0 = rng.uniform(-5.0, 5.0, 2), rng.uniform(-0.3, 0.3, 2)
        if model == "velocity":
            ix, iy = w0[0] * t, w0[1] * t
        else:
            om = rng.uniform(0.02, 0.5)
            c, s = np.cos(om * t), np.sin(om * t)
            ix = (s * w0[0] - (1.0 - c) * w0[1]) / om  # ∫ R(ω s) w0 ds
            iy = ((1.0 - c) * w0[0] + s * w0[1]) / om
        rows.append((d0[0] + t - ix) ** 2 + (d0[1] - iy) ** 2)
    return np.array(rows)


def test_a_target_turning_at_an_unknown_rate_has_no_state_affine_lift():
    """docs/theory.md §9.1: with a frozen input a lift ``z' = A z + b``, ``ρ² = z1`` of ``n`` states
    makes every range history ``C e^{At} z0 + ...`` lie in one space of functions of ``t`` of
    dimension at most ``n + 1``, whatever the start. The constant-velocity target's histories in
    straight flight span 3 (``{1, t, t²}``, 9.2); a target turning at an unknown rate gives histories
    that span 17 dimensions at 1000 times round-off — more than the 12 an 11-state lift allows, and
    the count stops only at round-off (the functions ``sin(ωt)/ω`` of different ``ω`` are
    independent): no finite state-affine lift carries it, and the constant-acceleration lift is its
    truncation (``a = ωJw`` frozen)."""
    sv_v = np.linalg.svd(_range_histories("velocity"), compute_uv=False)
    sv_t = np.linalg.svd(_range_histories("turn"), compute_uv=False)
    tol = 1e-13  # 1000 times the round-off of the largest singular value
    assert int((sv_v > tol * sv_v[0]).sum()) == 3
    assert int((sv_t > tol * sv_t[0]).sum()) == 17
