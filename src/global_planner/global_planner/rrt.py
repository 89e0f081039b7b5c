"""Traditional and improved RRT* (paper section 3), pure numpy + shapely.

``plan_rrt(world, start, goal, settings, cleaning=None, guide=None, lower_bound_m=None) -> RrtResult``

RRT*: sample (from the free space with ``sample_free``), nearest node, steer by ``step_size_m``,
choose the cheapest collision-free parent among the nodes within the rewire radius
r(n) = min(gamma (log n / n)^(1/2), rewire_radius_max_m), then rewire those neighbours through the
new node when that is cheaper (costs propagate to the subtree). A node within ``goal_tolerance_m``
of the goal with a free segment to it is a solution; after the first one the search goes on for
``refine_iterations`` (or until ``max_iterations``) and returns the cheapest; given a lower bound
on the length (``lower_bound_m``, the visibility graph's optimum in missions) the refinement is
skipped when the first solution's finished leg is within ``refine_stop_ratio`` of it (anytime). Budgets are
iterations, so a result depends on the inputs and the seed only; ``time_budget_s`` (off by
default) is the one exception. The loop is ``_Search.extend``: ``_Sampler.draw``, nearest,
``steer``, ``choose_parent``, add, ``rewire``, ``try_goal``; segment checks use the clearance
grid of ``CollisionWorld`` (each tree node keeps its clearance bound) before shapely.

The paper's improvements, each behind its own switch so they can be ablated one by one:

- ``use_band`` (section 3.2.2, eq. 2, Table 1): the start-goal segment is offset by +/- delta_s
  repeatedly until each offset no longer intersects the initial obstacles (those the segment
  crosses); samples are drawn inside that band. If no solution appears within
  ``band_patience_iterations`` the band widens by ``band_growth`` (our addition, it keeps the
  search complete when the band holds no path). Given a guide path (``plan_rrt(..., guide=)``;
  the mission planner passes the visibility graph's shortest path) and ``band_follows_guide``, the
  band is a corridor round the guide's segments instead (``guide_corridor``): eq. 2's band holds
  no path when the way round an obstacle leaves it, and each widening costs the patience.
- ``use_apf`` (section 3.3, eqs. 3 and 4): the growth direction blends the random direction with
  the attractive and repulsive forces at the nearest node (see ``apf.steer_direction``).
- ``use_key_nodes`` (section 3.2.1, Figure 4): cleaning points that the final path passes within
  ``key_node_radius_m`` of (at the time the boat gets there) replace the nearest path node (or are
  inserted), so the path goes through them; they are kept by the shortcutting.
- ``use_shortcut``: greedy shortcutting of the final path (the farthest visible node first), then
  ``corner_cut_passes`` passes of partial shortcuts that cut its corners (``cut_corners``). A goal
  in direct sight of the start is joined straight without a search (the shortcut of any path to
  it); key nodes are spliced into that line as into any path.

``RrtSettings.for_variant("rrt_star")`` switches every improvement off, ``"improved"`` all on.
Deterministic for a given ``seed`` (numpy default_rng). Every returned path is checked with
``CollisionWorld.path_is_free`` (exact geometry) before it is returned as a success.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union

from . import apf
from .collision import CollisionWorld, check, polyline_length

IMPROVEMENTS = ("band", "apf", "key_nodes", "shortcut")
VARIANTS = ("rrt_star", "improved")


def _spec(description: str, lo=None, hi=None) -> dict:
    return {"description": description, "lo": lo, "hi": hi}


@dataclass(frozen=True)
class RrtSettings:
    step_size_m: float = field(default=0.5, metadata=_spec("RRT* growth step [m]", 1e-3, 1e4))
    max_iterations: int = field(default=2000, metadata=_spec(
        "iteration budget per leg (paper, Table 5: 50000); a mission leg that finds nothing within it falls back "
        "to the visibility graph", 1, 10_000_000))
    goal_bias: float = field(default=0.05, metadata=_spec("probability of sampling the goal", 0.0, 1.0))
    goal_tolerance_m: float = field(default=0.5, metadata=_spec("a node this close to the goal connects to it [m]", 1e-3, 1e4))
    rewire_gamma_m: float = field(default=0.0, metadata=_spec("gamma of the rewire radius gamma*(log n/n)^(1/2) [m]; 0 = from the free area", 0.0, 1e6))
    rewire_radius_max_m: float = field(default=1.5, metadata=_spec("cap of the rewire radius [m]", 1e-3, 1e5))
    refine_iterations: int = field(default=20, metadata=_spec(
        "iterations after the first solution (the corner cuts of use_shortcut do most of the shortening)", 0, 10_000_000))
    time_budget_s: float = field(default=0.0, metadata=_spec(
        "wall-time budget per leg [s]; 0 = none (results then depend on the machine: budgets are iterations)", 0.0, 3600.0))
    seed: int = field(default=0, metadata=_spec("random seed", 0, 2**31 - 1))
    use_band: bool = field(default=False, metadata=_spec("improvement: sample inside the start-goal constraint band (eq. 2)"))
    delta_s_m: float = field(default=0.5, metadata=_spec("band offset step delta_s [m]", 1e-3, 1e4))
    band_extra_steps: int = field(default=3, metadata=_spec("extra delta_s steps added outside the first offset that clears the initial obstacles", 0, 1000))
    band_sample_fraction: float = field(default=1.0, metadata=_spec("fraction of the samples drawn inside the band (the rest uniform over the area)", 0.0, 1.0))
    band_patience_iterations: int = field(default=200, metadata=_spec("widen the band after this many iterations without a solution", 1, 10_000_000))
    band_growth: float = field(default=1.5, metadata=_spec("band widening factor", 1.01, 10.0))
    band_follows_guide: bool = field(default=True, metadata=_spec(
        "with use_band and a guide path (missions pass the visibility graph's shortest path): the band is the "
        "corridor of corridor_steps delta_s_m round the guide's segments instead of eq. 2's band round the "
        "start-goal segment"))
    corridor_steps: int = field(default=2, metadata=_spec("half width of the guide's corridor in delta_s_m", 1, 1000))
    sample_free: bool = field(default=True, metadata=_spec(
        "samples outside the free space are drawn again (RRT*'s SampleFree; up to 16 times per iteration)"))
    use_apf: bool = field(default=False, metadata=_spec("improvement: APF-biased growth direction (eqs. 3, 4)"))
    zeta: float = field(default=1.0, metadata=_spec("attractive coefficient zeta (eq. 3)", 0.0, 1e6))
    eta: float = field(default=1.0, metadata=_spec("repulsive coefficient eta (eq. 4)", 0.0, 1e6))
    rho0_m: float = field(default=1.5, metadata=_spec("repulsion range rho0 from the raw obstacle [m] (eq. 4)", 1e-3, 1e5))
    apf_weight: float = field(default=1.0, metadata=_spec("weight of the field against the random direction", 0.0, 100.0))
    use_key_nodes: bool = field(default=False, metadata=_spec("improvement: cleaning points replace key nodes (Figure 4)"))
    key_node_radius_m: float = field(default=0.8, metadata=_spec("a cleaning point this close to the path becomes a key node [m]", 0.0, 1e4))
    use_shortcut: bool = field(default=False, metadata=_spec("improvement: greedy shortcutting of the final path"))
    plan_iterations: int = field(default=400, metadata=_spec(
        "mission plans (plan_mission): the iterations all legs of one plan may use together; the legs after it "
        "follow the visibility graph's shortest path (the plan is made again before the boat gets there); "
        "0 = no budget", 0, 10_000_000))
    plan_rrt_legs: int = field(default=1, metadata=_spec(
        "mission plans (plan_mission, with a visibility graph): the first this many legs of a plan are planned "
        "by RRT*, the later ones follow the visibility graph's shortest path (the node plans again when a "
        "target is collected, so the boat drives the first leg of each plan); 0 = every leg", 0, 1000))
    refine_stop_ratio: float = field(default=1.02, metadata=_spec(
        "anytime refinement: given a lower bound on the leg's length (missions pass the visibility-graph "
        "optimum), the refinement is skipped when the first solution's finished leg (key nodes spliced, "
        "shortcut) is within this factor of it; a mission leg without key nodes still longer than this "
        "factor after the refinement is replaced by the visibility graph's path (planner.plan_leg); "
        "0 = always refine_iterations, never replaced", 0.0, 100.0))
    corner_cut_passes: int = field(default=3, metadata=_spec(
        "with use_shortcut: passes of partial shortcuts over the shortcut path's corners (cut_corners); "
        "0 = the greedy shortcut only", 0, 50))

    def __post_init__(self) -> None:
        for name in ("step_size_m", "goal_tolerance_m", "rewire_radius_max_m", "delta_s_m", "rho0_m"):
            v = getattr(self, name)
            check(isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0, name, f"must be a finite number > 0, got {v!r}")
        for name in ("zeta", "eta", "apf_weight", "rewire_gamma_m", "time_budget_s", "key_node_radius_m"):
            v = getattr(self, name)
            check(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0, name, f"must be a finite number >= 0, got {v!r}")
        check(0.0 <= self.band_sample_fraction <= 1.0, "band_sample_fraction", f"must be in [0, 1], got {self.band_sample_fraction}")
        check(0.0 <= self.goal_bias <= 1.0, "goal_bias", f"must be in [0, 1], got {self.goal_bias}")
        check(self.max_iterations >= 1, "max_iterations", f"must be >= 1, got {self.max_iterations}")
        check(self.refine_iterations >= 0, "refine_iterations", f"must be >= 0, got {self.refine_iterations}")
        check(self.band_extra_steps >= 0, "band_extra_steps", "must be >= 0")
        check(self.refine_stop_ratio == 0.0 or (math.isfinite(self.refine_stop_ratio) and self.refine_stop_ratio >= 1.0),
              "refine_stop_ratio", f"must be 0 (off) or >= 1, got {self.refine_stop_ratio}")
        check(self.plan_rrt_legs >= 0, "plan_rrt_legs", f"must be >= 0, got {self.plan_rrt_legs}")
        check(self.corner_cut_passes >= 0, "corner_cut_passes", f"must be >= 0, got {self.corner_cut_passes}")
        check(self.band_patience_iterations >= 1, "band_patience_iterations", "must be >= 1")
        check(self.corridor_steps >= 1, "corridor_steps", f"must be >= 1, got {self.corridor_steps}")
        check(math.isfinite(self.band_growth) and self.band_growth > 1.0, "band_growth", "must be > 1")
        check(0 <= self.seed < 2**31, "seed", f"must be in [0, 2^31), got {self.seed}")

    @classmethod
    def for_variant(cls, variant: str, base: "RrtSettings | None" = None, **overrides) -> "RrtSettings":
        """rrt_star: every improvement off; improved: all on; then the overrides (e.g. use_apf=False)."""
        if variant not in VARIANTS:
            raise ValueError(f"variant: must be one of {VARIANTS}, got {variant!r}")
        on = variant == "improved"
        switches = {f"use_{k}": on for k in IMPROVEMENTS}
        switches.update(overrides)
        return dataclasses.replace(base or cls(), **switches)

    @property
    def variant(self) -> str:
        flags = [getattr(self, f"use_{k}") for k in IMPROVEMENTS]
        return "improved" if all(flags) else ("rrt_star" if not any(flags) else "custom")


@dataclass(frozen=True)
class CleaningPoints:
    """Moving cleaning points for key-node replacement: p_j(t) = xy[j] + vel[j] (t - t0_s)."""
    xy: np.ndarray                  # (M, 2) map ENU [m] at t0_s
    vel: np.ndarray                 # (M, 2) [m/s]
    t0_s: float                     # time the boat is at the leg's start [s]
    speed_mps: float                # boat speed used to time the path [m/s]

    def at(self, t_s) -> np.ndarray:
        """(..., M, 2) positions at times t_s (scalar or (K,))."""
        t = np.asarray(t_s, dtype=float)[..., None, None]
        return self.xy + self.vel * (t - self.t0_s)


@dataclass(frozen=True)
class Band:
    """The constraint band: origin + s u + t v with s in [s_min, s_max], t in [-t_minus, t_plus]."""
    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    s_min: float
    s_max: float
    t_minus: float
    t_plus: float
    initial_obstacles: tuple[int, ...]

    def point(self, r1: float, r2: float) -> tuple[float, float]:
        """The band point at fractions r1 along and r2 across it (each in [0, 1))."""
        s = self.s_min + r1 * (self.s_max - self.s_min)
        t = -self.t_minus + r2 * (self.t_plus + self.t_minus)
        return (self.origin[0] + s * self.u[0] + t * self.v[0], self.origin[1] + s * self.u[1] + t * self.v[1])

    def contains(self, xy) -> np.ndarray:
        d = np.asarray(xy, dtype=float).reshape(-1, 2) - self.origin
        s, t = d @ self.u, d @ self.v
        return (s >= self.s_min - 1e-9) & (s <= self.s_max + 1e-9) & (t >= -self.t_minus - 1e-9) & (t <= self.t_plus + 1e-9)

    def widened(self, factor: float) -> "Band":
        grow = 0.5 * (factor - 1.0) * (self.t_plus + self.t_minus)
        return dataclasses.replace(self, s_min=self.s_min - grow, s_max=self.s_max + grow,
                                   t_minus=self.t_minus * factor, t_plus=self.t_plus * factor)

    def polygon(self) -> Polygon:
        c = [self.origin + s * self.u + t * self.v for s, t in
             ((self.s_min, -self.t_minus), (self.s_max, -self.t_minus), (self.s_max, self.t_plus), (self.s_min, self.t_plus))]
        return Polygon(c)


def compute_band(world: CollisionWorld, start, goal, delta_s_m: float, extra_steps: int = 0) -> Band:
    """Eq. 2 / Table 1: offset the start-goal segment by k * delta_s to each side (independently)
    until the offset segment intersects none of the initial (buffered) obstacles; the band runs
    between the two final offsets (plus extra_steps * delta_s, so the corridor beside the obstacles
    has width) and, along the line, from start to goal extended by the half
    width at both ends. k is capped once the offset leaves the area (then the band covers it)."""
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    d = goal - start
    length = float(np.hypot(*d))
    u = d / length if length > 0.0 else np.array([1.0, 0.0])
    v = np.array([-u[1], u[0]])
    seg = LineString([start, goal]) if length > 0.0 else LineString([start, start + 1e-9 * u])
    initial = tuple(i for i, b in enumerate(world.buffered) if b.intersects(seg))
    x0, y0, x1, y1 = world.bounds
    diag = math.hypot(x1 - x0, y1 - y0)
    k_max = max(1, int(math.ceil(diag / delta_s_m)) + 1)
    offsets = []
    if initial:
        obs = unary_union([world.buffered[i] for i in initial])
        for sign in (1.0, -1.0):
            k = 1
            while k < k_max:
                off = sign * k * delta_s_m * v
                if not obs.intersects(LineString([start + off, goal + off])):
                    break
                k += 1
            offsets.append((k + extra_steps) * delta_s_m)
    else:
        offsets = [(1 + extra_steps) * delta_s_m] * 2
    half = max(offsets)
    return Band(origin=start, u=u, v=v, s_min=-half, s_max=length + half,
                t_minus=offsets[1], t_plus=offsets[0], initial_obstacles=initial)


@dataclass(frozen=True, eq=False)
class Corridor:
    """The band round a guide path (a known collision-free polyline, the visibility graph's):
    one band per segment, half_width to both sides and beyond both ends; samples fall on the
    bands in proportion to their lengths. The same interface as Band (point, contains, widened,
    polygon)."""
    bands: tuple[Band, ...]
    initial_obstacles: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        cum = np.cumsum([b.s_max - b.s_min for b in self.bands])
        object.__setattr__(self, "_cum", (cum / cum[-1]).tolist())

    def point(self, r1: float, r2: float) -> tuple[float, float]:
        i = min(bisect.bisect_right(self._cum, r1), len(self.bands) - 1)
        lo = self._cum[i - 1] if i > 0 else 0.0
        return self.bands[i].point((r1 - lo) / max(self._cum[i] - lo, 1e-12), r2)

    def contains(self, xy) -> np.ndarray:
        return np.any([b.contains(xy) for b in self.bands], axis=0)

    def widened(self, factor: float) -> "Corridor":
        return Corridor(tuple(b.widened(factor) for b in self.bands), self.initial_obstacles)

    def polygon(self) -> Polygon:
        return unary_union([b.polygon() for b in self.bands])


def guide_corridor(guide: np.ndarray, half_width_m: float) -> Corridor:
    """The Corridor round the guide's segments (zero-length ones left out)."""
    bands = []
    for a, b in zip(guide[:-1], guide[1:]):
        length = float(np.hypot(*(b - a)))
        if length <= 0.0:
            continue
        u = (b - a) / length
        bands.append(Band(np.asarray(a, dtype=float), u, np.array([-u[1], u[0]]), -half_width_m,
                          length + half_width_m, half_width_m, half_width_m, ()))
    return Corridor(tuple(bands))


@dataclass(frozen=True)
class RrtResult:
    success: bool
    path: np.ndarray                          # (N, 2) start ... goal, map ENU [m]; (0, 2) on failure
    length_m: float
    iterations: int                           # samples drawn
    iterations_to_first_solution: int         # -1 when none
    node_count: int                           # tree size at the end
    wall_time_s: float
    failure_reason: str = ""
    key_points: tuple[int, ...] = ()          # cleaning point indices the path goes through, in path order
    key_node_indices: tuple[int, ...] = ()    # their indices in path
    key_times_s: tuple[float, ...] = ()       # predicted time the boat reaches each of them [s]
    band: Band | Corridor | None = None
    band_widenings: int = 0
    first_length_m: float = float("nan")      # length of the first solution found

    @property
    def waypoint_count(self) -> int:
        return int(len(self.path))


@dataclass(frozen=True)
class Shortcut:
    """Result of shortcut_path."""
    path: np.ndarray                          # (M, 2)
    keep: tuple[int, ...]                     # new indices of the kept nodes, in the order given


@dataclass(frozen=True)
class SplicedPath:
    """Result of splice_key_nodes."""
    path: np.ndarray                          # (M, 2)
    key_points: tuple[int, ...]               # cleaning point indices on the path, in path order
    key_node_indices: tuple[int, ...]         # their indices in path


def shortcut_path(world: CollisionWorld, path: np.ndarray, keep: tuple[int, ...] = ()) -> Shortcut:
    """Greedy shortcut: from each kept node jump to the farthest node it sees, never skipping a
    node in `keep` (indices)."""
    path = np.asarray(path, dtype=float)
    n = len(path)
    if n <= 2:
        return Shortcut(path, tuple(keep))
    anchors = sorted(set(keep) | {0, n - 1})
    out = [path[0]]
    new_keep = {}
    for a, b in zip(anchors[:-1], anchors[1:]):
        i = a
        while i < b:
            js = np.arange(b, i, -1)
            free = world.segments_free(np.repeat(path[i][None], len(js), axis=0), path[js])
            j = int(js[int(np.argmax(free))]) if free.any() else i + 1
            out.append(path[j])
            i = j
        if b in keep:
            new_keep[b] = len(out) - 1
    return Shortcut(np.asarray(out), tuple(new_keep[k] for k in keep))


_CUT_FRACTIONS = np.array([1.0, 0.7, 0.5, 0.35, 0.25, 0.18, 0.125, 0.09, 0.0625])


def cut_corners(world: CollisionWorld, path: np.ndarray, keep: tuple[int, ...], passes: int) -> Shortcut:
    """Partial shortcuts (Geraerts and Overmars): each corner v between its neighbours p and q
    is replaced by the chamfer v + s (p - v) -> v + s (q - v) with the largest s (of a fixed
    geometric sequence) whose segment is free, passes times over the path, then the greedy
    shortcut drops what became redundant. The greedy shortcut alone jumps between the tree's
    nodes and leaves a detour round each corner the tree turned at; the chamfers pull the path
    in towards the taut one. Never longer; kept nodes and the ends stay."""
    path = np.asarray(path, dtype=float)
    keep_set = set(keep)
    kept = list(keep)
    for _ in range(passes):
        out, index = [path[0]], {0: 0}
        for i in range(1, len(path) - 1):
            if i in keep_set:
                index[i] = len(out)
                out.append(path[i])
                continue
            v, p, q = path[i], out[-1], path[i + 1]
            a = v + _CUT_FRACTIONS[:, None] * (p - v)
            b = v + _CUT_FRACTIONS[:, None] * (q - v)
            free = world.segments_free(a, b)
            if not free.any():
                out.append(v)
                continue
            k = int(np.argmax(free))
            out.extend([b[k]] if k == 0 else [a[k], b[k]])        # s = 1: v simply dropped
        index[len(path) - 1] = len(out)
        out.append(path[-1])
        kept = [index[k] for k in keep]
        keep_set = set(kept)
        path = np.asarray(out)
        keep = tuple(kept)
    return shortcut_path(world, path, tuple(keep))


def _arc_lengths(path: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


@dataclass(frozen=True)
class _Pass:
    """Where a cleaning point comes closest to the boat following a path."""
    distance_m: float
    point: np.ndarray             # the cleaning point then (2,)
    arc_m: float                  # the boat's arc length along the path then
    arcs_m: np.ndarray            # arc length of every path node


def _closest_pass(path: np.ndarray, cleaning: CleaningPoints, j: int, spacing_m: float) -> _Pass | None:
    """Cleaning point j against the boat following path (sampled every spacing_m, timed at the
    boat speed); None for a zero-length path."""
    s_path = _arc_lengths(path)
    total = s_path[-1]
    if total <= 0.0:
        return None
    n_s = max(2, int(math.ceil(total / max(spacing_m, 1e-6))) + 1)
    s = np.linspace(0.0, total, n_s)
    pts = np.column_stack([np.interp(s, s_path, path[:, 0]), np.interp(s, s_path, path[:, 1])])
    cp = cleaning.at(cleaning.t0_s + s / cleaning.speed_mps)[:, j, :]
    dist = np.linalg.norm(pts - cp, axis=1)
    m = int(np.argmin(dist))
    return _Pass(float(dist[m]), cp[m], float(s[m]), s_path)


def _replace_nearest_node(world: CollisionWorld, path: np.ndarray, c: np.ndarray, protected: set,
                          reach_m: float) -> int | None:
    """Figure 4: the nearest interior node (not protected, within reach_m of c) becomes c when both
    new segments are free; its index, else None."""
    for k in sorted(range(1, len(path) - 1), key=lambda k: float(np.hypot(*(path[k] - c)))):
        if k in protected:
            continue
        if float(np.hypot(*(path[k] - c))) > reach_m:
            return None
        if world.segments_free(np.array([path[k - 1], c]), np.array([c, path[k + 1]])).all():
            path[k] = c
            return k
        return None
    return None


def splice_key_nodes(world: CollisionWorld, path: np.ndarray, cleaning: CleaningPoints, radius_m: float,
                     spacing_m: float) -> SplicedPath:
    """Figure 4: every cleaning point the path passes within radius_m of (at the time the boat
    gets there) replaces the nearest interior path node, or is inserted into the nearest segment,
    when the new segments are free."""
    path = np.asarray(path, dtype=float).copy()
    keys: list[tuple[int, int]] = []      # (cleaning index, path index)
    for j in range(len(cleaning.xy)):
        near = _closest_pass(path, cleaning, j, spacing_m)
        if near is None:
            break
        c = near.point
        if near.distance_m > radius_m or not world.point_free(c):
            continue
        protected = {0, len(path) - 1} | {pi for _, pi in keys}
        k = _replace_nearest_node(world, path, c, protected, 2.0 * radius_m + spacing_m)
        if k is not None:
            keys.append((j, k))
            continue
        seg = int(np.clip(np.searchsorted(near.arcs_m, near.arc_m, side="right") - 1, 0, len(path) - 2))
        if world.segments_free(np.array([path[seg], c]), np.array([c, path[seg + 1]])).all():
            path = np.insert(path, seg + 1, c, axis=0)
            keys = [(jj, pi + 1 if pi > seg else pi) for jj, pi in keys]
            keys.append((j, seg + 1))
    keys.sort(key=lambda t: t[1])
    return SplicedPath(path, tuple(k[0] for k in keys), tuple(k[1] for k in keys))


# ---------------------------------------------------------------------------------- the search
class _Tree:
    """RRT* tree: positions, costs from the root, parents, children, and each node's clearance
    lower bound (CollisionWorld.clearance_grid) for the cheap segment checks."""

    def __init__(self, capacity: int, root: np.ndarray, root_clear: float) -> None:
        self.X = np.empty((capacity, 2))
        self.cost = np.empty(capacity)
        self.clear = np.empty(capacity)
        self.parent = np.full(capacity, -1, dtype=np.int64)
        self.children: list[list[int]] = [[]]
        self.X[0] = root
        self.cost[0] = 0.0
        self.clear[0] = root_clear
        self.n = 1

    def sq_dists(self, x: float, y: float) -> np.ndarray:
        dx = self.X[:self.n, 0] - x
        dy = self.X[:self.n, 1] - y
        return dx * dx + dy * dy

    def add(self, xy: np.ndarray, parent: int, cost: float, clear: float) -> int:
        k = self.n
        self.X[k] = xy
        self.cost[k] = cost
        self.clear[k] = clear
        self.parent[k] = parent
        self.children[parent].append(k)
        self.children.append([])
        self.n += 1
        return k

    def reparent(self, m: int, k: int, new_cost: float) -> None:
        """Node m now hangs from k at new_cost; its subtree's costs follow."""
        self.children[int(self.parent[m])].remove(m)
        self.parent[m] = k
        self.children[k].append(m)
        delta = self.cost[m] - new_cost
        self.cost[m] = new_cost
        stack = list(self.children[m])
        while stack:
            q = stack.pop()
            self.cost[q] -= delta
            stack.extend(self.children[q])

    def branch(self, k: int) -> np.ndarray:
        """Positions root ... k."""
        chain = []
        while k >= 0:
            chain.append(k)
            k = int(self.parent[k])
        return self.X[chain[::-1]]


class _Sampler:
    """Samples in a fixed order of random numbers (deterministic for a seed): the goal with
    goal_bias, else inside the band (band_sample_fraction of them, the band widening after
    band_patience_iterations without a solution), else uniform over the area's bounding box.
    A sample outside the area (or, with sample_free, outside the free space) is drawn again, up to
    16 times, in the same iteration."""

    chunk = 1024
    redraws = 16

    def __init__(self, st: RrtSettings, world: CollisionWorld, goal: np.ndarray, band: Band | Corridor | None) -> None:
        self.st = st
        self.world = world
        self.rng = np.random.default_rng(st.seed)
        self.goal = (float(goal[0]), float(goal[1]))
        self.bounds = world.bounds
        self.band = band
        self.widenings = 0
        self._last_widen = 0
        self._rnd = self.rng.random((self.chunk, 3))
        self._ri = 0

    def draw(self, it: int, solved: bool) -> tuple[float, float]:
        if self._ri >= self.chunk:
            self._rnd = self.rng.random((self.chunk, 3))
            self._ri = 0
        r0, r1, r2 = self._rnd[self._ri]
        self._ri += 1
        st = self.st
        if r0 < st.goal_bias:
            return self.goal
        if self.band is not None and (st.band_sample_fraction >= 1.0
                                      or (r0 - st.goal_bias) < st.band_sample_fraction * (1.0 - st.goal_bias)):
            if not solved and it - self._last_widen > st.band_patience_iterations:
                self.band = self.band.widened(st.band_growth)
                self.widenings += 1
                self._last_widen = it
            return self._redrawn(self.band.point, r1, r2)
        return self._redrawn(self._in_box, r1, r2)

    def _in_box(self, r1: float, r2: float) -> tuple[float, float]:
        x_min, y_min, x_max, y_max = self.bounds
        return x_min + r1 * (x_max - x_min), y_min + r2 * (y_max - y_min)

    def _redrawn(self, place, r1: float, r2: float) -> tuple[float, float]:
        """place(r1, r2), drawn again while it is not a sample to keep (up to redraws times)."""
        sx, sy = place(r1, r2)
        tries = 0
        while not self._keep(sx, sy) and tries < self.redraws:
            r1, r2 = self.rng.random(2)
            sx, sy = place(r1, r2)
            tries += 1
        return sx, sy

    def _keep(self, x: float, y: float) -> bool:
        x_min, y_min, x_max, y_max = self.bounds
        if not (x_min <= x <= x_max and y_min <= y <= y_max):
            return False
        return not self.st.sample_free or self.world.point_free((x, y))


class _Step(NamedTuple):
    """steer's result: the new point and its clearance lower bound."""
    x: float
    y: float
    clear: float


@dataclass(frozen=True)
class _Parent:
    """choose_parent's result: the new node's parent and what rewire needs."""
    index: int                    # parent node
    cost: float                   # cost of the new node through it
    near: np.ndarray              # near node indices
    dist: np.ndarray              # their distances to the new node
    free: np.ndarray              # segment near[i] -> new is free
    chosen: int                   # position of the parent in near


class _Search:
    """The RRT* loop's state: the tree, the sampler, the goal nodes found, the counters."""

    def __init__(self, world: CollisionWorld, start: np.ndarray, goal: np.ndarray, st: RrtSettings,
                 guide: np.ndarray | None = None) -> None:
        self.world = world
        self.st = st
        self.goal = goal
        self.grid = world.clearance_grid
        self.tree = _Tree(st.max_iterations + 2, start, self.grid.lower_bound_at(float(start[0]), float(start[1])))
        band = None
        if st.use_band and st.band_follows_guide and guide is not None and len(guide) >= 2:
            band = guide_corridor(np.asarray(guide, dtype=float), st.corridor_steps * st.delta_s_m)
        elif st.use_band:
            band = compute_band(world, start, goal, st.delta_s_m, st.band_extra_steps)
        self.sampler = _Sampler(st, world, goal, band)
        self.gamma = st.rewire_gamma_m or 1.1 * 2.0 * math.sqrt(1.5) * math.sqrt(max(world.free_area_m2, 1e-9) / math.pi)
        self.goal_nodes: list[int] = []
        self.goal_dists: list[float] = []
        self.iterations = 0
        self.first_it = -1
        self.first_len = float("nan")
        self.timed_out = False

    # ---------------------------------------------------------------- steps
    def try_goal(self, k: int) -> None:
        """Node k is a solution when it is within goal_tolerance_m of the goal with a free segment."""
        X = self.tree.X
        dx, dy = X[k, 0] - self.goal[0], X[k, 1] - self.goal[1]
        d2 = dx * dx + dy * dy
        if d2 <= self.st.goal_tolerance_m ** 2 and self.world.segment_free(X[k], self.goal):
            self.goal_nodes.append(k)
            self.goal_dists.append(math.sqrt(d2))

    def steer(self, i: int, sx: float, sy: float, dist: float) -> _Step | None:
        """The new point step_size_m from node i towards the sample (APF-biased with use_apf; the
        unbiased direction when the field pushes into an obstacle); None when blocked."""
        st, tree = self.st, self.tree
        qx, qy, qc = float(tree.X[i, 0]), float(tree.X[i, 1]), float(tree.clear[i])
        L = min(st.step_size_m, dist)
        if st.use_apf:
            near_obs, _ = self.world.nearest_obstacle_points((qx, qy), st.rho0_m)
            dvec = apf.steer_direction((qx, qy), (sx, sy), self.goal, near_obs, zeta=st.zeta, eta=st.eta,
                                       rho0=st.rho0_m, weight=st.apf_weight, attract_floor=st.step_size_m)
            ux, uy = float(dvec[0]), float(dvec[1])
        else:
            ux, uy = (sx - qx) / dist, (sy - qy) / dist
        step = self._reach(qx, qy, qc, qx + L * ux, qy + L * uy)
        if step is not None or not st.use_apf:
            return step
        return self._reach(qx, qy, qc, qx + L * (sx - qx) / dist, qy + L * (sy - qy) / dist)

    def _reach(self, qx: float, qy: float, qc: float, x: float, y: float) -> _Step | None:
        """(x, y) with its clearance bound when the segment from the node at (qx, qy) is free."""
        c = self.grid.lower_bound_at(x, y)
        return _Step(x, y, c) if self.world.segment_free_xy(qx, qy, x, y, clear_a=qc, clear_b=c) else None

    def choose_parent(self, i: int, new: np.ndarray, new_clear: float) -> _Parent:
        """The cheapest parent with a free segment among the nodes within the rewire radius (the
        nearest node i always qualifies: steer checked its segment)."""
        tree = self.tree
        n = tree.n
        d2n = tree.sq_dists(float(new[0]), float(new[1]))
        r = min(self.gamma * math.sqrt(math.log(n + 1) / (n + 1)), self.st.rewire_radius_max_m)
        near = (d2n <= r * r).nonzero()[0]
        if not (d2n[i] <= r * r):
            near = np.append(near, i)
        nd = np.sqrt(d2n[near])
        free = tree.clear[near] + new_clear > nd + 1e-9        # inside the free discs of both ends
        free[near == i] = True                                 # steer checked it
        ask = (~free).nonzero()[0]
        if 0 < len(ask) <= 3:                                  # a few: one by one is quicker than the arrays
            nx, ny = float(new[0]), float(new[1])
            for a in ask.tolist():
                m = int(near[a])
                free[a] = self.world.segment_free_xy(float(tree.X[m, 0]), float(tree.X[m, 1]), nx, ny,
                                                     clear_a=float(tree.clear[m]), clear_b=new_clear)
        elif len(ask):
            free[ask] = self.world.segments_free(tree.X[near[ask]], new, clear_a=tree.clear[near[ask]], clear_b=new_clear)
        c_sel = np.where(free, tree.cost[near] + nd, np.inf)
        j = int(np.argmin(c_sel))
        return _Parent(int(near[j]), float(c_sel[j]), near, nd, free, j)

    def rewire(self, k: int, par: _Parent) -> None:
        """Near nodes that get cheaper through the new node k hang from it."""
        tree = self.tree
        new = tree.X[k]
        better = par.free & (tree.cost[k] + par.dist < tree.cost[par.near] - 1e-12)
        better[par.chosen] = False
        for m in par.near[better]:
            m = int(m)
            tree.reparent(m, k, tree.cost[k] + math.hypot(tree.X[m, 0] - new[0], tree.X[m, 1] - new[1]))

    def extend(self) -> None:
        """One iteration: sample, nearest, steer, choose parent, add, rewire, goal check."""
        sx, sy = self.sampler.draw(self.iterations, self.first_it >= 0)
        tree = self.tree
        d2 = tree.sq_dists(sx, sy)
        i = int(np.argmin(d2))
        dist = math.sqrt(float(d2[i]))
        if dist < 1e-9:
            return
        step = self.steer(i, sx, sy, dist)
        if step is None:
            return
        new = np.array([step.x, step.y])
        par = self.choose_parent(i, new, step.clear)
        k = tree.add(new, par.index, par.cost, step.clear)
        self.rewire(k, par)
        had = bool(self.goal_nodes)
        self.try_goal(k)
        if not had and self.goal_nodes:
            self.first_it = self.iterations
            self.first_len = float(tree.cost[self.goal_nodes[0]] + self.goal_dists[0])

    def begin(self) -> bool:
        """The start itself: at the goal, or (use_shortcut) the goal in sight; True when that is
        the answer (no search)."""
        direct = float(np.hypot(*(self.tree.X[0] - self.goal)))
        if direct == 0.0:
            self.goal_nodes.append(0)
            self.goal_dists.append(0.0)
        elif self.st.use_shortcut and self.world.segment_free(self.tree.X[0], self.goal):
            # in sight: the shortcut of any path to it is the straight one
            self.goal_nodes.append(0)
            self.goal_dists.append(direct)
            self.first_it, self.first_len = 0, direct
            return True
        else:
            self.try_goal(0)
        if self.goal_nodes:
            self.first_it = 0
            self.first_len = float(self.tree.cost[0] + self.goal_dists[0])
        return False

    def run(self, t_start: float, until_first: bool = False) -> None:
        """Iterate until refine_iterations after the first solution (until_first: until the first
        solution), max_iterations, or the optional wall-time budget. Called again, it goes on
        from where it stopped."""
        st = self.st
        while self.iterations < st.max_iterations and not self.timed_out:
            if self.first_it >= 0 and (until_first or self.iterations - self.first_it >= st.refine_iterations):
                break
            if (st.time_budget_s > 0.0 and (self.iterations & 31) == 0
                    and time.perf_counter() - t_start > st.time_budget_s):
                self.timed_out = True
                break
            self.iterations += 1
            self.extend()

    def best_path(self) -> np.ndarray:
        """The cheapest solution, start ... goal."""
        gn = np.asarray(self.goal_nodes)
        total = self.tree.cost[gn] + np.asarray(self.goal_dists)
        path = self.tree.branch(int(gn[int(np.argmin(total))]))
        if float(np.hypot(*(path[-1] - self.goal))) > 0.0:
            path = np.vstack([path, self.goal])
        return path


def _fail(reason: str, t_start: float, search: _Search | None = None) -> RrtResult:
    if search is None:
        return RrtResult(False, np.zeros((0, 2)), float("nan"), 0, -1, 0, time.perf_counter() - t_start, reason)
    return RrtResult(False, np.zeros((0, 2)), float("nan"), search.iterations, -1, search.tree.n,
                     time.perf_counter() - t_start, reason, band=search.sampler.band,
                     band_widenings=search.sampler.widenings)


def _finish(world: CollisionWorld, search: _Search, st: RrtSettings, cleaning: CleaningPoints | None,
            t_start: float, res: RrtResult | None = None) -> RrtResult:
    """The best solution with the key nodes spliced in and shortcut, checked with exact geometry
    (res: that leg when the caller has made it already)."""
    if res is None:
        res = leg_from_path(world, search.best_path(), st, cleaning, t_start)
    if not res.success:
        return _fail(res.failure_reason, t_start, search)
    return dataclasses.replace(res, iterations=search.iterations, iterations_to_first_solution=search.first_it,
                               node_count=search.tree.n, band=search.sampler.band,
                               band_widenings=search.sampler.widenings, first_length_m=search.first_len,
                               wall_time_s=time.perf_counter() - t_start)


def leg_from_path(world: CollisionWorld, path: np.ndarray, st: RrtSettings, cleaning: CleaningPoints | None,
                  t_start: float, reason: str = "", shortest: bool = False) -> RrtResult:
    """A leg along a collision-free path start ... goal (the tree's best branch, or a path from
    elsewhere: the visibility graph's): the cleaning points spliced in (use_key_nodes), shortcut
    and its corners cut (use_shortcut), checked with exact geometry; reason goes into
    failure_reason of a success (where the path came from). shortest: the path is the shortest
    one already (the visibility graph's): not shortcut unless key nodes were spliced in."""
    keys_c: tuple[int, ...] = ()
    keys_p: tuple[int, ...] = ()
    if st.use_key_nodes and cleaning is not None and len(cleaning.xy):
        sp = splice_key_nodes(world, path, cleaning, st.key_node_radius_m, 0.5 * st.step_size_m)
        path, keys_c, keys_p = sp.path, sp.key_points, sp.key_node_indices
    if st.use_shortcut and not (shortest and not keys_p):
        sc = shortcut_path(world, path, keys_p)
        if st.corner_cut_passes:
            sc = cut_corners(world, sc.path, sc.keep, st.corner_cut_passes)
        path, keys_p = sc.path, sc.keep
    check_ = world.path_is_free(path)
    if not check_.ok:
        return _fail(f"internal: final exact collision check failed ({check_.reason})", t_start)
    key_times = ()
    if keys_p and cleaning is not None:
        s_path = _arc_lengths(path)
        key_times = tuple(float(cleaning.t0_s + s_path[pi] / cleaning.speed_mps) for pi in keys_p)
    length = polyline_length(path)
    return RrtResult(True, path, length, 0, 0, 1, time.perf_counter() - t_start, reason, keys_c, keys_p, key_times,
                     None, 0, length)


def close_enough(leg: RrtResult, lower_bound_m: float | None, stop_ratio: float) -> bool:
    """The anytime rule: a successful leg within stop_ratio of a lower bound on its length
    (refinement could win at most that factor); never without a bound or with stop_ratio 0."""
    if not (leg.success and stop_ratio > 0.0 and lower_bound_m is not None and math.isfinite(lower_bound_m)):
        return False
    return leg.length_m <= stop_ratio * lower_bound_m + 1e-9


def _refined(world: CollisionWorld, search: _Search, st: RrtSettings, cleaning: CleaningPoints | None,
             t_start: float, lower_bound_m: float | None) -> RrtResult | None:
    """The search up to its first solution; with a lower bound and refine_stop_ratio, the leg
    made from it when that is close enough (the refinement skipped), else the refinement.
    None when nothing was found."""
    anytime = _anytime(st, lower_bound_m)
    search.run(t_start, until_first=anytime)
    if not search.goal_nodes:
        return None
    if anytime:
        early = leg_from_path(world, search.best_path(), st, cleaning, t_start)
        if close_enough(early, lower_bound_m, st.refine_stop_ratio):
            return _finish(world, search, st, cleaning, t_start, early)
        search.run(t_start)
    return _finish(world, search, st, cleaning, t_start)


def _anytime(st: RrtSettings, lower_bound_m: float | None) -> bool:
    """The anytime rule applies: a bound, a stop ratio, something to refine."""
    return (st.refine_stop_ratio > 0.0 and st.refine_iterations > 0 and lower_bound_m is not None
            and math.isfinite(lower_bound_m))


def plan_rrt(world: CollisionWorld, start, goal, settings: RrtSettings = RrtSettings(),
             cleaning: CleaningPoints | None = None, guide: np.ndarray | None = None,
             lower_bound_m: float | None = None) -> RrtResult:
    """Plan start -> goal. Never returns a colliding path: errors come back as success=False with
    failure_reason (start/goal in an obstacle, no solution within the budget). guide: a known
    path the band is widened to hold (compute_band); only the band uses it. lower_bound_m: a
    lower bound on the length of any collision-free path start -> goal (the visibility graph's
    optimum); with refine_stop_ratio the refinement is skipped when the first solution's leg is
    already within that factor of it (anytime, decided by lengths only: deterministic)."""
    t_start = time.perf_counter()
    start = np.asarray(start, dtype=float).reshape(2)
    goal = np.asarray(goal, dtype=float).reshape(2)
    if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
        return _fail("start or goal is not finite", t_start)
    for what, xy in (("start", start), ("goal", goal)):
        why = world.where_blocked(xy)
        if why:
            return _fail(f"{what} {why}", t_start)
    search = _Search(world, start, goal, settings, guide)
    if search.begin():
        return _finish(world, search, settings, cleaning, t_start)
    res = _refined(world, search, settings, cleaning, t_start, lower_bound_m)
    if res is None:
        if search.timed_out:
            return _fail(f"no path within the time budget {settings.time_budget_s:.3f} s "
                         f"({search.iterations} iterations)", t_start, search)
        return _fail(f"no path within {settings.max_iterations} iterations", t_start, search)
    return res
