"""The MAVLink autopilot (asv_sim.autopilot) seen through RAW pymavlink clients, not the bridge.

In-process tests drive Autopilot.poll with a simulated clock (fast, exact sim times); the
integration test starts sim_node as a real process and flies the boat over TCP.
"""
import math
import select
import socket
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from asv_sim.autopilot import Autopilot, AutopilotSettings, AutopilotTelemetry, Mode
from asv_common.frames import local_to_global

HOME = (29.7495, 107.2625)
GCS = mav.MAV_TYPE_GCS


def connect(port: int, timeout_s: float = 30.0, wait: bool = True):
    """A raw pymavlink TCP client; with wait, first probe until the server listens (retry on refusal)."""
    deadline = time.monotonic() + timeout_s
    while wait:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                break
        except OSError:
            if time.monotonic() > deadline:
                raise
            select.select([], [], [], 0.1)
    return mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)


def drain(conn, into: list) -> None:
    while True:
        m = conn.recv_match(blocking=False)
        if m is None:
            return
        if m.get_type() != "BAD_DATA":
            into.append(m)


class Rig:
    """An Autopilot on a free port, a raw client, and a simulated clock."""

    def __init__(self, **settings) -> None:
        self.ap = Autopilot(AutopilotSettings(mavlink_port=0, **settings), home_lat_deg=HOME[0],
                            home_lon_deg=HOME[1], max_speed_mps=0.8, max_yaw_rate_radps=1.0)
        self.port = self.ap.start()
        self.t = 0.0
        self.telem = AutopilotTelemetry(3.0, 4.0, math.radians(30.0), 0.2, 0.1, -0.05, 0.3, 0.25)
        self.ap.poll(self.t, self.telem)
        self.client = connect(self.port, wait=False)
        self.msgs: list = []
        self.out = None

    def pump(self, seconds: float, dt: float = 0.05, heartbeat: bool = True, each=None) -> list:
        """Advance sim time by `seconds`, polling the autopilot each dt; GCS heartbeat each 1 s."""
        start = len(self.msgs)
        next_hb = self.t
        for _ in range(max(1, int(round(seconds / dt)))):
            self.t += dt
            if heartbeat and self.t >= next_hb:
                self.client.mav.heartbeat_send(GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_hb = self.t + 1.0
            if each is not None:
                each(self)
            self.out = self.ap.poll(self.t, self.telem)
            select.select([self.client.port], [], [], 0.002)
            drain(self.client, self.msgs)
        return self.msgs[start:]

    def command(self, cmd: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.client.mav.command_long_send(1, 1, cmd, 0, *p)
        for _ in range(50):
            for m in self.pump(0.05):
                if m.get_type() == "COMMAND_ACK" and m.command == cmd:
                    return m.result
        raise AssertionError(f"no COMMAND_ACK for {cmd}")

    def guided_armed(self) -> None:
        assert self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.GUIDED) == mav.MAV_RESULT_ACCEPTED
        assert self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED

    def setpoint(self, mask: int, vx: float, vy: float = 0.0, yaw_rate: float = 0.0, frame: int = mav.MAV_FRAME_BODY_NED):
        self.client.mav.set_position_target_local_ned_send(0, 1, 1, frame, mask, 0, 0, 0, vx, vy, 0, 0, 0, 0, 0, yaw_rate)

    def close(self) -> None:
        self.client.close()
        self.ap.close()


@pytest.fixture
def rig():
    r = Rig()
    try:
        yield r
    finally:
        r.close()


def last(msgs, kind):
    found = [m for m in msgs if m.get_type() == kind]
    assert found, f"no {kind} among {sorted({m.get_type() for m in msgs})}"
    return found[-1]


def test_telemetry_frames_and_heartbeat(rig):
    msgs = rig.pump(1.5)
    hb = last(msgs, "HEARTBEAT")
    assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_SURFACE_BOAT, mav.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.custom_mode == Mode.MANUAL and not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    tm = rig.telem
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.vx, lp.vy) == pytest.approx((tm.y_m, tm.x_m, tm.vy_mps, tm.vx_mps), abs=1e-6)
    assert abs(lp.time_boot_ms - rig.t * 1000.0) <= 60      # sim time in ms
    att = last(msgs, "ATTITUDE")
    assert att.yaw == pytest.approx(math.pi / 2 - tm.yaw_rad, abs=1e-6)
    assert att.yawspeed == pytest.approx(-tm.yaw_rate_radps, abs=1e-6)
    gp = last(msgs, "GLOBAL_POSITION_INT")
    lat, lon = local_to_global(tm.x_m, tm.y_m, *HOME)
    assert (gp.lat, gp.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert gp.hdg == 6000 and (gp.vx, gp.vy) == (round(tm.vy_mps * 100), round(tm.vx_mps * 100))
    hud = last(msgs, "VFR_HUD")
    assert hud.heading == 60 and hud.airspeed == pytest.approx(0.3) and hud.throttle == 25
    assert hud.groundspeed == pytest.approx(math.hypot(tm.vx_mps, tm.vy_mps), abs=1e-6)
    assert last(msgs, "SYS_STATUS").battery_remaining == 100
    # default rates, in sim time: HEARTBEAT 1 Hz, ATTITUDE 10 Hz
    beats = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    atts = [m for m in msgs if m.get_type() == "ATTITUDE"]
    assert 1 <= len(beats) <= 3 and 13 <= len(atts) <= 17


def test_modes_arming_and_acks(rig):
    A = mav
    assert rig.command(A.MAV_CMD_DO_SET_MODE, 1, 99) == A.MAV_RESULT_DENIED        # no such Rover mode
    assert rig.command(A.MAV_CMD_NAV_TAKEOFF) == A.MAV_RESULT_UNSUPPORTED
    rig.guided_armed()
    hb = last(rig.pump(1.1), "HEARTBEAT")
    assert hb.custom_mode == Mode.GUIDED and hb.base_mode & A.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == A.MAV_STATE_ACTIVE
    # SET_MODE message (ArduPilot acks it with command = 11)
    rig.client.mav.set_mode_send(1, A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.HOLD)
    msgs = rig.pump(1.1)
    ack = last(msgs, "COMMAND_ACK")
    assert (ack.command, ack.result) == (A.MAVLINK_MSG_ID_SET_MODE, A.MAV_RESULT_ACCEPTED)
    assert last(msgs, "HEARTBEAT").custom_mode == Mode.HOLD and rig.out.powered and rig.out.u_ref_mps == 0.0
    assert rig.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 0) == A.MAV_RESULT_ACCEPTED
    rig.pump(0.1)
    assert not rig.ap.armed and not rig.out.powered


