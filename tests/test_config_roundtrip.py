"""Every way of building a scenario round-trips exactly, for every configuration class.

Hypothesis generates valid configurations of every :class:`Frozen` class reachable from
:class:`Scenario` (each target kind, sensor, observer, guidance law, ...), writing each quantity in
one of the accepted forms (a bare SI number, an SI unit string, another unit, bare degrees for an
angle), and checks that

* the object holds the SI value of what was written (radians for angles), and its data form
  (``to_data``/``model_dump``) holds that same SI number (angles as ``"<radians> rad"``), so no
  path can read an SI number in another unit;
* every form — ``to_data``, ``model_dump`` (by name and by alias), JSON, and for whole scenarios
  ``to_dict``, ``to_toml`` (text and file), config objects, plain data holding config objects,
  ``replace`` with objects, data or dotted keys — validates back to an equal object.
"""

from __future__ import annotations

import itertools
import json
import math
import tempfile
import tomllib
import typing
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, reject, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from loiter import ConfigError, Scenario, load_scenario, scenario_from_dict
from loiter import guidance as G
from loiter import observers as O
from loiter import targets as T
from loiter._config import Frozen, _dimension, build
from loiter.scenario import Estimate, Initial, Run
from loiter.sensor import RangeSensor
from loiter.units import BARE_UNIT, UNITS, to_si
from loiter.vehicle import Vehicle
from loiter.wind import Wind

SETTINGS = settings(max_examples=100, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


# --- quantities in every accepted form -----------------------------------------------------------
class Q(typing.NamedTuple):
    """A generated input ``value`` and the SI number it must become (``exact``: to the bit)."""

    value: object
    si: float
    exact: bool


def quantity(dimension: str, lo: float, hi: float) -> st.SearchStrategy[Q]:
    """An SI value in ``[lo, hi]`` written as a bare number, an SI unit string or another unit."""
    si_unit = next(iter(UNITS[dimension]))  # the first unit of a dimension is its SI unit
    bare_is_si = UNITS[dimension][BARE_UNIT[dimension]] == 1.0

    def forms(x: float):
        out = [st.just(Q(f"{x!r} {si_unit}", x, True))]
        if bare_is_si:
            out.append(st.just(Q(x, x, True)))
            if x.is_integer() and abs(x) < 2**53:
                out.append(st.just(Q(int(x), x, True)))
        else:  # a bare angle is in degrees
            f = UNITS[dimension][BARE_UNIT[dimension]]
            out.append(st.just(Q(x / f, x / f * f, False)))
        out.append(st.sampled_from(sorted(UNITS[dimension])).map(
            lambda u: Q(f"{x / UNITS[dimension][u]!r} {u}", x / UNITS[dimension][u] * UNITS[dimension][u], False)))
        return st.one_of(out)

    return st.floats(lo, hi, allow_nan=False, allow_infinity=False).flatmap(forms)


def number(lo: float, hi: float) -> st.SearchStrategy[Q]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False).map(lambda x: Q(x, x, True))


def pair(dimension: str, lo: float, hi: float) -> st.SearchStrategy[list[Q]]:
    return st.lists(quantity(dimension, lo, hi), min_size=2, max_size=2)


def constant(value) -> st.SearchStrategy[Q]:
    return st.just(Q(value, value, True))


@st.composite
def fields(draw, required: dict, optional: dict | None = None) -> dict:
    """A dict of generated inputs: every ``required`` field, each ``optional`` one or not."""
    out = {k: draw(s) for k, s in required.items()}
    for k, s in (optional or {}).items():
        if draw(st.booleans()):
            out[k] = draw(s)
    return out


# --- one strategy per configuration class ---------------------------------------------------------
LENGTH = (-1e5, 1e5)
law_base = {"direction": st.sampled_from(["ccw", "cw"]).map(lambda d: Q(d, d, True))}
law_radius = {"radius": quantity("length", 200.0, 2000.0)}  # above the default vehicle's 109 m


