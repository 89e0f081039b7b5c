"""MAVLink bridge core (pure: no rclpy, no socket): the role MAVROS plays, for ArduPilot Rover.

- Command: a ROS velocity command in base_link FLU (linear.x forward, linear.y left, angular.z
  counter-clockwise) -> SET_POSITION_TARGET_LOCAL_NED fields in MAV_FRAME_BODY_NED (FRD):
  vx = x, vy = -y, yaw_rate = -wz, type_mask 1511 (velocity + yaw rate) or 3559 (velocity only),
  clamped to the configured limits; non-finite commands are rejected (ValueError).
- Odometry: LOCAL_POSITION_NED + ATTITUDE -> pose in map ENU and twist in base_link FLU.
- Link state: connected while a vehicle HEARTBEAT arrived within the link timeout; armed from
  base_mode; ArduPilot Rover mode names from custom_mode.
- Command acknowledgements (COMMAND_ACK bookkeeping), the auto GUIDED+arm sequence (once per
  mission start, never over a HOLD or failsafe), reconnect back-off and the connection-string
  parser.

All times given to this module are wall (monotonic) seconds chosen by the caller. The MAVLink
numbers below are the standard ones (common.xml); tests check them against pymavlink.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

from asv_common.spec import require, spec
from asv_common.status import Diagnostic, DiagnosticLevel

from asv_common.frames import attitude_ned_frd_to_enu_flu, euler_to_matrix, euler_to_quaternion, ned_to_enu

# --- MAVLink numbers (common.xml) ---------------------------------------------------------------
MAV_FRAME_BODY_NED = 8
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_STATE_EMERGENCY = 6
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                    4: "FAILED", 5: "IN_PROGRESS", 6: "CANCELLED"}
MSG_ID_SYS_STATUS = 1
MSG_ID_ATTITUDE = 30
MSG_ID_LOCAL_POSITION_NED = 32
MSG_ID_GLOBAL_POSITION_INT = 33
MSG_ID_VFR_HUD = 74
MSG_ID_GPS_GLOBAL_ORIGIN = 49
MAV_DATA_STREAM_EXTENDED_STATUS = 2
MAV_DATA_STREAM_POSITION = 6
MAV_DATA_STREAM_EXTRA1 = 10
MAV_DATA_STREAM_EXTRA2 = 11

# POSITION_TARGET_TYPEMASK: bits set = ignored. 1511 uses vx, vy, yaw_rate; 3559 vx, vy only.
TYPE_MASK_VELOCITY_YAW_RATE = 0b0000_0101_1110_0111
TYPE_MASK_VELOCITY = 0b0000_1101_1110_0111
COMMAND_MODES = {"velocity_yaw_rate": TYPE_MASK_VELOCITY_YAW_RATE, "velocity": TYPE_MASK_VELOCITY}

# ArduPilot Rover custom_mode numbers (Rover/mode.h).
ROVER_MODES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW",
               7: "SIMPLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL", 15: "GUIDED", 16: "INITIALISING"}
ROVER_MODE_NUMBERS = {name: num for num, name in ROVER_MODES.items()}

CONNECTION_PREFIXES = ("tcp:", "tcpin:", "udpin:", "udpout:", "udp:", "serial:")
DEFAULT_SERIAL_BAUD = 57600


def mode_name(custom_mode: int) -> str:
    """ArduPilot Rover mode name of a HEARTBEAT custom_mode ("MODE_<n>" when unknown)."""
    return ROVER_MODES.get(int(custom_mode), f"MODE_{int(custom_mode)}")


def mode_number(name: str) -> int:
    try:
        return ROVER_MODE_NUMBERS[name.upper()]
    except KeyError:
        raise ValueError(f"unknown ArduPilot Rover mode {name!r}") from None


def result_name(result: int) -> str:
    return MAV_RESULT_NAMES.get(int(result), f"RESULT_{int(result)}")


def parse_connection(connection: str) -> tuple[str, int | None]:
    """Connection string -> (pymavlink device, serial baud or None).

    ``tcp:HOST:PORT``, ``udpin:HOST:PORT``, ``udpout:HOST:PORT`` ... go to pymavlink as they are.
    Serial links: ``serial:/dev/ttyACM0:57600``, ``/dev/ttyACM0:57600`` or ``/dev/ttyUSB0``
    (baud 57600). pymavlink itself would take ``/dev/x:57600`` for a UDP address, hence this.
    """
    c = connection.strip()
    if not c:
        raise ValueError("empty connection string")
    if c.startswith("serial:"):
        c = c[len("serial:"):]
    elif c.startswith(CONNECTION_PREFIXES):
        rest = c.split(":", 1)[1]
        host, sep, port = rest.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"connection {connection!r}: expected <scheme>:HOST:PORT")
        return c, None
    elif not (c.startswith("/") or c.upper().startswith("COM")):
        raise ValueError(f"connection {connection!r}: expected tcp:HOST:PORT, udpin:HOST:PORT, "
                         f"udpout:HOST:PORT or a serial device like /dev/ttyACM0:57600")
    device, sep, baud = c.rpartition(":")
    if sep and baud.isdigit():
        if int(baud) <= 0:
            raise ValueError(f"connection {connection!r}: baud must be > 0")
        return device, int(baud)
    return c, DEFAULT_SERIAL_BAUD


# --- settings -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class BridgeSettings:
    """Settings of the MAVLink bridge (bound to ROS parameters without prefix)."""

    connection: str = field(default="tcp:127.0.0.1:5760", metadata=spec(
        "MAVLink link: tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or serial "
        "/dev/ttyACM0:57600"))
    source_system: int = field(default=255, metadata=spec("our MAVLink system id (GCS)", 1, 255))
    source_component: int = field(default=190, metadata=spec(
        "our MAVLink component id (190 = MAV_COMP_ID_MISSIONPLANNER)", 1, 255))
    target_system: int = field(default=0, metadata=spec(
        "vehicle system id; 0 = take it from the first vehicle HEARTBEAT", 0, 255))
    target_component: int = field(default=0, metadata=spec(
        "vehicle component id; 0 = take it from the first vehicle HEARTBEAT", 0, 255))
    gcs_heartbeat_hz: float = field(default=1.0, metadata=spec(
        "GCS HEARTBEAT rate [Hz, node clock: sim time with use_sim_time or lockstep, so the "
        "vehicle's GCS failsafe (sim time) means the same at any rtf]", 0.2, 10.0))
    mavlink_key_file: str = field(default="", metadata=spec(
        "MAVLink 2 signing key file (32 bytes as 64 hex characters); empty: no signing. With a key "
        "every frame sent is signed and only frames signed with it are read", read_only=True))
    origin_lat_deg: float = field(default=math.nan, metadata=spec(
        "map origin latitude [deg, |lat| <= 85]: sent as the EKF origin (SET_GPS_GLOBAL_ORIGIN) on "
        "connect; NaN: not sent"))
    origin_lon_deg: float = field(default=math.nan, metadata=spec(
        "map origin longitude (with origin_lat_deg) [deg, |lon| <= 180]"))
    stream_rate_hz: float = field(default=20.0, metadata=spec(
        "requested LOCAL_POSITION_NED and ATTITUDE rate [Hz]", 1.0, 100.0))
    status_rate_hz: float = field(default=2.0, metadata=spec(
        "requested SYS_STATUS, GLOBAL_POSITION_INT and VFR_HUD rate [Hz]", 0.5, 50.0))
    stream_retry_s: float = field(default=3.0, metadata=spec(
        "re-request the streams when no LOCAL_POSITION_NED arrived for this long [s, wall]", 0.5, 60.0))
    cmd_rate_hz: float = field(default=10.0, metadata=spec(
        "rate at which the latest fresh command is (re-)sent [Hz, wall]", 10.0, 50.0))
    cmd_timeout_s: float = field(default=0.5, metadata=spec(
        "a command received longer ago than this is not sent any more [s, wall]", 0.05, 5.0))
    cmd_max_age_s: float = field(default=2.0, metadata=spec(
        "reject /asv/cmd_vel whose stamp is older than this [s, sim time]", 0.05, 30.0))
    command_mode: str = field(default="velocity_yaw_rate", metadata=spec(
        "velocity_yaw_rate (type_mask 1511) or velocity (type_mask 3559)"))
    max_forward_mps: float = field(default=2.0, metadata=spec("forward speed limit [m/s]", 0.0, 20.0))
    max_reverse_mps: float = field(default=0.0, metadata=spec(
        "reverse speed limit [m/s]; with a yaw rate a negative vx drives astern in current Rover; "
        "0: the planner never asks for it", 0.0, 20.0))
    max_lateral_mps: float = field(default=0.0, metadata=spec(
        "lateral speed limit [m/s]; a boat cannot strafe and Rover adds vy to the speed", 0.0, 20.0))
    max_yaw_rate_rps: float = field(default=1.5, metadata=spec("yaw rate limit [rad/s]", 0.0, 10.0))
    publish_tf: bool = field(default=True, metadata=spec(
        "send map -> odom -> base_link on /tf with every odometry message (as mavros' local_position/tf/send)",
        read_only=True))
    auto_arm: bool = field(default=False, metadata=spec(
        "once per mission start (the bridge's start) set GUIDED and arm, retrying until acknowledged; "
        "never over a HOLD or a failsafe, never again after a reconnect (AutoArmSequence)"))
    auto_arm_retry_s: float = field(default=2.0, metadata=spec(
        "retry period of the auto GUIDED / arm commands [s, wall]", 0.2, 30.0))
    link_timeout_s: float = field(default=3.0, metadata=spec(
        "link is lost when no vehicle HEARTBEAT arrived for this long [s, wall]", 0.5, 60.0))
    reconnect_silence_s: float = field(default=6.0, metadata=spec(
        "re-create the connection when nothing from the vehicle arrived for this long [s, wall]",
        1.0, 300.0))
    reconnect_min_s: float = field(default=0.5, metadata=spec(
        "first reconnect back-off [s, wall]", 0.05, 60.0))
    reconnect_max_s: float = field(default=5.0, metadata=spec(
        "longest reconnect back-off [s, wall]", 0.05, 300.0))
    ack_timeout_s: float = field(default=3.0, metadata=spec(
        "how long a service waits for COMMAND_ACK [s, wall]", 0.1, 30.0))
    state_rate_hz: float = field(default=2.0, metadata=spec(
        "/asv/state publish rate (also published on change) [Hz, wall]", 0.2, 50.0))

    def __post_init__(self) -> None:
        try:
            parse_connection(self.connection)
        except ValueError as exc:
            raise ValueError(f"connection: {exc}") from None
        for name in ("source_system", "source_component"):
            require(1 <= getattr(self, name) <= 255, name, "must be in [1, 255]")
        for name in ("target_system", "target_component"):
            require(0 <= getattr(self, name) <= 255, name, "must be in [0, 255]")
        require(self.command_mode in COMMAND_MODES, "command_mode",
                f"must be one of {sorted(COMMAND_MODES)}, got {self.command_mode!r}")
        require(self.cmd_rate_hz >= 10.0, "cmd_rate_hz", "must be >= 10 Hz")
        positive = ("gcs_heartbeat_hz", "stream_rate_hz", "status_rate_hz", "stream_retry_s",
                    "cmd_timeout_s", "cmd_max_age_s", "auto_arm_retry_s", "link_timeout_s",
                    "reconnect_silence_s", "reconnect_min_s", "reconnect_max_s", "ack_timeout_s",
                    "state_rate_hz", "cmd_rate_hz")
        for name in positive:
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("max_forward_mps", "max_reverse_mps", "max_lateral_mps", "max_yaw_rate_rps"):
            v = getattr(self, name)
            require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        if math.isnan(self.origin_lat_deg) != math.isnan(self.origin_lon_deg):
            raise ValueError("origin_lat_deg, origin_lon_deg: give both or neither")
        if not math.isnan(self.origin_lat_deg):
            require(abs(self.origin_lat_deg) <= 85.0, "origin_lat_deg", "must be within +-85 deg")
            require(abs(self.origin_lon_deg) <= 180.0, "origin_lon_deg", "must be within +-180 deg")
        require(self.reconnect_max_s >= self.reconnect_min_s, "reconnect_max_s",
                "must be >= reconnect_min_s")
        require(self.reconnect_silence_s >= self.link_timeout_s, "reconnect_silence_s",
                "must be >= link_timeout_s")

    @property
    def type_mask(self) -> int:
        return COMMAND_MODES[self.command_mode]


# --- command: FLU twist -> body NED (FRD) target ------------------------------------------------
@dataclass(frozen=True)
class BodyVelocityTarget:
    """SET_POSITION_TARGET_LOCAL_NED fields (MAV_FRAME_BODY_NED: FRD body axes) [m/s, rad/s]."""
    vx: float
    vy: float
    yaw_rate: float
    type_mask: int
    clamped: bool = False
    coordinate_frame: int = MAV_FRAME_BODY_NED
    vz: float = 0.0


def _clamp(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


def twist_flu_to_target(vx_flu: float, vy_flu: float, wz_flu: float,
                        settings: BridgeSettings) -> BodyVelocityTarget:
    """base_link FLU velocity command -> body FRD target, clamped to the settings' limits.

    Raises ValueError for non-finite input. In velocity-only mode the yaw rate is dropped (0)."""
    if not all(math.isfinite(float(v)) for v in (vx_flu, vy_flu, wz_flu)):
        raise ValueError(f"non-finite command ({vx_flu}, {vy_flu}, {wz_flu})")
    s = settings
    vx = _clamp(float(vx_flu), -s.max_reverse_mps, s.max_forward_mps)
    vy = _clamp(-float(vy_flu), -s.max_lateral_mps, s.max_lateral_mps)
    mask = s.type_mask
    wz_in = float(wz_flu) if mask == TYPE_MASK_VELOCITY_YAW_RATE else 0.0
    yaw_rate = _clamp(-wz_in, -s.max_yaw_rate_rps, s.max_yaw_rate_rps)
    clamped = (vx != float(vx_flu) or vy != -float(vy_flu) or yaw_rate != -wz_in)
    return BodyVelocityTarget(vx=vx + 0.0, vy=vy + 0.0, yaw_rate=yaw_rate + 0.0, type_mask=mask,
                              clamped=clamped)


# --- odometry: NED/FRD -> ENU/FLU ---------------------------------------------------------------
@dataclass(frozen=True)
class OdomEnu:
    """Odometry in map ENU with the twist in base_link FLU (nav_msgs/Odometry conventions)."""
    position: tuple[float, float, float]            # map ENU [m]
    orientation: tuple[float, float, float, float]  # quaternion (x, y, z, w), base_link in map
    roll: float                                     # FLU in ENU [rad]
    pitch: float
    yaw: float                                      # from east, counter-clockwise [rad]
    linear: tuple[float, float, float]              # base_link FLU [m/s]
    angular: tuple[float, float, float]             # base_link FLU [rad/s]


def odom_from_ned(x: float, y: float, z: float, vx: float, vy: float, vz: float,
                  roll: float, pitch: float, yaw: float,
                  rollspeed: float = 0.0, pitchspeed: float = 0.0, yawspeed: float = 0.0) -> OdomEnu:
    """LOCAL_POSITION_NED (x, y, z, vx, vy, vz) + ATTITUDE (roll .. yawspeed) -> OdomEnu.

    Raises ValueError for non-finite input."""
    values = (x, y, z, vx, vy, vz, roll, pitch, yaw, rollspeed, pitchspeed, yawspeed)
    if not all(math.isfinite(float(v)) for v in values):
        raise ValueError(f"non-finite LOCAL_POSITION_NED/ATTITUDE values {values}")
    pos = ned_to_enu(float(x), float(y), float(z))
    v_world = ned_to_enu(float(vx), float(vy), float(vz))
    r, p, yw = attitude_ned_frd_to_enu_flu(float(roll), float(pitch), float(yaw))
    rot = euler_to_matrix(r, p, yw)                      # FLU -> ENU
    v_body = rot.T @ v_world
    return OdomEnu(position=tuple(float(c) for c in pos),
                   orientation=euler_to_quaternion(r, p, yw),
                   roll=r, pitch=p, yaw=yw,
                   linear=(float(v_body[0]), float(v_body[1]), float(v_body[2])),
                   angular=(float(rollspeed), -float(pitchspeed), -float(yawspeed)))


def odom_from_messages(local_position_ned, attitude) -> OdomEnu:
    """Same, from objects with the MAVLink field names (pymavlink messages)."""
    lp, at = local_position_ned, attitude
    return odom_from_ned(lp.x, lp.y, lp.z, lp.vx, lp.vy, lp.vz, at.roll, at.pitch, at.yaw,
                         at.rollspeed, at.pitchspeed, at.yawspeed)


# --- link state ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class LinkState:
    connected: bool
    armed: bool
    mode: str
    custom_mode: int
    system_status: int
    heartbeat_age_s: float      # inf before the first heartbeat
    reconnects: int
    target_system: int          # 0 while unknown
    target_component: int

    def key(self) -> tuple:
        """What counts as a change worth publishing at once."""
        return (self.connected, self.armed, self.mode, self.system_status)


def link_diagnostic(st: LinkState, commands_sent: int, name: str = "link", hardware_id: str = "") -> Diagnostic:
    """The bridge's line of /diagnostics: ERROR while the link is down; WARN while the vehicle
    reports a failsafe (MAV_STATE_CRITICAL or EMERGENCY, as Rover does) or is disarmed; OK when
    connected and armed."""
    values = (("mode", st.mode or "-"), ("armed", str(bool(st.armed and st.connected)).lower()),
              ("system_status", str(st.system_status)),
              ("heartbeat_age_s", "-" if math.isinf(st.heartbeat_age_s) else f"{st.heartbeat_age_s:.2f}"),
              ("reconnects", str(st.reconnects)), ("commands_sent", str(commands_sent)))
    if not st.connected:
        level, message = DiagnosticLevel.ERROR, ("link down: no vehicle heartbeat" if math.isinf(st.heartbeat_age_s)
                                                 else f"link down: no vehicle heartbeat for {st.heartbeat_age_s:.1f} s")
    elif st.system_status in (MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY):
        level, message = DiagnosticLevel.WARN, f"vehicle failsafe (mode {st.mode})"
    elif not st.armed:
        level, message = DiagnosticLevel.WARN, f"connected, disarmed (mode {st.mode})"
    else:
        level, message = DiagnosticLevel.OK, f"connected, armed, mode {st.mode}"
    return Diagnostic(name, level, message, values, hardware_id)


class LinkMonitor:
    """Tracks the vehicle's HEARTBEATs. Not thread-safe: the caller serialises access."""

    def __init__(self, link_timeout_s: float, target_system: int = 0, target_component: int = 0) -> None:
        self.link_timeout_s = float(link_timeout_s)
        self._fixed_system = int(target_system)
        self._fixed_component = int(target_component)
        self.target_system = self._fixed_system
        self.target_component = self._fixed_component
        self._last_hb_s: float | None = None
        self._lost = False
        self._base_mode = 0
        self._custom_mode = 0
        self._system_status = 0
        self._ever_connected = False
        self.reconnects = 0

    def is_vehicle_heartbeat(self, sysid: int, compid: int, mav_type: int, autopilot: int) -> bool:
        """A HEARTBEAT from the vehicle's autopilot (not a GCS, not a camera/gimbal/companion)."""
        if mav_type == MAV_TYPE_GCS or autopilot == MAV_AUTOPILOT_INVALID:
            return False
        if self.target_system and sysid != self.target_system:
            return False
        if self.target_component and compid != self.target_component:
            return False
        return True

    def on_heartbeat(self, now_s: float, sysid: int, compid: int, mav_type: int, autopilot: int,
                     base_mode: int, custom_mode: int, system_status: int) -> bool:
        """Feed a HEARTBEAT; returns True when it was the vehicle's and (re-)established the link."""
        if not self.is_vehicle_heartbeat(sysid, compid, mav_type, autopilot):
            return False
        was_connected = self.connected(now_s)
        if not self.target_system:
            self.target_system = int(sysid)
        if not self.target_component:
            self.target_component = int(compid)
        self._last_hb_s = float(now_s)
        self._lost = False
        self._base_mode = int(base_mode)
        self._custom_mode = int(custom_mode)
        self._system_status = int(system_status)
        if was_connected:
            return False
        if self._ever_connected:
            self.reconnects += 1
        self._ever_connected = True
        return True

    def is_from_vehicle(self, sysid: int) -> bool:
        return bool(self.target_system) and sysid == self.target_system

    def on_link_lost(self) -> None:
        """The transport failed (or is being re-created): the link is down now (until the next
        vehicle HEARTBEAT); an automatically chosen target is forgotten (another vehicle may answer
        on the new connection). The heartbeat age keeps counting from the last one."""
        self._lost = True
        self.target_system = self._fixed_system
        self.target_component = self._fixed_component

    def heartbeat_age_s(self, now_s: float) -> float:
        return math.inf if self._last_hb_s is None else max(0.0, now_s - self._last_hb_s)

    def connected(self, now_s: float) -> bool:
        return not self._lost and self.heartbeat_age_s(now_s) <= self.link_timeout_s

    def snapshot(self, now_s: float) -> LinkState:
        connected = self.connected(now_s)
        return LinkState(connected=connected,
                         armed=bool(self._base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
                         mode=mode_name(self._custom_mode) if self._last_hb_s is not None else "",
                         custom_mode=self._custom_mode, system_status=self._system_status,
                         heartbeat_age_s=self.heartbeat_age_s(now_s), reconnects=self.reconnects,
                         target_system=self.target_system, target_component=self.target_component)


# --- command acknowledgements -------------------------------------------------------------------
@dataclass
class AckTicket:
    """One command waiting for its COMMAND_ACK; ``done`` is set when the result arrived (or the link
    dropped: result None), and then every callback of ``add_done_callback`` runs."""
    command: int
    sent_s: float
    result: int | None = None
    done: threading.Event = field(default_factory=threading.Event)
    _callbacks: list = field(default_factory=list, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @property
    def accepted(self) -> bool:
        return self.result == MAV_RESULT_ACCEPTED

    def add_done_callback(self, fn) -> None:
        """``fn(ticket)`` once it is done (at once if it already is); from any thread."""
        with self._lock:
            if not self.done.is_set():
                self._callbacks.append(fn)
                return
        fn(self)

    def resolve(self, result: int | None) -> None:
        with self._lock:
            self.result = None if result is None else int(result)
            self.done.set()
            callbacks, self._callbacks = self._callbacks, []
        for fn in callbacks:
            fn(self)


class AckBook:
    """Pending commands by MAV_CMD id; COMMAND_ACK resolves every pending ticket of that command.
    Thread-safe (the MAVLink reader or a lockstep barrier resolves; services await the ticket)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: dict[int, list[AckTicket]] = {}

    def expect(self, command: int, now_s: float) -> AckTicket:
        t = AckTicket(command=int(command), sent_s=float(now_s))
        with self._lock:
            self._pending.setdefault(t.command, []).append(t)
        return t

    def on_ack(self, command: int, result: int) -> list[AckTicket]:
        """Resolve the tickets of ``command``; MAV_RESULT_IN_PROGRESS keeps them waiting."""
        if int(result) == MAV_RESULT_IN_PROGRESS:
            return []
        with self._lock:
            tickets = self._pending.pop(int(command), [])
        for t in tickets:
            t.resolve(result)
        return tickets

    def discard(self, ticket: AckTicket) -> None:
        with self._lock:
            lst = self._pending.get(ticket.command, [])
            if ticket in lst:
                lst.remove(ticket)
            if not lst:
                self._pending.pop(ticket.command, None)

    def clear(self) -> None:
        """The link went down: nothing pending will be acknowledged any more. Waiters are woken
        with ``result`` None."""
        with self._lock:
            tickets = [t for lst in self._pending.values() for t in lst]
            self._pending.clear()
        for t in tickets:
            t.resolve(None)

    def pending(self) -> int:
        with self._lock:
            return sum(len(v) for v in self._pending.values())


# --- auto GUIDED + arm --------------------------------------------------------------------------
MAV_STATE_CRITICAL = 5          # ArduPilot's system_status while a failsafe is active


class AutoArmSequence:
    """Once per mission start (the bridge's start): set GUIDED, then arm; each step retried every ``retry_s`` until the vehicle acknowledges it
    (ACCEPTED) or its HEARTBEAT already shows it.

    It never acts behind an operator or a failsafe: when the vehicle, first seen, is in HOLD, in
    failsafe (system_status CRITICAL) or armed in another mode than GUIDED, the mission is someone
    else's and the sequence is abandoned; so it is when HOLD or a failsafe shows up while it runs.
    Once done or abandoned it stays so: a reconnect, a stall or a rebooted vehicle changes nothing
    (re-engaging a vehicle that came back is an operator's call: the bridge's services)."""

    GUIDED = "guided"
    ARM = "arm"
    WAITING, RUNNING, DONE, ABANDONED = "waiting", "running", "done", "abandoned"

    def __init__(self, retry_s: float) -> None:
        self.retry_s = float(retry_s)
        self.restart()

    def restart(self) -> None:
        self.status = self.WAITING
        self.reason = ""
        self._done = {self.GUIDED: False, self.ARM: False}
        self._last_try_s: dict[str, float] = {}

    @property
    def finished(self) -> bool:
        return self.status == self.DONE

    def acknowledged(self, step: str, accepted: bool) -> None:
        if accepted:
            self._done[step] = True

    def _abandon(self, reason: str) -> None:
        self.status, self.reason = self.ABANDONED, reason

    @staticmethod
    def _blocker(state: LinkState) -> str:
        if state.system_status == MAV_STATE_CRITICAL:
            return "the vehicle is in failsafe"
        if state.mode == "HOLD":
            return "the vehicle is in HOLD"
        return ""

    def next_step(self, state: LinkState, now_s: float) -> str | None:
        """The command to send now (GUIDED or ARM), or None (nothing to do, or wait to retry)."""
        if not state.connected or self.status in (self.DONE, self.ABANDONED):
            return None
        blocker = self._blocker(state)
        if self.status == self.WAITING and not blocker and state.armed and state.mode != "GUIDED":
            blocker = f"the vehicle is armed in {state.mode}"
        if blocker:
            self._abandon(blocker)
            return None
        self.status = self.RUNNING
        if not self._done[self.GUIDED] and state.mode == "GUIDED":
            self._done[self.GUIDED] = True
        if not self._done[self.ARM] and state.armed:
            self._done[self.ARM] = True
        for step in (self.GUIDED, self.ARM):
            if self._done[step]:
                continue
            last = self._last_try_s.get(step)
            if last is not None and now_s - last < self.retry_s:
                return None
            self._last_try_s[step] = now_s
            return step
        self.status = self.DONE
        return None


class Backoff:
    """Reconnect delays: min, 2 min, 4 min, ... up to max; reset after a good connection."""

    def __init__(self, min_s: float, max_s: float) -> None:
        self.min_s, self.max_s = float(min_s), float(max_s)
        self._next = self.min_s

    def next_delay(self) -> float:
        d = self._next
        self._next = min(self._next * 2.0, self.max_s)
        return d

    def reset(self) -> None:
        self._next = self.min_s


class VehicleClockHeartbeat:
    """The GCS heartbeat until the node clock runs, paced by the vehicle's clock.

    The vehicle's GCS failsafe counts its own clock (``time_boot_ms``: sim seconds in a sim, at any
    rtf), and it starts counting at the first GCS HEARTBEAT, which the bridge sends on connect.
    The heartbeat timer runs on the node clock; with use_sim_time that stands at zero until the
    first /clock arrives, which can take longer than FS_GCS_TIMEOUT + FS_TIMEOUT of a fast sim
    (6.5 sim s are 0.33 s of wall time at rtf 20). Until the timer's first call a HEARTBEAT is
    due whenever the vehicle's clock moved a period on (or back: a rebooted vehicle) since the
    last one; from that call on the timer alone sends them, so that its silence (a stalled
    executor) is the failsafe's to see. Not thread-safe: the caller serialises access."""

    def __init__(self) -> None:
        self.handed_over = False
        self._sent_vehicle_s: float | None = None   # the vehicle's clock at the last heartbeat

    def due(self, vehicle_s: float, period_s: float) -> bool:
        """A message with the vehicle's clock at vehicle_s arrived: send a HEARTBEAT now?"""
        if self.handed_over or not math.isfinite(vehicle_s):
            return False
        last = self._sent_vehicle_s
        if last is not None and last <= vehicle_s < last + period_s:
            return False
        self._sent_vehicle_s = vehicle_s
        return True

    def hand_over(self) -> None:
        """The node clock's heartbeat timer ran: it keeps the failsafe off from now on."""
        self.handed_over = True


# --- stream requests ----------------------------------------------------------------------------
def message_interval_requests(settings: BridgeSettings) -> list[tuple[int, float]]:
    """(message id, interval [us]) pairs for MAV_CMD_SET_MESSAGE_INTERVAL."""
    fast = 1e6 / settings.stream_rate_hz
    slow = 1e6 / settings.status_rate_hz
    return [(MSG_ID_LOCAL_POSITION_NED, fast), (MSG_ID_ATTITUDE, fast),
            (MSG_ID_SYS_STATUS, slow), (MSG_ID_GLOBAL_POSITION_INT, slow), (MSG_ID_VFR_HUD, slow)]


def data_stream_requests(settings: BridgeSettings) -> list[tuple[int, int]]:
    """(MAV_DATA_STREAM id, rate [Hz]) pairs for REQUEST_DATA_STREAM (older firmware; ArduPilot
    maps POSITION to LOCAL_POSITION_NED/GLOBAL_POSITION_INT, EXTRA1 to ATTITUDE, EXTRA2 to VFR_HUD,
    EXTENDED_STATUS to SYS_STATUS)."""
    fast = max(1, int(round(settings.stream_rate_hz)))
    slow = max(1, int(round(settings.status_rate_hz)))
    return [(MAV_DATA_STREAM_POSITION, fast), (MAV_DATA_STREAM_EXTRA1, fast),
            (MAV_DATA_STREAM_EXTRA2, slow), (MAV_DATA_STREAM_EXTENDED_STATUS, slow)]
