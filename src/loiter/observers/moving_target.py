"""Kalman-like observers of the moving-target lift: the target's unknown motion estimated from the
range alone (docs/theory.md §9, docs/moving-target.md).

The lift ``z = (ρ², d, w, m = d·w, s = |w|²)`` of the drone's position ``d`` relative to a target
of unknown constant velocity ``w`` obeys ``z' = A z + b``, linear in ``z``, with output ``ρ² = z1``
(7 states); a constant target acceleration ``a`` closes in 11 states, ``(ρ², d, w, a, d·w,
|w|² - d·a, w·a, |a|²)`` — the minimal observable realisation of the 12-state lift, whose
``d·a`` and ``|w|²`` reach the range only through their difference (docs/theory.md §9.1). On either
lift this module runs the observer of docs/theory.md §7 (Hammouri & de León Morales) with its
information floor::

    ẑ' = A ẑ + b - S⁻¹ Cᵀ (C ẑ - s)
    S'  = -θ S - AᵀS - S A + CᵀC + c I,     c = (θ + 2 μ) f,  S(0) = s0 I

where ``μ = λmax((A0 + A0ᵀ)/2)`` is the largest eigenvalue of the symmetric part of the lift's
constant part (``uB`` is skew and drops out): for a unit eigenvector ``v`` of ``λ = λmin(S)``,
``λ' ≥ -(θ + 2μ) λ + c``, so ``λmin(S) ≥ min(s0, f)`` for every input and the gain
``|S⁻¹Cᵀ| ≤ 1/min(s0, f)`` stays bounded in straight flight, where the target's velocity is
unobservable (docs/theory.md §9.2) — the same argument as for ``kalman_like``, with ``μ`` in place
of 1 (``μ = 1.62`` for the 7-state lift, ``1.86`` for the 11-state one).

**Forms** (which measurements each needs, docs/theory.md §9.4):

* ``frame = "body"`` (default): ``z~ = (ρ², x~, y~, w~1, w~2, m, s)``, driven by the turn rate
  ``u`` alone (a gyro) — no heading, no satellite navigation; the target's velocity is estimated
  in the drone's axes.
* ``frame = "world"``: ``z = (ρ², d, w, m, s)``, driven by the heading ``θ`` (a magnetometer or
  an attitude and heading reference); the velocity is estimated in world axes.

* ``form = "continuous"``: the observer runs continuously on the last range that arrived, as the
  other observers do (the measurement term ``CᵀC`` and the innovation act all the time).
* ``form = "continuous_discrete"``: prediction between samples (``ẑ' = A ẑ + b``, ``S'`` without
  ``CᵀC``) and an information update at each sample that arrives, of weight ``Δ`` (the sample
  period, normalised, so that the information rate matches the continuous form):
  ``S⁺ = S + Δ CᵀC``, ``ẑ⁺ = ẑ - Δ (S⁺)⁻¹Cᵀ (ẑ1 - s)``. A sample whose range residual
  ``|√s - √ẑ1|`` exceeds ``gate · 2^k`` after ``k`` consecutive rejections is rejected as an
  outlier (the threshold doubles so that a true jump, or a poor initial estimate, is accepted
  after a few samples); ``gate = 0`` accepts every sample.

**The estimate the laws see**: ``ẑ`` in the moving frame, ``(ρ², x~, y~)``, plus the target's
velocity in the drone's axes ``(w~1, w~2)`` (:func:`estimate`; the world form rotates its
estimate by the measured heading).

**How well the target's motion is known**: :func:`velocity_information`, the smallest eigenvalue
of the information on ``w`` once the other states are marginalised out, ``((S⁻¹)_ww)⁻¹``: it falls
towards the floor in straight flight (``w`` unobservable) and recovers in turns.

State layout: the ``n`` lifted states, the ``n(n+1)/2`` entries of ``S`` (upper triangle, row
by row), then the count of consecutive rejected samples (continuous–discrete form; 0 otherwise).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from .._config import Frozen, Length
from ..errors import ConfigError
from .._jit import jit
from ..units import Normalisation
from . import _moving_target_kernels as K
from ._moving_target_gen import COVARIANCE_MODELS, MODELS, s_index
from .base import N_PARAMS, floor_gain_bound

#: observer kinds, one per (target model, frame): the state size follows the kind
MT_CV_BODY, MT_CV_WORLD, MT_CA_BODY, MT_CA_WORLD, MT_CJ_BODY = 40, 41, 42, 43, 44
KINDS = {("constant_velocity", "body"): MT_CV_BODY, ("constant_velocity", "world"): MT_CV_WORLD,
         ("constant_acceleration", "body"): MT_CA_BODY, ("constant_acceleration", "world"): MT_CA_WORLD,
         ("constant_jerk", "body"): MT_CJ_BODY}
MODEL_OF_KIND = {MT_CV_BODY: "cv_body", MT_CV_WORLD: "cv_world", MT_CA_BODY: "ca_body", MT_CA_WORLD: "ca_world",
                 MT_CJ_BODY: "cj_body"}
#: lifted states per target model
N_LIFT = {"constant_velocity": 7, "constant_acceleration": 11, "constant_jerk": 15}
#: columns of the packed parameter row
(P_THETA, P_FLOOR_RATE, P_CONTINUOUS, P_GATE, P_WEAVE_A, P_WEAVE_W, P_WEAVE_BELOW, P_WMAX, P_TRUST,
 P_AMAX, P_QNOISE, P_RSTD) = range(12)
#: the initial covariance of the constant-jerk filter, by lifted state (``r0``: the initial squared
#: range's multiple): ρ², d~, w~, a~, j~, m, q, N, g, s2, s3
CJ_P0 = ((1.0, 0.0), (0.0, 0.5), (0.0, 0.5), (0.1, 0.0), (0.1, 0.0), (0.01, 0.0), (0.01, 0.0), (1e-4, 0.0),
         (1e-4, 0.0), (0.0, 0.1), (0.1, 0.0), (0.1, 0.0), (0.01, 0.0), (1e-4, 0.0), (1e-6, 0.0))


def n_total(n: int) -> int:
    """Observer states of an ``n``-state lift: ``ẑ``, the upper triangle of ``S``, the reject count."""
    return n + n * (n + 1) // 2 + 1


def lift_matrices(model: str, u: float = 0.0, theta: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``A, b`` of a lift of :data:`loiter.observers._moving_target_gen.MODELS` (NumPy, for the
    floor's ``μ`` and for analysis) at turn rate ``u`` (body) or heading ``theta`` (world)."""
    spec = MODELS[model] if model in MODELS else COVARIANCE_MODELS[model]
    env = {"u": u, "ch": math.cos(theta), "sh": math.sin(theta)}
    A = np.zeros((spec["n"], spec["n"]))
    for i, j, c in spec["A"]:
        A[i, j] += eval(c, {}, env)  # the table's own coefficients, a few fixed expressions
    b = np.zeros(spec["n"])
    for i, c in spec["b"]:
        b[i] = eval(c, {}, env)
    return A, b


