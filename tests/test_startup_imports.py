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


def test_simulating_and_writing_the_result_import_no_dask_array(tmp_path):
    """xarray's dask check is answered without importing dask.array (loiter.results), and the
    file written is the same."""
    code = f"""
import sys
from loiter import Scenario, simulate
from loiter.results import write_netcdf, open_result
ds = simulate(Scenario().replace(**{{"run.horizon": "20 s"}}))
write_netcdf(ds, {str(tmp_path / 'r.nc')!r})
back = open_result({str(tmp_path / 'r.nc')!r})
assert back.identical(ds), "the file does not hold the dataset"
print("dask.array" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.split() == ["False"]


def test_xarray_still_sees_dask_arrays_once_dask_array_is_imported():
    """In a fresh process: loiter.results first (its deferred check in place), dask.array after."""
    code = """
import numpy as np
import loiter.results
import xarray as xr
from xarray.namedarray.pycompat import array_type, _cached_duck_array_modules
from xarray.namedarray.utils import is_duck_dask_array
assert type(_cached_duck_array_modules["dask"]).__name__ == "_LazyDask"
assert not isinstance(np.ones(3), array_type("dask"))
import dask.array as da
lazy = xr.DataArray(da.ones((4, 3), chunks=2), dims=("a", "b"))
assert isinstance(lazy.data, array_type("dask")) and is_duck_dask_array(lazy.data)
assert lazy.chunks == ((2, 2), (2, 1)) and float(lazy.sum().compute()) == 12.0
assert not isinstance(np.ones(3), array_type("dask"))
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.split() == ["ok"]
