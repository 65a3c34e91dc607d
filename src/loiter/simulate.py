"""``simulate(scenario) -> xarray.Dataset``: the one entry point for running the coupled loop.

A batch of initial conditions is one call (the scenario's ``[initial]`` lists, or
:func:`with_initial`); every run gets a status (:data:`loiter.engine.STATUS`) instead of one
failure killing the batch.
"""

from __future__ import annotations

import copy
import logging
import math
import os
import warnings
from collections.abc import Callable

import numpy as np

from . import _kernels, engine, metrics, observers
from . import wind as wind_model
from .dynamics import rotate
from .errors import ConfigError
from .guidance import CustomLaw
from .guidance.custom import CustomLawError, check_numba_return_type
from .results import build_dataset
from .scenario import Scenario
from .targets import target_state

_KERNELS: dict = {}

#: how many times a ``step_unstable`` run is re-run with half the step (down to run.dt / 2**4)
MAX_HALVINGS = 4

log = logging.getLogger("loiter")


def rerun_step_unstable(pre: "Prepared", status: np.ndarray, run: Callable, what: str = "") -> None:
    """Re-run the runs flagged ``step_unstable`` with half the step, until none is flagged or
    :data:`MAX_HALVINGS` halvings were made; ``run(p, ids)`` integrates the runs ``ids`` (indices
    into ``status``) with the :class:`Prepared` ``p`` and stores their results (``status``
    included) in place. Logs one line when there were any. A run that is still flagged at the
    limit keeps the status ``step_unstable``."""
    ids = np.flatnonzero(status == engine.STEP_UNSTABLE)
    if ids.size == 0:
        return
    n0, p, k = ids.size, pre, 0
    while ids.size and k < MAX_HALVINGS:
        p, k = p.halved(), k + 1
        run(p, ids)
        ids = ids[status[ids] == engine.STEP_UNSTABLE]
    head = (f"{what}: " if what else "") + (f"{n0} of {status.size} runs left RK4's stability region at "
                                             f"run.dt = {pre.dt * pre.norm.time:.4g} s")
    if k == 0:
        log.warning("%s; not re-run (no halvings allowed): status step_unstable", head)
        return
    left = f"; {ids.size} still step_unstable at dt / {2**k}" if ids.size else ""
    log.warning("%s and were re-run with a smaller step (down to dt / %d)%s", head, 2**k, left)


#: how many times the runs of a discontinuous component are flown again at half the step until three
#: successive steps agree (:func:`refine_discontinuous`; down to run.dt / 2**5, so that a run can be
#: accepted at run.dt / 8 at the finest: dt/8 ~ dt/16 ~ dt/32)
MAX_REFINEMENTS = 5


def discontinuous(pre: Prepared) -> bool:
    """Whether the run's guidance law or observer declares itself discontinuous (its config's
    ``discontinuous``: the bang-bang sliding-mode law, the time-optimal law, the super-twisting
    differentiator): its settle time is then refined over the step (:func:`refine_discontinuous`)."""
    return bool(getattr(pre.guidance, "discontinuous", False) or getattr(pre.scenario.observer, "discontinuous", False))


def _levels_of(pre: Prepared, met: np.ndarray) -> np.ndarray:
    """How many times each run's step was halved (from its ``dt_used``)."""
    used = met[:, engine.MET_FIELDS.index("dt_used")]
    return np.rint(np.log2(pre.dt / np.where(np.isfinite(used), used, pre.dt))).astype(int)


