"""The moving-target observer in every tool: the engine's record of the estimated target motion and
its observability measure, the comparison's rows and per-run metrics, the reproduce product's
numbers, and (slow) the figures of docs/moving-target.md at the full suite sizes."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import loiter
from loiter import Scenario
from loiter.analysis.compare import compare_document, format_markdown, run_compare
from loiter.analysis.compare_suite import default_suite_path
from loiter.products.moving_target import (
    SPEEDS,
    error_curves,
    moving_target_flights,
    velocity_numbers,
)

#: the compare suite's vehicle and loiter radius
SUITE_VEHICLE = {"speed": "50 mph", "bank_limit": "25 deg"}
SUITE_OBSERVER = tomllib.loads(default_suite_path().read_text())["observers"]["moving_target"]


def test_the_suite_ships_the_moving_target_rows_on_every_scenario():
    """Nothing removed, new rows only: the observer joins the set of the laws of (x~, y~) (fast and
    time-optimal), and the target-speed and wind cases exist with the range sensor too."""
    suite = tomllib.loads(default_suite_path().read_text())
    assert suite["observer_sets"]["estimate"][-1] == "moving_target"
    assert suite["observers"]["moving_target"]["kind"] == "moving_target"
    names = [s["name"] for s in suite["scenarios"]]
    for name in ("far", "inside", "tight-radius", "range-sensor", "target-0.1", "target-0.2", "target-0.3",
                 "wind-0.2", "target-0.1-sensor", "target-0.2-sensor", "target-0.3-sensor", "wind-0.2-sensor"):
        assert name in names


def _straight_then_loiter():
    """A fixed target 8 R ahead, the drone heading at it, no weave: the fast law on the poor early
    estimate wanders, flies a straight leg into the circle, then the loiter turns. (The leg's length
    depends on the estimate's path: θ = 0.5, the observer's default, gives about 16 s; the suite's
    0.35 only 8 s.)"""
    ob = {**SUITE_OBSERVER, "weave_amplitude": 0.0, "theta": 0.5}
    return Scenario().replace(vehicle=SUITE_VEHICLE, observer=ob, guidance={"law": "fast", "radius": "200 m"},
                              **{"initial.position": [[-1600.0, 0.0]], "initial.heading": [0.0],
                                 "run.horizon": "400 s", "run.dt": "0.025 s", "run.stride": 40})


def _longest_run(mask):
    """``(first, last)`` sample of the longest run of consecutive True."""
    best, start = (0, -1), None
    for k, m in enumerate(np.append(mask, False)):
        if m and start is None:
            start = k
        elif not m and start is not None:
            if k - 1 - start > best[1] - best[0]:
                best = (start, k - 1)
            start = None
    return best


def test_velocity_information_is_recorded_and_collapses_in_straight_flight_and_recovers_in_turns():
    """The engine records the observer's velocity information (λmin of the marginal information on
    the target velocity). On the straight leg before the capture (|turn rate| < 5 % of the loiter
    rate, here about 16 s) the measurement adds nothing in the velocity's direction: the information
    decays, by at least half the forgetting rate θ (``S' = -θ S + ...``); in the loiter's turns it
    recovers to several times the value the straight leg ended on. The final value is the run's metric."""
    sc = _straight_then_loiter()
    theta, T = sc.observer.theta, sc.normalisation().time
    ds = loiter.simulate(sc)
    info, w, t = ds["velocity_information"].values[0], np.abs(ds["w"].values[0]), ds["time"].values
    a, b = _longest_run((w < 0.05) & (t > 100.0))
    assert t[b] - t[a] > 10.0
    assert np.all(np.diff(info[a:b + 1]) < 0)
    assert info[b] / info[a] < math.exp(-0.5 * theta * (t[b] - t[a]) / T)
    loiter_info = info[(t > t[b] + 60.0)]
    assert np.median(loiter_info) > 3.0 * info[b]
    assert ds["final_velocity_information"].values[0] == pytest.approx(info[-1], rel=0.05)
    # the estimated target velocity (a fixed target: 0) is recorded, in m/s
    assert abs(ds["target_vx_est"].values[0, -1]) < 0.05 and abs(ds["target_vy_est"].values[0, -1]) < 0.05


def test_other_observers_record_no_target_motion():
    ds = loiter.simulate(Scenario().replace(**{"run.horizon": 20.0}))
    assert "velocity_information" not in ds
    assert np.isnan(ds["final_velocity_information"].values).all()


_SMALL_SUITE = """
name = "compare"
seed = 20240
tolerance = 0.05
capture_tolerance = 0.20
radius = "200 m"
[modes.full]
starts = 32
[modes.quick]
starts = 2
[base.vehicle]
speed = "50 mph"
bank_limit = "25 deg"
[base.run]
horizon = "1500 s"
dt = "0.025 s"
steady_revolutions = 3
[starts.far]
range = [5.0, 10.0]
[observers]
kalman_like = { kind = "kalman_like" }
differentiator = { kind = "differentiator" }
moving_target = %s
[laws]
sliding_mode = { observers = ["differentiator"] }
fast = { observers = ["kalman_like", "moving_target"] }
%s
"""

_SENSOR = """[scenarios.sections.sensor]
kind = "range"
rate = "10 Hz"
noise_std = 2.0
latency = 1
dropout = 0.05
"""


def _suite(tmp_path, scenarios: str, observer: dict = SUITE_OBSERVER):
    ob = "{ " + ", ".join(f"{k} = {v!r}" if isinstance(v, str) else f"{k} = {v}" for k, v in observer.items()) + " }"
    path = tmp_path / "suite.toml"
    path.write_text(_SMALL_SUITE % (ob.replace("'", '"'), scenarios))
    return path


def test_compare_records_the_velocity_metrics_per_run_and_tabulates_them(tmp_path):
    """Quick mode on the target at 0.3 v (exact range): the moving-target cells converge, their final
    velocity error is small and their information large; the other observers' are NaN, and the
    comparison's document gets the table of the estimated target motion."""
    path = _suite(tmp_path, '[[scenarios]]\nname = "target-0.3"\nstarts = "far"\ntarget_speed = 0.3\n')
    ds = run_compare(path, quick=True)
    obs = list(ds["observer"].values)
    i, j = obs.index("moving_target"), obs.index("kalman_like")
    assert ds["summary_failed"].values[i] == 0.0
    assert np.all(ds["final_velocity_error"].values[i] < 0.05)
    assert np.all(ds["velocity_information"].values[i] > 1.0)
    assert np.isnan(ds["velocity_information"].values[j]).all() and np.isnan(ds["summary_velocity_information"].values[j])
    md = format_markdown(ds)
    assert "The estimated target motion" in md
    blocks = compare_document(ds).blocks
    assert sum(b.kind == "table" for b in blocks) == 2


def test_the_product_numbers_from_the_flights(tmp_path):
    """The product's flights (quick: the first 2 of the suite's starts) converge, and its numbers say
    what the recording says; the error curves pick the cells by name."""
    fl, curves, paths = moving_target_flights(None, tmp_path, quick=True)
    assert curves is None and [p.name for p in paths] == ["moving_target_flights.nc", "moving_target_velocity.png"]
    n = velocity_numbers(fl)
    assert n["runs"] == 2 and n["converged"] == 2
    assert n["velocity_error_after_revolution_max_m_per_s"] < 0.1
    assert n["info_straight_median"] < n["info_turning_median"]


def test_error_curves_pick_the_best_baselines_that_converge():
    import xarray as xr

    cells = [("target-0.3", "smooth", "luenberger_a30", "range-only", 825.0, 1.0),
             ("target-0.3", "tangent", "differentiator", "range-only", 0.5, 0.5),   # fails: not the best
             ("target-0.3", "sliding_mode", "differentiator", "range-only", 1.4, 0.0),
             ("target-0.3", "l1", "truth", "full-state", 0.4, 0.0),
             ("target-0.3", "fast", "moving_target", "range-only", 1e-5, 0.0),
             ("target-0.3-sensor", "fast", "moving_target", "range-only", 0.2, 0.0)]
    ds = xr.Dataset({"summary_steady_mean_error": ("cell", [c[4] for c in cells]),
                     "summary_failed": ("cell", [c[5] for c in cells])},
                    coords={"scenario": ("cell", [c[0] for c in cells]), "law": ("cell", [c[1] for c in cells]),
                            "observer": ("cell", [c[2] for c in cells]), "information": ("cell", [c[3] for c in cells])})
    curves = error_curves(ds)
    assert list(curves) == ["paper: smooth / luenberger_a30", "best range-only: sliding_mode / differentiator",
                            "best full-state: l1 / truth", "fast / moving_target (exact range)",
                            "fast / moving_target (10 Hz, 2 m range sensor)"]
    assert curves["fast / moving_target (10 Hz, 2 m range sensor)"][-1] == 0.2
    assert math.isnan(curves["fast / moving_target (10 Hz, 2 m range sensor)"][0])
    assert len(curves["paper: smooth / luenberger_a30"]) == len(SPEEDS)


# --- the figures of docs/moving-target.md, at the full suite sizes -------------------------------------

@pytest.mark.slow
def test_full_suite_figures_of_the_moving_target_observer(tmp_path):
    """32 starts a cell, the suite's 10 Hz, 2 m range sensor (docs/moving-target.md, "Measured"): every
    run converges, the steady error, the time at the turn limit, the median time to the 5 % band
    against the best range-only baseline on the exact range (sliding mode on the super-twisting
    differentiator, target-0.3), and the final velocity error."""
    sc = "".join(f'[[scenarios]]\nname = "{n}"\nstarts = "far"\n{k} = {v}\n{_SENSOR}\n'
                 for n, k, v in (("target-0.1-sensor", "target_speed", 0.1), ("target-0.2-sensor", "target_speed", 0.2),
                                 ("target-0.3-sensor", "target_speed", 0.3), ("wind-0.2-sensor", "wind_speed", 0.2)))
    sc += '[[scenarios]]\nname = "target-0.3"\nstarts = "far"\ntarget_speed = 0.3\n'
    ds = run_compare(_suite(tmp_path, sc))
    cell = {(str(s), str(law), str(o)): i for i, (s, law, o) in
            enumerate(zip(ds["scenario"].values, ds["law"].values, ds["observer"].values))}
    S = lambda f, key: float(ds[f"summary_{f}"].values[cell[key]])
    # (steady mean error [m], t50, t90 [s], velocity information at the end)
    expected = {"target-0.1-sensor": (0.193, 157.7, 180.3, 26.76), "target-0.2-sensor": (0.194, 160.7, 192.8, 24.52),
                "target-0.3-sensor": (0.196, 157.5, 206.7, 23.99), "wind-0.2-sensor": (0.194, 160.7, 192.8, 24.52)}
    for name, (err, t50, t90, info) in expected.items():
        key = (name, "fast", "moving_target")
        assert S("failed", key) == 0.0, name
        assert S("steady_mean_error", key) == pytest.approx(err, abs=0.005), name
        assert S("saturated_fraction", key) == pytest.approx(0.0097, abs=0.0006), name
        assert S("settle_time_median", key) == pytest.approx(t50, abs=0.5), name
        assert S("settle_time_p90", key) == pytest.approx(t90, abs=0.5), name
        assert S("final_velocity_error", key) == pytest.approx(0.0035, abs=0.0004), name
        assert S("velocity_information", key) == pytest.approx(info, abs=0.005), name
    baseline = S("settle_time_median", ("target-0.3", "sliding_mode", "differentiator"))
    assert baseline == pytest.approx(157.0, abs=0.5)
    assert S("settle_time_median", ("target-0.3", "fast", "moving_target")) == pytest.approx(154.7, abs=0.5)


def _observer_line(d: dict) -> str:
    return "{ " + ", ".join(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v}" for k, v in d.items()) + " }"


