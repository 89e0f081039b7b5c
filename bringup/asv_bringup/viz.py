"""Rerun logging of the stack's messages: ONE mapping from topic/message to rerun entities, used
offline (:func:`bag_to_rerun`: a bag -> an .rrd file, what ``bringup/replay.py BAG --to-rerun
OUT.rrd`` and every run's OUT/recording.rrd use) and live (:mod:`asv_bringup.rerun_node`).

Every message is logged at its receive time on the ``sim_time`` timeline (``duration`` seconds:
the bag's log time offline, the node's sim clock live). The high-rate topics
(:data:`HIGH_RATE_TOPICS`) are thinned to :data:`OFFLINE_MAX_RATE_HZ` per sim second offline and
to the node's ``max_rate_hz`` live. A default blueprint (:func:`blueprint`) lays out the map and
the time series. Entities (map frame ENU, metres; the root ``map`` carries a y-mirror Transform3D
so that rerun's y-down 2D view shows north up):

==================================  ==========================================================
entity                              from
==================================  ==========================================================
map/scenario/{reefs,area,start,      the scenario file (static; when known)
targets}
map/reefs, map/boundary             /uav/water_map (LineStrips2D, closed polygons)
map/flow/estimated, map/flow/truth  /predictor/flow_field, /sim/flow_truth (Arrows2D)
map/floaters/truth                  /sim/floaters (Points2D; blue active, green collected,
                                    grey lost)
map/floaters/tracks                 /tracker/tracks (Points2D with labels)
map/floaters/predicted/paths,       /predictor/predictions (LineStrips2D; 95 % covariance
map/floaters/predicted/ellipses95   ellipses as closed strips at every ``ellipse_every``-th point)
map/planner/path                    /planner/path (LineStrips2D)
map/planner/targets,                /planner/plan (intercepts, labels with track id / status)
map/planner/final_target
map/dwa/rollouts, map/dwa/best      /dwa/markers (LINE_STRIP markers of the sampled rollouts)
map/dwa/segment_target              /dwa/evaluation
map/boat/truth, .../truth_track,    /sim/odom (position, heading arrow; track every trail_period_s)
map/boat/heading
map/boat/estimate, .../estimate_    /asv/odom
track
map/obstacles/truth, .../lidar      /sim/obstacles, /asv/obstacles (Points2D with radii)
map/uav                             /uav/pose
map/collected                       /asv/collected (every collection point so far)
plots/speed_mps, plots/heading_deg  /sim/odom (ground speed; yaw ENU, from east, CCW)
plots/nearest_obstacle_m            /sim/odom + reefs + /sim/obstacles (hull clearance)
plots/collected                     /sim/mission_status
plots/cross_track_m                 /sim/odom vs the latest /planner/path
plots/dwa_cycle_ms                  /dwa/evaluation: cycle time [ms]
plots/dwa_valid_fraction            /dwa/evaluation: share of the samples that are valid
plots/dwa_best_v_mps, .../_w_radps  /dwa/evaluation: the best sample's commanded v and w
plots/planning_time_s               /planner/plan
events                              TextLog: collections, plans (with their reason), mission state
==================================  ==========================================================
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable

import numpy as np
import rerun as rr

TIMELINE = "sim_time"
APPLICATION_ID = "asv_uav_cleaning"
CHI2_95_2DOF = 5.991464547107979          # P(chi2(2) <= x) = 0.95

# topic -> message type (what the live node subscribes to, what the offline conversion reads)
TOPIC_TYPES: dict[str, str] = {
    "/uav/water_map": "asv_uav_msgs/msg/WaterMap",
    "/predictor/flow_field": "asv_uav_msgs/msg/FlowField",
    "/sim/flow_truth": "asv_uav_msgs/msg/FlowField",
    "/sim/floaters": "asv_uav_msgs/msg/FloaterTrackArray",
    "/tracker/tracks": "asv_uav_msgs/msg/FloaterTrackArray",
    "/predictor/predictions": "asv_uav_msgs/msg/DriftPredictionArray",
    "/planner/plan": "asv_uav_msgs/msg/CleaningPlan",
    "/planner/path": "nav_msgs/msg/Path",
    "/dwa/evaluation": "asv_uav_msgs/msg/DwaEvaluation",
    "/dwa/markers": "visualization_msgs/msg/MarkerArray",
    "/sim/odom": "nav_msgs/msg/Odometry",
    "/asv/odom": "nav_msgs/msg/Odometry",
    "/sim/obstacles": "asv_uav_msgs/msg/DynamicObstacleArray",
    "/asv/obstacles": "asv_uav_msgs/msg/DynamicObstacleArray",
    "/uav/pose": "geometry_msgs/msg/PoseStamped",
    "/asv/collected": "asv_uav_msgs/msg/FloaterCollected",
    "/sim/mission_status": "asv_uav_msgs/msg/MissionStatus",
}

# topics published at the truth / control rate: thinned in the offline conversion
# (not /sim/mission_status: its state changes and final collected count must all reach the viewer)
HIGH_RATE_TOPICS = ("/sim/odom", "/asv/odom", "/sim/floaters", "/sim/obstacles", "/asv/obstacles", "/uav/pose",
                    "/dwa/markers", "/dwa/evaluation", "/tracker/tracks")
OFFLINE_MAX_RATE_HZ = 5.0

# the named QoS (asv_common.qos) of each topic's publisher (docs/ARCHITECTURE.md); the live node
# subscribes with it, except that SENSOR-published topics are read best effort
TOPIC_QOS: dict[str, str] = {
    "/uav/water_map": "LATCHED", "/planner/plan": "LATCHED", "/planner/path": "LATCHED",
    "/dwa/evaluation": "SENSOR", "/dwa/markers": "SENSOR", "/asv/obstacles": "SENSOR", "/uav/pose": "SENSOR",
}

BLUE, GREEN, GREY, RED, ORANGE, YELLOW = (40, 110, 255), (30, 200, 60), (150, 150, 150), (230, 40, 40), \
    (255, 140, 0), (240, 200, 0)
FLOATER_COLORS = {0: (120, 170, 255), 1: BLUE, 2: GREY, 3: GREEN}       # FloaterTrack.status
TARGET_COLORS = {0: ORANGE, 1: GREY}                                     # CleaningTarget.status
STATE_NAMES = {0: "STARTING", 1: "RUNNING", 2: "COMPLETED", 3: "TIMEOUT"}


def _t(stamp) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def closed(poly: np.ndarray) -> np.ndarray:
    """A polygon's vertices with the first repeated at the end (a closed line strip)."""
    poly = np.asarray(poly, float).reshape(-1, 2)
    return np.vstack([poly, poly[:1]]) if len(poly) else poly