class _Band:
    """One band whose outcome :func:`refine_discontinuous` refines: where its status and settle time
    are, and which results it owns (the columns of ``met`` and the arrays it restores when it keeps
    a coarser step's results). ``j_status`` None: the status is ``status`` (the first band)."""

    def __init__(self, met, status, j_settle, cols, arrays=(), j_status=None):
        self.met, self.status, self.j, self.j_status = met, status, j_settle, j_status
        self.cols = np.asarray(cols)
        self.arrays = ((status,) if j_status is None else ()) + tuple(arrays)
        self.label = "" if j_status is None else f" ({engine.MET_FIELDS[j_settle]})"
        self.held = None

    def outcome(self, ids):
        """``(status, settle time)`` of the runs ``ids`` (copies)."""
        st = self.status[ids] if self.j_status is None else self.met[ids, self.j_status]
        return st.copy(), self.met[ids, self.j].copy()

    def save(self, ids):
        return [self.met[np.ix_(ids, self.cols)]] + [a[ids].copy() for a in self.arrays]

    def restore(self, ids, saved, sel):
        self.met[np.ix_(ids[sel], self.cols)] = saved[0][sel]
        for a, k in zip(self.arrays, saved[1:]):
            a[ids[sel]] = k[sel]

    def hold(self, ids, saved, sel):
        """Keep the results ``saved`` of the runs ``ids[sel]`` aside (the candidate of :meth:`recall`)."""
        if self.held is None:
            self.held = [np.empty_like(self.met[:, self.cols])] + [np.empty_like(a) for a in self.arrays]
        for buf, k in zip(self.held, saved):
            buf[ids[sel]] = k[sel]

    def recall(self, ids):
        """The results :meth:`hold` kept aside for the runs ``ids``, back in place."""
        if ids.size:
            self.restore(ids, [buf[ids] for buf in self.held], np.ones(ids.size, dtype=bool))

    def flag(self, ids):
        if self.j_status is None:
            self.status[ids] = engine.NOT_STEP_CONVERGED
        else:
            self.met[ids, self.j_status] = engine.NOT_STEP_CONVERGED
        self.met[ids, self.j] = math.nan


