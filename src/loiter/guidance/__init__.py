"""Guidance laws: maps from the observer's estimate (or, for full-state baselines, the truth) to a
commanded turn rate.

Every built-in law is a frozen config object (its parameters, validated) plus a compiled scalar
function of the estimate; :func:`control` dispatches on the law's integer kind and is the only
place the batch engine calls a law from. A user's own law is a :class:`CustomLaw`.

Inputs a law may read, all normalised (lengths in loiter radii, airspeed 1):
``z1, z2, z3`` — the estimate ``ẑ = (ρ², x~, y~)``; ``xt, yt, va, vl`` — the true moving-frame
position and velocity relative to the target (only full-state baselines may use them); ``t``.
"""

from __future__ import annotations

from typing import Annotated, Union

from pydantic import Field

from .._jit import jit
from . import smooth
from ._util import ROTATION_STEP, rotation_slope
from .base import LawBase
from .custom import CUSTOM, CustomLaw, custom_law
from .smooth import SmoothLaw
# baselines (docs/theory.md §11): range-only laws of (ρ, ρ') read from the estimate, and full-state laws
from . import gvf, l1, pd_like, sliding_mode, tangent, vector_field
from .gvf import GVFLaw
from .l1 import L1Law
from .pd_like import PDLikeLaw
from .sliding_mode import SlidingModeLaw
from .tangent import TangentLaw
from .vector_field import VectorFieldLaw
# time-optimal synthesis (paper §4) and the fast stabilising law
from . import fast, time_optimal
from .fast import FastLaw
from .time_optimal import TimeOptimalLaw

Guidance = Annotated[Union[SmoothLaw, SlidingModeLaw, TangentLaw, PDLikeLaw, L1Law, VectorFieldLaw,
                           GVFLaw, TimeOptimalLaw, FastLaw], Field(discriminator="law")]

__all__ = ["CustomLaw", "FastLaw", "GVFLaw", "Guidance", "L1Law", "LawBase", "PDLikeLaw", "SlidingModeLaw",
           "SmoothLaw", "TangentLaw", "TimeOptimalLaw", "VectorFieldLaw", "control", "loop_rate"]


@jit
def control(kind, p, z1, z2, z3, xt, yt, va, vl, t):
    """Commanded turn rate of the law ``kind`` with packed parameters ``p``."""
    if kind == smooth.SMOOTH:
        return smooth.control(p, z2)
    if kind == CUSTOM:
        return p[0] * custom_law(z1, z2, p[0] * z3)
    if kind == fast.FAST:
        return fast.control(p, z2, z3)
    if kind == time_optimal.TIME_OPTIMAL:
        return time_optimal.control(p, z2, z3)
    # range-only baselines: (ρ, ρ') from the estimate only
    if kind == sliding_mode.SLIDING_MODE:
        return sliding_mode.control(p, z1, z2)
    if kind == tangent.TANGENT:
        return tangent.control(p, z1, z2)
    if kind == pd_like.PD_LIKE:
        return pd_like.control(p, z1, z2)
    # full-state baselines: the true relative position and velocity
    if kind == l1.L1:
        return l1.control(p, xt, yt, va, vl)
    if kind == vector_field.VECTOR_FIELD:
        return vector_field.control(p, xt, yt, va, vl)
    if kind == gvf.GVF:
        return gvf.control(p, xt, yt, va, vl)
    return 0.0


@jit
def loop_rate(kind, p, z1, z2, z3, xt, yt, va, vl, t, u, through_estimate):
    """The stiffness a law adds to the loop at this state: ``|gᵀb|``, the eigenvalue of its rank-one
    Jacobian block ``b gᵀ``, where ``g`` is the gradient of the command ``u`` (given: the law's
    output here) in the inputs the law reads and ``b = ∂(inputs)'/∂u``.

    Every input a law reads turns with the body frame: the estimate's ``(ẑ2, ẑ3)' ∋ u (ẑ3, -ẑ2)``
    (paper eq. 8; the truth obeys the same, eq. 5) and the relative state's
    ``(x~, y~, v_a - 1, v_l)' ∋ u (y~, -x~, v_l, -(v_a - 1))``; so ``gᵀb`` is the derivative of the
    command along that rotation. Each law states it next to its ``control`` (``loop_rate`` in its
    module): analytic where it is a formula, else the two one-sided differences over a rotation of
    :data:`ROTATION_STEP` of which the smaller is kept (:func:`._util.rotation_slope`: a switch of the
    command is a jump, not an eigenvalue, and reads 0, not ``|jump|/1e-6``). A custom law gets the
    same two differences here. ``through_estimate``: 0 when the observer does not feed ``u`` back
    into the estimate (the differentiator), which removes the loop for the laws of the estimate.
    """
    if kind == smooth.SMOOTH:
        return smooth.loop_rate(p, z2, z3, u) * through_estimate
    if kind == fast.FAST:
        return fast.loop_rate(p, z2, z3, u) * through_estimate
    if kind == time_optimal.TIME_OPTIMAL:
        return time_optimal.loop_rate(p, z2, z3, u) * through_estimate
    if kind == sliding_mode.SLIDING_MODE:
        return sliding_mode.loop_rate(p, z1, z2, z3, u) * through_estimate
    if kind == tangent.TANGENT:
        return tangent.loop_rate(p, z1, z2, z3, u) * through_estimate
    if kind == pd_like.PD_LIKE:
        return pd_like.loop_rate(p, z1, z2, z3, u) * through_estimate
    if kind == l1.L1:
        return l1.loop_rate(p, xt, yt, va, vl, u)
    if kind == vector_field.VECTOR_FIELD:
        return vector_field.loop_rate(p, xt, yt, va, vl, u)
    if kind == gvf.GVF:
        return gvf.loop_rate(p, xt, yt, va, vl, u)
    d = ROTATION_STEP  # a custom law (its dispatch is rebound with the user's function)
    um = control(kind, p, z1, z2 - d * z3, z3 + d * z2, xt, yt, va, vl, t)
    up = control(kind, p, z1, z2 + d * z3, z3 - d * z2, xt, yt, va, vl, t)
    return rotation_slope(um, u, up) * through_estimate
