"""The batch engine: the coupled loop of paper eqs. (9)–(11) in the world frame, compiled.

One right-hand side, :func:`derivative`, built from the component functions (target motion, wind,
observer, guidance law, turn dynamics), is integrated two ways:

* :func:`run_batch` — fixed-step RK4 over a batch of runs in parallel (numba ``prange``), with the
  discrete processes (sensor samples, latency, dropouts, outliers, gusts) updated on a clock of
  ``tick`` steps and held in between; per-run metrics are accumulated at every step, and a
  recording is kept every ``stride`` steps;
* :func:`run_reference` — ``scipy.integrate.solve_ivp`` (adaptive, tight tolerances) between the
  same clock ticks, calling the same compiled :func:`derivative` and the same sample functions.

There is no second copy of any law: the reference path and the engine differ only in the
integrator. Per-run status codes are in :data:`STATUS`.

The step is checked along the trajectory: :func:`rhs` also returns a bound on ``|λ|`` of the loop's
Jacobian from every component's own bound (observer, law, turn lag); the engine keeps its largest
value per run, and a run whose ``|λ| dt`` passes :data:`STEP_LIMIT` ends ``step_unstable``
(:func:`loiter.simulate.rerun_step_unstable` then re-runs it with half the step).
"""

from __future__ import annotations

import math
import types

import numba
import numpy as np
from numba import prange
from numba.core import types as nbtypes
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic, overload
from numba.np.arrayobj import make_array, populate_array

from . import observers, sensor, targets, vehicle
from . import wind as wind_model
from ._jit import jit
from ._vmath import fma
from .guidance import base as law_base
from .guidance import control as guidance_control
from .guidance import loop_rate as guidance_loop_rate
from .guidance.custom import CUSTOM
from .targets import target_state
from .wind import gust_update

#: state layout: world position, heading θ, heading unit vector (cos θ, sin θ), flown turn rate,
#: then the observer's states. The unit vector (c' = -w s, s' = w c) keeps the right-hand side free
#: of trigonometric functions (a ~5x speed-up); θ itself is integrated alongside for the record.
IX, IY, ITH, IC, IS, IW, IE = 0, 1, 2, 3, 4, 5, 6
N_STATE = IE + observers.MAX_STATES

CONVERGED, NOT_CONVERGED, DIVERGED, NON_FINITE, STEP_UNSTABLE = 0, 1, 2, 3, 4
STATUS = {CONVERGED: "converged", NOT_CONVERGED: "not_converged", DIVERGED: "diverged",
          NON_FINITE: "non_finite", STEP_UNSTABLE: "step_unstable"}

#: the radius of the largest half disk ``{|z| ≤ r, Re z ≤ 0}`` inside RK4's stability region
#: ``|1 + z + z²/2 + z³/6 + z⁴/24| ≤ 1`` (it touches the boundary near ``arg z = ±0.6 π``; the region
#: reaches 2.785 on the negative real axis and 2√2 on the imaginary one). The components bound
#: ``|λ|`` but not its direction, so a run whose ``lam · dt`` (:func:`rhs`) ever exceeds it is
#: flagged ``step_unstable``.
STEP_LIMIT = 2.6155876920288557

REC_FIELDS = ("x", "y", "theta", "w", "target_x", "target_y", "zhat1", "zhat2", "zhat3", "u", "s",
              "cos_theta", "sin_theta")
N_REC = len(REC_FIELDS)
MET_FIELDS = ("settle_time", "final_radius_error", "final_reduced_distance", "final_err_norm",
              "max_abs_u", "sign_changes", "saturated_time", "effort", "dropped", "outliers",
              "steady_mean_abs_radius_error", "steady_max_abs_radius_error", "t_end", "max_stiffness_dt",
              "dt_used")
N_MET = len(MET_FIELDS)


assert N_STATE == 15, "the tuple helpers below are written out for 15 state variables"

#: runs integrated side by side by one thread: a group's active runs sit in lanes, the time loop is
#: outside and the loop over lanes inside, so that the compiler vectorises across runs
LANES = 16
#: runs handed to one thread at a time (finished lanes are refilled from the group's queue)
GROUP_MAX = 1024


# --- the right-hand side ---------------------------------------------------------------------------

@jit
def rhs(t, y, s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep, lk, lp):
    """Coupled-loop right-hand side at time ``t`` for the state tuple ``y`` (``N_STATE`` numbers).

    Returns ``(dy, u, xt, yt, rho2, lam)``: the derivative tuple, the commanded turn rate, the true
    moving-frame position and squared range (paper eqs. 3, 6), and ``lam``, a bound on ``|λ|`` of the
    loop's Jacobian here: the observer's block plus the law's loop through it (they act on the same
    estimate; norms add), or the vehicle's turn lag if larger (see :data:`STEP_LIMIT`).
    """
    xT, yT, vTx, vTy = target_state(tk, tp, t)
    px = y[IX] - xT
    py = y[IY] - yT
    c = y[IC]
    sn = y[IS]
    xt = c * px + sn * py
    yt = -sn * px + c * py
    rho2 = px * px + py * py
    wx = wind[0] + gx
    wy = wind[1] + gy
    rvx = c + wx - vTx
    rvy = sn + wy - vTy
    e = y[IE:]
    z1, z2, z3 = observers.estimate(ek, ep, e, rho2, xt, yt)
    va = c * rvx + sn * rvy
    vl = -sn * rvx + c * rvy
    u = guidance_control(lk, lp, z1, z2, z3, xt, yt, va, vl, t)
    w, dw = vehicle.turn_rate(veh, u, y[IW])
    s = rho2 if continuous else s_held
    de = observers.rates(ek, ep, e, s, w, t)
    # the local stiffness (stage 1 keeps it; the other stages drop it and the compiler with them)
    lam = max(observers.stiffness(ek, ep, e, w, t)
              + guidance_loop_rate(lk, lp, z1, z2, z3, xt, yt, va, vl, t, u, observers.feeds_back_input(ek)),
              vehicle.stiffness(veh))
    return (c + wx, sn + wy, w, -w * sn, w * c, dw) + de, u, xt, yt, rho2, lam


