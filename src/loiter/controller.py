"""An online controller: one range sample in, one turn-rate (and bank) command out.

:class:`Controller` runs a scenario's observer and guidance law in real time, one call per range
sample, for an airframe that flies the commands (a simulated 6-DOF aircraft, or an autopilot over a
link). It is built from the batch engine's own compiled functions — :func:`loiter.engine.rhs` (the
observer's rates, its estimate, the guidance law, the turn model), the engine's RK4 combinations
and the sensor's conversion to the squared range — so there is no second copy of any law or
observer: fed the same samples, it gives the engine's commands to round-off.

Between two calls the observer is integrated with the engine's RK4 step ``run.dt`` (whole steps,
then one shorter step for a remainder), the last range sample held, exactly as the engine holds a
sample between sensor ticks. The observer's input ``u`` (the flown turn rate) is

* by default the engine's model of the airframe: the command itself, re-evaluated along the
  integration (through the scenario's turn lag when ``vehicle.turn_time_constant`` is set);
* the measured turn rate when one is given (``turn_rate_measured``): held from the call that gave
  it until the next call, like the range. This is what a real airframe flies.

Units at the interface are physical (s, m, rad, rad/s); inside, the engine's normalisation (loiter
radius ``R``, airspeed ``v``). Laws and observers that read the true state (``l1``,
``vector_field``, ``gvf``, ``observer.kind = "state_feedback"``, ``estimate.mode = "truth"``), a
user's own law and the continuous (exact, unsampled) sensor are refused: an online controller has
only the range.

The moving-target observer (``observer.kind = "moving_target"``, docs/theory.md §9) runs as in the
engine — its body frame, the law flown relative to the estimated target motion, the approach weave
— since all of it is inside :func:`loiter.engine.rhs`; in its continuous–discrete form each range
sample that arrives is given to the observer's update (:func:`loiter.observers.sample_update`,
weighted by the sensor's period as in the engine) before the command is made. Its world frame,
which the engine does not fly, is refused by its ``pack``.

``to_dict()`` / :meth:`Controller.from_dict` carry the whole state as JSON-safe data; the round trip
is exact (floats are written in full by :mod:`json`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from . import engine, observers, sensor
from .observers import ekf
from .observers.ekf import covariance_step
from .engine.rhs import rhs
from .engine.tuples import axpy, load, rk4_sum, store
from ._jit import jit
from .errors import ConfigError
from .guidance import CustomLaw, gvf, l1, vector_field
from .scenario import Scenario, scenario_from_dict
from .units import G0
from .wind import N_PARAMS as WIND_PARAMS

#: where the EKF's six covariance entries sit in the state tuple
_P0, _P1 = engine.IE + ekf.X11, engine.IE + ekf.X11 + 6

#: laws that read the true relative position and velocity (not only the estimate)
TRUTH_LAWS = {l1.L1: "l1", vector_field.VECTOR_FIELD: "vector_field", gvf.GVF: "gvf"}
STATE_VERSION = 1


@jit
def _hold_covariance(ys, y, ek, ep, w, h):
    """The stage state ``ys`` with the EKF's covariance replaced as the lanes do
    (:func:`loiter.engine.lanes._hold_covariance`): ``P`` of the step's start ``y`` advanced over
    ``h`` by :func:`loiter.observers.ekf.covariance_step` with the stage's flown turn rate ``w``
    held. Every other observer: ``ys`` as it is.

    The rule is one, :func:`~loiter.observers.ekf.covariance_step`; this function and the lanes'
    differ only in where the state sits. Here it is an immutable tuple (a new tuple is returned);
    in the lanes it is six strided rows of the lane workspace, written in place. One function for
    both would make the lanes gather the stage state into a tuple and scatter it back at every
    stage (or this one write into an array), for six numbers whose step is already shared — so
    there are two, and a change of the rule goes into ``covariance_step``, which both call."""
    if ek == ekf.EKF:
        j = engine.IE + ekf.X11
        x = covariance_step(ep, y[j], y[j + 1], y[j + 2], y[j + 3], y[j + 4], y[j + 5], w, h)
        return ys[:_P0] + x + ys[_P1:]
    return ys


@jit
def _rk4_step(y, t, h, s_held, veh, tk, tp, wind, ek, ep, lk, lp, ns):
    """One RK4 step of the engine's right-hand side from the state tuple ``y`` at ``t``, step ``h``:
    the stages and combinations of the engine's lanes (``stage1`` … ``stage4``, the EKF's covariance
    held as there), the heading vector renormalised as there. Returns the new state tuple."""
    k1 = rhs(t, y, s_held, False, 0.0, 0.0, veh, tk, tp, wind, ek, ep, lk, lp)[0]
    ys = _hold_covariance(axpy(y, 0.5 * h, k1, ns), y, ek, ep, k1[engine.ITH], 0.5 * h)
    k2 = rhs(t + 0.5 * h, ys, s_held, False, 0.0, 0.0, veh, tk, tp, wind, ek, ep, lk, lp)[0]
    ys = _hold_covariance(axpy(y, 0.5 * h, k2, ns), y, ek, ep, k2[engine.ITH], 0.5 * h)
    k3 = rhs(t + 0.5 * h, ys, s_held, False, 0.0, 0.0, veh, tk, tp, wind, ek, ep, lk, lp)[0]
    ys = _hold_covariance(axpy(y, h, k3, ns), y, ek, ep, k3[engine.ITH], h)
    k4 = rhs(t + h, ys, s_held, False, 0.0, 0.0, veh, tk, tp, wind, ek, ep, lk, lp)[0]
    # the EKF's covariance of the step's end: the last stage state's (as the lanes' stage 4)
    yn = _hold_covariance(rk4_sum(y, h / 6.0, k1, k2, k3, k4, ns), y, ek, ep, k3[engine.ITH], h)
    nrm = 1.0 / math.sqrt(yn[engine.IC] * yn[engine.IC] + yn[engine.IS] * yn[engine.IS])
    return (yn[0], yn[1], yn[2], yn[3] * nrm, yn[4] * nrm) + yn[5:]


@jit(hot=False)
def _advance(ya, base, k0, n, dt, h_last, s_held, veh, tk, tp, wind, ek, ep, lk, lp, zeros):
    """Integrate the state array ``ya`` in place: ``n`` steps of ``dt`` at times ``base + k dt``
    (``k = k0 …``), then one step of ``h_last`` if it is > 0."""
    ns = engine.IE + observers.n_states(ek)
    y = load(ya, 0, 1, ns, zeros)
    for k in range(k0, k0 + n):
        y = _rk4_step(y, base + k * dt, dt, s_held, veh, tk, tp, wind, ek, ep, lk, lp, ns)
    if h_last > 0.0:
        y = _rk4_step(y, base + (k0 + n) * dt, h_last, s_held, veh, tk, tp, wind, ek, ep, lk, lp, ns)
    store(ya, 0, 1, y, ns)


@jit(hot=False)
def _command(ya, s_held, veh, tk, tp, wind, ek, ep, lk, lp, t, zeros):
    """``(u, ẑ1, ẑ2, ẑ3)`` at the state ``ya``: the law's command (unsaturated) and the estimate."""
    ns = engine.IE + observers.n_states(ek)
    y = load(ya, 0, 1, ns, zeros)
    u = rhs(t, y, s_held, False, 0.0, 0.0, veh, tk, tp, wind, ek, ep, lk, lp)[1]
    z1, z2, z3 = observers.estimate(ek, ep, y[engine.IE:], 0.0, 0.0, 0.0)
    return u, z1, z2, z3


