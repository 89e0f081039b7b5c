"""The boat's autopilot over MAVLink 2, in the style of ArduPilot Rover 4.5 in a boat frame.

Pure Python + pymavlink (no rclpy, no threads). A TCP server on 127.0.0.1:<mavlink_port> accepts
several clients at once (the ROS bridge, MAVProxy, QGroundControl); each is an
:class:`~asv_sim.ap_link.Link` with its own parser, encoder and message intervals, like one of
ArduPilot's channels. The sim loop calls :meth:`Autopilot.poll` with the *sim* time and the vehicle
telemetry: it accepts clients, reads and handles what they sent (within per-client budgets), runs
the timeouts, sends due telemetry and returns the :class:`ControlOutput` for the vessel's inner
loops. Everything it decides is a function of the sim time it is given and the bytes it reads.

Link rules (ArduPilot's):

- MAVLink 2 signing (``mavlink_key_file``): every frame sent is signed; commands, mode changes,
  setpoints, parameter writes, mission uploads, the EKF origin and the GCS failsafe's HEARTBEATs
  count only when signed with the key. Unsigned (or badly signed) read-only requests are still
  answered (parameters, mission download, stream rates of that client, AUTOPILOT_VERSION, HOME,
  TIMESYNC; FTP gets its NAK): telemetry stays readable. ArduPilot drops every unsigned frame
  but RADIO_STATUS on a signed channel; this is more permissive for reading, never for control.
  Refused commands get COMMAND_ACK DENIED, refused parameter writes a PARAM_VALUE of the value
  unchanged, refused uploads MISSION_ACK DENIED; refused setpoints are dropped (counted). A
  signature already seen on any connection (a replayed frame) is not authentic.
- SYSID_ENFORCE = 1: packets from a system id other than SYSID_MYGCS (and the vehicle's own)
  are dropped. SYSID_MYGCS: only its HEARTBEATs refresh the GCS failsafe; arming and mode changes
  do not. GCS failsafe (FS_GCS_ENABLE): once a SYSID_MYGCS HEARTBEAT was seen, none for
  FS_GCS_TIMEOUT starts the failsafe condition; after FS_TIMEOUT more (and not in HOLD) FS_ACTION
  runs ("GCS Failsafe"); a HEARTBEAT clears it ("GCS Failsafe Cleared") and the mode stays. All
  times are sim seconds: the bridge sends its HEARTBEAT on the same clock (sim time via /clock or
  the lockstep barriers), so the failsafe means the same at any rtf.
- Parameters (PARAM_REQUEST_LIST / READ / SET, :mod:`asv_sim.ap_params`): a Rover-like table with
  ArduPilot's names, types and ranges; writes outside them are refused.

Bounded ingest (:class:`~asv_sim.ap_link.IngestLimits`): per client and poll at most
``client_bytes_per_poll`` bytes read and ``client_messages_per_poll`` frames parsed; a parse
buffer of at most ``client_parse_buffer_bytes``; a client that sent no valid frame for ``client_idle_timeout_s``
sim seconds is evicted, and when all ``max_clients`` slots are taken a newcomer evicts the oldest
client that never sent one within ``client_grace_s`` of connecting (idle sockets cannot lock the
bridge out, and a ground station that connects amid them has that long to speak). PARAM_VALUEs of a list request go out ``params_per_poll`` at a time.

Sent: HEARTBEAT (MAV_TYPE_SURFACE_BOAT, MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode = Rover mode),
SYS_STATUS (true sensor flags; GEOFENCE only in the health word: no fence, so none breached, as
ArduPilot reports it), GPS_RAW_INT, GLOBAL_POSITION_INT, LOCAL_POSITION_NED (x north, y east),
ATTITUDE (yaw NED = pi/2 - yaw ENU, yawspeed = -r), VFR_HUD (airspeed = speed through the
water), COMMAND_ACK, STATUSTEXT, PARAM_VALUE, HOME_POSITION, GPS_GLOBAL_ORIGIN, AUTOPILOT_VERSION
(ArduRover 4.5.7), the mission protocol (:mod:`asv_sim.ap_mission`), FTP NAKs, TIMESYNC.
``time_boot_ms`` is the sim time. In lockstep (sim_node) each frame ends with a TIMESYNC request
(tc1 = 0, ts1 = the frame's sim time in ns) that the bridge answers at the end of its barrier:
:meth:`Autopilot.send` / :meth:`Autopilot.client_sync_ns` (signed like every other frame).

Setpoints (SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED or
BODY_OFFSET_NED), decoded as Rover does: only in GUIDED; accelerations must be ignored; a
position target is not supported here (counted); speed = |(vx, vy)| capped at WP_SPEED (or
CRUISE_SPEED when 0) and the hull's top speed; velocity only -> steer to the course of (vx, vy)
(rotated by the heading in body frames); velocity + yaw rate -> that turn rate at the speed,
astern when vx < 0; velocity + yaw -> that heading; yaw or yaw rate alone -> turn on the spot.
GUIDED with no fresh target for GUID_TIMEOUT -> stop (STATUSTEXT). Modes: MANUAL (no RC here:
motors idle), HOLD (active stop), LOITER (keep station where it was entered), GUIDED; AUTO and the
other Rover modes are refused (COMMAND_ACK DENIED and a STATUSTEXT saying so).
"""
from __future__ import annotations

import math
import socket
from collections import Counter
from dataclasses import dataclass, field
from enum import IntEnum

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from asv_common.frames import local_to_global, wrap_pi
from asv_common.mavlink_signing import read_key_file
from asv_common.spec import spec

from . import ap_params as P
from .ap_link import IngestLimits, Link, LinkClosed
from .ap_mission import MissionServer

BIND_ADDRESS = "127.0.0.1"   # loopback only, by project rule
ROVER_VERSION = (4, 5, 7)    # the ArduRover release whose MAVLink behaviour this follows
FIRMWARE_CUSTOM = b"asv-sim\0"   # AUTOPILOT_VERSION.flight_custom_version (ArduPilot: git hash)


class Mode(IntEnum):
    """ArduPilot Rover custom_mode numbers of the modes this autopilot has."""
    MANUAL = 0
    HOLD = 4
    LOITER = 5
    GUIDED = 15


