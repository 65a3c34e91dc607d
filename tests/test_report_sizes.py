"""The report says which sizes produced its numbers: at the top, and next to each sized result,
with how they relate to the README's numbers (the README quotes the full run)."""

from __future__ import annotations

import re

from loiter.report import render_report
from loiter.reproduce import STEP_NAMES, Settings, sizes_summary, step_sizes

SIZED = ("figure1", "hjb", "animation", "basin", "linearize", "disturbance", "laws", "compare", "moving_target")


def test_quick_and_full_sizes():
    quick, full = Settings.for_mode(True), Settings.for_mode(False)
    assert set(SIZED) < set(STEP_NAMES)
    for name in SIZED:
        q, f = step_sizes(name, quick), step_sizes(name, full)
        assert f["same_as_full"] and f["used"] == f["full"] == q["full"], name
    for name in ("figure2", "figure3", "figure4"):
        assert step_sizes(name, quick) is None  # the paper's flights: same in both modes
    b = step_sizes("basin", quick)
    assert not b["same_as_full"]
    assert b["used"].startswith(f"{quick.basin_n} × {quick.basin_n} starts")
    assert b["full"].startswith(f"{full.basin_n} × {full.basin_n} starts")
    assert "α = 0.1, 1, 3, 30," in b["used"]
    assert step_sizes("compare", quick)["used"] == "the suite's quick mode, 2 starts per cell"
    assert step_sizes("compare", full)["used"] == "the suite's full mode, 32 starts per cell"
    assert step_sizes("laws", quick)["used"] == "quick mode, 16 starts per law, horizon 200 R/v"
    assert step_sizes("laws", full)["used"] == "full mode, 64 starts per law, horizon 600 R/v"
    assert step_sizes("linearize", quick)["same_as_full"]
    assert sizes_summary(full) == {"mode": "full", "readme_quotes": "full", "steps_not_at_full_size": []}
    assert sizes_summary(quick)["steps_not_at_full_size"] == [n for n in SIZED if n != "linearize"]


def _manifest(quick: bool) -> dict:
    s = Settings.for_mode(quick)
    steps = []
    for name in ("basin", "linearize"):
        rec = {"name": name, "title": name, "status": "ok", "command": "x", "params": {}, "seeds": {},
               "outputs": [], "numbers": {}, "tables": {}, "wall_time_s": 1.0}
        if step_sizes(name, s):
            rec["sizes"] = step_sizes(name, s)
        steps.append(rec)
    steps[0]["params"] = {"n": s.basin_n, "extent": s.basin_extent, "tolerance": 0.15, "horizon_norm": 300.0}
    steps[0]["numbers"] = {"alphas": [0.1, 30.0], "basin_fraction": [0.74, 1.0], "fraction_at_smallest_alpha": 0.74,
                           "fraction_at_largest_alpha": 1.0, "monotone_in_alpha": True,
                           "median_settle_time_norm": [50.0, 20.0], "min_fraction": 0.74, "max_fraction": 1.0,
                           "chunks_reused": 0, "n_chunks": 1}
    steps[1]["params"] = {"alphas": [0.1, 30.0]}
    steps[1]["numbers"] = {"min_centre_dim": 2, "centre_dim": [2, 2], "error_rate": [0.02, 0.067],
                           "max_abs_feedback_rate": 0.0, "feedback_rate": [0.0, 0.0], "guidance": "smooth",
                           "smooth": True}
    return {"mode": "quick" if quick else "full", "steps": steps, "sizes": sizes_summary(s)}


def test_quick_report_says_its_numbers_are_not_the_readmes():
    page = render_report(_manifest(True), ".")
    banner = re.search(r'<p class="sizes-banner" data-mode="quick">(.*?)</p>', page).group(1)
    assert banner.startswith("Quick run: the results of <code>basin</code> come from smaller sizes than the full run")
    assert "which is the run the README quotes, so their numbers differ from the README's" in banner
    assert page.index("sizes-banner") < page.index('class="claims"')  # at the top, before the summary
    note = re.search(r'<p class="note sizes" data-sizes="basin" data-full-size="no">(.*?)</p>', page).group(1)
    assert note == ("Sizes: 11 × 11 starts in [−10, 10]², α = 0.1, 1, 3, 30, horizon 300 R/v — smaller than the "
                    "full run's (41 × 41 starts in [−10, 10]², α = 0.1, 0.3, 1, 3, 10, 30, horizon 300 R/v), which "
                    "the README quotes: these numbers differ from the README's.")
    # next to the result: inside the basin section, before its numbers
    sec = page[page.index('<section id="basin">'):]
    assert sec.index('data-sizes="basin"') < sec.index("The converging fraction is")
    assert "(11 × 11 starts" in page[page.index('class="claims"'):].split("</ul>")[0]  # the summary's basin claim
    assert 'data-sizes="linearize" data-full-size="yes"' in page


def test_full_report_says_its_numbers_are_the_readmes():
    page = render_report(_manifest(False), ".")
    assert re.search(r'<p class="sizes-banner" data-mode="full">Every sized result on this page comes from the full '
                     r"sizes: the run the README quotes", page)
    assert 'data-sizes="basin" data-full-size="yes"' in page
    assert "differ from the README" not in page and "size-tag" not in page
