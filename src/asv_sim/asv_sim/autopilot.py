"""The boat's autopilot over MAVLink 2, in the style of ArduPilot Rover SITL in a boat frame.

Pure Python + pymavlink (no rclpy, no threads). A TCP server on 127.0.0.1:<mavlink_port> accepts
several clients at once (e.g. the ROS bridge and MAVProxy); each client has its own parser
(robust parsing: malformed bytes become counted BAD_DATA, never an exception), its own encoder
(sequence numbers) and its own message intervals, like ArduPilot's per-channel streams. The sim
loop calls :meth:`Autopilot.poll` with the *sim* time and the vehicle telemetry; poll accepts
clients, reads and handles messages, runs the timeouts, sends due telemetry and returns the
:class:`ControlOutput` for the vessel's inner loops.

Sent: HEARTBEAT (MAV_TYPE_SURFACE_BOAT, MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode = Rover mode
number), SYS_STATUS, GLOBAL_POSITION_INT, LOCAL_POSITION_NED (NED: x = north, y = east),
ATTITUDE (yaw NED = pi/2 - yaw ENU, yawspeed = -r), VFR_HUD (airspeed = speed through the water),
COMMAND_ACK, STATUSTEXT, PARAM_VALUE, AUTOPILOT_VERSION (on request), TIMESYNC. ``time_boot_ms`` is
the sim time in ms since the sim started. In lockstep (sim_node) each frame ends with a TIMESYNC
request (tc1 = 0, ts1 = the frame's sim time in ns) and the bridge answers at the end of its
barrier: :meth:`Autopilot.send` / :meth:`Autopilot.client_sync_ns`.

Handled: HEARTBEAT (MAV_TYPE_GCS refreshes the GCS failsafe), TIMESYNC (a request is answered
with the sim time; the ts1 an answer echoes is kept per client), COMMAND_LONG / COMMAND_INT
(COMPONENT_ARM_DISARM, DO_SET_MODE (param2 = custom mode), SET_MESSAGE_INTERVAL,
REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES; others -> UNSUPPORTED), SET_MODE (ACKed with
command = 11 like ArduPilot), REQUEST_DATA_STREAM, PARAM_REQUEST_LIST / PARAM_REQUEST_READ /
PARAM_SET (GUID_TIMEOUT, FS_TIMEOUT), SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_NED (8) or
MAV_FRAME_BODY_OFFSET_NED (9) with positions and accelerations ignored:

- velocity + yaw rate (type_mask 1511): surge = vx (forward), ENU yaw rate r = -yaw_rate (FRD);
- velocity only (type_mask 3559): the body velocity is turned into a world course at receipt and
  the boat steers towards it (r = heading_gain * course error) at speed |v|.

Setpoints act only when armed in GUIDED; beyond the limits they are clamped (counted). In GUIDED,
no fresh setpoint for GUID_TIMEOUT sim seconds -> zero speed setpoint (stop and hold). Armed in
GUIDED or LOITER with no GCS heartbeat for FS_TIMEOUT sim seconds -> HOLD (failsafe).
Modes: MANUAL (no RC here: motors idle), HOLD (active stop), LOITER (keep station at the point
where it was entered), GUIDED.
"""
from __future__ import annotations

import math
import socket
from collections import Counter
from dataclasses import dataclass, field
from enum import IntEnum

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from asv_common.spec import spec

from asv_common.frames import local_to_global, wrap_pi

BIND_ADDRESS = "127.0.0.1"   # loopback only, by project rule


class Mode(IntEnum):
    """ArduPilot Rover custom_mode numbers."""
    MANUAL = 0
    HOLD = 4
    LOITER = 5
    GUIDED = 15


# streamed messages: id -> settings field with the default rate
STREAMS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: "heartbeat_hz",
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: "sys_status_hz",
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global_position_int_hz",
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "local_position_ned_hz",
    mavlink.MAVLINK_MSG_ID_ATTITUDE: "attitude_hz",
    mavlink.MAVLINK_MSG_ID_VFR_HUD: "vfr_hud_hz",
}
# REQUEST_DATA_STREAM groups -> message ids
DATA_STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (mavlink.MAVLINK_MSG_ID_SYS_STATUS,),
    mavlink.MAV_DATA_STREAM_POSITION: (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                       mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
    mavlink.MAV_DATA_STREAM_EXTRA2: (mavlink.MAVLINK_MSG_ID_VFR_HUD,),
}
DATA_STREAM_GROUPS[mavlink.MAV_DATA_STREAM_ALL] = tuple(
    m for g in list(DATA_STREAM_GROUPS.values()) for m in g)

