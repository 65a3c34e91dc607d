"""The compiled RK4 kernels: the generic one, one per combination of component kinds, and one per
user's guidance law.

* :func:`run_batch` — one compilation serves every combination of kinds (it dispatches on them at
  run time);
* :func:`kernel_for` — the same source compiled with the kinds (target, wind field, observer,
  law) as constants: the dispatch disappears and the loop over lanes vectorises (SIMD across runs) wherever the components are free
  of library calls; cached on disk per combination;
* :func:`custom_kernel` — the same source with :func:`loiter.guidance.custom.custom_law` bound to a
  user's function: every compiled function on the path from the kernel to the placeholder is
  found by walking the call graph and rebuilt with the user's law in place (no list of names).

All take one :class:`.layout.RunArgs` and the output arrays; all give the same numbers.
"""

from __future__ import annotations

import inspect
import types

import numba
from numba import prange

from .._jit import jit
from ..guidance.custom import CUSTOM, custom_law
from ..wind import STEADY
from .lanes import run_group, workspace
from .layout import GROUP_MAX, LANES, SHARED_OBSERVER_STATES, state_width
from .rhs import derivative


@jit
def group_size(n):
    """Runs per group: at least a full set of lanes, and enough groups to balance the threads."""
    return max(min(n, LANES), min(GROUP_MAX, -(-n // 32)))


def _compile_generic(WIDTH: int):
    """The generic kernel for states of ``WIDTH`` entries (one compilation for every combination of
    kinds whose observer fits the width)."""
    ZEROS = (0.0,) * WIDTH

    # a closure: numba freezes ZEROS as a constant (its length is the state width the lanes are
    # compiled for) and keys its disk cache on it
    def run_batch(a, rec, met, status):
        """RK4 over the batch of runs ``a`` (:class:`.layout.RunArgs`), in parallel: groups of runs per
        thread, lanes within a group.

        Outputs ``rec`` (n, n_rec, N_REC, NaN-filled; ``n_rec = n_steps // stride + 1``), ``met``
        (n, N_MET), ``status`` (n,). A run's results do not depend on the batch it is in.
        """
        if a.y0.shape[1] != len(ZEROS):
            raise ValueError("RunArgs.y0 does not have the kernel's state width")
        n = a.y0.shape[0]
        size = group_size(n)
        for g in prange(-(-n // size)):
            r0 = g * size
            r1 = min(n, r0 + size)
            run_group(workspace(r0, r1, a, ZEROS), r0, r1, a, ZEROS, a.tk, a.wk, a.ek, a.lk, rec, met, status)

    return jit(hot=False, parallel=True)(run_batch)


_GENERIC: dict = {}


def generic_kernel(width: int):
    """The generic kernel for states of ``width`` entries (:func:`.layout.state_width`)."""
    width = int(width)
    if width not in _GENERIC:
        _GENERIC[width] = _compile_generic(width)
    return _GENERIC[width]


#: the generic kernel for the state width of the built-in observers
run_batch = generic_kernel(state_width(SHARED_OBSERVER_STATES))


_FIXED_KINDS: dict = {}
DEFAULT_WIDTH = state_width(SHARED_OBSERVER_STATES)

#: trajectory-steps from which :func:`kernel` picks the kernel compiled for the run's kinds: its
#: first compilation takes about 10 s (cached on disk afterwards), in which the one generic
#: kernel integrates ~1e8 trajectory-steps on two cores
FIXED_KINDS_MIN_WORK = 5e7


def kernel(tk: int, ek: int, lk: int, work: float, fixed_kinds: bool | None = None, width: int | None = None,
           wk: int | None = None):
    """The RK4 kernel for runs of these kinds (target ``tk``, observer ``ek``, law ``lk``, wind field
    ``wk``) and state ``width`` (default: the built-in observers'): :func:`kernel_for` the kinds when
    the job is large (``work`` trajectory-steps ≥ :data:`FIXED_KINDS_MIN_WORK`) or ``fixed_kinds``
    is true, else the generic kernel (:data:`run_batch` for the default width). Both give the same
    numbers."""
    if fixed_kinds is None:
        fixed_kinds = work >= FIXED_KINDS_MIN_WORK
    width = DEFAULT_WIDTH if width is None else int(width)
    return kernel_for(tk, ek, lk, width, wk) if fixed_kinds else generic_kernel(width)


def fixed_key(tk: int, ek: int, lk: int, width: int | None = None, wk: int | None = None) -> tuple:
    """The key of the fixed-kinds kernel for these kinds: ``(tk, ek, lk, width, wk)``, the state
    width by default the built-in observers', the wind field by default the steady wind (what
    :func:`kernel_for` compiles and what a background compile, :mod:`loiter._kernels`, asks for)."""
    return (int(tk), int(ek), int(lk), DEFAULT_WIDTH if width is None else int(width),
            STEADY if wk is None else int(wk))


def kernel_for(tk: int, ek: int, lk: int, width: int | None = None, wk: int | None = None, serial: bool = False):
    """:func:`run_batch` compiled for these component kinds — target ``tk``, observer ``ek``, law
    ``lk`` and wind field ``wk`` (:class:`.layout.RunArgs`; default the steady wind) — and state
    ``width`` (default: the built-in observers'; same source, same arguments; runs of other kinds or
    width are refused with a ``ValueError``).

    With the kinds known at compile time the dispatch on them disappears and the loop over lanes
    vectorises (SIMD across runs) wherever the components are free of library calls — the paper's
    loop runs several times faster this way. The kinds are passed down the call chain as constants,
    so each component dispatch is compiled with the one branch it takes (:func:`loiter._registry.literal_kind`):
    only the components the kernel runs are compiled. Each combination is compiled once and cached
    on disk; :func:`run_batch` itself serves every combination from one compilation.

    ``serial``: the same kernel without the parallel loop over groups of runs (one thread: what a
    batch of at most :data:`.layout.LANES` runs, a single group, runs on anyway). numba's parallel
    loop costs a quarter of a first compile, so a first ``loiter simulate`` compiles this one
    (:mod:`loiter._kernels`). Bitwise the same numbers.
    """
    key = fixed_key(tk, ek, lk, width, wk) + (bool(serial),)
    if key not in _FIXED_KINDS:
        _FIXED_KINDS[key] = _compile_fixed(*key[:5], serial=bool(serial))
    return _FIXED_KINDS[key]


@jit(hot=False)
def _check_kinds(a, width, tk, wk, ek, lk):
    """A fixed-kinds kernel refuses runs of other kinds or state width (``ValueError``)."""
    if a.y0.shape[1] != width:
        raise ValueError("RunArgs.y0 does not have the kernel's state width")
    if a.tk != tk or a.wk != wk or a.ek != ek or a.lk != lk:
        raise ValueError("RunArgs: its component kinds (tk, wk, ek, lk) are not the ones this kernel was "
                         "compiled for (kernel_for)")


def _compile_fixed(TK, EK, LK, WIDTH, WK, namespace: dict | None = None, serial: bool = False):
    """:func:`run_batch` compiled with the kinds and the state width as constants (``serial``: its
    groups one after the other, on the calling thread); ``namespace`` rebinds the functions it calls
    (a user's law: not cached)."""
    ZEROS = (0.0,) * WIDTH

    # closures: numba freezes TK, WK, EK, LK, ZEROS as constants (and keys its disk cache on them).
    # The kinds go to run_group as literals: every function on the way is compiled for them, and the
    # component dispatches keep the one branch each takes, so only the kernel's own components are
    # typed and optimised (bitwise the numbers of the generic kernel, tests/test_lanes.py). The two
    # have different names: numba's disk cache keys a closure on its name, not on its options.
    def run_batch_fixed(a, rec, met, status):
        _check_kinds(a, len(ZEROS), TK, WK, EK, LK)
        n = a.y0.shape[0]
        size = group_size(n)
        for g in prange(-(-n // size)):
            r0 = g * size
            r1 = min(n, r0 + size)
            run_group(workspace(r0, r1, a, ZEROS), r0, r1, a, ZEROS, TK, WK, EK, LK, rec, met, status)

    def run_batch_serial(a, rec, met, status):
        _check_kinds(a, len(ZEROS), TK, WK, EK, LK)
        n = a.y0.shape[0]
        size = group_size(n)
        for g in range(-(-n // size)):
            r0 = g * size
            r1 = min(n, r0 + size)
            run_group(workspace(r0, r1, a, ZEROS), r0, r1, a, ZEROS, TK, WK, EK, LK, rec, met, status)

    fn, opts = (run_batch_serial, {}) if serial else (run_batch_fixed, {"parallel": True})
    if namespace is None:
        return jit(hot=False, **opts)(fn)
    return _rebound(fn, namespace, True, **opts)


# --- kernels for a user's own guidance law -------------------------------------------------------


def _rebound(dispatcher, namespace: dict, compile_: bool, **jit_opts):
    """A copy of ``dispatcher``'s function with some of its globals rebound, compiled with the
    same options (not cached: the rebound names are not part of numba's cache key)."""
    fn = getattr(dispatcher, "py_func", dispatcher)  # a plain function when the JIT is disabled
    g = dict(fn.__globals__)
    g.update(namespace)
    new = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
    if not compile_:
        return new
    opts = {"nogil": True, "error_model": "numpy", **getattr(dispatcher, "targetoptions", {}), **jit_opts}
    for key in ("cache", "nopython"):
        opts.pop(key, None)
    return numba.njit(**opts)(new)


def _names(code: types.CodeType):
    """Every global or attribute name ``code`` (and the code nested in it) refers to."""
    yield from code.co_names
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _names(const)


def _ours(obj) -> bool:
    """A function of this package (compiled or, with the JIT disabled, plain)."""
    fn = getattr(obj, "py_func", obj)
    return inspect.isfunction(fn) and (fn.__module__ or "").startswith("loiter")


def rebind(root, placeholder, replacement, compiled: bool = True):
    """``root`` with every function on a call path from it to ``placeholder`` rebuilt so that the
    path calls ``replacement`` instead (``root`` itself if no path reaches it).

    The call graph is read from the functions' code: a global name bound to a function of this
    package is followed, and a dispatch generated from a component registry (a function with a
    ``rebind_calls`` hook, :mod:`loiter.guidance.contract`) is walked through the functions it
    dispatches to. A path that goes through a module attribute (``module.fn(...)``) cannot be
    rebound and is refused with a ``RuntimeError`` naming it — a new function on the path can never
    silently keep the placeholder.
    """
    memo: dict[int, object] = {id(placeholder): replacement}

    def visit(disp):
        key = id(disp)
        if key in memo:
            return memo[key]
        memo[key] = disp  # a recursive call keeps the function itself
        fn = getattr(disp, "py_func", disp)
        hook = getattr(fn, "rebind_calls", None)
        if hook is not None:  # a dispatch generated from a registry: it walks the functions it calls
            new = hook(visit, compiled)
            memo[key] = disp if new is None else new
            return memo[key]
        names = set(_names(fn.__code__))
        ns = {}
        for name in names:
            obj = fn.__globals__.get(name)
            if obj is placeholder or _ours(obj):
                new = visit(obj)
                if new is not obj:
                    ns[name] = new
            elif isinstance(obj, types.ModuleType) and obj.__name__.startswith("loiter"):
                for attr in names:
                    target = getattr(obj, attr, None)
                    if (target is placeholder or _ours(target)) and visit(target) is not target:
                        raise RuntimeError(f"{fn.__module__}.{fn.__qualname__} reaches "
                                           f"{placeholder.__name__} through {obj.__name__}.{attr}: import the "
                                           "function by name so that a custom law can be bound into it")
        if ns:
            memo[key] = _rebound(disp, ns, compiled)
        return memo[key]

    return visit(root)


def custom_kernel(law_fn, tk: int, ek: int, compiled: bool = True, width: int | None = None,
                  wk: int | None = None):
    """``(run_batch, derivative)`` with :func:`loiter.guidance.custom.custom_law` bound to ``law_fn``,
    for targets of kind ``tk``, observers of kind ``ek`` and wind fields of kind ``wk``.

    The same source as the cached kernels, recompiled with the user's function in place of the
    placeholder and the kinds fixed (as :func:`kernel_for`: the law is inlined and the lanes
    vectorise if it allows); ``compiled=False``: interpreted, for functions numba cannot compile.
    """
    group = rebind(run_group, custom_law, law_fn, compiled)
    deriv = rebind(derivative, custom_law, law_fn, compiled)
    if group is run_group or deriv is derivative:
        raise RuntimeError("the custom-law placeholder is not on the engine's call path")
    key = fixed_key(tk, ek, CUSTOM, width, wk)
    if compiled:
        return _compile_fixed(*key, {"run_group": group}), deriv
    return _rebound(generic_kernel(key[3]), {"run_group": group, "prange": range}, False), deriv
