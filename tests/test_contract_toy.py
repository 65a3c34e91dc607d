"""A guidance law, an observer, a target and a wind field added from outside the package, through
the public contract only (``loiter.guidance.register`` / ``LawKind``, ``loiter.observers.register``
/ ``ObserverKind``, ``loiter.targets.register`` and ``loiter.wind.register`` / ``ComponentKind``): no
other file is edited.

* the toy law: a proportional law on the estimate's ``ẑ2 = x~``, ``u = σ sat(1 + k ẑ2, umax)``
  (with ``V = x̄² + ȳ²`` of docs/theory.md §4, ``V' = 2 x̄ (1 - u) = -2k x̄²`` where unsaturated);
* the toy observer: the paper's observer, eq. (8), with one extra decoupled state ``q' = -a q``, a
  decaying bias on its output ``ẑ2`` (so the fourth state is seen by the law and in the recording);
* the toy target: a slow weave, ``(x0 + vx t, y0 + a sin(ω t))``;
* the toy wind: a gust field, ``w(x, y, t) = a (sin(k y + ω t), cos(k x))``, varying in space and time;
* the toy range sensor's measurement model: ``m = ln ρ`` (its noise in nepers), ``s = exp(2m)``.

The components are registered in a child process (:func:`register_toys`): a registration keys
the compiled-kernel cache of the process that makes it, and the suite's own processes keep theirs.
The child flies the toy pair (in still air and in the toy wind) in :func:`loiter.simulate` and in
the fixed-kinds kernel (:func:`loiter.engine.kernel_for`); the parent integrates the same equations
with SciPy.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import ClassVar, Literal

import numba
import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict, Field
from scipy.integrate import solve_ivp

import loiter
from loiter import guidance, observers
from loiter.wind import Wind

HERE = Path(__file__).resolve().parent

TOY_LAW, TOY_OBSERVER, TOY_TARGET, TOY_WIND, TOY_SENSOR = 77, 78, 75, 74, 73


# --- the toy law -----------------------------------------------------------------------------

class ToyProportionalLaw(guidance.LawBase):
    """``u = σ sat(1 + gain ẑ2, umax)``."""

    law: Literal["toy_proportional"] = "toy_proportional"
    gain: float = Field(1.5, gt=0.0)

    def pack(self, norm, umax):
        p = self.base_params(umax)
        p[4] = self.gain
        return TOY_LAW, p


@numba.njit
def toy_control(p, z2):
    return p[0] * min(max(1.0 + p[4] * z2, -p[2]), p[2])


# --- the toy observer ------------------------------------------------------------------------

class ToyObserver(BaseModel):
    """The paper's observer (gain ``K = (α, 2, 0)``) and a decoupled bias ``q' = -decay q`` on its
    ``ẑ2``, starting at ``bias0``."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    kind: Literal["toy_biased"] = "toy_biased"
    alpha: float = Field(3.0, gt=0.0)
    decay: float = Field(0.5, gt=0.0)
    bias0: float = 0.4

    n_states: ClassVar[int] = 4

    def pack(self, norm):
        p = np.zeros(observers.N_PARAMS)
        p[0], p[1] = self.alpha, self.decay
        return TOY_OBSERVER, p

    def initial_state(self, zhat0):
        zhat0 = np.asarray(zhat0, float)
        return np.concatenate([zhat0, np.full(zhat0.shape[:-1] + (1,), self.bias0)], axis=-1)

    def stiffness(self, umax, norm=None):
        lam = [np.linalg.eigvals(np.array([[-self.alpha, 2.0, 0.0], [-2.0, 0.0, u], [0.0, -u, 0.0]]))
               for u in np.linspace(-umax, umax, 9)]
        return np.concatenate(lam + [np.array([-self.decay])])


@numba.njit
def toy_rates(p, e, s, u, t):
    innov = e[0] - s
    return (2.0 * e[1] - p[0] * innov, u * e[2] + 1.0 - 2.0 * innov, -u * e[1], -p[1] * e[3])