def law(name, required, optional=None):
    return fields({"law": constant(name), **required}, {**law_base, **law_radius, **(optional or {})})


@st.composite
def vehicle(draw):
    limit = ({"turn_radius": quantity("length", 1.0, 500.0)} if draw(st.booleans())
             else {"bank_limit": quantity("angle", math.radians(5.0), math.radians(60.0))})
    return draw(fields({"speed": quantity("speed", 5.0, 100.0), **limit},
                       {"turn_time_constant": st.one_of(constant(0.0), quantity("time", 1e-3, 0.5)),
                        "turn_rate_limit": quantity("angular_acceleration", 0.1, 10.0)}))


@st.composite
def waypoints(draw):
    n = draw(st.integers(2, 6))
    pts = draw(st.lists(pair("length", *LENGTH), min_size=n, max_size=n))
    assume(all(a[0].si != b[0].si or a[1].si != b[1].si for a, b in itertools.pairwise(pts)))
    return Q([[p.value for p in pt] for pt in pts], [[p.si for p in pt] for pt in pts],
             all(p.exact for pt in pts for p in pt))


@st.composite
def sensor(draw):
    kind = draw(st.sampled_from(["squared_range", "range", "slant_range"]))
    out = {"kind": Q(kind, kind, True)}
    if kind == "slant_range":
        out["altitude"] = draw(quantity("length", 10.0, 1e4))
    if draw(st.booleans()):
        out["rate"] = draw(st.sampled_from([1.0, 2.0, 4.0, 5.0, 10.0, 20.0]).flatmap(lambda r: st.sampled_from(
            [Q(r, r, True), Q(f"{r!r} Hz", r, True), Q(f"{r / 1000!r} kHz", r / 1000 * 1000, False)])))
        out.update(draw(fields({}, {"noise_std": number(0.0, 10.0), "latency": st.integers(0, 5).map(
            lambda n: Q(n, n, True)), "dropout": number(0.0, 0.5)})))
        if draw(st.booleans()):
            out["outlier_fraction"] = draw(number(1e-3, 0.2))
            out["outlier_std"] = draw(number(1.0, 100.0))
    return out


def initial():
    position = st.one_of(pair("length", *LENGTH),
                         st.lists(pair("length", *LENGTH), min_size=1, max_size=4))
    heading = st.one_of(quantity("angle", -math.pi, math.pi),
                        st.lists(quantity("angle", -math.pi, math.pi), min_size=1, max_size=4))

    @st.composite
    def build_(draw):
        p, h = draw(position), draw(heading)
        rows_p = len(p) if isinstance(p[0], list) else 1
        if isinstance(h, list) and rows_p > 1 and len(h) not in (1, rows_p):
            h = h[:1]
        return {"position": p, "heading": h}

    return build_()


@st.composite
def estimate(draw):
    mode = draw(st.sampled_from(["range_only", "truth", "value"]))
    out = {"mode": Q(mode, mode, True)}
    if mode == "value":
        out["z"] = [draw(quantity("area", 0.0, 1e8)), draw(quantity("length", *LENGTH)),
                    draw(quantity("length", *LENGTH))]
    return out


@st.composite
def run(draw):
    dt = draw(st.sampled_from([0.001, 0.002, 0.005, 0.01]))
    horizon = draw(st.floats(100.0, 2000.0))
    out = {"dt": Q(dt, dt, True), "horizon": draw(st.sampled_from(
        [Q(horizon, horizon, True), Q(f"{horizon / 60!r} min", horizon / 60 * 60, False)]))}
    out.update(draw(fields({}, {
        "stride": st.integers(1, 1000).map(lambda n: Q(n, n, True)),
        "integrator": st.sampled_from(["rk4", "reference"]).map(lambda v: Q(v, v, True)),
        "rtol": number(1e-13, 1e-3), "atol": number(1e-14, 1e-3), "tolerance": number(1e-3, 0.5),
        "steady_revolutions": number(0.1, 10.0), "divergence_radius": number(1.5, 1e4),
        "seed": st.integers(0, 2**63 - 1).map(lambda n: Q(n, n, True))})))
    return out


