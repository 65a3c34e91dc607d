"""Every command's defaults and every shipped scenario are step-converged: the results at run.dt
and at run.dt / 2 agree (status; settle time within one sample; final state), and along the
default runs of the paper's observer its error norm never grows and the energy identity
``d|e|²/dt = -2α e1²`` holds.

"At dt / 2" halves the step of every run a command makes (`Prepared.halved` applied to every
prepared scenario: twice the steps, the stride and the clock tick, so the same recording times,
sample instants and draws). The fast tests use short horizons or few starts; the full sizes are
marked slow.
"""

from __future__ import annotations

import importlib
import math
from pathlib import Path

import numpy as np
import pytest

import loiter
from loiter import engine
from loiter.analysis import laws as laws_mod
from loiter.analysis.basin import BasinSpec
from loiter.analysis.disturbance import disturbance_curve
from loiter.analysis.montecarlo import MonteCarloSpec
from loiter.batch import Batch
from loiter.scenario import load_scenario
from loiter.shipped import scenarios_dir, resolve_sweep

simulate_mod = importlib.import_module("loiter.simulate")
ROOT = Path(__file__).resolve().parents[1]
#: every shipped kinematic scenario (the 6-DOF ones integrate the airframe in JSBSim, with its own
#: step; their observer and law run in the Controller: tests/test_aircraft.py)
SCENARIOS = sorted(p for p in scenarios_dir().glob("*.toml") if load_scenario(p).vehicle.model == "dubins")
assert len(SCENARIOS) >= 9, SCENARIOS
HALE = loiter.Scenario()


@pytest.fixture
def half_step(monkeypatch):
    """``with half_step(k):`` integrates every run with its step halved ``k`` times (default 1)."""
    from contextlib import contextmanager

    orig = simulate_mod.Prepared.__init__

    @contextmanager
    def switch(k: int = 1):
        def halved_init(self, *args, **kwargs):
            orig(self, *args, **kwargs)
            for _ in range(k):
                self.__dict__.update(self.halved().__dict__)

        monkeypatch.setattr(simulate_mod.Prepared, "__init__", halved_init)
        try:
            yield
        finally:
            monkeypatch.setattr(simulate_mod.Prepared, "__init__", orig)

    return switch


def _levels(dt_used, dt):
    """How many times each run's step was halved by the re-run."""
    return np.rint(np.log2(dt / np.asarray(dt_used))).astype(int)


def _against_half_of_used(run, dt, half_step, fixed=False):
    """``run()`` -> (result, dt_used per run); then, per halving level ``L`` the runs came out with,
    the same call with every step halved ``L + 1`` times: ``[(a, b, runs at that level), ...]`` —
    each run compared with the run at half the step it actually used (so a re-run is checked too).
    ``fixed``: the runs at half the step are flown at that step, without the refinement of
    discontinuous components (the run the refinement compared a run with: its certificate)."""
    a, used = run()
    lev = _levels(used, dt)
    out = []
    for L in np.unique(lev):
        refine = simulate_mod.MAX_REFINEMENTS
        if fixed:
            simulate_mod.MAX_REFINEMENTS = 0
        try:
            with half_step(int(L) + 1):
                b, _ = run()
        finally:
            simulate_mod.MAX_REFINEMENTS = refine
        out.append((a, b, np.flatnonzero(lev == L)))
    return out


def _agree_runs(status_a, status_b, settle_a, settle_b, sample, label=""):
    """Same status per run; settle times both NaN or within one sample."""
    np.testing.assert_array_equal(status_a, status_b, err_msg=label)
    assert not np.any(status_a == engine.STEP_UNSTABLE), label
    np.testing.assert_array_equal(np.isnan(settle_a), np.isnan(settle_b), err_msg=label)
    ok = np.isfinite(settle_a)
    assert np.all(np.abs(settle_a[ok] - settle_b[ok]) <= sample * (1 + 1e-9)), (label, np.abs(settle_a - settle_b).max())