@pytest.mark.slow
def test_the_continuous_discrete_form_gates_the_outliers(tmp_path):
    """docs/moving-target.md, "The continuous–discrete form": target-0.3-sensor and the same with 2 %
    of the samples outliers of 50 m, fast, 32 starts, the suite's observer in both forms (the
    continuous–discrete one with a 10 m range gate and without). On the clean sensor the forms are
    alike; the outliers move the continuous form's steady error (and the ungated update's) from
    0.2 m to 0.6 m, and the gate takes them out."""
    outliers = _SENSOR + "outlier_fraction = 0.02\noutlier_std = 50.0\n"
    path = _suite(tmp_path, '[[scenarios]]\nname = "target-0.3-sensor"\nstarts = "far"\ntarget_speed = 0.3\n' + _SENSOR
                  + '[[scenarios]]\nname = "target-0.3-outliers"\nstarts = "far"\ntarget_speed = 0.3\n' + outliers)
    cd = SUITE_OBSERVER | {"form": "continuous_discrete"}
    text = path.read_text().replace("[laws]", f"cd_gate = {_observer_line(cd | {'gate': '10 m'})}\n"
                                              f"cd_nogate = {_observer_line(cd)}\n[laws]")
    text = text.replace('fast = { observers = ["kalman_like", "moving_target"] }',
                        'fast = { observers = ["moving_target", "cd_gate", "cd_nogate"] }')
    path.write_text(text.replace('sliding_mode = { observers = ["differentiator"] }\n', ""))
    ds = run_compare(path)
    cell = {(str(s), str(o)): i for i, (s, o) in enumerate(zip(ds["scenario"].values, ds["observer"].values))}
    # (steady mean error [m], t50, t90 [s], final velocity error [m/s])
    expected = {("target-0.3-sensor", "moving_target"): (0.196, 157.5, 206.7, 0.0038),
                ("target-0.3-sensor", "cd_gate"): (0.188, 158.9, 210.7, 0.0031),
                ("target-0.3-sensor", "cd_nogate"): (0.192, 157.7, 211.0, 0.0031),
                ("target-0.3-outliers", "moving_target"): (0.638, 159.5, 211.1, 0.0109),
                ("target-0.3-outliers", "cd_gate"): (0.195, 159.6, 219.6, 0.0034),
                ("target-0.3-outliers", "cd_nogate"): (0.623, 157.8, 211.2, 0.0116)}
    for key, (err, t50, t90, verr) in expected.items():
        S = lambda f: float(ds[f"summary_{f}"].values[cell[key]])
        assert S("failed") == 0.0, key
        assert S("steady_mean_error") == pytest.approx(err, abs=0.005), key
        assert S("settle_time_median") == pytest.approx(t50, abs=0.5), key
        assert S("settle_time_p90") == pytest.approx(t90, abs=0.5), key
        assert S("final_velocity_error") == pytest.approx(verr, abs=0.0004), key