STRATEGIES: dict[type, st.SearchStrategy[dict]] = {
    Vehicle: vehicle(),
    T.FixedTarget: fields({"kind": constant("fixed")}, {"position": pair("length", *LENGTH)}),
    T.ConstantVelocityTarget: fields({"kind": constant("constant_velocity"),
                                      "velocity": pair("speed", -30.0, 30.0)},
                                     {"position": pair("length", *LENGTH)}),
    T.WaypointTarget: fields({"kind": constant("waypoints"), "waypoints": waypoints(),
                              "speed": quantity("speed", 0.0, 30.0)},
                             {"loop": st.booleans().map(lambda b: Q(b, b, True))}),
    T.CircleTarget: fields({"kind": constant("circle"), "radius": quantity("length", 1.0, 1e4),
                            "speed": quantity("speed", -30.0, 30.0)},
                           {"center": pair("length", *LENGTH), "phase": quantity("angle", -6.0, 6.0)}),
    Wind: fields({}, {"velocity": pair("speed", -20.0, 20.0), "gust_std": quantity("speed", 0.0, 5.0),
                      "gust_time_constant": quantity("time", 0.1, 100.0)}),
    RangeSensor: sensor(),
    O.LuenbergerObserver: fields({"kind": constant("luenberger")},
                                 {"alpha": number(0.05, 30.0), "alpha_final": number(0.05, 30.0),
                                  "schedule_time": quantity("time", 0.0, 500.0)}),
    O.StateFeedback: fields({"kind": constant("state_feedback")}),
    O.SuperTwistingDifferentiator: fields({"kind": constant("differentiator")},
                                          {"lambda1": number(0.1, 5.0), "lambda2": number(0.1, 5.0),
                                           "lipschitz": number(0.1, 10.0)}),
    O.KalmanLikeObserver: fields({"kind": constant("kalman_like")},
                                 {"theta": number(0.1, 5.0), "s0": number(0.1, 5.0), "floor": number(0.01, 1.0)}),
    O.MovingTargetObserver: fields({"kind": constant("moving_target")},
                                   {"target_model": st.one_of(constant("constant_velocity"),
                                                              constant("constant_acceleration")),
                                    "frame": st.one_of(constant("body"), constant("world")),
                                    "form": st.one_of(constant("continuous"), constant("continuous_discrete")),
                                    "theta": number(0.1, 5.0), "s0": number(0.1, 5.0), "floor": number(0.0, 1.0),
                                    "gate": quantity("length", 0.0, 100.0), "w_max": number(0.05, 0.95),
                                    "weave_amplitude": number(0.0, 1.0), "weave_period": number(0.1, 10.0),
                                    "weave_below": number(0.0, 10.0), "process_noise": number(0.0, 1e-6),
                                    "range_std": quantity("length", 0.1, 10.0)}),
    O.EKFObserver: fields({"kind": constant("ekf")},
                          {"measurement_std": quantity("area", 1.0, 1e5), "measurement_period": quantity("time", 0.01, 10.0),
                           "process_std": number(0.0, 10.0), "initial_std": number(0.05, 2.0)}),
    G.SmoothLaw: law("smooth", {}, {"eps": number(0.05, 5.0), "a": number(-1.0, 0.99)}),
    G.SlidingModeLaw: law("sliding_mode", {"gamma": number(0.1, 3.0), "delta": number(0.01, 0.3)},
                          {"eps": number(0.0, 1.0)}),
    G.TangentLaw: law("tangent", {}, {"k": number(1.01, 10.0)}),
    G.PDLikeLaw: law("pd_like", {"kd": number(2.01, 10.0)}, {"kp": number(0.1, 5.0), "c": number(0.01, 1.0)}),
    G.L1Law: law("l1", {}, {"period": quantity("time", 1.0, 60.0), "damping": number(0.05, 2.0)}),
    G.VectorFieldLaw: law("vector_field", {}, {"k_theta": number(0.1, 10.0)}),
    G.GVFLaw: law("gvf", {}, {"k_e": number(0.1, 10.0), "k_n": number(0.1, 10.0)}),
    G.TimeOptimalLaw: law("time_optimal", {}, {"delta": number(0.0, 0.5)}),
    G.FastLaw: law("fast", {"rate": number(1.5, 5.0), "rate_fast": number(5.0, 10.0)},
                   {"offset": number(0.001, 0.02), "turn_in": number(1.0, 4.0), "behind_gain": number(0.0, 1.99)}),
    Initial: initial(),
    Estimate: estimate(),
    Run: run(),
}


