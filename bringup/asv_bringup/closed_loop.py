"""The planner and controller cores closed around the simulator, in one process, no ROS.

What it is for: the controller's and planner's behaviour on whole missions, quickly and
deterministically, against the simulator's truth -- for tests (a boat that stalls next to a reef
or never catches a drifting floater fails them) and for tuning (``bench/closed_loop.py``). What it
leaves out on purpose, so that a failure here is the controller's or the planner's own: perception
(the tracks are the true floater positions and velocities, every moving obstacle is seen), the
flow estimate (the DWA and the drift prediction get the true current), MAVLink and the message
transport, and planning time (a plan lands in the cycle that asked for it). The whole system with
all of those is ``bringup/run_all.py``.

The loop holds no decision of its own. It converts the World to the cores' inputs, the way the
nodes convert their messages, and back:

- the planner node's ReplanPolicy (``global_planner.replan``) at its ``rate_hz``, with the
  events the planner node would have heard (a floater collected, the controller's replan
  requests), and ``plan_mission`` when the policy says so;
- the controller node's LocalController (``dwa_controller.controller``) at its ``rate_hz``;
- the simulator stepping at its own dt in between.

Settings: the nodes' parameter files (bringup/config/*.yaml over the dataclass defaults) and, per
scenario, what the orchestrator passes the two nodes (``orchestrator.node_overrides``).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from asv_world.scenario import Scenario
from asv_sim.world import ACTIVE, RUNNING, STARTING, MissionSnapshot, World
from drift_predictor.prediction import PredictionSettings
from drift_predictor.query import PredictionQuery, TrackPrediction
from dwa_controller import controller as ctl
from dwa_controller.controller import ControllerConfig, ControllerInputs, LocalController, OdomSample, Stamped
from dwa_controller.costmap import build_distance_field
from dwa_controller.critics import ObstacleSet
from dwa_controller.progress import Recovery
from dwa_controller.segments import TRACK_CONFIRMED, CollectedEvent, PlanInput, TrackInfo
from global_planner import replan as rp
from global_planner.collision import CollisionSettings, CollisionWorld
from global_planner.ordering import OrderSettings
from global_planner.planner import STATUS_PLANNED, BoatMotion, PlanRequest, heading_target, plan_mission
from global_planner.replan import PlannerNodeSettings, ReplanInputs, ReplanPolicy, leg_settings
from global_planner.rrt import RrtSettings
from global_planner.traffic import ObstacleTrack, Traffic, TrafficSettings
from global_planner.visibility import VisibilityGraph

from .config import CONFIG_DIR, node_parameters, settings_from
from .orchestrator import RunOptions, node_overrides


@dataclass(frozen=True)
class LoopSettings:
    """The two nodes' settings (and the predictor's horizon for the true-drift predictions)."""
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    planner: PlannerNodeSettings = field(default_factory=PlannerNodeSettings)
    rrt: RrtSettings = field(default_factory=RrtSettings)
    order: OrderSettings = field(default_factory=OrderSettings)
    traffic: TrafficSettings = field(default_factory=TrafficSettings)
    prediction: PredictionSettings = field(default_factory=PredictionSettings)
    prediction_period_s: float = 0.5       # the predictor node's node.publish_period_s (PredictorNodeSettings)

    def planner_groups(self) -> dict[str, object]:
        """The planner's settings keyed like global_planner.replan.PARAMETER_GROUPS."""
        return {"node": self.planner, "rrt": self.rrt, "order": self.order, "traffic": self.traffic}

    @classmethod
    def from_config(cls, config_dir: Path = CONFIG_DIR, **overrides) -> "LoopSettings":
        """The settings the nodes run with: bringup/config/dwa_controller.yaml,
        global_planner.yaml and drift_predictor.yaml, read the way the nodes' parameter bindings
        read them."""
        dwa = node_parameters("dwa_controller", config_dir)
        gp = node_parameters("global_planner", config_dir)
        pred = node_parameters("drift_predictor", config_dir)
        planner = {key: settings_from(scls, gp, prefix) for key, prefix, scls in rp.PARAMETER_GROUPS}
        base = dict(
            controller=ControllerConfig.from_groups(
                {key: settings_from(scls, dwa, prefix) for key, prefix, scls in ctl.PARAMETER_GROUPS}),
            planner=planner["node"], rrt=planner["rrt"], order=planner["order"], traffic=planner["traffic"],
            prediction=settings_from(PredictionSettings, pred, ""),
            prediction_period_s=float(pred.get("node.publish_period_s", cls.prediction_period_s)))
        base.update(overrides)
        return cls(**base)

    def with_variant(self, variant: str) -> "LoopSettings":
        """The same settings with the planner's variant (``improved`` or ``rrt_star``)."""
        return dataclasses.replace(self, planner=dataclasses.replace(self.planner, variant=variant))

    def for_scenario(self, scenario: Scenario, seed: int) -> "LoopSettings":
        """With what the orchestrator passes the planner and the controller for this scenario and
        seed (parameters given on the command line win over the parameter files)."""
        params = scenario_parameters(scenario, seed, self.planner.variant)
        dwa, gp = params["dwa_controller"], params["global_planner"]
        groups, pgroups = self.controller.groups(), self.planner_groups()
        controller = ControllerConfig.from_groups(
            {key: settings_from(scls, dwa, prefix, base=groups[key]) for key, prefix, scls in ctl.PARAMETER_GROUPS})
        planner = {key: settings_from(scls, gp, prefix, base=pgroups[key]) for key, prefix, scls in rp.PARAMETER_GROUPS}
        return dataclasses.replace(self, controller=controller, planner=planner["node"], rrt=planner["rrt"],
                                   order=planner["order"], traffic=planner["traffic"])


