"""The engine's layout: the state vector, the recorded and metric fields, the per-run status, and the
rows of the lanes' workspace.

This module is what results, metrics and analysis read; it holds no numerics.

State vector (normalised units): world position ``x, y``, heading ``θ``, the heading unit vector
``(cos θ, sin θ)``, the flown turn rate ``w``, then the observer's own states from :data:`IE`. The
unit vector (``c' = -w s``, ``s' = w c``) keeps the right-hand side free of trigonometric functions
(a ~5x speed-up); ``θ`` is integrated alongside for the record. The number of observer states is
the observer's own (:func:`state_width`): the engine's state tuples are as long as the run needs.
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from .. import sensor, targets, vehicle
from .. import wind as wind_model
from .._registry import DISPATCH_JIT_OPTIONS
from ..guidance import base as law_base
from ..observers import base as observer_base

IX, IY, ITH, IC, IS, IW, IE = 0, 1, 2, 3, 4, 5, 6
#: the state entries before the observer's own (vehicle and heading)
N_VEHICLE_STATES = IE

#: observers with at most this many states share one state width (``IE`` + this): one compilation
#: of the generic kernel serves all of them. A larger observer gets a width of its own.
SHARED_OBSERVER_STATES = 9


def state_width(n_observer_states: int) -> int:
    """The length of the engine's state tuple for an observer with ``n_observer_states`` states:
    ``IE + 9`` up to 9 (the built-in observers), ``IE + n`` beyond."""
    n = int(n_observer_states)
    if n < 0:
        raise ValueError(f"an observer's n_states must be >= 0, got {n}")
    return IE + max(n, SHARED_OBSERVER_STATES)


class Status(IntEnum):
    """A run's outcome (stored as its integer in results files, with the names as ``flag_meanings``)."""

    def __new__(cls, value: int, message: str):
        member = int.__new__(cls, value)
        member._value_ = value
        member.message = message
        return member

    CONVERGED = 0, "reached the loiter circle (|ρ - 1| ≤ tol on the loiter side) and stayed for the hold time"
    NOT_CONVERGED = 1, "finished the horizon without staying on the loiter circle for the hold time"
    DIVERGED = 2, "went beyond the divergence radius"
    NON_FINITE = 3, "the state became NaN or infinite"
    STEP_UNSTABLE = 4, "left RK4's stability region at the step used (|λ| dt above STEP_LIMIT)"
    NOT_STEP_CONVERGED = 5, ("a run of a discontinuous component on which no three successive steps down to "
                             "run.dt / 32 agree (status, settle time within one recording sample): its settle "
                             "time is not step-converged (no settle time is given)")

    @property
    def label(self) -> str:
        """The name stored in results files (``"converged"``, ...)."""
        return self.name.lower()


# integer constants for the compiled code (and for comparisons with stored status arrays)
CONVERGED, NOT_CONVERGED, DIVERGED, NON_FINITE, STEP_UNSTABLE, NOT_STEP_CONVERGED = (int(s) for s in Status)
#: status code -> the name stored in results files
STATUS = {int(s): s.label for s in Status}

#: the radius of the largest half disk ``{|z| ≤ r, Re z ≤ 0}`` inside RK4's stability region
#: ``|1 + z + z²/2 + z³/6 + z⁴/24| ≤ 1`` (it touches the boundary near ``arg z = ±0.6 π``; the region
#: reaches 2.785 on the negative real axis and 2√2 on the imaginary one). The components bound
#: ``|λ|`` but not its direction, so a run whose ``lam · dt`` (:func:`loiter.engine.rhs.rhs`) ever
#: exceeds it is flagged ``step_unstable``.
STEP_LIMIT = 2.6155876920288557

#: the last three: a moving-target observer's estimated target velocity (world axes, normalised) and
#: its velocity information (:func:`loiter.guidance.relative.velocity_record`; NaN for other observers)
REC_FIELDS = ("x", "y", "theta", "w", "target_x", "target_y", "zhat1", "zhat2", "zhat3", "u", "s",
              "cos_theta", "sin_theta", "target_vx_est", "target_vy_est", "velocity_information")
