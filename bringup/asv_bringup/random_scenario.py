"""Random scenarios from a seed (pure numpy + shapely): ``--scenario random:SEED``.

:func:`generate_data` draws, from ``numpy.random.default_rng(seed)`` alone (the same seed gives the
same scenario on every machine), the mapping :func:`asv_world.scenario.parse_scenario` accepts:

- an area of ``side_range_m`` per side (origin (0, 0));
- ``reef_count`` reefs: star-shaped polygons around a random centre, inside the area, at least
  ``reef_gap_m`` apart (the boat fits between any two);
- the start and the final target in free water, at least ``free_clearance_m`` from every reef and
  the area edge, at least ``start_target_min_fraction`` of the area diagonal apart and connected
  (visibility graph);
- the flow: a sum of the existing term types (:data:`asv_world.flow.FLOW_TERM_TYPES`), each term
  drawn with its own probability and range, redrawn while its largest speed over the area and
  the first ``flow_check_s`` exceeds ``max_flow_speed_mps``;
- ``obstacle_count`` moving obstacles of the existing types: waypoint loops that stay clear of
  the reefs, the start and the final target, or straight runs that bounce off the area edges;
- ``floater_count`` floaters in free water, each CATCHABLE (:func:`floater_reach`): drifted by the
  true flow exactly as :class:`asv_sim.world.World` drifts them (the world itself steps them),
  there is a sampled time t, ``catch_margin_s`` before the floater strands or leaves the area,
  at which a boat leaving the start after ``catch_delay_s`` at ``catch_speed_fraction`` of its
  top speed along the shortest collision-free path (visibility graph of
  :mod:`global_planner.visibility`, boat clearance ``hull_radius_m + catch_safety_margin_m``)
  is within the capture radius. Floaters that are not are redrawn. With ``one_tour`` (default),
  ONE boat must also catch them all: a greedy tour by the same rule at the lower
  ``tour_speed_fraction`` (:func:`catch_schedule`, always the floater it can catch first, from the
  last catch) may miss none, else the missed ones are redrawn;
- the mission timeout from that tour's duration and the way on to the final target;
- for areas wider than the paper's 10 m, the UAV survey spacings and altitude scaled with the
  area (``scale_uav_survey``), so a survey takes about as long as on the paper's map.

A layout in which the floaters cannot all be placed is drawn again (same generator, so still
deterministic). :func:`scenario_yaml` gives the YAML text, :func:`write_scenario` writes it; a
run of ``random:SEED`` writes it to OUT/scenario.yaml so it can be re-run from the file.
"""
from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from shapely.geometry import LineString, Point, Polygon, box

from asv_common.spec import require, spec

from asv_world.scenario import Scenario, ScenarioError, parse_scenario
from asv_sim.world import LOST, World

RANDOM_PREFIX = "random:"
PAPER_SIDE_M = 10.0          # the paper's map (section 4.1): the UAV defaults are tuned for it
UAV_SURVEY_SCALED = ("altitude_m", "line_spacing_m", "sample_spacing_m", "coarse_spacing_m")


def _setting(default, description: str, lo: float, hi: float):
    """A settings field: a value or a (low, high) range, each number within [lo, hi]."""
    return field(default=default, metadata=spec(description, lo, hi))


