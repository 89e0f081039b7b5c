"""DWA critics (pure numpy): each scores every sampled rollout, lower is better.

A critic has a ``name``, a ``weight`` and ``evaluate(ctx) -> CriticResult`` with a cost per sample
(unweighted, on a natural scale: [0, 1] for every critic but the APF barrier) and optionally an
``invalid`` mask (the rollout collides). The planner (dwa.py) optionally normalises each critic
across the valid samples and sums ``weight * cost`` (the paper's eq. 7,
G = sigma [alpha H + beta D + gamma V], extended with Nav2-DWB-like critics). Per-point
quantities several critics share (clearances, distance to the goal) are computed once per cycle
by :class:`CriticContext`.

Critics (paper section 3.4 / 3.3):
- ``heading``        eq. 8: angle between the rollout's end course and the bearing from its end
                     to the local goal, theta / pi (the paper scores 180 deg - theta); fades out
                     for rollouts that pass within fade_distance_m of the goal.
- ``reef``           clearance of every rollout point to the reefs/banks (signed distance field
                     minus the hull radius); contact => invalid; cost 1 - min(clearance, range)/range
                     (a shorter range while homing on a floater).
- ``obstacles``      moving obstacles predicted forward with their velocity at every rollout step,
                     disc-disc clearance; contact => invalid (also against every obstacle turning
                     back now, a shuttle at its lane end); same cost shape.
- ``path``           eq. 9 in spirit: mean distance of rollout points to the current path segment.
- ``velocity``       eq. 10 made safe at v = 0: (v_max - v) / v_max.
- ``apf``            eq. 4 repulsion 1/2 eta (1/rho - 1/rho0)^2 within the safety distance rho0
                     (gamma = 0.75 m in the paper) of reefs and moving obstacles, averaged over
                     the rollout steps (the paper's Table 4 sums it per step); unbounded above 1
                     near contact (a barrier), capped by rho >= min_distance_m.
- ``progress``       distance from the rollout to the local goal (closest approach or end point)
                     relative to what the horizon can gain.
- ``twirling``       |w| / w_max, a small damping of yaw-rate use (Nav2's TwirlingCritic).

Frames: map ENU [m], yaw from east CCW [rad].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from asv_common.geometry import point_polyline_distance, wrap_angle  # noqa: F401 - point_polyline_distance: part of this module's API
from asv_common.spec import require as _require
from asv_common.spec import spec as _spec

from .costmap import DistanceField


def _finite_nonneg(value: float, name: str) -> None:
    _require(math.isfinite(value) and value >= 0.0, name, f"must be finite and >= 0, got {value}")


def _positive(value: float, name: str) -> None:
    _require(math.isfinite(value) and value > 0.0, name, f"must be finite and > 0, got {value}")


# ---------------------------------------------------------------------------------------------
# Inputs shared by every critic

@dataclass(frozen=True)
class Rollouts:
    """Forward-simulated (v, w) samples. S samples, T steps of step_s seconds."""
    v_cmd: np.ndarray        # (S,) commanded surge through the water [m/s]
    w_cmd: np.ndarray        # (S,) commanded yaw rate, CCW [rad/s]
    t_s: np.ndarray          # (T,) time of the end of each step since now [s]
    xy: np.ndarray           # (S, T, 2) position at the end of each step, map ENU [m]
    yaw: np.ndarray          # (S, T) heading at the end of each step [rad]
    surge: np.ndarray        # (S, T) surge speed during each step [m/s]
    ground_vel: np.ndarray   # (S, T, 2) ground velocity during each step [m/s]
    start_xy: np.ndarray     # (2,)
    start_yaw: float

    @property
    def n_samples(self) -> int:
        return int(self.v_cmd.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True)
class ObstacleSet:
    """Moving obstacles at observation time; positions extrapolated with constant velocity."""
    xy: np.ndarray           # (M, 2) [m]
    vel: np.ndarray          # (M, 2) [m/s]
    radius_m: np.ndarray     # (M,)
    age_s: float = 0.0       # time from the observation to now [s]

    @classmethod
    def empty(cls) -> "ObstacleSet":
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def at(self, dt_s: np.ndarray) -> np.ndarray:
        """Positions (T, M, 2) at times dt_s (T,) after now."""
        t = np.asarray(dt_s, dtype=float)[:, None, None] + self.age_s
        return self.xy[None, :, :] + t * self.vel[None, :, :]

    def turned_back(self) -> "ObstacleSet":
        """Every obstacle turning back now: where it is now, the opposite velocity."""
        now = self.at(np.zeros(1))[0]
        return ObstacleSet(now, -self.vel, self.radius_m, 0.0)


def row_min(a: np.ndarray) -> np.ndarray:
    """a.min(axis=1) of an (S, T) array -> (S,), the same values (a minimum is exact, whatever the
    order), 3x faster: reduced along its rows (T = 30 short), numpy pays a loop set-up per row;
    over the transposed copy it takes the element-wise minimum of T contiguous rows instead."""
    return np.ascontiguousarray(a.T).min(axis=0)


def _row_min_hypot(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """np.hypot(dx, dy).min(axis=1) (S, N) -> (S,), the same values, with hypot (slow: no SIMD)
    evaluated only where it can be the minimum: where dx^2 + dy^2 is within a relative 1e-12 of
    the row's least (rounding moves the squares by ~1e-16 and hypot by < 1 ulp, so every other
    point's hypot is larger)."""
    d2 = dx * dx
    d2 += dy * dy
    low = row_min(d2)
    rows, cols = np.nonzero(d2 <= low[:, None] * (1.0 + 1e-12) + 1e-300)   # >= 1 per row, row-major
    h = np.hypot(dx[rows, cols], dy[rows, cols])
    starts = np.flatnonzero(np.concatenate([[True], rows[1:] != rows[:-1]]))
    return np.minimum.reduceat(h, starts)


