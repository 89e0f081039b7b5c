"""The global_planner node as a real process: the test publishes /clock, the water map (latched),
/asv/odom and drift predictions, and checks the CleaningPlan and Path against the scenario's
reefs (ground truth), the final target and the predictions it was given."""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Point32, Polygon
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock
from shapely.geometry import LineString

from asv_common import qos
from asv_common.timeutil import from_sec, to_sec
from asv_world.scenario import load_scenario
from asv_uav_msgs.msg import (CleaningPlan, CleaningTarget, DriftPrediction, DriftPredictionArray, DynamicObstacle,
                              DynamicObstacleArray, PredictedPoint, ReplanRequest, WaterMap)
from global_planner.collision import CollisionSettings, CollisionWorld
from rostest_helpers import REPO

SC = load_scenario(REPO / "bringup" / "scenarios" / "uniform_0p10.yaml")
CONFIG = REPO / "bringup" / "config" / "global_planner.yaml"
FINAL = SC.final_target
DRIFT = np.array([0.0, 0.1])                       # the scenario's current [m/s]
TRACKS = {3: (3.5, 3.4), 7: (6.8, 3.4)}           # two of the scenario's floaters


def water_map(stamp) -> WaterMap:
    m = WaterMap()
    m.header.frame_id = "map"
    m.header.stamp = stamp
    x0, y0, x1, y1 = SC.area
    m.boundary = Polygon(points=[Point32(x=float(x), y=float(y)) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))])
    for r in SC.reefs:
        m.obstacles.append(Polygon(points=[Point32(x=float(x), y=float(y)) for x, y in r.polygon]))
        m.obstacle_names.append(r.name)
    return m


class World:
    """Sim time, the boat at the scenario start, floaters drifting north."""

    def __init__(self, ros, boat_xy=SC.start_xy, with_predictions: bool = True, obstacle=None) -> None:
        n = ros.node
        self.t = 0.0
        self.boat_xy = boat_xy
        self.with_predictions = with_predictions
        self.obstacle = obstacle                   # (x, y, vx, vy, radius): reported on /asv/obstacles
        self.bad_obstacle = False                  # each good obstacle list follows a malformed one
        self.plans: list[CleaningPlan] = []
        self.paths: list[Path] = []
        self.clock = n.create_publisher(Clock, "/clock", qos.CLOCK)
        self.odom = n.create_publisher(Odometry, "/asv/odom", qos.STATE)
        self.pred = n.create_publisher(DriftPredictionArray, "/predictor/predictions", qos.STATE)
        self.req = n.create_publisher(ReplanRequest, "/dwa/replan_request", qos.COMMAND)
        self.lidar = n.create_publisher(DynamicObstacleArray, "/asv/obstacles", qos.SENSOR)
        self.map = n.create_publisher(WaterMap, "/uav/water_map", qos.LATCHED)
        n.create_subscription(CleaningPlan, "/planner/plan", self.plans.append, qos.LATCHED)
        n.create_subscription(Path, "/planner/path", self.paths.append, qos.LATCHED)
        self.map.publish(water_map(from_sec(0.0)))
        self.bad_odom = False
        n.create_timer(0.05, self._tick)

    def _tick(self) -> None:
        if self.obstacle is not None and self.lidar.get_subscription_count() == 0:
            # time stands until the planner listens to /asv/obstacles (best effort, no history):
            # else a planner that starts late plans at its first tick, before any report came in
            self.clock.publish(Clock(clock=from_sec(self.t)))
            return
        self.t += 0.05
        stamp = from_sec(self.t)
        self.clock.publish(Clock(clock=stamp))
        o = Odometry()
        o.header.frame_id = "map"
        o.header.stamp = stamp
        o.child_frame_id = "base_link"
        o.pose.pose.position.x, o.pose.pose.position.y = self.boat_xy
        if self.bad_odom:
            o.pose.pose.position.x = math.nan
        o.pose.pose.orientation.w = 1.0
        self.odom.publish(o)
        if self.with_predictions and int(round(self.t / 0.05)) % 10 == 0:
            self.pred.publish(self.predictions(stamp))
        if self.obstacle is not None and int(round(self.t / 0.05)) % 2 == 0:
            if self.bad_obstacle:
                self.lidar.publish(self.obstacles(stamp, bad=True))
            self.lidar.publish(self.obstacles(stamp))

    def obstacles(self, stamp, bad: bool = False) -> DynamicObstacleArray:
        x0, y0, vx, vy, r = self.obstacle
        msg = DynamicObstacleArray()
        msg.header.frame_id, msg.header.stamp = "map", stamp
        o = DynamicObstacle(id=4, radius_m=r)
        o.position.x, o.position.y = x0, y0
        o.velocity.x, o.velocity.y = vx, vy
        if bad:
            o.velocity.x = math.nan
        msg.obstacles.append(o)
        return msg

    def predictions(self, stamp) -> DriftPredictionArray:
        msg = DriftPredictionArray()
        msg.header.frame_id = "map"
        msg.header.stamp = stamp
        msg.mode = DriftPredictionArray.MODE_UNIFORM
        msg.flow_state = DriftPredictionArray.FLOW_ESTIMATED
        msg.horizon_s, msg.step_s = 60.0, 2.0
        for tid, xy0 in TRACKS.items():
            p = DriftPrediction(track_id=tid)
            for k in range(31):
                tau = 2.0 * k
                q = PredictedPoint()
                q.stamp = from_sec(self.t + tau)
                xy = self.position(tid, self.t + tau)
                q.position.x, q.position.y = float(xy[0]), float(xy[1])
                q.covariance = [0.01 + 0.001 * tau, 0.0, 0.0, 0.01 + 0.001 * tau]
                p.points.append(q)
            msg.predictions.append(p)
        return msg

    @staticmethod
    def position(tid: int, t: float) -> np.ndarray:
        return np.asarray(TRACKS[tid]) + DRIFT * t


