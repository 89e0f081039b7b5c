"""Giving way to a moving obstacle that crosses the boat's way (pure numpy).

A DWA with a few seconds of horizon has no good answer when a moving obstacle is about to cross
the line to its goal: every rollout towards the goal meets the obstacle, so the best one runs
ahead of it or alongside it, often for many metres and away from the goal, until the obstacle
is left behind. A boatman gives way instead: slows down, lets the obstacle pass and goes on
behind it (COLREGs rule 16: the give-way vessel keeps well clear, by slowing or by passing
astern).

:func:`give_way` decides it for one cycle. The boat's intended course is the straight run from
where it is to its local goal at ``course_speed_mps`` (stopping at the goal). Every moving
obstacle (faster than ``min_obstacle_speed_mps``) is extrapolated at constant velocity over
``horizon_s``. The obstacle blocks the way when the course comes closer to it than hull radius
+ obstacle radius + ``margin_m`` within the horizon. The boat gives way to it only when waiting
is safe: the boat held where it is (drifting with the current, when one is known) stays at least
hull + radius + ``wait_margin_m`` from every moving obstacle over the horizon. When waiting is not
safe the DWA evades as before.

While it gives way the controller caps the DWA's top speed at ``speed_cap_mps``: the DWA still
chooses the command (it turns the bow towards the goal, and every rollout is still checked against
reefs and obstacles), it only cannot run ahead of the obstacle. A give-way lasts at most
``max_duration_s`` in one go; then the DWA is free for ``max_duration_s`` before the next one (an
obstacle that moves along the boat's way, not across it, is not waited for without end).

Off by default. Measured on the lockstep mission bench (field/improved, seeds 0-5 of uniform_0p10,
uniform_0p15 and accelerating, where the paper's eastbound obstacle crosses the boat's way north
of the first floaters in every run), giving way cost missions: 9 of 18 succeeded against 12 of 18
without it, and 1 of 4 against 4 of 4 with the order's 15 s to spare. There the floaters' deadlines
(the north edge) rule, and the seconds spent waiting, then drifting with the current towards the
lane and escaping (in the traced run), are lost; the DWA's own evasion, running ahead of the obstacle, loses fewer.
Measured again with the controller's turn commitment and the planner's meeting timing: in the
closed-loop harness 72 of 90 runs against 88 without it (accelerating 0 of 10), on the node graph
4 of 12 both ways. It is there for waters where keeping clear matters more than time.

While the boat holds back for a meeting's not-before time (segments.hold_back) the waiting costs
nothing: the boat is early. Then it gives way whatever ``enabled`` says (``while_held_back``, on),
its course judged at the hold-back speed instead of ``course_speed_mps``: the planner timed the
meeting after the obstacle has passed the place, and the boat waits on its side of the obstacle's
way instead of running ahead of the obstacle at the hold-back speed (traced: uniform_0p15 seed 2,
where the boat then ran east in front of the obstacle for 14 s and four floaters left the area).
Once the meeting is due the hold-back ends, and with it the give-way.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from asv_common.spec import require as _require
from asv_common.spec import spec as _spec

from .critics import ObstacleSet


@dataclass(frozen=True)
class GiveWaySettings:
    enabled: bool = field(default=False, metadata=_spec(
        "slow down and let a moving obstacle that crosses the way to the local goal pass (off: on the "
        "paper's scenarios the waiting cost more floaters than the DWA's own evasion, see the module docstring)"))
    horizon_s: float = field(default=6.0, metadata=_spec(
        "how far ahead the course and the obstacles are extrapolated [s]", 0.1, 120.0))
    step_s: float = field(default=0.25, metadata=_spec("time step of the extrapolation [s]", 0.01, 10.0))
    course_speed_mps: float = field(default=0.6, metadata=_spec(
        "speed of the straight course to the local goal the conflict is judged on [m/s]", 0.01, 10.0))
    margin_m: float = field(default=0.3, metadata=_spec(
        "the course blocks when it comes closer than hull + obstacle radius + this [m]", 0.0, 100.0))
    wait_margin_m: float = field(default=0.25, metadata=_spec(
        "waiting is safe when the held boat stays at least hull + obstacle radius + this away [m]", 0.0, 100.0))
    min_obstacle_speed_mps: float = field(default=0.05, metadata=_spec(
        "slower obstacles are not given way to (the DWA passes them) [m/s]", 0.0, 10.0))
    speed_cap_mps: float = field(default=0.0, metadata=_spec(
        "top speed through the water while giving way [m/s]", 0.0, 10.0))
    max_duration_s: float = field(default=10.0, metadata=_spec(
        "longest give-way in one go; the DWA is then free as long [s]", 0.1, 1e4))
    while_held_back: bool = field(default=True, metadata=_spec(
        "also give way, whatever enabled says, while the boat holds back for a meeting's not-before "
        "time (segments.hold_back): it is early, so letting the obstacle pass costs no time; the "
        "course is then judged at the hold-back speed"))

    def __post_init__(self) -> None:
        for name in ("horizon_s", "step_s", "course_speed_mps", "max_duration_s"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("margin_m", "wait_margin_m", "min_obstacle_speed_mps", "speed_cap_mps"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        _require(self.step_s <= self.horizon_s, "step_s", f"must be <= horizon_s ({self.horizon_s}), got {self.step_s}")


@dataclass(frozen=True)
class Conflict:
    """The obstacle given way to."""
    index: int                 # into the ObstacleSet
    t_s: float                 # when the course would come closest to it, from now [s]
    gap_m: float               # hull-to-disc distance then [m] (< margin_m)


def _times(s: GiveWaySettings) -> np.ndarray:
    return s.step_s * np.arange(0, int(math.floor(s.horizon_s / s.step_s + 1e-9)) + 1)


def _course(s: GiveWaySettings, xy: np.ndarray, goal_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(T, 2) the straight run to the goal at course_speed_mps, stopping there."""
    d = goal_xy - xy
    dist = float(np.hypot(*d))
    if dist < 1e-9:
        return np.repeat(xy[None, :], len(t), axis=0)
    run = np.minimum(s.course_speed_mps * t, dist)
    return xy[None, :] + run[:, None] * (d / dist)[None, :]