@dataclass(frozen=True)
class RandomScenarioSettings:
    # map
    side_range_m: tuple[float, float] = _setting((10.0, 30.0), "area side length [m]", 4.0, 500.0)
    reef_count: tuple[int, int] = _setting((2, 6), "number of reefs", 0, 50)
    reef_radius_fraction: tuple[float, float] = _setting(
        (0.05, 0.1), "reef outer radius as a fraction of the mean area side", 0.01, 0.3)
    reef_vertices: tuple[int, int] = _setting((4, 8), "vertices per reef polygon", 3, 32)
    reef_gap_m: float = _setting(1.8, "smallest distance between two reefs [m]", 0.0, 50.0)
    reef_edge_gap_m: float = _setting(0.3, "smallest distance of a reef from the area edge [m]", 0.0, 50.0)
    free_clearance_m: float = _setting(1.0, "start and final target: smallest distance to a reef or the area edge [m]", 0.3, 50.0)
    start_target_min_fraction: float = _setting(0.4, "smallest start-target distance as a fraction of the diagonal", 0.0, 0.9)
    # floaters
    floater_count: tuple[int, int] = _setting((3, 10), "number of floaters", 0, 100)
    floater_clearance_m: float = _setting(0.6, "floater start: smallest distance to a reef or the area edge [m]", 0.0, 50.0)
    floater_spacing_m: float = _setting(0.8, "smallest distance between two floaters at the start [m]", 0.0, 50.0)
    floater_start_gap_m: float = _setting(1.5, "smallest distance of a floater from the boat start [m]", 0.0, 50.0)
    random_walk_std: float = _setting(0.003, "floater random walk [m / sqrt(s)]", 0.0, 1.0)
    # flow terms (each drawn with its probability)
    uniform_probability: float = _setting(0.85, "probability of a uniform term", 0.0, 1.0)
    uniform_speed_mps: tuple[float, float] = _setting((0.02, 0.12), "uniform term speed [m/s]", 0.0, 2.0)
    periodic_probability: float = _setting(0.35, "probability of a periodic term", 0.0, 1.0)
    periodic_amplitude_mps: tuple[float, float] = _setting((0.02, 0.05), "periodic amplitude [m/s]", 0.0, 2.0)
    periodic_period_s: tuple[float, float] = _setting((20.0, 90.0), "periodic period [s]", 1.0, 1e4)
    accelerating_probability: float = _setting(0.25, "probability of an accelerating term", 0.0, 1.0)
    acceleration_mps2: tuple[float, float] = _setting((0.0005, 0.002), "accelerating term acceleration [m/s^2]", 0.0, 1.0)
    accelerating_start_s: tuple[float, float] = _setting((0.0, 60.0), "accelerating term start [s]", 0.0, 1e4)
    accelerating_max_speed_mps: tuple[float, float] = _setting((0.04, 0.10), "accelerating term speed cap [m/s]", 0.001, 2.0)
    vortex_count_probabilities: tuple[float, ...] = field(
        default=(0.5, 0.3, 0.2), metadata=spec("probability of 0, 1, 2, ... vortices (sums to 1)", 0.0, 1.0))
    vortex_circulation_m2ps: tuple[float, float] = _setting((0.3, 1.0), "vortex |circulation| (either sign) [m^2/s]", 0.0, 20.0)
    vortex_core_radius_m: tuple[float, float] = _setting((0.5, 1.0), "vortex core radius [m]", 0.05, 20.0)
    max_flow_speed_mps: float = _setting(0.35, "largest flow speed anywhere in the area (else the flow is redrawn) [m/s]", 0.01, 5.0)
    flow_check_s: float = _setting(300.0, "time span over which max_flow_speed_mps is checked [s]", 0.0, 1e5)
    # moving obstacles
    obstacle_count: tuple[int, int] = _setting((0, 3), "number of moving obstacles", 0, 20)
    obstacle_radius_m: tuple[float, float] = _setting((0.2, 0.4), "moving obstacle radius [m]", 0.05, 5.0)
    obstacle_speed_mps: tuple[float, float] = _setting((0.1, 0.25), "moving obstacle speed [m/s]", 0.0, 2.0)
    obstacle_waypoint_probability: float = _setting(0.6, "probability of a waypoint loop (else a straight run)", 0.0, 1.0)
    obstacle_start_gap_m: float = _setting(3.0, "smallest distance of an obstacle start from the boat start [m]", 0.0, 100.0)
    obstacle_path_gap_m: float = _setting(0.5, "waypoint loop: extra gap to the start, the final target and the reefs [m]", 0.0, 50.0)
    # catchability (see floater_reach)
    catch_speed_fraction: float = _setting(0.75, "share of the boat's top speed assumed on the way to a floater", 0.05, 1.0)
    catch_delay_s: float = _setting(5.0, "sim time before the boat leaves the start (survey, first plan) [s]", 0.0, 600.0)
    catch_margin_s: float = _setting(5.0, "the boat must be there this long before the floater is lost [s]", 0.0, 600.0)
    catch_safety_margin_m: float = _setting(0.1, "clearance beyond the hull kept from reefs and the edge on the way [m]", 0.0, 10.0)
    catch_sample_s: float = _setting(1.0, "spacing of the sampled catch times [s]", 0.05, 60.0)
    check_dt_s: float = _setting(0.2, "world step of the drift check [s] (RK4)", 0.01, 1.0)
    one_tour: bool = field(default=True, metadata=spec(
        "also require one greedy tour to catch every floater (catch_schedule), not only each on its own"))
    tour_speed_fraction: float = _setting(
        0.5, "share of the top speed assumed over the whole tour (turns, pick-ups, avoidance; the paper-map "
             "missions average about 0.3-0.4 m/s)", 0.05, 1.0)
    schedule_horizon_s: float = _setting(400.0, "latest catch time of the tour [s]", 1.0, 1e5)
    # mission
    timeout_base_s: float = _setting(120.0, "mission timeout: fixed part [s]", 1.0, 1e5)
    timeout_tour_factor: float = _setting(2.0, "mission timeout: factor on the assumed tour's duration", 0.5, 100.0)
    timeout_min_s: float = _setting(300.0, "smallest mission timeout [s]", 1.0, 1e5)
    scale_uav_survey: bool = field(default=True, metadata=spec("scale the UAV survey with areas larger than 10 m"))
    # attempts
    max_layouts: int = _setting(50, "layouts drawn before giving up", 1, 10000)
    max_draws: int = _setting(300, "draws per reef, point, obstacle or flow before the layout is redrawn", 1, 100000)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v, lo, hi = getattr(self, f.name), f.metadata.get("lo"), f.metadata.get("hi")
            if isinstance(v, bool) or lo is None:
                continue
            values = v if isinstance(v, tuple) else (v,)
            require(len(values) > 0 and all(isinstance(x, (int, float)) and math.isfinite(x) and lo <= x <= hi
                                            for x in values), f.name, f"must be in [{lo}, {hi}], got {v!r}")
            if isinstance(v, tuple) and f.name != "vortex_count_probabilities":
                require(len(v) == 2 and v[0] <= v[1], f.name, f"must be (low, high) with low <= high, got {v!r}")
        p = self.vortex_count_probabilities
        require(abs(sum(p) - 1.0) < 1e-9, "vortex_count_probabilities", f"must sum to 1, got {p!r}")