@pytest.mark.slow
def test_the_constant_jerk_filter_on_targets_that_do_not_turn(tmp_path):
    """docs/moving-target.md, "The circling target": the constant-jerk filter's price where its
    process noise models nothing — a target moving straight at 0.3 v and a fixed target, the suite's
    range sensor, fast, 32 starts, against the suite's constant-velocity observer: every run
    converges, but with 2.5–4.5 times the steady error and some 100–170 s more to the 5 % band."""
    path = _suite(tmp_path, '[[scenarios]]\nname = "target-0.3-sensor"\nstarts = "far"\ntarget_speed = 0.3\n'
                  + _SENSOR + '[[scenarios]]\nname = "range-sensor"\nstarts = "far"\n' + _SENSOR)
    cj = SUITE_OBSERVER | {"target_model": "constant_jerk", "form": "continuous_discrete", "gate": "10 m"}
    text = path.read_text().replace("[laws]", f"moving_target_cj = {_observer_line(cj)}\n[laws]")
    text = text.replace('fast = { observers = ["kalman_like", "moving_target"] }',
                        'fast = { observers = ["moving_target", "moving_target_cj"] }')
    path.write_text(text.replace('sliding_mode = { observers = ["differentiator"] }\n', ""))
    ds = run_compare(path)
    cell = {(str(s), str(o)): i for i, (s, o) in enumerate(zip(ds["scenario"].values, ds["observer"].values))}
    # (steady mean error [m], t50 [s])
    expected = {("target-0.3-sensor", "moving_target"): (0.196, 157.5), ("target-0.3-sensor", "moving_target_cj"): (0.886, 324.2),
                ("range-sensor", "moving_target"): (0.194, 156.7), ("range-sensor", "moving_target_cj"): (0.472, 249.6)}
    for key, (err, t50) in expected.items():
        S = lambda f: float(ds[f"summary_{f}"].values[cell[key]])
        assert S("failed") == 0.0, key
        assert S("steady_mean_error") == pytest.approx(err, abs=0.005), key
        assert S("settle_time_median") == pytest.approx(t50, abs=0.5), key


