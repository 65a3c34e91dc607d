"""The MAVLink companion link, over real UDP sockets on 127.0.0.1 (ports chosen at run time).

The flights run loiter's own vehicle process (the JSBSim J3Cub speaking MAVLink like an ArduPlane in
GUIDED) in lock-step with the link on the vehicle's clock; nothing leaves the loopback interface.
"""

from __future__ import annotations

import csv
import math
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from loiter import ConfigError, load_scenario
from loiter.mavlink import messages as msgs
from loiter.mavlink.link import CompanionLink, Fallback, LinkConfig, LinkError

SCENARIOS = Path(__file__).resolve().parents[1] / "src" / "loiter" / "scenarios"
#: wall-clock bounds [s] of a flight's processes (they start JSBSim and numba; the flights take a
#: few tens of seconds on a loaded machine)
START_TIMEOUT = 120.0
FLIGHT_TIMEOUT = 240.0


def _listen():
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=191)
    return conn, conn.port.getsockname()[1]


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _calm(**over):
    """The J3Cub scenario in calm air, started 492 m from the target heading east: its slant range
    stays under 515 m on the way in (in the in-process flight), which DISTANCE_SENSOR can carry (up to
    655.34 m)."""
    base = {"wind.velocity": [0.0, 0.0], "wind.turbulence": "none", "initial.position": [-450.0, -200.0]}
    base.update(over)
    return load_scenario(SCENARIOS / "jsbsim-j3cub.toml").replace(**base)