@dataclass(frozen=True)
class FloaterReach:
    """Whether the boat could catch one floater (see :func:`floater_reach`)."""
    index: int
    lost_s: float          # sim time the floater strands or leaves the area (inf: not within the horizon)
    catch_s: float         # earliest sampled time the boat could be within the capture radius (inf: none)
    distance_m: float      # shortest collision-free distance from the start (a tour: the leg's start) (inf: none)
    catch_xy: tuple[float, float] | None   # the floater's position at catch_s

    @property
    def catchable(self) -> bool:
        return math.isfinite(self.catch_s)


# ------------------------------------------------------------------------------------------
# names


def random_seed(name: str) -> int | None:
    """``random:SEED`` -> SEED (>= 0); None for any other scenario name; ScenarioError if malformed."""
    if not name.startswith(RANDOM_PREFIX):
        return None
    text = name[len(RANDOM_PREFIX):]
    if not text.isdigit():
        raise ScenarioError(name, "<name>", "expected random:SEED with SEED a non-negative integer")
    return int(text)


def random_name(seed: int) -> str:
    return f"{RANDOM_PREFIX}{int(seed)}"


# ------------------------------------------------------------------------------------------
# catchability


def visibility_graph(scenario: Scenario, settings: RandomScenarioSettings):
    """Shortest collision-free distances for the boat (hull + catch_safety_margin_m), global_planner's."""
    from global_planner.collision import CollisionSettings, CollisionWorld
    from global_planner.visibility import VisibilityGraph
    cs = CollisionSettings(hull_radius_m=scenario.hull_radius_m, safety_margin_m=settings.catch_safety_margin_m)
    return VisibilityGraph(CollisionWorld.from_scenario(scenario, cs))


def catch_horizon_s(scenario: Scenario, settings: RandomScenarioSettings) -> float:
    """Latest catch time worth checking from the start: twice the diagonal at the assumed speed,
    plus delay and margin."""
    x0, y0, x1, y1 = scenario.area
    speed = settings.catch_speed_fraction * scenario.max_speed_mps
    return settings.catch_delay_s + 2.0 * math.hypot(x1 - x0, y1 - y0) / speed + settings.catch_margin_s


@dataclass(frozen=True, eq=False)
class Drift:
    """Sampled floater positions: drifted by the world itself."""
    times_s: np.ndarray      # (T,) sim times of the samples, every catch_sample_s from 0
    xy: np.ndarray           # (T, F, 2) positions (a lost floater stays where it was lost)
    lost_s: np.ndarray       # (F,) sim time each floater is lost (inf: not within the horizon)

    @staticmethod
    def take(columns: list[tuple["Drift", int]]) -> "Drift":
        """The given floaters (drift, index) of drifts sampled alike, as one Drift. A drift that
        ended early (every floater lost) is padded with its last row: lost floaters stay put."""
        longest = max((d for d, _ in columns), key=lambda d: len(d.times_s), default=None)
        if longest is None:
            return Drift(np.zeros(1), np.zeros((1, 0, 2)), np.zeros(0))
        n = len(longest.times_s)
        xy = [np.concatenate([d.xy[:, i], np.repeat(d.xy[-1:, i], n - len(d.times_s), axis=0)]) for d, i in columns]
        return Drift(longest.times_s, np.stack(xy, axis=1), np.array([d.lost_s[i] for d, i in columns]))