@jit
def _axpy(y, a, k, n):
    """``y + a k`` for state tuples, on the first ``n`` entries (the rest of ``y`` is kept: the
    padding after the observer's own states costs nothing when ``n`` is a compile-time constant)."""
    return (_axpy_m(0, y, a, k, n), _axpy_m(1, y, a, k, n), _axpy_m(2, y, a, k, n), _axpy_m(3, y, a, k, n),
            _axpy_m(4, y, a, k, n), _axpy_m(5, y, a, k, n), _axpy_m(6, y, a, k, n), _axpy_m(7, y, a, k, n),
            _axpy_m(8, y, a, k, n), _axpy_m(9, y, a, k, n), _axpy_m(10, y, a, k, n), _axpy_m(11, y, a, k, n),
            _axpy_m(12, y, a, k, n), _axpy_m(13, y, a, k, n), _axpy_m(14, y, a, k, n))


@jit
def _axpy_m(m, y, a, k, n):
    return fma(a, k[m], y[m]) if n > m else y[m]


@jit
def _rk4(m, y, h6, k1, k2, k3, k4, n):
    return fma(h6, fma(2.0, k2[m] + k3[m], k1[m]) + k4[m], y[m]) if n > m else y[m]


@jit
def _rk4_sum(y, h6, k1, k2, k3, k4, n):
    """``y + h/6 (k1 + 2 k2 + 2 k3 + k4)`` for state tuples, on the first ``n`` entries."""
    return (_rk4(0, y, h6, k1, k2, k3, k4, n), _rk4(1, y, h6, k1, k2, k3, k4, n),
            _rk4(2, y, h6, k1, k2, k3, k4, n), _rk4(3, y, h6, k1, k2, k3, k4, n),
            _rk4(4, y, h6, k1, k2, k3, k4, n), _rk4(5, y, h6, k1, k2, k3, k4, n),
            _rk4(6, y, h6, k1, k2, k3, k4, n), _rk4(7, y, h6, k1, k2, k3, k4, n),
            _rk4(8, y, h6, k1, k2, k3, k4, n), _rk4(9, y, h6, k1, k2, k3, k4, n),
            _rk4(10, y, h6, k1, k2, k3, k4, n), _rk4(11, y, h6, k1, k2, k3, k4, n),
            _rk4(12, y, h6, k1, k2, k3, k4, n), _rk4(13, y, h6, k1, k2, k3, k4, n),
            _rk4(14, y, h6, k1, k2, k3, k4, n))


@jit
def _load(a, off, step, n):
    """The state tuple stored at ``a[off + m * step]``, ``m < n`` (zeros after ``n``)."""
    return (a[off] if n > 0 else 0.0, a[off + step] if n > 1 else 0.0,
            a[off + 2 * step] if n > 2 else 0.0, a[off + 3 * step] if n > 3 else 0.0,
            a[off + 4 * step] if n > 4 else 0.0, a[off + 5 * step] if n > 5 else 0.0,
            a[off + 6 * step] if n > 6 else 0.0, a[off + 7 * step] if n > 7 else 0.0,
            a[off + 8 * step] if n > 8 else 0.0, a[off + 9 * step] if n > 9 else 0.0,
            a[off + 10 * step] if n > 10 else 0.0, a[off + 11 * step] if n > 11 else 0.0,
            a[off + 12 * step] if n > 12 else 0.0, a[off + 13 * step] if n > 13 else 0.0,
            a[off + 14 * step] if n > 14 else 0.0)


@jit
def _store(a, off, step, y, n):
    """Store the first ``n`` entries of the state tuple ``y`` at ``a[off + m * step]``."""
    if n > 0:
        a[off + 0 * step] = y[0]
    if n > 1:
        a[off + 1 * step] = y[1]
    if n > 2:
        a[off + 2 * step] = y[2]
    if n > 3:
        a[off + 3 * step] = y[3]
    if n > 4:
        a[off + 4 * step] = y[4]
    if n > 5:
        a[off + 5 * step] = y[5]
    if n > 6:
        a[off + 6 * step] = y[6]
    if n > 7:
        a[off + 7 * step] = y[7]
    if n > 8:
        a[off + 8 * step] = y[8]
    if n > 9:
        a[off + 9 * step] = y[9]
    if n > 10:
        a[off + 10 * step] = y[10]
    if n > 11:
        a[off + 11 * step] = y[11]
    if n > 12:
        a[off + 12 * step] = y[12]
    if n > 13:
        a[off + 13 * step] = y[13]
    if n > 14:
        a[off + 14 * step] = y[14]


@jit
def derivative(t, y, dy, s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep, lk, lp):
    """:func:`rhs` on arrays: the state ``y`` (length ``IE + n_states``) in, ``dy`` written.

    For the reference path (``solve_ivp``) and for tests. Returns ``(u, xt, yt, rho2)``.
    """
    n = y.shape[0]
    d, u, xt, yt, rho2, _ = rhs(t, _load(y, 0, 1, n), s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep,
                                lk, lp)
    for m in range(n):
        dy[m] = d[m]
    return u, xt, yt, rho2