_CIRCLE = """[[scenarios]]
name = "target-circle-0.2"
description = "Target on a circle of 500 m at 0.2 of the airspeed, the range sensor."
starts = "far"
[scenarios.sections.target]
kind = "circle"
radius = "500 m"
speed = "4.4704 m/s"
""" + _SENSOR


@pytest.mark.slow
def test_circling_target_is_held_within_5_m_by_the_constant_jerk_filter_only(tmp_path):
    """docs/moving-target.md, "The circling target": the target on a circle of 500 m at 0.2 v, 32
    starts, the range sensor. The 7-state (constant-velocity) and the 11-state (constant-acceleration)
    observers with the suite's settings, the latter with and without the acceleration term in the
    command (``a_max = 0``) and in the continuous–discrete form: none holds the 5 % band; the
    acceleration model halves the steady error, the acceleration term takes off a little more and
    leaves about 16.5 m. The constant-jerk lift's Kalman filter (its defaults, a 10 m gate) holds
    the band in every run, at 2.04 m of steady error: the figure asked for, 5 m. They fly θ = 0.5, the observer's default: the suite's longer memory (0.35, chosen
    for a target of constant velocity) makes the circling target's error larger
    (``test_the_circling_target_is_limited_by_the_estimate_not_by_the_guidance``)."""
    observer = SUITE_OBSERVER | {"theta": 0.5}
    path = _suite(tmp_path, _CIRCLE, observer)
    text = path.read_text()

    def line(over):
        d = observer | over
        return "{ " + ", ".join(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v}" for k, v in d.items()) + " }"

    ca_cd = {'target_model': 'constant_acceleration', 'form': 'continuous_discrete', 'gate': '10 m'}
    text = text.replace("[laws]", f"moving_target_ca = {line({'target_model': 'constant_acceleration'})}\n"
                        f"moving_target_ca_noterm = {line({'target_model': 'constant_acceleration', 'a_max': 0.0})}\n"
                        f"moving_target_ca_cd = {line(ca_cd)}\n"
                        f"moving_target_cj = {line(ca_cd | {'target_model': 'constant_jerk'})}\n"
                        "[laws]")
    text = text.replace('fast = { observers = ["kalman_like", "moving_target"] }',
                        'fast = { observers = ["moving_target", "moving_target_ca", "moving_target_ca_noterm", '
                        '"moving_target_ca_cd", "moving_target_cj"] }')
    text = text.replace('sliding_mode = { observers = ["differentiator"] }\n', "")
    path.write_text(text)
    ds = run_compare(path)
    obs = list(ds["observer"].values)
    cv, ca_i, nt = obs.index("moving_target"), obs.index("moving_target_ca"), obs.index("moving_target_ca_noterm")
    err = ds["summary_steady_mean_error"].values
    for i in (ca_i, nt):
        assert ds["summary_failed"].values[i] == 1.0
        assert ds["summary_capture_failed"].values[i] == 0.0
    assert err[ca_i] == pytest.approx(16.55, abs=0.05)
    # the continuous–discrete form (10 m gate) of the same lift: no better, the model is the limit
    cd = obs.index("moving_target_ca_cd")
    assert ds["summary_capture_failed"].values[cd] == 0.0 and ds["summary_failed"].values[cd] == 1.0
    assert err[cd] == pytest.approx(16.91, abs=0.05)
    # the constant-jerk lift's Kalman filter (its defaults, the 10 m gate): every run holds the 5 % band
    cj = obs.index("moving_target_cj")
    assert ds["summary_failed"].values[cj] == 0.0 and ds["summary_diverged"].values[cj] == 0.0
    assert err[cj] == pytest.approx(2.04, abs=0.02)
    assert ds["summary_settle_time_median"].values[cj] == pytest.approx(342.0, abs=1.0)
    assert ds["summary_saturated_fraction"].values[cj] == pytest.approx(0.0053, abs=0.0005)
    assert err[nt] == pytest.approx(18.7, abs=1.0)
    assert err[cv] == pytest.approx(39.1, abs=2.0)
    assert ds["summary_failed"].values[cv] == 1.0 and ds["summary_capture_failed"].values[cv] == 1.0
    assert ds["summary_diverged"].values[cv] == pytest.approx(1 / 32)


