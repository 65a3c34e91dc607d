"""``loiter linearize`` for every registered observer (the moving-target lifts included): the
Jacobian through the engine's derivative has the observer's own state count, is finite at a true
equilibrium, and its kinematic block is the loiter's rotation whatever the observer."""

from __future__ import annotations

import numpy as np
import pytest

from loiter import ConfigError, Scenario, observers
from loiter.analysis.linearize import linearization

#: the observer kinds that no config class names by its ``kind`` alone (one config packs three kinds),
#: as the scenario changes that fly them
SECTIONS = {"moving_target_constant_acceleration": {"observer": {"kind": "moving_target",
                                                                 "target_model": "constant_acceleration"}},
            "moving_target_constant_jerk": {"observer": {"kind": "moving_target", "target_model": "constant_jerk",
                                                         "form": "continuous_discrete"},
                                            "sensor.kind": "squared_range", "sensor.rate": 10.0}}
#: the kinds that update at the range samples only (a sampled-data loop: no continuous Jacobian)
SAMPLED_ONLY = {"moving_target_constant_jerk"}


def _changes(entry):
    return {"observer": {"kind": entry.name}} if entry.config is not None else SECTIONS[entry.name]


def test_every_registered_observer_has_a_section():
    """A new observer kind packed by another's config must say here which section flies it."""
    for entry in observers.registered():
        sc = Scenario().replace(**_changes(entry))
        assert sc.observer.pack(sc.normalisation())[0] == entry.kind, entry.name


def test_the_continuous_discrete_form_is_refused_in_one_line():
    sc = Scenario().replace(**SECTIONS["moving_target_constant_jerk"])
    with pytest.raises(ConfigError) as exc:
        linearization(sc)
    assert str(exc.value).startswith("observer.form: ") and "\n" not in str(exc.value)


@pytest.mark.parametrize("name", [o.name for o in observers.registered() if o.name not in SAMPLED_ONLY])
def test_every_observer_linearises_at_the_loiter(name):
    entry = observers.OBSERVERS.by_name(name)
    lin = linearization(Scenario().replace(**_changes(entry)))
    n = 2 + observers.n_states(entry.kind)
    assert lin.A.shape == (n, n) and len(lin.states) == n and lin.states[:2] == ("xt", "yt")
    assert np.all(np.isfinite(lin.A))
    assert lin.residual < 1e-9  # the operating point is an equilibrium of this loop
    # x~' = u y~ + 1, y~' = -u x~ at x~ = 0, y~ = -1, u = 1 (CCW): the law reads the estimate (or, for
    # state feedback, the truth, whose gradient there is 0 for the law of [3]), not x~, y~ directly
    np.testing.assert_allclose(lin.A[:2, :2], [[0.0, 1.0], [-1.0, 0.0]], atol=1e-8)
