r"""Guidance relative to the estimated target motion (docs/moving-target.md, docs/theory.md §9.5).

**The transformation.** With the target moving at a constant velocity ``w`` (normalised by the
airspeed, ``|w| < 1``), the drone's velocity relative to the target is ``v_r = e(θ) - w``, of speed
``V = |v_r|`` and direction ``ψ``. In the target's frame the relative position ``d`` obeys

    d' = V e(ψ),      ψ' = θ' (1 - w·e(θ)) / V²

(``v_r' = θ' e(θ)^⊥`` and ``v_r × e^⊥ = v_r·e = 1 - w·e``). Measured along the relative path
(arc length ``σ``, ``dσ = V dt``) this is the paper's Dubins model, ``d_σ = e(ψ)``,
``ψ_σ = κ``, with the curvature ``κ`` as its input. So every fixed-target law ``κ = law(x_r, y_r)``
— read in the frame of ``v_r``, ``x_r`` along it and ``y_r`` to its left — flies the same *paths*
relative to the moving target as it flies around a fixed one, if the drone turns at

    θ' = V³ κ / (1 - w·e(θ)),    saturated at the vehicle's limit ``umax``.

The fixed-target law's properties that are statements about paths (the Lyapunov function of the
fast law, the exact loiter circle, the synthesis' switching curves) carry over unchanged; rates per
unit time scale by ``V``. The turn rate needed on the loiter circle (``κ = 1``) is
``V³/(1 - w·e)`` = ``(1 + |w|)²`` at most (flying against the target's motion): the loiter relative to a
target at 0.3 of the airspeed needs 1.69 loiter rates, within the compare suite's ``umax = 1.83``.

**Certainty equivalence.** The laws are fed the observer's estimate: ``(x~, y~)`` and the target
velocity in the drone's axes ``(w~1, w~2)`` (:mod:`loiter.observers.moving_target`). A law that
reads ``(ρ², x~ = ρ ρ')`` (the range-only baselines) reads them in the relative frame too
(``x_r = ρ ρ_σ``). With ``w = 0`` the transformation is the identity.

**Excitation.** The target's velocity is unobservable in straight flight (docs/theory.md §9.2), and
the fixed-target laws fly straight at the target from far away. When the observer's velocity
information (:func:`loiter.observers.moving_target.velocity_information`) is below ``info_min``
on the approach (estimated range beyond 2 R) the command gets a bounded weave ``a·umax·sin(2π t / T)`` (``a`` ≤ 1, the sum saturated at ``umax``):
the heading swings by ``a·umax·T/(2π)`` radians, enough to make the target's velocity observable,
while the mean course still closes on the target.
"""

from __future__ import annotations

import functools
import math

from numba.core import types as nbtypes
from numba.extending import overload

from .._jit import jit
from ..dynamics import rotate_compiled as rotate
from ..observers import _moving_target_kernels as K
from ..observers import moving_target as mt

#: relative speeds below this (normalised) leave the law's command as it is (the transformation
#: is singular at V = 0, which needs a target as fast as the drone)
V_MIN = 0.05


@jit
def relative_frame(z2, z3, w1, w2, wmax):
    """``(x_r, y_r, V, f)``: the estimated position in the frame of the relative velocity, its
    speed ``V`` and the turn-rate factor ``f = V³/(1 - w~1)`` (``θ' = f κ``). The estimated target
    velocity is first limited to ``|w| ≤ wmax`` (a target slower than the drone: a transient
    estimate beyond it is not acted on in full)."""
    wn = math.sqrt(w1 * w1 + w2 * w2)
    if wn > wmax:
        w1 = w1 * (wmax / wn)
        w2 = w2 * (wmax / wn)
    a = 1.0 - w1
    b = -w2
    V = math.sqrt(a * a + b * b)
    if V < V_MIN or a <= 0.0:
        return z2, z3, V, 1.0
    cb = a / V
    sb = b / V
    xr, yr = rotate(cb, sb, z2, z3)  # eq. (3) with the relative velocity's direction for the heading
    return xr, yr, V, V * V * V / a


