"""The moving-target observers in the batch engine: RK4 against the ``solve_ivp`` reference path,
the fixed-kinds kernel against the generic one, both forms (continuous, and continuous–discrete
with its update at the samples), the refusal of the frame the engine cannot fly, and the shipped
scenario. Normalised unit vehicle (airspeed 1 m/s, turn radius 1 m) unless said."""

from __future__ import annotations

import numpy as np
import pytest

import loiter
from loiter import Scenario, engine
from loiter.engine.layout import MET_OUTLIERS
from loiter.errors import ConfigError
from loiter.simulate import Prepared

UNIT = {"speed": 1.0, "turn_radius": 1.0}
BASE = {"vehicle": UNIT, "run.dt": 1e-3, "run.horizon": 4.0, "run.stride": 4000, "run.rtol": 1e-12,
        "run.atol": 1e-12, "initial.position": [[-3.0, 1.5], [2.0, -2.5]], "initial.heading": [0.0, 114.59],
        "target": {"kind": "constant_velocity", "velocity": [0.2, -0.1]}, "guidance": {"law": "fast"}}

MODELS = {"constant_velocity": 36, "constant_acceleration": 78}


def scenario(model, **over):
    return Scenario().replace(**{**BASE, "observer": {"kind": "moving_target", "target_model": model}, **over})


def final_state(ds):
    R = ds.attrs["loiter_radius_m"]
    return np.concatenate([ds.x.values[:, -1:] / R, ds.y.values[:, -1:] / R, ds.theta.values[:, -1:],
                           ds.zhat.values[:, -1, :]], axis=1)


@pytest.mark.parametrize("model, weave", [("constant_velocity", 0.0), ("constant_velocity", 0.5),
                                          # slow: the 12-state lift's DOP853 reference at rtol 1e-12
                                          pytest.param("constant_acceleration", 0.5, marks=pytest.mark.slow)])
def test_engine_and_solve_ivp_agree_on_the_moving_target_observers(model, weave):
    """RK4 at dt = 1e-3 R/v and DOP853 (rtol 1e-12) on the same compiled right-hand side, over 4 R/v
    from two starts, the fast law flown relative to the estimated target. Without the weave the
    right-hand side has kinks only (the fast law's and the turn limit's saturations, the cap on the
    estimated speed), where RK4 loses its order locally: the bound of the other kinked laws, 1e-6
    (tests/test_engine_agreement.py). The weave switches on and off where the velocity information
    crosses its threshold — a jump of the command within a step, which costs O(dt) once: the bound
    of the gain schedule's jump, 1e-4."""
    sc = scenario(model, observer={"kind": "moving_target", "target_model": model, "weave_amplitude": weave})
    assert Prepared(sc).width == engine.state_width(MODELS[model])
    a = final_state(loiter.simulate(sc, integrator="rk4"))
    b = final_state(loiter.simulate(sc, integrator="reference"))
    assert np.all(np.isfinite(a))
    err = np.max(np.abs(a - b) / (1.0 + np.abs(b)))
    assert err < (1e-4 if weave > 0 else 1e-6), err


