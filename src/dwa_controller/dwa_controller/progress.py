"""Progress and oscillation checks and the recovery they trigger (pure Python/numpy).

- :class:`ProgressChecker` (Nav2 SimpleProgressChecker, made current-aware): stuck when the boat
  has not made ``required_movement_radius_m`` of progress within ``movement_time_allowance_s``.
  Progress is measured on the mission, not over ground: a boat the current carries along is not
  making progress. The caller passes ``progress_m`` (the segment manager's: arc length gained along
  the planned segment, or, while homing, the distance to the floater closed) and a ``phase`` key
  that restarts the baseline when the measure changes meaning; without ``progress_m`` the
  movement over ground counts, as in Nav2.
- :class:`OscillationChecker`: oscillating when the commanded yaw rate flips sign (each side
  beyond ``oscillation_min_yaw_rate_radps``) at least ``oscillation_max_flips`` times within
  ``oscillation_window_s``.
- :func:`stale_reason`: the input-freshness guard (odometry, plan) the controller stops on.
- :class:`Recovery`: for ``recovery_duration_s`` after a trigger the controller commands a fixed
  manoeuvre instead of the DWA: ``rotate`` (turn in place towards the local goal, used when stuck)
  or ``stop`` (zero command, used when oscillating). The node also requests a replan.
Times are sim seconds.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from asv_common.geometry import wrap_angle
from asv_common.spec import require as _require
from asv_common.spec import spec as _spec


@dataclass(frozen=True)
class ProgressSettings:
    required_movement_radius_m: float = field(default=0.5, metadata=_spec(
        "the boat must move this far from its last progress point ... [m]", 0.01, 100.0))
    movement_time_allowance_s: float = field(default=10.0, metadata=_spec(
        "... within this time, or it is stuck [s]", 0.1, 1e4))
    oscillation_window_s: float = field(default=8.0, metadata=_spec(
        "window of the yaw-rate sign-flip count [s]", 0.1, 1e4))
    oscillation_max_flips: int = field(default=8, metadata=_spec(
        "this many yaw-rate sign flips within the window is oscillating", 1, 10000))
    oscillation_min_yaw_rate_radps: float = field(default=0.2, metadata=_spec(
        "yaw rates below this do not count as a side of a flip [rad/s]", 0.0, 10.0))
    recovery_duration_s: float = field(default=2.0, metadata=_spec("recovery manoeuvre length [s]", 0.0, 60.0))
    recovery_yaw_rate_radps: float = field(default=0.5, metadata=_spec(
        "yaw rate of the rotate-in-place recovery [rad/s]", 0.0, 10.0))

    def __post_init__(self) -> None:
        for name in ("required_movement_radius_m", "movement_time_allowance_s", "oscillation_window_s"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("oscillation_min_yaw_rate_radps", "recovery_duration_s", "recovery_yaw_rate_radps"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        _require(self.oscillation_max_flips >= 1, "oscillation_max_flips",
                 f"must be >= 1, got {self.oscillation_max_flips}")


def stale_reason(what: str, stamp_s: float | None, now_s: float, timeout_s: float) -> str | None:
    """Why the input stamped stamp_s is unusable at now_s (None: fresh). timeout_s <= 0 never
    expires; a missing input (stamp None) or a non-finite stamp is always unusable."""
    if stamp_s is None:
        return f"no {what} yet"
    if not math.isfinite(stamp_s):
        return f"{what} has a non-finite stamp"
    if timeout_s > 0.0 and now_s - stamp_s > timeout_s:
        return f"{what} is stale ({now_s - stamp_s:.2f} s > {timeout_s} s)"
    return None


class ProgressChecker:
    def __init__(self, settings: ProgressSettings = ProgressSettings()) -> None:
        self.settings = settings
        self._base_xy: np.ndarray | None = None
        self._base_progress = 0.0
        self._phase = None
        self._base_t = 0.0

    def reset(self) -> None:
        self._base_xy = None

    def check(self, xy, t_s: float, progress_m: float | None = None, phase=None) -> bool:
        """Feed the current position (and the mission progress measure, see the module doc);
        True when stuck (the baseline restarts then)."""
        p = np.asarray(xy, dtype=float).reshape(2)
        prog = None if progress_m is None or not math.isfinite(progress_m) else float(progress_m)
        if self._base_xy is None or t_s < self._base_t or phase != self._phase or \
                (prog is None) != (self._base_progress is None):
            self._base_xy, self._base_t, self._base_progress, self._phase = p, t_s, prog, phase
            return False
        gained = np.hypot(*(p - self._base_xy)) if prog is None else prog - self._base_progress
        if gained > self.settings.required_movement_radius_m:
            self._base_xy, self._base_t, self._base_progress = p, t_s, prog
            return False
        if t_s - self._base_t > self.settings.movement_time_allowance_s:
            self._base_xy, self._base_t, self._base_progress = p, t_s, prog
            return True
        return False


class OscillationChecker:
    def __init__(self, settings: ProgressSettings = ProgressSettings()) -> None:
        self.settings = settings
        self._flips: deque[float] = deque()
        self._last_sign = 0
        self._last_t = -math.inf

    def reset(self) -> None:
        self._flips.clear()
        self._last_sign = 0

    def add(self, t_s: float, w_radps: float) -> bool:
        """Feed a commanded yaw rate; True when oscillating (the count restarts then)."""
        s = self.settings
        if t_s < self._last_t:
            self.reset()
        self._last_t = t_s
        if abs(w_radps) >= max(s.oscillation_min_yaw_rate_radps, 1e-9):
            sign = 1 if w_radps > 0 else -1
            if self._last_sign != 0 and sign != self._last_sign:
                self._flips.append(t_s)
            self._last_sign = sign
        while self._flips and t_s - self._flips[0] > s.oscillation_window_s:
            self._flips.popleft()
        if len(self._flips) >= s.oscillation_max_flips:
            self.reset()
            return True
        return False


class Recovery:
    """A short fixed manoeuvre after stuck / oscillation."""
    ROTATE = "rotate"
    STOP = "stop"

    def __init__(self, settings: ProgressSettings = ProgressSettings()) -> None:
        self.settings = settings
        self.kind: str | None = None
        self._until = -math.inf

    def start(self, kind: str, t_s: float) -> None:
        if kind not in (self.ROTATE, self.STOP):
            raise ValueError(f"unknown recovery {kind!r}")
        self.kind = kind
        self._until = t_s + self.settings.recovery_duration_s

    def cancel(self) -> None:
        self.kind = None
        self._until = -math.inf

    def active(self, t_s: float) -> bool:
        if self.kind is not None and t_s >= self._until:
            self.kind = None
        return self.kind is not None

    def command(self, t_s: float, xy, yaw: float, goal_xy) -> tuple[float, float]:
        """(v, w) of the running recovery; (0, 0) when none runs."""
        if not self.active(t_s) or self.kind == self.STOP or goal_xy is None:
            return 0.0, 0.0
        d = np.asarray(goal_xy, dtype=float) - np.asarray(xy, dtype=float)
        err = wrap_angle(math.atan2(d[1], d[0]) - yaw)
        if abs(err) < 0.1:
            return 0.0, 0.0
        return 0.0, math.copysign(self.settings.recovery_yaw_rate_radps, err)
