"""Batches of runs for sweeps: per-run starts and per-run values of scalar scenario fields, run
through the compiled engine without recording trajectories (metrics and status only).

A field varies per run by changing the engine's packed parameter rows. Only fields whose packed
form is affine in the value can vary this way (observer gains, noise levels, target and wind
velocity components, law parameters, ...); :class:`Batch` finds each field's columns and slopes by
packing the scenario at the smallest, largest and median requested values and checks the map is
affine. Fields that change the normalisation or the integer structure of the run (vehicle speed,
turn limit, sample rate, latency, kinds) are refused with a message: make one scenario per value.
"""

from __future__ import annotations

import numpy as np

from . import _kernels, engine
from .errors import ConfigError
from .scenario import Scenario
from .simulate import Prepared, check_memory, refine_discontinuous, rerun_step_unstable

_ROWS = ("veh", "tp", "wind", "sp", "ep", "lp")
_FIXED = ("tk", "wk", "ek", "lk", "tick", "n_steps", "dt", "sigma")


def _get(d: dict, path: str):
    node = d
    for p in path.split("."):
        node = node[int(p)] if isinstance(node, list) else node[p]
    return node


def _with_value(sc: Scenario, field: str, value: float) -> Scenario:
    parts = field.split(".")
    if parts[-1].isdigit():  # a component of a vector field: "target.velocity.0"
        vec = list(_get(sc.to_dict(), ".".join(parts[:-1])))
        vec[int(parts[-1])] = float(value)
        return sc.replace(**{".".join(parts[:-1]): vec})
    return sc.replace(**{field: float(value)})


