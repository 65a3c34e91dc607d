"""The step refinement of the runs of discontinuous components (:func:`loiter.simulate.refine_discontinuous`,
docs/theory.md §6.1): the policy on made-up settle times, and on real runs that the run recorded
at ``dt_used`` agrees with the run at half that step."""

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
J_DT = engine.MET_FIELDS.index("dt_used")
SLIDING = loiter.Scenario().replace(**{"guidance": {"law": "sliding_mode"}, "observer": {"kind": "state_feedback"},
                                       "vehicle.bank_limit": 40.0, "guidance.radius": 250.0})


def _fake(pre, table):
    """``run(p, ids)`` for made-up runs: run ``i`` at ``pre.dt / 2**L`` has the status and settle
    time ``table[i][L]`` (settle in recording samples; None: not converged)."""
    sample = pre.stride * pre.dt
    calls = []

    def run(p, ids, met, status):
        L = round(math.log2(pre.dt / p.dt))
        calls.append((L, list(ids)))
        for i in ids:
            s = table[i][L]
            status[i] = engine.NOT_CONVERGED if s is None else engine.CONVERGED
            met[i, J_SETTLE] = math.nan if s is None else s * sample
            met[i, J_DT] = p.dt
    return run, calls


def _policy(table, start=None, cap=4):
    """The policy on made-up runs, refined down to dt / 2**cap; ``start[i]``: the level run ``i`` comes
    out of the first flight with (a run the step check re-ran for its stiffness)."""
    pre = simulate_mod.Prepared(SLIDING)
    n = len(table)
    met, status = np.full((n, engine.N_MET), np.nan), np.zeros(n, np.int8)
    run, calls = _fake(pre, table)
    for i in range(n):
        p = pre
        for _ in range((start or [0] * n)[i]):
            p = p.halved()
        run(p, np.array([i]), met, status)
    calls.clear()
    with mock.patch.object(simulate_mod, "MAX_REFINEMENTS", cap):
        simulate_mod.refine_discontinuous(pre, met, status, lambda p, ids: run(p, ids, met, status))
    return pre, met, status, calls


def test_the_default_cap_accepts_a_run_at_dt_8():
    """The default refines down to dt/32, so that a run whose steps agree from dt/8 on (dt/8 ~ dt/16 ~
    dt/32) is accepted at dt/8, the finest step one agreement could accept a run at with dt/16."""
    assert simulate_mod.MAX_REFINEMENTS == 5
    table = [[10.0, 20.0, 30.0, 40.0, 40.5, 40.2], [10.0, 20.0, 30.0, 40.0, 45.0, 45.2]]
    pre, met, status, calls = _policy(table, cap=simulate_mod.MAX_REFINEMENTS)
    np.testing.assert_array_equal(np.rint(np.log2(pre.dt / met[:, J_DT])).astype(int), [3, 5])
    np.testing.assert_array_equal(status, [engine.CONVERGED, engine.NOT_STEP_CONVERGED])
    assert met[0, J_SETTLE] / (pre.stride * pre.dt) == pytest.approx(40.0)
    assert calls == [(k, [0, 1]) for k in range(1, 6)]


def test_the_policy_keeps_the_coarsest_step_of_two_agreements_in_a_row_and_flags_at_the_cap():
    table = [
        [10.0, 10.6, 30.0, 30.0, 30.0],  # dt and dt/2 agree by chance, dt/4 does not: the plateau at dt/4
        [10.0, 20.0, 25.0, 25.4, 25.9],  # dt/4, dt/8 and dt/16 agree: the run at dt/4
        [10.0, 20.0, 30.0, 40.0, 50.0],  # never: flagged at dt/16
        [None, None, 5.0, 5.0, 5.0],     # not converged at dt and dt/2 (they agree), converged from dt/4 on
        [None, 7.0, 7.2, 7.0, 7.0],      # the status differs at dt: dt/2, dt/4 and dt/8 agree
        [10.0, 10.0, 10.0, 10.0, None],  # agrees at once (dt/8 and dt/16 are not flown)
        [10.0, 20.0, 30.0, 40.0, 40.2],  # one agreement only, at the cap: flagged
    ]
    pre, met, status, calls = _policy(table)
    levels = np.rint(np.log2(pre.dt / met[:, J_DT])).astype(int)
    np.testing.assert_array_equal(levels, [2, 2, 4, 2, 1, 0, 4])
    C, NSC = engine.CONVERGED, engine.NOT_STEP_CONVERGED
    np.testing.assert_array_equal(status, [C, C, NSC, C, C, C, NSC])
    sample = pre.stride * pre.dt
    np.testing.assert_allclose(met[[0, 1, 3, 4, 5], J_SETTLE] / sample, [30.0, 25.0, 5.0, 7.0, 10.0])
    assert math.isnan(met[2, J_SETTLE]) and math.isnan(met[6, J_SETTLE])
    # each level is flown only for the runs not accepted yet
    assert calls == [(1, [0, 1, 2, 3, 4, 5, 6]), (2, [0, 1, 2, 3, 4, 5, 6]), (3, [0, 1, 2, 3, 4, 6]),
                     (4, [0, 1, 2, 3, 6])]


def test_a_disagreement_between_two_agreements_starts_the_count_again():
    """dt ~ dt/2, dt/2 ≁ dt/4, dt/4 ~ dt/8 ~ dt/16: the first agreement does not count."""
    pre, met, status, calls = _policy([[10.0, 10.5, 14.0, 14.5, 14.2]])
    assert round(math.log2(pre.dt / met[0, J_DT])) == 2 and status[0] == engine.CONVERGED
    assert met[0, J_SETTLE] / (pre.stride * pre.dt) == pytest.approx(14.0)