@jit(hot=False)
def _row(a, i):
    return a[i] if a.shape[0] > 1 else a[0]


@jit
def tick_update(k, t, y, sp, tk, tp, wind, tick_dt, seed, rid, ring, ring_ok, s_held, gx, gy):
    """Discrete clock tick ``k`` at time ``t`` for the state tuple ``y``: take a sensor sample,
    deliver the delayed one, and advance the gust. Returns ``(s_held, gx, gy, dropped, outlier)``."""
    dropped = False
    outlier = False
    if sp[0] < 0.5:
        xT, yT, _, _ = target_state(tk, tp, t)
        px = y[IX] - xT
        py = y[IY] - yT
        sv, arrived, outlier = sensor.sample(sp, px * px + py * py, seed, rid, k)
        n = ring.shape[0]
        ring[k % n] = sv
        ring_ok[k % n] = arrived
        dropped = not arrived
        lat = n - 1
        if k >= lat and ring_ok[(k - lat) % n]:
            s_held = ring[(k - lat) % n]
    gx, gy = gust_update(wind, gx, gy, tick_dt, seed, rid, k)
    return s_held, gx, gy, dropped, outlier


# --- the lanes of one group of runs -----------------------------------------------------------------
#
# A thread integrates a group of runs in LANES lanes: the time loop is outside, the loop over lanes
# inside (the compiler vectorises it), finished lanes are refilled from the group's queue. Every
# per-lane number lives in one workspace ``W`` (rows × LANES, flattened row-major): a single array
# with compile-time row offsets lets the compiler prove that lanes do not overlap.

# rows of W: the state and the state at the start of the last step, the lane's bookkeeping
# (integers held as floats, exact), the parameter rows, then the latency ring
R_Y = 0
R_YOLD = R_Y + N_STATE
(R_SHELD, R_GX, R_GY, R_LAST_OUT, R_SIGN_PREV, R_NSIGN, R_SAT, R_EFFORT, R_MAXU, R_NDROP, R_NOUT, R_WSUM,
 R_WMAX, R_WN, R_U, R_XT, R_YT, R_RHO2, R_RUN, R_STEP, R_NEXT_TICK, R_NEXT_REC, R_REC, R_TICK, R_CODE,
 R_FLAG, R_LAM) = range(R_YOLD + N_STATE, R_YOLD + N_STATE + 27)
R_K1 = R_LAM + 1  # the RK4 stages of the step in progress, and the state a stage is evaluated at
R_K2 = R_K1 + N_STATE
R_K3 = R_K2 + N_STATE
R_YS = R_K3 + N_STATE
R_VEH = R_YS + N_STATE
R_TP = R_VEH + vehicle.N_PARAMS
R_WIND = R_TP + targets.N_PARAMS
R_SP = R_WIND + wind_model.N_PARAMS
R_EP = R_SP + sensor.N_PARAMS
R_LP = R_EP + observers.N_PARAMS
R_RING = R_LP + law_base.N_PARAMS
GO = -1.0  # R_CODE of a lane that goes on


@intrinsic
def _strided_view(typingctx, arr, start, n, step):
    """``arr[start:start + n*step:step]`` without the bounds clamping of a slice (the caller
    guarantees the range): its address is then an affine function of ``start``, which lets the
    compiler vectorise a loop over lanes that reads parameters through such views."""
    rettype = nbtypes.Array(arr.dtype, 1, "A")
    sig = rettype(arr, start, n, step)

    def codegen(context, builder, signature, args):
        src = make_array(signature.args[0])(context, builder, args[0])
        dst = make_array(rettype)(context, builder)
        itemsize = context.get_constant(nbtypes.intp, context.get_abi_sizeof(context.get_data_type(arr.dtype)))
        populate_array(dst, data=builder.gep(src.data, [args[1]]), shape=[args[2]],
                       strides=[builder.mul(args[3], itemsize)], itemsize=itemsize, meminfo=src.meminfo,
                       parent=src.parent)
        return impl_ret_borrowed(context, builder, rettype, dst._getvalue())

    return sig, codegen


def _col(W, row, n, l):
    """Lane ``l``'s column of the ``n`` rows of ``W`` from ``row`` (a strided view)."""
    return W[row * LANES + l:(row + n) * LANES:LANES]


@overload(_col, inline="always", jit_options={"_nrt": True})
def _col_compiled(W, row, n, l):
    def impl(W, row, n, l):
        return _strided_view(W, row * LANES + l, n, LANES)

    return impl


def _params(W, l):
    """Lane ``l``'s parameter rows ``(veh, tp, wind, ep, lp)`` (views)."""
    return (_col(W, R_VEH, vehicle.N_PARAMS, l), _col(W, R_TP, targets.N_PARAMS, l),
            _col(W, R_WIND, wind_model.N_PARAMS, l), _col(W, R_EP, observers.N_PARAMS, l),
            _col(W, R_LP, law_base.N_PARAMS, l))


@overload(_params, inline="always", jit_options={"_nrt": True})
def _params_compiled(W, l):
    def impl(W, l):
        return (_strided_view(W, R_VEH * LANES + l, vehicle.N_PARAMS, LANES),
                _strided_view(W, R_TP * LANES + l, targets.N_PARAMS, LANES),
                _strided_view(W, R_WIND * LANES + l, wind_model.N_PARAMS, LANES),
                _strided_view(W, R_EP * LANES + l, observers.N_PARAMS, LANES),
                _strided_view(W, R_LP * LANES + l, law_base.N_PARAMS, LANES))

    return impl


