"""The lanes of one group of runs: RK4 for up to :data:`.layout.LANES` runs side by side.

A thread integrates a group of runs in lanes: the time loop is outside, the loop over lanes inside
(the compiler vectorises it), finished lanes are refilled from the group's queue. Every per-lane
number lives in one workspace ``W`` (rows × LANES, flattened row-major; the rows are in
:mod:`.layout`): a single array with compile-time row offsets lets the compiler prove that lanes
do not overlap. ``W[at(R_X, l)]`` is lane ``l``'s entry of row ``R_X``.

One RK4 step of a lane is four stage functions, each run over all lanes before the next: a stage
is a chain of dependent operations (the law's exponential and divisions), and short loop bodies
let the processor overlap the chains of successive vectors of lanes (1.4x over one function per
step). Stages pass k1..k3 and the stage state through ``W``; the numbers are those of one function.
"""

from __future__ import annotations

import math

import numpy as np
from numba.core import types as nbtypes
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic, overload
from numba.np.arrayobj import make_array, populate_array

from .. import observers, sensor, targets, vehicle
from .. import wind as wind_model
from .._jit import jit
from .._registry import DISPATCH_JIT_OPTIONS, literal_kind
from ..guidance import base as law_base
from ..guidance.relative import velocity_record
from ..observers import ekf
from ..observers.ekf import covariance_step
from ..targets import target_state
from .layout import (B_K1, B_K2, B_K3, B_Y, B_YOLD, B_YS, CONVERGED, DIVERGED, GO, IC, IE, IS, ITH, IW, IX, IY,
                     LANES, MET_DROPPED, MET_DT_USED, MET_EFFORT, MET_FINAL_ERR_NORM, MET_FINAL_RADIUS_ERROR,
                     MET_FINAL_REDUCED_DISTANCE, MET_MAX_ABS_U, MET_MAX_STIFFNESS_DT, MET_OUTLIERS,
                     MET_SATURATED_TIME, MET_SETTLE_TIME, MET_SIGN_CHANGES, MET_STEADY_MAX, MET_STEADY_MEAN,
                     MET_T_END, NON_FINITE, NOT_CONVERGED, R_CODE, R_EFFORT, R_EP, R_FLAG, R_GX, R_GY, R_LAM,
                     R_LAST_OUT, R_LAST_OUT_CAP, R_LP, R_MAXU, R_NDROP, R_NEXT_G, R_NEXT_REC, R_NEXT_TICK, R_NOUT,
                     R_NSIGN, R_REC, R_RHO2,
                     R_RUN, R_SAT, R_SHELD, R_SIGN_PREV, R_SP, R_STEP, R_TICK, R_TP, R_U, R_UHELD, R_VEH, R_WIND, R_WMAX,
                     R_WN, R_WSUM, R_XT, R_YT, REC_COS, REC_S, REC_SIN, REC_TARGET_X, REC_TARGET_Y, REC_THETA,
                     REC_U, REC_W, REC_X, REC_Y, REC_ZHAT1, REC_ZHAT2, REC_ZHAT3, STEP_LIMIT, STEP_UNSTABLE, at,
                     ring_row, state_row)
from .layout import (MET_CAPTURE_STATUS, MET_CAPTURE_TIME, MET_VINFO, MET_VX_EST, MET_VY_EST, REC_VINFO, REC_VX_EST,
                     REC_VY_EST)
from .rhs import rhs_held, sampled, tick_update
from .tuples import axpy, finite, load, rk4_sum, store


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


def _ring(W, ring, n_ring, l):
    """Lane ``l``'s latency ring from row ``ring``: the samples and whether each arrived (1.0) or not."""
    return _col(W, ring, n_ring, l), _col(W, ring + n_ring, n_ring, l)


