"""The time-optimal feedback and the fast law (issue "[4 of 6]"), and the law table.

Unit vehicle (speed 1 m/s, turn radius 1 m): SI numbers are the normalised ones (R = 1, R/v = 1),
``umax = 1`` unless a larger loiter radius is given. Measured values are quoted next to each
tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner

import loiter
from loiter import ConfigError, engine
from loiter import guidance as gd
from loiter import synthesis as syn
from loiter.analysis import laws as lawtab
from loiter.analysis.linearize import linearize
from loiter.batch import Batch
from loiter.guidance.fast import FastLaw, lyapunov, sector_matrix, u_ccw
from loiter.units import Normalisation

UNIT = {"speed": 1.0, "turn_radius": 1.0}
NORM = Normalisation(1.0, 1.0)

#: starts (normalised positions, headings in degrees): inside and outside the circle, target on
#: either side, ahead and behind
STARTS = [((-3.0, 2.0), 0.0), ((4.0, -1.0), 57.0), ((0.5, 0.5), 115.0), ((-8.0, -6.0), 172.0),
          ((6.0, 6.0), -57.0), ((0.0, -1.05), 0.0), ((9.0, 0.0), 0.0), ((-9.0, 0.0), 0.0)]


def unit(guidance, *, observer=None, dt=0.01, horizon=30.0, stride=1, starts=STARTS, sign=1.0, **over):
    """A unit-vehicle scenario; ``sign = -1`` mirrors the starts for the CW loiter."""
    base = {"vehicle": UNIT, "guidance": guidance, "observer": observer or {"kind": "state_feedback"},
            "run.dt": dt, "run.horizon": horizon, "run.stride": stride,
            "initial.position": [[x, sign * y] for (x, y), _ in starts],
            "initial.heading": [sign * h for _, h in starts]}
    base.update(over)
    return loiter.Scenario().replace(**base)


# --- the time-optimal law ---------------------------------------------------------------------------

#: reduced starts (heading 0) covering the words LSR, RSR, LR, RLR, R; none on a switching curve
WORD_STARTS = [(-4.0, 0.5), (-4.0, -0.5), (3.0, 3.0), (3.0, -3.0), (5.0, 0.2), (-1.2, -0.5), (0.5, 1.5),
               (-1.2, 1.0), (0.3, -1.5), (-6.0, 4.0)]


@pytest.mark.parametrize("direction, sign", [("ccw", 1.0), ("cw", -1.0)])
def test_time_optimal_arrival_time_is_the_minimum_time(direction, sign):
    # the law flown by the engine (world frame, RK4, dt = 1e-3) from starts covering every word:
    # the first time the reduced distance |(x~, y~ + σ)| falls below 3 dt is min_time to within
    # 3 dt (measured: 0.3-1.1 dt early, CCW and CW alike)
    dt = 1e-3
    pos = np.array([[x, sign * y] for x, y in WORD_STARTS])
    T = syn.min_time(pos[:, 0], pos[:, 1], direction=direction)
    ds = loiter.simulate(unit({"law": "time_optimal", "direction": direction}, dt=dt, horizon=float(T.max()) + 0.5,
                              starts=[((x, y), 0.0) for x, y in WORD_STARTS], sign=sign))
    t, rd = ds.time_norm.values, ds.reduced_dist.values
    assert np.all((rd < 3 * dt).any(axis=1))
    arrival = t[np.argmax(rd < 3 * dt, axis=1)]
    np.testing.assert_allclose(arrival, T, atol=3 * dt)


@pytest.mark.parametrize("delta", [0.0, 0.01])
@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_time_optimal_law_is_the_synthesis_feedback(direction, delta):
    # the dispatched law equals optimal_feedback (numpy) on a grid, bit for bit, CW mirrored
    law = gd.TimeOptimalLaw(direction=direction, delta=delta)
    kind, p = law.pack(NORM, 1.0)
    assert kind == 40
    x, y = np.meshgrid(np.linspace(-5, 5, 41), np.linspace(-4.3, 4.1, 37))
    u = np.array([gd.control(kind, p, 0.0, a, b, 0.0, 0.0, 0.0, 0.0, 0.0) for a, b in zip(x.ravel(), y.ravel())])
    expected = syn.optimal_feedback(x.ravel(), y.ravel(), direction=direction, delta=delta)
    np.testing.assert_array_equal(u, expected)
    # its turn limit is the loiter rate, whatever the vehicle's
    _, p2 = law.pack(NORM, 1.8)
    assert abs(gd.control(kind, p2, 0.0, -4.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0)) == 1.0


# --- the fast law: Lyapunov function, rate, mirror --------------------------------------------------

@pytest.mark.parametrize("direction, sign", [("ccw", 1.0), ("cw", -1.0)])
def test_fast_law_lyapunov_function_never_increases(direction, sign):
    ds = loiter.simulate(unit({"law": "fast", "direction": direction}, sign=sign))
    V = lyapunov(ds.xt.values, ds.yt.values, sign)
    # V' = 2 x~ (1 - σ u) <= 0 everywhere (module doc): increments are round-off (measured 4e-15)
    assert np.all(np.diff(V, axis=1) <= 1e-12 * (1.0 + V[:, :-1]))
    assert np.all(V[:, -1] < 1e-8)  # and every start has arrived (measured: < 4e-16)
    assert np.all(ds.status.values == engine.CONVERGED)
    assert np.all(np.abs(ds.u.values) <= 1.0)


def test_fast_law_cw_is_the_mirror_of_ccw():
    ccw = loiter.simulate(unit({"law": "fast"}))
    cw = loiter.simulate(unit({"law": "fast", "direction": "cw"}, sign=-1.0))
    np.testing.assert_allclose(cw.circle_dist.values, ccw.circle_dist.values, atol=1e-9)
    np.testing.assert_allclose(cw.u.values, -ccw.u.values, atol=1e-9)


def _reduced_rhs(law_p, zeta):
    """``ζ' = (w + (1 - w) ȳ, -(1 - w) x̄)``, ``w = 1 - u`` (paper eq. 5 in the coordinates of fast.py)."""
    xb, yb = zeta
    w = 1.0 - u_ccw(xb, yb - 1.0, law_p)
    return np.array([w + (1.0 - w) * yb, -(1.0 - w) * xb])


