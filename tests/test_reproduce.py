"""``loiter reproduce`` (manifest, report) and ``loiter animate``, on tiny settings.

One reduced reproduce run (module fixture) flies the paper's three scenarios with their horizons
cut to 150 s, a 3 x 3 basin grid, a two-speed disturbance curve, a 4-frame animation, and stand-in
``laws``/``compare`` modules (so the integration with them is tested without their cost); the
tests read its manifest and report.
"""

from __future__ import annotations

import html
import json
import re
import sys
import types
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner
from PIL import Image

from loiter.document import Block, Document, Table
from loiter.errors import ConfigError
from loiter.reproduce import (
    FLIGHTS,
    PACKAGES,
    STEP_NAMES,
    Settings,
    find_scenarios_dir,
    load_manifest,
    reproduce,
)

TINY = dict(synthesis_n=51, dubins_points=20, hjb_ns=(4, 8), basin_n=3, basin_alphas=(1.0, 30.0),
            basin_horizon=40.0, linearize_alphas=(1.0, 30.0), disturbance_points=2, disturbance_max_fraction=0.1,
            animation_frames=4, animation_fps=5)

LAWS_MD = """Law table, quick mode.

### fixed target

| law | observer | noise | fail |
|:---|:---|---:|---:|
| smooth | luenberger | 0 | 0.125 |
| time_optimal | luenberger | 0 | 0.000 |
"""
LAWS_DOC = Document((
    Block("prose", "Law table, quick mode."), Block("heading", "fixed target"),
    Block("table", table=Table("", ("law", "observer", "noise", "fail"),
                               (("smooth", "luenberger", "0", "0.125"), ("time_optimal", "luenberger", "0", "0.000")),
                               ("left", "left", "right", "right")))))


def _fake_laws():
    mod = types.ModuleType("loiter.analysis.laws")
    calls = []

    def law_table(*, quick=False, seed=0, workers=1):
        calls.append({"quick": quick, "seed": seed, "workers": workers})
        return xr.Dataset({"fail": (("law",), np.array([0.125, 0.0]))}, coords={"law": ["smooth", "time_optimal"]},
                          attrs={"command": "loiter laws --quick", "loiter_version": "0", "runtime_s": 1.5})

    mod.law_table, mod.law_document, mod.SUMMARY, mod.calls = law_table, (lambda ds: LAWS_DOC), ("fail",), calls
    return mod


def _short_scenarios(tmp: Path) -> Path:
    src = find_scenarios_dir()
    out = tmp / "scenarios"
    out.mkdir()
    for _, name, _ in FLIGHTS:
        text = re.sub(r'(?m)^horizon = ".*"$', 'horizon = "150 s"', (src / name).read_text())
        (out / name).write_text(text)
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("reproduce")
    fake = _fake_laws()
    mp = pytest.MonkeyPatch()
    mp.setitem(sys.modules, "loiter.analysis.laws", fake)
    mp.setitem(sys.modules, "loiter.analysis.compare", None)  # "not installed"
    lines = []
    try:
        m = reproduce(tmp / "out", settings=Settings.for_mode(True, **TINY), scenarios_dir=_short_scenarios(tmp),
                      progress=lines.append)
    finally:
        mp.undo()
    return tmp / "out", m, lines, fake


def test_every_step_recorded_with_command_params_time_outputs(run):
    out, m, lines, _ = run
    disk = load_manifest(out)
    assert disk["steps"] == m["steps"]
    assert [s["name"] for s in m["steps"]] == list(STEP_NAMES)
    assert set(m["packages"]) == set(PACKAGES) and m["packages"]["numpy"]
    assert m["mode"] == "quick" and m["wall_time_s"] > 0
    for s in m["steps"]:
        assert {"command", "params", "seeds", "wall_time_s", "outputs", "numbers", "status"} <= set(s), s["name"]
        assert s["command"], s["name"]
        for rel in s["outputs"]:
            assert (out / rel).is_file(), rel
    ok = {s["name"] for s in m["steps"] if s["status"] == "ok"}
    # compare: its module is "not installed" here; moving_target needs the comparison's module;
    # compare_6dof: full reproduce only (JSBSim flights)
    assert ok == set(STEP_NAMES) - {"compare", "moving_target", "compare_6dof"}
    assert m["failed_steps"] == [] and m["skipped_steps"] == ["compare", "moving_target", "compare_6dof"]
    # progress: a start and an end line per step
    assert sum("running" in ln for ln in lines) == len(STEP_NAMES)


def test_manifest_is_strict_json(run):
    out, _, _, _ = run

    def no_constant(name):
        raise AssertionError(f"manifest holds {name}")

    json.loads((out / "manifest.json").read_text(), parse_constant=no_constant)