def drift_samples(scenario: Scenario, settings: RandomScenarioSettings, horizon_s: float) -> Drift:
    """The scenario's floaters drifted by :class:`World` at ``check_dt_s``: no random walk and
    nothing collected (capture radius 0), until horizon_s or until the first sample time at which
    every floater is lost."""
    ghost = dataclasses.replace(scenario, capture_radius_m=0.0, floater_random_walk_std=0.0)
    world = World(ghost, dt_s=settings.check_dt_s, timeout_s=horizon_s + settings.check_dt_s)
    every = max(1, round(settings.catch_sample_s / settings.check_dt_s))
    times, xy = [0.0], [world.floater_xy.copy()]
    while world.t_s < horizon_s - 1e-9 and (world.remaining > 0 or world.steps % every):   # up to a sample time
        world.step()
        if world.steps % every == 0:
            times.append(world.t_s)
            xy.append(world.floater_xy.copy())
    lost = np.where(world.floater_status == LOST, world.floater_event_t, np.inf)
    return Drift(np.asarray(times), np.asarray(xy).reshape(len(times), -1, 2), lost)


@dataclass(frozen=True)
class _Boat:
    """The assumed boat of the catch checks."""
    vis: object              # global_planner VisibilityGraph
    speed_mps: float         # catch_speed_fraction (or tour_speed_fraction) x max speed
    capture_m: float
    margin_s: float

    @classmethod
    def of(cls, scenario: Scenario, settings: RandomScenarioSettings) -> "_Boat":
        return cls(visibility_graph(scenario, settings), settings.catch_speed_fraction * scenario.max_speed_mps,
                   scenario.capture_radius_m, settings.catch_margin_s)

    def touring(self, scenario: Scenario, settings: RandomScenarioSettings) -> "_Boat":
        """The same boat at the tour's speed."""
        return dataclasses.replace(self, speed_mps=settings.tour_speed_fraction * scenario.max_speed_mps)


def _intercept(boat: _Boat, drift: Drift, i: int, from_xy, from_s: float, chunk: int = 16) -> FloaterReach:
    """Earliest sampled t >= from_s, at most lost - margin, at which the boat leaving from_xy at
    from_s is within the capture radius of floater i (shortest free path at the assumed speed)."""
    t, lost = drift.times_s, float(drift.lost_s[i])
    budget = boat.speed_mps * (t - from_s) + boat.capture_m
    origin = np.asarray(from_xy, dtype=float)
    straight = np.linalg.norm(drift.xy[:, i] - origin, axis=1)
    cand = np.flatnonzero((t >= from_s) & (t <= lost - boat.margin_s) & (straight <= budget))   # a lower bound
    for s in range(0, len(cand), chunk):
        idx = cand[s:s + chunk]
        d = boat.vis.distances(np.vstack([origin, drift.xy[idx, i]]))[0, 1:]
        ok = np.flatnonzero(d <= budget[idx])
        if ok.size:
            j = idx[ok[0]]
            return FloaterReach(i, lost, float(t[j]), float(d[ok[0]]), (float(drift.xy[j, i, 0]), float(drift.xy[j, i, 1])))
    return FloaterReach(i, lost, math.inf, math.inf, None)


def floater_reach(scenario: Scenario, settings: RandomScenarioSettings = RandomScenarioSettings()) -> list[FloaterReach]:
    """For every floater, on its own: when it is lost and the earliest sampled time t <= lost -
    catch_margin_s with (shortest free distance start -> floater(t) - capture radius) <=
    catch_speed_fraction x max speed x (t - catch_delay_s)."""
    drift = drift_samples(scenario, settings, catch_horizon_s(scenario, settings))
    return _reach(_Boat.of(scenario, settings), drift, scenario.start_xy, settings.catch_delay_s)


def _reach(boat: _Boat, drift: Drift, start_xy, delay_s: float) -> list[FloaterReach]:
    return [_intercept(boat, drift, i, start_xy, delay_s) for i in range(drift.xy.shape[1])]


@dataclass(frozen=True)
class CatchSchedule:
    """One greedy tour of the assumed boat (see :func:`catch_schedule`)."""
    legs: tuple[FloaterReach, ...]     # in tour order; distance_m = the leg's length
    missed: tuple[int, ...]            # floaters the tour could not catch in time
    end_s: float                       # time of the last catch (catch_delay_s if none)


def catch_schedule(scenario: Scenario, settings: RandomScenarioSettings = RandomScenarioSettings()) -> CatchSchedule:
    """A sufficient check that ONE boat can catch every floater: from the start at catch_delay_s,
    repeatedly go to the floater that can be caught earliest (the intercept rule of floater_reach
    at ``tour_speed_fraction`` of the top speed, from the last catch point and time), up to
    ``schedule_horizon_s``."""
    drift = drift_samples(scenario, settings, settings.schedule_horizon_s)
    boat = _Boat.of(scenario, settings).touring(scenario, settings)
    return _schedule(boat, drift, scenario.start_xy, settings.catch_delay_s)