def hull_gaps(track: np.ndarray, obs_pos: np.ndarray, radius_m: np.ndarray, hull_radius_m: float) -> np.ndarray:
    """(T, M) hull-to-disc distances of a boat track (T, 2) to obstacles at (T, M, 2)."""
    d = np.hypot(obs_pos[..., 0] - track[:, None, 0], obs_pos[..., 1] - track[:, None, 1])
    return d - (radius_m[None, :] + hull_radius_m)


def give_way(s: GiveWaySettings, xy, goal_xy, obstacles: ObstacleSet | None, hull_radius_m: float,
             drift_mps=None) -> Conflict | None:
    """The moving obstacle to give way to this cycle, or None (see the module docstring).
    xy, goal_xy: the boat and its local goal, map ENU [m]; drift_mps: the current at the boat
    ((2,) [m/s]; None = none known), which carries a waiting boat."""
    if not s.enabled or obstacles is None or len(obstacles) == 0:
        return None
    xy = np.asarray(xy, dtype=float).reshape(2)
    goal = np.asarray(goal_xy, dtype=float).reshape(2)
    if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(goal))):
        return None
    moving = np.hypot(obstacles.vel[:, 0], obstacles.vel[:, 1]) > s.min_obstacle_speed_mps
    if not moving.any():
        return None
    t = _times(s)
    pos = obstacles.at(t)                                                  # (T, M, 2)
    gaps = hull_gaps(_course(s, xy, goal, t), pos, obstacles.radius_m, hull_radius_m)
    gaps = np.where(moving[None, :], gaps, np.inf)
    blocking = gaps.min(axis=0) < s.margin_m                               # (M,)
    if not blocking.any():
        return None
    drift = np.zeros(2) if drift_mps is None else np.asarray(drift_mps, dtype=float).reshape(2)
    held = xy[None, :] + t[:, None] * drift[None, :]
    wait_gaps = np.where(moving[None, :], hull_gaps(held, pos, obstacles.radius_m, hull_radius_m), np.inf)
    if wait_gaps.min() < s.wait_margin_m:
        return None                                                        # waiting is not safe: the DWA evades
    cand = np.flatnonzero(blocking)
    first = np.argmax(gaps[:, cand] < s.margin_m, axis=0)                  # first conflicting step per obstacle
    k = int(np.argmin(first))
    i = int(cand[k])
    j = int(np.argmin(gaps[:, i]))
    return Conflict(i, float(t[j]), float(gaps[j, i]))


class GiveWayTimer:
    """The max_duration_s rule: a give-way lasts at most that long in one go, then none for as long."""

    def __init__(self) -> None:
        self._since: float | None = None     # the running give-way began [s]
        self._free_until = -math.inf

    def reset(self) -> None:
        self._since, self._free_until = None, -math.inf

    def allow(self, s: GiveWaySettings, now_s: float, wanted: bool) -> bool:
        """Whether the give-way wanted this cycle is made."""
        if not wanted or now_s < self._free_until:
            if not wanted:
                self._since = None
            return False
        if self._since is None:
            self._since = now_s
        if now_s - self._since >= s.max_duration_s:
            self._since, self._free_until = None, now_s + s.max_duration_s
            return False
        return True
