"""Mission evaluation from a run's bag: the numbers of a run and the data behind its plots.

    python3 bringup/bootstrap.py run python -m asv_bringup.evaluation OUT [--no-artifacts]

:func:`mission_metrics` ``(out_dir) -> dict`` is what the orchestrator calls after every run (the
dict is merged into OUT/summary.json); it evaluates OUT/bag with :func:`evaluate` and writes the
run's artifacts: OUT/recording.rrd (:func:`asv_bringup.viz.bag_to_rerun`, the same conversion as
``bringup/replay.py BAG --to-rerun OUT.rrd``) and the PNGs of :mod:`asv_bringup.plots`.

Keys (times are sim seconds unless the name says wall; ``None`` when the bag lacks the data):

- from the last ``/sim/mission_status`` (simulator truth): ``collected``, ``total``, ``lost``,
  ``collisions``, ``reef_collisions``, ``obstacle_collisions``, ``final_target_reached``,
  ``mission_state``, ``mission_time_s``, ``path_length_m`` (ground track length),
  ``min_clearance_reef_m``, ``min_clearance_obstacle_m`` (hull to reef / moving obstacle, checked
  by the simulator every physics step), ``min_clearance_m`` (the smaller of the two);
- ``cross_track_error_m_mean`` / ``_max``: distance of the true boat position (``/sim/odom``) to
  the latest ``/planner/path`` received before it, over the mission (first path to mission end);
- ``plan_count`` (``/planner/plan`` messages = plans made), ``replans`` (``plan_count - 1``),
  ``replan_reasons`` ({reason: count}), ``planning_time_s_median`` / ``_p95`` / ``_max`` (the plans' own
  ``planning_time_s``, wall time);
- ``dwa_cycles``, ``dwa_cycle_time_ms_median`` / ``_p99`` (``/dwa/evaluation`` cycle_time_s, wall);
- prediction error at collection time: for each ``/asv/collected`` event at t_c, the floater
  collected (the truth floater of ``/sim/floaters`` whose COLLECTED time is t_c), the track the
  tracker marked COLLECTED for it (``/tracker/tracks``; else the track predicted nearest to the
  truth), the latest ``/predictor/predictions`` stamped at or before t_c - ``lead_s`` (10 s) that
  holds that track, its position at t_c (:class:`drift_predictor.query.PredictionQuery`) and the
  distance to the floater's true position at t_c: ``prediction_error_m_median`` / ``_max``,
  ``prediction_error_count``, ``prediction_lead_s``, and ``collections`` (one dict per event:
  ``t_s``, ``floater_id``, ``track_id``, ``match`` ("tracker" or "nearest"), ``predicted_at_s``,
  ``error_m``; ``error_m`` is None when no prediction was old enough);
- ``realtime_factor_from_bag``: sim seconds per wall second over the mission, from the
  ``/rosout`` records (their stamps are wall time, the bag's log time is sim time) -- a check of
  the orchestrator's own ``realtime_factor_achieved``;
- ``speed_mps_mean`` / ``_max`` (true ground speed while the mission runs), ``bag_messages``.

The pure part (:class:`RunData` arrays, the metric functions) needs numpy/shapely only; decoding
uses rclpy's CDR deserializer.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from asv_bringup import bag as bagmod
from asv_common import geometry
from asv_common.status import MISSION_STATE_NAMES, MissionState, TrackStatus

LEAD_S = 10.0
STATE_NAMES = MISSION_STATE_NAMES
STATE_COMPLETED, STATE_TIMEOUT = MissionState.COMPLETED, MissionState.TIMEOUT
TRACK_COLLECTED = TrackStatus.COLLECTED
DEFAULT_HULL_RADIUS_M = 0.25

EVAL_TOPICS = ("/sim/odom", "/asv/odom", "/sim/mission_status", "/sim/floaters", "/sim/obstacles",
               "/asv/collected", "/planner/path", "/planner/plan", "/dwa/evaluation",
               "/predictor/predictions", "/tracker/tracks", "/uav/water_map", "/rosout")


# ---------------------------------------------------------------------------------------------
# decoding
# ---------------------------------------------------------------------------------------------

def iter_decoded(bag_path: Path, topics: Iterable[str] | None = None, *,
                 keep: Callable[[bagmod.BagMessage], bool] | None = None) -> Iterator[tuple[str, float, object]]:
    """(topic, log time [sim s], message) of a bag in log-time order, decoded with rclpy.

    Topics are named as the stack's code names them (``/asv/odom``), whatever namespace the
    recorded stack ran in (bag.stack_namespace: ``/asv2/asv/odom`` is yielded as ``/asv/odom``).
    ``keep`` (called with the raw message) skips messages before they are decoded. Messages whose
    type cannot be imported or whose bytes do not decode are skipped."""
    from rclpy.serialization import deserialize_message
    classes: dict[str, object] = {}
    ns = bagmod.stack_namespace(Path(bag_path))
    wire = None if topics is None else [bagmod.wire_topic(t, ns) for t in topics]
    for m in bagmod.iter_messages(Path(bag_path), topics=wire):
        if ns != "/":
            m = dataclasses.replace(m, topic=bagmod.stack_topic(m.topic, ns))
        if keep is not None and not keep(m):
            continue
        cls = classes.get(m.type)
        if cls is None and m.type not in classes:
            try:
                cls = bagmod.import_message_type(m.type)
            except bagmod.BagError:
                cls = None
            classes[m.type] = cls
        if cls is None:
            continue
        try:
            msg = deserialize_message(m.data, cls)
        except Exception:  # noqa: BLE001 - a corrupt message is skipped, not fatal
            continue
        yield m.topic, m.log_time_ns * 1e-9, msg


def stamp_s(stamp) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def yaw_of(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


# ---------------------------------------------------------------------------------------------
# the run's data as arrays
# ---------------------------------------------------------------------------------------------

@dataclass
class Plan:
    t_s: float                      # log time
    plan_id: int
    planner: str
    reason: str
    planning_time_s: float
    targets: list                   # [(track_id, status, (x, y), eta_s)]
    final_target: tuple[float, float]


@dataclass
class Prediction:
    stamp_s: float                  # header stamp (time of points[0])
    t_s: float                      # log time
    mode: int
    tracks: dict                    # track_id -> (t (N,), xy (N, 2), cov (N, 2, 2))


@dataclass
class RunData:
    """What evaluation and plots need from a bag, as arrays (map ENU, sim seconds)."""
    scenario: object = None                                   # asv_sim Scenario or None
    boat_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    boat_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    boat_yaw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    boat_speed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    est_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    est_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    status_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    statuses: list = field(default_factory=list)              # dicts, MissionStatus fields
    floater_tracks: dict = field(default_factory=dict)        # id -> (t (N,), xy (N, 2))
    final_floaters: dict = field(default_factory=dict)        # id -> (status, (x, y), event_t)
    obstacle_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    obstacles: dict = field(default_factory=dict)             # id -> (t (N,), xy (N, 2), radius)
    collected: list = field(default_factory=list)             # (t_s stamp, (x, y), count)
    paths: list = field(default_factory=list)                 # (t_s log, xy (N, 2))
    plans: list = field(default_factory=list)                 # Plan
    dwa_cycle_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    predictions: list = field(default_factory=list)           # Prediction
    track_collected: list = field(default_factory=list)       # (t_s log, track_id, (x, y)) first seen COLLECTED
    reefs: list = field(default_factory=list)                 # [(name, (N, 2) array)]
    boundary: np.ndarray | None = None
    rosout: list = field(default_factory=list)                # (sim log t, wall stamp t)
    message_count: int = 0

    @property
    def last_status(self) -> dict | None:
        return self.statuses[-1] if self.statuses else None

    @property
    def hull_radius_m(self) -> float:
        return float(getattr(self.scenario, "hull_radius_m", DEFAULT_HULL_RADIUS_M))

    def mission_window(self) -> tuple[float, float]:
        """(start, end) sim time of the mission: 0 to the first COMPLETED/TIMEOUT status (else the
        last truth sample)."""
        for t, st in zip(self.status_t, self.statuses):
            if st["state"] in (STATE_COMPLETED, STATE_TIMEOUT):
                return 0.0, float(t)
        ends = [a[-1] for a in (self.boat_t, self.status_t) if len(a)]
        return 0.0, float(max(ends)) if ends else 0.0


_STATUS_FIELDS = ("state", "total", "collected", "lost", "remaining", "elapsed_s", "distance_travelled_m",
                  "collisions", "reef_collisions", "obstacle_collisions", "min_clearance_reef_m",
                  "min_clearance_obstacle_m", "final_target_reached")


def load_scenario_of(bag_path: Path):
    """The scenario named in the bag's run parameters (scenario_path), or None."""
    try:
        params = bagmod.read_run_parameters(Path(bag_path))
    except bagmod.BagError:
        return None
    path = params.get("scenario_path")
    if not path or not Path(path).is_file():
        return None
    try:
        from asv_world.scenario import load_scenario
        return load_scenario(path)
    except (ValueError, OSError):
        return None