def symmetric_bound(model: str) -> float:
    """``μ = λmax((A + Aᵀ)/2)`` of the lift's input-free part (the turn rate's part is skew; the
    world form's heading is a rotation of the body form's, which leaves the spectrum alone)."""
    A, _ = lift_matrices(model.replace("world", "body"))
    return float(np.linalg.eigvalsh(0.5 * (A + A.T)).max())


class MovingTargetObserver(Frozen):
    """Kalman-like observer of the moving-target lift (docs/theory.md §9; module docstring).

    Parameters (normalised units: time in R/v, lengths in loiter radii)
    -------------------------------------------------------------------
    target_model : ``"constant_velocity"`` (7 lifted states), ``"constant_acceleration"`` (11:
        the minimal observable realisation of the 12-state lift) or ``"constant_jerk"`` (15: a
        target whose acceleration turns, as on a circle; flown by a covariance-form Kalman filter
        with process noise on the jerk, body frame and continuous–discrete form only, see
        ``process_noise`` and ``range_std``; ``theta``, ``s0`` and ``floor`` do not apply to it).
    frame : ``"body"`` (needs the turn rate only) or ``"world"`` (needs the heading).
    form : ``"continuous"`` or ``"continuous_discrete"`` (update at the sensor's samples).
    theta : float > 0
        Forgetting rate θ.
    s0 : float > 0
        Initial information ``S(0) = s0 I``.
    floor : float ≥ 0
        Guaranteed lower bound on ``λmin(S)``; the gain stays below ``1/min(s0, floor)``.
    gate : length ≥ 0
        Outlier gate on the range residual [m] (continuous–discrete form; 0: off).
    w_max : float in (0, 1)
        The largest target speed (fraction of the airspeed) the guidance acts on
        (:func:`loiter.guidance.relative.relative_frame`).
    weave_amplitude : float in [0, 1]
        The excitation weave's amplitude, a fraction of the turn limit (0: no weave).
    weave_period : float > 0
        Its period (R/v).
    weave_below : float ≥ 0
        The weave is flown while the velocity information is below this.
    a_max : float ≥ 0
        The largest target acceleration (normalised by ``v²/R``) the guidance acts on
        (``constant_acceleration`` and ``constant_jerk``, :func:`loiter.guidance.relative.acceleration_term`; 0: the
        estimated acceleration is not flown).
    velocity_trust : float ≥ 0
        The velocity information from which the guidance acts on the estimated target velocity in
        full; below it the estimate is scaled by ``info / velocity_trust`` (a poorly known velocity
        is flown as a fixed target, :func:`loiter.guidance.relative.trusted_velocity`; 0: always in
        full, plain certainty equivalence).
    process_noise : float ≥ 0
        ``constant_jerk`` only: the intensity of the white noise on the jerk (the snap), normalised
        (``R²/(R/v)⁷`` per unit time: lengths in loiter radii, times in ``R/v``). The default,
        3e-8, is of the order of the square of the snap of a target circling at 0.2 v on 2.5 R
        (``v_T ω³ = 1.0e-4``) over a few time units (docs/theory.md §9.5).
    range_std : length > 0
        ``constant_jerk`` only: the range noise the filter assumes [m] (its squared-range variance
        ``4 ρ̂² σ² + 2 σ⁴``).
    """

    kind: Literal["moving_target"] = "moving_target"
    target_model: Literal["constant_velocity", "constant_acceleration", "constant_jerk"] = "constant_velocity"
    frame: Literal["body", "world"] = "body"
    form: Literal["continuous", "continuous_discrete"] = "continuous"
    theta: float = Field(0.5, gt=0.0, le=100.0, allow_inf_nan=False)
    s0: float = Field(1.0, gt=0.0, allow_inf_nan=False)
    floor: float = Field(1e-3, ge=0.0, allow_inf_nan=False)
    gate: Length = Field(0.0, ge=0.0)
    w_max: float = Field(0.5, gt=0.0, lt=1.0)
    weave_amplitude: float = Field(0.5, ge=0.0, le=1.0)
    weave_period: float = Field(2.0, gt=0.0, allow_inf_nan=False)
    weave_below: float = Field(1.0, ge=0.0, allow_inf_nan=False)
    velocity_trust: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    a_max: float = Field(0.1, ge=0.0, allow_inf_nan=False)
    process_noise: float = Field(3e-8, ge=0.0, allow_inf_nan=False)
    range_std: Length = Field(2.0, gt=0.0)

    @model_validator(mode="after")
    def _jerk_filter(self):
        if self.target_model == "constant_jerk":
            if self.frame != "body":
                raise ValueError("frame: target_model = 'constant_jerk' is offered in the body frame only "
                                 "(frame = 'body')")
            if self.form != "continuous_discrete":
                raise ValueError("form: target_model = 'constant_jerk' is a Kalman filter updated at the range "
                                 "samples; it needs form = 'continuous_discrete'")
        return self

    @property
    def covariance_form(self) -> bool:
        """Whether this observer is the covariance-form Kalman filter (the constant-jerk lift)."""
        return self.target_model == "constant_jerk"


    @property
    def model(self) -> str:
        return MODEL_OF_KIND[self.code]

    @property
    def code(self) -> int:
        return KINDS[(self.target_model, self.frame)]

    @property
    def n_lift(self) -> int:
        return N_LIFT[self.target_model]

    @property
    def size(self) -> int:
        """This observer's number of state variables."""
        return n_total(self.n_lift)

    @property
    def n_states(self) -> int:
        """What the engine integrates: :attr:`size` (36 or 78)."""
        return self.size

    @property
    def floor_rate(self) -> float:
        """``c = (θ + 2μ) f`` of ``S'``."""
        return (self.theta + 2.0 * symmetric_bound(self.model)) * self.floor

    def pack(self, norm: Normalisation, standalone: bool = False) -> tuple[int, np.ndarray]:
        """The kind and parameter row. The batch engine flies the body frame, in either form (the
        continuous–discrete form's update at each range sample that arrives,
        :func:`loiter.observers.sample_update`); the world frame (which needs the heading, not
        passed to observers by the engine) is a component for now: ``standalone=True`` packs it for
        use outside the engine."""
        if not standalone and self.frame != "body":
            raise ConfigError("observer.frame: 'world' needs the heading, which the batch engine does not give "
                              "observers yet; the engine flies frame = 'body' (the turn rate only)")
        p = np.zeros(N_PARAMS)
        p[P_THETA] = self.theta
        p[P_FLOOR_RATE] = self.floor_rate
        p[P_CONTINUOUS] = 1.0 if self.form == "continuous" else 0.0
        p[P_GATE] = self.gate / norm.length
        p[P_WEAVE_A] = self.weave_amplitude
        p[P_WEAVE_W] = 2.0 * math.pi / self.weave_period
        p[P_WEAVE_BELOW] = self.weave_below
        p[P_WMAX] = self.w_max
        p[P_TRUST] = self.velocity_trust
        p[P_AMAX] = self.a_max
        p[P_QNOISE] = self.process_noise
        p[P_RSTD] = self.range_std / norm.length
        return self.code, p

    def initial_state(self, zhat0: np.ndarray, theta0: np.ndarray | float = 0.0) -> np.ndarray:
        """The observer's state from an initial moving-frame estimate ``(ρ², x~, y~)``: the target
        velocity (and acceleration) estimated at 0, ``S = s0 I``. The world form rotates ``(x~, y~)``
        into world axes with the initial heading ``theta0``."""
        zhat0 = np.asarray(zhat0, float)
        n = self.n_lift
        out = np.zeros(zhat0.shape[:-1] + (self.size,))
        out[..., 0] = zhat0[..., 0]
        if self.frame == "body":
            out[..., 1:3] = zhat0[..., 1:3]
        else:
            c, s = np.cos(theta0), np.sin(theta0)
            out[..., 1] = c * zhat0[..., 1] - s * zhat0[..., 2]
            out[..., 2] = s * zhat0[..., 1] + c * zhat0[..., 2]
        if self.covariance_form:
            for i, (c, per_r0) in enumerate(CJ_P0):
                out[..., s_index(n, i, i)] = c + per_r0 * zhat0[..., 0]
            return out
        for i in range(n):
            out[..., s_index(n, i, i)] = self.s0
        return out

    @property
    def gain_bound(self) -> float:
        """Upper bound on ``|S⁻¹Cᵀ|`` (``inf`` without the floor)."""
        return floor_gain_bound(self.s0, self.floor)

    def stiffness(self, umax: float, norm: Normalisation | None = None) -> np.ndarray:
        """Eigenvalues the RK4 step must resolve at the start: the half disk of radius
        ``‖A‖∞ + 1/s0`` (the error matrix with the initial gain ``S(0)⁻¹Cᵀ``) and the circle
        ``θ + 2‖A‖∞`` (the equation for ``S``). The floor bounds the gain by ``1/min(s0, floor)``
        for every input, but that bound (1000 at the default floor) is far above the gains flown;
        along the trajectory the engine evaluates :func:`local_stiffness` at every step and flags
        (then re-runs with a smaller step) a run whose gain grows out of RK4's region
        (``step_unstable``), as for ``kalman_like`` without its floor. The constant-jerk filter
        integrates its prediction only (the update is at the samples): the eigenvalues of ``A`` and
        of ``P' = AP + PAᵀ``, sums of two of them, ``0, ±i u, ±2i u``."""
        if self.covariance_form:
            return umax * np.array([0.0, 1j, -1j, 2j, -2j])
        A, _ = lift_matrices(self.model.replace("world", "body"), u=umax)
        na = float(np.abs(A).sum(axis=1).max())
        radius = na + 1.0 / self.s0
        phi = np.linspace(0.5 * np.pi, 1.5 * np.pi, 73)
        return np.concatenate([radius * np.exp(1j * phi), (self.theta + 2.0 * na) * np.exp(1j * phi)])