@overload(_ring, inline="always", jit_options={"_nrt": True})
def _ring_compiled(W, ring, n_ring, l):
    def impl(W, ring, n_ring, l):
        return _strided_view(W, ring * LANES + l, n_ring, LANES), _strided_view(
            W, (ring + n_ring) * LANES + l, n_ring, LANES)

    return impl


@jit
def _held(W, l):
    """Lane ``l``'s held inputs of the step: ``(s_held, continuous, gx, gy)``."""
    return (W[at(R_SHELD, l)], W[at(R_SP + sensor.I_CONTINUOUS, l)] > 0.5, W[at(R_GX, l)], W[at(R_GY, l)])


def _hold_covariance(l, W, width, ek, w, h):
    """The EKF's covariance in the stage state: ``P`` at the step's start advanced over ``h`` by the
    positive-definite step :func:`loiter.observers.ekf.covariance_step` with the flown turn rate
    ``w`` of the last stage held (RK4's own increment of ``P`` is overwritten). Every other
    observer: nothing."""
    if ek == ekf.EKF:
        ep = _col(W, R_EP, observers.N_PARAMS, l)
        r_old = state_row(B_YOLD, width) + IE + ekf.X11
        r_s = state_row(B_YS, width) + IE + ekf.X11
        x = covariance_step(ep, W[at(r_old, l)], W[at(r_old + 1, l)], W[at(r_old + 2, l)], W[at(r_old + 3, l)],
                            W[at(r_old + 4, l)], W[at(r_old + 5, l)], w, h)
        for m in range(6):
            W[at(r_s + m, l)] = x[m]


@overload(_hold_covariance, jit_options=DISPATCH_JIT_OPTIONS, prefer_literal=True)
def _hold_covariance_compiled(l, W, width, ek, w, h):
    """Compiled as above, or, in a kernel compiled for a fixed observer other than the EKF, as
    nothing (the EKF's covariance step is then not compiled at all)."""
    kind = literal_kind(ek)
    if kind is not None and kind != ekf.EKF:
        def nothing(l, W, width, ek, w, h):
            return None

        return nothing
    return _hold_covariance


def _update_at_sample(l, W, row_y, y, ek, s, wgt):
    """An observer that updates at the range samples (:func:`loiter.observers.sample_update`): its
    state in lane ``l``'s row ``row_y`` (the full state tuple ``y`` read from there) rewritten for
    the sample ``s`` of weight ``wgt`` that has just arrived. Every other observer: nothing."""
    if observers.has_sample_update(ek):
        e = observers.sample_update(ek, _col(W, R_EP, observers.N_PARAMS, l), y[IE:], s, wgt)
        store(W, at(row_y + IE, l), LANES, e, observers.n_states(ek))


@overload(_update_at_sample, jit_options=DISPATCH_JIT_OPTIONS, prefer_literal=True)
def _update_at_sample_compiled(l, W, row_y, y, ek, s, wgt):
    """Compiled as above, or, in a kernel compiled for a fixed observer without an update, as
    nothing (no update compiled at all)."""
    kind = literal_kind(ek)
    if kind is not None and not observers.has_sample_update(kind):
        def nothing(l, W, row_y, y, ek, s, wgt):
            return None

        return nothing
    return _update_at_sample