def test_velocity_yawrate_setpoint_maps_frd_to_flu_and_is_clamped(rig):
    mask = 1511
    rig.setpoint(mask, 0.5, yaw_rate=0.3)      # not armed / not GUIDED: ignored
    rig.pump(0.2)
    assert not rig.out.powered and rig.ap.stats["setpoint_ignored_not_guided"] == 1
    rig.guided_armed()
    rig.setpoint(mask, 0.5, yaw_rate=0.3)       # clockwise seen from above -> negative ENU rate
    rig.pump(0.2)
    assert rig.out.powered and (rig.out.u_ref_mps, rig.out.r_ref_radps) == pytest.approx((0.5, -0.3), abs=1e-6)
    rig.setpoint(mask, 5.0, yaw_rate=-4.0, frame=mav.MAV_FRAME_BODY_OFFSET_NED)
    rig.pump(0.2)
    assert (rig.out.u_ref_mps, rig.out.r_ref_radps) == pytest.approx((0.8, 1.0))
    assert rig.ap.stats["setpoint_clamped"] == 1
    rig.setpoint(mask, 0.5, frame=mav.MAV_FRAME_GLOBAL)         # unsupported frame: ignored
    rig.setpoint(0b110111111000, 1.0, 1.0)                     # position target: unsupported
    rig.setpoint(mask, float("nan"))
    rig.pump(0.2)
    assert rig.out.u_ref_mps == pytest.approx(0.8)
    st = rig.ap.stats
    assert (st["setpoint_unsupported_frame"], st["setpoint_unsupported_mask"], st["setpoint_nonfinite"]) == (1, 1, 1)