# every Rover mode number (Rover/mode.h), for the refusal of those not simulated here
ROVER_MODES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW", 7: "SIMPLE",
               8: "DOCK", 9: "CIRCLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL", 15: "GUIDED"}
AUTO = 10

# streamed messages: id -> settings field with the default rate
STREAMS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: "heartbeat_hz",
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: "sys_status_hz",
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: "gps_raw_int_hz",
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global_position_int_hz",
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "local_position_ned_hz",
    mavlink.MAVLINK_MSG_ID_ATTITUDE: "attitude_hz",
    mavlink.MAVLINK_MSG_ID_VFR_HUD: "vfr_hud_hz",
}
# REQUEST_DATA_STREAM groups -> message ids (ArduPilot's SRn_ groups)
DATA_STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT),
    mavlink.MAV_DATA_STREAM_POSITION: (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                       mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
    mavlink.MAV_DATA_STREAM_EXTRA2: (mavlink.MAVLINK_MSG_ID_VFR_HUD,),
}
DATA_STREAM_GROUPS[mavlink.MAV_DATA_STREAM_ALL] = tuple(
    m for g in list(DATA_STREAM_GROUPS.values()) for m in g)

# SET_POSITION_TARGET_LOCAL_NED type_mask (bits set = ignored), decoded as Rover/defines.h does
_POS_IGNORE = 0b11                # x, y
_VEL_IGNORE = 0b11000             # vx, vy
_ACC_IGNORE = 0b111000000         # afx, afy, afz
_YAW_IGNORE = 1 << 10
_YAW_RATE_IGNORE = 1 << 11
TYPE_MASK_VEL_YAWRATE = 1511
TYPE_MASK_VEL_ONLY = 3559
SETPOINT_FRAMES = {mavlink.MAV_FRAME_LOCAL_NED: False, mavlink.MAV_FRAME_LOCAL_OFFSET_NED: False,
                   mavlink.MAV_FRAME_BODY_NED: True, mavlink.MAV_FRAME_BODY_OFFSET_NED: True}   # -> body frame

# commands a client may send unsigned when a key is set: they only read or change its own streams
READ_ONLY_COMMANDS = frozenset({mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mavlink.MAV_CMD_GET_HOME_POSITION})

FTP_OP_NAK = 129
FTP_ERR_UNKNOWN_COMMAND = 7
FTP_ERR_FILE_NOT_FOUND = 10
FTP_OPEN_FILE_RO = 4

_SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_GPS
            | mavlink.MAV_SYS_STATUS_AHRS | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY | mavlink.MAV_SYS_STATUS_PREARM_CHECK)


def _r(name: str) -> tuple[float, float]:
    return P.param_range(name)


