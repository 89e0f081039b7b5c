"""The planner and controller cores closed around the simulator, in one process, no ROS.

What it is for: the controller's and planner's behaviour on whole missions, quickly and
deterministically, against the simulator's truth -- for tests (a boat that stalls next to a reef
or never catches a drifting floater fails them) and for tuning (``bench/closed_loop.py``). What it
leaves out on purpose, so that a failure here is the controller's or the planner's own: perception
(the tracks are the true floater positions and velocities), the flow estimate (the DWA and the
drift prediction get the true current), MAVLink and the message transport, and planning time (a
plan is ready in the same control cycle). The whole system with all of those is
``bringup/run_all.py``.

The loop mirrors the nodes' logic: the global planner (``plan_mission``) plans on the first
cycle, when a segment is done, when the controller asks (stuck, blocked, oscillating), when a
planned intercept moved by more than ``replan_intercept_shift_m`` and every ``retry_skipped_s``
while a plan skips an active floater; the controller runs the
segment manager, progress and oscillation checks with their recoveries, and the DWA at
``rate_hz``; the simulator steps at its own dt in between.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from asv_sim.scenario import Scenario
from asv_sim.world import ACTIVE, RUNNING, STARTING, MissionSnapshot, World
from drift_predictor.query import PredictionQuery, TrackPrediction
from dwa_controller.costmap import build_distance_field
from dwa_controller.critics import CRITIC_TYPES, ObstacleSet, default_critics
from dwa_controller.dwa import BoatState, DwaPlanner, DwaSettings, LocalProblem, hold_threatened
from dwa_controller.progress import OscillationChecker, ProgressChecker, ProgressSettings, Recovery
from dwa_controller.segments import (TRACK_CONFIRMED, CollectedEvent, PlanInput, SegmentManager,
                                     SegmentSettings, TrackInfo)
from global_planner.collision import CollisionSettings, CollisionWorld
from global_planner.planner import STATUS_PLANNED, BoatMotion, PlanRequest, catch_reach_m, heading_target, plan_mission
from global_planner.ordering import OrderSettings
from global_planner.rrt import RrtSettings
from global_planner.visibility import VisibilityGraph

CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"


@dataclass(frozen=True)
class LoopSettings:
    rate_hz: float = 10.0                  # controller rate [1/sim s]
    cruise_speed_fraction: float = 0.75    # planner: intercepts timed at this fraction of v_max
    sprint: bool = True                    # planner: a plan that skips a target is tried at v_max too
    safety_margin_m: float = 0.5           # planner: clearance = hull + this [m]
    catch_margin_m: float = 0.3            # planner: hull clearance while homing (intercept reach) [m]
    replan_intercept_shift_m: float = 1.0
    replan_min_interval_s: float = 2.0
    retry_skipped_s: float = 5.0           # a plan that skipped an active floater is re-planned this often
    prediction_horizon_s: float = 120.0
    prediction_step_s: float = 1.0
    planner_variant: str = "improved"
    dwa: DwaSettings = field(default_factory=DwaSettings)
    segments: SegmentSettings = field(default_factory=SegmentSettings)
    progress: ProgressSettings = field(default_factory=ProgressSettings)
    rrt: RrtSettings = field(default_factory=RrtSettings)
    order: OrderSettings = field(default_factory=OrderSettings)
    critic_overrides: dict = field(default_factory=dict)    # critic name -> settings instance

    @classmethod
    def from_config(cls, config_dir: Path = CONFIG_DIR, **overrides) -> "LoopSettings":
        """The settings the nodes run with: bringup/config/dwa_controller.yaml and
        global_planner.yaml, read the way the nodes' parameter bindings read them."""
        dwa = _flat_params(config_dir / "dwa_controller.yaml", "dwa_controller")
        gp = _flat_params(config_dir / "global_planner.yaml", "global_planner")
        critics = {name: _pick(scls, dwa, f"critics.{name}.") for name, (_c, scls) in CRITIC_TYPES.items()}
        base = dict(
            rate_hz=float(dwa.get("rate_hz", cls.rate_hz)),
            cruise_speed_fraction=float(gp.get("cruise_speed_fraction", cls.cruise_speed_fraction)),
            sprint=bool(gp.get("sprint", cls.sprint)),
            safety_margin_m=float(gp.get("safety_margin_m", cls.safety_margin_m)),
            catch_margin_m=float(gp.get("catch_margin_m", cls.catch_margin_m)),
            replan_intercept_shift_m=float(gp.get("replan_intercept_shift_m", cls.replan_intercept_shift_m)),
            replan_min_interval_s=float(gp.get("replan_min_interval_s", cls.replan_min_interval_s)),
            retry_skipped_s=float(gp.get("retry_skipped_s", cls.retry_skipped_s)),
            dwa=_pick(DwaSettings, dwa, ""), segments=_pick(SegmentSettings, dwa, ""),
            progress=_pick(ProgressSettings, dwa, "progress."), rrt=_pick(RrtSettings, gp, ""),
            order=_pick(OrderSettings, gp, ""), critic_overrides=critics)
        base.update(overrides)
        return cls(**base)