# --- compiled dispatch on the kind -----------------------------------------------------------------

@jit
def n_states(kind):
    if kind == MT_CV_BODY or kind == MT_CV_WORLD:
        return 36
    if kind == MT_CA_BODY or kind == MT_CA_WORLD:
        return 78
    if kind == MT_CJ_BODY:
        return 136
    return 0


@jit
def is_moving_target(kind):
    return (kind == MT_CV_BODY or kind == MT_CV_WORLD or kind == MT_CA_BODY or kind == MT_CA_WORLD
            or kind == MT_CJ_BODY)


@jit
def rates_cv(kind, p, e, s, u, ch, sh):
    """The right-hand side of a constant-velocity observer (36 numbers): ``ẑ``, ``S``, the reject
    count (constant between samples). ``u``: the flown turn rate; ``ch, sh``: the heading's cosine
    and sine (used by the world form only)."""
    if kind == MT_CV_BODY:
        return K.rates_cv_body(p[P_THETA], p[P_FLOOR_RATE], p[P_CONTINUOUS], e, s, u, ch, sh) + (0.0,)
    return K.rates_cv_world(p[P_THETA], p[P_FLOOR_RATE], p[P_CONTINUOUS], e, s, u, ch, sh) + (0.0,)


@jit
def rates_ca(kind, p, e, s, u, ch, sh):
    """The right-hand side of a constant-acceleration observer (78 numbers)."""
    if kind == MT_CA_BODY:
        return K.rates_ca_body(p[P_THETA], p[P_FLOOR_RATE], p[P_CONTINUOUS], e, s, u, ch, sh) + (0.0,)
    return K.rates_ca_world(p[P_THETA], p[P_FLOOR_RATE], p[P_CONTINUOUS], e, s, u, ch, sh) + (0.0,)


