"""The products' contract: typed results read back strictly, one registry of steps, a product added
from outside the package runs in ``reproduce`` and its number appears on the report; the failure-
aware quantile; the command line and the reproduce step call the same function."""

from __future__ import annotations

import json
import math
import shlex
from dataclasses import dataclass

import numpy as np
import pytest

import loiter.products as products
from loiter.analysis.quantile import failure_quantile
from loiter.products import Numbers, Product, Section, Step
from loiter.products.basin import BasinNumbers
from loiter.products.flights import FlightNumbers
from loiter.products.synthesis import DubinsCheck, dubins_check
from loiter.reproduce import STEP_NAMES, Settings, reproduce


@dataclass(frozen=True)
class ToyNumbers(Numbers):
    answer: float
    label: str


def _toy_step(ctx, rec):
    rec["command"] = shlex.join(["loiter", "toy", "--out", ctx.sub("toy")])
    (ctx.out / "toy").mkdir(parents=True, exist_ok=True)
    (ctx.out / "toy" / "toy.txt").write_text("42")
    rec["outputs"] = ["toy/toy.txt"]
    return ToyNumbers(answer=41.987654, label="toy <b>")


class ToyProduct(Product):
    steps = (Step("toy", "A toy result", _toy_step, lambda s: "toy size 3"),)
    results = {"toy": ToyNumbers}
    sections = (Section(15, """
<section id="toy"><h2>Toy</h2>{{ page.status_note("toy") }}
{% if r.toy %}<p>The answer is <b>{{ r.toy.answer | fmt(4) }}</b> ({{ r.toy.label }}).</p>{% endif %}
</section>"""),)


def test_a_product_added_from_outside_runs_and_is_rendered(tmp_path, monkeypatch):
    monkeypatch.setattr(products, "PRODUCTS", (*products.PRODUCTS, ToyProduct))
    m = reproduce(tmp_path, only=["toy"], progress=False)
    (s,) = m["steps"]
    assert s["status"] == "ok" and s["numbers"] == {"answer": 41.987654, "label": "toy <b>"}
    assert s["sizes"]["used"] == "toy size 3"
    page = (tmp_path / "report.html").read_text()
    assert "The answer is <b>41.99</b> (toy &lt;b&gt;)." in page  # from the typed result, escaped
    assert page.index('<section id="synthesis">') < page.index('<section id="toy">') < page.index(
        '<section id="flights">')
    assert "toy" not in STEP_NAMES  # the package's own list is unchanged


def test_two_steps_of_one_name_are_refused(monkeypatch):
    class Again(ToyProduct):
        pass

    monkeypatch.setattr(products, "PRODUCTS", (*products.PRODUCTS, ToyProduct, Again))
    with pytest.raises(ValueError, match="step name\\(s\\) toy defined twice"):
        products.steps()


def test_numbers_are_read_back_strictly():
    d = DubinsCheck(dubins_max_abs_dT=1e-15, dubins_points=3, dubins_check_time_s=0.1)
    assert DubinsCheck.from_json(json.loads(json.dumps(d.to_json()))) == d
    with pytest.raises(ValueError, match=r"missing: dubins_points; unknown: none"):
        DubinsCheck.from_json({"dubins_max_abs_dT": 0.0, "dubins_check_time_s": 0.1})
    with pytest.raises(ValueError, match=r"missing: none; unknown: extra"):
        DubinsCheck.from_json({**d.to_json(), "extra": 1})


def test_a_report_from_incomplete_numbers_is_an_error(tmp_path):
    from loiter.report import render_report

    rec = {"name": "basin", "title": "b", "status": "ok", "command": "x", "params": {}, "outputs": [],
           "numbers": {"alphas": [1.0]}, "tables": {}, "wall_time_s": 0.1}
    with pytest.raises(ValueError, match="BasinNumbers: numbers do not match the fields"):
        render_report({"steps": [rec]}, tmp_path)


def test_every_step_has_a_typed_result():
    typed = {name: kind for p in products.PRODUCTS for name, kind in p.results.items()}
    tabular = {"laws", "compare"}
    assert set(typed) | tabular == set(STEP_NAMES)
    assert typed["figure2"] is FlightNumbers and typed["basin"] is BasinNumbers


def test_failure_quantile():
    x = np.array([3.0, 1.0, 2.0, np.inf, np.nan])
    assert failure_quantile(x, 0.5) == 3.0  # the failures sort last: 1, 2, 3, inf, inf
    assert failure_quantile(x, 0.0) == 1.0
    assert failure_quantile(x, 0.6) == math.inf  # between 3 and a failure
    assert failure_quantile(np.array([1.0, 2.0]), 0.25) == pytest.approx(1.25)
    assert failure_quantile(np.array([]), 0.5) != failure_quantile(np.array([]), 0.5)  # NaN
    rng = np.random.default_rng(1)
    y = rng.random(101)
    for q in (0.1, 0.5, 0.9):
        assert failure_quantile(y, q) == pytest.approx(np.quantile(y, q), rel=1e-14)


def test_synthesis_command_and_step_share_the_check(tmp_path):
    from click.testing import CliRunner

    from loiter.cli import main

    res = CliRunner().invoke(main, ["synthesis", "--out", str(tmp_path / "s"), "-n", "51", "--check", "50"])
    assert res.exit_code == 0, res.output
    check = dubins_check(50)
    assert f"max |dT| = {check.dubins_max_abs_dT:.2e} (R/v)" in res.output
    m = reproduce(tmp_path / "r", only=["figure1"], progress=False,
                  settings=Settings.for_mode(True, synthesis_n=51, dubins_points=50))
    assert m["steps"][0]["numbers"]["dubins_max_abs_dT"] == check.dubins_max_abs_dT
    assert m["steps"][0]["command"].startswith("loiter synthesis ") and "--check 50" in m["steps"][0]["command"]


def test_a_table_checks_its_shape():
    from loiter.document import Table

    with pytest.raises(ValueError, match="row 1 has 1 cells, not 2"):
        Table("t", ("a", "b"), (("1", "2"), ("3",)))
    with pytest.raises(ValueError, match="align must give one of"):
        Table("t", ("a", "b"), (), ("left",))