def _agree_or_flagged(status_a, status_b, settle_a, settle_b, sample, label=""):
    """:func:`_agree_runs` for the runs of a discontinuous component: every run either agrees (the
    same status, settle times both NaN or within one recording sample) or is flagged
    ``not_step_converged`` at one of the two steps (the engine's refinement found no three successive
    steps that agree, down to its cap; docs/theory.md §6.1). Returns the flagged runs' mask."""
    flagged = (status_a == engine.NOT_STEP_CONVERGED) | (status_b == engine.NOT_STEP_CONVERGED)
    ok = ~flagged
    _agree_runs(status_a[ok], status_b[ok], settle_a[ok], settle_b[ok], sample, label)
    return flagged


def _agree_datasets(a, b, label):
    """Two simulate() results: status, settle time within one recording sample, the final position
    within the distance flown in one sample (the loiter law of [3] is neutral along the circle, so
    a difference in phase is never corrected), the final distance to the circle within the
    scenario's convergence band (the band that decides the status)."""
    sample = float(a["time"][1] - a["time"][0])
    _agree_runs(a["status"].values, b["status"].values, a["settle_time"].values, b["settle_time"].values, sample,
                label)
    R = float(a.attrs["loiter_radius_m"])
    moved = np.hypot(a["x"].values[:, -1] - b["x"].values[:, -1], a["y"].values[:, -1] - b["y"].values[:, -1])
    assert np.all(moved <= float(a.attrs["airspeed_m_per_s"]) * sample), (label, moved.max())
    dr = np.abs(a["circle_dist"].values[:, -1] - b["circle_dist"].values[:, -1])
    tol = float(a.attrs["tolerance"])
    assert np.all(dr <= tol * R), (label, dr.max() / R)


def _error_never_grows(en, en_half, label):
    """The recorded |e| (runs x samples) never grows by more than RK4's integration error: the
    largest growth between samples is at most twice the largest difference from the same runs at
    half the step (the error of the run at dt, estimated), and below 1e-5 of |e(0)|. (Not round-off:
    e is the estimate minus the truth computed from the world-frame state, and RK4 integrates the
    two in different coordinates, so the contraction of the exact flow holds to O(dt⁴) only —
    measured: growth 2.4e-7 at dt, 1.4e-8 at dt/2 at α = 30.)"""
    growth = (en[:, 1:] - np.minimum.accumulate(en, axis=1)[:, :-1]).max(axis=1)
    err = np.abs(en - en_half).max(axis=1)
    assert np.all(growth <= 2 * err + 1e-12 * en[:, 0]), (label, growth.max(), err.max())
    assert np.all(growth <= 1e-5 * np.maximum(en[:, 0], 1.0)), (label, growth.max())


def _papers_observer_exactly_measured(sc) -> bool:
    """The runs whose error obeys d|e|²/dt = -2α e1² exactly: the paper's observer, the exact
    continuous squared range, a fixed target, no wind."""
    return (sc.observer.kind == "luenberger" and sc.sensor.kind == "squared_range" and sc.sensor.continuous
            and sc.sensor.noise_std == 0 and sc.target.kind == "fixed" and sc.wind.speed == 0
            and sc.wind.gust_std == 0)


# --- simulate: the default and every shipped scenario ----------------------------------------------

@pytest.mark.parametrize("path", [None] + [pytest.param(p, marks=pytest.mark.slow) if p.stem == "manoeuvring-target"
                                          else p for p in SCENARIOS],
                         ids=lambda p: "default" if p is None else p.stem)
def test_simulate_default_and_every_shipped_scenario_is_step_converged(path, half_step):
    # (manoeuvring-target: the constant-jerk filter's kernel, a compile of its own of a minute: slow)
    sc = HALE if path is None else load_scenario(path)

    def run():
        ds = loiter.simulate(sc)
        return ds, ds["dt_used"].values

    for a, b, idx in _against_half_of_used(run, sc.run.dt, half_step):
        a, b = a.isel(run=idx), b.isel(run=idx)
        _agree_datasets(a, b, sc.name)
        assert np.allclose(b["dt_used"].values, a["dt_used"].values / 2, rtol=1e-12)
        if _papers_observer_exactly_measured(sc):
            _error_never_grows(a["err_norm"].values, b["err_norm"].values, sc.name)


# --- basin -----------------------------------------------------------------------------------------