_IGNORE_POS = 0b111            # x, y, z
_VEL_XY = 0b11000              # vx, vy (must be used)
_IGNORE_ACC = 0b111000000      # afx, afy, afz
_IGNORE_YAW = 1 << 10
_IGNORE_YAW_RATE = 1 << 11
TYPE_MASK_VEL_YAWRATE = 1511
TYPE_MASK_VEL_ONLY = 3559


@dataclass(frozen=True)
class AutopilotSettings:
    mavlink_port: int = field(default=5760, metadata=spec("MAVLink TCP port on 127.0.0.1 (0: any free port)", 0, 65535, read_only=True))
    guid_timeout_s: float = field(default=3.0, metadata=spec("GUIDED: stop when no setpoint for this long (GUID_TIMEOUT) [sim s]", 0.1, 600.0))
    failsafe_timeout_s: float = field(default=5.0, metadata=spec("HOLD when no GCS heartbeat for this long (FS_TIMEOUT) [sim s]", 0.1, 600.0))
    heartbeat_hz: float = field(default=1.0, metadata=spec("default HEARTBEAT rate [1/sim s]", 0.0, 100.0))
    sys_status_hz: float = field(default=1.0, metadata=spec("default SYS_STATUS rate [1/sim s]", 0.0, 100.0))
    global_position_int_hz: float = field(default=10.0, metadata=spec("default GLOBAL_POSITION_INT rate [1/sim s]", 0.0, 100.0))
    local_position_ned_hz: float = field(default=10.0, metadata=spec("default LOCAL_POSITION_NED rate [1/sim s]", 0.0, 100.0))
    attitude_hz: float = field(default=10.0, metadata=spec("default ATTITUDE rate [1/sim s]", 0.0, 100.0))
    vfr_hud_hz: float = field(default=4.0, metadata=spec("default VFR_HUD rate [1/sim s]", 0.0, 100.0))
    system_id: int = field(default=1, metadata=spec("MAVLink system id of the boat", 1, 255, read_only=True))
    component_id: int = field(default=1, metadata=spec("MAVLink component id of the autopilot", 1, 255, read_only=True))
    max_clients: int = field(default=8, metadata=spec("simultaneous MAVLink clients", 1, 64))
    heading_gain_per_s: float = field(default=2.0, metadata=spec("velocity-only setpoints: yaw rate per rad of course error [1/s]", 0.01, 50.0))
    loiter_radius_m: float = field(default=0.3, metadata=spec("LOITER: no correction within this distance [m]", 0.0, 100.0))
    loiter_speed_gain_per_s: float = field(default=0.5, metadata=spec("LOITER: speed per metre of distance [1/s]", 0.0, 10.0))

    def __post_init__(self) -> None:
        def chk(name, ok, msg):
            if not ok:
                raise ValueError(f"{name}: {msg}, got {getattr(self, name)!r}")
        chk("mavlink_port", isinstance(self.mavlink_port, int) and 0 <= self.mavlink_port <= 65535, "must be 0..65535")
        for f in ("guid_timeout_s", "failsafe_timeout_s", "heading_gain_per_s"):
            v = getattr(self, f)
            chk(f, math.isfinite(v) and v > 0.0, "must be finite and > 0")
        for f in ("loiter_radius_m", "loiter_speed_gain_per_s", *STREAMS.values()):
            v = getattr(self, f)
            chk(f, math.isfinite(v) and v >= 0.0, "must be finite and >= 0")
        chk("system_id", 1 <= self.system_id <= 255, "must be 1..255")
        chk("component_id", 1 <= self.component_id <= 255, "must be 1..255")
        chk("max_clients", self.max_clients >= 1, "must be >= 1")


@dataclass(frozen=True)
class AutopilotTelemetry:
    """What the vehicle's sensors report (truth in this sim); map ENU / body FLU."""
    x_m: float
    y_m: float
    yaw_rad: float                 # ENU, from east CCW
    yaw_rate_radps: float          # CCW positive
    vx_mps: float                  # ground velocity east
    vy_mps: float                  # ground velocity north
    water_speed_mps: float = 0.0   # surge through the water
    throttle: float = 0.0          # thrust / max thrust, [-1, 1]


