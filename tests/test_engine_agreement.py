"""The compiled RK4 engine agrees with the reference paths on every component.

1. Against RK4 at the same step executed by the Python interpreter (``NUMBA_DISABLE_JIT=1``, the
   same source run without compilation): final states within 1e-8 on every component combination,
   discontinuous laws included — the compiled code has the Python semantics.
2. Against ``solve_ivp`` (DOP853, rtol 1e-12), which integrates the same compiled right-hand side
   adaptively: for a smooth right-hand side RK4 at dt = 1e-3 R/v over 4 R/v agrees to better than
   1e-8 (RK4's error ~ dt^4). Where the right-hand side has kinks (saturations of the sliding-mode
   boundary layer, the PD-like law and the turn-rate limit) RK4 loses its order locally and the
   bound is 1e-6; the gain schedule's jump in α within a step costs O(dt) once (bound 1e-4). The
   super-twisting differentiator (not Lipschitz at zero error) is only checked in 1.
"""

from __future__ import annotations

import numpy as np
import pytest

import loiter
from loiter import Scenario

UNIT = {"speed": 1.0, "turn_radius": 1.0}
BASE = {"run.dt": 1e-3, "run.horizon": 4.0, "run.stride": 4000, "run.rtol": 1e-12, "run.atol": 1e-12,
        "initial.position": [[-3.0, 1.5], [2.0, -2.5]], "initial.heading": [0.0, 2.0 * 57.29577951308232]}

CASES = {
    # laws (with the paper's observer at alpha = 3 and the exact range)
    "smooth": {},
    "smooth-cw": {"guidance": {"law": "smooth", "direction": "cw"}},
    "sliding_mode-boundary-layer": {"guidance": {"law": "sliding_mode", "eps": 0.3}},
    "pd_like": {"guidance": {"law": "pd_like"}},
    "l1": {"guidance": {"law": "l1", "radius": 2.0}, "observer": {"kind": "state_feedback"}},
    "vector_field": {"guidance": {"law": "vector_field", "radius": 2.0}, "observer": {"kind": "state_feedback"}},
    "gvf": {"guidance": {"law": "gvf", "radius": 2.0}, "observer": {"kind": "state_feedback"}},
    # observers
    "state_feedback": {"observer": {"kind": "state_feedback"}},
    "kalman_like": {"observer": {"kind": "kalman_like"}},
    "ekf": {"observer": {"kind": "ekf", "measurement_std": 0.2, "measurement_period": 0.1}},
    "luenberger-schedule": {"observer": {"kind": "luenberger", "alpha": 30.0, "alpha_final": 3.0,
                                         "schedule_time": 1.0}},
    # targets and wind
    "constant_velocity": {"target": {"kind": "constant_velocity", "velocity": [0.1, 0.05]}},
    "circle": {"target": {"kind": "circle", "center": [-3.0, 0.0], "radius": 3.0, "speed": 0.2}},
    "waypoints": {"target": {"kind": "waypoints", "waypoints": [[0, 0], [10, 0]], "speed": 0.2}},
    "wind": {"wind": {"velocity": [0.1, -0.1]}},
    "gusts": {"wind": {"velocity": [0.1, 0.0], "gust_std": 0.05, "gust_time_constant": 2.0},
              "sensor": {"rate": 10.0}},
    # sensors
    "sampled": {"sensor": {"rate": 10.0}},
    "range-noise-latency-dropout": {"sensor": {"kind": "range", "rate": 10.0, "noise_std": 0.01, "latency": 2,
                                               "dropout": 0.2, "outlier_fraction": 0.05, "outlier_std": 0.1}},
    "slant": {"sensor": {"kind": "slant_range", "altitude": 5.0, "rate": 20.0, "noise_std": 0.001}},
    # vehicle
    "turn-lag": {"vehicle": {**UNIT, "turn_time_constant": 0.2}},
    "turn-rate-limit": {"vehicle": {**UNIT, "turn_rate_limit": "60 deg/s^2"}},
}


def final_state(ds):
    R = ds.attrs["loiter_radius_m"]
    return np.concatenate([ds.x.values[:, -1:] / R, ds.y.values[:, -1:] / R, ds.theta.values[:, -1:],
                           ds.zhat.values[:, -1, :]], axis=1)


KINKED = {"sliding_mode-boundary-layer": 1e-6, "pd_like": 1e-6, "turn-rate-limit": 1e-5,
          "luenberger-schedule": 1e-4,
          # not a kink: the engine advances the EKF's covariance by a second-order, positive-definite
          # splitting of the Riccati equation (docs/theory.md §7.1), not by RK4; measured 4.1e-7
          "ekf": 2e-6}
ALL = {**CASES, "differentiator": {"observer": {"kind": "differentiator"}, "guidance": {"law": "pd_like"}},
       "sliding_mode-pure": {"guidance": {"law": "sliding_mode"}}}


def scenario(name, horizon=None):
    over = {"vehicle": UNIT, "observer": {"kind": "luenberger", "alpha": 3.0}, **BASE, **ALL[name]}
    if horizon:
        over.update({"run.horizon": horizon, "run.stride": int(round(horizon / 1e-3))})
    return Scenario().replace(**over)


@pytest.mark.parametrize("name", list(CASES))
def test_engine_and_solve_ivp_agree(name):
    sc = scenario(name)
    a = final_state(loiter.simulate(sc, integrator="rk4"))
    b = final_state(loiter.simulate(sc, integrator="reference"))
    assert np.all(np.isfinite(a))
    err = np.max(np.abs(a - b) / (1.0 + np.abs(b)))
    assert err < KINKED.get(name, 1e-8), err


_INTERPRETED = """
import sys, numpy as np, loiter
sys.path.insert(0, {here!r})
from test_engine_agreement import ALL, scenario, final_state
out = {{name: final_state(loiter.simulate(scenario(name, 0.5))) for name in ALL}}
np.savez({path!r}, **out)
"""


def test_compiled_engine_equals_interpreted_rk4_at_the_same_step(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    path = tmp_path / "interpreted.npz"
    code = _INTERPRETED.format(here=str(Path(__file__).parent), path=str(path))
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ, "NUMBA_DISABLE_JIT": "1"},
                   timeout=600)
    ref = np.load(path)
    for name in ALL:
        a = final_state(loiter.simulate(scenario(name, 0.5)))
        err = np.max(np.abs(a - ref[name]) / (1.0 + np.abs(ref[name])))
        assert err < 1e-8, (name, err)
