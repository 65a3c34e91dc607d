"""A continuous-time (Kalman–Bucy) extended Kalman filter on the embedding of paper eq. (7).

For a known input the embedding ``z' = A(u) z + b + w``, ``s = C z + v`` is linear in ``z``, so the
"extended" filter is the Kalman–Bucy filter with the input-dependent ``A(u) = A + u B``::

    ẑ' = A(u) ẑ + b - K (C ẑ - s),     K = P Cᵀ R⁻¹
    P'  = A(u) P + P A(u)ᵀ + Q - P Cᵀ R⁻¹ C P

It runs **continuously on the held measurement** (the engine's zero-order hold of the last
sample): it is the continuous-time filter, not a discrete update at the sample instants.

Noise model, set in physical units and converted with the scenario's normalisation in ``pack``:

* ``measurement_std`` [m²]: standard deviation σ_s of the noise on one sample of ``s = ρ²``. From a
  range sensor of std ``σ_ρ`` [m] at range ``ρ``, ``σ_s ≈ 2 ρ σ_ρ``; from a slant-range sensor at
  altitude ``h``, ``σ_s ≈ 2 sqrt(ρ² + h²) σ`` (see :mod:`loiter.sensor`).
* ``measurement_period`` [s]: the sample period Δ (the time each held sample lasts). The
  continuous-time measurement-noise spectral density is ``R = σ_s² Δ`` [m⁴ s]: white noise of
  that density averaged over Δ has the per-sample variance σ_s².
* ``process_std`` [m/√s]: intensity of a white velocity disturbance (gusts, target motion) on
  ``x~'`` and ``y~'``: over a time τ the unmodelled drift of ``x~`` and ``y~`` has std
  ``process_std · √τ``. ``Q = diag(0, q, q)``, ``q = process_std²`` [m²/s]. The disturbance's exact
  effect on ``ρ²`` (``2 p·w``, state dependent) is left out of ``Q``: the model ``ρ²' = 2 x~`` is kept
  and the measurement of ``ρ²`` corrects it directly.

Normalised (``L`` the loiter radius, ``T = L / v``): ``σ_n = σ_s / L²``, ``Δ_n = Δ / T``,
``R_n = σ_n² Δ_n``, ``q_n = q T / L²``.

Prior: the range-only start ``ẑ(0) = (ρ²(0), 0, 0)`` takes ``ẑ1`` from the first sample (error
variance σ_s²) and knows nothing of the direction, so ``P(0) = diag(σ_s², σ0², σ0²)`` with
``σ0 = initial_std · ρ(0)`` (default ``1/√2``: the error ``(x~, y~)`` has norm ``ρ(0)`` in an unknown
direction). The initial gain is ``(1/Δ_n, 0, 0)``.

The state holds the scaled covariance ``X = D⁻¹ P D⁻¹``, ``D = diag(σ_n, 1, 1)``, so that the prior
is norm-free, ``X(0) = diag(1, σ0², σ0²)`` (:meth:`EKFObserver.initial_state` is not given the
normalisation; RK4 is invariant under this linear change of variables, so the numbers are those of
integrating ``P`` itself).

Numerics, measured on the paper's 24 starts in [-10, 10]² (HALE scenario, RK4 at ``dt = 0.05 s``,
``dt_n = 0.0102``, law of [3]) — they decided the form above:

* With ``P11(0) = 0`` (the first sample taken as exact) ``P`` starts on the boundary of the cone and
  the truncation error made it indefinite in all 24 runs (``λmin`` down to -2e-3, shrinking like
  ``dt⁴``); at ``process_std = 0.5`` one run then diverged. From ``P11(0) = σ_s²`` it stays positive
  definite (checked along trajectories by the tests).
* The information form (``Y = P⁻¹``) follows the stiff first transient as well, but lost
  definiteness at the first turn after a long straight segment (law with ``a = 0``;
  ``cond(P)`` ~ 1e8 there); a log-Cholesky factor of ``P`` is positive definite by construction but
  follows the first transient worse (median time to ``|e| < 1e-3``: 14 against 2.6).
* Stiffness: with a wide prior the filter learns ``x~ = ρ ρ'`` almost at once; the spectral radius
  of ``A - K C`` peaks at about ``1.4 (σ0² / R_n)^{1/3}`` at a time of order ``(R_n / σ0²)^{1/3}``
  (measured from ``P11(0) = 0`` for ``R_n`` in [1e-7, 1e-3], ``σ0`` in [3.5, 21]), and the
  covariance equation's own modes are twice as fast. At the HALE step ``measurement_std = 600 m²``
  (``R_n = 5.2e-4``) is already too stiff (4 of 24 runs non-finite; 300 m²: 18); see
  :meth:`EKFObserver.stiffness`.
* After a long straight segment the filter knows ``ρ²`` and ``x~`` to ~1e-6 and ``y~`` not at all;
  at the next turn it reads ``y~`` off ``x~' = u y~ + 1`` with a gain of a few hundred (normalised)
  — the Kalman–Bucy counterpart of the Kalman-like observer's gain blow-up (docs/theory.md §7). With
  ``process_std = 0`` and the law with ``a = 0`` RK4 lost 2 of 24 runs to it; with the default
  noise none.

**In the batch engine the covariance is not RK4's** (docs/theory.md §7.1): the lanes advance ``X``
over each stage by :func:`covariance_step`, a Strang splitting of the Riccati equation into its
linear part and its measurement part, both exact, with the flown turn rate of the previous stage
held. It maps a positive definite ``P`` to one for any input and any step; RK4 did not when a
switching law's command changed sign between the stages (the compare suite's run with the exact
time-optimal law and a target at 0.3 v: ``P`` indefinite, then non-finite within 0.5–1.6 R/v at every
step down to dt/32). The estimate ``ẑ`` is RK4's, with the gain of its stage. :func:`rates` is the
continuous filter, which the reference path, the controller and the linearisation integrate. The
measurements above were taken with RK4 on the covariance.

State layout (9 numbers): ``ẑ1, ẑ2, ẑ3, X11, X12, X13, X22, X23, X33``; :func:`covariance`
returns ``P``.
"""

