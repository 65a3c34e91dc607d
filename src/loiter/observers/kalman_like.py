"""The Kalman-like observer for state-affine systems, with an information floor (docs/theory.md §7).

Hammouri & de León Morales (1990), Besançon (2007), applied to the embedding of paper eq. (7)
``z' = A(u) z + b``, ``s = C z``, ``A(u) = A + u B``::

    ẑ' = A(u) ẑ + b - S⁻¹ Cᵀ (C ẑ - s)
    S'  = -θ S - A(u)ᵀ S - S A(u) + Cᵀ C + (θ + 2) f I          S(0) = s0 I,  θ > 0

The paper (Remark 2) leaves coupling this observer with the guidance law as an open challenge.
Without the last term (``f = 0``) it is the textbook observer: with ``e = ẑ - z`` and
``V = eᵀ S e``, ``V' = -θ V - (C e)²`` for *any* input, and ``e → 0`` exponentially when the input
is regularly persistent. On a circle flown at constant ``u`` the error eigenvalues are exactly
``-θ`` and ``-θ ± i u``: ``S`` settles to the solution of ``θS + AᵀS + SA = CᵀC``, which gives
``A - S⁻¹CᵀC = -θ I - S⁻¹AᵀS``, similar to ``-θ I - Aᵀ``; so ``θ`` is the local decay rate (the
paper's observer reaches at best 1.0, at α ≈ 3, docs/theory.md §3).

**Why a safeguard.** In straight flight (``u = 0``) the ``y~`` direction is unobservable
(docs/theory.md §2): the ``(3, 3)`` entry of ``S`` obeys ``S33' = -θ S33`` and the smallest eigenvalue
of ``S`` decays like ``e^{-θt}``. The gain ``S⁻¹Cᵀ`` itself grows only slowly during the straight
segment (linearly in time; not at all from ``S(0) = s0 I``), but ``S⁻¹`` holds a huge variance in
the ``y~`` direction, and as soon as the drone turns again that variance is poured into the gain:
measured at ``θ = 1`` from the loiter's steady ``S``, a straight segment of 10 / 15 / 20 time
units is followed by a gain peak ``|S⁻¹Cᵀ|`` of 2.5e2 / 4.8e3 / 9.2e4 and an error-matrix
spectral radius of 8.6 / 23 / 63 — noise amplification and RK4 stiffness growing without bound.

**The safeguard: an information floor** ``+(θ + 2) f I`` in ``S'`` (``f = floor``). It is smooth,
costs three additions, and keeps the equation for ``S`` linear. It guarantees
``λmin(S(t)) ≥ min(s0, f)`` for every input: for a unit eigenvector ``v`` of ``λ = λmin(S)``,
``vᵀ(A(u)ᵀS + S A(u))v = 2λ vᵀA v = 4λ v1 v2 ≤ 2λ`` (the ``u B`` part is skew and drops out;
``|v1 v2| ≤ 1/2``), so ``λ' ≥ -(θ + 2) λ + (θ + 2) f``. Hence the gain is bounded,
``|S⁻¹Cᵀ| ≤ 1 / min(s0, f)``, in every flight condition. The price: the term is a fictitious
measurement of the whole state, so ``V' = -θ V - (C e)² + (θ + 2) f |e|²``; where ``S`` is well
above the floor (turning flight) this is a small perturbation (``V' ≤ -(θ - (θ + 2) f / λmin(S)) V``),
and in straight flight it stops the forgetting of the unobservable direction instead of letting
``S⁻¹`` grow. ``floor = 0`` switches the safeguard off (the textbook observer).

Measured in the closed loop with the law of [3] (HALE scenario, RK4 at ``dt = 0.05 s``, the
paper's 24 starts in [-10, 10]², 300 s): with the defaults every run converges (``|e| < 1e-3``
after at most 27 time units, median 18; final ``|e|`` ≤ 2.5e-9, the integration floor); the floor
costs some speed (without it: at most 13.5, median 12). With the law's ``a = 0``, which flies
straight while ``ẑ2 < -ε``, the floor-less observer wrecked 2 of 24 runs at that fixed step (``|e|``
~ 1e12 after 8 and 12 time units of straight flight: the gain spike took RK4 out of its region;
the engine's step check along the trajectory now flags such runs and re-runs them with a smaller
step, see :func:`local_stiffness`) and the default floor converges all of them. The default
``floor = 0.01`` bounds the gain by 100; RK4 at the HALE step (``dt_n = 0.0102``) needs
``floor ≥ 0.004`` (:meth:`KalmanLikeObserver.stiffness`). ``θ = 2`` converged slower than ``θ = 1``
in the closed loop (final median 3e-4 against 2e-9): from far starts the law flies a slow, wide
spiral where ``u`` is small and a faster forgetting loses information.

Parameters are normalised (time in R/v, like the paper's α): ``theta`` is a rate, ``s0`` and
``floor`` are entries of the information matrix of ``z = (ρ², x~, y~)`` in loiter radii.

State layout (9 numbers): ``ẑ1, ẑ2, ẑ3, S11, S12, S13, S22, S23, S33``.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from .._config import Frozen
from .._jit import jit
from ..units import Normalisation
from .base import N_PARAMS, floor_gain_bound, prediction

KALMAN_LIKE = 30

#: index of the entries of ``S`` in the observer's state, row-major upper triangle
S11, S12, S13, S22, S23, S33 = 3, 4, 5, 6, 7, 8


class KalmanLikeObserver(Frozen):
    """Kalman-like observer (Hammouri & de León Morales 1990) with an information floor.

    Parameters (normalised units)
    -----------------------------
    theta : float > 0
        Forgetting rate θ; on a circle flown at constant turn rate the error decays like ``e^{-θt}``.
    s0 : float > 0
        Initial information ``S(0) = s0 I``; the initial gain is ``(1/s0, 0, 0)``.
    floor : float ≥ 0
        Guaranteed lower bound on ``λmin(S)`` (when ``s0 ≥ floor``); the gain stays below
        ``1/min(s0, floor)``. ``0`` switches the safeguard off.
    """

    kind: Literal["kalman_like"] = "kalman_like"
    theta: float = Field(1.0, gt=0.0, allow_inf_nan=False)
    s0: float = Field(1.0, gt=0.0, allow_inf_nan=False)
    floor: float = Field(0.01, ge=0.0, allow_inf_nan=False)

    n_states: ClassVar[int] = 9

    def pack(self, norm: Normalisation) -> tuple[int, np.ndarray]:
        p = np.zeros(N_PARAMS)
        p[0] = self.theta
        p[1] = (self.theta + 2.0) * self.floor
        return KALMAN_LIKE, p

    def initial_state(self, zhat0: np.ndarray) -> np.ndarray:
        zhat0 = np.asarray(zhat0, float)
        out = np.zeros(zhat0.shape[:-1] + (9,))
        out[..., :3] = zhat0
        out[..., S11] = out[..., S22] = out[..., S33] = self.s0
        return out

    @property
    def gain_bound(self) -> float:
        """Upper bound on ``|S⁻¹Cᵀ|`` (``inf`` without the safeguard)."""
        return floor_gain_bound(self.s0, self.floor)

    def stiffness(self, umax: float, norm: Normalisation | None = None) -> np.ndarray:
        """Eigenvalues the RK4 step must resolve (for the step-size check), conservatively.

        The error matrix ``A(u) - K C`` has spectral radius at most
        ``|A(u)| + |K| ≤ sqrt(4 + umax²) + 1/min(s0, floor)``, in an unknown direction of the left
        half plane: the half disk of that radius is returned (sampled on its boundary), with the
        eigenvalues ``-θ``, ``-θ ± i u``, ``-θ ± 2 i u`` of the (linear) equation for ``S``.
        Without the safeguard the gain is unbounded; the initial gain ``1/s0`` is used then and
        the check only covers the start; along the trajectory the engine evaluates
        :func:`local_stiffness` at every step and flags (then re-runs with a smaller step) a run
        whose gain grows out of RK4's region (status ``step_unstable``).
        """
        lo = min(self.s0, self.floor) if self.floor > 0.0 else self.s0
        radius = math.sqrt(4.0 + umax**2) + 1.0 / lo
        phi = np.linspace(0.5 * np.pi, 1.5 * np.pi, 73)
        disk = radius * np.exp(1j * phi)
        s_eq = -self.theta + 1j * umax * np.array([0.0, 1.0, -1.0, 2.0, -2.0])
        return np.concatenate([disk, s_eq])


@jit
def gain(e):
    """``K = S⁻¹ Cᵀ`` (the first column of ``S⁻¹``) by cofactors: ``(k1, k2, k3)``."""
    a11, a12, a13, a22, a23, a33 = e[S11], e[S12], e[S13], e[S22], e[S23], e[S33]
    c1 = a22 * a33 - a23 * a23
    c2 = a13 * a23 - a12 * a33
    c3 = a12 * a23 - a13 * a22
    det = a11 * c1 + a12 * c2 + a13 * c3
    return c1 / det, c2 / det, c3 / det


@jit
def rates(p, e, s, u, t):
    """``ẑ' = A(u)ẑ + b - S⁻¹Cᵀ(ẑ1 - s)``, ``S' = -θS - A(u)ᵀS - SA(u) + CᵀC + c I``.

    ``p = [θ, c = (θ + 2) floor, ...]``; ``A(u) = [[0, 2, 0], [0, 0, u], [0, -u, 0]]``.
    """
    th = p[0]
    c = p[1]
    k1, k2, k3 = gain(e)
    innov = e[0] - s
    a11, a12, a13, a22, a23, a33 = e[S11], e[S12], e[S13], e[S22], e[S23], e[S33]
    # in state order: ẑ, then S11, S12, S13, S22, S23, S33
    f1, f2, f3 = prediction(e[0], e[1], e[2], u)
    return (f1 - k1 * innov,
            f2 - k2 * innov,
            f3 - k3 * innov,
            -th * a11 + 1.0 + c,
            -th * a12 - 2.0 * a11 + u * a13,
            -th * a13 - u * a12,
            -th * a22 - 4.0 * a12 + 2.0 * u * a23 + c,
            -th * a23 - 2.0 * a13 + u * (a33 - a22),
            -th * a33 - 2.0 * u * a23 + c)


@jit
def error_matrix_radius(k1, k2, k3, u):
    """An upper bound on the spectral radius of the error matrix ``M = A(u) - K C`` with the gain
    ``K = (k1, k2, k3)`` (``C = (1, 0, 0)``): the smaller of two.

    * Gershgorin, the largest absolute row sum ``max(|k1| + 2, |k2| + |u|, |k3| + |u|)``: tight when
      ``k1`` dominates, but ``|k3|`` itself when the gain on ``y~`` is large, where the eigenvalues
      are only of order ``(2 |u k3|)^{1/3}`` (a filter that has learnt ``ρ²`` and ``x~`` and not ``y~``
      reading ``y~`` off the first turn: gains of 1e3–1e4 with eigenvalues of 20–50);
    * Cauchy: every root of ``det(λ - M) = λ³ + a2 λ² + a1 λ + a0`` (``a2 = k1``,
      ``a1 = u² + 2 k2``, ``a0 = k1 u² + 2 u k3``) has ``|λ| ≤ r``, the positive root of
      ``x³ - |a2| x² - |a1| x - |a0|``. ``r < 2 max(|a2|, |a1|^½, |a0|^⅓)`` (the polynomial is
      positive there); Newton's method from that point stays above ``r`` (the polynomial is
      increasing and convex beyond ``r``), so every iterate is a bound; four give ``r`` to about 1e-4.
    """
    au = abs(u)
    gersh = max(abs(k1) + 2.0, max(abs(k2), abs(k3)) + au)
    a2 = abs(k1)
    a1 = abs(u * u + 2.0 * k2)
    a0 = abs(k1 * u * u + 2.0 * u * k3)
    x = max(2.0 * max(max(a2, math.sqrt(a1)), a0 ** (1.0 / 3.0)), 1e-6)
    for _ in range(4):
        f = ((x - a2) * x - a1) * x - a0
        df = (3.0 * x - 2.0 * a2) * x - a1
        x -= f / df
    return min(gersh, x)


@jit
def local_stiffness(p, e, u, t):
    """A bound on ``|λ|`` of the observer's Jacobian at its state ``e``: the Jacobian is block
    triangular (``S'`` does not depend on ``ẑ``), so its eigenvalues are those of the error matrix
    ``A(u) - K C`` with the current gain ``K = S⁻¹Cᵀ`` — bounded by :func:`error_matrix_radius` — and
    those of the linear equation for ``S``, ``-θ``, ``-θ ± i u``, ``-θ ± 2 i u`` (modulus at most
    ``θ + 2 |u|``)."""
    k1, k2, k3 = gain(e)
    au = abs(u)
    return max(error_matrix_radius(k1, k2, k3, u), p[0] + 2.0 * au)


from . import ObserverKind, register  # noqa: E402 — the registry is defined before this module is imported

register(ObserverKind(KALMAN_LIKE, "kalman_like", KalmanLikeObserver.n_states, rates,
                      local_stiffness=local_stiffness, config=KalmanLikeObserver))
