"""The competing laws (docs/theory.md §11): range-only baselines, the super-twisting differentiator and the
full-state upper bounds.

Every form is a reconstruction (docs/theory.md §11 says so), so before any comparison these
tests show that each converges on a fixed target — from far away, from inside the circle and
heading away, in both directions — and check the mathematical claims their docs make.

The loiter radius is 200 m (1.83 minimum turn radii): the sliding-mode law needs a margin above the
loiter rate, and the vector field is flyable outside the circle there; the vector field's "flyable
everywhere" claim is checked at 4.4 minimum turn radii.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from loiter import ConfigError, Scenario, simulate
from loiter import guidance as gd
from loiter import observers as obs
from loiter.engine import layout
from loiter.units import Normalisation

R = 200.0
R_MIN = Scenario().vehicle.min_turn_radius
RANGE_ONLY = ["sliding_mode", "tangent", "pd_like"]
FULL_STATE = ["l1", "vector_field", "gvf"]
ALL_LAWS = RANGE_ONLY + FULL_STATE

#: far away (target ahead), inside the circle, just outside heading radially away, far away heading
#: away, just inside the circle heading across
STARTS = {"position": [[-1000.0, 400.0], [60.0, -30.0], [300.0, 0.0], [0.0, -1500.0], [-150.0, 120.0]],
          "heading": [0.0, 45.0, 0.0, -90.0, 200.0]}
NOISY = {"kind": "range", "rate": 10.0, "noise_std": 1.0}


def scenario(law, observer, *, direction="ccw", horizon=400.0, radius=R, initial=STARTS, **over):
    guidance = {"law": law, "direction": direction, "radius": radius}
    guidance.update(over.pop("params", {}))
    return Scenario().replace(guidance=guidance, observer=observer, initial=initial,
                              **{"run.horizon": horizon, **over})


def mirrored(initial):
    """The CW mirror of CCW starts about the target at the origin: ``y -> -y``, ``θ -> -θ``."""
    return {"position": [[x, -y] for x, y in initial["position"]],
            "heading": [-h for h in initial["heading"]]}


#: the status of a run of a discontinuous component (the bang-bang sliding-mode law, the super-twisting
#: differentiator) whose settle time the engine's step refinement could not resolve to one recording
#: sample down to dt / 16 (docs/theory.md §6.1): it flew the horizon; only its settle time is unknown
NOT_STEP_CONVERGED = layout.NOT_STEP_CONVERGED


def assert_converged(ds, tol, settle, step_flag_ok=False):
    """Every run converged: within ``tol`` of the circle at the end and over the last revolutions,
    settled by ``settle`` seconds. With ``step_flag_ok`` a run may instead be flagged
    not_step_converged (its radius errors are still checked; it has no settle time)."""
    rad = ds.attrs["loiter_radius_m"]
    status = ds.status.values
    allowed = (0, NOT_STEP_CONVERGED) if step_flag_ok else (0,)
    assert np.all(np.isin(status, allowed)), (status, ds.final_radius_error.values)
    assert np.all(np.abs(ds.final_radius_error.values) <= tol * rad), ds.final_radius_error.values
    assert np.all(ds.steady_max_abs_radius_error.values <= tol * rad), ds.steady_max_abs_radius_error.values
    settled = status == 0
    assert np.all(ds.settle_time.values[settled] <= settle), ds.settle_time.values


# --- convergence on a fixed target --------------------------------------------------------------

@pytest.mark.parametrize("direction", ["ccw", "cw"])
@pytest.mark.parametrize("law", ALL_LAWS)
def test_converges_with_ideal_information(law, direction):
    # measured (CCW/CW): settle 13-165 s; steady error 0 (smooth laws), 0.6 m (sliding mode: the
    # bang-bang chattering at the 0.05 s step)
    ds = simulate(scenario(law, {"kind": "state_feedback"}, direction=direction))
    assert_converged(ds, tol=0.01, settle=250.0)


@pytest.mark.parametrize("direction", ["ccw", "cw"])
@pytest.mark.parametrize("law", RANGE_ONLY)
def test_range_only_laws_converge_with_the_differentiator(law, direction):
    # range only, continuous exact range; measured at the fixed step 0.05 s: settle 23-198 s,
    # steady error 0.2-0.4 m (tangent, PD-like), 1.7 m (sliding mode: its chattering, which halves
    # with the step). The bang-bang law's settle times to 1 % converge at first order in the step
    # (measured at dt .. dt/32 between successive steps: 2.5-31, 1.4-4.2, 1.0-1.5, 0.5-0.6,
    # 0.3 s against the 0.5 s sample), so the refinement flags most of its runs; tangent and PD-like agree at dt
    ds = simulate(scenario(law, {"kind": "differentiator"}, direction=direction))
    assert_converged(ds, tol=0.01, settle=250.0, step_flag_ok=law == "sliding_mode")


@pytest.mark.parametrize("law", RANGE_ONLY)
def test_range_only_laws_converge_with_the_paper_observer(law):
    # the paper's observer at alpha = 3 (its fastest local rate, docs/theory.md §3); measured settle
    # 47-188 s, steady error 1.6 m (sliding mode), < 0.01 m (tangent, PD-like)
    # (the bang-bang law: the settle time of two far starts is not resolved to a sample at dt / 16,
    # e.g. 127.0, 138.9, 143.1, 144.4 s at dt/4 .. dt/32: flagged, see above)
    ds = simulate(scenario(law, {"kind": "luenberger", "alpha": 3.0}, horizon=600.0))
    assert_converged(ds, tol=0.01, settle=300.0, step_flag_ok=law == "sliding_mode")


@pytest.mark.parametrize("law, mean_tol, max_tol", [
    ("sliding_mode", 0.12, 0.20),  # measured mean 0.07 R, max 0.11 R
    ("tangent", 0.015, 0.03),      # measured mean 0.0042 R, max 0.013 R
    ("pd_like", 0.015, 0.03),      # measured mean 0.0069 R, max 0.017 R
])
@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_range_only_laws_on_a_noisy_10hz_range_sensor(law, direction, mean_tol, max_tol):
    ds = simulate(scenario(law, {"kind": "differentiator"}, direction=direction, sensor=NOISY))
    assert np.isfinite(ds.x.values).all() and np.isfinite(ds.zhat.values).all()
    # converged or not (or, behind the discontinuous differentiator, a settle time not resolved
    # over the step: docs/theory.md §6.1), never diverged / non-finite
    assert set(ds.status.values) <= {0, 1, NOT_STEP_CONVERGED}
    assert np.all(ds.steady_mean_abs_radius_error.values <= mean_tol * R)
    assert np.all(ds.steady_max_abs_radius_error.values <= max_tol * R)


def test_sliding_mode_noise_acts_like_a_boundary_layer_outward():
    # with noise on rho', the mean of sgn(S) is smaller than sgn(S): the vehicle settles outside the
    # circle (mean error > 0), while the smooth laws stay centred
    sl = simulate(scenario("sliding_mode", {"kind": "differentiator"}, sensor=NOISY))
    tg = simulate(scenario("tangent", {"kind": "differentiator"}, sensor=NOISY))
    win = sl.time.values > 250.0
    assert np.mean(sl.circle_dist.values[:, win]) > 0.04 * R
    assert abs(np.mean(tg.circle_dist.values[:, win])) < 0.005 * R


# --- the CW mirror ------------------------------------------------------------------------------

@pytest.mark.parametrize("law, observer", [(law, "state_feedback") for law in ALL_LAWS]
                         + [(law, "differentiator") for law in RANGE_ONLY])
def test_cw_is_the_mirror_of_ccw(law, observer):
    ccw = simulate(scenario(law, {"kind": observer}, horizon=150.0))
    cw = simulate(scenario(law, {"kind": observer}, horizon=150.0, direction="cw",
                           initial=mirrored(STARTS)))
    np.testing.assert_allclose(cw.circle_dist.values, ccw.circle_dist.values, atol=1e-6)
    np.testing.assert_allclose(cw.u.values, -ccw.u.values, atol=1e-6)
    np.testing.assert_allclose(cw.y.values, -ccw.y.values, atol=1e-6)


@pytest.mark.parametrize("law", ["tangent", "pd_like", "l1", "vector_field", "gvf"])
def test_engine_agrees_with_the_reference_integrator(law):
    # the same compiled law through solve_ivp (DOP853, tight tolerances); the laws have kinks
    # (saturations, the L1 capture/circle switch, the tangent law's u = 0 inside r_s), so RK4 is
    # not 4th order across them: measured 0.02 mm-0.6 mm, 19 mm for the tangent law's jump
    sc = scenario(law, {"kind": "state_feedback"}, horizon=100.0,
                  initial={"position": [[-1000.0, 400.0], [60.0, -30.0]], "heading": [0.0, 45.0]})
    a, b = simulate(sc), simulate(sc, integrator="reference")
    assert np.abs(a.x.values - b.x.values).max() < 0.05
    assert np.abs(a.y.values - b.y.values).max() < 0.05


# --- what each law reads ------------------------------------------------------------------------

def _packed(law, **params):
    cfg = Scenario().replace(guidance={"law": law, "radius": R, **params}).guidance
    return cfg.pack(Normalisation(R, 22.35), R / R_MIN)


@pytest.mark.parametrize("law", RANGE_ONLY)
@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_range_only_laws_read_only_rho_and_rho_dot(law, direction, rng):
    kind, p = _packed(law, direction=direction)
    for _ in range(200):
        rho, drho = rng.uniform(0.0, 4.0), rng.uniform(-1.0, 1.0)
        z1, z2 = rho * rho, rho * drho
        ref = gd.control(kind, p, z1, z2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        other = gd.control(kind, p, z1, z2, *rng.normal(size=6))  # z3, truth and time ignored
        assert other == ref
        assert abs(ref) <= p[2]


@pytest.mark.parametrize("law", FULL_STATE)
def test_full_state_laws_ignore_the_observer(law):
    a = simulate(scenario(law, {"kind": "state_feedback"}, horizon=100.0))
    b = simulate(scenario(law, {"kind": "luenberger", "alpha": 3.0}, horizon=100.0))
    np.testing.assert_array_equal(a.x.values, b.x.values)
    np.testing.assert_array_equal(a.u.values, b.u.values)


# --- the laws' own claims -----------------------------------------------------------------------

def test_sliding_mode_boundary_layer_trades_chattering_for_a_steady_offset():
    # on the circle sat(S/ε) umax = 1/ρ and ρ' = 0, so the offset e = ρ - 1 solves
    # e (1 + e) = ε / (γ umax)
    eps, gamma = 0.05, 1.0
    sgn = simulate(scenario("sliding_mode", {"kind": "state_feedback"}))
    bl = simulate(scenario("sliding_mode", {"kind": "state_feedback"}, params={"eps": eps, "gamma": gamma}))
    c = eps / (gamma * R / R_MIN)
    e = (-1.0 + math.sqrt(1.0 + 4.0 * c)) / 2.0
    np.testing.assert_allclose(bl.final_radius_error.values, e * R, rtol=1e-3)
    # the bang-bang law is saturated all the time (its chattering is mostly inside the RK4 stages,
    # so the engine's sign_changes, sampled at the steps, undercounts it); the boundary layer only
    # saturates during the approach
    T = sgn.t_end.values
    np.testing.assert_allclose(sgn.saturated_time.values, T, rtol=1e-3)
    assert np.all(bl.saturated_time.values < 0.5 * T)
    assert np.all(bl.effort.values < 0.6 * sgn.effort.values)


def test_sliding_mode_has_a_trap_inside_the_circle():
    # documented limitation: on the max-rate circle of radius r_min about the target, flown in the
    # wrong direction, ρ' = 0 and S = χ(r_min/R - 1) < 0, so u = -umax for ever
    ds = simulate(scenario("sliding_mode", {"kind": "state_feedback"}, horizon=300.0,
                           initial={"position": [R_MIN, 0.0], "heading": -90.0}))
    assert ds.status.values[0] == 1
    np.testing.assert_allclose(ds.circle_dist.values[0], R_MIN - R, atol=1e-3 * R)
    assert ds.sign_changes.values[0] == 0


@pytest.mark.parametrize("k", [1.5, 3.0])
def test_tangent_law_flies_the_loiter_radius_for_any_gain(k):
    # r_s = R sqrt(1 - 1/k²): the flown radius sqrt(r_s² + 1/k²) is the loiter radius
    kind, p = _packed("tangent", k=k)
    assert math.hypot(p[5], 1.0 / k) == pytest.approx(1.0, rel=1e-12)
    ds = simulate(scenario("tangent", {"kind": "state_feedback"}, horizon=500.0, params={"k": k}))
    assert_converged(ds, tol=0.01, settle=400.0)


def _aligned_start(law, radius, frac=0.05):
    """A start at ``frac`` of the radius from the target, heading along the law's field."""
    rho = frac
    if law == "vector_field":
        heading = math.pi - 2.0 * math.atan(1.0 / rho)
    else:  # gvf, k_e = 1
        heading = 0.5 * math.pi + math.atan(rho * rho - 1.0)
    return {"position": [frac * radius, 0.0], "heading": math.degrees(heading)}


