"""The second band of one flight (``RunArgs.capture_tol``, the metrics ``capture_time`` and
``capture_status``): the engine's second band is the first band of a flight at that tolerance, bit
for bit, and the step refinement (:func:`loiter.simulate.refine_discontinuous`, docs/theory.md §6.1)
gives each band the results it would get alone."""

from __future__ import annotations

import importlib
import math
from unittest import mock

import numpy as np
import pytest

import loiter
from loiter import engine
from loiter.batch import Batch

simulate_mod = importlib.import_module("loiter.simulate")
J_SETTLE = engine.MET_FIELDS.index("settle_time")
J_CAP = engine.MET_FIELDS.index("capture_time")
J_CAP_STATUS = engine.MET_FIELDS.index("capture_status")
J_DT = engine.MET_FIELDS.index("dt_used")
J_MARK = engine.MET_FIELDS.index("effort")  # the fake runs write their level here
SLIDING = loiter.Scenario().replace(**{"guidance": {"law": "sliding_mode"}, "observer": {"kind": "state_feedback"},
                                       "vehicle.bank_limit": 40.0, "guidance.radius": 250.0})


def _settle(s, sample):
    return (engine.NOT_CONVERGED, math.nan) if s is None else (engine.CONVERGED, s * sample)


def _fake(pre, table, bands):
    """``run(p, ids)`` for made-up runs: run ``i`` at ``pre.dt / 2**L`` has the settle times
    ``table[i][L]`` (recording samples, None: not converged) of the first band (``bands[0]``) and,
    with two bands, of the second; every other metric of the flight is its level (``J_MARK``)."""
    sample = pre.stride * pre.dt
    calls = []

    def run(p, ids, met, status):
        L = round(math.log2(pre.dt / p.dt))
        calls.append((L, [int(i) for i in ids]))
        for i in ids:
            met[i] = L
            met[i, J_DT] = p.dt
            st, s = _settle(table[i][L][bands[0]], sample)
            status[i], met[i, J_SETTLE] = st, s
            st, s = _settle(table[i][L][bands[-1]], sample)  # one band: it is also the second (capture_tol = tol)
            met[i, J_CAP_STATUS], met[i, J_CAP] = st, s
    return run, calls


def _refine(table, bands, capture):
    pre = simulate_mod.Prepared(SLIDING)
    n = len(table)
    met, status = np.full((n, engine.N_MET), np.nan), np.zeros(n, np.int8)
    run, calls = _fake(pre, table, bands)
    run(pre, np.arange(n), met, status)
    calls.clear()
    # the made-up runs have five steps, dt .. dt/16: refined down to dt/16
    with mock.patch.object(simulate_mod, "MAX_REFINEMENTS", 4):
        simulate_mod.refine_discontinuous(pre, met, status, lambda p, ids: run(p, ids, met, status),
                                          capture=capture)
    return met, status, calls


TABLE = [  # per run, per level: (settle time at tol, settle time at capture_tol) in samples
    [(10.0, 5.0), (10.4, 9.0), (10.2, 12.0), (10.0, 12.3), (10.0, 12.0)],    # tol at dt, capture at dt/4
    [(10.0, 5.0), (20.0, 5.5), (25.0, 7.0), (25.4, 7.0), (25.0, 7.0)],       # tol at dt/4, capture at dt/4 (dt ~ dt/2 by chance)
    [(10.0, 5.0), (20.0, 7.0), (30.0, 7.2), (40.0, 7.0), (50.0, 7.0)],       # tol flagged, capture at dt/2
    [(10.0, 5.0), (10.0, 7.0), (10.0, 9.0), (10.0, 11.0), (10.0, 13.0)],     # tol at dt, capture flagged
    [(None, 4.0), (None, 4.0), (8.0, 4.0), (8.0, 4.0), (8.0, 4.0)],          # tol at dt/4 (not converged at dt, dt/2 by chance), capture at dt
    [(None, 3.0), (12.0, None), (12.3, 3.0), (12.0, 3.0), (12.0, 3.0)],      # tol at dt/2, capture at dt/4
]


def test_each_band_keeps_the_results_it_would_get_alone():
    """One set of flights for both bands gives each band what the refinement gives it flown alone
    (the old two flights): the first band its status and every metric of its accepted level, the
    second band its capture_time and capture_status of its own level; a run is flown at the next
    step while either band waits."""
    met, status, calls = _refine(TABLE, (0, 1), capture=True)
    met_t, status_t, calls_t = _refine(TABLE, (0,), capture=False)
    met_c, status_c, calls_c = _refine(TABLE, (1,), capture=False)
    others = [j for j in range(engine.N_MET) if j not in (J_CAP, J_CAP_STATUS)]
    np.testing.assert_array_equal(status, status_t)
    np.testing.assert_array_equal(met[:, others], met_t[:, others])  # NaN == NaN here
    np.testing.assert_array_equal(met[:, J_CAP_STATUS], status_c)
    np.testing.assert_array_equal(met[:, J_CAP], met_c[:, J_SETTLE])
    # what that is, spelled out
    levels = np.rint(np.log2(simulate_mod.Prepared(SLIDING).dt / met[:, J_DT])).astype(int)
    np.testing.assert_array_equal(levels, [0, 2, 4, 0, 2, 1])
    np.testing.assert_array_equal(met[:, J_MARK], [0, 2, 4, 0, 2, 1])  # every other metric from that level
    np.testing.assert_array_equal(status, [engine.CONVERGED, engine.CONVERGED, engine.NOT_STEP_CONVERGED,
                                           engine.CONVERGED, engine.CONVERGED, engine.CONVERGED])
    np.testing.assert_array_equal(met[:, J_CAP_STATUS], [engine.CONVERGED, engine.CONVERGED, engine.CONVERGED,
                                                         engine.NOT_STEP_CONVERGED, engine.CONVERGED,
                                                         engine.CONVERGED])
    sample = simulate_mod.Prepared(SLIDING).stride * simulate_mod.Prepared(SLIDING).dt
    np.testing.assert_allclose(met[[0, 1, 2, 4, 5], J_CAP] / sample, [12.0, 7.0, 7.0, 4.0, 3.0])
    assert math.isnan(met[2, J_SETTLE]) and math.isnan(met[3, J_CAP])
    # the flights: a run is flown while either band waits, once per level for both
    assert calls == [(k, [0, 1, 2, 3, 4, 5]) for k in (1, 2, 3, 4)]
    flown = sum(len(ids) for _, ids in calls)
    assert flown < sum(len(ids) for _, ids in calls_t) + sum(len(ids) for _, ids in calls_c)


