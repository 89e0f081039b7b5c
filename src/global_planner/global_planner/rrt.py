"""Traditional and improved RRT* (paper section 3), pure numpy + shapely.

``plan_rrt(world, start, goal, settings, cleaning=None) -> RrtResult``

RRT*: sample, nearest node, steer by ``step_size_m``, choose the cheapest collision-free parent
among the nodes within the rewire radius r(n) = min(gamma (log n / n)^(1/2), rewire_radius_max_m),
then rewire those neighbours through the new node when that is cheaper (costs propagate to the
subtree). A node within ``goal_tolerance_m`` of the goal with a free segment to it is a solution;
after the first one the search goes on for ``refine_iterations`` (or until ``max_iterations`` /
``time_budget_s``) and returns the cheapest.

The paper's improvements, each behind its own switch so they can be ablated one by one:

- ``use_band`` (section 3.2.2, eq. 2, Table 1): the start-goal segment is offset by +/- delta_s
  repeatedly until each offset no longer intersects the initial obstacles (those the segment
  crosses); samples are drawn inside that band. If no solution appears within
  ``band_patience_iterations`` the band widens by ``band_growth`` (our addition, it keeps the
  search complete when the band holds no path).
- ``use_apf`` (section 3.3, eqs. 3 and 4): the growth direction blends the random direction with
  the attractive and repulsive forces at the nearest node (see ``apf.steer_direction``).
- ``use_key_nodes`` (section 3.2.1, Figure 4): cleaning points that the final path passes within
  ``key_node_radius_m`` of (at the time the boat gets there) replace the nearest path node (or are
  inserted), so the path goes through them; they are kept by the shortcutting.
- ``use_shortcut``: greedy shortcutting of the final path (the farthest visible node first).

``RrtSettings.for_variant("rrt_star")`` switches every improvement off, ``"improved"`` all on.
Deterministic for a given ``seed`` (numpy default_rng). Every returned path is checked with
``CollisionWorld.path_is_free`` (exact geometry) before it is returned as a success.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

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
    max_iterations: int = field(default=50000, metadata=_spec("iteration budget per leg (paper: 50000)", 1, 10_000_000))
    goal_bias: float = field(default=0.05, metadata=_spec("probability of sampling the goal", 0.0, 1.0))
    goal_tolerance_m: float = field(default=0.5, metadata=_spec("a node this close to the goal connects to it [m]", 1e-3, 1e4))
    rewire_gamma_m: float = field(default=0.0, metadata=_spec("gamma of the rewire radius gamma*(log n/n)^(1/2) [m]; 0 = from the free area", 0.0, 1e6))
    rewire_radius_max_m: float = field(default=1.5, metadata=_spec("cap of the rewire radius [m]", 1e-3, 1e5))
    refine_iterations: int = field(default=500, metadata=_spec("iterations after the first solution", 0, 10_000_000))
    time_budget_s: float = field(default=0.0, metadata=_spec("wall-time budget per leg [s]; 0 = none", 0.0, 3600.0))
    seed: int = field(default=0, metadata=_spec("random seed", 0, 2**31 - 1))
    use_band: bool = field(default=False, metadata=_spec("improvement: sample inside the start-goal constraint band (eq. 2)"))
    delta_s_m: float = field(default=0.5, metadata=_spec("band offset step delta_s [m]", 1e-3, 1e4))
    band_extra_steps: int = field(default=3, metadata=_spec("extra delta_s steps added outside the first offset that clears the initial obstacles", 0, 1000))
    band_sample_fraction: float = field(default=1.0, metadata=_spec("fraction of the samples drawn inside the band (the rest uniform over the area)", 0.0, 1.0))
    band_patience_iterations: int = field(default=1500, metadata=_spec("widen the band after this many iterations without a solution", 1, 10_000_000))
    band_growth: float = field(default=1.5, metadata=_spec("band widening factor", 1.01, 10.0))
    use_apf: bool = field(default=False, metadata=_spec("improvement: APF-biased growth direction (eqs. 3, 4)"))
    zeta: float = field(default=1.0, metadata=_spec("attractive coefficient zeta (eq. 3)", 0.0, 1e6))
    eta: float = field(default=1.0, metadata=_spec("repulsive coefficient eta (eq. 4)", 0.0, 1e6))
    rho0_m: float = field(default=1.5, metadata=_spec("repulsion range rho0 from the raw obstacle [m] (eq. 4)", 1e-3, 1e5))
    apf_weight: float = field(default=1.0, metadata=_spec("weight of the field against the random direction", 0.0, 100.0))
    use_key_nodes: bool = field(default=False, metadata=_spec("improvement: cleaning points replace key nodes (Figure 4)"))
    key_node_radius_m: float = field(default=0.8, metadata=_spec("a cleaning point this close to the path becomes a key node [m]", 0.0, 1e4))
    use_shortcut: bool = field(default=False, metadata=_spec("improvement: greedy shortcutting of the final path"))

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
        check(self.band_patience_iterations >= 1, "band_patience_iterations", "must be >= 1")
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
    band: Band | None = None
    band_widenings: int = 0
    first_length_m: float = float("nan")      # length of the first solution found

    @property
    def waypoint_count(self) -> int:
        return int(len(self.path))


def _fail(reason: str, t_start: float, iterations: int = 0, nodes: int = 0, band=None, widen=0) -> RrtResult:
    return RrtResult(False, np.zeros((0, 2)), float("nan"), iterations, -1, nodes,
                     time.perf_counter() - t_start, reason, band=band, band_widenings=widen)


def shortcut_path(world: CollisionWorld, path: np.ndarray, keep: tuple[int, ...] = ()) -> tuple[np.ndarray, tuple[int, ...]]:
    """Greedy shortcut: from each kept node jump to the farthest node it sees, never skipping a
    node in `keep` (indices). Returns the new path and the new indices of the kept nodes."""
    path = np.asarray(path, dtype=float)
    n = len(path)
    if n <= 2:
        return path, tuple(keep)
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
    return np.asarray(out), tuple(new_keep[k] for k in keep)


def _arc_lengths(path: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def splice_key_nodes(world: CollisionWorld, path: np.ndarray, cleaning: CleaningPoints, radius_m: float,
                     spacing_m: float) -> tuple[np.ndarray, list[int], list[int]]:
    """Figure 4: every cleaning point the path passes within radius_m of (at the time the boat
    gets there) replaces the nearest interior path node, or is inserted into the nearest segment,
    when the new segments are free. Returns (path, cleaning indices, their path indices)."""
    path = np.asarray(path, dtype=float).copy()
    keys: list[tuple[int, int]] = []      # (cleaning index, path index)
    for j in range(len(cleaning.xy)):
        s_path = _arc_lengths(path)
        total = s_path[-1]
        if total <= 0.0:
            break
        n_s = max(2, int(math.ceil(total / max(spacing_m, 1e-6))) + 1)
        s = np.linspace(0.0, total, n_s)
        pts = np.column_stack([np.interp(s, s_path, path[:, 0]), np.interp(s, s_path, path[:, 1])])
        cp = cleaning.at(cleaning.t0_s + s / cleaning.speed_mps)[:, j, :]
        dist = np.linalg.norm(pts - cp, axis=1)
        m = int(np.argmin(dist))
        if dist[m] > radius_m:
            continue
        c = cp[m]
        if not world.point_free(c):
            continue
        seg = int(np.clip(np.searchsorted(s_path, s[m], side="right") - 1, 0, len(path) - 2))
        protected = {0, len(path) - 1} | {pi for _, pi in keys}
        done = False
        # replace the nearest interior node (Figure 4: node 1 -> cleaning point 4)
        for k in sorted(range(1, len(path) - 1), key=lambda k: float(np.hypot(*(path[k] - c)))):
            if k in protected:
                continue
            if float(np.hypot(*(path[k] - c))) > 2.0 * radius_m + spacing_m:
                break
            if world.segments_free(np.array([path[k - 1], c]), np.array([c, path[k + 1]])).all():
                path[k] = c
                keys.append((j, k))
                done = True
            break
        if not done and world.segments_free(np.array([path[seg], c]), np.array([c, path[seg + 1]])).all():
            path = np.insert(path, seg + 1, c, axis=0)
            keys = [(jj, pi + 1 if pi > seg else pi) for jj, pi in keys]
            keys.append((j, seg + 1))
    keys.sort(key=lambda t: t[1])
    return path, [k[0] for k in keys], [k[1] for k in keys]


def plan_rrt(world: CollisionWorld, start, goal, settings: RrtSettings = RrtSettings(),
             cleaning: CleaningPoints | None = None) -> RrtResult:
    """Plan start -> goal. Never returns a colliding path: errors come back as success=False with
    failure_reason (start/goal in an obstacle, no solution within the budget)."""
    t_start = time.perf_counter()
    st = settings
    start = np.asarray(start, dtype=float).reshape(2)
    goal = np.asarray(goal, dtype=float).reshape(2)
    if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
        return _fail("start or goal is not finite", t_start)
    why = world.where_blocked(start)
    if why:
        return _fail(f"start {why}", t_start)
    why = world.where_blocked(goal)
    if why:
        return _fail(f"goal {why}", t_start)

    rng = np.random.default_rng(st.seed)
    cap = st.max_iterations + 2
    X = np.empty((cap, 2))
    cost = np.empty(cap)
    parent = np.full(cap, -1, dtype=np.int64)
    children: list[list[int]] = [[]]
    X[0] = start
    cost[0] = 0.0
    n = 1
    goal_nodes: list[int] = []
    goal_dists: list[float] = []
    x_min, y_min, x_max, y_max = world.bounds
    span = np.array([x_max - x_min, y_max - y_min])
    lo = np.array([x_min, y_min])
    gamma = st.rewire_gamma_m or 1.1 * 2.0 * math.sqrt(1.5) * math.sqrt(max(world.free_area_m2, 1e-9) / math.pi)
    rmax = st.rewire_radius_max_m
    step = st.step_size_m
    gx, gy = float(goal[0]), float(goal[1])
    tol2 = st.goal_tolerance_m ** 2

    band = compute_band(world, start, goal, st.delta_s_m, st.band_extra_steps) if st.use_band else None
    widenings = 0
    last_widen = 0

    def try_goal(k: int) -> None:
        dx, dy = X[k, 0] - gx, X[k, 1] - gy
        d2 = dx * dx + dy * dy
        if d2 <= tol2 and world.segment_free(X[k], goal):
            goal_nodes.append(k)
            goal_dists.append(math.sqrt(d2))

    if float(np.hypot(*(start - goal))) == 0.0:
        goal_nodes.append(0)
        goal_dists.append(0.0)
    else:
        try_goal(0)
    first_it = 0 if goal_nodes else -1
    first_len = float(cost[0] + goal_dists[0]) if goal_nodes else float("nan")

    chunk = 1024
    rnd = rng.random((chunk, 3))
    ri = 0
    it = 0
    budget = st.time_budget_s
    timed_out = False
    while it < st.max_iterations:
        if first_it >= 0 and it - first_it >= st.refine_iterations:
            break
        if budget > 0.0 and (it & 31) == 0 and time.perf_counter() - t_start > budget:
            timed_out = True
            break
        it += 1
        if ri >= chunk:
            rnd = rng.random((chunk, 3))
            ri = 0
        r0, r1, r2 = rnd[ri]
        ri += 1
        # ---- sample
        if r0 < st.goal_bias:
            sx, sy = gx, gy
        elif band is not None and (st.band_sample_fraction >= 1.0
                                   or (r0 - st.goal_bias) < st.band_sample_fraction * (1.0 - st.goal_bias)):
            if first_it < 0 and it - last_widen > st.band_patience_iterations:
                band = band.widened(st.band_growth)
                widenings += 1
                last_widen = it
            s = band.s_min + r1 * (band.s_max - band.s_min)
            t = -band.t_minus + r2 * (band.t_plus + band.t_minus)
            sx = band.origin[0] + s * band.u[0] + t * band.v[0]
            sy = band.origin[1] + s * band.u[1] + t * band.v[1]
            tries = 0
            while not (x_min <= sx <= x_max and y_min <= sy <= y_max) and tries < 16:
                # outside the area: draw again inside the band (counted as the same iteration)
                r1, r2 = rng.random(2)
                s = band.s_min + r1 * (band.s_max - band.s_min)
                t = -band.t_minus + r2 * (band.t_plus + band.t_minus)
                sx = band.origin[0] + s * band.u[0] + t * band.v[0]
                sy = band.origin[1] + s * band.u[1] + t * band.v[1]
                tries += 1
        else:
            sx, sy = lo[0] + r1 * span[0], lo[1] + r2 * span[1]
        # ---- nearest
        dxs = X[:n, 0] - sx
        dys = X[:n, 1] - sy
        d2 = dxs * dxs + dys * dys
        i = int(np.argmin(d2))
        dist = math.sqrt(float(d2[i]))
        if dist < 1e-9:
            continue
        qx, qy = X[i, 0], X[i, 1]
        if st.use_apf:
            q = X[i]
            near_obs, _ = world.nearest_obstacle_points(q, st.rho0_m)
            dvec = apf.steer_direction(q, (sx, sy), goal, near_obs, zeta=st.zeta, eta=st.eta,
                                       rho0=st.rho0_m, weight=st.apf_weight, attract_floor=step)
            ux, uy = float(dvec[0]), float(dvec[1])
        else:
            ux, uy = (sx - qx) / dist, (sy - qy) / dist
        L = min(step, dist)
        new = np.array([qx + L * ux, qy + L * uy])
        if not world.segment_free(X[i], new):
            if not st.use_apf:
                continue
            # the field pushed into an obstacle: fall back to the unbiased direction
            new = np.array([qx + L * (sx - qx) / dist, qy + L * (sy - qy) / dist])
            if not world.segment_free(X[i], new):
                continue
        # ---- choose parent among the near nodes
        dxn = X[:n, 0] - new[0]
        dyn = X[:n, 1] - new[1]
        d2n = dxn * dxn + dyn * dyn
        r = min(gamma * math.sqrt(math.log(n + 1) / (n + 1)), rmax)
        near = np.flatnonzero(d2n <= r * r)
        if i not in near:
            near = np.append(near, i)
        nd = np.sqrt(d2n[near])
        free = world.segments_free(X[near], np.broadcast_to(new, (len(near), 2)))
        free[near == i] = True
        c = cost[near] + nd
        c_sel = np.where(free, c, np.inf)
        j = int(np.argmin(c_sel))
        p = int(near[j])
        k = n
        X[k] = new
        cost[k] = c_sel[j]
        parent[k] = p
        children[p].append(k)
        children.append([])
        n += 1
        # ---- rewire
        better = free & (cost[k] + nd < cost[near] - 1e-12)
        better[j] = False
        for m in near[better]:
            m = int(m)
            old = int(parent[m])
            children[old].remove(m)
            parent[m] = k
            children[k].append(m)
            nc = cost[k] + math.hypot(X[m, 0] - new[0], X[m, 1] - new[1])
            delta = cost[m] - nc
            cost[m] = nc
            stack = list(children[m])
            while stack:
                q_ = stack.pop()
                cost[q_] -= delta
                stack.extend(children[q_])
        had = bool(goal_nodes)
        try_goal(k)
        if not had and goal_nodes:
            first_it = it
            first_len = float(cost[goal_nodes[0]] + goal_dists[0])

    if not goal_nodes:
        if timed_out:
            return _fail(f"no path within the time budget {budget:.3f} s ({it} iterations)", t_start, it, n, band, widenings)
        return _fail(f"no path within {st.max_iterations} iterations", t_start, it, n, band, widenings)
    gn = np.asarray(goal_nodes)
    total = cost[gn] + np.asarray(goal_dists)
    best = int(gn[int(np.argmin(total))])
    chain = []
    k = best
    while k >= 0:
        chain.append(k)
        k = int(parent[k])
    path = X[chain[::-1]]
    if float(np.hypot(*(path[-1] - goal))) > 0.0:
        path = np.vstack([path, goal])
    keys_c: list[int] = []
    keys_p: list[int] = []
    if st.use_key_nodes and cleaning is not None and len(cleaning.xy):
        path, keys_c, keys_p = splice_key_nodes(world, path, cleaning, st.key_node_radius_m, 0.5 * step)
    if st.use_shortcut:
        path, kp = shortcut_path(world, path, tuple(keys_p))
        keys_p = list(kp)
    ok, why = world.path_is_free(path)
    if not ok:
        return _fail(f"internal: final exact collision check failed ({why})", t_start, it, n, band, widenings)
    key_times = ()
    if keys_p and cleaning is not None:
        s_path = _arc_lengths(path)
        key_times = tuple(float(cleaning.t0_s + s_path[pi] / cleaning.speed_mps) for pi in keys_p)
    return RrtResult(True, path, polyline_length(path), it, first_it, n, time.perf_counter() - t_start,
                     "", tuple(keys_c), tuple(keys_p), key_times, band, widenings, first_len)
