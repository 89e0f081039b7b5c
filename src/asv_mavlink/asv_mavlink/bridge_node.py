"""ROS 2 <-> MAVLink bridge for an ArduPilot Rover boat (node ``mavlink_bridge``, the MAVROS role).

Subscribes ``/asv/cmd_vel`` (geometry_msgs/TwistStamped, base_link FLU), re-sends the latest fresh
command as SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_BODY_NED) at ``cmd_rate_hz``; publishes
``/asv/odom`` (nav_msgs/Odometry, map ENU / base_link FLU) from LOCAL_POSITION_NED + ATTITUDE and
``/asv/state`` (asv_uav_msgs/VehicleState, frame base_link) at ``state_rate_hz`` and on change;
with each odometry message ``map -> odom -> base_link`` on ``/tf`` (``publish_tf``, asv_common.tf_ros).
Services ``/asv/arm`` (SetBool), ``/asv/set_guided`` and ``/asv/hold`` (Trigger) send the command
and await its COMMAND_ACK (coroutine callbacks: the single-threaded executor goes on meanwhile).

Threads: one MAVLink reader thread (owns the connection: opens, reads, closes and reconnects with
back-off); timers on a steady (wall) clock for sending commands, the state and the supervisor
(auto GUIDED+arm, stream re-requests); the GCS heartbeat on the node clock (sim time with
use_sim_time), because the vehicle's GCS failsafe counts sim seconds: at rtf 20 a wall-clock
heartbeat would be 20 sim seconds apart. Until that timer first runs (no /clock yet), the vehicle's
own clock paces the heartbeat (bridge_core.VehicleClockHeartbeat), so a late /clock cannot trip
the failsafe that the connect HEARTBEAT armed. Stamps use the node clock; link timeouts use wall
time, so the link works with or without /clock.

Signing (``mavlink_key_file``): every frame sent is signed with the key and frames from the link
not signed with it are dropped. auto_arm engages GUIDED + arm once per mission start (the node's
start), never over a HOLD or a failsafe (bridge_core.AutoArmSequence); a reconnect after a stall
or a rebooted vehicle changes nothing: the services re-engage it. On connect the
bridge sets the EKF origin to the map origin (``origin_lat_deg``/``origin_lon_deg``,
SET_GPS_GLOBAL_ORIGIN) and checks the GPS_GLOBAL_ORIGIN the vehicle reports.

Odometry pairs a LOCAL_POSITION_NED with the first ATTITUDE of the same or a later time_boot_ms
(the autopilot sends the position first): the heading is never a frame older than the position.

Lockstep (``lockstep:=true``, asv_common.lockstep; TCP links only): the reader thread only queues
what arrives; the bridge wakes on every MAVLink frame the simulator sends it (each ends in a
TIMESYNC request marking its sim time) and at each barrier handles the queued messages up to that
marker, then the due timers (now on sim time), then ends its MAVLink output for the barrier with a
TIMESYNC answer (ts1 = the barrier's time) that the simulator waits for. Odometry is stamped with
the frame's time_boot_ms, which is the simulator's clock; setpoints carry the barrier time.
"""
from __future__ import annotations

import math
import os
import sys
import threading
import time
from collections import deque

import rclpy

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from std_srvs.srv import SetBool, Trigger

from asv_common import qos, tf
from asv_common.diagnostics_ros import diagnostic_array
from asv_common.lockstep import MAVLINK_KEY, MAVLINK_SYNC_KEY, LockstepNode
from asv_common.mavlink_signing import read_key_file, signing_timestamp_now
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding
from asv_common.tf_ros import TfBroadcaster
from asv_common.timeutil import from_sec, now_sec, to_sec
from asv_common.validate import RejectCounter, check_header, finite
from asv_uav_msgs.msg import VehicleState

from . import bridge_core as bc

NODE_NAME = "mavlink_bridge"
EXIT_BAD_CONFIG = 2


