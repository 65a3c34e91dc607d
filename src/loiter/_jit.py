"""Numba set-up shared by every compiled kernel.

Kernels are compiled once and cached on disk. Numba keys its cache on the source file of the
function being compiled only, so a kernel would keep stale machine code after a change to a
component it calls from another file. To rule that out the cache directory is keyed by a hash of
the source of every module that defines compiled functions (or overloads): any edit to one of them gives a
fresh cache (edits elsewhere keep it).

A component registered from outside the package (:mod:`loiter._registry`) is compiled into the
same kernels, whose cache key above does not see it: :func:`key_on_components` then moves every
compiled function of the package to a cache directory keyed also on the sources of the registering
modules (or, for a function without a source file, off the disk cache), so that machine code built
with one set of components is never loaded with another.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import sys
import sysconfig
import types
from contextlib import contextmanager
from importlib.machinery import EXTENSION_SUFFIXES, ExtensionFileLoader, FileFinder
from importlib.util import module_from_spec
from pathlib import Path

import numba
from numba.core.caching import NullCache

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

#: every dispatcher made by :func:`jit` (what :func:`key_on_components` moves)
_DISPATCHERS: list = []
#: the source files of the components registered from outside the package, and whether one has none
_EXTERNAL: dict[str, bytes] = {}
#: which components were registered from outside the package (registry, name, kind): two processes
#: registering different components from the same source file compile different dispatches
_IDENTITIES: set[str] = set()
_NO_DISK_CACHE = False
_BASE_CACHE_DIR = numba.config.CACHE_DIR
_LIBRARY_PATHS = tuple(p for p in {sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib", "purelib", "platlib")})


def _sources(obj, seen: set, out: set) -> bool:
    """Add to ``out`` the source files of ``obj`` (a function, a numba dispatcher or a class) and of
    the functions it reaches through its globals outside the package and the installed libraries;
    False if one of them has no source file."""
    fn = getattr(obj, "py_func", obj)
    if id(fn) in seen:
        return True
    seen.add(id(fn))
    try:
        path = inspect.getsourcefile(fn)
    except TypeError:  # a builtin
        return True
    if path is None or not os.path.isfile(path):
        return False
    path = os.path.realpath(path)
    if path.startswith(str(_PKG) + os.sep) or path.startswith(_LIBRARY_PATHS):
        return True
    out.add(path)
    ok = True
    if isinstance(fn, types.FunctionType):
        for name in fn.__code__.co_names:
            g = fn.__globals__.get(name)
            if isinstance(g, (types.FunctionType, type)) or hasattr(g, "py_func"):
                ok = _sources(g, seen, out) and ok
    elif isinstance(fn, type):
        for v in vars(fn).values():
            if isinstance(v, types.FunctionType):
                ok = _sources(v, seen, out) and ok
    return ok


def key_on_components(objects, identity: str = "") -> None:
    """Key the disk cache of every compiled function of the package also on the sources of
    ``objects`` (a component's compiled functions and config class, registered from outside the
    package) and on which components were registered (``identity``: the registry, name and kind),
    or take them off the disk cache if one of those has no source file."""
    global _NO_DISK_CACHE
    if identity:
        _IDENTITIES.add(identity)
    files: set = set()
    if not all([_sources(o, set(), files) for o in objects]):
        _NO_DISK_CACHE = True
    for path in files:
        _EXTERNAL[path] = Path(path).read_bytes()
    if _NO_DISK_CACHE:
        for d in _DISPATCHERS:
            d._cache = NullCache()
        return
    h = hashlib.sha1()
    for path in sorted(_EXTERNAL):
        h.update(path.encode())
        h.update(_EXTERNAL[path])
    for identity in sorted(_IDENTITIES):
        h.update(b"\0" + identity.encode())
    numba.config.CACHE_DIR = os.path.join(_BASE_CACHE_DIR, "components-" + h.hexdigest()[:16])
    for d in _DISPATCHERS:
        if not isinstance(d._cache, NullCache):
            d.enable_caching()


def components_from_outside() -> bool:
    """Whether components were registered from outside the package in this process (a new process
    would not have them: it cannot compile or run their kernels)."""
    return bool(_EXTERNAL or _IDENTITIES)


def engine_compiled() -> bool:
    """Whether a function of the engine was compiled or loaded in this process (a component
    registered afterwards would be missing from its dispatch)."""
    return any(d.overloads for d in _DISPATCHERS
               if (getattr(d.py_func, "__module__", "") or "").startswith("loiter.engine"))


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


@contextmanager
def _cython_blas_alone():
    """``scipy.linalg.cython_blas`` importable without importing ``scipy.linalg`` while the block
    runs (and not afterwards), when ``scipy.linalg`` is not imported yet.

    The extension module is loaded from its file under its own name, as the import system would
    load it, but without running ``scipy/linalg/__init__.py`` first (0.35 s of CPU: all of
    scipy.linalg, and numpy.testing under scipy's array-API layer); it needs nothing of it. Taken
    out of ``sys.modules`` again afterwards, a later ``import scipy.linalg`` imports it the usual
    way (the same module object: an extension module is initialised once per process). Where it
    cannot be found so, nothing is done: numba then imports it the usual way.
    """
    name = "scipy.linalg.cython_blas"
    module = None
    if "scipy.linalg" not in sys.modules and name not in sys.modules:
        try:
            import scipy  # numba imports it anyway (its dependency check)

            folder = os.path.join(os.path.dirname(scipy.__file__), "linalg")
            spec = FileFinder(folder, (ExtensionFileLoader, EXTENSION_SUFFIXES)).find_spec(name)
            if spec is not None:
                module = module_from_spec(spec)
                sys.modules[name] = module
                spec.loader.exec_module(module)
        except Exception:  # noqa: BLE001 - then the usual import, in numba
            sys.modules.pop(name, None)
            module = None
    try:
        yield
    finally:
        if module is not None and sys.modules.get(name) is module:
            parent = sys.modules.get("scipy.linalg")
            if parent is None:
                del sys.modules[name]
            elif not hasattr(parent, "cython_blas"):  # imported meanwhile: as the import system leaves it
                parent.cython_blas = module


def _set_up_target_without_scipy_linalg() -> None:
    """numba sets its CPU target up at the first compiled call, even one loaded from the disk cache
    (``BaseContext.refresh``: its typing and lowering registries); one of the modules it imports
    then checks that BLAS is there by importing ``scipy.linalg.cython_blas``, which imports all of
    ``scipy.linalg``: 0.35 s of CPU of a warm ``loiter simulate`` (``benchmarks/startup.py
    --phases``). This makes the first set-up run inside :func:`_cython_blas_alone` (the same check,
    the same answer), once; later calls are numba's own."""
    from numba.core.registry import cpu_target

    ctx = cpu_target.target_context  # after the CPU configuration above: it creates the code generator

    def refresh():
        del ctx.refresh  # numba's own method from now on
        with _cython_blas_alone():
            ctx.refresh()

    ctx.refresh = refresh


_set_up_target_without_scipy_linalg()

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
    if _NO_DISK_CACHE:
        opts["cache"] = False

    def make(f):
        d = numba.njit(**opts)(f)
        if hasattr(d, "overloads"):  # not with NUMBA_DISABLE_JIT (a plain function then)
            _DISPATCHERS.append(d)
        return d

    if func is None:
        return make
    return make(func)