@jit
def acceleration_term(w1, w2, a1, a2, wmax, amax):
    """The turn rate the target's acceleration adds (certainty equivalence on the relative kinematics):
    with ``v_r = e(θ) - w`` and ``w' = a``, ``v_r' = θ' e(θ)^⊥ - a``, so the relative path's heading
    turns at ``ψ' = (θ' (1 - w~1) - v_r × a) / V²``, and the drone holds the curvature ``κ`` along the
    relative path (``ψ' = V κ``) when ``θ' = V³κ/(1 - w~1) + (v_r × a)/(1 - w~1)``. This returns the
    second term, ``((1 - w~1) a~2 + w~2 a~1) / (1 - w~1)`` (body axes, ``v_r~ = (1 - w~1, -w~2)``),
    with ``w`` limited to ``|w| ≤ wmax`` as in :func:`relative_frame` and ``a`` to ``|a| ≤ amax``;
    0 where the relative frame is singular (``1 - w~1 ≤ 0``)."""
    wn = math.sqrt(w1 * w1 + w2 * w2)
    if wn > wmax:
        w1 = w1 * (wmax / wn)
        w2 = w2 * (wmax / wn)
    an = math.sqrt(a1 * a1 + a2 * a2)
    if an > amax:
        a1 = a1 * (amax / an)
        a2 = a2 * (amax / an)
    den = 1.0 - w1
    if den <= 0.0:
        return 0.0
    return (den * a2 + w2 * a1) / den


#: the weave is flown only while the estimated range is beyond this (loiter radii): on the circle
#: the loiter's own turning excites the estimator
WEAVE_RANGE = 2.0


@jit
def weave(p_obs, info, z1, t, umax):
    """The excitation term: ``a·umax·sin(2π t/T)`` while ``info < info_min`` and the estimated
    range ``sqrt(ẑ1)`` is beyond :data:`WEAVE_RANGE`, else 0 (``p_obs[4:7] = (a, 2π/T, info_min)``,
    the observer's packed row)."""
    a = p_obs[4]
    if a > 0.0 and info < p_obs[6] and z1 > WEAVE_RANGE * WEAVE_RANGE:
        return a * umax * math.sin(p_obs[5] * t)
    return 0.0


@jit
def trusted_velocity(w1, w2, info, trust):
    """The estimated target velocity the guidance acts on: ``(w~1, w~2)`` scaled by
    ``min(1, info / trust)`` (``trust = 0``: in full). While the velocity is poorly observed the
    estimate can be far off (the lift's ``w`` is unobservable in straight flight); acting on it in
    full bends the approach towards a wrong relative path, while the fixed-target law (``w = 0``)
    still closes the range. The scale grows with the information as the turns make ``w`` observable."""
    if trust > 0.0 and info < trust:
        c = max(info, 0.0) / trust
        return w1 * c, w2 * c
    return w1, w2


# --- the engine's hook: the law's command for a moving-target observer ----------------------------

def is_relative(ek):
    """Whether the observer ``ek`` estimates the target's motion (its laws fly relative to it)."""
    return ek == mt.MT_CV_BODY or ek == mt.MT_CA_BODY or ek == mt.MT_CJ_BODY


def relative_inputs(ek, ep, e, z2, z3):
    """The law's inputs ``(x~, y~)`` in the frame of the relative velocity estimated by the observer
    ``ek`` (state ``e``, a body-frame moving-target observer) and the turn-rate factor ``V³/(1 - w~1)``;
    ``(z2, z3, 1.0)`` for every other observer. The engine then calls the law itself on them (so that a
    custom law is bound in one place) and finishes with :func:`relative_output`."""
    if is_relative(ek):
        w1, w2 = trusted_velocity(e[3], e[4], mt.velocity_information(ek, e), ep[mt.P_TRUST])
        xr, yr, _, f = relative_frame(z2, z3, w1, w2, ep[mt.P_WMAX])
        return xr, yr, f
    return z2, z3, 1.0