class CriticContext:
    """Everything critics read, with shared per-point quantities computed once per cycle."""

    def __init__(self, rollouts: Rollouts, *, goal_xy, hull_radius_m: float, max_speed_mps: float,
                 max_yaw_rate_radps: float, path_xy: np.ndarray | None = None,
                 distance_field: DistanceField | None = None,
                 obstacles: ObstacleSet | None = None, goal_velocity_mps=None, homing: bool = False,
                 capture_radius_m: float = 0.0, max_accel_mps2: float = 0.0) -> None:
        self.rollouts = rollouts
        self.goal_xy = np.asarray(goal_xy, dtype=float).reshape(2)
        gv = np.zeros(2) if goal_velocity_mps is None else np.asarray(goal_velocity_mps, dtype=float).reshape(2)
        self.goal_velocity = gv if np.all(np.isfinite(gv)) else np.zeros(2)
        self.homing = bool(homing)          # the goal is a floater to be picked up (final metres)
        self.capture_radius_m = float(capture_radius_m)   # homing: picked up this close [m]
        self.max_accel_mps2 = float(max_accel_mps2)       # ... and the boat stops at this rate [m/s^2]
        self.hull_radius_m = float(hull_radius_m)
        self.max_speed_mps = float(max_speed_mps)
        self.max_yaw_rate_radps = float(max_yaw_rate_radps)
        self.path_xy = None if path_xy is None or len(path_xy) == 0 else np.asarray(path_xy, dtype=float)
        self.distance_field = distance_field
        self.obstacles = obstacles if obstacles is not None else ObstacleSet.empty()
        self._reef: tuple[np.ndarray, float] | None = None
        self._obst_cache: dict[bool, tuple[np.ndarray, float]] = {}
        self._goal_d: np.ndarray | None = None
        self._goal_closest: np.ndarray | None = None

    def goal_at(self, t_s) -> np.ndarray:
        """Where the local goal is t_s after now (a drifting floater moves with its velocity) -> (..., 2)."""
        t = np.asarray(t_s, dtype=float)[..., None]
        return self.goal_xy + t * self.goal_velocity

    def goal_distance(self) -> np.ndarray:
        """(S, T) distance of every rollout point to the local goal at that point's time [m]."""
        if self._goal_d is None:
            xy = self.rollouts.xy
            g = self.goal_at(self.rollouts.t_s)                      # (T, 2)
            dx = xy[..., 0] - g[None, :, 0]
            dy = xy[..., 1] - g[None, :, 1]
            self._goal_d = np.sqrt(dx * dx + dy * dy)
        return self._goal_d

    def closest_goal_distance(self) -> np.ndarray:
        """(S,) the row minimum of goal_distance: each rollout's closest approach to the goal [m]."""
        if self._goal_closest is None:
            self._goal_closest = row_min(self.goal_distance())
        return self._goal_closest

    def pickup_due(self) -> bool:
        """The boat is already within capture_radius_m of the floater it homes on: the pick-up is
        due now (or the estimate is off and there is nothing here to pick up)."""
        r = self.rollouts
        return bool(np.hypot(*(np.asarray(r.start_xy, dtype=float) - self.goal_xy)) <= self.capture_radius_m)

    def after_pickup(self) -> np.ndarray | None:
        """(S, T) True for the rollout points later than the pick-up of the floater being homed on
        (the first point within capture_radius_m of the drifting goal) plus the time to stop from
        the surge there at max_accel_mps2; None when not homing (or no capture radius / braking),
        and None once the pick-up is due (pickup_due): the word of a pick-up reaches the
        controller a few cycles late, meanwhile it would home on the floater's ghost and every
        cycle grant itself a stop that it never makes (a boat ran at 0.6 m/s into the reef behind
        the floater it had caught). From here it brakes with every point counting."""
        if not (self.homing and self.capture_radius_m > 0.0 and self.max_accel_mps2 > 0.0):
            return None
        if self.pickup_due():
            return None
        r = self.rollouts
        reached = self.goal_distance() <= self.capture_radius_m           # (S, T)
        hit = reached.any(axis=1)
        k = np.argmax(reached, axis=1)
        rows = np.arange(r.n_samples)
        stop_t = r.t_s[k] + np.abs(r.surge[rows, k]) / self.max_accel_mps2
        stop_t = np.where(hit, stop_t, np.inf)
        return r.t_s[None, :] > stop_t[:, None]

    def reef_clearance(self) -> tuple[np.ndarray | None, float]:
        """(S, T) hull-to-reef clearance of every rollout point and the current one [m]; (None, inf)
        without a map. Homing, the points after the pick-up and a stop (after_pickup) are +inf:
        a floater next to a bank is caught by a rollout whose straight continuation would reach the
        bank; the boat does not go on, the next cycle plans from the catch."""
        if self.distance_field is None:
            return None, math.inf
        if self._reef is None:
            r = self.rollouts
            c = self.distance_field.lookup(r.xy) - self.hull_radius_m
            done = self.after_pickup()
            if done is not None:
                c = np.where(done, np.inf, c)
            c0 = float(self.distance_field.lookup(r.start_xy)) - self.hull_radius_m
            self._reef = (c, c0)
        return self._reef

    def obstacle_clearance_ahead(self, lookahead_s: float) -> np.ndarray | None:
        """(S, T + E) hull-to-obstacle clearance of every rollout point and of E more points that
        continue each rollout lookahead_s further at its final ground velocity (steps of step_s)
        [m]; None without obstacles. A boat that sits in an obstacle's lane sees it coming before
        the escape is too late."""
        c, _ = self.obstacle_clearance()
        if c is None or lookahead_s <= 0.0:
            return c
        ext = None
        for gap in self._ahead_gaps(lookahead_s):
            ext = gap if ext is None else np.minimum(ext, gap)
        return np.concatenate([c, ext], axis=1)

    def min_obstacle_clearance_ahead(self, lookahead_s: float) -> np.ndarray | None:
        """(S,) the row minimum of obstacle_clearance_ahead (the same values, without building it)."""
        c, _ = self.obstacle_clearance()
        if c is None:
            return None
        low = row_min(c)
        if lookahead_s > 0.0:
            for gap in self._ahead_gaps(lookahead_s, row_min=True):
                np.minimum(low, gap, out=low)
        return low

    def _ahead_gaps(self, lookahead_s: float, row_min: bool = False):
        """Per obstacle: the clearance (S, E) of the continued rollouts (obstacle_clearance_ahead),
        or its row minimum (S,) (the minimum of the distances minus the reach: the same value)."""
        r = self.rollouts
        dt = float(r.t_s[0]) if r.n_steps else 0.1
        e = max(1, int(round(lookahead_s / dt)))
        te = r.t_s[-1] + dt * np.arange(1, e + 1)                       # (E,)
        late = (te - r.t_s[-1])[None, :]
        x = r.xy[:, -1, 0][:, None] + late * r.ground_vel[:, -1, 0][:, None]   # (S, E)
        y = r.xy[:, -1, 1][:, None] + late * r.ground_vel[:, -1, 1][:, None]
        ob = self.obstacles
        pos = ob.at(te)                                                # (E, M, 2)
        reach = ob.radius_m + self.hull_radius_m
        for m in range(len(ob)):
            dx = x - pos[None, :, m, 0]
            dy = y - pos[None, :, m, 1]
            yield (_row_min_hypot(dx, dy) if row_min else np.hypot(dx, dy)) - reach[m]

    def min_obstacle_clearance(self, turned_back: bool = False) -> np.ndarray | None:
        """(S,) the row minimum of obstacle_clearance(turned_back)[0] (the same values: the
        square root of the least squared distance, minus the reach); None without obstacles."""
        if len(self.obstacles) == 0:
            return None
        if turned_back in self._obst_cache:
            return row_min(self._obst_cache[turned_back][0])
        r = self.rollouts
        ob = self.obstacles.turned_back() if turned_back else self.obstacles
        pos = ob.at(r.t_s)                                        # (T, M, 2)
        reach = ob.radius_m + self.hull_radius_m
        low = None
        for m in range(len(ob)):
            dx = r.xy[..., 0] - pos[None, :, m, 0]
            dy = r.xy[..., 1] - pos[None, :, m, 1]
            dx *= dx
            dy *= dy
            dx += dy
            gap = np.sqrt(row_min(dx)) - reach[m]
            low = gap if low is None else np.minimum(low, gap)
        return low

    def obstacle_clearance(self, turned_back: bool = False) -> tuple[np.ndarray | None, float]:
        """(S, T) hull-to-obstacle clearance (min over obstacles, each at the step's time) and the
        current one [m]; (None, inf) without obstacles. turned_back: against every obstacle
        turning back now."""
        if len(self.obstacles) == 0:
            return None, math.inf
        cache = self._obst_cache
        if turned_back not in cache:
            r = self.rollouts
            ob = self.obstacles.turned_back() if turned_back else self.obstacles
            pos = ob.at(r.t_s)                                    # (T, M, 2)
            reach = ob.radius_m + self.hull_radius_m
            c = None
            for m in range(len(ob)):                              # M is small: loop, (S, T) each
                dx = r.xy[..., 0] - pos[None, :, m, 0]
                dy = r.xy[..., 1] - pos[None, :, m, 1]
                dx *= dx
                dy *= dy
                dx += dy
                gap = np.sqrt(dx, out=dx)
                gap -= reach[m]
                c = gap if c is None else np.minimum(c, gap, out=c)
            p0 = ob.at(np.zeros(1))[0]
            c0 = float(np.min(np.hypot(*(r.start_xy - p0).T) - reach))
            cache[turned_back] = (c, c0)
        return cache[turned_back]