@jit(hot=False)
def _squared_range(sp, m):
    return sensor.squared_range(sp, m)


@dataclass(frozen=True)
class Command:
    """One command. ``turn_rate`` [rad/s] is saturated at the vehicle's limit (``saturated``: the
    law asked for at least the limit); ``bank`` [rad] = ``atan(v turn_rate / g)``, the coordinated
    bank for it at the scenario's airspeed ``v``; ``turn_rate_law`` [rad/s] the law's unsaturated
    output; ``estimate`` the observer's ``ẑ = (ρ² [m²], x~ [m], y~ [m])`` at ``t``; ``valid`` is
    false only before the first range sample (the command is then straight flight)."""

    t: float
    turn_rate: float
    bank: float
    saturated: bool
    turn_rate_law: float
    estimate: tuple[float, float, float]
    valid: bool = True


@dataclass(frozen=True)
class ControllerState:
    """The controller's state in physical units (see :attr:`Controller.state`)."""

    t: float                       #: time of the last update [s] (nan before the first)
    initialised: bool              #: a range sample has arrived and the observer runs
    estimate_range_sq: float       #: ẑ1, the estimated squared range [m²]
    estimate_xt: float             #: ẑ2, x~: the target's position along the heading [m]
    estimate_yt: float             #: ẑ3, y~: … to the left of the heading [m]
    estimate_range: float          #: sqrt(ẑ1) [m]
    held_range_sq: float           #: the squared horizontal range the observer runs on [m²]
    flown_turn_rate: float         #: the observer's turn-rate input at the last update [rad/s]
    measured_turn_rate: float | None  #: the measured turn rate held until the next update [rad/s]
    samples: int                   #: range samples received
    missing: int                   #: updates without a range sample
    observer_state: tuple[float, ...]  #: the observer's own state, normalised (R, R/v)


