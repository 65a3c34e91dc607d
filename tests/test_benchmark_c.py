"""The C reference of the benchmark (benchmarks/c/paper_loop.c) integrates the same loop as the engine.

The C code repeats the engine's arithmetic for the benchmark's loop operation for operation: the
same state (world frame, heading unit vector renormalised each step), the same right-hand side
(the paper's observer, the law of [3] with its blend, the turn limit), the same branch-free
exponential (Cody–Waite reduction, Estrin polynomial), fused multiply-adds exactly where the
engine calls ``fma`` and nowhere else (``-ffp-contract=off``), IEEE division and square root, the
same RK4 stage order and the same per-step convergence test and metrics. Every operation is
correctly rounded in both, so the tolerance is zero: final states, metrics and statuses must be
bitwise equal. A build that lets gcc contract ``a * b + c`` into fused multiply-adds (its default)
rounds differently; the last test checks that it then differs, by less than a relative 1e-11
after 5000 steps (measured: 9e-14; the loop contracts the observer error and is neutral along the
circle, so rounding differences grow slowly) — the tolerance a comparison would need without
the mirror.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import batch as bench
import c_reference

from loiter import engine
from loiter.batch import Batch

pytestmark = pytest.mark.skipif(c_reference.find_compiler() is None, reason="no C compiler ($CC, cc, gcc)")

#: final-state columns of the engine's recording and of the C output
_COLS = {"x": 0, "y": 1, "theta": 2, "cos_theta": 3, "sin_theta": 4, "zhat1": 6, "zhat2": 7, "zhat3": 8}


def _engine(b: Batch, early_stop: bool, tol: float):
    """The generic kernel on the batch, recording the start and the end (stride = the horizon)."""
    pre, n = b.pre, b.n
    rec = np.full((n, 2, engine.N_REC), np.nan)
    met = np.full((n, engine.N_MET), np.nan)
    status = np.zeros(n, np.int8)
    engine.run_batch(pre.args(b.initial_states(np.arange(n)), b.run_ids, b.rows, stride=pre.n_steps, tol=tol,
                              early_stop=early_stop), rec, met, status)
    final = np.stack([rec[:, 1, engine.REC_FIELDS.index(f)] for f in _COLS], axis=1)
    return final, met[:, :c_reference.N_MET], status  # the C loop keeps the first 13 metrics (no step monitor)


def _c(b: Batch, early_stop: bool, tol: float, flags=c_reference.FLAGS):
    lib, why = c_reference.load(flags)
    assert lib is not None, why
    y, met, status = lib.run(b.initial_states(np.arange(b.n)), **c_reference.batch_args(b, early_stop, tol), threads=2)
    return y[:, list(_COLS.values())], met, status


@pytest.fixture(scope="module")
def batch():
    # 37 runs: two full blocks of 16 lanes and a partial one (padding lanes must not leak out)
    return Batch(bench.scenario(), *bench.starts(37))


def test_c_reference_final_states_and_metrics_equal_the_engines_bitwise(batch):
    tol = batch.pre.tol
    final, met, status = _engine(batch, False, tol)
    y, cmet, cstatus = _c(batch, False, tol)
    assert np.all(np.isfinite(final)) and np.all(cmet[:, 12] == 50.0)  # every run flew the 5000 steps
    assert np.array_equal(y, final)
    assert np.array_equal(cmet, met, equal_nan=True) and np.array_equal(cstatus, status)


def test_c_reference_early_stop_decides_like_the_engine():
    """With early stop (within 30 % of R for a revolution, a horizon of 300 R/v) runs end at
    different steps; every run's metrics, end time and status must be the engine's."""
    b = Batch(bench.scenario().replace(**{"run.horizon": 300.0}), *bench.starts(37))
    _, met, status = _engine(b, True, 0.3)
    _, cmet, cstatus = _c(b, True, 0.3)
    assert (status == engine.CONVERGED).sum() >= 5 and len(set(met[:, 12])) >= 5  # early stops happened
    assert np.array_equal(cmet, met, equal_nan=True) and np.array_equal(cstatus, status)


def test_contracted_build_differs_but_stays_within_the_stated_tolerance(batch):
    """gcc's default contraction into fused multiply-adds (the flags without -ffp-contract=off):
    different rounding, so not bitwise — the check above is not vacuous — but close."""
    flags = tuple(f for f in c_reference.FLAGS if f != "-ffp-contract=off")
    final, _, _ = _engine(batch, False, batch.pre.tol)
    y, _, _ = _c(batch, False, batch.pre.tol, flags)
    assert not np.array_equal(y, final)
    scale = np.maximum(np.abs(final), 1.0)
    assert np.max(np.abs(y - final) / scale) < 1e-11  # measured: 9e-14 (gcc 12, x86-64)