@dataclass(frozen=True)
class ControlOutput:
    """For Vessel.step_velocity_setpoint: powered False = motors idle (unpowered)."""
    powered: bool
    u_ref_mps: float = 0.0
    r_ref_radps: float = 0.0


class _Out:
    """File-like sink for pymavlink's encoder: appends to the client's output buffer."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, b: bytes) -> None:
        self.buf.extend(b)


class _Client:
    def __init__(self, sock: socket.socket, addr, settings: AutopilotSettings, now_s: float) -> None:
        self.sock = sock
        self.addr = addr
        self.out = _Out()
        self.tx = mavlink.MAVLink(self.out, srcSystem=settings.system_id, srcComponent=settings.component_id)
        self.rx = self._parser()
        self.intervals: dict[int, float | None] = {}   # msg id -> interval [s] (None: disabled); absent: default
        self.next_due: dict[int, float] = {m: now_s for m in STREAMS}
        self.sync_ns = -1                               # ts1 of its last TIMESYNC answer

    @staticmethod
    def _parser() -> mavlink.MAVLink:
        p = mavlink.MAVLink(None)
        p.robust_parsing = True
        return p

    def reset_parser(self) -> None:
        self.rx = self._parser()


def _finite(*vals: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals)


class Autopilot:
    PARAMS = ("GUID_TIMEOUT", "FS_TIMEOUT")
    MAX_OUT_BYTES = 1 << 20     # a client that does not read is dropped beyond this backlog

    def __init__(self, settings: AutopilotSettings, *, home_lat_deg: float, home_lon_deg: float,
                 max_speed_mps: float, max_yaw_rate_radps: float, logger=None) -> None:
        self.settings = settings
        self.home = (float(home_lat_deg), float(home_lon_deg))
        self.max_speed_mps = float(max_speed_mps)
        self.max_yaw_rate_radps = float(max_yaw_rate_radps)
        self._log = logger
        self.stats: Counter[str] = Counter()
        self.clients: list[_Client] = []
        self._listener: socket.socket | None = None
        self.port: int | None = None
        self.armed = False
        self.mode = Mode.MANUAL
        self.failsafe = False
        self.guid_timeout_s = settings.guid_timeout_s
        self.failsafe_timeout_s = settings.failsafe_timeout_s
        self._last_gcs_hb: float | None = None
        self._armed_at = 0.0
        self._mode_at = 0.0
        self._setpoint: tuple | None = None      # ("rate", u, r, t) or ("course", speed, heading_enu, t)
        self._guided_timed_out = False
        self._loiter_xy: tuple[float, float] | None = None
        self._now = 0.0
        self._telem: AutopilotTelemetry | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> int:
        """Bind and listen on 127.0.0.1:mavlink_port; returns the bound port."""
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((BIND_ADDRESS, self.settings.mavlink_port))
        s.listen(8)
        s.setblocking(False)
        self._listener = s
        self.port = s.getsockname()[1]
        return self.port

    def close(self) -> None:
        for c in list(self.clients):
            self._drop(c, "autopilot closed")
        if self._listener is not None:
            self._listener.close()
            self._listener = None

    def update_settings(self, settings: AutopilotSettings) -> None:
        """New timeouts and default rates (the port stays as bound)."""
        self.settings = settings
        self.guid_timeout_s = settings.guid_timeout_s
        self.failsafe_timeout_s = settings.failsafe_timeout_s

    # ------------------------------------------------------------------ the loop
    def poll(self, now_s: float, telemetry: AutopilotTelemetry) -> ControlOutput:
        """Accept, read and handle messages, run the timeouts, send due telemetry (all at sim time
        now_s); returns the control output for the vessel."""
        self.read(now_s, telemetry)
        out = self.control(now_s, telemetry)
        self.send(now_s, telemetry)
        return out

    def read(self, now_s: float, telemetry: AutopilotTelemetry | None = None) -> None:
        """Accept clients, read and handle what they sent (at sim time now_s)."""
        self._now = float(now_s)
        if telemetry is not None:
            self._telem = telemetry
        self._accept()
        for c in list(self.clients):
            self._read(c)

    def control(self, now_s: float, telemetry: AutopilotTelemetry) -> ControlOutput:
        """Run the timeouts; the control output for the vessel's inner loops."""
        self._now = float(now_s)
        self._telem = telemetry
        self._run_timeouts()
        return self._control(telemetry)

    def send(self, now_s: float, telemetry: AutopilotTelemetry, *, marker_ns: int | None = None) -> dict[int, int]:
        """Send the telemetry due at now_s to every client. With ``marker_ns`` (lockstep) every client
        then gets TIMESYNC(tc1=0, ts1=marker_ns) as the last message of the frame. Returns
        {client port: marker_ns} for the clients that got one."""
        self._now = float(now_s)
        self._telem = telemetry
        marked = {}
        for c in list(self.clients):
            self._send_streams(c)
            if marker_ns is not None:
                c.tx.send(c.tx.timesync_encode(0, int(marker_ns)))
                marked[c.addr[1]] = int(marker_ns)
        for c in list(self.clients):
            self._flush(c)
        return {port: ns for port, ns in marked.items() if any(c.addr[1] == port for c in self.clients)}

    def client_sync_ns(self, port: int) -> int | None:
        """ts1 of the last TIMESYNC answer from the client on this port (None: no such client): in
        lockstep the frame time up to which the client has flushed its output."""
        for c in self.clients:
            if c.addr[1] == port:
                return c.sync_ns
        return None

    def _info(self, text: str) -> None:
        if self._log is not None:
            self._log.info(text)

    def _accept(self) -> None:
        if self._listener is None:
            return
        while True:
            try:
                sock, addr = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.stats["accept_errors"] += 1
                return
            if len(self.clients) >= self.settings.max_clients:
                sock.close()
                self.stats["clients_refused"] += 1
                continue
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.clients.append(_Client(sock, addr, self.settings, self._now))
            self.stats["clients_connected"] += 1
            self._info(f"MAVLink client connected from {addr[0]}:{addr[1]} ({len(self.clients)} connected)")

    def _drop(self, c: _Client, why: str) -> None:
        if c in self.clients:
            self.clients.remove(c)
            self.stats["clients_dropped"] += 1
            self._info(f"MAVLink client {c.addr[0]}:{c.addr[1]} dropped: {why}")
        try:
            c.sock.close()
        except OSError:
            pass

    def _read(self, c: _Client) -> None:
        for _ in range(16):   # bounded work per poll
            try:
                data = c.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self._drop(c, f"read error: {exc}")
                return
            if not data:
                self._drop(c, "disconnected")
                return
            self.stats["bytes_received"] += len(data)
            try:
                msgs = c.rx.parse_buffer(data) or []
            except Exception:   # robust parsing should not raise; never let a peer kill us
                self.stats["parser_errors"] += 1
                c.reset_parser()
                msgs = []
            for m in msgs:
                try:
                    self._handle(c, m)
                except Exception:
                    self.stats["handler_errors"] += 1
            if c not in self.clients:
                return

    # ------------------------------------------------------------------ inbound
    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.settings.system_id):
            return False
        return target_component is None or target_component in (0, self.settings.component_id)

    def _handle(self, c: _Client, m) -> None:
        t = m.get_type()
        if t == "BAD_DATA":
            self.stats["bad_data"] += 1
            return
        if t.startswith("UNKNOWN_"):
            self.stats["unknown_messages"] += 1
            return
        self.stats[f"rx_{t}"] += 1
        if t == "HEARTBEAT":
            if m.type == mavlink.MAV_TYPE_GCS:
                self._last_gcs_hb = self._now
                if self.failsafe:
                    self.failsafe = False
                    self._statustext("GCS heartbeat regained", mavlink.MAV_SEVERITY_INFO)
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            if not self._for_us(m.target_system, m.target_component):
                return
            params = (m.param1, m.param2, m.param3, m.param4)
            result = self._command(c, m.command, params)
            c.tx.send(c.tx.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))
        elif t == "SET_MODE":
            if not self._for_us(m.target_system):
                return
            result = self._set_mode(m.custom_mode)
            c.tx.send(c.tx.command_ack_encode(mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                              m.get_srcSystem(), m.get_srcComponent()))
        elif t == "TIMESYNC":
            if m.tc1 == 0:          # a request: answered with our clock, as ArduPilot does
                c.tx.send(c.tx.timesync_encode(int(round(self._now * 1e9)), m.ts1))
            else:                   # an answer echoes the ts1 of the request it answers
                c.sync_ns = int(m.ts1)
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            if self._for_us(m.target_system, m.target_component):
                self._position_target(m)
        elif t == "REQUEST_DATA_STREAM":
            if self._for_us(m.target_system, m.target_component):
                ids = DATA_STREAM_GROUPS.get(m.req_stream_id, ())
                for mid in ids:
                    c.intervals[mid] = (1.0 / m.req_message_rate) if (m.start_stop and m.req_message_rate > 0) else None
                    c.next_due[mid] = self._now
        elif t == "PARAM_REQUEST_LIST":
            if self._for_us(m.target_system, m.target_component):
                for i in range(len(self.PARAMS)):
                    self._send_param(c, i)
        elif t == "PARAM_REQUEST_READ":
            if self._for_us(m.target_system, m.target_component):
                name = m.param_id.decode(errors="replace") if isinstance(m.param_id, bytes) else str(m.param_id)
                idx = self.PARAMS.index(name) if name in self.PARAMS else m.param_index
                if 0 <= idx < len(self.PARAMS):
                    self._send_param(c, idx)
        elif t == "PARAM_SET":
            if self._for_us(m.target_system, m.target_component):
                name = m.param_id.decode(errors="replace") if isinstance(m.param_id, bytes) else str(m.param_id)
                if name in self.PARAMS:
                    if _finite(m.param_value) and 0.1 <= m.param_value <= 600.0:
                        if name == "GUID_TIMEOUT":
                            self.guid_timeout_s = float(m.param_value)
                        else:
                            self.failsafe_timeout_s = float(m.param_value)
                    else:
                        self.stats["param_set_rejected"] += 1
                    self._send_param(c, self.PARAMS.index(name))
                else:
                    self.stats["param_set_unknown"] += 1
        else:
            self.stats["ignored_messages"] += 1

    def _command(self, c: _Client, cmd: int, p: tuple) -> int:
        A = mavlink
        if cmd == A.MAV_CMD_COMPONENT_ARM_DISARM:
            if not _finite(p[0]):
                return A.MAV_RESULT_DENIED
            if p[0] == 1.0:
                if not self.armed:
                    self.armed = True
                    self._armed_at = self._now
                    self._statustext("Throttle armed", A.MAV_SEVERITY_INFO)
                return A.MAV_RESULT_ACCEPTED
            if p[0] == 0.0:
                if self.armed:
                    self.armed = False
                    self._statustext("Throttle disarmed", A.MAV_SEVERITY_INFO)
                return A.MAV_RESULT_ACCEPTED
            return A.MAV_RESULT_DENIED
        if cmd == A.MAV_CMD_DO_SET_MODE:
            if not _finite(p[1]):
                return A.MAV_RESULT_DENIED
            return self._set_mode(int(p[1]))
        if cmd == A.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not _finite(p[0], p[1]) or int(p[0]) not in STREAMS:
                return A.MAV_RESULT_DENIED
            mid, us = int(p[0]), p[1]
            if us == -1:
                c.intervals[mid] = None
            elif us == 0:
                c.intervals.pop(mid, None)
            elif us > 0:
                c.intervals[mid] = us * 1e-6
            else:
                return A.MAV_RESULT_DENIED
            c.next_due[mid] = self._now
            return A.MAV_RESULT_ACCEPTED
        if cmd == A.MAV_CMD_REQUEST_MESSAGE:
            if not _finite(p[0]):
                return A.MAV_RESULT_DENIED
            mid = int(p[0])
            if mid in STREAMS:
                self._send_stream_msg(c, mid)
                return A.MAV_RESULT_ACCEPTED
            if mid == A.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                self._send_version(c)
                return A.MAV_RESULT_ACCEPTED
            return A.MAV_RESULT_DENIED
        if cmd == A.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_version(c)
            return A.MAV_RESULT_ACCEPTED
        self.stats["unsupported_commands"] += 1
        return A.MAV_RESULT_UNSUPPORTED

    def _set_mode(self, custom_mode: int) -> int:
        try:
            mode = Mode(int(custom_mode))
        except ValueError:
            self.stats["unknown_modes"] += 1
            return mavlink.MAV_RESULT_DENIED
        if mode != self.mode:
            self.mode = mode
            self._mode_at = self._now
            self._setpoint = None
            self._guided_timed_out = False
            if mode == Mode.LOITER and self._telem is not None:
                self._loiter_xy = (self._telem.x_m, self._telem.y_m)
            self._statustext(f"Mode {mode.name}", mavlink.MAV_SEVERITY_INFO)
        return mavlink.MAV_RESULT_ACCEPTED

    def _position_target(self, m) -> None:
        if m.coordinate_frame not in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED):
            self.stats["setpoint_unsupported_frame"] += 1
            return
        mask = m.type_mask
        if (mask & _IGNORE_POS) != _IGNORE_POS or (mask & _VEL_XY) or (mask & _IGNORE_ACC) != _IGNORE_ACC \
                or not (mask & _IGNORE_YAW):
            self.stats["setpoint_unsupported_mask"] += 1
            return
        rate_mode = not (mask & _IGNORE_YAW_RATE)
        if not _finite(m.vx, m.vy) or (rate_mode and not _finite(m.yaw_rate)):
            self.stats["setpoint_nonfinite"] += 1
            return
        if not (self.armed and self.mode == Mode.GUIDED):
            self.stats["setpoint_ignored_not_guided_armed"] += 1
            return
        vmax, rmax = self.max_speed_mps, self.max_yaw_rate_radps
        if rate_mode:
            u, r = float(m.vx), -float(m.yaw_rate)      # FRD yaw rate (clockwise) -> ENU/FLU (CCW)
            if abs(u) > vmax or abs(r) > rmax:
                self.stats["setpoint_clamped"] += 1
            self._setpoint = ("rate", max(-vmax, min(vmax, u)), max(-rmax, min(rmax, r)), self._now)
        else:
            speed = math.hypot(m.vx, m.vy)
            if speed > vmax:
                self.stats["setpoint_clamped"] += 1
                speed = vmax
            yaw = self._telem.yaw_rad if self._telem is not None else 0.0
            course = wrap_pi(yaw + math.atan2(-m.vy, m.vx)) if speed > 1e-6 else yaw   # FRD vy right -> FLU left
            self._setpoint = ("course", speed, course, self._now)
        self._guided_timed_out = False
        self.stats["setpoints"] += 1

    # ------------------------------------------------------------------ behaviour
    def _run_timeouts(self) -> None:
        if self.armed and self.mode in (Mode.GUIDED, Mode.LOITER):
            ref = max(self._last_gcs_hb if self._last_gcs_hb is not None else -math.inf,
                      self._armed_at, self._mode_at)
            if self._now - ref > self.failsafe_timeout_s:
                self.failsafe = True
                self.stats["failsafe_gcs"] += 1
                self._set_mode(Mode.HOLD)
                self._statustext("Failsafe: GCS heartbeat lost, HOLD", mavlink.MAV_SEVERITY_CRITICAL)
        if self.mode == Mode.GUIDED and self._setpoint is not None and not self._guided_timed_out \
                and self._now - self._setpoint[3] > self.guid_timeout_s:
            self._guided_timed_out = True
            self.stats["guided_timeouts"] += 1

    def _control(self, tm: AutopilotTelemetry) -> ControlOutput:
        if not self.armed or self.mode == Mode.MANUAL:
            return ControlOutput(False)
        if self.mode == Mode.HOLD:
            return ControlOutput(True, 0.0, 0.0)
        if self.mode == Mode.LOITER:
            lx, ly = self._loiter_xy if self._loiter_xy is not None else (tm.x_m, tm.y_m)
            dx, dy = lx - tm.x_m, ly - tm.y_m
            dist = math.hypot(dx, dy)
            if dist <= self.settings.loiter_radius_m:
                return ControlOutput(True, 0.0, 0.0)
            err = wrap_pi(math.atan2(dy, dx) - tm.yaw_rad)
            speed = min(self.max_speed_mps, self.settings.loiter_speed_gain_per_s * dist) * max(0.0, math.cos(err))
            return ControlOutput(True, speed, self._clamp_rate(self.settings.heading_gain_per_s * err))
        # GUIDED
        sp = self._setpoint
        if sp is None or self._guided_timed_out:
            return ControlOutput(True, 0.0, 0.0)
        if sp[0] == "rate":
            return ControlOutput(True, sp[1], sp[2])
        err = wrap_pi(sp[2] - tm.yaw_rad)
        return ControlOutput(True, sp[1], self._clamp_rate(self.settings.heading_gain_per_s * err))

    def _clamp_rate(self, r: float) -> float:
        return max(-self.max_yaw_rate_radps, min(self.max_yaw_rate_radps, r))

    # ------------------------------------------------------------------ outbound
    def _interval(self, c: _Client, mid: int) -> float | None:
        if mid in c.intervals:
            return c.intervals[mid]
        hz = getattr(self.settings, STREAMS[mid])
        return 1.0 / hz if hz > 0.0 else None

    def _send_streams(self, c: _Client) -> None:
        for mid in STREAMS:
            iv = self._interval(c, mid)
            if iv is None:
                continue
            due = c.next_due.get(mid, self._now)
            if self._now + 1e-9 >= due:
                self._send_stream_msg(c, mid)
                nxt = due + iv
                c.next_due[mid] = nxt if nxt > self._now else self._now + iv

    def _base_mode(self) -> int:
        A = mavlink
        bm = A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            bm |= A.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode == Mode.MANUAL:
            bm |= A.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        else:
            bm |= A.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode in (Mode.GUIDED, Mode.LOITER):
            bm |= A.MAV_MODE_FLAG_GUIDED_ENABLED
        return bm

    def _system_status(self) -> int:
        if self.failsafe:
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    def _send_stream_msg(self, c: _Client, mid: int) -> None:
        A, tx, tm = mavlink, c.tx, self._telem
        ms = int(self._now * 1000.0) & 0xFFFFFFFF
        if mid == A.MAVLINK_MSG_ID_HEARTBEAT:
            tx.send(tx.heartbeat_encode(A.MAV_TYPE_SURFACE_BOAT, A.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                        self._base_mode(), int(self.mode), self._system_status()))
        elif mid == A.MAVLINK_MSG_ID_SYS_STATUS:
            sensors = (A.MAV_SYS_STATUS_SENSOR_3D_GYRO | A.MAV_SYS_STATUS_SENSOR_3D_MAG
                       | A.MAV_SYS_STATUS_SENSOR_GPS | A.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
            tx.send(tx.sys_status_encode(sensors, sensors, sensors, 100, 12600, -1, 100, 0, 0, 0, 0, 0, 0))
        elif tm is None:
            return
        elif mid == A.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon = local_to_global(tm.x_m, tm.y_m, *self.home)
            hdg = int(round(math.degrees(math.pi / 2.0 - tm.yaw_rad) * 100.0)) % 36000
            tx.send(tx.global_position_int_encode(ms, int(round(lat * 1e7)), int(round(lon * 1e7)), 0, 0,
                                                  int(round(tm.vy_mps * 100.0)), int(round(tm.vx_mps * 100.0)), 0, hdg))
        elif mid == A.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            tx.send(tx.local_position_ned_encode(ms, tm.y_m, tm.x_m, 0.0, tm.vy_mps, tm.vx_mps, 0.0))
        elif mid == A.MAVLINK_MSG_ID_ATTITUDE:
            tx.send(tx.attitude_encode(ms, 0.0, 0.0, wrap_pi(math.pi / 2.0 - tm.yaw_rad), 0.0, 0.0, -tm.yaw_rate_radps))
        elif mid == A.MAVLINK_MSG_ID_VFR_HUD:
            heading = int(round(math.degrees(math.pi / 2.0 - tm.yaw_rad))) % 360
            throttle = int(round(max(0.0, min(1.0, abs(tm.throttle))) * 100.0))
            tx.send(tx.vfr_hud_encode(abs(tm.water_speed_mps), math.hypot(tm.vx_mps, tm.vy_mps), heading, throttle, 0.0, 0.0))

    def _send_version(self, c: _Client) -> None:
        A = mavlink
        caps = A.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | A.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED \
            | A.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | A.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        c.tx.send(c.tx.autopilot_version_encode(caps, (4 << 24) | (5 << 16), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                0, 0, 0))

    def _send_param(self, c: _Client, idx: int) -> None:
        name = self.PARAMS[idx]
        value = self.guid_timeout_s if name == "GUID_TIMEOUT" else self.failsafe_timeout_s
        c.tx.send(c.tx.param_value_encode(name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32,
                                          len(self.PARAMS), idx))

    def _statustext(self, text: str, severity: int) -> None:
        self._info(f"autopilot: {text}")
        for c in self.clients:
            c.tx.send(c.tx.statustext_encode(severity, text.encode()[:50]))

    def _flush(self, c: _Client) -> None:
        buf = c.out.buf
        while buf:
            try:
                n = c.sock.send(buf)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                self._drop(c, f"write error: {exc}")
                return
            del buf[:n]
            self.stats["bytes_sent"] += n
        if len(buf) > self.MAX_OUT_BYTES:
            self._drop(c, "not reading (output backlog)")