@numba.njit
def toy_estimate(p, e):
    return e[0], e[1] + e[3], e[2]


@numba.njit
def toy_stiffness(p, e, u, t):
    return max(p[0], abs(u), p[1]) + 2.0


# --- the toy target --------------------------------------------------------------------------

class ToyWeavingTarget(BaseModel):
    """``(vx t, amplitude sin(omega t))`` from the origin [m, m/s, rad/s]."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    kind: Literal["toy_weave"] = "toy_weave"
    vx: float = 0.05
    amplitude: float = 0.5
    omega: float = 0.1

    def pack(self, norm):
        from loiter import targets

        p = np.zeros(targets.N_PARAMS)
        p[0], p[1], p[2] = self.vx / norm.speed, self.amplitude / norm.length, self.omega * norm.time
        return TOY_TARGET, p

    def speed(self):
        return float(np.hypot(self.vx, self.amplitude * self.omega))


@numba.njit
def toy_target_state(p, t):
    return p[0] * t, p[1] * np.sin(p[2] * t), p[0], p[1] * p[2] * np.cos(p[2] * t)


# --- the toy wind ----------------------------------------------------------------------------

class ToyGustField(Wind):
    """``amplitude (sin(wavenumber y + omega t), cos(wavenumber x))`` [m/s, 1/m, rad/s], on top of the
    steady ``velocity`` it inherits (and the gust process, off here)."""

    kind: Literal["toy_gust_field"] = "toy_gust_field"
    amplitude: float = 0.1
    wavenumber: float = 0.5
    omega: float = 0.2

    def pack(self, norm):
        from loiter import wind

        p = super().pack(norm)
        p[wind.I_KIND] = TOY_WIND
        f = wind.FIRST_WIND_PARAM
        p[f:f + 3] = self.amplitude / norm.speed, self.wavenumber * norm.length, self.omega * norm.time
        return p


@numba.njit
def toy_wind_velocity(p, x, y, t):
    return (p[0] + p[5] * np.sin(p[6] * y + p[7] * t), p[1] + p[5] * np.cos(p[6] * x))


# --- the toy range sensor's measurement model: the log of the range, its noise in nepers ------

@numba.njit
def toy_log_range(p, rho2):
    return 0.5 * np.log(rho2)


@numba.njit
def toy_from_log_range(p, m):
    return np.exp(2.0 * m)


def register_toys():
    """Register the toy law, observer, target, wind and measurement model (what a user's module does
    when it is imported)."""
    from loiter import sensor, targets, wind

    targets.register(targets.ComponentKind(TOY_TARGET, "toy_weave", ToyWeavingTarget, toy_target_state))
    wind.register(wind.ComponentKind(TOY_WIND, "toy_gust_field", ToyGustField, toy_wind_velocity))
    sensor.register(sensor.MeasurementKind(TOY_SENSOR, "toy_log_range", toy_log_range, toy_from_log_range,
                                           length_power=0))
    guidance.register(guidance.LawKind(TOY_LAW, "toy_proportional", "estimate", toy_control, ("z2",),
                                       config=ToyProportionalLaw))
    observers.register(observers.ObserverKind(TOY_OBSERVER, "toy_biased", 4, toy_rates, toy_estimate,
                                              toy_stiffness, config=ToyObserver))


# --- the scenario and the independent integration --------------------------------------------

#: airspeed 1 m/s, minimum turn radius 1 m, loiter radius 2 m (so umax = 2 loiter rates): R/v = 2 s
SCENARIO_TOML = """
name = "toy"
[vehicle]
speed = "1 m/s"
turn_radius = "1 m"
[observer]
kind = "toy_biased"
alpha = 3.0
decay = 0.5
bias0 = 0.4
[guidance]
law = "toy_proportional"
radius = "2 m"
gain = 1.5
[initial]
position = [["3 m", "-1 m"], ["-4 m", "5 m"]]
heading = [20.0, -110.0]
[estimate]
mode = "truth"
[run]
horizon = "120 s"
dt = "0.02 s"
stride = 25
"""

CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    sys.path.insert(0, {here!r})
    import test_contract_toy as T
    T.register_toys()
    from loiter import engine, guidance, simulate
    from loiter.scenario import scenario_from_dict
    import tomllib
    from loiter.simulate import Prepared
    sc = scenario_from_dict(tomllib.loads(T.SCENARIO_TOML))
    ds = simulate(sc)
    half = simulate(sc.replace(**{{"run.dt": "0.01 s", "run.stride": 50}}))  # the same recording times
    weave = sc.replace(target={{"kind": "toy_weave"}})
    wv = simulate(weave)
    wv_half = simulate(weave.replace(**{{"run.dt": "0.01 s", "run.stride": 50}}))
    pre = Prepared(sc)
    n = pre.y0.shape[0]
    rec = np.full((n, pre.n_steps // pre.stride + 1, engine.N_REC), np.nan)
    met = np.full((n, engine.N_MET), np.nan)
    status = np.zeros(n, dtype=np.int8)
    kernel = engine.kernel_for(pre.tk, pre.ek, pre.lk, pre.width)
    kernel(pre.args(pre.y0, np.arange(n, dtype=np.int64)), rec, met, status)
    gusty = sc.replace(wind={{"kind": "toy_gust_field"}})
    gf = simulate(gusty)
    gf_half = simulate(gusty.replace(**{{"run.dt": "0.01 s", "run.stride": 50}}))
    gpre = Prepared(gusty)
    # the toy measurement model, sampled at 5 Hz: noise-free against the squared range sampled alike,
    # and one noisy sample against its formula (the noise draw is the sensor's own, loiter.rng)
    from loiter import rng, sensor
    sampled = {{"rate": "5 Hz"}}
    logr = simulate(sc.replace(sensor={{"kind": "toy_log_range", **sampled}}))
    sq = simulate(sc.replace(sensor={{"kind": "squared_range", **sampled}}))
    noisy = sc.replace(sensor={{"kind": "toy_log_range", "noise_std": 0.01, **sampled}})
    sp = noisy.sensor.pack(noisy.normalisation())
    s_got = sensor.sample(sp, 2.25, np.uint64(7), np.int64(1), np.int64(4))[0]
    s_want = float(np.exp(2.0 * (0.5 * np.log(2.25) + 0.01 * rng.normal(np.uint64(7), np.int64(1), np.int64(4),
                                                                         rng.NOISE_A, rng.NOISE_B))))
    g_rec, g_met, g_status = np.full_like(rec, np.nan), np.full_like(met, np.nan), np.zeros_like(status)
    g_kernel = engine.kernel_for(gpre.tk, gpre.ek, gpre.lk, gpre.width, gpre.wk)  # keyed on the toy wind's kind
    g_args = gpre.args(gpre.y0, np.arange(n, dtype=np.int64))
    try:
        kernel(g_args, g_rec, g_met, g_status)  # the still-air kernel refuses the toy wind's runs
        refused = ""
    except ValueError as exc:
        refused = str(exc)
    g_kernel(g_args, g_rec, g_met, g_status)
    try:
        guidance.register(guidance.LawKind(79, "toy_late", "estimate", T.toy_control, ("z2",)))
        again = "accepted"
    except (RuntimeError, ValueError) as exc:
        again = str(exc)
    np.savez({out!r}, t=ds.time.values, x=ds.x.values, y=ds.y.values, theta=ds.theta.values,
             zhat=ds.zhat.values, status=ds.status.values, x_half=half.x.values, y_half=half.y.values,
             theta_half=half.theta.values, zhat_half=half.zhat.values, fixed=rec, fixed_status=status,
             w_x=wv.x.values, w_y=wv.y.values, w_theta=wv.theta.values, w_zhat=wv.zhat.values,
             w_x_half=wv_half.x.values, w_y_half=wv_half.y.values, w_theta_half=wv_half.theta.values,
             w_zhat_half=wv_half.zhat.values, w_tx=wv.target_x.values, w_ty=wv.target_y.values,
             g_x=gf.x.values, g_y=gf.y.values, g_theta=gf.theta.values, g_zhat=gf.zhat.values,
             g_status=gf.status.values, g_x_half=gf_half.x.values, g_y_half=gf_half.y.values,
             g_theta_half=gf_half.theta.values, g_zhat_half=gf_half.zhat.values, g_fixed=g_rec,
             g_fixed_status=g_status, g_wind=gpre.wind[0],
             R=float(ds.attrs["loiter_radius_m"]), T=float(ds.attrs["time_scale_s"]))
    print(json.dumps({{"again": again, "refused": refused, "g_kernel_distinct": g_kernel is not kernel,
                      "sensor_kind": float(sp[1]), "s_got": float(s_got), "s_want": s_want,
                      "log_vs_squared": float(np.max(np.abs(logr.x.values - sq.x.values))),
                      "log_finite": bool(np.all(np.isfinite(logr.x.values)))}}))
""")


