"""The bad-input corpus: every way to hand the command line something wrong is refused with one
line ``error: ...`` naming the field (exit code 2), never a traceback, and leaves nothing in --out.

Most cases run in-process (click's CliRunner, fast); a few run a real process, and a few check in a
fresh interpreter that help and argument errors do not import the heavy libraries.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from loiter.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "src" / "loiter" / "scenarios"
HEAVY = ("numba", "xarray", "pandas", "matplotlib", "scipy")
COMMANDS = ("animate", "basin", "compare", "disturbance", "laws", "linearize", "montecarlo", "reproduce",
            "simulate", "synthesis")

# -------------------------------------------------------------------------------------------------
# the files the corpus hands over (written into IN, never into --out)
# -------------------------------------------------------------------------------------------------
_TOML = {
    # bad numbers
    "speed_negative.toml": "[vehicle]\nspeed = -3\nbank_limit = 25\n",
    "speed_text.toml": '[vehicle]\nspeed = "fast"\nbank_limit = 25\n',
    "dt_zero.toml": "[run]\ndt = 0\n",
    "alpha_nan.toml": "[observer]\nalpha = nan\n",
    # bad units
    "speed_kg.toml": '[vehicle]\nspeed = "50 kg"\nbank_limit = 25\n',
    "bank_metres.toml": '[vehicle]\nspeed = "50 mph"\nbank_limit = "25 m"\n',
    "horizon_parsec.toml": '[run]\nhorizon = "3 parsec"\n',
    # unknown keys
    "vehicle_colour.toml": "[vehicle]\nspeed = 22\nbank_limit = 25\ncolour = 1\n",
    "top_level_key.toml": "colour = 1\n",
    "unknown_section.toml": "[engine]\nrk = 4\n",
    # unknown kinds
    "target_kind.toml": '[target]\nkind = "teleporting"\n',
    "observer_kind.toml": '[observer]\nkind = "magic"\n',
    "guidance_law.toml": '[guidance]\nlaw = "nope"\n',
    "sensor_kind.toml": '[sensor]\nkind = "sonar"\n',
    # wrong types
    "speed_list.toml": "[vehicle]\nspeed = [1, 2]\nbank_limit = 25\n",
    "position_text.toml": '[initial]\nposition = "here"\n',
    "stride_float.toml": "[run]\nstride = 1.5\n",
    "name_number.toml": "name = 3\n",
    # out-of-range values
    "tolerance_two.toml": "[run]\ntolerance = 2\n",
    "radius_small.toml": '[guidance]\nradius = "10 m"\n',
    "alpha_zero.toml": "[observer]\nalpha = 0\n",
    "horizon_huge.toml": "[run]\nhorizon = 1e12\n",
    # not what they claim
    "not_toml.toml": "this is not [ toml\n",
    "empty_name.toml": 'name = \n',
}

_SPECS = {
    "spec_unknown_key.toml": "runz = 3\n",
    "spec_runs_text.toml": 'runs = "many"\n',
    "spec_runs_zero.toml": "runs = 0\n",
    "spec_dist.toml": '[fields."sensor.noise_std"]\ndist = "cauchy"\n',
    "spec_scenario_number.toml": "scenario = 3\n",
    "spec_scenario_missing.toml": 'scenario = "no-such-scenario.toml"\n',
    "spec_field_fixed.toml": ('runs = 4\nchunk_size = 2\n[fields."vehicle.speed"]\ndist = "uniform"\n'
                              'low = 20.0\nhigh = 30.0\n'),
    "spec_scenario_toml.toml": 'scenario_toml = "name = 1"\n',
}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("inputs")
    for name, text in {**_TOML, **_SPECS}.items():
        (d / name).write_text(text)
    (d / "text.nc").write_text("just some text, not netCDF\n")
    (d / "empty.nc").write_bytes(b"")
    (d / "folder.toml").mkdir()
    import numpy as np
    import xarray as xr

    other = xr.Dataset({"a": ("t", np.arange(50.0))})
    other.to_netcdf(d / "other.nc", engine="netcdf4")  # a netCDF, but not a loiter result
    fake = xr.Dataset({v: (("run", "time"), np.zeros((1, 200))) for v in
                       ("x", "y", "theta", "target_x", "target_y", "xt", "yt", "circle_dist")})
    fake["zhat"] = (("run", "time", "component"), np.zeros((1, 200, 3)))
    fake.attrs.update({"loiter_radius_m": 100.0, "time_scale_s": 5.0})
    fake.to_netcdf(d / "whole.nc", engine="netcdf4")
    data = (d / "whole.nc").read_bytes()
    (d / "truncated.nc").write_bytes(data[: len(data) // 2])
    (d / "flight.gif").write_bytes(b"GIF89a")  # an existing file --out must not replace
    return d


def _readonly(tmp_path: Path) -> Path:
    """A folder this process cannot write into: a chmod'ed one, or (root ignores permission
    bits) /sys, which refuses new files even to root."""
    if os.geteuid() != 0:
        d = tmp_path / "readonly"
        d.mkdir()
        d.chmod(0o555)
        return d
    if not Path("/sys").is_dir():  # pragma: no cover
        pytest.skip("running as root without /sys: no folder to make read-only")
    return Path("/sys")


# (arguments, the words the one line must contain); IN = the inputs folder, OUT = a fresh --out
CASES = [
    # bad numbers
    (["simulate", "--alpha", "abc"], "--alpha"),
    (["simulate", "--alpha", "nan"], "observer.alpha"),
    (["simulate", "--alpha", "-1"], "observer.alpha: Input should be greater than 0"),
    (["simulate", "--horizon", "inf"], "--horizon: must be a finite time > 0"),
    (["simulate", "--horizon", "-5 s"], "--horizon: must be a finite time > 0"),
    (["simulate", "--horizon", "0"], "--horizon"),
    (["basin", "--extent", "-1"], "extent"),
    (["basin", "--tolerance", "2"], "tolerance"),
    (["basin", "-n", "1"], "-n / --grid"),
    (["basin", "--alpha", "-1"], "alphas"),
    (["basin", "--chunk-size", "0"], "--chunk-size"),
    (["linearize", "--alpha", "0"], "alpha"),
    (["disturbance", "--points", "1"], "--points"),
    (["disturbance", "--max-fraction", "1.5"], "--max-fraction"),
    (["synthesis", "--extent", "0.5"], "--extent"),
    (["synthesis", "-n", "10"], "-n / --grid"),
    (["laws", "--seed", "-1"], "--seed"),
    (["animate", "IN/whole.nc", "--fps", "0"], "--fps"),
    (["animate", "IN/whole.nc", "--frames", "3", "--stride", "2"], "--frames / --stride"),
    (["simulate", "IN/speed_negative.toml"], "vehicle.speed: Input should be greater than 0"),
    (["simulate", "IN/speed_text.toml"], "vehicle.speed"),
    (["simulate", "IN/dt_zero.toml"], "run.dt"),
    (["simulate", "IN/alpha_nan.toml"], "observer.alpha"),
    # bad units
    (["simulate", "--horizon", "5 parsec"], "--horizon: cannot read '5 parsec' as a time"),
    (["simulate", "--horizon", "10 m"], "--horizon: cannot read '10 m' as a time"),
    (["basin", "--horizon", "300 R"], "--horizon"),
    (["animate", "IN/whole.nc", "--trail", "3 mph"], "--trail"),
    (["simulate", "IN/speed_kg.toml"], "vehicle.speed: unknown unit 'kg'"),
    (["simulate", "IN/bank_metres.toml"], "vehicle.bank_limit: 'm' is a length, not an angle"),
    (["simulate", "IN/horizon_parsec.toml"], "run.horizon: unknown unit 'parsec'"),
    # unknown keys
    (["simulate", "IN/vehicle_colour.toml"], "vehicle.colour: unknown key"),
    (["simulate", "IN/top_level_key.toml"], "colour: unknown key"),
    (["basin", "IN/unknown_section.toml"], "engine: unknown key"),
    (["montecarlo", "IN/spec_unknown_key.toml"], "runz: unknown key"),
    (["montecarlo", "IN/spec_scenario_toml.toml"], "scenario_toml: unknown key"),
    (["simulate", "--colour", "red"], "--colour"),
    # unknown kinds
    (["simulate", "IN/target_kind.toml"], "target"),
    (["simulate", "IN/observer_kind.toml"], "observer"),
    (["linearize", "IN/guidance_law.toml"], "guidance"),
    (["disturbance", "IN/sensor_kind.toml"], "sensor.kind"),
    (["simulate", "--integrator", "euler"], "--integrator"),
    (["simulate", "--direction", "up"], "--direction"),
    (["disturbance", "--kind", "rain"], "--kind"),
    (["reproduce", "--only", "nope"], "--only"),
    (["montecarlo", "IN/spec_dist.toml"], "fields.sensor.noise_std"),
    (["nope"], "No such command 'nope'"),
    # wrong types
    (["simulate", "IN/speed_list.toml"], "vehicle.speed"),
    (["simulate", "IN/position_text.toml"], "initial.position"),
    (["simulate", "IN/stride_float.toml"], "run.stride"),
    (["simulate", "IN/name_number.toml"], "name"),
    (["montecarlo", "IN/spec_runs_text.toml"], "runs"),
    (["montecarlo", "IN/spec_scenario_number.toml"], "scenario"),
    # out-of-range values
    (["simulate", "IN/tolerance_two.toml"], "run.tolerance"),
    (["simulate", "IN/radius_small.toml"], "guidance.radius"),
    (["simulate", "IN/alpha_zero.toml"], "observer.alpha"),
    (["montecarlo", "IN/spec_runs_zero.toml"], "runs"),
    (["montecarlo", "IN/spec_field_fixed.toml"], "vehicle.speed: cannot vary per run"),
    (["simulate", "--horizon", "1e12"], "run.horizon: recording 1 run(s)"),
    (["simulate", "IN/horizon_huge.toml"], "run.stride >="),
    (["simulate", "--horizon", "1e12 R/v"], "run.horizon"),
    # bad paths
    (["simulate", "IN/no-such-file.toml"], "scenario: no file"),
    (["simulate", "IN/folder.toml"], "SCENARIO"),
    (["basin", "IN/no-such-file.toml"], "scenario: no file"),
    (["montecarlo", "IN/no-such-spec.toml"], "no file"),
    (["montecarlo"], "SPEC_FILE"),
    (["montecarlo", "IN/spec_scenario_missing.toml"], "scenario file"),
    (["compare", "IN/no-such-suite.toml"], "suite"),
    (["reproduce", "--scenarios", "IN/no-such-folder"], "--scenarios"),
    (["animate", "IN/no-such-result.nc"], "RESULT"),
    (["animate"], "RESULT"),
    # files that are not what they claim
    (["simulate", "IN/not_toml.toml"], "not valid TOML"),
    (["simulate", "IN/empty_name.toml"], "not valid TOML"),
    (["simulate", "IN/spec_runs_zero.toml"], "runs: unknown key"),
    (["compare", "IN/speed_negative.toml"], "vehicle"),
    (["montecarlo", "IN/not_toml.toml"], "not valid TOML"),
    (["animate", "IN/text.nc"], "RESULT"),
    (["animate", "IN/empty.nc"], "the file is empty"),
    (["animate", "IN/truncated.nc"], "not a readable netCDF file"),
    (["animate", "IN/other.nc"], "not a result of loiter simulate (missing x"),
    (["animate", "IN/folder.toml"], "RESULT"),
]


def _resolve(args, inputs: Path, out: Path) -> list[str]:
    return [a.replace("IN/", f"{inputs}/").replace("OUT", str(out)) for a in args]


def _check_one_line(res, words: str) -> None:
    text = res.output
    assert res.exit_code == 2, text
    assert "Traceback" not in text, text
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), text
    assert words in lines[0], text


def _has_out(args) -> bool:
    return args[0] != "linearize"


@pytest.mark.parametrize("args, words", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_is_refused_in_one_line_and_leaves_nothing(args, words, inputs, tmp_path):
    out = tmp_path / "out" / "sub"
    argv = _resolve(args, inputs, out)
    if _has_out(args) and argv[0] != "animate":
        argv += ["--out", str(out)]
    elif argv[0] == "animate":
        argv += ["--out", str(out / "flight.gif")]
    res = CliRunner().invoke(main, argv)
    _check_one_line(res, words)
    assert not (tmp_path / "out").exists()  # not even the folder
    assert sorted(p.name for p in inputs.iterdir()) == sorted([*_TOML, *_SPECS, "text.nc", "empty.nc",
                                                               "folder.toml", "other.nc", "whole.nc",
                                                               "truncated.nc", "flight.gif"])


# -------------------------------------------------------------------------------------------------
# unwritable outputs: refused before any work, nothing written
# -------------------------------------------------------------------------------------------------
def _out_cases(tmp_path: Path, inputs: Path):
    ro = _readonly(tmp_path)
    afile = tmp_path / "a-file"
    afile.write_text("x")
    full = tmp_path / "full"
    full.mkdir()
    (full / "notes.txt").write_text("mine")
    long = tmp_path / ("n" * 300)
    return [
        (["simulate", "--out", str(ro)], "cannot write into"),
        (["simulate", "--out", str(ro / "a" / "b")], "cannot write into"),
        (["synthesis", "--out", str(long)], "bytes long; this file system allows at most"),
        (["laws", "--out", str(long / "sub")], "bytes long"),
        (["simulate", "--out", str(afile)], "is a file, not a folder"),
        (["disturbance", "--out", str(afile / "sub")], "which is a file, not a folder"),
        (["simulate", "--out", str(full)], "the folder already holds 1 entry (notes.txt)"),
        (["compare", "--out", str(full)], "pass --force"),
        (["basin", "--out", str(full)], "already holds"),
        (["montecarlo", str(ROOT / "src" / "loiter" / "sweeps" / "montecarlo-sensor.toml"), "--out", str(full)], "already holds"),
        (["reproduce", "--out", str(full)], "already holds"),
        (["linearize", "--out", str(full)], "already holds"),
        (["animate", str(inputs / "whole.nc"), "--out", str(inputs / "flight.gif")], "the file exists; pass --force"),
        (["animate", str(inputs / "whole.nc"), "--out", str(tmp_path / "flight.mp4")], "unknown extension '.mp4'"),
        (["animate", str(inputs / "whole.nc"), "--out", str(tmp_path / "flight")], "unknown extension '(none)'"),
        (["animate", str(inputs / "whole.nc"), "--out", str(full) + "/x.GIFF"], "allowed: .gif"),
        (["animate", str(inputs / "whole.nc"), "--out", str(ro / "f.gif")], "cannot write into"),
    ]


def test_unwritable_out_is_refused_before_any_work(tmp_path, inputs):
    for args, words in _out_cases(tmp_path, inputs):
        before = sorted(p.name for p in tmp_path.rglob("*") if "n" * 300 not in str(p))
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 2, (args, res.output)
        assert "--out" in res.output and words in res.output, (args, res.output)
        assert "Traceback" not in res.output
        assert sorted(p.name for p in tmp_path.rglob("*") if "n" * 300 not in str(p)) == before, args
    assert (tmp_path / "full" / "notes.txt").read_text() == "mine"
    assert (inputs / "flight.gif").read_bytes() == b"GIF89a"


def test_help_says_how_to_write_over_a_folder():
    for cmd in COMMANDS:
        res = CliRunner().invoke(main, [cmd, "--help"])
        assert res.exit_code == 0, cmd
        for opt in ("--out", "--force", "-q, --quiet", "-v, --verbose"):
            assert opt in res.output, (cmd, opt)


def test_a_sweep_reusing_its_own_folder_resumes_and_a_refused_sweep_leaves_nothing(tmp_path):
    out = tmp_path / "mc"
    spec = tmp_path / "spec.toml"
    spec.write_text('runs = 4\nchunk_size = 2\nhorizon_norm = 20.0\nextent = 3.0\n'
                    '[fields."observer.alpha"]\ndist = "choice"\nvalues = [3.0, 30.0]\n')
    res = CliRunner().invoke(main, ["montecarlo", str(spec), "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    first = (out / "result.nc").read_bytes()
    assert "wrote" not in res.output  # --quiet: results only
    res = CliRunner().invoke(main, ["montecarlo", str(spec), "--out", str(out)])  # a resume, no --force
    assert res.exit_code == 0, res.output
    assert f"wrote {out / 'result.nc'}" in res.output
    assert (out / "result.nc").read_bytes() == first
    spec.write_text(spec.read_text().replace("runs = 4", "runs = 6"))
    listing = sorted(p.relative_to(out) for p in out.rglob("*"))
    res = CliRunner().invoke(main, ["montecarlo", str(spec), "--out", str(out)])
    _check_one_line(res, "holds a different sweep")
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == listing


def test_force_writes_into_a_folder_that_holds_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    res = CliRunner().invoke(main, ["linearize", "--alpha", "3", "--out", str(out), "--force", "-v"])
    assert res.exit_code == 0, res.output
    assert f"--out {out}: holds files, written over (--force)" in res.output  # a debug message, shown by -v
    assert (out / "linearize.nc").is_file() and (out / "notes.txt").read_text() == "mine"
    res = CliRunner().invoke(main, ["linearize", "--alpha", "3", "--out", str(out)])
    _check_one_line(res, "already holds 2 entries")
    res = CliRunner().invoke(main, ["-q", "linearize", "--alpha", "3", "--out", str(out / "q")])
    assert res.exit_code == 0 and "wrote" not in res.output and "error rate" in res.output
    res = CliRunner().invoke(main, ["linearize", "--alpha", "3", "--out", str(out / "v")])
    assert f"wrote {out / 'v' / 'linearize.nc'}" in res.output and "--out" not in res.output


# -------------------------------------------------------------------------------------------------
# real processes
# -------------------------------------------------------------------------------------------------
def _loiter(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "loiter", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


@pytest.mark.parametrize("args, words", [
    (["simulate", "--horizon", "1e12", "--out", "OUT"], "needs 4"),  # hundreds of TiB, refused at once
    (["animate", "IN/text.nc", "--out", "OUT/f.gif"], "not a readable netCDF file"),
    (["simulate", "--out", "IN/text.nc"], "is a file, not a folder"),
    (["simulate", "--fps", "3"], "No such option '--fps'"),
    (["basin", "--horizon", "ten minutes", "--out", "OUT"], "--horizon: cannot read 'ten minutes'"),
])
def test_bad_input_from_a_real_process(args, words, inputs, tmp_path):
    out = tmp_path / "out"
    res = _loiter(*_resolve(args, inputs, out))
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], res.stderr
    assert res.stdout == ""
    assert not out.exists()


_PROBE = """
import json, sys
from loiter.cli import main
try:
    main(sys.argv[1:], prog_name="loiter")