def test_missing_module_is_skipped_not_faked(run):
    out, m, _, _ = run
    cmp = next(s for s in m["steps"] if s["name"] == "compare")
    assert cmp["status"] == "skipped"
    assert cmp["reason"] == "module not available (loiter.analysis.compare)"
    assert cmp["numbers"] == {} and cmp["outputs"] == []
    page = (out / "report.html").read_text()
    assert "skipped: module not available (loiter.analysis.compare)" in page


def test_law_module_used_as_is(run):
    out, m, _, fake = run
    laws = next(s for s in m["steps"] if s["name"] == "laws")
    assert fake.calls == [{"quick": True, "seed": 0, "workers": 2}]  # loiter laws' default processes
    assert laws["markdown"] == LAWS_MD  # the document's Markdown
    assert laws["tables"]["laws_0"]["caption"] == "fixed target"
    assert laws["tables"]["laws_0"]["rows"][0] == ["smooth", "luenberger", "0", "0.125"]
    # what `loiter laws` writes: the Markdown under a header naming the command, the CSV, the netCDF
    assert (out / "laws" / "laws.md").read_text().endswith("\n\n" + LAWS_MD)
    assert (out / "laws" / "laws.md").read_text().startswith("# loiter law table\n\nCommand: `loiter laws --quick`")
    assert laws["outputs"] == ["laws/laws.md", "laws/laws.csv", "laws/laws.nc"]
    assert laws["command"].startswith("loiter laws --out ") and laws["command"].endswith(" --quick")
    page = (out / "report.html").read_text()
    # the table is HTML from the document's cells, the heading and the prose beside it
    assert "<td>0.125</td>" in page and "<h5>fixed target</h5>" in page and "<p>Law table, quick mode.</p>" in page


def test_key_numbers(run):
    _, m, _, _ = run
    st = {s["name"]: s for s in m["steps"]}
    f2, f4 = st["figure2"]["numbers"], st["figure4"]["numbers"]
    assert f2["alpha"] == 30.0 and f2["horizon_s"] == pytest.approx(150.0)
    assert f2["target_speed_m_per_s"] == 0.0
    assert f4["target_speed_fraction"] == pytest.approx(0.02, rel=1e-2)  # 1 mph against 50 mph
    assert st["figure2"]["command"].startswith("loiter simulate ")
    assert "horizon = \"150 s\"" in st["figure2"]["params"]["scenario_toml"]
    assert st["figure1"]["numbers"]["dubins_max_abs_dT"] < 1e-9
    assert st["hjb"]["numbers"]["observed_order_mean"] > 0.5
    lin = st["linearize"]["numbers"]
    assert lin["min_centre_dim"] == 2 and lin["max_abs_feedback_rate"] < 1e-9  # law of [3]: centre manifold
    b = st["basin"]
    assert b["params"]["runs"] == 2 * 3 * 3 and len(b["numbers"]["basin_fraction"]) == 2
    assert st["animation"]["numbers"]["frames"] == 4
    assert len(st["disturbance"]["numbers"]["target_mean_error_m"]) == 2


def test_step_commands_are_the_cli(run):
    _, m, _, _ = run
    st = {s["name"]: s for s in m["steps"]}
    assert st["basin"]["command"].split()[:2] == ["loiter", "basin"]
    assert "--alpha 1 --alpha 30" in st["basin"]["command"]
    assert st["linearize"]["command"].endswith("--alpha 1 --alpha 30")
    assert st["animation"]["command"].startswith("loiter animate ")
    assert st["disturbance"]["command"].startswith("loiter disturbance --kind both")


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def test_report_is_self_contained(run):
    out, _, _, _ = run
    page = (out / "report.html").read_text()
    p = _Tags()
    p.feed(page)
    imgs = [a for t, a in p.tags if t == "img"]
    assert len(imgs) >= 6
    assert all(a["src"].startswith(("data:image/png;base64,", "data:image/gif;base64,")) for a in imgs)
    for tag, attrs in p.tags:
        for key in ("src", "href"):
            v = attrs.get(key) or ""
            assert not re.match(r"^\s*(https?:)?//", v, re.I), (tag, key, v)
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.I)
    assert "@import" not in page and "url(http" not in page
    n_tables = sum(t == "table" for t, _ in p.tags)
    assert f'data-expected-tables="{n_tables}"' in page
    assert f'data-expected-images="{len(imgs)}"' in page
    assert "Content-Security-Policy" in page
    # the scenario definitions are on the page
    assert 'name = "paper-fig4-moving-target"' in html.unescape(page)