@pytest.mark.slow
def test_the_circling_target_is_limited_by_the_estimate_not_by_the_guidance():
    """docs/moving-target.md, "The circling target": one start (the suite's first far start), the
    **exact** range. The range is estimated to a fraction of a metre, the position ``(x~, y~)`` is
    not, and the drone flies the estimate: the steady error is the position estimate's error. The
    acceleration term changes little; a longer memory (smaller θ) makes both errors larger — the
    unmodelled turning of the target's acceleration, not the noise, sets them. A shorter memory
    diverges with the suite's floor (θ = 0.8) and needs a lower one; the best of those tried
    (θ = 1, floor 1e-4) still leaves 10.6 m, and θ = 1.5 (floor 1e-5) is worse again."""
    expected = {(0.5, 0.1): (17.16, 16.75, -0.13), (0.5, 0.0): (18.24, 16.87, -0.22),
                (0.3, 0.1): (29.13, 32.60, -3.21), (0.2, 0.1): (63.57, 64.83, -5.86),
                (1.0, 0.1, 1e-4): (10.59, 8.26, 0.03), (1.5, 0.1, 1e-5): (53.05, 53.85, 0.01)}
    for args, (err, pos, rng) in expected.items():
        got = _circling_flight(*args)
        assert got == pytest.approx((err, pos, rng), abs=0.05), args
    assert _circling_flight(0.8, 0.1)[0] > 1000.0  # the suite's floor 1e-3: the estimate runs away