def reference(y0, t_eval, alpha=3.0, decay=0.5, gain=1.5, umax=2.0, target=lambda t: (0.0, 0.0),
              wind=lambda x, y, t: (0.0, 0.0)):
    """The same closed loop (normalised, exact squared range; ``target(t)``: its position, by default
    fixed at the origin; ``wind(x, y, t)``: the wind velocity, by default still air) by SciPy: the
    world-frame kinematics (paper eq. 1, the wind added to the ground velocity), the toy observer
    and the toy law."""
    def f(t, y):
        x, yy, th, e1, e2, e3, q = y
        u = min(max(1.0 + gain * (e2 + q), -umax), umax)
        xT, yT = target(t)
        wx, wy = wind(x, yy, t)
        innov = e1 - ((x - xT) ** 2 + (yy - yT) ** 2)
        return [np.cos(th) + wx, np.sin(th) + wy, u, 2.0 * e2 - alpha * innov, u * e3 + 1.0 - 2.0 * innov,
                -u * e2, -decay * q]

    sol = solve_ivp(f, (0.0, t_eval[-1]), y0, method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t_eval)
    assert sol.success
    return sol.y


#: the two starts of SCENARIO_TOML: position [m] and heading [deg]
STARTS = (((3.0, -1.0), 20.0), ((-4.0, 5.0), -110.0))