def _basin_agree(spec, half_step):
    """Every chunk of the basin sweep against the runs at half the step each used."""
    dt = HALE.run.dt / HALE.normalisation().time
    for i in range(spec.n_chunks):
        def run():
            c = spec.compute_chunk(i)
            return c, c["dt_used"].values

        for a, b, idx in _against_half_of_used(run, dt, half_step):
            a, b = a.isel(run=idx), b.isel(run=idx)
            _agree_runs(a["status"].values, b["status"].values, a["settle_time"].values, b["settle_time"].values,
                        HALE.run.stride * dt, "basin")


def test_basin_defaults_are_step_converged_on_a_coarse_grid(half_step):
    """`loiter basin` defaults on a 9 x 9 grid of its starts (the full grid: slow)."""
    _basin_agree(BasinSpec(n=9, chunk_size=400), half_step)


@pytest.mark.slow
def test_basin_defaults_are_step_converged_on_the_full_grid(half_step):
    """The README's basin fractions, every run against half the step it used (41 x 41 x 4 runs)."""
    _basin_agree(BasinSpec(), half_step)


def test_the_papers_observer_error_never_grows_along_basin_runs(half_step):
    """The basin's starts at α = 0.1 and 30 (a 5 x 5 grid and the issue's start, 300 R/v), flown by
    simulate() and compared with the runs at half the step each used."""
    R, T = HALE.normalisation().length, HALE.normalisation().time
    g = np.linspace(-10.0, 10.0, 5)
    pos = [[float(x * R), float(y * R)] for y in g for x in g] + [[-9 * R, -7 * R]]
    heads = [0.0] * 25 + [150.0]
    for alpha in (0.1, 30.0):
        sc = HALE.replace(**{"observer.alpha": alpha, "initial.position": pos, "initial.heading": heads,
                             "run.horizon": 300 * T, "run.stride": 5})

        def run():
            ds = loiter.simulate(sc)
            return ds, ds["dt_used"].values

        for a, b, idx in _against_half_of_used(run, sc.run.dt, half_step):
            a, b = a.isel(run=idx), b.isel(run=idx)
            assert not np.any(a["status"].values == engine.STEP_UNSTABLE)
            _agree_datasets(a, b, f"alpha={alpha}")
            _error_never_grows(a["err_norm"].values, b["err_norm"].values, f"alpha={alpha}")


# --- laws, disturbance, montecarlo, compare ----------------------------------------------------------

_STEP_CONVERGED_LAWS = [(lab, law) for lab, law in laws_mod.LAWS if law["law"] != "time_optimal"]
_TIME_OPTIMAL = [(lab, law) for lab, law in laws_mod.LAWS if law["law"] == "time_optimal"]


def _laws_agree(cells, n_starts, horizon, half_step, settle=True, flagged_ok=False):
    """The `loiter laws` cells (its scenarios, starts and convergence test), every run against half
    the step it used: the same status, none ``step_unstable``, and (``settle``) the settle time
    within one recording sample; ``flagged_ok``: or the run is flagged ``not_step_converged``
    (:func:`_agree_or_flagged`)."""
    x, y = laws_mod.starts(n_starts)
    j_dt = engine.MET_FIELDS.index("dt_used")
    for law in cells:
        for _, obs in laws_mod.OBSERVERS:
            for _, sensor in laws_mod.NOISE:
                sc = laws_mod._scenario(law, obs, sensor, horizon, 0)
                dt = sc.run.dt / sc.normalisation().time

                def run():
                    met, status = Batch(sc, x, y).run(early_stop=True, hold=2.0 * math.pi)
                    return (met, status), met[:, j_dt]

                for (ma, sa), (mb, sb), idx in _against_half_of_used(run, dt, half_step, fixed=flagged_ok):
                    label = f"{law} {obs} {sensor}"
                    if flagged_ok:
                        _agree_or_flagged(sa[idx], sb[idx], ma[idx, 0], mb[idx, 0], sc.run.stride * dt, label)
                    elif settle:
                        _agree_runs(sa[idx], sb[idx], ma[idx, 0], mb[idx, 0], sc.run.stride * dt, label)
                    else:
                        same = (sa[idx] == sb[idx]) | (sa[idx] == engine.NOT_STEP_CONVERGED) | (
                            sb[idx] == engine.NOT_STEP_CONVERGED)
                        assert np.all(same), (label, sa[idx], sb[idx])
                        assert not np.any(sa[idx] == engine.STEP_UNSTABLE), label