def _flat_params(path: Path, node: str) -> dict:
    doc = yaml.safe_load(path.read_text()) or {}
    out: dict = {}

    def walk(d: dict, prefix: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = v
    walk(doc.get(node, {}).get("ros__parameters", {}), "")
    return out


def _pick(settings_type, params: dict, prefix: str):
    """settings_type built from the params under prefix (its fields only; the rest default)."""
    names = {f.name for f in dataclasses.fields(settings_type)}
    kw = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix) and k[len(prefix):] in names}
    return settings_type(**kw)


@dataclass
class LoopResult:
    """The simulator's end-of-mission snapshot plus what the loop itself counted."""
    scenario: str
    seed: int
    mission: MissionSnapshot
    plans: int
    stuck_events: int
    blocked_cycles: int
    mean_speed_mps: float

    @property
    def success(self) -> bool:
        m = self.mission
        return m.collected == m.total and m.final_target_reached and m.collisions == 0


def truth_query(world: World, t0_s: float, horizon_s: float, step_s: float) -> PredictionQuery:
    """Every active floater's future, integrated with the true flow (no random walk), as the
    predictor's query API."""
    idx = np.flatnonzero(world.floater_status == ACTIVE)
    n = int(math.ceil(horizon_s / step_s))
    times = t0_s + step_s * np.arange(n + 1)
    xy = np.empty((n + 1, len(idx), 2))
    xy[0] = world.floater_xy[idx]
    for k in range(n):
        xy[k + 1] = world.flow.advect_rk4(xy[k], float(times[k]), step_s)
    cov = np.broadcast_to(np.eye(2) * 1e-4, (n + 1, 2, 2))
    return PredictionQuery([TrackPrediction(int(i), times, xy[:, j], cov) for j, i in enumerate(idx)])