def test_node_plans_collision_free_path_through_predicted_intercepts(ros):
    w = World(ros)
    proc = ros.start("global_planner.node", name="global_planner", params_file=CONFIG,
                     params={"use_sim_time": True, "variant": "improved", "seed": 3,
                             "final_targets_xy": [float(FINAL[0]), float(FINAL[1])],
                             "arrive_radius_m": 0.4, "hull_radius_m": SC.hull_radius_m,
                             "boat_speed_mps": SC.max_speed_mps, "refine_iterations": 150})

    def planned_both() -> bool:
        return any(sum(t.status == CleaningTarget.STATUS_PLANNED for t in p.targets) == 2 for p in w.plans) and bool(w.paths)

    ros.wait_for(planned_both, 60.0, "a CleaningPlan with both tracks planned")
    plan = next(p for p in w.plans if sum(t.status == CleaningTarget.STATUS_PLANNED for t in p.targets) == 2)
    assert plan.header.frame_id == "map" and plan.planner == "improved"
    pts = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in plan.path.poses])
    # ground truth: the scenario's reefs buffered by hull + safety margin (0.75 m)
    truth = CollisionWorld.from_scenario(SC, CollisionSettings(hull_radius_m=SC.hull_radius_m, safety_margin_m=0.5))
    for r in truth.reefs:
        assert r.distance(LineString(pts)) >= 0.75 - 1e-6
    assert np.allclose(pts[0], SC.start_xy, atol=1e-9)
    assert np.allclose(pts[-1], FINAL, atol=1e-9)
    assert plan.final_target.x == FINAL[0] and plan.final_target.y == FINAL[1]
    # key nodes: one per planned target (in order), then the final target
    planned = [t for t in plan.targets if t.status == CleaningTarget.STATUS_PLANNED]
    assert len(plan.key_node_indices) == len(planned) + 1
    assert plan.key_node_indices[-1] == len(pts) - 1
    stamp_s = to_sec(plan.header.stamp)
    for t, k in zip(planned, plan.key_node_indices):
        ix = np.array([t.intercept.x, t.intercept.y])
        assert np.allclose(pts[k], ix, atol=1e-6)
        # when the boat gets there (eta) the floater is within reach: capture radius (an intercept
        # inside the clearance is moved to free water) + the planner's re-timing tolerance
        floater = World.position(t.track_id, to_sec(t.eta))
        assert np.hypot(*(floater - ix)) <= 0.35 + 0.2 + 0.05
        # and the plan's ETA reaches it no earlier than a straight run at full speed could
        assert to_sec(t.eta) >= stamp_s + np.hypot(*(ix - SC.start_xy)) / SC.max_speed_mps - 1e-6
    # (the first leg may be straight and the later ones the visibility graph's: no RRT iterations)
    assert plan.node_count > 0 and plan.planning_time_s > 0.0
    assert to_sec(plan.eta_final) > to_sec(planned[-1].eta)
    # the separate Path topic carries the same polyline in frame map
    path = w.paths[-1]
    assert path.header.frame_id == "map" and len(path.poses) >= 2

    # bad odometry is rejected, not fatal; a controller request makes a new plan
    w.bad_odom = True
    n_before = len(w.plans)
    t_bad = w.t
    ros.wait_for(lambda: w.t > t_bad + 0.5, 5.0, "sim time to advance with bad odometry")
    w.bad_odom = False
    req = ReplanRequest(reason=ReplanRequest.REASON_BLOCKED, detail="test")
    req.header.frame_id = "base_link"
    req.header.stamp = from_sec(w.t)
    w.req.publish(req)
    ros.wait_for(lambda: any("controller: blocked" in p.replan_reason for p in w.plans[n_before:]), 30.0,
                 "a replan after /dwa/replan_request")
    last = w.plans[-1]
    assert last.plan_id > plan.plan_id
    assert proc.alive()
    assert "rejected input from /asv/odom" in proc.log()


