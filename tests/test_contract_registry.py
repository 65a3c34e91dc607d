"""The component registries: every built-in kind declared once, duplicates refused, the closed
registries closed, and the generated dispatch calling each law with what it declares it reads."""

from __future__ import annotations

import typing

import numba
import numpy as np
import pytest

from loiter import guidance, observers, sensor, targets, vehicle, wind
from loiter._registry import ComponentKind, Registry
from loiter.guidance._util import ROTATION_STEP, rotated_relative, rotation_slope
from loiter.scenario import Scenario
from loiter.units import Normalisation

NORM = Normalisation(length=100.0, speed=20.0)
LAW_ARGS = ("z1", "z2", "z3", "xt", "yt", "va", "vl", "t")


def test_the_scenario_sections_list_the_registered_configs():
    for field, registry in (("guidance", guidance.LAWS), ("observer", observers.OBSERVERS),
                            ("target", targets.TARGETS)):
        union = typing.get_args(Scenario.model_fields[field].annotation)
        assert set(union) == set(registry.configs()), field
    assert {law.name for law in guidance.registered()} == {c.model_fields["law"].default
                                                           for c in guidance.LAWS.configs()} | {"custom"}


def test_every_registered_law_packs_its_own_kind():
    for law in guidance.registered():
        if law.config is not None:
            kind, p = law.config().pack(NORM, 1.8)
            assert kind == law.kind and p.shape == (guidance.base.N_PARAMS,), law.name


def test_every_target_kind_packs_its_kind_and_target_state_serves_it():
    configs = {"fixed": targets.FixedTarget(), "constant_velocity": targets.ConstantVelocityTarget(velocity=(3, 1)),
               "waypoints": targets.WaypointTarget(waypoints=[(0, 0), (100, 0)], speed=5.0),
               "circle": targets.CircleTarget(radius=50.0, speed=4.0)}
    for entry in targets.TARGETS:
        kind, p = configs[entry.name].pack(NORM)
        assert kind == entry.kind and isinstance(configs[entry.name], entry.config)
        got = entry.function(p, 1.5)
        assert np.all(np.isfinite(got))
        assert targets.target_state(kind, p, 1.5) == got  # the plain dispatch
        assert _compiled_target_state(kind, p, 1.5) == got  # the generated one
    assert [e.name for e in sensor.SENSORS] == list(sensor.KINDS)
    assert [e.name for e in wind.WIND_MODELS] == ["steady"] and len(vehicle.VEHICLE_MODELS) == 1


@numba.njit
def _compiled_target_state(kind, p, t):
    return targets.target_state(kind, p, t)


def test_a_registry_refuses_a_kind_or_a_name_taken_and_a_closed_one_refuses_outsiders():
    with pytest.raises(ValueError, match="target kind 0 is taken by 'fixed'"):
        targets.TARGETS.add(ComponentKind(0, "other", None, targets.target_state))
    with pytest.raises(ValueError, match="target name 'circle' is registered already"):
        targets.TARGETS.add(ComponentKind(9, "circle", None, targets.target_state))
    with pytest.raises(ValueError, match="must have kind: Literal\\['spiral'\\]"):
        targets.TARGETS.add(ComponentKind(9, "spiral", targets.CircleTarget, targets.target_state))

    @numba.njit
    def state(p, t):
        return 0.0, 0.0, 0.0, 0.0

    with pytest.raises(RuntimeError, match="vehicle model kinds are fixed"):
        vehicle.VEHICLE_MODELS.add(ComponentKind(9, "bicycle", None, state))
    with pytest.raises(ValueError, match="wind model kind 0 is taken by 'steady'"):
        wind.register(ComponentKind(0, "gusts", None, state))
    with pytest.raises(ValueError, match="must subclass loiter.wind.Wind"):
        wind.register(ComponentKind(9, "gusts", targets.CircleTarget, state))
    with pytest.raises(ValueError, match="function must be a compiled state"):
        targets.register(ComponentKind(9, "spiral", None, None))
    with pytest.raises(ValueError, match="guidance law kind 1 is taken by 'smooth'"):
        guidance.register(guidance.LawKind(1, "x", "estimate", guidance.smooth.control, ("z2",)))
    with pytest.raises(ValueError, match="observer name 'ekf' is registered already"):
        observers.register(observers.ObserverKind(5, "ekf", 3, observers.luenberger.rates))
    with pytest.raises(ValueError, match="inputs \\('va',\\) must be distinct names from"):
        guidance.register(guidance.LawKind(5, "x", "estimate", guidance.smooth.control, ("va",)))
    reg = Registry("widget", functions=("function",))
    reg.add(ComponentKind(1, "a", None, targets.target_state))
    with pytest.raises(ValueError, match="kind must be an int"):
        reg.add(ComponentKind(True, "b", None, targets.target_state))


