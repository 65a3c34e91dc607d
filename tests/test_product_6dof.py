"""The 6-DOF comparison as a product of `loiter reproduce`: its typed result, its report section
rendered from that result, and the quick reproduce that skips it in one line."""

from __future__ import annotations

import json

import pytest

from loiter.products import PRODUCTS, SixDofProduct, StepSkipped
from loiter.products._base import Context, clean
from loiter.products.aircraft import SixDofNumbers
from loiter.report import render_report
from loiter.reproduce import STEP_NAMES, Settings, reproduce, step_sizes

CELLS = [("wind-turbulence", "fast", "luenberger"), ("wind-turbulence", "fast", "moving_target"),
         ("calm", "fast", "moving_target")]


def _numbers() -> SixDofNumbers:
    n = len(CELLS)
    return SixDofNumbers(
        aircraft="J3Cub", mode="full", starts_per_cell=4, tolerance=0.05, capture_tolerance=0.2, loiter_radius_m=300.0,
        scenario=[c[0] for c in CELLS], law=[c[1] for c in CELLS], observer=[c[2] for c in CELLS],
        dubins_failed=[1.0, 0.0, 0.0], dubins_error_m=[105.0, 0.2, 0.21], aircraft_failed=[1.0, 0.75, 0.0],
        aircraft_capture_failed=[1.0, 0.0, 0.0], aircraft_error_m=[109.0, 18.5, 1.86],
        aircraft_worst_m=[240.0, 92.0, 2.4], error_ratio=[1.03, 92.5, float("inf")],
        bank_error_deg=[2.1, 1.2, 0.0], altitude_error_m=[4.8] * (n - 1) + [0.01])


def test_the_step_is_listed_once_after_the_dubins_comparison():
    assert PRODUCTS[-1] is SixDofProduct and "compare_6dof" in STEP_NAMES
    assert STEP_NAMES.index("compare_6dof") > STEP_NAMES.index("compare")
    # one size in both modes: the step runs in the full reproduce only
    z = step_sizes("compare_6dof", Settings.for_mode(True))
    assert z["same_as_full"] and z["used"] == "the 6-DOF suite's full mode, 4 starts per cell on each model"


def test_the_quick_reproduce_skips_it_in_one_line_without_flying(tmp_path):
    m = reproduce(tmp_path / "out", quick=True, only=["compare_6dof"], progress=lambda _: None)
    rec = m["steps"][0]
    assert rec["status"] == "skipped" and rec["outputs"] == [] and rec["numbers"] == {}
    assert rec["reason"].startswith("full reproduce only") and "\n" not in rec["reason"]
    assert rec["command"].startswith("loiter compare --vehicle jsbsim")
    page = (tmp_path / "out" / "report.html").read_text()
    assert f"Step <code>compare_6dof</code> skipped: {rec['reason']}." in page
    with pytest.raises(StepSkipped):
        SixDofProduct.steps[0].run(Context(tmp_path, str(tmp_path), Settings.for_mode(True), tmp_path), {})


def test_the_typed_result_round_trips_through_the_manifest():
    n = _numbers()
    stored = json.loads(json.dumps(clean(n), allow_nan=False))
    assert stored["error_ratio"][2] is None  # a non-finite number is None in the manifest
    back = SixDofProduct.load({"name": "compare_6dof", "numbers": stored})
    assert isinstance(back, SixDofNumbers) and back.law == n.law and back.aircraft_error_m == n.aircraft_error_m
    assert back.cell("calm", "fast", "moving_target") == 2 and back.cell("calm", "smooth", "ekf") is None
    rows = back.rows()
    assert len(rows) == 3 and len(rows[0]) == len(SixDofNumbers.COLUMNS)
    assert rows[1][:3] == ["wind-turbulence", "fast", "moving_target"] and rows[1][7] == 18.5
    with pytest.raises(ValueError, match="SixDofNumbers: numbers do not match"):
        SixDofProduct.load({"name": "compare_6dof", "numbers": {**stored, "extra": 1}})


def test_the_report_shows_the_table_figure_and_claim_from_the_typed_result(tmp_path):
    (tmp_path / "compare-6dof").mkdir()
    png = tmp_path / "compare-6dof" / "compare-6dof.png"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(1, 1))
    fig.savefig(png)
    plt.close(fig)
    rec = {"name": "compare_6dof", "title": "6-DOF", "status": "ok", "command": "loiter compare --vehicle jsbsim",
           "params": {}, "seeds": {}, "outputs": ["compare-6dof/compare-6dof.png"], "numbers": clean(_numbers()),
           "tables": {}, "wall_time_s": 1.0}
    html = render_report({"steps": [rec]}, tmp_path)
    section = html[html.index('<section id="compare_6dof">'):]
    section = section[:section.index("</section>")]
    assert 'data-file="compare-6dof/compare-6dof.png"' in section
    for cell in ("moving_target", "18.5", "92.5", "n/a", "J3Cub"):
        assert cell in section, cell
    assert section.count("<tr") == 1 + len(CELLS)  # the header and one row per cell
    assert "the fast law behind the moving-target observer holds 18.5 m (0.2 m on the Dubins model)" in html
