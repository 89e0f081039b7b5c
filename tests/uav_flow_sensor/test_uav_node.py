"""uav_flow_sensor as a real process beside the real simulator (sim_node: /clock, /sim/floaters).

Checks the survey against the scenario's truth: flow readings at the planned sample points that
measure the true 0.10 m/s northward current, the status and service life cycle, camera frames at
1 Hz that see every true floater, and the latched water map and occupancy grid.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import String
from std_srvs.srv import Trigger

from asv_common import qos
from asv_common.timeutil import to_sec
from asv_world.scenario import DEFAULT_SCENARIO, load_scenario, resolve_scenario
from asv_uav_msgs.msg import FloaterDetectionArray, FloaterTrack, FloaterTrackArray, FlowSampleArray, WaterMap
from uav_flow_sensor.node import scenario_overrides
from uav_flow_sensor.survey import SurveyFlight, SurveySettings, lawnmower

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "bringup" / "config" / "uav_flow_sensor.yaml"
SURVEY = dict(line_spacing_m=4.5, sample_spacing_m=4.5, dwell_s=1.0, speed_mps=5.0)   # a 9-point survey


def test_scenario_overrides_accept_groups_and_flat_fields():
    got = scenario_overrides({"survey": {"altitude_m": 8.0}, "dwell_s": 2.0, "frame_rate_hz": 2.0})
    assert got == {"survey.altitude_m": 8.0, "survey.dwell_s": 2.0, "radar.dwell_s": 2.0, "camera.frame_rate_hz": 2.0}
    for bad in ({"survey": {"nope": 1}}, {"warp_drive": True}, {"radar": 3}):
        with pytest.raises(ValueError, match="uav"):
            scenario_overrides(bad)


class Listener:
    def __init__(self, node):
        self.samples, self.frames, self.poses, self.status, self.truth = [], [], [], [], []
        self.water = self.grid = None
        self.volatile = [
            node.create_subscription(FlowSampleArray, "/uav/flow_samples", self.samples.append, qos.STATE),
            node.create_subscription(FloaterDetectionArray, "/uav/detections", self.frames.append, qos.STATE)]
        node.create_subscription(PoseStamped, "/uav/pose", self.poses.append, qos.SENSOR)
        node.create_subscription(String, "/uav/survey_status", lambda m: self.status.append(m.data), qos.LATCHED)
        node.create_subscription(FloaterTrackArray, "/sim/floaters", self.truth.append, qos.STATE)
        node.create_subscription(WaterMap, "/uav/water_map", lambda m: setattr(self, "water", m), qos.LATCHED)
        node.create_subscription(OccupancyGrid, "/map", lambda m: setattr(self, "grid", m), qos.LATCHED)

    def truth_at(self, t):
        msg = min(self.truth, key=lambda m: abs(to_sec(m.header.stamp) - t))
        dt = t - to_sec(msg.header.stamp)
        return np.array([(f.position.x + f.velocity.x * dt, f.position.y + f.velocity.y * dt)
                         for f in msg.tracks if f.status == FloaterTrack.STATUS_CONFIRMED])


@pytest.mark.integration
def test_survey_camera_and_maps_against_the_truth(ros, tmp_path):
    sc = load_scenario(resolve_scenario(DEFAULT_SCENARIO))
    rx = Listener(ros.node)
    # the same world, with a scenario `uav:` override of the altitude (9 m: an 18 m footprint)
    scenario = tmp_path / "with_uav.yaml"
    scenario.write_text(resolve_scenario(DEFAULT_SCENARIO).read_text() + "\nuav: {survey: {altitude_m: 9.0}}\n")
    ros.start("uav_flow_sensor.node", name="uav_flow_sensor", log_dir=tmp_path, params_file=CONFIG,
              params={"use_sim_time": True, "seed": 3, "scenario_path": str(scenario), "radar.dwell_s": 1.0,
                      **{f"survey.{k}": v for k, v in SURVEY.items()}})
    # the survey starts with the first /clock: connect the volatile topics before the sim starts
    ros.wait_for(lambda: all(sub.get_publisher_count() for sub in rx.volatile), 30.0, "uav_flow_sensor publishers")
    ros.start("asv_sim.sim_node", name="sim_node", log_dir=tmp_path,
              params={"scenario_path": str(resolve_scenario(DEFAULT_SCENARIO)), "rtf": 5.0, "mavlink_port": 0})
    ros.wait_for(lambda: "idle 1" in rx.status, 60.0, "the first survey to finish")
    assert rx.status[:2] == ["surveying 1", "idle 1"]

    # flow readings: at the planned points, measuring the true current
    s = SurveySettings(**SURVEY)
    plan = SurveyFlight(lawnmower(sc.area, s.line_spacing_m, s.margin_m), s, 0.0).points
    readings = [(m.survey_id, r) for m in rx.samples for r in m.samples]
    assert len(plan) == 9 and len(plan) - 3 <= len(readings) <= len(plan)     # 5 % dropouts
    assert {sid for sid, _ in readings} == {1}
    stamps = [to_sec(r.stamp) for _, r in readings]
    assert np.all(np.diff(stamps) > s.dwell_s - 1e-6)
    for _, r in readings:
        xy = np.array([r.position.x, r.position.y])
        assert np.min(np.hypot(*(plan - xy).T)) < 1e-6
        assert math.hypot(r.velocity.x - 0.0, r.velocity.y - 0.10) < 5 * 0.01
        assert r.dwell_s == 1.0 and r.speed_std_mps == pytest.approx(0.01, rel=0.2)

    # the re-survey service: accepted when idle, refused while surveying
    client = ros.node.create_client(Trigger, "/uav/survey")
    assert client.wait_for_service(timeout_sec=10.0)
    for expect in (True, False):
        fut = client.call_async(Trigger.Request())
        ros.wait_for(fut.done, 15.0, "the /uav/survey response")
        assert fut.result().success is expect, fut.result().message
        if expect:
            ros.wait_for(lambda: rx.status[-1] == "surveying 2", 15.0, "survey 2 to start")
    ros.wait_for(lambda: any(m.survey_id == 2 for m in rx.samples), 30.0, "a reading of survey 2")

    # camera: ~1 Hz sim, an 18 m footprint around the UAV, every true floater inside it seen ~90 % of the time
    def frames_since_truth():
        return [f for f in rx.frames if rx.truth and to_sec(f.header.stamp) >= to_sec(rx.truth[0].header.stamp)]

    ros.wait_for(lambda: len(frames_since_truth()) >= 10, 60.0, "ten camera frames after the first truth")
    frames = frames_since_truth()
    t = np.array([to_sec(f.header.stamp) for f in frames])
    assert np.median(np.diff(t)) == pytest.approx(1.0, abs=0.05)
    hits = []
    for f in frames:
        fp = np.array([(p.x, p.y) for p in f.footprint.points])
        assert fp.min(axis=0) == pytest.approx(fp.max(axis=0) - 18.0, abs=1e-3) and np.all(fp.min(axis=0) < 1.0)
        det = np.array([(d.position.x, d.position.y) for d in f.detections]).reshape(-1, 2)
        truth = rx.truth_at(to_sec(f.header.stamp))
        assert len(truth) == len(sc.floaters)
        for p in truth:
            if np.all(p > fp.min(axis=0)) and np.all(p < fp.max(axis=0)):
                hits.append(len(det) > 0 and np.min(np.hypot(*(det - p).T)) < 0.4)
        assert np.all((det > fp.min(axis=0)) & (det < fp.max(axis=0)))
    assert len(hits) > 3 * len(frames) and np.mean(hits) > 0.8              # 10 % misses

    # pose at altitude over the area; latched maps
    assert rx.poses and all(p.pose.position.z == 9.0 and 0.0 <= p.pose.position.x <= 10.0 for p in rx.poses)
    assert list(rx.water.obstacle_names) == [r.name for r in sc.reefs]
    assert [(p.x, p.y) for p in rx.water.boundary.points] == [(0, 0), (10, 0), (10, 10), (0, 10)]
    g = rx.grid
    assert (g.info.width, g.info.height) == (100, 100) and g.info.resolution == pytest.approx(0.1)
    data = np.array(g.data, dtype=np.int8).reshape(100, 100)
    assert data[12, 35] == 100 and data[10, 10] == 0                        # reef_a at (3.5, 1.25); the start