@pytest.mark.parametrize("vx, vy, course_offset", [(0.0, 0.5, -math.pi / 2), (0.4, -0.4, math.pi / 4), (0.6, 0.0, 0.0)])
def test_velocity_only_setpoint_steers_to_the_course(rig, vx, vy, course_offset):
    rig.guided_armed()
    rig.setpoint(3559, vx, vy)
    rig.pump(0.1)
    speed = math.hypot(vx, vy)
    assert rig.out.u_ref_mps == pytest.approx(speed, abs=1e-6)
    want = max(-1.0, min(1.0, 2.0 * course_offset))            # heading gain 2 /s, clamped to 1 rad/s
    assert rig.out.r_ref_radps == pytest.approx(want, abs=1e-6)
    # once the boat points along the course the turn stops: the course is fixed in the world
    rig.telem = AutopilotTelemetry(3.0, 4.0, rig.telem.yaw_rad + course_offset, 0.0, 0.0, 0.0)
    rig.pump(0.1)
    assert rig.out.r_ref_radps == pytest.approx(0.0, abs=1e-6) and rig.out.u_ref_mps == pytest.approx(speed)


def test_guided_timeout_stops_the_boat(rig):
    rig.guided_armed()
    rig.pump(2.0, each=lambda r: r.setpoint(1511, 0.6))
    assert rig.out.u_ref_mps == pytest.approx(0.6)
    rig.pump(2.9)                                     # < GUID_TIMEOUT (3 s) since the last setpoint
    assert rig.out.u_ref_mps == pytest.approx(0.6)
    rig.pump(0.3)
    assert rig.out.powered and (rig.out.u_ref_mps, rig.out.r_ref_radps) == (0.0, 0.0)
    assert rig.ap.mode == Mode.GUIDED and rig.ap.stats["guided_timeouts"] == 1


def test_gcs_heartbeat_failsafe_switches_to_hold(rig):
    """Rover's GCS failsafe: FS_GCS_TIMEOUT (5 s) without a SYSID_MYGCS heartbeat, then FS_TIMEOUT
    (1.5 s) more -> FS_ACTION (Hold); heartbeats of another sysid, arming and mode changes do not
    count as the GCS."""
    rig.guided_armed()
    rig.pump(10.0, each=lambda r: r.setpoint(1511, 0.5))       # heartbeats flowing: stays GUIDED
    assert rig.ap.mode == Mode.GUIDED
    rig.client.mav.heartbeat_send(GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    rig.pump(0.05, heartbeat=False)                              # the last heartbeat arrives now
    other = connect(rig.port, wait=False)
    other.mav.srcSystem = 77
    try:
        def keep_busy(r):
            r.setpoint(1511, 0.5)
            other.mav.heartbeat_send(GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)   # not SYSID_MYGCS
        rig.pump(6.4, heartbeat=False, each=keep_busy)
        assert rig.ap.mode == Mode.GUIDED and not rig.ap.failsafe    # 5 s + 1.5 s not yet over
        msgs = rig.pump(0.2, heartbeat=False, each=keep_busy)
    finally:
        other.close()
    assert rig.ap.mode == Mode.HOLD and rig.ap.failsafe
    assert rig.out.powered and rig.out.u_ref_mps == 0.0
    assert any(m.get_type() == "STATUSTEXT" and m.text == "GCS Failsafe" for m in msgs)
    hb = last(rig.pump(1.1, heartbeat=False), "HEARTBEAT")
    assert hb.custom_mode == Mode.HOLD and hb.system_status == mav.MAV_STATE_CRITICAL
    # the GCS comes back: the failsafe clears, the mode stays HOLD (Rover does not switch back)
    msgs = rig.pump(1.1)
    assert not rig.ap.failsafe and rig.ap.mode == Mode.HOLD
    assert any(m.get_type() == "STATUSTEXT" and m.text == "GCS Failsafe Cleared" for m in msgs)


def test_params_over_mavlink(rig):
    rig.client.mav.param_request_list_send(1, 1)
    pvs = [m for m in rig.pump(0.3) if m.get_type() == "PARAM_VALUE"]
    vals = {m.param_id: m.param_value for m in pvs}
    assert {m.param_count for m in pvs} == {len(vals)} and sorted(m.param_index for m in pvs) == list(range(len(vals)))
    for name in ("SYSID_THISMAV", "SYSID_MYGCS", "FS_ACTION", "FS_TIMEOUT", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT",
                 "GUID_TIMEOUT", "CRUISE_SPEED", "WP_SPEED"):
        assert name in vals
    assert (vals["FRAME_CLASS"], vals["SYSID_THISMAV"], vals["SYSID_MYGCS"], vals["GUID_TIMEOUT"]) == (2, 1, 255, 3.0)
    rig.client.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 1.5, mav.MAV_PARAM_TYPE_REAL32)
    pv = last(rig.pump(0.2), "PARAM_VALUE")
    assert (pv.param_id, pv.param_value) == ("GUID_TIMEOUT", 1.5) and rig.ap.params["GUID_TIMEOUT"] == 1.5
    rig.guided_armed()
    rig.setpoint(1511, 0.5)
    rig.pump(1.4)
    assert rig.out.u_ref_mps == 0.5
    msgs = rig.pump(0.2)
    assert rig.out.u_ref_mps == 0.0
    assert any(m.get_type() == "STATUSTEXT" and m.text.startswith("Guided: no target") for m in msgs)


