"""The moving-target observer and the relative-frame guidance in a closed loop, measured
(docs/moving-target.md).

**A stand-in for the engine.** The batch engine's state is 15 numbers (6 vehicle + 9 observer);
the moving-target observers need 36 (constant velocity) or 78 (constant acceleration), which waits
for the engine's state size to follow the run's components. Until then this file flies the loop
with a small RK4 of its own around the *same compiled components* — target motion
(``loiter.targets``), the range sensor with its seeded noise, latency and dropouts
(``loiter.sensor.sample``), the observer (``loiter.observers.moving_target``), the fixed-target law
(``loiter.guidance``) and the relative-frame transformation with its weave
(``loiter.guidance.relative``) — on the compare suite's vehicle (50 mph, 25° bank, R = 200 m), its
far starts (5–10 R, drawn uniformly in area, bearing and heading uniform) and its range sensor
(10 Hz, 2 m, one sample of latency, 5 % dropouts), at its step (0.025 s) and horizon (1500 s).

``python tests/test_moving_target_loop.py`` prints the table of docs/moving-target.md.
"""

from __future__ import annotations

import math
import sys

import numba
import numpy as np
import pytest

from loiter import targets
from loiter import sensor as sensor_mod
from loiter.guidance import control as law_control
from loiter.guidance import relative
from loiter.guidance.fast import FastLaw
from loiter.guidance.time_optimal import TimeOptimalLaw
from loiter.observers import moving_target as mt
from loiter.sensor import RangeSensor

V = 50 * 0.44704          # airspeed [m/s]
R = 200.0                 # loiter radius [m]
R_MIN = V**2 / (9.80665 * math.tan(math.radians(25.0)))
UMAX = R / R_MIN          # the turn limit in loiter rates (1.83)
TU = R / V                # the time unit R/v [s]
DT = 0.025 / TU
HORIZON = 1500.0 / TU
TICK = 4                  # 10 Hz at 0.025 s
REV = 2.0 * math.pi       # one loiter revolution (R/v)
SEED = 20240


class _Norm:
    length = R
    speed = V
    time = TU


SENSOR = RangeSensor(kind="range", rate="10 Hz", noise_std=2.0, latency=1, dropout=0.05).pack(_Norm())


@numba.njit(cache=True)
def _rhs(t, y, s, ok, kind, po, lk, lp, tk, tp, wx, wy, ne):
    c = math.cos(y[2])
    sn = math.sin(y[2])
    e = y[3:3 + ne]
    z1, z2, z3, w1, w2 = mt.estimate(kind, e, c, sn)
    xr, yr, _, f = relative.relative_frame(z2, z3, w1, w2, po[7])
    k = law_control(lk, lp, z1, xr, yr, 0.0, 0.0, 0.0, 0.0, t)
    info = mt.velocity_information(kind, e)
    u = min(max(f * k + relative.weave(po, info, z1, t, UMAX), -UMAX), UMAX)
    out = np.empty(3 + ne)
    out[0] = c + wx
    out[1] = sn + wy
    out[2] = u
    # no sample yet: the observer runs on its own prediction (no innovation), as in the engine
    s_used = s if ok else e[0]
    if ne == 36:
        d7 = mt.rates_cv(kind, po, e, s_used, u, c, sn)
        for i in range(ne):
            out[3 + i] = d7[i]
    else:
        d11 = mt.rates_ca(kind, po, e, s_used, u, c, sn)
        for i in range(ne):
            out[3 + i] = d11[i]
    return out, u, info