@jit
def stage1(l, W, a, zeros, tk, wk, ek, lk, lo2, hi2, div2, lo2c, hi2c):
    """Stage 1 of lane ``l``'s step: ``k1`` at the step's start, and the per-step metrics (branch-free);
    ``lo2, hi2`` / ``lo2c, hi2c``: the squared bounds of the band of ``tol`` / ``capture_tol``."""
    width = len(zeros)
    dt = a.dt
    veh, tp, wind, ep, lp = _params(W, l)
    ns = IE + observers.n_states(ek)
    y = load(W, at(state_row(B_Y, width), l), LANES, ns, zeros)
    step = W[at(R_STEP, l)]
    t = step * dt
    s_held, cont, gx, gy = _held(W, l)
    # the guidance sample-and-hold: a sampled law is evaluated at the step that starts its period
    # (every round(period / dt) steps, counted in steps: dt / 2 samples at the same instants)
    held = sampled(lk, lp)
    fresh = held and step >= W[at(R_NEXT_G, l)]
    k1, u, xt, yt, rho2, lam, u_law = rhs_held(t, y, s_held, cont, gx, gy, veh, tk, tp, wk, wind, ek, ep, lk, lp,
                                               W[at(R_UHELD, l)], fresh)
    if fresh:
        W[at(R_UHELD, l)] = u_law
        W[at(R_NEXT_G, l)] = step + math.floor(lp[law_base.I_SAMPLE] / dt + 0.5)
    div = rho2 > div2
    inside = lo2 <= rho2 <= hi2 and a.sigma * yt < 0.0
    last_out = W[at(R_LAST_OUT, l)] if (inside or div) else t
    inside_c = lo2c <= rho2 <= hi2c and a.sigma * yt < 0.0  # the second band: the same test
    last_out_c = W[at(R_LAST_OUT_CAP, l)] if (inside_c or div) else t
    win = t >= a.window_start and not div
    ae = abs(math.sqrt(rho2) - 1.0)
    end = step == a.n_steps
    stop = a.early_stop and t - last_out >= a.hold
    go = not (div or end or stop)
    au = abs(u)
    W[at(R_LAST_OUT, l)] = last_out
    W[at(R_LAST_OUT_CAP, l)] = last_out_c
    lam_max = W[at(R_LAM, l)]
    W[at(R_LAM, l)] = lam if lam > lam_max else lam_max  # a NaN never wins
    W[at(R_WSUM, l)] += ae if win else 0.0
    wmax = W[at(R_WMAX, l)]
    W[at(R_WMAX, l)] = max(wmax, ae) if win else wmax
    W[at(R_WN, l)] += 1.0 if win else 0.0
    maxu = W[at(R_MAXU, l)]
    W[at(R_MAXU, l)] = max(maxu, au) if go else maxu
    W[at(R_SAT, l)] += dt if (go and au >= veh[vehicle.I_UMAX]) else 0.0
    W[at(R_EFFORT, l)] += u * u * dt if go else 0.0
    sg = 1.0 if u > 0 else -1.0
    counts = go and au > 1e-12
    sign_prev = W[at(R_SIGN_PREV, l)]
    W[at(R_NSIGN, l)] += 1.0 if (counts and sign_prev != 0.0 and sg != sign_prev) else 0.0
    W[at(R_SIGN_PREV, l)] = sg if counts else sign_prev
    W[at(R_U, l)] = u
    W[at(R_XT, l)] = xt
    W[at(R_YT, l)] = yt
    W[at(R_RHO2, l)] = rho2
    W[at(R_CODE, l)] = DIVERGED if div else (NOT_CONVERGED if (end or stop) else GO)
    store(W, at(state_row(B_YOLD, width), l), LANES, y, ns)
    store(W, at(state_row(B_K1, width), l), LANES, k1, ns)
    store(W, at(state_row(B_YS, width), l), LANES, axpy(y, 0.5 * dt, k1, ns), ns)
    _hold_covariance(l, W, width, ek, k1[ITH], 0.5 * dt)


@jit
def stage(l, W, a, zeros, block_k, t_offset, c, tk, wk, ek, lk):
    """Stage 2 or 3: ``k`` at ``t + t_offset`` (from the stage state) into the block ``block_k``; the
    next stage state ``y + c k``. The measurement and the gust are held over the step."""
    width = len(zeros)
    veh, tp, wind, ep, lp = _params(W, l)
    ns = IE + observers.n_states(ek)
    t = W[at(R_STEP, l)] * a.dt
    s_held, cont, gx, gy = _held(W, l)
    k = rhs_held(t + t_offset, load(W, at(state_row(B_YS, width), l), LANES, ns, zeros), s_held, cont, gx, gy, veh,
                 tk, tp, wk, wind, ek, ep, lk, lp, W[at(R_UHELD, l)], False)[0]
    store(W, at(state_row(block_k, width), l), LANES, k, ns)
    store(W, at(state_row(B_YS, width), l), LANES,
          axpy(load(W, at(state_row(B_YOLD, width), l), LANES, ns, zeros), c, k, ns), ns)
    _hold_covariance(l, W, width, ek, k[ITH], c)