def relative_output(ek, ep, e, lp, k, f, z1, t):
    """The turn command from the law's output ``k`` in the relative frame: ``f k``, plus the target
    acceleration's term (:func:`acceleration_term`, the constant-acceleration observer) and the
    weave, saturated at the turn limit ``lp[2]``; ``k`` itself for every other observer."""
    if is_relative(ek):
        umax = lp[2]
        info = mt.velocity_information(ek, e)
        acc = (acceleration_term(e[3], e[4], e[5], e[6], ep[mt.P_WMAX], ep[mt.P_AMAX])
               if _flies_acceleration(ek) else 0.0)
        return min(max(f * k + acc + weave(ep, info, z1, t, umax), -umax), umax)
    return k


def factor_bound(ek, ep):
    """For the engine's step check: the law's loop rate is scaled by at most the largest turn-rate
    factor ``V³/(1 - w~1) ≤ (1 + w_max)³/(1 - w_max)`` for a moving-target observer (1 otherwise:
    the factor is then the exact 1.0, and the product leaves the other runs' numbers alone)."""
    if is_relative(ek):
        wm = ep[mt.P_WMAX]
        return (1.0 + wm) ** 3 / (1.0 - wm)
    return 1.0


@overload(factor_bound, jit_options={"_nrt": False, "forceinline": True, "error_model": "numpy"})
def _factor_bound(ek, ep):
    def impl(ek, ep):
        if ek == mt.MT_CV_BODY or ek == mt.MT_CA_BODY or ek == mt.MT_CJ_BODY:
            wm = ep[mt.P_WMAX]
            return (1.0 + wm) ** 3 / (1.0 - wm)
        return 1.0

    return impl


@overload(is_relative, jit_options={"_nrt": False, "forceinline": True, "error_model": "numpy"})
def _is_relative(ek):
    def impl(ek):
        return ek == mt.MT_CV_BODY or ek == mt.MT_CA_BODY or ek == mt.MT_CJ_BODY

    return impl


#: the body-frame moving-target observers, by lift: (kind, lifted states, the generated function of
#: their velocity information) — what the compiled hooks below dispatch over, for the kinds whose
#: state fits the width they are compiled for
_BODY_KINDS = ((mt.MT_CV_BODY, 7, "velocity_information_cv_body"), (mt.MT_CA_BODY, 11, "velocity_information_ca_body"),
               (mt.MT_CJ_BODY, 15, "velocity_information_kf_cj_body"))


def _information(ek, e):
    """:func:`loiter.observers.moving_target.velocity_information` of a body-frame moving-target
    observer (NaN for any other)."""
    return mt.velocity_information(ek, e) if is_relative(ek) else math.nan


@functools.lru_cache(maxsize=None)
def _information_for(width: int):
    """:func:`_information` compiled for a state of ``width`` entries: a branch for each lift whose
    observer fits it (the generated functions index the state statically)."""
    lines = ["def impl(ek, e):"]
    for kind, n, fn in _BODY_KINDS:
        if mt.n_total(n) <= width:
            lines.append(f"    if ek == {kind}:\n        return K.{fn}(e)")
    lines.append("    return nan")
    ns = {"K": K, "nan": math.nan}
    exec(compile("\n".join(lines) + "\n", f"<loiter.guidance.relative._information[{width}]>", "exec"), ns)
    return ns["impl"]


@overload(_information, jit_options={"_nrt": False, "forceinline": True, "error_model": "numpy"})
def _information_compiled(ek, e):
    return _information_for(len(e) if isinstance(e, nbtypes.BaseTuple) else 0)


