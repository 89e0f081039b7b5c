"""drift_predictor node: flow-field estimate from the UAV's radar samples (and, in field mode, the
confirmed floater tracks as drifters: drifters.py) and drift predictions of every confirmed track.

Subscribes  /uav/flow_samples (FlowSampleArray, STATE), /tracker/tracks (FloaterTrackArray, STATE),
            /uav/water_map (WaterMap, LATCHED).
Publishes   /predictor/flow_field (FlowField, STATE) on a grid over the area (water map boundary,
            before it the samples' extent), NO_ESTIMATE with empty arrays before any sample;
            /predictor/predictions (DriftPredictionArray, STATE) for every CONFIRMED track, from
            the track's state at the tracks' stamp to now + horizon_s; FLOW_NONE (zero drift,
            large covariance) before any sample.
Parameters  mode (none | uniform | field), horizon_s, step_s, ... (prediction.PredictionSettings),
            field.* (field.FieldSettings), drifters.* (drifters.DrifterSettings),
            node.* (PredictorNodeSettings below).

Callbacks validate and cache (each tracks message also yields the drifter readings due); the
refit timer (~1 Hz sim) refits when new readings arrived; the
publish timer (~2 Hz sim) publishes both outputs. Every input is checked at the boundary: bad
messages or samples are rejected, counted and logged (throttled), never fatal.
"""
from __future__ import annotations

import os

# Before numpy loads: OpenBLAS's own thread pool on the 2 cores shared by every node made one
# field fit up to 50x slower under load. One thread per process is what this system wants.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import math  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

import numpy as np  # noqa: E402
import shapely  # noqa: E402
from asv_uav_msgs.msg import (DriftPredictionArray, FloaterTrackArray, FlowField,  # noqa: E402
                              FlowSampleArray, WaterMap)
from shapely.geometry import Polygon  # noqa: E402
from shapely.validation import explain_validity  # noqa: E402

from asv_common import qos  # noqa: E402
from asv_common.lockstep import LockstepNode  # noqa: E402
from asv_common.node_main import run_node  # noqa: E402
from asv_common.params import SettingsBinding  # noqa: E402
from asv_common.spec import require, spec  # noqa: E402
from asv_common.timeutil import now_sec, to_sec  # noqa: E402
from asv_common.validate import RejectCounter, check_header  # noqa: E402

from .conversions import grid_to_msg, predictions_to_msg, samples_from_msg, tracks_from_msg  # noqa: E402
from .drifters import DrifterSampler, DrifterSettings  # noqa: E402
from .field import (ESTIMATED, NO_ESTIMATE, FieldSettings, FlowSamples, GridField, GridSpec,  # noqa: E402
                    NoFlowEstimate, SampleStore, fit_field, fit_uniform)
from .prediction import PredictionSettings, confirmed, predict  # noqa: E402