def test_laws_defaults_are_step_converged_with_few_starts(half_step):
    """`loiter laws` cells of the law of [3] and the fast law: 6 of its starts, its quick horizon."""
    _laws_agree([law for _, law in _STEP_CONVERGED_LAWS], 6, laws_mod.QUICK["horizon"], half_step)


def test_laws_time_optimal_rows_status_is_step_converged(half_step):
    """The time-optimal rows (δ = 0, 0.003, 0.01) from 3 of the table's starts: at dt and at half the
    step each run used, the same status or the flag ``not_step_converged``, and no run
    ``step_unstable``. The law declares itself discontinuous, so every run is refined over the step
    (docs/theory.md §6.1); the boundary layers also state their slope (|x~|/δ across the singular
    arc) and are re-run until RK4 resolves it (measured: the δ = 0.003 rows down to dt/16, δ = 0.01 to
    dt/2–dt/8)."""
    _laws_agree([law for _, law in _TIME_OPTIMAL], 3, laws_mod.QUICK["horizon"], half_step, settle=False)


@pytest.mark.slow
def test_laws_time_optimal_rows_settle_times_are_step_converged(half_step):
    """The time-optimal rows from 6 of the table's starts (144 runs): every run agrees with the run at
    half the step it used (status, settle time within one sample; flown at that step) or is flagged
    ``not_step_converged``. Flown at fixed steps, without the refinement, 49 of the 144 disagree
    between dt and dt/2 (benchmarks/switch_steps.py: the exact law's settle times do not converge as
    the step falls, docs/theory.md §6.1). (The table flown at dt/2, refined, against the table at
    dt: not asserted — the exact law's settle times have no step-converged value, and a run
    accepted at one step can be refined on to a different plateau at the next.)"""
    _laws_agree([law for _, law in _TIME_OPTIMAL], 6, laws_mod.QUICK["horizon"], half_step, flagged_ok=True)


@pytest.mark.slow
def test_laws_defaults_are_step_converged_at_the_quick_size(half_step):
    _laws_agree([law for _, law in _STEP_CONVERGED_LAWS], laws_mod.QUICK["n_starts"], laws_mod.QUICK["horizon"],
                half_step)


def test_disturbance_defaults_are_step_converged(half_step):
    """`loiter disturbance` (its default headings; three of its speeds, both kinds)."""
    for kind in ("target", "wind"):
        a = disturbance_curve(kind=kind, fractions=[0.0, 0.1, 0.3])
        with half_step():
            b = disturbance_curve(kind=kind, fractions=[0.0, 0.1, 0.3])
        np.testing.assert_array_equal(a["status"].values, b["status"].values)
        for v in ("steady_mean", "steady_max"):  # loiter radii; the docs quote them to 1 m = 0.009 R
            np.testing.assert_allclose(a[v].values, b[v].values, rtol=0, atol=1e-3, err_msg=f"{kind} {v}")


def test_montecarlo_spec_in_sweeps_is_step_converged(half_step):
    """sweeps/montecarlo-sensor.toml, its first 24 runs."""
    import tomllib

    path = resolve_sweep("montecarlo-sensor")
    data = tomllib.loads(path.read_text())
    data["scenario_toml"] = (path.parent / data.pop("scenario")).read_text()
    data.update(runs=24, chunk_size=24)
    spec = MonteCarloSpec(**data)
    sc = spec.scenario

    def run():
        c = spec.compute_chunk(0)
        return c, c["dt_used"].values

    for a, b, idx in _against_half_of_used(run, sc.run.dt, half_step):
        a, b = a.isel(run=idx), b.isel(run=idx)
        _agree_runs(a["status"].values, b["status"].values, a["settle_time"].values, b["settle_time"].values,
                    sc.run.stride * sc.run.dt, "montecarlo")


def _compare_quick(half_step):
    from loiter.analysis.compare import run_compare

    a = run_compare(quick=True)
    with half_step():
        b = run_compare(quick=True)
    return a, b


