"""Tests of :mod:`loiter.synthesis`: the closed-form time-optimal synthesis against two independent
computations (Dubins minimisation, HJB grid solve) and against closed-loop simulation."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from loiter import synthesis as syn
from loiter.errors import ConfigError
from loiter.figures.synthesis import draw_synthesis

SQRT3 = math.sqrt(3.0)

#: Start points covering every word (normalised CCW), used by the simulations.
STARTS = [(-4.0, 0.0), (-4.0, 0.5), (-4.0, -0.5), (3.0, 3.0), (3.0, -3.0), (5.0, 0.2), (-1.2, -0.5),
          (0.5, 1.5), (-1.0, 0.3), (-1.2, 1.0), (0.3, -1.5), (-1.0, -0.2), (0.2, 0.5), (1.0, -0.5)]


def _sample_points(seed, n_square=2000):
    """Random points: ``n_square`` in [-8, 8]², 500 in the disks, 200 near the target, 100 far away."""
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.uniform(-8, 8, n_square), rng.uniform(-2.2, 2.2, 500),
                        rng.normal(0.0, 0.05, 200), rng.uniform(-50, 50, 100)])
    y = np.concatenate([rng.uniform(-8, 8, n_square), rng.uniform(-1.2, 3.2, 500),
                        rng.normal(-1.0, 0.05, 200), rng.uniform(-50, 50, 100)])
    return x, y


def _arrival_time(x, y, dt, umax=1.0, delta=0.0, sign=1.0, tol=None, t_max=25.0):
    """Fixed-step RK4 of eq. (4) under ``u*`` (numba scalar law) until within ``tol`` of the loiter point."""
    tol = 3.0 * dt if tol is None else tol

    def rhs(px, py):
        u = sign * syn.u_star_scalar(px, sign * py, umax, delta)
        return u * py + 1.0, -u * px

    t, ty = 0.0, -sign / umax
    while t < t_max:
        k1 = rhs(x, y)
        k2 = rhs(x + 0.5 * dt * k1[0], y + 0.5 * dt * k1[1])
        k3 = rhs(x + 0.5 * dt * k2[0], y + 0.5 * dt * k2[1])
        k4 = rhs(x + dt * k3[0], y + dt * k3[1])
        x += dt / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        y += dt / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        t += dt
        if math.hypot(x, y - ty) < tol:
            return t
    return math.inf


# ------------------------------------------------------------------------------------------------
# Check (a): Dubins minimisation.
# ------------------------------------------------------------------------------------------------
def test_closed_form_matches_dubins_minimisation():
    x, y = _sample_points(20200301)
    T = syn.min_time(x, y)
    Td = syn.min_time_dubins(x, y)
    assert np.all(np.isfinite(T))
    np.testing.assert_allclose(T, Td, rtol=0.0, atol=1e-6)
    assert {"LSR", "RSR", "LR", "RLR"} <= set(syn.optimal_word(x, y))


def test_r_scaling_and_native_radius_dubins():
    x, y = _sample_points(7, n_square=200)
    for r in (0.3, 2.5):
        np.testing.assert_allclose(syn.min_time(r * x, r * y, r=r), r * syn.min_time(x, y), rtol=1e-12)
    # The Dubins check works with the turn radius natively, so this is independent of the scaling law.
    r = 2.5
    np.testing.assert_allclose(syn.min_time(r * x[:400], r * y[:400], r=r),
                               syn.min_time_dubins(r * x[:400], r * y[:400], r=r), rtol=0, atol=1e-6)


def test_cw_is_the_mirror():
    x, y = _sample_points(11, n_square=300)
    np.testing.assert_array_equal(syn.min_time(x, y, direction="cw"), syn.min_time(x, -y))
    mirrored = [w.translate(str.maketrans("LR", "RL")) for w in syn.optimal_word(x, -y)]
    assert list(syn.optimal_word(x, y, direction="cw")) == mirrored
    np.testing.assert_array_equal(syn.optimal_feedback(x, y, r=2.0, direction="cw"),
                                  -syn.optimal_feedback(x, -y, r=2.0))
    xs, ys = 2 * x[:300], 2 * y[:300]
    np.testing.assert_allclose(syn.min_time(xs, ys, r=2.0, direction="cw"),
                               syn.min_time_dubins(xs, ys, r=2.0, direction="cw"), rtol=0, atol=1e-6)


def test_loiter_point_takes_zero_time():
    for r in (1.0, 0.4, 3.0):
        assert syn.min_time(0.0, -r, r=r) == 0.0
        assert syn.min_time(0.0, r, r=r, direction="cw") == 0.0
        assert syn.optimal_word(0.0, -r, r=r) == ""
        assert syn.optimal_feedback(0.0, -r, r=r) == pytest.approx(1.0 / r)
        assert syn.optimal_feedback(0.0, r, r=r, direction="cw") == pytest.approx(-1.0 / r)
        assert syn.u_star_scalar(0.0, -r, 1.0 / r) == pytest.approx(1.0 / r)


def test_special_points():
    # Singular arc: straight at the target, then π/3 on Γ.
    for x in (-1.8, -4.0, -20.0):
        assert syn.optimal_word(x, 0.0) == "SR"
        assert syn.min_time(x, 0.0) == pytest.approx(-x - SQRT3 + math.pi / 3, abs=1e-14)
        assert syn.optimal_feedback(x, 0.0) == 0.0
    # On Γ before the target: ride it, T = arc time.
    for s in (0.1, 0.5, math.pi / 3, 2.0):
        assert syn.optimal_word(-2 * math.sin(s), 1 - 2 * math.cos(s)) == "R"
        assert syn.min_time(-2 * math.sin(s), 1 - 2 * math.cos(s)) == pytest.approx(s, abs=1e-12)
    # Target straight behind: LSR and RSR tie, so T is continuous across the half line.
    for x in (2.0, 5.0):
        assert syn.min_time(x, 1e-9) == pytest.approx(syn.min_time(x, -1e-9), abs=1e-7)
    # The barrier (left half of Γ): T jumps.
    assert syn.min_time(-1.99, 1.0) - syn.min_time(-2.01, 1.0) > 3.0
    y_gamma = 1.0 - math.sqrt(4.0 - 0.25)  # Γ at x~ = -0.5, just before the target
    assert syn.min_time(-0.5, y_gamma + 0.01) - syn.min_time(-0.5, y_gamma - 0.01) > 3.0


def test_plans_reach_the_target_and_satisfy_the_maximum_principle():
    x, y = _sample_points(3, n_square=300)
    plan = syn.switching_times(x, y)
    np.testing.assert_allclose(plan.total_time, syn.min_time(x, y), rtol=0, atol=1e-13)
    xg, yg = np.linspace(-3.0, 3.0, 41), np.linspace(-2.5, 3.5, 37)
    words = np.asarray(syn.WORDS)[syn.region_map(xg, yg)]
    np.testing.assert_array_equal(words, syn.optimal_word(*np.meshgrid(xg, yg)))
    # Integrated exactly, the arcs end at the target; the final arc is R; an S arc flies at the target
    # (starts on y~ = 0); the middle L arc of RLR lasts between π and 2π (maximum principle).
    for w, d, c, xi, yi in list(zip(plan.word, plan.durations, plan.controls, x, y))[::10]:
        path = syn.optimal_trajectory(xi, yi, points_per_arc=1)
        assert math.hypot(path[-1, 0], path[-1, 1] + 1.0) < 1e-9
        assert c[len(w) - 1] == -1.0 and np.all(np.isnan(c[len(w):]))
        if "S" in w:
            assert abs(path[w.index("S") + 1, 1]) < 1e-9
        if w == "RLR":
            assert math.pi < d[1] < 2 * math.pi
    first = np.array([len(w) >= 2 for w in plan.word])
    np.testing.assert_array_equal(plan.switch_times[first, 0], plan.durations[first, 0])
    assert np.all(np.isnan(plan.switch_times[~first]))


# ------------------------------------------------------------------------------------------------
# Check (b): HJB grid solve.
# ------------------------------------------------------------------------------------------------
def test_hjb_converges_to_the_closed_form():
    errors = np.array([syn.min_time_hjb(n).error() for n in (5, 10, 20, 40)])
    mean, worst = errors[:, 0], errors[:, 1]
    assert np.all(np.diff(mean) < 0) and np.all(np.diff(worst) < 0)
    order = np.log2(mean[:-1] / mean[1:])
    assert np.all(order > 0.8), order  # first-order scheme; measured 1.04, 1.12, 1.09
    assert mean[-1] < 0.012 and worst[-1] < 0.12


def test_hjb_rejects_bad_grid():
    with pytest.raises(ConfigError):
        syn.min_time_hjb(1)


# ------------------------------------------------------------------------------------------------
# Feedback.
# ------------------------------------------------------------------------------------------------
@numba.njit
def _feedback_grid(xs, ys, umax, delta):
    out = np.empty((ys.size, xs.size))
    for j in range(ys.size):
        for i in range(xs.size):
            out[j, i] = syn.u_star_scalar(xs[i], ys[j], umax, delta)
    return out


def _dense_grid(r):
    g = np.linspace(-6.0, 6.0, 401) * r
    extra = np.array([0.0, -SQRT3, SQRT3, -2.0, 2.0, -1.0, 1.0, 3.0]) * r  # axis, Γ and the target
    return np.unique(np.concatenate([g, extra]))


@pytest.mark.parametrize("r, delta", [(1.0, 0.0), (2.0, 0.0), (1.0, 0.1), (0.5, 0.05)])
def test_numba_scalar_law_equals_numpy_law(r, delta):
    g = _dense_grid(r)
    X, Y = np.meshgrid(g, g)
    u_np = syn.optimal_feedback(X, Y, r=r, delta=delta)
    u_nb = _feedback_grid(g, g, 1.0 / r, delta)  # called from another numba kernel
    np.testing.assert_array_equal(u_np, u_nb)
    if delta == 0.0:
        assert set(np.unique(u_np)) <= {-1.0 / r, 0.0, 1.0 / r}


def test_boundary_layers():
    g = np.linspace(-6.0, 6.0, 241)
    X, Y = np.meshgrid(g, g)
    exact = syn.optimal_feedback(X, Y)
    delta = 0.2
    reg = syn.optimal_feedback(X, Y, delta=delta)
    d = np.hypot(X, Y - 1.0) - 2.0
    near = ((X < -SQRT3) & (np.abs(Y) < delta)) | (np.abs(d) < delta)
    np.testing.assert_array_equal(reg[~near], exact[~near])
    assert np.all(np.abs(reg) <= 1.0)
    # Continuous across the singular arc: linear in y~ inside the layer.
    y = np.linspace(-delta, delta, 11)
    np.testing.assert_allclose(syn.optimal_feedback(-4.0, y, delta=delta), -y / delta, atol=1e-15)
    # Continuous across the lower-left arc of Γ (from -umax on it to +umax at distance δ outside).
    s = 0.6
    n = np.array([-math.sin(s), -math.cos(s)])
    on = np.array([-2 * math.sin(s), 1 - 2 * math.cos(s)])
    u = [float(syn.optimal_feedback(*(on + k * delta * n), delta=delta)) for k in (0.0, 0.5, 0.999)]
    np.testing.assert_allclose(u, [-1.0, 0.0, 1.0], atol=3e-3)
    with pytest.raises(ConfigError):
        syn.optimal_feedback(0.0, 0.0, delta=-1.0)


def test_closed_loop_arrival_time_matches_min_time():
    dt = 1e-3
    for x, y in STARTS:
        assert _arrival_time(x, y, dt) == pytest.approx(float(syn.min_time(x, y)), abs=8 * dt), (x, y)
    # CW loiter, turn radius 2.
    for x, y in STARTS[:6]:
        T = float(syn.min_time(2 * x, -2 * y, r=2.0, direction="cw"))
        assert _arrival_time(2 * x, -2 * y, dt, umax=0.5, sign=-1.0) == pytest.approx(T, abs=8 * dt), (x, y)
    # Boundary layers: arrival within δ of the loiter point, within δ of the optimal time.
    delta = 0.02
    for x, y in STARTS:
        t = _arrival_time(x, y, dt, delta=delta, tol=delta)
        assert -delta <= t - float(syn.min_time(x, y)) <= delta, (x, y)


def test_numpy_law_in_closed_loop():
    dt = 4e-3
    start = np.array(STARTS)
    T = syn.min_time(start[:, 0], start[:, 1])
    p = start.copy()
    arrived = np.full(len(p), np.inf)

    def rhs(q):
        u = syn.optimal_feedback(q[:, 0], q[:, 1])
        return np.stack([u * q[:, 1] + 1.0, -u * q[:, 0]], -1)

    t = 0.0
    while t < T.max() + 0.1:
        k1 = rhs(p)
        k2 = rhs(p + 0.5 * dt * k1)
        k3 = rhs(p + 0.5 * dt * k2)
        k4 = rhs(p + dt * k3)
        p = p + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
        hit = (np.hypot(p[:, 0], p[:, 1] + 1.0) < 3 * dt) & ~np.isfinite(arrived)
        arrived[hit] = t
    np.testing.assert_allclose(arrived, T, atol=8 * dt)


# ------------------------------------------------------------------------------------------------
# Curves and figure.
# ------------------------------------------------------------------------------------------------
def test_curves():
    sw = syn.switching_curves(n=50)
    on_gamma = np.concatenate([sw["gamma_lower"], sw["gamma_upper"], syn.barrier(n=50)])
    np.testing.assert_allclose(np.hypot(on_gamma[:, 0], on_gamma[:, 1] - 1.0), 2.0, atol=1e-12)
    np.testing.assert_allclose(sw["c1"][0], [0.0, -1.0], atol=1e-12)
    assert np.all(sw["singular_arc"][:, 1] == 0.0) and sw["singular_arc"][-1, 0] == pytest.approx(-SQRT3)
    cut = syn.cut_locus(n=60)
    k = cut["rlr_lr"]
    np.testing.assert_allclose(k[0], sw["c1"][-1], atol=1e-12)
    np.testing.assert_allclose(k[-1], [-SQRT3, 2.0])
    assert np.max(np.hypot(np.diff(k[:, 0]), np.diff(k[:, 1]))) < 0.1
    # K separates RLR from LR: step off it across the R circle (tangent direction of the R flow).
    mid = k[5:-5]
    tangent = np.stack([1.0 - mid[:, 1], mid[:, 0]], -1)
    tangent /= np.hypot(tangent[:, 0], tangent[:, 1])[:, None]
    assert set(syn.optimal_word(*(mid + 1e-3 * tangent).T)) == {"RLR"}
    assert set(syn.optimal_word(*(mid - 1e-3 * tangent).T)) == {"LR"}
    cw = syn.cut_locus(r=2.0, direction="cw", n=60)["rlr_lr"]
    np.testing.assert_allclose(cw, k * [2.0, -2.0])


def test_figure_is_written(tmp_path):
    paths = draw_synthesis(tmp_path, n=61, extent=4.0)
    assert [p.name for p in paths] == ["synthesis.png", "synthesis.pdf"]
    png = paths[0].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    assert paths[1].stat().st_size > 5_000


def test_flying_a_law_does_not_import_the_checks():
    """The synthesis is a package: flying the time-optimal law (or the fast law) loads the feedback and
    the closed form it needs, never the HJB solver or the Dubins check (a fresh interpreter)."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np, loiter\n"
        "from loiter import simulate\n"
        "sc = loiter.Scenario().replace(guidance={'law': 'time_optimal', 'delta': 0.05}, **{'run.horizon': 60.0})\n"
        "ds = simulate(sc)\n"
        "assert np.isfinite(ds.u.values).any()\n"
        "simulate(sc.replace(guidance={'law': 'fast'}))\n"
        "mods = sorted(m for m in sys.modules if m.startswith('loiter.synthesis'))\n"
        "print(' '.join(mods))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=600)
    assert res.returncode == 0, res.stderr
    loaded = res.stdout.split()
    assert "loiter.synthesis.feedback" in loaded
    assert "loiter.synthesis.hjb" not in loaded and "loiter.synthesis.dubins" not in loaded
    # and the lazy package attributes still reach the checks
    assert syn.min_time_hjb.__module__ == "loiter.synthesis.hjb"
    assert syn.min_time_dubins.__module__ == "loiter.synthesis.dubins"
    with pytest.raises(AttributeError, match="no attribute"):
        _ = syn.not_a_name
