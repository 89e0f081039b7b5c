"""uav_flow_sensor node: the simulated UAV (survey flight, radar, camera, water map).

Publishes (see docs/ARCHITECTURE.md): /uav/pose (VIEW: reliable), /uav/flow_samples (STATE),
/uav/detections (STATE), /uav/water_map and /map (LATCHED), /uav/survey_status (LATCHED); with each
pose ``map -> uav_base_link`` on /tf and the camera once on /tf_static (``publish_tf``, asv_common.tf_ros).
Service /uav/survey (std_srvs/Trigger, for operators) and topic /uav/survey_request
(asv_uav_msgs/SurveyRequest, from the planner) request a re-survey. Reads /sim/floaters (truth) for the
camera; the radar reads the scenario's true flow model. Sim time throughout.

Behaviour:
- The first survey starts at the first timer tick (sim time of the first /clock, normally 0).
  A re-survey starts from where the UAV hovers, along the lawnmower pattern in whichever
  direction begins nearer; a request while a survey is running is refused (success=false).
  With ``survey.resurvey_period_s`` > 0 a new survey starts period seconds after the previous
  one started (or right after it ends, if it takes longer).
- The radar integrates over min(radar.dwell_s, survey.dwell_s): it cannot integrate longer than
  the UAV hovers.
- The camera keeps taking frames at camera.frame_rate_hz whenever the floater truth is fresh,
  also between surveys (the UAV hovers at its last position watching the area). Frames with no
  detection are published too: their footprint tells the tracker where nothing was seen.
- The scenario's ``uav:`` mapping overrides parameters at start-up (after the parameter file and
  command line). Keys: ``survey: {...}``, ``radar: {...}``, ``camera: {...}``, ``map: {...}``
  mappings of settings fields, or flat field names, applied to every group that has the field.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from geometry_msgs.msg import Point, Point32, Polygon, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from asv_common import tf
from asv_common.lockstep import LockstepNode
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding
from asv_common.qos import COMMAND, LATCHED, STATE, VIEW
from asv_common.spec import require, spec
from asv_common.tf_ros import TfBroadcaster
from asv_common.timeutil import from_sec, now_sec, to_sec
from asv_common.validate import RejectCounter, check_header, finite
from asv_common.frames import yaw_to_quaternion
from asv_world.scenario import DEFAULT_SCENARIO, load_scenario, resolve_scenario
from asv_uav_msgs.msg import (FloaterDetection, FloaterDetectionArray, FloaterTrack,
                              FloaterTrackArray, FlowSample, FlowSampleArray, SurveyRequest, WaterMap)

from .camera import CameraSettings, capture
from .mapping import MappingSettings, occupancy_grid, water_map_from_scenario, water_region
from .radar import RadarSettings, measure
from .survey import SurveyFlight, SurveySettings, lawnmower


@dataclass(frozen=True)
class UavNodeSettings:
    tick_rate_hz: float = field(default=10.0, metadata=spec("main timer rate [Hz, sim time]", 1.0, 100.0, read_only=True))
    pose_rate_hz: float = field(default=5.0, metadata=spec("/uav/pose rate [Hz, sim time]", 0.1, 100.0))
    truth_max_age_s: float = field(default=2.0, metadata=spec("oldest /sim/floaters the camera uses [s]", 0.1, 60.0))
    publish_tf: bool = field(default=True, metadata=spec(
        "send map -> uav_base_link on /tf with every /uav/pose and the camera on /tf_static", read_only=True))

    def __post_init__(self) -> None:
        for name in ("tick_rate_hz", "pose_rate_hz", "truth_max_age_s"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")


GROUPS = {"survey": SurveySettings, "radar": RadarSettings, "camera": CameraSettings,
          "map": MappingSettings}


def scenario_overrides(uav: dict) -> dict[str, object]:
    """Parameter name -> value from a scenario's ``uav:`` mapping; ValueError on unknown keys."""
    fields = {g: {f.name for f in dataclasses.fields(cls)} for g, cls in GROUPS.items()}
    out: dict[str, object] = {}
    for key, value in (uav or {}).items():
        if key in GROUPS:
            if not isinstance(value, dict):
                raise ValueError(f"uav.{key}: expected a mapping of {GROUPS[key].__name__} fields")
            for k, v in value.items():
                if k not in fields[key]:
                    raise ValueError(f"uav.{key}.{k}: unknown field of {GROUPS[key].__name__}")
                out[f"{key}.{k}"] = v
            continue
        groups = [g for g, names in fields.items() if key in names]
        if not groups:
            raise ValueError(f"uav.{key}: unknown UAV parameter (groups: {', '.join(GROUPS)})")
        for g in groups:
            out[f"{g}.{key}"] = value
    return out