@dataclass(frozen=True)
class CriticResult:
    cost: np.ndarray                  # (S,) unweighted, lower is better
    invalid: np.ndarray | None = None  # (S,) True where the rollout must not be used


class Critic(Protocol):
    name: str

    @property
    def weight(self) -> float: ...

    def evaluate(self, ctx: CriticContext) -> CriticResult: ...


def _contact(min_clear: np.ndarray, clear_now: float, margin_m: float) -> np.ndarray:
    """Rollouts (their least clearances (S,)) that come closer than margin_m. When the boat
    already is inside the margin, only rollouts that get closer than it is now count (so it can
    always back out, never creep in)."""
    return min_clear < min(margin_m, clear_now - 1e-3)


def _clearance_cost(min_clear: np.ndarray, range_m: float) -> np.ndarray:
    return 1.0 - np.clip(min_clear, 0.0, range_m) / range_m


# ---------------------------------------------------------------------------------------------
# Critics

class _WeightedCritic:
    """What every critic shares: its frozen settings (``settings_type``, default-built) and weight."""
    settings_type: type

    def __init__(self, settings=None) -> None:
        self.settings = settings if settings is not None else self.settings_type()

    @property
    def weight(self) -> float:
        return self.settings.weight


@dataclass(frozen=True)
class HeadingSettings:
    weight: float = field(default=0.3, metadata=_spec("heading critic weight (paper alpha)", 0.0, 100.0))
    fade_distance_m: float = field(default=0.5, metadata=_spec(
        "heading cost fades to 0 when the rollout passes this close to the goal [m]", 0.0, 10.0))
    use_course: bool = field(default=True, metadata=_spec(
        "score the course over ground (heading + current) instead of the bow heading"))
    course_min_surge_mps: float = field(default=0.2, metadata=_spec(
        "below this surge through the water the course is the current's, not the boat's: score "
        "the bow heading instead [m/s]", 0.0, 10.0))

    def __post_init__(self) -> None:
        _finite_nonneg(self.weight, "weight")
        _finite_nonneg(self.fade_distance_m, "fade_distance_m")
        _finite_nonneg(self.course_min_surge_mps, "course_min_surge_mps")