from __future__ import annotations

import functools
import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from .._config import Area, Frozen, Time
from .._jit import jit
from ..units import Normalisation
from .base import N_PARAMS, prediction
from .kalman_like import error_matrix_radius

EKF = 31

#: index of the entries of the scaled covariance ``X = D⁻¹ P D⁻¹`` in the observer's state
X11, X12, X13, X22, X23, X33 = 3, 4, 5, 6, 7, 8

#: initial range (loiter radii) at which :meth:`EKFObserver.stiffness` evaluates the first
#: transient; the paper's starts lie in [-10, 10]², so within 14.2 radii
STIFFNESS_RANGE = 15.0

#: smallest first range (loiter radii) used for the prior
_MIN_RANGE = 1e-3


class EKFObserver(Frozen):
    """Continuous-time extended Kalman filter (Kalman–Bucy) on ``z = (ρ², x~, y~)``.

    Parameters
    ----------
    measurement_std : area [m²] > 0
        Std σ_s of the noise on one sample of the squared range ``s``.
    measurement_period : time [s] > 0
        The time Δ one sample is held; ``R = σ_s² Δ``.
    process_std : float [m/√s] ≥ 0
        White velocity-disturbance intensity on ``x~``, ``y~``; ``Q = diag(0, q, q)``.
        ``0`` lets the gain fall to zero on the loiter (the filter stops listening).
    initial_std : float > 0
        Prior std of ``x~`` and ``y~`` as a fraction of the first range ``ρ(0)``.
    """

    kind: Literal["ekf"] = "ekf"
    measurement_std: Area = Field(1000.0, gt=0.0)
    measurement_period: Time = Field(1.0, gt=0.0)
    process_std: float = Field(2.0, ge=0.0, allow_inf_nan=False)
    initial_std: float = Field(1.0 / math.sqrt(2.0), gt=0.0, allow_inf_nan=False)

    n_states: ClassVar[int] = 9

    def noise(self, norm: Normalisation) -> tuple[float, float, float]:
        """``(R_n, q_n, σ_n)``: normalised measurement density, process density, sample std."""
        L, T = norm.length, norm.time
        sigma = self.measurement_std / L**2
        r = sigma**2 * self.measurement_period / T
        q = self.process_std**2 * T / L**2
        return r, q, sigma

    def pack(self, norm: Normalisation) -> tuple[int, np.ndarray]:
        r, q, sigma = self.noise(norm)
        p = np.zeros(N_PARAMS)
        p[0], p[1], p[2] = 1.0 / r, q, sigma
        return EKF, p

    def initial_state(self, zhat0: np.ndarray) -> np.ndarray:
        zhat0 = np.asarray(zhat0, float)
        out = np.zeros(zhat0.shape[:-1] + (9,))
        out[..., :3] = zhat0
        out[..., X11] = 1.0
        out[..., X22] = out[..., X33] = self.initial_std**2 * np.maximum(zhat0[..., 0], _MIN_RANGE**2)
        return out

    def stiffness(self, umax: float, norm: Normalisation | None = None) -> np.ndarray:
        """Eigenvalues the RK4 step must resolve (for the step-size check), estimated.

        For a constant turn rate ``P(t)`` does not depend on the estimate: the Riccati equation is
        solved (exactly, by propagating its Hamiltonian system) from the prior of a start at
        :data:`STIFFNESS_RANGE` loiter radii, for ``u = 0, umax/2, umax`` (``-u`` is the mirror
        image), over 40 time units on a geometric grid that resolves the first transient.
        Returned: twice the eigenvalues of ``A(u) - K(t) C`` (the error dynamics) and of their
        pairwise sums (the modes of the covariance equation). The factor 2 is a margin measured at
        the HALE step (24 paper starts): the constant-turn estimate alone accepts
        ``measurement_std = 500 m²``, where the turn reversal inside the first transient made
        5 of 24 runs non-finite (600 m²: 4, 700 m² and above: none); with the margin 1000 m² is
        accepted and 800 m² and below refused. An estimate, not a bound: a start farther away peaks higher
        (like ``ρ(0)^{2/3}``), and so does a turn after a long straight segment (module doc): along
        the trajectory the engine evaluates :func:`local_stiffness` at every step and flags (then
        re-runs with a smaller step) a run that leaves RK4's region (status ``step_unstable``).

        ``R`` and ``q`` are physical, so the estimate needs the scenario's normalisation ``norm``.
        Without it — the scenario's step check calls ``stiffness(umax)`` only — nothing can be said
        and an empty array is returned: the step is then not checked for this observer.
        """
        if norm is None:
            return np.zeros(0)
        r, q, sigma = self.noise(norm)
        p0 = (self.initial_std * STIFFNESS_RANGE) ** 2
        return 2.0 * _stiffness_cached(float(r), float(q), float(sigma**2), float(p0), float(umax))


