"""The flight figure drawn in a forked process (loiter.figures.flight.FlightFigureProcess): the
same file as drawn in-process, its errors raised in the parent, a cancelled one leaves nothing."""

from __future__ import annotations

import os

import pytest

from loiter import Scenario, simulate
from loiter.figures.flight import FlightFigureProcess, save_flight

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="the platform cannot fork")


@pytest.fixture(scope="module")
def ds():
    return simulate(Scenario().replace(**{"run.horizon": "60 s"}))


def test_the_forked_figure_is_the_same_file(ds, tmp_path):
    here = save_flight(ds, tmp_path / "here")
    p = FlightFigureProcess(tmp_path / "there")
    p.draw(ds)
    there = p.wait()
    assert there == tmp_path / "there" / "flight.png"
    assert there.read_bytes() == here.read_bytes()


def test_an_error_in_the_child_is_raised_here(ds, tmp_path):
    p = FlightFigureProcess(tmp_path, run=5)  # the dataset has one run
    p.draw(ds)
    with pytest.raises(RuntimeError, match="flight figure was not drawn: IndexError"):
        p.wait()
    assert not (tmp_path / "flight.png").exists()


def test_a_cancelled_figure_writes_nothing(tmp_path):
    p = FlightFigureProcess(tmp_path / "none")
    p.cancel()
    assert not (tmp_path / "none").exists()
