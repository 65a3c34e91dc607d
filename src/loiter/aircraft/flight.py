"""The loop Controller ↔ 6-DOF aircraft ↔ range sensor, and a batch of such flights.

One flight (:func:`fly`): a :class:`~loiter.aircraft.jsbsim.JSBSimAircraft` trimmed at the start's
position and heading, the scenario's steady wind and turbulence set in JSBSim's atmosphere; at every
sensor instant the range is taken from the aircraft's true position (its latitude and longitude,
and its true altitude for a slant range), passed through the scenario's sensor model (the engine's
own seeded noise, outliers, dropouts, and latency), and given to a :class:`loiter.Controller`
together with the aircraft's measured turn rate; the bank angle of the returned command is held by
the inner loop until the next sample.

Frames: loiter's world frame is x east, y north, heading θ from east counter-clockwise, a positive
turn rate counter-clockwise; the aircraft's is north/east with ψ from north clockwise. So
``θ = π/2 - ψ``, the flown turn rate is ``-dψ/dt``, and the bank commanded to the aircraft (right
wing down positive) is minus the command's bank.

The target is on the ground at altitude 0; a ``range`` or ``squared_range`` sensor measures the
horizontal range, a ``slant_range`` sensor the true slant range from the aircraft's true altitude
(and the observer converts it with the scenario's ``sensor.altitude``, as on the kinematic model).

:func:`simulate_aircraft` flies every start of the scenario (in a process pool when there are
several) and returns the dataset of :func:`loiter.results.build_dataset`, with the aircraft's roll,
pitch, altitude and airspeed added.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np

from .. import engine, metrics, sensor, targets
from ..controller import Controller
from ..errors import ConfigError

#: extra variables of a 6-DOF flight, recorded with the others: (name, units, long name)
EXTRA = (("roll", "rad", "bank angle, right wing down positive"), ("pitch", "rad", "pitch attitude"),
         ("altitude", "m", "altitude above the target"), ("airspeed", "m/s", "true airspeed"),
         ("bank_cmd", "rad", "bank angle commanded to the inner loop, right wing down positive"))
#: an aircraft below this altitude [m] has lost the altitude hold: the flight stops there
MIN_ALTITUDE = 10.0


def _steps(seconds: float, h: float, what: str) -> int:
    n = round(seconds / h)
    if n < 1 or abs(n * h - seconds) > 1e-9 * max(seconds, 1.0):
        raise ConfigError(f"{what} ({seconds:g} s) must be a whole multiple of the aircraft's integration step "
                          f"({h:g} s)")
    return n


def check_scenario(sc) -> None:
    """Refuse, with one line, what a JSBSim flight cannot run (called by the scenario's validation)."""
    import importlib.util

    from .jsbsim import RATES

    if importlib.util.find_spec("jsbsim") is None:
        raise ConfigError("vehicle.model = 'jsbsim' needs the jsbsim package: pip install 'loiter[aircraft]'")
    if sc.wind.gust_std > 0:
        raise ConfigError("wind.gust_std: the Gauss-Markov gust is the kinematic model's; a JSBSim aircraft "
                          "takes wind.turbulence (none, light, moderate, severe)")
    if sc.run.integrator != "rk4":
        raise ConfigError("run.integrator: a JSBSim flight runs the controller's RK4 observer ('rk4')")
    Controller(sc)  # refuses truth-reading laws and observers, the continuous sensor
    h = 1.0 / RATES[sc.vehicle.aircraft]
    _steps(sc.sensor.period, h, "sensor.rate: the sample period")
    _steps(sc.run.dt * sc.run.stride, h, "run.dt * run.stride (the recording interval)")
    if sc.sensor.kind == "slant_range" and abs(sc.sensor.altitude - sc.vehicle.flight_altitude) > 1e-9:
        raise ConfigError(f"sensor.altitude ({sc.sensor.altitude:g} m) must be the aircraft's altitude "
                          f"vehicle.altitude ({sc.vehicle.flight_altitude:g} m)")


def _seed(sc, i: int) -> int:
    return (int(sc.run.seed) * 1_000_003 + 7919 * i) % 2**31


def fly(sc, i: int = 0, aircraft=None) -> dict:
    """Fly start ``i`` of scenario ``sc``; returns the recording ``rec`` (n_rec, N_REC, normalised, as
    the engine's), the extra variables (physical units), and the dropout and outlier counts."""
    from ..simulate import Prepared
    from .jsbsim import JSBSimAircraft

    pre = Prepared(sc, aircraft=True)
    norm = pre.norm
    L, T, rate_n = norm.length, norm.time, norm.rate
    veh = sc.vehicle
    ac = JSBSimAircraft(veh.aircraft) if aircraft is None else aircraft
    h = ac.dt
    k_s = _steps(sc.sensor.period, h, "sensor period")
    k_r = _steps(sc.run.dt * sc.run.stride, h, "recording interval")
    chunk = math.gcd(k_s, k_r)
    n_rec = pre.n_steps // pre.stride + 1
    n_total = (n_rec - 1) * k_r
    pos, head = sc.initial.arrays()
    x0, y0 = pos[i]
    ac.reset(north=float(y0), east=float(x0), altitude=veh.flight_altitude, heading=math.pi / 2 - float(head[i]),
             airspeed=veh.speed, wind_north=sc.wind.velocity[1], wind_east=sc.wind.velocity[0],
             turbulence=sc.wind.turbulence, turbulence_model=sc.wind.turbulence_model, seed=_seed(sc, i))
    ctl = Controller(sc)
    sp = pre.sp[0]
    tk, tp = pre.tk, pre.tp[0]
    h_cfg = sc.sensor.altitude / L  # the altitude the sensor's slant conversion assumes
    slant = sc.sensor.kind == "slant_range"
    fixed = tk == targets.FIXED
    x_fixed, y_fixed = (float(v) for v in targets.target_state(tk, tp, 0.0)[:2])
    lat = sc.sensor.latency
    ring = [0.0] * (lat + 1)
    ring_ok = [False] * (lat + 1)
    seed, run_id = np.uint64(sc.run.seed), np.int64(i)
    div2 = float(sc.run.divergence_radius) ** 2
    L2, two_pi, half_pi = L**2, 2 * math.pi, math.pi / 2
    # the recording, row by row as tuples (one array at the end: cheaper than a row write per sample)
    rows: list[tuple] = []
    xrows: list[tuple] = []
    blank = False  # the last row is non-finite: recorded as NaN
    dropped = outliers = 0
    bank = 0.0
    cmd = None
    theta_prev = None
    k_tick = 0
    read, advance, update, sample = ac.read, ac.advance, ctl.update, sensor.sample
    # st: (t, north, east, altitude, roll, pitch, heading, airspeed, turn_rate), as AircraftState
    _, north, east, alt, roll, pitch, heading, airspeed, psidot = read()
    for j in range(0, n_total + 1, chunk):
        t = j * h
        xT, yT = (x_fixed, y_fixed) if fixed else targets.target_state(tk, tp, t / T)[:2]
        px, py = east / L - xT, north / L - yT
        rho2 = px * px + py * py
        if j % k_s == 0:  # a sensor instant: sample, deliver (after the latency), command
            alt_n = alt / L
            # the engine's sensor model on the true geometry: for a slant range the true slant is
            # sqrt(rho2 + alt^2), which sample() forms as sqrt(rho2_eff + h_cfg^2)
            rho2_eff = rho2 + alt_n * alt_n - h_cfg * h_cfg if slant else rho2
            s, arrived, outlier = sample(sp, rho2_eff, seed, run_id, np.int64(k_tick))
            ring[k_tick % (lat + 1)] = s
            ring_ok[k_tick % (lat + 1)] = arrived
            dropped += not arrived
            outliers += bool(outlier)
            m = None
            if k_tick >= lat and ring_ok[(k_tick - lat) % (lat + 1)]:
                m = _range_m(sc.sensor.kind, ring[(k_tick - lat) % (lat + 1)], h_cfg) * L
            cmd = update(t, m, turn_rate_measured=-psidot)
            bank = -cmd.bank
            k_tick += 1
        if j % k_r == 0:
            theta = half_pi - heading
            if theta_prev is not None:  # unwrap: the engine integrates θ continuously
                theta += two_pi * round((theta_prev - theta) / two_pi)
            theta_prev = theta
            # the estimate at t: the command's when it was computed now, else the controller's state
            if cmd.t == t:
                z1, z2, z3 = cmd.estimate
            else:
                state = ctl.state
                z1, z2, z3 = state.estimate_range_sq, state.estimate_xt, state.estimate_yt
            rows.append((east / L, north / L, theta, -psidot / rate_n, xT, yT, z1 / L2, z2 / L, z3 / L,
                         cmd.turn_rate_law / rate_n if cmd.valid else 0.0, ctl._s_held, math.cos(theta),
                         math.sin(theta)))
            xrows.append((roll, pitch, alt, airspeed, bank))
            # a sum of finite values is finite (short of overflow, which is a divergence anyway)
            finite = math.isfinite(north + east + alt + roll)
            if not finite or alt < MIN_ALTITUDE:
                blank = not finite
                break
            if rho2 > div2:
                break
        if j < n_total:
            advance(bank, chunk)
            _, north, east, alt, roll, pitch, heading, airspeed, psidot = read()
    rec = np.full((n_rec, engine.N_REC), np.nan)
    extra = np.full((len(EXTRA), n_rec), np.nan)
    if rows:  # the kinematic columns; the moving-target ones stay NaN (no such observer here)
        rec[:len(rows), :len(rows[0])] = rows
    extra[:, :len(xrows)] = np.array(xrows).T
    if blank:
        rec[len(rows) - 1] = np.nan
    return {"rec": rec, "extra": extra, "dropped": dropped, "outliers": outliers}


def _range_m(kind: str, s: float, h: float) -> float:
    """The measured quantity behind the squared horizontal range ``s`` (the inverse of
    :func:`loiter.sensor.squared_range`), as a range (normalised)."""
    if kind == "slant_range":
        return math.sqrt(max(s + h * h, 0.0))
    return math.sqrt(max(s, 0.0))


def _fly_job(args):
    data, i = args
    from ..scenario import scenario_from_dict

    return fly(scenario_from_dict(data), i)


def simulate_aircraft(sc, workers: int | None = None):
    """Fly every start of ``sc`` (``vehicle.model = "jsbsim"``) and return the result dataset (the
    schema of :func:`loiter.simulate`, plus :data:`EXTRA`). Several starts run in a process pool of
    ``workers`` processes (default: one per CPU)."""
    n = sc.n_runs
    workers = min(n, workers or os.cpu_count() or 1)
    if n == 1 or workers == 1:
        out = [fly(sc, i) for i in range(n)]
    else:
        data = sc.to_dict()
        # spawned, not forked: the parent may already run numba's OpenMP threads (forking then aborts)
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            out = list(pool.map(_fly_job, [(data, i) for i in range(n)]))
    return flights_dataset(sc, out)


def flights_dataset(sc, out: list[dict]):
    """The result dataset of the flights ``out`` (:func:`fly`'s outputs, one per run, in run order)
    of scenario ``sc``: the kinematic schema, its metrics from the recording, plus :data:`EXTRA`."""
    from ..results import build_dataset
    from ..simulate import Prepared

    pre = Prepared(sc, aircraft=True)
    rec = np.stack([o["rec"] for o in out])
    met, status = metrics.from_recording(rec, pre)
    met[:, engine.MET_FIELDS.index("dropped")] = [o["dropped"] for o in out]
    met[:, engine.MET_FIELDS.index("outliers")] = [o["outliers"] for o in out]
    extra = {name: (np.stack([o["extra"][k] for o in out]), units, long)
             for k, (name, units, long) in enumerate(EXTRA)}
    ds = build_dataset(sc, pre, rec, met, status, "jsbsim", extra=extra)
    ds.attrs["aircraft"] = sc.vehicle.aircraft
    ds.attrs["flight_altitude_m"] = sc.vehicle.flight_altitude
    return ds