def refine_discontinuous(pre: Prepared, met: np.ndarray, status: np.ndarray, run: Callable,
                         arrays: tuple = (), what: str = "", capture: bool = False) -> None:
    """The step refinement of the runs of a discontinuous component (docs/theory.md §6.1).

    A discontinuous law or observer has no eigenvalue for the step check, and where the exact loop
    switches or slides the step sets where the switch happens: its settle time is a function of
    the step. Each run (``met``, ``status``: the results at the step each run used) is flown again
    at half its step, and again at half that, until two successive comparisons agree — steps
    ``h``, ``h/2`` and ``h/4`` with the same status and the settle times both absent or within one
    recording sample (``run.stride · run.dt``) between ``h`` and ``h/2`` and between ``h/2`` and
    ``h/4``. The run then keeps its result at ``h``, the coarsest of the three (so that the run at
    half the step it records, ``dt_used``, agrees with it, and that run with the run at a quarter). One
    agreement is not enough: two steps can agree by chance while the finer steps move on to
    another value, and a run accepted that way disagrees with the same run started at half the
    step. A disagreement starts the count again. The finest step is run.dt / 2**
    :data:`MAX_REFINEMENTS` (a run the step check already re-ran down to that step or below: two
    halvings below its step). A run not accepted by then keeps the finest step's metrics and gets
    the status ``not_step_converged`` (and no settle time). ``run(p, ids)``
    integrates the runs ``ids`` with the :class:`Prepared` ``p`` into ``met``, ``status`` and
    ``arrays`` (other per-run arrays, e.g. the recording) in place. Nothing happens for runs of
    components that do not declare themselves discontinuous (:func:`discontinuous`).

    ``capture``: the second band of the same flights (the metrics ``capture_time`` and
    ``capture_status``, :data:`loiter.engine.layout.CAPTURE_FIELDS`) is refined too, on its own: a
    run is flown at the next step until each band has accepted it by the rule above, and each band
    keeps the results of the step it accepted — the first band (``status`` and every metric but the
    second band's, and ``arrays``) and the second band (its two metrics) each as if the flight had
    watched that band alone (a flight does not depend on the band it watches unless it stops early);
    ``not_step_converged`` is given per band. Without ``capture`` the second band's metrics are the
    first band's (``capture_tol = tol``): they follow it, flag included."""
    if not discontinuous(pre) or MAX_REFINEMENTS <= 0:
        return
    sample = pre.stride * pre.dt * (1 + 1e-9)
    j_time, j_status = (engine.MET_FIELDS.index(f) for f in engine.CAPTURE_FIELDS)
    second = (j_time, j_status) if capture else ()
    bands = [_Band(met, status, engine.MET_FIELDS.index("settle_time"),
                   [c for c in range(met.shape[1]) if c not in second], arrays)]
    if capture:
        bands.append(_Band(met, status, j_time, [j_time, j_status], j_status=j_status))
    level = _levels_of(pre, met)
    # the finest step per run: run.dt / 2**MAX_REFINEMENTS, or two halvings below the step a run
    # already used (re-run for its stiffness down to the cap): every run is compared at least twice
    cap = np.maximum(MAX_REFINEMENTS, level + 2)
    everyone = np.arange(status.size)
    # per band: the runs not accepted yet (a step_unstable run is not refined), and the runs whose last
    # two steps agreed once (``held``: the coarser step's results, the candidate, kept aside while the
    # next step is flown). The bands start at the same step and a run is flown at the next step while
    # any of its bands waits, so a run's waiting bands are always at the run's one level
    waiting = [b.outcome(everyone)[0] != engine.STEP_UNSTABLE for b in bands]
    held = [np.zeros(status.size, dtype=bool) for _ in bands]
    n_refined = int(np.count_nonzero(np.logical_or.reduce(waiting)))
    flagged = [np.zeros(0, dtype=np.int64) for _ in bands]
    while (fly := np.flatnonzero(np.logical_or.reduce(waiting))).size:
        for L in np.unique(level[fly]):
            ids = fly[level[fly] == L]
            keep = [(b.outcome(ids), b.save(ids)) for b in bands]
            p = pre
            for _ in range(int(L) + 1):
                p = p.halved()
            run(p, ids)
            for b, ((st0, s0), saved), wait, hold in zip(bands, keep, waiting, held):
                st1, s1 = b.outcome(ids)
                same = ((st0 == st1) & (st1 != engine.STEP_UNSTABLE)
                        & ((np.isnan(s0) & np.isnan(s1)) | (np.abs(s0 - s1) <= sample)))
                w, h = wait[ids], hold[ids]
                b.restore(ids, saved, ~w)  # accepted before: the band keeps its results
                first, second = w & same & ~h, w & same & h
                b.hold(ids, saved, first)  # one agreement: the coarser step's results are the candidate
                b.recall(ids[second])  # two in a row: the candidate is accepted
                wait[ids[second]] = False
                hold[ids[first]] = True
                hold[ids[w & ~same]] = False  # a disagreement: the agreement before it does not count
            level[ids] = L + 1
        for k, wait in enumerate(waiting):
            out = np.flatnonzero(wait & (level >= cap))
            wait[out] = False
            flagged[k] = np.concatenate([flagged[k], out])
    head = f"{what}: " if what else ""
    log.debug("%s%d run(s) of a discontinuous component refined over the step (down to dt / %d)", head, n_refined,
              2**MAX_REFINEMENTS)
    for b, fl in zip(bands, flagged):
        fl = fl[b.outcome(fl)[0] != engine.STEP_UNSTABLE]
        b.flag(fl)
        if not capture:  # the second band is the first (capture_tol = tol): flagged with it
            met[fl, j_status], met[fl, j_time] = engine.NOT_STEP_CONVERGED, math.nan
        if fl.size:
            log.warning("%s%d of %d runs of a discontinuous component are not step-converged%s down to dt / %d "
                        "(status not_step_converged, no settle time)", head, fl.size, status.size, b.label,
                        2 ** int(max(MAX_REFINEMENTS, level[fl].max())))


def _guarded(fn):
    """``fn`` compiled, returning a float, and NaN where it raises: an exception raised inside the
    parallel engine would otherwise surface as a ``SystemError`` with the batch in an unknown state."""
    import numba

    @numba.njit(nogil=True, error_model="numpy")
    def law(z1, z2, z3):
        try:
            return float(fn(z1, z2, z3))
        except Exception:  # noqa: BLE001 - any error of the user's law; explained afterwards
            return math.nan

    return law


