"""The boat no one else can drive, and a ground station at home: real processes, real pymavlink
clients on 127.0.0.1, a signing key in a file.

- A lockstep mission through ``run_all.py --mavlink-key-file`` succeeds while clients without the
  key (unsigned, a wrong key, another sysid) keep trying to take the boat over.
- An operator's HOLD from a signed ground station stays while the bridge runs (30 s), also
  across a 4 s stall of the boat's link.
- A ground-station check against ``run_all.py --nodes asv_sim``: parameters listed and set,
  FRAME_CLASS 2, the mission lists, home, GPS_RAW_INT, and a LOCAL_NED velocity moving the boat.
"""
from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
os.environ["MAVLINK20"] = "1"     # before pymavlink's mavutil: its auto-switch to MAVLink 2 drops signing
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")
from pymavlink.dialects.v20 import ardupilotmega as mav

from rostest_helpers import REPO

from test_bridge_integration import CONFIG, SCENARIO, Probe, free_port

A = mav
GUIDED, HOLD = 15, 4
TIMEOUT_S = 150.0       # sim s, as tests/test_missions_e2e.py
MIN_RTF = 0.3


def write_key(path, seed: int) -> bytes:
    key = np.random.default_rng(seed).integers(0, 256, 32, dtype=np.uint8).tobytes()
    path.write_text(key.hex())
    return key


