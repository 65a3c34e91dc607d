"""Products: one module per result that ``loiter reproduce`` runs and its report shows.

A product module holds

* the **function** that makes the result (simulate/sweep/tabulate, write its files) — the same one
  its ``loiter`` sub-command calls, so the command and the reproduce step cannot drift apart;
* its **typed result**: a frozen dataclass of key numbers (:class:`Numbers`, stored as the step's
  ``numbers`` in ``manifest.json`` and read back by the report) or a dataset with a
  :class:`~loiter.document.Document` of prose and tables;
* one or more reproduce **steps** (:class:`Step`: the record of the command, parameters, seeds and
  outputs, and the sizes that produced the numbers);
* its **report sections** and summary **claims** (:class:`Section`, :class:`Claim`): Jinja
  templates rendered with ``page`` (:class:`loiter.report.Page`) and ``r`` (step name -> typed result).

:data:`PRODUCTS` lists them in the order their steps run. Adding a result is one new module with a
:class:`Product` subclass, plus its line in :data:`PRODUCTS` (docs/reproduce.md shows an example).
"""

from __future__ import annotations

from ._base import Claim, Context, Numbers, Product, Section, Step, StepSkipped
from .aircraft import SixDofProduct
from .basin import BasinProduct
from .disturbance import DisturbanceProduct
from .flights import FlightsProduct
from .linearisation import LinearisationProduct
from .moving_target import MovingTargetProduct
from .synthesis import SynthesisProduct
from .tables import CompareProduct, LawsProduct

__all__ = ["PRODUCTS", "BasinProduct", "Claim", "CompareProduct", "Context", "DisturbanceProduct", "FlightsProduct",
           "LawsProduct", "LinearisationProduct", "MovingTargetProduct", "Numbers", "Product", "Section",
           "SixDofProduct", "Step", "StepSkipped", "SynthesisProduct", "steps"]

#: every product, in the order its steps run (a step may need an earlier step's files)
PRODUCTS: tuple[type[Product], ...] = (
    SynthesisProduct,
    FlightsProduct,
    BasinProduct,
    LinearisationProduct,
    DisturbanceProduct,
    LawsProduct,
    CompareProduct,
    MovingTargetProduct,
    SixDofProduct,
)


def steps() -> tuple[Step, ...]:
    """Every step of every product, in order; refuses two steps of the same name."""
    out = tuple(s for p in PRODUCTS for s in p.steps)
    names = [s.name for s in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"products: step name(s) {', '.join(dup)} defined twice")
    return out