def _initial(pos, head, R):
    """The reference's initial state of a start: the pose in radii and the truth estimate
    (rho^2, x~, y~) of eq. (3), the bias starting at 0.4."""
    x0, y0, th0 = pos[0] / R, pos[1] / R, np.radians(head)
    c, s = np.cos(th0), np.sin(th0)
    return [x0, y0, th0, x0 * x0 + y0 * y0, c * x0 + s * y0, -s * x0 + c * y0, 0.4]


def _against_reference(d, prefix="", **ref_kw):
    """Each start's flight recorded under ``prefix`` (at dt and at dt/2) against :func:`reference`
    with ``ref_kw``: the largest error per run, keyed "" and "_half", and the references."""
    R, T = d["R"], d["T"]
    tn = d["t"] / T
    errors, refs = {"": [], "_half": []}, []
    for run, (pos, head) in enumerate(STARTS):
        ref = reference(_initial(pos, head, R), tn, **ref_kw)
        refs.append(ref)
        for tag in errors:
            rec = prefix + "{}" + tag
            got = [d[rec.format("x")][run] / R, d[rec.format("y")][run] / R, d[rec.format("theta")][run],
                   *(d[rec.format("zhat")][run, :, i] for i in range(3))]
            want = [ref[0], ref[1], ref[2], ref[3], ref[4] + ref[6], ref[5]]  # ẑ2: the biased output
            errors[tag].append(max(float(np.max(np.abs(g - w))) for g, w in zip(got, want)))
    return errors, refs


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    out = tmp_path_factory.mktemp("toy") / "toy.npz"
    child = subprocess.run([sys.executable, "-c", CHILD.format(here=str(HERE), out=str(out))],
                           capture_output=True, text=True, timeout=1800, env={**os.environ})
    assert child.returncode == 0, child.stderr[-3000:]
    return dict(np.load(out)), json.loads(child.stdout.strip().splitlines()[-1])