class HeadingCritic(_WeightedCritic):
    """Paper eq. 8: angle between the end course and the bearing to the goal, divided by pi."""
    name = "heading"

    settings_type = HeadingSettings

    def evaluate(self, ctx: CriticContext) -> CriticResult:
        r = ctx.rollouts
        end = r.xy[:, -1, :]
        to_goal = ctx.goal_at(r.t_s[-1])[None, :] - end
        bearing = np.arctan2(to_goal[:, 1], to_goal[:, 0])
        heading = r.yaw[:, -1]
        if self.settings.use_course:
            g = r.ground_vel[:, -1, :]
            gs = np.hypot(g[:, 0], g[:, 1])
            course = np.arctan2(g[:, 1], g[:, 0])
            # a boat hardly moving through the water goes where the current takes it: its course
            # says nothing about where it points, so score the bow heading then
            moving = (r.surge[:, -1] >= self.settings.course_min_surge_mps) & (gs > 0.05)
            heading = np.where(moving, course, heading)
        diff = np.abs(wrap_angle(bearing - heading))
        cost = diff / np.pi
        fade = self.settings.fade_distance_m
        if fade > 0.0:
            # a rollout that passes the goal has done its job: its end heading does not matter
            closest = ctx.closest_goal_distance()
            cost = cost * np.minimum(closest / fade, 1.0)
        return CriticResult(cost)


