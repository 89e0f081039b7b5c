"""asv_common.status.Diagnostic lines as a diagnostic_msgs/DiagnosticArray (the MAVLink bridge's
link line, the orchestrator's node-health lines)."""
from __future__ import annotations

from typing import Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .status import Diagnostic


def status_msg(d: Diagnostic) -> DiagnosticStatus:
    return DiagnosticStatus(level=bytes([int(d.level)]), name=d.name, message=d.message, hardware_id=d.hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in d.values])


def diagnostic_array(stamp, lines: Iterable[Diagnostic]) -> DiagnosticArray:
    """A DiagnosticArray stamped ``stamp`` (builtin_interfaces/Time) with one status per line."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [status_msg(d) for d in lines]
    return msg