class Controller:
    """The scenario's observer and guidance law, online (see the module doc).

    ``Controller(scenario)`` (``guidance``: a law config replacing the scenario's, as in
    :func:`loiter.simulate`); then ``update(t, range_m, turn_rate_measured=None) -> Command`` once per
    range sample (``range_m = None``: no sample arrived). Times must not decrease.
    """

    def __init__(self, scenario: Scenario, guidance=None):
        if not isinstance(scenario, Scenario):
            raise ConfigError(f"controller: expected a loiter.Scenario, got {type(scenario).__name__}")
        if isinstance(guidance, CustomLaw):
            raise ConfigError("controller: a custom guidance law cannot run online; use a built-in law")
        if guidance is not None:
            scenario = scenario.replace(guidance=guidance)
        self._setup(scenario)
        self._y = np.zeros(engine.state_width(scenario.observer.n_states))
        self._y[engine.IC] = 1.0
        self._zeros = (0.0,) * self._y.size  # the state width as the compiled functions take it
        self._t = math.nan       # last update [s]
        self._base = 0.0         # integration times are base + k dt (normalised), as in the engine
        self._k = 0
        self._s_held = 0.0
        self._w_meas: float | None = None  # normalised
        self._initialised = False
        self._samples = 0
        self._missing = 0

    def _setup(self, sc: Scenario) -> None:
        law = sc.guidance
        self.scenario = sc
        self.norm = norm = sc.normalisation()
        # the scales as plain floats (the same values the properties compute, read at every update)
        self._L, self._T, self._rate, self._v = norm.length, norm.time, norm.rate, norm.speed
        self._veh = sc.vehicle.pack(norm)
        self._lk, self._lp = law.pack(norm, float(self._veh[0]))
        if self._lk in TRUTH_LAWS:
            raise ConfigError(f"controller: guidance.law = {TRUTH_LAWS[self._lk]!r} reads the true position "
                              "and velocity; an online controller has only the range (use a range-only law: "
                              "smooth, fast, time_optimal, sliding_mode, tangent, pd_like)")
        self._ek, self._ep = sc.observer.pack(norm)
        if self._ek == observers.STATE_FEEDBACK:
            raise ConfigError("controller: observer.kind = 'state_feedback' reads the true state; an online "
                              "controller needs an observer of the range (luenberger, kalman_like, ekf, "
                              "differentiator, moving_target)")
        if sc.estimate.mode == "truth":
            raise ConfigError("controller: estimate.mode = 'truth' reads the true initial state; use "
                              "'range_only' or 'value'")
        if sc.sensor.continuous:
            raise ConfigError("controller: sensor.rate must be > 0 Hz (an online controller takes sampled "
                              "ranges; rate = 0 is the exact continuous measurement)")
        # the observer's input held at a measured turn rate: the engine's lagged turn model with no lag
        # left (w' = 0), so that w is the state entry the controller sets
        self._veh_meas = np.array([self._veh[0], 1.0, np.inf, 0.0])
        self._tk, tp = sc.target.pack(norm)
        self._tp = tp
        self._wind = np.zeros(WIND_PARAMS)  # still air (kind 0, steady): the wind enters only the true motion
        self._sp = sc.sensor.pack(norm)
        self._dt = sc.run.dt / norm.time
        # the weight of a sample's update: the sensor's period in whole engine steps, as the engine's tick
        self._wgt = round(sc.sensor.period / sc.run.dt) * self._dt

    # --- the interface ---------------------------------------------------------------------------
    def update(self, t: float, range_m: float | None, turn_rate_measured: float | None = None) -> Command:
        """Take the range sample ``range_m`` [m] (``None``: none arrived) at time ``t`` [s] and return
        the command for ``t``. ``turn_rate_measured`` [rad/s]: the airframe's turn rate at ``t``,
        the observer's input until the next update."""
        t = float(t)
        if not math.isfinite(t):
            raise ConfigError(f"controller.update: t must be a finite time in s (got {t!r})")
        if range_m is not None:
            range_m = float(range_m)
            if not (math.isfinite(range_m) and range_m >= 0.0):
                raise ConfigError(f"controller.update: range_m must be a finite range >= 0 m or None (got {range_m!r})")
        if turn_rate_measured is not None:
            turn_rate_measured = float(turn_rate_measured)
            if not math.isfinite(turn_rate_measured):
                raise ConfigError("controller.update: turn_rate_measured must be finite (rad/s) or None "
                                  f"(got {turn_rate_measured!r})")
        if self._initialised:
            if t < self._t:
                raise ConfigError(f"controller.update: t must not decrease (got {t:g} s after {self._t:g} s)")
            self._integrate(t)
        if range_m is not None:
            s = float(_squared_range(self._sp, self._measured(range_m)))
            if not self._initialised:
                self._start(t, s)
            self._s_held = s
            self._samples += 1
            observers.update_in_place(self._ek, self._ep, self._y[engine.IE:], s, self._wgt)
        else:
            self._missing += 1
        if not self._initialised:
            return Command(t, 0.0, 0.0, False, 0.0, (math.nan, math.nan, math.nan), valid=False)
        self._t = t
        if turn_rate_measured is not None:
            self._w_meas = turn_rate_measured / self._rate
            self._y[engine.IW] = self._w_meas
        else:
            self._w_meas = None
        return self._make_command(t)

    @property
    def state(self) -> ControllerState:
        """The state in physical units."""
        L, rate = self.norm.length, self.norm.rate
        z1, z2, z3 = self._estimate()
        ne = observers.n_states(self._ek)
        return ControllerState(
            t=self._t, initialised=self._initialised, estimate_range_sq=z1 * L * L, estimate_xt=z2 * L,
            estimate_yt=z3 * L, estimate_range=math.sqrt(max(z1, 0.0)) * L, held_range_sq=self._s_held * L * L,
            flown_turn_rate=self._flown() * rate,
            measured_turn_rate=None if self._w_meas is None else self._w_meas * rate,
            samples=self._samples, missing=self._missing,
            observer_state=tuple(float(v) for v in self._y[engine.IE:engine.IE + ne]))

    def to_dict(self) -> dict:
        """The controller as JSON-safe data (the scenario and the full state)."""
        return {"version": STATE_VERSION, "scenario": self.scenario.to_dict(),
                "y": [float(v) for v in self._y], "t": None if math.isnan(self._t) else self._t,
                "base": self._base, "k": self._k, "s_held": self._s_held, "w_meas": self._w_meas,
                "initialised": self._initialised, "samples": self._samples, "missing": self._missing}

    @classmethod
    def from_dict(cls, data: dict) -> Controller:
        """The controller saved by :meth:`to_dict`."""
        if not isinstance(data, dict) or data.get("version") != STATE_VERSION:
            raise ConfigError(f"controller state: expected a dict from Controller.to_dict() with version "
                              f"{STATE_VERSION}")
        try:
            c = cls(scenario_from_dict(data["scenario"]))
            y = np.asarray(data["y"], float)
            if y.shape != c._y.shape:
                raise ConfigError(f"controller state: y must have {c._y.size} entries")
            c._y = y.copy()
            c._t = math.nan if data["t"] is None else float(data["t"])
            c._base = float(data["base"])
            c._k = int(data["k"])
            c._s_held = float(data["s_held"])
            c._w_meas = None if data["w_meas"] is None else float(data["w_meas"])
            c._initialised = bool(data["initialised"])
            c._samples = int(data["samples"])
            c._missing = int(data["missing"])
        except KeyError as exc:
            raise ConfigError(f"controller state: missing field {exc.args[0]!r}") from None
        return c

    # --- internals -------------------------------------------------------------------------------
    def _measured(self, range_m: float) -> float:
        """The sensor's measured quantity, normalised, for a range in metres."""
        r = range_m / self._L
        return r * r if self.scenario.sensor.kind == "squared_range" else r

    def _start(self, t: float, s: float) -> None:
        """Initialise the observer at the first sample (the engine's ``initial_states``)."""
        sc, norm = self.scenario, self.norm
        if sc.estimate.mode == "range_only":
            zhat = np.array([[s, 0.0, 0.0]])
        else:
            z = sc.estimate.z
            zhat = np.array([[z[0] / norm.length**2, z[1] / norm.length, z[2] / norm.length]])
        e = sc.observer.initial_state(zhat)[0]
        self._y[:] = 0.0
        self._y[engine.IC] = 1.0
        self._y[engine.IE:engine.IE + e.shape[0]] = e
        self._t = t
        self._base = t / norm.time
        self._k = 0
        self._initialised = True

    def _integrate(self, t: float) -> None:
        """Advance the observer from the last update to ``t`` (whole engine steps, then a remainder)."""
        dt_s = self.scenario.run.dt
        elapsed = t - self._t
        n = round(elapsed / dt_s)
        if abs(elapsed - n * dt_s) > 1e-9 * max(dt_s, abs(t)):
            n = math.floor(elapsed / dt_s)
        rem = (elapsed - n * dt_s) / self._T
        if rem < 1e-12 * self._dt:
            rem = 0.0
        veh = self._veh if self._w_meas is None else self._veh_meas
        if n > 0 or rem > 0:
            _advance(self._y, self._base, self._k, n, self._dt, rem, self._s_held, veh, self._tk, self._tp,
                     self._wind, self._ek, self._ep, self._lk, self._lp, self._zeros)
        if rem > 0.0:  # off the grid of whole steps: start a new one at t
            self._base = t / self._T
            self._k = 0
        else:
            self._k += n

    def _tn(self) -> float:
        return self._base + self._k * self._dt

    def _estimate(self) -> tuple[float, float, float]:
        if not self._initialised:
            return (math.nan, math.nan, math.nan)
        _, z1, z2, z3 = _command(self._y, self._s_held, self._veh, self._tk, self._tp, self._wind, self._ek,
                                 self._ep, self._lk, self._lp, self._tn(), self._zeros)
        return float(z1), float(z2), float(z3)

    def _flown(self) -> float:
        if not self._initialised:
            return math.nan
        if self._w_meas is not None or self._veh[1] > 0:
            return float(self._y[engine.IW])
        u = _command(self._y, self._s_held, self._veh, self._tk, self._tp, self._wind, self._ek, self._ep,
                     self._lk, self._lp, self._tn(), self._zeros)[0]
        return float(min(max(u, -self._veh[0]), self._veh[0]))

    def _make_command(self, t: float) -> Command:
        u, z1, z2, z3 = _command(self._y, self._s_held, self._veh, self._tk, self._tp, self._wind, self._ek,
                                 self._ep, self._lk, self._lp, self._tn(), self._zeros)
        umax = float(self._veh[0])
        w = min(max(float(u), -umax), umax)
        rate, L = self._rate, self._L
        turn = w * rate
        return Command(t=t, turn_rate=turn, bank=math.atan(self._v * turn / G0),
                       saturated=bool(abs(u) >= umax), turn_rate_law=float(u) * rate,
                       estimate=(float(z1) * L * L, float(z2) * L, float(z3) * L))


def command_dict(cmd: Command) -> dict:
    """A command as plain data (for logs and links)."""
    d = asdict(cmd)
    d["estimate"] = list(d["estimate"])
    return d