@jit
def stage4(l, W, a, zeros, tk, wk, ek, lk):
    """Stage 4: ``k4``, the RK4 sum into the state, the heading renormalised, the lane's code and
    whether it needs attention (a recording, a clock tick, a finished run)."""
    width = len(zeros)
    dt = a.dt
    veh, tp, wind, ep, lp = _params(W, l)
    ns = IE + observers.n_states(ek)
    step = W[at(R_STEP, l)]
    s_held, cont, gx, gy = _held(W, l)
    k4 = rhs_held((step * dt) + dt, load(W, at(state_row(B_YS, width), l), LANES, ns, zeros), s_held, cont, gx, gy,
                  veh, tk, tp, wk, wind, ek, ep, lk, lp, W[at(R_UHELD, l)], False)[0]
    yn = rk4_sum(load(W, at(state_row(B_YOLD, width), l), LANES, ns, zeros), dt / 6.0,
                 load(W, at(state_row(B_K1, width), l), LANES, ns, zeros), load(W, at(state_row(B_K2, width), l), LANES, ns, zeros),
                 load(W, at(state_row(B_K3, width), l), LANES, ns, zeros), k4, ns)
    # keep the heading vector on the unit circle (a projection: RK4's order is kept)
    nrm = 1.0 / math.sqrt(yn[IC] * yn[IC] + yn[IS] * yn[IS])
    ok = finite(yn, ns) and math.isfinite(nrm)
    r_y = state_row(B_Y, width)
    store(W, at(r_y, l), LANES, yn, ns)
    if ek == ekf.EKF:  # the covariance of the last stage state: P over the whole step (stage 3's w held)
        r_s = state_row(B_YS, width) + IE + ekf.X11
        for m in range(6):
            v = W[at(r_s + m, l)]
            W[at(r_y + IE + ekf.X11 + m, l)] = v
            ok = ok and math.isfinite(v)
    W[at(r_y + IC, l)] = yn[IC] * nrm
    W[at(r_y + IS, l)] = yn[IS] * nrm
    code = W[at(R_CODE, l)]
    code = NON_FINITE if (code == GO and not ok) else code
    W[at(R_CODE, l)] = code
    W[at(R_STEP, l)] = step + 1.0
    rec_due = step == W[at(R_NEXT_REC, l)] and code != DIVERGED
    tick_due = step + 1.0 == W[at(R_NEXT_TICK, l)]
    W[at(R_FLAG, l)] = 1.0 if (code != GO or rec_due or tick_due) else 0.0


@jit
def _tick(l, W, a, zeros, k, t, row_y, rid, tk, ek, n_ring):
    """Clock tick ``k`` of lane ``l`` at time ``t`` on the state stored from row ``row_y``; a sample
    that arrives is given to an observer that updates at samples (its state rewritten in place)."""
    width = len(zeros)
    y = load(W, at(row_y, l), LANES, width, zeros)
    ring, ring_ok = _ring(W, ring_row(width), n_ring, l)
    s_held, gx, gy, dr, ou, fresh = tick_update(k, t, y, _col(W, R_SP, sensor.N_PARAMS, l), tk,
                                         _col(W, R_TP, targets.N_PARAMS, l), _col(W, R_WIND, wind_model.N_PARAMS, l),
                                         a.tick * a.dt, a.seed, rid, ring, ring_ok, W[at(R_SHELD, l)],
                                         W[at(R_GX, l)], W[at(R_GY, l)])
    W[at(R_SHELD, l)] = s_held
    W[at(R_GX, l)] = gx
    W[at(R_GY, l)] = gy
    W[at(R_NDROP, l)] += dr
    W[at(R_NOUT, l)] += ou
    W[at(R_TICK, l)] = k + 1
    if fresh:
        _update_at_sample(l, W, row_y, y, ek, s_held, a.tick * a.dt)


