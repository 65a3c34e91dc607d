"""Observers of the embedded state ``z = (ρ², x~, y~)`` from the squared range (paper §3).

Each observer is a frozen config object (validated parameters, ``pack``, ``initial_state``,
``stiffness``, its number of states ``n_states``) plus compiled functions of its state, declared
once with :func:`register` (kind, name, state size, ``rates`` and optionally ``estimate`` and
``local_stiffness``, ``sample_update``). :func:`n_states`, :func:`estimate`, :func:`rates`,
:func:`stiffness`, :func:`feeds_back_input`, :func:`has_sample_update` and :func:`sample_update`
dispatch on the integer kind; their compiled bodies are generated from
the registered observers, and are the only places the batch engine calls an observer from. The observer's input ``u`` is the flown turn rate (what a gyro measures), which
equals the commanded one unless the vehicle has turn dynamics.

* :class:`LuenbergerObserver` — the paper's eq. (8).
* :class:`StateFeedback` — no observer: the law is given the true reduced state.
* :class:`SuperTwistingDifferentiator` — Levant's differentiator of the range: ``(ρ, ρ')`` only,
  for the range-only baselines (its state is ``(ρ, ρ')``, not ``ẑ``).
* :class:`KalmanLikeObserver` — the Kalman-like observer for state-affine systems (docs/theory.md §7),
  with an information floor that bounds its gain in straight flight.
* :class:`EKFObserver` — continuous-time (Kalman–Bucy) extended Kalman filter on the embedding,
  noise set in physical units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from numba.core import types as nbtypes
from numba.extending import overload

from .. import _jit
from .._registry import DISPATCH_JIT_OPTIONS, Dispatch, Registry, config_field

__all__ = ["N_PARAMS", "OBSERVERS", "ObserverKind", "max_states", "register", "registered", "STATE_FEEDBACK", "LUENBERGER", "LuenbergerObserver", "Observer",
           "StateFeedback", "derivative", "error_matrix", "estimate", "feeds_back_input", "has_sample_update",
           "n_states", "rates", "sample_update", "stiffness", "update_in_place",
           "DIFFERENTIATOR", "SuperTwistingDifferentiator",
           "EKF", "EKFObserver", "KALMAN_LIKE", "KalmanLikeObserver", "MovingTargetObserver"]


@dataclass(frozen=True)
class ObserverKind:
    """What the engine needs of an observer: its integer ``kind`` (what ``pack`` returns) and
    ``name`` (its config's ``kind`` string), the number of states ``n_states`` it integrates, and
    its compiled functions of the packed parameters ``p`` and its state ``e``:

    * ``rates(p, e, s, u, t)`` -> a tuple of ``n_states`` numbers (``s``: the squared range held
      from the sensor, ``u``: the flown turn rate);
    * ``estimate(p, e)`` -> ``(ẑ1, ẑ2, ẑ3)``; ``None``: the first three states are the estimate;
    * ``local_stiffness(p, e, u, t)`` -> a bound on ``|λ|`` of its Jacobian block; ``None``: 0;
    * ``feeds_back_input``: whether the estimate is driven by ``u`` (the factor on a law's loop gain);
    * ``sample_update(p, e, s, wgt)`` -> a tuple of ``n_states`` numbers: the state once the range
      sample ``s`` (the squared range) has arrived, ``wgt`` the sensor's sample period (normalised),
      for an observer in continuous–discrete form (its ``rates`` then predict between samples);
      the engine calls it at each clock tick that delivers a sample. ``None``: no update (the
      observer runs on the held sample, through its ``rates``).

    ``truth``: the estimate is the true ``z`` (state feedback; no states of its own).
    ``config``: its config class (``kind: Literal[name] = name``, ``pack(norm) -> (kind, p)``,
    ``initial_state``, ``stiffness``, ``n_states``; its fields are its validation), the scenario's
    ``[observer]`` section; ``None``: a second kind packed by another entry's config.
    """

    kind: int
    name: str
    n_states: int
    rates: Callable | None = None
    estimate: Callable | None = None
    local_stiffness: Callable | None = None
    feeds_back_input: bool = True
    truth: bool = False
    config: type | None = None
    sample_update: Callable | None = None


OBSERVERS: Registry[ObserverKind] = Registry("observer", tag="kind",
                                             functions=("rates", "estimate", "local_stiffness", "sample_update"))
_REGISTRY = OBSERVERS._entries


def register(entry: ObserverKind) -> ObserverKind:
    """Add an observer to the engine's dispatch (a ``ValueError`` for a kind or name taken, a bad
    state size or missing rates). Register before the first run of the process: the compiled
    dispatch is generated when a kernel is first compiled."""
    if not isinstance(entry.n_states, int) or entry.n_states < 0:
        raise ValueError(f"observer {entry.name!r}: n_states must be an int >= 0, got {entry.n_states!r}")
    if not entry.truth and entry.rates is None:
        raise ValueError(f"observer {entry.name!r}: rates are required")
    if not entry.truth and entry.estimate is None and entry.n_states < 3:
        raise ValueError(f"observer {entry.name!r}: with fewer than 3 states it needs its own estimate")
    declared = getattr(entry.config, "n_states", None)
    if isinstance(declared, int) and declared != entry.n_states:
        raise ValueError(f"observer {entry.name!r}: {entry.config.__name__}.n_states is "
                         f"{entry.config.n_states}, registered as {entry.n_states}")
    return OBSERVERS.add(entry)


def registered() -> tuple[ObserverKind, ...]:
    """The registered observers, by kind."""
    return tuple(_REGISTRY[k] for k in sorted(_REGISTRY))


def max_states() -> int:
    """The largest number of states of a registered observer."""
    return max(o.n_states for o in _REGISTRY.values())


# the built-in observers: each module registers its own (imported here, after the registry it
# registers into)
from . import base, luenberger, differentiator, kalman_like, ekf, moving_target  # noqa: E402
from .base import N_PARAMS, STATE_FEEDBACK, StateFeedback  # noqa: E402
from .differentiator import DIFFERENTIATOR, SuperTwistingDifferentiator  # noqa: E402
from .ekf import EKF, EKFObserver  # noqa: E402
from .kalman_like import KALMAN_LIKE, KalmanLikeObserver  # noqa: E402
from .luenberger import LUENBERGER, LuenbergerObserver, error_matrix  # noqa: E402
from .moving_target import MovingTargetObserver  # noqa: E402

#: the ``[observer]`` section: the config of a registered observer, chosen by its ``kind`` string
Observer = config_field(OBSERVERS)


# --- the dispatch, generated from the registry: compiled bodies, and plain Python (what runs with
# NUMBA_DISABLE_JIT and from Python) -------------------------------------------------------------

def n_states(kind):
    """Number of state variables of the observer ``kind`` (0 for an unknown kind)."""
    return _DISPATCH["n_states"].plain(0)(kind)


def estimate(kind, p, e, z1, z2, z3):
    """The observer's estimate ``ẑ`` given its state ``e`` (the truth ``z`` for state feedback; NaN
    for an unknown kind)."""
    width, kinds = _fits(len(e))
    return _DISPATCH["estimate"].plain(width, kinds=kinds)(kind, p, e, z1, z2, z3)


def rates(kind, p, e, s, u, t):
    """Right-hand side of the observer ``kind`` with measurement ``s`` and input ``u``, as a tuple
    as long as its state ``e`` (zeros after the observer's own ``n_states``; NaN for an unknown
    kind). ``e`` is the state, a tuple (the engine's) or an array (then the tuple is as long as the
    array)."""
    width, kinds = _fits(len(e))
    return _DISPATCH["rates"].plain(width, kinds=kinds)(kind, p, e, s, u, t)


def stiffness(kind, p, e, u, t):
    """A bound on ``|λ|`` of the observer's own Jacobian block at its state ``e`` and input ``u``
    (normalised, per R/v), evaluated by the engine at every step (see ``local_stiffness`` in each
    observer's module; 0 for state feedback, for the differentiator, which is not Lipschitz, and
    for an unknown kind)."""
    width, kinds = _fits(len(e))
    return _DISPATCH["stiffness"].plain(width, kinds=kinds)(kind, p, e, u, t)


def feeds_back_input(kind):
    """1.0 if the observer's estimate is driven by the turn rate through ``ẑ' = A(u) ẑ + ...`` (or is
    the truth, which is), 0.0 for the differentiator (whose state does not see ``u``): the factor
    on a law's loop gain through the estimate (1.0 for an unknown kind)."""
    return _DISPATCH["feeds_back_input"].plain(0)(kind)