def _custom_engine(law: CustomLaw, pre: "Prepared"):
    """``(run_batch, derivative)`` with the user's law bound in, compiled by numba; if numba cannot
    compile the law (found by evaluating the right-hand side once at the first start), the same
    source run in the interpreter, with a warning. Kept per law for the session.

    The compiled law's return type is checked (one real number, else :class:`CustomLawError`), and it
    is wrapped so that an exception gives a NaN turn command (the run ends ``non_finite``; see
    :func:`_explain_custom_failures`)."""
    import numba

    key = (id(law.fn), pre.tk, pre.ek, pre.wk)
    if key not in _KERNELS:
        fn = law.fn
        if not isinstance(fn, numba.core.registry.CPUDispatcher):
            fn = numba.njit(nogil=True, error_model="numpy")(fn)
        compiled, f64 = True, (numba.float64,) * 3
        try:
            fn.compile(f64)
        except numba.core.errors.NumbaError as exc:
            compiled, reason = False, exc
        except TypeError:  # a dispatcher compiled for its own signatures only: checked below
            pass
        if compiled:
            sigs = [s for s in fn.nopython_signatures if s.args == f64] or fn.nopython_signatures
            if sigs:
                check_numba_return_type(sigs[0].return_type, law.label)
            kernel, deriv = engine.custom_kernel(_guarded(fn), pre.tk, pre.ek, compiled=True, width=pre.width,
                                                 wk=pre.wk)
            try:
                deriv(0.0, pre.y0[0].copy(), np.empty(pre.width), 0.0, True, 0.0, 0.0, pre.veh[0], pre.tk,
                      pre.tp[0], pre.wind[0], pre.ek, pre.ep[0], pre.lk, pre.lp[0], (0.0,) * pre.width)
            except numba.core.errors.NumbaError as exc:
                compiled, reason = False, exc
        if not compiled:
            first = str(reason).strip().splitlines()
            warnings.warn(f"guidance law {law.label!r} could not be compiled by numba "
                          f"({type(reason).__name__}: {first[0] if first else ''}); running it in the "
                          "interpreter (same results, much slower)", stacklevel=3)
            kernel, deriv = engine.custom_kernel(law.interpreted(), pre.tk, pre.ek, compiled=False, width=pre.width,
                                                 wk=pre.wk)
        _KERNELS[key] = (law, kernel, deriv, compiled)  # the law keeps its function (and so its id) alive
    return _KERNELS[key][1:3]


def _explain_custom_failures(pre: Prepared, status: np.ndarray, met: np.ndarray) -> None:
    """After a compiled run with a custom law: if a run ended ``non_finite``, fly the first such run
    again in the interpreter, where the law's own exception (if it raised) comes out as a
    :class:`CustomLawError` naming the law, the exception, the estimate and the run. A run that is
    non-finite without an exception keeps its status."""
    law = pre.guidance
    bad = np.flatnonzero(status == engine.NON_FINITE)
    if not isinstance(law, CustomLaw) or not bad.size or not _KERNELS[(id(law.fn), pre.tk, pre.ek, pre.wk)][3]:
        return
    i = int(bad[0])
    kernel = engine.custom_kernel(law.interpreted(), pre.tk, pre.ek, compiled=False, width=pre.width, wk=pre.wk)[0]
    p = pre
    t_end = met[i, engine.MET_FIELDS.index("t_end")]
    if np.isfinite(t_end):  # fly only up to where the run went non-finite (the interpreter is slow)
        steps = min(pre.n_steps, math.ceil(t_end / pre.dt) + 2 * pre.stride)
        p = copy.copy(pre)
        p.n_steps = -(-steps // pre.stride) * pre.stride
    n_rec = p.n_steps // p.stride + 1
    rec, met1, st = np.full((1, n_rec, engine.N_REC), np.nan), np.full((1, engine.N_MET), np.nan), np.zeros(1, np.int8)
    try:
        kernel(p.args(pre.y0[i:i + 1], np.array([i], dtype=np.int64)), rec, met1, st)
    except CustomLawError as exc:
        raise CustomLawError(f"{exc} (run {i}; {bad.size} of {status.size} runs ended non_finite)") from exc.__cause__


#: float64 arrays per recorded sample besides the recording itself: the dataset's variables
#: (positions, reduced state, estimate, errors, turn rates, ...) built from it
_DATASET_ARRAYS = 18
#: the share of physical memory one run may plan to use
MEMORY_FRACTION = 0.5


def memory_limit() -> int:
    """Bytes one run may use: :data:`MEMORY_FRACTION` of the physical memory."""
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):  # not POSIX: psutil comes with dask[distributed]
        import psutil

        total = psutil.virtual_memory().total
    return int(MEMORY_FRACTION * total)


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} EiB"  # pragma: no cover