def _schedule(boat: _Boat, drift: Drift, start_xy, delay_s: float) -> CatchSchedule:
    here, now, left, legs = tuple(start_xy), delay_s, set(range(drift.xy.shape[1])), []
    while left:
        best = min((_intercept(boat, drift, i, here, now) for i in sorted(left)), key=lambda r: (r.catch_s, r.index))
        if not best.catchable:
            break
        legs.append(best)
        left.discard(best.index)
        here, now = best.catch_xy, best.catch_s
    return CatchSchedule(tuple(legs), tuple(sorted(left)), now)


# ------------------------------------------------------------------------------------------
# drawing


def _r2(v) -> float:
    return round(float(v), 2)


def _uniform(rng: np.random.Generator, lo_hi) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


def _integer(rng: np.random.Generator, lo_hi) -> int:
    return int(rng.integers(lo_hi[0], lo_hi[1] + 1))


def _direction(rng: np.random.Generator, magnitude: float, digits: int = 4) -> list[float]:
    """[x, y] of the given magnitude in a uniformly random direction."""
    a = float(rng.uniform(0.0, 2.0 * math.pi))
    return [round(magnitude * math.cos(a), digits), round(magnitude * math.sin(a), digits)]


def _draw_area(rng, s: RandomScenarioSettings) -> tuple[float, float]:
    return round(_uniform(rng, s.side_range_m), 1), round(_uniform(rng, s.side_range_m), 1)


def _draw_reef(rng, s: RandomScenarioSettings, w: float, h: float) -> Polygon:
    radius = _uniform(rng, s.reef_radius_fraction) * 0.5 * (w + h)
    n = _integer(rng, s.reef_vertices)
    cx = rng.uniform(radius + s.reef_edge_gap_m, w - radius - s.reef_edge_gap_m)
    cy = rng.uniform(radius + s.reef_edge_gap_m, h - radius - s.reef_edge_gap_m)
    angles = 2.0 * math.pi * (np.arange(n) + 0.5 * rng.uniform(-1.0, 1.0, n)) / n   # one vertex per sector
    radii = radius * rng.uniform(0.6, 1.0, n)
    return Polygon([(_r2(cx + r * math.cos(a)), _r2(cy + r * math.sin(a))) for a, r in zip(angles, radii)])


def _draw_reefs(rng, s: RandomScenarioSettings, w: float, h: float) -> list[Polygon] | None:
    inner = box(s.reef_edge_gap_m, s.reef_edge_gap_m, w - s.reef_edge_gap_m, h - s.reef_edge_gap_m)
    reefs: list[Polygon] = []
    for _ in range(_integer(rng, s.reef_count)):
        for _ in range(s.max_draws):
            p = _draw_reef(rng, s, w, h)
            if p.is_valid and inner.contains(p) and all(p.distance(q) >= s.reef_gap_m for q in reefs):
                reefs.append(p)
                break
        else:
            return None
    return reefs


def _free_point(rng, s: RandomScenarioSettings, w: float, h: float, reefs: list[Polygon], clearance: float,
                ok=lambda q: True) -> tuple[float, float] | None:
    """A point at least ``clearance`` from the area edge and every reef, passing ``ok`` (None
    after ``max_draws`` draws)."""
    for _ in range(s.max_draws):
        q = (_r2(rng.uniform(clearance, w - clearance)), _r2(rng.uniform(clearance, h - clearance)))
        pt = Point(q)
        if all(r.distance(pt) >= clearance for r in reefs) and ok(q):
            return q
    return None


def _draw_flow_terms(rng, s: RandomScenarioSettings, w: float, h: float, reefs) -> list[dict]:
    terms = []
    if rng.uniform() < s.uniform_probability:
        terms.append({"type": "uniform", "velocity_mps": _direction(rng, _uniform(rng, s.uniform_speed_mps))})
    if rng.uniform() < s.periodic_probability:
        terms.append({"type": "periodic", "amplitude_mps": _direction(rng, _uniform(rng, s.periodic_amplitude_mps)),
                      "period_s": round(_uniform(rng, s.periodic_period_s), 1),
                      "phase_rad": _r2(rng.uniform(0.0, 2.0 * math.pi))})
    if rng.uniform() < s.accelerating_probability:
        acc = _uniform(rng, s.acceleration_mps2)
        a = rng.uniform(0.0, 2.0 * math.pi)
        terms.append({"type": "accelerating",
                      "acceleration_mps2": [round(acc * math.cos(a), 5), round(acc * math.sin(a), 5)],
                      "start_s": round(_uniform(rng, s.accelerating_start_s), 1),
                      "max_speed_mps": _r2(_uniform(rng, s.accelerating_max_speed_mps))})
    n_vortex = int(rng.choice(len(s.vortex_count_probabilities), p=s.vortex_count_probabilities))
    for _ in range(n_vortex):
        centre = _free_point(rng, s, w, h, reefs, 0.5)
        if centre is None:
            continue
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        terms.append({"type": "vortex", "center": list(centre),
                      "circulation_m2ps": _r2(sign * _uniform(rng, s.vortex_circulation_m2ps)),
                      "core_radius_m": _r2(_uniform(rng, s.vortex_core_radius_m))})
    return terms