def _field_error(ds, law):
    xt, yt = ds.xt.values, ds.yt.values
    rho = np.hypot(xt, yt)
    if law == "vector_field":
        err = np.arctan2(yt, xt) + np.pi - 2.0 * np.arctan(1.0 / rho)
    else:
        err = np.arctan2(yt, xt) + 0.5 * np.pi + np.arctan(rho * rho - 1.0)
    return np.abs((err + np.pi) % (2 * np.pi) - np.pi)


@pytest.mark.parametrize("law", ["vector_field", "gvf"])
def test_field_turn_rate_feedforward_is_exact(law):
    # started on the field, the analytic θ_d' keeps the heading on it (no heading error builds up)
    # (the GVF is singular at the target and asks for more than umax near it: start it at R/2)
    radius = 4.4 * R_MIN
    ds = simulate(scenario(law, {"kind": "state_feedback"}, horizon=400.0, radius=radius,
                           initial=_aligned_start(law, radius, 0.05 if law == "vector_field" else 0.5)))
    assert ds.saturated_time.values[0] == 0.0
    assert _field_error(ds, law).max() < 1e-8  # measured 6e-10 (vector field), 7e-12 (GVF)
    assert ds.status.values[0] == 0


def test_vector_field_is_flyable_everywhere_only_above_four_min_turn_radii():
    # along the field θ_d' = 4 R³ v / (ρ² + R²)²: 4 v/R at the target, v/R on the circle
    peak = 4.0 / (1.0 + 0.05**2) ** 2
    wide = simulate(scenario("vector_field", {"kind": "state_feedback"}, horizon=200.0, radius=4.4 * R_MIN,
                             initial=_aligned_start("vector_field", 4.4 * R_MIN)))
    assert wide.max_abs_u.values[0] == pytest.approx(peak, rel=1e-6)
    assert wide.saturated_time.values[0] == 0.0
    narrow = simulate(scenario("vector_field", {"kind": "state_feedback"}, horizon=200.0, radius=2.0 * R_MIN,
                               initial=_aligned_start("vector_field", 2.0 * R_MIN)))
    assert narrow.saturated_time.values[0] > 0.0
    assert narrow.status.values[0] == 0  # it saturates near the target but still converges


