r"""Time-optimal synthesis of the reduced Dubins system (paper §4 and Figure 1; docs/theory.md §6).

Problem
-------
Normalised speed 1, turn radius ``r`` (``umax = 1/r``). In the moving frame of paper eq. (4)

.. math:: \dot{\tilde x} = u \tilde y + 1, \qquad \dot{\tilde y} = -u \tilde x, \qquad |u| \le 1/r,

find the minimum time ``T(x~, y~)`` to reach the counter-clockwise (CCW) loiter point ``(0, -r)``,
i.e. to join the CCW circle of radius ``r`` about the target tangentially. The clockwise (CW) loiter
is the mirror ``(x~, y~, u) -> (x~, -y~, -u)``. Scaling: ``T(x, y; r) = r T(x/r, y/r; 1)``; below
everything is normalised (``r = 1``). ``L`` means ``u = +umax``, ``R`` means ``u = -umax``, ``S``
means ``u = 0``; a word lists the arcs in the order they are flown, the last arc ends at the target.

Geometry of the arcs in the reduced plane: an L arc is a clockwise rotation at unit rate about
``(0, -1)`` (it never reaches the target), an R arc a counter-clockwise rotation at unit rate about
``(0, +1)``, an S arc the translation ``x~' = 1``. The only R arc through the target is the circle
``Γ: x~² + (y~ - 1)² = 4``; write ``R0 = |(x~, y~ + 1)|`` and ``R1 = |(x~, y~ - 1)|``.

Maximum principle (derived here, every consequence below checked numerically)
-----------------------------------------------------------------------------
With ``H = λ1 (u y~ + 1) - λ2 u x~ + 1`` the switching function is ``φ = λ1 y~ - λ2 x~``,
``|λ|`` is constant, ``λ`` rotates with the state on bang arcs and ``H = 0`` gives ``|φ| = 1 + λ1``.
Hence (i) a switch happens where ``λ1 = -1`` and ``λ ∥ (x~, y~)`` (in the world frame, where the
position costate is constant, all switching points of a path lie on one line through the target);
(ii) an interior bang arc between two switches lasts ``2π - 2γ`` with ``tan γ = y~/x~ > 0`` at the
switch that ends it, so it is longer than π; (iii) the singular arc is ``y~ = 0``, ``u = 0`` (flying
straight at the target), used only for ``x~ ≤ -√3``: at ``(-√3, 0)`` the drone turns right for
``π/3`` along ``Γ`` and merges. The L→R switches on ``Γ`` need ``y~/x~ > 0``: the arcs of ``Γ`` at
arc-time ``s ∈ (0, π/3]`` and ``s ∈ (π, 5π/3)`` before the target.

The synthesis (CCW, normalised)
-------------------------------
* ``y~ < 0`` and ``R0 ≥ 2``: **LSR**, time
  ``cw_angle((x~, y~+1) -> (-√(R0²-1), 1)) + √(R0²-1) - √3 + π/3``.
* ``y~ > 0`` and ``R1 ≥ 2``: **RSR**, time
  ``ccw_angle((x~, y~-1) -> (-√(R1²-1), -1)) + √(R1²-1) - √3 + π/3``.
* ``y~ = 0``, ``x~ ≤ -√3``: **SR** (the singular arc). ``y~ = 0``, ``x~ > √3``: LSR and RSR tie.
* Inside ``R0 < 2`` (below the axis) or ``R1 < 2`` (above it), the least of
  **LR** -- L about ``(0,-1)`` to one of the two points where that circle meets ``Γ``,
  ``y_i = (R0² - 4)/4``, ``x_i = ±√(4 - (y_i - 1)²)``, then R along ``Γ``; **RLR** -- R about
  ``(0, 1)`` to the switching curve ``C1``, L for ``τ(s)``, R along ``Γ`` for ``s``; and **R** on ``Γ``.
  ``C1`` is the image of ``P2(s) = (-2 sin s, 1 - 2 cos s) ∈ Γ`` rotated back along L by
  ``τ(s) = 2π - 2γ(s)``, ``γ = atan2(2 cos s - 1, 2 sin s)``:
  ``P1(s) = (0, -1) + 4 sin(s/2) (-cos(s/2 + 2γ), sin(s/2 + 2γ))`` for ``s ∈ (0, s*]``; its distance to
  ``(0, 1)`` decreases from 2 to ``g_min = 0.885782`` at ``s* = 0.614629`` (the apex), so the RLR
  switching time is the root of a monotone function (Newton's method from a table). The branch
  ``s > s*`` carries extremals that are never optimal.
* The RLR region is a crescent from the target up the left side of ``Γ`` to ``(-√3, 2)``, bounded by
  ``Γ``, by ``C1`` and by an overlap curve ``K`` (RLR and LR tie) that runs from ``(-√3, 2)`` to the
  apex of ``C1`` with a corner on the circle ``R0 = 2``, where the LR word changes its meeting point
  (``R0 = 2`` is a frame curve: the two LR paths tie on it).

Curves where the feedback is discontinuous: switching curves -- the singular arc, the two arcs of
``Γ`` above, ``C1``; cut (overlap) loci -- the half line ``y~ = 0, x~ > √3`` and ``K``; and the left
half of ``Γ`` (``x~ ≤ 0``), a semi-permeable curve (``f·n = x~ (1 + u)/2 ≤ 0`` for every ``u``, so no
path leaves the disk ``R1 < 2`` there) across which ``T`` itself jumps. ``T`` is lower
semicontinuous: on that half of ``Γ`` it takes the (small) outside value.

Corrections to the first sketch (docs/theory.md §6 has the corrected account)
-----------------------------------------------------------------------------
* Confirmed: the regions outside the disks, the LSR, RSR and LR closed forms, "the last arc is
  always R", the singular arc used for ``x~ ≤ -√3`` only, no straight flight along a tangent, at
  most two switchings, the half line ``y~ = 0, x~ > √3`` as a cut locus, and the HJB equation.
* Incomplete: "an R L R lens near the target". RLR is optimal on the crescent described above, which
  reaches ``(-√3, 2)`` on ``Γ``, two thirds of the way up its left side, and the sketch gave no RLR
  time; it is the ``C1`` construction above (maximum principle, point (ii)).
* Understated: "T is discontinuous at the target". ``T`` jumps across the whole left half of ``Γ``,
  e.g. ``T(-1.99, 1) = 4.96`` (RLR, inside) against ``T(-2.01, 1) = 1.58`` (RSR, outside).

Modules
-------
One idea per module; flying the law (:mod:`loiter.guidance.time_optimal`) imports
:mod:`~loiter.synthesis.feedback` only, never the two checks.

* :mod:`~loiter.synthesis.geometry` -- constants, angles, input normalisation and the RLR switching
  curve ``C1`` (the compiled scalar pieces shared by the closed form and the feedback);
* :mod:`~loiter.synthesis.closed_form` -- the synthesis above: :func:`min_time`, :func:`switching_times`,
  :func:`optimal_word`, :func:`region_map`, :func:`optimal_trajectory`;
* :mod:`~loiter.synthesis.feedback` -- the feedback ``u*``: :func:`optimal_feedback` (arrays) and its
  compiled scalar form :func:`u_star_scalar`, which the guidance law flies;
* :mod:`~loiter.synthesis.curves` -- switching curves, cut loci and the barrier, for figures;
* :mod:`~loiter.synthesis.dubins` -- independent check (a): the Dubins distance minimised over the
  merge angle, :func:`min_time_dubins`;
* :mod:`~loiter.synthesis.hjb` -- independent check (b): a semi-Lagrangian HJB solver,
  :func:`min_time_hjb`.

Every public name is also an attribute of this package (``loiter.synthesis.min_time``), imported on
first use, so that importing the package (or its feedback) does not load the checks.

Independent checks
------------------
(a) and (b) are described, with their measured agreement, in :mod:`~loiter.synthesis.dubins` and
:mod:`~loiter.synthesis.hjb`.
(c) Closed loop (tests): fixed-step RK4 of eq. (4) under :func:`u_star_scalar` from 14 starts covering
every word arrives within ``3 dt`` of the loiter point at ``T`` to within ``5 dt`` (``dt = 1e-3``; the
largest lag is chattering on the singular arc).
"""

from __future__ import annotations

import importlib

#: public name -> the module of this package that defines it
_WHERE = {
    "WORDS": "closed_form",
    "SwitchingPlan": "closed_form",
    "min_time": "closed_form",
    "optimal_word": "closed_form",
    "switching_times": "closed_form",
    "optimal_trajectory": "closed_form",
    "region_map": "closed_form",
    "switching_curves": "curves",
    "cut_locus": "curves",
    "barrier": "curves",
    "min_time_dubins": "dubins",
    "HJBSolution": "hjb",
    "min_time_hjb": "hjb",
    "optimal_feedback": "feedback",
    "u_star_scalar": "feedback",
}

__all__ = list(_WHERE)


def __getattr__(name):
    """Import the module that defines ``name`` on first use (PEP 562)."""
    try:
        module = _WHERE[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