def _max_flow_speed(terms: list[dict], w: float, h: float, t_end_s: float) -> float:
    """Largest speed of the flow on a grid over the area at times 0 .. t_end_s (via the scenario
    parser, so the terms are the simulator's own)."""
    probe = parse_scenario({"description": "flow probe", "area": {"x_min": 0.0, "y_min": 0.0, "x_max": w, "y_max": h},
                            "boat": {"start": {"x": 0.5 * w, "y": 0.5 * h}}, "mission": {"final_target": [0.5 * w, 0.5 * h]},
                            "floaters": {"positions": []}, "flow": terms})
    gx, gy = np.meshgrid(np.linspace(0.0, w, 31), np.linspace(0.0, h, 31))
    xy = np.stack([gx.ravel(), gy.ravel()], axis=1)
    for c in (t["center"] for t in terms if t["type"] == "vortex"):   # the ring of largest speed
        ring = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
        for r in np.linspace(0.3, 2.5, 12):
            xy = np.vstack([xy, np.stack([c[0] + r * np.cos(ring), c[1] + r * np.sin(ring)], axis=1)])
    return max(float(np.max(np.linalg.norm(probe.flow.velocity(xy, t), axis=1)))
               for t in np.linspace(0.0, t_end_s, 61))


def _draw_flow(rng, s: RandomScenarioSettings, w: float, h: float, reefs) -> list[dict] | None:
    for _ in range(s.max_draws):
        terms = _draw_flow_terms(rng, s, w, h, reefs)
        if _max_flow_speed(terms, w, h, s.flow_check_s) <= s.max_flow_speed_mps:
            return terms
    return None


def _draw_obstacle(rng, s: RandomScenarioSettings, w: float, h: float, reefs, start, target) -> dict | None:
    radius = _r2(_uniform(rng, s.obstacle_radius_m))
    speed = _r2(_uniform(rng, s.obstacle_speed_mps))
    if rng.uniform() < s.obstacle_waypoint_probability:
        gap = radius + s.obstacle_path_gap_m
        for _ in range(s.max_draws):
            wps = [_free_point(rng, s, w, h, reefs, gap) for _ in range(_integer(rng, (2, 3)))]
            if any(q is None for q in wps):
                return None
            loop = LineString(wps + [wps[0]])
            if (Point(wps[0]).distance(Point(start)) >= s.obstacle_start_gap_m
                    and loop.distance(Point(start)) >= gap + 0.5 and loop.distance(Point(target)) >= gap + 0.5
                    and all(loop.distance(r) >= gap for r in reefs)):
                return {"radius_m": radius, "waypoints": [list(q) for q in wps], "speed_mps": speed}
        return None
    q = _free_point(rng, s, w, h, reefs, radius + 0.1,
                    ok=lambda q: math.dist(q, start) >= s.obstacle_start_gap_m)
    if q is None:
        return None
    v = _direction(rng, speed)
    return {"radius_m": radius, "start": list(q), "velocity_mps": v}


def _uav_overrides(s: RandomScenarioSettings, w: float, h: float) -> dict:
    """The UAV's survey altitude and spacings (its defaults, tuned for the paper's 10 m map) times
    the larger side / 10 m: about as many sample points, so a survey takes about as long."""
    from uav_flow_sensor.survey import SurveySettings

    scale = max(w, h) / PAPER_SIDE_M
    if not s.scale_uav_survey or scale <= 1.0:
        return {}
    defaults = SurveySettings()
    return {"survey": {k: _r2(getattr(defaults, k) * scale) for k in UAV_SURVEY_SCALED}}


@dataclass(frozen=True)
class _Layout:
    data: dict                       # the scenario mapping, floaters still empty
    reefs: tuple[Polygon, ...]
    scenario: Scenario               # data, parsed (validated)


