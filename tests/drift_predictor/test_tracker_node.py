"""floater_tracker as a real process.

1. End to end with the real simulator and UAV (sim_node -> /sim/floaters -> uav_flow_sensor camera
   -> /uav/detections -> floater_tracker): every active true floater gets one confirmed track
   within 0.3 m, no extra confirmed tracks, and the ids stay the same.
2. Boundary validation and collection events, with frames published by the test (the sim only
   provides /clock): bad frames never make tracks; a /asv/collected event marks its track COLLECTED.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Point, Point32
from rosgraph_msgs.msg import Clock

from asv_common import qos
from asv_common.timeutil import from_sec, to_sec
from asv_world.scenario import DEFAULT_SCENARIO, resolve_scenario
from asv_uav_msgs.msg import (FloaterCollected, FloaterDetection, FloaterDetectionArray, FloaterTrack,
                              FloaterTrackArray, WaterMap)

pytestmark = pytest.mark.integration
REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "bringup" / "config"
SCENARIO = str(resolve_scenario(DEFAULT_SCENARIO))
TOL_M = 0.3


def start_sim(ros, tmp_path, rtf):
    return ros.start("asv_sim.sim_node", name="sim_node", log_dir=tmp_path,
                     params={"scenario_path": SCENARIO, "rtf": rtf, "mavlink_port": 0})


def start_tracker(ros, tmp_path, **params):
    return ros.start("drift_predictor.tracker_node", name="floater_tracker", log_dir=tmp_path,
                     params_file=CONFIG / "floater_tracker.yaml", params={"use_sim_time": True, **params})


def confirmed(msg):
    return {t.id: np.array([t.position.x, t.position.y]) for t in msg.tracks if t.status == FloaterTrack.STATUS_CONFIRMED}


def test_every_true_floater_gets_one_confirmed_track(ros, tmp_path):
    truth, tracks = [], []
    ros.node.create_subscription(FloaterTrackArray, "/sim/floaters", truth.append, qos.STATE)
    ros.node.create_subscription(FloaterTrackArray, "/tracker/tracks", tracks.append, qos.STATE)
    start_tracker(ros, tmp_path)
    ros.start("uav_flow_sensor.node", name="uav_flow_sensor", log_dir=tmp_path,
              params_file=CONFIG / "uav_flow_sensor.yaml",
              params={"use_sim_time": True, "scenario_path": SCENARIO, "seed": 5})
    start_sim(ros, tmp_path, rtf=4.0)

    def matching():
        """Track id per active truth floater when each has one confirmed track within TOL_M and no
        confirmed track is left over; else None."""
        if not tracks or not truth:
            return None
        msg = tracks[-1]
        t = to_sec(msg.header.stamp)
        ref = min(truth, key=lambda m: abs(to_sec(m.header.stamp) - t))
        dt = t - to_sec(ref.header.stamp)
        active = [(f.id, np.array([f.position.x + f.velocity.x * dt, f.position.y + f.velocity.y * dt]))
                  for f in ref.tracks if f.status == FloaterTrack.STATUS_CONFIRMED]
        conf = confirmed(msg)
        if len(conf) != len(active) or not active:
            return None
        ids = {}
        for fid, p in active:
            tid, d = min(((tid, math.hypot(*(q - p))) for tid, q in conf.items()), key=lambda x: x[1])
            if d > TOL_M:
                return None
            ids[fid] = tid
        return ids if len(set(ids.values())) == len(ids) else None

    ros.wait_for(lambda: matching() is not None, 60.0, "one confirmed track per true floater")
    first = matching()
    assert len(first) == 5
    t_first = to_sec(tracks[-1].header.stamp)
    ros.wait_for(lambda: to_sec(tracks[-1].header.stamp) > t_first + 10.0, 60.0, "10 more sim seconds of tracking")
    ros.wait_for(lambda: matching() is not None, 10.0, "the tracks still matching the truth")
    assert matching() == first                                   # the same ids 10 s later
    cov = np.array(tracks[-1].tracks[0].covariance).reshape(4, 4)
    assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0) and math.sqrt(cov[0, 0]) < TOL_M


class FramePublisher:
    """Publishes a detection frame every sim second (stamped on the sim clock) from the test node."""

    def __init__(self, node):
        self.sim_t = None
        self.next_t = 1.0
        self.good = [np.array([2.0, 3.0]), np.array([7.0, 8.0])]
        self.tracks = []
        self.frames_sent = 0
        node.create_subscription(Clock, "/clock", self._on_clock, qos.CLOCK)
        node.create_subscription(FloaterTrackArray, "/tracker/tracks", self.tracks.append, qos.STATE)
        self.pub = node.create_publisher(FloaterDetectionArray, "/uav/detections", qos.STATE)
        self.pub_collected = node.create_publisher(FloaterCollected, "/asv/collected", qos.STATE)
        wm_pub = node.create_publisher(WaterMap, "/uav/water_map", qos.LATCHED)
        wm = WaterMap()
        wm.header.frame_id = "map"
        wm.boundary.points = [Point32(x=x, y=y) for x, y in ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))]
        wm_pub.publish(wm)
        self.timer = node.create_timer(0.02, self._tick)

    def _on_clock(self, msg):
        self.sim_t = to_sec(msg.clock)

    def frame(self, stamp, points, frame_id="map"):
        m = FloaterDetectionArray()
        m.header.stamp = from_sec(max(stamp, 0.0))
        m.header.frame_id = frame_id
        m.footprint.points = [Point32(x=x, y=y) for x, y in ((-7.0, -7.0), (17.0, -7.0), (17.0, 17.0), (-7.0, 17.0))]
        m.detections = [FloaterDetection(position=Point(x=float(x), y=float(y)), position_std_m=0.1, confidence=0.9)
                        for x, y in points]
        return m

    def _tick(self):
        if self.sim_t is None or self.sim_t < self.next_t:
            return
        t = self.sim_t
        self.next_t = t + 1.0
        good = [p for p in self.good]
        bad_point = (8.0, 2.0)
        # one good frame (with a NaN and an out-of-area detection mixed in), then four bad frames
        # that all put a "floater" at bad_point: each would make a track if it were accepted
        self.pub.publish(self.frame(t, good + [(math.nan, 5.0), (12.0, 5.0)]))
        self.pub.publish(self.frame(t, [bad_point], frame_id=""))
        self.pub.publish(self.frame(t + 30.0, [bad_point]))          # from the future
        self.pub.publish(self.frame(t - 20.0, [bad_point]))          # stale
        self.pub.publish(self.frame(t, [bad_point], frame_id="base_link"))
        self.frames_sent += 1


def test_rejects_bad_input_and_marks_collected(ros, tmp_path):
    fp = FramePublisher(ros.node)
    tracker = start_tracker(ros, tmp_path, max_detection_age_s=5.0)
    ros.wait_for(lambda: fp.pub.get_subscription_count() > 0, 30.0, "the tracker's subscription")
    start_sim(ros, tmp_path, rtf=5.0)
    ros.wait_for(lambda: fp.tracks and len(confirmed(fp.tracks[-1])) == 2 and fp.sim_t > 25.0, 60.0,
                 "two confirmed tracks and the stale check armed")
    last = fp.tracks[-1]
    conf = confirmed(last)
    for p in fp.good:
        assert min(math.hypot(*(q - p)) for q in conf.values()) < 0.1
    for t in last.tracks:                                         # no track of any status from bad input
        assert math.hypot(t.position.x - 8.0, t.position.y - 2.0) > 1.0 and t.position.x < 10.5
    assert "rejected input from /uav/detections" in tracker.log()

    # the boat's bin sensor reports a collection 0.2 m from the first floater; it stops being seen
    a_id = min(conf, key=lambda k: math.hypot(*(conf[k] - fp.good[0])))
    ev = FloaterCollected()
    ev.header.stamp = from_sec(fp.sim_t)
    ev.header.frame_id = "map"
    ev.position = Point(x=fp.good[0][0] + 0.2, y=fp.good[0][1])
    ev.count = 1
    fp.good = fp.good[1:]
    fp.pub_collected.publish(ev)
    ros.wait_for(lambda: any(t.id == a_id and t.status == FloaterTrack.STATUS_COLLECTED for t in fp.tracks[-1].tracks),
                 30.0, "the collected track")
    sent = fp.frames_sent
    ros.wait_for(lambda: fp.frames_sent >= sent + 6, 30.0, "6 more frames")
    status = {t.id: t.status for t in fp.tracks[-1].tracks}
    assert status[a_id] == FloaterTrack.STATUS_COLLECTED
    assert [i for i, s in status.items() if s == FloaterTrack.STATUS_CONFIRMED] == [i for i in conf if i != a_id]