def test_report_numbers_come_from_the_manifest(run):
    from loiter.report import render_report

    out, m, _, _ = run
    m = json.loads(json.dumps(m))
    st = {s["name"]: s for s in m["steps"]}
    st["basin"]["numbers"]["fraction_at_largest_alpha"] = 0.123456
    st["figure4"]["numbers"]["steady_mean_abs_radius_error_m"] = 987.654
    st["hjb"]["numbers"]["observed_order_mean"] = 3.21
    page = render_report(m, out)
    assert "12.3 %" in page
    assert "988 m" in page and "<td>987.7</td>" in page
    assert "observed order 3.21" in page


def test_failed_step_is_recorded_and_others_run(tmp_path, monkeypatch):
    import loiter.products as products

    def boom(ctx, rec):
        rec["command"] = "loiter linearize"
        raise RuntimeError("kaput")

    class Broken(products.LinearisationProduct):
        steps = (products.Step("linearize", "Linearisation", boom),)

    monkeypatch.setattr(products, "PRODUCTS",
                        tuple(Broken if p is products.LinearisationProduct else p for p in products.PRODUCTS))
    m = reproduce(tmp_path, only=["hjb", "linearize"], settings=Settings.for_mode(True, **TINY), progress=False)
    st = {s["name"]: s for s in m["steps"]}
    assert st["linearize"]["status"] == "failed" and st["linearize"]["error"] == "RuntimeError: kaput"
    assert st["hjb"]["status"] == "ok"
    assert m["failed_steps"] == ["linearize"]
    assert "failed: RuntimeError: kaput" in (tmp_path / "report.html").read_text()


def test_compare_module_used_as_is(tmp_path, monkeypatch):
    mod = types.ModuleType("loiter.analysis.compare")
    calls = []

    def run_compare(suite_path=None, *, quick=False, progress=False, scenarios=None, workers=1):
        calls.append((suite_path, quick, scenarios, workers))
        return xr.Dataset({"summary_failed": ("cell", [0.0, 0.5])}, attrs={"seed": 7, "tolerance": 0.05})

    doc = Document((Block("table", table=Table("", ("law", "fail"), (("a", "0.5"),))),))

    def write_outputs(ds, out):
        out.mkdir(parents=True, exist_ok=True)
        (out / "compare.md").write_text(doc.to_markdown())
        return [out / "compare.md"]

    mod.run_compare, mod.compare_document, mod.write_outputs = run_compare, (lambda ds: doc), write_outputs
    mod.DEFAULT_WORKERS = 3  # the step flies the recorded command's process count, the module's default
    monkeypatch.setitem(sys.modules, "loiter.analysis.compare", mod)
    m = reproduce(tmp_path, quick=True, only=["compare"], progress=False)
    (s,) = m["steps"]
    assert s["status"] == "ok" and calls == [(None, True, None, 3)]
    assert s["seeds"] == {"seed": 7} and s["numbers"]["attrs"] == {"seed": 7, "tolerance": 0.05}
    assert s["tables"]["compare_0"]["rows"] == [["a", "0.5"]]
    assert (tmp_path / "compare" / "compare.md").is_file()
    assert "<td>0.5</td>" in (tmp_path / "report.html").read_text()


def test_bad_options_rejected(tmp_path):
    with pytest.raises(ConfigError, match="unknown step"):
        reproduce(tmp_path, only=["figure9"], progress=False)
    with pytest.raises(ConfigError, match="unknown reproduce settings: basin_m"):
        Settings.for_mode(True, basin_m=3)
    with pytest.raises(ConfigError, match="no folder with"):
        find_scenarios_dir(tmp_path)


def test_quick_settings_are_smaller():
    q, f = Settings.for_mode(True), Settings.for_mode(False)
    assert q.basin_n < f.basin_n and q.animation_frames < f.animation_frames
    assert q.laws_kwargs == {"quick": True, "seed": 0} and q.compare_kwargs == {"quick": True}
    assert f.laws_kwargs["quick"] is False


def test_document_markdown_and_captions():
    doc = Document((Block("heading", "T"), Block("table", table=Table("", ("a", "b"), (("1", "x"),), ("", "right"))),
                    Block("prose", "some *text*\nover two lines"), Block("table", table=Table("", ("c",), (("2",), ("3",))))))
    assert doc.to_markdown() == ("### T\n\n| a | b |\n|---|---:|\n| 1 | x |\n\nsome *text*\nover two lines\n\n"
                                 "| c |\n|---|\n| 2 |\n| 3 |")
    t = [x.to_json() for x in doc.captioned_tables()]
    assert [x["caption"] for x in t] == ["T", "over two lines"]
    assert t[0]["columns"] == ["a", "b"] and t[0]["rows"] == [["1", "x"]]
    assert t[1]["rows"] == [["2"], ["3"]]
    assert Document.from_json(doc.to_json()).tables[1] == doc.tables[1]


