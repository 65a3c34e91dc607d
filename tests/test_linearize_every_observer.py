"""``loiter linearize`` for every registered observer (the moving-target lifts included): the
Jacobian through the engine's derivative has the observer's own state count, is finite at a true
equilibrium, and its kinematic block is the loiter's rotation whatever the observer."""

from __future__ import annotations

import numpy as np
import pytest

from loiter import Scenario, observers
from loiter.analysis.linearize import linearization

#: the observer kinds that no config class names by its ``kind`` alone (one config packs two kinds)
SECTIONS = {"moving_target_constant_acceleration": {"kind": "moving_target", "target_model": "constant_acceleration"}}


def _section(entry):
    return {"kind": entry.name} if entry.config is not None else SECTIONS[entry.name]


def test_every_registered_observer_has_a_section():
    """A new observer kind packed by another's config must say here which section flies it."""
    for entry in observers.registered():
        sc = Scenario().replace(observer=_section(entry))
        assert sc.observer.pack(sc.normalisation())[0] == entry.kind, entry.name


@pytest.mark.parametrize("name", [o.name for o in observers.registered()])
def test_every_observer_linearises_at_the_loiter(name):
    entry = observers.OBSERVERS.by_name(name)
    lin = linearization(Scenario().replace(observer=_section(entry)))
    n = 2 + observers.n_states(entry.kind)
    assert lin.A.shape == (n, n) and len(lin.states) == n and lin.states[:2] == ("xt", "yt")
    assert np.all(np.isfinite(lin.A))
    assert lin.residual < 1e-9  # the operating point is an equilibrium of this loop
    # x~' = u y~ + 1, y~' = -u x~ at x~ = 0, y~ = -1, u = 1 (CCW): the law reads the estimate (or, for
    # state feedback, the truth, whose gradient there is 0 for the law of [3]), not x~, y~ directly
    np.testing.assert_allclose(lin.A[:2, :2], [[0.0, 1.0], [-1.0, 0.0]], atol=1e-8)