def test_the_toy_pair_flies_the_equations_an_independent_integration_gives(flown):
    """RK4 at dt = 0.01 R/v and 0.005 R/v against DOP853 at rtol 1e-11: within 1e-5 R, and the
    error falls with the step in every run — by more than 2x for half the step: where the law
    saturates its command has a kink, across which an RK4 step is only second order (a run that
    crosses one converges at order 2 once the step is small enough, one that does not at order 4;
    measured: 3.6e-6 -> 1.4e-6 R and 2.8e-8 -> 1.7e-9 R)."""
    d, _ = flown
    R, T = d["R"], d["T"]
    assert R == 2.0 and T == 2.0
    assert np.all(d["status"] == 0)  # both runs converge onto the loiter
    errors, refs = _against_reference(d)
    for ref in refs:  # it really loiters: on the circle of radius R at the end, the bias gone
        assert abs(np.hypot(ref[0][-1], ref[1][-1]) - 1.0) < 1e-3
        assert abs(ref[6][-1]) < 1e-10
    assert max(errors[""]) < 1e-5, errors
    assert all(h < f / 2 for f, h in zip(errors[""], errors["_half"])), errors


def test_the_toy_target_is_flown_as_registered(flown):
    """The toy law and observer over the toy target: the recorded target path is the toy's formula,
    and the loop matches SciPy's with the same target motion (the error falling with the step)."""
    d, _ = flown
    R, T = d["R"], d["T"]
    t = d["t"]
    np.testing.assert_allclose(d["w_tx"][0], 0.05 * t, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d["w_ty"][0], 0.5 * np.sin(0.1 * t), rtol=1e-12, atol=1e-12)
    vx, a, om = 0.05 / (R / T), 0.5 / R, 0.1 * T  # normalised: speed R/T, length R, time T
    errors, _ = _against_reference(d, "w_", target=lambda tt: (vx * tt, a * np.sin(om * tt)))
    assert max(errors[""]) < 1e-4, errors
    assert all(h < f / 2 for f, h in zip(errors[""], errors["_half"])), errors


def test_the_toy_wind_is_flown_as_registered(flown):
    """The toy pair in the toy gust field: the packed row is the toy's, and the loop matches SciPy's
    with the same wind field added to the ground velocity (the error falling with the step)."""
    d, _ = flown
    R, T = d["R"], d["T"]
    a, k, om = 0.1 / (R / T), 0.5 * R, 0.2 * T  # normalised: speed R/T, length R, time T
    np.testing.assert_allclose(d["g_wind"][5:8], [a, k, om], rtol=1e-15)
    assert d["g_wind"][4] == TOY_WIND
    errors, refs = _against_reference(d, "g_", wind=lambda x, y, t: (a * np.sin(k * y + om * t), a * np.cos(k * x)))
    for (pos, head), ref in zip(STARTS, refs, strict=True):
        still = reference(_initial(pos, head, R), d["t"] / T)
        assert np.max(np.abs(ref[0] - still[0])) > 0.1  # the wind moves the flight, by more than the tolerance
    assert max(errors[""]) < 1e-4, errors
    assert all(h < f / 2 for f, h in zip(errors[""], errors["_half"])), errors