def check_memory(need: float, what: str, advice: str, limit: int | None = None) -> None:
    """Refuse (:class:`ConfigError`, before any work) a run whose arrays would not fit in memory
    (``limit``: :func:`memory_limit` unless given)."""
    limit = memory_limit() if limit is None else limit
    if need > limit:
        raise ConfigError(f"{what} needs {_bytes(need)} of memory, more than the limit of {_bytes(limit)} "
                          f"({MEMORY_FRACTION:g} of the physical memory); {advice}")


def check_recording(pre: "Prepared", n_runs: int) -> None:
    """The recording of :func:`simulate` (runs x samples x fields, and the dataset built from it)."""
    n_rec = pre.n_steps // pre.stride + 1
    need = 8.0 * n_runs * n_rec * (engine.N_REC + _DATASET_ARRAYS)
    limit = memory_limit()
    if need > limit:
        stride = math.ceil(pre.stride * need / limit)
        run = pre.scenario.run
        check_memory(need, f"run.horizon: recording {n_runs} run(s) x {n_rec:.3g} samples (horizon {run.horizon:g} s, "
                           f"dt {run.dt:g} s, a sample every run.stride = {run.stride} steps)",
                     f"record fewer samples (run.stride >= {stride}), shorten run.horizon or fly fewer starts",
                     limit)


