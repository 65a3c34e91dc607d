"""benchmarks/batch.py: its --json contract, the C reference column and its skip line, the sweep.

Speed itself is not a test's business: tiny problems, only the shape and the invariants."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPT = BENCH / "batch.py"
sys.path.insert(0, str(BENCH))
import c_reference

TINY = ["--steps", "40", "--sizes", "1,20"]


def _run(*args, env=None, check=True):
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=900,
                          check=check, env=env)


@pytest.fixture(scope="module")
def tiny_json():
    return json.loads(_run("--json", *TINY).stdout)


def test_json_keeps_its_contract_and_adds_the_c_reference_cpu_and_vector_width(tiny_json):
    res = tiny_json
    methods = ["engine", "engine_generic", "solve_ivp", "python-control"]
    c_built = res["info"]["c_reference"]["built"]
    assert c_built == (c_reference.find_compiler() is not None)
    for method in methods + (["c_reference"] if c_built else []):
        assert set(res["steps_per_s"][method]) == {"1", "20"}
        assert all(v > 0 for v in res["steps_per_s"][method].values())
    assert set(res["ratio_engine_over"]) == {"engine_generic", "solve_ivp", "python-control"}
    # both kernels are ready before the table, so the policy runs the fixed-kinds kernel at every N
    assert res["kernel"] == {"1": "fixed_kinds", "20": "fixed_kinds"}
    if c_built:
        assert set(res["ratio_engine_over_c"]) == {"1", "20"}
        for n, r in res["ratio_engine_over_c"].items():
            assert r == pytest.approx(res["steps_per_s"]["engine"][n] / res["steps_per_s"]["c_reference"][n])
        assert "-ffp-contract=off" in res["info"]["c_reference"]["flags"]
    info = res["info"]
    assert info["steps"] == 40 and info["cpu_model"] and info["host"]["name"]
    vw = info["vector_width"]["fixed_kinds"]
    # the fixed-kinds kernel of the paper's loop is vectorised on any x86-64 (SSE2 at least) ...
    assert vw["bits"] in (128, 256, 512) and vw["packed_ops"][vw["registers"]] > 0
    # ... at the host's widest vectors (512-bit only where AVX-512 is there)
    feats = info["host"]["vector_features"]
    assert vw["bits"] == (512 if "avx512f" in feats else 256 if "avx" in feats else 128)
    assert info["vector_width"]["generic"]["bits"] is not None


def test_without_a_c_compiler_the_c_column_is_skipped_with_one_line(tmp_path):
    """The compiler hidden: an empty PATH, no CC (sysconfig's CC is looked up on the PATH)."""
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["PATH"] = str(tmp_path)
    out = _run(*TINY, env=env).stdout
    skipped = [line for line in out.splitlines() if "C reference" in line]
    assert len(skipped) == 1 and skipped[0].startswith("C reference: skipped (no C compiler found"), out
    assert " x C " not in out and "solve_ivp" in out  # the other columns are all there


def test_without_a_c_compiler_the_table_has_no_c_column(monkeypatch):
    import batch as bench

    monkeypatch.setattr(c_reference, "find_compiler", lambda: None)
    monkeypatch.setattr(bench, "STEPS", 40)
    res, c_info = bench.run_table([1, 3])
    assert c_info["built"] is False and c_info["skipped"].startswith("no C compiler found")
    assert "c_reference" not in res and set(res["engine"]) == {1, 3}


def test_bad_sizes_are_refused_with_one_line():
    proc = _run("--sizes", "10,-3", check=False)
    assert proc.returncode == 2 and "--sizes: comma-separated whole numbers >= 1" in proc.stderr


@pytest.mark.slow  # two process pools and a Dask cluster (test_sweeps.py covers Dask in the fast suite)
def test_sweep_on_processes_and_dask_is_bitwise_identical(tmp_path):
    res = json.loads(_run("--json", "--sweep", "--sweep-size", "36", "--sweep-chunk", "8", "--steps", "400",
                          "--sweep-out", str(tmp_path)).stdout)["sweep"]
    assert res["runs"] == 36 and res["chunks"] == 5 and res["bitwise_identical"] is True
    for name in ("processes", "dask"):
        r = res[name]
        assert r["wall_s"] > 0 and 0 < r["integrated_steps"] <= 36 * 400
    assert (tmp_path / "processes" / "result.nc").exists() and (tmp_path / "dask" / "result.nc").exists()
