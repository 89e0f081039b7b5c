"""MAVLink 2 signing keys, shared by the simulator's autopilot and the bridge (pure: no rclpy).

A key file holds the 32-byte secret key as 64 hexadecimal characters (whitespace around it is
ignored), the form MAVProxy's ``signing setup`` and Mission Planner's signing page take. The key
itself is never logged or put into an error message: only the file's path is.

Signing itself is pymavlink's (``MAVLink.signing``): SHA-256 over the frame and a 48-bit timestamp
in units of 10 us since 2015-01-01 UTC. The MAVLink signing spec makes that timestamp wall time
(a receiver refuses a new stream more than a minute older than its own clock), so both ends start
their outgoing timestamp from the wall clock; it only ever appears inside the signature block and
never enters a decision of the vehicle.
"""
from __future__ import annotations

import re
import time
from pathlib import Path

KEY_BYTES = 32
SIGNING_EPOCH_UNIX_S = 1420070400          # 2015-01-01T00:00:00Z
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")


class KeyFileError(ValueError):
    """The key file is missing, unreadable or not 64 hex characters (the message names the path only)."""


def read_key_file(path: str | Path) -> bytes:
    """The 32-byte signing key from ``path``; KeyFileError (naming the path, never the content)."""
    p = Path(path).expanduser()
    try:
        text = p.read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"MAVLink key file {p}: cannot read it ({type(exc).__name__})") from None
    if not _HEX_KEY.fullmatch(text):
        raise KeyFileError(f"MAVLink key file {p}: expected the 32-byte key as 64 hex characters "
                           f"(got {len(text)} characters)")
    key = bytes.fromhex(text)
    if key == bytes(KEY_BYTES):
        raise KeyFileError(f"MAVLink key file {p}: an all-zero key means 'signing off' to ArduPilot")
    return key


def signing_timestamp_now() -> int:
    """A MAVLink signing timestamp for now: 10 us units since 2015-01-01 UTC (wall time, by spec)."""
    return int(max(0.0, time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)
