"""Arithmetic on state tuples: the RK4 combinations, and loading/storing a tuple from/to strided
memory (the lanes' workspace, or a plain state array with ``step = 1``).

The engine's state is a tuple (numba keeps it in registers). The helpers below are written out for
15 entries; ``n`` is how many of them the run uses (a compile-time constant in the kernels
compiled for fixed kinds, where the padding then costs nothing).
"""

from __future__ import annotations

import math

from .._jit import jit
from .._vmath import fma

@jit
def axpy(y, a, k, n):
    """``y + a k`` for state tuples, on the first ``n`` entries (the rest of ``y`` is kept: the
    padding after the observer's own states costs nothing when ``n`` is a compile-time constant)."""
    return (_axpy_m(0, y, a, k, n), _axpy_m(1, y, a, k, n), _axpy_m(2, y, a, k, n), _axpy_m(3, y, a, k, n),
            _axpy_m(4, y, a, k, n), _axpy_m(5, y, a, k, n), _axpy_m(6, y, a, k, n), _axpy_m(7, y, a, k, n),
            _axpy_m(8, y, a, k, n), _axpy_m(9, y, a, k, n), _axpy_m(10, y, a, k, n), _axpy_m(11, y, a, k, n),
            _axpy_m(12, y, a, k, n), _axpy_m(13, y, a, k, n), _axpy_m(14, y, a, k, n))


@jit
def _axpy_m(m, y, a, k, n):
    return fma(a, k[m], y[m]) if n > m else y[m]


@jit
def _rk4(m, y, h6, k1, k2, k3, k4, n):
    return fma(h6, fma(2.0, k2[m] + k3[m], k1[m]) + k4[m], y[m]) if n > m else y[m]


@jit
def rk4_sum(y, h6, k1, k2, k3, k4, n):
    """``y + h/6 (k1 + 2 k2 + 2 k3 + k4)`` for state tuples, on the first ``n`` entries."""
    return (_rk4(0, y, h6, k1, k2, k3, k4, n), _rk4(1, y, h6, k1, k2, k3, k4, n),
            _rk4(2, y, h6, k1, k2, k3, k4, n), _rk4(3, y, h6, k1, k2, k3, k4, n),
            _rk4(4, y, h6, k1, k2, k3, k4, n), _rk4(5, y, h6, k1, k2, k3, k4, n),
            _rk4(6, y, h6, k1, k2, k3, k4, n), _rk4(7, y, h6, k1, k2, k3, k4, n),
            _rk4(8, y, h6, k1, k2, k3, k4, n), _rk4(9, y, h6, k1, k2, k3, k4, n),
            _rk4(10, y, h6, k1, k2, k3, k4, n), _rk4(11, y, h6, k1, k2, k3, k4, n),
            _rk4(12, y, h6, k1, k2, k3, k4, n), _rk4(13, y, h6, k1, k2, k3, k4, n),
            _rk4(14, y, h6, k1, k2, k3, k4, n))


@jit
def load(a, off, step, n):
    """The state tuple stored at ``a[off + m * step]``, ``m < n`` (zeros after ``n``)."""
    return (a[off] if n > 0 else 0.0, a[off + step] if n > 1 else 0.0,
            a[off + 2 * step] if n > 2 else 0.0, a[off + 3 * step] if n > 3 else 0.0,
            a[off + 4 * step] if n > 4 else 0.0, a[off + 5 * step] if n > 5 else 0.0,
            a[off + 6 * step] if n > 6 else 0.0, a[off + 7 * step] if n > 7 else 0.0,
            a[off + 8 * step] if n > 8 else 0.0, a[off + 9 * step] if n > 9 else 0.0,
            a[off + 10 * step] if n > 10 else 0.0, a[off + 11 * step] if n > 11 else 0.0,
            a[off + 12 * step] if n > 12 else 0.0, a[off + 13 * step] if n > 13 else 0.0,
            a[off + 14 * step] if n > 14 else 0.0)


@jit
def store(a, off, step, y, n):
    """Store the first ``n`` entries of the state tuple ``y`` at ``a[off + m * step]``."""
    if n > 0:
        a[off + 0 * step] = y[0]
    if n > 1:
        a[off + 1 * step] = y[1]
    if n > 2:
        a[off + 2 * step] = y[2]
    if n > 3:
        a[off + 3 * step] = y[3]
    if n > 4:
        a[off + 4 * step] = y[4]
    if n > 5:
        a[off + 5 * step] = y[5]
    if n > 6:
        a[off + 6 * step] = y[6]
    if n > 7:
        a[off + 7 * step] = y[7]
    if n > 8:
        a[off + 8 * step] = y[8]
    if n > 9:
        a[off + 9 * step] = y[9]
    if n > 10:
        a[off + 10 * step] = y[10]
    if n > 11:
        a[off + 11 * step] = y[11]
    if n > 12:
        a[off + 12 * step] = y[12]
    if n > 13:
        a[off + 13 * step] = y[13]
    if n > 14:
        a[off + 14 * step] = y[14]



@jit
def finite(y, n):
    """Whether the first ``n`` entries of the state tuple are all finite."""
    acc = y[0] + y[1] + y[2] + y[3] + y[4] + y[5]
    acc += y[6] if n > 6 else 0.0
    acc += y[7] if n > 7 else 0.0
    acc += y[8] if n > 8 else 0.0
    acc += y[9] if n > 9 else 0.0
    acc += y[10] if n > 10 else 0.0
    acc += y[11] if n > 11 else 0.0
    acc += y[12] if n > 12 else 0.0
    acc += y[13] if n > 13 else 0.0
    acc += y[14] if n > 14 else 0.0
    return math.isfinite(acc)
