"""Observers of the embedded state ``z = (ρ², x~, y~)`` from the squared range (paper §3).

Each observer is a frozen config object (validated parameters, ``pack``, ``initial_state``,
``stiffness``, its number of states ``n_states``) plus compiled functions of its state, declared
once with :func:`register` (kind, name, state size, ``rates`` and optionally ``estimate`` and
``local_stiffness``). :func:`n_states`, :func:`estimate`, :func:`rates`, :func:`stiffness` and
:func:`feeds_back_input` dispatch on the integer kind; their compiled bodies are generated from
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

import functools
import math
from dataclasses import dataclass
from typing import Callable

from numba.core import types as nbtypes
from numba.extending import overload

from .. import _jit
from .._registry import Registry, config_field
from . import luenberger
from .base import N_PARAMS, STATE_FEEDBACK, StateFeedback
from .luenberger import LUENBERGER, LuenbergerObserver, error_matrix
from . import differentiator
from .differentiator import DIFFERENTIATOR, SuperTwistingDifferentiator
from . import ekf, kalman_like
from .ekf import EKF, EKFObserver
from .kalman_like import KALMAN_LIKE, KalmanLikeObserver
from . import moving_target
from .moving_target import MovingTargetObserver

__all__ = ["N_PARAMS", "OBSERVERS", "ObserverKind", "max_states", "register", "registered", "STATE_FEEDBACK", "LUENBERGER", "LuenbergerObserver", "Observer",
           "StateFeedback", "derivative", "error_matrix", "estimate", "feeds_back_input", "n_states", "rates",
           "stiffness",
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
    * ``feeds_back_input``: whether the estimate is driven by ``u`` (the factor on a law's loop gain).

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


OBSERVERS: Registry[ObserverKind] = Registry("observer", tag="kind",
                                             functions=("rates", "estimate", "local_stiffness"))
_REGISTRY = OBSERVERS._entries
_GENERATED = False  # set once a compiled dispatch was generated: later registrations would be missed
OBSERVERS.freeze_when(lambda: _GENERATED or _jit.engine_compiled())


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


register(ObserverKind(STATE_FEEDBACK, "state_feedback", StateFeedback.n_states, truth=True, config=StateFeedback))
register(ObserverKind(LUENBERGER, "luenberger", LuenbergerObserver.n_states, luenberger.rates,
                      local_stiffness=luenberger.local_stiffness, config=LuenbergerObserver))
register(ObserverKind(DIFFERENTIATOR, "differentiator", SuperTwistingDifferentiator.n_states,
                      differentiator.rates, differentiator.estimate, feeds_back_input=False,
                      config=SuperTwistingDifferentiator))
register(ObserverKind(KALMAN_LIKE, "kalman_like", KalmanLikeObserver.n_states, kalman_like.rates,
                      local_stiffness=kalman_like.local_stiffness, config=KalmanLikeObserver))
register(ObserverKind(EKF, "ekf", EKFObserver.n_states, ekf.rates, local_stiffness=ekf.local_stiffness,
                      config=EKFObserver))
# the moving-target observers' body-frame continuous forms (docs/moving-target.md), one kind per lift
# (one config class: its ``lift`` field picks the kind it packs)
register(ObserverKind(moving_target.MT_CV_BODY, "moving_target", moving_target.n_total(7),
                      moving_target.engine_rates_cv, local_stiffness=moving_target.engine_stiffness_cv,
                      config=MovingTargetObserver))
register(ObserverKind(moving_target.MT_CA_BODY, "moving_target_constant_acceleration", moving_target.n_total(11),
                      moving_target.engine_rates_ca, local_stiffness=moving_target.engine_stiffness_ca))

#: the ``[observer]`` section: the config of a registered observer, chosen by its ``kind`` string
Observer = config_field(OBSERVERS)


def _entry(kind) -> ObserverKind | None:
    return _REGISTRY.get(int(kind))


# --- the dispatch: plain Python (what runs with NUMBA_DISABLE_JIT), and generated compiled bodies --

def n_states(kind):
    """Number of state variables of the observer ``kind``."""
    o = _entry(kind)
    return o.n_states if o is not None else 0


def estimate(kind, p, e, z1, z2, z3):
    """The observer's estimate ``ẑ`` given its state ``e`` (the truth ``z`` for state feedback; NaN
    for an unknown kind)."""
    o = _entry(kind)
    if o is None:
        return math.nan, math.nan, math.nan
    if o.truth:
        return z1, z2, z3
    if o.estimate is not None:
        return o.estimate(p, e)
    return e[0], e[1], e[2]


def rates(kind, p, e, s, u, t):
    """Right-hand side of the observer ``kind`` with measurement ``s`` and input ``u``, as a tuple
    as long as its state ``e`` (zeros after the observer's own ``n_states``; NaN for an unknown
    kind). ``e`` is the state, a tuple (the engine's) or an array (then the tuple is as long as the
    largest registered observer's state)."""
    width = len(e)
    o = _entry(kind)
    if o is None:
        return (math.nan,) * width
    if o.truth:
        return (0.0,) * width
    return tuple(o.rates(p, e, s, u, t)) + (0.0,) * (width - o.n_states)


def stiffness(kind, p, e, u, t):
    """A bound on ``|λ|`` of the observer's own Jacobian block at its state ``e`` and input ``u``
    (normalised, per R/v), evaluated by the engine at every step (see ``local_stiffness`` in each
    observer's module; 0 for state feedback and for the differentiator, which is not Lipschitz)."""
    o = _entry(kind)
    if o is None or o.local_stiffness is None:
        return 0.0
    return o.local_stiffness(p, e, u, t)


def feeds_back_input(kind):
    """1.0 if the observer's estimate is driven by the turn rate through ``ẑ' = A(u) ẑ + ...`` (or is
    the truth, which is), 0.0 for the differentiator (whose state does not see ``u``): the factor
    on a law's loop gain through the estimate."""
    o = _entry(kind)
    return 1.0 if (o is None or o.feeds_back_input) else 0.0


def derivative(kind, p, e, s, u, t, de):
    """:func:`rates` written into the array ``de`` (its first ``n_states(kind)`` entries)."""
    d = rates(kind, p, e, s, u, t)
    for j in range(min(de.shape[0], n_states(kind))):
        de[j] = d[j]


_JIT_OPTIONS = {"_nrt": False, "forceinline": True, "error_model": "numpy"}


def _fits(e) -> tuple[int, tuple[ObserverKind, ...]]:
    """The width of the state ``e`` (a numba type) and the registered observers that fit in it."""
    width = len(e) if isinstance(e, nbtypes.BaseTuple) else max_states()
    return width, tuple(o for o in registered() if o.n_states <= width)


@functools.lru_cache(maxsize=None)
def _source(name: str, width: int, kinds: tuple[int, ...]):
    """The compiled body of dispatcher ``name`` for observers ``kinds`` and states of ``width``."""
    from ..engine.tuples import tuple_display

    global _GENERATED
    _GENERATED = True
    ns: dict = {"nan": math.nan}
    lines = []
    for k in kinds:
        o = _REGISTRY[k]
        if name == "n_states":
            lines.append(f"    if kind == {k}:\n        return {o.n_states}")
        elif name == "feeds_back_input":
            lines.append(f"    if kind == {k}:\n        return {1.0 if o.feeds_back_input else 0.0}")
        elif name == "estimate":
            if o.truth:
                ret = "z1, z2, z3"
            elif o.estimate is not None:
                ns[f"est_{k}"] = o.estimate
                ret = f"est_{k}(p, e)"
            else:
                ret = "e[0], e[1], e[2]"
            lines.append(f"    if kind == {k}:\n        return {ret}")
        elif name == "rates":
            pad = tuple_display(["0.0"] * (width - o.n_states))
            if o.truth:
                ret = pad
            else:
                ns[f"rates_{k}"] = o.rates
                ret = f"rates_{k}(p, e, s, u, t) + {pad}"
            lines.append(f"    if kind == {k}:\n        return {ret}")
        elif name == "stiffness" and o.local_stiffness is not None:
            ns[f"stiff_{k}"] = o.local_stiffness
            lines.append(f"    if kind == {k}:\n        return stiff_{k}(p, e, u, t)")
    head, last = {"n_states": ("def n_states(kind):", "0"),
                  "feeds_back_input": ("def feeds_back_input(kind):", "1.0"),
                  "estimate": ("def estimate(kind, p, e, z1, z2, z3):", "nan, nan, nan"),
                  "rates": ("def rates(kind, p, e, s, u, t):", tuple_display(["nan"] * width)),
                  "stiffness": ("def stiffness(kind, p, e, u, t):", "0.0")}[name]
    src = "\n".join([head] + lines + [f"    return {last}"]) + "\n"
    exec(compile(src, f"<loiter.observers.{name}[{width}]>", "exec"), ns)
    return ns[name]


def _all_kinds() -> tuple[int, ...]:
    return tuple(sorted(_REGISTRY))


@overload(n_states, jit_options=_JIT_OPTIONS)
def _n_states(kind):
    return _source("n_states", 0, _all_kinds())


@overload(feeds_back_input, jit_options=_JIT_OPTIONS)
def _feeds_back_input(kind):
    return _source("feeds_back_input", 0, _all_kinds())


@overload(estimate, jit_options=_JIT_OPTIONS)
def _estimate(kind, p, e, z1, z2, z3):
    width, fit = _fits(e)
    return _source("estimate", width, tuple(o.kind for o in fit))


@overload(rates, jit_options=_JIT_OPTIONS)
def _rates(kind, p, e, s, u, t):
    width, fit = _fits(e)
    return _source("rates", width, tuple(o.kind for o in fit))


@overload(stiffness, jit_options=_JIT_OPTIONS)
def _stiffness(kind, p, e, u, t):
    width, fit = _fits(e)
    return _source("stiffness", width, tuple(o.kind for o in fit))


@overload(derivative, jit_options={"error_model": "numpy"})
def _derivative(kind, p, e, s, u, t, de):
    def impl(kind, p, e, s, u, t, de):
        d = rates(kind, p, e, s, u, t)
        for j in range(min(de.shape[0], n_states(kind))):
            de[j] = d[j]

    return impl