@jit
def _gated(p, e, s, nrej):
    """True if the sample ``s`` is rejected: its range residual is beyond ``gate · 2^nrej``."""
    gate = p[P_GATE]
    if not gate > 0.0:
        return False
    resid = abs(math.sqrt(max(s, 0.0)) - math.sqrt(max(e[0], 0.0)))
    return resid > gate * 2.0 ** min(nrej, 60.0)


@jit
def update_cv(kind, p, e, s, wgt):
    """The sample update of the continuous–discrete form (a tuple of 36 numbers); ``wgt`` is the
    sample's weight, the sample period (normalised). The continuous form is returned unchanged."""
    nrej = e[35]
    if p[P_CONTINUOUS] > 0.5:
        return K.update_cv_body(e, s, 0.0) + (nrej,)
    if _gated(p, e, s, nrej):
        return K.update_cv_body(e, s, 0.0) + (nrej + 1.0,)
    if kind == MT_CV_BODY:
        return K.update_cv_body(e, s, wgt) + (0.0,)
    return K.update_cv_world(e, s, wgt) + (0.0,)


@jit
def update_ca(kind, p, e, s, wgt):
    """:func:`update_cv` for the constant-acceleration observers (78 numbers)."""
    nrej = e[77]
    if p[P_CONTINUOUS] > 0.5:
        return K.update_ca_body(e, s, 0.0) + (nrej,)
    if _gated(p, e, s, nrej):
        return K.update_ca_body(e, s, 0.0) + (nrej + 1.0,)
    if kind == MT_CA_BODY:
        return K.update_ca_body(e, s, wgt) + (0.0,)
    return K.update_ca_world(e, s, wgt) + (0.0,)


