"""Linearisation of the closed loop at the loiter point ``P*``, through the engine's own derivative
(paper §3, docs/theory.md §5).

No equation of the loop is written here again: the Jacobian is taken of the engine's compiled
right-hand side (:func:`loiter.engine.derivative`, the function RK4 and ``solve_ivp`` integrate), so
it holds for every observer and every law the engine flies, custom laws included.

**Reduced state.** With a fixed target and no wind the loop is invariant under rotations about the
target, so the loiter circle is an equilibrium of the reduced state
``q = (x~, y~[, w], observer states)``: the true moving-frame position (eq. 3), the flown turn rate
when the vehicle has a turn lag (without one it is not a state), and every state of the observer.
``q`` is lifted to an engine state at heading 0 (``x = x_T + x~``, ``y = y_T + y~``, ``θ = 0``), and
``q'`` is read back from the engine's derivative by the derivative of eq. (3),
``x~' = c' p_x + s' p_y + p_x'``, ``y~' = -s' p_x + c' p_y + p_y'`` at ``(c, s) = (1, 0)``. The
heading ``θ`` (the direction of the symmetry) is not a reduced state.

**Operating point.** ``x~ = 0``, ``y~ = -σ`` (normalised), the flown rate the law commands there,
and the observer state that matches the truth: the observer's own ``initial_state`` of the true
``z = (1, 0, -σ)``. The estimate then stays exact, but the *gain states* of the Kalman-like observer
and the EKF (their information or covariance matrix, part of the state) are not stationary at
their initial value: they are relaxed to the stationary gain of the loiter circle (the observer's
gain equations integrated with the truth and the estimate held, then Newton's method), and the
Jacobian is taken there, gain states included. ``equilibrium_residual`` is ``max |q'|`` at the
point found (about 1e-16 for the paper's observer; a law that does not hold the circle shows here).

**Accuracy.** Central differences with a step per state ``h_j = ε^{1/5} max(1, |q_j|)`` (``ε`` the
machine epsilon), refined by two levels of Richardson extrapolation (``h, h/2, h/4``); the result is
accurate to ``O(h^6)`` and ``jacobian_error`` is the difference between the last two levels (an
upper estimate of the error of the first extrapolation, so a conservative one). On the paper's loop
it is about 1e-10 and the Jacobian agrees with the analytic eq.-8 matrix to 1e-9 (tests).
Smoothness: the one-sided differences at ``h = 1e-6`` must agree to 1e-3 (``smooth``); a law
with a corner at ``P*`` (the fast law) or the super-twisting differentiator fail it, and their
eigenvalues mean nothing.

**Blocks.** For observers whose first three states are the estimate ``ẑ`` (the paper's, the
Kalman-like, the EKF) the Jacobian is block triangular in the coordinates (truth, estimation error
``ẑ - z(truth)``, gain states): ``error_rate`` is the slowest decay of the error block (``M(u*)``
for the paper's observer), ``feedback_rate`` that of the truth block with ``ẑ = z`` (the law as a
state feedback) and ``gain_rate`` that of the gain states. Eigenvalues on the imaginary axis mean
a centre manifold governs the convergence (inconclusive linearisation, slower than any exponential):
the law of [3], flat at the target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr
from scipy.integrate import solve_ivp

from .. import engine, observers
from ..errors import ConfigError
from ..guidance import CustomLaw
from ..observers import LuenbergerObserver
from ..scenario import Scenario
from ..targets import target_state

#: step exponent: ε^(1/5) balances the round-off and the truncation error of the extrapolated formula
_STEP = float(np.finfo(float).eps) ** 0.2
#: step of the one-sided smoothness check, and the asymmetry it tolerates
_SMOOTH_STEP, _SMOOTH_TOL = 1e-6, 1e-3


def engine_derivative(pre, deriv, t: float, y: np.ndarray, gx: float = 0.0, gy: float = 0.0):
    """The one call of the engine's right-hand side (here and in :mod:`loiter.analysis.nlsys`):
    ``(dy, u, xt, yt, rho2)`` at the world state ``y``.

    Continuous exact measurement (``s = ρ²``), the scenario's packed components; ``(gx, gy)`` is a
    wind added to the steady one (the engine's gust arguments).
    """
    dy = np.empty(y.size)
    u, xt, yt, rho2 = deriv(t, y, dy, 0.0, True, gx, gy, pre.veh[0], pre.tk, pre.tp[0], pre.wind[0], pre.ek,
                            pre.ep[0], pre.lk, pre.lp[0], (0.0,) * pre.width)
    return dy, float(u), float(xt), float(yt), float(rho2)


class _Reduced:
    """The reduced right-hand side ``q' = G(q, d)`` of a prepared scenario (``d``: wind in the frame of
    the drone's heading)."""

    def __init__(self, scenario: Scenario, guidance=None):
        from ..simulate import Prepared, _custom_engine

        sc = scenario
        if sc.target.kind != "fixed":
            raise ConfigError(f"target.kind = {sc.target.kind!r}: the linearisation is about the loiter circle "
                              "of a fixed target (kind = 'fixed'), the equilibrium of the reduced system")
        if sc.wind.kind != "steady":
            raise ConfigError(f"wind.kind = {sc.wind.kind!r}: the linearisation needs still air (kind = 'steady', "
                              "velocity = [0, 0], gust_std = 0)")
        if any(v != 0.0 for v in sc.wind.velocity) or sc.wind.gust_std != 0.0:
            raise ConfigError("wind: the linearisation needs still air (wind.velocity = [0, 0], wind.gust_std = 0); "
                              "wind enters the linear model as its input instead")
        self.pre = pre = Prepared(sc, guidance)
        law = pre.guidance
        self.deriv = _custom_engine(law, pre)[1] if isinstance(law, CustomLaw) else engine.derivative
        self.t = pre.t_end  # the gains in force at the end of the horizon (a scheduled α: the final one)
        self.lag = bool(pre.veh[0, 1] > 0.0)
        self.ne = int(observers.n_states(pre.ek))
        self.nv = 3 if self.lag else 2
        self.n = self.nv + self.ne
        xT, yT, _, _ = target_state(pre.tk, pre.tp[0], self.t)
        self.target = (float(xT), float(yT))
        names = ["xt", "yt"] + (["w"] if self.lag else [])
        self.estimate_states = self._estimate_is_state()
        obs = [("zhat1", "zhat2", "zhat3")[j] if j < 3 and self.estimate_states else f"observer_{j}"
               for j in range(self.ne)]
        self.states = tuple(names + obs)

    def _estimate_is_state(self) -> bool:
        """True if the observer's estimate ``ẑ`` is its first three states (asked of the observer)."""
        if self.ne < 3:
            return False
        e = np.arange(1.0, self.ne + 1.0)
        z = observers.estimate(self.pre.ek, self.pre.ep[0], e, np.nan, np.nan, np.nan)
        return bool(np.array_equal(np.asarray(z, float), e[:3]))

    def lift(self, q):
        y = np.zeros(engine.IE + self.ne)
        y[engine.IX], y[engine.IY] = self.target[0] + q[0], self.target[1] + q[1]
        y[engine.IC] = 1.0
        if self.lag:
            y[engine.IW] = q[2]
        y[engine.IE:] = q[self.nv:]
        return y

    def __call__(self, q, d=(0.0, 0.0)):
        q = np.asarray(q, float)
        dy, u, _, _, _ = engine_derivative(self.pre, self.deriv, self.t, self.lift(q), d[0], d[1])
        px, py = q[0], q[1]
        out = np.empty(self.n)
        out[0] = dy[engine.IC] * px + dy[engine.IS] * py + dy[engine.IX]
        out[1] = -dy[engine.IS] * px + dy[engine.IC] * py + dy[engine.IY]
        if self.lag:
            out[2] = dy[engine.IW]
        out[self.nv:] = dy[engine.IE:]
        return out, u

    def operating_point(self):
        """``q*`` (see the module docstring) and its residual ``max |G(q*)|``."""
        sigma = self.pre.sigma
        q = np.zeros(self.n)
        q[0], q[1] = 0.0, -sigma
        q[self.nv:] = self.pre.scenario.observer.initial_state(np.array([[1.0, 0.0, -sigma]]))[0]
        if self.lag:  # the flown rate equals the command there
            _, u = self(q)
            umax = float(self.pre.veh[0, 0])
            q[2] = min(max(u, -umax), umax)
        if self.estimate_states and self.ne > 3:
            q = self._relax_gains(q)
        return q, float(np.max(np.abs(self(q)[0])))

    def _relax_gains(self, q, tol=1e-13):
        """The gain states at rest with the truth and the estimate held (so the command is constant and
        their equations smooth): integrate, then Newton."""
        k = slice(self.nv + 3, self.n)

        def g(e):
            qq = q.copy()
            qq[k] = e
            return self(qq)[0][k]

        e = q[k].copy()
        if np.max(np.abs(g(e))) <= tol:
            return q
        sol = solve_ivp(lambda _t, x: g(x), (0.0, 200.0), e, method="LSODA", rtol=1e-10, atol=1e-12)
        e = sol.y[:, -1]
        for _ in range(20):
            r = g(e)
            if np.max(np.abs(r)) <= tol:
                break
            J = _central(g, e, np.full(e.size, 1e-7) * np.maximum(1.0, np.abs(e)))
            e = e - np.linalg.lstsq(J, r, rcond=None)[0]
        out = q.copy()
        out[k] = e
        return out


def _central(f, x, h):
    cols = []
    for j in range(x.size):
        d = np.zeros(x.size)
        d[j] = h[j]
        cols.append((f(x + d) - f(x - d)) / (2.0 * h[j]))
    return np.stack(cols, axis=1)


def _richardson(f, x):
    """Jacobian of ``f`` at ``x``: central differences at ``h, h/2, h/4`` and two Richardson levels.

    Returns ``(J, err)``: the extrapolated Jacobian and ``max |J - J1|``, ``J1`` the first level.
    """
    h = _STEP * np.maximum(1.0, np.abs(x))
    d1, d2, d3 = (_central(f, x, h / m) for m in (1.0, 2.0, 4.0))
    r1, r2 = (4.0 * d2 - d1) / 3.0, (4.0 * d3 - d2) / 3.0
    J = (16.0 * r2 - r1) / 15.0
    return J, float(np.max(np.abs(J - r2))) if J.size else 0.0


@dataclass(frozen=True)
class Linearization:
    """The closed loop linearised at ``P*``: ``δq' = A δq + B δd`` (normalised: lengths in loiter
    radii, time in R/v).

    Attributes
    ----------
    A : ndarray, ``(n, n)``
        Jacobian of the reduced right-hand side in the states ``states``.
    B : ndarray, ``(n, 2)``
        Its derivative in the wind ``inputs`` (along and to the left of the heading at ``P*``).
    x0 : ndarray
        The operating point ``q*``.
    states, inputs : tuple of str
    residual : float
        ``max |q'|`` at ``q*``.
    error : float
        Estimated error of ``A`` (module docstring).
    asymmetry : float
        Largest one-sided disagreement of the differences (``smooth`` if below 1e-3).
    estimate_states : bool
        The observer's first three states are the estimate ``ẑ`` (the block split applies).
    lag : bool
        The vehicle's flown turn rate is a state.
    command, turn_limit : float
        The law's command at ``q*`` and the vehicle's turn limit (normalised): a command at the
        limit is cut by the saturation there, a corner of the loop (``smooth`` False) unless the law
        itself stays below the limit (the law of [3]).
    """

    A: np.ndarray
    B: np.ndarray
    x0: np.ndarray
    states: tuple
    inputs: tuple
    residual: float
    error: float
    asymmetry: float
    estimate_states: bool
    lag: bool
    command: float
    turn_limit: float

    @property
    def smooth(self) -> bool:
        return self.asymmetry < _SMOOTH_TOL

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A``, sorted by real then imaginary part."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((ev.imag, ev.real))]

    def blocks(self) -> dict[str, np.ndarray]:
        """The diagonal blocks in (truth, estimation error, gain states) coordinates: ``"feedback"``
        (the truth with ``ẑ = z``), ``"error"`` and ``"gain"`` (empty where they do not apply)."""
        nv = 3 if self.lag else 2
        n = self.A.shape[0]
        if not self.estimate_states:
            return {"feedback": self.A[:nv, :nv] if n == nv else np.zeros((0, 0)),
                    "error": np.zeros((0, 0)), "gain": np.zeros((0, 0))}
        x, y = self.x0[0], self.x0[1]
        Z = np.zeros((3, nv))
        Z[0, :2] = 2.0 * x, 2.0 * y  # z = (x~² + y~², x~, y~)
        Z[1, 0] = Z[2, 1] = 1.0
        T = np.eye(n)
        T[nv:nv + 3, :nv] = -Z
        Tinv = np.eye(n)
        Tinv[nv:nv + 3, :nv] = Z
        Jt = T @ self.A @ Tinv
        return {"feedback": Jt[:nv, :nv], "error": Jt[nv:nv + 3, nv:nv + 3], "gain": Jt[nv + 3:, nv + 3:]}

    def to_statespace(self):
        """The linear model as a python-control ``StateSpace`` (outputs: the whole state)."""
        try:
            import control
        except ImportError as exc:  # pragma: no cover - python-control is in the test extra
            raise ConfigError("to_statespace needs python-control (pip install control)") from exc
        n = self.A.shape[0]
        return control.ss(self.A, self.B, np.eye(n), np.zeros((n, self.B.shape[1])),
                          states=list(self.states), inputs=list(self.inputs), outputs=list(self.states))


def linearization(scenario: Scenario | None = None, *, guidance=None) -> Linearization:
    """The closed loop of ``scenario`` (any observer, any law) linearised at ``P*``.

    Parameters
    ----------
    scenario : Scenario, optional
        Fixed target, still air, kinematic vehicle (default: the paper's HALE example).
    guidance : CustomLaw, optional
        A custom law to linearise instead of ``scenario.guidance`` (as in :func:`loiter.simulate`).
    """
    sc = Scenario() if scenario is None else scenario
    if not isinstance(sc, Scenario):
        raise ConfigError(f"scenario: expected a loiter.Scenario, got {type(sc).__name__}")
    if getattr(sc.observer, "form", "continuous") == "continuous_discrete":
        raise ConfigError("observer.form: 'continuous_discrete' updates the observer at the range samples, a "
                          "sampled-data loop that the Jacobian of the continuous right-hand side does not describe; "
                          "linearise the continuous form (form = 'continuous'; target_model = 'constant_jerk' has "
                          "none)")
    G = _Reduced(sc, guidance)
    q, residual = G.operating_point()
    A, err = _richardson(lambda x: G(x)[0], q)
    B, _ = _richardson(lambda d: G(q, d)[0], np.zeros(2))
    f0 = G(q)[0]
    asym = 0.0
    for j in range(G.n):
        d = np.zeros(G.n)
        d[j] = _SMOOTH_STEP
        fp, fm = G(q + d)[0], G(q - d)[0]
        asym = max(asym, float(np.max(np.abs((fp - f0) - (f0 - fm)))) / _SMOOTH_STEP)
    return Linearization(A, B, q, G.states, ("wind_along", "wind_left"), residual, err, asym,
                         G.estimate_states, G.lag, G(q)[1], float(G.pre.veh[0, 0]))


def _rate(block):
    return float(-np.max(np.linalg.eigvals(block).real)) if block.size else np.nan


def linearize(scenario: Scenario | None = None, alphas=None, centre_tol: float = 1e-7, *,
              guidance=None) -> xr.Dataset:
    """Eigenvalues and Jacobian of the closed loop at ``P*``, for each α of the paper's observer.

    ``alphas`` sweeps the gain of the paper's observer (default 0.1, 0.3, 1, 3, 10, 30 when the
    scenario flies it); any other observer is linearised as configured (``alphas`` must be left out,
    and the ``alpha`` dimension has one NaN entry).

    Returns a dataset with ``eigenvalues`` (alpha, mode) complex, ``jacobian`` (alpha, row, col) in
    the states of coordinate ``state``, ``jacobian_error``, ``error_rate`` (slowest decay of the
    observer error block, ``M(u*)`` for the paper's observer), ``feedback_rate`` (the truth block
    with ``ẑ = z``), ``gain_rate`` (the gain states), ``centre_dim`` (eigenvalues with
    ``|Re| < centre_tol``), ``smooth`` (False when the loop is not differentiable at ``P*``) and
    ``equilibrium_residual``.
    """
    sc = Scenario() if scenario is None else scenario
    if not isinstance(sc, Scenario):
        raise ConfigError(f"scenario: expected a loiter.Scenario, got {type(sc).__name__}")
    luenberger = isinstance(sc.observer, LuenbergerObserver)
    if alphas is None:
        alphas = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0) if luenberger else ()
    alphas = np.asarray(alphas, float).ravel()
    if alphas.size and not luenberger:
        raise ConfigError(f"alpha: only the paper's observer (kind = 'luenberger') has a gain α; observer "
                          f"{sc.observer.kind!r} is linearised with its own parameters (leave --alpha out)")
    if np.any(alphas <= 0) or not np.all(np.isfinite(alphas)):
        raise ConfigError("alpha: every value must be a finite number > 0")
    cases = [sc.replace(observer={"kind": "luenberger", "alpha": float(a)}) for a in alphas] if alphas.size else [sc]
    lins = [linearization(c, guidance=guidance) for c in cases]
    n = lins[0].A.shape[0]
    eig = np.stack([lin.eigenvalues() for lin in lins])
    blocks = [lin.blocks() for lin in lins]
    states = list(lins[0].states)
    coord_alpha = alphas if alphas.size else np.array([np.nan])
    law = guidance.label if isinstance(guidance, CustomLaw) else getattr(sc.guidance, "law", "")
    return xr.Dataset(
        {"eigenvalues": (("alpha", "mode"), eig),
         "jacobian": (("alpha", "row", "col"), np.stack([lin.A for lin in lins])),
         "jacobian_error": ("alpha", np.array([lin.error for lin in lins])),
         "error_rate": ("alpha", np.array([_rate(b["error"]) for b in blocks])),
         "feedback_rate": ("alpha", np.array([_rate(b["feedback"]) for b in blocks])),
         "gain_rate": ("alpha", np.array([_rate(b["gain"]) for b in blocks])),
         "centre_dim": ("alpha", np.array([int(np.sum(np.abs(e.real) < centre_tol)) for e in eig])),
         "smooth": ("alpha", np.array([lin.smooth for lin in lins])),
         "equilibrium_residual": ("alpha", np.array([lin.residual for lin in lins])),
         "command": ("alpha", np.array([lin.command for lin in lins])),
         "turn_limit": ("alpha", np.array([lin.turn_limit for lin in lins]))},
        coords={"alpha": coord_alpha, "mode": np.arange(n), "row": states, "col": states},
        attrs={"guidance": law, "direction": "ccw" if lins[0].x0[1] < 0 else "cw",
               "observer": sc.observer.kind,
               "note": "rates in 1/(R/v); centre_dim > 0: a centre manifold governs convergence; "
                       "jacobian: d(q')/dq of the reduced state q = (x~, y~[, w], observer states)"},
    )