@dataclass(frozen=True)
class AutopilotSettings:
    mavlink_port: int = field(default=5760, metadata=spec("MAVLink TCP port on 127.0.0.1 (0: any free port)", 0, 65535, read_only=True))
    mavlink_key_file: str = field(default="", metadata=spec(
        "MAVLink 2 signing key file (64 hex characters); empty: no signing", read_only=True))
    system_id: int = field(default=1, metadata=spec("MAVLink system id of the boat (SYSID_THISMAV)", 1, 255, read_only=True))
    component_id: int = field(default=1, metadata=spec("MAVLink component id of the autopilot", 1, 255, read_only=True))
    sysid_mygcs: int = field(default=255, metadata=spec("SYSID_MYGCS: the ground station's system id", *_r("SYSID_MYGCS")))
    sysid_enforce: bool = field(default=False, metadata=spec("SYSID_ENFORCE: accept packets only from SYSID_MYGCS"))
    guid_timeout_s: float = field(default=3.0, metadata=spec("GUID_TIMEOUT: GUIDED stops when no setpoint for this long [sim s]", *_r("GUID_TIMEOUT")))
    fs_gcs_enable: int = field(default=1, metadata=spec("FS_GCS_ENABLE: 0 off, 1 on, 2 on (continue in AUTO)", *_r("FS_GCS_ENABLE")))
    fs_gcs_timeout_s: float = field(default=5.0, metadata=spec("FS_GCS_TIMEOUT: no SYSID_MYGCS heartbeat for this long starts the GCS failsafe [sim s]", *_r("FS_GCS_TIMEOUT")))
    fs_timeout_s: float = field(default=1.5, metadata=spec("FS_TIMEOUT: a failsafe condition must persist this long before FS_ACTION [sim s]", *_r("FS_TIMEOUT")))
    fs_action: int = field(default=2, metadata=spec("FS_ACTION: 0 nothing, 2 Hold (1, 3, 4: Hold here), 5 disarm", *_r("FS_ACTION")))
    cruise_speed_mps: float = field(default=2.0, metadata=spec("CRUISE_SPEED [m/s]", *_r("CRUISE_SPEED")))
    wp_speed_mps: float = field(default=2.0, metadata=spec("WP_SPEED: caps GUIDED speeds (0: CRUISE_SPEED) [m/s]", *_r("WP_SPEED")))
    heartbeat_hz: float = field(default=1.0, metadata=spec("default HEARTBEAT rate [1/sim s]", 0.0, 100.0))
    sys_status_hz: float = field(default=1.0, metadata=spec("default SYS_STATUS rate [1/sim s]", 0.0, 100.0))
    gps_raw_int_hz: float = field(default=1.0, metadata=spec("default GPS_RAW_INT rate [1/sim s]", 0.0, 100.0))
    global_position_int_hz: float = field(default=10.0, metadata=spec("default GLOBAL_POSITION_INT rate [1/sim s]", 0.0, 100.0))
    local_position_ned_hz: float = field(default=10.0, metadata=spec("default LOCAL_POSITION_NED rate [1/sim s]", 0.0, 100.0))
    attitude_hz: float = field(default=10.0, metadata=spec("default ATTITUDE rate [1/sim s]", 0.0, 100.0))
    vfr_hud_hz: float = field(default=4.0, metadata=spec("default VFR_HUD rate [1/sim s]", 0.0, 100.0))
    max_clients: int = field(default=8, metadata=spec("simultaneous MAVLink clients", 1, 64))
    client_bytes_per_poll: int = field(default=4096, metadata=spec("most bytes read from one client per poll", 280, 1 << 20))
    client_messages_per_poll: int = field(default=64, metadata=spec("most frames parsed from one client per poll", 1, 10000))
    client_parse_buffer_bytes: int = field(default=8192, metadata=spec("most bytes held in one client's parser", 560, 1 << 22))
    client_idle_timeout_s: float = field(default=30.0, metadata=spec(
        "evict a client that sent no valid frame for this long [sim s]", 1.0, 3600.0))
    client_grace_s: float = field(default=2.0, metadata=spec(
        "a full server evicts a client that sent no valid frame this long after connecting [sim s]", 0.0, 60.0))
    params_per_poll: int = field(default=8, metadata=spec("PARAM_VALUEs of a list request sent per poll and client", 1, 1000))
    heading_gain_per_s: float = field(default=2.0, metadata=spec("heading targets: yaw rate per rad of heading error [1/s]", 0.01, 50.0))
    loiter_radius_m: float = field(default=0.3, metadata=spec("LOIT_RADIUS: LOITER makes no correction within this distance [m]", *_r("LOIT_RADIUS")))
    loiter_speed_gain_per_s: float = field(default=0.5, metadata=spec("LOIT_SPEED_GAIN: LOITER speed per metre of distance [1/s]", *_r("LOIT_SPEED_GAIN")))

    def __post_init__(self) -> None:
        def chk(name, ok, msg):
            if not ok:
                raise ValueError(f"{name}: {msg}, got {getattr(self, name)!r}")
        chk("mavlink_port", isinstance(self.mavlink_port, int) and 0 <= self.mavlink_port <= 65535, "must be 0..65535")
        chk("heading_gain_per_s", math.isfinite(self.heading_gain_per_s) and self.heading_gain_per_s > 0.0, "must be finite and > 0")
        for f in STREAMS.values():
            v = getattr(self, f)
            chk(f, math.isfinite(v) and v >= 0.0, "must be finite and >= 0")
        chk("system_id", 1 <= self.system_id <= 255, "must be 1..255")
        chk("component_id", 1 <= self.component_id <= 255, "must be 1..255")
        chk("max_clients", self.max_clients >= 1, "must be >= 1")
        chk("client_bytes_per_poll", self.client_bytes_per_poll >= 280, "must hold a whole frame (>= 280)")
        chk("client_messages_per_poll", self.client_messages_per_poll >= 1, "must be >= 1")
        chk("client_parse_buffer_bytes", self.client_parse_buffer_bytes >= 2 * 280, "must be >= 560")
        chk("client_idle_timeout_s", math.isfinite(self.client_idle_timeout_s) and self.client_idle_timeout_s > 0.0, "must be > 0")
        chk("client_grace_s", math.isfinite(self.client_grace_s) and self.client_grace_s >= 0.0, "must be finite and >= 0")
        chk("params_per_poll", self.params_per_poll >= 1, "must be >= 1")
        P.ParamStore(self.param_values())          # every parameter-backed field within ArduPilot's range

    def param_values(self) -> dict[str, float]:
        """The parameter table's values that these settings seed."""
        return {"SYSID_THISMAV": self.system_id, "SYSID_MYGCS": self.sysid_mygcs,
                "SYSID_ENFORCE": int(self.sysid_enforce), "GUID_TIMEOUT": self.guid_timeout_s,
                "FS_GCS_ENABLE": self.fs_gcs_enable, "FS_GCS_TIMEOUT": self.fs_gcs_timeout_s,
                "FS_TIMEOUT": self.fs_timeout_s, "FS_ACTION": self.fs_action,
                "CRUISE_SPEED": self.cruise_speed_mps, "WP_SPEED": self.wp_speed_mps,
                "LOIT_RADIUS": self.loiter_radius_m, "LOIT_SPEED_GAIN": self.loiter_speed_gain_per_s}

    def ingest_limits(self) -> IngestLimits:
        return IngestLimits(self.client_bytes_per_poll, self.client_messages_per_poll, self.client_parse_buffer_bytes)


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


@dataclass(frozen=True)
class GuidedTarget:
    """What GUIDED follows: a turn rate (ENU, CCW) or a heading (ENU) at a surge speed."""
    speed_mps: float
    t_s: float
    r_radps: float | None = None
    heading_rad: float | None = None


@dataclass(frozen=True)
class Home:
    x_m: float                      # map ENU
    y_m: float
    lat_deg: float
    lon_deg: float


def _finite(*vals: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals)


def _text(field_value) -> str:
    return field_value.decode(errors="replace") if isinstance(field_value, bytes) else str(field_value)