@jit
def rates_cj(p, e, u):
    """The prediction of the constant-jerk filter (136 numbers): ``ẑ``, ``P``, the reject count."""
    return K.rates_kf_cj_body(p[P_QNOISE], e, u) + (0.0,)


@jit
def update_cj(p, e, s):
    """The constant-jerk filter's update at a sample ``s`` (a tuple of 136 numbers), behind the same
    range gate as :func:`update_cv`; the squared range's noise variance from the assumed range
    noise ``σ``: ``4 ρ̂² σ² + 2 σ⁴``."""
    nrej = e[135]
    if _gated(p, e, s, nrej):
        return K.held_kf_cj_body(e) + (nrej + 1.0,)
    sig2 = p[P_RSTD] * p[P_RSTD]
    r = 4.0 * max(e[0], 0.0) * sig2 + 2.0 * sig2 * sig2
    return K.update_kf_cj_body(e, s, r) + (0.0,)


@jit
def estimate(kind, e, ch, sh):
    """What the laws see: ``(ρ², x~, y~, w~1, w~2)``, the moving-frame estimate and the target's
    velocity in the drone's axes (the world form rotates its estimate by the heading ``ch, sh``)."""
    if kind == MT_CV_BODY or kind == MT_CA_BODY or kind == MT_CJ_BODY:
        return e[0], e[1], e[2], e[3], e[4]
    return (e[0], ch * e[1] + sh * e[2], -sh * e[1] + ch * e[2], ch * e[3] + sh * e[4],
            -sh * e[3] + ch * e[4])


