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


def test_a_warm_simulate_command_imports_no_dask_distributed_or_scipy_linalg(tmp_path):
    """`loiter simulate` as the command runs it (its figure off): xarray and pandas for the result,
    numba for the kernel, and nothing it does not use — no dask (xarray's dask checks,
    loiter.results), no distributed (the netCDF writer's scheduler question, loiter.results), no
    scipy.linalg (numba's BLAS check, loiter._jit) — and numba's BLAS check still found BLAS."""
    code = f"""
import sys
from loiter.cli import main
try:
    main(["simulate", "--no-figure", "--horizon", "20 s", "--out", {str(tmp_path / 'out')!r}, "-q"])
except SystemExit as exc:
    assert not exc.code, exc.code
import numba.np.arraymath
assert numba.np.arraymath._HAVE_BLAS
print("modules:", " ".join(sorted({{m.split(".")[0] + ("." + m.split(".")[1] if m.count(".") else "") for m in sys.modules
                       if sys.modules[m] is not None and m.startswith(("dask", "distributed", "scipy.linalg",
                                                                       "matplotlib", "xarray", "numba"))}})))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True)
    got = set(out.stdout.splitlines()[-1].split()[1:])  # after the command's summary
    assert out.stdout.splitlines()[-1].startswith("modules:") and {"xarray", "numba"} <= got, got
    assert not {m for m in got if m.startswith(("dask", "distributed", "scipy.linalg", "matplotlib"))}, got
    assert (tmp_path / "out" / "result.nc").is_file()


def test_numba_finds_blas_without_scipy_linalg_and_scipy_linalg_imports_as_usual_afterwards():
    """numba's target set-up ran with scipy.linalg.cython_blas loaded on its own (loiter._jit); the
    module is not left behind, so a later ``import scipy.linalg`` is the usual one (its
    cython_blas the same module, reachable as an attribute), and numba's BLAS calls compile."""
    code = """
import sys
import numpy as np
from loiter import _jit
from loiter.targets import target_state
target_state(0, np.zeros(8), 0.0)  # the first compiled call: numba's target set-up
assert "scipy.linalg" not in sys.modules and "scipy.linalg.cython_blas" not in sys.modules
from numba.core.registry import cpu_target
assert "refresh" not in vars(cpu_target.target_context)  # numba's own method again
import numba.np.arraymath
assert numba.np.arraymath._HAVE_BLAS
import scipy.linalg.cython_blas
import scipy.linalg
assert scipy.linalg.cython_blas is sys.modules["scipy.linalg.cython_blas"] and scipy.linalg.cython_blas.__pyx_capi__
import numba
dot = numba.njit(lambda a, b: a @ b)
a = np.arange(9.0).reshape(3, 3)
assert np.array_equal(dot(a, np.ones(3)), a @ np.ones(3))
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True)
    assert out.stdout.split() == ["ok"]


def test_the_cython_blas_shim_leaves_an_imported_scipy_linalg_alone():
    """scipy.linalg imported first: nothing is loaded on the side, and it stays as it was."""
    code = """
import sys
import scipy.linalg
from loiter import _jit
with _jit._cython_blas_alone():
    import scipy.linalg.cython_blas
assert sys.modules["scipy.linalg.cython_blas"] is scipy.linalg.cython_blas
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.split() == ["ok"]


def test_the_result_file_is_the_same_bytes_with_dask_imported_or_not(tmp_path):
    """write_netcdf without dask imported (xarray's writer then runs as without dask, no
    scheduler asked) writes the bytes xarray writes when dask is imported and consulted; and
    neither dask nor distributed is imported by the write, nor left blocked after it."""
    code = """
import sys
import numpy as np
from loiter import Scenario, simulate
from loiter.results import write_netcdf
ds = simulate(Scenario().replace(**{"run.horizon": "20 s"}))
if sys.argv[2] == "dask":
    import dask.array, distributed  # noqa: F401 -- xarray's writer asks dask's scheduler then
write_netcdf(ds, sys.argv[1])
print("dask" in sys.modules, "distributed" in sys.modules)
import dask
print(dask.__name__)
"""
    outs = {}
    for mode in ("plain", "dask"):
        path = tmp_path / f"{mode}.nc"
        out = subprocess.run([sys.executable, "-c", code, str(path), mode], capture_output=True, text=True,
                             timeout=300, check=True)
        outs[mode] = out.stdout.split()
    assert outs["plain"] == ["False", "False", "dask"] and outs["dask"] == ["True", "True", "dask"]
    assert (tmp_path / "plain.nc").read_bytes() == (tmp_path / "dask.nc").read_bytes()


def test_xarray_s_dask_collection_check_answers_as_dask_does():
    """loiter.results answers xarray's "is this a dask collection?" itself only for objects that
    have no callable __dask_graph__ (no, by dask's definition), in a fresh process; dask's own
    answer for everything else, and the same answer as dask for each of these."""
    code = """
import numpy as np
import loiter.results
import xarray as xr
from xarray.namedarray import utils
assert utils.is_dask_collection._loiter_deferred
import dask.array as da
from dask.base import is_dask_collection as dask_says
class GraphAttr:  # a non-callable __dask_graph__: not a collection
    __dask_graph__ = None
class NoGraph:
    def __dask_graph__(self):
        return None
lazy = da.ones((4, 3), chunks=2)
cases = [np.ones(3), 1.0, "x", None, xr.Variable("a", np.ones(2)), xr.DataArray(np.ones(2)), GraphAttr(),
         NoGraph(), lazy, xr.DataArray(lazy), xr.Variable(("a", "b"), lazy), da.Array, type(lazy)]
got = [utils.is_dask_collection(c) for c in cases]
assert got == [dask_says(c) for c in cases], got
assert got[8:11] == [True, True, True] and not any(got[:8]) and not any(got[11:]), got
assert utils.is_duck_dask_array(lazy) and not utils.is_duck_dask_array(np.ones(3))
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.split() == ["ok"]
