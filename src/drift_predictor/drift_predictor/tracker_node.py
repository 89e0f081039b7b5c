"""floater_tracker node: camera detections -> floater tracks (drift_predictor.tracking core).

Subscribes /uav/detections (FloaterDetectionArray), /predictor/flow_field (FlowField: the process
model's flow, bilinear on the grid; STATE_NO_ESTIMATE = no flow), /asv/collected
(FloaterCollected: the boat's bin sensor) and /uav/water_map (to reject detections outside the
mapped area). Publishes /tracker/tracks (FloaterTrackArray, every status, STATE QoS) after each
processed frame (states at the frame time) and at ``publish_rate_hz`` (states predicted to now).

Callbacks only validate and queue; a timer processes the queued frames and collection events in
stamp order (events first at equal stamps). A frame older than the last processed one is
rejected. Rejected inputs are counted and logged (throttled) with asv_common.validate. If sim
time jumps back (a new run on the same graph), the tracker starts over.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Polygon

from asv_common.lockstep import LockstepNode
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding
from asv_common.qos import LATCHED, STATE
from asv_common.spec import require, spec
from asv_common.timeutil import from_sec, now_sec, to_sec
from asv_common.validate import RejectCounter, check_header, check_stamp, finite
from asv_uav_msgs.msg import (FloaterCollected, FloaterDetectionArray, FloaterTrack,
                              FloaterTrackArray, FlowField, WaterMap)

from .tracking import DetectionFrame, GridFlow, Tracker, TrackerSettings, TrackState


@dataclass(frozen=True)
class TrackerNodeSettings:
    process_rate_hz: float = field(default=10.0, metadata=spec("queue processing rate [Hz, sim]", 1.0, 100.0, read_only=True))
    publish_rate_hz: float = field(default=2.0, metadata=spec("periodic /tracker/tracks rate [Hz, sim]", 0.1, 50.0))
    max_detection_age_s: float = field(default=10.0, metadata=spec("reject detection frames older than this [s]", 0.1, 1e4))
    max_future_s: float = field(default=1.0, metadata=spec("reject stamps further than this in the future [s]", 0.0, 60.0))
    max_flow_age_s: float = field(default=120.0, metadata=spec("reject flow fields older than this [s]", 0.1, 1e5))
    area_tolerance_m: float = field(default=0.5, metadata=spec("detections this far outside the mapped area are still accepted [m]", 0.0, 100.0))

    def __post_init__(self) -> None:
        for name in ("process_rate_hz", "publish_rate_hz", "max_detection_age_s", "max_flow_age_s"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("max_future_s", "area_tolerance_m"):
            v = getattr(self, name)
            require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")


def grid_flow_from_msg(msg: FlowField) -> GridFlow | None:
    """FlowField -> GridFlow (None for STATE_NO_ESTIMATE); ValueError when malformed."""
    if msg.state == FlowField.STATE_NO_ESTIMATE:
        return None
    if msg.state != FlowField.STATE_ESTIMATED:
        raise ValueError(f"unknown state {msg.state}")
    w, h = int(msg.width), int(msg.height)
    n = w * h
    arrays = [np.asarray(a, dtype=float) for a in (msg.u_mean, msg.v_mean, msg.u_std, msg.v_std)]
    if n == 0 or any(len(a) != n for a in arrays):
        raise ValueError(f"array sizes {[len(a) for a in arrays]} do not match {w} x {h}")
    if not finite(msg.origin_x, msg.origin_y, msg.resolution_m):
        raise ValueError("non-finite origin or resolution")
    u, v, su, sv = (a.reshape(h, w) for a in arrays)
    if np.any(su < 0) or np.any(sv < 0):
        raise ValueError("negative std")
    return GridFlow((msg.origin_x, msg.origin_y), msg.resolution_m, u, v, su, sv)


def track_to_msg(st: TrackState) -> FloaterTrack:
    m = FloaterTrack()
    m.id = int(st.id)
    m.status = int(st.status)
    m.position.x, m.position.y = float(st.x[0]), float(st.x[1])
    m.velocity.x, m.velocity.y = float(st.x[2]), float(st.x[3])
    m.covariance = [float(c) for c in st.P.ravel()]
    m.last_update = from_sec(max(0.0, st.last_update_s))
    m.hits = int(st.hits)
    m.misses = int(st.misses)
    return m


class FloaterTrackerNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__("floater_tracker")
        self._binding = SettingsBinding(self, TrackerSettings, on_change=self._settings_changed)
        self._node = SettingsBinding(self, TrackerNodeSettings)
        self._tracker = Tracker(self._binding.settings)
        self._rejects = RejectCounter(self.get_logger(), "floater_tracker")
        self._frames: list[DetectionFrame] = []
        self._events: list[tuple[float, np.ndarray]] = []
        self._area: Polygon | None = None
        self._last_publish_s = -math.inf
        self._pub = self.create_publisher(FloaterTrackArray, "tracker/tracks", STATE)
        self.create_subscription(FloaterDetectionArray, "uav/detections", self._on_detections, STATE)
        self.create_subscription(FlowField, "predictor/flow_field", self._on_flow, STATE)
        self.create_subscription(FloaterCollected, "asv/collected", self._on_collected, STATE)
        self.create_subscription(WaterMap, "uav/water_map", self._on_water_map, LATCHED)
        self.create_timer(1.0 / self._node.settings.process_rate_hz, self._process)

    def _settings_changed(self, settings: TrackerSettings) -> None:
        self._tracker.settings = settings

    # ---- callbacks: validate and cache ----------------------------------------------------------
    def _on_detections(self, msg: FloaterDetectionArray) -> None:
        ns = self._node.settings
        src = "/uav/detections"
        reason = check_header(msg.header, now_sec(self), max_age_s=ns.max_detection_age_s,
                              max_future_s=ns.max_future_s)
        if reason:
            self._rejects.reject(src, reason)
            return
        fp = np.array([(p.x, p.y) for p in msg.footprint.points], dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(fp)):
            self._rejects.reject(src, "non-finite footprint")
            return
        xy, std = [], []
        for d in msg.detections:
            if not finite(d.position.x, d.position.y, d.position_std_m) or d.position_std_m < 0.0:
                self._rejects.reject(src, "non-finite detection position or std")
                continue
            if self._area is not None and self._area.distance(shapely.Point(d.position.x, d.position.y)) \
                    > ns.area_tolerance_m:
                self._rejects.reject(src, "detection outside the mapped area")
                continue
            xy.append((d.position.x, d.position.y))
            std.append(d.position_std_m)
        self._frames.append(DetectionFrame(to_sec(msg.header.stamp), np.asarray(xy, dtype=float).reshape(-1, 2),
                                           np.asarray(std, dtype=float), fp if len(fp) >= 3 else None))

    def _on_flow(self, msg: FlowField) -> None:
        reason = check_header(msg.header, now_sec(self), max_age_s=self._node.settings.max_flow_age_s,
                              max_future_s=self._node.settings.max_future_s)
        if reason:
            self._rejects.reject("/predictor/flow_field", reason)
            return
        try:
            self._tracker.flow_fn = grid_flow_from_msg(msg)
        except ValueError as exc:
            self._rejects.reject("/predictor/flow_field", str(exc))

    def _on_collected(self, msg: FloaterCollected) -> None:
        reason = check_header(msg.header, now_sec(self), max_future_s=self._node.settings.max_future_s)
        if reason is None and not finite(msg.position.x, msg.position.y):
            reason = "non-finite position"
        if reason:
            self._rejects.reject("/asv/collected", reason)
            return
        self._events.append((to_sec(msg.header.stamp), np.array([msg.position.x, msg.position.y])))

    def _on_water_map(self, msg: WaterMap) -> None:
        reason = check_stamp(msg.header.stamp, now_sec(self), max_future_s=self._node.settings.max_future_s) \
            if msg.header.frame_id == "map" else f"frame_id '{msg.header.frame_id}' is not 'map'"
        pts = np.array([(p.x, p.y) for p in msg.boundary.points], dtype=float).reshape(-1, 2)
        if reason is None and (len(pts) < 3 or not np.all(np.isfinite(pts))):
            reason = "boundary needs >= 3 finite points"
        if reason is None:
            area = Polygon(pts)
            if not area.is_valid or area.area <= 0.0:
                reason = "invalid boundary polygon"
        if reason:
            self._rejects.reject("/uav/water_map", reason)
            return
        self._area = area
        shapely.prepare(self._area)

    # ---- timer: the work ----------------------------------------------------------------------
    def _process(self) -> None:
        now = now_sec(self)
        if self._tracker.t_s is not None and now + self._node.settings.max_future_s < self._tracker.t_s:
            self.get_logger().warning(f"sim time jumped back to {now:.2f} s (tracks at {self._tracker.t_s:.2f} s): "
                                      "starting over with no tracks")
            self._tracker = Tracker(self._binding.settings, self._tracker.flow_fn)
            self._frames = [f for f in self._frames if f.t_s <= now + self._node.settings.max_future_s]
        items = [(t, 0, xy) for t, xy in self._events] + [(f.t_s, 1, f) for f in self._frames]
        self._events, self._frames = [], []
        items.sort(key=lambda it: (it[0], it[1]))
        updated = False
        for t, kind, item in items:
            if kind == 0:
                tid = self._tracker.collect(t, item)
                self.get_logger().info(f"collection at ({item[0]:.2f}, {item[1]:.2f}) t={t:.2f} s -> "
                                       + (f"track {tid} collected" if tid is not None else "no track nearby"))
                updated = True
                continue
            if self._tracker.t_s is not None and t < self._tracker.t_s:
                self._rejects.reject("/uav/detections", f"frame at {t:.3f} s is older than the last processed one")
                continue
            res = self._tracker.update(item)
            updated = True
            for tid in res.confirmed:
                self.get_logger().info(f"track {tid} confirmed")
            for tid in res.lost:
                self.get_logger().info(f"track {tid} lost")
        if updated and self._tracker.t_s is not None:
            self._publish(self._tracker.t_s, self._tracker.tracks())
        elif now - self._last_publish_s >= 1.0 / self._node.settings.publish_rate_hz:
            t = max(now, self._tracker.t_s or 0.0)
            self._publish(t, self._tracker.tracks(t_s=t))

    def _publish(self, t_s: float, states: list[TrackState]) -> None:
        msg = FloaterTrackArray()
        msg.header.stamp = from_sec(max(0.0, t_s))
        msg.header.frame_id = "map"
        msg.tracks = [track_to_msg(st) for st in states]
        self._pub.publish(msg)
        self._last_publish_s = now_sec(self)


def main(args=None) -> None:
    run_node(lambda: FloaterTrackerNode(), args, exit_when_done=True)


if __name__ == "__main__":
    main()
