"""Unit tests of the MAVLink bridge core: frame conversions, type masks, link state machine."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from asv_mavlink import bridge_core as bc
from asv_common.frames import body_to_world, euler_to_matrix, ned_to_enu, quaternion_to_yaw

S = bc.BridgeSettings()
S_LATERAL = bc.BridgeSettings(max_lateral_mps=1.0, max_reverse_mps=0.5)


# --- MAVLink numbers ----------------------------------------------------------------------------
@pytest.mark.parametrize("ours, name", [
    (bc.MAV_FRAME_BODY_NED, "MAV_FRAME_BODY_NED"), (bc.MAV_TYPE_GCS, "MAV_TYPE_GCS"),
    (bc.MAV_AUTOPILOT_INVALID, "MAV_AUTOPILOT_INVALID"), (bc.MAV_STATE_ACTIVE, "MAV_STATE_ACTIVE"),
    (bc.MAV_STATE_CRITICAL, "MAV_STATE_CRITICAL"), (bc.MAV_STATE_EMERGENCY, "MAV_STATE_EMERGENCY"),
    (bc.MAV_MODE_FLAG_SAFETY_ARMED, "MAV_MODE_FLAG_SAFETY_ARMED"),
    (bc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED"),
    (bc.MAV_CMD_DO_SET_MODE, "MAV_CMD_DO_SET_MODE"),
    (bc.MAV_CMD_COMPONENT_ARM_DISARM, "MAV_CMD_COMPONENT_ARM_DISARM"),
    (bc.MAV_CMD_SET_MESSAGE_INTERVAL, "MAV_CMD_SET_MESSAGE_INTERVAL"),
    (bc.MAV_RESULT_ACCEPTED, "MAV_RESULT_ACCEPTED"), (bc.MAV_RESULT_IN_PROGRESS, "MAV_RESULT_IN_PROGRESS"),
    (bc.MSG_ID_SYS_STATUS, "MAVLINK_MSG_ID_SYS_STATUS"), (bc.MSG_ID_ATTITUDE, "MAVLINK_MSG_ID_ATTITUDE"),
    (bc.MSG_ID_LOCAL_POSITION_NED, "MAVLINK_MSG_ID_LOCAL_POSITION_NED"),
    (bc.MSG_ID_GLOBAL_POSITION_INT, "MAVLINK_MSG_ID_GLOBAL_POSITION_INT"),
    (bc.MSG_ID_VFR_HUD, "MAVLINK_MSG_ID_VFR_HUD"),
    (bc.MSG_ID_GPS_GLOBAL_ORIGIN, "MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN"),
    (bc.MAV_CMD_REQUEST_MESSAGE, "MAV_CMD_REQUEST_MESSAGE"), (bc.MAV_STATE_CRITICAL, "MAV_STATE_CRITICAL"),
    (bc.MAV_DATA_STREAM_POSITION, "MAV_DATA_STREAM_POSITION"),
    (bc.MAV_DATA_STREAM_EXTRA1, "MAV_DATA_STREAM_EXTRA1"),
])
def test_mavlink_numbers_match_pymavlink(ours, name):
    assert ours == getattr(mavlink, name)


@pytest.mark.parametrize("mask, used", [
    (1511, {"VX", "VY", "YAW_RATE"}),
    (3559, {"VX", "VY"}),
])
def test_type_masks_ignore_everything_but_the_used_fields(mask, used):
    assert bc.COMMAND_MODES == {"velocity_yaw_rate": 1511, "velocity": 3559}
    bits = {"X": "X_IGNORE", "Y": "Y_IGNORE", "Z": "Z_IGNORE", "VX": "VX_IGNORE",
            "VY": "VY_IGNORE", "VZ": "VZ_IGNORE", "AX": "AX_IGNORE", "AY": "AY_IGNORE",
            "AZ": "AZ_IGNORE", "YAW": "YAW_IGNORE", "YAW_RATE": "YAW_RATE_IGNORE"}
    for field_name, bit in bits.items():
        ignored = bool(mask & getattr(mavlink, "POSITION_TARGET_TYPEMASK_" + bit))
        assert ignored == (field_name not in used), field_name
    assert not mask & mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET


# --- command FLU -> FRD -------------------------------------------------------------------------
@pytest.mark.parametrize("settings, cmd, expected", [
    (S, (0.5, 0.0, 0.0), (0.5, 0.0, 0.0)),            # straight ahead
    (S, (0.5, 0.0, 0.3), (0.5, 0.0, -0.3)),           # turning left (CCW) = negative FRD yaw rate
    (S, (0.2, 0.0, -0.4), (0.2, 0.0, 0.4)),           # turning right
    (S_LATERAL, (0.0, 0.2, 0.0), (0.0, -0.2, 0.0)),   # left in FLU is -y in FRD
    (S_LATERAL, (-0.3, -0.1, 0.0), (-0.3, 0.1, 0.0)),  # reverse allowed up to 0.5
    (S, (5.0, 0.0, 0.0), (2.0, 0.0, 0.0)),            # clamped forward
    (S, (-1.0, 0.0, 0.0), (0.0, 0.0, 0.0)),           # no reverse by default (Rover uses |v|)
    (S, (0.3, 0.4, 0.0), (0.3, 0.0, 0.0)),            # no strafing by default
    (S_LATERAL, (0.0, 3.0, 0.0), (0.0, -1.0, 0.0)),   # clamped lateral
    (S, (0.0, 0.0, 3.0), (0.0, 0.0, -1.5)),           # clamped yaw rate
    (S, (0.0, 0.0, -3.0), (0.0, 0.0, 1.5)),
])
def test_twist_flu_to_target(settings, cmd, expected):
    t = bc.twist_flu_to_target(*cmd, settings)
    assert (t.vx, t.vy, t.yaw_rate) == pytest.approx(expected, abs=1e-12)
    assert t.type_mask == 1511 and t.coordinate_frame == mavlink.MAV_FRAME_BODY_NED
    exp_clamped = (settings.max_reverse_mps * -1 > cmd[0] or cmd[0] > settings.max_forward_mps
                   or abs(cmd[1]) > settings.max_lateral_mps or abs(cmd[2]) > settings.max_yaw_rate_rps)
    assert t.clamped == exp_clamped


def test_velocity_only_mode_drops_the_yaw_rate():
    s = bc.BridgeSettings(command_mode="velocity")
    t = bc.twist_flu_to_target(0.4, 0.0, 0.5, s)
    assert t.type_mask == 3559 and t.vx == 0.4 and t.yaw_rate == 0.0


@pytest.mark.parametrize("bad", [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)])
def test_non_finite_command_is_rejected(bad):
    with pytest.raises(ValueError, match="non-finite"):
        bc.twist_flu_to_target(*bad, S)


def test_command_means_the_same_world_motion_in_both_conventions():
    """A body FLU command rotated by the ENU heading equals its FRD form rotated by the NED heading."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        yaw_enu = rng.uniform(-math.pi, math.pi)
        vx, vy, wz = rng.uniform(-0.4, 0.8), rng.uniform(-0.5, 0.5), rng.uniform(-1, 1)
        t = bc.twist_flu_to_target(vx, vy, wz, S_LATERAL)
        psi = math.pi / 2 - yaw_enu                       # NED heading
        north = t.vx * math.cos(psi) - t.vy * math.sin(psi)
        east = t.vx * math.sin(psi) + t.vy * math.cos(psi)
        assert ned_to_enu(north, east, 0.0)[:2] == pytest.approx(body_to_world(yaw_enu, vx, vy), abs=1e-12)
        assert t.yaw_rate == pytest.approx(-wz)           # d(psi)/dt = -d(yaw_enu)/dt