@pytest.mark.slow
def test_the_design_variants_on_the_hardest_cell(tmp_path):
    """docs/moving-target.md, "Where the time to the band went": target-0.3-sensor, fast, 32 starts,
    the first design against the excitation at the turn limit and the weak prior (t50, t90 of the
    5 % band and t50 of the 20 % band, in s)."""
    variants = {
        "first": ({}, (186, 415, 177)),
        "a1T4": ({"weave_amplitude": 1.0, "weave_period": 4.0}, (168, 256, 149)),
        "a1T4s0": ({"weave_amplitude": 1.0, "weave_period": 4.0, "s0": 0.01}, (162, 243, 140)),
        "a1T4s0b2": ({"weave_amplitude": 1.0, "weave_period": 4.0, "s0": 0.01, "weave_below": 2.0}, (158, 205, 138)),
        "a1T4s0b3": ({"weave_amplitude": 1.0, "weave_period": 4.0, "s0": 0.01, "weave_below": 3.0}, (157, 209, 138)),
        "suite": ({k: v for k, v in SUITE_OBSERVER.items() if k != "kind"}, (158, 207, 139)),
        "trust": ({"weave_amplitude": 1.0, "weave_period": 4.0, "s0": 0.01, "weave_below": 2.0,
                   "velocity_trust": 1.0}, (166, 242, 150)),
    }
    lines = "".join(f'{name} = {{ kind = "moving_target"' + "".join(f", {k} = {v}" for k, v in over.items()) + " }\n"
                    for name, (over, _) in variants.items())
    path = _suite(tmp_path, '[[scenarios]]\nname = "target-0.3-sensor"\nstarts = "far"\ntarget_speed = 0.3\n' + _SENSOR)
    text = path.read_text().replace("[laws]", lines + "[laws]")
    text = text.replace('fast = { observers = ["kalman_like", "moving_target"] }',
                        "fast = { observers = [" + ", ".join(f'"{n}"' for n in variants) + "] }")
    text = text.replace('sliding_mode = { observers = ["differentiator"] }\n', "")
    path.write_text(text)
    ds = run_compare(path)
    obs = list(ds["observer"].values)
    for name, (_, (t50, t90, c50)) in variants.items():
        i = obs.index(name)
        assert ds["summary_failed"].values[i] == 0.0, name
        assert ds["summary_settle_time_median"].values[i] == pytest.approx(t50, abs=1.0), name
        assert ds["summary_settle_time_p90"].values[i] == pytest.approx(t90, abs=1.0), name
        assert ds["summary_capture_time_median"].values[i] == pytest.approx(c50, abs=1.0), name


@pytest.mark.slow
def test_the_velocity_estimate_one_revolution_after_capture_at_full_size(tmp_path):
    """docs/moving-target.md: the product's flights of target-0.3-sensor / fast / moving_target from the
    suite's 32 starts (each as its run of the comparison's cell: the same noise)."""
    fl, _, _ = moving_target_flights(None, tmp_path, quick=False)
    n = velocity_numbers(fl)
    assert n["runs"] == 32 and n["converged"] == 32
    assert n["velocity_error_after_revolution_median_m_per_s"] == pytest.approx(0.027, abs=0.002)
    # the figure asked for: within 0.1 m/s in every run one revolution after its capture
    assert n["velocity_error_after_revolution_max_m_per_s"] == pytest.approx(0.084, abs=0.005)
    assert n["velocity_error_after_revolution_max_m_per_s"] < 0.1
    assert n["velocity_error_final_max_m_per_s"] == pytest.approx(0.0091, abs=0.001)
    assert n["info_after_revolution_of_worst"] == pytest.approx(8.5, abs=0.1)
    assert n["info_after_revolution_median"] == pytest.approx(16.9, abs=0.1)
    assert n["velocity_error_after_two_revolutions_max_m_per_s"] == pytest.approx(0.018, abs=0.002)
    assert n["info_straight_median"] == pytest.approx(3.72, abs=0.05)
    assert n["info_turning_median"] == pytest.approx(24.2, abs=0.2)