def _direct(law, p, v, u, through):
    """What the dispatch must return for ``law``: its own functions on the inputs it declares."""
    ctl = law.control(p, *[v[n] for n in law.inputs])
    gain = through if law.reads == "estimate" else 1.0
    if law.loop_rate is not None:
        return ctl, law.loop_rate(p, *[v[n] for n in law.rate_inputs], u) * gain
    d = ROTATION_STEP
    if law.reads == "estimate":
        vm = {**v, "z2": v["z2"] - d * v["z3"], "z3": v["z3"] + d * v["z2"]}
        vp = {**v, "z2": v["z2"] + d * v["z3"], "z3": v["z3"] - d * v["z2"]}
    else:
        vm = {**v, **dict(zip(("xt", "yt", "va", "vl"), rotated_relative(v["xt"], v["yt"], v["va"], v["vl"], -d)))}
        vp = {**v, **dict(zip(("xt", "yt", "va", "vl"), rotated_relative(v["xt"], v["yt"], v["va"], v["vl"], d)))}
    um, up = law.control(p, *[vm[n] for n in law.inputs]), law.control(p, *[vp[n] for n in law.inputs])
    return ctl, rotation_slope(um, u, up) * gain


@numba.njit
def _compiled(kind, p, z1, z2, z3, xt, yt, va, vl, t, u, through):
    return (guidance.control(kind, p, z1, z2, z3, xt, yt, va, vl, t),
            guidance.loop_rate(kind, p, z1, z2, z3, xt, yt, va, vl, t, u, through))


def test_the_generated_dispatch_calls_each_law_with_what_it_declares_it_reads():
    """Compiled (generated from the registry) and plain-Python dispatch against each law's own
    functions, at random states, both loiter directions, with and without the loop through the
    estimate; the custom law's placeholder reads NaN."""
    rng = np.random.default_rng(3)
    for law in guidance.registered():
        for direction in ("ccw", "cw"):
            if law.config is None:
                p = guidance.base.base_params(1.0 if direction == "ccw" else -1.0, 1.8)
            else:
                p = law.config(direction=direction).pack(NORM, 1.8)[1]
            for _ in range(5):
                vals = rng.uniform(-3, 3, 8)
                vals[0] = abs(vals[0]) + 0.1  # ẑ1 = ρ² ≥ 0
                v = dict(zip(LAW_ARGS, vals))
                u = float(guidance.control(law.kind, p, *vals))
                through = float(rng.integers(0, 2))
                want = _direct(law, p, v, u, through)
                got_py = (u, guidance.loop_rate(law.kind, p, *vals, u, through))
                got_jit = _compiled(law.kind, p, *vals, u, through)
                if law.name == "custom":
                    assert np.isnan(want[0]) and np.isnan(got_jit[0])
                    continue
                assert np.array_equal(got_py, want) and np.array_equal(got_jit, want), law.name
    assert _compiled(12345, p, *vals, 0.0, 1.0) == (0.0, 0.0)  # an unknown kind: no command, no stiffness