class Autopilot:
    MAX_OUT_BYTES = 1 << 20     # a client that does not read is dropped beyond this backlog
    MAX_SIGNATURES = 100_000    # replay memory bound (a minute of 1600 authentic frames/s)

    def __init__(self, settings: AutopilotSettings, *, home_lat_deg: float, home_lon_deg: float,
                 max_speed_mps: float, max_yaw_rate_radps: float, logger=None) -> None:
        self.settings = settings
        self.origin = (float(home_lat_deg), float(home_lon_deg))     # the EKF origin = the map origin
        self.max_speed_mps = float(max_speed_mps)
        self.max_yaw_rate_radps = float(max_yaw_rate_radps)
        self._log = logger
        self._key = read_key_file(settings.mavlink_key_file) if settings.mavlink_key_file else None
        self._signatures: dict[tuple, int] = {}  # recent authentic (stream, timestamp) -> timestamp, any link
        self._newest_signature = 0
        self.params = P.ParamStore(settings.param_values())
        self.stats: Counter[str] = Counter()
        self.clients: list[Link] = []
        self.missions = MissionServer(self._send_to, self._statustext)
        self._listener: socket.socket | None = None
        self.port: int | None = None
        self.armed = False
        self.mode = Mode.MANUAL
        self.home: Home | None = None
        self._last_gcs_hb: float | None = None   # sim time of the last SYSID_MYGCS heartbeat
        self._fs_on = False                      # the GCS failsafe condition holds
        self._fs_since = 0.0
        self.failsafe = False                    # the failsafe triggered (system_status CRITICAL)
        self._target: GuidedTarget | None = None
        self._guided_timed_out = False
        self._loiter_xy: tuple[float, float] | None = None
        self._now = 0.0
        self._telem: AutopilotTelemetry | None = None

    @property
    def signing(self) -> bool:
        return self._key is not None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> int:
        """Bind and listen on 127.0.0.1:mavlink_port; returns the bound port."""
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((BIND_ADDRESS, self.settings.mavlink_port))
        s.listen(16)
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
        """New parameter values and default rates from the simulator's settings (the port, ids
        and key stay as started)."""
        old, self.settings = self.settings.param_values(), settings
        for name, value in settings.param_values().items():
            if value != old[name] and name != "SYSID_THISMAV":
                self.params.seed(name, value)

    # ------------------------------------------------------------------ the loop
    def poll(self, now_s: float, telemetry: AutopilotTelemetry) -> ControlOutput:
        """Accept, read and handle messages, run the timeouts, send due telemetry (all at sim time
        now_s); returns the control output for the vessel."""
        self.read(now_s, telemetry)
        out = self.control(now_s, telemetry)
        self.send(now_s, telemetry)
        return out

    def read(self, now_s: float, telemetry: AutopilotTelemetry | None = None) -> None:
        """Accept clients, read and handle what they sent (at sim time now_s), evict idle ones."""
        self._now = float(now_s)
        if telemetry is not None:
            self._observe(telemetry)
        self._accept()
        limits = self.settings.ingest_limits()
        for c in list(self.clients):
            self._read(c, limits)
        self._evict_idle()

    def control(self, now_s: float, telemetry: AutopilotTelemetry) -> ControlOutput:
        """Run the timeouts; the control output for the vessel's inner loops."""
        self._now = float(now_s)
        self._observe(telemetry)
        self._run_failsafe()
        self._run_guided_timeout()
        return self._control(telemetry)

    def send(self, now_s: float, telemetry: AutopilotTelemetry, *, marker_ns: int | None = None) -> dict[int, int]:
        """Send what is due at now_s to every client. With ``marker_ns`` (lockstep) every client
        then gets TIMESYNC(tc1=0, ts1=marker_ns) as the last message of the frame. Returns
        {client port: marker_ns} for the clients that got one."""
        self._now = float(now_s)
        self._observe(telemetry)
        marked = {}
        for c in list(self.clients):
            self._send_streams(c)
            self._send_queued_params(c)
            self.missions.step(c, self._now)
            if marker_ns is not None:
                c.send(c.tx.timesync_encode(0, int(marker_ns)))
                marked[c.port] = int(marker_ns)
        for c in list(self.clients):
            self._flush(c)
        return {port: ns for port, ns in marked.items() if any(c.port == port for c in self.clients)}

    def client_sync_ns(self, port: int) -> int | None:
        """ts1 of the last TIMESYNC answer from the client on this port (None: no such client): in
        lockstep the frame time up to which the client has flushed its output."""
        for c in self.clients:
            if c.port == port:
                return c.sync_ns
        return None

    def _observe(self, tm: AutopilotTelemetry) -> None:
        self._telem = tm
        if self.home is None:                    # home at the first fix, like ArduPilot
            self._set_home(tm)

    def _info(self, text: str) -> None:
        if self._log is not None:
            self._log.info(text)

    # ------------------------------------------------------------------ clients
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
            if len(self.clients) >= self.settings.max_clients and not self._make_room():
                sock.close()
                self.stats["clients_refused"] += 1
                continue
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s = self.settings
            self.clients.append(Link(sock, addr, system_id=s.system_id, component_id=s.component_id,
                                     key=self._key, now_s=self._now, stream_ids=STREAMS))
            self.stats["clients_connected"] += 1
            self._info(f"MAVLink client connected from {addr[0]}:{addr[1]} ({len(self.clients)} connected)")

    def _make_room(self) -> bool:
        """Evict the oldest client that never sent a valid frame in the ``client_grace_s`` since it
        connected (a newcomer gets that long to speak); False if there is none."""
        grace = self.settings.client_grace_s
        quiet = [c for c in self.clients if c.last_valid_s is None and self._now - c.connected_s >= grace]
        if not quiet:
            return False
        self.stats["clients_evicted"] += 1
        self._drop(min(quiet, key=lambda c: c.connected_s), "evicted for a newcomer (never sent a valid frame)")
        return True

    def _evict_idle(self) -> None:
        limit = self.settings.client_idle_timeout_s
        for c in list(self.clients):
            if c.idle_s(self._now) > limit:
                self.stats["clients_evicted"] += 1
                self._drop(c, f"idle for {limit:g} sim s")

    def _drop(self, c: Link, why: str) -> None:
        if c in self.clients:
            self.clients.remove(c)
            self.stats["clients_dropped"] += 1
            self._info(f"MAVLink client {c.addr[0]}:{c.addr[1]} dropped: {why}")
        c.close()

    def _read(self, c: Link, limits: IngestLimits) -> None:
        try:
            msgs = c.receive(limits, self.stats)
        except LinkClosed as exc:
            self._drop(c, str(exc))
            return
        for m in msgs:
            try:
                self._handle(c, m)
            except Exception:  # noqa: BLE001 - a peer's frame never takes the sim loop down
                self.stats["handler_errors"] += 1
            if c not in self.clients:
                return

    # ------------------------------------------------------------------ inbound
    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.settings.system_id):
            return False
        return target_component is None or target_component in (0, self.settings.component_id)

    def _accepted_sysid(self, m) -> bool:
        """SYSID_ENFORCE: only SYSID_MYGCS (and our own id) get through (RADIO_STATUS always)."""
        if not self.params["SYSID_ENFORCE"]:
            return True
        return (m.get_srcSystem() in (int(self.params["SYSID_MYGCS"]), self.settings.system_id)
                or m.get_type() in ("RADIO", "RADIO_STATUS"))

    def _handle(self, c: Link, m) -> None:
        t = m.get_type()
        if t == "BAD_DATA":
            self.stats["bad_data"] += 1
            return
        if t.startswith("UNKNOWN_"):
            self.stats["unknown_messages"] += 1
            return
        if not self._accepted_sysid(m):
            self.stats["rejected_sysid"] += 1
            return
        c.last_valid_s = self._now
        authentic = c.authenticated(m)
        if authentic and self._key is not None and self._replayed(m):
            authentic = False
            self.stats["replayed_signatures"] += 1
        elif not authentic and m._header.incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED:
            self.stats["bad_signatures"] += 1
        self.stats[f"rx_{t}"] += 1
        handler = self._HANDLERS.get(t)
        if handler is None:
            self.stats["ignored_messages"] += 1
            return
        handler(self, c, m, authentic)

    REPLAY_WINDOW = 6_000_000        # 60 s in signing units (10 us): older frames fail pymavlink's own check

    def _replayed(self, m) -> bool:
        """Was this signed frame's (stream, timestamp) already authentic on some link? Each link's
        parser refuses old timestamps of its own streams; this catches a frame copied to another
        connection. Signatures older than the replay window are forgotten."""
        sig = bytes(m._msgbuf[-13:])              # link id, 48-bit timestamp, 6-byte signature
        ts = int.from_bytes(sig[1:7], "little")
        key = (sig[0], m.get_srcSystem(), m.get_srcComponent(), ts)
        if key in self._signatures:
            return True
        self._signatures[key] = ts
        self._newest_signature = max(self._newest_signature, ts)
        horizon = self._newest_signature - self.REPLAY_WINDOW
        while self._signatures:
            first = next(iter(self._signatures))
            if self._signatures[first] >= horizon and len(self._signatures) <= self.MAX_SIGNATURES:
                break
            del self._signatures[first]
        return False

    def _refused(self, what: str) -> None:
        self.stats["rejected_unsigned"] += 1
        self.stats[f"rejected_unsigned_{what}"] += 1

    def _on_heartbeat(self, c: Link, m, authentic: bool) -> None:
        if m.get_srcSystem() != int(self.params["SYSID_MYGCS"]):
            return
        if not authentic:
            self._refused("HEARTBEAT")
            return
        self._last_gcs_hb = self._now

    def _on_command(self, c: Link, m, authentic: bool) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        if authentic or m.command in READ_ONLY_COMMANDS:
            result = self._command(c, m.command, (m.param1, m.param2, m.param3, m.param4))
        else:
            self._refused("COMMAND")
            result = mavlink.MAV_RESULT_DENIED
        c.send(c.tx.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def _on_set_mode(self, c: Link, m, authentic: bool) -> None:
        if not self._for_us(m.target_system):
            return
        if authentic:
            result = self._set_mode(m.custom_mode)
        else:
            self._refused("SET_MODE")
            result = mavlink.MAV_RESULT_DENIED
        c.send(c.tx.command_ack_encode(mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                       m.get_srcSystem(), m.get_srcComponent()))

    def _on_timesync(self, c: Link, m, authentic: bool) -> None:
        if m.tc1 == 0:          # a request: answered with our clock, as ArduPilot does
            c.send(c.tx.timesync_encode(int(round(self._now * 1e9)), m.ts1))
        else:                   # an answer echoes the ts1 of the request it answers (this client's only)
            c.sync_ns = int(m.ts1)

    def _on_position_target(self, c: Link, m, authentic: bool) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        if not authentic:
            self._refused("SETPOINT")
            return
        self._position_target(m)

    def _on_request_data_stream(self, c: Link, m, authentic: bool) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        for mid in DATA_STREAM_GROUPS.get(m.req_stream_id, ()):
            c.intervals[mid] = (1.0 / m.req_message_rate) if (m.start_stop and m.req_message_rate > 0) else None
            c.next_due[mid] = self._now

    def _on_param_request_list(self, c: Link, m, authentic: bool) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        major, minor, patch = ROVER_VERSION
        for text in (f"ArduRover V{major}.{minor}.{patch} (simulated: asv_sim)", "Frame: BOAT"):
            c.send(c.tx.statustext_encode(mavlink.MAV_SEVERITY_INFO, text.encode()))
        c.param_queue.clear()
        c.param_queue.extend(range(len(self.params)))

    def _on_param_request_read(self, c: Link, m, authentic: bool) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        idx = self.params.index(_text(m.param_id)) if m.param_index < 0 else m.param_index
        if idx is not None and 0 <= idx < len(self.params):
            self._send_param(c, idx)

    def _on_param_set(self, c: Link, m, authentic: bool) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        name = _text(m.param_id)
        idx = self.params.index(name)
        if idx is None:
            self.stats["param_set_unknown"] += 1
            return
        if not authentic:
            self._refused("PARAM_SET")
        else:
            w = self.params.write(name, float(m.param_value))
            if not w.accepted:
                self.stats["param_set_rejected"] += 1
                c.send(c.tx.statustext_encode(mavlink.MAV_SEVERITY_WARNING,
                                              f"Param write denied ({name}: {w.reason})".encode()[:50]))
        self._send_param(c, idx)

    def _on_mission_list(self, c: Link, m, authentic: bool) -> None:
        if self._for_us(m.target_system, m.target_component):
            self.missions.on_request_list(c, m)

    def _on_mission_request(self, c: Link, m, authentic: bool) -> None:
        if self._for_us(m.target_system, m.target_component):
            self.missions.on_request_item(c, m)

    def _on_mission_upload(self, c: Link, m, authentic: bool) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        t = m.get_type()
        if not authentic:
            self._refused("MISSION")
            if t != "MISSION_ITEM_INT" and t != "MISSION_ITEM":
                c.send(c.tx.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(),
                                               mavlink.MAV_MISSION_DENIED, m.mission_type))
        elif t == "MISSION_COUNT":
            self.missions.on_count(c, m, self._now)
        elif t == "MISSION_CLEAR_ALL":
            self.missions.on_clear_all(c, m)
        else:
            self.missions.on_item(c, m, self._now)

    def _on_gps_origin(self, c: Link, m, authentic: bool) -> None:
        if not self._for_us(m.target_system):
            return
        if not authentic:
            self._refused("SET_GPS_GLOBAL_ORIGIN")
            return
        lat, lon = (int(round(v * 1e7)) for v in self.origin)
        if abs(m.latitude - lat) > 1 or abs(m.longitude - lon) > 1:
            self.stats["origin_refused"] += 1
            self._statustext("EKF origin already set from GPS: unchanged", mavlink.MAV_SEVERITY_WARNING)
        self._send_origin(c)

    def _on_ftp(self, c: Link, m, authentic: bool) -> None:
        """MAVLink FTP is not offered: every request gets its NAK at once (ground stations then
        fall back to the parameter and mission protocols without waiting for a timeout)."""
        p = bytes(m.payload) + bytes(12)
        seq, session, opcode = p[0] | (p[1] << 8), p[2], p[3]
        if opcode in (FTP_OP_NAK, FTP_OP_NAK - 1):        # a reply (ACK/NAK) is never answered
            return
        err = FTP_ERR_FILE_NOT_FOUND if opcode == FTP_OPEN_FILE_RO else FTP_ERR_UNKNOWN_COMMAND
        reply = bytes([(seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF, session, FTP_OP_NAK, 1, opcode, 0, 0,
                       0, 0, 0, 0, err])
        self.stats["ftp_naks"] += 1
        c.send(c.tx.file_transfer_protocol_encode(0, m.get_srcSystem(), m.get_srcComponent(),
                                                  list(reply) + [0] * (251 - len(reply))))

    _HANDLERS = {
        "HEARTBEAT": _on_heartbeat,
        "COMMAND_LONG": _on_command,
        "COMMAND_INT": _on_command,
        "SET_MODE": _on_set_mode,
        "TIMESYNC": _on_timesync,
        "SET_POSITION_TARGET_LOCAL_NED": _on_position_target,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "MISSION_REQUEST_LIST": _on_mission_list,
        "MISSION_REQUEST_INT": _on_mission_request,
        "MISSION_REQUEST": _on_mission_request,
        "MISSION_COUNT": _on_mission_upload,
        "MISSION_ITEM_INT": _on_mission_upload,
        "MISSION_ITEM": _on_mission_upload,
        "MISSION_CLEAR_ALL": _on_mission_upload,
        "SET_GPS_GLOBAL_ORIGIN": _on_gps_origin,
        "FILE_TRANSFER_PROTOCOL": _on_ftp,
    }

    # ------------------------------------------------------------------ commands
    def _command(self, c: Link, cmd: int, p: tuple) -> int:
        A = mavlink
        if cmd == A.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(p[0])
        if cmd == A.MAV_CMD_DO_SET_MODE:
            return self._set_mode(p[1]) if _finite(p[1]) else A.MAV_RESULT_DENIED
        if cmd == A.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(c, p[0], p[1])
        if cmd == A.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(c, p[0])
        if cmd == A.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_version(c)
            return A.MAV_RESULT_ACCEPTED
        if cmd == A.MAV_CMD_GET_HOME_POSITION:
            return self._send_home(c)
        if cmd == A.MAV_CMD_MISSION_START:
            return self._set_mode(AUTO)
        self.stats["unsupported_commands"] += 1
        return A.MAV_RESULT_UNSUPPORTED

    def _arm_disarm(self, p1: float) -> int:
        A = mavlink
        if p1 == 1.0:
            if not self.armed:
                self.armed = True
                if self._telem is not None:
                    self._set_home(self._telem)          # Rover sets home where it arms
                self._statustext("Throttle armed", A.MAV_SEVERITY_INFO)
            return A.MAV_RESULT_ACCEPTED
        if p1 == 0.0:
            self._disarm("Throttle disarmed")
            return A.MAV_RESULT_ACCEPTED
        return A.MAV_RESULT_DENIED

    def _disarm(self, text: str) -> None:
        if self.armed:
            self.armed = False
            self._statustext(text, mavlink.MAV_SEVERITY_INFO)

    def _set_interval(self, c: Link, msg_id: float, interval_us: float) -> int:
        if not _finite(msg_id, interval_us) or int(msg_id) not in STREAMS:
            return mavlink.MAV_RESULT_DENIED
        mid = int(msg_id)
        if interval_us == -1:
            c.intervals[mid] = None
        elif interval_us == 0:
            c.intervals.pop(mid, None)
        elif interval_us > 0:
            c.intervals[mid] = interval_us * 1e-6
        else:
            return mavlink.MAV_RESULT_DENIED
        c.next_due[mid] = self._now
        return mavlink.MAV_RESULT_ACCEPTED

    def _request_message(self, c: Link, msg_id: float) -> int:
        A = mavlink
        if not _finite(msg_id):
            return A.MAV_RESULT_DENIED
        mid = int(msg_id)
        if mid in STREAMS:
            self._send_stream_msg(c, mid)
        elif mid == A.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._send_version(c)
        elif mid == A.MAVLINK_MSG_ID_HOME_POSITION:
            return self._send_home(c)
        elif mid == A.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            self._send_origin(c)
        else:
            return A.MAV_RESULT_DENIED
        return A.MAV_RESULT_ACCEPTED

    def _set_mode(self, custom_mode: float) -> int:
        number = int(custom_mode)
        try:
            mode = Mode(number)
        except ValueError:
            self.stats["unknown_modes"] += 1
            if number == AUTO:
                self._statustext("AUTO not available: missions are stored, not flown", mavlink.MAV_SEVERITY_WARNING)
            elif number in ROVER_MODES:
                self._statustext(f"Mode {ROVER_MODES[number]} not available here", mavlink.MAV_SEVERITY_WARNING)
            return mavlink.MAV_RESULT_DENIED
        self._enter(mode)
        return mavlink.MAV_RESULT_ACCEPTED

    def _enter(self, mode: Mode) -> None:
        if mode == self.mode:
            return
        self.mode = mode
        self._target = None
        self._guided_timed_out = False
        if mode == Mode.LOITER and self._telem is not None:
            self._loiter_xy = (self._telem.x_m, self._telem.y_m)
        self._statustext(f"Mode {mode.name}", mavlink.MAV_SEVERITY_INFO)

    # ------------------------------------------------------------------ setpoints
    def _position_target(self, m) -> None:
        body = SETPOINT_FRAMES.get(m.coordinate_frame)
        if body is None:
            self.stats["setpoint_unsupported_frame"] += 1
            return
        if self.mode != Mode.GUIDED:
            self.stats["setpoint_ignored_not_guided"] += 1
            return
        mask = m.type_mask
        if not mask & _ACC_IGNORE:
            self.stats["setpoint_acceleration_not_ignored"] += 1
            self._statustext("Ignoring SET_POSITION_TARGET_LOCAL_NED; set ACC_IGNORE in mask",
                             mavlink.MAV_SEVERITY_INFO)
            return
        use_vel, use_yaw, use_rate = not mask & _VEL_IGNORE, not mask & _YAW_IGNORE, not mask & _YAW_RATE_IGNORE
        if not mask & _POS_IGNORE or not (use_vel or use_yaw or use_rate):
            self.stats["setpoint_unsupported_mask"] += 1       # position targets: not simulated
            return
        if not _finite(*((m.vx, m.vy) if use_vel else ()), *((m.yaw,) if use_yaw else ()),
                       *((m.yaw_rate,) if use_rate else ())):
            self.stats["setpoint_nonfinite"] += 1
            return
        target = self._decode_target(m, body, use_vel, use_yaw, use_rate)
        self._target = target
        self._guided_timed_out = False
        self.stats["setpoints"] += 1

    def speed_limit_mps(self) -> float:
        """GUIDED's speed cap: Rover's default speed (WP_SPEED, or CRUISE_SPEED when 0), and the hull's."""
        wp = self.params["WP_SPEED"]
        return min(self.max_speed_mps, wp if wp > 0.0 else self.params["CRUISE_SPEED"])

    def _decode_target(self, m, body: bool, use_vel: bool, use_yaw: bool, use_rate: bool) -> GuidedTarget:
        """Rover's handle_set_position_target_local_ned, in this sim's ENU/FLU terms."""
        yaw_ned = math.pi / 2.0 - (self._telem.yaw_rad if self._telem is not None else 0.0)
        speed, heading_ned, clamped = 0.0, None, False
        if use_vel:
            raw = math.hypot(m.vx, m.vy)
            speed = min(raw, self.speed_limit_mps())
            clamped = speed < raw - 1e-9
            heading_ned = math.atan2(m.vy, m.vx) + (yaw_ned if body else 0.0)
        if use_yaw:
            heading_ned = m.yaw + (yaw_ned if body else 0.0)
        if use_vel and (use_yaw or use_rate) and m.vx < 0.0:
            speed = -speed                                    # current Rover: astern when vx < 0
        r = -float(m.yaw_rate) if use_rate else 0.0          # FRD (clockwise) -> ENU (CCW)
        if clamped or abs(r) > self.max_yaw_rate_radps:
            self.stats["setpoint_clamped"] += 1
        if use_rate:
            return GuidedTarget(speed, self._now, r_radps=self._clamp_rate(r))
        return GuidedTarget(speed, self._now, heading_rad=wrap_pi(math.pi / 2.0 - heading_ned))

    # ------------------------------------------------------------------ behaviour
    def _run_failsafe(self) -> None:
        """Rover's gcs_failsafe_check + failsafe_trigger for the GCS event, in sim time."""
        p = self.params
        on = (p["FS_GCS_ENABLE"] != P.FS_GCS_DISABLED and self._last_gcs_hb is not None
              and self._now - self._last_gcs_hb >= p["FS_GCS_TIMEOUT"])
        if on and not self._fs_on:
            self._fs_since = self._now
        self._fs_on = on
        if self.failsafe and not on:
            self.failsafe = False
            self._statustext("GCS Failsafe Cleared", mavlink.MAV_SEVERITY_INFO)
        if not self.failsafe and on and self._now - self._fs_since > p["FS_TIMEOUT"] and self.mode != Mode.HOLD:
            self.failsafe = True
            self.stats["failsafe_gcs"] += 1
            self._statustext("GCS Failsafe", mavlink.MAV_SEVERITY_WARNING)
            self._failsafe_action(int(p["FS_ACTION"]))

    def _failsafe_action(self, action: int) -> None:
        if action == P.FS_ACTION_NOTHING:
            return
        if action == P.FS_ACTION_TERMINATE:
            self._disarm("Failsafe: disarmed")
            return
        if action != P.FS_ACTION_HOLD:
            self._statustext("Failsafe: no RTL here, Hold", mavlink.MAV_SEVERITY_WARNING)
        self._enter(Mode.HOLD)

    def _run_guided_timeout(self) -> None:
        t = self._target
        if self.mode == Mode.GUIDED and t is not None and not self._guided_timed_out \
                and self._now - t.t_s > self.params["GUID_TIMEOUT"]:
            self._guided_timed_out = True
            self.stats["guided_timeouts"] += 1
            self._statustext(f"Guided: no target for {self.params['GUID_TIMEOUT']:g} s, stopping",
                             mavlink.MAV_SEVERITY_WARNING)

    def _control(self, tm: AutopilotTelemetry) -> ControlOutput:
        if not self.armed or self.mode == Mode.MANUAL:
            return ControlOutput(False)
        if self.mode == Mode.HOLD:
            return ControlOutput(True, 0.0, 0.0)
        if self.mode == Mode.LOITER:
            return self._loiter(tm)
        t = self._target                                   # GUIDED
        if t is None or self._guided_timed_out:
            return ControlOutput(True, 0.0, 0.0)
        if t.r_radps is not None:
            return ControlOutput(True, t.speed_mps, t.r_radps)
        err = wrap_pi(t.heading_rad - tm.yaw_rad)
        return ControlOutput(True, t.speed_mps, self._clamp_rate(self.settings.heading_gain_per_s * err))

    def _loiter(self, tm: AutopilotTelemetry) -> ControlOutput:
        lx, ly = self._loiter_xy if self._loiter_xy is not None else (tm.x_m, tm.y_m)
        dx, dy = lx - tm.x_m, ly - tm.y_m
        dist = math.hypot(dx, dy)
        if dist <= self.params["LOIT_RADIUS"]:
            return ControlOutput(True, 0.0, 0.0)
        err = wrap_pi(math.atan2(dy, dx) - tm.yaw_rad)
        speed = min(self.max_speed_mps, self.params["LOIT_SPEED_GAIN"] * dist) * max(0.0, math.cos(err))
        return ControlOutput(True, speed, self._clamp_rate(self.settings.heading_gain_per_s * err))

    def _clamp_rate(self, r: float) -> float:
        return max(-self.max_yaw_rate_radps, min(self.max_yaw_rate_radps, r))

    def _set_home(self, tm: AutopilotTelemetry) -> None:
        lat, lon = local_to_global(tm.x_m, tm.y_m, *self.origin)
        self.home = Home(float(tm.x_m), float(tm.y_m), float(lat), float(lon))
        for c in self.clients:
            self._send_home(c)

    # ------------------------------------------------------------------ outbound
    def _send_to(self, c: Link, msg) -> None:
        c.send(msg)

    def _interval(self, c: Link, mid: int) -> float | None:
        if mid in c.intervals:
            return c.intervals[mid]
        hz = getattr(self.settings, STREAMS[mid])
        return 1.0 / hz if hz > 0.0 else None

    def _send_streams(self, c: Link) -> None:
        for mid in STREAMS:
            iv = self._interval(c, mid)
            if iv is None:
                continue
            due = c.next_due.get(mid, self._now)
            if self._now + 1e-9 >= due:
                self._send_stream_msg(c, mid)
                nxt = due + iv
                c.next_due[mid] = nxt if nxt > self._now else self._now + iv

    def _send_queued_params(self, c: Link) -> None:
        for _ in range(min(len(c.param_queue), self.settings.params_per_poll)):
            self._send_param(c, c.param_queue.popleft())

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
        """Rover's vehicle_system_status: CRITICAL in failsafe, STANDBY in HOLD, else ACTIVE."""
        if self.failsafe:
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_STANDBY if self.mode == Mode.HOLD else mavlink.MAV_STATE_ACTIVE

    def _sys_status(self, tx):
        enabled = _SENSORS if self.armed else _SENSORS & ~mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        health = _SENSORS | mavlink.MAV_SYS_STATUS_GEOFENCE          # no fence: none breached
        return tx.sys_status_encode(_SENSORS, enabled, health, 100, 12600, -1, 100, 0, 0, 0, 0, 0, 0)

    def _send_stream_msg(self, c: Link, mid: int) -> None:
        A, tx, tm = mavlink, c.tx, self._telem
        ms = int(self._now * 1000.0) & 0xFFFFFFFF
        if mid == A.MAVLINK_MSG_ID_HEARTBEAT:
            c.send(tx.heartbeat_encode(A.MAV_TYPE_SURFACE_BOAT, A.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                       self._base_mode(), int(self.mode), self._system_status()))
        elif mid == A.MAVLINK_MSG_ID_SYS_STATUS:
            c.send(self._sys_status(tx))
        elif tm is None:
            return
        elif mid == A.MAVLINK_MSG_ID_GPS_RAW_INT:
            c.send(self._gps_raw_int(tx, tm))
        elif mid == A.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon = local_to_global(tm.x_m, tm.y_m, *self.origin)
            hdg = int(round(math.degrees(math.pi / 2.0 - tm.yaw_rad) * 100.0)) % 36000
            c.send(tx.global_position_int_encode(ms, int(round(lat * 1e7)), int(round(lon * 1e7)), 0, 0,
                                                 int(round(tm.vy_mps * 100.0)), int(round(tm.vx_mps * 100.0)), 0, hdg))
        elif mid == A.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            c.send(tx.local_position_ned_encode(ms, tm.y_m, tm.x_m, 0.0, tm.vy_mps, tm.vx_mps, 0.0))
        elif mid == A.MAVLINK_MSG_ID_ATTITUDE:
            c.send(tx.attitude_encode(ms, 0.0, 0.0, wrap_pi(math.pi / 2.0 - tm.yaw_rad), 0.0, 0.0, -tm.yaw_rate_radps))
        elif mid == A.MAVLINK_MSG_ID_VFR_HUD:
            heading = int(round(math.degrees(math.pi / 2.0 - tm.yaw_rad))) % 360
            throttle = int(round(max(0.0, min(1.0, abs(tm.throttle))) * 100.0))
            c.send(tx.vfr_hud_encode(abs(tm.water_speed_mps), math.hypot(tm.vx_mps, tm.vy_mps), heading, throttle, 0.0, 0.0))

    def _gps_raw_int(self, tx, tm: AutopilotTelemetry):
        """A 3D fix at the true position (the sim's GPS is perfect; eph/epv say so modestly)."""
        lat, lon = local_to_global(tm.x_m, tm.y_m, *self.origin)
        speed = math.hypot(tm.vx_mps, tm.vy_mps)
        cog = int(round(math.degrees(math.atan2(tm.vx_mps, tm.vy_mps)) * 100.0)) % 36000 if speed > 0.05 else 65535
        return tx.gps_raw_int_encode(int(round(self._now * 1e6)), mavlink.GPS_FIX_TYPE_3D_FIX,
                                     int(round(lat * 1e7)), int(round(lon * 1e7)), 0, 80, 120,
                                     int(round(speed * 100.0)), cog, 12)

    def _send_home(self, c: Link) -> int:
        h = self.home
        if h is None:
            return mavlink.MAV_RESULT_FAILED
        c.send(c.tx.home_position_encode(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)), 0,
                                         h.y_m, h.x_m, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                         int(round(self._now * 1e6))))
        return mavlink.MAV_RESULT_ACCEPTED

    def _send_origin(self, c: Link) -> None:
        lat, lon = self.origin
        c.send(c.tx.gps_global_origin_encode(int(round(lat * 1e7)), int(round(lon * 1e7)), 0,
                                             int(round(self._now * 1e6))))

    def _send_version(self, c: Link) -> None:
        A = mavlink
        caps = (A.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | A.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | A.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | A.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | A.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | A.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
        major, minor, patch = ROVER_VERSION
        version = (major << 24) | (minor << 16) | (patch << 8) | A.FIRMWARE_VERSION_TYPE_OFFICIAL
        c.send(c.tx.autopilot_version_encode(caps, version, 0, 0, 0, list(FIRMWARE_CUSTOM), [0] * 8, [0] * 8,
                                             0, 0, self.settings.system_id))

    def _send_param(self, c: Link, idx: int) -> None:
        p, value = self.params.entry(idx)
        c.send(c.tx.param_value_encode(p.name.encode(), float(value), p.ptype, len(self.params), idx))

    def _statustext(self, text: str, severity: int) -> None:
        self._info(f"autopilot: {text}")
        for c in self.clients:
            c.send(c.tx.statustext_encode(severity, text.encode()[:50]))

    def _flush(self, c: Link) -> None:
        try:
            c.flush(self.MAX_OUT_BYTES, self.stats)
        except LinkClosed as exc:
            self._drop(c, str(exc))