def load_run(bag_path: Path, *, scenario=None) -> RunData:
    """Decode the topics evaluation and plots use into a :class:`RunData`."""
    bag_path = Path(bag_path)
    d = RunData(scenario=scenario if scenario is not None else load_scenario_of(bag_path))
    boat, est, st_t, obst_t = [], [], [], []
    ftracks: dict[int, list] = {}
    otracks: dict[int, list] = {}
    cycles = []
    seen_collected: set[int] = set()
    for topic, t, msg in iter_decoded(bag_path, EVAL_TOPICS):
        d.message_count += 1
        if topic == "/sim/odom":
            p, tw = msg.pose.pose, msg.twist.twist.linear
            boat.append((stamp_s(msg.header.stamp), p.position.x, p.position.y, yaw_of(p.orientation),
                         math.hypot(tw.x, tw.y)))
        elif topic == "/asv/odom":
            est.append((stamp_s(msg.header.stamp), msg.pose.pose.position.x, msg.pose.pose.position.y))
        elif topic == "/sim/mission_status":
            st_t.append(stamp_s(msg.header.stamp))
            d.statuses.append({f: getattr(msg, f) for f in _STATUS_FIELDS})
        elif topic == "/sim/floaters":
            ts = stamp_s(msg.header.stamp)
            for tr in msg.tracks:
                if tr.status == 1:                        # active floaters only: the drift track
                    ftracks.setdefault(int(tr.id), []).append((ts, tr.position.x, tr.position.y))
                d.final_floaters[int(tr.id)] = (int(tr.status), (tr.position.x, tr.position.y),
                                                stamp_s(tr.last_update))
        elif topic == "/sim/obstacles":
            ts = stamp_s(msg.header.stamp)
            obst_t.append(ts)
            for o in msg.obstacles:
                otracks.setdefault(int(o.id), []).append((ts, o.position.x, o.position.y, o.radius_m))
        elif topic == "/asv/collected":
            d.collected.append((stamp_s(msg.header.stamp), (msg.position.x, msg.position.y), int(msg.count)))
        elif topic == "/planner/path":
            xy = np.array([(q.pose.position.x, q.pose.position.y) for q in msg.poses], float).reshape(-1, 2)
            d.paths.append((t, xy))
        elif topic == "/planner/plan":
            d.plans.append(Plan(
                t_s=t, plan_id=int(msg.plan_id), planner=msg.planner, reason=msg.replan_reason,
                planning_time_s=float(msg.planning_time_s),
                targets=[(int(c.track_id), int(c.status), (c.intercept.x, c.intercept.y), stamp_s(c.eta))
                         for c in msg.targets],
                final_target=(msg.final_target.x, msg.final_target.y)))
        elif topic == "/dwa/evaluation":
            cycles.append(float(msg.cycle_time_s))
        elif topic == "/predictor/predictions":
            tracks = {}
            for pr in msg.predictions:
                if not pr.points:
                    continue
                tracks[int(pr.track_id)] = (
                    np.array([stamp_s(q.stamp) for q in pr.points]),
                    np.array([(q.position.x, q.position.y) for q in pr.points]),
                    np.array([list(q.covariance) for q in pr.points]).reshape(-1, 2, 2))
            d.predictions.append(Prediction(stamp_s(msg.header.stamp), t, int(msg.mode), tracks))
        elif topic == "/tracker/tracks":
            for tr in msg.tracks:
                if tr.status == TRACK_COLLECTED and int(tr.id) not in seen_collected:
                    seen_collected.add(int(tr.id))
                    d.track_collected.append((t, int(tr.id), (tr.position.x, tr.position.y)))
        elif topic == "/uav/water_map":
            d.reefs = [(name or f"reef_{i}", np.array([(p.x, p.y) for p in poly.points]).reshape(-1, 2))
                       for i, (poly, name) in enumerate(zip(msg.obstacles, list(msg.obstacle_names)
                                                             + [""] * len(msg.obstacles)))]
            d.boundary = np.array([(p.x, p.y) for p in msg.boundary.points]).reshape(-1, 2)
        elif topic == "/rosout":
            d.rosout.append((t, stamp_s(msg.stamp)))
    if boat:
        a = np.array(boat)
        d.boat_t, d.boat_xy, d.boat_yaw, d.boat_speed = a[:, 0], a[:, 1:3], a[:, 3], a[:, 4]
    if est:
        a = np.array(est)
        d.est_t, d.est_xy = a[:, 0], a[:, 1:3]
    d.status_t = np.array(st_t)
    d.obstacle_t = np.array(obst_t)
    d.floater_tracks = {k: (np.array(v)[:, 0], np.array(v)[:, 1:3]) for k, v in ftracks.items()}
    d.obstacles = {k: (np.array(v)[:, 0], np.array(v)[:, 1:3], float(v[-1][3])) for k, v in otracks.items()}
    d.dwa_cycle_s = np.array(cycles)
    if not d.reefs and d.scenario is not None:
        d.reefs = [(r.name, np.array(r.polygon, float)) for r in d.scenario.reefs]
    return d