def _reachable(tp, seen: set) -> set:
    """The :class:`Frozen` classes reachable from the type ``tp`` through its fields."""
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        if tp in seen:
            return seen
        if tp is not Scenario:
            seen.add(tp)
        for f in tp.model_fields.values():
            _reachable(f.annotation, seen)
        return seen
    for a in typing.get_args(tp):
        _reachable(a, seen)
    return seen


def test_every_config_class_has_a_strategy():
    reachable = _reachable(Scenario, set())
    assert all(issubclass(c, Frozen) for c in reachable)
    assert reachable == set(STRATEGIES), reachable ^ set(STRATEGIES)


# --- the checks -----------------------------------------------------------------------------------
def _inputs(data: dict) -> dict:
    def value(q):
        return [value(x) for x in q] if isinstance(q, list) else q.value
    return {k: value(q) for k, q in data.items()}


def _close(got, q) -> bool:
    if isinstance(q, list):
        return len(got) == len(q) and all(_close(g, x) for g, x in zip(got, q))
    if isinstance(q, Q) and isinstance(q.si, list):
        return _close(got, [Q(v, s, q.exact) for v, s in zip(q.value, q.si)])
    if isinstance(got, (list, tuple)):
        return False
    return got == q.si if q.exact else got == pytest.approx(q.si, rel=1e-12, abs=1e-300)


def _field(cls, key: str) -> str:
    return next(n for n, f in cls.model_fields.items() if (f.alias or n) == key)


def _si_in_data(obj: Frozen) -> None:
    """The data form holds the object's SI numbers: bare for SI dimensions, ``"<r> rad"`` for angles."""
    data = obj.to_data()
    for name, info in type(obj).model_fields.items():
        value, key = getattr(obj, name), info.alias or name
        dim = _dimension(info.metadata, info.annotation)
        if value is None or info.exclude:  # unset, or a default tag the data leaves out (wind.kind)
            assert key not in data
            continue
        written = data[key]
        if dim is None:
            continue
        flat_v = _flatten(value)
        flat_w = _flatten(written)
        assert len(flat_v) == len(flat_w)
        for v, w in zip(flat_v, flat_w):
            if dim in ("angle", "angular_rate", "angular_acceleration"):
                assert isinstance(w, str) and w.endswith((" rad", " rad/s", " rad/s^2")), (key, w)
                assert to_si(w, dim, key) == v
            else:
                assert isinstance(w, float) and w == v, (key, w, v)


def _flatten(v) -> list:
    return [x for e in v for x in _flatten(e)] if isinstance(v, (list, tuple)) else [v]


def _all_forms_equal(cls, obj) -> None:
    assert cls.model_validate(obj.to_data()) == obj
    assert cls.model_validate(obj.model_dump()) == obj
    assert cls.model_validate(obj.model_dump(by_alias=True)) == obj
    assert cls.model_validate(json.loads(json.dumps(obj.to_data()))) == obj
    assert cls.model_validate_json(obj.model_dump_json(by_alias=True)) == obj
    assert cls.model_validate(cls.model_validate(obj.to_data()).to_data()).to_data() == obj.to_data()