@jit
def velocity_information(kind, e):
    """``λmin`` of the marginal information on the target velocity (see the module docstring)."""
    if kind == MT_CV_BODY:
        return K.velocity_information_cv_body(e)
    if kind == MT_CV_WORLD:
        return K.velocity_information_cv_world(e)
    if kind == MT_CA_BODY:
        return K.velocity_information_ca_body(e)
    if kind == MT_CJ_BODY:
        return K.velocity_information_kf_cj_body(e)
    return K.velocity_information_ca_world(e)


@jit
def local_stiffness(kind, p, e, u, ch, sh):
    """A bound on ``|λ|`` of the observer's Jacobian at its state ``e`` (generated, see
    :mod:`loiter.observers._moving_target_gen`)."""
    th = p[P_THETA]
    g = p[P_CONTINUOUS]
    if kind == MT_CV_BODY:
        return K.stiffness_cv_body(th, g, e, u, ch, sh)
    if kind == MT_CV_WORLD:
        return K.stiffness_cv_world(th, g, e, u, ch, sh)
    if kind == MT_CA_BODY:
        return K.stiffness_ca_body(th, g, e, u, ch, sh)
    if kind == MT_CJ_BODY:
        return K.stiffness_kf_cj_body(e, u)
    return K.stiffness_ca_world(th, g, e, u, ch, sh)


# --- the engine's entries (observers.register): the body frame, both forms ------------------------------

@jit
def engine_rates_cv(p, e, s, u, t):
    return K.rates_cv_body(p[P_THETA], p[P_FLOOR_RATE], p[P_CONTINUOUS], e, s, u, 1.0, 0.0) + (0.0,)


@jit
def engine_rates_ca(p, e, s, u, t):
    return K.rates_ca_body(p[P_THETA], p[P_FLOOR_RATE], p[P_CONTINUOUS], e, s, u, 1.0, 0.0) + (0.0,)


@jit
def engine_stiffness_cv(p, e, u, t):
    return K.stiffness_cv_body(p[P_THETA], p[P_CONTINUOUS], e, u, 1.0, 0.0)


@jit
def engine_stiffness_ca(p, e, u, t):
    return K.stiffness_ca_body(p[P_THETA], p[P_CONTINUOUS], e, u, 1.0, 0.0)


@jit
def engine_rates_cj(p, e, s, u, t):
    return rates_cj(p, e, u)


@jit
def engine_stiffness_cj(p, e, u, t):
    return K.stiffness_kf_cj_body(e, u)


@jit
def engine_update_cj(p, e, s, wgt):
    return update_cj(p, e, s)


@jit
def engine_update_cv(p, e, s, wgt):
    return update_cv(MT_CV_BODY, p, e, s, wgt)


@jit
def engine_update_ca(p, e, s, wgt):
    return update_ca(MT_CA_BODY, p, e, s, wgt)


# the engine's dispatch: the body frame (docs/moving-target.md), one kind per lift (one config class:
# its ``target_model`` field picks the kind it packs), both forms (the form is a parameter: the
# continuous form's update returns the state unchanged)
from . import ObserverKind, register  # noqa: E402 — the registry is defined before this module is imported

register(ObserverKind(MT_CV_BODY, "moving_target", n_total(7), engine_rates_cv, local_stiffness=engine_stiffness_cv,
                      config=MovingTargetObserver, sample_update=engine_update_cv))
register(ObserverKind(MT_CA_BODY, "moving_target_constant_acceleration", n_total(11), engine_rates_ca,
                      local_stiffness=engine_stiffness_ca, sample_update=engine_update_ca))
register(ObserverKind(MT_CJ_BODY, "moving_target_constant_jerk", n_total(15), engine_rates_cj,
                      local_stiffness=engine_stiffness_cj, sample_update=engine_update_cj))