@pytest.mark.slow
def test_compare_quick_status_is_step_converged(half_step):
    """`loiter compare --quick` (2 starts per cell of suites/compare.toml): the same status at dt and
    dt/2 in every run that has a step-converged outcome at both steps, none ``step_unstable`` (before
    the EKF's covariance step, docs/theory.md §7.1: one run, target 0.3, exact time-optimal law, EKF,
    was ``step_unstable`` down to dt/32). A run the refinement flags ``not_step_converged`` at one
    step has no step-converged status to compare (docs/theory.md §6.1; measured: 14 runs flagged at
    dt, 7 at dt/2, 7 of them at one step only)."""
    a, b = _compare_quick(half_step)
    sa, sb = a["status"].values, b["status"].values
    known = (sa != engine.NOT_STEP_CONVERGED) & (sb != engine.NOT_STEP_CONVERGED)
    np.testing.assert_array_equal(sa[known], sb[known])
    assert not np.any(sa == engine.STEP_UNSTABLE) and not np.any(sb == engine.STEP_UNSTABLE)


#: the compare suite's laws and observers that declare themselves discontinuous (the runs the
#: refinement may flag)
_SWITCHING_LAWS = ("sliding_mode", "time_optimal")
_SWITCHING_OBSERVERS = ("differentiator",)


@pytest.mark.slow
def test_compare_quick_is_step_converged(half_step):
    """`loiter compare --quick` (2 starts per cell of suites/compare.toml): at dt and dt/2 every run
    has the same status and its settle time within one recording sample (0.25 s), or is flagged
    ``not_step_converged`` — and only the runs of a discontinuous law or observer are flagged.
    (Flown at fixed steps, without the refinement: 20 settle times differed by more than 0.5 s,
    all of a discontinuous component: the bang-bang sliding mode law 14, the exact time-optimal
    law 4, the super-twisting differentiator under sliding_mode_bl 2; docs/theory.md §6.1. With a
    run accepted after one agreement, 2 runs of the exact time-optimal law behind the moving-target
    observer were accepted at dt, where dt and dt/2 agreed by chance, and at dt/2 went on to another
    plateau: 119.7 s against 128.4 s; the refinement now accepts after two agreements in a row.)
    The same for the capture band (20 %), which the same flights refine on their own."""
    from loiter.analysis.compare_suite import _load, default_suite_path

    a, b = _compare_quick(half_step)
    cells = _load(default_suite_path())[1]
    sample = max(c.sc.run.stride * c.sc.run.dt for c in cells)  # 10 x 0.025 s: one recording sample
    assert sample == pytest.approx(0.25)
    flagged = _agree_or_flagged(a["status"].values.ravel(), b["status"].values.ravel(),
                                a["settle_time"].values.ravel(), b["settle_time"].values.ravel(), sample, "compare")
    switching = (np.isin(a["law"].values, _SWITCHING_LAWS) | np.isin(a["observer"].values, _SWITCHING_OBSERVERS))
    switching = np.repeat(switching, a.sizes["run"])
    assert not np.any(flagged & ~switching)
    for ds in (a, b):  # a smooth law's run is never flagged or refined
        st = ds["status"].values.ravel()
        assert not np.any((st == engine.NOT_STEP_CONVERGED) & ~switching)
    # the capture band (20 %), refined on its own in the same flights: the same
    flagged = _agree_or_flagged(a["capture_status"].values.ravel(), b["capture_status"].values.ravel(),
                                a["capture_time"].values.ravel(), b["capture_time"].values.ravel(), sample,
                                "compare capture")
    assert not np.any(flagged & ~switching)