@pytest.mark.parametrize("cls", list(STRATEGIES), ids=lambda c: c.__name__)
@SETTINGS
@given(data=st.data())
def test_config_class_round_trips_every_form(cls, data):
    generated = data.draw(STRATEGIES[cls])
    try:
        obj = build(cls, _inputs(generated))
    except ConfigError as exc:  # the fast law's capture-zone conditions couple its parameters
        if cls is G.FastLaw and ("capture zone" in str(exc) or "turn_in" in str(exc)):
            reject()
        raise
    for key, q in generated.items():
        assert _close(getattr(obj, _field(cls, key)), q), (key, q, getattr(obj, _field(cls, key)))
    _si_in_data(obj)
    _all_forms_equal(cls, obj)


# --- whole scenarios ------------------------------------------------------------------------------
_SECTIONS = {"vehicle": [Vehicle], "target": [T.FixedTarget, T.ConstantVelocityTarget, T.WaypointTarget, T.CircleTarget],
             "wind": [Wind], "sensor": [RangeSensor],
             "observer": [O.LuenbergerObserver, O.StateFeedback, O.SuperTwistingDifferentiator,
                          O.KalmanLikeObserver, O.EKFObserver, O.MovingTargetObserver],
             "guidance": [G.SmoothLaw, G.SlidingModeLaw, G.TangentLaw, G.PDLikeLaw, G.L1Law, G.VectorFieldLaw,
                          G.GVFLaw, G.TimeOptimalLaw, G.FastLaw],
             "initial": [Initial], "estimate": [Estimate], "run": [Run]}


#: Whole scenarios leave out the EKF: its RK4 step check (a Riccati integration, outside the
#: configuration code) is slow, and fails ("Singular matrix", overflow warnings, step limits of
#: 1e-16 s) for some vehicles and loiter radii; its own data forms are checked class by class above,
#: and a scenario carries every observer through the same code.
_SCENARIO_CLASSES = {c for cs in _SECTIONS.values() for c in cs} - {O.EKFObserver}


def test_scenario_sections_cover_every_class():
    assert {c for cs in _SECTIONS.values() for c in cs} == set(STRATEGIES)


@st.composite
def scenario(draw) -> Scenario:
    data = {}
    for section, classes in _SECTIONS.items():
        if draw(st.booleans()) or section in ("guidance", "observer", "target"):
            classes = [c for c in classes if c in _SCENARIO_CLASSES]
            data[section] = _inputs(draw(st.sampled_from(classes).flatmap(lambda c: STRATEGIES[c])))
    text = st.text(max_size=20)
    data["name"] = draw(text)
    data["description"] = draw(text)
    try:
        return scenario_from_dict(data)
    except ConfigError as exc:  # the checks across sections may refuse a combination: only those
        if str(exc).startswith(("guidance.radius (", "run.dt (", "observer.form: 'continuous_discrete' updates")):
            reject()
        raise


@SETTINGS
@given(sc=scenario())
def test_scenario_round_trips_every_form(sc):
    sections = list(_SECTIONS)
    # plain data, TOML text and file, JSON
    assert scenario_from_dict(sc.to_dict()) == sc
    assert scenario_from_dict(tomllib.loads(sc.to_toml())) == sc
    assert scenario_from_dict(json.loads(json.dumps(sc.to_dict()))) == sc
    assert Scenario.model_validate(sc.model_dump()) == sc
    assert Scenario.model_validate_json(sc.model_dump_json(by_alias=True)) == sc
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.toml"
        path.write_text(sc.to_toml(), encoding="utf-8")
        assert load_scenario(path) == sc
    # config objects, and plain data holding config objects
    named = {"name": sc.name, "description": sc.description}
    objects = {s: getattr(sc, s) for s in sections}
    assert Scenario(**named, **objects) == sc
    mixed = {s: (getattr(sc, s) if i % 2 else getattr(sc, s).to_data()) for i, s in enumerate(sections)}
    assert scenario_from_dict({**named, **mixed}) == sc
    # replace: with objects, with their data, with dotted keys (in any order of the arguments)
    assert Scenario().replace(**named, **objects) == sc
    assert Scenario().replace(**named, **{s: getattr(sc, s).to_data() for s in sections}) == sc
    dotted = {f"{s}.{k}": v for s in sections for k, v in getattr(sc, s).to_data().items()}
    assert sc.replace(**dotted) == sc
    assert Scenario().replace(**dict(reversed(list(dotted.items()))), **named, **objects) == sc
    # a second trip changes nothing
    assert scenario_from_dict(tomllib.loads(scenario_from_dict(tomllib.loads(sc.to_toml())).to_toml())).to_toml() \
        == sc.to_toml()


