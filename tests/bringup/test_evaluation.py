"""asv_bringup.evaluation: the metric functions on known geometry, and every metric of a bag
written by the test with known messages (a synthetic run whose numbers are computed by hand)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from asv_bringup import bag, evaluation as ev
from asv_bringup.plots import segment_splits

# ---- a synthetic run ------------------------------------------------------------------------------
#
# The boat runs east along y = 1.2 (t < 8 s), then y = 1.0, from (1, y) at 0.5 m/s, sampled at 10 Hz
# for t = 0 .. 16 s; the planned path (t = 0.5) is the line y = 1 from (1, 1) to (9, 1). A reef
# (4..6, 2..3) and a fixed obstacle (8, 3) r 0.3. Floater 0 drifts north at 0.1 m/s from (5, 0) and is
# collected at t = 12 at (5, 1.2); floater 1 stays at (2, 8). The tracker marks track 7 COLLECTED at
# t = 12.5 (track 9 was marked collected long before, at t = 3). Predictions of track 7 are made at
# t = 0.5 (v 0.05), 2.0 (v 0.09) and 5.0 (v 0.10): the one to use at t_c = 12 with a 10 s lead is
# the one of t = 2.0: it says y = 0.2 + 0.09 * 10 = 1.1, the truth is 1.2: error 0.1 m.

SCENARIO_YAML = """
description: synthetic evaluation test
area: {x_min: 0.0, y_min: 0.0, x_max: 10.0, y_max: 10.0}
reefs:
  - {name: reef_t, polygon: [[4.0, 2.0], [6.0, 2.0], [6.0, 3.0], [4.0, 3.0]]}