def test_node_moves_to_the_next_segment_with_nothing_to_collect(ros):
    """Two segment targets, no floaters, the boat already at the first one: the node sees it
    reached with nothing left, moves on and plans (zero targets) to the second."""
    second = (9.0, 9.0)
    w = World(ros, boat_xy=FINAL, with_predictions=False)
    proc = ros.start("global_planner.node", name="global_planner", params_file=CONFIG,
                     params={"use_sim_time": True, "variant": "rrt_star", "seed": 1,
                             "final_targets_xy": [float(FINAL[0]), float(FINAL[1]), *second],
                             "arrive_radius_m": 0.4, "request_resurvey": False, "refine_iterations": 100})
    ros.wait_for(lambda: any("segment 1" in p.replan_reason for p in w.plans), 30.0, "a plan for segment 1")
    assert proc.alive()
    plan = next(p for p in w.plans if "segment 1" in p.replan_reason)
    assert (plan.final_target.x, plan.final_target.y) == second and len(plan.targets) == 0
    pts = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in plan.path.poses])
    assert np.allclose(pts[0], FINAL) and np.allclose(pts[-1], second)
    assert all(r.distance(LineString(pts)) >= 0.75 - 1e-6 for r in (rf.shape for rf in SC.reefs))
    assert list(plan.key_node_indices) == [len(pts) - 1]


@pytest.mark.parametrize("catch, reach", [(0.3, 0.55), (0.5, 0.35), (1.0, 0.35)])
def test_node_settings_reach_intercepts_at_the_homing_clearance(catch, reach):
    from global_planner.node import PlannerNodeSettings
    s = PlannerNodeSettings(capture_radius_m=0.35, safety_margin_m=0.5, catch_margin_m=catch)
    assert s.reach_tolerance_m == pytest.approx(reach)


@pytest.mark.parametrize("name", ["catch_margin_m", "start_lead_max_s", "turn_rate_radps"])
@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_node_settings_reject_a_bad_margin_lead_or_turn_rate(name, bad):
    from global_planner.node import PlannerNodeSettings
    with pytest.raises(ValueError, match=name):
        PlannerNodeSettings(**{name: bad})


def test_node_settings_reject_a_zero_turn_rate():
    from global_planner.node import PlannerNodeSettings
    assert PlannerNodeSettings(start_lead_max_s=0.0).start_lead_max_s == 0.0     # 0 = no lead
    with pytest.raises(ValueError, match="turn_rate_radps"):
        PlannerNodeSettings(turn_rate_radps=0.0)