class Prepared:
    """A scenario turned into the engine's packed arrays (normalised units)."""

    def __init__(self, scenario: Scenario, guidance=None, aircraft: bool = False):
        if scenario.vehicle.model != "dubins" and not aircraft:
            raise ConfigError(f"vehicle.model = {scenario.vehicle.model!r}: this analysis runs the kinematic "
                              "model only; fly the 6-DOF aircraft with loiter.simulate / loiter simulate")
        self.scenario = sc = scenario
        self.guidance = law = sc.guidance if guidance is None else guidance
        self.norm = norm = sc.normalisation()
        run = sc.run
        self.dt = run.dt / norm.time
        self.stride = run.stride
        steps = math.ceil(run.horizon / run.dt - 1e-9)
        self.n_steps = -(-steps // self.stride) * self.stride
        if sc.sensor.continuous:
            self.tick = 1 if sc.wind.gust_std > 0 else self.n_steps
        else:
            self.tick = int(round(sc.sensor.period / run.dt))
        self.veh = sc.vehicle.pack(norm)[None, :]
        self.tk, tp = sc.target.pack(norm)
        self.tp = tp[None, :]
        self.wind = sc.wind.pack(norm)[None, :]
        #: the wind field's kind (the engine takes it as a constant of the batch, like tk, ek, lk)
        self.wk = int(self.wind[0, wind_model.I_KIND])
        self.sp = sc.sensor.pack(norm)[None, :]
        self.ek, ep = sc.observer.pack(norm)
        if observers.n_states(self.ek) != sc.observer.n_states:
            raise RuntimeError(f"observer {sc.observer.kind!r}: its config declares {sc.observer.n_states} states, "
                               f"its registration {observers.n_states(self.ek)}")
        #: the length of the engine's state for this run (set by the observer, see engine.state_width)
        self.width = engine.state_width(sc.observer.n_states)
        self.ep = ep[None, :]
        self.lk, lp = law.pack(norm, float(self.veh[0, 0]))
        self.lp = lp[None, :]
        self.sigma = law.sign
        self.tol = run.tolerance
        self.hold = 2 * math.pi  # one revolution inside the band counts as "stays"
        self.t_end = self.n_steps * self.dt
        self.window_start = max(self.t_end - run.steady_revolutions * 2 * math.pi, 0.0)
        self.y0 = initial_states(sc, law)
        self.seed = run.seed

    @property
    def kinds(self) -> tuple:
        """The kinds the engine compiles a kernel for: ``(tk, ek, lk, width, wk)``."""
        return self.tk, self.ek, self.lk, self.width, self.wk

    def halved(self) -> "Prepared":
        """A copy with half the step and the same recording times, clock ticks and horizon (twice
        the steps, the stride and the tick in steps): for re-running ``step_unstable`` runs."""
        h = copy.copy(self)
        h.dt = self.dt / 2
        h.n_steps = 2 * self.n_steps
        h.stride = 2 * self.stride
        h.tick = 2 * self.tick
        return h

    def args(self, y0, run_ids, rows: dict | None = None, **fields) -> engine.RunArgs:
        """The engine's packed argument (:class:`loiter.engine.RunArgs`) for the runs with initial states
        ``y0`` and global ids ``run_ids``: this prepared scenario's parameter rows (or ``rows``, by
        name: per-run rows of a sweep) and fields; ``fields`` overrides any of them by name
        (``tol=``, ``capture_tol=`` — the second band, None: ``tol`` —, ``hold=``, ``stride=``,
        ``early_stop=``)."""
        base = dict(y0=y0, run_ids=run_ids, seed=self.seed, veh=self.veh, tk=self.tk, tp=self.tp, wk=self.wk,
                    wind=self.wind, sp=self.sp, ek=self.ek, ep=self.ep, lk=self.lk, lp=self.lp, sigma=self.sigma,
                    dt=self.dt, n_steps=self.n_steps, tick=self.tick, stride=self.stride, tol=self.tol,
                    capture_tol=None, hold=self.hold,
                    window_start=self.window_start, div_radius=float(self.scenario.run.divergence_radius),
                    early_stop=False)
        base.update(rows or {})
        unknown = set(fields) - set(base)
        if unknown:
            raise TypeError(f"Prepared.args: unknown field(s) {sorted(unknown)}")
        base.update(fields)
        return engine.run_args(**base)


def initial_states(sc: Scenario, law, starts: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The engine's initial state rows (normalised) for the scenario's batch of starts, or for
    ``starts``: positions (n, 2) [m] and headings (n,) [rad] in place of ``sc.initial``'s (what
    :meth:`loiter.batch.Batch.initial_states` gives, without validating a scenario per call)."""
    norm = sc.normalisation()
    pos, head = sc.initial.arrays() if starts is None else starts
    n = len(head)
    y0 = np.zeros((n, engine.state_width(sc.observer.n_states)))
    y0[:, engine.IX:engine.IY + 1] = pos / norm.length
    y0[:, engine.ITH] = head
    y0[:, engine.IC] = np.cos(head)
    y0[:, engine.IS] = np.sin(head)
    tk, tp = sc.target.pack(norm)
    xT, yT, _, _ = target_state(tk, tp, 0.0)
    px, py = y0[:, engine.IX] - xT, y0[:, engine.IY] - yT
    c, s = np.cos(head), np.sin(head)
    xt, yt = rotate(c, s, px, py)  # paper eq. (3)
    est = sc.estimate
    if est.mode == "range_only":
        zhat = np.stack([px**2 + py**2, 0 * px, 0 * px], axis=1)
    elif est.mode == "truth":
        zhat = np.stack([px**2 + py**2, xt, yt], axis=1)
    else:
        z = est.z
        zhat = np.tile([z[0] / norm.length**2, z[1] / norm.length, z[2] / norm.length], (n, 1))
    e = sc.observer.initial_state(zhat)
    y0[:, engine.IE:engine.IE + e.shape[1]] = e
    return y0


def simulate(scenario: Scenario | None = None, *, guidance=None, integrator: str | None = None,
             first_run: int = 0):
    """Simulate the coupled loop for every start of the scenario.

    Parameters
    ----------
    scenario : Scenario, optional
        Default: the paper's HALE example (``Scenario()``).
    guidance : law config or CustomLaw, optional
        Overrides ``scenario.guidance``; a :class:`~loiter.guidance.CustomLaw` wraps a plain
        function ``fn(z1, z2, z3) -> u`` of the estimate.
    integrator : {"rk4", "reference"}, optional
        Overrides ``scenario.run.integrator``: fixed-step RK4 in the compiled engine, or
        ``scipy.integrate.solve_ivp`` (DOP853, ``run.rtol``/``run.atol``) between sensor ticks.
    first_run : int, optional
        The run id of the first start (default 0): start ``k`` flies as run ``first_run + k``, whose
        id keys the sensor's noise, dropouts and outliers and the gusts — so one start of a batch
        can be flown again, with a recording, with the same draws as in the batch.

    Returns
    -------
    xarray.Dataset
        Dimensions ``run`` and ``time``; see :func:`loiter.results.build_dataset`.
    """
    sc = Scenario() if scenario is None else scenario
    if not isinstance(sc, Scenario):
        raise ConfigError(f"scenario: expected a loiter.Scenario, got {type(sc).__name__}")
    integrator = integrator or sc.run.integrator
    if integrator not in ("rk4", "reference"):
        raise ConfigError(f"integrator: must be 'rk4' or 'reference', got {integrator!r}")
    if guidance is not None and not isinstance(guidance, CustomLaw):
        sc = sc.replace(guidance=guidance)
        guidance = None
    if sc.vehicle.model == "jsbsim":  # the 6-DOF aircraft: the online controller flies it
        if guidance is not None:
            raise ConfigError("guidance: a custom law cannot fly the JSBSim aircraft (it runs the online "
                              "Controller, which takes built-in range-only laws)")
        if integrator != "rk4":
            raise ConfigError("integrator: a JSBSim flight runs the controller's RK4 observer ('rk4')")
        from .aircraft.flight import simulate_aircraft

        return simulate_aircraft(sc)
    pre = Prepared(sc, guidance)
    n = pre.y0.shape[0]
    check_recording(pre, n)  # before compiling or allocating anything
    if not isinstance(first_run, (int, np.integer)) or isinstance(first_run, bool) or first_run < 0:
        raise ConfigError(f"first_run: must be an integer >= 0, got {first_run!r}")
    run_ids = np.arange(first_run, first_run + n, dtype=np.int64)
    n_rec = pre.n_steps // pre.stride + 1
    rec = np.full((n, n_rec, engine.N_REC), np.nan)
    met = np.full((n, engine.N_MET), np.nan)
    status = np.zeros(n, dtype=np.int8)
    if isinstance(pre.guidance, CustomLaw):
        kernel, deriv = _custom_engine(pre.guidance, pre)
    elif integrator == "rk4":  # the kernel policy: loiter._kernels
        kernel, deriv = _kernels.choose(pre.tk, pre.ek, pre.lk, n * pre.n_steps,
                                        (pre.args(pre.y0, run_ids), rec, met, status), width=pre.width,
                                        wk=pre.wk), None
    else:
        kernel, deriv = None, None
    if integrator == "rk4":
        kernel(pre.args(pre.y0, run_ids), rec, met, status)

        def rerun(p, ids):
            r, m, st = np.full_like(rec[ids], np.nan), met[ids], status[ids]  # a run may now end earlier
            kernel(p.args(pre.y0[ids], run_ids[ids]), r, m, st)
            rec[ids], met[ids], status[ids] = r, m, st

        rerun_step_unstable(pre, status, rerun, sc.name)
        refine_discontinuous(pre, met, status, rerun, (rec,), sc.name)
        _explain_custom_failures(pre, status, met)
    else:
        args = pre.args(pre.y0, run_ids)
        for i in range(n):
            rec[i] = engine.run_reference(args, i, sc.run.rtol, sc.run.atol, derivative_fn=deriv)
        met, status = metrics.from_recording(rec, pre)
    return build_dataset(sc, pre, rec, met, status, integrator)
