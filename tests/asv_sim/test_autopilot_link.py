"""The autopilot's link rules, seen through real pymavlink clients on 127.0.0.1: MAVLink 2 signing,
SYSID_ENFORCE, bounded ingest and idle eviction, and what a ground station asks for on connect
(parameters, mission lists, home, GPS_RAW_INT, AUTOPILOT_VERSION, SYS_STATUS, FTP, setpoints).

In-process: Autopilot.poll is driven with a simulated clock (exact sim times), the clients are
real TCP sockets."""
import math
import os
import select
import socket

import numpy as np
import pytest
os.environ["MAVLINK20"] = "1"     # before pymavlink's mavutil: its auto-switch to MAVLink 2 drops signing
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")
from pymavlink.dialects.v20 import ardupilotmega as mav

from asv_common.frames import local_to_global
from asv_common.mavlink_signing import KeyFileError, read_key_file
from asv_sim.autopilot import Mode

from test_autopilot_mavlink import GCS, HOME, Rig, drain, last, rig  # noqa: F401 - rig is a fixture

A = mav


def key_file(tmp_path, seed: int):
    key = np.random.default_rng(seed).integers(0, 256, 32, dtype=np.uint8).tobytes()
    path = tmp_path / f"key{seed}.hex"
    path.write_text(key.hex() + "\n")
    return path, key


def client(port: int, sysid: int = 255, key: bytes | None = None):
    """A pymavlink GCS; with a key it signs everything and still reads frames signed otherwise."""
    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=sysid, source_component=190)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda _mav, _msg_id: True)
    return c


def run(rig: Rig, seconds: float, clients, each=None, dt: float = 0.05) -> dict:
    """Advance sim time polling the autopilot each dt; every client's messages, by client."""
    got = {id(c): [] for c in clients}
    for _ in range(max(1, int(round(seconds / dt)))):
        rig.t += dt
        if each is not None:
            each()
        rig.out = rig.ap.poll(rig.t, rig.telem)
        select.select([c.port for c in clients], [], [], 0.002)
        for c in clients:
            drain(c, got[id(c)])
    return got


def acks(msgs, cmd):
    return [m.result for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == cmd]


@pytest.fixture
def signed(tmp_path):
    path, key = key_file(tmp_path, 1)
    r = Rig(mavlink_key_file=str(path), sysid_enforce=True)
    r.key = key
    try:
        yield r
    finally:
        r.close()


# ---------------------------------------------------------------------------------------- keys
@pytest.mark.parametrize("text, fragment", [("ab" * 31, "64 hex"), ("zz" * 32, "64 hex"), ("00" * 32, "all-zero")])
def test_bad_key_files_are_refused_without_showing_the_key(tmp_path, text, fragment):
    p = tmp_path / "k"
    p.write_text(text)
    with pytest.raises(KeyFileError, match=fragment) as info:
        read_key_file(p)
    assert text not in str(info.value) and str(p) in str(info.value)


def test_key_file_round_trip_and_missing_file(tmp_path):
    path, key = key_file(tmp_path, 3)
    assert read_key_file(path) == key
    with pytest.raises(KeyFileError, match="cannot read"):
        read_key_file(tmp_path / "nope")


# ------------------------------------------------------------------------------------- signing
def _attempt_control(c) -> None:
    c.mav.command_long_send(1, 1, A.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    c.mav.command_long_send(1, 1, A.MAV_CMD_DO_SET_MODE, 0, 1, Mode.GUIDED, 0, 0, 0, 0, 0)
    c.mav.set_mode_send(1, A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.LOITER)
    c.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 5.0, A.MAV_PARAM_TYPE_REAL32)
    c.mav.param_set_send(1, 1, b"FS_GCS_ENABLE", 0, A.MAV_PARAM_TYPE_INT8)
    c.mav.heartbeat_send(GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0)


