"""Message <-> core conversions of the drift predictor (message types only, no rclpy nodes).

- DriftPredictionArray <-> list of query.TrackPrediction; :func:`from_msg` gives the planner a
  query.PredictionQuery straight from the message.
- FlowField <-> field.GridField.
- FloaterTrackArray -> list of prediction.TrackState; FlowSampleArray -> raw arrays.

Conversions from messages do not validate beyond what the core types require (finite values,
increasing times): the nodes validate at their boundary (asv_common.validate) first.
"""
from __future__ import annotations

import array
from dataclasses import dataclass

import numpy as np
from asv_uav_msgs.msg import (DriftPrediction, DriftPredictionArray, FloaterTrackArray, FlowField,
                              FlowSampleArray, PredictedPoint)
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point

from asv_common.timeutil import from_sec, to_sec

from .field import ESTIMATED, GridField, GridSpec
from .prediction import TrackState
from .query import DEFAULT_EXTRAPOLATION_FACTOR, PredictionQuery, TrackPrediction


# ---------------------------------------------------------------- predictions

def predictions_to_msg(predictions: list[TrackPrediction], *, stamp_s: float, mode: int, flow_state: int,
                       horizon_s: float, step_s: float, frame_id: str = "map") -> DriftPredictionArray:
    msg = DriftPredictionArray()
    msg.header.frame_id = frame_id
    msg.header.stamp = from_sec(max(0.0, stamp_s))
    msg.mode = int(mode)
    msg.flow_state = int(flow_state)
    msg.horizon_s = float(horizon_s)
    msg.step_s = float(step_s)
    stamps: dict[float, tuple[int, int]] = {}          # the tracks share their times: convert each once
    for p in predictions:
        times = p.t_s.tolist()
        for t in times:
            if t not in stamps:
                st = from_sec(max(0.0, t))
                stamps[t] = (st.sec, st.nanosec)
        cov = np.asarray(p.cov, dtype=np.float64).reshape(-1, 4)
        msg.predictions.append(DriftPrediction(track_id=int(p.track_id), points=[
            PredictedPoint(stamp=Time(sec=stamps[t][0], nanosec=stamps[t][1]), position=Point(x=x, y=y, z=0.0),
                           covariance=c)
            for t, (x, y), c in zip(times, p.xy.tolist(), cov)]))
    return msg


def predictions_from_msg(msg: DriftPredictionArray) -> list[TrackPrediction]:
    """Raises ValueError (naming the track) on an empty, non-finite or non-increasing prediction."""
    out = []
    for dp in msg.predictions:
        points = dp.points
        if not points:
            raise ValueError(f"track {dp.track_id}: prediction has no points")
        stamps = [p.stamp for p in points]
        positions = [p.position for p in points]
        # to_sec of every stamp, element-wise in numpy (the same two roundings)
        t = np.array([s.sec for s in stamps], dtype=float) + np.array([s.nanosec for s in stamps], dtype=float) * 1e-9
        xy = np.array([(q.x, q.y) for q in positions], dtype=float)
        cov = np.array([p.covariance for p in points], dtype=float).reshape(-1, 2, 2)
        out.append(TrackPrediction(int(dp.track_id), t, xy, cov))
    return out


def from_msg(msg: DriftPredictionArray, *,
             extrapolation_factor: float = DEFAULT_EXTRAPOLATION_FACTOR) -> PredictionQuery:
    """The planner's query object for a DriftPredictionArray (ValueError on an invalid prediction)."""
    return PredictionQuery(predictions_from_msg(msg), extrapolation_factor=extrapolation_factor)


# ---------------------------------------------------------------- flow field grid

def _f32(a: np.ndarray) -> array.array:
    out = array.array("f")
    out.frombytes(np.ascontiguousarray(a, dtype=np.float32).reshape(-1).tobytes())
    return out


def grid_to_msg(grid: GridField, *, frame_id: str = "map") -> FlowField:
    msg = FlowField()
    msg.header.frame_id = frame_id
    msg.header.stamp = from_sec(max(0.0, grid.t_s))
    msg.state = int(grid.state)
    msg.origin_x = float(grid.spec.origin_x)
    msg.origin_y = float(grid.spec.origin_y)
    msg.resolution_m = float(grid.spec.resolution_m)
    msg.sample_count = int(grid.sample_count)
    msg.model = grid.model
    if grid.state == ESTIMATED:
        msg.width = int(grid.spec.width)
        msg.height = int(grid.spec.height)
        msg.u_mean = _f32(grid.u_mean)
        msg.v_mean = _f32(grid.v_mean)
        msg.u_std = _f32(grid.u_std)
        msg.v_std = _f32(grid.v_std)
    return msg


def grid_from_msg(msg: FlowField) -> GridField:
    """Raises ValueError when the array sizes do not match width x height."""
    spec = GridSpec(msg.origin_x, msg.origin_y, msg.resolution_m if msg.resolution_m > 0 else 1.0,
                    int(msg.width), int(msg.height))
    if msg.state != ESTIMATED:
        return GridField.no_estimate(to_sec(msg.header.stamp), spec)
    shape = (int(msg.height), int(msg.width))
    arrays = []
    for name in ("u_mean", "v_mean", "u_std", "v_std"):
        a = np.asarray(getattr(msg, name), dtype=float)
        if a.size != shape[0] * shape[1]:
            raise ValueError(f"{name}: {a.size} values for a {shape[1]} x {shape[0]} grid")
        arrays.append(a.reshape(shape))
    return GridField(ESTIMATED, to_sec(msg.header.stamp), spec, *arrays, int(msg.sample_count), msg.model)


# ---------------------------------------------------------------- tracks and samples

def tracks_from_msg(msg: FloaterTrackArray) -> tuple[list[TrackState], list[tuple[int, str]]]:
    """(usable tracks, [(track id, reason)] of the ones rejected for non-finite values)."""
    tracks, bad = [], []
    for tr in msg.tracks:
        try:
            tracks.append(TrackState(int(tr.id), [tr.position.x, tr.position.y],
                                     [tr.velocity.x, tr.velocity.y],
                                     np.asarray(tr.covariance, dtype=float).reshape(4, 4), int(tr.status)))
        except ValueError as exc:
            bad.append((int(tr.id), str(exc)))
    return tracks, bad


@dataclass(frozen=True, eq=False)
class RawSamples:
    """A FlowSampleArray as arrays, not yet validated."""
    t_s: np.ndarray                 # (N,)
    xy: np.ndarray                  # (N, 2)
    velocity: np.ndarray            # (N, 2)
    speed_std_mps: np.ndarray       # (N,)
    direction_std_rad: np.ndarray   # (N,)
    dwell_s: np.ndarray             # (N,)


def samples_from_msg(msg: FlowSampleArray) -> RawSamples:
    s = msg.samples
    return RawSamples(np.array([to_sec(x.stamp) for x in s], dtype=float),
                      np.array([[x.position.x, x.position.y] for x in s], dtype=float).reshape(-1, 2),
                      np.array([[x.velocity.x, x.velocity.y] for x in s], dtype=float).reshape(-1, 2),
                      np.array([x.speed_std_mps for x in s], dtype=float),
                      np.array([x.direction_std_rad for x in s], dtype=float),
                      np.array([x.dwell_s for x in s], dtype=float))
