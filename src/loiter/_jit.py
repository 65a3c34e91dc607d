"""Numba set-up shared by every compiled kernel.

Kernels are compiled once and cached on disk. Numba keys its cache on the source file of the
function being compiled only, so a kernel would keep stale machine code after a change to a
component it calls from another file. To rule that out the cache directory is keyed by a hash of
the source of every module that defines compiled functions (or overloads): any edit to one of them gives a
fresh cache (edits elsewhere keep it).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_PKG = Path(__file__).resolve().parent


def _source_hash() -> str:
    h = hashlib.sha1(numba.__version__.encode())
    for path in sorted(_PKG.rglob("*.py")):
        text = path.read_bytes()
        if b"@jit" in text or b"@overload" in text or path.name == "_jit.py":
            h.update(path.relative_to(_PKG).as_posix().encode())
            h.update(text)
    return h.hexdigest()[:16]


def _cache_dir() -> Path:
    base = os.environ.get("LOITER_CACHE_DIR")
    root = Path(base) if base else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "loiter"
    return root / "numba" / _source_hash()


if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = str(_cache_dir())


def _prefer_512_bit_vectors() -> None:
    """On a CPU with AVX-512, let LLVM vectorise with 512-bit registers.

    LLVM's tuning for recent Intel cores prefers 256-bit vectors; the batch engine's loop over lanes
    is latency-bound per vector, so twice the lanes per vector is 1.4x the throughput here
    (benchmarks/batch.py). This sets numba's target features for the process (numba has no
    per-function switch); a user who sets ``NUMBA_CPU_FEATURES`` or ``NUMBA_CPU_NAME`` keeps theirs.
    """
    if os.environ.get("NUMBA_CPU_FEATURES") or os.environ.get("NUMBA_CPU_NAME") or numba.config.CPU_FEATURES:
        return
    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features()
    if features.get("avx512f"):
        numba.config.CPU_FEATURES = features.flatten() + ",-prefer-256-bit"


_prefer_512_bit_vectors()

from ._kernels import install_compile_notice  # after numba's configuration above

install_compile_notice()  # a long first compile says so in one line


def jit(func=None, *, hot: bool = True, **kwargs):
    """``numba.njit`` with loiter's defaults: cached, no fast-math (NaN checks must survive).

    ``hot`` (default) compiles without numba's reference counting of arrays: the component
    functions of the right-hand side are called four times per RK4 step with parameter rows and
    state views, and the atomic reference-count updates on those arrays cost more than the
    mathematics (measured: 146 ns -> 61 ns per right-hand side). A hot function must not allocate
    arrays; the kernels that do (``run_one``, ``run_batch``) pass ``hot=False``.
    """
    opts = {"cache": True, "nogil": True, "error_model": "numpy"}
    if hot:
        opts["_nrt"] = False
        opts["forceinline"] = True
    opts.update(kwargs)
    if func is None:
        return lambda f: numba.njit(**opts)(f)
    return numba.njit(**opts)(func)