def _draw_layout(rng, s: RandomScenarioSettings, seed: int) -> _Layout | None:
    """Everything but the floaters; None when some part could not be drawn."""
    w, h = _draw_area(rng, s)
    reefs = _draw_reefs(rng, s, w, h)
    if reefs is None:
        return None
    start = _free_point(rng, s, w, h, reefs, s.free_clearance_m)
    min_sep = s.start_target_min_fraction * math.hypot(w, h)
    target = None if start is None else _free_point(rng, s, w, h, reefs, s.free_clearance_m,
                                                    ok=lambda q: math.dist(q, start) >= min_sep)
    if target is None:
        return None
    flow = _draw_flow(rng, s, w, h, reefs)
    if flow is None:
        return None
    obstacles = []
    for _ in range(_integer(rng, s.obstacle_count)):
        o = _draw_obstacle(rng, s, w, h, reefs, start, target)
        if o is None:
            return None
        obstacles.append(o)
    towards = math.degrees(math.atan2(target[1] - start[1], target[0] - start[0]))
    yaw = round((towards + float(rng.uniform(-90.0, 90.0)) + 180.0) % 360.0 - 180.0, 1)
    data = {
        "name": random_name(seed),
        "description": f"Random scenario (seed {seed})",
        "area": {"x_min": 0.0, "y_min": 0.0, "x_max": w, "y_max": h},
        "reefs": [{"name": f"reef_{k}", "polygon": [list(c) for c in p.exterior.coords[:-1]]}
                  for k, p in enumerate(reefs)],
        "boat": {"start": {"x": start[0], "y": start[1], "yaw_deg": yaw},
                 "max_speed_mps": 0.8, "max_accel_mps2": 0.8, "hull_radius_m": 0.25, "capture_radius_m": 0.35},
        "mission": {"final_target": list(target), "arrive_radius_m": 0.4, "timeout_s": s.timeout_min_s},
        "floaters": {"positions": [], "random_walk_std": s.random_walk_std},
        "obstacles": obstacles,
        "flow": flow,
    }
    uav = _uav_overrides(s, w, h)
    if uav:
        data["uav"] = uav
    return _Layout(data, tuple(reefs), parse_scenario(data, file=random_name(seed), name=random_name(seed)))


@dataclass
class _Pool:
    """The floaters chosen so far: positions and their drift columns (each simulated once)."""
    xy: list[tuple[float, float]]
    columns: list[tuple[Drift, int]]

    def drop(self, indices) -> None:
        keep = [k for k in range(len(self.xy)) if k not in set(indices)]
        self.xy, self.columns = [self.xy[k] for k in keep], [self.columns[k] for k in keep]


def _fill(rng, s: RandomScenarioSettings, layout: _Layout, boat: _Boat, pool: _Pool, n: int,
          budget: list[int]) -> bool:
    """Add floaters to the pool until n, each catchable on its own (drawn in batches, drifted
    together over schedule_horizon_s); False when the draw budget (budget[0]) runs out first."""
    scen = layout.scenario
    while len(pool.xy) < n:
        batch = []
        for _ in range(2 * (n - len(pool.xy)) + 2):
            q = _free_point(rng, s, scen.area[2], scen.area[3], list(layout.reefs), s.floater_clearance_m,
                            ok=lambda q: math.dist(q, scen.start_xy) >= s.floater_start_gap_m)
            if q is None:
                return False
            batch.append(q)
        budget[0] -= len(batch)
        drift = drift_samples(dataclasses.replace(scen, floaters=tuple(batch)), s, s.schedule_horizon_s)
        for k, r in enumerate(_reach(boat, drift, scen.start_xy, s.catch_delay_s)):
            if r.catchable and len(pool.xy) < n and all(math.dist(batch[k], c) >= s.floater_spacing_m for c in pool.xy):
                pool.xy.append(batch[k])
                pool.columns.append((drift, k))
        if len(pool.xy) < n and budget[0] <= 0:
            return False
    return True


def _draw_floaters(rng, s: RandomScenarioSettings, layout: _Layout, boat: _Boat) -> tuple[list, CatchSchedule] | None:
    """``floater_count`` floaters, each catchable; with ``one_tour`` the floaters a greedy tour
    misses are replaced until it catches them all. Returns (floaters, the tour); None when the
    draws run out."""
    n = _integer(rng, s.floater_count)
    pool, budget = _Pool([], []), [s.max_draws]
    while _fill(rng, s, layout, boat, pool, n, budget):
        sched = _schedule(boat.touring(layout.scenario, s), Drift.take(pool.columns), layout.scenario.start_xy,
                          s.catch_delay_s)
        if not s.one_tour or not sched.missed:
            return pool.xy, sched
        pool.drop(sched.missed)
        if budget[0] <= 0:
            return None
    return None


def _way_m(boat: _Boat, a, b) -> float:
    """Shortest collision-free distance a -> b (inf: not connected)."""
    return float(boat.vis.distances(np.asarray([a, b], dtype=float))[0, 1])


