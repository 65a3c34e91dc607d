"""to_nlsys: the closed loop as a python-control NonlinearIOSystem, round-tripped against simulate()."""

from __future__ import annotations

import numpy as np
import pytest

import loiter
from loiter.analysis.nlsys import INPUTS, OUTPUTS, initial_state, state_names, to_nlsys
from loiter.errors import ConfigError

control = pytest.importorskip("control")


def _response(sc, ds):
    norm = sc.normalisation()
    res = control.input_output_response(to_nlsys(sc), ds.time.values / norm.time, 0.0, initial_state(sc)[0],
                                        return_states=True, solve_ivp_method="DOP853",
                                        solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-12})
    L = norm.length
    pos = np.max(np.hypot(res.states[0] - ds.x.values[0] / L, res.states[1] - ds.y.values[0] / L))
    zhat = np.max(np.abs(res.outputs[1:4] - ds.zhat.values[0].T))
    u = np.max(np.abs(res.outputs[4] - ds.u.values[0]))
    rng = np.max(np.abs(res.outputs[0] - np.hypot(ds.x.values[0], ds.y.values[0]) / L))
    return pos, zhat, u, rng


@pytest.mark.parametrize("observer", [{"kind": "luenberger", "alpha": 3.0}, {"kind": "ekf"}])
def test_input_output_response_is_simulate(observer):
    # continuous exact measurement, no noise; ~30 R/v from the paper's start. Against the reference
    # path (solve_ivp DOP853 at rtol 1e-10 on the same derivative) measured 1e-9 R (position) and
    # 1e-8 (estimate); against RK4 at dt = 0.05 s (with its step halving) 7e-6 R and 6e-5
    sc = loiter.Scenario().replace(observer=observer, **{"run.horizon": 150.0, "run.stride": 20})
    pos, zhat, u, rng = _response(sc, loiter.simulate(sc, integrator="reference"))
    assert pos < 1e-7 and zhat < 1e-6 and u < 1e-6 and rng < 1e-7
    if observer["kind"] == "luenberger":
        pos, zhat, u, rng = _response(sc, loiter.simulate(sc, integrator="rk4"))
        assert pos < 1e-4 and zhat < 1e-3 and u < 1e-4


def test_layout_and_inputs():
    sc = loiter.Scenario()
    sys = to_nlsys(sc)
    assert sys.ninputs == len(INPUTS) and sys.noutputs == len(OUTPUTS)
    assert tuple(sys.state_labels) == state_names(sc) == ("x", "y", "theta", "cos_theta", "sin_theta", "w",
                                                          "observer_0", "observer_1", "observer_2")
    x0 = initial_state(sc)[0]
    # a wind input moves the drone: dx/dt = cos θ + wind_x
    f0, f1 = sys.dynamics(0.0, x0, [0.0, 0.0]), sys.dynamics(0.0, x0, [0.1, -0.2])
    np.testing.assert_allclose(f1[:2] - f0[:2], [0.1, -0.2], atol=1e-15)
    y = sys.output(0.0, x0, [0.0, 0.0])
    assert y[0] == pytest.approx(np.hypot(*x0[:2]), rel=1e-15)


def test_refuses_discrete_processes():
    with pytest.raises(ConfigError, match="sensor.rate"):
        to_nlsys(loiter.Scenario().replace(sensor={"kind": "range", "rate": 5.0}))
    with pytest.raises(ConfigError, match="gust_std"):
        to_nlsys(loiter.Scenario().replace(**{"wind.gust_std": 1.0}))
