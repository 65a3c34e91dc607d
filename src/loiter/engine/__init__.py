"""The batch engine: the coupled loop of paper eqs. (9)–(11) in the world frame, compiled.

One right-hand side, :func:`.rhs.rhs`, built from the component functions (target motion, wind,
observer, guidance law, turn dynamics), is integrated two ways:

* :func:`.kernels.run_batch` — fixed-step RK4 over a batch of runs in parallel (numba ``prange``),
  with the discrete processes (sensor samples, latency, dropouts, outliers, gusts) updated on a
  clock of ``tick`` steps and held in between; per-run metrics are accumulated at every step, and
  a recording is kept every ``stride`` steps;
* :func:`.reference.run_reference` — ``scipy.integrate.solve_ivp`` (adaptive, tight tolerances)
  between the same clock ticks, calling the same compiled :func:`.rhs.derivative` and the same
  sample functions.

There is no second copy of any law: the reference path and the engine differ only in the
integrator. Both take one :class:`.layout.RunArgs`. Per-run status codes are :class:`.layout.Status`.

The step is checked along the trajectory: the right-hand side also returns a bound on ``|λ|`` of the
loop's Jacobian from every component's own bound (observer, law, turn lag); the engine keeps its
largest value per run, and a run whose ``|λ| dt`` passes :data:`.layout.STEP_LIMIT` ends
``step_unstable`` (:func:`loiter.simulate.rerun_step_unstable` then re-runs it with half the step).

Modules: :mod:`.layout` (state indices, record and metric fields, status, workspace rows, the
packed argument), :mod:`.rhs` (right-hand side and clock tick), :mod:`.tuples` (arithmetic on state
tuples), :mod:`.lanes` (RK4 in lanes), :mod:`.kernels` (generic, fixed-kinds and custom-law
kernels), :mod:`.reference` (the ``solve_ivp`` path).
"""

from __future__ import annotations

from .kernels import (FIXED_KINDS_MIN_WORK, custom_kernel, generic_kernel, group_size, kernel, kernel_for,
                      rebind, run_batch)
from .layout import (CAPTURE_FIELDS, CONVERGED, DIVERGED, GROUP_MAX, IC, IE, IS, ITH, IW, IX, IY, LANES,
                     MET_FIELDS, N_MET, N_REC, NON_FINITE, NOT_CONVERGED, NOT_STEP_CONVERGED, REC_FIELDS, STATUS,
                     STEP_LIMIT, STEP_UNSTABLE, RunArgs,
                     Status, run_args, state_width)
from .reference import run_reference
from .rhs import derivative, rhs, tick_update


__all__ = ["CAPTURE_FIELDS", "CONVERGED", "DIVERGED", "FIXED_KINDS_MIN_WORK", "GROUP_MAX", "IC", "IE", "IS", "ITH",
           "IW", "IX", "IY", "LANES", "MET_FIELDS", "N_MET", "N_REC", "NON_FINITE", "NOT_CONVERGED",
           "NOT_STEP_CONVERGED", "REC_FIELDS",
           "STATUS", "STEP_LIMIT", "STEP_UNSTABLE", "RunArgs", "Status", "custom_kernel", "derivative",
           "generic_kernel", "group_size", "kernel", "kernel_for", "rebind", "rhs", "run_args", "run_batch", "run_reference",
           "state_width", "tick_update"]