@numba.njit(cache=True)
def closed_loop(y0, kind, po, lk, lp, tk, tp, wx, wy, sp, run, n_steps, rec_every):
    """One run: returns ``(metrics, record)``. Metrics: settle time (the last time outside the 5 %
    band, or the horizon), mean and max steady ``|ρ - 1|`` over the last 3 revolutions, fraction of
    time at the turn limit, the observer's final velocity error (normalised). Record every
    ``rec_every`` steps: t, ρ - 1, the velocity error (world axes), the velocity information, u."""
    ne = y0.shape[0] - 3
    y = y0.copy()
    n_rec = n_steps // rec_every + 1
    rec = np.full((n_rec, 6), np.nan)
    last_out = 0.0
    wsum = 0.0
    wmax = 0.0
    wn = 0
    nsat = 0
    window = n_steps * DT - 3.0 * REV
    ring = np.zeros(int(sp[sensor_mod.I_LATENCY]) + 1)
    ring_ok = np.zeros(ring.shape[0], dtype=np.bool_)
    s_held = 0.0
    ok = False
    velerr = 0.0
    for k in range(n_steps):
        t = k * DT
        if k % TICK == 0:
            j = k // TICK
            xT, yT, _, _ = targets.target_state(tk, tp, t)
            sv, arrived, _ = sensor_mod.sample(sp, (y[0] - xT) ** 2 + (y[1] - yT) ** 2, SEED, run, j)
            m = ring.shape[0]
            ring[j % m] = sv
            ring_ok[j % m] = arrived
            lat = m - 1
            if j >= lat and ring_ok[(j - lat) % m]:
                s_held = ring[(j - lat) % m]
                ok = True
                if po[mt.P_CONTINUOUS] < 0.5:
                    if ne == 36:
                        up7 = mt.update_cv(kind, po, y[3:], s_held, TICK * DT)
                        for i in range(ne):
                            y[3 + i] = up7[i]
                    else:
                        up11 = mt.update_ca(kind, po, y[3:], s_held, TICK * DT)
                        for i in range(ne):
                            y[3 + i] = up11[i]
        k1, u, info = _rhs(t, y, s_held, ok, kind, po, lk, lp, tk, tp, wx, wy, ne)
        k2, _, _ = _rhs(t + 0.5 * DT, y + 0.5 * DT * k1, s_held, ok, kind, po, lk, lp, tk, tp, wx, wy, ne)
        k3, _, _ = _rhs(t + 0.5 * DT, y + 0.5 * DT * k2, s_held, ok, kind, po, lk, lp, tk, tp, wx, wy, ne)
        k4, _, _ = _rhs(t + DT, y + DT * k3, s_held, ok, kind, po, lk, lp, tk, tp, wx, wy, ne)
        xT, yT, vx, vy = targets.target_state(tk, tp, t)
        px = y[0] - xT
        py = y[1] - yT
        c = math.cos(y[2])
        sn = math.sin(y[2])
        err = math.sqrt(px * px + py * py) - 1.0
        # in the band and circling the right way (CCW: the target on the left, y~ < 0)
        if abs(err) > 0.05 or (-sn * px + c * py) > 0.0:
            last_out = t
        if t >= window:
            wsum += abs(err)
            wmax = max(wmax, abs(err))
            wn += 1
        if abs(u) >= UMAX:
            nsat += 1
        _, _, _, w1, w2 = mt.estimate(kind, y[3:], c, sn)
        # the estimate is the velocity relative to the air: the target's minus the wind's
        ex = c * w1 - sn * w2 - (vx - wx)
        ey = sn * w1 + c * w2 - (vy - wy)
        velerr = math.sqrt(ex * ex + ey * ey)
        if k % rec_every == 0:
            rec[k // rec_every] = (t, err, ex, ey, info, u)
        y = y + DT / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    met = np.array([last_out, wsum / max(wn, 1), wmax, nsat / n_steps, velerr])
    return met, rec


def far_starts(n, seed=SEED):
    """Starts as the compare suite draws them: range uniform in area over [5, 10] R, bearing
    uniform, the heading uniform relative to the line of sight."""
    rng = np.random.default_rng(seed)
    r = np.sqrt(rng.uniform(25.0, 100.0, n))
    b = rng.uniform(0.0, 2.0 * math.pi, n)
    h = rng.uniform(0.0, 2.0 * math.pi, n)
    return np.c_[r * np.cos(b), r * np.sin(b), b + math.pi + h]


def observer(**kw):
    return mt.MovingTargetObserver(**kw)


def fly(case, n_starts, obs=None, law=None, rec_every=400, n_steps=None):
    """The runs of one case: ``"target-0.1"``... (a target at that fraction of the airspeed, its
    direction drawn per run), ``"wind-0.2"`` (fixed target, steady wind), ``"circle-0.2"`` (a target
    on a circle of radius 500 m). Returns ``(metrics (n, 5), records)``."""
    obs = obs or observer()
    law = law or FastLaw()
    kind, po = obs.pack(_Norm(), standalone=True)
    lk, lp = law.pack(_Norm(), UMAX)
    rng = np.random.default_rng(SEED + 1)
    out, recs = [], []
    n_steps = n_steps or int(round(HORIZON / DT))
    for i, (x0, y0, h0) in enumerate(far_starts(n_starts)):
        tp = np.zeros(targets.N_PARAMS)
        wx = wy = 0.0
        kind_t, frac = case.rsplit("-", 1)
        frac = float(frac)
        ang = rng.uniform(0.0, 2.0 * math.pi)
        if kind_t == "target":
            tk = targets.CONSTANT_VELOCITY
            tp[2], tp[3] = frac * math.cos(ang), frac * math.sin(ang)
        elif kind_t == "wind":
            tk = targets.FIXED
            wx, wy = frac * math.cos(ang), frac * math.sin(ang)
        else:
            tk = targets.CIRCLE
            rc = 500.0 / R
            tp[0], tp[1], tp[2], tp[3], tp[4] = -rc * math.cos(ang), -rc * math.sin(ang), rc, frac, ang
        e0 = obs.initial_state(np.array([x0 * x0 + y0 * y0, 0.0, 0.0]), h0)
        y = np.concatenate([[x0, y0, h0], e0])
        met, rec = closed_loop(y, kind, po, lk, lp, tk, tp, wx, wy, SENSOR, i, n_steps, rec_every)
        out.append(met)
        recs.append(rec)
    return np.array(out), recs


def velocity_error_after_capture(met, recs):
    """The velocity estimate's error [m/s] one revolution after each run's capture (its settle
    time), from the record."""
    out = []
    for m, rec in zip(met, recs):
        j = np.searchsorted(rec[:, 0], m[0] + REV)
        out.append(np.hypot(rec[j, 2], rec[j, 3]) * V if j < len(rec) and np.isfinite(rec[j, 0]) else np.nan)
    return np.array(out)


def summary(met, recs=None):
    """Converged (settled within the horizon, with 3 revolutions to spare), median settle time [s],
    mean steady |ρ - R| [m] (mean over runs), max, time at the turn limit (mean fraction), final
    velocity error [m/s] (max over runs) and one revolution after capture (max over runs)."""
    settled = met[:, 0] < HORIZON - 3.0 * REV
    return {"converged": int(settled.sum()), "runs": len(met), "median_settle_s": float(np.median(met[:, 0]) * TU),
            "steady_mean_m": float(met[:, 1].mean() * R), "steady_max_m": float(met[:, 2].max() * R),
            "saturated": float(met[:, 3].mean()), "velocity_error_ms": float(met[:, 4].max() * V),
            "velocity_error_after_capture_ms": (float(np.max(velocity_error_after_capture(met, recs)))
                                                if recs is not None else math.nan)}


N_STARTS = 8
CASES = ["target-0.1", "target-0.2", "target-0.3", "wind-0.2"]


@pytest.fixture(scope="module")
def table():
    return {case: summary(*fly(case, N_STARTS)) for case in CASES}


#: docs/moving-target.md's table: median settle [s], mean steady error [m], worst [m], saturated
DOCUMENTED = {"target-0.1": (177, 0.20, 0.70, 0.014), "target-0.2": (185, 0.20, 0.68, 0.013),
              "target-0.3": (201, 0.20, 0.64, 0.016), "wind-0.2": (172, 0.18, 0.69, 0.014)}


@pytest.mark.slow
def test_moving_target_figures(table):
    """docs/moving-target.md's table (8 far starts a case, the fast law behind the observer): every
    run converges, the steady error is well below 0.5 m, the turn limit is rarely reached, and the
    documented numbers are reproduced (seeded runs; the tolerances cover round-off across CPUs,
    which moves a settle time by a step or a record and an 8-run mean by a few centimetres)."""
    for case, row in table.items():
        settle, mean, worst, sat = DOCUMENTED[case]
        assert row["converged"] == row["runs"], (case, row)
        assert row["saturated"] < 0.10, (case, row)
        assert row["steady_mean_m"] < 0.5, (case, row)
        assert row["median_settle_s"] == pytest.approx(settle, abs=3.0), (case, row)
        assert row["steady_mean_m"] == pytest.approx(mean, abs=0.02), (case, row)
        assert row["steady_max_m"] == pytest.approx(worst, abs=0.05), (case, row)
        assert row["saturated"] == pytest.approx(sat, abs=0.002), (case, row)
        assert row["velocity_error_ms"] < 0.03, (case, row)
    assert table["target-0.3"]["velocity_error_after_capture_ms"] == pytest.approx(0.097, abs=0.005)


def test_one_run_at_the_hardest_speed_converges_and_holds_the_circle():
    """A fast check of the loop (one far start, 0.3 of the airspeed, 450 s): it converges, the
    steady error is below 0.5 m and the velocity estimate within 0.1 m/s of the truth."""
    met, recs = fly("target-0.3", 1, n_steps=int(round(450.0 / TU / DT)))
    row = summary(met)
    assert row["converged"] == 1 and row["steady_mean_m"] < 0.5 and row["velocity_error_ms"] < 0.1, row
    info = recs[0][:, 4]
    assert np.nanmax(info) > 10 * np.nanmin(info)


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else N_STARTS
    for case in CASES:
        print(case, summary(*fly(case, n)), flush=True)