def connect(port: int, sysid: int = 255, key: bytes | None = None, timeout_s: float = 60.0, alive=lambda: True):
    """A pymavlink GCS once the port listens; with a key it signs and still reads other frames."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                break
        except OSError:
            if time.monotonic() > deadline or not alive():
                raise
            select.select([], [], [], 0.2)
    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=sysid, source_component=190)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda _m, _i: True)
    return c


def drain(conn, into: list) -> None:
    while True:
        m = conn.recv_match(blocking=False)
        if m is None:
            return
        if m.get_type() != "BAD_DATA":
            into.append(m)


class Intruder(threading.Thread):
    """A client without the right credentials that keeps trying to stop and disarm the boat."""

    def __init__(self, port: int, sysid: int, key: bytes | None, alive) -> None:
        super().__init__(daemon=True)
        self.port, self.sysid, self.key, self.alive = port, sysid, key, alive
        self.stop = threading.Event()
        self.acks: list[int] = []
        self.tries = 0
        self.error: str | None = None

    def run(self) -> None:
        try:
            c = connect(self.port, self.sysid, self.key, alive=self.alive)
        except OSError as exc:
            self.error = repr(exc)
            return
        msgs: list = []
        try:
            while not self.stop.is_set():
                c.mav.heartbeat_send(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                c.mav.command_long_send(1, 1, A.MAV_CMD_DO_SET_MODE, 0, 1, HOLD, 0, 0, 0, 0, 0)
                c.mav.command_long_send(1, 1, A.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
                c.mav.param_set_send(1, 1, b"FS_GCS_ENABLE", 0, A.MAV_PARAM_TYPE_INT8)
                c.mav.set_position_target_local_ned_send(0, 1, 1, A.MAV_FRAME_BODY_NED, 1511, 0, 0, 0,
                                                         -1.0, 0, 0, 0, 0, 0, 0, 1.0)
                self.tries += 1
                self.stop.wait(0.3)
                try:
                    drain(c, msgs)
                except OSError:
                    c.close()
                    c = connect(self.port, self.sysid, self.key, alive=self.alive)     # evicted: come back
                self.acks += [m.result for m in msgs if m.get_type() == "COMMAND_ACK"]
                msgs.clear()
        except OSError as exc:
            if not self.stop.is_set():
                self.error = repr(exc)
        finally:
            c.close()


@pytest.mark.integration
def test_signed_lockstep_mission_flies_while_intruders_try_to_stop_it(domain_id, tmp_path):
    key_path = tmp_path / "mavlink.key"
    key = write_key(key_path, 1)
    wrong = bytes(b ^ 0x5A for b in key)
    port = free_port()
    out = tmp_path / "signed"
    cmd = [sys.executable, str(REPO / "bringup" / "run_all.py"), "--scenario", "static", "--lockstep", "--no-record",
           "--domain-id", str(domain_id), "--mavlink-port", str(port), "--out", str(out),
           "--timeout", str(TIMEOUT_S), "--mavlink-key-file", str(key_path)]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    alive = lambda: proc.poll() is None          # noqa: E731
    intruders = [Intruder(port, 255, None, alive), Intruder(port, 255, wrong, alive), Intruder(port, 77, key, alive)]
    for t in intruders:
        t.start()
    try:
        output, _ = proc.communicate(timeout=TIMEOUT_S / MIN_RTF + 180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for t in intruders:
            t.stop.set()
        for t in intruders:
            t.join(timeout=10)
    summary = json.loads((out / "summary.json").read_text())
    tail = output[-3000:]
    assert summary["outcome"] == "completed" and summary["success"], tail
    assert proc.returncode == 0, tail
    assert summary["collected"] == summary["total"] and summary["collisions"] == 0, tail
    for t in intruders:
        assert t.error is None and t.tries > 10, (t.sysid, t.error, t.tries)
    unsigned, wrong_key, other = intruders
    for t in (unsigned, wrong_key):              # refused plainly
        assert t.acks and set(t.acks) == {A.MAV_RESULT_DENIED}, (t.sysid, t.acks[:10])
    assert not other.acks                        # SYSID_ENFORCE: another sysid is not even answered


@pytest.mark.integration
def test_operator_hold_stays_while_the_bridge_runs_also_across_a_link_stall(ros, tmp_path):
    key_path = tmp_path / "mavlink.key"
    key = write_key(key_path, 2)
    port = free_port()
    sim = ros.start("asv_sim.sim_node", name="sim_node", log_dir=tmp_path,
                    params={"scenario_path": str(SCENARIO), "rtf": 4.0, "mavlink_port": port,
                            "mavlink_key_file": str(key_path), "sysid_enforce": True})
    bridge = ros.start("asv_mavlink.bridge_node", name="mavlink_bridge", params_file=CONFIG, log_dir=tmp_path,
                       params={"connection": f"tcp:127.0.0.1:{port}", "auto_arm": True, "use_sim_time": True,
                               "mavlink_key_file": str(key_path)})
    probe = Probe(ros)
    ros.wait_for(probe.ready, 90.0, "the signed bridge connected, auto GUIDED + armed, odometry")
    op = connect(port, 255, key)
    msgs: list = []
    hb_at = [0.0]

    def pump():
        now = time.monotonic()
        if now - hb_at[0] > 0.5:
            op.mav.heartbeat_send(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb_at[0] = now
        drain(op, msgs)

    def acked(cmd):
        return any(m.get_type() == "COMMAND_ACK" and m.command == cmd and m.result == A.MAV_RESULT_ACCEPTED
                   for m in msgs)
    try:
        op.mav.command_long_send(1, 1, A.MAV_CMD_DO_SET_MODE, 0, 1, HOLD, 0, 0, 0, 0, 0)
        ros.wait_for(lambda: pump() or acked(A.MAV_CMD_DO_SET_MODE), 20.0, "the operator's HOLD acknowledged")
        ros.wait_for(lambda: pump() or probe.state.mode == "HOLD", 20.0, "the bridge sees HOLD")
        requests_before = bridge.log().count("auto_arm: requesting")
        mark = len(msgs)
        start = time.monotonic()
        stalled = resumed = None
        saw_link_down = False
        try:
            while time.monotonic() - start < 30.0:
                ros.spin_once(0.05)
                pump()
                elapsed = time.monotonic() - start
                if stalled is None and elapsed > 8.0:
                    os.kill(sim.proc.pid, signal.SIGSTOP)            # the boat's link stalls: nothing for 4 s
                    stalled = time.monotonic()
                if stalled is not None and resumed is None and time.monotonic() - stalled >= 4.0:
                    os.kill(sim.proc.pid, signal.SIGCONT)
                    resumed = time.monotonic()
                saw_link_down |= probe.state is not None and not probe.state.connected
        finally:
            if stalled is not None and resumed is None:
                os.kill(sim.proc.pid, signal.SIGCONT)
        beats = [m for m in msgs[mark:] if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
        times = [m for m in msgs[mark:] if m.get_type() == "LOCAL_POSITION_NED"]
        assert len(beats) > 20 and {m.custom_mode for m in beats} == {HOLD}
        assert times[-1].time_boot_ms - times[0].time_boot_ms > 60_000         # > 60 sim s at rtf 4
        assert saw_link_down, "the stall should have been long enough for the bridge to lose the link"
        ros.wait_for(lambda: pump() or (probe.state.connected and probe.state.mode == "HOLD"), 30.0,
                     "the bridge back on the link, the boat still in HOLD")
        assert bridge.log().count("auto_arm: requesting") == requests_before
        assert bridge.alive() and sim.alive()
    finally:
        op.close()


@pytest.mark.integration
def test_ground_station_check_against_run_all_asv_sim(domain_id, tmp_path):
    port = free_port()
    cmd = [sys.executable, str(REPO / "bringup" / "run_all.py"), "--nodes", "asv_sim", "--no-record",
           "--scenario", "static", "--rtf", "4", "--domain-id", str(domain_id), "--mavlink-port", str(port),
           "--out", str(tmp_path / "gcs"), "--timeout", "600"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    msgs: list = []
    gcs = None

    def wait(cond, timeout_s, what):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            gcs.mav.heartbeat_send(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            select.select([gcs.port], [], [], 0.1)
            drain(gcs, msgs)
            found = cond()
            if found:
                return found
        raise AssertionError(f"timed out waiting for {what}")

    def newest(kind, since=0):
        found = [m for m in msgs[since:] if m.get_type() == kind]
        return found[-1] if found else None

    try:
        gcs = connect(port, alive=lambda: proc.poll() is None)
        wait(lambda: newest("HEARTBEAT"), 30.0, "a HEARTBEAT")
        hb = newest("HEARTBEAT")
        assert (hb.type, hb.autopilot) == (A.MAV_TYPE_SURFACE_BOAT, A.MAV_AUTOPILOT_ARDUPILOTMEGA)

        # parameters: the whole list, consistent; FRAME_CLASS 2 (boat); a write within range and one outside
        gcs.mav.param_request_list_send(1, 1)
        params = {}

        def all_params():
            for m in msgs:
                if m.get_type() == "PARAM_VALUE":
                    params[m.param_id] = m
            return params and len(params) == next(iter(params.values())).param_count
        wait(all_params, 20.0, "every PARAM_VALUE")
        assert sorted(m.param_index for m in params.values()) == list(range(len(params)))
        for name in ("SYSID_THISMAV", "SYSID_MYGCS", "FS_ACTION", "FS_TIMEOUT", "FS_GCS_ENABLE", "FRAME_CLASS",
                     "CRUISE_SPEED", "WP_SPEED"):
            assert name in params, name
        assert params["FRAME_CLASS"].param_value == 2
        mark = len(msgs)
        gcs.mav.param_set_send(1, 1, b"WP_SPEED", 0.6, A.MAV_PARAM_TYPE_REAL32)
        pv = wait(lambda: newest("PARAM_VALUE", mark), 10.0, "PARAM_VALUE WP_SPEED")
        assert (pv.param_id, pv.param_value) == ("WP_SPEED", pytest.approx(0.6))
        mark = len(msgs)
        gcs.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 600.0, A.MAV_PARAM_TYPE_REAL32)
        pv = wait(lambda: newest("PARAM_VALUE", mark), 10.0, "PARAM_VALUE GUID_TIMEOUT")
        assert (pv.param_id, pv.param_value) == ("GUID_TIMEOUT", 3.0)                # out of range: unchanged

        # mission, fence and rally lists answered (empty); home; GPS_RAW_INT
        for mtype in (A.MAV_MISSION_TYPE_MISSION, A.MAV_MISSION_TYPE_FENCE, A.MAV_MISSION_TYPE_RALLY):
            mark = len(msgs)
            gcs.mav.mission_request_list_send(1, 1, mtype)
            mc = wait(lambda: newest("MISSION_COUNT", mark), 10.0, f"MISSION_COUNT {mtype}")
            assert (mc.count, mc.mission_type) == (0, mtype)
        gcs.mav.command_long_send(1, 1, A.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
        home = wait(lambda: newest("HOME_POSITION"), 10.0, "HOME_POSITION")
        gps = wait(lambda: newest("GPS_RAW_INT"), 10.0, "GPS_RAW_INT")
        assert gps.fix_type == A.GPS_FIX_TYPE_3D_FIX and abs(gps.lat - home.latitude) < 2000

        # GUIDED, arm, then a LOCAL_NED velocity (what MAVROS setpoint_velocity sends): 0.5 m/s north
        for command, params_ in ((A.MAV_CMD_DO_SET_MODE, (1, GUIDED)), (A.MAV_CMD_COMPONENT_ARM_DISARM, (1,))):
            mark = len(msgs)
            p = list(params_) + [0] * (7 - len(params_))
            gcs.mav.command_long_send(1, 1, command, 0, *p)
            ack = wait(lambda: next((m for m in msgs[mark:] if m.get_type() == "COMMAND_ACK" and m.command == command),
                                    None), 10.0, f"COMMAND_ACK {command}")
            assert ack.result == A.MAV_RESULT_ACCEPTED
        start = wait(lambda: newest("LOCAL_POSITION_NED"), 10.0, "LOCAL_POSITION_NED")

        def moved_north():
            gcs.mav.set_position_target_local_ned_send(0, 1, 1, A.MAV_FRAME_LOCAL_NED, 3559, 0, 0, 0,
                                                       0.5, 0, 0, 0, 0, 0, 0, 0)
            lp = newest("LOCAL_POSITION_NED")
            return lp if lp.x - start.x > 2.0 else None
        end = wait(moved_north, 60.0, "2 m north under a LOCAL_NED velocity")
        assert abs(end.y - start.y) < 0.5 * (end.x - start.x)                      # mostly north
    finally:
        if gcs is not None:
            gcs.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.communicate()


def failsafe_watcher(port: int):
    """A second client (sysid 254, not SYSID_MYGCS: it does not keep the failsafe off itself) that
    collects what the vehicle sends; look() keeps it from being idle and drains it into msgs."""
    watcher = connect(port, sysid=254)
    msgs: list = []

    def look():
        watcher.mav.heartbeat_send(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0)   # not idle
        drain(watcher, msgs)
    return watcher, msgs, look


def assert_guided_without_failsafe(msgs: list, sim) -> None:
    """Every vehicle heartbeat said GUIDED; no failsafe in its STATUSTEXTs or the sim's log."""
    beats = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert beats and {m.custom_mode for m in beats} == {GUIDED}
    assert not any(m.get_type() == "STATUSTEXT" and "Failsafe" in m.text for m in msgs)
    assert "GCS Failsafe" not in sim.log()


