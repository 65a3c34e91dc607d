"""A user's own guidance law, run exactly like the built-in ones.

Theorem 1 holds for *any* smooth stabilizing feedback, so loiter lets you bring yours::

    def my_law(z1, z2, z3):          # the estimate ẑ = (ρ², x~, y~), normalised units
        return ...                   # commanded turn rate, normalised (1 flies the loiter circle)

    simulate(scenario, guidance=CustomLaw(my_law))

Signature and restrictions:

* ``fn(z1, z2, z3) -> float`` on scalars, in normalised units (lengths in loiter radii, airspeed 1,
  turn rate 1 = the loiter circle's). Write it for the **counter-clockwise** loiter (target point
  ``x~ = 0, y~ = -1``); with ``direction="cw"`` loiter applies its mirror ``u = -fn(z1, z2, -z3)``.
* The loiter radius is the scenario's ``guidance.radius`` (default: the minimum turn radius).
* The result is saturated at the vehicle's turn limit, like every law's.
* The function is compiled with ``numba.njit`` so that it runs inside the batch engine at full
  speed: use ``math`` / scalar NumPy operations, no Python objects. A function numba cannot compile
  runs in the interpreter instead (same results, ~1000× slower) with a warning saying why. A law
  that is already a numba dispatcher is used as it is. Kernels with a custom law are compiled per
  law (and target and observer kind) and not cached on disk (about 7 s of compile time). Plain
  arithmetic and selects vectorise across the engine's lanes; a ``math.exp`` or similar library
  call does not (it still runs compiled, one lane at a time).

Checked before anything runs, each refused with one line naming the law
(:class:`CustomLawError`, a :class:`~loiter.errors.ConfigError`): a function that cannot be called
with three arguments, and one whose result is not one real number — evaluated once at the loiter
point ``(1, 0, -1)`` in Python and, when numba compiles it, by the type numba infers. An exception
raised by the law during a run (in some states only, say) does not crash the compiled engine: the
law's turn command becomes NaN there, the run ends ``non_finite``, and :func:`loiter.simulate`
then flies the first such run again in the interpreter to find the exception and raises a
:class:`CustomLawError` naming the law, the exception and the estimate it was raised at.
"""

from __future__ import annotations

import inspect
import math
import numbers
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .._jit import jit
from ..errors import ConfigError
from ..units import Normalisation
from .base import base_params
from .contract import LawKind, register

CUSTOM = 99


@jit
def custom_law(z1, z2, z3):
    """Placeholder bound to the user's function when a custom kernel is built (NaN otherwise)."""
    return math.nan


@jit
def control(p, z1, z2, z3):
    """The custom law's command: ``σ fn(ẑ1, ẑ2, σ ẑ3)`` (its CW mirror for ``σ = -1``), ``fn`` bound in
    place of :func:`custom_law` by :func:`loiter.engine.kernels.custom_kernel`."""
    return p[0] * custom_law(z1, z2, p[0] * z3)


#: the custom law in the engine's dispatch: no scenario section (a :class:`CustomLaw` is passed to
#: ``simulate``), and no ``loop_rate`` of its own (the dispatch differentiates it along the rotation)
register(LawKind(CUSTOM, "custom", "estimate", control, ("z1", "z2", "z3")))


class CustomLawError(ConfigError):
    """A custom law that cannot be flown: wrong signature, a result that is not one number, or an
    exception raised inside the engine. The message names the law."""


#: where the return type is checked: the loiter point of the CCW circle, (rho^2, x~, y~) = (1, 0, -1)
PROBE = (1.0, 0.0, -1.0)


def _describe(value) -> str:
    if isinstance(value, tuple):
        return f"a tuple {value!r}"
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    return f"{type(value).__name__} {value!r}"


def check_signature(fn, label: str) -> None:
    """A :class:`CustomLawError` unless ``fn`` can be called as ``fn(z1, z2, z3)``."""
    py = getattr(fn, "py_func", fn)
    try:
        sig = inspect.signature(py)
    except (TypeError, ValueError):  # a builtin without a signature: found out by the probe call
        return
    try:
        sig.bind(0.0, 0.0, 0.0)
    except TypeError:
        raise CustomLawError(f"guidance.fn: custom law {label!r} must take three arguments fn(z1, z2, z3) "
                             f"(the estimate rho^2, x~, y~); its signature is {py.__name__}{sig}") from None


def check_result(value, label: str, z) -> float:
    """``value`` as a float, or a :class:`CustomLawError` saying what ``fn(*z)`` returned instead."""
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    raise CustomLawError(f"guidance.fn: custom law {label!r} must return one number (the turn rate); at "
                         f"z = {tuple(float(v) for v in z)} it returned {_describe(value)}")


def check_numba_return_type(rtype, label: str) -> None:
    """A :class:`CustomLawError` unless numba's inferred return type is a real scalar."""
    from numba.core import types

    if isinstance(rtype, (types.Float, types.Integer)) and not isinstance(rtype, types.Boolean):
        return
    kind = ("a tuple" if isinstance(rtype, types.BaseTuple) else "an array" if isinstance(rtype, types.Array)
            else "nothing (None)" if isinstance(rtype, (types.NoneType, types.Omitted)) else "a value")
    raise CustomLawError(f"guidance.fn: custom law {label!r} must return one number (the turn rate); "
                         f"compiled by numba it returns {kind} of type {rtype}")


def call_raising(fn, label: str, z1, z2, z3) -> float:
    """``fn(z1, z2, z3)`` in the interpreter; an exception becomes a :class:`CustomLawError` naming
    the law, the exception and the estimate."""
    try:
        value = fn(z1, z2, z3)
    except CustomLawError:
        raise
    except Exception as exc:
        raise CustomLawError(f"guidance.fn: custom law {label!r} raised {type(exc).__name__}: {exc} at "
                             f"z = ({float(z1):.6g}, {float(z2):.6g}, {float(z3):.6g})") from exc
    return check_result(value, label, (z1, z2, z3))


@dataclass(frozen=True)
class CustomLaw:
    """A guidance law given as a plain function ``fn(z1, z2, z3) -> u`` (see the module doc)."""

    fn: Callable[[float, float, float], float]
    direction: str = "ccw"
    name: str = field(default="")
    law = "custom"

    def __post_init__(self):
        if not callable(self.fn):
            raise ConfigError(f"guidance.fn: expected a callable fn(z1, z2, z3) -> u, got {type(self.fn).__name__}")
        if self.direction not in ("ccw", "cw"):
            raise ConfigError(f"guidance.direction: must be 'ccw' or 'cw', got {self.direction!r}")
        check_signature(self.fn, self.label)
        call_raising(self.fn, self.label, *PROBE)  # the result is one number (or the law's error names it)

    def interpreted(self) -> Callable[[float, float, float], float]:
        """The law as a plain Python function whose errors name the law (:func:`call_raising`)."""
        py, label = getattr(self.fn, "py_func", self.fn), self.label

        def law(z1, z2, z3):
            return call_raising(py, label, z1, z2, z3)

        law.__name__ = label
        return law

    @property
    def sign(self) -> float:
        return 1.0 if self.direction == "ccw" else -1.0

    @property
    def label(self) -> str:
        return self.name or getattr(self.fn, "__name__", "custom")

    def pack(self, norm: Normalisation, umax: float) -> tuple:
        return CUSTOM, base_params(self.sign, umax)

    def model_dump(self, **_):
        return {"law": "custom", "name": self.label, "direction": self.direction}