def _mavutil():
    """pymavlink's mavutil speaking MAVLink 2 (ArduPilot answers a MAVLink 2 GCS in MAVLink 2)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    return mavutil


class LinkDown(ConnectionError):
    """The transport closed or failed."""


def open_connection(settings: bc.BridgeSettings, key: bytes | None = None):
    """A pymavlink connection for ``settings.connection`` (one attempt; raises on failure).

    pymavlink's TCP link only prints on EOF/reset unless it reconnects itself; we make those
    raise instead, so the reader thread owns reconnecting (with back-off and state reporting).
    With a signing key every frame sent is signed and frames not signed with it are dropped
    (pymavlink's MAVLink 2 signing; the signing timestamp is wall time, by the spec)."""
    mavutil = _mavutil()
    device, baud = bc.parse_connection(settings.connection)
    kwargs = dict(source_system=settings.source_system, source_component=settings.source_component,
                  autoreconnect=False)
    if baud is not None:
        conn = mavutil.mavlink_connection(device, baud=baud, **kwargs)
    else:
        conn = mavutil.mavlink_connection(device, retries=0, **kwargs)

    def _eof():
        raise LinkDown("EOF: the peer closed the connection")

    def _reset():
        raise LinkDown("connection reset by the peer")

    conn.handle_eof = _eof
    conn.handle_disconnect = _reset
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True, initial_timestamp=signing_timestamp_now())
    return conn