def test_l1_period_is_physical():
    kind, p = Scenario().replace(guidance={"law": "l1", "radius": R, "period": "0.5 min"}).guidance.pack(
        Normalisation(R, 20.0), 2.0)
    assert kind == gd.l1.L1
    assert p[4] == pytest.approx(30.0 / (R / 20.0))
    assert p[5] == 0.75


# --- the super-twisting differentiator ----------------------------------------------------------

def test_differentiator_config_and_state():
    d = obs.SuperTwistingDifferentiator()
    assert (d.lambda1, d.lambda2) == (1.5, 1.1)
    kind, p = d.pack(Normalisation(R, 22.35))
    assert kind == obs.DIFFERENTIATOR and obs.n_states(kind) == 2
    assert p[0] == pytest.approx(1.5 * math.sqrt(d.lipschitz)) and p[1] == pytest.approx(1.1 * d.lipschitz)
    e0 = d.initial_state(np.array([[4.0, -1.0, 0.5], [9.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(e0, [[2.0, -0.5], [3.0, 0.0], [0.0, 0.0]])
    assert d.stiffness(2.0).size == 0
    z = obs.estimate(kind, p, np.array([2.0, -0.5]), 0.0, 0.0, 0.0)
    assert z == (4.0, -1.0, 0.0)  # (ρ², ρρ', nothing on y~)


def test_differentiator_recovers_the_range_rate():
    # exact continuous range: after the finite-time transient ŵ2 tracks ρ' to the discretisation's
    # chattering, O(L h) (measured 0.013 with h = 0.0056 R/v, L = 4)
    ds = simulate(scenario("tangent", {"kind": "differentiator"}))
    rho = np.sqrt(ds.z.values[..., 0])
    rate = ds.z.values[..., 1] / rho
    est = ds.zhat.values[..., 1] / np.sqrt(ds.zhat.values[..., 0])
    late = ds.time.values > 150.0
    assert np.abs(est - rate)[:, late].max() < 0.03
    assert np.abs(np.sqrt(ds.zhat.values[..., 0]) - rho)[:, late].max() < 1e-3


def test_differentiator_in_a_scenario_file_section():
    sc = Scenario().replace(observer={"kind": "differentiator", "lipschitz": 6.0})
    assert isinstance(sc.observer, obs.SuperTwistingDifferentiator)
    assert Scenario().replace(**{"observer": sc.observer}).observer == sc.observer


# --- validation -----------------------------------------------------------------------------------

@pytest.mark.parametrize("law, params, field", [
    ("sliding_mode", {"gamma": 0.0}, "guidance.gamma"),
    ("sliding_mode", {"delta": -1.0}, "guidance.delta"),
    ("sliding_mode", {"eps": -0.1}, "guidance.eps"),
    ("sliding_mode", {"gamma": 2.0, "delta": 0.5}, "gamma\\*delta"),
    ("tangent", {"k": 1.0}, "guidance.k"),
    ("pd_like", {"kd": 0.0}, "guidance.kd"),
    ("pd_like", {"kp": -1.0}, "guidance.kp"),
    ("pd_like", {"c": 1.5}, "guidance.c"),
    ("pd_like", {"kd": 1.2, "c": 0.5}, "kd \\(1.2\\) must exceed 1 \\+ c"),
    ("l1", {"period": 0.0}, "guidance.period"),
    ("l1", {"period": "17 m"}, "guidance.period"),
    ("l1", {"damping": 0.0}, "guidance.damping"),
    ("vector_field", {"k_theta": -2.0}, "guidance.k_theta"),
    ("gvf", {"k_e": 0.0}, "guidance.k_e"),
    ("gvf", {"k_n": float("nan")}, "guidance.k_n"),
    ("tangent", {"gain": 2.0}, "guidance.gain: unknown key"),
])
def test_bad_law_parameter_names_the_field(law, params, field):
    with pytest.raises(ConfigError, match=field):
        Scenario().replace(guidance={"law": law, "radius": R, **params})


@pytest.mark.parametrize("params, field", [
    ({"lambda1": 0.0}, "observer.lambda1"),
    ({"lambda2": -1.0}, "observer.lambda2"),
    ({"lipschitz": 0.0}, "observer.lipschitz"),
    ({"lipschitz": float("inf")}, "observer.lipschitz"),
    ({"alpha": 3.0}, "observer.alpha: unknown key"),
])
def test_bad_differentiator_parameter_names_the_field(params, field):
    with pytest.raises(ConfigError, match=field):
        Scenario().replace(observer={"kind": "differentiator", **params})
