"""One JSBSim airframe with an inner loop that tracks a commanded bank angle.

:class:`JSBSimAircraft` loads one of JSBSim's own aircraft (the ``jsbsim`` package ships the data;
nothing is downloaded), trims it in level flight at the requested airspeed and altitude, and then
advances it one JSBSim integration step per :meth:`~JSBSimAircraft.step`, closing four loops of
its own on the aircraft's normalised control inputs at every step:

* **bank** (ailerons): PID on the bank error with roll-rate damping,
  ``δa = kp (φc - φ) + ki ∫(φc - φ) - kd p``;
* **coordination** (rudder): sideslip feedback ``δr = -kβ β`` (turns without slip, so that the
  turn rate is ``g tan φ / V``);
* **altitude** (elevator): a pitch-attitude loop ``δe = -(kθ (θc - θ) - kq q)`` under an altitude
  loop ``θc = θ0 + kh (hc - h) - kḣ ḣ + khi ∫(hc - h) + kφ (1/cos φ - 1)`` (the last term: the
  extra lift a banked turn needs);
* **airspeed** (throttle): PI on the true airspeed around the trim throttle.

The gains (:data:`GAINS`) were tuned on bank steps of ±10° and ±25° in calm air (docs/aircraft.md:
how, and what they give); the aircraft's own autopilot files are not used — J3Cub ships none, and
c172x's heading/altitude hold has no bank-angle input.

Conventions are the aircraft's (NED): ``north``, ``east`` [m] from the point set at
:meth:`~JSBSimAircraft.reset`, ``altitude`` [m] above the ground, ``roll`` [rad] positive right wing
down, ``heading`` [rad] from north, clockwise, ``turn_rate`` = dψ/dt [rad/s], positive to the right.
The position comes from latitude and longitude (JSBSim's distance-from-start properties are
unsigned magnitudes): the origin is put at latitude 0, longitude 0, where the local north/east
metres of the WGS-84 ellipsoid are exact to better than 1 mm within 10 km.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass

from ..errors import ConfigError
from . import SHIPPED

FT = 0.3048
#: WGS-84 semi-major axis [m] and first eccentricity squared
_A, _E2 = 6378137.0, 6.69437999014e-3

#: turbulence severities: JSBSim's MIL-F-8785C Dryden parameters (wind speed at 20 ft [ft/s],
#: probability-of-exceedance index), as its documentation tabulates them
TURBULENCE = {"none": (0.0, 0), "light": (25.0, 3), "moderate": (50.0, 4), "severe": (75.0, 6)}
#: JSBSim's turbulence models with a Dryden spectrum (``atmosphere/turb-type``)
TURBULENCE_MODELS = {"milspec": 3, "tustin": 4}


@dataclass(frozen=True)
class Gains:
    """Inner-loop gains (see the module doc); angles in rad, lengths in m, speeds in m/s."""

    roll_kp: float
    roll_ki: float
    roll_kd: float
    beta_k: float
    pitch_k: float
    pitch_kq: float
    alt_k: float
    alt_kd: float
    alt_ki: float
    bank_lift: float
    speed_kp: float
    speed_ki: float


GAINS = {
    "J3Cub": Gains(roll_kp=5.0, roll_ki=0.1, roll_kd=0.5, beta_k=2.0, pitch_k=3.0, pitch_kq=0.8, alt_k=0.02,
                   alt_kd=0.06, alt_ki=0.0005, bank_lift=0.6, speed_kp=0.08, speed_ki=0.02),
    "c172x": Gains(roll_kp=4.0, roll_ki=0.1, roll_kd=0.5, beta_k=2.0, pitch_k=3.0, pitch_kq=0.8, alt_k=0.012,
                   alt_kd=0.04, alt_ki=0.0003, bank_lift=0.6, speed_kp=0.05, speed_ki=0.01),
}
#: JSBSim integration rate [Hz] per airframe (the inner loop runs at every step)
RATES = {"J3Cub": 60.0, "c172x": 60.0}


@dataclass(frozen=True)
class AircraftState:
    """The aircraft's state after a step (NED conventions, see the module doc)."""

    t: float          #: simulated time [s]
    north: float      #: [m] from the reset point
    east: float       #: [m]
    altitude: float   #: above ground [m]
    roll: float       #: [rad], right wing down positive
    pitch: float      #: [rad], nose up positive
    heading: float    #: [rad] from north, clockwise, in [0, 2 pi)
    airspeed: float   #: true airspeed [m/s]
    turn_rate: float  #: dψ/dt [rad/s], positive to the right