# One RK4 step of a lane is four stage functions, each run over all lanes before the next: a stage
# is a chain of dependent operations (the law's exponential and divisions), and short loop bodies
# let the processor overlap the chains of successive vectors of lanes (1.4x over one function per
# step). Stages pass k1..k3 and the stage state through W; the numbers are those of one function.

@jit
def _stage1(l, W, tk, ek, lk, sigma, dt, n_steps, lo2, hi2, div2, hold, window_start, early_stop):
    """Stage 1 of lane ``l``'s step: ``k1`` at the step's start, and the per-step metrics (branch-free)."""
    veh, tp, wind, ep, lp = _params(W, l)
    ns = IE + observers.n_states(ek)
    y = _load(W, R_Y * LANES + l, LANES, ns)
    step = W[R_STEP * LANES + l]
    t = step * dt
    cont = W[R_SP * LANES + l] > 0.5
    k1, u, xt, yt, rho2, lam = rhs(t, y, W[R_SHELD * LANES + l], cont, W[R_GX * LANES + l], W[R_GY * LANES + l],
                                   veh, tk, tp, wind, ek, ep, lk, lp)
    div = rho2 > div2
    inside = lo2 <= rho2 <= hi2 and sigma * yt < 0.0
    last_out = W[R_LAST_OUT * LANES + l] if (inside or div) else t
    win = t >= window_start and not div
    ae = abs(math.sqrt(rho2) - 1.0)
    end = step == n_steps
    stop = early_stop and t - last_out >= hold
    go = not (div or end or stop)
    au = abs(u)
    W[R_LAST_OUT * LANES + l] = last_out
    lam_max = W[R_LAM * LANES + l]
    W[R_LAM * LANES + l] = lam if lam > lam_max else lam_max  # a NaN never wins
    W[R_WSUM * LANES + l] += ae if win else 0.0
    wmax = W[R_WMAX * LANES + l]
    W[R_WMAX * LANES + l] = max(wmax, ae) if win else wmax
    W[R_WN * LANES + l] += 1.0 if win else 0.0
    maxu = W[R_MAXU * LANES + l]
    W[R_MAXU * LANES + l] = max(maxu, au) if go else maxu
    W[R_SAT * LANES + l] += dt if (go and au >= veh[0]) else 0.0
    W[R_EFFORT * LANES + l] += u * u * dt if go else 0.0
    sg = 1.0 if u > 0 else -1.0
    counts = go and au > 1e-12
    sign_prev = W[R_SIGN_PREV * LANES + l]
    W[R_NSIGN * LANES + l] += 1.0 if (counts and sign_prev != 0.0 and sg != sign_prev) else 0.0
    W[R_SIGN_PREV * LANES + l] = sg if counts else sign_prev
    W[R_U * LANES + l] = u
    W[R_XT * LANES + l] = xt
    W[R_YT * LANES + l] = yt
    W[R_RHO2 * LANES + l] = rho2
    W[R_CODE * LANES + l] = DIVERGED if div else (NOT_CONVERGED if (end or stop) else GO)
    _store(W, R_YOLD * LANES + l, LANES, y, ns)
    _store(W, R_K1 * LANES + l, LANES, k1, ns)
    _store(W, R_YS * LANES + l, LANES, _axpy(y, 0.5 * dt, k1, ns), ns)


@jit
def _stage(l, W, row_k, t_offset, a, tk, ek, lk, dt):
    """Stage 2 or 3: ``k`` at ``t + t_offset`` and the stage state into row ``row_k``; the next
    stage state ``y + a k``. The measurement and the gust are held over the step."""
    veh, tp, wind, ep, lp = _params(W, l)
    ns = IE + observers.n_states(ek)
    t = W[R_STEP * LANES + l] * dt
    k = rhs(t + t_offset, _load(W, R_YS * LANES + l, LANES, ns), W[R_SHELD * LANES + l],
            W[R_SP * LANES + l] > 0.5, W[R_GX * LANES + l], W[R_GY * LANES + l], veh, tk, tp, wind, ek, ep, lk,
            lp)[0]
    _store(W, row_k * LANES + l, LANES, k, ns)
    _store(W, R_YS * LANES + l, LANES, _axpy(_load(W, R_YOLD * LANES + l, LANES, ns), a, k, ns), ns)