def ellipse_points(center, cov, *, chi2: float = CHI2_95_2DOF, n: int = 24) -> np.ndarray:
    """Closed strip (n + 1, 2) of the chi2-level ellipse of a 2x2 covariance around center."""
    cov = np.asarray(cov, float).reshape(2, 2)
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    radii = np.sqrt(np.maximum(w, 0.0) * chi2)
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    circle = np.stack([np.cos(a) * radii[0], np.sin(a) * radii[1]], axis=1)
    return np.asarray(center, float).reshape(1, 2) + circle @ v.T


def flow_arrows(msg, max_arrows: int = 900) -> tuple[np.ndarray, np.ndarray]:
    """(origins, vectors) of a FlowField's cells (every k-th cell when there are too many)."""
    w, h = int(msg.width), int(msg.height)
    u, v = np.asarray(msg.u_mean, float), np.asarray(msg.v_mean, float)
    if msg.state == 0 or w * h == 0 or len(u) != w * h or len(v) != w * h:
        return np.zeros((0, 2)), np.zeros((0, 2))
    res = float(msg.resolution_m)
    i, j = np.meshgrid(np.arange(w), np.arange(h))           # row-major: j * w + i
    xy = np.stack([msg.origin_x + (i.ravel() + 0.5) * res, msg.origin_y + (j.ravel() + 0.5) * res], axis=1)
    vec = np.stack([u, v], axis=1)
    step = max(1, int(math.ceil(math.sqrt(w * h / max_arrows))))
    keep = ((i.ravel() % step) == 0) & ((j.ravel() % step) == 0) & np.all(np.isfinite(vec), axis=1)
    return xy[keep], vec[keep]