boat: {start: {x: 1.0, y: 1.0}, hull_radius_m: 0.25}
mission: {final_target: [9.0, 1.0], timeout_s: 100.0}
floaters: {positions: [[5.0, 0.5], [2.0, 8.0]]}
"""

DT_NS = 100_000_000
N_ODOM = 161                      # t = 0.0 .. 16.0 s
T_COLLECT = 12.0
PRED_STAMPS_V = ((0.5, 0.05), (2.0, 0.09), (5.0, 0.10))
CYCLES_MS = np.arange(1, 101, dtype=float)
PLANS = ((0.5, 1, 0.1, "initial"), (12.2, 2, 0.3, "collected"))


def _stamp(t_s: float):
    from builtin_interfaces.msg import Time
    ns = int(round(t_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def boat_xy(t: float) -> tuple[float, float]:
    return 1.0 + 0.5 * t, 1.2 if t < 8.0 - 1e-9 else 1.0


def floater0_xy(t: float) -> tuple[float, float]:
    return 5.0, 0.1 * min(t, T_COLLECT)


def _odom(t: float):
    from nav_msgs.msg import Odometry
    m = Odometry()
    m.header.frame_id, m.header.stamp, m.child_frame_id = "map", _stamp(t), "base_link"
    m.pose.pose.position.x, m.pose.pose.position.y = boat_xy(t)
    m.pose.pose.orientation.w = 1.0
    m.twist.twist.linear.x = 0.5
    return m


def _floaters(t: float, kind: str):
    from asv_uav_msgs.msg import FloaterTrack, FloaterTrackArray
    m = FloaterTrackArray()
    m.header.frame_id, m.header.stamp = "map", _stamp(t)
    if kind == "truth":
        done = t >= T_COLLECT
        f0 = FloaterTrack(id=0, status=3 if done else 1, last_update=_stamp(T_COLLECT if done else t))
        f0.position.x, f0.position.y = floater0_xy(t)
        f1 = FloaterTrack(id=1, status=1, last_update=_stamp(t))
        f1.position.x, f1.position.y = 2.0, 8.0
        m.tracks = [f0, f1]
    else:
        t7 = FloaterTrack(id=7, status=3 if t >= 12.5 else 1)
        t7.position.x, t7.position.y = 5.05, 0.1 * min(t, T_COLLECT)
        t8 = FloaterTrack(id=8, status=1)
        t8.position.x, t8.position.y = 2.0, 8.0
        t9 = FloaterTrack(id=9, status=3 if t >= 3.0 else 1)
        t9.position.x, t9.position.y = 5.0, 1.0
        m.tracks = [t7, t8, t9]
    return m


def _prediction(stamp: float, v: float):
    from asv_uav_msgs.msg import DriftPrediction, DriftPredictionArray, PredictedPoint
    m = DriftPredictionArray(mode=DriftPredictionArray.MODE_FIELD, horizon_s=30.0, step_s=1.0)
    m.header.frame_id, m.header.stamp = "map", _stamp(stamp)
    for tid, (x0, y0, vy) in ((7, (5.0, 0.1 * stamp, v)), (8, (2.0, 8.0, 0.0))):
        pr = DriftPrediction(track_id=tid)
        for k in range(31):
            q = PredictedPoint(stamp=_stamp(stamp + k), covariance=[0.01 * (1 + k), 0.0, 0.0, 0.01 * (1 + k)])
            q.position.x, q.position.y = x0, y0 + vy * k
            pr.points.append(q)
        m.predictions.append(pr)
    return m


def _status(t: float):
    from asv_uav_msgs.msg import MissionStatus
    m = MissionStatus(total=2, collected=int(t >= T_COLLECT), elapsed_s=t, distance_travelled_m=0.5 * t + 0.2,
                      min_clearance_reef_m=0.55, min_clearance_obstacle_m=1.45)
    m.header.frame_id, m.header.stamp = "map", _stamp(t)
    m.state = MissionStatus.STATE_COMPLETED if t >= 16.0 else MissionStatus.STATE_RUNNING
    m.final_target_reached = t >= 16.0
    m.remaining = 2 - m.collected
    return m


def _path(t: float):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg
    m = PathMsg()
    m.header.frame_id, m.header.stamp = "map", _stamp(t)
    for x in (1.0, 5.0, 9.0):
        p = PoseStamped()
        p.pose.position.x, p.pose.position.y = x, 1.0
        m.poses.append(p)
    return m


def _plan(t: float, plan_id: int, planning_s: float, reason: str):
    from asv_uav_msgs.msg import CleaningPlan, CleaningTarget
    m = CleaningPlan(plan_id=plan_id, planner="improved", replan_reason=reason, planning_time_s=planning_s)
    m.header.frame_id, m.header.stamp = "map", _stamp(t)
    c = CleaningTarget(track_id=7, status=0)
    c.intercept.x, c.intercept.y = 5.0, 1.2
    m.targets = [c]
    m.final_target.x, m.final_target.y = 9.0, 1.0
    return m


def _misc(kind: str, t: float, value=None):
    if kind == "dwa":
        from asv_uav_msgs.msg import DwaEvaluation
        m = DwaEvaluation(cycle_time_s=value * 1e-3, best_index=0)
        m.header.frame_id, m.header.stamp = "map", _stamp(t)
        m.segment_target.x, m.segment_target.y = 9.0, 1.0
        return m
    if kind == "obstacles":
        from asv_uav_msgs.msg import DynamicObstacle, DynamicObstacleArray
        m = DynamicObstacleArray()
        m.header.frame_id, m.header.stamp = "map", _stamp(t)
        o = DynamicObstacle(id=0, radius_m=0.3)
        o.position.x, o.position.y = 8.0, 3.0
        m.obstacles = [o]
        return m
    if kind == "collected":
        from asv_uav_msgs.msg import FloaterCollected
        m = FloaterCollected(count=1)
        m.header.frame_id, m.header.stamp = "map", _stamp(t)
        m.position.x, m.position.y = boat_xy(t)
        return m
    if kind == "rosout":
        from rcl_interfaces.msg import Log
        return Log(stamp=_stamp(value), level=20, name="sim_node", msg="x")
    if kind == "water_map":
        from asv_uav_msgs.msg import WaterMap
        from geometry_msgs.msg import Point32, Polygon
        m = WaterMap(obstacle_names=["reef_t"])
        m.header.frame_id, m.header.stamp = "map", _stamp(t)
        m.boundary.points = [Point32(x=x, y=y) for x, y in ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))]
        m.obstacles = [Polygon(points=[Point32(x=x, y=y) for x, y in ((4.0, 2.0), (6.0, 2.0), (6.0, 3.0), (4.0, 3.0))])]
        return m
    raise ValueError(kind)


TYPES = {"/sim/odom": "nav_msgs/msg/Odometry", "/asv/odom": "nav_msgs/msg/Odometry",
         "/sim/floaters": "asv_uav_msgs/msg/FloaterTrackArray", "/tracker/tracks": "asv_uav_msgs/msg/FloaterTrackArray",
         "/predictor/predictions": "asv_uav_msgs/msg/DriftPredictionArray",
         "/sim/mission_status": "asv_uav_msgs/msg/MissionStatus", "/planner/path": "nav_msgs/msg/Path",
         "/planner/plan": "asv_uav_msgs/msg/CleaningPlan", "/dwa/evaluation": "asv_uav_msgs/msg/DwaEvaluation",
         "/sim/obstacles": "asv_uav_msgs/msg/DynamicObstacleArray",
         "/asv/collected": "asv_uav_msgs/msg/FloaterCollected",
         "/rosout": "rcl_interfaces/msg/Log", "/uav/water_map": "asv_uav_msgs/msg/WaterMap"}


def synthetic_messages() -> list[tuple[str, float, object]]:
    """(topic, log time, message) of the synthetic run, unsorted."""
    out = [("/uav/water_map", 0.05, _misc("water_map", 0.05))]
    for k in range(N_ODOM):
        t = k * DT_NS * 1e-9
        out.append(("/sim/odom", t, _odom(t)))
        out.append(("/sim/obstacles", t, _misc("obstacles", t)))
        if k % 2 == 0:
            out.append(("/sim/mission_status", t, _status(t)))
        if k % 10 == 0:
            out.append(("/sim/floaters", t, _floaters(t, "truth")))
            if k > 0:
                out.append(("/tracker/tracks", t, _floaters(t, "tracks")))
        if k < len(CYCLES_MS):
            out.append(("/dwa/evaluation", t, _misc("dwa", t, CYCLES_MS[k])))
    out.append(("/tracker/tracks", 12.5, _floaters(12.5, "tracks")))
    out.append(("/asv/collected", T_COLLECT, _misc("collected", T_COLLECT)))
    out.append(("/planner/path", 0.5, _path(0.5)))
    out += [("/planner/plan", t, _plan(t, i, s, r)) for t, i, s, r in PLANS]
    out += [("/predictor/predictions", s, _prediction(s, v)) for s, v in PRED_STAMPS_V]
    out += [("/rosout", s, _misc("rosout", s, w)) for s, w in ((1.0, 1000.0), (11.0, 1005.0), (16.5, 1100.0))]
    return out


def write_synthetic_bag(bag_dir: Path, scenario_path: Path, messages=None) -> Path:
    messages = synthetic_messages() if messages is None else messages
    w = bag.BagWriter(bag_dir, custom_data={"scenario_path": str(scenario_path)})
    cids = {topic: w.add_topic(topic, typ) for topic, typ in TYPES.items()}
    for topic, t, msg in sorted(messages, key=lambda m: m[1]):
        w.write(cids[topic], int(round(t * 1e9)), serialize_message(msg))
    w.close()
    return bag_dir


@pytest.fixture(scope="module")
def synthetic_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    scenario = root / "synthetic.yaml"
    scenario.write_text(SCENARIO_YAML)
    write_synthetic_bag(root / "bag", scenario)
    return root


@pytest.fixture(scope="module")
def evaluated(synthetic_run):
    return ev.evaluate(synthetic_run / "bag")


# ---- pure functions --------------------------------------------------------------------------------

@pytest.mark.parametrize("point, expected", [
    ((0.5, 1.0), 1.0),        # above the first segment
    ((-1.0, 0.0), 1.0),       # before the start: to the first vertex
    ((3.0, 1.0), math.hypot(1.0, 1.0)),   # past the last vertex (2, 0)
    ((1.0, 0.0), 0.0),        # on a vertex
    ((1.5, -0.25), 0.25),     # below the second segment
])
def test_point_polyline_distance(point, expected):
    poly = np.array([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)])
    assert ev.point_polyline_distance([point], poly)[0] == pytest.approx(expected)


def test_point_polyline_distance_degenerate_polylines():
    assert ev.point_polyline_distance([(3.0, 4.0)], np.array([(0.0, 0.0)]))[0] == pytest.approx(5.0)
    assert np.isnan(ev.point_polyline_distance([(3.0, 4.0)], np.zeros((0, 2)))[0])
    # a repeated vertex (zero-length segment) is harmless
    repeated = np.array([(0.0, 0.0), (0.0, 0.0), (2.0, 0.0)])
    assert ev.point_polyline_distance([(1.0, 2.0)], repeated)[0] == pytest.approx(2.0)


def test_cross_track_errors_use_the_latest_path_and_the_mission_window():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    xy = np.array([(0.0, 5.0), (0.0, 1.0), (0.0, 1.0), (0.0, 1.0), (0.0, 1.0)])
    paths = [(0.5, np.array([(-1.0, 0.0), (1.0, 0.0)])),      # y = 0
             (2.5, np.array([(-1.0, 2.0), (1.0, 2.0)]))]      # y = 2 from t = 2.5
    e = ev.cross_track_errors(t, xy, paths, t_end=3.5)
    np.testing.assert_allclose(e, [1.0, 1.0, 1.0])             # t=0 before any path, t=4 after the end
    assert len(ev.cross_track_errors(t, xy, [])) == 0


@pytest.mark.parametrize("rosout, expected", [
    ([(1.0, 100.0), (9.0, 104.0)], 2.0),
    ([(1.0, 100.0), (9.0, 104.0), (50.0, 500.0)], 2.0),       # after the window: left out
    ([(1.0, 100.0)], None),                                     # one record
    ([(1.0, 100.0), (2.0, 100.5)], None),                       # less than 2 wall seconds
    # the clock stood at the end (the mission over) while a closing line came 8 s later
    ([(1.0, 100.0), (9.0, 104.0), (9.0, 112.0)], 2.0),
    ([(1.0, 99.0), (1.0, 100.0), (9.0, 104.0)], 2.0),          # and at the start: the last record of it
])
def test_realtime_factor(rosout, expected):
    got = ev.realtime_factor(rosout, 0.5, 20.0)
    assert got == (None if expected is None else pytest.approx(expected))


def test_prediction_position_is_the_planner_query_with_extrapolation():
    t = np.array([0.0, 1.0, 2.0])
    xy = np.array([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)])
    cov = np.tile(np.eye(2), (3, 1, 1))
    np.testing.assert_allclose(ev.prediction_position((t, xy, cov), 1.5), [1.5, 0.0])
    np.testing.assert_allclose(ev.prediction_position((t, xy, cov), 3.0), [3.0, 0.0])   # last velocity
    np.testing.assert_allclose(ev.prediction_position((t, xy, cov), -1.0), [0.0, 0.0])  # before: first point


def test_segment_splits_cut_the_track_at_each_segment_target():
    xy = np.array([(float(x), 0.0) for x in range(10)] + [(9.0, float(y)) for y in range(1, 10)])
    t = np.arange(len(xy), dtype=float)
    cuts = segment_splits(t, xy, [(9.0, 0.0), (9.0, 9.0)], 0.4)
    assert cuts == [9]
    assert segment_splits(t, xy, [(20.0, 0.0), (9.0, 9.0)], 0.4) == []   # never reached: one piece


# ---- the synthetic bag -------------------------------------------------------------------------------

def test_load_run_reads_every_topic(evaluated):
    _m, d = evaluated
    assert len(d.boat_t) == N_ODOM and d.boat_xy[0] == pytest.approx([1.0, 1.2])
    assert set(d.floater_tracks) == {0, 1}
    assert d.final_floaters[0][0] == 3 and d.final_floaters[0][1] == pytest.approx(floater0_xy(T_COLLECT))
    assert [p.plan_id for p in d.plans] == [1, 2] and len(d.paths) == 1 and len(d.predictions) == 3
    assert [k for _, k, _ in d.track_collected] == [9, 7]
    assert d.scenario is not None and d.scenario.name == "synthetic" and len(d.reefs) == 1


def test_status_metrics_are_the_last_mission_status(evaluated):
    m, _ = evaluated
    assert (m["collected"], m["total"], m["lost"], m["collisions"]) == (1, 2, 0, 0)
    assert m["mission_state"] == "COMPLETED" and m["final_target_reached"] is True
    assert m["mission_time_s"] == pytest.approx(16.0) and m["path_length_m"] == pytest.approx(8.2)
    assert m["min_clearance_m"] == pytest.approx(0.55)


def test_cross_track_error_against_the_planned_line(evaluated):
    m, _ = evaluated
    times = np.arange(N_ODOM) * 0.1
    on = times >= 0.5 - 1e-9                       # the path arrives at t = 0.5, the mission ends at 16
    off_line = on & (times < 8.0 - 1e-9)
    assert m["cross_track_error_m_mean"] == pytest.approx(0.2 * off_line.sum() / on.sum(), abs=1e-3)
    assert m["cross_track_error_m_max"] == pytest.approx(0.2, abs=1e-3)


def test_planning_and_controller_timing(evaluated):
    m, _ = evaluated
    assert m["plan_count"] == 2 and m["replans"] == 1
    assert m["replan_reasons"] == {"initial": 1, "collected": 1}
    assert m["planning_time_s_median"] == pytest.approx(0.2) and m["planning_time_s_max"] == pytest.approx(0.3)
    assert m["planning_time_s_p95"] == pytest.approx(0.1 + 0.95 * 0.2)      # linear between the two plans
    assert m["dwa_cycles"] == 100
    assert m["dwa_cycle_time_ms_median"] == pytest.approx(50.5)
    assert m["dwa_cycle_time_ms_p99"] == pytest.approx(np.percentile(CYCLES_MS, 99), abs=0.01)


def test_prediction_error_uses_the_prediction_made_lead_seconds_before(evaluated):
    m, d = evaluated
    assert m["prediction_error_count"] == 1
    (row,) = m["collections"]
    assert row["floater_id"] == 0 and row["track_id"] == 7 and row["match"] == "tracker"
    assert row["predicted_at_s"] == pytest.approx(2.0)
    assert row["error_m"] == pytest.approx(0.1, abs=1e-6)
    assert m["prediction_error_m_median"] == pytest.approx(0.1)
    # a shorter lead makes the newest prediction (t = 5, exact velocity) the one to use
    short = ev.prediction_errors(d, lead_s=5.0)
    assert short[0]["predicted_at_s"] == pytest.approx(5.0) and short[0]["error_m"] == pytest.approx(0.0, abs=1e-9)
    # a lead longer than any prediction's age leaves no error
    assert ev.prediction_errors(d, lead_s=12.0)[0]["error_m"] is None


def test_prediction_error_falls_back_to_the_nearest_track_without_tracker_data(synthetic_run, tmp_path):
    msgs = [m for m in synthetic_messages() if m[0] != "/tracker/tracks"]
    d = ev.load_run(write_synthetic_bag(tmp_path / "bag", synthetic_run / "synthetic.yaml", msgs))
    (row,) = ev.prediction_errors(d)
    assert row["match"] == "nearest" and row["track_id"] == 7 and row["error_m"] == pytest.approx(0.1, abs=1e-6)


def test_realtime_factor_from_rosout_and_speed(evaluated):
    m, _ = evaluated
    assert m["realtime_factor_from_bag"] == pytest.approx(2.0)
    assert m["speed_mps_mean"] == pytest.approx(0.5) and m["speed_mps_max"] == pytest.approx(0.5)


def test_clearance_series_to_reef_and_obstacle(evaluated):
    _, d = evaluated
    c = ev.clearance_series(d)
    # reef bottom edge y = 2 over x in [4, 6]; obstacle (8, 3) r 0.3; hull 0.25
    x, y = d.boat_xy[:, 0], d.boat_xy[:, 1]
    reef = np.hypot(np.clip(x, 4.0, 6.0) - x, 2.0 - y) - 0.25
    obst = np.hypot(8.0 - x, 3.0 - y) - 0.25 - 0.3
    np.testing.assert_allclose(c, np.minimum(reef, obst), atol=1e-9)
    assert c.min() == pytest.approx(0.55)


def test_mission_metrics_writes_the_artifacts(synthetic_run):
    m = ev.mission_metrics(synthetic_run)
    assert "artifact_errors" not in m, m.get("artifact_errors")
    assert Path(m["recording_rrd"]).is_file() and Path(m["recording_rrd"]).name == "recording.rrd"
    assert sorted(Path(p).name for p in m["plots"]) == ["speed_heading.png", "trajectory.png"]
    for p in m["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and Path(p).stat().st_size > 10_000
    assert m["collected"] == 1 and m["prediction_error_count"] == 1


def test_a_bag_without_messages_gives_empty_metrics_and_still_the_artifacts(tmp_path):
    write_synthetic_bag(tmp_path / "bag", tmp_path / "no_such_scenario.yaml", messages=[])
    m = ev.mission_metrics(tmp_path)
    assert m["bag_messages"] == 0 and m["collected"] is None and m["mission_state"] is None
    assert m["cross_track_error_m_mean"] is None and m["plan_count"] == 0 and m["prediction_error_count"] == 0
    assert m["realtime_factor_from_bag"] is None and m["collections"] == []
    assert "artifact_errors" not in m, m.get("artifact_errors")
    assert (tmp_path / "recording.rrd").is_file() and len(m["plots"]) == 2
