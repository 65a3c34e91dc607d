"""What a command imports before it needs it (start-up cost: docs/batch-engine.md "Where the time
goes"). No timings: which modules are loaded, in a fresh interpreter."""

from __future__ import annotations

import subprocess
import sys

_PROBE = """
import importlib, sys
for name in {modules!r}:
    importlib.import_module(name)
print(" ".join(sorted({{m.split(".")[0] + "." + m.split(".")[1] if m.count(".") else m
                       for m in sys.modules if m.startswith({heavy!r})}})))
"""


def _loaded(modules, heavy) -> set[str]:
    out = subprocess.run([sys.executable, "-c", _PROBE.format(modules=list(modules), heavy=tuple(heavy))],
                         capture_output=True, text=True, timeout=300, check=True).stdout.split()
    return set(out)


def test_the_engine_and_simulate_import_no_scipy_solver_and_no_plotting():
    """solve_ivp (the reference path) and expm (the EKF's gain check) are imported where they are
    used; matplotlib only by the figures, dask only by sweeps on a cluster."""
    got = _loaded(["loiter.engine", "loiter.simulate", "loiter.batch", "loiter.commands.simulate"],
                  ["scipy.integrate", "scipy.linalg", "matplotlib", "distributed", "dask"])
    assert got == set(), got


def test_the_reference_path_still_finds_solve_ivp():
    from loiter import Scenario, simulate

    ds = simulate(Scenario().replace(**{"run.horizon": "20 s"}), integrator="reference")
    assert "scipy.integrate" in sys.modules and ds.sizes["time"] > 1