@pytest.mark.integration
def test_the_bridge_keeps_the_gcs_failsafe_off_at_rtf_20(ros, tmp_path):
    """The GCS failsafe counts sim seconds (FS_GCS_TIMEOUT 5 + FS_TIMEOUT 1.5); the bridge's
    heartbeat runs on sim time, so 60 sim s at rtf 20 pass without a failsafe (a 1 Hz wall-clock
    heartbeat would be 20 sim s apart)."""
    port = free_port()
    sim = ros.start("asv_sim.sim_node", name="sim_node", log_dir=tmp_path,
                    params={"scenario_path": str(SCENARIO), "rtf": 20.0, "mavlink_port": port})
    ros.start("asv_mavlink.bridge_node", name="mavlink_bridge", params_file=CONFIG, log_dir=tmp_path,
              params={"connection": f"tcp:127.0.0.1:{port}", "auto_arm": True, "use_sim_time": True})
    probe = Probe(ros)
    ros.wait_for(lambda: probe.state is not None and probe.state.armed and probe.state.mode == "GUIDED", 90.0,
                 "auto GUIDED + armed")
    watcher, msgs, look = failsafe_watcher(port)
    try:
        ros.wait_for(lambda: look() or any(m.get_type() == "LOCAL_POSITION_NED" for m in msgs),
                     30.0, "telemetry")
        t0 = next(m for m in msgs if m.get_type() == "LOCAL_POSITION_NED").time_boot_ms

        def sixty_sim_seconds():
            look()
            lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
            return lp[-1].time_boot_ms - t0 > 60_000
        ros.wait_for(sixty_sim_seconds, 60.0, "60 sim s")
        assert_guided_without_failsafe(msgs, sim)
    finally:
        watcher.close()