class RerunLogger:
    """Logs messages into a rerun RecordingStream (see the module docstring for the entities).

    ``log(topic, msg, t_s)`` returns False for topics it does not know. ``arrow_scale_s`` turns a
    flow velocity [m/s] into an arrow length [m]; ``trail_period_s`` is how often the boat tracks
    are re-logged; ``trail_spacing_m`` the spacing of their points."""

    def __init__(self, rec: rr.RecordingStream, *, scenario=None, arrow_scale_s: float = 4.0,
                 trail_period_s: float = 1.0, trail_spacing_m: float = 0.05, ellipse_every: int = 5,
                 hull_radius_m: float | None = None) -> None:
        self.rec = rec
        self.arrow_scale_s = float(arrow_scale_s)
        self.trail_period_s = float(trail_period_s)
        self.trail_spacing_m = float(trail_spacing_m)
        self.ellipse_every = max(1, int(ellipse_every))
        self.hull_radius_m = float(hull_radius_m if hull_radius_m is not None
                                   else getattr(scenario, "hull_radius_m", 0.25))
        self.counts: dict[str, int] = {}
        self._reef_shapes: list = []
        self._obstacles: list[tuple[float, float, float]] = []      # latest /sim/obstacles (x, y, r)
        self._path: np.ndarray | None = None
        self._trails: dict[str, list] = {"truth": [], "estimate": []}
        self._trail_logged: dict[str, float] = {"truth": -math.inf, "estimate": -math.inf}
        self._collected: list[tuple[float, float]] = []
        self._last_state: int | None = None
        self._handlers = {
            "/uav/water_map": self._water_map,
            "/predictor/flow_field": lambda m: self._flow(m, "map/flow/estimated", (255, 120, 0)),
            "/sim/flow_truth": lambda m: self._flow(m, "map/flow/truth", (0, 160, 220)),
            "/sim/floaters": self._floaters_truth,
            "/tracker/tracks": self._tracks,
            "/predictor/predictions": self._predictions,
            "/planner/plan": self._plan,
            "/planner/path": self._planner_path,
            "/dwa/evaluation": self._dwa_evaluation,
            "/dwa/markers": self._dwa_markers,
            "/sim/odom": lambda m: self._odom(m, "truth"),
            "/asv/odom": lambda m: self._odom(m, "estimate"),
            "/sim/obstacles": lambda m: self._obstacles_msg(m, "map/obstacles/truth", YELLOW),
            "/asv/obstacles": lambda m: self._obstacles_msg(m, "map/obstacles/lidar", (255, 90, 200)),
            "/uav/pose": self._uav_pose,
            "/asv/collected": self._collected_msg,
            "/sim/mission_status": self._status,
        }
        assert set(self._handlers) == set(TOPIC_TYPES), "TOPIC_TYPES and the handlers must agree"
        self._log_static(scenario)

    # -- the public interface -------------------------------------------------------------------
    def log(self, topic: str, msg, t_s: float) -> bool:
        handler = self._handlers.get(topic)
        if handler is None:
            return False
        self.t_s = float(t_s)
        self.rec.set_time(TIMELINE, duration=self.t_s)
        handler(msg)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        return True

    # -- static ---------------------------------------------------------------------------------
    def _log_static(self, scenario) -> None:
        rec = self.rec
        rec.log("map", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)   # north up in 2D views
        for name, color in (("speed_mps", BLUE), ("heading_deg", ORANGE), ("nearest_obstacle_m", RED),
                            ("collected", GREEN), ("cross_track_m", (160, 60, 200)),
                            ("dwa_cycle_ms", GREY), ("planning_time_s", (0, 150, 150)),
                            ("dwa_valid_fraction", (120, 120, 0)), ("dwa_best_v_mps", BLUE),
                            ("dwa_best_w_radps", ORANGE)):
            rec.log(f"plots/{name}", rr.SeriesLines(colors=[color], names=[name]), static=True)
        if scenario is None:
            return
        x0, y0, x1, y1 = scenario.area
        rec.log("map/scenario/area", rr.LineStrips2D([closed([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])],
                                                     colors=[(90, 90, 90)], radii=[0.02]), static=True)
        if scenario.reefs:
            rec.log("map/scenario/reefs", rr.LineStrips2D([closed(r.polygon) for r in scenario.reefs],
                                                          colors=[(60, 60, 60)], radii=[0.04],
                                                          labels=[r.name for r in scenario.reefs]), static=True)
        rec.log("map/scenario/start", rr.Points2D([scenario.start_xy], colors=[RED], radii=[0.15],
                                                  labels=["start"]), static=True)
        tg = [s.final_target for s in scenario.segments]
        rec.log("map/scenario/targets", rr.Points2D(tg, colors=[GREEN], radii=[0.15],
                                                    labels=[f"target {i + 1}" for i in range(len(tg))]), static=True)
        self._set_reefs([np.asarray(r.polygon, float) for r in scenario.reefs])

    def _set_reefs(self, polys: list[np.ndarray]) -> None:
        import shapely
        self._reef_shapes = [shapely.Polygon(p) for p in polys if len(p) >= 3]

    # -- handlers ---------------------------------------------------------------------------------
    def _water_map(self, m) -> None:
        polys = [np.array([(p.x, p.y) for p in poly.points]).reshape(-1, 2) for poly in m.obstacles]
        boundary = np.array([(p.x, p.y) for p in m.boundary.points]).reshape(-1, 2)
        if len(boundary):
            self.rec.log("map/boundary", rr.LineStrips2D([closed(boundary)], colors=[(90, 90, 90)], radii=[0.02]))
        names = list(m.obstacle_names) if len(m.obstacle_names) == len(polys) else None
        self.rec.log("map/reefs", rr.LineStrips2D([closed(p) for p in polys], colors=[(110, 70, 30)],
                                                  radii=[0.05], labels=names))
        self._set_reefs(polys)

    def _flow(self, m, entity: str, color) -> None:
        origins, vectors = flow_arrows(m)
        self.rec.log(entity, rr.Arrows2D(origins=origins, vectors=vectors * self.arrow_scale_s,
                                         colors=[color], radii=[0.015]))

    def _floaters_truth(self, m) -> None:
        xy = [(t.position.x, t.position.y) for t in m.tracks]
        self.rec.log("map/floaters/truth", rr.Points2D(
            xy, colors=[FLOATER_COLORS.get(int(t.status), GREY) for t in m.tracks], radii=[0.08],
            labels=[f"f{t.id}" for t in m.tracks]))

    def _tracks(self, m) -> None:
        names = {0: "tentative", 1: "", 2: "lost", 3: "collected"}
        self.rec.log("map/floaters/tracks", rr.Points2D(
            [(t.position.x, t.position.y) for t in m.tracks], radii=[0.12],
            colors=[(*FLOATER_COLORS.get(int(t.status), GREY), 120) for t in m.tracks],
            labels=[f"T{t.id} {names.get(int(t.status), '')}".strip() for t in m.tracks]))

    def _predictions(self, m) -> None:
        paths, ellipses = [], []
        for pr in m.predictions:
            pts = np.array([(q.position.x, q.position.y) for q in pr.points]).reshape(-1, 2)
            if len(pts) >= 2:
                paths.append(pts)
            for k, q in enumerate(pr.points):
                if k % self.ellipse_every == 0 or k == len(pr.points) - 1:
                    cov = np.asarray(q.covariance, float)
                    if np.all(np.isfinite(cov)):
                        ellipses.append(ellipse_points((q.position.x, q.position.y), cov))
        self.rec.log("map/floaters/predicted/paths", rr.LineStrips2D(paths, colors=[(90, 140, 255)], radii=[0.02]))
        self.rec.log("map/floaters/predicted/ellipses95", rr.LineStrips2D(ellipses, colors=[(90, 140, 255, 110)],
                                                                          radii=[0.01]))

    def _plan(self, m) -> None:
        planned = [c for c in m.targets]
        self.rec.log("map/planner/targets", rr.Points2D(
            [(c.intercept.x, c.intercept.y) for c in planned], radii=[0.1],
            colors=[TARGET_COLORS.get(int(c.status), GREY) for c in planned],
            labels=[f"T{c.track_id}" + (" skipped" if c.status == 1 else f" #{k + 1}") for k, c in enumerate(planned)]))
        self.rec.log("map/planner/final_target", rr.Points2D([(m.final_target.x, m.final_target.y)],
                                                             colors=[GREEN], radii=[0.18], labels=["final"]))
        self.rec.log("plots/planning_time_s", rr.Scalars(float(m.planning_time_s)))
        self.rec.log("events", rr.TextLog(
            f"plan {m.plan_id} ({m.planner}): {sum(1 for c in planned if c.status == 0)} targets, "
            f"{m.planning_time_s * 1e3:.0f} ms, reason: {m.replan_reason or '-'}", level="INFO"))

    def _planner_path(self, m) -> None:
        self._path = np.array([(p.pose.position.x, p.pose.position.y) for p in m.poses]).reshape(-1, 2)
        self.rec.log("map/planner/path", rr.LineStrips2D([self._path], colors=[ORANGE], radii=[0.03]))

    def _dwa_evaluation(self, m) -> None:
        self.rec.log("map/dwa/segment_target", rr.Points2D([(m.segment_target.x, m.segment_target.y)],
                                                           colors=[(255, 128, 0)], radii=[0.12],
                                                           labels=[f"segment {m.segment_index}"]))
        self.rec.log("plots/dwa_cycle_ms", rr.Scalars(float(m.cycle_time_s) * 1e3))
        if m.samples:
            self.rec.log("plots/dwa_valid_fraction", rr.Scalars(sum(1 for x in m.samples if x.valid) / len(m.samples)))
        if 0 <= m.best_index < len(m.samples):
            best = m.samples[m.best_index]
            self.rec.log("plots/dwa_best_v_mps", rr.Scalars(float(best.v_mps)))
            self.rec.log("plots/dwa_best_w_radps", rr.Scalars(float(best.w_radps)))

    def _dwa_markers(self, m) -> None:
        strips: dict[str, list] = {"rollouts": [], "best": []}
        colors: dict[str, list] = {"rollouts": [], "best": []}
        for mk in m.markers:
            if mk.ns in strips and mk.type == 4 and mk.action == 0 and len(mk.points) >= 2:  # LINE_STRIP, ADD
                strips[mk.ns].append([(p.x, p.y) for p in mk.points])
                c = mk.color
                colors[mk.ns].append((int(c.r * 255), int(c.g * 255), int(c.b * 255), int(c.a * 255)))
        for ns, width in (("rollouts", 0.01), ("best", 0.03)):
            if strips[ns] or any(mk.ns == ns for mk in m.markers):
                self.rec.log(f"map/dwa/{ns}", rr.LineStrips2D(strips[ns], colors=colors[ns] or None, radii=[width]))

    def _odom(self, m, which: str) -> None:
        p = m.pose.pose
        x, y, yaw = p.position.x, p.position.y, _yaw(p.orientation)
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            return
        base = f"map/boat/{which}"
        color = RED if which == "truth" else (255, 160, 160)
        radius = self.hull_radius_m if which == "truth" else 0.08
        self.rec.log(base, rr.Points2D([(x, y)], colors=[color], radii=[radius]))
        if which == "truth":
            heading = (0.6 * math.cos(yaw), 0.6 * math.sin(yaw))
            self.rec.log("map/boat/heading", rr.Arrows2D(origins=[(x, y)], vectors=[heading], colors=[RED],
                                                         radii=[0.03]))
            tw = m.twist.twist.linear
            self.rec.log("plots/speed_mps", rr.Scalars(math.hypot(tw.x, tw.y)))
            self.rec.log("plots/heading_deg", rr.Scalars(math.degrees(yaw)))
            clearance = self.clearance(x, y)
            if math.isfinite(clearance):
                self.rec.log("plots/nearest_obstacle_m", rr.Scalars(clearance))
            if self._path is not None and len(self._path):
                from asv_bringup.evaluation import point_polyline_distance
                self.rec.log("plots/cross_track_m", rr.Scalars(float(point_polyline_distance([(x, y)], self._path)[0])))
        trail = self._trails[which]
        if not trail or math.hypot(x - trail[-1][0], y - trail[-1][1]) >= self.trail_spacing_m:
            trail.append((x, y))
        if self.t_s - self._trail_logged[which] >= self.trail_period_s and len(trail) >= 2:
            self._trail_logged[which] = self.t_s
            self.rec.log(f"{base}_track", rr.LineStrips2D([trail], colors=[color], radii=[0.02]))

    def clearance(self, x: float, y: float) -> float:
        """Hull clearance [m] to the nearest reef or the latest moving obstacles (inf if none)."""
        best = math.inf
        if self._reef_shapes:
            import shapely
            pt = shapely.Point(x, y)
            for shape in self._reef_shapes:
                d = shape.exterior.distance(pt) * (-1.0 if shape.contains(pt) else 1.0)
                best = min(best, d - self.hull_radius_m)
        for ox, oy, r in self._obstacles:
            best = min(best, math.hypot(ox - x, oy - y) - self.hull_radius_m - r)
        return best

    def _obstacles_msg(self, m, entity: str, color) -> None:
        obs = [(o.position.x, o.position.y, o.radius_m) for o in m.obstacles]
        if entity.endswith("truth"):
            self._obstacles = obs
        self.rec.log(entity, rr.Points2D([(x, y) for x, y, _ in obs], radii=[r for _, _, r in obs] or None,
                                         colors=[color], labels=[f"obstacle {o.id}" for o in m.obstacles]))

    def _uav_pose(self, m) -> None:
        p = m.pose.position
        self.rec.log("map/uav", rr.Points2D([(p.x, p.y)], colors=[(160, 0, 200)], radii=[0.1], labels=["UAV"]))

    def _collected_msg(self, m) -> None:
        self._collected.append((m.position.x, m.position.y))
        self.rec.log("map/collected", rr.Points2D(self._collected, colors=[GREEN], radii=[0.1]))
        self.rec.log("events", rr.TextLog(f"collected #{m.count} at ({m.position.x:.2f}, {m.position.y:.2f})",
                                          level="INFO"))

    def _status(self, m) -> None:
        self.rec.log("plots/collected", rr.Scalars(float(m.collected)))
        if m.state != self._last_state:
            self._last_state = int(m.state)
            self.rec.log("events", rr.TextLog(
                f"mission {STATE_NAMES.get(int(m.state), m.state)}: {m.collected}/{m.total} collected, "
                f"{m.collisions} collisions", level="WARN" if m.state == 3 else "INFO"))