@jit
def _stage4(l, W, tk, ek, lk, dt):
    """Stage 4: ``k4``, the RK4 sum into ``R_Y``, the heading renormalised, the lane's code and
    whether it needs attention (a recording, a clock tick, a finished run)."""
    veh, tp, wind, ep, lp = _params(W, l)
    ns = IE + observers.n_states(ek)
    step = W[R_STEP * LANES + l]
    k4 = rhs((step * dt) + dt, _load(W, R_YS * LANES + l, LANES, ns), W[R_SHELD * LANES + l],
             W[R_SP * LANES + l] > 0.5, W[R_GX * LANES + l], W[R_GY * LANES + l], veh, tk, tp, wind, ek, ep, lk,
             lp)[0]
    yn = _rk4_sum(_load(W, R_YOLD * LANES + l, LANES, ns), dt / 6.0, _load(W, R_K1 * LANES + l, LANES, ns),
                  _load(W, R_K2 * LANES + l, LANES, ns), _load(W, R_K3 * LANES + l, LANES, ns), k4, ns)
    # keep the heading vector on the unit circle (a projection: RK4's order is kept)
    nrm = 1.0 / math.sqrt(yn[IC] * yn[IC] + yn[IS] * yn[IS])
    finite = _finite(yn, ns) and math.isfinite(nrm)
    _store(W, R_Y * LANES + l, LANES, yn, ns)
    W[(R_Y + IC) * LANES + l] = yn[IC] * nrm
    W[(R_Y + IS) * LANES + l] = yn[IS] * nrm
    code = W[R_CODE * LANES + l]
    code = NON_FINITE if (code == GO and not finite) else code
    W[R_CODE * LANES + l] = code
    W[R_STEP * LANES + l] = step + 1.0
    rec_due = step == W[R_NEXT_REC * LANES + l] and code != DIVERGED
    tick_due = step + 1.0 == W[R_NEXT_TICK * LANES + l]
    W[R_FLAG * LANES + l] = 1.0 if (code != GO or rec_due or tick_due) else 0.0


@jit
def _finite(y, n):
    """Whether the first ``n`` entries of the state tuple are all finite."""
    acc = y[0] + y[1] + y[2] + y[3] + y[4] + y[5]
    acc += y[6] if n > 6 else 0.0
    acc += y[7] if n > 7 else 0.0
    acc += y[8] if n > 8 else 0.0
    acc += y[9] if n > 9 else 0.0
    acc += y[10] if n > 10 else 0.0
    acc += y[11] if n > 11 else 0.0
    acc += y[12] if n > 12 else 0.0
    acc += y[13] if n > 13 else 0.0
    acc += y[14] if n > 14 else 0.0
    return math.isfinite(acc)


def _ring(W, n_ring, l):
    """Lane ``l``'s latency ring: the samples and whether each arrived (1.0) or not (0.0)."""
    return _col(W, R_RING, n_ring, l), _col(W, R_RING + n_ring, n_ring, l)


@overload(_ring, inline="always", jit_options={"_nrt": True})
def _ring_compiled(W, n_ring, l):
    def impl(W, n_ring, l):
        return _strided_view(W, R_RING * LANES + l, n_ring, LANES), _strided_view(
            W, (R_RING + n_ring) * LANES + l, n_ring, LANES)

    return impl


@jit
def _tick(l, W, k, t, row_y, seed, rid, tk, tick_dt, n_ring):
    """Clock tick ``k`` of lane ``l`` at time ``t`` on the state stored at row ``row_y``."""
    y = _load(W, row_y * LANES + l, LANES, N_STATE)
    ring, ring_ok = _ring(W, n_ring, l)
    s_held, gx, gy, dr, ou = tick_update(k, t, y, _col(W, R_SP, sensor.N_PARAMS, l), tk,
                                         _col(W, R_TP, targets.N_PARAMS, l),
                                         _col(W, R_WIND, wind_model.N_PARAMS, l), tick_dt, seed, rid, ring,
                                         ring_ok, W[R_SHELD * LANES + l], W[R_GX * LANES + l],
                                         W[R_GY * LANES + l])
    W[R_SHELD * LANES + l] = s_held
    W[R_GX * LANES + l] = gx
    W[R_GY * LANES + l] = gy
    W[R_NDROP * LANES + l] += dr
    W[R_NOUT * LANES + l] += ou
    W[R_TICK * LANES + l] = k + 1


@jit
def _load_run(l, i, W, n_rows, y0, ns, veh, tp, wind, sp, ep, lp, run_ids, seed, tk, ek, dt, tick):
    """Put run ``i`` into lane ``l`` at step 0 and take its first clock tick."""
    for r in range(n_rows):
        W[r * LANES + l] = 0.0
    for m in range(ns):
        W[(R_Y + m) * LANES + l] = y0[i, m]
    for row, rows, n in ((R_VEH, veh, vehicle.N_PARAMS), (R_TP, tp, targets.N_PARAMS),
                         (R_WIND, wind, wind_model.N_PARAMS), (R_SP, sp, sensor.N_PARAMS),
                         (R_EP, ep, observers.N_PARAMS), (R_LP, lp, law_base.N_PARAMS)):
        src = rows[i] if rows.shape[0] > 1 else rows[0]
        for m in range(min(n, src.shape[0])):
            W[(row + m) * LANES + l] = src[m]
    # until the first (delayed) sample arrives the observer is given its own prediction of ρ²
    y = _load(W, R_Y * LANES + l, LANES, N_STATE)
    W[R_SHELD * LANES + l] = observers.estimate(ek, _col(W, R_EP, observers.N_PARAMS, l), y[IE:], 0.0, 0.0,
                                                0.0)[0] if ns > IE else 0.0
    W[R_RUN * LANES + l] = i
    W[R_NEXT_TICK * LANES + l] = tick
    W[R_CODE * LANES + l] = GO
    lat = int(W[(R_SP + sensor.I_LATENCY) * LANES + l])
    _tick(l, W, 0, 0.0, R_Y, seed, run_ids[i], tk, tick * dt, lat + 1)


