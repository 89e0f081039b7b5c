"""The DWA local controller node (``python -m dwa_controller.node``, node name ``dwa_controller``).

Sim time (``use_sim_time:=true``). Callbacks validate and cache (in core types); the control timer
(``rate_hz``, sim time) hands the cached inputs to :class:`controller.LocalController` (every
decision of the cycle: stale-input stops, segments, hold, recovery, DWA, replan requests) and
publishes what it returns.

Subscribes: /asv/odom (Odometry, map / base_link; twist in base_link FLU, over ground),
/planner/plan (CleaningPlan, LATCHED), /planner/path (Path, LATCHED; used only while no
CleaningPlan arrived), /uav/water_map (WaterMap, LATCHED), /asv/obstacles (DynamicObstacleArray,
SENSOR), /predictor/flow_field (FlowField: the current estimate, bilinear lookup; none or
NO_ESTIMATE -> zero current), /tracker/tracks (FloaterTrackArray), /asv/collected (FloaterCollected).

Publishes: /asv/cmd_vel (TwistStamped, base_link FLU, COMMAND: linear.x = surge through the water,
angular.z = yaw rate CCW), /dwa/evaluation (DwaEvaluation, SENSOR), /dwa/markers (MarkerArray,
VIEW: reliable, for RViz), /dwa/replan_request (ReplanRequest, COMMAND) on stuck / oscillation / blocked / segment done.

Zero command: no odometry, odometry older than ``odom_timeout_s`` (sim time) or with a NaN pose,
no plan, plan older than ``plan_timeout_s`` (0 = plans never go stale), no water map yet
(``require_map``), and after the final target is reached (hold) -- unless a moving obstacle is predicted
to hit the holding boat (then the DWA moves it, aiming at the final target), or the current has
pushed it beyond ``station_keep_radius_m`` (then it approaches the target again).

Parameters: the DwaSettings fields without prefix (``max_speed_mps``, ``max_accel_mps2``,
``hull_radius_m``, ...), the SegmentSettings fields without prefix (``arrive_radius_m``, ...),
the NodeSettings fields (controller.py: ``rate_hz``, timeouts, ...), ``progress.*`` (ProgressSettings) and
``critics.<name>.*`` for every critic (``critics.heading.weight``, ``critics.apf.safety_distance_m``, ...).
"""
from __future__ import annotations

import math
import time
from collections import deque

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
from asv_common.params import SettingsBinding
from asv_common.timeutil import from_sec, now_sec, to_sec
from asv_common.validate import RejectCounter, check_dynamic_obstacles, check_header, finite
from asv_uav_msgs.msg import (CleaningPlan, CleaningTarget, DwaEvaluation, DwaSample,
                              DynamicObstacleArray, FloaterCollected, FloaterTrackArray, FlowField,
                              ReplanRequest, WaterMap)

from .controller import (COLLECTED_BUFFER, MODE_DWA, MODE_HOLDING, PARAMETER_GROUPS, ControllerConfig,
                         ControllerInputs, ControllerOutput, LocalController, NodeSettings, OdomSample, Stamped)
from .costmap import DistanceField, GridCurrent, build_distance_field
from .critics import ObstacleSet
from .dwa import DwaResult
from .segments import CollectedEvent, PlanInput, SegmentStatus, TrackInfo

__all__ = ["DwaControllerNode", "NodeSettings", "main"]


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _not_before(target: CleaningTarget) -> float | None:
    """A target's not-before time [s] (None: a zero stamp, any time)."""
    t = target.not_before
    return None if t.sec == 0 and t.nanosec == 0 else to_sec(t)


class DwaControllerNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__("dwa_controller")
        self._rejects = RejectCounter(self.get_logger(), "dwa_controller")
        self._bindings = {key: SettingsBinding(self, scls, prefix=prefix, on_change=self._settings_changed)
                          for key, prefix, scls in PARAMETER_GROUPS}
        self._controller = LocalController(self._config())

        # cached inputs (written by callbacks only)
        self._odom: OdomSample | None = None
        self._odom_bad: str | None = None
        self._plan: Stamped[PlanInput] | None = None
        self._have_cleaning_plan = False
        self._path_plans = 0
        self._map_msg: WaterMap | None = None
        self._map_dirty = False
        self._field: DistanceField | None = None
        self._obstacles: Stamped[ObstacleSet] | None = None
        self._current: Stamped[GridCurrent | None] | None = None
        self._tracks: Stamped[dict[int, TrackInfo]] | None = None
        self._collected: deque[CollectedEvent] = deque(maxlen=COLLECTED_BUFFER)   # since the last cycle
        self._cycle = 0

        self._pub_cmd = self.create_publisher(TwistStamped, "asv/cmd_vel", qos.COMMAND)
        self._pub_eval = self.create_publisher(DwaEvaluation, "dwa/evaluation", qos.SENSOR)
        self._pub_markers = self.create_publisher(MarkerArray, "dwa/markers", qos.VIEW)
        self._pub_replan = self.create_publisher(ReplanRequest, "dwa/replan_request", qos.COMMAND)
        self.create_subscription(Odometry, "asv/odom", self._on_odom, qos.STATE)
        self.create_subscription(CleaningPlan, "planner/plan", self._on_plan, qos.LATCHED)
        self.create_subscription(Path, "planner/path", self._on_path, qos.LATCHED)
        self.create_subscription(WaterMap, "uav/water_map", self._on_map, qos.LATCHED)
        self.create_subscription(DynamicObstacleArray, "asv/obstacles", self._on_obstacles, qos.SENSOR)
        self.create_subscription(FlowField, "predictor/flow_field", self._on_flow, qos.SENSOR)
        self.create_subscription(FloaterTrackArray, "tracker/tracks", self._on_tracks, qos.STATE)
        self.create_subscription(FloaterCollected, "asv/collected", self._on_collected, qos.STATE)
        self._timer = None
        self._make_timer()
        s = self._controller.config.dwa
        self.get_logger().info(
            f"dwa_controller up: {s.v_samples}x{s.w_samples} samples, {s.n_steps} steps of {s.step_s} s, "
            f"v_max {s.max_speed_mps} m/s, a_max {s.max_accel_mps2} m/s^2, hull {s.hull_radius_m} m, "
            f"critics {', '.join(c.name for c in self._controller.planner.critics)}")

    # --- settings ---------------------------------------------------------------------------
    def _config(self) -> ControllerConfig:
        return ControllerConfig.from_groups({key: b.settings for key, b in self._bindings.items()})

    def _settings_changed(self, _s) -> None:
        # (a binding holds its new settings before it calls on_change; the bindings call it only
        # for later parameter changes, never while constructing)
        old = self._controller.config.node
        self._controller.configure(self._config())
        new = self._controller.config.node
        if new.rate_hz != old.rate_hz:
            self._make_timer()
        if (new.map_resolution_m, new.map_max_cells) != (old.map_resolution_m, old.map_max_cells):
            self._map_dirty = self._map_msg is not None

    def _make_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self.create_timer(1.0 / self._controller.config.node.rate_hz, self._control)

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
        self._odom = OdomSample(to_sec(msg.header.stamp), float(p.x), float(p.y), yaw_from_quaternion(q),
                           float(tw.linear.x), float(tw.linear.y), float(tw.angular.z))

    def _on_plan(self, msg: CleaningPlan) -> None:
        reason = check_header(msg.header, now_sec(self))
        if reason is None:
            reason = self._check_path(msg.path)
        if reason is None:
            targets = [t for t in msg.targets if t.status == CleaningTarget.STATUS_PLANNED]
            planned = [int(t.track_id) for t in targets]
            keys = [int(k) for k in msg.key_node_indices]
            if not keys:
                reason = "no key nodes"
            elif len(planned) < len(keys) - 1:
                reason = f"{len(keys) - 1} intercept key nodes but {len(planned)} planned targets"
        if reason is None:
            xy = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in msg.path.poses])
            try:
                n = len(keys) - 1
                plan = PlanInput(int(msg.plan_id), xy, tuple(keys), tuple(planned[:n]),
                                 tuple(_not_before(t) for t in targets[:n]))
            except ValueError as exc:
                reason = str(exc)
        if reason is not None:
            self._rejects.reject("/planner/plan", reason)
            return
        self._plan, self._have_cleaning_plan = Stamped(to_sec(msg.header.stamp), plan), True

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
        self._plan = Stamped(to_sec(msg.header.stamp), PlanInput.from_path(-self._path_plans, xy))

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
        reason = check_dynamic_obstacles(msg, now_sec(self))
        if reason is not None:
            self._rejects.reject("/asv/obstacles", reason)
            return
        ob = msg.obstacles
        self._obstacles = Stamped(to_sec(msg.header.stamp), ObstacleSet(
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
        self._current = Stamped(to_sec(msg.header.stamp), grid)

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
        self._tracks = Stamped(to_sec(msg.header.stamp), tracks)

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
    def _control(self) -> None:
        t_wall = time.perf_counter()
        now = now_sec(self)
        self._cycle += 1
        if self._map_dirty:
            self._rebuild_field()
        out = self._controller.step(self._inputs(now))
        self._collected.clear()
        log = self.get_logger()
        for e in out.events:             # (throttled by the controller, on sim time)
            if e.level == "warning":
                log.warning(e.text)
            else:
                log.info(e.text)
        for r in out.replan:
            self._publish_replan(now, r.reason, r.detail)
        self._publish_cmd(now, out)
        if out.mode == MODE_DWA:
            self._publish_debug(now, out.dwa, out.status, time.perf_counter() - t_wall)
        elif out.mode == MODE_HOLDING:
            self._publish_target_marker(now, out.status)

    def _inputs(self, now: float) -> ControllerInputs:
        return ControllerInputs(now_s=now, odom=self._odom, odom_rejected=self._odom_bad, plan=self._plan,
                                distance_field=self._field, obstacles=self._obstacles, current=self._current,
                                tracks=self._tracks, collected=tuple(self._collected))

    def _rebuild_field(self) -> None:
        msg = self._map_msg
        self._map_dirty = False
        t0 = time.perf_counter()
        boundary = [(p.x, p.y) for p in msg.boundary.points]
        obstacles = [[(p.x, p.y) for p in poly.points] for poly in msg.obstacles if len(poly.points) >= 3]
        try:
            ns = self._controller.config.node
            self._field = build_distance_field(boundary if len(boundary) >= 3 else None, obstacles,
                                               ns.map_resolution_m, max_cells=ns.map_max_cells)
        except ValueError as exc:
            self._rejects.reject("/uav/water_map", str(exc))
            return
        coarse = (f" (coarsened from {ns.map_resolution_m} m: map_max_cells {ns.map_max_cells})"
                  if self._field.resolution_m > ns.map_resolution_m else "")
        self.get_logger().info(f"distance field {self._field.shape[1]}x{self._field.shape[0]} of "
                               f"{self._field.resolution_m:.3g} m{coarse} for {len(obstacles)} obstacle(s) in "
                               f"{1e3 * (time.perf_counter() - t0):.0f} ms")

    def _publish_replan(self, now: float, reason: int, detail: str) -> None:
        m = ReplanRequest()
        m.header.stamp = from_sec(max(now, 0.0))
        m.header.frame_id = "map"
        m.reason = reason
        m.detail = detail
        self._pub_replan.publish(m)

    # --- publishing ---------------------------------------------------------------------------
    def _publish_cmd(self, now: float, out: ControllerOutput) -> None:
        m = TwistStamped()
        m.header.stamp = from_sec(max(now, 0.0))
        m.header.frame_id = "base_link"
        m.twist.linear.x = float(out.v_mps)
        m.twist.angular.z = float(out.w_radps)
        self._pub_cmd.publish(m)

    def _publish_debug(self, now: float, res: DwaResult, status: SegmentStatus, cycle_s: float) -> None:
        ns = self._controller.config.node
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
        if ns.markers_every_n and self._cycle % ns.markers_every_n == 0 \
                and self._pub_markers.get_subscription_count() > 0:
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
        if self._pub_markers.get_subscription_count() == 0:     # (a viewer's topic only)
            return
        arr = MarkerArray()
        arr.markers = self._target_markers(from_sec(max(now, 0.0)), status)
        self._pub_markers.publish(arr)

    def _markers(self, stamp, res: DwaResult, status: SegmentStatus) -> MarkerArray:
        arr = MarkerArray()
        ro = res.rollouts
        n = ro.n_samples
        k = min(self._controller.config.node.marker_rollouts, n)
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
    run_node(lambda: DwaControllerNode(), args, exit_when_done=True)


if __name__ == "__main__":
    main()
