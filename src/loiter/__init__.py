"""loiter: range-only output stabilisation of a fixed-wing drone onto a loiter circle.

Implements the paper "Output Stabilization of Military UAV in the Unobservable Case": the
Dubins/HALE model and its reductions (:mod:`loiter.dynamics`), the paper's observer
(:mod:`loiter.observers`), smooth stabilizing feedback (:mod:`loiter.guidance`), their coupling
simulated by :func:`simulate`.

``import loiter`` is cheap: the public names below are imported on first use (PEP 562), so the
command line starts without numba, xarray or scipy.
"""

import sys
import types
from importlib import import_module

from .errors import ConfigError, LoiterError

#: public name -> the module that defines it
_LAZY = {
    "CustomLaw": "guidance", "SmoothLaw": "guidance",
    "LuenbergerObserver": "observers", "StateFeedback": "observers",
    "open_result": "results", "write_netcdf": "results",
    "Scenario": "scenario", "load_scenario": "scenario", "scenario_from_dict": "scenario",
    "simulate": "simulate",
    "Command": "controller", "Controller": "controller",
}

__all__ = ["Command", "ConfigError", "Controller", "CustomLaw", "LoiterError", "LuenbergerObserver", "Scenario",
           "SmoothLaw", "StateFeedback", "__version__", "load_scenario", "open_result", "scenario_from_dict",
           "simulate", "write_netcdf"]


class _Package(types.ModuleType):
    """``loiter.simulate`` is the function even after the submodule :mod:`loiter.simulate` is
    imported (the import system then sets the package attribute to the submodule)."""

    def __setattr__(self, name, value):
        if name in _LAZY and isinstance(value, types.ModuleType) and value.__name__ == f"{__name__}.{name}":
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str):
    if name == "__version__":  # importlib.metadata alone costs more than the rest of `loiter --help`
        from ._version import version

        value = globals()["__version__"] = version()
        return value
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value  # later look-ups skip this function
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *__all__})
