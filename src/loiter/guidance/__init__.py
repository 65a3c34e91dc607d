"""Guidance laws: maps from the observer's estimate (or, for full-state baselines, the truth) to a
commanded turn rate.

Every built-in law is a frozen config object (its parameters, validated) plus a compiled scalar
function of what it reads, declared once in its module with :func:`register` (a :class:`LawKind`:
kind, name, what it reads, its command and loop rate; :mod:`.contract`). :func:`control` and
:func:`loop_rate` dispatch on the law's integer kind, with compiled bodies generated from the
registered laws, and are the only places the batch engine calls a law from; :data:`Guidance`, the
scenario's ``[guidance]`` section, accepts the config of every registered law. A user's own law
is a :class:`CustomLaw`.

Inputs a law may read, all normalised (lengths in loiter radii, airspeed 1):
``z1, z2, z3`` — the estimate ``ẑ = (ρ², x~, y~)``; ``xt, yt, va, vl`` — the true moving-frame
position and velocity relative to the target (only full-state baselines may use them); ``t``.
"""

from __future__ import annotations

from .._registry import config_field
from . import smooth
from .base import LawBase
from .contract import LAWS, LawKind, control, loop_rate, register, registered
from .custom import CustomLaw
from .smooth import SmoothLaw
# baselines (docs/theory.md §11): range-only laws of (ρ, ρ') read from the estimate, and full-state laws
from . import gvf, l1, pd_like, sliding_mode, tangent, vector_field
from .gvf import GVFLaw
from .l1 import L1Law
from .pd_like import PDLikeLaw
from .sliding_mode import SlidingModeLaw
from .tangent import TangentLaw
from .vector_field import VectorFieldLaw
# time-optimal synthesis (paper §4) and the fast stabilising law
from . import fast, time_optimal
from .fast import FastLaw
from .time_optimal import TimeOptimalLaw

#: the ``[guidance]`` section: the config of a registered law, chosen by its ``law`` string
Guidance = config_field(LAWS)

__all__ = ["CustomLaw", "FastLaw", "GVFLaw", "Guidance", "L1Law", "LawBase", "PDLikeLaw", "SlidingModeLaw",
           "LAWS", "LawKind", "SmoothLaw", "TangentLaw", "TimeOptimalLaw", "VectorFieldLaw", "control", "loop_rate",
           "register", "registered"]