def has_sample_update(kind):
    """Whether the observer ``kind`` takes an update at each range sample that arrives
    (:func:`sample_update`; a compile-time constant in the kernels compiled for fixed kinds)."""
    return _DISPATCH["has_sample_update"].plain(0)(kind)


def sample_update(kind, p, e, s, wgt):
    """The observer's state ``e`` once the range sample ``s`` (the squared range, normalised) has
    arrived, ``wgt`` the sample period (normalised): a tuple as long as ``e`` (its entries after
    the observer's own ``n_states`` as they were; ``e`` itself, as a tuple, for an observer without
    an update)."""
    width, kinds = _fits(len(e))
    return _DISPATCH["sample_update"].plain(width, kinds=kinds)(kind, p, e, s, wgt)


def update_in_place(kind, p, e, s, wgt):
    """:func:`sample_update` written into the array ``e`` (its first ``n_states(kind)`` entries),
    for the paths that keep the state in an array (the reference path, the online controller);
    nothing for an observer without an update."""
    if has_sample_update(kind):
        n = n_states(kind)
        e[:n] = sample_update(kind, p, tuple(e[:n]), s, wgt)


def derivative(kind, p, e, s, u, t, de):
    """:func:`rates` written into the array ``de`` (its first ``n_states(kind)`` entries)."""
    d = rates(kind, p, e, s, u, t)
    for j in range(min(de.shape[0], n_states(kind))):
        de[j] = d[j]