def test_a_run_the_step_check_took_to_the_cap_is_compared_twice_more():
    """(Refined down to dt/16.) A run re-run for its stiffness down to dt/16 is compared with dt/32
    and dt/64 (kept at dt/16 if both agree, flagged if not); one at dt/4 is refined as any other,
    down to dt/16."""
    table = [[None] * 4 + [40.0, 40.3, 40.1], [None] * 4 + [40.0, 45.0, 45.2],
             [None, None, 12.0, 12.5, 12.3, None, None]]
    pre, met, status, calls = _policy(table, start=[4, 4, 2])
    levels = np.rint(np.log2(pre.dt / met[:, J_DT])).astype(int)
    np.testing.assert_array_equal(levels, [4, 6, 2])
    np.testing.assert_array_equal(status, [engine.CONVERGED, engine.NOT_STEP_CONVERGED, engine.CONVERGED])
    assert calls == [(3, [2]), (5, [0, 1]), (4, [2]), (6, [0, 1])]


def test_a_continuous_law_is_not_refined():
    sc = loiter.Scenario().replace(guidance={"law": "smooth"})
    pre = simulate_mod.Prepared(sc)
    assert not simulate_mod.discontinuous(pre)
    met, status = np.zeros((1, engine.N_MET)), np.zeros(1, np.int8)
    simulate_mod.refine_discontinuous(pre, met, status, lambda p, ids: pytest.fail("refined a smooth law"))


@pytest.mark.parametrize(("section", "value", "expected"), [
    ("guidance", {"law": "sliding_mode"}, True), ("guidance", {"law": "sliding_mode", "eps": 0.05}, False),
    ("guidance", {"law": "time_optimal"}, True), ("guidance", {"law": "time_optimal", "delta": 0.01}, True),
    ("guidance", {"law": "smooth"}, False), ("guidance", {"law": "fast"}, False),
    ("observer", {"kind": "differentiator"}, True), ("observer", {"kind": "luenberger"}, False),
])
def test_which_components_declare_themselves_discontinuous(section, value, expected):
    sc = loiter.Scenario().replace(**{"vehicle.bank_limit": 40.0, "guidance.radius": 250.0})
    if section == "observer":
        sc = sc.replace(guidance={"law": "sliding_mode", "eps": 0.05}, observer=value)
    else:
        sc = sc.replace(guidance=value)
    assert simulate_mod.discontinuous(simulate_mod.Prepared(sc)) is expected


def test_a_refined_run_agrees_with_the_run_at_half_the_step_it_records():
    """Bang-bang sliding mode in state feedback from four starts: every run's settle time agrees
    within one recording sample with the same run flown (without refinement) at half its ``dt_used``,
    or the run is flagged ``not_step_converged``."""
    x = np.array([4.0, -3.0, 0.5, 6.0])
    y = np.array([1.0, 5.0, -0.2, -4.0])
    sc = SLIDING.replace(**{"run.horizon": 200 * SLIDING.normalisation().time})
    met, status = Batch(sc, x, y).run(early_stop=True, hold=2 * math.pi)
    pre = simulate_mod.Prepared(sc)
    sample = pre.stride * pre.dt
    level = np.rint(np.log2(pre.dt / met[:, J_DT])).astype(int)
    refine = simulate_mod.MAX_REFINEMENTS
    simulate_mod.MAX_REFINEMENTS = 0
    try:
        for i in range(x.size):
            if status[i] == engine.NOT_STEP_CONVERGED:
                continue
            orig = simulate_mod.Prepared.__init__

            def init(self, *a, _k=level[i] + 1, _orig=orig, **kw):
                _orig(self, *a, **kw)
                for _ in range(_k):
                    self.__dict__.update(self.halved().__dict__)

            simulate_mod.Prepared.__init__ = init
            try:
                m2, s2 = Batch(sc, x[i:i + 1], y[i:i + 1], run_ids=[i]).run(early_stop=True, hold=2 * math.pi)
            finally:
                simulate_mod.Prepared.__init__ = orig
            assert s2[0] == status[i]
            a, b = met[i, J_SETTLE], m2[0, J_SETTLE]
            assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= sample * (1 + 1e-9), (i, a / sample, b / sample)
    finally:
        simulate_mod.MAX_REFINEMENTS = refine


def test_a_flagged_run_is_neither_converged_nor_failed_in_the_compare_summary():
    from loiter.analysis import compare

    names = ("capture_time", "steady_mean_error", "steady_max_error", "u_rms_ratio", "saturated_fraction",
             "sign_changes_per_min", "velocity_information", "final_velocity_error")
    runs = {k: np.array([1.0, 2.0, 3.0, 4.0]) for k in names}
    runs["status"] = np.array([engine.CONVERGED, engine.NOT_CONVERGED, engine.NOT_STEP_CONVERGED, engine.CONVERGED],
                              np.int8)
    runs["capture_status"] = np.array([engine.CONVERGED, engine.NOT_STEP_CONVERGED, engine.CONVERGED,
                                       engine.CONVERGED], np.int8)
    runs["settle_time"] = np.array([10.0, np.nan, np.nan, 30.0])
    s = compare._summary(runs)
    assert s["failed"] == 0.25 and s["not_step_converged"] == 0.25 and s["diverged"] == 0.0
    assert s["settle_time_median"] == 30.0  # over 10, never, 30: the flagged run left out
    assert s["capture_failed"] == 0.0 and s["capture_time_median"] == 3.0
    assert s["steady_worst_error"] == 4.0  # the flagged run flew the horizon: its errors are kept