def test_reproduce_cli(tmp_path):
    from loiter.cli import main

    res = CliRunner().invoke(main, ["reproduce", "--help"])
    assert res.exit_code == 0 and "--quick" in res.output and "--only" in res.output
    res = CliRunner().invoke(main, ["reproduce", "--out", str(tmp_path), "--only", "linearize"])
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert [s["name"] for s in m["steps"]] == ["linearize"] and m["mode"] == "full"
    assert (tmp_path / "report.html").is_file() and (tmp_path / "linearize" / "linearize.nc").is_file()
    res = CliRunner().invoke(main, ["reproduce", "--out", str(tmp_path), "--only", "nope"])
    assert res.exit_code == 2 and "nope" in res.output


# --------------------------------------------------------------------------------------------
# loiter animate
# --------------------------------------------------------------------------------------------
def test_animate_writes_a_gif(run, tmp_path):
    from loiter.figures.animate import animate_flight

    out, _, _, _ = run
    gif = (out / "fig4" / "flight.gif")
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 4
    p = animate_flight(out / "fig4" / "result.nc", tmp_path / "sub" / "a.gif", stride=200, fps=4, dpi=40)
    with Image.open(p) as im:
        assert im.format == "GIF" and im.n_frames > 1 and im.size == (400, 184)
        im.seek(im.n_frames - 1)


def test_animate_cli_and_errors(run, tmp_path):
    from loiter.cli import main
    from loiter.figures.animate import animate_flight, frame_indices

    out, _, _, _ = run
    nc = out / "fig2" / "result.nc"
    res = CliRunner().invoke(main, ["animate", str(nc), "--out", str(tmp_path / "f.gif"), "--frames", "3",
                                    "--dpi", "30"])
    assert res.exit_code == 0, res.output
    with Image.open(tmp_path / "f.gif") as im:
        assert im.n_frames == 3
    res = CliRunner().invoke(main, ["animate", str(nc), "--out", str(tmp_path / "g.gif"), "--run", "3"])
    assert res.exit_code == 2 and "run must be in [0, 0], got 3" in res.output
    res = CliRunner().invoke(main, ["animate", str(nc), "--frames", "3", "--stride", "2"])
    assert res.exit_code == 2 and "either --frames or --stride" in res.output
    with pytest.raises(ConfigError, match="not a result of loiter simulate"):
        animate_flight(out / "basin" / "result.nc", tmp_path / "x.gif")
    with pytest.raises(ConfigError, match="frames must be >= 2"):
        frame_indices(10, frames=1)
    assert frame_indices(10, stride=4).tolist() == [0, 4, 8, 9]
    assert frame_indices(10, frames=4).tolist() == [0, 3, 6, 9]


def test_sizes_are_recorded_and_stated_in_the_report(run):
    out, m, _, _ = run
    assert m["sizes"]["mode"] == "quick" and m["sizes"]["readme_quotes"] == "full"
    st = {s["name"]: s for s in m["steps"]}
    assert st["basin"]["sizes"]["used"].startswith("3 × 3 starts") and not st["basin"]["sizes"]["same_as_full"]
    assert st["laws"]["sizes"]["used"] == "the law table's quick mode"  # the stand-in module has no sizes
    assert "sizes" not in st["figure2"]
    page = (out / "report.html").read_text()
    assert 'class="sizes-banner" data-mode="quick"' in page
    for name in ("figure1", "hjb", "basin", "disturbance", "laws"):
        assert f'data-sizes="{name}" data-full-size="no"' in page, name


def test_reproduce_diff_finds_a_changed_number(run, tmp_path, capsys):
    """tests/reproduce_diff.py (the before/after check of a refactoring): a folder against itself
    has no difference; a changed number in the manifest and on the page is found."""
    import shutil

    from reproduce_diff import main as diff

    from loiter.report import write_report

    out, m, _, _ = run
    assert diff(str(out), str(out)) == 0
    other = tmp_path / "other"
    shutil.copytree(out, other)
    m = json.loads(json.dumps(m))
    next(s for s in m["steps"] if s["name"] == "figure4")["numbers"]["steady_mean_abs_radius_error_m"] = 987.654
    (other / "manifest.json").write_text(json.dumps(m))
    write_report(other, m)
    assert diff(str(out), str(other)) == 1
    text = capsys.readouterr().out
    assert "step figure4: numbers differ" in text and "report numbers differ" in text and "+987.7" in text
