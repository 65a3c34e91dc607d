"""The guidance-law contract and registry, and the engine's compiled dispatch generated from it.

A law declares itself once, in its own module, with :func:`register` and a :class:`LawKind`: its
integer ``kind`` (what its config's ``pack`` returns) and ``name`` (its config's ``law`` string), what
it reads, its compiled command and (optionally) the stiffness it adds to the loop. :func:`control`
and :func:`loop_rate` dispatch on the kind; their compiled bodies are generated from the registry
(numba ``@overload``) the first time a kernel is compiled, and they are the only places the engine
calls a law from. Run with ``NUMBA_DISABLE_JIT=1`` the same two functions dispatch in plain Python.

What a law may read (all normalised: lengths in loiter radii, airspeed 1):

* ``reads="estimate"``: ``z1, z2, z3`` — the observer's estimate ``ẑ = (ρ², x~, y~)`` (docs/theory.md
  §1–2), and ``t``. Behind an observer that estimates the target's motion the engine gives it
  ``(x~, y~)`` in the frame of the estimated relative velocity and scales its command
  (:mod:`loiter.guidance.relative`): the estimate relative to the estimated target.
* ``reads="truth"``: ``xt, yt, va, vl`` — the true moving-frame position and velocity relative to the
  target (full-state baselines), and ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal

import numba
from numba.extending import overload

from .. import _jit
from .._registry import DISPATCH_JIT_OPTIONS, Dispatch, Registry
from .base import I_SAMPLE
from ._util import ROTATION_STEP, rotated_relative, rotation_slope

ESTIMATE_INPUTS = ("z1", "z2", "z3", "t")
TRUTH_INPUTS = ("xt", "yt", "va", "vl", "t")
_READS = {"estimate": ESTIMATE_INPUTS, "truth": TRUTH_INPUTS}


@dataclass(frozen=True)
class LawKind:
    """What the engine needs of a guidance law.

    * ``kind``: its integer kind, unique (what ``config.pack(norm, umax)`` returns first);
    * ``name``: unique; the ``law`` string of its config class ``config`` (a
      :class:`~loiter.guidance.base.LawBase` subclass with ``law: Literal[name] = name`` and
      ``pack(norm, umax) -> (kind, p)``, the packed row of :data:`~loiter.guidance.base.N_PARAMS`
      numbers; its fields are the law's validation). ``None``: no scenario section (a custom law);
    * ``reads``: ``"estimate"`` or ``"truth"`` (the module doc);
    * ``control``: compiled ``control(p, *inputs) -> u``, the CCW/CW-signed turn command, with
      ``inputs`` the names of what it reads, in its argument order (a subset of the names ``reads``
      allows);
    * ``loop_rate``: compiled ``loop_rate(p, *rate_inputs, u) -> |gᵀb|``, the stiffness the law adds to
      the loop (``u``: its command here; see :func:`loop_rate`); ``None``: the slope of ``control``
      along the body frame's rotation, from two one-sided differences;
    * ``sampled``: the law can be sampled and held at a guidance rate — the engine then evaluates it
      only at the start of each period of ``p[I_SAMPLE]`` (when that is > 0) and flies the held
      command in between (:func:`sampled`).
    """

    kind: int
    name: str
    reads: Literal["estimate", "truth"]
    control: Callable
    inputs: tuple[str, ...]
    loop_rate: Callable | None = None
    rate_inputs: tuple[str, ...] | None = None
    config: type | None = None
    sampled: bool = False


LAWS: Registry[LawKind] = Registry("guidance law", tag="law", functions=("control", "loop_rate"))


def register(entry: LawKind) -> LawKind:
    """Add a law to the engine's dispatch and to the scenario's ``[guidance]`` section (a
    ``ValueError`` for a kind or name taken or a contract that does not hold). Register when the
    law's module is imported: the compiled dispatch is generated when a kernel is first compiled,
    and a registration after it is refused."""
    allowed = _READS.get(entry.reads)
    if allowed is None:
        raise ValueError(f"guidance law {entry.name!r}: reads must be 'estimate' or 'truth', got {entry.reads!r}")
    for what, names in (("inputs", entry.inputs), ("rate_inputs", entry.rate_inputs or ())):
        bad = [n for n in names if n not in allowed]
        if bad or len(set(names)) != len(names):
            raise ValueError(f"guidance law {entry.name!r}: {what} {tuple(names)!r} must be distinct names from "
                             f"{allowed} (what a law that reads the {entry.reads} is given)")
    if not callable(entry.control):
        raise ValueError(f"guidance law {entry.name!r}: control must be a compiled function")
    if (entry.loop_rate is None) != (entry.rate_inputs is None):
        raise ValueError(f"guidance law {entry.name!r}: loop_rate and rate_inputs go together")
    if entry.config is not None:
        if not callable(getattr(entry.config, "pack", None)):
            raise ValueError(f"guidance law {entry.name!r}: its config class needs pack(norm, umax) -> (kind, p)")
        _check_pack(entry)
    return LAWS.add(entry)


def _check_pack(entry: LawKind) -> None:
    """The default config of the law packs its own kind (when it has a default)."""
    from ..units import Normalisation

    try:
        default = entry.config()
    except Exception:  # noqa: BLE001 — no default instance: nothing to check here
        return
    kind, p = default.pack(Normalisation(length=1.0, speed=1.0), 1.0)
    if kind != entry.kind:
        raise ValueError(f"guidance law {entry.name!r}: {entry.config.__name__}.pack returns kind {kind}, "
                         f"registered as {entry.kind}")


def registered() -> tuple[LawKind, ...]:
    """The registered laws, in registration order."""
    return tuple(LAWS._entries.values())


# --- the dispatch, generated from the registry: compiled bodies, and plain Python (what runs with
# NUMBA_DISABLE_JIT and from Python) -------------------------------------------------------------

def control(kind, p, z1, z2, z3, xt, yt, va, vl, t):
    """Commanded turn rate of the law ``kind`` with packed parameters ``p`` (0 for an unknown kind):
    the law's ``control`` on the inputs it declares."""
    return _DISPATCH["control"].plain()(kind, p, z1, z2, z3, xt, yt, va, vl, t)


def loop_rate(kind, p, z1, z2, z3, xt, yt, va, vl, t, u, through_estimate):
    """The stiffness a law adds to the loop at this state: ``|gᵀb|``, the eigenvalue of its rank-one
    Jacobian block ``b gᵀ``, where ``g`` is the gradient of the command ``u`` (given: the law's
    output here) in the inputs the law reads and ``b = ∂(inputs)'/∂u`` (0 for an unknown kind).

    Every input a law reads turns with the body frame: the estimate's ``(ẑ2, ẑ3)' ∋ u (ẑ3, -ẑ2)``
    (paper eq. 8; the truth obeys the same, eq. 5) and the relative state's
    ``(x~, y~, v_a - 1, v_l)' ∋ u (y~, -x~, v_l, -(v_a - 1))``; so ``gᵀb`` is the derivative of the
    command along that rotation. A law states it next to its ``control`` (its ``loop_rate``):
    analytic where it is a formula, else the two one-sided differences over a rotation of
    :data:`ROTATION_STEP` of which the smaller is kept (:func:`._util.rotation_slope`: a switch of the
    command is a jump, not an eigenvalue, and reads 0, not ``|jump|/1e-6``); a law that declares no
    ``loop_rate`` (a custom law) gets those two differences here. ``through_estimate``: 0 when the
    observer does not feed ``u`` back into the estimate (the differentiator), which removes the loop
    for the laws of the estimate.
    """
    return _DISPATCH["loop_rate"].plain()(kind, p, z1, z2, z3, xt, yt, va, vl, t, u, through_estimate)


def sampled(kind, p):
    """Whether the law ``kind`` is sampled and held: it declares ``sampled`` and its parameter row
    states a guidance sample period (``p[I_SAMPLE] > 0``, :data:`~loiter.guidance.base.I_SAMPLE`).
    A compile-time ``False`` for every other law in the kernels compiled for fixed kinds."""
    return _DISPATCH["sampled"].plain()(kind, p)


_JIT_OPTIONS = DISPATCH_JIT_OPTIONS

_ARGS = {"control": "kind, p, z1, z2, z3, xt, yt, va, vl, t",
         "loop_rate": "kind, p, z1, z2, z3, xt, yt, va, vl, t, u, through_estimate",
         "sampled": "kind, p"}


def _control_branch(law: LawKind, bind) -> str:
    return f"return {bind(f'control_{law.kind}', law.control)}(p, {', '.join(law.inputs)})"


def _loop_rate_branch(law: LawKind, bind) -> str:
    k = law.kind
    ctl = bind(f"control_{k}", law.control)
    gain = " * through_estimate" if law.reads == "estimate" else ""
    if law.loop_rate is not None:
        lr = bind(f"loop_rate_{k}", law.loop_rate)
        return f"return {lr}(p, {', '.join(law.rate_inputs)}, u){gain}"
    if law.reads == "estimate":
        sub_m = {"z2": "z2 - d * z3", "z3": "z3 + d * z2"}
        sub_p = {"z2": "z2 + d * z3", "z3": "z3 - d * z2"}
        pre = ""
    else:
        sub_m = {n: n + "m" for n in ("xt", "yt", "va", "vl")}
        sub_p = {n: n + "p" for n in ("xt", "yt", "va", "vl")}
        pre = ("xtm, ytm, vam, vlm = rotated_relative(xt, yt, va, vl, -d)\n"
               "xtp, ytp, vap, vlp = rotated_relative(xt, yt, va, vl, d)\n")
    am = ", ".join(sub_m.get(n, n) for n in law.inputs)
    ap = ", ".join(sub_p.get(n, n) for n in law.inputs)
    return f"{pre}um = {ctl}(p, {am})\nup = {ctl}(p, {ap})\nreturn rotation_slope(um, u, up){gain}"


def _sampled_branch(law: LawKind, bind) -> str | None:
    return f"return p[{I_SAMPLE}] > 0.0" if law.sampled else None


def _kinds() -> tuple[int, ...]:
    return tuple(law.kind for law in registered())


_DISPATCH = {name: Dispatch(LAWS, name, _ARGS[name], branch, default,
                            {"rotation_slope": rotation_slope, "rotated_relative": rotated_relative,
                             "d": ROTATION_STEP}, label=f"loiter.guidance.{name}", order=_kinds)
             for name, branch, default in (("control", _control_branch, "0.0"),
                                           ("loop_rate", _loop_rate_branch, "0.0"),
                                           ("sampled", _sampled_branch, "False"))}
LAWS.freeze_when(lambda: any(d.generated for d in _DISPATCH.values()) or _jit.engine_compiled())


@overload(control, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _control(kind, p, z1, z2, z3, xt, yt, va, vl, t):
    return _DISPATCH["control"].compiled_body(kind=kind)


@overload(loop_rate, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _loop_rate(kind, p, z1, z2, z3, xt, yt, va, vl, t, u, through_estimate):
    return _DISPATCH["loop_rate"].compiled_body(kind=kind)


@overload(sampled, jit_options=_JIT_OPTIONS, prefer_literal=True)
def _sampled(kind, p):
    return _DISPATCH["sampled"].compiled_body(kind=kind)


def _rebind_hook(name: str):
    """How :func:`loiter.engine.kernels.rebind` walks through the generated dispatch: ``visit`` each
    law's functions and, if one of them changed (a custom law bound in), a new dispatcher calling
    the changed ones (compiled, or plain Python for ``compiled=False``)."""
    def hook(visit, compiled: bool):
        laws = registered()
        changed = {}
        for law in laws:
            for fn in (law.control, law.loop_rate):
                if fn is not None:
                    new = visit(fn)
                    if new is not fn:
                        changed[id(fn)] = new
        if not changed:
            return None
        fn = _DISPATCH[name].generate(laws, functions=changed)
        return numba.njit(nogil=True, **_JIT_OPTIONS)(fn) if compiled else fn

    return hook


control.rebind_calls = _rebind_hook("control")
loop_rate.rebind_calls = _rebind_hook("loop_rate")

__all__ = ["ESTIMATE_INPUTS", "LAWS", "LawKind", "TRUTH_INPUTS", "control", "loop_rate", "register", "registered",
           "sampled"]