def _riccati_eigs(r: float, q: float, p11: float, p0: float, u: float, t_end: float = 40.0,
                  n: int = 120) -> np.ndarray:
    """Eigenvalues of ``A(u) - K C`` and their pairwise sums along ``P(t)`` from
    ``P(0) = diag(p11, p0, p0)`` at constant ``u`` (geometric time grid)."""
    A = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, u], [0.0, -u, 0.0]])
    CtC = np.zeros((3, 3))
    CtC[0, 0] = 1.0 / r
    Q = np.diag([0.0, q, q])
    # P = Y X⁻¹ with [X; Y]' = H [X; Y], H = [[-Aᵀ, CᵀR⁻¹C], [Q, A]]; restarted from (I, P) each step
    H = np.block([[-A.T, CtC], [Q, A]])
    t0 = 1e-3 * min(1.0, (r / p0) ** (1.0 / 3.0))
    times = np.concatenate([[0.0], np.geomspace(t0, t_end, n)])
    P = np.diag([p11, p0, p0])
    out = []
    from scipy.linalg import (
        expm,  # here: scipy.linalg costs 0.2 s to import, most runs never need it
    )

    for dt in np.diff(times):
        E = expm(H * dt)
        X = E[:3, :3] + E[:3, 3:] @ P
        Y = E[3:, :3] + E[3:, 3:] @ P
        P = np.linalg.solve(X.T, Y.T).T
        P = 0.5 * (P + P.T)
        lam = np.linalg.eigvals(A - np.outer(P[:, 0] / r, [1.0, 0.0, 0.0]))
        out.append(lam)
        out.append((lam[:, None] + lam[None, :]).ravel())
    return np.concatenate(out)