def test_the_compare_suites_ekf_run_converges_at_every_step(half_step):
    """The compare suite's run that blew up (target at 0.3 v, the exact time-optimal law, the EKF, its
    2 quick starts): with the covariance advanced by the positive-definite step (docs/theory.md
    §7.1) every run is finite and not ``step_unstable`` at dt, dt/2 and dt/4, with the same status
    and settle times within one recording sample (measured: both runs ``not_converged`` at all three
    steps — the law does not hold the 1 % band about this moving target — so the step-converged
    answer is that it does not settle). (Before: ``step_unstable`` down to dt/32, the covariance
    non-finite after 0.5-1.6 R/v.)"""
    from loiter.analysis.compare import _run_cell
    from loiter.analysis.compare_suite import _load, default_suite_path

    suite, cells, _ = _load(default_suite_path())
    entry = {s.name: s for s in suite.scenarios}["target-0.3"]
    cell = next(c for c in cells if (c.scenario, c.law, c.observer) == ("target-0.3", "time_optimal", "ekf"))
    n = suite.modes["quick"].starts
    out = []
    for k in range(3):
        with half_step(k):
            out.append(_run_cell(cell, suite, entry, n))
    sample = cell.sc.run.stride * cell.sc.run.dt
    for r in out:
        assert not np.any(np.isin(r["status"], [engine.NON_FINITE, engine.STEP_UNSTABLE, engine.DIVERGED])), r["status"]
        assert np.all(np.isfinite(r["final_radius_error"]))
    for r in out[1:]:
        _agree_runs(out[0]["status"], r["status"], out[0]["settle_time"], r["settle_time"], sample, "compare ekf")


# --- the energy identity along the default runs ----------------------------------------------------

@pytest.mark.parametrize("name", ["default", "paper-fig2-alpha30", "paper-fig3-alpha0.1"])
def test_energy_identity_along_the_default_runs(name, half_step):
    """|e(T)|² - |e(0)|² = -2α ∫ e1² dt, every step recorded (trapezoid), to 1e-4 of the change;
    and |e| never grows beyond the integration error (first 300 R/v of each run)."""
    sc = HALE if name == "default" else load_scenario(scenarios_dir() / f"{name}.toml")
    T = sc.normalisation().time
    sc = sc.replace(**{"run.stride": 1, "run.horizon": min(sc.run.horizon, 300 * T)})

    def run():
        ds = loiter.simulate(sc)
        return ds, ds["dt_used"].values

    for a, b, idx in _against_half_of_used(run, sc.run.dt, half_step):
        a, b = a.isel(run=idx), b.isel(run=idx)
        e = a["zhat"].values - a["z"].values
        en = np.linalg.norm(e, axis=-1)
        en_half = np.linalg.norm(b["zhat"].values - b["z"].values, axis=-1)  # same recording times
        _error_never_grows(en, en_half, name)
        t = a["time_norm"].values
        lhs = en[:, -1] ** 2 - en[:, 0] ** 2
        rhs = -2.0 * sc.observer.alpha * np.trapezoid(e[..., 0] ** 2, t, axis=-1)
        np.testing.assert_allclose(lhs, rhs, rtol=1e-4)
        assert np.all(lhs < 0)


# --- the paper's observer: how much |e| can grow in the discrete run ---------------------------------

def _growth(en):
    """The largest rise of |e| (runs x samples) above its running minimum, relative to |e(0)|."""
    return ((en[:, 1:] - np.minimum.accumulate(en, axis=1)[:, :-1]).max(axis=1) / en[:, 0]).max()


@pytest.mark.parametrize("name", ["default", "far-start"])
def test_the_papers_observer_error_grows_by_rk4s_truncation_error_only(name, half_step):
    """The recorded e = ẑ - z(x) is the difference of two RK4 solutions (the observer's state and
    the world-frame state the truth is computed from), each within O(dt⁴) of the exact flow, along
    which |e| never grows (paper eq. 8: d|e|²/dt = -2α e1²). So the discrete |e| can rise above its
    running minimum by at most twice the global error of e, O(dt⁴), and not by more: the largest rise
    falls 16-fold per halving of the step, so it is RK4's truncation error, not an instability and
    not round-off. Measured over 300 R/v at α = 30, every step recorded, relative to |e(0)|: the
    default start 2.6e-9, 1.5e-10, 3.1e-12 at dt, dt/2, dt/4 (ratios 17.1, 50); from (-9, -7) R,
    heading 150°, 2.3e-9, 1.3e-10, 2.5e-12 (17.7, 52). (docs/batch-engine.md: the bound.)"""
    R, T = HALE.normalisation().length, HALE.normalisation().time
    sc = HALE if name == "default" else HALE.replace(**{"initial.position": [-9 * R, -7 * R], "initial.heading": 150.0})
    sc = sc.replace(**{"run.stride": 1, "run.horizon": 300 * T})
    rise, used = [], []
    for k in range(4):  # the step each run came out with at dt, dt/2, ... (a flagged run is re-run)
        with half_step(k):
            ds = loiter.simulate(sc)
        if used and ds["dt_used"].values.max() == used[-1]:
            continue  # the run at dt was re-run at dt/2: the same run
        used.append(ds["dt_used"].values.max())
        rise.append(_growth(np.linalg.norm(ds["zhat"].values - ds["z"].values, axis=-1)))
    rise, used = rise[:3], np.array(used[:3])
    np.testing.assert_allclose(used[1:], used[:-1] / 2, rtol=1e-12)
    assert 1e-12 < rise[0] < 1e-5, rise  # well above round-off, and small
    assert 16 / 1.5 < rise[0] / rise[1] < 16 * 1.5, rise  # the leading term is dt⁴ ...
    assert rise[2] < rise[1] / 16 * 1.5, rise  # ... and it keeps falling at least as fast