def test_the_toy_measurement_model_is_flown_as_registered(flown):
    """The toy sensor packs its kind, the compiled sampler applies it (noise added to ln ρ), and a
    noise-free flight on it is the flight on the squared range sampled alike, to rounding."""
    _, msg = flown
    assert msg["sensor_kind"] == TOY_SENSOR
    assert msg["s_got"] != 2.25 and abs(msg["s_got"] - msg["s_want"]) <= 1e-13 * msg["s_want"], msg
    assert msg["log_finite"] and msg["log_vs_squared"] < 1e-9, msg


def test_the_fixed_kinds_kernel_gives_simulates_numbers_bitwise(flown):
    """Still air and the toy wind: the kernel compiled for the toy kinds records simulate()'s numbers.
    The toy wind's runs get a kernel of their own wind kind; the still-air one refuses them."""
    d, msg = flown
    from loiter.engine import layout

    assert msg["g_kernel_distinct"], msg
    assert "component kinds" in msg["refused"], msg

    for tag in ("", "g_"):
        rec = d[tag + "fixed"]
        assert np.array_equal(d[tag + "fixed_status"], d[tag + "status"])
        assert np.array_equal(rec[..., layout.REC_X] * d["R"], d[tag + "x"])
        assert np.array_equal(rec[..., layout.REC_Y] * d["R"], d[tag + "y"])
        assert np.array_equal(rec[..., layout.REC_ZHAT1:layout.REC_ZHAT3 + 1], d[tag + "zhat"])


def test_a_second_registration_is_refused_once_the_engine_is_compiled(flown):
    _, msg = flown
    assert "registered after the engine's dispatch was compiled" in msg["again"]


def test_the_toy_configs_are_accepted_by_the_scenario_and_the_registries_refuse_duplicates(tmp_path):
    """In a child: TOML, dict and ``replace`` take the toy sections; an unknown law still lists the
    allowed names (the toy's among them); a kind or a name taken is refused."""
    code = textwrap.dedent(f"""
        import sys, tomllib
        sys.path.insert(0, {str(HERE)!r})
        import test_contract_toy as T
        T.register_toys()
        from loiter import guidance, observers
        from loiter.errors import ConfigError
        from loiter.scenario import Scenario, load_scenario, scenario_from_dict
        p = {str(tmp_path / "toy.toml")!r}
        open(p, "w").write(T.SCENARIO_TOML)
        sc = load_scenario(p)
        assert isinstance(sc.guidance, T.ToyProportionalLaw) and isinstance(sc.observer, T.ToyObserver)
        assert scenario_from_dict(tomllib.loads(sc.to_toml())) == sc
        s2 = Scenario().replace(guidance={{"law": "toy_proportional", "gain": 2.0}}, observer={{"kind": "toy_biased"}})
        assert s2.guidance.gain == 2.0 and s2.observer.n_states == 4
        assert sc.replace(**{{"guidance.gain": 3.0}}).guidance.gain == 3.0
        for bad, want in (({{"guidance": {{"law": "nope"}}}}, "'toy_proportional'"),
                          ({{"guidance": {{"law": "toy_proportional", "gain": -1}}}}, "guidance.gain: Input should be greater than 0"),
                          ({{"guidance": {{"law": "toy_proportional", "gian": 1}}}}, "guidance.gian: unknown key; allowed keys: direction, radius, law, gain"),
                          ({{"observer": {{"kind": "magic"}}}}, "'toy_biased'")):
            try:
                scenario_from_dict(bad)
            except ConfigError as exc:
                assert want in str(exc), (str(exc), want)
            else:
                raise AssertionError(bad)
        # a wind field other than the steady one: refused where only the steady wind is modelled
        from loiter.analysis.linearize import linearization
        from loiter.analysis.nlsys import to_nlsys
        gusty = Scenario().replace(wind={{"kind": "toy_gust_field"}})
        assert gusty.wind.kind == "toy_gust_field" and scenario_from_dict(tomllib.loads(gusty.to_toml())) == gusty
        jsb = {{"model": "jsbsim", "aircraft": "c172x", "speed": "50 m/s", "bank_limit": "25 deg", "altitude": "300 m"}}
        for call in (lambda: linearization(gusty), lambda: to_nlsys(gusty),
                     lambda: scenario_from_dict({{"vehicle": jsb, "wind": {{"kind": "toy_gust_field"}}}})):
            try:
                call()
            except ConfigError as exc:
                assert "wind.kind" in str(exc) and "toy_gust_field" in str(exc), str(exc)
            else:
                raise AssertionError("a non-steady wind accepted")
        for entry, want in ((guidance.LawKind(T.TOY_LAW, "other", "estimate", T.toy_control, ("z2",)), "kind 77 is taken"),
                            (guidance.LawKind(5, "toy_proportional", "estimate", T.toy_control, ("z2",)), "name 'toy_proportional' is registered"),
                            (guidance.LawKind(6, "reads_truth", "estimate", T.toy_control, ("xt",)), "must be distinct names from"),
                            (guidance.LawKind(7, "bad_reads", "both", T.toy_control, ("z2",)), "reads must be")):
            try:
                guidance.register(entry)
            except ValueError as exc:
                assert want in str(exc), (str(exc), want)
            else:
                raise AssertionError(entry)
        try:
            observers.register(observers.ObserverKind(T.TOY_OBSERVER, "x", 4, T.toy_rates))
        except ValueError as exc:
            assert "kind 78 is taken" in str(exc)
        else:
            raise AssertionError("duplicate observer kind")
        print("ok")
    """)
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert child.returncode == 0 and child.stdout.strip() == "ok", child.stderr[-3000:]


