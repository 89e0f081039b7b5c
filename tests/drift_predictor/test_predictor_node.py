"""drift_predictor as a real process; the test publishes /clock, the water map, samples and tracks.

1. Before any sample: explicit NO_ESTIMATE field and FLOW_NONE predictions (zero drift, large
   covariance) for confirmed tracks only.
2. Bad inputs (NaN, out-of-area, future-stamped, wrong frame, empty array) are rejected: the
   node stays alive and its field still has no estimate.
3. Good samples (uniform 0.1 m/s north, plus one NaN sample in the same array): the field is
   ESTIMATED from exactly the good ones and matches the truth; the confirmed track's prediction
   drifts north at 0.1 m/s; `mode` switches at run time and a bad value is refused.
4. Drifters (``drifters.enabled``: off by default, on here): once the confirmed track is sure of
   its velocity (1-sigma below drifters.max_velocity_std_mps) it becomes flow readings of the
   field fit (in field mode), every drifters.period_s, and the field still matches the truth.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Point32
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock

from asv_common import qos
from asv_common.timeutil import from_sec, to_sec
from asv_uav_msgs.msg import (DriftPredictionArray, FloaterTrack, FloaterTrackArray, FlowField,
                              FlowSample, FlowSampleArray, WaterMap)

pytestmark = pytest.mark.integration
CONFIG = Path(__file__).resolve().parents[2] / "bringup" / "config" / "drift_predictor.yaml"
T_START = 100.0
RTF = 4.0                      # sim seconds per wall second of the test's clock


class World:
    """The test's side: a /clock, fresh tracks with every tick, recorders of the node's outputs."""

    def __init__(self, ros):
        self.ros = ros
        n = ros.node
        self.t = T_START
        self.velocity_var = 0.01             # the tracks' velocity variance: 0.1 m/s, no drifter readings
        self.fields, self.preds = [], []
        self._clock = n.create_publisher(Clock, "/clock", qos.CLOCK)
        self._tracks = n.create_publisher(FloaterTrackArray, "/tracker/tracks", qos.STATE)
        self.samples = n.create_publisher(FlowSampleArray, "/uav/flow_samples", qos.STATE)
        self.water = n.create_publisher(WaterMap, "/uav/water_map", qos.LATCHED)
        n.create_subscription(FlowField, "/predictor/flow_field", self.fields.append, qos.STATE)
        n.create_subscription(DriftPredictionArray, "/predictor/predictions", self.preds.append, qos.STATE)
        self.set_params = n.create_client(SetParameters, "/drift_predictor/set_parameters")
        n.create_timer(0.05, self._tick)

    def _tick(self):
        self.t += 0.05 * RTF
        self._clock.publish(Clock(clock=from_sec(self.t)))
        msg = FloaterTrackArray()
        msg.header.frame_id = "map"
        msg.header.stamp = from_sec(self.t)
        for tid, status, xy in ((7, FloaterTrack.STATUS_CONFIRMED, (3.0, 2.0)),
                                (8, FloaterTrack.STATUS_TENTATIVE, (6.0, 6.0))):
            tr = FloaterTrack(id=tid, status=status, hits=5)
            tr.position.x, tr.position.y = xy
            tr.covariance = np.diag([0.01, 0.01, self.velocity_var, self.velocity_var]).reshape(16).astype(float)
            tr.velocity.y = 0.1 if tid == 7 else 0.0
            tr.last_update = from_sec(self.t)
            msg.tracks.append(tr)
        self._tracks.publish(msg)

    def publish_water_map(self):
        m = WaterMap()
        m.header.frame_id = "map"
        m.header.stamp = from_sec(self.t)
        m.boundary.points = [Point32(x=float(x), y=float(y)) for x, y in ((0, 0), (10, 0), (10, 10), (0, 10))]
        self.water.publish(m)

    def publish_samples(self, rows, *, frame_id="map", stamp=None):
        """rows: (t, x, y, vx, vy) per sample; std 0.01 m/s, 3 deg, dwell 3 s."""
        msg = FlowSampleArray(survey_id=1)
        msg.header.frame_id = frame_id
        msg.header.stamp = from_sec(self.t if stamp is None else stamp)
        for t, x, y, vx, vy in rows:
            s = FlowSample(stamp=from_sec(t), speed_std_mps=0.01, direction_std_rad=math.radians(3.0), dwell_s=3.0)
            s.position.x, s.position.y = float(x), float(y)
            s.velocity.x, s.velocity.y = float(vx), float(vy)
            msg.samples.append(s)
        self.samples.publish(msg)

    def field_after(self, t_min):
        """The newest flow field stamped at or after t_min, else None."""
        late = [f for f in self.fields if to_sec(f.header.stamp) >= t_min]
        return late[-1] if late else None

    def set_mode(self, value: str) -> bool:
        req = SetParameters.Request(parameters=[Parameter(
            name="mode", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value))])
        fut = self.set_params.call_async(req)
        self.ros.wait_for(fut.done, 10.0, "set_parameters reply")
        return fut.result().results[0].successful


def test_validation_no_estimate_and_predictions(ros, tmp_path):
    w = World(ros)
    proc = ros.start("drift_predictor.predictor_node", name="drift_predictor", log_dir=tmp_path,
                     params_file=CONFIG, params={"use_sim_time": True, "drifters.enabled": True})
    w.publish_water_map()

    # 1) before any sample: explicit no-estimate state, zero drift with a large covariance
    ros.wait_for(lambda: w.field_after(T_START + 2.0) is not None and any(p.predictions for p in w.preds),
                 30.0, "first flow field and predictions")
    f = w.fields[-1]
    assert f.state == FlowField.STATE_NO_ESTIMATE and len(f.u_mean) == 0 and f.sample_count == 0
    p = [m for m in w.preds if m.predictions][-1]
    assert p.flow_state == DriftPredictionArray.FLOW_NONE and p.mode == DriftPredictionArray.MODE_FIELD
    assert [d.track_id for d in p.predictions] == [7]                  # the tentative track is not predicted
    pts = p.predictions[0].points
    assert all(q.position.x == 3.0 and q.position.y == 2.0 for q in pts)
    assert pts[-1].covariance[0] > (0.3 * 100.0) ** 2

    # 2) bad inputs are rejected and never make an estimate
    now = w.t
    w.publish_samples([(now - 5.0, 2.0, 2.0, math.nan, 0.1)])                 # NaN
    w.publish_samples([(now - 5.0, 50.0, 2.0, 0.0, 0.1)])                     # outside the water map
    w.publish_samples([(now + 100.0, 2.0, 2.0, 0.0, 0.1)])                    # from the future
    w.publish_samples([(now - 5.0, 2.0, 2.0, 0.0, 0.1)], frame_id="odom")      # wrong frame
    w.publish_samples([(now - 5.0, 2.0, 2.0, 0.0, 0.1)], stamp=now + 100.0)   # header from the future
    w.publish_samples([])                                                     # empty array
    ros.wait_for(lambda: w.field_after(now + 4.0) is not None, 30.0, "fields after the bad samples")
    assert proc.alive()
    f = w.field_after(now + 4.0)
    assert f.state == FlowField.STATE_NO_ESTIMATE and f.sample_count == 0

    # 3) good samples, with one NaN sample in the same array
    now = w.t
    grid = [(x, y) for x in (1.0, 3.5, 6.0, 8.5) for y in (1.0, 3.5, 6.0, 8.5, 9.5)]
    rows = [(now - 3.7 * (len(grid) - i), x, y, 0.0, 0.1) for i, (x, y) in enumerate(grid)]
    w.publish_samples(rows + [(now - 1.0, 5.0, 5.0, 0.0, math.inf)])
    ros.wait_for(lambda: (w.field_after(now) is not None and w.field_after(now).state == FlowField.STATE_ESTIMATED),
                 30.0, "an estimated field")
    f = w.field_after(now)
    assert f.sample_count == len(grid)
    assert (f.width, f.height, f.resolution_m) == (20, 20, 0.5)
    assert np.allclose(np.asarray(f.v_mean), 0.1, atol=0.01) and np.allclose(np.asarray(f.u_mean), 0.0, atol=0.01)
    assert f.model.startswith("gp(rbf")

    def estimated_prediction(mode):
        good = [m for m in w.preds if m.flow_state == DriftPredictionArray.FLOW_ESTIMATED and m.mode == mode
                and m.predictions]
        return good[-1] if good else None

    ros.wait_for(lambda: estimated_prediction(DriftPredictionArray.MODE_FIELD) is not None, 30.0,
                 "field predictions with the estimate")
    p = estimated_prediction(DriftPredictionArray.MODE_FIELD)
    assert [d.track_id for d in p.predictions] == [7]
    pts = p.predictions[0].points
    t0 = to_sec(pts[0].stamp)
    assert t0 == pytest.approx(to_sec(p.header.stamp))
    assert (pts[0].position.x, pts[0].position.y) == pytest.approx((3.0, 2.0))
    i60 = next(i for i, q in enumerate(pts) if to_sec(q.stamp) >= t0 + 60.0 - 1e-6)
    assert (pts[i60].position.x, pts[i60].position.y) == pytest.approx((3.0, 2.0 + 6.0), abs=0.15)
    assert pts[i60].covariance[3] > pts[0].covariance[3]
    assert to_sec(pts[-1].stamp) >= w.t + 100.0                       # covers the horizon from now

    # 4) mode at run time; a bad value is refused
    assert w.set_mode("uniform")
    ros.wait_for(lambda: estimated_prediction(DriftPredictionArray.MODE_UNIFORM) is not None, 30.0,
                 "uniform-mode predictions")
    assert not w.set_mode("teleport")
    assert proc.alive()

    # 5) drifters: a confident confirmed track adds readings to the field fit
    assert w.set_mode("field")
    t5 = w.t
    w.velocity_var = 0.04 ** 2
    ros.wait_for(lambda: (w.field_after(t5 + 12.0) is not None
                          and w.field_after(t5 + 12.0).sample_count >= len(grid) + 2), 60.0,
                 "a field with the track's drifter readings")
    f = w.field_after(t5 + 12.0)
    assert np.allclose(np.asarray(f.v_mean), 0.1, atol=0.01)       # the track drifts with the current
    assert proc.alive()