def _fly(kernel, a, n):
    rec = np.full((n, a.n_steps // a.stride + 1, engine.N_REC), np.nan)
    met = np.full((n, engine.N_MET), np.nan)
    st = np.zeros(n, np.int8)
    kernel(a, rec, met, st)
    return rec, met, st


def test_fixed_kinds_kernel_flies_the_moving_target_observer_like_the_generic_one():
    """The kernel compiled for the kinds (the lanes vectorised across runs) and the generic kernel give
    the same numbers, bitwise, on 20 starts of the constant-velocity observer."""
    n = 20
    rng = np.random.default_rng(5)
    sc = scenario("constant_velocity", **{"initial.position": rng.uniform(-4, 4, (n, 2)).tolist(),
                                          "initial.heading": 30.0, "run.horizon": 20.0, "run.dt": 0.01,
                                          "run.stride": 100})
    _same_on_both_kernels(sc, n)


def _same_on_both_kernels(sc, n):
    """The recordings, metrics and statuses of ``sc``'s ``n`` runs on the generic kernel, asserted
    bitwise equal to the fixed-kinds kernel's and finite at the end."""
    pre = Prepared(sc)
    a = pre.args(pre.y0, np.arange(n))
    generic = _fly(engine.kernel(a.tk, a.ek, a.lk, 0, fixed_kinds=False, width=pre.width), a, n)
    fixed = _fly(engine.kernel(a.tk, a.ek, a.lk, 0, fixed_kinds=True, width=pre.width), a, n)
    for x, y in zip(generic, fixed):
        assert np.array_equal(x, y, equal_nan=True)
    assert np.isfinite(generic[0][:, -1]).all()
    return generic


#: a noise-free sampled range for the continuous–discrete form: 10 samples per R/v (100 engine steps)
SAMPLED = {"sensor.kind": "squared_range", "sensor.rate": 10.0}


@pytest.mark.parametrize("model", ["constant_velocity",
                                   pytest.param("constant_acceleration", marks=pytest.mark.slow)])
def test_engine_and_solve_ivp_agree_on_the_continuous_discrete_form(model):
    """The continuous–discrete form: prediction between the samples, the update at each one that
    arrives. The lanes update the state at the tick that delivers a sample, the reference path
    (DOP853 between ticks) at the same tick with the same compiled update: the paths differ by the
    integrator between ticks only, so the bound is the continuous form's, 1e-6. The update does act
    (the final state differs from the same flight in the continuous form by far more)."""
    obs = {"kind": "moving_target", "target_model": model, "weave_amplitude": 0.0}
    sc = scenario(model, observer={**obs, "form": "continuous_discrete"}, **SAMPLED)
    a = final_state(loiter.simulate(sc, integrator="rk4"))
    b = final_state(loiter.simulate(sc, integrator="reference"))
    assert np.all(np.isfinite(a))
    err = np.max(np.abs(a - b) / (1.0 + np.abs(b)))
    assert err < 1e-6, err
    c = final_state(loiter.simulate(scenario(model, observer=obs, **SAMPLED), integrator="rk4"))
    assert np.max(np.abs(a - c) / (1.0 + np.abs(c))) > 1e3 * max(err, 1e-12)


def test_fixed_kinds_kernel_flies_the_continuous_discrete_form_like_the_generic_one():
    """The update at the samples in the kernel compiled for the kinds and in the generic one: bitwise
    the same, on 20 starts with a noisy 10 Hz range, a sample of latency, dropouts and outliers
    behind the range gate."""
    n = 20
    rng = np.random.default_rng(7)
    sc = scenario("constant_velocity", **{"initial.position": rng.uniform(-4, 4, (n, 2)).tolist(),
                                          "initial.heading": 30.0, "run.horizon": 20.0, "run.dt": 0.01,
                                          "run.stride": 100, "sensor.kind": "range", "sensor.rate": 10.0,
                                          "sensor.noise_std": 0.02, "sensor.latency": 1, "sensor.dropout": 0.1,
                                          "sensor.outlier_fraction": 0.05, "sensor.outlier_std": 1.0},
                  observer={"kind": "moving_target", "form": "continuous_discrete", "gate": 0.2})
    generic = _same_on_both_kernels(sc, n)
    assert generic[1][:, MET_OUTLIERS].sum() > 0  # the gate had outliers to reject


def test_the_engine_refuses_the_world_frame_in_one_line():
    sc = Scenario().replace(**{**BASE, "observer": {"kind": "moving_target", "frame": "world"}})
    with pytest.raises(ConfigError, match="observer.frame"):
        Prepared(sc)


def test_the_continuous_discrete_form_needs_a_sampled_range():
    """No samples, no updates: the form on the exact continuous range is refused, naming the fields."""
    with pytest.raises(ConfigError) as exc:
        scenario("constant_velocity", observer={"kind": "moving_target", "form": "continuous_discrete"})
    assert "observer.form" in str(exc.value) and "sensor.rate" in str(exc.value)


def test_other_observers_keep_the_width_of_fifteen():
    assert Prepared(Scenario()).width == 15


@pytest.mark.slow
def test_shipped_scenario_holds_the_documented_steady_error():
    """docs/moving-target.md: the shipped scenario (0.3 v, noisy 10 Hz range, one far start) in the
    batch engine: converged at the scenario's step, steady mean |ρ - R| 0.246 m."""
    from loiter.scenario import load_scenario
    from loiter.shipped import resolve_scenario

    ds = loiter.simulate(load_scenario(resolve_scenario("moving-target-estimated")))
    assert ds["dt_used"].values[0] == pytest.approx(0.025)  # seconds: no re-run at a smaller step
    assert ds["steady_mean_abs_radius_error"].values[0] == pytest.approx(0.246, abs=0.01)  # metres


@pytest.mark.slow
def test_the_kernel_speed_benchmark_keeps_its_json_contract():
    """benchmarks/moving_target.py (docs/moving-target.md, "The fixed-kinds kernel's speed"): on a
    tiny problem, the three loops' speeds, the fractions of the paper loop's and the runs re-flown at
    a smaller step (none: the starts are chosen so). Speed itself is not a test's business."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "moving_target.py"
    out = json.loads(subprocess.run([sys.executable, str(script), "--json", "--n", "4", "--steps", "20",
                                     "--repeats", "1"], capture_output=True, text=True, check=True,
                                    timeout=1800).stdout)
    assert set(out["steps_per_s"]) == {"paper", "moving_target_cv", "moving_target_ca", "moving_target_cj"}
    assert all(v > 0 for v in out["steps_per_s"].values())
    for k, f in out["fraction_of_paper_loop"].items():
        assert f == pytest.approx(out["steps_per_s"][k] / out["steps_per_s"]["paper"])
    assert out["observer_states"] == {"paper": 3, "moving_target_cv": 36, "moving_target_ca": 78, "moving_target_cj": 136}
    assert set(out["runs_rerun_at_a_smaller_step"].values()) == {0} and 1 <= out["n"] <= 4
    assert out["info"]["cpu_model"] and len(out["info"]["load_average"]) == 3