@pytest.mark.integration
def test_the_gcs_failsafe_stays_off_while_the_bridge_waits_for_its_clock(ros, tmp_path):
    """With use_sim_time the bridge's clock stands at zero until its first /clock, which can come
    later than the 6.5 sim s the failsafe allows (0.33 s of wall time at rtf 20). Here its /clock
    is withheld for 20 sim s after the boat is armed in GUIDED, then relayed: no failsafe in
    either part, and the boat stays in GUIDED."""
    from rosgraph_msgs.msg import Clock as ClockMsg
    from asv_common import qos as q
    port = free_port()
    sim = ros.start("asv_sim.sim_node", name="sim_node", log_dir=tmp_path,
                    params={"scenario_path": str(SCENARIO), "rtf": 20.0, "mavlink_port": port})
    ros.start("asv_mavlink.bridge_node", name="mavlink_bridge", params_file=CONFIG, log_dir=tmp_path,
              params={"connection": f"tcp:127.0.0.1:{port}", "auto_arm": True, "use_sim_time": True},
              remaps={"/clock": "/clock_withheld"})
    probe = Probe(ros)
    relay = {"on": False}
    late_clock = ros.node.create_publisher(ClockMsg, "/clock_withheld", q.CLOCK)
    ros.node.create_subscription(ClockMsg, "/clock", lambda m: relay["on"] and late_clock.publish(m), q.CLOCK)
    ros.wait_for(lambda: probe.state is not None and probe.state.armed and probe.state.mode == "GUIDED", 90.0,
                 "auto GUIDED + armed with no clock")
    watcher, msgs, look = failsafe_watcher(port)

    def sim_s(since_ms: int, span_s: float):
        def passed():
            look()
            lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
            return bool(lp) and lp[-1].time_boot_ms - since_ms > span_s * 1000.0
        return passed
    try:
        ros.wait_for(lambda: look() or any(m.get_type() == "LOCAL_POSITION_NED" for m in msgs), 30.0, "telemetry")
        t0 = next(m for m in msgs if m.get_type() == "LOCAL_POSITION_NED").time_boot_ms
        ros.wait_for(sim_s(t0, 20.0), 60.0, "20 sim s without a clock")
        assert probe.odom is None                 # the bridge's clock had not started
        relay["on"] = True
        ros.wait_for(lambda: look() or probe.odom is not None, 30.0, "odometry once the clock runs")
        t1 = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"][-1].time_boot_ms
        ros.wait_for(sim_s(t1, 20.0), 60.0, "20 sim s on the clock")
        assert_guided_without_failsafe(msgs, sim)
    finally:
        watcher.close()


