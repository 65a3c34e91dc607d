"""The closed loop as a python-control ``NonlinearIOSystem``: :func:`to_nlsys`.

For users of python-control, who take the loop into their own tools (simulation with
``control.input_output_response``, operating points with ``control.find_operating_point``,
linearisation with ``control.linearize``, interconnection with other systems). The right-hand side
is the engine's own (:func:`loiter.engine.derivative`, called through
:func:`loiter.analysis.linearize.engine_derivative`), so the system is the loop :func:`loiter.simulate`
integrates, for the scenario's target, observer and law (a custom law too).

Design
------
* **Time and units**: normalised, as in the engine: lengths in loiter radii ``R``, time in ``R/v``
  (``scenario.normalisation()`` converts).
* **States**: the engine's state, ``x, y`` (world position), ``theta`` (heading, integrated for the
  record), ``cos_theta, sin_theta`` (the heading vector the right-hand side uses), ``w`` (the flown
  turn rate; constant and unused without a turn lag), then the observer's states (``observer_0``, ...;
  the paper's observer: ``ẑ1, ẑ2, ẑ3``). :func:`initial_state` gives the scenario's starts.
* **Inputs**: ``wind_x, wind_y``, a wind added to the scenario's steady one (world frame, normalised
  by the airspeed); zero inputs are the scenario itself.
* **Outputs**: ``range`` (``ρ``, loiter radii), ``zhat1, zhat2, zhat3`` (the estimate the law reads:
  the truth for state feedback) and ``u`` (the commanded turn rate).
* **Measurement**: continuous and exact (``s = ρ²``). Sampling, noise, latency, dropouts and gusts are
  discrete processes of the engine's clock, not part of an ODE: a scenario with any of them is
  refused (fly it with :func:`loiter.simulate`).
"""

from __future__ import annotations

import numpy as np

from .. import engine, observers
from ..errors import ConfigError
from ..guidance import CustomLaw
from ..scenario import Scenario
from .linearize import engine_derivative

INPUTS = ("wind_x", "wind_y")
OUTPUTS = ("range", "zhat1", "zhat2", "zhat3", "u")


def _prepared(scenario, guidance):
    from ..simulate import Prepared, _custom_engine

    sc = Scenario() if scenario is None else scenario
    if not isinstance(sc, Scenario):
        raise ConfigError(f"scenario: expected a loiter.Scenario, got {type(sc).__name__}")
    if not sc.sensor.continuous:
        raise ConfigError(f"sensor.rate = {sc.sensor.rate:g} Hz: to_nlsys is the loop with the continuous, exact "
                          "measurement (sensor.rate = 0); a sampled sensor is flown by loiter.simulate")
    if sc.wind.kind != "steady":
        raise ConfigError(f"wind.kind = {sc.wind.kind!r}: to_nlsys takes the steady wind only (its velocity "
                          "and the inputs wind_x, wind_y)")
    if sc.wind.gust_std != 0.0:
        raise ConfigError("wind.gust_std: gusts are a discrete process of the engine; to_nlsys needs 0 "
                          "(feed a wind through the inputs wind_x, wind_y instead)")
    pre = Prepared(sc, guidance)
    law = pre.guidance
    deriv = _custom_engine(law, pre)[1] if isinstance(law, CustomLaw) else engine.derivative
    return pre, deriv


def state_names(scenario: Scenario | None = None) -> tuple[str, ...]:
    """Names of the states of :func:`to_nlsys` (the engine's layout)."""
    sc = Scenario() if scenario is None else scenario
    ek, _ = sc.observer.pack(sc.normalisation())
    return ("x", "y", "theta", "cos_theta", "sin_theta", "w") + tuple(
        f"observer_{j}" for j in range(int(observers.n_states(ek))))


def initial_state(scenario: Scenario | None = None, *, guidance=None) -> np.ndarray:
    """The scenario's starts as states of :func:`to_nlsys`, shape ``(runs, states)``."""
    pre, _ = _prepared(scenario, guidance)
    return pre.y0[:, :engine.IE + int(observers.n_states(pre.ek))].copy()


def to_nlsys(scenario: Scenario | None = None, *, guidance=None, name: str = "loiter"):
    """The closed loop of ``scenario`` as a ``control.NonlinearIOSystem`` (module docstring).

    Parameters
    ----------
    scenario : Scenario, optional
        Default: the paper's HALE example. Continuous sensor, no gusts.
    guidance : CustomLaw, optional
        A custom law instead of ``scenario.guidance``.
    name : str
        The system's name in python-control.
    """
    try:
        import control
    except ImportError as exc:  # pragma: no cover - python-control is in the test extra
        raise ConfigError("to_nlsys needs python-control (pip install control)") from exc
    pre, deriv = _prepared(scenario, guidance)
    ne = int(observers.n_states(pre.ek))
    ns = engine.IE + ne

    def updfcn(t, x, u, params=None):
        w = np.zeros(2) if u is None or np.size(u) == 0 else np.asarray(u, float).ravel()
        return engine_derivative(pre, deriv, float(t), np.asarray(x, float), w[0], w[1])[0]

    def outfcn(t, x, u, params=None):
        x = np.asarray(x, float)
        w = np.zeros(2) if u is None or np.size(u) == 0 else np.asarray(u, float).ravel()
        _, cmd, xt, yt, rho2 = engine_derivative(pre, deriv, float(t), x, w[0], w[1])
        z = observers.estimate(pre.ek, pre.ep[0], x[engine.IE:], rho2, xt, yt)
        return np.array([np.sqrt(rho2), *z, cmd])

    states = state_names(pre.scenario)
    assert len(states) == ns
    return control.nlsys(updfcn, outfcn, inputs=list(INPUTS), outputs=list(OUTPUTS), states=list(states),
                         name=name, dt=0)