class MavlinkBridgeNode(LockstepNode):
    def __init__(self, **node_kwargs) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self._binding = SettingsBinding(self, bc.BridgeSettings, on_change=self._on_settings)
        s = self._settings = self._binding.settings
        self._key = read_key_file(s.mavlink_key_file) if s.mavlink_key_file else None   # KeyFileError: exit 2
        self._mono0 = time.monotonic()
        self._lock = threading.Lock()          # link monitor, caches, latest command, counters
        self._send_lock = threading.Lock()     # the connection object and every write to it
        self._stop = threading.Event()
        self._conn = None
        self._conn_error: str | None = None    # a write failed: the reader drops the connection
        self._reconnect_requested = False
        self._link = bc.LinkMonitor(s.link_timeout_s, s.target_system, s.target_component)
        self._acks = bc.AckBook()
        self._auto = bc.AutoArmSequence(s.auto_arm_retry_s)
        self._auto_tickets: dict[str, bc.AckTicket] = {}
        self._auto_reported = ""
        self._session = 0                      # link sessions established so far
        self._attitude = None
        self._pending_local = None              # a LOCAL_POSITION_NED waiting for its ATTITUDE
        self._last_local_s = -1e9
        self._last_stream_request_s = -1e9
        self._cmd: bc.BodyVelocityTarget | None = None
        self._cmd_rx_s = -1e9
        self._commands_sent = 0
        self._last_state_key = None
        self._origin_ok: bool | None = None
        self._rejects = RejectCounter(self.get_logger(), NODE_NAME)
        self._hb_sent_s: float | None = None       # node clock of the last GCS heartbeat timer call
        self._hb_sent_mono = time.monotonic()
        self._hb_before_clock = bc.VehicleClockHeartbeat()   # real time, until the timer's first call

        self._odom_pub = self.create_publisher(Odometry, "asv/odom", qos.STATE)
        self._state_pub = self.create_publisher(VehicleState, "asv/state", qos.STATE)
        self._diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", qos.STATE)
        self._tf = TfBroadcaster(self, self._rejects, publish=self._publish) if s.publish_tf else None
        work = MutuallyExclusiveCallbackGroup()
        services = ReentrantCallbackGroup()
        self.create_subscription(TwistStamped, "asv/cmd_vel", self._on_cmd_vel, qos.COMMAND,
                                 callback_group=work)
        self.create_service(SetBool, "asv/arm", self._on_arm, callback_group=services)
        self.create_service(Trigger, "asv/set_guided", self._on_set_guided, callback_group=services)
        self.create_service(Trigger, "asv/hold", self._on_hold, callback_group=services)
        clock = None if self.lockstep else Clock(clock_type=ClockType.STEADY_TIME)   # lockstep: sim time
        self._rate_timers = {
            "cmd_rate_hz": self.create_timer(1.0 / s.cmd_rate_hz, self._send_command, work, clock),
            # the node clock (sim time with use_sim_time / lockstep): the autopilot's GCS failsafe
            # counts sim seconds, so the heartbeat must too, whatever the rtf
            "gcs_heartbeat_hz": self.create_timer(1.0 / s.gcs_heartbeat_hz, self._send_gcs_heartbeat, work),
            "state_rate_hz": self.create_timer(1.0 / s.state_rate_hz, lambda: self._publish_state(True),
                                               work, clock),
        }
        self.create_timer(0.2, self._supervise, work, clock)
        if self.lockstep:
            self._lockstep_init()
        self.context.on_shutdown(self._stop.set)    # Ctrl-C: the reader stops publishing first
        self._reader = threading.Thread(target=self._reader_loop, name="mavlink_reader", daemon=True)
        self._reader.start()
        self.get_logger().info(f"MAVLink bridge on {s.connection} (auto_arm={s.auto_arm}, "
                               f"type_mask={s.type_mask}, cmd {s.cmd_rate_hz} Hz, "
                               f"signing {'on' if self._key is not None else 'off'})")

    # --- helpers ---------------------------------------------------------------------------------
    def _mono(self) -> float:
        """Link time: wall (monotonic) in real time, the barrier's sim time in lockstep."""
        if self.lockstep:
            t = self.lockstep_time()
            return 0.0 if t is None else t
        return time.monotonic()

    # --- lockstep --------------------------------------------------------------------------------
    def _lockstep_init(self) -> None:
        self._rx_queue: deque = deque()
        self._marker_rx_ns = -1                 # ts1 of the last TIMESYNC request the reader queued
        self._local_port: int | None = None
        self._sync_ns = -1
        self.lockstep_add_input(_MavlinkInput(self))
        self.lockstep_on_barrier_end(self._end_barrier)
        self.lockstep_add_outputs(lambda: {f"{MAVLINK_SYNC_KEY}{self._local_port}": self._sync_ns}
                                  if self._local_port is not None and self._sync_ns >= 0 else {})
        self.lockstep_hold_registration(lambda: self._local_port is not None)

    def _on_connected(self, conn) -> None:
        if not self.lockstep:
            return
        sock = getattr(conn, "port", None)
        try:
            port = sock.getsockname()[1]
        except (AttributeError, OSError):
            self.get_logger().error("lockstep needs a TCP MAVLink link (tcp:host:port)")
            return
        with self._lock:
            self._rx_queue.clear()
            self._marker_rx_ns = -1
        self._local_port = int(port)
        self.lockstep_set_wake_topics([f"{MAVLINK_KEY}{port}"])

    def _queue(self, msg) -> None:
        marker = msg.get_type() == "TIMESYNC" and msg.tc1 == 0
        with self._lock:
            self._rx_queue.append(msg)
            if marker:
                self._marker_rx_ns = max(self._marker_rx_ns, int(msg.ts1))
        if marker:                  # only a frame's end can complete a barrier's input
            self.lockstep_wake(only_if_waiting=True)

    def _deliver_mavlink(self, marker_ns: int) -> None:
        """Handle the queued messages up to and including the frame marker of marker_ns."""
        now = self._mono()
        while True:
            with self._lock:
                if not self._rx_queue:
                    return
                msg = self._rx_queue.popleft()
            if msg.get_type() == "TIMESYNC" and msg.tc1 == 0:
                if int(msg.ts1) >= marker_ns:
                    return
                continue
            self._handle_safely(msg, now)

    def _end_barrier(self, t_s: float) -> None:
        """The barrier's MAVLink output ends with a TIMESYNC answer to its frame marker (tc1 = our
        clock, ts1 = the marker's time): the simulator steps on once it has read it."""
        ns = int(round(t_s * 1e9))
        if self._write("TIMESYNC", lambda mav: mav.timesync_send(max(1, time.monotonic_ns()), ns)):
            self._sync_ns = ns

    def _on_settings(self, new: bc.BridgeSettings) -> None:
        old, self._settings = self._settings, new
        with self._lock:
            self._link.link_timeout_s = new.link_timeout_s
            self._auto.retry_s = new.auto_arm_retry_s
        for name, timer in self._rate_timers.items():
            if getattr(new, name) != getattr(old, name):
                timer.timer_period_ns = int(1e9 / getattr(new, name))
        relink = ("connection", "source_system", "source_component", "target_system", "target_component")
        if any(getattr(new, f) != getattr(old, f) for f in relink):
            with self._lock:
                self._link = bc.LinkMonitor(new.link_timeout_s, new.target_system, new.target_component)
            self._reconnect_requested = True
        if new.stream_rate_hz != old.stream_rate_hz or new.status_rate_hz != old.status_rate_hz:
            self._last_stream_request_s = -1e9          # the supervisor re-requests them

    def _write(self, what: str, fn) -> bool:
        """Run fn(mav) with the connection's MAVLink encoder; False when there is no link."""
        with self._send_lock:
            conn = self._conn
            if conn is None:
                return False
            try:
                fn(conn.mav)
                return True
            except Exception as exc:  # noqa: BLE001 - any transport error means the link is gone
                self._conn_error = f"sending {what}: {exc!r}"
                return False

    def _publish(self, publisher, msg) -> None:
        """Publish from any thread; quiet once the context is shutting down."""
        if self._stop.is_set():
            return
        try:
            publisher.publish(msg)
        except Exception:  # noqa: BLE001
            if self.context.ok():
                raise
            self._stop.set()

    def _target(self) -> tuple[int, int]:
        with self._lock:
            return self._link.target_system, self._link.target_component

    def _command_long(self, command: int, params: list[float], confirmation: int = 0) -> bool:
        ts, tc = self._target()
        p = (list(params) + [0.0] * 7)[:7]
        return self._write(f"COMMAND_LONG {command}",
                           lambda mav: mav.command_long_send(ts, tc, command, confirmation, *p))

    def _mode_params(self, mode: str) -> list[float]:
        return [float(bc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(bc.mode_number(mode))]

    # --- MAVLink reader thread -------------------------------------------------------------------
    def _reader_loop(self) -> None:
        backoff = None
        log = self.get_logger()
        while not self._stop.is_set():
            s = self._settings
            if backoff is None or (backoff.min_s, backoff.max_s) != (s.reconnect_min_s, s.reconnect_max_s):
                backoff = bc.Backoff(s.reconnect_min_s, s.reconnect_max_s)
            if self._conn is None:
                try:
                    conn = open_connection(s, self._key)
                except Exception as exc:  # noqa: BLE001 - refused, no device, bad address ...
                    delay = backoff.next_delay()
                    log.warning(f"cannot open {s.connection}: {exc}; retrying in {delay:.1f} s",
                                throttle_duration_sec=10.0)
                    self._stop.wait(delay)
                    continue
                with self._send_lock:
                    self._conn, self._conn_error = conn, None
                self._reconnect_requested = False
                opened_s = time.monotonic()
                log.info(f"opened {s.connection}")
                self._write("HEARTBEAT", self._heartbeat)   # udpout/serial peers learn of us
                self._on_connected(conn)
            reason = self._conn_error or ("parameters changed" if self._reconnect_requested else None)
            if reason is None:
                try:
                    msg = self._conn.recv_match(blocking=True, timeout=0.1)
                except Exception as exc:  # noqa: BLE001 - EOF, reset, serial unplugged
                    reason = str(exc) or repr(exc)
                else:
                    if self.lockstep:
                        if msg is not None:         # handled at the barrier that announces it
                            self._queue(msg)
                            backoff.reset()
                    else:
                        now = self._mono()
                        if msg is not None and self._handle_safely(msg, now):
                            backoff.reset()
                        with self._lock:
                            last_rx = self._link.heartbeat_age_s(now)
                        if min(last_rx, now - opened_s) > s.reconnect_silence_s:
                            reason = f"no vehicle HEARTBEAT for {s.reconnect_silence_s} s"
            if reason is not None:
                self._drop_connection(reason)
                self._stop.wait(backoff.next_delay())
        self._drop_connection(None)

    def _drop_connection(self, reason: str | None) -> None:
        with self._send_lock:
            conn, self._conn = self._conn, None
        if conn is not None:
            try:
                conn.close()
            except Exception:  # noqa: BLE001 - closing a broken socket may fail; it is gone anyway
                pass
        with self._lock:
            self._link.on_link_lost()
            self._attitude = None
            self._pending_local = None
        if self.lockstep:
            self._local_port = None
        self._acks.clear()
        if reason is not None:
            self.get_logger().warning(f"MAVLink link lost ({reason}); reconnecting")
            self._publish_state(False)

    def _handle_safely(self, msg, now: float) -> bool:
        """_handle, but a bug or a shutdown race never kills the reader thread."""
        try:
            return self._handle(msg, now)
        except Exception as exc:  # noqa: BLE001
            if not self._stop.is_set():
                self.get_logger().error(f"handling {msg.get_type()}: {exc!r}", throttle_duration_sec=5.0)
            return False

    def _handle(self, msg, now: float) -> bool:
        """One received message; True when a vehicle heartbeat (re-)established the link."""
        mtype = msg.get_type()
        sysid = msg.get_srcSystem()
        if mtype == "HEARTBEAT":
            with self._lock:
                established = self._link.on_heartbeat(now, sysid, msg.get_srcComponent(), msg.type,
                                                      msg.autopilot, msg.base_mode, msg.custom_mode,
                                                      msg.system_status)
                if established:
                    self._session += 1
                    target = (self._link.target_system, self._link.target_component)
            if established:
                self.get_logger().info(f"vehicle {target[0]}/{target[1]} connected "
                                       f"(mode {bc.mode_name(msg.custom_mode)})")
                self._request_streams(now)
                self._send_origin()
            self._publish_state(False)
            return established
        with self._lock:
            if not self._link.is_from_vehicle(sysid):
                return False
        self._heartbeat_before_clock(msg)
        if mtype in ("ATTITUDE", "LOCAL_POSITION_NED"):
            with self._lock:
                if mtype == "ATTITUDE":
                    self._attitude = msg
                else:
                    self._last_local_s = now
                    self._pending_local = msg
                local, att = self._pending_local, self._attitude
                ready = local is not None and att is not None and att.time_boot_ms >= local.time_boot_ms
                if ready:
                    self._pending_local = None
            if ready:
                self._publish_odom(local, att)
        elif mtype == "COMMAND_ACK":
            addressee = getattr(msg, "target_system", 0)     # MAVLink 2 extension; 0 = everyone
            if addressee in (0, self._settings.source_system):
                self._acks.on_ack(msg.command, msg.result)
        elif mtype == "GPS_GLOBAL_ORIGIN":
            self._check_origin(msg)
        elif mtype == "STATUSTEXT":                          # MAV_SEVERITY 0..4: emergency .. warning
            if msg.severity <= 4:                            # (one call site per severity: rclpy)
                self.get_logger().warning(f"vehicle: {msg.text}", throttle_duration_sec=1.0)
            else:
                self.get_logger().info(f"vehicle: {msg.text}", throttle_duration_sec=1.0)
        return False

    def _request_streams(self, now: float) -> None:
        s = self._settings
        ts, tc = self._target()
        self._last_stream_request_s = now
        for stream_id, rate in bc.data_stream_requests(s):
            self._write("REQUEST_DATA_STREAM",
                        lambda mav, i=stream_id, r=rate: mav.request_data_stream_send(ts, tc, i, r, 1))
        for msg_id, interval_us in bc.message_interval_requests(s):
            self._command_long(bc.MAV_CMD_SET_MESSAGE_INTERVAL, [float(msg_id), float(interval_us)])

    def _send_origin(self) -> None:
        """SET_GPS_GLOBAL_ORIGIN = the map origin, so LOCAL_POSITION_NED is the map frame; then ask
        for GPS_GLOBAL_ORIGIN to check it (ArduPilot keeps an origin once its EKF has one)."""
        s = self._settings
        if math.isnan(s.origin_lat_deg):
            return
        ts, tc = self._target()
        lat, lon = int(round(s.origin_lat_deg * 1e7)), int(round(s.origin_lon_deg * 1e7))
        self._write("SET_GPS_GLOBAL_ORIGIN", lambda mav: mav.set_gps_global_origin_send(ts, lat, lon, 0, 0))
        self._command_long(bc.MAV_CMD_REQUEST_MESSAGE, [float(bc.MSG_ID_GPS_GLOBAL_ORIGIN)])

    def _check_origin(self, msg) -> None:
        s = self._settings
        if math.isnan(s.origin_lat_deg):
            return
        dlat = msg.latitude * 1e-7 - s.origin_lat_deg
        dlon = msg.longitude * 1e-7 - s.origin_lon_deg
        ok = abs(dlat) <= 2e-7 and abs(dlon) <= 2e-7
        if ok != self._origin_ok:
            self._origin_ok = ok
            if ok:
                self.get_logger().info("EKF origin = the map origin")
            else:
                self.get_logger().warning(
                    f"EKF origin ({msg.latitude * 1e-7:.7f}, {msg.longitude * 1e-7:.7f}) is not the map origin "
                    f"({s.origin_lat_deg:.7f}, {s.origin_lon_deg:.7f}): odometry is offset")

    def _publish_odom(self, local, att) -> None:
        try:
            o = bc.odom_from_messages(local, att)
        except ValueError as exc:
            self._rejects.reject("LOCAL_POSITION_NED/ATTITUDE", str(exc))
            return
        if self.lockstep:
            stamp = from_sec(local.time_boot_ms * 1e-3)      # the autopilot's clock is the sim clock
        else:
            now = self.get_clock().now()
            if now.nanoseconds == 0:
                # use_sim_time and no /clock yet: a zero stamp would read as stale (or as no time) downstream
                self.get_logger().info("bridge: odometry held until the first /clock arrives", throttle_duration_sec=5.0)
                return
            stamp = now.to_msg()
        m = Odometry()
        m.header.stamp = stamp
        m.header.frame_id = "map"
        m.child_frame_id = "base_link"
        p = m.pose.pose
        p.position.x, p.position.y, p.position.z = o.position
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = o.orientation
        t = m.twist.twist
        t.linear.x, t.linear.y, t.linear.z = o.linear
        t.angular.x, t.angular.y, t.angular.z = o.angular
        self._publish(self._odom_pub, m)
        if self._tf is not None:
            self._tf.send_pose("odometry", tf.boat_transforms, to_sec(stamp), m.pose.pose)

    # --- timers ----------------------------------------------------------------------------------
    def _heartbeat(self, mav) -> None:
        mav.heartbeat_send(bc.MAV_TYPE_GCS, bc.MAV_AUTOPILOT_INVALID, 0, 0, bc.MAV_STATE_ACTIVE)

    def _heartbeat_before_clock(self, msg) -> None:
        """Real time: until the node clock's heartbeat timer first runs, the vehicle's clock (the
        time_boot_ms of what it sends) paces the GCS heartbeat (bridge_core.VehicleClockHeartbeat)."""
        boot_ms = getattr(msg, "time_boot_ms", None)
        if self.lockstep or boot_ms is None:
            return
        with self._lock:
            due = self._hb_before_clock.due(boot_ms * 1e-3, 1.0 / self._settings.gcs_heartbeat_hz)
        if due:
            self._write("HEARTBEAT", self._heartbeat)

    def _send_gcs_heartbeat(self) -> None:
        with self._lock:
            self._hb_before_clock.hand_over()
        self._hb_sent_s = self.get_clock().now().nanoseconds * 1e-9
        self._hb_sent_mono = time.monotonic()
        self._write("HEARTBEAT", self._heartbeat)

    def _heartbeat_watchdog(self) -> None:
        """Real time: the heartbeat's sim-time timer can stall when /clock restarts from zero (a
        restarted simulator) or stops, and then the vehicle's GCS failsafe trips. When the node
        clock went back, two periods of it passed without a heartbeat, or one period of wall time
        did (a clock that stands still), the timer restarts and one goes out now."""
        last = self._hb_sent_s
        if self.lockstep or last is None:
            return
        now_s = self.get_clock().now().nanoseconds * 1e-9
        period_s = 1.0 / self._settings.gcs_heartbeat_hz
        if now_s < last - 1e-6 or now_s - last > 2.0 * period_s or time.monotonic() - self._hb_sent_mono > period_s:
            self._rate_timers["gcs_heartbeat_hz"].reset()
            self._send_gcs_heartbeat()

    def _send_command(self) -> None:
        now = self._mono()
        s = self._settings
        with self._lock:
            cmd = self._cmd
            fresh = cmd is not None and now - self._cmd_rx_s <= s.cmd_timeout_s
            if not (fresh and self._link.connected(now)):
                return
            ts, tc = self._link.target_system, self._link.target_component
        boot_ms = int(round((now if self.lockstep else now - self._mono0) * 1000.0)) & 0xFFFFFFFF
        sent = self._write("SET_POSITION_TARGET_LOCAL_NED", lambda mav: mav.set_position_target_local_ned_send(
            boot_ms, ts, tc, cmd.coordinate_frame, cmd.type_mask, 0.0, 0.0, 0.0,
            cmd.vx, cmd.vy, cmd.vz, 0.0, 0.0, 0.0, 0.0, cmd.yaw_rate))
        if sent:
            with self._lock:
                self._commands_sent += 1

    def _publish_state(self, periodic: bool) -> None:
        """Publish /asv/state; with periodic=False only when connected/armed/mode changed."""
        now = self._mono()
        with self._lock:
            st = self._link.snapshot(now)
            changed = st.key() != self._last_state_key
            if not (periodic or changed):
                return
            self._last_state_key = st.key()
            sent = self._commands_sent
        m = VehicleState()
        m.header.stamp = from_sec(max(0.0, now_sec(self)))
        m.header.frame_id = "base_link"
        m.connected = st.connected
        m.armed = st.armed and st.connected
        m.mode = st.mode
        m.custom_mode = st.custom_mode
        m.system_status = st.system_status
        m.heartbeat_age_s = st.heartbeat_age_s if st.heartbeat_age_s != float("inf") else -1.0
        m.reconnects = st.reconnects
        m.commands_sent = sent
        self._publish(self._state_pub, m)
        if periodic:
            self._publish(self._diag_pub, self._diagnostics(st, sent, m.header.stamp))
        if changed and not st.connected and self._settings.link_timeout_s < st.heartbeat_age_s < float("inf"):
            self.get_logger().warning(f"no vehicle HEARTBEAT for {st.heartbeat_age_s:.1f} s: link down")

    def _diagnostics(self, st: bc.LinkState, sent: int, stamp) -> DiagnosticArray:
        """/diagnostics: the link's line (bridge_core.link_diagnostic), with the state's rate."""
        return diagnostic_array(stamp, [bc.link_diagnostic(st, sent, f"{self.get_name()}: link",
                                                           self._settings.connection)])

    def _supervise(self) -> None:
        now = self._mono()
        s = self._settings
        self._publish_state(False)                  # a link timeout is a change too
        self._heartbeat_watchdog()
        with self._lock:
            st = self._link.snapshot(now)
            streams_stale = (st.connected and now - self._last_local_s > s.stream_retry_s
                             and now - self._last_stream_request_s > s.stream_retry_s)
        if streams_stale:
            self.get_logger().info("no LOCAL_POSITION_NED: requesting the streams again",
                                   throttle_duration_sec=10.0)
            self._request_streams(now)
        if not s.auto_arm:
            return
        for step, ticket in list(self._auto_tickets.items()):
            if ticket.done.is_set() or now - ticket.sent_s > s.ack_timeout_s:
                del self._auto_tickets[step]
                self._acks.discard(ticket)
                self._auto.acknowledged(step, ticket.accepted)
                if ticket.result is not None and not ticket.accepted:
                    self.get_logger().warning(f"auto_arm: {step} answered {bc.result_name(ticket.result)}; "
                                              f"retrying", throttle_duration_sec=5.0)
        step = self._auto.next_step(st, now)
        if self._auto.status == bc.AutoArmSequence.ABANDONED and self._auto_reported != self._auto.reason:
            self._auto_reported = self._auto.reason
            self._discard_auto_tickets()
            self.get_logger().warning(f"auto_arm: not engaging, {self._auto.reason} (an operator's or a "
                                      f"failsafe's decision); /asv/set_guided and /asv/arm engage it")
        if step is None:
            return
        if step == bc.AutoArmSequence.GUIDED:
            command, params = bc.MAV_CMD_DO_SET_MODE, self._mode_params("GUIDED")
        else:
            command, params = bc.MAV_CMD_COMPONENT_ARM_DISARM, [1.0]
        old = self._auto_tickets.pop(step, None)
        if old is not None:
            self._acks.discard(old)
        ticket = self._acks.expect(command, now)
        if self._command_long(command, params):
            self._auto_tickets[step] = ticket
            self.get_logger().info(f"auto_arm: requesting {step}")
        else:
            self._acks.discard(ticket)

    def _discard_auto_tickets(self) -> None:
        for ticket in self._auto_tickets.values():
            self._acks.discard(ticket)
        self._auto_tickets.clear()

    # --- ROS inputs ------------------------------------------------------------------------------
    def _on_cmd_vel(self, msg: TwistStamped) -> None:
        s = self._settings
        reason = check_header(msg.header, now_sec(self), max_age_s=s.cmd_max_age_s, frame_id="base_link")
        lin, ang = msg.twist.linear, msg.twist.angular
        if reason is None and not finite(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z):
            reason = "non-finite velocity"
        if reason is None:
            try:
                target = bc.twist_flu_to_target(lin.x, lin.y, ang.z, s)
            except ValueError as exc:
                reason = str(exc)
        if reason is not None:
            self._rejects.reject("/asv/cmd_vel", reason)
            return
        if target.clamped:
            self.get_logger().info(f"/asv/cmd_vel clamped to vx={target.vx:.2f} vy={target.vy:.2f} "
                                   f"yaw_rate(FRD)={target.yaw_rate:.2f}", throttle_duration_sec=5.0)
        with self._lock:
            self._cmd, self._cmd_rx_s = target, self._mono()

    async def _answered(self, ticket: bc.AckTicket, timeout_s: float) -> bool:
        """Await the ticket's COMMAND_ACK (or the link's loss) for at most timeout_s wall seconds."""
        fut = Future(executor=self.executor)

        def finish(answered: bool) -> None:
            if not fut.done():
                fut.set_result(answered)

        ticket.add_done_callback(lambda _t: finish(True))           # any thread; wakes the executor
        timer = self.create_timer(timeout_s, lambda: finish(False), clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            return await fut
        finally:
            self.destroy_timer(timer)

    async def _command_and_wait(self, label: str, command: int, params: list[float]) -> tuple[bool, str]:
        """Send a COMMAND_LONG and await its COMMAND_ACK (one re-send with confirmation 1)."""
        s = self._settings
        with self._lock:
            connected = self._link.connected(self._mono())
        if not connected:
            return False, f"{label}: no MAVLink link to the vehicle"
        for confirmation in (0, 1):
            ticket = self._acks.expect(command, self._mono())
            if not self._command_long(command, params, confirmation):
                self._acks.discard(ticket)
                return False, f"{label}: sending failed (link down)"
            if await self._answered(ticket, s.ack_timeout_s / 2.0):
                if ticket.result is None:
                    return False, f"{label}: link lost before COMMAND_ACK"
                return ticket.accepted, f"{label}: {bc.result_name(ticket.result)}"
            self._acks.discard(ticket)
        return False, f"{label}: no COMMAND_ACK within {s.ack_timeout_s} s"

    async def _on_arm(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        label = "arm" if request.data else "disarm"
        response.success, response.message = await self._command_and_wait(
            label, bc.MAV_CMD_COMPONENT_ARM_DISARM, [1.0 if request.data else 0.0])
        return response

    async def _on_set_guided(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = await self._command_and_wait(
            "set GUIDED", bc.MAV_CMD_DO_SET_MODE, self._mode_params("GUIDED"))
        return response

    async def _on_hold(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = await self._command_and_wait(
            "set HOLD", bc.MAV_CMD_DO_SET_MODE, self._mode_params("HOLD"))
        return response

    def destroy_node(self) -> None:
        self._stop.set()
        if self._reader.is_alive():
            self._reader.join(timeout=3.0)
        super().destroy_node()


class _MavlinkInput:
    """Lockstep: the MAVLink link as a gated input (asv_common.lockstep.ExternalInput)."""

    def __init__(self, node: MavlinkBridgeNode) -> None:
        self._node = node

    def key(self) -> str | None:
        port = self._node._local_port
        return None if port is None else f"{MAVLINK_KEY}{port}"

    def has(self, count: int) -> bool:
        return self._node._marker_rx_ns >= count

    def deliver(self, count: int) -> None:
        self._node._deliver_mavlink(count)


class _StartupError(RuntimeError):
    pass


def _make_node() -> MavlinkBridgeNode:
    try:
        return MavlinkBridgeNode()
    except ValueError as exc:            # invalid parameters (SettingsBinding names the field)
        raise _StartupError(str(exc)) from exc


def main(args=None) -> None:
    try:
        run_node(_make_node, args, exit_when_done=True)
    except _StartupError as exc:
        rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {exc}")
        sys.exit(EXIT_BAD_CONFIG)


if __name__ == "__main__":
    main()
