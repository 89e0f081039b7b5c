"""The autopilot's parameter table: a Rover-like subset with ArduPilot's names, types and ranges.

Names, types (AP_Int8 / AP_Int16 / AP_Float), ranges and meanings follow ArduPilot Rover 4.5's
parameter definitions (Rover/Parameters.cpp, AR_WPNav, Copter's GUID_TIMEOUT, which stock Rover
hard-codes at 3 s). Defaults are ArduPilot's except where the simulator states otherwise
(FRAME_CLASS 2 = boat; FS_GCS_ENABLE 1, the value docs/mavlink.md asks of a real boat).

Writes (PARAM_SET) are refused outside the range, for an integer type when the value is not a
whole number, and for read-only parameters (SYSID_THISMAV and FRAME_CLASS are fixed by the
simulator's settings); a refused write leaves the value as it was. ArduPilot answers every
PARAM_SET with a PARAM_VALUE of the (possibly unchanged) value; so does the autopilot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    ptype: int                  # MAV_PARAM_TYPE_*
    lo: float
    hi: float
    default: float
    description: str
    writable: bool = True

    @property
    def integer(self) -> bool:
        return self.ptype != REAL32

    def __post_init__(self) -> None:
        if len(self.name) > 16:
            raise ValueError(f"{self.name}: MAVLink parameter names have at most 16 characters")
        if not self.lo <= self.default <= self.hi:
            raise ValueError(f"{self.name}: default {self.default} outside [{self.lo}, {self.hi}]")


# FS_ACTION values (Rover): 0 Nothing, 1 RTL, 2 Hold, 3 SmartRTL or RTL, 4 SmartRTL or Hold, 5 Terminate
FS_ACTION_NOTHING, FS_ACTION_HOLD, FS_ACTION_TERMINATE = 0, 2, 5
FS_GCS_DISABLED = 0

TABLE: tuple[ParamSpec, ...] = (
    ParamSpec("SYSID_THISMAV", INT16, 1, 255, 1, "MAVLink system id of this vehicle (the simulator's system_id)",
              writable=False),
    ParamSpec("SYSID_MYGCS", INT16, 1, 255, 255, "the ground station's system id: only its HEARTBEATs keep the "
              "GCS failsafe off; with SYSID_ENFORCE only its packets are accepted"),
    ParamSpec("SYSID_ENFORCE", INT8, 0, 1, 0, "1: accept packets only from SYSID_MYGCS (and this vehicle's own id)"),
    ParamSpec("FRAME_CLASS", INT8, 0, 3, 2, "0 Undefined, 1 Rover, 2 Boat, 3 BalanceBot (fixed: a boat)", writable=False),
    ParamSpec("ARMING_CHECK", INT32, 1, 1, 1, "pre-arm checks: 1 all (the simulated sensors always pass them)",
              writable=False),
    ParamSpec("FS_ACTION", INT8, 0, 5, 2, "failsafe action: 0 Nothing, 1 RTL, 2 Hold, 3 SmartRTL or RTL, "
              "4 SmartRTL or Hold, 5 Terminate (no RTL/SmartRTL here: 1, 3, 4 fall back to Hold)"),
    ParamSpec("FS_TIMEOUT", REAL32, 1.0, 100.0, 1.5, "seconds a failsafe condition must persist before FS_ACTION"),
    ParamSpec("FS_GCS_ENABLE", INT8, 0, 2, 1, "GCS failsafe: 0 Disabled, 1 Enabled, 2 Enabled, continue in Auto"),
    ParamSpec("FS_GCS_TIMEOUT", REAL32, 2.0, 120.0, 5.0, "seconds without a SYSID_MYGCS HEARTBEAT before the GCS "
              "failsafe condition starts"),
    ParamSpec("GUID_TIMEOUT", REAL32, 0.1, 5.0, 3.0, "GUIDED: a velocity / turn-rate target older than this stops the boat"),
    ParamSpec("CRUISE_SPEED", REAL32, 0.0, 100.0, 2.0, "default speed [m/s]; caps GUIDED speeds when WP_SPEED is 0"),
    ParamSpec("WP_SPEED", REAL32, 0.0, 100.0, 2.0, "waypoint speed [m/s] (0: CRUISE_SPEED); caps GUIDED speeds"),
    ParamSpec("LOIT_RADIUS", REAL32, 0.0, 20.0, 2.0, "LOITER: no correction within this distance [m]"),
    ParamSpec("LOIT_SPEED_GAIN", REAL32, 0.0, 5.0, 0.5, "LOITER: speed per metre of distance [1/s]"),
)
SPECS = {p.name: p for p in TABLE}


def param_range(name: str) -> tuple[float, float]:
    """ArduPilot's range of a parameter (for the settings dataclass that seeds it)."""
    p = SPECS[name]
    return p.lo, p.hi


@dataclass(frozen=True)
class ParamWrite:
    """The outcome of a PARAM_SET: accepted or refused (reason), and the value now held."""
    name: str
    accepted: bool
    value: float
    reason: str = ""


class ParamStore:
    """The current values, in table order (the PARAM_VALUE index)."""

    def __init__(self, values: dict[str, float] | None = None) -> None:
        self._values = {p.name: float(p.default) for p in TABLE}
        for name, v in (values or {}).items():
            w = self._check(SPECS[name], v)
            if w:
                raise ValueError(f"{name}: {w}")
            self._values[name] = float(v)

    def __len__(self) -> int:
        return len(TABLE)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def index(self, name: str) -> int | None:
        for i, p in enumerate(TABLE):
            if p.name == name:
                return i
        return None

    def entry(self, index: int) -> tuple[ParamSpec, float]:
        p = TABLE[index]
        return p, self._values[p.name]

    def seed(self, name: str, value: float) -> None:
        """Set from the simulator's own settings (checked like a write, read-only ones included)."""
        reason = self._check(SPECS[name], value)
        if reason:
            raise ValueError(f"{name}: {reason}")
        self._values[name] = float(value)

    def write(self, name: str, value: float) -> ParamWrite:
        """A PARAM_SET from a ground station."""
        p = SPECS.get(name)
        if p is None:
            return ParamWrite(name, False, math.nan, "no such parameter")
        if not p.writable:
            return ParamWrite(name, False, self._values[name], "read-only")
        reason = self._check(p, value)
        if reason:
            return ParamWrite(name, False, self._values[name], reason)
        self._values[name] = float(round(value)) if p.integer else float(value)
        return ParamWrite(name, True, self._values[name])

    @staticmethod
    def _check(p: ParamSpec, value: float) -> str:
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            return "not a finite number"
        if not p.lo <= value <= p.hi:
            return f"outside {p.lo:g}..{p.hi:g}"
        if p.integer and abs(value - round(value)) > 1e-6:
            return "not a whole number"
        return ""