@dataclass(frozen=True)
class PredictorNodeSettings:
    refit_period_s: float = field(default=1.0, metadata=spec(
        "period of the refit check [s sim]", 0.05, 60.0, read_only=True))
    publish_period_s: float = field(default=0.5, metadata=spec(
        "period of the flow-field and prediction publication [s sim]", 0.05, 60.0, read_only=True))
    grid_resolution_m: float = field(default=0.5, metadata=spec("cell size of /predictor/flow_field [m]", 0.05, 10.0))
    grid_max_cells: int = field(default=40_000, metadata=spec(
        "most /predictor/flow_field cells: a bigger area gets coarser cells (logged) [-]", 4, 10_000_000))
    max_sample_age_s: float = field(default=600.0, metadata=spec(
        "samples older than this on arrival are rejected [s]", 1.0, 1e6))
    max_future_s: float = field(default=1.0, metadata=spec(
        "stamps further in the future than this are rejected [s]", 0.0, 60.0))
    area_tolerance_m: float = field(default=0.5, metadata=spec(
        "samples further than this outside the water map's boundary are rejected [m]", 0.0, 100.0))
    max_speed_mps: float = field(default=5.0, metadata=spec(
        "samples faster than this are rejected as implausible [m/s]", 0.1, 100.0))
    max_track_age_s: float = field(default=30.0, metadata=spec(
        "tracks older than this are not predicted [s]", 0.1, 3600.0))
    samples_margin_m: float = field(default=1.0, metadata=spec(
        "before the water map, the grid covers the samples' extent plus this [m]", 0.0, 100.0))

    def __post_init__(self) -> None:
        for name in ("refit_period_s", "publish_period_s", "grid_resolution_m", "max_sample_age_s",
                     "max_speed_mps", "max_track_age_s"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("max_future_s", "area_tolerance_m", "samples_margin_m"):
            v = getattr(self, name)
            require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        require(self.grid_max_cells >= 4, "grid_max_cells", f"must be >= 4, got {self.grid_max_cells}")


class DriftPredictorNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__("drift_predictor")
        log = self.get_logger()
        self._rejects = RejectCounter(log, "drift_predictor")
        self._pred = SettingsBinding(self, PredictionSettings, prefix="")
        self._field_settings = SettingsBinding(self, FieldSettings, prefix="field.",
                                               on_change=lambda _s: self._invalidate_fit())
        self._node = SettingsBinding(self, PredictorNodeSettings, prefix="node.")
        self._drifter_settings = SettingsBinding(self, DrifterSettings, prefix="drifters.",
                                                 on_change=self._on_drifter_settings)
        self._store = SampleStore()
        self._drifters = DrifterSampler(self._drifter_settings.settings)
        self._drifter_store = SampleStore()     # the tracks' readings: the field fit's, not the uniform one's
        self._coarse_logged = 0.0           # the coarsened flow-field resolution last logged
        self._fitted_version = -1
        self._field = NoFlowEstimate(self._pred.settings.no_flow_speed_std_mps)
        self._uniform = self._field
        self._tracks: tuple[float, list] | None = None          # (stamp [s], tracks)
        self._boundary: Polygon | None = None
        self._boundary_buffered = None
        self._last_structure: tuple[bool, bool] | None = None

        self._pub_field = self.create_publisher(FlowField, "predictor/flow_field", qos.STATE)
        self._pub_pred = self.create_publisher(DriftPredictionArray, "predictor/predictions", qos.STATE)
        self.create_subscription(FlowSampleArray, "uav/flow_samples", self._on_samples, qos.STATE)
        self.create_subscription(FloaterTrackArray, "tracker/tracks", self._on_tracks, qos.STATE)
        self.create_subscription(WaterMap, "uav/water_map", self._on_water_map, qos.LATCHED)
        ns = self._node.settings
        self.create_timer(ns.refit_period_s, self._refit)
        self.create_timer(ns.publish_period_s, self._publish)
        log.info(f"drift_predictor: mode={self._pred.settings.mode}, horizon {self._pred.settings.horizon_s} s, "
                 f"step {self._pred.settings.step_s} s")

    # ------------------------------------------------------------------ callbacks: validate, cache
    def _on_samples(self, msg: FlowSampleArray) -> None:
        src = "/uav/flow_samples"
        ns = self._node.settings
        now = now_sec(self)
        reason = check_header(msg.header, now, max_future_s=ns.max_future_s)
        if reason:
            self._rejects.reject(src, reason)
            return
        if not msg.samples:
            self._rejects.reject(src, "empty sample array")
            return
        raw = samples_from_msg(msg)
        ok = np.ones(len(raw.t_s), dtype=bool)

        def drop(mask: np.ndarray, why: str) -> None:
            bad = mask & ok
            for _ in range(int(np.count_nonzero(bad))):
                self._rejects.reject(src, why)
            ok[bad] = False

        finite = (np.isfinite(raw.t_s) & np.all(np.isfinite(raw.xy), axis=1) & np.all(np.isfinite(raw.velocity), axis=1)
                  & np.isfinite(raw.speed_std_mps) & np.isfinite(raw.direction_std_rad) & np.isfinite(raw.dwell_s))
        drop(~finite, "non-finite sample")
        with np.errstate(invalid="ignore"):
            drop((raw.speed_std_mps < 0) | (raw.direction_std_rad < 0) | (raw.dwell_s < 0), "negative std or dwell")
            drop(np.hypot(raw.velocity[:, 0], raw.velocity[:, 1]) > ns.max_speed_mps, "implausible speed")
            drop(raw.t_s > now + ns.max_future_s, "sample stamp in the future")
            drop(raw.t_s < now - ns.max_sample_age_s, "sample stamp too old")
        if self._boundary_buffered is not None and np.any(ok):
            inside = np.zeros(len(ok), dtype=bool)
            inside[ok] = shapely.contains_xy(self._boundary_buffered, raw.xy[ok, 0], raw.xy[ok, 1])
            drop(~inside, "sample outside the water area")
        if not np.any(ok):
            return
        idx = np.nonzero(ok)[0]
        self._store.add(FlowSamples.from_radar(raw.t_s[idx], raw.xy[idx], raw.velocity[idx],
                                               raw.speed_std_mps[idx], raw.direction_std_rad[idx], raw.dwell_s[idx]))

    def _on_tracks(self, msg: FloaterTrackArray) -> None:
        src = "/tracker/tracks"
        reason = check_header(msg.header, now_sec(self), max_age_s=self._node.settings.max_track_age_s,
                              max_future_s=self._node.settings.max_future_s)
        if reason:
            self._rejects.reject(src, reason)
            return
        tracks, bad = tracks_from_msg(msg)
        for tid, why in bad:
            self._rejects.reject(src, f"track {tid}: {why}")
        self._tracks = (to_sec(msg.header.stamp), tracks)
        if self._pred.settings.mode == "field":
            self._add_drifters(tracks, self._tracks[0])

    def _add_drifters(self, tracks: list, stamp_s: float) -> None:
        readings = self._drifters.take(tracks, stamp_s)
        if len(readings) == 0:
            return
        fast = np.hypot(readings.velocity[:, 0], readings.velocity[:, 1]) > self._node.settings.max_speed_mps
        for _ in range(int(np.count_nonzero(fast))):
            self._rejects.reject("/tracker/tracks", "implausible track speed for a flow reading")
        self._drifter_store.add(readings.take(np.nonzero(~fast)[0]))

    def _on_water_map(self, msg: WaterMap) -> None:
        src = "/uav/water_map"
        reason = check_header(msg.header, now_sec(self), max_future_s=math.inf)
        if reason:
            self._rejects.reject(src, reason)
            return
        pts = [(p.x, p.y) for p in msg.boundary.points]
        if len(pts) < 3 or not all(math.isfinite(v) for p in pts for v in p):
            self._rejects.reject(src, "boundary needs at least 3 finite points")
            return
        poly = Polygon(pts)
        if not poly.is_valid or poly.area <= 0.0:
            self._rejects.reject(src, f"boundary is not a valid polygon ({explain_validity(poly)})")
            return
        self._boundary = poly
        self._boundary_buffered = poly.buffer(self._node.settings.area_tolerance_m)
        shapely.prepare(self._boundary_buffered)
        s = self._store.samples
        if len(s):
            inside = shapely.contains_xy(self._boundary_buffered, s.xy[:, 0], s.xy[:, 1])
            if not np.all(inside):
                for _ in range(int(np.count_nonzero(~inside))):
                    self._rejects.reject("/uav/flow_samples", "sample outside the water area")
                self._store.retain(inside)

    # ------------------------------------------------------------------ timers: the work
    def _invalidate_fit(self) -> None:
        self._fitted_version = -1

    def _on_drifter_settings(self, settings: DrifterSettings) -> None:
        self._drifters.settings = settings
        self._invalidate_fit()

    def _refit(self) -> None:
        version = (self._store.version, self._drifter_store.version)
        if version == self._fitted_version:
            return
        now = now_sec(self)
        fs = self._field_settings.settings
        samples = self._store.samples
        self._fitted_version = version
        if len(samples) == 0:            # the drifters only add to the radar's readings
            self._field = self._uniform = NoFlowEstimate(self._pred.settings.no_flow_speed_std_mps)
            return
        drifters = self._drifter_store.samples if self._drifter_settings.settings.enabled else FlowSamples.empty()
        self._field = fit_field(samples.concat(drifters), fs, now)
        self._uniform = fit_uniform(samples, fs, now)
        structure = (self._field.temporal.trend, self._field.temporal.period_s is not None)
        text = (f"flow field from {self._field.sample_count} samples: {self._field.model}; "
                f"uniform Vm={self._uniform.speed_mps:.3f} m/s, alpha={math.degrees(self._uniform.direction_rad):.0f} deg")
        if structure != self._last_structure:                 # info when trend / period appear or go
            self._last_structure = structure
            self.get_logger().info(text)
        else:
            self.get_logger().debug(text)

    def _grid_spec(self) -> GridSpec | None:
        res, cap = self._node.settings.grid_resolution_m, self._node.settings.grid_max_cells
        if self._boundary is not None:
            spec_ = GridSpec.covering(*self._boundary.bounds, res, max_cells=cap)
        else:
            s = self._store.samples
            if len(s) == 0:
                return None
            m = self._node.settings.samples_margin_m
            lo = np.floor((s.xy.min(axis=0) - m) / res) * res
            hi = np.ceil((s.xy.max(axis=0) + m) / res) * res
            spec_ = GridSpec.covering(lo[0], lo[1], hi[0], hi[1], res, max_cells=cap)
        if spec_.resolution_m > res and spec_.resolution_m != self._coarse_logged:
            self._coarse_logged = spec_.resolution_m
            self.get_logger().info(f"/predictor/flow_field: {spec_.width} x {spec_.height} cells of "
                                   f"{spec_.resolution_m:.3g} m (coarsened from {res} m: grid_max_cells {cap})")
        return spec_

    def _publish(self) -> None:
        now = now_sec(self)
        ps = self._pred.settings
        spec_ = self._grid_spec()
        if self._field.state == ESTIMATED and spec_ is not None:
            grid = self._field.grid(spec_, now)
        else:
            grid = GridField.no_estimate(now, spec_ or GridSpec(0.0, 0.0, self._node.settings.grid_resolution_m, 0, 0))
        self._pub_field.publish(grid_to_msg(grid))

        flow = self._uniform if ps.mode == "uniform" else self._field
        if flow.state == NO_ESTIMATE:
            flow = NoFlowEstimate(ps.no_flow_speed_std_mps)
        preds, stamp = [], now
        if self._tracks is not None:
            t_tracks, tracks = self._tracks
            if now - t_tracks <= self._node.settings.max_track_age_s:
                stamp = t_tracks
                preds = predict(confirmed(tracks), flow, ps, t_tracks, max(now, t_tracks) + ps.horizon_s)
            else:
                self.get_logger().warning(f"drift_predictor: tracks are {now - t_tracks:.1f} s old, not predicted",
                                          throttle_duration_sec=5.0)
        self._pub_pred.publish(predictions_to_msg(
            preds, stamp_s=stamp, mode=ps.mode_id, flow_state=flow.state, horizon_s=ps.horizon_s, step_s=ps.step_s))


def main(args=None) -> None:
    run_node(DriftPredictorNode, args, exit_when_done=True)


if __name__ == "__main__":
    main()