class ClosedLoop:
    def __init__(self, scenario: Scenario, *, seed: int = 0, settings: LoopSettings = LoopSettings()) -> None:
        self.scenario = scenario
        self.seed = seed
        self.s = settings
        self.world = World(scenario, seed=seed)
        self.cworld = CollisionWorld.from_scenario(scenario, CollisionSettings(
            hull_radius_m=scenario.hull_radius_m, safety_margin_m=settings.safety_margin_m))
        boundary = list(scenario.area_shape.exterior.coords)[:-1]
        reefs = [list(r.polygon) for r in scenario.reefs]
        self.vis = VisibilityGraph(self.cworld)
        self.field = build_distance_field(boundary, reefs, 0.05)
        dwa = dataclasses.replace(settings.dwa, max_speed_mps=scenario.max_speed_mps,
                                  max_accel_mps2=scenario.max_accel_mps2, hull_radius_m=scenario.hull_radius_m,
                                  capture_radius_m=scenario.capture_radius_m)
        self.dwa = DwaPlanner(dwa, default_critics(settings.critic_overrides))
        self.segments = SegmentManager(dataclasses.replace(settings.segments,
                                                           arrive_radius_m=scenario.arrive_radius_m))
        self.progress = ProgressChecker(settings.progress)
        self.oscillation = OscillationChecker(settings.progress)
        self.recovery = Recovery(settings.progress)
        self.plan = None
        self.plan_id = 0
        self.plan_ids: set[int] = set()
        self.final_index = 0
        self.stuck_events = 0
        self.blocked_cycles = 0
        self._last_plan_t = -math.inf
        self._replan = True
        self.trace: list[dict] = []       # one row per control cycle (boat, goal, command, why)

    # -------------------------------------------------------------------------------- planner
    def _final(self) -> np.ndarray:
        segs = self.scenario.segments
        return np.asarray(segs[min(self.final_index, len(segs) - 1)].final_target, dtype=float)

    def _make_plan(self, t: float) -> None:
        w = self.world
        ids = [int(i) for i in np.flatnonzero(w.floater_status == ACTIVE)]
        query = truth_query(w, t, self.s.prediction_horizon_s, self.s.prediction_step_s) if ids else None
        rrt = RrtSettings.for_variant(self.s.planner_variant,
                                      base=dataclasses.replace(self.s.rrt, seed=self.seed + self.plan_id))
        b = w.boat.state
        boat = np.array([b.x, b.y])
        heading = heading_target(self.plan, ids)
        # planning takes no sim time here: no lead, but the escape counts the turn from the heading
        motion = BoatMotion(b.yaw, tuple(float(v) for v in w.boat_ground_velocity()), b.r,
                            turn_rate_radps=max(self.s.dwa.max_yaw_rate_radps, 1e-3))
        plan = plan_mission(PlanRequest(self.cworld, boat, t, self._final(), query, rrt,
                                        self.scenario.max_speed_mps * self.s.cruise_speed_fraction, vis=self.vis,
                                        track_ids=ids, order=self.s.order, allow_start_escape=True,
                                        prefer_first=heading.track_id if heading is not None else None,
                                        prefer_first_xy=heading.xy if heading is not None else None,
                                        reach_tolerance_m=catch_reach_m(self.scenario.capture_radius_m,
                                                                        self.s.safety_margin_m, self.s.catch_margin_m),
                                        sprint_speed_mps=self.scenario.max_speed_mps if self.s.sprint else None,
                                        motion=motion))
        self._last_plan_t = t
        self._replan = False
        if not plan.success:
            self._replan = True             # retried after replan_min_interval_s
            return
        self.plan = plan
        self.plan_ids = set(ids)
        self.plan_id += 1
        tids = tuple(int(tg.track_id) for tg in plan.targets if tg.status == STATUS_PLANNED)
        self.segments.set_plan(PlanInput(self.plan_id, plan.path, tuple(plan.key_node_indices), tids))
        self.progress.reset()
        self.oscillation.reset()
        self.recovery.cancel()

    def _intercept_moved(self, t: float) -> bool:
        if self.plan is None:
            return False
        w = self.world
        for tg in self.plan.targets:
            if tg.status != STATUS_PLANNED or w.floater_status[tg.track_id] != ACTIVE:
                continue
            t_ic = tg.intercept_t_s if math.isfinite(tg.intercept_t_s) else tg.eta_s
            if t_ic <= t:
                continue
            xy = w.floater_xy[tg.track_id][None, :]
            tt, dt = t, self.s.prediction_step_s
            while tt < t_ic - 1e-9:
                h = min(dt, t_ic - tt)
                xy = w.flow.advect_rk4(xy, tt, h)
                tt += h
            if float(np.hypot(*(xy[0] - tg.xy))) > self.s.replan_intercept_shift_m:
                return True
        return False

    # -------------------------------------------------------------------------------- controller
    def _tracks(self) -> dict[int, TrackInfo]:
        w = self.world
        return {int(i): TrackInfo(int(i), (float(w.floater_xy[i, 0]), float(w.floater_xy[i, 1])), TRACK_CONFIRMED,
                                  (float(w.floater_velocity[i, 0]), float(w.floater_velocity[i, 1])))
                for i in np.flatnonzero(w.floater_status == ACTIVE)}

    def _control(self, t: float, events: list[CollectedEvent]) -> None:
        w = self.world
        b = w.boat.state
        xy = (b.x, b.y)
        if self.plan is None:
            w.set_command(0.0, 0.0)
            return
        status = self.segments.update(xy, t, self._tracks(), events,
                                      self.field.line_of_sight(self.segments.settings.sight_clearance_m))
        if status.done:
            self._replan = True
            self.progress.reset()
            self.oscillation.reset()
        obstacles = ObstacleSet(w.obstacle_xy.copy(), w.obstacle_velocity.copy(), w.obstacle_radius.copy())
        if status.finished and not hold_threatened(self.dwa.settings, xy, obstacles, 0.15):
            w.set_command(0.0, 0.0)
            return
        if self.recovery.active(t):
            w.set_command(*self.recovery.command(t, xy, b.yaw, status.goal_xy))
            return
        flow, tt = w.flow, t

        def current(p):
            return flow.velocity(p, tt)
        cur0 = flow.velocity(np.array([b.x, b.y]), t)
        gx, gy = w.boat_ground_velocity()
        c, s_ = math.cos(b.yaw), math.sin(b.yaw)
        surge = c * (gx - cur0[0]) + s_ * (gy - cur0[1])
        state = BoatState(b.x, b.y, b.yaw, surge, b.r)
        problem = LocalProblem(goal_xy=tuple(status.goal_xy), path_xy=status.path_xy, distance_field=self.field,
                               obstacles=obstacles, current=current,
                               speed_cap_mps=None if status.finished else status.speed_cap_mps,
                               goal_velocity_mps=status.goal_velocity_mps, homing=status.homing)
        res = self.dwa.plan(state, problem)
        if res.blocked:
            self.blocked_cycles += 1
            self._replan = True
            self.progress.reset()
        elif not status.finished:
            if self.progress.check(xy, t, status.progress_m, (status.index, status.homing)):
                self.stuck_events += 1
                self.recovery.start(Recovery.ROTATE, t)
                self._replan = True
            elif self.oscillation.add(t, res.w_radps):
                self.recovery.start(Recovery.STOP, t)
                self._replan = True
        w.set_command(res.v_mps, res.w_radps)
        self.trace.append({"t": t, "xy": xy, "yaw": b.yaw, "v": surge, "goal": tuple(status.goal_xy),
                           "seg": status.index, "homing": status.homing, "cmd": (res.v_mps, res.w_radps),
                           "blocked": res.blocked,
                           "costs": None if res.best_index < 0 else dict(zip(res.critic_names, res.costs[res.best_index]))})

    # -------------------------------------------------------------------------------- loop
    def run(self, timeout_s: float | None = None) -> LoopResult:
        w = self.world
        timeout = float(timeout_s or w.timeout_s)
        steps_per_cycle = max(1, int(round(1.0 / (self.s.rate_hz * w.dt_s))))
        events: list[CollectedEvent] = []
        last_collected = 0
        speeds = []
        while w.t_s < timeout and w.state in (STARTING, RUNNING):
            t = w.t_s
            segs = self.scenario.segments
            if (self.final_index < len(segs) - 1 and w.remaining == 0 and
                    math.hypot(w.boat.state.x - self._final()[0], w.boat.state.y - self._final()[1])
                    <= self.scenario.arrive_radius_m):
                self.final_index += 1
                self._replan = True
            due = t - self._last_plan_t >= self.s.replan_min_interval_s
            retry = self.plan is not None and t - self._last_plan_t >= self.s.retry_skipped_s and any(
                tg.status != STATUS_PLANNED and w.floater_status[tg.track_id] == ACTIVE for tg in self.plan.targets)
            if self.plan is None or (self._replan and due) or retry or (due and self._intercept_moved(t)):
                self._make_plan(t)
            self._control(t, events)
            events = []
            for _ in range(steps_per_cycle):
                w.step()
                if w.collected > last_collected:
                    last_collected = w.collected
                    events.append(CollectedEvent(w.t_s, (w.boat.state.x, w.boat.state.y)))
            speeds.append(math.hypot(*w.boat_ground_velocity()))
            if self._finished():
                break
        return LoopResult(self.scenario.name, self.seed, w.mission(), self.plan_id, self.stuck_events,
                          self.blocked_cycles, float(np.mean(speeds)) if speeds else 0.0)

    def _finished(self) -> bool:
        w = self.world
        return w.remaining == 0 and w.final_target_reached