def scenario_parameters(scenario: Scenario, seed: int, variant: str) -> dict[str, dict]:
    """The parameters the orchestrator passes each node for this scenario (node_overrides)."""
    opts = RunOptions(scenario_name=scenario.name, scenario_path=Path(scenario.path), seed=seed, rtf=1.0,
                      timeout_s=float(scenario.timeout_s), nodes=(), record=False, domain_id=None, mavlink_port=0,
                      predict="field", planner=variant, viewer=False, out_dir=Path("."), start_timeout_s=0.0,
                      max_restarts=0, flags={})
    return node_overrides(scenario, opts, "")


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
        self.s = settings.for_scenario(scenario, seed)
        gp = self.s.planner
        self.world = World(scenario, seed=seed)
        self.cworld = CollisionWorld.from_scenario(scenario, CollisionSettings(
            hull_radius_m=gp.hull_radius_m, safety_margin_m=gp.safety_margin_m))
        self.vis = VisibilityGraph(self.cworld)
        boundary = list(scenario.area_shape.exterior.coords)[:-1]
        ns = self.s.controller.node
        self.field = build_distance_field(boundary, [list(r.polygon) for r in scenario.reefs],
                                          ns.map_resolution_m, max_cells=ns.map_max_cells)
        self.controller = LocalController(self.s.controller)
        self.policy = ReplanPolicy(gp)
        self._plan: Stamped[PlanInput] | None = None
        self._events: list[str] = []                 # what the planner node would hear next cycle
        self._collected: list[CollectedEvent] = []   # bin-sensor events for the controller's next cycle
        self._map_sent = False
        self._query: tuple[float, PredictionQuery] | None = None    # (made at, predictions)
        self.stuck_events = 0
        self.blocked_cycles = 0
        self.trace: list[dict] = []       # one row per DWA cycle (boat, goal, command, costs)

    # -------------------------------------------------------------------------------- planner
    def _planner_cycle(self, t: float) -> None:
        w = self.world
        b = w.boat.state
        ids = tuple(int(i) for i in np.flatnonzero(w.floater_status == ACTIVE))
        query = self._predictions(t, ids)
        events, self._events = tuple(self._events), []
        d = self.policy.step(ReplanInputs(t, np.array([b.x, b.y]), True, ids, query,
                                          map_changed=not self._map_sent, events=events))
        self._map_sent = True
        if not d.plan:
            return
        plan = self._plan_mission(t, d, query)
        landed = self.policy.plan_landed(plan, t, d.target_ids, ids)   # no sim time passes while planning
        if landed.accepted:
            planned = [tg for tg in plan.targets if tg.status == STATUS_PLANNED]
            keys = tuple(int(k) for k in plan.key_node_indices)
            n = len(keys) - 1
            self._plan = Stamped(t, PlanInput(landed.plan_id, plan.path, keys,
                                              tuple(int(tg.track_id) for tg in planned[:n]),
                                              tuple(None if math.isnan(tg.not_before_s) else tg.not_before_s
                                                    for tg in planned[:n])))

    def _predictions(self, t: float, ids: tuple[int, ...]) -> PredictionQuery | None:
        """The true drift of the active floaters, refreshed as often as the predictor publishes
        (and at once when a floater is not in it)."""
        if not ids:
            return None
        if self._query is None or t - self._query[0] >= self.s.prediction_period_s - 1e-9 or \
                not set(ids) <= set(self._query[1].track_ids()):
            pred = self.s.prediction
            self._query = (t, truth_query(self.world, t, pred.horizon_s, pred.step_s))
        return self._query[1]

    def _plan_mission(self, t: float, d: rp.ReplanDecision, query):
        """The planner node's plan_mission call, with the World's boat (planning takes no sim
        time here: no lead)."""
        s = self.s.planner
        b = self.world.boat.state
        ids = list(d.target_ids)
        rrt = leg_settings(s, self.s.rrt, self.policy.plan_id)
        heading = heading_target(self.policy.plan, ids)
        motion = BoatMotion(b.yaw, tuple(float(v) for v in self.world.boat_ground_velocity()), b.r,
                            turn_rate_radps=s.turn_rate_radps)
        return plan_mission(PlanRequest(self.cworld, np.array([b.x, b.y]), t, d.final_xy, query if ids else None, rrt,
                                        s.cruise_speed_mps, vis=self.vis, track_ids=ids,
                                        order=self.s.order, allow_start_escape=s.allow_start_escape,
                                        reach_tolerance_m=s.reach_tolerance_m,
                                        prefer_first=heading.track_id if heading is not None else None,
                                        prefer_first_xy=heading.xy if heading is not None else None,
                                        sprint_speed_mps=s.sprint_speed_mps, motion=motion,
                                        traffic=self._traffic(t)))

    def _traffic(self, t: float) -> Traffic | None:
        """Every moving obstacle as it is now (perfect perception); None when the check is off."""
        if not self.s.traffic.enabled:
            return None
        w = self.world
        tracks = [ObstacleTrack(i, tuple(w.obstacle_xy[i]), tuple(w.obstacle_velocity[i]),
                                float(w.obstacle_radius[i]), t) for i in range(len(w.obstacle_radius))]
        return Traffic(tracks, t, self.s.traffic)

    # -------------------------------------------------------------------------------- controller
    def _inputs(self, t: float) -> ControllerInputs:
        w = self.world
        b = w.boat.state
        gx, gy = w.boat_ground_velocity()
        c, s = math.cos(b.yaw), math.sin(b.yaw)
        odom = OdomSample(t, b.x, b.y, b.yaw, c * gx + s * gy, -s * gx + c * gy, b.r)
        active = np.flatnonzero(w.floater_status == ACTIVE)
        tracks = {int(i): TrackInfo(int(i), (float(w.floater_xy[i, 0]), float(w.floater_xy[i, 1])), TRACK_CONFIRMED,
                                    (float(w.floater_velocity[i, 0]), float(w.floater_velocity[i, 1])))
                  for i in active}
        obstacles = ObstacleSet(w.obstacle_xy.copy(), w.obstacle_velocity.copy(), w.obstacle_radius.copy())
        flow = w.flow

        def current(p):
            return flow.velocity(p, t)
        collected, self._collected = tuple(self._collected), []
        return ControllerInputs(now_s=t, odom=odom, plan=self._plan, distance_field=self.field,
                                obstacles=Stamped(t, obstacles), current=Stamped(t, current),
                                tracks=Stamped(t, tracks), collected=collected)

    def _controller_cycle(self, t: float) -> None:
        out = self.controller.step(self._inputs(t))
        self.world.set_command(out.v_mps, out.w_radps)
        self._events.extend(rp.controller_reason(r.name, r.detail) for r in out.replan)
        self.stuck_events += int(out.recovery_started == Recovery.ROTATE)
        if out.mode != ctl.MODE_DWA:
            return
        res, st = out.dwa, out.status
        self.blocked_cycles += int(res.blocked)
        self.trace.append({"t": t, "xy": (out.state.x, out.state.y), "yaw": out.state.yaw, "v": out.state.v,
                           "goal": tuple(st.goal_xy), "seg": st.index, "homing": st.homing,
                           "cmd": (res.v_mps, res.w_radps), "blocked": res.blocked,
                           "costs": None if res.best_index < 0 else dict(zip(res.critic_names, res.costs[res.best_index]))})

    # -------------------------------------------------------------------------------- loop
    def run(self, timeout_s: float | None = None) -> LoopResult:
        w = self.world
        timeout = float(timeout_s or w.timeout_s)
        every_ctrl = max(1, int(round(1.0 / (self.s.controller.node.rate_hz * w.dt_s))))
        every_plan = max(1, int(round(1.0 / (self.s.planner.rate_hz * w.dt_s))))
        last_collected = 0
        speeds = []
        k = 0
        while w.t_s < timeout and w.state in (STARTING, RUNNING):
            t = w.t_s
            if k % every_ctrl == 0:
                self._controller_cycle(t)
                speeds.append(math.hypot(*w.boat_ground_velocity()))
            if k % every_plan == 0:
                # after the controller: a plan reaches it one control cycle later at the earliest
                # (and the bin-sensor events of the instant go to the plan they happened under)
                self._planner_cycle(t)
            w.step()
            k += 1
            if w.collected > last_collected:
                last_collected = w.collected
                self._collected.append(CollectedEvent(w.t_s, (w.boat.state.x, w.boat.state.y)))
                self._events.append(rp.collected_reason(w.collected))
            if self._finished():
                break
        return LoopResult(self.scenario.name, self.seed, w.mission(), self.policy.plan_id, self.stuck_events,
                          self.blocked_cycles, float(np.mean(speeds)) if speeds else 0.0)

    def _finished(self) -> bool:
        w = self.world
        return w.remaining == 0 and w.final_target_reached


def oracle(scenario: Scenario, seed: int, variant: str) -> LoopResult:
    """The oracle of a node-graph mission: this loop with the nodes' parameter files, the planner
    ``variant``, the same scenario and seed. It knows the floaters' true futures and the true
    current and plans without latency, so the graph's mission time and path length over the
    oracle's measure what perception, prediction and latency cost (``bench/missions.py``)."""
    return ClosedLoop(scenario, seed=seed, settings=LoopSettings.from_config().with_variant(variant)).run()