class RateLimit:
    """Keeps at most one message per ``1 / max_rate_hz`` of log time on each high-rate topic."""

    def __init__(self, max_rate_hz: float | None, topics: Iterable[str] = HIGH_RATE_TOPICS) -> None:
        self.period_ns = None if not max_rate_hz else int(1e9 / max_rate_hz)
        self.topics = set(topics)
        self._last: dict[str, int] = {}

    def allow(self, topic: str, t_ns: int) -> bool:
        if self.period_ns is None or topic not in self.topics:
            return True
        last = self._last.get(topic)
        if last is not None and 0 <= t_ns - last < self.period_ns:
            return False
        self._last[topic] = t_ns
        return True

    def __call__(self, m) -> bool:
        """For :func:`asv_bringup.evaluation.iter_decoded`'s ``keep`` (a raw bag message)."""
        return self.allow(m.topic, m.log_time_ns)


def blueprint():
    """The default layout: the map on the left; speed, heading, clearance / cross-track error,
    collected count and the event log on the right."""
    import rerun.blueprint as rrb
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial2DView(origin="/map", name="map (ENU)"),
        rrb.Vertical(
            rrb.TimeSeriesView(name="speed [m/s]", contents="/plots/speed_mps"),
            rrb.TimeSeriesView(name="heading [deg]", contents="/plots/heading_deg"),
            rrb.TimeSeriesView(name="clearance, cross-track [m]",
                               contents=["/plots/nearest_obstacle_m", "/plots/cross_track_m"]),
            rrb.TimeSeriesView(name="collected", contents="/plots/collected"),
            rrb.TextLogView(name="events", origin="/events")),
        column_shares=[2, 1]), collapse_panels=False)