@pytest.mark.parametrize("name, value", [("GUID_TIMEOUT", 600.0), ("FS_TIMEOUT", 0.5), ("FS_GCS_TIMEOUT", 600.0),
                                         ("FS_ACTION", 2.5), ("SYSID_MYGCS", 0), ("FRAME_CLASS", 1),
                                         ("SYSID_THISMAV", 7), ("WP_SPEED", float("nan"))])
def test_param_writes_outside_ardupilot_ranges_are_refused(rig, name, value):
    rig.client.mav.param_request_read_send(1, 1, name.encode(), -1)
    before = last(rig.pump(0.2), "PARAM_VALUE").param_value
    rig.client.mav.param_set_send(1, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32)
    msgs = rig.pump(0.2)
    pv = last(msgs, "PARAM_VALUE")
    assert (pv.param_id, pv.param_value) == (name, before) and rig.ap.params[name] == before
    assert any(m.get_type() == "STATUSTEXT" and "denied" in m.text for m in msgs)


def test_malformed_bytes_and_disconnects_are_survived(rig):
    rng = np.random.default_rng(5)
    rig.client.port.sendall(rng.integers(0, 256, 8000, dtype=np.uint8).tobytes())
    rig.client.port.sendall(bytes([0xFD, 0xFF, 0, 0, 0, 1, 1, 0, 0, 0]) + b"\x00" * 300)   # bogus v2 header
    rig.pump(0.2)
    assert rig.ap.stats["bad_data"] > 0
    # the parser re-synchronises: a valid command afterwards is answered
    assert rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    other = connect(rig.port, wait=False)
    rig.pump(0.2)
    assert len(rig.ap.clients) == 2
    other.close()
    rig.pump(0.2)
    assert len(rig.ap.clients) == 1 and rig.ap.stats["clients_dropped"] == 1 and rig.ap.stats["clients_connected"] == 2
    assert any(m.get_type() == "HEARTBEAT" for m in rig.pump(1.1))


# ----------------------------------------------------------------------------------------------
# integration: sim_node as a real process, flown with raw pymavlink clients

