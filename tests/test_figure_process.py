"""The flight figure drawn in a forked process (loiter.figures.flight.FlightFigureProcess): the
same file as drawn in-process, its errors raised in the parent, a cancelled one leaves nothing."""

from __future__ import annotations

import os

import numpy as np
import pytest

from loiter import Scenario, simulate
from loiter.figures.flight import FlightFigureProcess, flight_arrays, save_flight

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
    (tmp_path / "a-file").write_text("")
    p = FlightFigureProcess(tmp_path / "a-file")  # not a folder: the child cannot write there
    p.draw(ds)
    with pytest.raises(RuntimeError, match="flight figure was not drawn: FileExistsError"):
        p.wait()


def test_the_figure_draws_from_numpy_arrays_alone(ds, tmp_path):
    """What the child gets (no xarray object): the same file as from the dataset."""
    arrays = flight_arrays(ds, 0)
    assert all(type(v) is np.ndarray for k, v in vars(arrays).items() if k != "attrs")
    assert save_flight(arrays, tmp_path / "a").read_bytes() == save_flight(ds, tmp_path / "b").read_bytes()
    with pytest.raises(IndexError, match="run 1 is out of range"):
        flight_arrays(ds, 1)


def test_a_cancelled_figure_writes_nothing(tmp_path):
    p = FlightFigureProcess(tmp_path / "none")
    p.cancel()
    assert not (tmp_path / "none").exists()