@dataclass(frozen=True)
class ClearanceSettings:
    weight: float = field(default=0.3, metadata=_spec("clearance critic weight (paper beta)", 0.0, 100.0))
    range_m: float = field(default=1.0, metadata=_spec(
        "clearance beyond which the cost is 0 [m]", 0.01, 100.0))
    contact_margin_m: float = field(default=0.05, metadata=_spec(
        "a rollout closer than this (hull to obstacle) is a collision [m]", 0.0, 10.0))

    def __post_init__(self) -> None:
        _finite_nonneg(self.weight, "weight")
        _positive(self.range_m, "range_m")
        _finite_nonneg(self.contact_margin_m, "contact_margin_m")


class _ClearanceCritic(_WeightedCritic):
    name = "clearance"
    _source: Callable[[CriticContext], tuple[np.ndarray | None, float]]

    settings_type = ClearanceSettings

    def _min_clearance(self, ctx: CriticContext) -> tuple[np.ndarray | None, float]:
        """(S,) the least clearance of every rollout (None: nothing to clear) and the current one."""
        clear, now = type(self)._source(ctx)
        return (None if clear is None else row_min(clear)), now

    def evaluate(self, ctx: CriticContext) -> CriticResult:
        low, now = self._min_clearance(ctx)
        n = ctx.rollouts.n_samples
        if low is None:
            return CriticResult(np.zeros(n), np.zeros(n, dtype=bool))
        invalid = _contact(low, now, self.settings.contact_margin_m)
        return CriticResult(_clearance_cost(low, self._range_m(ctx)), invalid)

    def _range_m(self, ctx: CriticContext) -> float:
        return self.settings.range_m