FLOW = (0.03, -0.02)
SCENARIO = f"""
description: autopilot integration test (open water, weak current)
area: {{x_min: 0.0, y_min: 0.0, x_max: 20.0, y_max: 20.0}}
boat: {{start: {{x: 5.0, y: 5.0, yaw_deg: 30.0}}}}
mission: {{final_target: [18.0, 18.0], timeout_s: 500.0}}
floaters: {{positions: [[15.0, 3.0], [3.0, 15.0]], random_walk_std: 0.0}}
obstacles:
  - {{radius_m: 0.3, start: [5.0, 9.0], velocity_mps: [0.0, 0.0]}}
  - {{radius_m: 0.3, start: [18.0, 18.0], velocity_mps: [0.0, 0.0]}}
flow:
  - {{type: uniform, velocity_mps: [{FLOW[0]}, {FLOW[1]}]}}
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Clients:
    """Pumps several raw clients: GCS heartbeats every 0.2 s wall from the first, reads all."""

    def __init__(self, ros, conns) -> None:
        self.ros, self.conns = ros, conns
        self.msgs = [[] for _ in conns]
        self._hb = 0.0
        self.each = None

    def pump(self) -> None:
        now = time.monotonic()
        if now - self._hb > 0.2:
            self.conns[0].mav.heartbeat_send(GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._hb = now
        if self.each is not None:
            self.each()
        for c, into in zip(self.conns, self.msgs):
            drain(c, into)

    def wait(self, cond, timeout_s, what):
        def check():
            self.pump()
            return cond()
        self.ros.wait_for(check, timeout_s, what)

    def latest(self, k, kind):
        for m in reversed(self.msgs[k]):
            if m.get_type() == kind:
                return m
        return None

    def ack(self, k, cmd, timeout_s=10.0):
        start = len(self.msgs[k])
        found = []

        def got():
            found[:] = [m for m in self.msgs[k][start:] if m.get_type() == "COMMAND_ACK" and m.command == cmd]
            return bool(found)
        self.wait(got, timeout_s, f"COMMAND_ACK {cmd}")
        return found[0].result


@pytest.mark.integration
def test_sim_node_flown_over_mavlink(ros, tmp_path):
    from asv_uav_msgs.msg import DynamicObstacleArray, FloaterTrackArray, FlowField, MissionStatus
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock

    from asv_common import qos

    path = tmp_path / "open_water.yaml"
    path.write_text(SCENARIO)
    port = free_port()
    ros.start("asv_sim.sim_node", params={"scenario_path": str(path), "rtf": 5.0, "mavlink_port": port},
              name="sim_node", log_dir=tmp_path)
    got = {}
    for topic, typ, q in (("/clock", Clock, qos.CLOCK), ("/sim/odom", Odometry, qos.STATE),
                          ("/sim/mission_status", MissionStatus, qos.STATE), ("/sim/flow_truth", FlowField, qos.STATE),
                          ("/sim/floaters", FloaterTrackArray, qos.STATE), ("/asv/obstacles", DynamicObstacleArray, qos.SENSOR)):
        ros.node.create_subscription(typ, topic, lambda m, t=topic: got.__setitem__(t, m), q)

    c1 = connect(port)
    c2 = connect(port)
    cl = Clients(ros, [c1, c2])
    try:
        # both clients get HEARTBEATs of a surface boat with an ArduPilot autopilot
        cl.wait(lambda: cl.latest(0, "HEARTBEAT") and cl.latest(1, "HEARTBEAT"), 30.0, "heartbeats on both clients")
        for k in (0, 1):
            hb = cl.latest(k, "HEARTBEAT")
            assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_SURFACE_BOAT, mav.MAV_AUTOPILOT_ARDUPILOTMEGA)

        c1.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, Mode.GUIDED, 0, 0, 0, 0, 0)
        assert cl.ack(0, mav.MAV_CMD_DO_SET_MODE) == mav.MAV_RESULT_ACCEPTED
        c1.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert cl.ack(0, mav.MAV_CMD_COMPONENT_ARM_DISARM) == mav.MAV_RESULT_ACCEPTED

        # SET_MESSAGE_INTERVAL on client 2 only: ATTITUDE every 0.5 sim s
        c2.mav.command_long_send(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mav.MAVLINK_MSG_ID_ATTITUDE,
                                 500000, 0, 0, 0, 0, 0)
        assert cl.ack(1, mav.MAV_CMD_SET_MESSAGE_INTERVAL) == mav.MAV_RESULT_ACCEPTED
        mark = [len(m) for m in cl.msgs]

        # fly forward at 0.5 m/s for 6 sim s
        start = cl.latest(0, "LOCAL_POSITION_NED")
        cl.each = lambda: c1.mav.set_position_target_local_ned_send(
            0, 1, 1, mav.MAV_FRAME_BODY_NED, 1511, 0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0)
        cl.wait(lambda: cl.latest(0, "LOCAL_POSITION_NED").time_boot_ms - start.time_boot_ms > 6000,
                30.0, "6 sim s of forward motion")
        end = cl.latest(0, "LOCAL_POSITION_NED")
        hud = cl.latest(0, "VFR_HUD")
        att = cl.latest(0, "ATTITUDE")
        dn, de = end.x - start.x, end.y - start.y
        dt = (end.time_boot_ms - start.time_boot_ms) / 1000.0
        heading_ned = att.yaw
        assert math.hypot(dn, de) > 0.6 * 0.5 * dt                      # it moved (after accelerating)
        course = math.atan2(de, dn)                                       # NED course from north, clockwise
        assert abs(math.remainder(course - heading_ned, 2 * math.pi)) < math.radians(8.0)
        assert abs(math.remainder(heading_ned - math.radians(60.0), 2 * math.pi)) < math.radians(2.0)
        assert hud.airspeed == pytest.approx(0.5, abs=0.03)

        # rates: client 1 keeps the default 10 Hz ATTITUDE, client 2 gets 2 Hz
        def gaps(k):
            ts = [m.time_boot_ms for m in cl.msgs[k][mark[k]:] if m.get_type() == "ATTITUDE"]
            return np.diff(ts)
        assert np.median(gaps(0)) == pytest.approx(100, abs=25)
        assert np.median(gaps(1)) == pytest.approx(500, abs=60)

        # stop sending: GUID_TIMEOUT (3 sim s) stops the boat; it then drifts with the current
        cl.each = None
        stop = cl.latest(0, "LOCAL_POSITION_NED").time_boot_ms
        cl.wait(lambda: cl.latest(0, "LOCAL_POSITION_NED").time_boot_ms - stop > 7000, 30.0, "guided timeout")
        hud = cl.latest(0, "VFR_HUD")
        lp = cl.latest(0, "LOCAL_POSITION_NED")
        assert hud.airspeed < 0.05
        assert (lp.vx, lp.vy) == pytest.approx((FLOW[1], FLOW[0]), abs=0.03)   # NED: vx north, vy east
        assert cl.latest(0, "HEARTBEAT").custom_mode == Mode.GUIDED          # heartbeats kept it out of failsafe

        # a client that sends garbage does not kill the autopilot, and can still talk afterwards
        rng = np.random.default_rng(9)
        c3 = connect(port)
        try:
            c3.port.sendall(rng.integers(0, 256, 6000, dtype=np.uint8).tobytes())
            cl.conns.append(c3)
            cl.msgs.append([])
            n3 = len(cl.msgs[2])
            cl.each = lambda: c3.mav.command_long_send(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                                       mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
            cl.wait(lambda: any(m.get_type() == "AUTOPILOT_VERSION" for m in cl.msgs[2][n3:]), 20.0,
                    "an answer after garbage")
        finally:
            cl.each = None
            cl.conns.pop()
            cl.msgs.pop()
            c3.close()
        n1 = len(cl.msgs[0])
        cl.wait(lambda: any(m.get_type() == "HEARTBEAT" for m in cl.msgs[0][n1:]), 10.0, "heartbeat after garbage")

        # the ROS side: /clock runs, truth topics agree with the MAVLink view
        cl.wait(lambda: all(t in got for t in ("/clock", "/sim/odom", "/sim/mission_status", "/sim/flow_truth",
                                               "/sim/floaters", "/asv/obstacles")), 20.0, "sim topics")
        lp = cl.latest(0, "LOCAL_POSITION_NED")
        od = got["/sim/odom"]
        assert (od.pose.pose.position.x, od.pose.pose.position.y) == pytest.approx((lp.y, lp.x), abs=0.1)
        assert od.header.frame_id == "map" and od.child_frame_id == "base_link"
        st = got["/sim/mission_status"]
        assert st.state == MissionStatus.STATE_RUNNING and st.total == 2 and st.collisions == 0
        assert st.distance_travelled_m > 2.0
        ff = got["/sim/flow_truth"]
        assert (ff.width, ff.height, ff.resolution_m) == (40, 40, 0.5)
        assert np.allclose(ff.u_mean, FLOW[0], atol=1e-6) and np.allclose(ff.v_mean, FLOW[1], atol=1e-6)
        assert [t.id for t in got["/sim/floaters"].tracks] == [0, 1]
        assert [o.id for o in got["/asv/obstacles"].obstacles] == [0]           # the far one is out of lidar range
        clock_s = got["/clock"].clock.sec + got["/clock"].clock.nanosec * 1e-9
        assert clock_s >= lp.time_boot_ms / 1000.0 - 1.0
    finally:
        c1.close()
        c2.close()
