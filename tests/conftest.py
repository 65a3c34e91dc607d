"""Shared fixtures of the core test suite.

Two kinds of scenario are used:

* ``unit_scenario(...)``: a vehicle with airspeed 1 m/s and turn radius 1 m, so that the loiter
  radius is R = 1 m and the time scale R/v = 1 s: every SI number in the scenario *is* the
  normalised number of the models (docs/theory.md §1). Positions are in loiter radii, times in R/v.
* ``hale``: the default scenario (the paper's HALE example, R = 109.25 m, R/v = 4.888 s), for the
  checks that must also hold through the physical-unit scaling.

Horizons are short so that the whole suite stays fast; the compiled kernels are cached on disk
after their first compilation.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from loiter import Scenario

# no background compiles of fixed-kinds kernels from the suite (tests/test_kernel_policy.py turns it on)
os.environ.setdefault("LOITER_BACKGROUND_COMPILE", "0")

#: A vehicle for which SI and normalised units coincide.
UNIT_VEHICLE = {"speed": 1.0, "turn_radius": 1.0}

#: Starts (normalised positions, headings in degrees) used by several trajectory tests: inside and
#: outside the circle, target on either side, behind and ahead.
STARTS = [((-3.0, 2.0), 0.0), ((4.0, -1.0), 57.0), ((0.5, 0.5), 115.0), ((-8.0, -6.0), 172.0),
          ((6.0, 6.0), -57.0)]


def _unit_scenario(**over) -> Scenario:
    base = {"vehicle": UNIT_VEHICLE, "run.horizon": 10.0, "run.dt": 0.01, "run.stride": 1,
            "initial.position": [-3.0, 2.0], "initial.heading": 0.0}
    base.update(over)
    return Scenario().replace(**base)


@pytest.fixture
def unit_scenario():
    """Builder ``unit_scenario(**dotted_overrides) -> Scenario`` with R = 1 m, v = 1 m/s."""
    return _unit_scenario


@pytest.fixture
def starts():
    """``(positions [list of [x, y]], headings [deg])`` of :data:`STARTS`, for a batch run."""
    return [list(p) for p, _ in STARTS], [h for _, h in STARTS]


@pytest.fixture
def hale():
    """The default scenario (the paper's HALE example)."""
    return Scenario()


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)
