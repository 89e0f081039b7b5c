"""One MAVLink client of the autopilot's TCP server: bounded ingest, signing, its own streams.

Each client has its own pymavlink parser (robust parsing: malformed bytes become BAD_DATA, never an
exception) and its own encoder (sequence numbers, signing timestamp), like one ArduPilot channel.

Bounded ingest, per client and per poll of the sim loop: at most ``bytes_per_poll`` bytes are read
from the socket (the rest waits in the kernel: TCP back-pressure on a flooding client) and at most
``messages_per_poll`` frames (BAD_DATA included) are parsed; what was read but not parsed yet stays
in the parser, whose buffer is compacted after every poll and never holds more than
``parse_buffer_bytes`` (pymavlink keeps consumed bytes while a frame is split across reads, so its
own buffer grows without bound on a stream that never ends on a frame boundary).

Signing (MAVLink 2, pymavlink's implementation): with a key, every frame sent is signed, and a
received frame is *authenticated* when its signature checks with the key (``_signed``); each
link keeps its own signing streams (two ground stations with the same ids do not disturb each
other, and a wrong-key peer only ever moves its own link's table); the autopilot refuses a frame
whose signature it has already seen on any link (a replay). Unsigned
or badly signed frames are still parsed (the autopilot decides what they may do: read-only
requests only); without a key every valid frame counts as authenticated, as on ArduPilot.
"""
from __future__ import annotations

import socket
from collections import deque
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from asv_common.mavlink_signing import signing_timestamp_now


class LinkClosed(ConnectionError):
    """The peer disconnected or the socket failed."""


@dataclass(frozen=True)
class IngestLimits:
    bytes_per_poll: int
    messages_per_poll: int
    parse_buffer_bytes: int


class _Out:
    """File-like sink for pymavlink's encoder: appends to the client's output buffer."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, b: bytes) -> None:
        self.buf.extend(b)


def _accept_any(_mav, _msg_id) -> bool:
    """Parse unsigned / badly signed frames too: ``_signed`` tells them apart (policy decides)."""
    return True


class Link:
    """A connected client: socket, parser, encoder and its per-channel state."""

    def __init__(self, sock: socket.socket, addr, *, system_id: int, component_id: int,
                 key: bytes | None, now_s: float, stream_ids) -> None:
        self.sock = sock
        self.addr = addr
        self.key = key
        self.out = _Out()
        self.tx = mavlink.MAVLink(self.out, srcSystem=system_id, srcComponent=component_id)
        if key is not None:
            self.tx.signing.secret_key = key
            self.tx.signing.sign_outgoing = True
            self.tx.signing.timestamp = signing_timestamp_now()
        self.rx = self._parser()
        self.connected_s = float(now_s)
        self.last_valid_s: float | None = None       # sim time of its last valid frame (any signing)
        self.intervals: dict[int, float | None] = {}  # msg id -> interval [s] (None: off); absent: default
        self.next_due: dict[int, float] = {m: float(now_s) for m in stream_ids}
        self.sync_ns = -1                              # ts1 of its last TIMESYNC answer
        self.param_queue: deque[int] = deque()         # PARAM_VALUE indices still to send
        self.upload = None                             # a mission upload in progress (ap_mission)
        self.bytes_in = 0

    @property
    def port(self) -> int:
        return self.addr[1]

    def _parser(self) -> mavlink.MAVLink:
        p = mavlink.MAVLink(None)
        p.robust_parsing = True
        if self.key is not None:
            p.signing.secret_key = self.key
            p.signing.allow_unsigned_callback = _accept_any
            p.signing.timestamp = signing_timestamp_now()
        return p

    def authenticated(self, m) -> bool:
        return self.key is None or bool(getattr(m, "_signed", False))

    def idle_s(self, now_s: float) -> float:
        """Sim seconds since its last valid frame (since it connected, if none): junk and silence
        are idle; a read-only ground station that sends its HEARTBEATs is not."""
        ref = self.last_valid_s if self.last_valid_s is not None else self.connected_s
        return max(0.0, now_s - ref)

    # ---------------------------------------------------------------------------------- inbound
    def receive(self, limits: IngestLimits, stats) -> list:
        """What this poll may take: parsed frames (BAD_DATA included), within the limits.

        Raises LinkClosed when the peer disconnected or the socket failed (after parsing what
        was already buffered is not attempted: the client is gone)."""
        msgs: list = []
        self._parse(msgs, limits.messages_per_poll, stats)
        room = limits.parse_buffer_bytes - self.rx.buf_len()
        if len(msgs) < limits.messages_per_poll and room > 0:
            data = self._recv(min(limits.bytes_per_poll, room))
            if data:
                self.bytes_in += len(data)
                stats["bytes_received"] += len(data)
                self.rx.buf.extend(data)
                self._parse(msgs, limits.messages_per_poll, stats)
        self._compact(limits, stats)
        return msgs

    def _recv(self, n: int) -> bytes | None:
        try:
            data = self.sock.recv(n)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as exc:
            raise LinkClosed(f"read error: {exc}") from None
        if not data:
            raise LinkClosed("disconnected")
        return data

    def _parse(self, msgs: list, limit: int, stats) -> None:
        while len(msgs) < limit:
            try:
                m = self.rx.parse_char(b"")
            except Exception:  # noqa: BLE001 - robust parsing should not raise; never let a peer kill us
                stats["parser_errors"] += 1
                self.rx = self._parser()
                return
            if m is None:
                return
            msgs.append(m)

    def _compact(self, limits: IngestLimits, stats) -> None:
        rx = self.rx
        if rx.buf_index:
            del rx.buf[:rx.buf_index]
            rx.buf_index = 0
        if len(rx.buf) > limits.parse_buffer_bytes:      # cannot happen with the read limit; a guard
            stats["parse_buffer_resets"] += 1
            self.rx = self._parser()

    # --------------------------------------------------------------------------------- outbound
    def send(self, msg) -> None:
        self.tx.send(msg)

    def flush(self, max_backlog_bytes: int, stats) -> None:
        """Write what is buffered; LinkClosed on a write error or a peer that stopped reading."""
        buf = self.out.buf
        while buf:
            try:
                n = self.sock.send(buf)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                raise LinkClosed(f"write error: {exc}") from None
            del buf[:n]
            stats["bytes_sent"] += n
        if len(buf) > max_backlog_bytes:
            raise LinkClosed("not reading (output backlog)")

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
