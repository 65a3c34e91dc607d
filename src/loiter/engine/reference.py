"""The reference path: one run with ``scipy.integrate.solve_ivp`` between the discrete clock's ticks.

It calls the same compiled :func:`.rhs.derivative` and the same sample functions as the RK4 lanes:
the two paths differ only in the integrator.
"""

from __future__ import annotations

import numpy as np

from .. import observers, sensor, vehicle
from ..guidance.relative import velocity_record
from ..targets import target_state
from .layout import IC, IE, IS, ITH, IW, IX, IY, N_REC, RunArgs
from .rhs import derivative, tick_update


def _row(rows: np.ndarray, i: int) -> np.ndarray:
    return rows[i] if rows.shape[0] > 1 else rows[0]


def run_reference(a: RunArgs, i: int, rtol=1e-10, atol=1e-12, method="DOP853", derivative_fn=None):
    """Run ``i`` of ``a`` (:class:`.layout.RunArgs`) with ``solve_ivp`` between the clock ticks;
    returns the recording (n_rec, N_REC).

    The discrete processes use the same compiled functions as the RK4 kernels; between ticks the
    measurement and gust are held, so the adaptive integrator sees a smooth right-hand side, and an
    observer that updates at samples (the continuous–discrete form) is updated at the tick that
    delivers one, as in the lanes.
    """
    from scipy.integrate import solve_ivp  # here: importing it costs 0.3 s, and only this path needs it

    deriv = derivative if derivative_fn is None else derivative_fn
    veh, tp, wind, sp, ep, lp = (_row(r, i) for r in (a.veh, a.tp, a.wind, a.sp, a.ep, a.lp))
    tk, ek, lk = a.tk, a.ek, a.lk
    dt, n_steps, tick, stride = a.dt, a.n_steps, a.tick, a.stride
    run_id = a.run_ids[i]
    ne = observers.n_states(ek)
    ns = IE + ne
    y = np.array(a.y0[i, :ns], float)
    continuous = bool(sp[sensor.I_CONTINUOUS] > 0.5)
    lat = int(sp[sensor.I_LATENCY])
    ring = np.zeros(lat + 1)
    ring_ok = np.zeros(lat + 1, dtype=bool)
    s_held = float(observers.estimate(ek, ep, y[IE:], 0.0, 0.0, 0.0)[0]) if ne > 0 else 0.0
    gx = gy = 0.0
    n_rec = n_steps // stride + 1
    rec = np.full((n_rec, N_REC), np.nan)
    dy = np.empty(ns)
    zeros = (0.0,) * a.y0.shape[1]

    def record(j, t, yy):
        u, xt, yt, rho2 = deriv(t, yy, dy, s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep, lk, lp, zeros)
        xT, yT, _, _ = target_state(tk, tp, t)
        z = observers.estimate(ek, ep, yy[IE:], rho2, xt, yt)
        umax = veh[vehicle.I_UMAX]
        w = yy[IW] if veh[vehicle.I_TAU] > 0 else min(max(u, -umax), umax)
        rec[j] = (yy[IX], yy[IY], yy[ITH], w, xT, yT, *z, u, rho2 if continuous else s_held, yy[IC], yy[IS],
                  *velocity_record(ek, yy[IE:], yy[IC], yy[IS]))

    def rhs(t, yy):
        out = np.empty(ns)
        deriv(t, yy, out, s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep, lk, lp, zeros)
        return out

    n_ticks = -(-n_steps // tick)
    for k in range(n_ticks + 1):
        s0 = min(k * tick, n_steps)
        t0 = s0 * dt
        if s0 % tick == 0:
            s_held, gx, gy, _, _, fresh = tick_update(k, t0, y, sp, tk, tp, wind, tick * dt, a.seed, run_id,
                                                      ring, ring_ok, s_held, gx, gy)
            if fresh:
                observers.update_in_place(ek, ep, y[IE:], s_held, tick * dt)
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