@dataclass(frozen=True)
class ReefClearanceSettings(ClearanceSettings):
    homing_range_m: float = field(default=0.3, metadata=_spec(
        "while homing on a floater the cost is 0 beyond this clearance instead of range_m: floaters "
        "drift along reefs and banks, and the full range turns the boat away from one it is about "
        "to pick up (the contact check still applies) [m]", 0.01, 100.0))

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive(self.homing_range_m, "homing_range_m")


class ReefClearanceCritic(_ClearanceCritic):
    """Static reefs and banks through the signed distance field, hull radius subtracted; a shorter
    range (homing_range_m) while homing on a floater."""
    name = "reef"
    _source = CriticContext.reef_clearance

    settings_type = ReefClearanceSettings

    def _range_m(self, ctx: CriticContext) -> float:
        return self.settings.homing_range_m if ctx.homing else self.settings.range_m


@dataclass(frozen=True)
class ObstacleClearanceSettings(ClearanceSettings):
    lookahead_s: float = field(default=3.0, metadata=_spec(
        "the check continues each rollout this much longer at its final ground velocity, so an "
        "obstacle closing in just beyond the horizon is seen (0 = the horizon only) [s]", 0.0, 60.0))
    turn_back_check: bool = field(default=True, metadata=_spec(
        "the contact check also assumes every obstacle may turn back now (a shuttle reversing at "
        "the end of its lane, a boat changing course), over the horizon: the boat keeps the room to "
        "stop or turn away behind an obstacle it follows; the cost is the constant-velocity "
        "prediction's"))

    def __post_init__(self) -> None:
        super().__post_init__()
        _finite_nonneg(self.lookahead_s, "lookahead_s")


class ObstacleClearanceCritic(_ClearanceCritic):
    """Moving obstacles, each predicted at every rollout step (disc-disc), and lookahead_s beyond
    the horizon with the rollout continued at its final ground velocity; with turn_back_check the
    contact check is made against the obstacles turning back now as well."""
    name = "obstacles"
    _source = CriticContext.obstacle_clearance

    settings_type = ObstacleClearanceSettings

    def _min_clearance(self, ctx: CriticContext) -> tuple[np.ndarray | None, float]:
        now = ctx.obstacle_clearance()[1]
        if self.settings.lookahead_s > 0.0:
            return ctx.min_obstacle_clearance_ahead(self.settings.lookahead_s), now
        return ctx.min_obstacle_clearance(), now

    def evaluate(self, ctx: CriticContext) -> CriticResult:
        res = super().evaluate(ctx)
        if not self.settings.turn_back_check or len(ctx.obstacles) == 0:
            return res
        back, now = ctx.min_obstacle_clearance(True), ctx.obstacle_clearance()[1]   # over the horizon (the cycle re-plans)
        return CriticResult(res.cost, res.invalid | _contact(back, now, self.settings.contact_margin_m))


@dataclass(frozen=True)
class PathSettings:
    weight: float = field(default=0.4, metadata=_spec("path distance critic weight", 0.0, 100.0))
    scale_m: float = field(default=1.0, metadata=_spec(
        "mean distance to the path that costs 1 [m]", 0.01, 100.0))
    points: int = field(default=6, metadata=_spec(
        "rollout points (evenly spaced, end included) measured against the path", 1, 100))

    def __post_init__(self) -> None:
        _finite_nonneg(self.weight, "weight")
        _positive(self.scale_m, "scale_m")
        _require(self.points >= 1, "points", f"must be >= 1, got {self.points}")


def crop_polyline(poly: np.ndarray, center, radius_m: float) -> np.ndarray:
    """The stretch of poly whose vertices lie within radius_m of center, with one more vertex on
    each side (so segments crossing the circle stay); the nearest vertex's neighbourhood when no
    vertex is that close."""
    poly = np.asarray(poly, dtype=float)
    if len(poly) <= 2:
        return poly
    d = np.hypot(poly[:, 0] - center[0], poly[:, 1] - center[1])
    near = np.flatnonzero(d <= radius_m)
    if near.size == 0:
        k = int(np.argmin(d))
        lo, hi = k, k
    else:
        lo, hi = int(near[0]), int(near[-1])
    return poly[max(lo - 1, 0):min(hi + 2, len(poly))]