# --- odometry NED -> ENU ------------------------------------------------------------------------
@pytest.mark.parametrize("ned, att, pos_enu, yaw_enu, lin_flu, ang_flu", [
    # heading east (NED yaw pi/2), moving east at 0.5: ENU yaw 0, forward 0.5
    ((2.0, 3.0, 0.0, 0.0, 0.5, 0.0), (0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0),
     (3.0, 2.0, 0.0), 0.0, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0)),
    # heading north (NED yaw 0), moving north: ENU yaw pi/2, forward
    ((1.0, -1.0, -0.5, 0.5, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
     (-1.0, 1.0, 0.5), math.pi / 2, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0)),
    # heading east, drifting north at 0.1 (to the boat's left), turning clockwise (right) at 0.2
    ((0.0, 0.0, 0.0, 0.1, 0.0, 0.0), (0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.2),
     (0.0, 0.0, 0.0), 0.0, (0.0, 0.1, 0.0), (0.0, 0.0, -0.2)),
    # heading west (NED yaw -pi/2), moving west, sinking (vz down 0.1): ENU yaw pi, body z -0.1
    ((0.0, 0.0, 0.0, 0.0, -0.3, 0.1), (0.0, 0.0, -math.pi / 2, 0.1, 0.2, 0.0),
     (0.0, 0.0, 0.0), math.pi, (0.3, 0.0, -0.1), (0.1, -0.2, 0.0)),
    # heading south-east (NED yaw 3pi/4) moving that way at 1
    ((0.0, 0.0, 0.0, -math.sqrt(0.5), math.sqrt(0.5), 0.0), (0.0, 0.0, 3 * math.pi / 4, 0.0, 0.0, 0.0),
     (0.0, 0.0, 0.0), -math.pi / 4, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
])
def test_odom_from_ned(ned, att, pos_enu, yaw_enu, lin_flu, ang_flu):
    o = bc.odom_from_ned(*ned, *att)
    assert o.position == pytest.approx(pos_enu, abs=1e-12)
    assert math.remainder(o.yaw - yaw_enu, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert math.remainder(quaternion_to_yaw(*o.orientation) - yaw_enu, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert o.linear == pytest.approx(lin_flu, abs=1e-12)
    assert o.angular == pytest.approx(ang_flu, abs=1e-12)


def _quat_matrix(x, y, z, w):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_orientation_with_roll_and_pitch_is_the_ned_attitude_seen_in_enu_flu():
    """R_enu_flu = T_ned->enu @ R_ned_frd @ T_flu->frd for random attitudes; twist = R^T v_enu."""
    t_ned_enu = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    t_flu_frd = np.diag([1.0, -1.0, -1.0])
    rng = np.random.default_rng(3)
    for _ in range(40):
        roll, pitch = rng.uniform(-0.6, 0.6, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        v_ned = rng.normal(size=3)
        o = bc.odom_from_ned(0, 0, 0, *v_ned, roll, pitch, yaw)
        expected = t_ned_enu @ euler_to_matrix(roll, pitch, yaw) @ t_flu_frd
        q = np.array(o.orientation)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(_quat_matrix(*q), expected, atol=1e-12)
        np.testing.assert_allclose(o.linear, expected.T @ (t_ned_enu @ v_ned), atol=1e-12)
        assert (o.roll, o.pitch) == pytest.approx((roll, -pitch))


def test_odom_from_pymavlink_messages():
    lp = mavlink.MAVLink_local_position_ned_message(1000, 4.0, 1.0, 0.0, 0.0, 0.5, 0.0)
    at = mavlink.MAVLink_attitude_message(1000, 0.0, 0.0, math.pi / 2, 0.0, 0.0, -0.25)
    o = bc.odom_from_messages(lp, at)
    assert o.position == pytest.approx((1.0, 4.0, 0.0), abs=1e-6)
    assert o.yaw == pytest.approx(0.0, abs=1e-6)
    assert o.linear == pytest.approx((0.5, 0.0, 0.0), abs=1e-6)
    assert o.angular[2] == pytest.approx(0.25)            # CW-negative FRD rate -> CCW positive


@pytest.mark.parametrize("i", range(12))
def test_non_finite_odometry_is_rejected(i):
    values = [0.0] * 12
    values[i] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        bc.odom_from_ned(*values)


# --- modes --------------------------------------------------------------------------------------
@pytest.mark.parametrize("num, name", [(0, "MANUAL"), (1, "ACRO"), (3, "STEERING"), (4, "HOLD"),
                                       (5, "LOITER"), (6, "FOLLOW"), (7, "SIMPLE"), (10, "AUTO"),
                                       (11, "RTL"), (12, "SMART_RTL"), (15, "GUIDED"),
                                       (16, "INITIALISING")])
def test_rover_mode_names(num, name):
    assert bc.mode_name(num) == name
    assert bc.mode_number(name.lower()) == num


def test_unknown_modes():
    assert bc.mode_name(2) == "MODE_2"
    with pytest.raises(ValueError, match="unknown"):
        bc.mode_number("LAND")


# --- link monitor -------------------------------------------------------------------------------
ROVER_HB = dict(mav_type=mavlink.MAV_TYPE_SURFACE_BOAT, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def hb(mon, t, sysid=1, compid=1, base_mode=ARMED, custom_mode=15, status=4, **kw):
    args = {**ROVER_HB, **kw}
    return mon.on_heartbeat(t, sysid, compid, args["mav_type"], args["autopilot"], base_mode,
                            custom_mode, status)


def test_link_connects_and_times_out():
    mon = bc.LinkMonitor(link_timeout_s=3.0)
    s = mon.snapshot(0.0)
    assert not s.connected and s.heartbeat_age_s == math.inf and s.mode == ""
    assert hb(mon, 10.0)
    s = mon.snapshot(10.5)
    assert s.connected and s.armed and s.mode == "GUIDED" and s.custom_mode == 15
    assert (s.target_system, s.target_component) == (1, 1)
    assert s.heartbeat_age_s == pytest.approx(0.5)
    assert mon.connected(13.0)                          # boundary: exactly the timeout
    assert not mon.connected(13.001)
    assert hb(mon, 20.0, base_mode=mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode=4)
    s = mon.snapshot(20.0)
    assert s.connected and not s.armed and s.mode == "HOLD" and s.reconnects == 1
    assert not hb(mon, 21.0)                            # same session: no re-establishment


@pytest.mark.parametrize("kw", [dict(mav_type=mavlink.MAV_TYPE_GCS, autopilot=mavlink.MAV_AUTOPILOT_INVALID),
                                dict(mav_type=mavlink.MAV_TYPE_GCS, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA),
                                dict(mav_type=mavlink.MAV_TYPE_CAMERA, autopilot=mavlink.MAV_AUTOPILOT_INVALID)])
def test_non_vehicle_heartbeats_are_ignored(kw):
    mon = bc.LinkMonitor(3.0)
    assert not hb(mon, 1.0, **kw)
    assert not mon.connected(1.0) and mon.target_system == 0


def test_target_locks_on_the_first_vehicle_or_the_configured_one():
    mon = bc.LinkMonitor(3.0)
    hb(mon, 1.0, sysid=3, compid=1)
    assert not hb(mon, 5.0, sysid=4, compid=1)          # another vehicle: ignored
    assert not mon.connected(5.0) and mon.target_system == 3
    assert mon.is_from_vehicle(3) and not mon.is_from_vehicle(4)
    fixed = bc.LinkMonitor(3.0, target_system=7, target_component=1)
    assert not hb(fixed, 1.0, sysid=1) and not fixed.connected(1.0)
    assert not hb(fixed, 1.0, sysid=7, compid=2)
    assert hb(fixed, 1.0, sysid=7, compid=1) and fixed.connected(1.0)


def test_link_lost_disconnects_at_once_and_forgets_an_auto_target():
    mon = bc.LinkMonitor(3.0)
    hb(mon, 1.0, sysid=3)
    mon.on_link_lost()
    s = mon.snapshot(1.1)
    assert not s.connected and s.target_system == 0 and s.heartbeat_age_s == pytest.approx(0.1)
    assert s.mode == "GUIDED"                           # the last known mode
    assert hb(mon, 2.0, sysid=4)                        # a new session may be another vehicle
    assert mon.snapshot(2.0).reconnects == 1 and mon.target_system == 4


def test_state_key_changes_with_connection_arming_and_mode():
    mon = bc.LinkMonitor(3.0)
    hb(mon, 0.0)
    k0 = mon.snapshot(0.0).key()
    assert mon.snapshot(1.0).key() == k0                # only the age changed
    assert mon.snapshot(4.0).key() != k0
    hb(mon, 5.0, custom_mode=4)
    assert mon.snapshot(5.0).key() != k0


# --- acks ---------------------------------------------------------------------------------------
def test_ack_book_resolves_by_command():
    book = bc.AckBook()
    a = book.expect(400, 0.0)
    b = book.expect(400, 0.1)
    c = book.expect(176, 0.1)
    assert book.on_ack(400, bc.MAV_RESULT_IN_PROGRESS) == [] and not a.done.is_set()
    assert book.on_ack(400, 0) == [a, b]
    assert a.done.is_set() and a.accepted and b.accepted and not c.done.is_set()
    assert book.on_ack(511, 0) == [] and book.pending() == 1
    assert book.on_ack(176, 4) == [c] and c.result == 4 and not c.accepted
    d = book.expect(176, 1.0)
    book.discard(d)
    assert book.pending() == 0 and book.on_ack(176, 0) == [] and not d.done.is_set()
    e = book.expect(400, 2.0)
    book.clear()
    assert book.pending() == 0 and e.done.is_set() and e.result is None and not e.accepted


@pytest.mark.parametrize("result, name", [(0, "ACCEPTED"), (1, "TEMPORARILY_REJECTED"), (2, "DENIED"),
                                          (3, "UNSUPPORTED"), (4, "FAILED"), (9, "RESULT_9")])
def test_result_names(result, name):
    assert bc.result_name(result) == name


# --- auto GUIDED + arm --------------------------------------------------------------------------
def _state(connected=True, armed=False, mode="MANUAL", system_status=4):
    return bc.LinkState(connected=connected, armed=armed, mode=mode, custom_mode=bc.mode_number(mode),
                        system_status=system_status, heartbeat_age_s=0.1, reconnects=0, target_system=1,
                        target_component=1)


def test_auto_arm_sets_guided_then_arms_with_retries():
    seq = bc.AutoArmSequence(retry_s=2.0)
    assert seq.next_step(_state(connected=False), 0.0) is None
    assert seq.next_step(_state(), 0.0) == "guided"
    assert seq.next_step(_state(), 1.0) is None              # waiting for the ack / retry period
    assert seq.next_step(_state(), 2.0) == "guided"          # retried (no or a negative ack)
    seq.acknowledged("guided", accepted=False)
    assert seq.next_step(_state(), 3.0) is None
    seq.acknowledged("guided", accepted=True)
    assert seq.next_step(_state(), 3.0) == "arm"             # heartbeat may still say MANUAL
    assert seq.next_step(_state(mode="GUIDED"), 4.0) is None
    assert seq.next_step(_state(mode="GUIDED"), 5.0) == "arm"
    assert seq.next_step(_state(mode="GUIDED", armed=True), 5.5) is None
    assert seq.finished
    # done: an operator's HOLD / disarm is respected, also across link losses, until a restart
    assert seq.next_step(_state(mode="HOLD", armed=False), 20.0) is None
    assert seq.next_step(_state(connected=False), 21.0) is None
    assert seq.next_step(_state(mode="MANUAL", armed=False), 22.0) is None
    seq.restart()                                          # a new mission
    assert seq.next_step(_state(), 30.0) == "guided"


def test_auto_arm_skips_what_the_heartbeat_already_shows():
    seq = bc.AutoArmSequence(retry_s=2.0)
    assert seq.next_step(_state(mode="GUIDED", armed=True), 0.0) is None and seq.finished
    seq.restart()
    assert seq.next_step(_state(mode="GUIDED"), 0.0) == "arm"


@pytest.mark.parametrize("first, reason", [
    (dict(mode="HOLD"), "HOLD"), (dict(system_status=5), "failsafe"), (dict(mode="LOITER", armed=True), "armed in LOITER")])
def test_auto_arm_never_engages_over_a_hold_a_failsafe_or_an_operator(first, reason):
    seq = bc.AutoArmSequence(retry_s=2.0)
    assert seq.next_step(_state(**first), 0.0) is None
    assert seq.status == seq.ABANDONED and reason in seq.reason
    assert seq.next_step(_state(), 10.0) is None             # stays abandoned


@pytest.mark.parametrize("midway", [dict(mode="HOLD"), dict(mode="GUIDED", system_status=5)])
def test_auto_arm_is_abandoned_when_a_hold_or_failsafe_shows_up_while_it_runs(midway):
    seq = bc.AutoArmSequence(retry_s=1.0)
    assert seq.next_step(_state(), 0.0) == "guided"
    seq.acknowledged("guided", accepted=True)
    assert seq.next_step(_state(**midway), 0.5) is None
    assert seq.status == seq.ABANDONED
    assert seq.next_step(_state(mode="GUIDED"), 5.0) is None


@pytest.mark.parametrize("lat, lon", [(90.0, 0.0), (0.0, 200.0), (math.inf, 0.0), (10.0, math.nan)])
def test_bad_map_origins_are_refused(lat, lon):
    with pytest.raises(ValueError, match="origin"):
        bc.BridgeSettings(origin_lat_deg=lat, origin_lon_deg=lon)


def test_backoff_doubles_up_to_the_max_and_resets():
    b = bc.Backoff(0.5, 5.0)
    assert [b.next_delay() for _ in range(6)] == [0.5, 1.0, 2.0, 4.0, 5.0, 5.0]
    b.reset()
    assert b.next_delay() == 0.5


# --- connection strings and settings ------------------------------------------------------------
@pytest.mark.parametrize("conn, expected", [
    ("tcp:127.0.0.1:5760", ("tcp:127.0.0.1:5760", None)),
    ("udpin:127.0.0.1:14550", ("udpin:127.0.0.1:14550", None)),
    ("udpout:127.0.0.1:14550", ("udpout:127.0.0.1:14550", None)),
    ("/dev/ttyACM0:57600", ("/dev/ttyACM0", 57600)),
    ("serial:/dev/ttyUSB0:921600", ("/dev/ttyUSB0", 921600)),
    ("/dev/serial/by-id/usb-ArduPilot_CubeOrange-if00", ("/dev/serial/by-id/usb-ArduPilot_CubeOrange-if00", 57600)),
    ("COM3:115200", ("COM3", 115200)),
])
def test_parse_connection(conn, expected):
    assert bc.parse_connection(conn) == expected


@pytest.mark.parametrize("conn", ["", "tcp:127.0.0.1", "tcp:127.0.0.1:abc", "udpin::14550",
                                  "tcp:127.0.0.1:70000", "localhost:5760", "/dev/ttyACM0:0"])
def test_bad_connection_strings(conn):
    with pytest.raises(ValueError):
        bc.parse_connection(conn)


@pytest.mark.parametrize("kw, field_name", [
    (dict(connection="nonsense"), "connection"), (dict(command_mode="position"), "command_mode"),
    (dict(cmd_rate_hz=5.0), "cmd_rate_hz"), (dict(link_timeout_s=0.0), "link_timeout_s"),
    (dict(cmd_timeout_s=math.nan), "cmd_timeout_s"), (dict(max_forward_mps=-1.0), "max_forward_mps"),
    (dict(max_yaw_rate_rps=math.inf), "max_yaw_rate_rps"), (dict(source_system=0), "source_system"),
    (dict(target_system=300), "target_system"),
    (dict(reconnect_min_s=2.0, reconnect_max_s=1.0), "reconnect_max_s"),
    (dict(link_timeout_s=10.0, reconnect_silence_s=5.0), "reconnect_silence_s"),
])
def test_invalid_settings_name_the_field(kw, field_name):
    with pytest.raises(ValueError, match=field_name):
        bc.BridgeSettings(**kw)


def test_stream_requests_follow_the_rates():
    s = bc.BridgeSettings(stream_rate_hz=20.0, status_rate_hz=2.0)
    intervals = dict(bc.message_interval_requests(s))
    assert intervals[mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED] == pytest.approx(50_000)
    assert intervals[mavlink.MAVLINK_MSG_ID_ATTITUDE] == pytest.approx(50_000)
    assert intervals[mavlink.MAVLINK_MSG_ID_SYS_STATUS] == pytest.approx(500_000)
    streams = dict(bc.data_stream_requests(s))
    assert streams[mavlink.MAV_DATA_STREAM_POSITION] == 20 and streams[mavlink.MAV_DATA_STREAM_EXTRA1] == 20
    assert streams[mavlink.MAV_DATA_STREAM_EXTENDED_STATUS] == 2


def _link(connected=True, armed=True, mode="GUIDED", status=4, age=0.3):
    return bc.LinkState(connected=connected, armed=armed, mode=mode, custom_mode=15, system_status=status,
                        heartbeat_age_s=age, reconnects=1, target_system=1, target_component=1)


@pytest.mark.parametrize("state, level, words", [
    (_link(), 0, "connected, armed, mode GUIDED"),
    (_link(armed=False, mode="MANUAL"), 1, "disarmed (mode MANUAL)"),
    (_link(status=5, mode="HOLD"), 1, "failsafe (mode HOLD)"),        # MAV_STATE_CRITICAL: Rover's failsafe
    (_link(status=6, mode="HOLD"), 1, "failsafe"),
    (_link(connected=False, age=4.0), 2, "no vehicle heartbeat for 4.0 s"),
    (_link(connected=False, armed=False, age=float("inf")), 2, "link down: no vehicle heartbeat"),
])
def test_link_diagnostic_levels(state, level, words):
    d = bc.link_diagnostic(state, commands_sent=7)
    assert d.level == level and words in d.message
    v = dict(d.values)
    assert v["commands_sent"] == "7" and v["reconnects"] == "1" and v["mode"] == state.mode
    assert v["armed"] == str(state.armed and state.connected).lower()
    assert v["heartbeat_age_s"] == ("-" if state.heartbeat_age_s == float("inf") else f"{state.heartbeat_age_s:.2f}")


# --- the GCS heartbeat before the node clock runs -----------------------------------------------
@pytest.mark.parametrize("rate_hz, period_s", [(50.0, 1.0), (5.0, 1.0), (20.0, 0.5), (2.0, 2.0)])
def test_the_vehicle_clock_paces_the_heartbeat_until_the_timer_runs(rate_hz, period_s):
    """Messages every 1/rate_hz of the vehicle's clock, with jitter: a HEARTBEAT about once a
    period, never two within one, never a gap of more than a period and a message."""
    hb = bc.VehicleClockHeartbeat()
    rng = np.random.default_rng(int(rate_hz * 10 + period_s))
    t = np.cumsum(rng.uniform(0.5, 1.5, int(60.0 * rate_hz)) / rate_hz)
    sent = np.array([ti for ti in t if hb.due(float(ti), period_s)])
    gaps = np.diff(sent)
    assert sent[0] == t[0]                                    # the first message already counts
    assert gaps.min() >= period_s and gaps.max() <= period_s + 1.5 / rate_hz + 1e-9
    span_s = t[-1] - t[0]
    assert span_s / (period_s + 1.5 / rate_hz) <= len(sent) - 1 <= span_s / period_s


def test_a_rebooted_vehicle_gets_a_heartbeat_at_once():
    hb = bc.VehicleClockHeartbeat()
    assert hb.due(40.0, 1.0) and not hb.due(40.5, 1.0)
    assert hb.due(0.2, 1.0)                                  # its clock went back
    assert not hb.due(0.9, 1.0) and hb.due(1.2, 1.0)


def test_the_timer_alone_sends_heartbeats_once_it_ran():
    """After the node clock's timer ran, its silence is a stalled executor: the vehicle's clock
    no longer stands in for it."""
    hb = bc.VehicleClockHeartbeat()
    assert hb.due(1.0, 1.0)
    hb.hand_over()
    assert not any(hb.due(1.0 + k * 0.5, 1.0) for k in range(1, 40))
    assert not hb.due(0.0, 1.0)                              # nor after a reboot


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_bad_vehicle_clock_sends_nothing(bad):
    hb = bc.VehicleClockHeartbeat()
    assert not hb.due(bad, 1.0)
    assert hb.due(3.0, 1.0) and not hb.due(bad, 1.0) and not hb.due(3.5, 1.0)