N_REC = len(REC_FIELDS)
(REC_X, REC_Y, REC_THETA, REC_W, REC_TARGET_X, REC_TARGET_Y, REC_ZHAT1, REC_ZHAT2, REC_ZHAT3, REC_U, REC_S,
 REC_COS, REC_SIN, REC_VX_EST, REC_VY_EST, REC_VINFO) = range(N_REC)
#: the last two: the second band the engine watches in the same flight (``RunArgs.capture_tol``): the
#: settle time and the status at that band, derived as ``settle_time`` and the status are at ``tol``
#: (the status as its integer code; :data:`CAPTURE_FIELDS`)
MET_FIELDS = ("settle_time", "final_radius_error", "final_reduced_distance", "final_err_norm",
              "max_abs_u", "sign_changes", "saturated_time", "effort", "dropped", "outliers",
              "steady_mean_abs_radius_error", "steady_max_abs_radius_error", "t_end", "max_stiffness_dt",
              "dt_used", "final_target_vx_est", "final_target_vy_est", "final_velocity_information",
              "capture_time", "capture_status")
N_MET = len(MET_FIELDS)
(MET_SETTLE_TIME, MET_FINAL_RADIUS_ERROR, MET_FINAL_REDUCED_DISTANCE, MET_FINAL_ERR_NORM, MET_MAX_ABS_U,
 MET_SIGN_CHANGES, MET_SATURATED_TIME, MET_EFFORT, MET_DROPPED, MET_OUTLIERS, MET_STEADY_MEAN, MET_STEADY_MAX,
 MET_T_END, MET_MAX_STIFFNESS_DT, MET_DT_USED, MET_VX_EST, MET_VY_EST, MET_VINFO, MET_CAPTURE_TIME,
 MET_CAPTURE_STATUS) = range(N_MET)
#: the metrics of the second band (``RunArgs.capture_tol``): a simulation's dataset leaves them out
#: (it tracks one tolerance, ``run.tolerance``; with ``capture_tol = tol`` they repeat ``settle_time``
#: and the status)
CAPTURE_FIELDS = ("capture_time", "capture_status")

#: runs integrated side by side by one thread: a group's active runs sit in lanes, the time loop is
#: outside and the loop over lanes inside, so that the compiler vectorises across runs
LANES = 16
#: runs handed to one thread at a time (finished lanes are refilled from the group's queue)
GROUP_MAX = 1024

# --- rows of the lanes' workspace W (rows × LANES, flattened row-major) ---------------------------
#
# The lane's bookkeeping (integers held as floats, exact), then the parameter rows, then the
# state-sized blocks (the state, the state at the start of the step, the RK4 stages k1..k3 and the
# state a stage is evaluated at: each ``width`` rows, see :func:`state_row`), then the latency ring.
# R_LAST_OUT / R_LAST_OUT_CAP: the last time outside the band of ``tol`` / ``capture_tol``.
(R_SHELD, R_GX, R_GY, R_LAST_OUT, R_SIGN_PREV, R_NSIGN, R_SAT, R_EFFORT, R_MAXU, R_NDROP, R_NOUT, R_WSUM,
 R_WMAX, R_WN, R_U, R_XT, R_YT, R_RHO2, R_RUN, R_STEP, R_NEXT_TICK, R_NEXT_REC, R_REC, R_TICK, R_CODE,
 R_FLAG, R_LAM, R_UHELD, R_NEXT_G, R_LAST_OUT_CAP) = range(30)
R_VEH = R_LAST_OUT_CAP + 1
R_TP = R_VEH + vehicle.N_PARAMS
R_WIND = R_TP + targets.N_PARAMS
R_SP = R_WIND + wind_model.N_PARAMS
R_EP = R_SP + sensor.N_PARAMS
R_LP = R_EP + observer_base.N_PARAMS
R_STATES = R_LP + law_base.N_PARAMS
#: the state-sized blocks, in the order they follow ``R_STATES``
B_Y, B_YOLD, B_K1, B_K2, B_K3, B_YS = range(6)
N_BLOCKS = 6
GO = -1.0  # R_CODE of a lane that goes on


def at(row, l):
    """The index of lane ``l`` of workspace row ``row``: ``W[at(R_X, l)]``."""
    return row * LANES + l


def state_row(block, width):
    """The first row of the state-sized block ``block`` (``B_Y`` ...) for states of ``width``."""
    return R_STATES + block * width