class PathDistanceCritic(_WeightedCritic):
    """Paper eq. 9 in spirit: keeps the rollout near the global path (current segment)."""
    name = "path"

    settings_type = PathSettings

    def evaluate(self, ctx: CriticContext) -> CriticResult:
        r = ctx.rollouts
        if ctx.path_xy is None:
            return CriticResult(np.zeros(r.n_samples))
        k = min(self.settings.points, r.n_steps)
        idx = np.unique(np.linspace(r.n_steps - 1, 0, k).round().astype(int))
        reach = ctx.max_speed_mps * float(r.t_s[-1]) + self.settings.scale_m
        path = crop_polyline(ctx.path_xy, r.start_xy, reach)
        d = point_polyline_distance(r.xy[:, idx, :], path)   # (S, k)
        return CriticResult(np.minimum(d.mean(axis=1) / self.settings.scale_m, 1.0))


@dataclass(frozen=True)
class VelocitySettings:
    weight: float = field(default=0.4, metadata=_spec("velocity critic weight (paper gamma)", 0.0, 100.0))

    def __post_init__(self) -> None:
        _finite_nonneg(self.weight, "weight")


class VelocityCritic(_WeightedCritic):
    """Paper eq. 10, (v_max - v) / v, made finite at v = 0 by dividing by v_max instead."""
    name = "velocity"

    settings_type = VelocitySettings

    def evaluate(self, ctx: CriticContext) -> CriticResult:
        vmax = max(ctx.max_speed_mps, 1e-6)
        v = ctx.rollouts.v_cmd
        return CriticResult(np.clip((vmax - v) / vmax, 0.0, 1.0))


@dataclass(frozen=True)
class ApfSettings:
    weight: float = field(default=1.0, metadata=_spec("APF repulsion critic weight", 0.0, 100.0))
    safety_distance_m: float = field(default=0.75, metadata=_spec(
        "repulsion range rho0 (paper gamma = 0.75), hull-to-obstacle clearance [m]", 0.01, 10.0))
    eta: float = field(default=0.5, metadata=_spec(
        "repulsion coefficient eta of eq. 4 (paper Table 3: k_rep = 1/2) [m^2]", 0.0, 100.0))
    min_distance_m: float = field(default=0.05, metadata=_spec(
        "clearances below this count as this (bounds the repulsion) [m]", 0.001, 10.0))
    include_obstacles: bool = field(default=True, metadata=_spec(
        "repel from moving obstacles too, not only reefs"))
    homing_safety_distance_m: float = field(default=0.3, metadata=_spec(
        "repulsion range from reefs while homing on a floater: floaters drift along reefs, closer "
        "than the safety distance, and a full-range barrier would hold the boat off them (the "
        "reef critic's contact check still applies) [m]", 0.01, 10.0))

    def __post_init__(self) -> None:
        _finite_nonneg(self.weight, "weight")
        _positive(self.safety_distance_m, "safety_distance_m")
        _finite_nonneg(self.eta, "eta")
        _positive(self.min_distance_m, "min_distance_m")
        _require(self.min_distance_m < self.safety_distance_m, "min_distance_m",
                 f"must be < safety_distance_m ({self.safety_distance_m}), got {self.min_distance_m}")
        _positive(self.homing_safety_distance_m, "homing_safety_distance_m")
        _require(self.min_distance_m < self.homing_safety_distance_m, "min_distance_m",
                 f"must be < homing_safety_distance_m ({self.homing_safety_distance_m}), got {self.min_distance_m}")


def apf_repulsion(rho: np.ndarray, rho0: float, eta: float, rho_min: float) -> np.ndarray:
    """Paper eq. 4: 1/2 eta (1/rho - 1/rho0)^2 for rho < rho0, else 0; rho clamped to >= rho_min."""
    r = np.maximum(np.asarray(rho, dtype=float), rho_min)
    u = 1.0 / r - 1.0 / rho0
    return np.where(r < rho0, 0.5 * eta * u * u, 0.0)