@functools.lru_cache(maxsize=256)
def _stiffness_cached(r: float, q: float, p11: float, p0: float, umax: float) -> np.ndarray:
    return np.concatenate([_riccati_eigs(r, q, p11, p0, u) for u in (0.0, 0.5 * umax, umax)])


def covariance(ep: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The covariance ``P = D X D`` (…, 3, 3) from the packed parameters ``ep`` and the filter
    states ``e`` (…, 9)."""
    e = np.asarray(e, float)
    X = np.stack([e[..., [X11, X12, X13]], e[..., [X12, X22, X23]], e[..., [X13, X23, X33]]], -2)
    d = np.array([float(np.asarray(ep)[2]), 1.0, 1.0])
    return X * d[:, None] * d[None, :]


@jit
def gain(p, e):
    """``K = P Cᵀ R⁻¹ = (σ_n² X11, σ_n X12, σ_n X13) / R_n`` (``p = [1/R_n, q_n, σ_n, ...]``)."""
    sg = p[2]
    return sg * sg * e[X11] * p[0], sg * e[X12] * p[0], sg * e[X13] * p[0]


@jit
def rates(p, e, s, u, t):
    """``ẑ' = A(u)ẑ + b - K (ẑ1 - s)``, ``P' = A(u)P + PA(u)ᵀ + Q - P Cᵀ R⁻¹ C P`` written for
    ``X = D⁻¹ P D⁻¹``.

    ``p = [1/R_n, q_n, σ_n, ...]``, ``Q = diag(0, q, q)``,
    ``A(u) = [[0, 2, 0], [0, 0, u], [0, -u, 0]]``.
    """
    ri = p[0]
    q = p[1]
    sg = p[2]
    k1, k2, k3 = gain(p, e)
    innov = e[0] - s
    p11 = sg * sg * e[X11]
    p12 = sg * e[X12]
    p13 = sg * e[X13]
    p22 = e[X22]
    p23 = e[X23]
    p33 = e[X33]
    # in state order: ẑ, then X11, X12, X13, X22, X23, X33
    f1, f2, f3 = prediction(e[0], e[1], e[2], u)
    return (f1 - k1 * innov,
            f2 - k2 * innov,
            f3 - k3 * innov,
            (4.0 * p12 - p11 * p11 * ri) / (sg * sg),
            (2.0 * p22 + u * p13 - p11 * p12 * ri) / sg,
            (2.0 * p23 - u * p12 - p11 * p13 * ri) / sg,
            2.0 * u * p23 + q - p12 * p12 * ri,
            u * (p33 - p22) - p12 * p13 * ri,
            -2.0 * u * p23 + q - p13 * p13 * ri)


@jit
def local_stiffness(p, e, u, t):
    """A bound on ``|λ|`` of the filter's Jacobian at its state ``e``: block triangular (``P'`` does
    not depend on ``ẑ``); the error matrix ``A(u) - K C`` with the current gain ``K = P Cᵀ R⁻¹`` has
    spectral radius at most :func:`~loiter.observers.kalman_like.error_matrix_radius`, and the
    linearised Riccati equation ``δP' = (A - KC) δP + δP (A - KC)ᵀ`` has the pairwise sums of its
    eigenvalues, so twice that bound covers both."""
    k1, k2, k3 = gain(p, e)
    return 2.0 * error_matrix_radius(k1, k2, k3, u)


# --- the covariance step the engine takes (docs/theory.md, "The EKF's covariance step") ----------

@jit
def _x_minus_sin_over_cube(x):
    """``(x - sin x) / x³``, accurate near 0 (its series below |x| = 0.1)."""
    if abs(x) < 0.1:
        x2 = x * x
        return 1.0 / 6.0 - x2 * (1.0 / 120.0 - x2 * (1.0 / 5040.0 - x2 / 362880.0))
    return (x - math.sin(x)) / (x * x * x)


@jit
def _lyapunov(p11, p12, p13, p22, p23, p33, u, q, h):
    """The exact flow over ``h`` of ``P' = A(u) P + P A(u)ᵀ + Q`` (``u`` held):
    ``F P Fᵀ + ∫₀ʰ e^{As} Q e^{Aᵀs} ds`` with ``F = e^{A(u) h}`` in closed form (the ``(x~, y~)``
    block turns at rate ``u``, ``ρ²`` integrates ``2 x~``). A congruence plus a positive
    semidefinite term: positive definite in, positive definite out."""
    x = u * h
    c = math.cos(x)
    s = math.sin(x)
    g3 = _x_minus_sin_over_cube(x)
    f12 = 2.0 * (h if u == 0.0 else s / u)  # 2 sin(uh)/u
    hs = math.sin(0.5 * x)
    f13 = 0.0 if u == 0.0 else 4.0 * hs * hs / u  # 2 (1 - cos(uh))/u
    # G = F P (rows of F: (1, f12, f13), (0, c, s), (0, -s, c)); the entries F P Fᵀ needs
    g11 = p11 + f12 * p12 + f13 * p13
    g12 = p12 + f12 * p22 + f13 * p23
    g13 = p13 + f12 * p23 + f13 * p33
    g22 = c * p22 + s * p23
    g23 = c * p23 + s * p33
    g32 = -s * p22 + c * p23
    g33 = -s * p23 + c * p33
    q12 = q * (h * h if u == 0.0 else 4.0 * hs * hs / (u * u))
    return (g11 + f12 * g12 + f13 * g13 + q * 8.0 * h * h * h * g3,
            c * g12 + s * g13 + q12,
            -s * g12 + c * g13 - q * 2.0 * h * h * x * g3,
            c * g22 + s * g23 + q * h,
            -s * g22 + c * g23,
            -s * g32 + c * g33 + q * h)


@jit
def _measurement(p11, p12, p13, p22, p23, p33, ri, h):
    """The exact flow over ``h`` of ``P' = -P Cᵀ R⁻¹ C P``: ``(P⁻¹ + h CᵀR⁻¹C)⁻¹``, the Kalman update
    by a measurement of ``ρ²`` with variance ``R / h``, in Joseph's form ``G P Gᵀ + (R/h) k kᵀ``
    (``k = P Cᵀ / (R/h + P11)``, ``G = I - k C``): positive definite whatever the rounding."""
    rh = 1.0 / (ri * h)
    d = rh + p11
    k1 = p11 / d
    k2 = p12 / d
    k3 = p13 / d
    a = 1.0 - k1
    # G P with G = [[a, 0, 0], [-k2, 1, 0], [-k3, 0, 1]] (the entries G P Gᵀ needs)
    m11 = a * p11
    m21 = p12 - k2 * p11
    m22 = p22 - k2 * p12
    m23 = p23 - k2 * p13
    m31 = p13 - k3 * p11
    m33 = p33 - k3 * p13
    return (a * m11 + rh * k1 * k1,
            a * m21 + rh * k1 * k2,
            a * m31 + rh * k1 * k3,
            m22 - k2 * m21 + rh * k2 * k2,
            m23 - k3 * m21 + rh * k2 * k3,
            m33 - k3 * m31 + rh * k3 * k3)


@jit
def covariance_step(p, x11, x12, x13, x22, x23, x33, u, h):
    """The scaled covariance ``X`` advanced over ``h`` with the input ``u`` held: the Strang
    splitting of the Riccati equation into its linear part (exact, :func:`_lyapunov`) and its
    measurement part (exact, :func:`_measurement`) — half, whole, half. Each part maps a symmetric
    positive definite matrix to one, so the step does for any ``u`` and any ``h``; it is second
    order in ``h``. Returns the six entries of ``X`` in state order."""
    ri = p[0]
    q = p[1]
    sg = p[2]
    a = _lyapunov(sg * sg * x11, sg * x12, sg * x13, x22, x23, x33, u, q, 0.5 * h)
    b = _measurement(a[0], a[1], a[2], a[3], a[4], a[5], ri, h)
    c = _lyapunov(b[0], b[1], b[2], b[3], b[4], b[5], u, q, 0.5 * h)
    return c[0] / (sg * sg), c[1] / sg, c[2] / sg, c[3], c[4], c[5]


from . import ObserverKind, register  # noqa: E402 — the registry is defined before this module is imported

register(ObserverKind(EKF, "ekf", EKFObserver.n_states, rates, local_stiffness=local_stiffness, config=EKFObserver))
