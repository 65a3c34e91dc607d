"""Arithmetic on state tuples: the RK4 combinations, and loading/storing a tuple from/to strided
memory (the lanes' workspace, or a plain state array with ``step = 1``).

The engine's state is a tuple (numba keeps it in registers) as long as the run needs: its length,
the *state width*, is part of the tuple's type. Each helper is a plain Python function (what runs
with ``NUMBA_DISABLE_JIT``) and, for the compiler, an ``overload`` whose body is generated once per
width and written out entry by entry — what a hand-unrolled helper would be, for any width. ``n``
is how many entries the run uses (a compile-time constant in the kernels compiled for fixed kinds,
where the padding then costs nothing); a new width is compiled the first time a kernel needs it.
"""

from __future__ import annotations

import functools
import math

from numba.core import types as nbtypes
from numba.extending import overload

from .._vmath import fma

#: the options of the generated bodies: those of ``loiter._jit.jit`` for hot functions
_JIT_OPTIONS = {"_nrt": False, "forceinline": True, "error_model": "numpy"}


#: entries per tuple display in generated code: CPython builds a longer display through a list
#: (``LIST_TO_TUPLE``), which numba does not compile, so longer tuples are concatenated displays
CHUNK = 16


def tuple_display(entries) -> str:
    """Source of the tuple of ``entries`` (expressions), as displays of at most :data:`CHUNK`
    entries joined by ``+`` (what numba compiles for any length)."""
    entries = list(entries)
    if not entries:
        return "()"
    return " + ".join("(" + " ".join(f"{e}," for e in entries[i:i + CHUNK]) + ")"
                      for i in range(0, len(entries), CHUNK))


@functools.lru_cache(maxsize=None)
def _generated(name: str, width: int):
    """The body of helper ``name`` written out for ``width`` entries (compiled by numba)."""
    w = range(width)
    if name == "axpy":
        body = "    return " + tuple_display(f"fma(a, k[{m}], y[{m}]) if n > {m} else y[{m}]" for m in w)
        head = "def axpy(y, a, k, n):"
    elif name == "rk4_sum":
        body = "    return " + tuple_display(f"fma(h6, fma(2.0, k2[{m}] + k3[{m}], k1[{m}]) + k4[{m}], y[{m}]) "
                                                 f"if n > {m} else y[{m}]" for m in w)
        head = "def rk4_sum(y, h6, k1, k2, k3, k4, n):"
    elif name == "load":
        body = "    return " + tuple_display(f"a[off + {m} * step] if n > {m} else 0.0" for m in w)
        head = "def load(a, off, step, n, zeros):"
    elif name == "store":
        body = "\n".join(f"    if n > {m}:\n        a[off + {m} * step] = y[{m}]" for m in w) or "    pass"
        head = "def store(a, off, step, y, n):"
    elif name == "finite":
        first = min(width, 6)  # the vehicle's entries, always there: one sum, then the observer's
        lines = ["    acc = " + (" + ".join(f"y[{m}]" for m in range(first)) or "0.0")]
        lines += [f"    acc += y[{m}] if n > {m} else 0.0" for m in range(first, width)]
        body = "\n".join(lines + ["    return math.isfinite(acc)"])
        head = "def finite(y, n):"
    else:  # pragma: no cover - a programming error
        raise KeyError(name)
    ns = {"fma": fma, "math": math}
    exec(compile(f"{head}\n{body}\n", f"<loiter.engine.tuples.{name}[{width}]>", "exec"), ns)
    return ns[name]


def _width(t) -> int:
    if not isinstance(t, nbtypes.BaseTuple):
        raise TypeError(f"a state tuple was expected, got {t}")
    return len(t)


def axpy(y, a, k, n):
    """``y + a k`` for state tuples, on the first ``n`` entries (the rest of ``y`` is kept)."""
    return tuple(fma(a, k[m], y[m]) if n > m else y[m] for m in range(len(y)))


def rk4_sum(y, h6, k1, k2, k3, k4, n):
    """``y + h/6 (k1 + 2 k2 + 2 k3 + k4)`` for state tuples, on the first ``n`` entries."""
    return tuple(fma(h6, fma(2.0, k2[m] + k3[m], k1[m]) + k4[m], y[m]) if n > m else y[m] for m in range(len(y)))


def load(a, off, step, n, zeros):
    """The state tuple stored at ``a[off + m * step]``, ``m < n``, as long as ``zeros`` (zeros after
    ``n``). ``zeros``: a tuple of zeros whose length is the state width."""
    return tuple(a[off + m * step] if n > m else 0.0 for m in range(len(zeros)))


def store(a, off, step, y, n):
    """Store the first ``n`` entries of the state tuple ``y`` at ``a[off + m * step]``."""
    for m in range(min(n, len(y))):
        a[off + m * step] = y[m]


def finite(y, n):
    """Whether the first ``n`` entries of the state tuple are all finite (one sum, as compiled)."""
    acc = y[0]
    for m in range(1, len(y)):
        acc += y[m] if (m < 6 or n > m) else 0.0
    return math.isfinite(acc)


@overload(axpy, jit_options=_JIT_OPTIONS)
def _axpy(y, a, k, n):
    return _generated("axpy", _width(y))


@overload(rk4_sum, jit_options=_JIT_OPTIONS)
def _rk4_sum(y, h6, k1, k2, k3, k4, n):
    return _generated("rk4_sum", _width(y))


@overload(load, jit_options=_JIT_OPTIONS)
def _load(a, off, step, n, zeros):
    return _generated("load", _width(zeros))


@overload(store, jit_options=_JIT_OPTIONS)
def _store(a, off, step, y, n):
    return _generated("store", _width(y))


@overload(finite, jit_options=_JIT_OPTIONS)
def _finite(y, n):
    return _generated("finite", _width(y))