@pytest.mark.parametrize("who", ["unsigned", "wrong_key", "other_sysid_with_key", "other_sysid_unsigned"])
def test_with_a_key_only_the_signed_gcs_can_arm_switch_modes_or_write(signed, tmp_path, who):
    _, wrong = key_file(tmp_path, 2)
    sysid, key = {"unsigned": (255, None), "wrong_key": (255, wrong), "other_sysid_with_key": (77, signed.key),
                  "other_sysid_unsigned": (77, None)}[who]
    bad = client(signed.port, sysid, key)
    try:
        got = run(signed, 0.5, [bad], each=lambda: _attempt_control(bad))
        ap = signed.ap
        assert not ap.armed and ap.mode == Mode.MANUAL
        assert (ap.params["GUID_TIMEOUT"], ap.params["FS_GCS_ENABLE"]) == (3.0, 1)
        assert ap._last_gcs_hb is None                       # its heartbeats do not count as the GCS
        msgs = got[id(bad)]
        if sysid == 255:          # refused plainly ...
            assert set(acks(msgs, A.MAV_CMD_COMPONENT_ARM_DISARM)) == {A.MAV_RESULT_DENIED}
            assert set(acks(msgs, A.MAVLINK_MSG_ID_SET_MODE)) == {A.MAV_RESULT_DENIED}
            assert ap.stats["rejected_unsigned"] > 0
        else:                     # ... or, SYSID_ENFORCE, dropped
            assert not acks(msgs, A.MAV_CMD_COMPONENT_ARM_DISARM) and ap.stats["rejected_sysid"] > 0
        # telemetry stays readable (SYSID_ENFORCE aside, nothing is asked of it)
        assert any(m.get_type() == "HEARTBEAT" for m in msgs)
        assert any(m.get_type() == "LOCAL_POSITION_NED" for m in msgs)

        good = client(signed.port, 255, signed.key)
        try:
            got = run(signed, 0.3, [good], each=lambda: _attempt_control(good))
            assert ap.armed and ap.mode == Mode.LOITER and ap.params["GUID_TIMEOUT"] == 5.0
            assert A.MAV_RESULT_ACCEPTED in acks(got[id(good)], A.MAV_CMD_COMPONENT_ARM_DISARM)
            assert ap._last_gcs_hb is not None
        finally:
            good.close()
    finally:
        bad.close()


def test_unsigned_client_reads_parameters_and_missions(signed):
    c = signed.client                                          # unsigned, sysid 255
    c.mav.param_request_read_send(1, 1, b"FRAME_CLASS", -1)
    c.mav.mission_request_list_send(1, 1, A.MAV_MISSION_TYPE_MISSION)
    got = run(signed, 0.2, [c])[id(c)]
    assert last(got, "PARAM_VALUE").param_value == 2
    assert last(got, "MISSION_COUNT").count == 0