def _timeout_s(s: RandomScenarioSettings, scenario: Scenario, boat: _Boat, sched: CatchSchedule) -> float:
    """timeout_base_s + timeout_tour_factor x (the greedy tour's last catch + the way on to the
    final target at the assumed speed), in whole 10 s, at least timeout_min_s."""
    here = sched.legs[-1].catch_xy if sched.legs else scenario.start_xy
    way = _way_m(boat, here, scenario.final_target)
    speed = s.tour_speed_fraction * scenario.max_speed_mps
    tour_s = sched.end_s + (way if math.isfinite(way) else math.dist(here, scenario.final_target)) / speed
    return float(max(s.timeout_min_s, 10.0 * math.ceil((s.timeout_base_s + s.timeout_tour_factor * tour_s) / 10.0)))


def _finish(layout: _Layout, s: RandomScenarioSettings, seed: int, boat: _Boat, floaters: list,
            sched: CatchSchedule) -> dict:
    """The layout's mapping with the floaters, the mission timeout and the description."""
    data = copy.deepcopy(layout.data)
    data["floaters"]["positions"] = [list(q) for q in floaters]
    data["mission"]["timeout_s"] = _timeout_s(s, layout.scenario, boat, sched)
    a, n_obs = data["area"], len(data["obstacles"])
    data["description"] = (f"Random scenario (seed {seed}): {a['x_max']:g} m x {a['y_max']:g} m, "
                           f"{len(data['reefs'])} reefs, {len(floaters)} floaters, "
                           f"{n_obs} moving obstacle{'' if n_obs == 1 else 's'}, flow: "
                           + (" + ".join(t["type"] for t in data["flow"]) or "none"))
    return data


def generate_data(seed: int, settings: RandomScenarioSettings = RandomScenarioSettings()) -> dict:
    """The scenario mapping of ``random:SEED`` (what parse_scenario / the YAML file hold)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    for _ in range(settings.max_layouts):
        layout = _draw_layout(rng, settings, int(seed))
        if layout is None:
            continue
        boat = _Boat.of(layout.scenario, settings)
        if not math.isfinite(_way_m(boat, layout.scenario.start_xy, layout.scenario.final_target)):
            continue                                     # the target is not connected to the start
        drawn = _draw_floaters(rng, settings, layout, boat)
        if drawn is not None:
            return _finish(layout, settings, int(seed), boat, *drawn)
    raise RuntimeError(f"{random_name(seed)}: no valid scenario in {settings.max_layouts} layouts")


def generate(seed: int, settings: RandomScenarioSettings = RandomScenarioSettings()) -> Scenario:
    """The validated Scenario of ``random:SEED``."""
    return parse_scenario(generate_data(seed, settings), file=random_name(seed), name=random_name(seed))


def scenario_yaml(seed: int, settings: RandomScenarioSettings = RandomScenarioSettings()) -> str:
    """The YAML text of ``random:SEED`` (load_scenario reads it back to the same Scenario)."""
    head = (f"# Generated by asv_bringup.random_scenario from seed {seed} (--scenario {random_name(seed)}).\n"
            f"# Re-run this exact scenario with --scenario <this file>.\n")
    return head + yaml.dump(_flow_style(generate_data(seed, settings)), Dumper=_Dumper, sort_keys=False, width=4096)


class _Inline(list):
    """A list written on one line (as the shipped scenario files write points and polygons)."""


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(_Inline, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True))


def _flow_style(v, depth: int = 0):
    """Mappings below the top level and every list of numbers or points: one line each."""
    if isinstance(v, dict):
        out = {k: _flow_style(x, depth + 1) for k, x in v.items()}
        if depth >= 2 or (depth == 1 and all(not isinstance(x, (dict, list)) for x in v.values())):
            return _InlineMap(out)
        return out
    if isinstance(v, list):
        if all(isinstance(x, (int, float, list)) for x in v):
            return _Inline(v)
        return [_flow_style(x, depth + 1) for x in v]
    return v


class _InlineMap(dict):
    """A mapping written on one line."""


_Dumper.add_representer(_InlineMap, lambda d, v: d.represent_mapping("tag:yaml.org,2002:map", v, flow_style=True))


def write_scenario(seed: int, path: str | Path, settings: RandomScenarioSettings = RandomScenarioSettings()) -> Path:
    """Write ``random:SEED`` to path; ScenarioError if the file exists with another content."""
    p = Path(path)
    text = scenario_yaml(seed, settings)
    if p.exists() and p.read_text() != text:
        raise ScenarioError(str(p), "<file>", f"already holds another scenario: not overwritten with {random_name(seed)}")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p