@pytest.mark.slow
def test_the_velocity_one_revolution_after_capture_on_other_noise_draws(tmp_path):
    """docs/moving-target.md: the same 32 starts with three other sets of noise draws (runs 32–63,
    64–95, 96–127 of the cell), with the suite's forgetting rate θ = 0.35 and with the observer's
    default 0.5: the worst run's velocity error one revolution after capture [m/s]. θ = 0.35 halves
    it, and on two of the three other draws it sits just above 0.1 m/s: the figure is met on the
    suite's draws without a margin over other draws."""
    text = default_suite_path().read_text()
    assert "theta = 0.35, " in text
    half = tmp_path / "theta-0.5.toml"
    half.write_text(text.replace("theta = 0.35, ", ""))
    expected = {0.35: (0.084, 0.112, 0.101, 0.084), 0.5: (0.172, 0.181, 0.196, 0.228)}
    for theta, path in ((0.35, None), (0.5, half)):
        got = tuple(velocity_numbers(moving_target_flights(path, tmp_path / f"{theta}-{k}", noise_offset=32 * k)[0])
                    ["velocity_error_after_revolution_max_m_per_s"] for k in range(4))
        assert got == pytest.approx(expected[theta], abs=0.002), theta


@pytest.mark.slow
def test_the_velocity_one_revolution_after_capture_in_the_continuous_discrete_form(tmp_path):
    """docs/moving-target.md: the same cell and the same four sets of noise draws as above, the
    suite's observer in the continuous–discrete form (with a 10 m range gate and without): the worst
    run's velocity error one revolution after capture is 0.050–0.074 m/s on every set, against
    0.084–0.112 m/s in the continuous form, and the median run's falls from 0.027 to 0.015–0.021 m/s.
    The settle times are the cell's (each start flown as its run of the comparison's cell): those of
    ``test_the_continuous_discrete_form_gates_the_outliers`` on the cell's own draws."""
    text = default_suite_path().read_text()
    head, _, rest = text.partition("[[scenarios]]")
    cell = [b for b in rest.split("[[scenarios]]") if 'name = "target-0.3-sensor"' in b]
    assert len(cell) == 1 and "theta = 0.35, " in head
    # (worst, median error after a revolution [m/s]) per set of draws, and the cell's t50 [s]
    expected = {'form = "continuous_discrete", gate = "10 m", ':
                ((0.0548, 0.0192), (0.0737, 0.0149), (0.0591, 0.0174), (0.0589, 0.0209), 158.9),
                'form = "continuous_discrete", ': ((0.0552, 0.0176), (0.0497, 0.0180), (0.0572, 0.0162),
                                                   (0.0537, 0.0186), 157.7)}
    for j, (form, want) in enumerate(expected.items()):
        path = tmp_path / f"cd-{j}.toml"
        path.write_text(head.replace("theta = 0.35, ", form + "theta = 0.35, ") + "[[scenarios]]" + cell[0])
        for k in range(4):
            n = velocity_numbers(moving_target_flights(path, tmp_path / f"{j}-{k}", noise_offset=32 * k)[0])
            assert n["converged"] == 32, (form, k)
            got = (n["velocity_error_after_revolution_max_m_per_s"], n["velocity_error_after_revolution_median_m_per_s"])
            assert got == pytest.approx(want[k], abs=0.002), (form, k)
            assert got[0] < 0.1
            if k == 0:
                assert n["settle_time_median_s"] == pytest.approx(want[4], abs=0.5), form