@pytest.mark.parametrize("radius", [1.0, 1.5])  # umax = 1 (the corner at the loiter), 1.5
def test_fast_law_local_rate_is_the_slow_eigenvalue_of_the_capture_sector(radius):
    law = FastLaw(radius=radius)
    umax = radius  # unit vehicle: the loiter radius in minimum turn radii
    _, p = law.pack(Normalisation(radius, 1.0), umax)
    A = sector_matrix(law)
    lam = np.sort(np.linalg.eigvals(A).real)
    np.testing.assert_allclose(lam, [-law.rate_fast, -law.rate], rtol=1e-12)
    # our own Jacobian: central differences of the compiled law on the slow eigenvector, inside S2
    v = np.array([-law.rate, -1.0]) / math.hypot(law.rate, 1.0)
    z0, h = 1e-6 * v, 1e-9
    J = np.column_stack([(_reduced_rhs(p, z0 + h * e) - _reduced_rhs(p, z0 - h * e)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(J, A, atol=1e-4)
    # the engine's trajectories: log |ζ| falls at rate λs = 3 and arrives along the slow eigenvector
    # (measured: 2.985-3.004 at umax = 1, 2.985-2.990 at umax = 1.5; angle 198.436° vs 198.435°).
    # Below |ζ| ~ 1e-5 (~ dt²) fixed-step RK4 no longer resolves the corner: fit 1e-5..1e-3.
    ds = loiter.simulate(unit({"law": "fast", "radius": radius}, dt=0.002, horizon=24.0, stride=5,
                              starts=STARTS[:5]))
    t = ds.time_norm.values
    for xt, yt in zip(ds.xt.values, ds.yt.values):
        D = np.hypot(xt, yt + 1.0)
        m = (D > 1e-5) & (D < 1e-3)
        assert m.sum() > 50
        rate = -np.polyfit(t[m], np.log(D[m]), 1)[0]
        assert rate == pytest.approx(law.rate, rel=0.02)
        k = np.flatnonzero(m)[-1]
        assert math.atan2(yt[k] + 1.0, xt[k]) % (2 * math.pi) == pytest.approx(math.pi + math.atan(1 / law.rate),
                                                                               abs=1e-3)


def test_fast_law_has_a_corner_at_the_loiter_and_smooth_law_a_centre():
    # linearize() (central differences of the coupled loop at P*) flags the fast law as not
    # differentiable there; the law of [3] is smooth with a centre (docs/theory.md §4)
    sc = loiter.Scenario().replace(vehicle=UNIT)
    fast = linearize(sc.replace(guidance={"law": "fast"}), alphas=(3.0,))
    smooth = linearize(sc, alphas=(3.0,))
    assert not bool(fast.smooth[0]) and bool(smooth.smooth[0])
    assert int(smooth.centre_dim[0]) == 2


@pytest.mark.parametrize("observer", [{"kind": "state_feedback"}, {"kind": "luenberger", "alpha": 3.0}])
def test_fast_law_moving_target_and_wind_give_a_bounded_error(observer):
    # a target moving at v_T (0.05 v, 0.1 v) and the equivalent steady wind (-v_T): the steady radius
    # error is bounded and proportional to v_T. Measured (umax = 1): mean 1.5-1.8 v_T R (state
    # feedback), 2.1-2.5 v_T R (alpha = 3); max 4.3 v_T R (state feedback), 5.2 v_T R (alpha = 3)
    def run(v, wind=False):
        motion = {"wind": {"velocity": [-v / math.sqrt(2), -v / math.sqrt(2)]}} if wind else {
            "target": {"kind": "constant_velocity", "position": [0.0, 0.0],
                       "velocity": [v / math.sqrt(2), v / math.sqrt(2)]}}
        return loiter.simulate(unit({"law": "fast"}, observer=observer, horizon=150.0, stride=10,
                                    starts=STARTS[:5], **motion))

    slow, fast, wind = run(0.05), run(0.1), run(0.1, wind=True)
    for ds, v in ((slow, 0.05), (fast, 0.1)):
        assert np.all(np.isfinite(ds.x.values))
        assert set(ds.status.values) <= {engine.CONVERGED, engine.NOT_CONVERGED}
        assert np.all(ds.steady_mean_abs_radius_error.values <= 3.0 * v)
        assert np.all(ds.steady_max_abs_radius_error.values <= 6.0 * v)
    ratio = fast.steady_mean_abs_radius_error.values / slow.steady_mean_abs_radius_error.values
    assert np.all((ratio > 1.6) & (ratio < 2.4))  # measured 1.90-2.14
    np.testing.assert_allclose(wind.circle_dist.values, fast.circle_dist.values, atol=1e-6)


# --- the batch engine -------------------------------------------------------------------------------

def _hale(guidance, observer=None, horizon=300.0):
    sc = loiter.Scenario()
    return sc.replace(guidance=guidance, observer=observer or {"kind": "state_feedback"},
                      **{"run.horizon": horizon * sc.normalisation().time})


def test_fast_law_in_the_batch_engine_meets_the_goal():
    # the paper's goal number on the table's 64 fixed starts (2.5-10 R), state feedback: mean ratio
    # of the time-to-1 % to min_time below 1.3 (measured 1.163; median 1.04)
    x, y = lawtab.starts(64, 0)
    met, status = Batch(_hale({"law": "fast"}), x, y).run(early_stop=True)
    assert np.all(status == engine.CONVERGED)
    ratio = met[:, 0] / syn.min_time(x, y)
    assert ratio.mean() < lawtab.GOAL_RATIO
    assert ratio.min() > 0.9  # within 1 % a little before joining the circle, never much earlier


def test_batch_equals_simulate_and_varies_law_parameters_per_run():
    x, y = lawtab.starts(8, 0)
    sc = _hale({"law": "fast"}, horizon=60.0)
    met, status = Batch(sc, x, y).run(early_stop=False)
    R = sc.normalisation().length
    ds = loiter.simulate(sc.replace(**{"initial.position": [[R * a, R * b] for a, b in zip(x, y)],
                                       "initial.heading": 0.0}))
    np.testing.assert_allclose(met[:, 0] * sc.normalisation().time, ds.settle_time.values, rtol=1e-9)
    # the packed law is affine in the offset: per-run values in one batch equal separate batches
    offsets = np.where(np.arange(8) % 2 == 0, 0.02, 0.05)
    both, _ = Batch(sc, x, y, fields={"guidance.offset": offsets}).run(early_stop=False)
    for b in (0.02, 0.05):
        sel = offsets == b
        one, _ = Batch(sc.replace(**{"guidance.offset": b}), x[sel], y[sel], run_ids=np.flatnonzero(sel)).run(
            early_stop=False)
        np.testing.assert_allclose(both[sel], one, rtol=1e-12, equal_nan=True)


# --- bad input ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("params, match", [
    ({"rate": 3.0, "rate_fast": 2.0}, "rate_fast .* must be >= rate"),
    ({"rate": 0.5, "rate_fast": 1.5}, "rate\\*rate_fast .* must be > 1"),
    ({"offset": 0.9}, "offset .* too large"),
    ({"turn_in": 0.05}, "turn_in .* must be >"),
    ({"behind_gain": 2.0}, "behind_gain"),
    ({"rate": 0.0}, "rate"),
])
def test_fast_law_rejects_bad_parameters(params, match):
    with pytest.raises(ConfigError, match=match):
        loiter.Scenario().replace(guidance={"law": "fast", **params})


def test_time_optimal_law_rejects_a_negative_delta():
    with pytest.raises(ConfigError, match="delta"):
        loiter.Scenario().replace(guidance={"law": "time_optimal", "delta": -0.01})


# --- the law table ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def quick_table():
    return lawtab.law_table(quick=True)


def test_law_table_quick(quick_table):
    ds = quick_table
    assert dict(ds.sizes) == {"law": 5, "observer": 4, "noise": 2, "start": 16}
    assert ds.attrs["goal_met"] == 1 and ds.attrs["goal_fast_ratio_mean"] < 1.3  # measured 1.136
    fast, smooth = ds.sel(law="fast"), ds.sel(law="smooth [3]")
    assert float(fast.fail.max()) == 0.0  # every cell, observer and noise included
    assert float(smooth.fail.min()) == 1.0  # [3] never holds 1 % within 200 R/v (1/ln t)
    assert ds.attrs["coarse_smooth_fail"] < 1.0 and ds.attrs["coarse_fast_ratio_mean"] < 1.2
    sf = ds.sel(observer="state feedback", noise="none")
    # in state feedback the fast law beats the exact time-optimal feedback in the loop (the discrete
    # arrival misses by O(dt) and the correction costs a loop; measured 1.14 vs 1.90)
    assert float(sf.sel(law="fast").ratio_mean) < float(sf.sel(law="time_optimal").ratio_mean)
    # the δ = 1 % boundary layer leaves an offset that 2 m of range noise pushes out of the band
    noisy = ds.sel(observer="observer α=3", noise="range 2 m, 10 Hz")
    assert float(noisy.sel(law="time_optimal δ=0.01").fail) == 1.0
    # state feedback ignores the sensor
    np.testing.assert_array_equal(ds.settle_time.sel(observer="state feedback").isel(noise=0),
                                  ds.settle_time.sel(observer="state feedback").isel(noise=1))
    np.testing.assert_allclose(ds.ratio, ds.settle_time / ds.min_time)
    text = lawtab.format_markdown(ds)
    assert text.count("\n| ") == 1 + 5 * 7 and "Goal (state feedback" in text and ": met;" in text


def test_law_table_in_processes_is_bitwise_the_table_in_one(monkeypatch):
    """``workers = 2``: the cells shared out among two spawned processes, each flown whole in one
    (the sizes travel with each cell, so a smaller table here is the same smaller table there)."""
    monkeypatch.setattr(lawtab, "QUICK", {"n_starts": 2, "horizon": 12.0})
    one = lawtab.law_table(quick=True, workers=1)
    two = lawtab.law_table(quick=True, workers=2)
    assert dict(one.sizes) == {"law": 5, "observer": 4, "noise": 2, "start": 2}
    for name in list(one.data_vars) + list(one.coords):
        np.testing.assert_array_equal(one[name].values, two[name].values, err_msg=name)
    with pytest.raises(ConfigError, match=r"laws: workers: 0 \(allowed: an integer >= 1\)"):
        lawtab.law_table(quick=True, workers=0)


def test_cells_go_to_the_pool_round_robin_over_their_kinds():
    """The first cell of every combination of kinds before the second of any: on a first run two
    processes do not compile the same kernel at once (the table's 40 cells have 6 combinations)."""
    from loiter.analysis import _pool

    assert _pool.spread(list("abcdefg"), [1, 1, 2, 2, 2, 3, 1]) == list("acfbdge")
    assert _pool.spread([], []) == []


def test_laws_command_writes_the_table(quick_table, tmp_path, monkeypatch):
    from loiter.cli import main

    calls = []
    monkeypatch.setattr(lawtab, "law_table", lambda **kw: calls.append(kw) or quick_table.copy())
    res = CliRunner().invoke(main, ["laws", "--quick", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert calls == [{"quick": True, "seed": 0, "workers": 2}]  # the command's default processes
    for name in ("laws.md", "laws.csv", "laws.nc"):
        assert (tmp_path / name).exists()
    assert "| state feedback | (truth) | fast |" in res.output
    assert "Command: `loiter laws --quick`" in (tmp_path / "laws.md").read_text()
    back = loiter.open_result(tmp_path / "laws.nc")
    np.testing.assert_array_equal(back.fail.values, quick_table.fail.values)