except SystemExit as exc:
    code = exc.code
else:
    code = 0
heavy = sorted(m for m in sys.modules if m.split(".")[0] in {heavy!r})
print(json.dumps({{"code": code, "heavy": heavy}}), file=sys.__stdout__)
"""


def _probe(*args):
    res = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=set(HEAVY)), *args], capture_output=True,
                         text=True, timeout=120)
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("args", [
    ["--help"], ["--version"], *[[c, "--help"] for c in COMMANDS],
    ["simulate", "--horizon", "5 parsec"], ["basin", "-n", "1"], ["animate"], ["nope"],
    ["simulate", "--alpha", "x"], ["compare", "--no-such-option"],
], ids=lambda a: " ".join(a))
def test_help_and_argument_errors_do_not_import_the_heavy_libraries(args):
    got = _probe(*args)
    assert got["code"] in (0, 2)
    assert got["heavy"] == [], got


def test_import_loiter_is_cheap_and_its_names_still_work():
    code = ("import sys, loiter; heavy = [m for m in sys.modules if m.split('.')[0] in %r]; "
            "assert heavy == [], heavy; sc = loiter.Scenario(); assert callable(loiter.simulate); "
            "import loiter.simulate; assert callable(loiter.simulate), loiter.simulate; "
            "assert loiter.load_scenario and loiter.CustomLaw and loiter.write_netcdf; print('ok')" % (set(HEAVY),))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.stdout.strip() == "ok", res.stderr
    import loiter

    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        loiter.nope  # noqa: B018


def test_the_memory_check_is_in_the_library():
    """docs/cli.md quotes this refusal; Python users get it from loiter.simulate, before any work."""
    import loiter

    sc = loiter.Scenario().replace(**{"run.horizon": 1e12})
    with pytest.raises(loiter.ConfigError) as info:
        loiter.simulate(sc)
    msg = str(info.value)
    assert msg.startswith("run.horizon: recording 1 run(s) x 2e+12 samples (horizon 1e+12 s, dt 0.05 s, "
                          "a sample every run.stride = 10 steps) needs 494.8 TiB of memory, more than the limit of ")
    assert "(0.5 of the physical memory); record fewer samples (run.stride >= " in msg
    # the suggested stride is enough: with it, the recording fits
    from loiter.simulate import Prepared, check_recording

    stride = int(msg.split("run.stride >= ")[1].split(")")[0])
    check_recording(Prepared(sc.replace(**{"run.stride": stride})), 1)
    with pytest.raises(loiter.ConfigError, match="run.horizon"):
        check_recording(Prepared(sc.replace(**{"run.stride": stride // 2})), 1)


def test_a_batch_too_large_for_memory_is_refused_before_it_is_allocated(monkeypatch):
    import numpy as np

    import loiter
    from loiter import simulate as _  # noqa: F401  (the function; the module is in sys.modules)
    from loiter.batch import Batch

    sim = sys.modules["loiter.simulate"]
    monkeypatch.setattr(sim, "memory_limit", lambda: 10_000)
    with pytest.raises(loiter.ConfigError, match=r"a batch of 1000 runs needs .* chunk_size"):
        Batch(loiter.Scenario(), np.zeros(1000), np.zeros(1000))
    Batch(loiter.Scenario(), np.zeros(2), np.zeros(2))  # 2 runs fit in 10 kB


def test_the_sweep_marker_is_the_sweeps_manifest():
    from loiter.commands._sweep import SWEEP_MANIFEST
    from loiter.sweep import MANIFEST

    assert SWEEP_MANIFEST == MANIFEST