def _north_east(lat: float, lon: float) -> tuple[float, float]:
    """Local north and east [m] of a geodetic point from latitude 0, longitude 0 (WGS-84)."""
    s = math.sin(lat)
    w = math.sqrt(1.0 - _E2 * s * s)
    # meridian arc from the equator (series to 4th order in e², exact to far below 1 mm here) and
    # the parallel's radius at the point's latitude
    e2 = _E2
    m = _A * ((1 - e2 / 4 - 3 * e2 * e2 / 64) * lat - (3 * e2 / 8 + 3 * e2 * e2 / 32) * math.sin(2 * lat)
              + (15 * e2 * e2 / 256) * math.sin(4 * lat))
    return m, _A / w * math.cos(lat) * lon


def _lat_lon(north: float, east: float) -> tuple[float, float]:
    """Inverse of :func:`_north_east` (Newton on the meridian arc)."""
    lat = north / _A
    for _ in range(5):
        m, _ = _north_east(lat, 0.0)
        s = math.sin(lat)
        lat -= (m - north) / (_A * (1 - _E2) / (1 - _E2 * s * s) ** 1.5)
    s = math.sin(lat)
    return lat, east / (_A / math.sqrt(1 - _E2 * s * s) * math.cos(lat))


class JSBSimAircraft:
    """A trimmed JSBSim airframe with the bank / altitude / airspeed inner loop (module doc).

    ``JSBSimAircraft(aircraft="J3Cub", rate=None)`` (default rate: :data:`RATES`); :meth:`reset` puts it in level trimmed flight;
    :meth:`step` advances one integration step (``1/rate`` s) towards a commanded bank.
    """

    def __init__(self, aircraft: str = "J3Cub", rate: float | None = None, gains: Gains | None = None):
        if aircraft not in SHIPPED:
            raise ConfigError(f"vehicle.aircraft: unknown aircraft {aircraft!r}; shipped: {', '.join(SHIPPED)}")
        rate = RATES.get(aircraft, 60.0) if rate is None else float(rate)
        if not (30.0 <= rate <= 1000.0):
            raise ConfigError(f"aircraft rate: must be in [30, 1000] Hz (got {rate!r})")
        try:
            import jsbsim
        except ImportError:
            raise ConfigError("vehicle.model = 'jsbsim' needs the jsbsim package: pip install "
                              "'loiter[aircraft]'") from None
        jsbsim.FGJSBBase().debug_lvl = 0  # no start-up banner
        self.name = aircraft
        self.info = SHIPPED[aircraft]
        self.gains = GAINS[aircraft] if gains is None else gains
        self.dt = 1.0 / rate
        self._jsbsim = jsbsim
        self._scratch = tempfile.TemporaryDirectory(prefix="loiter-jsbsim-")
        self.fdm = None

    # --- set-up ----------------------------------------------------------------------------------
    def reset(self, north: float = 0.0, east: float = 0.0, altitude: float = 150.0, heading: float = 0.0,
              airspeed: float = 27.0, wind_north: float = 0.0, wind_east: float = 0.0,
              turbulence: str = "none", turbulence_model: str = "milspec", seed: int = 0) -> AircraftState:
        """Level, trimmed flight at ``airspeed`` [m/s] and ``altitude`` [m] above flat ground at sea
        level, heading ``heading`` [rad from north, clockwise], at ``north``/``east`` [m] from the
        origin; steady wind ``wind_north``/``wind_east`` [m/s, the way the air moves] and JSBSim's
        Dryden turbulence of a severity (``none``, ``light``, ``moderate``, ``severe``), seeded."""
        info = self.info
        if not (info.min_speed <= airspeed <= info.max_speed):
            raise ConfigError(f"vehicle.speed: the {self.name} inner loop is tuned for {info.min_speed:g}-"
                              f"{info.max_speed:g} m/s (got {airspeed:g} m/s)")
        if turbulence not in TURBULENCE:
            raise ConfigError(f"wind.turbulence: must be one of {', '.join(TURBULENCE)} (got {turbulence!r})")
        if turbulence_model not in TURBULENCE_MODELS:
            raise ConfigError(f"wind.turbulence_model: must be one of {', '.join(TURBULENCE_MODELS)} "
                              f"(got {turbulence_model!r})")
        fdm = self._jsbsim.FGFDMExec(None)
        fdm.set_debug_level(0)
        # some aircraft (c172x) declare CSV outputs of their own: into a private folder, and off
        fdm.set_output_path(self._scratch.name)
        if not fdm.load_model(info.model):
            raise ConfigError(f"vehicle.aircraft: JSBSim could not load {info.model!r}")
        fdm.disable_output()
        fdm.set_dt(self.dt)
        fdm["simulation/randomseed"] = int(seed) % 2**31
        lat, lon = _lat_lon(north, east)
        fdm["ic/lat-geod-rad"] = lat
        fdm["ic/long-gc-rad"] = lon
        fdm["ic/terrain-elevation-ft"] = 0.0
        fdm["ic/h-agl-ft"] = altitude / FT
        psi = heading % (2 * math.pi)
        fdm["ic/psi-true-rad"] = psi
        # the initial condition in the moving air: the wind first (JSBSim's ic/vw-dir-deg is the
        # direction it blows to), then the ground velocity = airspeed along the heading + wind, so
        # that the aircraft starts trimmed without sideslip (the trim keeps this wind)
        if wind_north or wind_east:
            fdm["ic/vw-mag-fps"] = math.hypot(wind_north, wind_east) / FT
            fdm["ic/vw-dir-deg"] = math.degrees(math.atan2(wind_east, wind_north))
        fdm["ic/vn-fps"] = (airspeed * math.cos(psi) + wind_north) / FT
        fdm["ic/ve-fps"] = (airspeed * math.sin(psi) + wind_east) / FT
        fdm["ic/vd-fps"] = 0.0
        if not fdm.run_ic():
            raise ConfigError(f"vehicle: JSBSim could not initialise {info.model!r}")
        fdm["propulsion/set-running"] = -1
        try:
            fdm["simulation/do_simple_trim"] = 1
        except self._jsbsim.TrimFailureError as exc:
            raise ConfigError(f"vehicle: the {self.name} does not trim at {airspeed:g} m/s, {altitude:g} m "
                              f"({exc})") from None
        fdm["atmosphere/wind-north-fps"] = wind_north / FT
        fdm["atmosphere/wind-east-fps"] = wind_east / FT
        ws, sev = TURBULENCE[turbulence]
        if sev > 0:
            fdm["atmosphere/turb-type"] = TURBULENCE_MODELS[turbulence_model]
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = ws
            fdm["atmosphere/turbulence/milspec/severity"] = sev
        self.fdm = fdm
        self._p = {k: fdm.get_property_manager().get_node(v, False) for k, v in (
            ("phi", "attitude/phi-rad"), ("theta", "attitude/theta-rad"), ("psi", "attitude/psi-rad"),
            ("p", "velocities/p-rad_sec"), ("q", "velocities/q-rad_sec"), ("beta", "aero/beta-rad"),
            ("vt", "velocities/vtrue-fps"), ("h", "position/h-agl-ft"), ("hdot", "velocities/h-dot-fps"),
            ("psidot", "velocities/psidot-rad_sec"), ("lat", "position/lat-geod-rad"),
            ("lon", "position/long-gc-rad"), ("t", "simulation/sim-time-sec"),
            ("ail", "fcs/aileron-cmd-norm"), ("elev", "fcs/elevator-cmd-norm"), ("rud", "fcs/rudder-cmd-norm"),
            ("thr", "fcs/throttle-cmd-norm"))}
        self._get = {k: n.get_double_value for k, n in self._p.items()}
        self._put = {k: n.set_double_value for k, n in self._p.items()}
        # what advance() and read() call at every step / sample, looked up once
        self._loop_get = tuple(self._get[k] for k in ("phi", "p", "beta", "h", "hdot", "theta", "q", "vt"))
        self._loop_put = tuple(self._put[k] for k in ("ail", "rud", "elev", "thr"))
        self._read_get = tuple(self._get[k] for k in ("lat", "lon", "t", "h", "phi", "theta", "psi", "vt", "psidot"))
        self._thr0 = self._p["thr"].get_double_value()
        self._elev0 = self._p["elev"].get_double_value()
        self._theta0 = self._p["theta"].get_double_value()
        self._h_ref = altitude
        self._v_ref = airspeed
        self._i_roll = self._p["ail"].get_double_value() / self.gains.roll_ki if self.gains.roll_ki else 0.0
        self._i_alt = 0.0
        self._i_speed = 0.0
        self._t0 = self._p["t"].get_double_value()
        return self.state

    # --- flight ----------------------------------------------------------------------------------
    def step(self, bank_cmd: float) -> AircraftState:
        """One integration step (``1/rate`` s) with the inner loop tracking ``bank_cmd`` [rad, right
        wing down positive; clipped to the aircraft's tuned limit]."""
        self.advance(bank_cmd, 1)
        return self.state

    def advance(self, bank_cmd: float, n: int) -> None:
        """``n`` integration steps at the same bank command (no state object built in between).

        The loop body is the inner loop of the module doc, written with the property nodes' bound
        getters and setters and without function calls (it runs at every JSBSim step)."""
        g, dt = self.gains, self.dt
        lim = self.info.max_bank
        phi_c = bank_cmd if -lim <= bank_cmd <= lim else (lim if bank_cmd > 0 else -lim)
        phi_, p_, beta_, h_, hdot_, theta_, q_, vt_ = self._loop_get
        ail_, rud_, elev_, thr_ = self._loop_put
        kp, ki, kd, kb = g.roll_kp, g.roll_ki, g.roll_kd, g.beta_k
        kt, kq, kh, khd, khi, kl = g.pitch_k, g.pitch_kq, g.alt_k, g.alt_kd, g.alt_ki, g.bank_lift
        kv, kvi = g.speed_kp, g.speed_ki
        theta0, elev0, thr0, h_ref, v_ref = self._theta0, self._elev0, self._thr0, self._h_ref, self._v_ref
        i_roll, i_alt, i_speed = self._i_roll, self._i_alt, self._i_speed
        cos, run = math.cos, self.fdm.run
        for _ in range(n):
            phi = phi_()
            e = phi_c - phi
            ail = kp * e + ki * i_roll - kd * p_()
            if -1.0 < ail < 1.0:  # integrate only when the aileron is not saturated (anti-windup)
                i_roll += e * dt
            else:
                ail = 1.0 if ail > 0 else -1.0
            ail_(ail)
            rud = -kb * beta_()
            rud_(rud if -1.0 < rud < 1.0 else (1.0 if rud > 0 else -1.0))
            h_err = h_ref - h_() * FT
            c = cos(phi)
            c = c if c > 0.3 else 0.3  # noqa: FURB136 (a builtin call costs more in this loop)
            theta_c = theta0 + kh * h_err - khd * hdot_() * FT + khi * i_alt + kl * (1.0 / c - 1.0)
            theta_c = theta_c if -0.25 < theta_c < 0.35 else (0.35 if theta_c > 0 else -0.25)
            elev = elev0 - (kt * (theta_c - theta_()) - kq * q_())
            if -1.0 < elev < 1.0:
                i_alt += h_err * dt
            else:
                elev = 1.0 if elev > 0 else -1.0
            elev_(elev)
            v_err = v_ref - vt_() * FT
            thr = thr0 + kv * v_err + kvi * i_speed
            if 0.0 < thr < 1.0:
                i_speed += v_err * dt
            else:
                thr = 1.0 if thr > 0 else 0.0
            thr_(thr)
            run()
        self._i_roll, self._i_alt, self._i_speed = i_roll, i_alt, i_speed

    def read(self) -> tuple[float, float, float, float, float, float, float, float, float]:
        """The state after the last step as a plain tuple, in :class:`AircraftState`'s field order
        (what the flight loop reads at every sample: no object is built)."""
        lat, lon, t, h, phi, theta, psi, vt, psidot = self._read_get
        north, east = _north_east(lat(), lon())
        return (t() - self._t0, north, east, h() * FT, phi(), theta(), psi() % (2 * math.pi), vt() * FT, psidot())

    @property
    def state(self) -> AircraftState:
        """The state after the last step (:meth:`read` as an :class:`AircraftState`)."""
        return AircraftState(*self.read())


