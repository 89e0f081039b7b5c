"""The simulator node (``python -m asv_sim.sim_node``, node name ``sim_node``).

Owns the :class:`~asv_sim.world.World` (truth) and the MAVLink :class:`~asv_sim.autopilot.Autopilot`.
It does NOT use sim time: it *publishes* ``/clock``. A wall timer at ``tick_hz`` advances the sim
by ``rtf`` x the wall time elapsed, in whole physics steps (at most ``max_catchup_steps`` per
tick: the sim then runs slower than requested instead of stalling), polls the autopilot (which
returns the velocity setpoint the world's boat follows) and publishes ``/clock`` every tick.

Publishes (stamps are sim time, frame ``map``, ENU): ``/sim/odom`` (Odometry truth, twist in
``base_link``), ``/sim/floaters`` (truth: id = scenario index; CONFIRMED active, COLLECTED,
LOST), ``/sim/obstacles`` (truth), ``/sim/mission_status`` (~5 Hz sim and on every change of
state), ``/sim/flow_truth`` (the true field on a grid, 1 Hz sim), ``/asv/collected`` (one
FloaterCollected per collection: the bin sensor), ``/asv/obstacles`` (the boat's lidar:
obstacles whose disc is within ``obstacle_sensor_range_m`` of the boat centre, Gaussian noise).

A bad scenario (or bad parameters) logs a clear error and exits with status 2.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import rclpy
from geometry_msgs.msg import Point, Vector3
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from asv_common import qos
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding, spec
from asv_common.timeutil import from_sec
from asv_uav_msgs.msg import (DynamicObstacle, DynamicObstacleArray, FloaterCollected, FloaterTrack,
                              FloaterTrackArray, FlowField, MissionStatus)

from .autopilot import Autopilot, AutopilotSettings, AutopilotTelemetry
from .frames import world_to_body, yaw_to_quaternion
from .scenario import ScenarioError, load_scenario, resolve_scenario
from .world import ACTIVE, COLLECTED, World

EXIT_BAD_CONFIG = 2


@dataclass(frozen=True)
class SimSettings:
    scenario_path: str = field(default="", metadata=spec("scenario YAML file (or a name under bringup/scenarios)", read_only=True))
    seed: int = field(default=0, metadata=spec("seed of the world's RNG (floater random walk, lidar noise)", 0, 2**31 - 1, read_only=True))
    rtf: float = field(default=1.0, metadata=spec("real-time factor: sim seconds per wall second", 0.01, 100.0))
    dt_s: float = field(default=0.0, metadata=spec("physics step [s] (0: the scenario's sim.dt_s)", 0.0, 1.0, read_only=True))
    timeout_s: float = field(default=0.0, metadata=spec("mission timeout [sim s] (0: the scenario's)", 0.0, 1e6, read_only=True))
    tick_hz: float = field(default=50.0, metadata=spec("wall-clock loop rate [Hz]", 1.0, 1000.0, read_only=True))
    max_catchup_steps: int = field(default=40, metadata=spec("most physics steps per tick", 1, 10000))
    truth_rate_hz: float = field(default=20.0, metadata=spec("/sim/odom, /sim/floaters, /sim/obstacles rate [1/sim s]", 0.1, 1000.0))
    mission_status_rate_hz: float = field(default=5.0, metadata=spec("/sim/mission_status rate [1/sim s]", 0.1, 100.0))
    flow_truth_rate_hz: float = field(default=1.0, metadata=spec("/sim/flow_truth rate [1/sim s]", 0.01, 100.0))
    flow_truth_resolution_m: float = field(default=0.5, metadata=spec("/sim/flow_truth cell size [m]", 0.05, 100.0, read_only=True))
    obstacle_sensor_rate_hz: float = field(default=10.0, metadata=spec("/asv/obstacles rate [1/sim s]", 0.1, 100.0))
    obstacle_sensor_range_m: float = field(default=6.0, metadata=spec("lidar range from the boat centre to an obstacle's edge [m]", 0.0, 1000.0))
    obstacle_sensor_noise_m: float = field(default=0.02, metadata=spec("lidar position noise, 1 sigma [m]", 0.0, 10.0))
    obstacle_sensor_velocity_noise_mps: float = field(default=0.02, metadata=spec("lidar velocity noise, 1 sigma [m/s]", 0.0, 10.0))

    def __post_init__(self) -> None:
        if not self.scenario_path.strip():
            raise ValueError("scenario_path: required (a scenario YAML file)")
        checks = (("rtf", self.rtf > 0.0), ("dt_s", 0.0 <= self.dt_s <= 1.0), ("timeout_s", self.timeout_s >= 0.0),
                  ("tick_hz", self.tick_hz > 0.0), ("max_catchup_steps", self.max_catchup_steps >= 1),
                  ("truth_rate_hz", self.truth_rate_hz > 0.0),
                  ("mission_status_rate_hz", self.mission_status_rate_hz > 0.0),
                  ("flow_truth_rate_hz", self.flow_truth_rate_hz > 0.0),
                  ("flow_truth_resolution_m", self.flow_truth_resolution_m > 0.0),
                  ("obstacle_sensor_rate_hz", self.obstacle_sensor_rate_hz > 0.0),
                  ("obstacle_sensor_range_m", self.obstacle_sensor_range_m >= 0.0),
                  ("obstacle_sensor_noise_m", self.obstacle_sensor_noise_m >= 0.0),
                  ("obstacle_sensor_velocity_noise_mps", self.obstacle_sensor_velocity_noise_mps >= 0.0))
        for name, ok in checks:
            v = getattr(self, name)
            if not (math.isfinite(v) and ok):
                raise ValueError(f"{name}: out of range, got {v!r}")


class _Every:
    """Due once per period of sim time."""

    def __init__(self, hz: float) -> None:
        self.period = 1.0 / hz
        self.next = 0.0

    def due(self, t: float) -> bool:
        if t + 1e-9 < self.next:
            return False
        self.next = max(self.next + self.period, t)
        return True


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__("sim_node")
        if self.get_parameter("use_sim_time").value:
            self.get_logger().warning("sim_node publishes /clock and runs on wall time: ignoring use_sim_time:=true")
            self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, False)])
        self._sim = SettingsBinding(self, SimSettings, on_change=self._sim_changed)
        self._ap_binding = SettingsBinding(self, AutopilotSettings, on_change=self._ap_changed)
        s = self._sim.settings
        path = resolve_scenario(s.scenario_path)
        self.scenario = load_scenario(path)
        self.world = World(self.scenario, seed=s.seed, dt_s=s.dt_s or None, timeout_s=s.timeout_s or None)
        self._rng = np.random.default_rng([s.seed, 1])       # lidar noise, independent of the world's
        vp = self.world.vessel_params
        self.autopilot = Autopilot(self._ap_binding.settings, home_lat_deg=self.scenario.home_lat_deg,
                                   home_lon_deg=self.scenario.home_lon_deg, max_speed_mps=vp.max_speed_mps,
                                   max_yaw_rate_radps=vp.max_yaw_rate_radps, logger=self.get_logger())
        port = self.autopilot.start()

        self._pub_clock = self.create_publisher(Clock, "/clock", qos.CLOCK)
        self._pub_odom = self.create_publisher(Odometry, "/sim/odom", qos.STATE)
        self._pub_floaters = self.create_publisher(FloaterTrackArray, "/sim/floaters", qos.STATE)
        self._pub_obstacles = self.create_publisher(DynamicObstacleArray, "/sim/obstacles", qos.STATE)
        self._pub_status = self.create_publisher(MissionStatus, "/sim/mission_status", qos.STATE)
        self._pub_flow = self.create_publisher(FlowField, "/sim/flow_truth", qos.STATE)
        self._pub_collected = self.create_publisher(FloaterCollected, "/asv/collected", qos.STATE)
        self._pub_lidar = self.create_publisher(DynamicObstacleArray, "/asv/obstacles", qos.SENSOR)
        self._make_rates(s)
        self._flow_grid = self._make_flow_grid(s.flow_truth_resolution_m)
        self._last_state = -1
        self._debt_s = 0.0
        self._last_wall = time.monotonic()
        self._overruns = 0
        self._timer = self.create_timer(1.0 / s.tick_hz, self._tick)
        self.get_logger().info(
            f"scenario '{self.scenario.name}' ({path}): {self.world.total} floaters, {len(self.scenario.reefs)} reefs, "
            f"{len(self.scenario.obstacles)} obstacles, flow {self.scenario.flow.describe()}; dt {self.world.dt_s} s, "
            f"rtf {s.rtf}, timeout {self.world.timeout_s} s; MAVLink on tcp:127.0.0.1:{port}")

    # ------------------------------------------------------------------ parameters
    def _make_rates(self, s: SimSettings) -> None:
        self._r_truth = _Every(s.truth_rate_hz)
        self._r_status = _Every(s.mission_status_rate_hz)
        self._r_flow = _Every(s.flow_truth_rate_hz)
        self._r_lidar = _Every(s.obstacle_sensor_rate_hz)

    def _sim_changed(self, s: SimSettings) -> None:
        self._make_rates(s)

    def _ap_changed(self, s: AutopilotSettings) -> None:
        self.autopilot.update_settings(s)

    def _make_flow_grid(self, res: float):
        x0, y0, x1, y1 = self.scenario.area
        w = max(1, int(math.ceil((x1 - x0) / res - 1e-9)))
        h = max(1, int(math.ceil((y1 - y0) / res - 1e-9)))
        xs = x0 + (np.arange(w) + 0.5) * res
        ys = y0 + (np.arange(h) + 0.5) * res
        gx, gy = np.meshgrid(xs, ys)          # row-major: j (y) rows, i (x) columns
        return (x0, y0, res, w, h, np.stack([gx.ravel(), gy.ravel()], axis=1))

    # ------------------------------------------------------------------ loop
    def _tick(self) -> None:
        s = self._sim.settings
        now = time.monotonic()
        self._debt_s += s.rtf * (now - self._last_wall)
        self._last_wall = now
        dt = self.world.dt_s
        n = int(self._debt_s / dt + 1e-9)
        if n > s.max_catchup_steps:
            self._overruns += 1
            self.get_logger().warning(
                f"sim cannot keep rtf {s.rtf}: dropping {(n - s.max_catchup_steps) * dt:.2f} sim s "
                f"(overruns so far: {self._overruns})", throttle_duration_sec=5.0)
            n = s.max_catchup_steps
            self._debt_s = n * dt
        self._debt_s -= n * dt
        for _ in range(n):
            for ev in self.world.step():
                self._on_event(ev)
        w = self.world
        b = w.boat.state
        vx, vy = w.boat_ground_velocity()
        out = self.autopilot.poll(w.t_s, AutopilotTelemetry(b.x, b.y, b.yaw, b.r, vx, vy, b.u, w.boat.throttle))
        w.set_command(out.u_ref_mps, out.r_ref_radps) if out.powered else w.set_command(None)
        self._publish(w.t_s)

    def _on_event(self, ev) -> None:
        log = self.get_logger()
        if ev.kind == "collected":
            msg = FloaterCollected()
            msg.header.stamp = from_sec(ev.t_s)
            msg.header.frame_id = "map"
            msg.position = Point(x=float(ev.xy[0]), y=float(ev.xy[1]), z=0.0)
            msg.count = int(self.world.collected)
            self._pub_collected.publish(msg)
            log.info(f"t={ev.t_s:.2f}: floater {ev.index} collected at ({ev.xy[0]:.2f}, {ev.xy[1]:.2f}) "
                     f"({self.world.collected}/{self.world.total})")
        elif ev.kind == "lost":
            log.info(f"t={ev.t_s:.2f}: floater {ev.index} lost ({ev.detail}) at ({ev.xy[0]:.2f}, {ev.xy[1]:.2f})")
        elif ev.kind in ("reef_collision", "obstacle_collision"):
            log.warning(f"t={ev.t_s:.2f}: COLLISION with {ev.detail} at ({ev.xy[0]:.2f}, {ev.xy[1]:.2f}) "
                        f"(collisions so far: {self.world.collisions})", throttle_duration_sec=1.0)
        elif ev.kind == "segment_reached":
            log.info(f"t={ev.t_s:.2f}: segment {ev.index} target reached")
        elif ev.kind == "completed":
            log.info(f"t={ev.t_s:.2f}: mission COMPLETED")
        elif ev.kind == "timeout":
            log.warning(f"t={ev.t_s:.2f}: mission TIMEOUT ({self.world.remaining} floaters remaining)")

    # ------------------------------------------------------------------ publishing
    def _publish(self, t: float) -> None:
        stamp = from_sec(t)
        self._pub_clock.publish(Clock(clock=stamp))
        if self._r_truth.due(t):
            self._pub_odom.publish(self._odom(stamp))
            self._pub_floaters.publish(self._floaters(stamp))
            self._pub_obstacles.publish(self._obstacles(stamp, lidar=False))
        if self._r_lidar.due(t):
            self._pub_lidar.publish(self._obstacles(stamp, lidar=True))
        if self._r_flow.due(t):
            self._pub_flow.publish(self._flow(stamp, t))
        state = self.world.state
        if self._r_status.due(t) or state != self._last_state:
            self._last_state = state
            self._pub_status.publish(self._status(stamp))

    def _odom(self, stamp) -> Odometry:
        w = self.world
        b = w.boat.state
        vx, vy = w.boat_ground_velocity()
        m = Odometry()
        m.header.stamp = stamp
        m.header.frame_id = "map"
        m.child_frame_id = "base_link"
        m.pose.pose.position.x, m.pose.pose.position.y = float(b.x), float(b.y)
        qx, qy, qz, qw = yaw_to_quaternion(b.yaw)
        o = m.pose.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        fx, fy = world_to_body(b.yaw, vx, vy)      # ground velocity in base_link (FLU)
        m.twist.twist.linear.x, m.twist.twist.linear.y = float(fx), float(fy)
        m.twist.twist.angular.z = float(b.r)
        return m

    def _floaters(self, stamp) -> FloaterTrackArray:
        w = self.world
        out = FloaterTrackArray()
        out.header.stamp = stamp
        out.header.frame_id = "map"
        for i in range(w.total):
            st = int(w.floater_status[i])
            tr = FloaterTrack()
            tr.id = i
            tr.status = (FloaterTrack.STATUS_CONFIRMED if st == ACTIVE else
                         FloaterTrack.STATUS_COLLECTED if st == COLLECTED else FloaterTrack.STATUS_LOST)
            tr.position = Point(x=float(w.floater_xy[i, 0]), y=float(w.floater_xy[i, 1]), z=0.0)
            tr.velocity = Vector3(x=float(w.floater_velocity[i, 0]), y=float(w.floater_velocity[i, 1]), z=0.0)
            tr.last_update = stamp if st == ACTIVE else from_sec(float(w.floater_event_t[i]))
            out.tracks.append(tr)
        return out

    def _obstacles(self, stamp, *, lidar: bool) -> DynamicObstacleArray:
        w, s = self.world, self._sim.settings
        out = DynamicObstacleArray()
        out.header.stamp = stamp
        out.header.frame_id = "map"
        b = w.boat.state
        for k in range(len(w.obstacle_xy)):
            (x, y), (vx, vy) = w.obstacle_xy[k], w.obstacle_velocity[k]
            r = float(w.obstacle_radius[k])
            if lidar:
                if math.hypot(x - b.x, y - b.y) - r > s.obstacle_sensor_range_m:
                    continue
                nx, ny = self._rng.normal(0.0, s.obstacle_sensor_noise_m, 2) if s.obstacle_sensor_noise_m > 0 else (0.0, 0.0)
                nvx, nvy = (self._rng.normal(0.0, s.obstacle_sensor_velocity_noise_mps, 2)
                            if s.obstacle_sensor_velocity_noise_mps > 0 else (0.0, 0.0))
                x, y, vx, vy = x + nx, y + ny, vx + nvx, vy + nvy
            out.obstacles.append(DynamicObstacle(
                id=int(w.obstacle_ids[k]), position=Point(x=float(x), y=float(y), z=0.0),
                velocity=Vector3(x=float(vx), y=float(vy), z=0.0), radius_m=r))
        return out

    def _flow(self, stamp, t: float) -> FlowField:
        x0, y0, res, wdt, hgt, pts = self._flow_grid
        v = self.scenario.flow.velocity(pts, t)
        m = FlowField()
        m.header.stamp = stamp
        m.header.frame_id = "map"
        m.state = FlowField.STATE_ESTIMATED
        m.origin_x, m.origin_y, m.resolution_m = float(x0), float(y0), float(res)
        m.width, m.height = wdt, hgt
        m.u_mean = v[:, 0].astype(np.float32).tolist()
        m.v_mean = v[:, 1].astype(np.float32).tolist()
        zeros = [0.0] * len(pts)
        m.u_std, m.v_std = zeros, list(zeros)
        m.sample_count = 0
        m.model = f"truth: {self.scenario.flow.describe()}"
        return m

    def _status(self, stamp) -> MissionStatus:
        ms = self.world.mission()
        m = MissionStatus()
        m.header.stamp = stamp
        m.header.frame_id = "map"
        m.state = ms.state
        m.total, m.collected, m.lost, m.remaining = ms.total, ms.collected, ms.lost, ms.remaining
        m.elapsed_s = float(ms.elapsed_s)
        m.distance_travelled_m = float(ms.distance_travelled_m)
        m.collisions, m.reef_collisions, m.obstacle_collisions = ms.collisions, ms.reef_collisions, ms.obstacle_collisions
        m.min_clearance_reef_m = float(ms.min_clearance_reef_m)
        m.min_clearance_obstacle_m = float(ms.min_clearance_obstacle_m)
        m.final_target_reached = bool(ms.final_target_reached)
        return m

    def destroy_node(self):
        if getattr(self, "autopilot", None) is not None:
            self.autopilot.close()
        return super().destroy_node()


class _StartupError(RuntimeError):
    pass


def _make_node() -> SimNode:
    try:
        return SimNode()
    except (ScenarioError, ValueError, OSError) as exc:   # bad scenario / parameters / port in use
        raise _StartupError(str(exc)) from exc


def main(args=None) -> None:
    try:
        run_node(_make_node, args)
    except _StartupError as exc:
        rclpy.logging.get_logger("sim_node").fatal(f"cannot start: {exc}")
        sys.exit(EXIT_BAD_CONFIG)


if __name__ == "__main__":
    main()