# --- the reported case, and replace's rules -------------------------------------------------------
def test_replace_with_a_vehicle_object_keeps_its_bank_limit():
    sc = Scenario().replace(vehicle=Vehicle(speed="50 mph", bank_limit="25 deg"))
    assert sc.vehicle.bank_limit == math.radians(25.0)
    assert sc.loiter_radius == pytest.approx(22.352**2 / (9.80665 * math.tan(math.radians(25.0))), rel=1e-14)
    assert sc.loiter_radius == pytest.approx(109.25, abs=0.01)
    assert sc == Scenario()


def test_model_dump_writes_angles_in_radians_with_their_unit():
    v = Vehicle(speed=20.0, bank_limit=30.0, turn_rate_limit="10 deg/s^2")
    assert v.model_dump()["bank_limit"] == f"{math.radians(30.0)!r} rad"
    assert v.model_dump()["turn_rate_limit"] == f"{math.radians(10.0)!r} rad/s^2"
    assert v.model_dump()["speed"] == 20.0
    assert Vehicle.model_validate(v.model_dump()) == v
    assert Initial(heading=[10.0, "1 rad"]).to_data()["heading"] == [f"{math.radians(10.0)!r} rad", "1.0 rad"]


def test_section_then_field_whatever_the_argument_order():
    v = Vehicle(speed=20.0, turn_radius=100.0)
    a = Scenario().replace(vehicle=v, **{"vehicle.turn_time_constant": 0.2})
    b = Scenario().replace(**{"vehicle.turn_time_constant": 0.2}, vehicle=v)
    assert a == b and a.vehicle.turn_time_constant == 0.2 and a.vehicle.turn_radius == 100.0


def test_dotted_keys_index_lists_and_refuse_bad_paths():
    sc = Scenario().replace(**{"target": {"kind": "constant_velocity", "velocity": [1.0, 2.0]},
                               "target.velocity.1": "3 kt"})
    assert sc.target.velocity == (1.0, 3.0 * (1852.0 / 3600.0))
    with pytest.raises(ConfigError, match=r"^run\.horizon\.x: run\.horizon is a value, not a section$"):
        Scenario().replace(**{"run.horizon.x": 1.0})
    with pytest.raises(ConfigError, match=r"^initial\.position\.5: no entry 5 in a list of 2$"):
        Scenario().replace(**{"initial.position.5": 1.0})


def test_circle_phase_is_an_angle():
    t = T.CircleTarget(radius=100.0, speed=5.0, phase=90.0)
    assert t.phase == math.radians(90.0)
    assert T.CircleTarget(radius=100.0, speed=5.0, phase="0.5 rad").phase == 0.5


@pytest.mark.parametrize("text", ["tab\there", "line\nbreak", 'quote " and \\ backslash', "del\x7f", "nul\x00",
                                  "ünïcødé ✈", "\x1b[31m"])
def test_names_with_any_characters_survive_toml(text):
    sc = Scenario().replace(name=text, description=text)
    assert scenario_from_dict(tomllib.loads(sc.to_toml())) == sc


# --- integer and float bounds ---------------------------------------------------------------------
@pytest.mark.parametrize("key, value, lo", [
    ("run.stride", 2**64, 1), ("run.stride", 2**63, 1), ("run.seed", 2**63, 0), ("run.seed", -1, 0),
    ("sensor.latency", 2**70, 0), ("run.stride", True, 1), ("run.stride", 0, 1)])