class Batch:
    """Runs of one base scenario from reduced starts, with per-run field values.

    Parameters
    ----------
    scenario : Scenario
        The base scenario (its ``[initial]`` section is replaced by the starts).
    xt0, yt0 : array_like
        Reduced starts ``(x~, y~)`` in loiter radii (heading 0, so the world position relative to
        the target is ``R (x~, y~)``).
    fields : dict of str to array_like, optional
        Per-run values of scalar fields by dotted name (``"observer.alpha"``,
        ``"target.velocity.0"``), in the scenario file's SI units.
    run_ids : array_like of int, optional
        Global ids of the runs (default ``0..n-1``): they key every random draw, so a run's noise
        is the same whichever chunk it is computed in.
    """

    def __init__(self, scenario: Scenario, xt0, yt0, fields: dict | None = None, run_ids=None):
        self.scenario = scenario
        self.xt0 = np.asarray(xt0, float).ravel()
        self.yt0 = np.asarray(yt0, float).ravel()
        if self.xt0.shape != self.yt0.shape:
            raise ConfigError("starts: xt0 and yt0 must have the same length")
        if not (np.all(np.isfinite(self.xt0)) and np.all(np.isfinite(self.yt0))):
            raise ConfigError("starts: xt0 and yt0 must be finite")
        self.n = self.xt0.size
        #: the kernel the last :meth:`run` used: ``"generic"`` or ``"fixed_kinds"`` (None before)
        self.last_kernel: str | None = None
        self.run_ids = np.arange(self.n, dtype=np.int64) if run_ids is None else np.asarray(run_ids, np.int64)
        if self.run_ids.shape != (self.n,):
            raise ConfigError("run_ids: one id per start")
        self.fields = {k: np.broadcast_to(np.asarray(v, float), (self.n,)) for k, v in (fields or {}).items()}
        base = self._with_fields({k: float(np.median(v)) for k, v in self.fields.items()})
        self.pre = Prepared(base)
        # per run: packed rows, state, recording row, metrics, start and id (before allocating them)
        width = sum(getattr(self.pre, r).shape[1] for r in _ROWS) + self.pre.width + engine.N_REC + engine.N_MET + 4
        check_memory(8.0 * self.n * width, f"a batch of {self.n} runs",
                     "run fewer starts at a time (a smaller chunk_size)")
        self.rows = {r: np.repeat(getattr(self.pre, r), self.n, axis=0) if self.fields else getattr(self.pre, r)
                     for r in _ROWS}
        for name, values in self.fields.items():
            self._apply_affine(base, name, values)

    def _with_fields(self, values: dict) -> Scenario:
        sc = self.scenario
        for k, v in values.items():
            sc = _with_value(sc, k, v)
        return sc

    def _apply_affine(self, base: Scenario, name: str, values: np.ndarray) -> None:
        lo, hi, mid = float(values.min()), float(values.max()), float(np.median(values))
        if lo == hi:
            return
        pres = [Prepared(_with_value(base, name, v)) for v in (lo, hi)]
        for f in _FIXED:
            if not np.array_equal(np.asarray(getattr(pres[0], f)), np.asarray(getattr(pres[1], f))):
                raise ConfigError(f"{name}: cannot vary per run (it changes the run's structure: {f}); "
                                  "run one scenario per value instead")
        if pres[0].norm != pres[1].norm:
            raise ConfigError(f"{name}: cannot vary per run (it changes the normalisation); "
                              "run one scenario per value instead")
        for r in _ROWS:
            a, b = getattr(pres[0], r)[0], getattr(pres[1], r)[0]
            same = a == b  # also where both are inf (no rate limit)
            if same.all():
                continue
            slope = np.where(same, 0.0, (b - a) / (hi - lo))
            mid_row = getattr(self.pre, r)[0]
            if not np.allclose(np.where(same, a, a + slope * (mid - lo)), mid_row, rtol=1e-12, atol=1e-15):
                raise ConfigError(f"{name}: its packed form is not affine in the value; "
                                  "run one scenario per value instead")
            self.rows[r] = self.rows[r] + np.outer(values - mid, slope)

    def initial_states(self, run_ids: np.ndarray) -> np.ndarray:
        """Engine state rows for the given runs (the estimate follows the scenario's ``[estimate]``)."""
        R = self.pre.norm.length
        ids = np.asarray(run_ids)
        pos = np.stack([self.xt0[ids] * R, self.yt0[ids] * R], axis=1) if ids.size else np.zeros((1, 2))
        from .simulate import initial_states

        # heading 0 for every start, as a scenario with these positions would give them
        return initial_states(self.scenario, self.scenario.guidance, (pos, np.zeros(len(pos))))

    def run(self, run_ids=None, *, early_stop: bool = True, hold: float | None = None,
            tol: float | None = None, capture_tol: float | None = None,
            fixed_kinds: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Integrate the runs ``run_ids`` (default all); returns ``(met (n, N_MET), status (n,))``.

        ``early_stop`` ends a run once it has stayed on the loiter for ``hold`` (default one
        revolution, 2π); ``tol`` overrides the scenario's tolerance (fraction of ``R``);
        ``capture_tol`` (a fraction of ``R``, with ``early_stop=False`` only) is a second band
        watched in the same flights: ``met``'s ``capture_time`` and ``capture_status`` are then,
        bit for bit, the settle time and the status of the same runs flown with ``tol=capture_tol``
        (the step refinement of a discontinuous component is made for each band on its own:
        :func:`loiter.simulate.refine_discontinuous`); None: they repeat ``tol``'s.
        ``fixed_kinds`` forces (``True``) or forbids (``False``) the kernel compiled for this
        scenario's component kinds (default: the policy of :mod:`loiter._kernels` — the fixed-kinds
        kernel whenever it is compiled or cached on disk, or the job is large).
        """
        if capture_tol is not None and early_stop:
            raise ValueError("Batch.run: capture_tol needs early_stop=False (an early stop ends a run at tol's "
                             "band, and the second band's outcome would be that of the shortened run)")
        ids = np.arange(self.n) if run_ids is None else np.asarray(run_ids, np.int64)
        pre = self.pre
        y0 = self.initial_states(ids)
        n = ids.size
        met = np.full((n, engine.N_MET), np.nan)
        status = np.zeros(n, np.int8)
        kernel = None

        def run(p, sub):
            """The runs ``ids[sub]`` with the prepared step ``p``, results into ``met``/``status``."""
            nonlocal kernel
            sel = {r: (self.rows[r][ids[sub]] if self.rows[r].shape[0] > 1 else self.rows[r]) for r in _ROWS}
            rec = np.full((sub.size, 1, engine.N_REC), np.nan)
            m = np.full((sub.size, engine.N_MET), np.nan)
            st = np.zeros(sub.size, np.int8)
            over = {"tol": tol, "capture_tol": capture_tol, "hold": hold}
            args = (p.args(y0[sub], self.run_ids[ids[sub]], sel, stride=p.n_steps + 1, early_stop=early_stop,
                           **{k: v for k, v in over.items() if v is not None}), rec, m, st)
            if kernel is None:  # the policy: loiter._kernels
                kernel = _kernels.choose(pre.tk, pre.ek, pre.lk, n * pre.n_steps, args, fixed_kinds, width=pre.width,
                                         wk=pre.wk)
                generic = engine.generic_kernel(engine.kernels.DEFAULT_WIDTH if pre.width is None else pre.width)
                self.last_kernel = "generic" if kernel is generic else "fixed_kinds"  # or its serial twin
            kernel(*args)
            met[sub], status[sub] = m, st

        run(pre, np.arange(n))
        rerun_step_unstable(pre, status, run, self.scenario.name)
        refine_discontinuous(pre, met, status, run, what=self.scenario.name, capture=capture_tol is not None)
        return met, status
