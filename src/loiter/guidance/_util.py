"""Small compiled helpers shared by the baseline laws (saturation, sign, angle wrap, range rate)."""

from __future__ import annotations

import math

from .._jit import jit

#: ranges below this (in loiter radii) are treated as zero (the bearing is undefined there)
RHO_FLOOR = 1e-9


@jit
def sat(x, lim):
    """``x`` clipped to ``[-lim, lim]``."""
    return min(max(x, -lim), lim)


@jit
def sgn(x):
    """The sign of ``x`` (``0`` at ``0``)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@jit
def wrap(a):
    """``a`` wrapped to ``[-π, π)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@jit
def range_and_rate(z1, z2):
    """``(ρ, ρ')`` from the estimate ``ẑ1 = ρ²``, ``ẑ2 = x~ = ρ ρ'`` (docs/theory.md §1).

    This is all a range-only law may read: ``ρ = sqrt(max(ẑ1, 0))`` and ``ρ' = ẑ2 / ρ``
    (``0`` at ``ρ = 0``).
    """
    rho = math.sqrt(max(z1, 0.0))
    if rho < RHO_FLOOR:
        return rho, 0.0
    return rho, z2 / rho


@jit
def relative_range_rate(xt, yt, va, vl):
    """``(ρ, ρ', v_t)`` from the true moving-frame position and velocity relative to the target.

    ``v_t = (p × ṗ)/ρ`` is the counter-clockwise tangential speed (positive when circling the
    target CCW); both are rotation invariant, so the moving frame gives the world values.
    """
    rho = math.sqrt(xt * xt + yt * yt)
    if rho < RHO_FLOOR:
        return rho, 0.0, 0.0
    return rho, (xt * va + yt * vl) / rho, (xt * vl - yt * va) / rho


#: the rotation (radians) by which a law's stiffness is differentiated numerically
#: (:func:`rotation_slope`)
ROTATION_STEP = 1e-6


@jit
def rotation_slope(u_minus, u, u_plus):
    """A law's slope along the rotation its own command drives, from its command ``u`` and the
    commands ``u_minus``, ``u_plus`` at the inputs rotated by ``∓`` :data:`ROTATION_STEP`: the smaller
    of the two one-sided quotients. Where the law is smooth both are its derivative (to
    ``O(ROTATION_STEP)``); across a jump of the command (a switching curve, a wrapped angle) one of
    them reads ``|jump| / ROTATION_STEP`` — not an eigenvalue of anything — and the other the slope
    of the piece the state is on, which is what the step has to resolve. Within ``ROTATION_STEP`` of
    a kink it reads the smaller slope; the steps before and after read the slope of their piece."""
    return min(abs(u_plus - u), abs(u - u_minus)) / ROTATION_STEP


@jit
def range_rate_slope(z1, z3):
    """``|∂ρ'/∂θ| = |ẑ3| / ρ``: how fast the range rate a range-only law reads turns with the body
    frame (``ẑ2' ∋ u ẑ3``, ``ρ' = ẑ2/ρ``; ``ρ`` does not turn). ``0`` below :data:`RHO_FLOOR`, where
    :func:`range_and_rate` reads ``ρ' = 0``."""
    rho = math.sqrt(max(z1, 0.0))
    return abs(z3) / rho if rho >= RHO_FLOOR else 0.0


@jit
def rotated_relative(xt, yt, va, vl, a):
    """The relative state a full-state law reads, seen from the body frame turned by ``a`` more:
    the position and the world-fixed part of the relative velocity (wind minus target velocity,
    ``(v_a - 1, v_l)``) turn by ``-a``; the airspeed ``(1, 0)`` turns with the body and stays. (The
    truth obeys ``x~' ∋ u y~``, ``y~' ∋ -u x~`` and the same for ``(v_a - 1, v_l)``.)"""
    wa = va - 1.0
    return xt + a * yt, yt - a * xt, 1.0 + (wa + a * vl), vl - a * wa
