"""The MAVLink mission protocol of the autopilot: mission lists stored and listed back, never flown.

Download (MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT / MISSION_REQUEST -> the
item, the ground station's MISSION_ACK ends it): the mission list as stored (empty: count 0);
fence and rally lists are always empty (count 0): this boat has neither.

Upload (MISSION_COUNT -> MISSION_REQUEST_INT per item -> MISSION_ACK): a mission list is stored
when every item arrived (it replaces the previous one; count 0 clears it); a request not answered
within ``retry_s`` (sim time) is sent again, ``retries`` times, then the upload is cancelled.
Fence and rally uploads are refused (MAV_MISSION_UNSUPPORTED): nothing here would enforce them.
AUTO is refused by the autopilot, so a stored mission is never flown (docs/mavlink.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
TYPE_NAMES = {mavlink.MAV_MISSION_TYPE_MISSION: "mission", mavlink.MAV_MISSION_TYPE_FENCE: "fence",
              mavlink.MAV_MISSION_TYPE_RALLY: "rally"}


@dataclass(frozen=True)
class MissionItem:
    """One stored item (MISSION_ITEM_INT fields; x, y in degE7 for global frames)."""
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


@dataclass
class Upload:
    """An upload in progress on one client."""
    count: int
    sysid: int
    compid: int
    items: list
    requested_s: float
    tries: int = 1


def item_from_message(m) -> MissionItem | None:
    """MISSION_ITEM_INT or MISSION_ITEM -> MissionItem; None when a value is not finite or out of range."""
    params = (m.param1, m.param2, m.param3, m.param4)
    if not all(math.isfinite(v) for v in (*params, m.z)):
        return None
    if m.get_type() == "MISSION_ITEM_INT":
        x, y = int(m.x), int(m.y)
    else:                                        # float degrees (or metres in local frames)
        if not (math.isfinite(m.x) and math.isfinite(m.y)) or abs(m.x) > 214.0 or abs(m.y) > 214.0:
            return None
        x, y = int(round(m.x * 1e7)), int(round(m.y * 1e7))
    return MissionItem(int(m.frame), int(m.command), int(m.current), int(m.autocontinue),
                       tuple(float(v) for v in params), x, y, float(m.z))


class MissionServer:
    """Stored lists and the per-client transfers. ``send(link, msg)`` and ``say(text, severity)``
    are the autopilot's; every call is at sim time ``now_s``."""

    MAX_ITEMS = 700          # ArduPilot's mission storage on a typical board holds about this many

    def __init__(self, send, say, retry_s: float = 1.0, retries: int = 5) -> None:
        self.lists: dict[int, list[MissionItem]] = {MISSION: []}
        self._send, self._say = send, say
        self.retry_s, self.retries = float(retry_s), int(retries)
        self.uploads_accepted = 0

    def items(self, mission_type: int) -> list[MissionItem]:
        return self.lists.get(mission_type, [])

    # ----------------------------------------------------------------------------- download
    def on_request_list(self, link, m) -> None:
        tx = link.tx
        self._send(link, tx.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                 len(self.items(m.mission_type)), m.mission_type))

    def on_request_item(self, link, m) -> None:
        items = self.items(m.mission_type)
        tx, ts, tc = link.tx, m.get_srcSystem(), m.get_srcComponent()
        if not 0 <= m.seq < len(items):
            self._send(link, tx.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_INVALID_SEQUENCE, m.mission_type))
            return
        it = items[m.seq]
        if m.get_type() == "MISSION_REQUEST_INT":
            msg = tx.mission_item_int_encode(ts, tc, m.seq, it.frame, it.command, it.current, it.autocontinue,
                                             *it.params, it.x, it.y, it.z, m.mission_type)
        else:
            msg = tx.mission_item_encode(ts, tc, m.seq, it.frame, it.command, it.current, it.autocontinue,
                                         *it.params, it.x * 1e-7, it.y * 1e-7, it.z, m.mission_type)
        self._send(link, msg)

    # ------------------------------------------------------------------------------- upload
    def on_count(self, link, m, now_s: float) -> None:
        tx, ts, tc = link.tx, m.get_srcSystem(), m.get_srcComponent()
        if m.mission_type != MISSION:
            name = TYPE_NAMES.get(m.mission_type, f"type {m.mission_type}")
            self._say(f"{name.capitalize()} upload refused: not supported", mavlink.MAV_SEVERITY_WARNING)
            self._send(link, tx.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_UNSUPPORTED, m.mission_type))
            return
        if m.count > self.MAX_ITEMS:
            self._send(link, tx.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_NO_SPACE, MISSION))
            return
        if m.count == 0:
            link.upload = None
            self.lists[MISSION] = []
            self._send(link, tx.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_ACCEPTED, MISSION))
            return
        link.upload = Upload(int(m.count), ts, tc, [], now_s)
        self._request(link, 0)

    def on_item(self, link, m, now_s: float) -> None:
        up = link.upload
        if up is None or m.mission_type != MISSION:
            return
        if m.seq != len(up.items):                  # a repeat or a jump: ask again for the one we need
            self._request(link, len(up.items))
            return
        item = item_from_message(m)
        tx = link.tx
        if item is None:
            link.upload = None
            self._send(link, tx.mission_ack_encode(up.sysid, up.compid, mavlink.MAV_MISSION_INVALID, MISSION))
            return
        up.items.append(item)
        if len(up.items) < up.count:
            up.requested_s, up.tries = now_s, 1
            self._request(link, len(up.items))
            return
        link.upload = None
        self.lists[MISSION] = up.items
        self.uploads_accepted += 1
        self._send(link, tx.mission_ack_encode(up.sysid, up.compid, mavlink.MAV_MISSION_ACCEPTED, MISSION))
        self._say(f"Mission: {len(up.items)} items stored (AUTO not available)", mavlink.MAV_SEVERITY_INFO)

    def on_clear_all(self, link, m) -> None:
        if m.mission_type == MISSION:
            self.lists[MISSION] = []
        link.upload = None
        self._send(link, link.tx.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                    mavlink.MAV_MISSION_ACCEPTED, m.mission_type))

    def step(self, link, now_s: float) -> None:
        """Re-send an unanswered request; cancel the upload after the last try."""
        up = link.upload
        if up is None or now_s - up.requested_s < self.retry_s:
            return
        if up.tries >= self.retries:
            link.upload = None
            self._send(link, link.tx.mission_ack_encode(up.sysid, up.compid,
                                                        mavlink.MAV_MISSION_OPERATION_CANCELLED, MISSION))
            return
        up.tries += 1
        up.requested_s = now_s
        self._request(link, len(up.items))

    def _request(self, link, seq: int) -> None:
        up = link.upload
        self._send(link, link.tx.mission_request_int_encode(up.sysid, up.compid, seq, MISSION))
