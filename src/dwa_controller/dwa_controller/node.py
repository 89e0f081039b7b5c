"""The DWA local controller node (``python -m dwa_controller.node``, node name ``dwa_controller``).

Sim time (``use_sim_time:=true``). Callbacks validate and cache; the control timer (``rate_hz``,
sim time) does the work: segment manager -> dynamic window -> critics -> command.

Subscribes: /asv/odom (Odometry, map / base_link; twist in base_link FLU, over ground),
/planner/plan (CleaningPlan, LATCHED), /planner/path (Path, LATCHED; used only while no
CleaningPlan arrived), /uav/water_map (WaterMap, LATCHED), /asv/obstacles (DynamicObstacleArray,
SENSOR), /predictor/flow_field (FlowField: the current estimate, bilinear lookup; none or
NO_ESTIMATE -> zero current), /tracker/tracks (FloaterTrackArray), /asv/collected (FloaterCollected).

Publishes: /asv/cmd_vel (TwistStamped, base_link FLU, COMMAND: linear.x = surge through the water,
angular.z = yaw rate CCW), /dwa/evaluation (DwaEvaluation, SENSOR), /dwa/markers (MarkerArray,
SENSOR), /dwa/replan_request (ReplanRequest, COMMAND) on stuck / oscillation / blocked / segment done.

Zero command: no odometry, odometry older than ``odom_timeout_s`` (sim time) or with a NaN pose,
no plan, plan older than ``plan_timeout_s`` (0 = plans never go stale), no water map yet
(``require_map``), and after the final target is reached (hold) -- unless a moving obstacle is predicted
to hit the holding boat (then the DWA moves it, aiming at the final target), or the current has
pushed it beyond ``station_keep_radius_m`` (then it approaches the target again).

Parameters: the DwaSettings fields without prefix (``max_speed_mps``, ``max_accel_mps2``,
``hull_radius_m``, ...), the SegmentSettings fields without prefix (``arrive_radius_m``, ...),
the node's own (``rate_hz``, timeouts, ...), ``progress.*`` (ProgressSettings) and
``critics.<name>.*`` for every critic (``critics.heading.weight``, ``critics.apf.safety_distance_m``, ...).
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, TwistStamped
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from asv_common import qos
from asv_common.frames import yaw_from_quaternion
from asv_common.lockstep import LockstepNode
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding, spec
from asv_common.timeutil import from_sec, now_sec, to_sec
from asv_common.validate import RejectCounter, check_header, finite
from asv_uav_msgs.msg import (CleaningPlan, CleaningTarget, DwaEvaluation, DwaSample,
                              DynamicObstacleArray, FloaterCollected, FloaterTrackArray, FlowField,
                              ReplanRequest, WaterMap)

from .costmap import DistanceField, GridCurrent, build_distance_field
from .critics import CRITIC_TYPES, ObstacleSet
from .dwa import BoatState, DwaPlanner, DwaResult, DwaSettings, LocalProblem, hold_threatened
from .progress import (OscillationChecker, ProgressChecker, ProgressSettings, Recovery,
                       stale_reason)
from .segments import (CollectedEvent, PlanInput, SegmentManager, SegmentSettings, SegmentStatus,
                       TrackInfo)
from .surge import SurgeEstimator


@dataclass(frozen=True)
class NodeSettings:
    rate_hz: float = field(default=10.0, metadata=spec("control rate [1/sim s]", 0.1, 200.0))
    odom_timeout_s: float = field(default=0.5, metadata=spec("odometry older than this stops the boat [sim s]", 0.01, 60.0))
    plan_timeout_s: float = field(default=0.0, metadata=spec("a plan older than this stops the boat; 0 = never stale [sim s]", 0.0, 1e6))
    obstacles_timeout_s: float = field(default=1.0, metadata=spec("obstacle lists older than this are dropped [sim s]", 0.01, 60.0))
    flow_timeout_s: float = field(default=120.0, metadata=spec("a current estimate older than this counts as none [sim s]", 0.1, 1e6))
    tracks_timeout_s: float = field(default=5.0, metadata=spec("track lists older than this are not used [sim s]", 0.1, 1e6))
    replan_min_interval_s: float = field(default=3.0, metadata=spec("least time between two replan requests of one reason [sim s]", 0.0, 1e4))
    map_resolution_m: float = field(default=0.05, metadata=spec("distance-field cell size [m]", 0.01, 5.0))
    evaluation_every_n: int = field(default=5, metadata=spec(
        "publish /dwa/evaluation (every sample: costly to serialise) every n-th cycle (0 = never)", 0, 1000))
    marker_rollouts: int = field(default=12, metadata=spec("rollouts drawn in /dwa/markers besides the best", 0, 1000))
    require_map: bool = field(default=True, metadata=spec(
        "hold (zero command) until a water map arrived: without it reefs and banks are unknown"))
    hold_evade_margin_m: float = field(default=0.15, metadata=spec(
        "holding at the final target, an obstacle predicted closer than this makes the DWA move away [m]", 0.0, 10.0))
    surge_model_tolerance_mps: float = field(default=0.3, metadata=spec(
        "the window starts from the modelled response to the last command while it is within this of the measured "
        "surge (ground velocity minus the estimated current, off where the current estimate is) [m/s]; 0 = measured",
        0.0, 10.0))

    def __post_init__(self) -> None:
        for name in ("rate_hz", "odom_timeout_s", "obstacles_timeout_s", "flow_timeout_s",
                     "tracks_timeout_s", "map_resolution_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be finite and > 0, got {v}")
        for name in ("plan_timeout_s", "replan_min_interval_s", "hold_evade_margin_m", "surge_model_tolerance_mps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name}: must be finite and >= 0, got {v}")
        if self.evaluation_every_n < 0:
            raise ValueError(f"evaluation_every_n: must be >= 0, got {self.evaluation_every_n}")
        if self.marker_rollouts < 0:
            raise ValueError(f"marker_rollouts: must be >= 0, got {self.marker_rollouts}")


@dataclass(frozen=True)
class _Odom:
    t_s: float
    x: float
    y: float
    yaw: float
    vx_body: float   # ground velocity in base_link FLU [m/s]
    vy_body: float
    wz: float


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


class DwaControllerNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__("dwa_controller")
        self._rejects = RejectCounter(self.get_logger(), "dwa_controller")
        self._node_b = SettingsBinding(self, NodeSettings, on_change=self._node_changed)
        self._dwa_b = SettingsBinding(self, DwaSettings, on_change=lambda _s: self._rebuild_planner())
        self._seg_b = SettingsBinding(self, SegmentSettings, on_change=self._seg_changed)
        self._prog_b = SettingsBinding(self, ProgressSettings, prefix="progress.",
                                       on_change=self._prog_changed)
        self._critic_b = {name: SettingsBinding(self, scls, prefix=f"critics.{name}.",
                                                on_change=lambda _s: self._rebuild_planner())
                          for name, (_cls, scls) in CRITIC_TYPES.items()}
        self._rebuild_planner()
        self._segments = SegmentManager(self._seg_b.settings)
        self._progress = ProgressChecker(self._prog_b.settings)
        self._oscillation = OscillationChecker(self._prog_b.settings)
        self._recovery = Recovery(self._prog_b.settings)

        # cached inputs (written by callbacks only)
        self._odom: _Odom | None = None
        self._odom_bad: str | None = None
        self._plan: PlanInput | None = None
        self._plan_t_s = 0.0
        self._have_cleaning_plan = False
        self._path_plans = 0
        self._map_msg: WaterMap | None = None
        self._map_dirty = False
        self._field: DistanceField | None = None
        self._obstacles: tuple[float, ObstacleSet] | None = None
        self._current: tuple[float, GridCurrent | None] | None = None
        self._tracks: tuple[float, dict[int, TrackInfo]] | None = None
        self._collected: deque[CollectedEvent] = deque(maxlen=100)

        # controller state (timer only)
        self._last_replan: dict[int, float] = {}
        self._cycle = 0
        self._hold_logged = False
        self._last_status: SegmentStatus | None = None

        self._pub_cmd = self.create_publisher(TwistStamped, "/asv/cmd_vel", qos.COMMAND)
        self._pub_eval = self.create_publisher(DwaEvaluation, "/dwa/evaluation", qos.SENSOR)
        self._pub_markers = self.create_publisher(MarkerArray, "/dwa/markers", qos.SENSOR)
        self._pub_replan = self.create_publisher(ReplanRequest, "/dwa/replan_request", qos.COMMAND)
        self.create_subscription(Odometry, "/asv/odom", self._on_odom, qos.STATE)
        self.create_subscription(CleaningPlan, "/planner/plan", self._on_plan, qos.LATCHED)
        self.create_subscription(Path, "/planner/path", self._on_path, qos.LATCHED)
        self.create_subscription(WaterMap, "/uav/water_map", self._on_map, qos.LATCHED)
        self.create_subscription(DynamicObstacleArray, "/asv/obstacles", self._on_obstacles, qos.SENSOR)
        self.create_subscription(FlowField, "/predictor/flow_field", self._on_flow, qos.SENSOR)
        self.create_subscription(FloaterTrackArray, "/tracker/tracks", self._on_tracks, qos.STATE)
        self.create_subscription(FloaterCollected, "/asv/collected", self._on_collected, qos.STATE)
        self._timer = None
        self._make_timer()
        s = self._dwa_b.settings
        self.get_logger().info(
            f"dwa_controller up: {s.v_samples}x{s.w_samples} samples, {s.n_steps} steps of {s.step_s} s, "
            f"v_max {s.max_speed_mps} m/s, a_max {s.max_accel_mps2} m/s^2, hull {s.hull_radius_m} m, "
            f"critics {', '.join(c.name for c in self._planner.critics)}")

    # --- settings ---------------------------------------------------------------------------
    def _rebuild_planner(self) -> None:
        # (the bindings call on_change only for later parameter changes, never while constructing)
        critics = [cls(self._critic_b[name].settings) for name, (cls, _s) in CRITIC_TYPES.items()]
        self._planner = DwaPlanner(self._dwa_b.settings, critics)
        self._rebuild_surge()

    def _rebuild_surge(self) -> None:
        # (a binding holds its new settings before it calls on_change)
        self._surge = SurgeEstimator(self._dwa_b.settings.max_accel_mps2, self._node_b.settings.surge_model_tolerance_mps)

    def _make_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self.create_timer(1.0 / self._node_b.settings.rate_hz, self._control)

    def _node_changed(self, s: NodeSettings) -> None:
        self._make_timer()
        self._rebuild_surge()
        self._map_dirty = self._map_msg is not None

    def _seg_changed(self, s: SegmentSettings) -> None:
        self._segments.settings = s

    def _prog_changed(self, s: ProgressSettings) -> None:
        self._progress.settings = s
        self._oscillation.settings = s
        self._recovery.settings = s

    # --- callbacks: validate and cache ------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        reason = check_header(msg.header, now_sec(self))
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        tw = msg.twist.twist
        if reason is None and not msg.child_frame_id:
            reason = "empty child_frame_id"
        if reason is None and not finite(p.x, p.y, q.x, q.y, q.z, q.w):
            reason = "non-finite pose"
            self._odom_bad = reason
        if reason is None and not (0.5 < math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) < 1.5):
            reason = "orientation is not a unit quaternion"
        if reason is None and not finite(tw.linear.x, tw.linear.y, tw.angular.z):
            reason = "non-finite twist"
        if reason is not None:
            self._rejects.reject("/asv/odom", reason)
            return
        self._odom_bad = None
        self._odom = _Odom(to_sec(msg.header.stamp), float(p.x), float(p.y), yaw_from_quaternion(q),
                           float(tw.linear.x), float(tw.linear.y), float(tw.angular.z))

    def _on_plan(self, msg: CleaningPlan) -> None:
        reason = check_header(msg.header, now_sec(self))
        if reason is None:
            reason = self._check_path(msg.path)
        if reason is None:
            planned = [int(t.track_id) for t in msg.targets if t.status == CleaningTarget.STATUS_PLANNED]
            keys = [int(k) for k in msg.key_node_indices]
            if not keys:
                reason = "no key nodes"
            elif len(planned) < len(keys) - 1:
                reason = f"{len(keys) - 1} intercept key nodes but {len(planned)} planned targets"
        if reason is None:
            xy = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in msg.path.poses])
            try:
                plan = PlanInput(int(msg.plan_id), xy, tuple(keys), tuple(planned[:len(keys) - 1]))
            except ValueError as exc:
                reason = str(exc)
        if reason is not None:
            self._rejects.reject("/planner/plan", reason)
            return
        self._plan, self._plan_t_s, self._have_cleaning_plan = plan, to_sec(msg.header.stamp), True

    def _check_path(self, path: Path) -> str | None:
        if not path.poses:
            return "empty path"
        for ps in path.poses:
            if not finite(ps.pose.position.x, ps.pose.position.y):
                return "non-finite path pose"
        return None

    def _on_path(self, msg: Path) -> None:
        if self._have_cleaning_plan:
            return
        reason = check_header(msg.header, now_sec(self)) or self._check_path(msg)
        if reason is not None:
            self._rejects.reject("/planner/path", reason)
            return
        self._path_plans += 1
        xy = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in msg.poses])
        # bare paths get negative ids, so they never collide with a CleaningPlan's plan_id
        self._plan = PlanInput.from_path(-self._path_plans, xy)
        self._plan_t_s = to_sec(msg.header.stamp)

    def _on_map(self, msg: WaterMap) -> None:
        reason = check_header(msg.header, now_sec(self))
        polys = [msg.boundary] + list(msg.obstacles)
        if reason is None and any(not finite(*(c for pt in poly.points for c in (pt.x, pt.y))) for poly in polys):
            reason = "non-finite polygon point"
        if reason is None and any(0 < len(poly.points) < 3 for poly in msg.obstacles):
            reason = "obstacle polygon with fewer than 3 points"
        if reason is not None:
            self._rejects.reject("/uav/water_map", reason)
            return
        self._map_msg, self._map_dirty = msg, True

    def _on_obstacles(self, msg: DynamicObstacleArray) -> None:
        reason = check_header(msg.header, now_sec(self))
        if reason is None:
            for o in msg.obstacles:
                if not finite(o.position.x, o.position.y, o.velocity.x, o.velocity.y, o.radius_m) \
                        or o.radius_m < 0.0:
                    reason = f"obstacle {o.id}: non-finite value or negative radius"
                    break
        if reason is not None:
            self._rejects.reject("/asv/obstacles", reason)
            return
        ob = msg.obstacles
        self._obstacles = (to_sec(msg.header.stamp), ObstacleSet(
            np.array([[o.position.x, o.position.y] for o in ob], dtype=float).reshape(-1, 2),
            np.array([[o.velocity.x, o.velocity.y] for o in ob], dtype=float).reshape(-1, 2),
            np.array([o.radius_m for o in ob], dtype=float)))

    def _on_flow(self, msg: FlowField) -> None:
        reason = check_header(msg.header, now_sec(self))
        grid = None
        if reason is None and msg.state == FlowField.STATE_ESTIMATED:
            try:
                grid = GridCurrent.from_arrays(msg.origin_x, msg.origin_y, msg.resolution_m,
                                               int(msg.width), int(msg.height), msg.u_mean, msg.v_mean)
            except ValueError as exc:
                reason = str(exc)
        if reason is not None:
            self._rejects.reject("/predictor/flow_field", reason)
            return
        self._current = (to_sec(msg.header.stamp), grid)

    def _on_tracks(self, msg: FloaterTrackArray) -> None:
        reason = check_header(msg.header, now_sec(self))
        if reason is not None:
            self._rejects.reject("/tracker/tracks", reason)
            return
        tracks = {}
        for t in msg.tracks:
            if finite(t.position.x, t.position.y):
                vel = (float(t.velocity.x), float(t.velocity.y)) if finite(t.velocity.x, t.velocity.y) else (0.0, 0.0)
                tracks[int(t.id)] = TrackInfo(int(t.id), (float(t.position.x), float(t.position.y)), int(t.status), vel)
        self._tracks = (to_sec(msg.header.stamp), tracks)

    def _on_collected(self, msg: FloaterCollected) -> None:
        reason = check_header(msg.header, now_sec(self))
        if reason is None and not finite(msg.position.x, msg.position.y):
            reason = "non-finite position"
        if reason is not None:
            self._rejects.reject("/asv/collected", reason)
            return
        self._collected.append(CollectedEvent(to_sec(msg.header.stamp),
                                              (float(msg.position.x), float(msg.position.y))))

    # --- the control cycle --------------------------------------------------------------------
    def _fresh(self, item, now: float, timeout: float):
        if item is None or now - item[0] > timeout:
            return None
        return item[1]

    def _control(self) -> None:
        t_wall = time.perf_counter()
        now = now_sec(self)
        ns = self._node_b.settings
        self._cycle += 1
        if self._map_dirty:
            self._rebuild_field()
        odom = self._odom
        if self._odom_bad is not None:
            return self._stop(now, f"odometry rejected: {self._odom_bad}")
        why = stale_reason("odometry", None if odom is None else odom.t_s, now, ns.odom_timeout_s)
        if why is not None:
            return self._stop(now, why, warn=odom is not None)
        why = stale_reason("plan", None if self._plan is None else self._plan_t_s, now, ns.plan_timeout_s)
        if why is not None:
            return self._stop(now, why, warn=self._plan is not None)
        if ns.require_map and self._field is None:
            return self._stop(now, "no water map yet (reefs unknown)", warn=False)
        if self._segments.set_plan(self._plan):
            self._on_new_plan()
        tracks = self._fresh(self._tracks, now, ns.tracks_timeout_s)
        events = list(self._collected)
        self._collected.clear()
        xy = (odom.x, odom.y)
        sight = None if self._field is None else self._field.line_of_sight(self._seg_b.settings.sight_clearance_m)
        status = self._segments.update(xy, now, tracks, events, sight)
        self._last_status = status
        for d in status.done:
            what = "final target" if d.track_id is None else f"track {d.track_id}"
            self.get_logger().info(f"segment {d.index} ({what}) done: {d.reason}")
            self._request_replan(now, ReplanRequest.REASON_SEGMENT_DONE,
                                 f"segment {d.index} ({what}) {d.reason}", force=True)
            self._progress.reset()
            self._oscillation.reset()
        obstacles = self._obstacles_now(now)
        if status.finished:
            if not self._hold_logged:
                self.get_logger().info("final target reached: holding (zero command)")
                self._hold_logged = True
            if not hold_threatened(self._dwa_b.settings, xy, obstacles, ns.hold_evade_margin_m):
                return self._stop(now, "final target reached", warn=False, status=status)
            self.get_logger().warning("holding at the final target: a moving obstacle is coming, "
                                      "moving out of its way", throttle_duration_sec=5.0)
        current = self._fresh(self._current, now, ns.flow_timeout_s)
        if self._recovery.active(now):
            v, w = self._recovery.command(now, xy, odom.yaw, status.goal_xy)
            self._publish_cmd(now, v, w)
            return
        state = self._boat_state(odom, current, now)
        problem = LocalProblem(goal_xy=tuple(status.goal_xy), path_xy=status.path_xy,
                               distance_field=self._field, obstacles=obstacles, current=current,
                               speed_cap_mps=None if status.finished else status.speed_cap_mps,
                               goal_velocity_mps=status.goal_velocity_mps, homing=status.homing)
        res = self._planner.plan(state, problem)
        if res.blocked:
            if res.evading:
                self.get_logger().warning("every DWA sample meets a reef or a moving obstacle within the "
                                          "horizon: taking the least-bad one (latest contact / largest clearance)",
                                          throttle_duration_sec=5.0)
            else:
                self.get_logger().warning("every DWA sample collides and no clearance is known: stopping",
                                          throttle_duration_sec=5.0)
            self._request_replan(now, ReplanRequest.REASON_BLOCKED,
                                 f"all {res.total.size} samples invalid at ({odom.x:.2f}, {odom.y:.2f})")
            self._progress.reset()
        elif not status.finished:      # (evading while holding is no lack of progress)
            if self._progress.check(xy, now, status.progress_m, (status.index, status.homing)):
                self.get_logger().warning("no progress: rotating towards the goal and asking for a replan")
                self._recovery.start(Recovery.ROTATE, now)
                self._request_replan(now, ReplanRequest.REASON_STUCK,
                                     f"moved < {self._prog_b.settings.required_movement_radius_m} m in "
                                     f"{self._prog_b.settings.movement_time_allowance_s} s")
            elif self._oscillation.add(now, res.w_radps):
                self.get_logger().warning("oscillating: stopping briefly and asking for a replan")
                self._recovery.start(Recovery.STOP, now)
                self._request_replan(now, ReplanRequest.REASON_OSCILLATING, "yaw-rate sign flips")
        self._publish_cmd(now, res.v_mps, res.w_radps)
        self._publish_debug(now, res, status, time.perf_counter() - t_wall)

    def _on_new_plan(self) -> None:
        self.get_logger().info(f"following plan {self._plan.plan_id}: {len(self._plan.key_node_indices)} "
                               f"segment(s), {len(self._plan.path_xy)} poses")
        self._progress.reset()
        self._oscillation.reset()
        self._recovery.cancel()
        self._hold_logged = False

    def _rebuild_field(self) -> None:
        msg = self._map_msg
        self._map_dirty = False
        t0 = time.perf_counter()
        boundary = [(p.x, p.y) for p in msg.boundary.points]
        obstacles = [[(p.x, p.y) for p in poly.points] for poly in msg.obstacles if len(poly.points) >= 3]
        try:
            self._field = build_distance_field(boundary if len(boundary) >= 3 else None, obstacles,
                                               self._node_b.settings.map_resolution_m)
        except ValueError as exc:
            self._rejects.reject("/uav/water_map", str(exc))
            return
        self.get_logger().info(f"distance field {self._field.shape[1]}x{self._field.shape[0]} for "
                               f"{len(obstacles)} obstacle(s) in {1e3 * (time.perf_counter() - t0):.0f} ms")

    def _boat_state(self, odom: _Odom, current: GridCurrent | None, now: float) -> BoatState:
        """Surge through the water: the ground velocity minus the current, along the bow, or the
        modelled response to the last command while the two agree (surge.py)."""
        c, s = math.cos(odom.yaw), math.sin(odom.yaw)
        gx = c * odom.vx_body - s * odom.vy_body
        gy = s * odom.vx_body + c * odom.vy_body
        if current is not None:
            cu = current(np.array([odom.x, odom.y]))
            gx, gy = gx - float(cu[0]), gy - float(cu[1])
        return BoatState(odom.x, odom.y, odom.yaw, self._surge.estimate(now, c * gx + s * gy), odom.wz)

    def _obstacles_now(self, now: float) -> ObstacleSet | None:
        if self._obstacles is None:
            return None
        t, ob = self._obstacles
        if now - t > self._node_b.settings.obstacles_timeout_s:
            return None
        return ObstacleSet(ob.xy, ob.vel, ob.radius_m, age_s=max(0.0, now - t))

    def _stop(self, now: float, why: str, *, warn: bool = True, status: SegmentStatus | None = None) -> None:
        if warn:
            self.get_logger().warning(f"zero command: {why}", throttle_duration_sec=5.0)
        else:
            self.get_logger().info(f"zero command: {why}", throttle_duration_sec=10.0)
        self._progress.reset()
        self._oscillation.reset()
        self._publish_cmd(now, 0.0, 0.0)
        if status is not None:
            self._publish_target_marker(now, status)

    def _request_replan(self, now: float, reason: int, detail: str, force: bool = False) -> None:
        last = self._last_replan.get(reason, -math.inf)
        if not force and now - last < self._node_b.settings.replan_min_interval_s:
            return
        self._last_replan[reason] = now
        m = ReplanRequest()
        m.header.stamp = from_sec(max(now, 0.0))
        m.header.frame_id = "map"
        m.reason = reason
        m.detail = detail
        self._pub_replan.publish(m)

    # --- publishing ---------------------------------------------------------------------------
    def _publish_cmd(self, now: float, v: float, w: float) -> None:
        m = TwistStamped()
        m.header.stamp = from_sec(max(now, 0.0))
        m.header.frame_id = "base_link"
        m.twist.linear.x = float(v)
        m.twist.angular.z = float(w)
        self._pub_cmd.publish(m)
        self._surge.commanded(v)

    def _publish_debug(self, now: float, res: DwaResult, status: SegmentStatus, cycle_s: float) -> None:
        ns = self._node_b.settings
        stamp = from_sec(max(now, 0.0))
        # debug output costs most of a cycle to build: only for someone listening (viewer, recorder)
        if ns.evaluation_every_n and self._cycle % ns.evaluation_every_n == 0 \
                and self._pub_eval.get_subscription_count() > 0:
            ev = DwaEvaluation()
            ev.header.stamp = stamp
            ev.header.frame_id = "map"
            ev.critic_names = list(res.critic_names)
            ev.critic_weights = [float(x) for x in res.critic_weights]
            v, w = res.rollouts.v_cmd.tolist(), res.rollouts.w_cmd.tolist()
            valid, total, costs = res.valid.tolist(), res.total.tolist(), res.costs.tolist()
            ev.samples = [DwaSample(v_mps=v[i], w_radps=w[i], valid=valid[i], total=total[i],
                                    critic_costs=costs[i]) for i in range(len(v))]
            ev.best_index = int(res.best_index)
            ev.segment_target = Point(x=float(status.key_xy[0]), y=float(status.key_xy[1]), z=0.0)
            ev.segment_index = int(status.index)
            ev.cycle_time_s = float(cycle_s)
            self._pub_eval.publish(ev)
        if self._pub_markers.get_subscription_count() > 0:
            self._pub_markers.publish(self._markers(stamp, res, status))

    def _marker(self, stamp, mid: int, ns: str, mtype: int, color: ColorRGBA, scale: float) -> Marker:
        mk = Marker()
        mk.header.stamp = stamp
        mk.header.frame_id = "map"
        mk.ns = ns
        mk.id = mid
        mk.type = mtype
        mk.action = Marker.ADD
        mk.pose.orientation.w = 1.0
        mk.scale.x = mk.scale.y = mk.scale.z = float(scale)
        mk.color = color
        mk.lifetime = Duration(sec=1, nanosec=0)
        return mk

    def _target_markers(self, stamp, status: SegmentStatus) -> list[Marker]:
        out = []
        for mid, (xy, col, ns) in enumerate(((status.key_xy, _color(1.0, 0.5, 0.0), "segment_target"),
                                             (status.goal_xy, _color(0.0, 0.8, 1.0), "local_goal"))):
            if xy is None:
                continue
            mk = self._marker(stamp, mid, ns, Marker.SPHERE, col, 0.3 if mid == 0 else 0.15)
            mk.pose.position = Point(x=float(xy[0]), y=float(xy[1]), z=0.0)
            out.append(mk)
        return out

    def _publish_target_marker(self, now: float, status: SegmentStatus) -> None:
        arr = MarkerArray()
        arr.markers = self._target_markers(from_sec(max(now, 0.0)), status)
        self._pub_markers.publish(arr)

    def _markers(self, stamp, res: DwaResult, status: SegmentStatus) -> MarkerArray:
        arr = MarkerArray()
        ro = res.rollouts
        n = ro.n_samples
        k = min(self._node_b.settings.marker_rollouts, n)
        picks = np.unique(np.linspace(0, n - 1, k).round().astype(int)) if k > 0 else np.zeros(0, int)
        for j, i in enumerate(picks):
            col = _color(0.6, 0.6, 0.6, 0.5) if res.valid[i] else _color(1.0, 0.0, 0.0, 0.4)
            mk = self._marker(stamp, j, "rollouts", Marker.LINE_STRIP, col, 0.02)
            mk.points = [Point(x=float(ro.start_xy[0]), y=float(ro.start_xy[1]), z=0.0)] + \
                [Point(x=float(p[0]), y=float(p[1]), z=0.0) for p in ro.xy[i]]
            arr.markers.append(mk)
        if res.best_index >= 0:
            mk = self._marker(stamp, 0, "best", Marker.LINE_STRIP, _color(0.0, 1.0, 0.0), 0.05)
            mk.points = [Point(x=float(ro.start_xy[0]), y=float(ro.start_xy[1]), z=0.0)] + \
                [Point(x=float(p[0]), y=float(p[1]), z=0.0) for p in ro.xy[res.best_index]]
            arr.markers.append(mk)
        arr.markers.extend(self._target_markers(stamp, status))
        return arr


def main(args=None) -> None:
    run_node(lambda: DwaControllerNode(), args)


if __name__ == "__main__":
    main()