CACHE_CHILD = textwrap.dedent("""
    import sys
    import numpy as np
    sys.path.insert(0, {where!r})
    import toy_law_module
    from loiter import engine, wind
    from loiter.guidance.base import base_params
    width = engine.state_width(0)
    y = np.zeros(width); y[engine.IX], y[engine.IC] = 2.0, 1.0
    dy = np.zeros(width)
    lp = base_params(1.0, 2.0); lp[4] = 0.25
    u = engine.derivative(0.0, y, dy, 0.0, True, 0.0, 0.0, np.array([2.0, 0.0, np.inf, 0.0]), 0, np.zeros(131),
                          np.zeros(wind.N_PARAMS), 0, np.zeros(16), 76, lp, (0.0,) * width)[0]
    print(repr(float(u)))
""")

TOY_LAW_MODULE = """
import numba
from pydantic import Field
from typing import Literal
from loiter import guidance

@numba.njit
def control(p, z2):
    return {maths}

guidance.register(guidance.LawKind(76, "cache_toy", "estimate", control, ("z2",)))
"""


def test_two_registrations_with_different_maths_do_not_share_machine_code(tmp_path):
    """The same module file, registering kind 76, rewritten between two processes that share one
    cache directory: the second must run its own maths, not the first's machine code from disk (the
    engine's right-hand side is cached on the package's sources, which did not change). A third
    process with the first maths again gets its own answer too."""
    env = {**os.environ, "LOITER_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    module = tmp_path / "toy_law_module.py"

    def run(maths):
        module.write_text(TOY_LAW_MODULE.format(maths=maths))
        out = subprocess.run([sys.executable, "-c", CACHE_CHILD.format(where=str(tmp_path))], env=env,
                             capture_output=True, text=True, timeout=1200)
        assert out.returncode == 0, out.stderr[-3000:]
        return float(out.stdout.strip().splitlines()[-1])

    # at x~ = 2 (the drone 2 R ahead of the target, heading along +x), p[4] = 0.25
    assert run("p[4] * z2") == 0.5
    assert run("-3.0 * p[4] * z2") == -1.5
    assert run("p[4] * z2") == 0.5
    cached = list((tmp_path / "cache").rglob("*.nbi"))
    assert cached  # the engine's kernels were cached on disk, under the components' key
    assert len({p.parent.parent for p in cached if "components-" in str(p)}) >= 1
