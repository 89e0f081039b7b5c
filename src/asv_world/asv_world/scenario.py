"""Scenario files: loading and validation (pure Python, numpy, shapely, PyYAML).

A scenario is a YAML file under ``bringup/scenarios/``. The schema (every length in metres in the
map frame, ENU, origin at ``home``; speeds in m/s; times in s)::

    description: one line shown by --list-scenarios           # required
    area: {x_min: 0, y_min: 0, x_max: 10, y_max: 10}          # required
    home: {latitude_deg: 29.7495, longitude_deg: 107.2625}     # optional (the paper's site)
    reefs:                                                     # optional
      - {name: reef_a, polygon: [[x, y], [x, y], [x, y], ...]}
    boat:                                                      # required
      start: {x: 1, y: 1, yaw_deg: 0}      # yaw ENU: from east, counter-clockwise
      max_speed_mps: 0.8                   # optional, default 0.8 (paper)
      max_accel_mps2: 0.8                  # optional, default 0.8 (paper)
      hull_radius_m: 0.25                  # optional
      capture_radius_m: 0.35               # optional: a floater this close to the boat centre is collected
    mission:                                                   # required
      final_target: [9, 2]
      arrive_radius_m: 0.4                 # optional
      timeout_s: 400                       # optional
      segments:                            # optional: segment-based cleaning (paper 4.4.2)
        - {final_target: [9, 2]}
        - {final_target: [9, 9], resurvey: true}
    floaters:                                                  # required (may be an empty list)
      positions: [[x, y], ...]
      random_walk_std: 0.003               # optional: position random walk [m / sqrt(s)]
    obstacles:                                                 # optional: moving obstacles
      - {radius_m: 0.3, start: [x, y], velocity_mps: [vx, vy]}              # straight, bounces off the area
      - {radius_m: 0.3, waypoints: [[x, y], ...], speed_mps: 0.2}          # loops over the waypoints
    flow:                                                      # optional: list of terms, summed
      - {type: uniform, velocity_mps: [0, 0.1]}
      - {type: periodic, amplitude_mps: [0, 0.05], period_s: 20, phase_rad: 0}
      - {type: accelerating, acceleration_mps2: [0, 0.002], start_s: 0, max_speed_mps: 1.0}
      - {type: vortex, center: [3.5, 4], circulation_m2ps: 0.5, core_radius_m: 0.6}
    uav: {...}                                                 # optional overrides of UAV parameters
    sim: {dt_s: 0.05}                                          # optional

Caps (a scenario beyond them would crash or swamp the nodes; each is refused naming the field,
and sizes are checked before any geometry is built, so a refusal takes seconds):

    file size                   <= 8 MiB (parsed with libyaml's C loader when available)
    |home.latitude_deg|         <= 85 (the autopilot's GPS encoding and the local tangent plane)
    area side (x and y)         <= 2000 m
    reefs                       <= 200, each <= 1000 vertices, <= 20000 vertices in all
    floaters.positions          <= 1000
    obstacles                   <= 50, each <= 100 waypoints
    mission.segments            <= 50
    flow terms                  <= 16

Grids over the area (the DWA distance field, /sim/flow_truth, /predictor/flow_field, the UAV's
/map) are sized by asv_common.grid.capped_grid: each node coarsens its cells to its memory cap
(and logs it) instead of allocating a grid the area would make too big.

Anything wrong (missing or unknown field, invalid polygon, start, target or floater inside a
reef or outside the area, NaN, unknown flow term, a cap exceeded) raises :class:`ScenarioError`
naming the file and the field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from shapely.geometry import Point, Polygon, box
from shapely.validation import explain_validity

from .flow import FLOW_TERM_TYPES, FlowModel

SCENARIO_DIR = Path(__file__).resolve().parents[3] / "bringup" / "scenarios"
# the caps of the schema (module docstring)
MAX_FILE_BYTES = 8 << 20
MAX_ABS_LATITUDE_DEG = 85.0
MAX_AREA_SIDE_M = 2000.0
MAX_REEFS = 200
MAX_REEF_VERTICES = 1000
MAX_TOTAL_REEF_VERTICES = 20_000
MAX_FLOATERS = 1000
MAX_OBSTACLES = 50
MAX_OBSTACLE_WAYPOINTS = 100
MAX_SEGMENTS = 50
MAX_FLOW_TERMS = 16
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
DEFAULT_SCENARIO = "uniform_0p10"
PAPER_HOME = (29.7495, 107.2625)


class ScenarioError(ValueError):
    def __init__(self, file: str, field_path: str, message: str) -> None:
        self.file, self.field_path, self.message = file, field_path, message
        super().__init__(f"{file}: {field_path}: {message}")


@dataclass(frozen=True)
class Reef:
    name: str
    polygon: tuple[tuple[float, float], ...]  # map ENU [m], not closed (first != last)

    @property
    def shape(self) -> Polygon:
        return Polygon(self.polygon)


@dataclass(frozen=True)
class MovingObstacle:
    id: int
    radius_m: float
    start: tuple[float, float]
    velocity_mps: tuple[float, float] | None = None          # straight-line mode
    waypoints: tuple[tuple[float, float], ...] = ()          # waypoint mode (loops)
    speed_mps: float = 0.0


@dataclass(frozen=True)
class Segment:
    final_target: tuple[float, float]
    resurvey: bool = False


@dataclass(frozen=True)
class Scenario:
    name: str
    path: str
    description: str
    area: tuple[float, float, float, float]          # x_min, y_min, x_max, y_max [m]
    home_lat_deg: float
    home_lon_deg: float
    reefs: tuple[Reef, ...]
    start_xy: tuple[float, float]
    start_yaw_rad: float                              # ENU, from east, CCW
    max_speed_mps: float
    max_accel_mps2: float
    hull_radius_m: float
    capture_radius_m: float
    segments: tuple[Segment, ...]                     # at least one; the last one's target ends the mission
    arrive_radius_m: float
    timeout_s: float
    floaters: tuple[tuple[float, float], ...]
    floater_random_walk_std: float                    # [m / sqrt(s)]
    obstacles: tuple[MovingObstacle, ...]
    flow: FlowModel
    uav: dict = field(default_factory=dict)
    dt_s: float = 0.05

    @property
    def final_target(self) -> tuple[float, float]:
        return self.segments[-1].final_target

    @property
    def area_shape(self) -> Polygon:
        return box(*self.area)


class _Reader:
    """Walks the YAML tree, naming every field it complains about."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, where: str, msg: str) -> None:
        raise ScenarioError(self.file, where, msg)

    def mapping(self, data: Any, where: str, required: set[str], optional: set[str]) -> dict:
        if not isinstance(data, dict):
            self.fail(where, f"expected a mapping, got {type(data).__name__}")
        for k in required:
            if k not in data:
                self.fail(f"{where}.{k}" if where else k, "missing required field")
        unknown = set(data) - required - optional
        if unknown:
            self.fail(f"{where}.{sorted(unknown)[0]}" if where else sorted(unknown)[0],
                      f"unknown field (allowed: {', '.join(sorted(required | optional))})")
        return data

    def number(self, v: Any, where: str, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(where, f"expected a number, got {v!r}")
        x = float(v)
        if not math.isfinite(x):
            self.fail(where, f"must be finite, got {v!r}")
        if lo is not None and (x < lo or (lo_open and x <= lo)):
            self.fail(where, f"must be {'>' if lo_open else '>='} {lo}, got {x}")
        if hi is not None and x > hi:
            self.fail(where, f"must be <= {hi}, got {x}")
        return x

    def vec2(self, v: Any, where: str) -> tuple[float, float]:
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            self.fail(where, f"expected [x, y], got {v!r}")
        return (self.number(v[0], f"{where}[0]"), self.number(v[1], f"{where}[1]"))

    def items(self, v: Any, where: str, cap: int, what: str = "entries") -> list:
        """A list of at most cap items (checked before anything is built from them)."""
        if not isinstance(v, list):
            self.fail(where, "expected a list")
        if len(v) > cap:
            self.fail(where, f"{len(v)} {what}: more than the cap of {cap}")
        return v

    def text(self, v: Any, where: str) -> str:
        if not isinstance(v, str) or not v.strip():
            self.fail(where, f"expected a non-empty string, got {v!r}")
        return v.strip()


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file. Raises ScenarioError (file + field) on any problem."""
    p = Path(path)
    file = str(p)
    if not p.is_file():
        raise ScenarioError(file, "<file>", "no such scenario file")
    size = p.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ScenarioError(file, "<file>", f"{size} bytes: larger than the cap of {MAX_FILE_BYTES} bytes")
    try:
        data = yaml.load(p.read_text(), Loader=_YAML_LOADER)
    except yaml.YAMLError as exc:
        raise ScenarioError(file, "<yaml>", f"not valid YAML: {exc}") from exc
    return parse_scenario(data, file=file, name=p.stem)


def parse_scenario(data: Any, *, file: str = "<memory>", name: str = "scenario") -> Scenario:
    r = _Reader(file)
    top = r.mapping(data, "", {"description", "area", "boat", "mission", "floaters"},
                    {"name", "home", "reefs", "obstacles", "flow", "uav", "sim"})
    description = r.text(top["description"], "description")
    name = r.text(top.get("name", name), "name")

    a = r.mapping(top["area"], "area", {"x_min", "y_min", "x_max", "y_max"}, set())
    area = tuple(r.number(a[k], f"area.{k}") for k in ("x_min", "y_min", "x_max", "y_max"))
    if area[2] <= area[0] or area[3] <= area[1]:
        r.fail("area", f"x_max/y_max must exceed x_min/y_min, got {area}")
    for axis, lo, hi in (("x", 0, 2), ("y", 1, 3)):
        if area[hi] - area[lo] > MAX_AREA_SIDE_M:
            r.fail(f"area.{axis}_max", f"the area is {area[hi] - area[lo]:g} m along {axis}: more than the cap "
                   f"of {MAX_AREA_SIDE_M:g} m a side")
    area_shape = box(*area)

    home = r.mapping(top.get("home", {}), "home", set(), {"latitude_deg", "longitude_deg"})
    lat = r.number(home.get("latitude_deg", PAPER_HOME[0]), "home.latitude_deg", -MAX_ABS_LATITUDE_DEG,
                   MAX_ABS_LATITUDE_DEG)
    lon = r.number(home.get("longitude_deg", PAPER_HOME[1]), "home.longitude_deg", -180.0, 180.0)

    reefs = []
    reef_list = r.items(top.get("reefs", []) or [], "reefs", MAX_REEFS, "reefs")
    total_vertices = 0
    for i, item in enumerate(reef_list):
        w = f"reefs[{i}]"
        rd = r.mapping(item, w, {"polygon"}, {"name"})
        pts = rd["polygon"]
        if not isinstance(pts, list) or len(pts) < 3:
            r.fail(f"{w}.polygon", "needs at least 3 points [[x, y], ...]")
        r.items(pts, f"{w}.polygon", MAX_REEF_VERTICES, "vertices")
        total_vertices += len(pts)
        if total_vertices > MAX_TOTAL_REEF_VERTICES:
            r.fail(f"{w}.polygon", f"{total_vertices} reef vertices so far: more than the cap of "
                   f"{MAX_TOTAL_REEF_VERTICES} in all")
        poly_pts = [r.vec2(q, f"{w}.polygon[{j}]") for j, q in enumerate(pts)]
        if poly_pts[0] == poly_pts[-1]:
            poly_pts = poly_pts[:-1]
        poly = Polygon(poly_pts)
        if not poly.is_valid or poly.area <= 0.0:
            r.fail(f"{w}.polygon", f"invalid polygon ({explain_validity(poly) if not poly.is_valid else 'zero area'})")
        reefs.append(Reef(name=str(rd.get("name", f"reef_{i}")), polygon=tuple(poly_pts)))
    reef_shapes = [rf.shape for rf in reefs]

    def check_free(xy: tuple[float, float], where: str, clearance: float = 0.0) -> None:
        pt = Point(xy)
        if not area_shape.contains(pt):
            r.fail(where, f"{xy} is outside the area {area}")
        for rf, shp in zip(reefs, reef_shapes):
            if shp.distance(pt) <= clearance:
                r.fail(where, f"{xy} is inside reef '{rf.name}'"
                       + (f" or within {clearance} m of it" if clearance > 0 else ""))

    b = r.mapping(top["boat"], "boat", {"start"},
                  {"max_speed_mps", "max_accel_mps2", "hull_radius_m", "capture_radius_m"})
    s = r.mapping(b["start"], "boat.start", {"x", "y"}, {"yaw_deg"})
    start = (r.number(s["x"], "boat.start.x"), r.number(s["y"], "boat.start.y"))
    yaw = math.radians(r.number(s.get("yaw_deg", 0.0), "boat.start.yaw_deg", -360.0, 360.0))
    max_speed = r.number(b.get("max_speed_mps", 0.8), "boat.max_speed_mps", 0.0, 10.0, lo_open=True)
    max_accel = r.number(b.get("max_accel_mps2", 0.8), "boat.max_accel_mps2", 0.0, 10.0, lo_open=True)
    hull = r.number(b.get("hull_radius_m", 0.25), "boat.hull_radius_m", 0.0, 10.0, lo_open=True)
    capture = r.number(b.get("capture_radius_m", 0.35), "boat.capture_radius_m", 0.0, 10.0, lo_open=True)
    check_free(start, "boat.start", clearance=hull)

    m = r.mapping(top["mission"], "mission", {"final_target"}, {"arrive_radius_m", "timeout_s", "segments"})
    final = r.vec2(m["final_target"], "mission.final_target")
    check_free(final, "mission.final_target")
    segments = []
    seg_list = m.get("segments")
    if seg_list is not None:
        if not isinstance(seg_list, list) or not seg_list:
            r.fail("mission.segments", "expected a non-empty list")
        r.items(seg_list, "mission.segments", MAX_SEGMENTS, "segments")
        for i, sg in enumerate(seg_list):
            w = f"mission.segments[{i}]"
            sd = r.mapping(sg, w, {"final_target"}, {"resurvey"})
            tgt = r.vec2(sd["final_target"], f"{w}.final_target")
            check_free(tgt, f"{w}.final_target")
            resurvey = sd.get("resurvey", False)
            if not isinstance(resurvey, bool):
                r.fail(f"{w}.resurvey", f"expected true/false, got {resurvey!r}")
            segments.append(Segment(tgt, resurvey))
        if segments[-1].final_target != final:
            r.fail("mission.segments", f"the last segment's final_target {segments[-1].final_target} "
                   f"must equal mission.final_target {final}")
    else:
        segments.append(Segment(final))
    arrive = r.number(m.get("arrive_radius_m", 0.4), "mission.arrive_radius_m", 0.0, 100.0, lo_open=True)
    timeout = r.number(m.get("timeout_s", 600.0), "mission.timeout_s", 0.0, 1e6, lo_open=True)

    f = r.mapping(top["floaters"], "floaters", {"positions"}, {"random_walk_std"})
    if not isinstance(f["positions"], list):
        r.fail("floaters.positions", "expected a list of [x, y]")
    r.items(f["positions"], "floaters.positions", MAX_FLOATERS, "floaters")
    floaters = tuple(r.vec2(q, f"floaters.positions[{i}]") for i, q in enumerate(f["positions"]))
    for i, q in enumerate(floaters):
        check_free(q, f"floaters.positions[{i}]")
    rw = r.number(f.get("random_walk_std", 0.003), "floaters.random_walk_std", 0.0, 1.0)

    obstacles = []
    obs_list = r.items(top.get("obstacles", []) or [], "obstacles", MAX_OBSTACLES, "obstacles")
    for i, od in enumerate(obs_list):
        w = f"obstacles[{i}]"
        od = r.mapping(od, w, {"radius_m"}, {"start", "velocity_mps", "waypoints", "speed_mps"})
        radius = r.number(od["radius_m"], f"{w}.radius_m", 0.0, 100.0, lo_open=True)
        if "waypoints" in od:
            if "velocity_mps" in od:
                r.fail(w, "give either velocity_mps (with start) or waypoints (with speed_mps), not both")
            wps = od["waypoints"]
            if not isinstance(wps, list) or len(wps) < 2:
                r.fail(f"{w}.waypoints", "needs at least 2 points")
            r.items(wps, f"{w}.waypoints", MAX_OBSTACLE_WAYPOINTS, "waypoints")
            wp = tuple(r.vec2(q, f"{w}.waypoints[{j}]") for j, q in enumerate(wps))
            for j, q in enumerate(wp):
                if not area_shape.contains(Point(q)):
                    r.fail(f"{w}.waypoints[{j}]", f"{q} is outside the area {area}")
            if "speed_mps" not in od:
                r.fail(f"{w}.speed_mps", "missing required field (waypoint mode)")
            speed = r.number(od["speed_mps"], f"{w}.speed_mps", 0.0, 10.0)
            start_o = r.vec2(od["start"], f"{w}.start") if "start" in od else wp[0]
            obstacles.append(MovingObstacle(i, radius, start_o, None, wp, speed))
        else:
            if "start" not in od or "velocity_mps" not in od:
                r.fail(w, "needs start and velocity_mps (straight mode) or waypoints and speed_mps")
            start_o = r.vec2(od["start"], f"{w}.start")
            if not area_shape.contains(Point(start_o)):
                r.fail(f"{w}.start", f"{start_o} is outside the area {area}")
            vel = r.vec2(od["velocity_mps"], f"{w}.velocity_mps")
            obstacles.append(MovingObstacle(i, radius, start_o, vel, (), math.hypot(*vel)))

    terms = []
    flow_list = top.get("flow", []) or []
    if not isinstance(flow_list, list):
        r.fail("flow", "expected a list of flow terms")
    r.items(flow_list, "flow", MAX_FLOW_TERMS, "flow terms")
    for i, fd in enumerate(flow_list):
        w = f"flow[{i}]"
        if not isinstance(fd, dict) or "type" not in fd:
            r.fail(f"{w}.type", "missing required field")
        kind = fd["type"]
        cls = FLOW_TERM_TYPES.get(kind)
        if cls is None:
            r.fail(f"{w}.type", f"unknown flow term {kind!r} (expected one of {', '.join(FLOW_TERM_TYPES)})")
        import dataclasses as _dc
        names = {fl.name for fl in _dc.fields(cls)}
        required = {fl.name for fl in _dc.fields(cls)
                    if fl.default is _dc.MISSING and fl.default_factory is _dc.MISSING}
        args = r.mapping({k: v for k, v in fd.items() if k != "type"}, w, required, names - required)
        conv = {}
        for k, v in args.items():
            conv[k] = r.vec2(v, f"{w}.{k}") if isinstance(v, list) else r.number(v, f"{w}.{k}")
        try:
            terms.append(cls(**conv))
        except (ValueError, TypeError) as exc:
            r.fail(w, str(exc))

    uav = top.get("uav", {}) or {}
    if not isinstance(uav, dict):
        r.fail("uav", "expected a mapping of UAV parameter overrides")
    sim = r.mapping(top.get("sim", {}) or {}, "sim", set(), {"dt_s"})
    dt = r.number(sim.get("dt_s", 0.05), "sim.dt_s", 0.0, 1.0, lo_open=True)

    return Scenario(name=name, path=file, description=description, area=area, home_lat_deg=lat,
                    home_lon_deg=lon, reefs=tuple(reefs), start_xy=start, start_yaw_rad=yaw,
                    max_speed_mps=max_speed, max_accel_mps2=max_accel, hull_radius_m=hull,
                    capture_radius_m=capture, segments=tuple(segments), arrive_radius_m=arrive,
                    timeout_s=timeout, floaters=floaters, floater_random_walk_std=rw,
                    obstacles=tuple(obstacles), flow=FlowModel(tuple(terms)), uav=dict(uav), dt_s=dt)


def resolve_scenario(name_or_path: str) -> Path:
    """A scenario name (file stem under bringup/scenarios/) or a path to a YAML file (random
    scenarios, ``random:SEED``, are generated into a file by asv_bringup.random_scenario)."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    return SCENARIO_DIR / f"{name_or_path}.yaml"


def list_scenarios() -> list[tuple[str, str]]:
    """(name, description) of every scenario file under bringup/scenarios/, sorted by name."""
    out = []
    for p in sorted(SCENARIO_DIR.glob("*.yaml")):
        try:
            desc = str((yaml.safe_load(p.read_text()) or {}).get("description", ""))
        except yaml.YAMLError:
            desc = "(unreadable YAML)"
        out.append((p.stem, desc))
    return out