def ring_row(width):
    """The first row of the latency ring (after the state blocks)."""
    return R_STATES + N_BLOCKS * width


# Compiled as overloads, which numba types for integer arguments, not for the literal constants the
# lanes pass (``at(R_X, l)``): as plain compiled functions they were compiled once per literal row,
# 31 times for ``at`` alone, in a kernel's first compile.
@overload(at, jit_options=DISPATCH_JIT_OPTIONS)
def _at(row, l):
    return at


@overload(state_row, jit_options=DISPATCH_JIT_OPTIONS)
def _state_row(block, width):
    return state_row


@overload(ring_row, jit_options=DISPATCH_JIT_OPTIONS)
def _ring_row(width):
    return ring_row


class RunArgs(NamedTuple):
    """What the kernels take for a batch of runs (normalised units), one named value per field.

    Built in one place, :meth:`loiter.simulate.Prepared.args`. The parameter rows ``veh, tp, wind,
    sp, ep, lp`` hold one row per run or one row for all; ``tk, wk, ek, lk`` are the component kinds
    (target, wind field, observer, law), one for the whole batch (the wind field's kind is also in
    every wind row, at :data:`loiter.wind.I_KIND`: :func:`run_args` checks they agree); the state
    width is ``y0.shape[1]``.
    """

    y0: np.ndarray  #: (n, width) initial states
    run_ids: np.ndarray  #: (n,) int64 global run ids (they key the seeded draws)
    seed: np.uint64
    veh: np.ndarray
    tk: int
    tp: np.ndarray
    wk: int
    wind: np.ndarray
    sp: np.ndarray
    ek: int
    ep: np.ndarray
    lk: int
    lp: np.ndarray
    sigma: float  #: the loiter direction sign
    dt: float
    n_steps: int
    tick: int  #: the discrete clock, in steps
    stride: int  #: the recording stride, in steps
    tol: float  #: convergence: ``|ρ - 1| ≤ tol`` on the loiter side ...
    #: a second band watched in the same flight (the metrics ``capture_time``, ``capture_status``;
    #: ``tol`` when there is none): the same test as ``tol``'s. The flight does not depend on either
    #: band unless ``early_stop``, which ends a run at ``tol``'s hold only: the second band's results
    #: are then those of the run as flown, not of a flight stopped at its own hold
    capture_tol: float
    hold: float  #: ... held for this long
    window_start: float  #: the start of the steady-state window
    div_radius: float
    early_stop: bool  #: end converged runs (at ``tol``'s band)


def run_args(y0, run_ids, seed, veh, tk, tp, wk, wind, sp, ek, ep, lk, lp, sigma, dt, n_steps, tick, stride, tol,
             hold, window_start, div_radius, early_stop, capture_tol=None) -> RunArgs:
    """:class:`RunArgs` with every field cast to the type the compiled kernels are keyed on
    (``capture_tol`` None: ``tol``); a ``ValueError`` if a wind row's kind (column
    :data:`loiter.wind.I_KIND`) is not ``wk`` (the kernels fly the batch's ``wk``)."""
    y0 = np.ascontiguousarray(y0, dtype=np.float64)
    rows = [np.ascontiguousarray(r, dtype=np.float64) for r in (veh, tp, wind, sp, ep, lp)]
    for r in rows:
        if r.ndim != 2:
            raise ValueError("parameter rows must be 2-d (one row per run, or one row for all)")
    veh, tp, wind, sp, ep, lp = rows
    kinds = wind[:, wind_model.I_KIND]
    if not np.all(kinds == int(wk)):
        raise ValueError(f"RunArgs: every wind row must be of the batch's wind kind wk = {int(wk)} "
                         f"(column wind.I_KIND holds {sorted(set(kinds.tolist()))})")
    return RunArgs(y0, np.ascontiguousarray(run_ids, dtype=np.int64), np.uint64(seed), veh, int(tk), tp, int(wk),
                   wind, sp, int(ek), ep, int(lk), lp, float(sigma), float(dt), int(n_steps), int(tick), int(stride),
                   float(tol), float(tol if capture_tol is None else capture_tol), float(hold), float(window_start),
                   float(div_radius), bool(early_stop))
