"""Elementary functions the compiler can vectorise across lanes.

Numba calls ``math.exp`` from the C library one value at a time; LLVM cannot vectorise a loop that
contains such a call unless a vector maths library (SVML) is linked into llvmlite, which the pip
wheels are not. The batch engine integrates many runs side by side in lanes, so a law that takes
an exponential in its right-hand side needs one written in plain arithmetic: :func:`exp` below is
branch-free (selects only) and inlined, so a loop over lanes containing it compiles to SIMD code.

Accuracy: within 2 ulp of the correctly rounded value on the whole double range (tested against
``math.exp`` on dense grids), ``exp(±inf) = inf, 0``, NaN propagates, gradual underflow below
``exp(-708)``.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic, overload

from ._jit import jit

_INV_LN2 = 1.4426950408889634  # 1/ln 2
_LN2_HI = 6.93147180369123816490e-01  # ln 2 split in two (Cody–Waite): hi has 32 significant bits
_LN2_LO = 1.90821492927058770002e-10
_ROUND = 6755399441055744.0  # 1.5 * 2**52: x + _ROUND - _ROUND rounds x to the nearest integer
_INV_FACT = tuple(1.0 / f for f in (1, 1, 2, 6, 24, 120, 720, 5040, 40320, 362880, 3628800, 39916800,
                                     479001600, 6227020800))


@intrinsic
def _bits_to_float(typingctx, bits):
    """Reinterpret an int64 as the float64 with the same bits (``bitcast``)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


def _pow2(k):
    """``2**k`` for an integer-valued float ``k`` in the normal range ``[-1022, 1023]``."""
    return math.ldexp(1.0, int(k))


@overload(_pow2, inline="always")
def _pow2_compiled(k):
    def impl(k):  # the exponent field set directly: arithmetic the compiler can vectorise
        return _bits_to_float((np.int64(k) + 1023) << 52)

    return impl


@intrinsic
def _fma_llvm(typingctx, a, b, c):
    """LLVM's ``fma`` intrinsic: one ``vfmadd`` where the CPU has FMA, vectorisable."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


def fma(a, b, c):
    """``a * b + c`` with a single rounding (IEEE fused multiply-add).

    Compiled code calls the hardware instruction; interpreted (``NUMBA_DISABLE_JIT``) it is
    computed exactly in rationals, so both give the same bits. The engine calls it explicitly rather
    than letting LLVM contract ``a * b + c`` (fast-math ``contract``): what LLVM contracts depends on
    how a kernel was inlined and vectorised, and the kernels must agree bit for bit.
    """
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        return a * b + c
    exact = Fraction(a) * Fraction(b) + Fraction(c)
    if exact == 0:
        return a * b + c  # the sign of zero, as the hardware gives it
    try:
        return float(exact)
    except OverflowError:
        return math.inf if exact > 0 else -math.inf


@overload(fma, inline="always")
def _fma_compiled(a, b, c):
    def impl(a, b, c):
        return _fma_llvm(float(a), float(b), float(c))

    return impl


@jit(inline="always")
def exp(x):
    """``e**x`` in branch-free arithmetic (see the module docstring)."""
    xc = min(max(x, -746.0), 710.0)
    k = fma(xc, _INV_LN2, _ROUND) - _ROUND
    r = fma(-k, _LN2_LO, fma(-k, _LN2_HI, xc))  # |r| <= ln2 / 2
    # Taylor polynomial of degree 13 (error < 1e-17 on |r| <= ln2/2), evaluated by Estrin's scheme
    # in fused multiply-adds: a tree of depth 4 instead of Horner's chain of 13, which shortens the
    # latency a loop over lanes waits for (the right-hand side evaluates it once per RK4 stage)
    c = _INV_FACT
    r2 = r * r
    r4 = r2 * r2
    r8 = r4 * r4
    q0 = fma(fma(c[3], r, c[2]), r2, fma(c[1], r, c[0]))
    q1 = fma(fma(c[7], r, c[6]), r2, fma(c[5], r, c[4]))
    q2 = fma(fma(c[11], r, c[10]), r2, fma(c[9], r, c[8]))
    q3 = fma(c[13], r, c[12])
    p = fma(fma(q3, r4, q2), r8, fma(q1, r4, q0))
    # 2**k in two halves so that each is a normal number over the whole clamped range
    k1 = (0.5 * k + _ROUND) - _ROUND
    k1 = k1 - 1.0 if k1 > 0.5 * k else k1  # floor(k / 2) (k is an integer)
    res = (p * _pow2(k1)) * _pow2(k - k1)
    return x if math.isnan(x) else res