class ApfCritic(_WeightedCritic):
    """Paper eq. 4 (section 3.3) with the safety distance gamma: repulsion from reefs and
    obstacles, summed over the rollout steps as in the paper's Table 4 (fit = fit + Frep), i.e.
    the mean over the steps, each step taking its nearest source."""
    name = "apf"

    settings_type = ApfSettings

    def evaluate(self, ctx: CriticContext) -> CriticResult:
        s = self.settings
        rc = ctx.reef_clearance()[0]
        oc = ctx.obstacle_clearance()[0] if s.include_obstacles else None
        if rc is None and oc is None:
            return CriticResult(np.zeros(ctx.rollouts.n_samples))
        u = 0.0
        if rc is not None:
            rho0 = s.homing_safety_distance_m if ctx.homing else s.safety_distance_m
            u = apf_repulsion(rc, rho0, s.eta, s.min_distance_m)
        if oc is not None:       # each step takes its nearest source
            u = np.maximum(u, apf_repulsion(oc, s.safety_distance_m, s.eta, s.min_distance_m))
        return CriticResult(u.mean(axis=1))


@dataclass(frozen=True)
class GoalProgressSettings:
    weight: float = field(default=1.0, metadata=_spec("goal progress critic weight", 0.0, 100.0))
    use_closest_approach: bool = field(default=True, metadata=_spec(
        "score the closest approach to the goal over the rollout (true) or its end point (false)"))

    def __post_init__(self) -> None:
        _finite_nonneg(self.weight, "weight")


class GoalProgressCritic(_WeightedCritic):
    """Distance to the local goal after the rollout, relative to the reach of the horizon:
    0 = gained the full max_speed * horizon, 1 = lost it."""
    name = "progress"

    settings_type = GoalProgressSettings

    def evaluate(self, ctx: CriticContext) -> CriticResult:
        r = ctx.rollouts
        g = ctx.goal_xy
        gd = ctx.goal_distance()
        d = ctx.closest_goal_distance() if self.settings.use_closest_approach else gd[:, -1]
        d0 = float(np.hypot(*(r.start_xy - g)))
        reach = max(ctx.max_speed_mps * float(r.t_s[-1]), 1e-6)
        return CriticResult(np.clip((d - (d0 - reach)) / (2.0 * reach), 0.0, 1.0))


@dataclass(frozen=True)
class TwirlingSettings:
    weight: float = field(default=0.05, metadata=_spec("yaw-rate damping critic weight", 0.0, 100.0))

    def __post_init__(self) -> None:
        _finite_nonneg(self.weight, "weight")


class TwirlingCritic(_WeightedCritic):
    """|w| / w_max: prefers straight motion among otherwise equal samples (Nav2 Twirling)."""
    name = "twirling"

    settings_type = TwirlingSettings

    def evaluate(self, ctx: CriticContext) -> CriticResult:
        wmax = max(ctx.max_yaw_rate_radps, 1e-6)
        return CriticResult(np.clip(np.abs(ctx.rollouts.w_cmd) / wmax, 0.0, 1.0))


# name -> (critic class, settings class): the node binds each settings class to "critics.<name>."
CRITIC_TYPES: dict[str, tuple[type, type]] = {
    HeadingCritic.name: (HeadingCritic, HeadingSettings),
    ReefClearanceCritic.name: (ReefClearanceCritic, ReefClearanceSettings),
    ObstacleClearanceCritic.name: (ObstacleClearanceCritic, ObstacleClearanceSettings),
    PathDistanceCritic.name: (PathDistanceCritic, PathSettings),
    VelocityCritic.name: (VelocityCritic, VelocitySettings),
    ApfCritic.name: (ApfCritic, ApfSettings),
    GoalProgressCritic.name: (GoalProgressCritic, GoalProgressSettings),
    TwirlingCritic.name: (TwirlingCritic, TwirlingSettings),
}


def default_critics(overrides: dict[str, object] | None = None) -> list:
    """One critic of every type, with settings from `overrides` (name -> settings instance)."""
    overrides = overrides or {}
    out = []
    for name, (cls, scls) in CRITIC_TYPES.items():
        out.append(cls(overrides.get(name, scls())))
    return out