def bank_steps(aircraft: str, speed: float, altitude: float = 300.0, steps_deg=(10.0, 25.0, -10.0, -25.0, 0.0),
               hold: float = 15.0, settle: float = 6.0, sample: float = 0.5) -> list[dict]:
    """The inner loop's bank-step test in calm air: hold each bank command of ``steps_deg`` for
    ``hold`` s in sequence; over the last ``hold - settle`` s of each (sampled every ``sample`` s):
    the largest bank error [deg], the largest altitude and airspeed deviations [m, m/s], and the mean
    turn rate over the mean coordinated turn rate ``g tan(φ) / V`` (NaN for a level step)."""
    from ..units import G0

    ac = JSBSimAircraft(aircraft)
    ac.reset(altitude=altitude, airspeed=speed)
    n = round(sample / ac.dt)
    out = []
    for deg in steps_deg:
        cmd = math.radians(deg)
        ac.advance(cmd, round(settle / ac.dt))
        err, dh, dv, flown, coord = [], [], [], [], []
        for _ in range(round((hold - settle) / sample)):
            ac.advance(cmd, n)
            st = ac.state
            err.append(abs(math.degrees(st.roll - cmd)))
            dh.append(abs(st.altitude - altitude))
            dv.append(abs(st.airspeed - speed))
            flown.append(st.turn_rate)
            coord.append(G0 * math.tan(st.roll) / st.airspeed)
        out.append({"bank_deg": deg, "max_bank_error_deg": max(err), "max_altitude_error_m": max(dh),
                    "max_airspeed_error_m_s": max(dv),
                    "turn_rate_ratio": sum(flown) / sum(coord) if deg else math.nan})
    return out


def main(argv=None) -> None:
    """``python -m loiter.aircraft.jsbsim``: the bank-step test of every shipped aircraft."""
    speeds = {"J3Cub": 27.0, "c172x": 50.0}
    print("bank steps in calm air, 15 s each, measured over the last 9 s (after 6 s of settling)")
    for name in SHIPPED:
        for r in bank_steps(name, speeds[name]):
            print(f"{name:6s} {r['bank_deg']:+5.0f} deg: bank error <= {r['max_bank_error_deg']:.2f} deg, altitude "
                  f"<= {r['max_altitude_error_m']:.2f} m, airspeed <= {r['max_airspeed_error_m_s']:.2f} m/s, turn rate / "
                  f"(g tan phi / V) = {r['turn_rate_ratio']:.4f}")


__all__ = ["GAINS", "RATES", "TURBULENCE", "TURBULENCE_MODELS", "AircraftState", "Gains", "JSBSimAircraft", "bank_steps"]


if __name__ == "__main__":
    main()
