"""Message conversions of the drift predictor (drift_predictor.conversions) against the cores' values."""
import numpy as np
import pytest

from asv_common.timeutil import from_sec, to_sec
from drift_predictor.conversions import predictions_from_msg, predictions_to_msg
from drift_predictor.query import TrackPrediction


@pytest.mark.parametrize("seed", [0, 1])
def test_predictions_message_carries_every_point_stamp_position_and_covariance(seed):
    rng = np.random.default_rng(seed)
    preds = []
    for i, (t0, k) in enumerate([(12.3, 5), (12.3, 5), (0.25, 9), (7.0, 1)]):   # shared and own time grids
        t = t0 + 0.5 * np.arange(k) + rng.uniform(0.0, 1e-3)
        a = rng.normal(size=(k, 2, 2))
        preds.append(TrackPrediction(10 + i, t, rng.normal(size=(k, 2)) * 5.0, a @ a.transpose(0, 2, 1)))
    msg = predictions_to_msg(preds, stamp_s=12.0, mode=2, flow_state=1, horizon_s=120.0, step_s=0.5)
    assert (msg.mode, msg.flow_state, msg.horizon_s, msg.step_s) == (2, 1, 120.0, 0.5)
    assert to_sec(msg.header.stamp) == pytest.approx(12.0, abs=1e-9)
    assert [dp.track_id for dp in msg.predictions] == [10, 11, 12, 13]
    for p, dp in zip(preds, msg.predictions):
        assert [(pt.stamp.sec, pt.stamp.nanosec) for pt in dp.points] == \
            [(from_sec(t).sec, from_sec(t).nanosec) for t in p.t_s]
        assert all(pt.position.z == 0.0 for pt in dp.points)
    for p, q in zip(preds, predictions_from_msg(msg)):
        assert q.track_id == p.track_id
        np.testing.assert_allclose(q.t_s, p.t_s, rtol=0.0, atol=1e-9)
        np.testing.assert_array_equal(q.xy, p.xy)
        np.testing.assert_array_equal(q.cov, p.cov)
