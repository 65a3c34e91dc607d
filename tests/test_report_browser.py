"""The report in a real headless Chromium (Debian's /usr/bin/chromium; skipped when it is missing).

The page is a small report rendered by :func:`loiter.report.write_report` from a synthetic manifest
covering every section (figures are small PNGs and a 3-frame GIF made here). Two independent
drivers: the DevTools protocol over ``--remote-debugging-pipe`` (:func:`_chromium.inspect_in_chromium`, a
test helper:
JavaScript evaluation, console and network events, screenshot) and plain command-line flags
(``--dump-dom``, ``--screenshot``, ``--enable-logging=stderr``).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest
from _chromium import CHROMIUM_FLAGS, find_chromium, inspect_in_chromium
from PIL import Image

from loiter.document import Block, Document, Table
from loiter.report import write_report

CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="Chromium not found: install Debian's package with `apt-get update && apt-get install -y chromium` "
           "(/usr/bin/chromium), or point LOITER_CHROMIUM at a Chromium binary")

LAWS_DOC = Document((Block("prose", "Quick law table."), Block("heading", "fixed"),
                     Block("table", table=Table("", ("law", "fail"), (("smooth", "0.25"), ("time_optimal", "0.00")),
                                                ("left", "right")))))


def _png(path: Path, colour, size=(240, 160)) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    im = Image.new("RGB", size, colour)
    for x in range(0, size[0], 7):  # some structure, so that a screenshot is not flat
        for y in range(size[1]):
            im.putpixel((x, y), (0, 0, 0))
    im.save(path)
    return path.name


def _gif(path: Path) -> None:
    frames = [Image.new("RGB", (120, 60), c) for c in ((255, 0, 0), (0, 255, 0), (0, 0, 255))]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=200, loop=0)


def _step(name, outputs=(), numbers=None, tables=None, **kw):
    return {"name": name, "title": f"step {name}", "status": "ok", "command": f"loiter {name} --out x",
            "params": kw.pop("params", {}), "seeds": {}, "outputs": list(outputs), "numbers": numbers or {},
            "tables": tables or {}, "wall_time_s": 0.5, **kw}


def _flight(i, alpha, speed):
    return {"status": "not_converged", "alpha": alpha, "loiter_radius_m": 109.25, "airspeed_m_per_s": 22.35,
            "time_scale_s": 4.89, "horizon_s": 1000.0, "tolerance": 0.01, "coarse_tolerance": 0.1,
            "settle_time_s": None, "settle_time_10pct_s": 900.0 + i, "final_radius_error_m": 10.0 + i,
            "steady_mean_abs_radius_error_m": 7.0 + 10 * i, "steady_max_abs_radius_error_m": 11.0 + 10 * i,
            "steady_revolutions": 3.0, "final_err_norm": 1e-5, "max_abs_u": 1.0, "observer_error_threshold": 0.01,
            "observer_error_below_threshold_after_s": 500.0 * (i + 1), "target_speed_m_per_s": speed,
            "target_speed_fraction": speed / 22.35}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("browser")
    _png(out / "fig1" / "synthesis.png", (200, 220, 255))
    for k in (2, 3, 4):
        _png(out / f"fig{k}" / "flight.png", (255, 240, 200))
    _gif(out / "fig4" / "flight.gif")
    _png(out / "basin" / "basin.png", (220, 255, 220))
    _png(out / "disturbance" / "disturbance.png", (255, 220, 220))
    steps = [
        _step("figure1", ["fig1/synthesis.png"], {"dubins_max_abs_dT": 3e-13, "dubins_points": 20,
                                                         "dubins_check_time_s": 0.01},
              params={"check_box": [-8.0, 8.0]}),
        _step("hjb", [], {"scheme_order": 1, "observed_order_mean": 1.05, "observed_order_max": 0.6, "finest_n": 8,
                          "finest_mean_error": 0.05, "finest_max_error": 0.5, "coarsest_mean_error": 0.1},
              tables={"hjb": {"caption": "hjb", "columns": ["n", "nodes", "sweeps", "t", "mean", "max", "om", "ox"],
                              "rows": [[4, "25x51", 10, 0.01, 0.1, 0.8, None, None],
                                       [8, "49x101", 20, 0.02, 0.05, 0.5, 1.0, 0.68]]}}),
    ]
    for i, (k, alpha, speed) in enumerate(((2, 30.0, 0.0), (3, 0.1, 0.0), (4, 30.0, 0.447))):
        steps.append(_step(f"figure{k}", [f"fig{k}/result.nc", f"fig{k}/flight.png"], _flight(i, alpha, speed),
                           params={"scenario_name": f"paper-fig{k}", "scenario_file": f"paper-fig{k}.toml",
                                   "scenario_toml": f'name = "paper-fig{k}"\n[observer]\nalpha = {alpha}\n'}))
    steps += [
        _step("animation", ["fig4/flight.gif"], {"frames": 3, "width_px": 120, "height_px": 60, "bytes": 300}),
        _step("basin", ["basin/basin.png"],
              {"alphas": [1.0, 30.0], "basin_fraction": [0.5, 1.0], "median_settle_time_norm": [100.0, 80.0],
               "fraction_at_smallest_alpha": 0.5, "fraction_at_largest_alpha": 1.0, "monotone_in_alpha": True,
               "min_fraction": 0.5, "max_fraction": 1.0, "chunks_reused": 0, "n_chunks": 1},
              tables={"basin": {"caption": "basin", "columns": ["alpha", "f", "t"],
                                "rows": [[1.0, 0.5, 100.0], [30.0, 1.0, 80.0]]}},
              params={"n": 3, "extent": 10.0, "tolerance": 0.15, "horizon_norm": 40.0}),
        _step("linearize", [], {"centre_dim": [2, 2], "min_centre_dim": 2, "error_rate": [0.2, 0.07],
                                "max_abs_feedback_rate": 0.0, "feedback_rate": [0.0, 0.0], "guidance": "smooth",
                                "smooth": True},
              tables={"linearize": {"caption": "lin", "columns": ["a", "e", "f", "c", "ev"],
                                    "rows": [[1.0, 0.2, 0.0, 2, "-0.4+2.1j"], [30.0, 0.07, 0.0, 2, "-29.9+0j"]]}},
              params={"alphas": [1.0, 30.0]}),
        _step("disturbance", ["disturbance/disturbance.png"],
              {"fractions": [0.0, 0.1], "target_mean_error_m": [7.0, 80.0], "wind_mean_error_m": [7.0, 85.0],
               "loiter_radius_m": 109.25, "target_max_error_m": [11.0, 90.0], "wind_max_error_m": [11.0, 120.0],
               "airspeed_m_per_s": 22.35},
              tables={"disturbance": {"caption": "d", "columns": ["k", "f", "s", "m", "x"],
                                      "rows": [["target", 0.0, 0.0, 7.0, 11.0], ["wind", 0.1, 2.2, 85.0, 120.0]]}},
              params={"headings_deg": [0.0, 90.0, 180.0, 270.0]}),
        _step("laws", ["laws/laws.md"], {}, document=LAWS_DOC.to_json()),
        {"name": "compare", "title": "compare", "status": "skipped", "reason": "module not available (x)",
         "command": "python -c x", "params": {}, "seeds": {}, "outputs": [], "numbers": {}, "tables": {},
         "wall_time_s": 0.0},
    ]
    manifest = {"command": "loiter reproduce --quick", "mode": "quick", "wall_time_s": 12.5, "cpu_count": 2,
                "loiter_version": "0.1.0", "python": "3.11", "platform": "linux", "created_utc": "now",
                "paper": "Output Stabilization of Military UAV in the Unobservable Case",
                "packages": {"numpy": "2.0", "dask": None}, "steps": steps}
    return write_report(out, manifest)


def _n_expected(page: str, what: str) -> int:
    return int(re.search(rf'data-expected-{what}="(\d+)"', page).group(1))


def test_every_image_renders_every_table_present_no_console_error(report, tmp_path):
    shot = tmp_path / "report.png"
    r = inspect_in_chromium(report, screenshot=shot, window=(1400, 3000))
    page = report.read_text()
    assert r["report_check"] == "ok", r
    assert r["images"] == r["expected_images"] == _n_expected(page, "images") == 7
    assert r["images_rendered"] == r["images"]
    assert all(i["data_uri"] and i["naturalWidth"] > 0 and i["naturalHeight"] > 0 for i in r["image_details"])
    assert {i["file"] for i in r["image_details"]} >= {"fig1/synthesis.png", "fig4/flight.gif", "basin/basin.png"}
    assert len(r["tables"]) == r["expected_tables"] == _n_expected(page, "tables")
    assert {"hjb.hjb", "flights", "basin.basin", "linearize.linearize", "disturbance.disturbance", "steps",
            "packages"} <= set(r["tables"])
    assert any(t.startswith("laws.") for t in r["tables"])
    assert r["console_errors"] == []
    assert r["requests"] == [] and r["external_refs"] == []
    with Image.open(shot) as im:
        assert im.format == "PNG" and im.size == (1400, 3000)
        assert len(im.convert("RGB").getcolors(1 << 20) or []) > 20  # not a blank page


def test_plain_command_line_dump_dom_and_screenshot(report, tmp_path):
    """The same page through chromium's own flags: the page's script marks <html> once loaded."""
    profile = tempfile.mkdtemp(prefix="loiter-chromium-test-")
    try:
        base = [CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0"]
        url = report.resolve().as_uri()
        dump = subprocess.run([*base, "--dump-dom", url], capture_output=True, text=True, timeout=90)
        assert dump.returncode == 0, dump.stderr[-2000:]
        root = re.search(r"<html[^>]*>", dump.stdout).group(0)
        assert 'data-report-check="ok"' in root, root
        n = _n_expected(dump.stdout, "images")
        assert f'data-images-rendered="{n}"' in root
        assert f'data-tables-found="{_n_expected(dump.stdout, "tables")}"' in root
        assert ":CONSOLE" not in dump.stderr, [ln for ln in dump.stderr.splitlines() if ":CONSOLE" in ln]
        png = tmp_path / "cli.png"
        shot = subprocess.run([*base, f"--screenshot={png}", "--window-size=1400,3000", url],
                              capture_output=True, text=True, timeout=90)
        assert shot.returncode == 0, shot.stderr[-2000:]
        with Image.open(png) as im:
            assert im.size == (1400, 3000)
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def test_the_check_catches_a_broken_image_and_a_console_error(report, tmp_path):
    page = report.read_text()
    page = re.sub(r'src="data:image/png;base64,[^"]+"', 'src="data:image/png;base64,AAAA"', page, count=1)
    page = page.replace("</body>", '<script>console.error("boom")</script></body>')
    bad = tmp_path / "bad.html"
    bad.write_text(page)
    r = inspect_in_chromium(bad)
    assert r["report_check"].startswith("error: 1 image(s) not rendered"), r["report_check"]
    assert r["images_rendered"] == r["images"] - 1
    assert any("boom" in e for e in r["console_errors"]), r["console_errors"]