_JIT_OPTIONS = DISPATCH_JIT_OPTIONS


def _fits(width: int) -> tuple[int, tuple[int, ...]]:
    """A state of ``width`` entries and the kinds of the registered observers that fit in it."""
    return width, tuple(o.kind for o in registered() if o.n_states <= width)


def _width(e) -> int:
    """The width of the state ``e`` (a numba type): a tuple's length; an array's, the largest observer's."""
    return len(e) if isinstance(e, nbtypes.BaseTuple) else max_states()


def _estimate_branch(o: ObserverKind, bind, width) -> str:
    if o.truth:
        return "return z1, z2, z3"
    if o.estimate is not None:
        return f"return {bind(f'est_{o.kind}', o.estimate)}(p, e)"
    return "return e[0], e[1], e[2]"


def _rates_branch(o: ObserverKind, bind, width) -> str:
    from ..engine.tuples import tuple_display

    pad = tuple_display(["0.0"] * (width - o.n_states))
    if o.truth:
        return f"return {pad}"
    return f"return {bind(f'rates_{o.kind}', o.rates)}(p, e, s, u, t) + {pad}"


def _rates_default(width) -> str:
    from ..engine.tuples import tuple_display

    return tuple_display(["nan"] * width)


def _update_branch(o: ObserverKind, bind, width) -> str | None:
    from ..engine.tuples import tuple_display

    if o.sample_update is None:
        return None
    rest = tuple_display(f"e[{m}]" for m in range(o.n_states, width))
    return f"return {bind(f'update_{o.kind}', o.sample_update)}(p, e, s, wgt) + {rest}"


def _update_default(width) -> str:
    from ..engine.tuples import tuple_display

    return tuple_display(f"e[{m}]" for m in range(width))


def _stiffness_branch(o: ObserverKind, bind, width) -> str | None:
    if o.local_stiffness is None:
        return None
    return f"return {bind(f'stiff_{o.kind}', o.local_stiffness)}(p, e, u, t)"


_DISPATCH = {
    name: Dispatch(OBSERVERS, name, args, branch, default, {"nan": math.nan}, label=f"loiter.observers.{name}")
    for name, args, branch, default in (
        ("n_states", "kind", lambda o, bind, w: f"return {o.n_states}", "0"),
        ("feeds_back_input", "kind", lambda o, bind, w: f"return {1.0 if o.feeds_back_input else 0.0}", "1.0"),
        ("estimate", "kind, p, e, z1, z2, z3", _estimate_branch, "nan, nan, nan"),
        ("rates", "kind, p, e, s, u, t", _rates_branch, _rates_default),
        ("stiffness", "kind, p, e, u, t", _stiffness_branch, "0.0"),
        ("has_sample_update", "kind", lambda o, bind, w: "return True" if o.sample_update is not None else None,
         "False"),
        ("sample_update", "kind, p, e, s, wgt", _update_branch, _update_default))}
OBSERVERS.freeze_when(lambda: any(d.generated for d in _DISPATCH.values()) or _jit.engine_compiled())


@overload(n_states, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _n_states(kind):
    return _DISPATCH["n_states"].compiled_body(0, kind=kind)


@overload(feeds_back_input, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _feeds_back_input(kind):
    return _DISPATCH["feeds_back_input"].compiled_body(0, kind=kind)


@overload(estimate, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _estimate(kind, p, e, z1, z2, z3):
    width, kinds = _fits(_width(e))
    return _DISPATCH["estimate"].compiled_body(width, kinds=kinds, kind=kind)


@overload(rates, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _rates(kind, p, e, s, u, t):
    width, kinds = _fits(_width(e))
    return _DISPATCH["rates"].compiled_body(width, kinds=kinds, kind=kind)


@overload(stiffness, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _stiffness(kind, p, e, u, t):
    width, kinds = _fits(_width(e))
    return _DISPATCH["stiffness"].compiled_body(width, kinds=kinds, kind=kind)


@overload(has_sample_update, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _has_sample_update(kind):
    return _DISPATCH["has_sample_update"].compiled_body(0, kind=kind)


@overload(sample_update, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _sample_update(kind, p, e, s, wgt):
    width, kinds = _fits(_width(e))
    return _DISPATCH["sample_update"].compiled_body(width, kinds=kinds, kind=kind)


@overload(derivative, jit_options={"error_model": "numpy"})
def _derivative(kind, p, e, s, u, t, de):
    def impl(kind, p, e, s, u, t, de):
        d = rates(kind, p, e, s, u, t)
        for j in range(min(de.shape[0], n_states(kind))):
            de[j] = d[j]

    return impl