@jit
def _record(l, W, t, tk, ek, stride, rec):
    """Write lane ``l``'s recording at time ``t`` (state: row ``R_YOLD``, the start of the step)."""
    i = int(W[R_RUN * LANES + l])
    j = int(W[R_REC * LANES + l])
    y = _load(W, R_YOLD * LANES + l, LANES, N_STATE)
    u = W[R_U * LANES + l]
    rho2 = W[R_RHO2 * LANES + l]
    umax = W[R_VEH * LANES + l]
    lag = W[(R_VEH + 1) * LANES + l] > 0.0
    xT, yT, _, _ = target_state(tk, _col(W, R_TP, targets.N_PARAMS, l), t)
    z1, z2, z3 = observers.estimate(ek, _col(W, R_EP, observers.N_PARAMS, l), y[IE:], rho2,
                                    W[R_XT * LANES + l], W[R_YT * LANES + l])
    rec[i, j, 0] = y[IX]
    rec[i, j, 1] = y[IY]
    rec[i, j, 2] = y[ITH]
    rec[i, j, 3] = y[IW] if lag else min(max(u, -umax), umax)
    rec[i, j, 4] = xT
    rec[i, j, 5] = yT
    rec[i, j, 6] = z1
    rec[i, j, 7] = z2
    rec[i, j, 8] = z3
    rec[i, j, 9] = u
    rec[i, j, 10] = rho2 if W[R_SP * LANES + l] > 0.5 else W[R_SHELD * LANES + l]
    rec[i, j, 11] = y[IC]
    rec[i, j, 12] = y[IS]
    W[R_REC * LANES + l] = j + 1
    W[R_NEXT_REC * LANES + l] += stride


@jit
def _finish(l, W, t, code, row_y, ek, ns, sigma, hold, dt, met, status):
    """Write lane ``l``'s metrics and status; ``row_y``: the rows of the state the run ends on."""
    i = int(W[R_RUN * LANES + l])
    last_out = W[R_LAST_OUT * LANES + l]
    if code == NOT_CONVERGED and t - last_out >= hold:
        code = CONVERGED
    lam_dt = W[R_LAM * LANES + l] * dt
    if lam_dt > STEP_LIMIT:
        code = STEP_UNSTABLE
    rho2 = W[R_RHO2 * LANES + l]
    xt = W[R_XT * LANES + l]
    yt = W[R_YT * LANES + l]
    status[i] = code
    met[i, 0] = last_out if code == CONVERGED else math.nan
    met[i, 1] = math.sqrt(rho2) - 1.0
    met[i, 2] = math.sqrt(xt * xt + (yt + sigma) ** 2)
    if ns > IE:
        y = _load(W, row_y * LANES + l, LANES, N_STATE)
        z1, z2, z3 = observers.estimate(ek, _col(W, R_EP, observers.N_PARAMS, l), y[IE:], rho2, xt, yt)
        met[i, 3] = math.sqrt((z1 - rho2) ** 2 + (z2 - xt) ** 2 + (z3 - yt) ** 2)
    met[i, 4] = W[R_MAXU * LANES + l]
    met[i, 5] = W[R_NSIGN * LANES + l]
    met[i, 6] = W[R_SAT * LANES + l]
    met[i, 7] = W[R_EFFORT * LANES + l]
    met[i, 8] = W[R_NDROP * LANES + l]
    met[i, 9] = W[R_NOUT * LANES + l]
    wn = W[R_WN * LANES + l]
    met[i, 10] = W[R_WSUM * LANES + l] / wn if wn > 0 else math.nan
    met[i, 11] = W[R_WMAX * LANES + l] if wn > 0 else math.nan
    met[i, 12] = t
    met[i, 13] = lam_dt
    met[i, 14] = dt


@jit
def _move_lane(a, b, W, n_rows):
    """Move lane ``a`` into lane ``b``."""
    for r in range(n_rows):
        W[r * LANES + b] = W[r * LANES + a]


@jit(hot=False)
def workspace(r0, r1, sp):
    """The lane workspace for runs ``r0 .. r1-1`` (its ring rows fit their longest latency)."""
    n_ring = 1
    for i in range(r0, r1):
        n_ring = max(n_ring, int(_row(sp, i)[sensor.I_LATENCY]) + 1)
    return np.zeros((R_RING + 2 * n_ring) * LANES)


@jit
def run_group(W, r0, r1, y0, run_ids, seed, veh, tk, tp, wind, sp, ek, ep, lk, lp, sigma, dt, n_steps, tick,
              stride, tol, hold, window_start, div_radius, early_stop, rec, met, status):
    """Integrate runs ``r0 .. r1-1`` in the lanes of one thread, workspace ``W`` (see
    :func:`run_batch`)."""
    ns = IE + observers.n_states(ek)
    n_rows = W.shape[0] // LANES
    lo2 = (1.0 - tol) ** 2
    hi2 = (1.0 + tol) ** 2
    div2 = div_radius * div_radius
    tick_dt = tick * dt
    nl = 0
    nxt = r0
    while nl < LANES and nxt < r1:
        _load_run(nl, nxt, W, n_rows, y0, ns, veh, tp, wind, sp, ep, lp, run_ids, seed, tk, ek, dt, tick)
        nl += 1
        nxt += 1
    while nl > 0:
        for l in range(nl):
            _stage1(l, W, tk, ek, lk, sigma, dt, n_steps, lo2, hi2, div2, hold, window_start, early_stop)
        for l in range(nl):
            _stage(l, W, R_K2, 0.5 * dt, 0.5 * dt, tk, ek, lk, dt)
        for l in range(nl):
            _stage(l, W, R_K3, 0.5 * dt, dt, tk, ek, lk, dt)
        for l in range(nl):
            _stage4(l, W, tk, ek, lk, dt)
        # the lanes that need attention, last first (a finished lane takes the last lane's place)
        for l in range(nl - 1, -1, -1):
            if W[R_FLAG * LANES + l] == 0.0:
                continue
            step = W[R_STEP * LANES + l] - 1.0
            t = step * dt
            code = W[R_CODE * LANES + l]
            if step == W[R_NEXT_REC * LANES + l] and code != DIVERGED:
                _record(l, W, t, tk, ek, stride, rec)
            if code == GO:
                if step + 1.0 == W[R_NEXT_TICK * LANES + l]:
                    rid = run_ids[int(W[R_RUN * LANES + l])]
                    lat = int(W[(R_SP + sensor.I_LATENCY) * LANES + l])
                    _tick(l, W, int(W[R_TICK * LANES + l]), (step + 1.0) * dt, R_Y, seed, rid, tk, tick_dt,
                          lat + 1)
                    W[R_NEXT_TICK * LANES + l] += tick
                continue
            _finish(l, W, t, int(code), R_Y if code == NON_FINITE else R_YOLD, ek, ns, sigma, hold, dt, met,
                    status)
            if nxt < r1:
                _load_run(l, nxt, W, n_rows, y0, ns, veh, tp, wind, sp, ep, lp, run_ids, seed, tk, ek, dt, tick)
                nxt += 1
            else:
                nl -= 1
                if l != nl:
                    _move_lane(nl, l, W, n_rows)