def _polygon(xy: np.ndarray) -> Polygon:
    return Polygon(points=[Point32(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(xy)])


class UavFlowSensorNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__("uav_flow_sensor")
        self.declare_parameter("scenario_path", "", ParameterDescriptor(
            description=f"scenario name or YAML path (empty: {DEFAULT_SCENARIO})", read_only=True))
        self.declare_parameter("seed", 0, ParameterDescriptor(
            description="seed of the radar and camera noise", read_only=True))
        self._survey = SettingsBinding(self, SurveySettings, prefix="survey.")
        self._radar = SettingsBinding(self, RadarSettings, prefix="radar.")
        self._camera = SettingsBinding(self, CameraSettings, prefix="camera.")
        self._mapping = SettingsBinding(self, MappingSettings, prefix="map.")
        self._node = SettingsBinding(self, UavNodeSettings)

        path = self.get_parameter("scenario_path").value or DEFAULT_SCENARIO
        self._scenario = load_scenario(resolve_scenario(path))
        self._apply_overrides(scenario_overrides(self._scenario.uav))
        self._water_map = water_map_from_scenario(self._scenario)
        self._water = water_region(self._water_map.boundary, self._water_map.obstacles)
        shapely.prepare(self._water)
        seed = int(self.get_parameter("seed").value)
        radar_ss, camera_ss = np.random.SeedSequence(seed).spawn(2)
        self._radar_rng = np.random.default_rng(radar_ss)
        self._camera_rng = np.random.default_rng(camera_ss)

        self._rejects = RejectCounter(self.get_logger(), "uav_flow_sensor")
        self._pub_pose = self.create_publisher(PoseStamped, "uav/pose", VIEW)
        self._tf = TfBroadcaster(self, self._rejects, tf.STATIC_TRANSFORMS) if self._node.settings.publish_tf else None
        self._pub_samples = self.create_publisher(FlowSampleArray, "uav/flow_samples", STATE)
        self._pub_detections = self.create_publisher(FloaterDetectionArray, "uav/detections", STATE)
        self._pub_water = self.create_publisher(WaterMap, "uav/water_map", LATCHED)
        self._pub_map = self.create_publisher(OccupancyGrid, "map", LATCHED)
        self._pub_status = self.create_publisher(String, "uav/survey_status", LATCHED)
        self.create_subscription(FloaterTrackArray, "sim/floaters", self._on_floaters, STATE)
        self.create_service(Trigger, "uav/survey", self._on_survey_request)
        self.create_subscription(SurveyRequest, "uav/survey_request", self._on_survey_topic, COMMAND)

        self._truth: tuple[float, np.ndarray, np.ndarray] | None = None   # (t, xy, velocity)
        self._flight: SurveyFlight | None = None
        self._survey_id = 0
        self._surveying = False
        self._survey_requested = False
        self._survey_started_s = 0.0
        self._last_tick: float | None = None
        self._next_pose_s = 0.0
        self._next_frame_s = 0.0
        self._yaw = 0.0
        self._last_xy: np.ndarray | None = None
        self.create_timer(1.0 / self._node.settings.tick_rate_hz, self._tick)
        self.get_logger().info(
            f"UAV over scenario '{self._scenario.name}' ({self._scenario.flow.describe()}), seed {seed}")

    # ---- parameters -----------------------------------------------------------------------
    def _apply_overrides(self, overrides: dict[str, object]) -> None:
        params = []
        for name, value in overrides.items():
            if self.get_parameter(name).type_ == Parameter.Type.DOUBLE and isinstance(value, int) \
                    and not isinstance(value, bool):
                value = float(value)
            params.append(Parameter(name, value=value))
        for p, result in zip(params, self.set_parameters(params)):
            if not result.successful:
                raise ValueError(f"scenario {self._scenario.path}: uav override {p.name}={p.value!r} "
                                 f"rejected: {result.reason}")
        if params:
            self.get_logger().info("scenario uav overrides: "
                                   + ", ".join(f"{p.name}={p.value}" for p in params))

    # ---- inputs -----------------------------------------------------------------------------
    def _on_floaters(self, msg: FloaterTrackArray) -> None:
        reason = check_header(msg.header, now_sec(self))
        if reason:
            self._rejects.reject("/sim/floaters", reason)
            return
        xy, vel = [], []
        for f in msg.tracks:
            if f.status != FloaterTrack.STATUS_CONFIRMED:
                continue
            if not finite(f.position.x, f.position.y):
                self._rejects.reject("/sim/floaters", f"floater {f.id}: non-finite position")
                continue
            xy.append((f.position.x, f.position.y))
            v = (f.velocity.x, f.velocity.y)
            vel.append(v if finite(*v) else (0.0, 0.0))
        self._truth = (to_sec(msg.header.stamp), np.asarray(xy, dtype=float).reshape(-1, 2),
                       np.asarray(vel, dtype=float).reshape(-1, 2))

    def _request_survey(self) -> tuple[bool, str]:
        if self._surveying or self._survey_requested:
            return False, (f"survey {self._survey_id} in progress" if self._surveying
                           else f"survey {self._survey_id + 1} already requested")
        self._survey_requested = True
        return True, f"survey {self._survey_id + 1} requested"

    def _on_survey_request(self, request, response):
        response.success, response.message = self._request_survey()
        return response

    def _on_survey_topic(self, msg: SurveyRequest) -> None:
        reason = check_header(msg.header, now_sec(self), max_age_s=30.0)
        if reason:
            self._rejects.reject("/uav/survey_request", reason)
            return
        ok, text = self._request_survey()
        self.get_logger().info(f"/uav/survey_request ({msg.reason or 'no reason'}): {text}")

    # ---- periodic work ------------------------------------------------------------------------
    def _tick(self) -> None:
        now = now_sec(self)
        if self._last_tick is None or now < self._last_tick:
            if self._last_tick is not None:
                self.get_logger().warning(f"sim time jumped back to {now:.2f} s: restarting the survey")
                self._flight = None
            self._last_tick = now
            self._next_pose_s = self._next_frame_s = now
            self._start_survey(now)
        self._advance_survey(now)
        self._maybe_resurvey(now)
        self._publish_pose(now)
        self._camera_frame(now)
        self._last_tick = now

    def _hover_xy(self, now: float) -> np.ndarray | None:
        return None if self._flight is None else self._flight.position(now)[:2]

    def _start_survey(self, now: float) -> None:
        settings = self._survey.settings
        wps = lawnmower(self._scenario.area, settings.line_spacing_m, settings.margin_m)
        start = self._hover_xy(now)
        if start is not None and np.hypot(*(wps[-1] - start)) < np.hypot(*(wps[0] - start)):
            wps = wps[::-1]
        self._flight = SurveyFlight(wps, settings, now, start_xy=start)
        self._survey_id += 1
        self._surveying = True
        self._survey_requested = False
        self._survey_started_s = now
        self._publish_maps(now)
        self._publish_status(f"surveying {self._survey_id}")
        self.get_logger().info(f"survey {self._survey_id}: {len(self._flight.points)} sample points, "
                               f"t {now:.1f} -> {self._flight.end_s:.1f} s")

    def _advance_survey(self, now: float) -> None:
        if not self._surveying:
            return
        radar = self._radar.settings
        dwell = min(radar.dwell_s, self._flight.settings.dwell_s)
        if dwell != radar.dwell_s:
            radar = dataclasses.replace(radar, dwell_s=dwell)
        readings = [measure(self._scenario.flow, xy, t, radar, self._radar_rng)
                    for t, xy in self._flight.samples_due(self._last_tick, now)]
        readings = [r for r in readings if r is not None]
        if readings:
            msg = FlowSampleArray()
            msg.header.stamp = from_sec(now)
            msg.header.frame_id = "map"
            msg.survey_id = self._survey_id
            for r in readings:
                s = FlowSample()
                s.stamp = from_sec(r.t_s)
                s.position = Point(x=float(r.xy[0]), y=float(r.xy[1]), z=0.0)
                s.velocity.x, s.velocity.y = float(r.velocity[0]), float(r.velocity[1])
                s.speed_std_mps = float(r.speed_std_mps)
                s.direction_std_rad = float(r.direction_std_rad)
                s.dwell_s = float(r.dwell_s)
                msg.samples.append(s)
            self._pub_samples.publish(msg)
        if now >= self._flight.end_s:
            self._surveying = False
            self._publish_status(f"idle {self._survey_id}")
            self.get_logger().info(f"survey {self._survey_id} done at {now:.1f} s")

    def _maybe_resurvey(self, now: float) -> None:
        if self._surveying:
            return
        period = self._survey.settings.resurvey_period_s
        if self._survey_requested or (period > 0.0 and now >= self._survey_started_s + period):
            self._start_survey(now)

    def _publish_pose(self, now: float) -> None:
        if now < self._next_pose_s:
            return
        period = 1.0 / self._node.settings.pose_rate_hz
        self._next_pose_s = max(self._next_pose_s + period, now)
        p = self._flight.position(now)
        if self._last_xy is not None and np.hypot(*(p[:2] - self._last_xy)) > 1e-3:
            self._yaw = math.atan2(p[1] - self._last_xy[1], p[0] - self._last_xy[0])
        self._last_xy = p[:2].copy()
        msg = PoseStamped()
        msg.header.stamp = from_sec(now)
        msg.header.frame_id = "map"
        msg.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        qx, qy, qz, qw = yaw_to_quaternion(self._yaw)
        msg.pose.orientation.x, msg.pose.orientation.y = qx, qy
        msg.pose.orientation.z, msg.pose.orientation.w = qz, qw
        self._pub_pose.publish(msg)
        if self._tf is not None:
            self._tf.send_pose("uav pose", tf.uav_transforms, now, msg.pose)

    def _camera_frame(self, now: float) -> None:
        if now < self._next_frame_s or self._truth is None:
            return
        t_truth, xy, vel = self._truth
        if now - t_truth > self._node.settings.truth_max_age_s:
            return
        settings = self._camera.settings
        self._next_frame_s = max(self._next_frame_s + 1.0 / settings.frame_rate_hz, now)
        floaters = xy + vel * (now - t_truth)          # truth carried to the capture time
        frame = capture(now, self._flight.position(now), floaters, self._water, settings, self._camera_rng)
        msg = FloaterDetectionArray()
        msg.header.stamp = from_sec(now)
        msg.header.frame_id = "map"
        msg.survey_id = self._survey_id
        msg.footprint = _polygon(frame.footprint)
        for (x, y), std, conf in zip(frame.xy, frame.std_m, frame.confidence):
            msg.detections.append(FloaterDetection(position=Point(x=float(x), y=float(y), z=0.0),
                                                   position_std_m=float(std), confidence=float(conf)))
        self._pub_detections.publish(msg)

    # ---- outputs ------------------------------------------------------------------------------
    def _publish_status(self, text: str) -> None:
        self._pub_status.publish(String(data=text))

    def _publish_maps(self, now: float) -> None:
        wm = self._water_map
        msg = WaterMap()
        msg.header.stamp = from_sec(now)
        msg.header.frame_id = "map"
        msg.boundary = _polygon(wm.boundary)
        msg.obstacles = [_polygon(o) for o in wm.obstacles]
        msg.obstacle_names = list(wm.obstacle_names)
        msg.origin_latitude_deg = float(wm.origin_latitude_deg)
        msg.origin_longitude_deg = float(wm.origin_longitude_deg)
        self._pub_water.publish(msg)

        grid = occupancy_grid(wm.boundary, wm.obstacles, self._mapping.settings)
        if grid.resolution_m > self._mapping.settings.resolution_m:
            self.get_logger().info(f"/map: {grid.width} x {grid.height} cells of {grid.resolution_m:.3g} m (coarsened "
                                   f"from {self._mapping.settings.resolution_m} m: max_cells "
                                   f"{self._mapping.settings.max_cells})", once=True)
        og = OccupancyGrid()
        og.header = msg.header
        og.info.map_load_time = msg.header.stamp
        og.info.resolution = float(grid.resolution_m)
        og.info.width, og.info.height = grid.width, grid.height
        og.info.origin.position.x, og.info.origin.position.y = grid.origin_xy
        og.info.origin.orientation.w = 1.0
        og.data = grid.data.ravel().tolist()
        self._pub_map.publish(og)


def main(args=None) -> None:
    run_node(lambda: UavFlowSensorNode(), args, exit_when_done=True)


if __name__ == "__main__":
    main()