@jit(hot=False)
def _row(a, i):
    """Row ``i`` of a parameter array (one row per run, or one row for all)."""
    return a[i] if a.shape[0] > 1 else a[0]


@jit
def _load_run(l, i, W, n_rows, a, zeros, ns, tk, ek):
    """Put run ``i`` into lane ``l`` at step 0 and take its first clock tick."""
    width = len(zeros)
    r_y = state_row(B_Y, width)
    for r in range(n_rows):
        W[at(r, l)] = 0.0
    for m in range(ns):
        W[at(r_y + m, l)] = a.y0[i, m]
    for row, rows, n in ((R_VEH, a.veh, vehicle.N_PARAMS), (R_TP, a.tp, targets.N_PARAMS),
                         (R_WIND, a.wind, wind_model.N_PARAMS), (R_SP, a.sp, sensor.N_PARAMS),
                         (R_EP, a.ep, observers.N_PARAMS), (R_LP, a.lp, law_base.N_PARAMS)):
        src = rows[i] if rows.shape[0] > 1 else rows[0]
        for m in range(min(n, src.shape[0])):
            W[at(row + m, l)] = src[m]
    # until the first (delayed) sample arrives the observer is given its own prediction of ρ²
    y = load(W, at(r_y, l), LANES, width, zeros)
    W[at(R_SHELD, l)] = observers.estimate(ek, _col(W, R_EP, observers.N_PARAMS, l), y[IE:], 0.0, 0.0,
                                           0.0)[0] if ns > IE else 0.0
    W[at(R_RUN, l)] = i
    W[at(R_NEXT_TICK, l)] = a.tick
    W[at(R_CODE, l)] = GO
    lat = int(W[at(R_SP + sensor.I_LATENCY, l)])
    _tick(l, W, a, zeros, np.int64(0), 0.0, r_y, a.run_ids[i], tk, ek, lat + 1)


@jit
def _record(l, W, a, zeros, t, tk, ek, rec):
    """Write lane ``l``'s recording at time ``t`` (the state at the start of the step)."""
    width = len(zeros)
    i = int(W[at(R_RUN, l)])
    j = int(W[at(R_REC, l)])
    y = load(W, at(state_row(B_YOLD, width), l), LANES, width, zeros)
    u = W[at(R_U, l)]
    rho2 = W[at(R_RHO2, l)]
    umax = W[at(R_VEH + vehicle.I_UMAX, l)]
    lag = W[at(R_VEH + vehicle.I_TAU, l)] > 0.0
    xT, yT, _, _ = target_state(tk, _col(W, R_TP, targets.N_PARAMS, l), t)
    z1, z2, z3 = observers.estimate(ek, _col(W, R_EP, observers.N_PARAMS, l), y[IE:], rho2, W[at(R_XT, l)],
                                    W[at(R_YT, l)])
    rec[i, j, REC_X] = y[IX]
    rec[i, j, REC_Y] = y[IY]
    rec[i, j, REC_THETA] = y[ITH]
    rec[i, j, REC_W] = y[IW] if lag else min(max(u, -umax), umax)
    rec[i, j, REC_TARGET_X] = xT
    rec[i, j, REC_TARGET_Y] = yT
    rec[i, j, REC_ZHAT1] = z1
    rec[i, j, REC_ZHAT2] = z2
    rec[i, j, REC_ZHAT3] = z3
    rec[i, j, REC_U] = u
    rec[i, j, REC_S] = rho2 if W[at(R_SP + sensor.I_CONTINUOUS, l)] > 0.5 else W[at(R_SHELD, l)]
    rec[i, j, REC_COS] = y[IC]
    rec[i, j, REC_SIN] = y[IS]
    vx, vy, vinfo = velocity_record(ek, y[IE:], y[IC], y[IS])
    rec[i, j, REC_VX_EST] = vx
    rec[i, j, REC_VY_EST] = vy
    rec[i, j, REC_VINFO] = vinfo
    W[at(R_REC, l)] = j + 1
    W[at(R_NEXT_REC, l)] += a.stride


