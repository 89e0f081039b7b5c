"""Boundary validation of incoming messages: reject, count and log (throttled), never crash.

Usage in a node::

    self._rejects = RejectCounter(self.get_logger(), "tracker")
    ...
    def _on_detections(self, msg):
        reason = check_header(msg.header, now_sec(self), max_age_s=30.0)
        if reason:
            self._rejects.reject("/uav/detections", reason)
            return
"""
from __future__ import annotations

import math
from collections import Counter

from .timeutil import to_sec


FUTURE_TOLERANCE_S = 1.0      # a stamp up to this far ahead of the receiver's clock is clock skew [s]


def finite(*values: float) -> bool:
    return all(math.isfinite(float(v)) for v in values)


def age_fault(what: str, stamp_s: float | None, now_s: float, max_age_s: float | None = None,
              max_future_s: float = FUTURE_TOLERANCE_S) -> str | None:
    """Why an input stamped stamp_s is not fresh at now_s (None: it is). Missing (None) or
    non-finite: never fresh. Older than max_age_s (None or <= 0: no age limit): stale. Ahead of
    now_s by more than max_future_s: stale too -- a future stamp would otherwise look fresh for as
    long as the clock takes to catch up with it (a restarted publisher, a bad clock)."""
    if stamp_s is None:
        return f"no {what} yet"
    if not math.isfinite(stamp_s):
        return f"{what} has a non-finite stamp"
    if stamp_s - now_s > max_future_s:
        return f"{what} is stamped {stamp_s - now_s:.2f} s in the future (> {max_future_s} s): stale"
    if max_age_s is not None and max_age_s > 0.0 and now_s - stamp_s > max_age_s:
        return f"{what} is stale ({now_s - stamp_s:.2f} s > {max_age_s} s)"
    return None


def check_header(header, now_s: float, *, max_age_s: float | None = None,
                 max_future_s: float = FUTURE_TOLERANCE_S, frame_id: str | None = "map") -> str | None:
    """Return None when the header is usable, else a reason naming what is wrong."""
    if not header.frame_id:
        return "empty frame_id"
    if frame_id is not None and header.frame_id != frame_id:
        return f"frame_id '{header.frame_id}' is not '{frame_id}'"
    return check_stamp(header.stamp, now_s, max_age_s=max_age_s, max_future_s=max_future_s)


def check_stamp(stamp, now_s: float, *, max_age_s: float | None = None,
                max_future_s: float = FUTURE_TOLERANCE_S) -> str | None:
    t = to_sec(stamp)
    if not math.isfinite(t):
        return "non-finite stamp"
    if t > now_s + max_future_s:
        return f"stamp {t:.3f} s is {t - now_s:.3f} s in the future"
    if max_age_s is not None and now_s - t > max_age_s:
        return f"stamp {t:.3f} s is stale ({now_s - t:.3f} s old > {max_age_s} s)"
    return None


def check_dynamic_obstacles(msg, now_s: float, *, max_age_s: float | None = None) -> str | None:
    """None when an asv_uav_msgs/DynamicObstacleArray is usable (header in map, every obstacle's
    position, velocity and radius finite, radius >= 0), else the reason naming the obstacle."""
    reason = check_header(msg.header, now_s, max_age_s=max_age_s)
    if reason is not None:
        return reason
    for o in msg.obstacles:
        if not finite(o.position.x, o.position.y, o.velocity.x, o.velocity.y, o.radius_m) or o.radius_m < 0.0:
            return f"obstacle {o.id}: non-finite value or negative radius"
    return None


class RejectCounter:
    """Counts rejected inputs by (source, reason) and logs each at most once per period."""

    def __init__(self, logger, what: str, throttle_s: float = 5.0) -> None:
        self._logger = logger
        self._what = what
        self._throttle_s = throttle_s
        self.counts: Counter[tuple[str, str]] = Counter()

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def reject(self, source: str, reason: str) -> None:
        key = (source, reason.split(" ")[0] if len(reason) > 40 else reason)
        self.counts[key] += 1
        self._logger.warning(
            f"{self._what}: rejected input from {source}: {reason} "
            f"(rejected so far: {self.total})",
            throttle_duration_sec=self._throttle_s)
