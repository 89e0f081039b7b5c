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


def finite(*values: float) -> bool:
    return all(math.isfinite(float(v)) for v in values)


def check_header(header, now_s: float, *, max_age_s: float | None = None,
                 max_future_s: float = 1.0, frame_id: str | None = "map") -> str | None:
    """Return None when the header is usable, else a reason naming what is wrong."""
    if not header.frame_id:
        return "empty frame_id"
    if frame_id is not None and header.frame_id != frame_id:
        return f"frame_id '{header.frame_id}' is not '{frame_id}'"
    return check_stamp(header.stamp, now_s, max_age_s=max_age_s, max_future_s=max_future_s)


def check_stamp(stamp, now_s: float, *, max_age_s: float | None = None,
                max_future_s: float = 1.0) -> str | None:
    t = to_sec(stamp)
    if not math.isfinite(t):
        return "non-finite stamp"
    if t > now_s + max_future_s:
        return f"stamp {t:.3f} s is {t - now_s:.3f} s in the future"
    if max_age_s is not None and now_s - t > max_age_s:
        return f"stamp {t:.3f} s is stale ({now_s - t:.3f} s old > {max_age_s} s)"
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
