"""The coupled loop's right-hand side (paper eqs. 9–11 in the world frame) and the discrete clock.

:func:`rhs` is built from the component functions (target motion, wind, observer, guidance law,
turn dynamics) and is the only right-hand side: the lanes' RK4 (:mod:`.lanes`), the reference path
(:mod:`.reference`, through :func:`derivative`) and the online controller all call it.
"""

from __future__ import annotations

from .. import observers, sensor, vehicle
from .. import wind as wind_model
from .._jit import jit
from ..dynamics import rotate_compiled as rotate
from ..guidance import control as guidance_control
from ..guidance import loop_rate as guidance_loop_rate
from ..guidance.contract import sampled as guidance_sampled
from ..guidance.relative import factor_bound as relative_factor_bound
from ..guidance.relative import relative_inputs, relative_output
from ..targets import target_state
from ..wind import gust_update, wind_velocity
from .layout import IC, IE, IS, IW, IX, IY
from .tuples import load


@jit
def sampled(lk, lp):
    """Whether the law ``lk`` is sampled and held: a law that declares ``sampled``
    (:class:`loiter.guidance.LawKind`) with a guidance rate (its ``lp[I_SAMPLE] > 0``). A
    compile-time ``False`` for every other law in the kernels compiled for fixed kinds, so their
    code is the per-stage engine's."""
    return guidance_sampled(lk, lp)


@jit
def rhs(t, y, s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep, lk, lp):
    """Coupled-loop right-hand side at time ``t`` for the state tuple ``y``, the law evaluated here
    (a sampled law too: the reference path, the controller and the tests see the law itself).

    Returns ``(dy, u, xt, yt, rho2, lam)``: the derivative tuple, the commanded turn rate, the true
    moving-frame position and squared range (paper eqs. 3, 6), and ``lam``, a bound on ``|λ|`` of the
    loop's Jacobian here: the observer's block plus the law's loop through it (they act on the same
    estimate; norms add), or the vehicle's turn lag if larger (see :data:`.layout.STEP_LIMIT`).
    The wind field's kind is read from its row (``wind[I_KIND]``, :mod:`loiter.wind`).
    """
    d, u, xt, yt, rho2, lam, _ = rhs_held(t, y, s_held, continuous, gx, gy, veh, tk, tp, wind[wind_model.I_KIND],
                                          wind, ek, ep, lk, lp, 0.0, True)
    return d, u, xt, yt, rho2, lam


@jit
def rhs_held(t, y, s_held, continuous, gx, gy, veh, tk, tp, wk, wind, ek, ep, lk, lp, u_held, fresh):
    """:func:`rhs` for the lanes, with the guidance sample-and-hold: a law that states a sample period
    (:func:`sampled`; ``lp[I_SAMPLE] > 0``, :data:`loiter.guidance.base.I_SAMPLE`) is evaluated only when ``fresh``
    (the lanes pass it at the step that starts a guidance period) and flies ``u_held`` otherwise; it
    then adds no stiffness (its command does not depend on the state between samples). A law without
    a sample period is evaluated at every stage whatever ``fresh`` says (bitwise the numbers of
    :func:`rhs`). Returns :func:`rhs`'s tuple and the law's output ``u_law`` (the value to hold).
    ``wk``: the wind field's kind, passed like the other kinds (a constant in the kernels compiled
    for fixed kinds, so the dispatch on it folds away; :func:`rhs` passes ``wind[I_KIND]``).
    """
    xT, yT, vTx, vTy = target_state(tk, tp, t)
    px = y[IX] - xT
    py = y[IY] - yT
    c = y[IC]
    sn = y[IS]
    xt, yt = rotate(c, sn, px, py)  # paper eq. (3)
    rho2 = px * px + py * py
    wvx, wvy = wind_velocity(wk, wind, y[IX], y[IY], t)
    wx = wvx + gx
    wy = wvy + gy
    rvx = c + wx - vTx
    rvy = sn + wy - vTy
    e = y[IE:]
    z1, z2, z3 = observers.estimate(ek, ep, e, rho2, xt, yt)
    va, vl = rotate(c, sn, rvx, rvy)
    # a moving-target observer: the law flies relative to the estimated target (its inputs in the
    # frame of the estimated relative velocity); for every other observer xr, yr = z2, z3 and u = u_law
    xr, yr, f = relative_inputs(ek, ep, e, z2, z3)
    held = sampled(lk, lp)
    u_law = u_held if (held and not fresh) else guidance_control(lk, lp, z1, xr, yr, xt, yt, va, vl, t)
    u = relative_output(ek, ep, e, lp, u_law, f, z1, t)
    w, dw = vehicle.turn_rate(veh, u, y[IW])
    s = rho2 if continuous else s_held
    de = observers.rates(ek, ep, e, s, w, t)
    # the local stiffness (stage 1 keeps it; the other stages drop it and the compiler with them)
    law_rate = 0.0 if held else guidance_loop_rate(lk, lp, z1, xr, yr, xt, yt, va, vl, t, u_law,
                                                      observers.feeds_back_input(ek))
    lam = max(observers.stiffness(ek, ep, e, w, t) + law_rate * relative_factor_bound(ek, ep),
              vehicle.stiffness(veh))
    return (c + wx, sn + wy, w, -w * sn, w * c, dw) + de, u, xt, yt, rho2, lam, u_law


@jit
def derivative(t, y, dy, s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep, lk, lp, zeros):
    """:func:`rhs` on arrays: the state ``y`` (length ``IE + n_states``) in, ``dy`` written;
    ``zeros``: a tuple of zeros as long as the state width.

    For the reference path (``solve_ivp``) and for tests. Returns ``(u, xt, yt, rho2)``.
    """
    n = y.shape[0]
    d, u, xt, yt, rho2, _ = rhs(t, load(y, 0, 1, n, zeros), s_held, continuous, gx, gy, veh, tk, tp, wind, ek, ep,
                                lk, lp)
    for m in range(n):
        dy[m] = d[m]
    return u, xt, yt, rho2


@jit
def tick_update(k, t, y, sp, tk, tp, wind, tick_dt, seed, rid, ring, ring_ok, s_held, gx, gy):
    """Discrete clock tick ``k`` at time ``t`` for the state tuple ``y``: take a sensor sample,
    deliver the delayed one, and advance the gust. Returns ``(s_held, gx, gy, dropped, outlier,
    delivered)``: ``delivered``, whether a sample arrived at this tick (it is then ``s_held``; the
    caller gives it to an observer that updates at samples, :func:`loiter.observers.sample_update`)."""
    dropped = False
    outlier = False
    delivered = False
    if sp[sensor.I_CONTINUOUS] < 0.5:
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
            delivered = True
    gx, gy = gust_update(wind, gx, gy, tick_dt, seed, rid, k)
    return s_held, gx, gy, dropped, outlier, delivered
