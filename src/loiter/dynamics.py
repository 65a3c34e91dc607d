"""The drone models and the maps between their frames (paper eqs. 1, 3–7; docs/theory.md §1–2).

Conventions (normalised units: airspeed 1, lengths in loiter radii):

* World (Dubins) model, eq. (1): ``x' = cos θ, y' = sin θ, θ' = u``, with ``(x, y)`` the drone's
  position *relative to the target*.
* Moving frame, eq. (3): ``(x~, y~) = R(θ) (x, y)`` with ``R(θ) = [[cos θ, sin θ], [-sin θ, cos θ]]``;
  ``x~`` is the position component along the heading, ``y~`` the component to the left.
  Dynamics, eq. (4): ``x~' = u y~ + 1``, ``y~' = -u x~``.
* Shifted frame, eq. (5): ``x̄ = x~``, ``ȳ = y~ + σ r`` where ``σ = +1`` for the counter-clockwise
  (CCW) loiter (target point ``(0, -r)`` in the moving frame, ``u = +1/r``) and ``σ = -1`` for the
  clockwise (CW) one (``(0, +r)``, ``u = -1/r``). The paper writes the CCW case.
* State-affine embedding, eq. (7): ``z = (ρ², x~, y~)``, ``z' = A z + u B z + b``, ``s = C z``.

Every function takes arrays with any leading batch shape and is pure.
"""

from __future__ import annotations

import numpy as np

from ._jit import jit

CCW = "ccw"
CW = "cw"
DIRECTIONS = (CCW, CW)

#: Paper eq. (7): the state-affine embedding ``z' = A z + u B z + b``, ``s = C z``.
A = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
B = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
b = np.array([0.0, 1.0, 0.0])
C = np.array([[1.0, 0.0, 0.0]])


def direction_sign(direction: str) -> float:
    """``+1`` for the CCW loiter, ``-1`` for the CW loiter (the mirror ``y~ -> -y~, u -> -u``)."""
    if direction == CCW:
        return 1.0
    if direction == CW:
        return -1.0
    raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")


def world_rhs(state: np.ndarray, u: np.ndarray, target_velocity: np.ndarray | None = None) -> np.ndarray:
    """Paper eq. (1) for the drone relative to the target: ``(x, y, θ)' = (cos θ - vTx, sin θ - vTy, u)``."""
    x, y, th = np.moveaxis(np.asarray(state, float), -1, 0)
    vx, vy = (0.0, 0.0) if target_velocity is None else np.moveaxis(np.asarray(target_velocity, float), -1, 0)
    return np.stack([np.cos(th) - vx, np.sin(th) - vy, np.broadcast_to(u, np.shape(th))], axis=-1)


def rotate(c, s, x, y):
    """Paper eq. (3), the one place it is written: ``(x~, y~) = R(θ) (x, y)`` given the heading's
    cosine ``c`` and sine ``s`` (the engine integrates the heading vector, not ``θ``): the
    position (or velocity) ``(x, y)`` relative to the target in the drone's axes, ``x~`` along the
    heading and ``y~`` to its left (docs/theory.md §1). Scalars or NumPy arrays;
    :func:`rotate_compiled` is the same function compiled, what the engine calls."""
    return c * x + s * y, -s * x + c * y


#: :func:`rotate` compiled (called by the engine's right-hand side; the same expression, so the same
#: numbers as the NumPy form)
rotate_compiled = jit(rotate)


def world_to_moving(x, y, theta):
    """Paper eq. (3): ``(x~, y~) = R(θ) (x, y)``."""
    return rotate(np.cos(theta), np.sin(theta), x, y)


def moving_to_world(xt, yt, theta):
    """Inverse of eq. (3): ``(x, y) = R(θ)ᵀ (x~, y~)``; the heading is not observable, so it is an input."""
    return rotate(np.cos(theta), -np.sin(theta), xt, yt)  # R(θ)ᵀ = R(-θ)


def moving_rhs(xt, yt, u, vt_along=0.0, vt_left=0.0):
    """Paper eq. (4) with a moving target (docs/theory.md §8): ``x~' = 1 + u y~ - v_T·e1``, ``y~' = -u x~ - v_T·e2``."""
    return 1.0 + u * yt - vt_along, -u * xt - vt_left


def moving_to_shifted(xt, yt, r=1.0, direction: str = CCW):
    """Paper eq. (5): ``(x̄, ȳ) = (x~, y~ + σ r)``; the loiter is the origin of this frame."""
    return xt, yt + direction_sign(direction) * r


def shifted_to_moving(xb, yb, r=1.0, direction: str = CCW):
    """Inverse of eq. (5)."""
    return xb, yb - direction_sign(direction) * r


def shifted_rhs(xb, yb, u, r=1.0, direction: str = CCW):
    """Paper eq. (5): ``x̄' = u ȳ + 1 - σ r u``, ``ȳ' = -u x̄``."""
    return u * yb + 1.0 - direction_sign(direction) * r * u, -u * xb


def embed(xt, yt):
    """Paper eq. (7): ``z = (ρ², x~, y~)``, stacked on a trailing axis of length 3."""
    xt, yt = np.broadcast_arrays(np.asarray(xt, float), np.asarray(yt, float))
    return np.stack([xt**2 + yt**2, xt, yt], axis=-1)


def unembed(z):
    """Back from the embedding to the moving frame: ``(x~, y~) = (z2, z3)``."""
    z = np.asarray(z, float)
    return z[..., 1], z[..., 2]


def manifold_defect(z):
    """``z1 - (z2² + z3²)``: zero on the invariant manifold of eq. (10)."""
    z = np.asarray(z, float)
    return z[..., 0] - (z[..., 1] ** 2 + z[..., 2] ** 2)


def embedded_rhs(z, u):
    """Paper eq. (7): ``z' = A z + u B z + b`` (batch over leading axes)."""
    z = np.asarray(z, float)
    u = np.asarray(u, float)[..., None]
    return z @ A.T + u * (z @ B.T) + b


def observability_determinant(u):
    """Determinant of the observability matrix of ``(A + u B, C)`` for a frozen input: ``4u`` (docs/theory.md §2)."""
    u = np.asarray(u, float)
    Au = A + u[..., None, None] * B
    c = np.broadcast_to(C, Au.shape[:-2] + (1, 3))
    o = np.concatenate([c, c @ Au, c @ Au @ Au], axis=-2)
    return np.linalg.det(o)


def squared_range(x, y):
    """Paper eq. (6): the measured output ``s = ρ² = x² + y² = x~² + y~²``."""
    return np.asarray(x, float) ** 2 + np.asarray(y, float) ** 2


def reduced_distance(xt, yt, r=1.0, direction: str = CCW):
    """Distance in the reduced plane to the loiter point, ``|(x̄, ȳ)|`` (the Lyapunov ``√V`` of docs/theory.md §4)."""
    xb, yb = moving_to_shifted(xt, yt, r, direction)
    return np.hypot(xb, yb)


def mirror(xt, yt, u):
    """The CCW ↔ CW symmetry ``(x~, y~, u) -> (x~, -y~, -u)``."""
    return xt, -np.asarray(yt), -np.asarray(u)
