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

Lockstep (``lockstep:=true``, ``run_all.py --lockstep``): no wall pacing. The node coordinates
barriers (asv_common.lockstep): it steps the physics one step at a time, publishes everything of
the new time, sends each MAVLink client its frame ending in a TIMESYNC marker, and when some node
in ``lockstep_participants`` is due there, publishes /lockstep/tick and waits for every due node's
/lockstep/ready (and for the bridge's TIMESYNC answer) before the next step. It waits for every
participant to register, and for the orchestrator's registration (``lockstep_gates``: it releases
the start and is never due); its parameters are fixed for the run (no parameter services);
``lockstep_max_rtf`` > 0 caps the pace (sim s per wall s). It stops stepping when the mission ends.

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
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from asv_common import lockstep, qos
from asv_common.grid import capped_grid
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding, spec
from asv_common.timeutil import from_ns, from_sec
from asv_uav_msgs.msg import (DynamicObstacle, DynamicObstacleArray, FloaterCollected, FloaterTrack,
                              FloaterTrackArray, FlowField, LockstepReady, LockstepTick, MissionStatus)

from .autopilot import Autopilot, AutopilotSettings, AutopilotTelemetry
from asv_common.frames import world_to_body, yaw_to_quaternion
from asv_world.scenario import ScenarioError, load_scenario, resolve_scenario
from .world import ACTIVE, World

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
    truth_rate_hz: float = field(default=10.0, metadata=spec(
        "/sim/odom, /sim/floaters, /sim/obstacles rate [1/sim s] (the camera carries the floaters' truth "
        "forward by their velocity to its frame time)", 0.1, 1000.0))
    mission_status_rate_hz: float = field(default=5.0, metadata=spec("/sim/mission_status rate [1/sim s]", 0.1, 100.0))
    flow_truth_rate_hz: float = field(default=1.0, metadata=spec("/sim/flow_truth rate [1/sim s]", 0.01, 100.0))
    flow_truth_resolution_m: float = field(default=0.5, metadata=spec("/sim/flow_truth cell size [m]", 0.05, 100.0, read_only=True))
    flow_truth_max_cells: int = field(default=40_000, metadata=spec(
        "most /sim/flow_truth cells: a bigger area gets coarser cells (logged)", 4, 100_000_000, read_only=True))
    obstacle_sensor_rate_hz: float = field(default=10.0, metadata=spec("/asv/obstacles rate [1/sim s]", 0.1, 100.0))
    obstacle_sensor_range_m: float = field(default=6.0, metadata=spec("lidar range from the boat centre to an obstacle's edge [m]", 0.0, 1000.0))
    obstacle_sensor_noise_m: float = field(default=0.02, metadata=spec("lidar position noise, 1 sigma [m]", 0.0, 10.0))
    obstacle_sensor_velocity_noise_mps: float = field(default=0.02, metadata=spec("lidar velocity noise, 1 sigma [m/s]", 0.0, 10.0))
    lockstep: bool = field(default=False, metadata=spec("lockstep time: step only when every due node is done (asv_common.lockstep)", read_only=True))
    lockstep_participants: tuple[str, ...] = field(default=(), metadata=spec(
        "lockstep: fully qualified names of the nodes that must register before the first step", read_only=True))
    lockstep_gates: tuple[str, ...] = field(default=(), metadata=spec(
        "lockstep: nodes whose registration releases the start and that are never due (the orchestrator, /run_all)",
        read_only=True))
    lockstep_mavlink_clients: int = field(default=0, metadata=spec(
        "lockstep: MAVLink clients that must be connected before the first step", 0, 64, read_only=True))
    lockstep_max_rtf: float = field(default=0.0, metadata=spec(
        "lockstep: at most this many sim seconds per wall second (0: as fast as the nodes allow)", 0.0, 1000.0))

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
                  ("obstacle_sensor_velocity_noise_mps", self.obstacle_sensor_velocity_noise_mps >= 0.0),
                  ("lockstep_max_rtf", self.lockstep_max_rtf >= 0.0))
        for name, ok in checks:
            v = getattr(self, name)
            if not (math.isfinite(v) and ok):
                raise ValueError(f"{name}: out of range, got {v!r}")
        for name in ("lockstep_participants", "lockstep_gates"):
            if any(not n.startswith("/") for n in getattr(self, name)):
                raise ValueError(f"{name}: fully qualified node names (/name), got {getattr(self, name)!r}")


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
        self._barriers = lockstep.Barriers(s.lockstep_participants, s.lockstep_gates) if s.lockstep else None
        self._pub_odom = self._data_publisher(Odometry, "sim/odom", qos.STATE)
        self._pub_floaters = self._data_publisher(FloaterTrackArray, "sim/floaters", qos.STATE)
        self._pub_obstacles = self._data_publisher(DynamicObstacleArray, "sim/obstacles", qos.STATE)
        self._pub_status = self._data_publisher(MissionStatus, "sim/mission_status", qos.STATE)
        self._pub_flow = self._data_publisher(FlowField, "sim/flow_truth", qos.STATE)
        self._pub_collected = self._data_publisher(FloaterCollected, "asv/collected", qos.STATE)
        self._pub_lidar = self._data_publisher(DynamicObstacleArray, "asv/obstacles", qos.SENSOR)
        self._make_rates(s)
        self._flow_grid = self._make_flow_grid(s.flow_truth_resolution_m)
        self._last_state = -1
        self._debt_s = 0.0
        self._last_wall = time.monotonic()
        self._overruns = 0
        if s.lockstep:
            self._lockstep_init()
        else:
            self._timer = self.create_timer(1.0 / s.tick_hz, self._tick)
        self.get_logger().info(
            f"scenario '{self.scenario.name}' ({path}): {self.world.total} floaters, {len(self.scenario.reefs)} reefs, "
            f"{len(self.scenario.obstacles)} obstacles, flow {self.scenario.flow.describe()}; dt {self.world.dt_s} s, "
            + ("lockstep" if s.lockstep else f"rtf {s.rtf}") + f", timeout {self.world.timeout_s} s; "
            f"MAVLink on tcp:127.0.0.1:{port}")

    @property
    def lockstep(self) -> bool:
        """Stepping in lockstep time (run_node then spins it in node_main.lockstep_executor)."""
        return bool(self._sim.settings.lockstep)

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
        size = capped_grid(x1 - x0, y1 - y0, res, self._sim.settings.flow_truth_max_cells)
        res, w, h = size.resolution_m, size.width, size.height
        if size.coarsened:
            self.get_logger().info(size.describe("/sim/flow_truth"))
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
        self._apply(self.autopilot.poll(w.t_s, self._telemetry()))
        self._publish(w.t_s)

    def _telemetry(self) -> AutopilotTelemetry:
        w = self.world
        b = w.boat.state
        vx, vy = w.boat_ground_velocity()
        return AutopilotTelemetry(b.x, b.y, b.yaw, b.r, vx, vy, b.u, w.boat.throttle)

    def _apply(self, out) -> None:
        self.world.set_command(out.u_ref_mps, out.r_ref_radps) if out.powered else self.world.set_command(None)

    # ------------------------------------------------------------------ lockstep
    def _data_publisher(self, msg_type, topic: str, profile):
        """A publisher of simulated data; in lockstep reliable + transient local and announced."""
        if self._barriers is None:
            return self.create_publisher(msg_type, topic, profile)
        return _AnnouncingPublisher(self.create_publisher(msg_type, topic, lockstep.gated_qos(profile),
                                                          event_callbacks=lockstep.no_event_callbacks("pub")),
                                    self._barriers, self.get_fully_qualified_name())

    def _lockstep_init(self) -> None:
        lockstep.drop_parameter_services(self)
        lockstep.drop_event_handlers(self, self._pub_clock)
        self._pub_ticks: dict[str, object] = {}                # node -> its tick publisher
        self.create_subscription(LockstepReady, lockstep.READY_TOPIC, self._on_ready, lockstep.READER_QOS,
                                 event_callbacks=lockstep.no_event_callbacks("sub"))
        self._ls_started = False
        self._ls_finished = False
        self._ls_pace: tuple[float, float] | None = None       # (sim s, wall s) at the release
        self._ls_wait_wall = time.monotonic()
        self._ls_logged = 0.0
        self._pub_stalled = self.create_publisher(LockstepTick, lockstep.STALLED_TOPIC, lockstep.TICK_QOS,
                                                  event_callbacks=lockstep.no_event_callbacks("pub"))
        # the start polls at 20 Hz (MAVLink clients, registrations, the release); later a 2 ms retry runs
        # only while the bridge's MAVLink frame is on its way or the pace is capped
        self._ls_start = self.create_timer(0.05, self._lockstep_run)
        self._ls_retry = self.create_timer(0.002, self._lockstep_run)
        self._ls_retry.cancel()
        self.create_timer(1.0, self._publish_stalled)
        self._ls_opened_wall = 0.0
        self._ls_answer_wall: dict[str, float] = {}       # node -> wall s spent answering barriers
        self._ls_steps = 0

    def _on_ready(self, msg: LockstepReady) -> None:
        info = lockstep.ReadyInfo(
            node=msg.node, registering=msg.registering, barrier=int(msg.barrier),
            done_ns=lockstep.stamp_ns(msg.done),
            next_due_ns=lockstep.stamp_ns(msg.next_due) if msg.has_next_due else None,
            wake_topics=tuple(msg.wake_topics), outputs=dict(zip(msg.topics, (int(c) for c in msg.counts))))
        if not msg.registering and self._barriers.current is not None \
                and info.barrier == self._barriers.current.number:
            self._ls_answer_wall[msg.node] = self._ls_answer_wall.get(msg.node, 0.0) + \
                time.monotonic() - self._ls_opened_wall
        self._barriers.on_ready(info)
        if msg.registering:
            self._tick_publisher(msg.node)          # matched before its first barrier
            self.get_logger().info(f"lockstep: {msg.node} registered")
        for c in self._barriers.conflicts:
            self.get_logger().error(f"lockstep: two nodes publish {c}: their counts mix", once=True)
        if self._barriers.complete():
            self._lockstep_run()

    def _mavlink_synced(self) -> bool:
        """Every barrier output the bridge announced (MAVLINK_SYNC_KEY) has arrived over MAVLink."""
        for key, ns in self._barriers.announced.items():
            if key.startswith(lockstep.MAVLINK_SYNC_KEY):
                got = self.autopilot.client_sync_ns(int(key[len(lockstep.MAVLINK_SYNC_KEY):]))
                if got is not None and got < ns:
                    return False
        return True

    def _retry(self, needed: bool) -> None:
        """The 2 ms retry timer runs only while something other than an answer is awaited."""
        if needed and self._ls_retry.is_canceled():
            self._ls_retry.reset()
        elif not needed and not self._ls_retry.is_canceled():
            self._ls_retry.cancel()

    def _lockstep_run(self) -> None:
        waiting_answers = self._lockstep_advance()
        self._retry(self._ls_started and not waiting_answers and not self._ls_finished)

    def _lockstep_advance(self) -> bool:
        """Step as far as possible. True when a barrier now waits for answers (they resume it)."""
        s, b, w = self._sim.settings, self._barriers, self.world
        if self._ls_finished:
            return False
        if not self._ls_started:
            self.autopilot.read(w.t_s)          # accept the clients (the bridge) before the start
            self._clock_only(w.t_s)
            if b.missing() or len(self.autopilot.clients) < s.lockstep_mavlink_clients:
                self._log_wait(f"start: waiting for {', '.join(b.missing()) or 'MAVLink clients'}")
                return False
            self._ls_started = True
            self._ls_start.cancel()
            self._ls_pace = (w.t_s, time.monotonic())
            self.get_logger().info(f"lockstep: {len(b.peers)} node(s) registered: starting at t = {w.t_s:.2f} s")
            self._emit(w.t_s)
            if self._open_barrier():
                return True
        for _ in range(200):                    # steps until a barrier (then the answers resume it)
            if b.current is not None:
                if not b.complete():
                    self._log_wait(f"barrier {b.current.number} waits for {', '.join(b.waiting_for())}")
                    return True
                self.autopilot.read(w.t_s)
                if not self._mavlink_synced():
                    self._log_wait(f"barrier {b.current.number}: the bridge's MAVLink frame")
                    return False
                b.close()
            if self._ahead_of_pace():
                return False
            self._step_lockstep()
            if self._ls_finished:
                return False
            if self._open_barrier():
                return True
        return False

    def _publish_stalled(self) -> None:
        """/lockstep/stalled: while a barrier has waited over a second of wall time, whom it waits for."""
        b = self._barriers
        if b.current is None or time.monotonic() - self._ls_opened_wall < 1.0:
            return
        msg = LockstepTick()
        msg.stamp = from_ns(b.current.t_ns)
        msg.barrier = b.current.number
        msg.due = b.waiting_for() if not b.complete() else [self.get_fully_qualified_name()]
        self._pub_stalled.publish(msg)

    def _step_lockstep(self) -> None:
        w = self.world
        self._apply(self.autopilot.control(w.t_s, self._telemetry()))
        for ev in w.step():
            self._on_event(ev)
        self._emit(w.t_s)
        self._ls_steps += 1
        if w.state in (MissionStatus.STATE_COMPLETED, MissionStatus.STATE_TIMEOUT):
            self._ls_finished = True
            wall = time.monotonic() - self._ls_pace[1]
            slow = ", ".join(f"{n} {1e3 * v / max(1, self._barriers.count):.1f}" for n, v in
                             sorted(self._ls_answer_wall.items(), key=lambda kv: -kv[1]))
            self.get_logger().info(
                f"lockstep: mission ended at t = {w.t_s:.2f} s: {self._ls_steps} steps, {self._barriers.count} "
                f"barriers in {wall:.1f} s wall ({w.t_s / max(wall, 1e-9):.1f}x); answer time per barrier "
                f"[ms wall]: {slow}")

    def _emit(self, t: float) -> None:
        """Everything of sim time t: the MAVLink frames (ending in the marker), then the topics."""
        for port, ns in self.autopilot.send(t, self._telemetry(), marker_ns=lockstep.to_ns(t)).items():
            self._barriers.announce(f"{lockstep.MAVLINK_KEY}{port}", ns, self.get_fully_qualified_name())
        self._publish(t)

    def _open_barrier(self) -> bool:
        bar = self._barriers.open(lockstep.to_ns(self.world.t_s))
        if bar is None:
            return False
        tick = LockstepTick()
        tick.stamp = from_ns(bar.t_ns)
        tick.barrier = bar.number
        tick.due = list(bar.due)
        tick.topics = list(bar.announced)
        tick.counts = list(bar.announced.values())
        raw = serialize_message(tick)       # once for every due node (each publish would convert it again)
        for name in bar.due:
            self._tick_publisher(name).publish(raw)
        self._ls_wait_wall = self._ls_opened_wall = time.monotonic()
        return True

    def _tick_publisher(self, node: str):
        pub = self._pub_ticks.get(node)
        if pub is None:
            pub = self._pub_ticks[node] = self.create_publisher(
                LockstepTick, lockstep.tick_topic(node), lockstep.TICK_QOS, event_callbacks=lockstep.no_event_callbacks("pub"))
        return pub

    def _ahead_of_pace(self) -> bool:
        cap = self._sim.settings.lockstep_max_rtf
        if cap <= 0.0 or self._ls_pace is None:
            return False
        sim0, wall0 = self._ls_pace
        return self.world.t_s - sim0 > cap * (time.monotonic() - wall0)

    def _clock_only(self, t: float) -> None:
        self._pub_clock.publish(Clock(clock=from_sec(t)))

    def _log_wait(self, what: str) -> None:
        now = time.monotonic()
        if now - self._ls_wait_wall > lockstep.STALL_LOG_WALL_S and now - self._ls_logged > lockstep.STALL_LOG_WALL_S:
            self._ls_logged = now
            self.get_logger().warning(f"lockstep: t = {self.world.t_s:.2f} s, {now - self._ls_wait_wall:.0f} s wall: {what}")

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
        if self._r_truth.due(t):        # truth nobody reads is not built (the camera reads the floaters)
            if _listened(self._pub_odom):
                self._pub_odom.publish(self._odom(stamp))
            if _listened(self._pub_floaters):
                self._pub_floaters.publish(self._floaters(stamp))
            if _listened(self._pub_obstacles):
                self._pub_obstacles.publish(self._obstacles(stamp, lidar=False))
        if self._r_lidar.due(t):        # always: its noise draws keep the RNG's sequence
            self._pub_lidar.publish(self._obstacles(stamp, lidar=True))
        if self._r_flow.due(t) and _listened(self._pub_flow):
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
            tr.status = st                      # the world keeps the message's numbers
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
        m.segment_index = int(ms.segment_index)
        return m

    def destroy_node(self):
        if getattr(self, "autopilot", None) is not None:
            self.autopilot.close()
        return super().destroy_node()


def _listened(publisher) -> bool:
    return publisher.get_subscription_count() > 0


class _AnnouncingPublisher:
    """Lockstep: a publisher whose every message is announced to the barriers (by sequence number)."""

    def __init__(self, publisher, barriers: "lockstep.Barriers", owner: str) -> None:
        self._publisher = publisher
        self._barriers = barriers
        self._owner = owner
        self.topic = publisher.topic_name
        self.count = 0

    def publish(self, msg) -> None:
        self._publisher.publish(msg)
        self.count += 1
        self._barriers.announce(self.topic, self.count, self._owner)

    def __getattr__(self, name):
        return getattr(self._publisher, name)


class _StartupError(RuntimeError):
    pass


def _make_node() -> SimNode:
    try:
        return SimNode()
    except (ScenarioError, ValueError, OSError) as exc:   # bad scenario / parameters / port in use
        raise _StartupError(str(exc)) from exc


def main(args=None) -> None:
    try:
        run_node(_make_node, args, exit_when_done=True)
    except _StartupError as exc:
        rclpy.logging.get_logger("sim_node").fatal(f"cannot start: {exc}")
        sys.exit(EXIT_BAD_CONFIG)


if __name__ == "__main__":
    main()