def bag_to_rerun(bag_path: Path, rrd_path: Path, *, scenario=None, topics: Iterable[str] | None = None,
                 application_id: str = APPLICATION_ID, recording_name: str | None = None,
                 max_rate_hz: float | None = OFFLINE_MAX_RATE_HZ, **logger_kw) -> dict[str, int]:
    """Convert a bag (directory or .mcap) into an .rrd file; returns messages logged per topic.

    The high-rate topics (:data:`HIGH_RATE_TOPICS`) are thinned to ``max_rate_hz`` of sim time
    (None: every message). The scenario comes from the bag's run parameters when not given
    (static map layers)."""
    from asv_bringup.evaluation import iter_decoded, load_scenario_of
    bag_path, rrd_path = Path(bag_path), Path(rrd_path)
    if scenario is None:
        scenario = load_scenario_of(bag_path)
    wanted = [t for t in (topics if topics is not None else TOPIC_TYPES) if t in TOPIC_TYPES]
    rrd_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = rrd_path.with_name(rrd_path.name + ".tmp")
    from asv_bringup.bag import mcap_files
    mcap_files(bag_path)                        # BagError now when there is no bag, before any file
    rec = rr.RecordingStream(application_id, recording_id=None)
    rec.save(tmp, default_blueprint=blueprint())
    try:
        rec.send_recording_name(recording_name or (f"{scenario.name} ({bag_path})" if scenario else str(bag_path)))
        logger = RerunLogger(rec, scenario=scenario, **logger_kw)
        for topic, t_s, msg in iter_decoded(bag_path, wanted, keep=RateLimit(max_rate_hz)):
            logger.log(topic, msg, t_s)
        rec.flush()
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    rec.disconnect()
    tmp.replace(rrd_path)
    return dict(logger.counts)