@jit
def _finish(l, W, a, zeros, t, code, row_y, ek, ns, met, status):
    """Write lane ``l``'s metrics and status; ``row_y``: the first row of the state the run ends on."""
    width = len(zeros)
    dt = a.dt
    i = int(W[at(R_RUN, l)])
    last_out = W[at(R_LAST_OUT, l)]
    last_out_c = W[at(R_LAST_OUT_CAP, l)]
    # the status at the second band: derived from the same code as the first
    code_c = CONVERGED if (code == NOT_CONVERGED and t - last_out_c >= a.hold) else code
    if code == NOT_CONVERGED and t - last_out >= a.hold:
        code = CONVERGED
    lam_dt = W[at(R_LAM, l)] * dt
    if lam_dt > STEP_LIMIT:
        code = STEP_UNSTABLE
        code_c = STEP_UNSTABLE
    rho2 = W[at(R_RHO2, l)]
    xt = W[at(R_XT, l)]
    yt = W[at(R_YT, l)]
    status[i] = code
    met[i, MET_SETTLE_TIME] = last_out if code == CONVERGED else math.nan
    met[i, MET_CAPTURE_TIME] = last_out_c if code_c == CONVERGED else math.nan
    met[i, MET_CAPTURE_STATUS] = code_c
    met[i, MET_FINAL_RADIUS_ERROR] = math.sqrt(rho2) - 1.0
    met[i, MET_FINAL_REDUCED_DISTANCE] = math.sqrt(xt * xt + (yt + a.sigma) ** 2)
    if ns > IE:
        y = load(W, at(row_y, l), LANES, width, zeros)
        z1, z2, z3 = observers.estimate(ek, _col(W, R_EP, observers.N_PARAMS, l), y[IE:], rho2, xt, yt)
        met[i, MET_FINAL_ERR_NORM] = math.sqrt((z1 - rho2) ** 2 + (z2 - xt) ** 2 + (z3 - yt) ** 2)
        vx, vy, vinfo = velocity_record(ek, y[IE:], y[IC], y[IS])
        met[i, MET_VX_EST] = vx
        met[i, MET_VY_EST] = vy
        met[i, MET_VINFO] = vinfo
    met[i, MET_MAX_ABS_U] = W[at(R_MAXU, l)]
    met[i, MET_SIGN_CHANGES] = W[at(R_NSIGN, l)]
    met[i, MET_SATURATED_TIME] = W[at(R_SAT, l)]
    met[i, MET_EFFORT] = W[at(R_EFFORT, l)]
    met[i, MET_DROPPED] = W[at(R_NDROP, l)]
    met[i, MET_OUTLIERS] = W[at(R_NOUT, l)]
    wn = W[at(R_WN, l)]
    met[i, MET_STEADY_MEAN] = W[at(R_WSUM, l)] / wn if wn > 0 else math.nan
    met[i, MET_STEADY_MAX] = W[at(R_WMAX, l)] if wn > 0 else math.nan
    met[i, MET_T_END] = t
    met[i, MET_MAX_STIFFNESS_DT] = lam_dt
    met[i, MET_DT_USED] = dt


@jit
def _move_lane(src, dst, W, n_rows):
    """Move lane ``src`` into lane ``dst``."""
    for r in range(n_rows):
        W[at(r, dst)] = W[at(r, src)]