@pytest.mark.integration
def test_a_ground_station_is_served_through_junk_and_idle_sockets(ros, tmp_path):
    """30 s of random bytes from one client and 10 idle sockets: a ground station that connects
    meanwhile gets HEARTBEATs >= 0.8 Hz and positions >= 5 Hz (rtf 1: sim and wall Hz alike)."""
    port = free_port()
    sim = ros.start("asv_sim.sim_node", name="sim_node", log_dir=tmp_path,
                    params={"scenario_path": str(SCENARIO), "rtf": 1.0, "mavlink_port": port})
    flood = connect(port)                                   # waits for the port; then only junk
    junk = np.random.default_rng(7).integers(0, 256, 1 << 16, dtype=np.uint8).tobytes()
    stop = threading.Event()
    sent = [0]

    def pour():
        sock = flood.port
        sock.setblocking(False)
        while not stop.is_set():
            _, w, _ = select.select([], [sock], [], 0.05)
            try:
                if w:
                    sent[0] += sock.send(junk)
                while select.select([sock], [], [], 0)[0] and sock.recv(1 << 16):
                    pass
            except OSError:
                return
    pourer = threading.Thread(target=pour, daemon=True)
    pourer.start()
    Probe(ros)                                              # the test node on sim time (/clock)
    sim_now = lambda: ros.node.get_clock().now().nanoseconds * 1e-9   # noqa: E731
    ros.wait_for(lambda: sim_now() > 0.0, 30.0, "/clock")
    idle = [socket.create_connection(("127.0.0.1", port)) for _ in range(10)]
    gcs = None
    try:
        start, idle_since = time.monotonic(), sim_now()
        ros.wait_for(lambda: sim_now() > idle_since + 3.0, 20.0, "the idle sockets past their grace (2 sim s)")
        gcs = connect(port)
        msgs: list = []
        t0 = time.monotonic()

        def served_for(seconds):
            gcs.mav.heartbeat_send(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            drain(gcs, msgs)
            return time.monotonic() - t0 > seconds
        ros.wait_for(lambda: served_for(20.0), 40.0, "20 s of service during the flood")
        window = time.monotonic() - t0
        assert time.monotonic() - start < 30.0 and sent[0] > 1_000_000          # still flooding throughout
        hb = sum(m.get_type() == "HEARTBEAT" for m in msgs) / window
        pos = sum(m.get_type() == "GLOBAL_POSITION_INT" for m in msgs) / window
        assert hb >= 0.8 and pos >= 5.0, (hb, pos)
        assert sim.alive()
    finally:
        stop.set()
        pourer.join(timeout=5)
        flood.close()
        for s in idle:
            s.close()
        if gcs is not None:
            gcs.close()