@pytest.mark.parametrize("cruise, sprint, fraction, want", [(0.75, True, 1.0, (0.6, 0.8)), (0.55, True, 0.75, (0.44, 0.6)),
                                                          (0.55, False, 1.0, (0.44, None))])
def test_node_settings_time_plans_at_the_cruise_and_sprint_speeds(cruise, sprint, fraction, want):
    from global_planner.node import PlannerNodeSettings
    s = PlannerNodeSettings(boat_speed_mps=0.8, cruise_speed_fraction=cruise, sprint=sprint, sprint_speed_fraction=fraction)
    assert s.cruise_speed_mps == pytest.approx(want[0])
    assert (s.sprint_speed_mps is None) if want[1] is None else s.sprint_speed_mps == pytest.approx(want[1])
    with pytest.raises(ValueError, match="sprint_speed_fraction"):
        PlannerNodeSettings(sprint_speed_fraction=0.0)


def test_node_plans_round_a_moving_obstacle_it_would_meet(ros):
    """No floaters; the way west below reef_c has an eastbound obstacle (/asv/obstacles) coming
    along it (reported where it is at every report, so the plan sees the same whenever it is made).
    The plan's path, timed at the cruise speed, never comes within the radii plus the margin of the
    obstacle (ground truth: its constant-velocity track from the plan's time), where the path the
    planner makes without it would. A malformed obstacle list is rejected, not fatal."""
    from global_planner.planner import PlanRequest, plan_mission
    from global_planner.rrt import RrtSettings
    from global_planner.traffic import ObstacleTrack, Traffic
    from global_planner.visibility import VisibilityGraph

    boat, final, obstacle = (6.75, 4.4), (2.0, 4.2), (4.0, 4.2, 0.2, 0.0, 0.3)
    w = World(ros, boat_xy=boat, with_predictions=False, obstacle=obstacle)
    w.bad_obstacle = True
    proc = ros.start("global_planner.node", name="global_planner", params_file=CONFIG,
                     params={"use_sim_time": True, "variant": "improved", "seed": 3,
                             "final_targets_xy": [*final], "hull_radius_m": SC.hull_radius_m,
                             "boat_speed_mps": SC.max_speed_mps, "first_plan_wait_s": 3.0})
    ros.wait_for(lambda: bool(w.plans), 60.0, "a plan to the final target")
    plan = w.plans[0]
    pts = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in plan.path.poses])
    t0, speed = to_sec(plan.header.stamp), SC.max_speed_mps * 0.75      # the cruise speed (cruise_speed_fraction)
    assert np.allclose(pts[-1], final)
    ros.wait_for(lambda: "plan 1 " in proc.log(), 10.0, "the first plan's log line")
    assert "1 leg(s) round moving obstacles" in proc.log()
    assert "rejected input from /asv/obstacles: obstacle 4: non-finite" in proc.log()

    def closest(path: np.ndarray) -> float:
        seg = np.hypot(*np.diff(path, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        d = np.linspace(0.0, s[-1], 2000)
        xy = np.column_stack([np.interp(d, s, path[:, 0]), np.interp(d, s, path[:, 1])])
        t = t0 + d / speed
        ob = np.column_stack([obstacle[0] + obstacle[2] * (t - t0), obstacle[1] + obstacle[3] * (t - t0)])
        return float(np.hypot(*(xy - ob).T).min())

    assert closest(pts) >= obstacle[4] + SC.hull_radius_m + 0.1 - 0.03     # (the report is up to 0.1 s older)
    world = CollisionWorld.from_scenario(SC, CollisionSettings(hull_radius_m=SC.hull_radius_m, safety_margin_m=0.5))
    blind = plan_mission(PlanRequest(world, pts[0], t0, final, None, RrtSettings.for_variant("improved", seed=3),
                                     speed, vis=VisibilityGraph(world)))
    assert closest(blind.path) < obstacle[4] + SC.hull_radius_m + 0.1
    assert all(r.distance(LineString(pts)) >= 0.75 - 1e-6 for r in (rf.shape for rf in SC.reefs))
    assert proc.alive()