# --- the measurements behind the refinement (docs/theory.md §6.1; benchmarks/switch_steps.py) -----

def _fixed_steps(fly, levels, monkeypatch):
    """``fly()`` -> (met, status) at dt / 2**k, k = 0..levels, the refinement switched off."""
    monkeypatch.setattr(simulate_mod, "MAX_REFINEMENTS", 0)
    orig = simulate_mod.Prepared.__init__
    out = []
    for k in range(levels + 1):
        def init(self, *a, _k=k, **kw):
            orig(self, *a, **kw)
            for _ in range(_k):
                self.__dict__.update(self.halved().__dict__)

        monkeypatch.setattr(simulate_mod.Prepared, "__init__", init)
        out.append(fly())
    monkeypatch.setattr(simulate_mod.Prepared, "__init__", orig)
    return out


@pytest.mark.slow
def test_switching_settle_times_over_the_step(monkeypatch):
    """What the refinement rests on, at fixed steps dt .. dt/16. The bang-bang sliding-mode law
    (compare suite, far start 1, the paper's observer α = 3) converges at first order: the settle
    time's differences between successive steps are 4.3, 1.2, 0.6, 0.2 samples (halving), so two
    successive steps agree within a sample from dt/4 on. The exact time-optimal law (law table,
    state feedback, start 3 of 6) does not converge: 26, 1.1, 29 and 27 samples."""
    from loiter.analysis.compare import _starts
    from loiter.analysis.compare_suite import _load, default_suite_path

    suite, cells, _ = _load(default_suite_path())
    cell = next(c for c in cells if (c.scenario, c.law, c.observer) == ("far", "sliding_mode", "luenberger"))
    entry = {s.name: s for s in suite.scenarios}["far"]
    x, y, _ = _starts(suite, entry, 2)
    sc = cell.sc
    sample = sc.run.stride * sc.run.dt / sc.normalisation().time
    res = _fixed_steps(lambda: Batch(sc, x[1:], y[1:], run_ids=[1]).run(early_stop=False, tol=suite.tolerance), 4,
                       monkeypatch)
    assert all(r[1][0] == engine.CONVERGED for r in res)
    d = np.abs(np.diff([r[0][0, 0] for r in res])) / sample
    np.testing.assert_allclose(d, [4.3, 1.2, 0.6, 0.2], atol=0.15)
    assert d[0] > 1 and np.all(d[2:] <= 1) and np.all(d[1:] < d[:-1])

    x, y = laws_mod.starts(6)
    law = {"law": "time_optimal", "delta": 0.0}
    sc = laws_mod._scenario(law, {"kind": "state_feedback"}, None, laws_mod.QUICK["horizon"], 0)
    sample = sc.run.stride * sc.run.dt / sc.normalisation().time
    res = _fixed_steps(lambda: Batch(sc, x[3:4], y[3:4], run_ids=[3]).run(early_stop=True, hold=2.0 * math.pi), 4,
                       monkeypatch)
    assert all(r[1][0] == engine.CONVERGED for r in res)
    d = np.abs(np.diff([r[0][0, 0] for r in res])) / sample
    np.testing.assert_allclose(d, [26.1, 1.1, 29.3, 26.7], atol=0.15)