def test_a_signed_frame_replayed_on_another_connection_is_not_obeyed(signed):
    good = client(signed.port, 255, signed.key)
    thief = socket.create_connection(("127.0.0.1", signed.port))
    try:
        frame = good.mav.command_long_encode(1, 1, A.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(good.mav)
        run(signed, 0.1, [good])
        good.port.sendall(frame)
        run(signed, 0.2, [good])
        assert signed.ap.armed
        good.mav.command_long_send(1, 1, A.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
        run(signed, 0.2, [good])
        assert not signed.ap.armed
        thief.sendall(frame)                                    # the same bytes, replayed
        run(signed, 0.3, [good])
        assert not signed.ap.armed and signed.ap.stats["rejected_unsigned_COMMAND"] >= 1
    finally:
        thief.close()
        good.close()


def test_two_signed_ground_stations_with_the_same_ids_are_both_obeyed(signed):
    """The bridge and an operator both 255/190 with link id 0: each connection keeps its own
    signing stream, so neither's timestamps make the other's frames look replayed."""
    a, b = client(signed.port, 255, signed.key), client(signed.port, 255, signed.key)
    for c in (a, b):
        c.mav.signing.link_id = 0
    b.mav.signing.timestamp += 50_000_000             # b's clock 500 s ahead of a's
    try:
        for k in range(6):
            c = (a, b)[k % 2]
            c.mav.command_long_send(1, 1, A.MAV_CMD_COMPONENT_ARM_DISARM, 0, float(k % 2 == 0), 0, 0, 0, 0, 0, 0)
            got = run(signed, 0.15, [a, b])
            assert acks(got[id(c)], A.MAV_CMD_COMPONENT_ARM_DISARM) == [A.MAV_RESULT_ACCEPTED]
            assert signed.ap.armed == (k % 2 == 0)
    finally:
        a.close()
        b.close()


def test_sysid_enforce_off_accepts_another_signed_sysid_and_mygcs_keys_the_failsafe(tmp_path):
    path, key = key_file(tmp_path, 4)
    rig = Rig(mavlink_key_file=str(path), sysid_mygcs=200)
    other = client(rig.port, 77, key)
    try:
        run(rig, 0.3, [other], each=lambda: _attempt_control(other))
        assert rig.ap.armed and rig.ap._last_gcs_hb is None      # obeyed, but not the GCS (SYSID_MYGCS 200)
    finally:
        other.close()
        rig.close()


# -------------------------------------------------------------------------------------- ingest
def test_a_flooding_client_is_read_within_its_budget_and_others_are_served(rig):
    rng = np.random.default_rng(11)
    junk = rng.integers(0, 256, 1 << 16, dtype=np.uint8).tobytes()
    flood = socket.create_connection(("127.0.0.1", rig.port))
    flood.setblocking(False)
    s = rig.ap.settings
    sent, worst_buf, worst_read = 0, 0, 0

    def push():
        nonlocal sent
        try:
            sent += flood.send(junk)
        except BlockingIOError:
            pass
    try:
        before = rig.ap.stats["bytes_received"]
        for _ in range(40):
            push()
            rig.pump(0.05)
            got = rig.ap.stats["bytes_received"] - before
            before = rig.ap.stats["bytes_received"]
            worst_read = max(worst_read, got)
            worst_buf = max(worst_buf, max(len(c.rx.buf) for c in rig.ap.clients))
        assert sent > 20 * s.client_bytes_per_poll                      # it did flood
        assert worst_read <= 2 * s.client_bytes_per_poll                  # its budget (+ the GCS's few bytes)
        assert worst_buf <= s.client_parse_buffer_bytes
        assert rig.ap.stats["bad_data"] > 0
        assert rig.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 1) == A.MAV_RESULT_ACCEPTED
    finally:
        flood.close()


def test_frames_split_across_reads_leave_no_parse_buffer_behind(rig):
    frame = rig.client.mav.heartbeat_encode(GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(rig.client.mav)
    sock = rig.client.port
    for _ in range(50):
        sock.sendall(frame[:7])
        rig.pump(0.05, heartbeat=False)
        sock.sendall(frame[7:])
        rig.pump(0.05, heartbeat=False)
    link = rig.ap.clients[0]
    assert rig.ap.stats["rx_HEARTBEAT"] == 50
    assert len(link.rx.buf) == 0 and link.rx.buf_index == 0


def test_idle_sockets_cannot_take_every_slot_and_are_evicted(rig):
    rig.pump(0.2)                                  # the rig's GCS has talked: it is not idle
    idle = [socket.create_connection(("127.0.0.1", rig.port)) for _ in range(10)]
    try:
        rig.pump(0.2)
        assert len(rig.ap.clients) == rig.ap.settings.max_clients and rig.ap.stats["clients_refused"] == 3
        rig.pump(2.0)                                  # past client_grace_s: the silent ones may go
        gcs = client(rig.port, 255)
        try:
            got = run(rig, 1.5, [gcs], each=lambda: gcs.mav.heartbeat_send(GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            assert any(m.get_type() == "HEARTBEAT" for m in got[id(gcs)])
            assert len(rig.ap.clients) == rig.ap.settings.max_clients
            assert rig.ap.stats["clients_evicted"] == 1
            # after the idle timeout (30 sim s) only the two that talk are left
            run(rig, 31.0, [gcs], each=lambda: (gcs.mav.heartbeat_send(GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0),
                                                rig.client.mav.heartbeat_send(GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0)))
            assert len(rig.ap.clients) == 2
        finally:
            gcs.close()
    finally:
        for s in idle:
            s.close()


# ------------------------------------------------------------------------------ ground station
def test_mission_lists_answer_and_uploads_are_stored_and_listed_back(rig):
    c = rig.client
    for mtype in (A.MAV_MISSION_TYPE_MISSION, A.MAV_MISSION_TYPE_FENCE, A.MAV_MISSION_TYPE_RALLY):
        c.mav.mission_request_list_send(1, 1, mtype)
        mc = last(rig.pump(0.1), "MISSION_COUNT")
        assert (mc.count, mc.mission_type) == (0, mtype)
    lat, lon = local_to_global(10.0, 5.0, *HOME)
    items = [(A.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, A.MAV_CMD_NAV_WAYPOINT, int(lat * 1e7) + k * 100, int(lon * 1e7))
             for k in range(3)]
    c.mav.mission_count_send(1, 1, len(items), A.MAV_MISSION_TYPE_MISSION)
    for _ in range(20):
        msgs = rig.pump(0.05)
        for m in msgs:
            if m.get_type() == "MISSION_REQUEST_INT":
                f, cmd, x, y = items[m.seq]
                c.mav.mission_item_int_send(1, 1, m.seq, f, cmd, 0, 1, 0, 0, 0, 0, x, y, 0.0, A.MAV_MISSION_TYPE_MISSION)
        ack = [m for m in msgs if m.get_type() == "MISSION_ACK"]
        if ack:
            break
    assert ack and ack[0].type == A.MAV_MISSION_ACCEPTED
    c.mav.mission_request_list_send(1, 1, A.MAV_MISSION_TYPE_MISSION)
    assert last(rig.pump(0.1), "MISSION_COUNT").count == 3
    for k, (f, cmd, x, y) in enumerate(items):
        c.mav.mission_request_int_send(1, 1, k, A.MAV_MISSION_TYPE_MISSION)
        it = last(rig.pump(0.1), "MISSION_ITEM_INT")
        assert (it.seq, it.frame, it.command, it.x, it.y) == (k, f, cmd, x, y)
    # AUTO is refused, said plainly; a fence upload is refused (there is no fence)
    assert rig.command(A.MAV_CMD_DO_SET_MODE, 1, 10) == A.MAV_RESULT_DENIED
    assert any(m.get_type() == "STATUSTEXT" and "AUTO not available" in m.text for m in rig.msgs)
    c.mav.mission_count_send(1, 1, 4, A.MAV_MISSION_TYPE_FENCE)
    ack = last(rig.pump(0.1), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (A.MAV_MISSION_UNSUPPORTED, A.MAV_MISSION_TYPE_FENCE)


def test_home_gps_version_status_and_ftp(rig):
    tm = rig.telem
    assert rig.command(A.MAV_CMD_GET_HOME_POSITION) == A.MAV_RESULT_ACCEPTED
    home = last(rig.msgs, "HOME_POSITION")
    lat, lon = local_to_global(tm.x_m, tm.y_m, *HOME)
    assert (home.latitude, home.longitude) == (round(lat * 1e7), round(lon * 1e7))
    assert (home.x, home.y) == pytest.approx((tm.y_m, tm.x_m))                        # NED
    gps = last(rig.pump(1.1), "GPS_RAW_INT")
    assert gps.fix_type == A.GPS_FIX_TYPE_3D_FIX and (gps.lat, gps.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert gps.vel == round(math.hypot(tm.vx_mps, tm.vy_mps) * 100)
    assert rig.command(A.MAV_CMD_REQUEST_MESSAGE, A.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == A.MAV_RESULT_ACCEPTED
    v = last(rig.msgs, "AUTOPILOT_VERSION")
    assert (v.flight_sw_version >> 24, (v.flight_sw_version >> 16) & 0xFF, (v.flight_sw_version >> 8) & 0xFF) == (4, 5, 7)
    assert v.capabilities & A.MAV_PROTOCOL_CAPABILITY_MISSION_INT and v.capabilities & A.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    st = last(rig.msgs, "SYS_STATUS")
    assert not (st.onboard_control_sensors_present | st.onboard_control_sensors_enabled) & A.MAV_SYS_STATUS_GEOFENCE
    assert st.onboard_control_sensors_health & A.MAV_SYS_STATUS_GEOFENCE                  # not breached
    assert st.onboard_control_sensors_present & A.MAV_SYS_STATUS_SENSOR_GPS
    # MAVLink FTP: a NAK at once (one poll), so ground stations fall back to the parameter protocol
    req = [7, 0, 0, 4, 12, 0, 0, 0, 0, 0, 0, 0] + list(b"@PARAM/param.pck")
    rig.client.mav.file_transfer_protocol_send(0, 1, 1, req + [0] * (251 - len(req)))
    ftp = last(rig.pump(0.05), "FILE_TRANSFER_PROTOCOL")
    assert (ftp.payload[3], ftp.payload[5], ftp.payload[0]) == (129, 4, 8)               # NAK of OpenFileRO, seq + 1


def test_local_ned_velocity_steers_to_the_world_course(rig):
    rig.guided_armed()
    rig.setpoint(3559, 0.5, 0.0, frame=A.MAV_FRAME_LOCAL_NED)        # north at 0.5 m/s, whatever the heading
    rig.pump(0.1)
    assert rig.out.u_ref_mps == pytest.approx(0.5)
    err = math.pi / 2 - rig.telem.yaw_rad                               # north is +60 deg from the heading (30)
    assert rig.out.r_ref_radps == pytest.approx(min(1.0, 2.0 * err))
    # with a yaw rate and vx < 0 current Rover drives astern
    rig.setpoint(1511, -0.4, 0.0, yaw_rate=0.0, frame=A.MAV_FRAME_BODY_NED)
    rig.pump(0.1)
    assert (rig.out.u_ref_mps, rig.out.r_ref_radps) == pytest.approx((-0.4, 0.0))


def test_a_ground_station_amid_a_burst_of_idle_sockets_keeps_its_slot(rig):
    rig.pump(0.2)
    gcs = client(rig.port, 255)
    idle = [socket.create_connection(("127.0.0.1", rig.port)) for _ in range(10)]
    try:
        got = run(rig, 5.0, [gcs], each=lambda: gcs.mav.heartbeat_send(GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        beats = [m for m in got[id(gcs)] if m.get_type() == "HEARTBEAT"]
        assert len(beats) >= 4 and rig.ap.stats["clients_evicted"] == 0
    finally:
        gcs.close()
        for s in idle:
            s.close()