@jit(hot=False)
def workspace(r0, r1, a, zeros):
    """The lane workspace for runs ``r0 .. r1-1`` (its ring rows fit their longest latency)."""
    n_ring = 1
    for i in range(r0, r1):
        n_ring = max(n_ring, int(_row(a.sp, i)[sensor.I_LATENCY]) + 1)
    return np.zeros((ring_row(len(zeros)) + 2 * n_ring) * LANES)


# called once per group of runs, so not inlined into the kernels around it (where LLVM would
# optimise the whole lane loop once more; the difference was within the noise of the compile times
# measured here, docs/batch-engine.md)
@jit(forceinline=False)
def run_group(W, r0, r1, a, zeros, tk, wk, ek, lk, rec, met, status):
    """Integrate runs ``r0 .. r1-1`` of ``a`` (:class:`.layout.RunArgs`) in the lanes of one thread,
    workspace ``W``, for the component kinds ``tk, wk, ek, lk`` (target, wind field, observer, law).
    ``zeros``: a tuple whose length (part of its type, so a compile-time constant) is the state
    width (see :mod:`.kernels`)."""
    width = len(zeros)
    dt = a.dt
    ns = IE + observers.n_states(ek)
    n_rows = W.shape[0] // LANES
    lo2 = (1.0 - a.tol) ** 2
    hi2 = (1.0 + a.tol) ** 2
    lo2c = (1.0 - a.capture_tol) ** 2
    hi2c = (1.0 + a.capture_tol) ** 2
    div2 = a.div_radius * a.div_radius
    r_y = state_row(B_Y, width)
    r_yold = state_row(B_YOLD, width)
    # the lane count and the first tick's index are passed on as np.int64, not literals: numba would
    # compile _load_run, _tick and what they call once more for the literal 0 (the stages keep their
    # literal block and flag: folded by numba, they vectorise better than the int64 ones, measured)
    nl = np.int64(0)
    nxt = r0
    while nl < LANES and nxt < r1:
        _load_run(nl, nxt, W, n_rows, a, zeros, ns, tk, ek)
        nl += 1
        nxt += 1
    while nl > 0:
        for l in range(nl):
            stage1(l, W, a, zeros, tk, wk, ek, lk, lo2, hi2, div2, lo2c, hi2c)
        for l in range(nl):
            stage(l, W, a, zeros, B_K2, 0.5 * dt, 0.5 * dt, tk, wk, ek, lk)
        for l in range(nl):
            stage(l, W, a, zeros, B_K3, 0.5 * dt, dt, tk, wk, ek, lk)
        for l in range(nl):
            stage4(l, W, a, zeros, tk, wk, ek, lk)
        # the lanes that need attention, last first (a finished lane takes the last lane's place)
        for l in range(nl - 1, -1, -1):
            if W[at(R_FLAG, l)] == 0.0:
                continue
            step = W[at(R_STEP, l)] - 1.0
            t = step * dt
            code = W[at(R_CODE, l)]
            if step == W[at(R_NEXT_REC, l)] and code != DIVERGED:
                _record(l, W, a, zeros, t, tk, ek, rec)
            if code == GO:
                if step + 1.0 == W[at(R_NEXT_TICK, l)]:
                    rid = a.run_ids[int(W[at(R_RUN, l)])]
                    lat = int(W[at(R_SP + sensor.I_LATENCY, l)])
                    _tick(l, W, a, zeros, int(W[at(R_TICK, l)]), (step + 1.0) * dt, r_y, rid, tk, ek, lat + 1)
                    W[at(R_NEXT_TICK, l)] += a.tick
                continue
            _finish(l, W, a, zeros, t, int(code), r_y if code == NON_FINITE else r_yold, ek, ns, met, status)
            if nxt < r1:
                _load_run(l, nxt, W, n_rows, a, zeros, ns, tk, ek)
                nxt += 1
            else:
                nl -= 1
                if l != nl:
                    _move_lane(nl, l, W, n_rows)