def test_without_the_second_band_the_refinement_is_the_one_band_policy():
    """``capture=False``: the first band owns every metric (the second band's columns follow the
    flight the first band keeps), as before the second band existed."""
    met, status, calls = _refine(TABLE, (0,), capture=False)
    assert calls == [(1, [0, 1, 2, 3, 4, 5]), (2, [0, 1, 2, 3, 4, 5]), (3, [1, 2, 4, 5]), (4, [1, 2, 4])]
    assert status[2] == engine.NOT_STEP_CONVERGED  # flagged: the second band too
    np.testing.assert_array_equal(met[:, J_CAP_STATUS], status)
    np.testing.assert_array_equal(met[:, J_CAP], met[:, J_SETTLE])


# --- the engine ------------------------------------------------------------------------------------

def _batches():
    smooth = loiter.Scenario().replace(guidance={"law": "smooth"}, **{"observer.alpha": 3.0})
    sliding = SLIDING.replace(**{"run.horizon": 200 * SLIDING.normalisation().time})
    x = np.array([4.0, -3.0, 0.5, 6.0, -8.0])
    y = np.array([1.0, 5.0, -0.2, -4.0, 2.0])
    return {"smooth": Batch(smooth, x, y), "sliding_mode": Batch(sliding, x[:4], y[:4])}


@pytest.mark.parametrize(("name", "tol"), [("smooth", 0.1), ("sliding_mode", 0.02)])
def test_the_second_band_is_a_second_flight_at_that_tolerance(name, tol):
    """capture_time and capture_status of one flight (``Batch.run(tol, capture_tol)``) are, bit for bit,
    the settle time and status of a flight at ``tol = capture_tol``; every other result is that of
    the flight at ``tol`` alone. A switching law (refined over the step per band) and a smooth one."""
    b = _batches()[name]
    cap = 0.2
    met, status = b.run(early_stop=False, tol=tol, capture_tol=cap)
    met_t, status_t = b.run(early_stop=False, tol=tol)
    met_c, status_c = b.run(early_stop=False, tol=cap)
    others = [j for j in range(engine.N_MET) if j not in (J_CAP, J_CAP_STATUS)]
    np.testing.assert_array_equal(status, status_t)
    np.testing.assert_array_equal(met[:, others].view(np.uint64), met_t[:, others].view(np.uint64))
    np.testing.assert_array_equal(met[:, J_CAP_STATUS], status_c)
    np.testing.assert_array_equal(met[:, J_CAP].view(np.uint64), met_c[:, J_SETTLE].view(np.uint64))
    # the two bands differ on these runs (the test would not see a second band that repeats the first)
    assert not np.array_equal(met[:, J_CAP], met[:, J_SETTLE], equal_nan=True)
    assert np.isfinite(met[:, J_CAP]).any()
    if name == "smooth":  # both outcomes at tol
        assert set(status.tolist()) == {engine.CONVERGED, engine.NOT_CONVERGED}
    else:  # refined over the step, and the two bands accepted different steps
        assert simulate_mod.discontinuous(b.pre)
        assert (met_t[:, J_DT] != met_c[:, J_DT]).any()


def test_without_a_second_band_it_repeats_the_first_and_a_simulation_leaves_it_out():
    """``capture_tol`` defaults to ``tol`` (the kernel always watches two bands, branch-free); the
    dataset of :func:`loiter.simulate` keeps its variables (no capture fields)."""
    sc = loiter.Scenario().replace(**{"run.horizon": 400.0, "initial.position": [[-1000.0, 400.0], [300.0, -200.0]],
                                      "initial.heading": [0.0, 90.0], "run.tolerance": 0.15})
    pre = simulate_mod.Prepared(sc)
    n = pre.y0.shape[0]
    rec = np.full((n, pre.n_steps // pre.stride + 1, engine.N_REC), np.nan)
    met, status = np.full((n, engine.N_MET), np.nan), np.zeros(n, np.int8)
    a = pre.args(pre.y0, np.arange(n))
    assert a.capture_tol == a.tol
    engine.run_batch(a, rec, met, status)
    np.testing.assert_array_equal(met[:, J_CAP_STATUS], status)
    np.testing.assert_array_equal(met[:, J_CAP], met[:, J_SETTLE])
    assert np.isfinite(met[:, J_SETTLE]).any()
    ds = loiter.simulate(sc)
    assert not set(engine.CAPTURE_FIELDS) & set(ds.data_vars)


def test_a_second_band_with_an_early_stop_is_refused():
    b = Batch(loiter.Scenario(), [3.0], [1.0])
    with pytest.raises(ValueError, match="capture_tol needs early_stop=False"):
        b.run(early_stop=True, capture_tol=0.2)