# ---------------------------------------------------------------------------------------------
# metric functions (pure)
# ---------------------------------------------------------------------------------------------

def point_polyline_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point (M, 2) to the polyline (N, 2) (one point: to that point; none: NaN)."""
    points = np.asarray(points, float).reshape(-1, 2)
    poly = np.asarray(poly, float).reshape(-1, 2)
    if len(poly) == 0:
        return np.full(len(points), np.nan)
    return geometry.point_polyline_distance(points, poly)


def cross_track_errors(t: np.ndarray, xy: np.ndarray, paths: list, t_end: float | None = None) -> np.ndarray:
    """Distance of each track sample to the latest path received at or before it (samples before
    the first path or after t_end are left out)."""
    t = np.asarray(t, float)
    xy = np.asarray(xy, float).reshape(-1, 2)
    if not paths or len(t) == 0:
        return np.zeros(0)
    path_t = np.array([p[0] for p in paths])
    idx = np.searchsorted(path_t, t, side="right") - 1          # latest path at or before t
    keep = idx >= 0
    if t_end is not None:
        keep &= t <= t_end
    out = []
    for k in np.unique(idx[keep]):
        sel = keep & (idx == k)
        if len(paths[k][1]):
            out.append(point_polyline_distance(xy[sel], paths[k][1]))
    return np.concatenate(out) if out else np.zeros(0)


def prediction_position(pred: tuple, t_s: float) -> np.ndarray:
    """Where one track's prediction (t, xy, cov) puts the floater at t_s (the planner's query)."""
    from drift_predictor.query import PredictionQuery, TrackPrediction
    t, xy, cov = pred
    q = PredictionQuery([TrackPrediction(0, t, xy, cov)])
    return q.position(0, float(t_s))[0]


def _match_collections(d: RunData) -> list[tuple[float, int | None]]:
    """(t_c, truth floater id) per /asv/collected event: the COLLECTED floater whose event time is
    closest to t_c (each floater used once)."""
    pool = sorted((ev_t, fid) for fid, (status, _xy, ev_t) in d.final_floaters.items()
                  if status == TRACK_COLLECTED and math.isfinite(ev_t))
    out = []
    for t_c, _xy, _n in sorted(d.collected, key=lambda c: c[0]):
        if not pool:
            out.append((t_c, None))
            continue
        k = int(np.argmin([abs(ev_t - t_c) for ev_t, _ in pool]))
        out.append((t_c, pool.pop(k)[1] if abs(pool[k][0] - t_c) < 1.0 else None))
    return out


def prediction_errors(d: RunData, lead_s: float = LEAD_S) -> list[dict]:
    """One dict per collection event (see the module docstring)."""
    used_tracks: set[int] = set()
    pred_stamps = np.array([p.stamp_s for p in d.predictions])
    out = []
    for t_c, fid in _match_collections(d):
        row = {"t_s": round(t_c, 3), "floater_id": fid, "track_id": None, "match": None,
               "predicted_at_s": None, "error_m": None}
        out.append(row)
        if fid is None:
            continue
        truth = np.array(d.final_floaters[fid][1], float)
        # the prediction messages old enough, newest first
        n_ok = int(np.searchsorted(pred_stamps, t_c - lead_s, side="right"))
        candidates = [d.predictions[i] for i in range(n_ok - 1, -1, -1)]
        tid, match = None, None
        marked = [(t, k, xy) for t, k, xy in d.track_collected if t >= t_c - 1e-6 and k not in used_tracks]
        if marked:
            t_first = min(t for t, _, _ in marked)
            same = [(k, xy) for t, k, xy in marked if t - t_first < 1e-6 and t_first - t_c < 5.0]
            if same:
                tid = min(same, key=lambda s: math.hypot(s[1][0] - truth[0], s[1][1] - truth[1]))[0]
                match = "tracker"
        if tid is None and candidates:
            tracks = candidates[0].tracks
            free = [k for k in tracks if k not in used_tracks]
            if free:
                tid = min(free, key=lambda k: float(np.linalg.norm(prediction_position(tracks[k], t_c) - truth)))
                match = "nearest"
        if tid is None:
            continue
        used_tracks.add(tid)
        row["track_id"], row["match"] = tid, match
        pred = next((p for p in candidates if tid in p.tracks), None)
        if pred is None:
            continue
        row["predicted_at_s"] = round(pred.stamp_s, 3)
        row["error_m"] = round(float(np.linalg.norm(prediction_position(pred.tracks[tid], t_c) - truth)), 4)
    return out


def realtime_factor(rosout: list, t0: float, t1: float, min_wall_s: float = 2.0) -> float | None:
    """Sim seconds per wall second between the first and last /rosout record logged in [t0, t1].

    Records logged while the clock stands (at the mission's end the simulator stops stepping, and
    the nodes' and recorder's closing lines come seconds later at the same sim time) do not stretch
    the span: of the records at the first sim time the last one counts, of those at the last sim
    time the first one."""
    pts = sorted((s, w) for s, w in rosout if t0 <= s <= t1)
    if len(pts) < 2:
        return None
    s0, s1 = pts[0][0], pts[-1][0]
    w0 = max(w for s, w in pts if s == s0)
    w1 = min(w for s, w in pts if s == s1)
    if w1 - w0 < min_wall_s:
        return None
    return (s1 - s0) / (w1 - w0)


def clearance_series(d: RunData) -> np.ndarray:
    """Hull clearance [m] of the true boat to the nearest reef or moving obstacle at each
    /sim/odom sample (inf when there is neither)."""
    n = len(d.boat_t)
    best = np.full(n, np.inf)
    if n == 0:
        return best
    hull = d.hull_radius_m
    if d.reefs:
        import shapely
        pts = shapely.points(d.boat_xy)
        for _name, poly in d.reefs:
            if len(poly) >= 3:
                shape = shapely.Polygon(poly)
                dist = shapely.distance(pts, shape)
                dist = np.where(shapely.contains(shape, pts), -1.0 * shapely.distance(pts, shape.exterior), dist)
                best = np.minimum(best, dist - hull)
    for t, xy, radius in d.obstacles.values():
        if len(t) == 0:
            continue
        k = np.clip(np.searchsorted(t, d.boat_t), 0, len(t) - 1)
        k0 = np.clip(k - 1, 0, len(t) - 1)
        k = np.where(np.abs(t[k0] - d.boat_t) < np.abs(t[k] - d.boat_t), k0, k)     # nearest sample
        best = np.minimum(best, np.hypot(*(xy[k] - d.boat_xy).T) - hull - radius)
    return best


def _r(x, digits: int):
    if x is None:
        return None
    x = float(x)
    return round(x, digits) if math.isfinite(x) else None


def metrics(d: RunData, *, lead_s: float = LEAD_S) -> dict:
    """Every metric of the module docstring from a :class:`RunData`."""
    out: dict = {"bag_messages": d.message_count}
    st = d.last_status
    for key, src, digits in (("collected", "collected", None), ("total", "total", None), ("lost", "lost", None),
                             ("collisions", "collisions", None), ("reef_collisions", "reef_collisions", None),
                             ("obstacle_collisions", "obstacle_collisions", None),
                             ("final_target_reached", "final_target_reached", None),
                             ("mission_time_s", "elapsed_s", 2), ("path_length_m", "distance_travelled_m", 3),
                             ("min_clearance_reef_m", "min_clearance_reef_m", 3),
                             ("min_clearance_obstacle_m", "min_clearance_obstacle_m", 3)):
        v = None if st is None else st[src]
        out[key] = _r(v, digits) if digits is not None and v is not None else v
    out["mission_state"] = None if st is None else STATE_NAMES.get(int(st["state"]), str(st["state"]))
    clear = [out[k] for k in ("min_clearance_reef_m", "min_clearance_obstacle_m") if out[k] is not None]
    out["min_clearance_m"] = min(clear) if clear else None

    t0, t1 = d.mission_window()
    cte = cross_track_errors(d.boat_t, d.boat_xy, d.paths, t_end=t1)
    out["cross_track_error_m_mean"] = _r(cte.mean(), 3) if len(cte) else None
    out["cross_track_error_m_max"] = _r(cte.max(), 3) if len(cte) else None

    out["plan_count"] = len(d.plans)
    out["replans"] = max(0, len(d.plans) - 1)
    out["replan_reasons"] = dict(Counter(p.reason or "(none)" for p in d.plans))
    pt = np.array([p.planning_time_s for p in d.plans])
    out["planning_time_s_median"] = _r(np.median(pt), 4) if len(pt) else None
    out["planning_time_s_p95"] = _r(np.percentile(pt, 95), 4) if len(pt) else None
    out["planning_time_s_max"] = _r(pt.max(), 4) if len(pt) else None

    cyc = d.dwa_cycle_s
    out["dwa_cycles"] = int(len(cyc))
    out["dwa_cycle_time_ms_median"] = _r(np.median(cyc) * 1e3, 2) if len(cyc) else None
    out["dwa_cycle_time_ms_p99"] = _r(np.percentile(cyc, 99) * 1e3, 2) if len(cyc) else None

    rows = prediction_errors(d, lead_s)
    errs = np.array([r["error_m"] for r in rows if r["error_m"] is not None])
    out["prediction_lead_s"] = lead_s
    out["prediction_error_count"] = int(len(errs))
    out["prediction_error_m_median"] = _r(np.median(errs), 3) if len(errs) else None
    out["prediction_error_m_max"] = _r(errs.max(), 3) if len(errs) else None
    out["collections"] = rows

    out["realtime_factor_from_bag"] = _r(realtime_factor(d.rosout, max(t0, 0.5), t1), 2)
    run = (d.boat_t >= t0) & (d.boat_t <= t1)
    out["speed_mps_mean"] = _r(d.boat_speed[run].mean(), 3) if run.any() else None
    out["speed_mps_max"] = _r(d.boat_speed[run].max(), 3) if run.any() else None
    return out


# ---------------------------------------------------------------------------------------------
# entry points
# ---------------------------------------------------------------------------------------------

def evaluate(bag_path: Path, *, lead_s: float = LEAD_S) -> tuple[dict, RunData]:
    """(metrics, RunData) of a bag directory (or .mcap)."""
    d = load_run(Path(bag_path))
    return metrics(d, lead_s=lead_s), d


def write_artifacts(out_dir: Path, d: RunData, m: dict) -> dict:
    """OUT/recording.rrd and the PNGs; {'recording_rrd': path, 'plots': [...], 'artifact_errors': [...]}."""
    out_dir = Path(out_dir)
    res: dict = {"recording_rrd": None, "plots": [], "artifact_errors": []}
    try:
        from asv_bringup import viz
        rrd = out_dir / "recording.rrd"
        viz.bag_to_rerun(out_dir / "bag", rrd, scenario=d.scenario)
        res["recording_rrd"] = str(rrd)
    except Exception as exc:  # noqa: BLE001 - an artifact failure must not lose the metrics
        res["artifact_errors"].append(f"recording.rrd: {type(exc).__name__}: {exc}")
    try:
        from asv_bringup import plots
        res["plots"] = [str(p) for p in plots.write_plots(out_dir, d, m)]
    except Exception as exc:  # noqa: BLE001
        res["artifact_errors"].append(f"plots: {type(exc).__name__}: {exc}")
    if not res["artifact_errors"]:
        del res["artifact_errors"]
    return res


def mission_metrics(out_dir: Path, *, artifacts: bool = True) -> dict:
    """The orchestrator's hook: metrics of OUT/bag (see the module docstring), plus the artifacts
    (OUT/recording.rrd, OUT/*.png) unless ``artifacts`` is false."""
    out_dir = Path(out_dir)
    m, d = evaluate(out_dir / "bag")
    if artifacts:
        m.update(write_artifacts(out_dir, d, m))
    return m


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="asv_bringup.evaluation", description=__doc__.split("\n\n")[0])
    p.add_argument("out", type=Path, help="run directory (holding bag/) or a bag directory")
    p.add_argument("--no-artifacts", action="store_true", help="only print the metrics")
    args = p.parse_args(argv)
    try:
        if (args.out / "bag").is_dir():
            m = mission_metrics(args.out, artifacts=not args.no_artifacts)
        else:
            m = evaluate(args.out)[0]
    except bagmod.BagError as exc:
        print(f"evaluation: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(m, indent=2, sort_keys=True, default=_json_value))
    return 0


def _json_value(obj):
    """numpy scalars as their Python values (the orchestrator merges this output into the
    summary); anything else as its text."""
    return obj.item() if isinstance(obj, np.generic) else str(obj)


if __name__ == "__main__":
    sys.exit(main())