def test_integers_beyond_64_bits_are_refused_with_the_range(key, value, lo):
    over = {key: value, "sensor.rate": 1.0} if key.startswith("sensor") else {key: value}
    with pytest.raises(ConfigError) as info:
        Scenario().replace(**over)
    assert str(info.value) == f"{key}: must be an integer in [{lo}, 9223372036854775807] (got {value!r})"


def test_integer_bounds_are_accepted_at_their_edge():
    assert Scenario().replace(**{"run.seed": 2**63 - 1}).run.seed == 2**63 - 1
    assert Scenario().replace(**{"run.stride": 20000}).run.stride == 20000  # 1000 s / 0.05 s
    assert Scenario().replace(**{"run.stride": 10.0}).run.stride == 10  # a whole float is a whole number


def test_integers_from_toml_beyond_64_bits_are_refused(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[run]\nstride = 123456789012345678901234567890\n")
    with pytest.raises(ConfigError, match=r"^run\.stride: must be an integer in \[1, 9223372036854775807\]"):
        load_scenario(path)


def test_stride_at_most_the_step_count_and_steps_below_2_63():
    with pytest.raises(ConfigError, match=r"^run: stride \(20001\) must be at most the number of steps in the "
                                          r"horizon \(20000 = horizon / dt\)$"):
        Scenario().replace(**{"run.stride": 20001})
    with pytest.raises(ConfigError, match=r"^run: horizon / dt .* must be below 2\*\*63 steps$"):
        Scenario().replace(**{"run.horizon": 1e300, "run.dt": 1e-300})


@pytest.mark.parametrize("key", ["sensor.noise_std", "run.atol", "run.divergence_radius", "run.steady_revolutions",
                                 "observer.alpha", "guidance.eps"])
@pytest.mark.parametrize("value", [math.inf, math.nan])
def test_no_float_field_takes_inf_or_nan(key, value):
    over = {key: value, "sensor.rate": 1.0} if key.startswith("sensor") else {key: value}
    with pytest.raises(ConfigError, match=rf"^{key.replace('.', '[.]')}: Input should be a finite number"):
        Scenario().replace(**over)


@pytest.mark.parametrize("vehicle", [{"speed": 1e300, "bank_limit": 20.0}, {"speed": 1e-300, "bank_limit": 20.0}])
def test_vehicle_whose_turn_radius_overflows_is_refused(vehicle):
    with pytest.raises(ConfigError, match=r"^vehicle: speed \(1e[-+]300 m/s\) and the turn limit give a minimum "
                                          r"turn radius of (inf|0) m: .* must be finite and > 0$"):
        Scenario().replace(vehicle=vehicle)


def test_step_longer_than_rk4_can_turn_is_refused():
    # unit vehicle: R/v = 1 s, so the bound is 2*sqrt(2) s
    unit = {"vehicle": {"speed": 1.0, "turn_radius": 1.0}, "run.horizon": 100.0}
    Scenario().replace(**unit, **{"run.dt": 2.8, "observer": {"kind": "state_feedback"}})
    with pytest.raises(ConfigError, match=r"^run\.dt \(2\.83 s\) must be below 2\*sqrt\(2\) R/v = 2\.828 s"):
        Scenario().replace(**unit, **{"run.dt": 2.83, "observer": {"kind": "state_feedback"}})
    with pytest.raises(ConfigError, match=r"^run\.dt \(0\.05 s\) must be below 2\*sqrt\(2\) R/v"):
        Scenario().replace(vehicle={"speed": 22.0, "turn_radius": 1e-300})


def test_turn_lag_is_zero_or_at_least_a_microsecond():
    assert Scenario().replace(**{"vehicle.turn_time_constant": 0.0}).vehicle.turn_time_constant == 0.0
    with pytest.raises(ConfigError, match=r"^vehicle\.turn_time_constant: must be 0 \(no lag\) or at least 1e-06 s"):
        Scenario().replace(**{"vehicle.turn_time_constant": 1e-310})
