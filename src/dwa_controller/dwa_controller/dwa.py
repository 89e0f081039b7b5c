"""Dynamic-window local planner core (pure numpy), paper section 3.4.

One control cycle (:meth:`DwaPlanner.plan`):

1. dynamic window around the boat's current (v, w): what the accelerations reach within
   ``window_time_s``, intersected with the limits (no reversing by default) and the speed cap
   (homing / final approach from the segment manager; a lower top speed while the goal is far off
   the bow, so the boat turns tightly before it speeds up);
2. ``v_samples x w_samples`` commands sampled in it;
3. every command rolled forward over ``horizon_s`` in ``step_s`` steps, all samples and steps at
   once: surge and yaw rate approach the command limited by the accelerations ("ramp"), or jump to
   it ("instant"); with "ramp" the yaw rate is held for ``yaw_rate_hold_s`` and then straightens out (the
   controller re-plans every cycle, so a sharp turn is followed by a straight run, not a full
   circle: this lets the critics prefer turning hard first over sweeping wide arcs); with
   ``constant_arcs_too`` every (v, w) is also rolled out as the classic constant arc, so long
   evasive turns stay available to the collision check; the ground velocity is R(yaw) [v, 0] + current, the current being the
   estimated surface flow at the boat (``at_boat``) or at every rollout point (``along_rollout``,
   two passes); this is the paper's eq. 6 with the water's drift added;
4. every critic (critics.py) scores every rollout; colliding rollouts are invalid; the total is
   sum(weight * normalised cost) (eq. 7, with the normalisation across samples chosen by
   ``normalization``); the valid sample with the lowest total wins. With the local goal more than
   ``turn_commit_rad`` off the bow the boat turns to the goal's side (``turn_side``): samples that
   turn it the other way are dropped while another is valid (the critics, looking 3 s ahead,
   otherwise rate a 270-degree turn the long way about as well as the short one, and once the boat
   is turning the window keeps it turning). When every sample is invalid
   the result is ``blocked``, and the boat does not hold still (on moving water the current would
   carry it into the reef; a moving obstacle would run into it): it takes the least-bad sample
   (``evading``): when only moving obstacles block, the reef-safe one with the largest clearance
   from them; otherwise the one whose first contact comes latest. Escape commands beyond the
   window (the whole speed and yaw-rate range, astern down to ``evade_reverse_speed_mps`` where
   the vehicle can back away) are scored too; a collision-free one among them wins by the
   critics' total.

Frames: map ENU [m], yaw from east CCW [rad]; commands are base_link FLU (v forward through the
water, w CCW).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .costmap import DistanceField, GridCurrent
from asv_common.geometry import wrap_angle
from asv_common.spec import require as _require
from asv_common.spec import spec as _spec

from .critics import CriticContext, ObstacleSet, Rollouts, row_min

Current = Callable[[np.ndarray], np.ndarray] | np.ndarray | Sequence[float] | None

VELOCITY_RESPONSES = ("ramp", "instant")
CURRENT_MODES = ("at_boat", "along_rollout")
NORMALIZATIONS = ("none", "max", "minmax")


@dataclass(frozen=True)
class DwaSettings:
    """Dynamic window, sampling and rollout settings (node parameters without prefix)."""
    max_speed_mps: float = field(default=0.8, metadata=_spec("max surge speed through the water [m/s] (paper 0.8)", 0.0, 10.0))
    min_speed_mps: float = field(default=0.0, metadata=_spec("min surge speed [m/s]; < 0 allows reversing", -10.0, 10.0))
    max_accel_mps2: float = field(default=0.8, metadata=_spec("max surge acceleration [m/s^2] (paper 0.8)", 0.0, 20.0))
    max_yaw_rate_radps: float = field(default=1.0, metadata=_spec("max yaw rate [rad/s]", 0.0, 10.0))
    max_yaw_accel_radps2: float = field(default=2.0, metadata=_spec("max yaw acceleration [rad/s^2]", 0.0, 50.0))
    window_time_s: float = field(default=0.25, metadata=_spec(
        "the dynamic window spans what the accelerations reach within this time [s]", 0.01, 10.0))
    v_samples: int = field(default=11, metadata=_spec("surge samples in the window", 1, 1000))
    w_samples: int = field(default=21, metadata=_spec("yaw-rate samples in the window", 1, 1000))
    horizon_s: float = field(default=3.0, metadata=_spec("rollout horizon [s]", 0.05, 60.0))
    yaw_rate_hold_s: float = field(default=1.0, metadata=_spec(
        "ramp rollouts hold the commanded yaw rate this long, then straighten (yaw accel limited); "
        "0 = hold it over the whole horizon (classic DWA) [s]", 0.0, 60.0))
    constant_arcs_too: bool = field(default=True, metadata=_spec(
        "with yaw_rate_hold_s > 0, also score every (v, w) as a classic constant arc (twice the "
        "rollouts; the evasive long turns stay available)"))
    step_s: float = field(default=0.1, metadata=_spec("rollout step [s]", 0.005, 5.0))
    hull_radius_m: float = field(default=0.25, metadata=_spec("hull radius (disc) [m]", 0.0, 10.0))
    capture_radius_m: float = field(default=0.35, metadata=_spec(
        "homing: the boat picks a floater up within this distance of its centre; a rollout's points "
        "later than the pick-up plus a stop (surge / max_accel_mps2) do not count against reefs and "
        "banks (the next cycle plans the way on). 0 = every point counts [m]", 0.0, 10.0))
    turn_slowdown_start_rad: float = field(default=0.6, metadata=_spec(
        "bow-to-goal angle above which the top speed is lowered (turn before going fast) [rad]", 0.0, 3.2))
    turn_slowdown_full_rad: float = field(default=1.4, metadata=_spec(
        "bow-to-goal angle at which the top speed is down to turn_speed_mps [rad]", 0.0, 3.2))
    turn_speed_mps: float = field(default=0.35, metadata=_spec(
        "top speed while the goal is far off the bow [m/s]", 0.0, 10.0))
    turn_commit_rad: float = field(default=1.2, metadata=_spec(
        "bow-to-goal angle above which the boat turns towards the goal's side: samples whose "
        "yaw-rate command turns it away are dropped while any other is valid (near a half turn "
        "the side it is turning to counts); >= pi = off [rad]", 0.0, 4.0))
    turn_commit_min_radps: float = field(default=0.0, metadata=_spec(
        "with moving obstacles about, the goal's side binds only while its best sample turns the boat "
        "at least this fast that way (or the window cannot turn it that way yet): an obstacle on that "
        "side that leaves only straight on, away from the goal, frees the choice; 0 = off, the side "
        "always binds (0.1 measured even on the mission bench: 67 against 68 of 80, see "
        "commitment_binds) [rad/s]", 0.0, 10.0))
    velocity_response: str = field(default="ramp", metadata=_spec(
        "rollout velocity model: ramp (acceleration-limited approach to the command) or instant"))
    current_mode: str = field(default="along_rollout", metadata=_spec(
        "where the current is looked up: at_boat (once) or along_rollout (every point)"))
    evade_reverse_speed_mps: float = field(default=0.0, metadata=_spec(
        "blocked (every sample meets a reef or a moving obstacle), the least-bad sample is also "
        "sought among escape commands beyond the window: from this astern speed (0 = none) to full "
        "ahead over the whole yaw-rate range (the ramp rollouts model the acceleration). Keep 0 "
        "behind ArduPilot Rover: GUIDED velocity control cannot go astern (the bridge clamps it to "
        "0), and a boat that planned to back away would stop and drift instead [m/s]", 0.0, 10.0))
    normalization: str = field(default="none", metadata=_spec(
        "per-critic normalisation across the valid samples before weighting (the paper's "
        "smoothing sigma): none, max (divide by the max) or minmax"))

    def __post_init__(self) -> None:
        for name in ("max_speed_mps", "max_accel_mps2", "max_yaw_rate_radps", "max_yaw_accel_radps2",
                     "window_time_s", "horizon_s", "step_s"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        _require(math.isfinite(self.min_speed_mps) and self.min_speed_mps < self.max_speed_mps,
                 "min_speed_mps", f"must be finite and < max_speed_mps ({self.max_speed_mps}), "
                 f"got {self.min_speed_mps}")
        _require(math.isfinite(self.hull_radius_m) and self.hull_radius_m >= 0.0, "hull_radius_m",
                 f"must be finite and >= 0, got {self.hull_radius_m}")
        _require(math.isfinite(self.capture_radius_m) and self.capture_radius_m >= 0.0, "capture_radius_m",
                 f"must be finite and >= 0, got {self.capture_radius_m}")
        _require(math.isfinite(self.turn_slowdown_start_rad) and
                 0.0 <= self.turn_slowdown_start_rad < self.turn_slowdown_full_rad,
                 "turn_slowdown_start_rad", f"must be in [0, turn_slowdown_full_rad "
                 f"({self.turn_slowdown_full_rad})), got {self.turn_slowdown_start_rad}")
        _require(math.isfinite(self.turn_slowdown_full_rad), "turn_slowdown_full_rad",
                 f"must be finite, got {self.turn_slowdown_full_rad}")
        _require(math.isfinite(self.turn_speed_mps) and self.turn_speed_mps >= 0.0, "turn_speed_mps",
                 f"must be finite and >= 0, got {self.turn_speed_mps}")
        _require(math.isfinite(self.turn_commit_rad) and self.turn_commit_rad >= 0.0, "turn_commit_rad",
                 f"must be finite and >= 0, got {self.turn_commit_rad}")
        _require(math.isfinite(self.turn_commit_min_radps) and self.turn_commit_min_radps >= 0.0,
                 "turn_commit_min_radps", f"must be finite and >= 0, got {self.turn_commit_min_radps}")
        _require(math.isfinite(self.evade_reverse_speed_mps) and self.evade_reverse_speed_mps >= 0.0,
                 "evade_reverse_speed_mps", f"must be finite and >= 0, got {self.evade_reverse_speed_mps}")
        _require(self.v_samples >= 1, "v_samples", f"must be >= 1, got {self.v_samples}")
        _require(self.w_samples >= 1, "w_samples", f"must be >= 1, got {self.w_samples}")
        _require(self.step_s <= self.horizon_s, "step_s",
                 f"must be <= horizon_s ({self.horizon_s}), got {self.step_s}")
        _require(self.velocity_response in VELOCITY_RESPONSES, "velocity_response",
                 f"must be one of {VELOCITY_RESPONSES}, got {self.velocity_response!r}")
        _require(self.current_mode in CURRENT_MODES, "current_mode",
                 f"must be one of {CURRENT_MODES}, got {self.current_mode!r}")
        _require(self.normalization in NORMALIZATIONS, "normalization",
                 f"must be one of {NORMALIZATIONS}, got {self.normalization!r}")

    @property
    def n_steps(self) -> int:
        return max(1, int(round(self.horizon_s / self.step_s)))

    @property
    def n_samples(self) -> int:
        """Rollouts per cycle: every window sample, twice when constant arcs are scored too."""
        n = self.v_samples * self.w_samples
        dual = self.velocity_response == "ramp" and 0.0 < self.yaw_rate_hold_s < self.horizon_s \
            and self.constant_arcs_too
        return 2 * n if dual else n


@dataclass(frozen=True)
class BoatState:
    """Pose (map ENU) and velocity through the water (base_link FLU)."""
    x: float
    y: float
    yaw: float        # [rad] from east, CCW
    v: float = 0.0    # surge through the water [m/s]
    w: float = 0.0    # yaw rate, CCW [rad/s]

    def finite(self) -> bool:
        return all(math.isfinite(q) for q in (self.x, self.y, self.yaw, self.v, self.w))


@dataclass(frozen=True)
class Window:
    v_min: float
    v_max: float
    w_min: float
    w_max: float


def dynamic_window(s: DwaSettings, v0: float, w0: float, speed_cap_mps: float | None = None) -> Window:
    """Velocities reachable from (v0, w0) within window_time_s, inside the limits. The measured
    velocity is clamped into the limits first. speed_cap_mps lowers the top speed (homing,
    final approach); a boat faster than the cap gets the slowest speed it can reach."""
    v0 = float(np.clip(v0, s.min_speed_mps, s.max_speed_mps))
    w0 = float(np.clip(w0, -s.max_yaw_rate_radps, s.max_yaw_rate_radps))
    dv = s.max_accel_mps2 * s.window_time_s
    dw = s.max_yaw_accel_radps2 * s.window_time_s
    v_lo = max(s.min_speed_mps, v0 - dv)
    v_hi = min(s.max_speed_mps, v0 + dv)
    if speed_cap_mps is not None and math.isfinite(speed_cap_mps):
        v_hi = max(v_lo, min(v_hi, max(speed_cap_mps, s.min_speed_mps)))
    w_lo = max(-s.max_yaw_rate_radps, w0 - dw)
    w_hi = min(s.max_yaw_rate_radps, w0 + dw)
    return Window(v_lo, v_hi, w_lo, w_hi)


def bow_to_goal_rad(state: BoatState, goal_xy) -> float | None:
    """The bearing of the local goal from the bow, CCW in [-pi, pi) [rad]; None when the goal is
    within half a metre (its bearing is meaningless there)."""
    dx, dy = float(goal_xy[0]) - state.x, float(goal_xy[1]) - state.y
    if math.hypot(dx, dy) < 0.5:
        return None
    return wrap_angle(math.atan2(dy, dx) - state.yaw)


def turn_speed_cap(s: DwaSettings, state: BoatState, goal_xy) -> float | None:
    """Top speed while the local goal is far off the bow: full speed below
    turn_slowdown_start_rad, turn_speed_mps beyond turn_slowdown_full_rad, linear between (so the
    boat turns on a tight circle first instead of sweeping wide at speed). None when the goal is
    within half a metre (its bearing is meaningless there)."""
    off = bow_to_goal_rad(state, goal_xy)
    if off is None:
        return None
    f = (abs(off) - s.turn_slowdown_start_rad) / (s.turn_slowdown_full_rad - s.turn_slowdown_start_rad)
    f = min(max(f, 0.0), 1.0)
    if f <= 0.0:
        return None
    top = max(s.turn_speed_mps, s.min_speed_mps)
    return s.max_speed_mps + f * (top - s.max_speed_mps)


def turn_side(s: DwaSettings, state: BoatState, goal_xy) -> int:
    """The side the boat must turn to (+1 left, -1 right), 0 when free to choose: the local goal
    is within turn_commit_rad of the bow, or within half a metre. Near a half turn (the goal
    within 0.3 rad of dead astern) the side it is already turning to."""
    err = bow_to_goal_rad(state, goal_xy)
    if err is None or abs(err) <= s.turn_commit_rad:
        return 0
    if abs(err) > math.pi - 0.3 and abs(state.w) > 0.05:
        return 1 if state.w > 0.0 else -1
    return 1 if err > 0.0 else -1


def commitment_binds(s: DwaSettings, total: np.ndarray, w: np.ndarray, side: int, moving_obstacles: bool) -> bool:
    """Does the goal's side (turn_side) bind this cycle? Not when moving obstacles are about, the
    window can turn the boat to that side at turn_commit_min_radps (> 0) or more, and yet the best
    of the samples the side keeps does not: what the side then leaves is straight on, away from the
    goal, beside an obstacle that fills the goal's side (traced: accelerating seed 8, 8 s east at
    the turn speed with the floater behind-left and the eastbound obstacle beside the boat's left;
    freed, the boat turns right, away from the obstacle, and that run is cleaned).

    Off by default (turn_commit_min_radps = 0). Measured at 0.1 rad/s on the lockstep mission bench
    (field/improved, the paper's eight scenarios, seeds 0-9): 67 against 68 of 80 succeeded (4 runs
    gained, 5 lost), the least obstacle clearance 0.023 m against 0.046 m."""
    if side == 0:
        return False
    if not moving_obstacles or w.size == 0 or s.turn_commit_min_radps <= 0.0:
        return True
    turning = side * w >= s.turn_commit_min_radps - 1e-9
    if not bool(np.any(turning)):
        return True                                     # the window cannot turn it that way yet
    return bool(turning[int(np.argmin(_committed(total, w, side)))])


def _committed(total: np.ndarray, w: np.ndarray, side: int) -> np.ndarray:
    """The totals with the samples that turn away from side dropped (while the boat still turns
    the other way, all but those of the window's edge on side: the hardest turn back), while any
    other is valid."""
    if side == 0 or w.size == 0:
        return total
    edge = min(0.0, side * float(w.max() if side > 0 else w.min()))
    kept = np.where(side * w >= edge - 1e-9, total, np.inf)
    return kept if bool(np.any(np.isfinite(kept))) else total


def sample_window(s: DwaSettings, win: Window) -> tuple[np.ndarray, np.ndarray]:
    """v_samples x w_samples commands spanning the window (edges included) -> v (S,), w (S,)."""
    vs = np.linspace(win.v_min, win.v_max, s.v_samples) if s.v_samples > 1 else np.array([win.v_max])
    ws = np.linspace(win.w_min, win.w_max, s.w_samples) if s.w_samples > 1 else \
        np.array([float(np.clip(0.0, win.w_min, win.w_max))])
    return np.repeat(vs, ws.size), np.tile(ws, vs.size)      # (the ravelled "ij" meshgrid)


def as_current_fn(current: Current) -> Callable[[np.ndarray], np.ndarray] | None:
    if current is None:
        return None
    if callable(current):
        return current
    c = np.asarray(current, dtype=float).reshape(2)
    if not np.all(np.isfinite(c)):
        raise ValueError(f"current must be finite, got {c}")
    return lambda xy: np.broadcast_to(c, np.shape(xy)).copy()


def _distinct_rows(*keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices of the distinct combinations of keys (each (S,)) and the row of every sample
    in them -> (one index of each distinct combination (U,), row of every sample (S,))."""
    order = np.lexsort(keys)
    new = np.zeros(order.size, dtype=bool)
    new[:1] = True
    for k in keys:
        ks = k[order]
        new[1:] |= ks[1:] != ks[:-1]
    row = np.empty(order.size, dtype=np.intp)
    row[order] = np.cumsum(new) - 1
    return order[new], row


def _surge_profiles(s: DwaSettings, v0: float, v_cmd: np.ndarray, t_mid: np.ndarray) -> np.ndarray:
    """(U, T) surge through the water during each step for every command v_cmd (U,)."""
    if s.velocity_response == "ramp":
        a = s.max_accel_mps2 * t_mid
        return v0 + np.minimum(np.maximum(v_cmd[:, None] - v0, -a), a)
    return np.repeat(v_cmd[:, None], t_mid.size, axis=1)


def _yaw_rate_profiles(s: DwaSettings, w0: float, w_cmd: np.ndarray, hold: np.ndarray | None,
                       t_mid: np.ndarray) -> np.ndarray:
    """(U, T) yaw rate during each step for every command w_cmd (U,) held hold (U,) seconds."""
    if s.velocity_response != "ramp":
        return np.repeat(w_cmd[:, None], t_mid.size, axis=1)
    aw = s.max_yaw_accel_radps2 * t_mid
    yaw_rate = w0 + np.minimum(np.maximum(w_cmd[:, None] - w0, -aw), aw)
    if hold is not None:
        # after its hold the yaw rate returns to 0 at the yaw acceleration limit
        hold = hold.reshape(-1, 1)                                            # (U, 1)
        aw_h = s.max_yaw_accel_radps2 * np.minimum(hold, s.horizon_s)
        w_h = w0 + np.minimum(np.maximum(w_cmd[:, None] - w0, -aw_h), aw_h)  # at the end of the hold
        late = np.maximum(t_mid[None, :] - hold, 0.0) * s.max_yaw_accel_radps2
        after = w_h - np.minimum(np.maximum(w_h, -late), late)
        yaw_rate = np.where(t_mid[None, :] > hold, after, yaw_rate)
    return yaw_rate


def _positions(vel: np.ndarray, dt: float, x0: float, midpoints: bool = False) -> np.ndarray:
    """(S, T) one coordinate at the end (or the middle) of every step from the velocity during
    each step (S, T), starting at x0. The running sum is np.cumsum's along the steps (the same
    additions in the same order), taken one step at a time over the transposed copy: numpy's
    cumsum sets a loop up for every one of the S short rows, which costs twice as much."""
    steps = np.ascontiguousarray((vel * dt).T)                 # (T, S)
    for k in range(1, len(steps)):
        steps[k] += steps[k - 1]
    p = steps.T
    if midpoints:
        p -= (0.5 * dt) * vel
    p += x0
    return p


def rollout(s: DwaSettings, state: BoatState, v_cmd: np.ndarray, w_cmd: np.ndarray,
            current: Current = None, hold_s: np.ndarray | None = None) -> Rollouts:
    """Forward-simulate every (v, w) command over the horizon, vectorised over samples x steps.
    hold_s (S,) (ramp response only): how long each rollout holds its yaw rate before it
    straightens out (inf = a constant arc); None = every rollout a constant arc.

    The surge depends on v alone and the heading on (w, hold) alone: both are computed once per
    distinct value (11 surge and 42 heading profiles for the 462 default samples) and gathered;
    only the positions (and the current along them) are computed per sample."""
    v_cmd = np.asarray(v_cmd, dtype=float)
    w_cmd = np.asarray(w_cmd, dtype=float)
    T = s.n_steps
    dt = s.step_s
    t_end = dt * np.arange(1, T + 1)
    t_mid = t_end - 0.5 * dt
    v0 = min(max(float(state.v), min(s.min_speed_mps, 0.0)), s.max_speed_mps)
    w0 = min(max(float(state.w), -s.max_yaw_rate_radps), s.max_yaw_rate_radps)
    hold = None if hold_s is None or s.velocity_response != "ramp" else \
        np.broadcast_to(np.asarray(hold_s, dtype=float).reshape(-1), v_cmd.shape)
    v_first, v_row = _distinct_rows(v_cmd)
    surge = _surge_profiles(s, v0, v_cmd[v_first], t_mid).take(v_row, axis=0)    # (S, T) during each step
    w_first, w_row = _distinct_rows(w_cmd) if hold is None else _distinct_rows(w_cmd, hold)
    yaw_rate = _yaw_rate_profiles(s, w0, w_cmd[w_first], None if hold is None else hold[w_first], t_mid)
    yaw_end = np.cumsum(yaw_rate * dt, axis=1)
    yaw_end += state.yaw
    yaw_mid = yaw_end - (0.5 * dt) * yaw_rate
    # east and north components as separate (S, T) arrays (contiguous along the steps)
    gx = surge * np.cos(yaw_mid).take(w_row, axis=0)          # ground velocity during each step
    gy = surge * np.sin(yaw_mid).take(w_row, axis=0)
    yaw_end = yaw_end.take(w_row, axis=0)
    start = np.array([state.x, state.y], dtype=float)
    fn = as_current_fn(current)
    if fn is not None:
        c0 = np.asarray(fn(start), dtype=float).reshape(2)
        if s.current_mode == "along_rollout" and not getattr(current, "uniform", False):
            # second pass: the current at the first pass's step midpoints
            mid = [_positions(g + c, dt, x0, midpoints=True) for g, c, x0 in ((gx, c0[0], start[0]), (gy, c0[1], start[1]))]
            if isinstance(current, GridCurrent):
                cu, cv = current.components(*mid)
            else:
                cur = np.asarray(fn(np.stack(mid, axis=-1)), dtype=float)
                cu, cv = cur[..., 0], cur[..., 1]
            gx += cu
            gy += cv
        else:
            gx += c0[0]
            gy += c0[1]
    xy = np.stack([_positions(gx, dt, start[0]), _positions(gy, dt, start[1])], axis=-1)
    ground = np.stack([gx, gy], axis=-1)
    return Rollouts(v_cmd=v_cmd, w_cmd=w_cmd, t_s=t_end, xy=xy, yaw=yaw_end, surge=np.asarray(surge),
                    ground_vel=ground, start_xy=start, start_yaw=float(state.yaw))


def hold_threatened(s: DwaSettings, xy, obstacles: ObstacleSet | None, margin_m: float) -> bool:
    """True when a moving obstacle, predicted over the horizon, would come within margin_m of a
    boat holding still at xy (hull to obstacle disc): holding is then not safe."""
    if obstacles is None or len(obstacles) == 0:
        return False
    t = s.step_s * np.arange(0, s.n_steps + 1)
    pos = obstacles.at(t)                                              # (T+1, M, 2)
    d = np.hypot(pos[..., 0] - float(xy[0]), pos[..., 1] - float(xy[1]))
    return bool(np.any(d - (obstacles.radius_m + s.hull_radius_m) < margin_m))


@dataclass(frozen=True)
class LocalProblem:
    """What one cycle plans against (all map ENU)."""
    goal_xy: tuple[float, float]                 # local goal the heading/progress critics aim at
    path_xy: np.ndarray | None = None            # (P, 2) current path segment
    distance_field: DistanceField | None = None  # reefs, banks, water boundary
    obstacles: ObstacleSet | None = None         # moving obstacles
    current: Current = None                      # estimated surface current: (2,) or f(xy (...,2))
    speed_cap_mps: float | None = None           # lower top speed (homing, final approach)
    goal_velocity_mps: tuple[float, float] | None = None   # a drifting goal (homing on a floater) [m/s]
    homing: bool = False                         # the goal is a floater to pick up (critics may relax)


@dataclass(frozen=True)
class DwaResult:
    v_mps: float                 # command (the least-bad sample's when blocked)
    w_radps: float
    blocked: bool                # every sample invalid
    evading: bool                # blocked: best_index is the least-bad sample (see _least_bad)
    best_index: int              # -1 when blocked without any clearance information
    window: Window
    critic_names: tuple[str, ...]
    critic_weights: tuple[float, ...]
    costs: np.ndarray            # (S, C) unweighted critic costs
    valid: np.ndarray            # (S,) bool
    total: np.ndarray            # (S,) weighted total, +inf when invalid
    rollouts: Rollouts
    compute_time_s: float
    fault: str | None = None     # a non-finite input: the command is a stop (fail closed), and why

    @property
    def best_xy(self) -> np.ndarray | None:
        return None if self.best_index < 0 else self.rollouts.xy[self.best_index]


def _nonfinite(name: str, value) -> str | None:
    if value is None:
        return None
    a = np.asarray(value, dtype=float)
    return None if bool(np.all(np.isfinite(a))) else f"non-finite {name}"


def problem_fault(state: BoatState, problem: LocalProblem) -> str | None:
    """Why the cycle's inputs cannot be planned on (a NaN or Inf anywhere; None: they can). A
    NaN obstacle would compare as never in contact, i.e. as absent: the planner must stop instead."""
    if not state.finite():
        return f"non-finite boat state {state}"
    obs = problem.obstacles
    checks = [("goal", problem.goal_xy), ("path", problem.path_xy), ("speed cap", problem.speed_cap_mps),
              ("goal velocity", problem.goal_velocity_mps)]
    if obs is not None:
        checks += [("obstacle position", obs.xy), ("obstacle velocity", obs.vel),
                   ("obstacle radius", obs.radius_m), ("obstacle age", obs.age_s)]
    if problem.current is not None and not callable(problem.current):
        checks.append(("current", problem.current))
    for name, value in checks:
        why = _nonfinite(name, value)
        if why is not None:
            return why
    if callable(problem.current):
        here = problem.current(np.array([[state.x, state.y]], dtype=float))
        if not bool(np.all(np.isfinite(here))):
            return "non-finite current at the boat"
    return None


@dataclass(frozen=True)
class _Evaluation:
    """One scored sample set."""
    v: np.ndarray                # (S,) surge commands
    w: np.ndarray                # (S,) yaw-rate commands
    rollouts: Rollouts
    context: CriticContext
    costs: np.ndarray            # (S, C) unweighted critic costs
    valid: np.ndarray            # (S,) no critic found a collision
    static_valid: np.ndarray     # (S,) valid apart from the moving obstacles


def _normalise(costs: np.ndarray, valid: np.ndarray, mode: str) -> np.ndarray:
    if mode == "none" or not np.any(valid):
        return costs
    c = costs[valid]
    if mode == "max":
        top = c.max(axis=0)
        scale = np.where(top > 1e-9, top, 1.0)
        return costs / scale
    lo = c.min(axis=0)
    span = c.max(axis=0) - lo
    return np.where(span > 1e-9, (costs - lo) / np.where(span > 1e-9, span, 1.0), 0.0)


class DwaPlanner:
    """Samples the dynamic window, rolls out, scores with the critics, picks the best command."""

    def __init__(self, settings: DwaSettings, critics: Sequence) -> None:
        names = [c.name for c in critics]
        if len(set(names)) != len(names):
            raise ValueError(f"critics: duplicate names in {names}")
        self.settings = settings
        self.critics = list(critics)

    def _least_bad(self, ctx: CriticContext, static_valid: np.ndarray) -> tuple[int, tuple[int, float]]:
        """Every rollout meets something within the horizon. Holding still is no answer on moving
        water (the current carries a stopped boat into the reef) nor with moving obstacles (they
        run into it). Only moving obstacles block: the reef-safe sample with the largest
        clearance from them. A reef blocks: the sample whose first contact comes latest (the
        controller re-plans long before), the larger clearance among equals. -> (index, score;
        larger is better, comparable across sample sets); index -1 without clearance information."""
        oc = ctx.obstacle_clearance()[0]
        rc = ctx.reef_clearance()[0]
        if oc is not None and bool(np.any(static_valid)):
            c = np.where(static_valid, row_min(oc), -np.inf)
            k = int(np.argmax(c))
            return k, (1, float(c[k]))
        parts = [c for c in (oc, rc) if c is not None]
        if not parts:
            return -1, (-1, -math.inf)
        clear = np.minimum.reduce(parts)                           # (S, T)
        touching = clear <= 0.0
        first = np.where(touching.any(axis=1), touching.argmax(axis=1), clear.shape[1])
        score = first + 0.5 * np.tanh(row_min(clear))           # steps first, clearance breaks ties
        k = int(np.argmax(score))
        return k, (0, float(score[k]))

    def _evaluate(self, state: BoatState, problem: LocalProblem, v: np.ndarray, w: np.ndarray) -> "_Evaluation":
        """Roll the commands out (twice with constant arcs, see the module doc) and score them."""
        s = self.settings
        hold = None
        if s.velocity_response == "ramp" and 0.0 < s.yaw_rate_hold_s < s.horizon_s:
            hold = np.full(v.size, s.yaw_rate_hold_s)
            if s.constant_arcs_too:
                v, w = np.concatenate([v, v]), np.concatenate([w, w])
                hold = np.concatenate([hold, np.full(hold.size, np.inf)])
        ro = rollout(s, state, v, w, problem.current, hold)
        ctx = CriticContext(ro, goal_xy=problem.goal_xy, hull_radius_m=s.hull_radius_m,
                            max_speed_mps=s.max_speed_mps, max_yaw_rate_radps=s.max_yaw_rate_radps,
                            path_xy=problem.path_xy, distance_field=problem.distance_field,
                            obstacles=problem.obstacles, goal_velocity_mps=problem.goal_velocity_mps,
                            homing=problem.homing, capture_radius_m=s.capture_radius_m,
                            max_accel_mps2=s.max_accel_mps2)
        n = v.size
        costs = np.zeros((n, len(self.critics)))
        valid = np.ones(n, dtype=bool)
        static_valid = np.ones(n, dtype=bool)     # valid apart from the moving obstacles
        for k, critic in enumerate(self.critics):
            res = critic.evaluate(ctx)
            costs[:, k] = res.cost
            if res.invalid is not None:
                valid &= ~res.invalid
                if critic.name != "obstacles":
                    static_valid &= ~res.invalid
        return _Evaluation(v, w, ro, ctx, costs, valid, static_valid)

    def _total(self, ev: "_Evaluation", weights: np.ndarray) -> np.ndarray:
        """sum(weight * normalised cost) per sample, +inf where invalid."""
        norm = _normalise(ev.costs, ev.valid, self.settings.normalization)
        return np.where(ev.valid, norm @ weights if len(weights) else np.zeros(ev.v.size), np.inf)

    def plan(self, state: BoatState, problem: LocalProblem) -> DwaResult:
        t0 = time.perf_counter()        # (compute_time_s is reported, never decided on)
        s = self.settings
        fault = problem_fault(state, problem)
        if fault is not None:
            return self._stopped(fault, t0)
        cap = problem.speed_cap_mps
        turn_cap = turn_speed_cap(s, state, problem.goal_xy)
        if turn_cap is not None:
            cap = turn_cap if cap is None else min(cap, turn_cap)
        win = dynamic_window(s, state.v, state.w, cap)
        ev = self._evaluate(state, problem, *sample_window(s, win))
        weights = np.array([c.weight for c in self.critics], dtype=float)
        total = self._total(ev, weights)
        blocked = not bool(np.any(ev.valid))
        evading = False
        if blocked:
            ev, win, total, best = self._escape(state, problem, ev, win, weights)
            vc, wc = (0.0, 0.0) if best < 0 else (float(ev.v[best]), float(ev.w[best]))
            evading = best >= 0
        else:
            side = turn_side(s, state, problem.goal_xy)
            moving = problem.obstacles is not None and len(problem.obstacles) > 0
            if not commitment_binds(s, total, ev.w, side, moving):
                side = 0
            best = int(np.argmin(_committed(total, ev.w, side)))
            vc, wc = float(ev.v[best]), float(ev.w[best])
        return DwaResult(v_mps=vc, w_radps=wc, blocked=blocked, evading=evading, best_index=best, window=win,
                         critic_names=tuple(c.name for c in self.critics),
                         critic_weights=tuple(float(x) for x in weights), costs=ev.costs, valid=ev.valid,
                         total=total, rollouts=ev.rollouts, compute_time_s=time.perf_counter() - t0)

    def _stopped(self, fault: str, t0: float) -> DwaResult:
        """Fail closed: a zero command, no samples, the reason."""
        none2, none3 = np.zeros((0, 0)), np.zeros((0, 0, 2))
        ro = Rollouts(np.zeros(0), np.zeros(0), np.zeros(0), none3, none2, none2, none3, np.zeros(2), 0.0)
        return DwaResult(v_mps=0.0, w_radps=0.0, blocked=True, evading=False, best_index=-1,
                         window=Window(0.0, 0.0, 0.0, 0.0), critic_names=tuple(c.name for c in self.critics),
                         critic_weights=tuple(float(c.weight) for c in self.critics),
                         costs=np.zeros((0, len(self.critics))), valid=np.zeros(0, dtype=bool), total=np.zeros(0),
                         rollouts=ro, compute_time_s=time.perf_counter() - t0, fault=fault)

    def _escape(self, state: BoatState, problem: LocalProblem, ev: "_Evaluation", win: Window,
                weights: np.ndarray) -> tuple["_Evaluation", Window, np.ndarray, int]:
        """Every window sample is invalid: the least-bad one, or a better escape command beyond the
        window (astern to full ahead, the whole yaw-rate range). -> (evaluation, window, totals,
        chosen index; -1 without clearance information)."""
        s = self.settings
        best, score = self._least_bad(ev.context, ev.static_valid)
        total = np.full(ev.v.size, np.inf)
        esc = Window(min(s.min_speed_mps, -s.evade_reverse_speed_mps), s.max_speed_mps,
                     -s.max_yaw_rate_radps, s.max_yaw_rate_radps)
        got = self._evaluate(state, problem, *sample_window(s, esc))
        if bool(np.any(got.valid)):
            # a collision-free escape exists: the best-scored of those
            total = self._total(got, weights)
            return got, esc, total, int(np.argmin(total))
        best2, score2 = self._least_bad(got.context, got.static_valid)
        if best2 >= 0 and score2 > score:
            return got, esc, np.full(got.v.size, np.inf), best2
        return ev, win, total, best