def _flies_acceleration(ek):
    """Whether the command behind the observer ``ek`` carries the target acceleration's term (the
    lifts that estimate an acceleration)."""
    return ek == mt.MT_CA_BODY or ek == mt.MT_CJ_BODY


@overload(_flies_acceleration, jit_options={"_nrt": False, "forceinline": True, "error_model": "numpy"})
def _flies_acceleration_compiled(ek):
    def impl(ek):
        return ek == mt.MT_CA_BODY or ek == mt.MT_CJ_BODY

    return impl


def _holds_a_moving_target_observer(e) -> bool:
    """Whether a state ``e`` (a numba type) is wide enough for the smallest moving-target observer;
    a narrower one never needs the relative frame (``is_relative`` is false for every observer
    that fits it)."""
    return isinstance(e, nbtypes.BaseTuple) and len(e) >= mt.n_total(_BODY_KINDS[0][1])


@overload(relative_inputs, jit_options={"_nrt": False, "forceinline": True, "error_model": "numpy"})
def _relative_inputs(ek, ep, e, z2, z3):
    """Compiled per state width (:func:`_information`)."""
    if _holds_a_moving_target_observer(e):
        def impl(ek, ep, e, z2, z3):
            if is_relative(ek):
                w1, w2 = e[3], e[4]
                if ep[mt.P_TRUST] > 0.0:
                    w1, w2 = trusted_velocity(w1, w2, _information(ek, e), ep[mt.P_TRUST])
                xr, yr, _, f = relative_frame(z2, z3, w1, w2, ep[mt.P_WMAX])
                return xr, yr, f
            return z2, z3, 1.0
    else:
        def impl(ek, ep, e, z2, z3):
            return z2, z3, 1.0

    return impl


@overload(relative_output, jit_options={"_nrt": False, "forceinline": True, "error_model": "numpy"})
def _relative_output(ek, ep, e, lp, k, f, z1, t):
    """Compiled per state width (:func:`_information`)."""
    if _holds_a_moving_target_observer(e):
        def impl(ek, ep, e, lp, k, f, z1, t):
            if is_relative(ek):
                umax = lp[2]
                info = _information(ek, e)
                if _flies_acceleration(ek):
                    acc = acceleration_term(e[3], e[4], e[5], e[6], ep[mt.P_WMAX], ep[mt.P_AMAX])
                    return min(max(f * k + acc + weave(ep, info, z1, t, umax), -umax), umax)
                return min(max(f * k + weave(ep, info, z1, t, umax), -umax), umax)
            return k
    else:
        def impl(ek, ep, e, lp, k, f, z1, t):
            return k

    return impl


# --- what the engine records of the estimated target motion ---------------------------------------

def velocity_record(ek, e, ch, sh):
    """``(vx, vy, info)``: the estimated target velocity in world axes (normalised by the airspeed;
    the body-frame estimate ``(w~1, w~2)`` rotated by the heading ``ch, sh``) and its observability
    measure :func:`loiter.observers.moving_target.velocity_information`, for a body-frame
    moving-target observer ``ek``; NaN for every other observer (which estimates no target motion)."""
    if is_relative(ek):
        w1, w2 = e[3], e[4]
        return ch * w1 - sh * w2, sh * w1 + ch * w2, mt.velocity_information(ek, e)
    return math.nan, math.nan, math.nan


@overload(velocity_record, jit_options={"_nrt": False, "forceinline": True, "error_model": "numpy"})
def _velocity_record(ek, e, ch, sh):
    """Compiled per state width, as :func:`relative_output` (a narrower state holds no such observer)."""
    if _holds_a_moving_target_observer(e):
        def impl(ek, e, ch, sh):
            if is_relative(ek):
                return ch * e[3] - sh * e[4], sh * e[3] + ch * e[4], _information(ek, e)
            return math.nan, math.nan, math.nan
    else:
        def impl(ek, e, ch, sh):
            return math.nan, math.nan, math.nan

    return impl