@jit
def group_size(n):
    """Runs per group: at least a full set of lanes, and enough groups to balance the threads."""
    return max(min(n, LANES), min(GROUP_MAX, -(-n // 32)))


@jit(hot=False, parallel=True)
def run_batch(y0, run_ids, seed, veh, tk, tp, wind, sp, ek, ep, lk, lp, sigma, dt, n_steps, tick, stride, tol,
              hold, window_start, div_radius, early_stop, rec, met, status):
    """RK4 over a batch of runs, in parallel: groups of runs per thread, lanes within a group.

    ``y0`` (n, N_STATE) initial states; ``run_ids`` global run ids (for the seeded draws); component
    kinds ``tk, ek, lk`` and parameter rows ``veh, tp, wind, sp, ep, lp`` (one row per run, or one
    row for all); ``sigma`` the loiter direction sign; ``tick`` the discrete clock in steps;
    ``stride`` the recording stride; ``tol``/``hold`` the convergence test (``|ρ - 1| ≤ tol`` on the
    right side of the target, held for ``hold``); ``window_start`` the start of the steady-state
    window; ``early_stop`` stops converged runs. Outputs ``rec`` (n, n_rec, N_REC, NaN-filled),
    ``met`` (n, N_MET), ``status`` (n,). A run's results do not depend on the batch it is in.
    """
    n = y0.shape[0]
    size = group_size(n)
    for g in prange(-(-n // size)):
        r0 = g * size
        r1 = min(n, r0 + size)
        run_group(workspace(r0, r1, sp), r0, r1, y0, run_ids, seed, veh, tk, tp, wind, sp, ek, ep, lk, lp, sigma,
                  dt, n_steps, tick, stride, tol, hold, window_start, div_radius, early_stop, rec, met, status)


_FIXED_KINDS: dict = {}

#: trajectory-steps from which :func:`kernel` picks the kernel compiled for the run's kinds: its
#: first compilation takes about 10 s (cached on disk afterwards), in which the one generic
#: kernel integrates ~1e8 trajectory-steps on two cores
FIXED_KINDS_MIN_WORK = 5e7


def kernel(tk: int, ek: int, lk: int, work: float, fixed_kinds: bool | None = None):
    """The RK4 kernel for runs of these kinds: :func:`kernel_for` the kinds when the job is large
    (``work`` trajectory-steps ≥ :data:`FIXED_KINDS_MIN_WORK`) or ``fixed_kinds`` is true, else
    :func:`run_batch`. Both give the same numbers."""
    if fixed_kinds is None:
        fixed_kinds = work >= FIXED_KINDS_MIN_WORK
    return kernel_for(tk, ek, lk) if fixed_kinds else run_batch


def kernel_for(tk: int, ek: int, lk: int):
    """:func:`run_batch` compiled for these component kinds (same source, same arguments).

    With the kinds known at compile time the dispatch on them disappears and the loop over lanes
    vectorises (SIMD across runs) wherever the components are free of library calls — the paper's
    loop runs several times faster this way. Each combination is compiled once and cached on disk;
    :func:`run_batch` itself serves every combination from one compilation.
    """
    key = (int(tk), int(ek), int(lk))
    if key not in _FIXED_KINDS:
        _FIXED_KINDS[key] = _compile_fixed(*key)
    return _FIXED_KINDS[key]


def _compile_fixed(TK, EK, LK, namespace: dict | None = None):
    """:func:`run_batch` compiled with the kinds as constants; ``namespace`` rebinds engine
    functions (a user's law: not cached)."""

    # a closure: numba freezes TK, EK, LK as constants (and keys its disk cache on them); run_group
    # and the components are inlined by LLVM, so the constants reach the dispatch on the kinds
    def run_batch_fixed(y0, run_ids, seed, veh, tk, tp, wind, sp, ek, ep, lk, lp, sigma, dt, n_steps, tick,
                        stride, tol, hold, window_start, div_radius, early_stop, rec, met, status):
        n = y0.shape[0]
        size = group_size(n)
        for g in prange(-(-n // size)):
            r0 = g * size
            r1 = min(n, r0 + size)
            run_group(workspace(r0, r1, sp), r0, r1, y0, run_ids, seed, veh, np.int64(TK), tp, wind, sp, np.int64(EK), ep, np.int64(LK), lp,
                      sigma, dt, n_steps, tick, stride, tol, hold, window_start, div_radius, early_stop, rec, met,
                      status)

    if namespace is None:
        return jit(hot=False, parallel=True)(run_batch_fixed)
    return _rebound(run_batch_fixed, namespace, True, parallel=True)


# --- kernels for a user's own guidance law -------------------------------------------------------


def _rebound(dispatcher, namespace: dict, compile_: bool, **jit_opts):
    """A copy of ``dispatcher``'s function with some of its globals rebound, compiled with the
    same options (not cached: the rebound names are not part of numba's cache key)."""
    fn = getattr(dispatcher, "py_func", dispatcher)  # a plain function when the JIT is disabled
    g = dict(fn.__globals__)
    g.update(namespace)
    new = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
    if not compile_:
        return new
    opts = {"nogil": True, "error_model": "numpy", **getattr(dispatcher, "targetoptions", {}), **jit_opts}
    for key in ("cache", "nopython"):
        opts.pop(key, None)
    return numba.njit(**opts)(new)


def custom_kernel(law_fn, tk: int, ek: int, compiled: bool = True):
    """``(run_batch, derivative)`` with :func:`loiter.guidance.custom.custom_law` bound to ``law_fn``,
    for targets of kind ``tk`` and observers of kind ``ek``.

    The same source as the cached kernels, recompiled with the user's function in place of the
    placeholder and the kinds fixed (as :func:`kernel_for`: the law is inlined and the lanes
    vectorise if it allows); ``compiled=False``: interpreted, for functions numba cannot compile.
    """
    ns: dict = {"guidance_control": _rebound(guidance_control, {"custom_law": law_fn}, compiled)}
    # the law's stiffness differentiates the law: it calls the rebound dispatcher too
    ns["guidance_loop_rate"] = _rebound(guidance_loop_rate, {"control": ns["guidance_control"]}, compiled)
    ns["rhs"] = _rebound(rhs, ns, compiled)
    ns["derivative"] = _rebound(derivative, ns, compiled)
    for name in ("_stage1", "_stage", "_stage4"):
        ns[name] = _rebound(globals()[name], ns, compiled)
    ns["run_group"] = _rebound(run_group, ns, compiled)
    if compiled:
        return _compile_fixed(int(tk), int(ek), CUSTOM, ns), ns["derivative"]
    return _rebound(run_batch, {**ns, "prange": range}, False), ns["derivative"]


# --- the reference path ----------------------------------------------------------------------------

def run_reference(y0, run_id, seed, veh, tk, tp, wind, sp, ek, ep, lk, lp, dt, n_steps, tick, stride,
                  rtol=1e-10, atol=1e-12, method="DOP853", derivative_fn=None):
    """One run with ``solve_ivp`` between the clock ticks; returns the recording (n_rec, N_REC).

    The discrete processes use the same compiled functions as :func:`run_batch`; between ticks the
    measurement and gust are held, so the adaptive integrator sees a smooth right-hand side.
    """
    from scipy.integrate import solve_ivp  # here: importing it costs 0.3 s, and only this path needs it

    deriv = derivative if derivative_fn is None else derivative_fn
    ne = observers.n_states(ek)
    ns = IE + ne
    y = np.array(y0[:ns], float)
    continuous = bool(sp[0] > 0.5)
    lat = int(sp[7])
    ring = np.zeros(lat + 1)
    ring_ok = np.zeros(lat + 1, dtype=bool)
    s_held = float(observers.estimate(ek, ep, y[IE:], 0.0, 0.0, 0.0)[0]) if ne > 0 else 0.0
    gx = gy = 0.0
    n_rec = n_steps // stride + 1
    rec = np.full((n_rec, N_REC), np.nan)
    dy = np.empty(ns)

    def record(j, t, yy):
        u, xt, yt, rho2 = deriv(t, yy, dy, s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep, lk, lp)
        xT, yT, _, _ = target_state(tk, tp, t)
        z = observers.estimate(ek, ep, yy[IE:], rho2, xt, yt)
        w = yy[IW] if veh[1] > 0 else min(max(u, -veh[0]), veh[0])
        rec[j] = (yy[IX], yy[IY], yy[ITH], w, xT, yT, *z, u, rho2 if continuous else s_held, yy[IC], yy[IS])

    def rhs(t, yy):
        out = np.empty(ns)
        deriv(t, yy, out, s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep, lk, lp)
        return out

    n_ticks = -(-n_steps // tick)
    for k in range(n_ticks + 1):
        s0 = min(k * tick, n_steps)
        t0 = s0 * dt
        if s0 % tick == 0:
            s_held, gx, gy, _, _ = tick_update(k, t0, y, sp, tk, tp, wind, tick * dt, seed, run_id,
                                               ring, ring_ok, s_held, gx, gy)
        if s0 % stride == 0:
            record(s0 // stride, t0, y)
        if s0 == n_steps:
            break
        s1 = min((k + 1) * tick, n_steps)
        inner = [s for s in range(s0 + 1, s1) if s % stride == 0]
        sol = solve_ivp(rhs, (t0, s1 * dt), y, method=method, rtol=rtol, atol=atol,
                        t_eval=[s * dt for s in inner] + [s1 * dt])
        if not sol.success or not np.all(np.isfinite(sol.y)):
            break
        for col, s in enumerate(inner):
            record(s // stride, s * dt, sol.y[:, col])
        y = sol.y[:, -1].copy()
    return rec