def _vehicle(sc, tmp_path, port, *args):
    path = tmp_path / "scenario.toml"
    path.write_text(sc.to_toml())
    cmd = [sys.executable, "-m", "loiter.mavlink.vehicle", str(path), "--connect", f"udpout:127.0.0.1:{port}",
           "--record", str(tmp_path / "vehicle.csv"), *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _fly(sc, tmp_path, config: LinkConfig, *vehicle_args):
    """One lock-step flight over UDP: the vehicle process and the link (in this process); returns the
    link, the vehicle's record (columns as arrays) and its log."""
    conn, port = _listen()
    proc = _vehicle(sc, tmp_path, port, "--lockstep", *vehicle_args)
    try:
        link = CompanionLink(sc, LinkConfig(**{**config.__dict__, "heartbeat_timeout": START_TIMEOUT}),
                             clock="vehicle", connection=conn, record=True)
        link.connect()
        link.run(duration=sc.run.horizon, idle_timeout=60.0)
        _, err = proc.communicate(timeout=FLIGHT_TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        conn.close()
    assert proc.returncode == 0, err
    with open(tmp_path / "vehicle.csv") as fh:
        rows = list(csv.DictReader(fh))
    rec = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return link, rec, err


def test_the_loop_closes_over_udp_and_flies_the_loiter_like_the_in_process_flight(tmp_path):
    """200 s of the J3Cub in calm air with the range in DISTANCE_SENSOR: every instant got its command
    in lock-step, the vehicle flew exactly the roll the link sent, the aircraft settles on the circle
    (measured: mean |r - R| 1.16 m over 100-200 s, max 1.68 m, as in the in-process flight), and the
    flight is the in-process 6-DOF flight of the same scenario (same seeds, same noise) to within the
    MAVLink quantisation (float32 attitude and rates, centimetre ranges): measured largest gap in
    radius 0.39 m, in position 0.67 m."""
    from loiter.aircraft.flight import fly

    sc = _calm(**{"run.horizon": 200.0})
    link, rec, err = _fly(sc, tmp_path, LinkConfig())
    assert "no command within" not in err  # lock-step: no instant waited for its command
    t = rec["t"]
    # one command per instant but the last (the link stops at 200 s, the vehicle has nothing to advance to)
    assert len(t) == 2001 and rec["commands"][-1] >= 2000
    assert (rec["mode"] == msgs.ARDUPLANE_GUIDED).all()  # GUIDED was asked for before the first target
    # the roll flown by the inner loop is the one sent (quaternion round trip in float32)
    sent = np.array([h["roll"] for h in link.history])
    assert len(sent) == len(t) - 1
    assert np.max(np.abs(rec["bank_cmd"][:-1] - sent)) < 1e-5
    assert [e[1].split(":")[0] for e in link.events] == ["guidance"]  # never stale
    assert link.controller.state.samples == 2000 and np.nanmax(rec["range_sent"]) < 600.0
    R = sc.guidance.radius
    r = np.hypot(rec["north"], rec["east"])
    late = t >= 100.0
    assert np.mean(np.abs(r[late] - R)) < 3.0 and np.max(np.abs(r[late] - R)) < 5.0
    # the same flight in one process
    out = fly(sc)
    L = sc.normalisation().length
    r_in = np.hypot(out["rec"][:, 0], out["rec"][:, 1]) * L
    assert len(r_in) == len(r)
    assert np.max(np.abs(r - r_in)) < 1.0


def test_a_stale_range_flies_the_fallback_within_the_stated_time_and_guidance_resumes(tmp_path):
    """The vehicle sends no range from 15 s to 25 s (the range in a NAMED_VALUE_FLOAT here). With
    --stale-after 1 s at 10 Hz the link flies the fallback (here a 20 deg left circle) from the first
    tick more than 1 s after the last sample (14.9 s): at most 1 s + one period later; the vehicle
    flies it; the first sample after the gap (25.0 s) returns the link to the controller at that tick."""
    sc = _calm(**{"run.horizon": 40.0})
    cfg = LinkConfig(stale_after=1.0, fallback=Fallback.parse("circle:-20"), range_source="named:RANGE")
    link, rec, _ = _fly(sc, tmp_path, cfg, "--range-gap", "15", "25", "--range-message", "named")
    kinds = [(round(t, 3), text.split(":")[0]) for t, text in link.events]
    assert [k for _, k in kinds] == ["guidance", "fallback", "guidance"], link.events
    t_fall, t_back = kinds[1][0], kinds[2][0]
    assert 14.9 + 1.0 <= t_fall + 1e-9 and t_fall <= 14.9 + 1.0 + 0.1 + 1e-9
    assert t_back == pytest.approx(25.0, abs=1e-6)
    t = rec["t"]
    assert np.isnan(rec["range_sent"][(t >= 15.0) & (t < 25.0)]).all()
    during = (t >= t_fall) & (t < 25.0)
    assert np.max(np.abs(rec["bank_cmd"][during] - math.radians(-20.0))) < 1e-5
    # the aircraft banks into the circle (the inner loop settles in a few seconds)
    settled = (t >= t_fall + 5.0) & (t < 25.0)
    assert np.max(np.abs(rec["roll"][settled] - math.radians(-20.0))) < math.radians(2.0)
    # before the gap and after it, the controller's commands, not the fallback's
    hist = {round(h["t"], 3): h for h in link.history}
    for tt in (10.0, 14.9, 25.0, 30.0):
        assert hist[tt]["mode"] == "guidance" and hist[tt]["roll"] == hist[tt]["bank_law"]


def test_no_heartbeat_refuses_to_start_with_one_line(tmp_path):
    """A vehicle that sends everything but a HEARTBEAT: the link hears it and still refuses; the CLI
    says so in one line, exit code 2."""
    sc = _calm(**{"run.horizon": 30.0})
    conn, port = _listen()
    proc = _vehicle(sc, tmp_path, port, "--no-heartbeat", "--wait", "60")
    try:
        first = conn.recv_match(type="ATTITUDE", blocking=True, timeout=START_TIMEOUT)
        assert first is not None  # the vehicle is talking
        link = CompanionLink(sc, LinkConfig(heartbeat_timeout=1.0), connection=conn)
        with pytest.raises(LinkError, match=r"no heartbeat from an autopilot .* within 1 s; refusing to start"):
            link.connect()
    finally:
        proc.kill()
        proc.communicate()
        conn.close()
    port = _free_port()
    res = subprocess.run([sys.executable, "-m", "loiter", "mavlink", "--connect", f"udpin:127.0.0.1:{port}",
                          "--heartbeat-timeout", "0.5", "-q"], check=False, capture_output=True, text=True, timeout=START_TIMEOUT)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: no heartbeat from an autopilot"), res.stderr


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_the_link_on_an_injected_clock_reads_the_messages_and_falls_back_on_time():
    """A hand-driven peer on UDP and an injected clock: DISTANCE_SENSOR in centimetres (a reading
    outside [min, max] is none), the heading rate from ATTITUDE's body rates, the ArduPlane message
    (type mask 198, the roll in the quaternion, pitch and yaw the vehicle's), the fallback when the
    range is older than --stale-after, and the PX4 form (type mask 7, thrust)."""
    sc = _calm()
    conn, port = _listen()
    peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    clock = _Clock()
    try:
        peer.mav.heartbeat_send(1, 3, 1, msgs.ARDUPLANE_GUIDED, 4)
        link = CompanionLink(sc, LinkConfig(stale_after=0.5, set_mode=False), clock=clock, connection=conn)
        link.connect()

        def exchange(*sends):
            for s in sends:
                s()
            while link.poll(1.0) == 0:
                pass

        roll, pitch, yaw, q, r = math.radians(-10.0), math.radians(3.0), math.radians(40.0), 0.02, 0.15
        exchange(lambda: peer.mav.distance_sensor_send(0, 10, 60000, 40000, 0, 0, 0, 0),
                 lambda: peer.mav.attitude_send(0, roll, pitch, yaw, 0.0, q, r))
        assert link.attitude.heading_rate == pytest.approx((q * math.sin(roll) + r * math.cos(roll)) / math.cos(pitch),
                                                           rel=1e-6)
        sent = link.tick()
        assert link.mode == "guidance" and link.controller.state.samples == 1
        assert link.controller.state.held_range_sq == pytest.approx(400.0**2 - 150.0**2, rel=1e-9)  # slant -> horizontal
        got = peer.recv_match(type="SET_ATTITUDE_TARGET", blocking=True, timeout=5.0)
        assert got.type_mask == msgs.ARDUPLANE_ROLL_ONLY == 198
        r_, p_, y_ = msgs.euler(got.q)
        assert r_ == pytest.approx(sent, abs=1e-6) and p_ == pytest.approx(pitch, abs=1e-6)
        assert y_ == pytest.approx(yaw, abs=1e-6)
        assert msgs.arduplane_roll(got.type_mask, got.q) == pytest.approx(sent, abs=1e-6)
        assert (got.target_system, got.target_component) == (1, 1)
        # a reading at UINT16_MAX (unknown) or beyond max_distance is not a sample
        exchange(lambda: peer.mav.distance_sensor_send(0, 10, 60000, 65535, 0, 0, 0, 0),
                 lambda: peer.mav.distance_sensor_send(0, 10, 60000, 61000, 0, 0, 0, 0))
        for k in range(1, 6):
            clock.t = 0.1 * k
            link.tick()
            assert link.mode == "guidance"
        clock.t = 0.6  # 0.6 s after the last sample > 0.5 s
        assert link.tick() == 0.0 and link.mode == "fallback"
        assert link.controller.state.samples == 1
        exchange(lambda: peer.mav.distance_sensor_send(0, 10, 60000, 39000, 0, 0, 0, 0))
        clock.t = 0.7
        link.tick()
        assert link.mode == "guidance" and link.controller.state.samples == 2
        assert [t for t, _ in link.events] == [0.0, 0.6, 0.7]
        # PX4: full attitude, the thrust, the pitch held
        px4 = CompanionLink(sc, LinkConfig(autopilot="px4", thrust=0.6, pitch=math.radians(2.0), set_mode=False),
                            clock=clock, connection=conn)
        px4.target_system = px4.target_component = 1
        while peer.recv_match(blocking=True, timeout=0.2) is not None:
            pass  # the earlier ticks' targets
        px4.send_roll(math.radians(15.0))
        got = peer.recv_match(type="SET_ATTITUDE_TARGET", blocking=True, timeout=5.0)
        assert got.type_mask == msgs.PX4_ATTITUDE == 7 and got.thrust == pytest.approx(0.6)
        r_, p_, _ = msgs.euler(got.q)
        assert r_ == pytest.approx(math.radians(15.0), abs=1e-6) and p_ == pytest.approx(math.radians(2.0), abs=1e-6)
        assert msgs.arduplane_roll(got.type_mask, got.q) == pytest.approx(math.radians(15.0), abs=1e-6)
    finally:
        peer.close()
        conn.close()


def test_named_value_float_range_source_takes_only_its_name():
    sc = _calm()
    conn, port = _listen()
    peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    clock = _Clock()
    try:
        peer.mav.heartbeat_send(1, 3, 1, msgs.ARDUPLANE_GUIDED, 4)
        link = CompanionLink(sc, LinkConfig(range_source="named:BEACON", set_mode=False), clock=clock, connection=conn)
        link.connect()
        peer.mav.named_value_float_send(0, b"OTHER", 900.0)
        peer.mav.distance_sensor_send(0, 10, 60000, 50000, 0, 0, 0, 0)
        peer.mav.named_value_float_send(0, b"BEACON", 1234.5)
        while link.last_range is None:
            assert link.poll(5.0) > 0
        link.poll(0.2)
        assert link.last_range[1] == pytest.approx(1234.5, abs=1e-3)
    finally:
        peer.close()
        conn.close()


@pytest.mark.parametrize(("over", "words"), [
    ({"rate": 0.1}, "--rate: must be in [0.5, 100] Hz"),
    ({"stale_after": 0.01}, "--stale-after: must be in [1/rate = 0.1, 60] s"),
    ({"range_source": "named:"}, "--range-source"),
    ({"autopilot": "inav"}, "--autopilot"),
    ({"thrust": 2.0}, "--thrust"),
])
def test_bad_link_options_are_refused_in_one_line(over, words):
    with pytest.raises(ConfigError) as exc:
        LinkConfig(**over).checked(_calm())
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_fallbacks_parse_to_the_stated_bank():
    sc = _calm()
    assert Fallback.parse("level") == Fallback("level", 0.0)
    assert Fallback.parse("circle:15").bank == pytest.approx(math.radians(15.0))
    # the loiter's own circle: atan(v^2 / (g R)), to the left for a counter-clockwise loiter
    assert Fallback.parse("circle", sc).bank == pytest.approx(-math.atan(27.0**2 / (9.80665 * 250.0)))
    for bad in ("circle:90", "circle:x", "spiral"):
        with pytest.raises(ConfigError, match="--fallback"):
            Fallback.parse(bad, sc)


def test_the_cli_refuses_bad_options_with_one_line():
    res = subprocess.run([sys.executable, "-m", "loiter", "mavlink", "--rate", "1000", "--heartbeat-timeout", "0.2"],
                         check=False, capture_output=True, text=True, timeout=START_TIMEOUT)
    assert res.returncode == 2 and res.stderr.strip() == "error: --rate: must be in [0.5, 100] Hz (got 1000.0)"


def test_ctrl_c_stops_the_cli_cleanly_after_sending_the_fallback_once(tmp_path):
    """``loiter mavlink`` flying a real-time vehicle: SIGINT ends it with exit code 0, no traceback,
    and the log says the fallback went out."""
    import signal
    import time

    sc = _calm(**{"run.horizon": 60.0})
    port = _free_port()
    (tmp_path / "scenario.toml").write_text(sc.to_toml())
    # as from a terminal: SIGINT delivered, at its default. A test worker can hand its children SIGINT
    # ignored or blocked (inherited across exec), and then Python never raises KeyboardInterrupt: in
    # fresh-clone CI runs the link flew on for its whole horizon after the signal
    inherited = (signal.getsignal(signal.SIGINT), signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, []))

    def as_from_a_terminal():
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    link = subprocess.Popen([sys.executable, "-m", "loiter", "mavlink", str(tmp_path / "scenario.toml"), "--connect",
                             f"udpin:127.0.0.1:{port}", "--heartbeat-timeout", str(START_TIMEOUT)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=as_from_a_terminal)
    proc = None
    try:
        proc = _vehicle(sc, tmp_path, port, "--speed", "1")
        seen = []
        deadline = time.monotonic() + START_TIMEOUT
        while time.monotonic() < deadline:
            line = link.stderr.readline()
            seen.append(line)
            if "guidance: range received" in line or not line:
                break
        assert any("guidance: range received" in s for s in seen), "".join(seen)
        time.sleep(1.0)
        link.send_signal(signal.SIGINT)
        # a link that is still compiling a compiled function for its first commands (an empty kernel
        # cache, a busy machine: a fresh clone's test run) takes the interrupt when that returns
        try:
            _, err = link.communicate(timeout=START_TIMEOUT)
        except subprocess.TimeoutExpired:
            link.kill()
            _, rest = link.communicate()
            pytest.fail(f"no exit {START_TIMEOUT:g} s after SIGINT (this process's SIGINT handler and blocked: "
                        f"{inherited}); the link's log:\n{''.join(seen)}{rest}")
    finally:
        for p in (link, proc):
            if p is not None and p.poll() is None:
                p.kill()
                p.communicate()
    assert link.returncode == 0, err
    assert "Traceback" not in err and "stopped: sent the fallback once (wings level)" in err


def test_the_vehicle_reads_the_mask_like_arduplane_and_takes_targets_in_guided_only():
    """ArduPlane's reading of the type mask (inverted; the roll is taken when the attitude bit or the
    roll-rate bit is clear), and the vehicle process's use of it: ignored in FBWA, flown in GUIDED."""
    from loiter.mavlink.vehicle import SimulatedVehicle

    q = msgs.quaternion(math.radians(12.0), 0.05, 1.0)
    assert msgs.arduplane_roll(198, q) == pytest.approx(math.radians(12.0), abs=1e-12)   # roll only
    assert msgs.arduplane_roll(0, q) == pytest.approx(math.radians(12.0), abs=1e-12)     # everything
    assert msgs.arduplane_roll(7, q) == pytest.approx(math.radians(12.0), abs=1e-12)     # PX4's form
    assert msgs.arduplane_roll(0b10000001, q) is None  # attitude and roll rate ignored: no roll

    class _Mav:
        def __init__(self):
            self.acks = []

        def command_ack_send(self, command, result):
            self.acks.append((command, result))

    class _Conn:
        mav = _Mav()

    mav = msgs.mav.MAVLink(None)
    target = mav.set_attitude_target_encode(0, 1, 1, 198, q, 0.0, 0.0, 0.0, 0.0)
    set_guided = mav.command_long_encode(1, 1, msgs.mav.MAV_CMD_DO_SET_MODE, 0, 1, msgs.ARDUPLANE_GUIDED, 0, 0, 0, 0, 0)
    set_auto = mav.command_long_encode(1, 1, msgs.mav.MAV_CMD_DO_SET_MODE, 0, 1, 10, 0, 0, 0, 0, 0)
    v = SimulatedVehicle(_calm())
    v.conn = _Conn()
    v._handle(target, 1.0)
    assert v.mode == msgs.ARDUPLANE_FBWA and v.bank == 0.0 and v.commands == 1  # FBWA: not taken
    v._handle(set_guided, 1.0)
    v._handle(target, 1.1)
    assert v.mode == msgs.ARDUPLANE_GUIDED and v.bank == pytest.approx(math.radians(12.0), abs=1e-6)
    v._handle(set_auto, 1.2)  # a mode the vehicle does not fly: denied, GUIDED kept
    assert v.mode == msgs.ARDUPLANE_GUIDED
    assert [r for _, r in _Conn.mav.acks] == [msgs.mav.MAV_RESULT_ACCEPTED, msgs.mav.MAV_RESULT_DENIED]
