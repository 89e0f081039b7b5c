"""Status numbers shared by every package, as the messages define them (pure: no rclpy).

A test checks them against asv_uav_msgs/FloaterTrack.STATUS_* and MissionStatus.STATE_*, and
DiagnosticLevel against diagnostic_msgs/DiagnosticStatus.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class TrackStatus(IntEnum):
    """asv_uav_msgs/FloaterTrack.STATUS_*: of a track, and of a floater in the simulator's truth
    (an active floater is CONFIRMED there)."""
    TENTATIVE = 0
    CONFIRMED = 1
    LOST = 2          # the tracker lost it; in the truth: stranded or out of the area
    COLLECTED = 3


class MissionState(IntEnum):
    """asv_uav_msgs/MissionStatus.STATE_*."""
    STARTING = 0
    RUNNING = 1
    COMPLETED = 2     # every floater collected or lost and the final target reached
    TIMEOUT = 3


MISSION_STATE_NAMES = {s.value: s.name for s in MissionState}


class DiagnosticLevel(IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""
    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class Diagnostic:
    """One line of /diagnostics (a diagnostic_msgs/DiagnosticStatus as plain data; the message:
    asv_common.diagnostics_ros)."""
    name: str
    level: DiagnosticLevel
    message: str
    values: tuple[tuple[str, str], ...] = ()
    hardware_id: str = ""