def _circling_flight(theta: float, a_max: float = 0.1, floor: float = 1e-3):
    """The suite's first far start against the circling target (500 m, 0.2 v), the **exact** range,
    the 11-state observer with the suite's settings, forgetting rate ``theta`` and information floor
    ``floor``, the fast law with
    the acceleration term (``a_max = 0``: without it). Returns, over the last 3 revolutions: the mean
    |ρ - R| [m], the rms error of the estimated position ``(x~, y~)`` [m] and the mean error of the
    estimated range ``sqrt(ẑ1) - ρ`` [m]."""
    from loiter.analysis import compare as cmp
    from loiter.analysis.compare_suite import _load

    suite, _, _ = _load(default_suite_path())
    entry = next(s for s in suite.scenarios if s.name == "far")
    xt0, yt0, _ = cmp._starts(suite, entry, 1)
    ob = SUITE_OBSERVER | {"target_model": "constant_acceleration", "theta": theta, "a_max": a_max, "floor": floor}
    sc = Scenario().replace(vehicle=SUITE_VEHICLE, observer=ob, guidance={"law": "fast", "radius": "200 m"},
                            target={"kind": "circle", "radius": "500 m", "speed": "4.4704 m/s"},
                            **{"initial.position": [[xt0[0] * 200.0, yt0[0] * 200.0]], "initial.heading": [0.0],
                               "run.horizon": "1500 s", "run.dt": "0.025 s", "run.stride": 40})
    ds = loiter.simulate(sc)
    t = ds["time"].values
    last = t > t[-1] - 3 * 2 * math.pi * 200.0 / sc.vehicle.speed
    z, zh = ds["z"].values[0, last], ds["zhat"].values[0, last]
    R = 200.0
    pos = np.sqrt(np.mean((zh[:, 1] - z[:, 1]) ** 2 + (zh[:, 2] - z[:, 2]) ** 2)) * R
    rng = np.mean(np.sqrt(np.maximum(zh[:, 0], 0.0)) - np.sqrt(z[:, 0])) * R
    return float(np.mean(np.abs(ds["circle_dist"].values[0, last]))), float(pos), float(rng)


def _documented_t50(scenario: str) -> dict:
    """``{(law, observer): t50 of the 5 % band [s] (inf: not reached)}`` of a scenario's section of
    docs/compare.md's measured table (asserted whole by tests/test_compare.py, slow); a cell none of
    whose runs has a step-converged outcome (t50 n/a) is left out."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "compare.md").read_text()
    i = doc.index(f"\n### {scenario}\n")
    j = doc.find("\n### ", i + 5)
    out = {}
    for line in doc[i:j if j > 0 else None].splitlines():
        if line.startswith("| ") and not line.startswith("| law"):
            c = [x.strip() for x in line.strip("|").split("|")]
            if c[3] != "n/a":  # n/a: no run with a step-converged outcome (docs/theory.md §6.1), no t50
                out[(c[0], c[1])] = math.inf if c[3] == "—" else float(c[3])
    return out


def test_time_to_the_band_against_the_best_range_only_baseline():
    """docs/moving-target.md, "The time to the band": the median time to the 5 % band of
    fast / moving_target against the best range-only baseline of the same cell (the smallest median
    among the laws behind the range-only observers, the moving-target observer left out). With the
    suite's range sensor no range-only baseline holds the 5 % band (its median is "never") in any of
    the target-speed and wind cases; with the exact range the observer is no slower than the best
    baseline (sliding mode on the super-twisting differentiator)."""
    for scenario in ("target-0.1-sensor", "target-0.2-sensor", "target-0.3-sensor", "wind-0.2-sensor"):
        t = _documented_t50(scenario)
        base = [v for (law, ob), v in t.items() if ob not in ("truth (full state)", "moving_target")]
        assert len(base) == 29 and min(base) == math.inf, scenario
        assert t[("fast", "moving_target")] < 170.0, scenario
    expected = {"target-0.1": (156.0, 156.0), "target-0.2": (156.0, 156.0), "target-0.3": (155.0, 157.0),
                "wind-0.2": (156.0, 156.0)}
    for scenario, (mine, best) in expected.items():
        t = _documented_t50(scenario)
        base = {k: v for k, v in t.items() if k[1] not in ("truth (full state)", "moving_target")}
        assert min(base, key=base.get) == ("sliding_mode", "differentiator"), scenario
        assert min(base.values()) == best and t[("fast", "moving_target")] == mine <= best, scenario
    # time_optimal behind the observer: faster with the exact range, slower with the sensor
    assert [_documented_t50(s)[("time_optimal", "moving_target")] for s in
            ("target-0.1", "target-0.2", "target-0.3", "target-0.1-sensor", "target-0.2-sensor", "target-0.3-sensor",
             "wind-0.2-sensor")] == [147.0, 143.0, 151.0, 164.0, 163.0, 175.0, 163.0]
    # a fixed target: the observer's transient against the fixed-target observers' best
    for scenario, (mine, best) in {"far": (156.0, 78.0), "range-sensor": (157.0, 81.0)}.items():
        t = _documented_t50(scenario)
        base = {k: v for k, v in t.items() if k[1] not in ("truth (full state)", "moving_target")}
        assert t[("fast", "moving_target")] == mine and min(base.values()) == best == t[("fast", "ekf")], scenario
