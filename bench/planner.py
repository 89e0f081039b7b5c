"""Global planner benchmark: single legs (traditional vs improved RRT*, ablations, optimum, OMPL
peers) and whole-mission plans (order + every leg + checks, as the node plans).

    python3 bench/planner.py [--sections legs,missions] [--seeds 100] [--maps paper,channel,lake]
                             [--ompl-runs 20] [--plans 12] [--mission-maps all] [--json out.json]

Section ``legs``:

Maps (start -> final target of each scenario file, no cleaning points):
  paper   bringup/scenarios/uniform_0p10.yaml   10 m x 10 m, 5 reefs, (1, 1) -> (9, 2)
  channel bringup/scenarios/bench_channel.yaml  40 m x 20 m zig-zag channel, (1, 5) -> (39, 5)
  lake    bringup/scenarios/bench_lake.yaml     1 km x 1 km, 30 islands, (50, 50) -> (950, 950)

Per map the lengths scale with the map: step s = 0.5 / 1 / 20 m, goal tolerance and delta_s = s,
rewire radius cap 3 s, rho0 = clearance + 2 s; zeta = eta = 1, apf_weight = 1 (the defaults);
50000 iterations max (paper) and a 10 s wall budget per run, 500 refinement iterations after the
first solution, the same for every variant. Clearance 0.75 m (hull 0.25 + margin 0.5) everywhere.

Variants: rrt_star (no improvement), improved (band + APF + shortcut; key nodes need cleaning
points, which these start-goal runs do not have, so that switch is inert here), and ablations
"improved minus one switch": improved-band, improved-apf, improved-shortcut.
Every path is checked collision-free with exact geometry (CollisionWorld.path_is_free) and its
length compared with the visibility-graph optimum on the same buffered obstacles.

OMPL (when `import ompl` works): RRTstar and InformedRRTstar on the same maps (same bounds,
validity = CollisionWorld, straight-motion check = CollisionWorld.segments_free, range = s, goal
threshold = s) with the time budget = the median wall time of our improved variant on that map;
--ompl-runs seeds each. Their length includes the straight last bit to the goal.

Medians over the runs that solved.

Section ``missions``: ``plan_mission`` exactly as the global planner node calls it (its settings:
the dataclass defaults with the overrides of bringup/config/global_planner.yaml, variant improved,
the orchestrator's boat values from the scenario, the RRT seed advancing with the plan number),
on the 8 paper scenarios (bringup/scenarios/*.yaml without the bench_* and harbour* maps), on
``harbour``, a 20 m x 12 m harbour defined here (two piers from the banks, a breakwater, a rock; 7
floaters; a slow eastward current with a tidal swing), and on the harbour scenarios of
bringup/scenarios (harbour*.yaml: maps the planner was not tuned on). --plans plans per map, each a different moment of a
mission: the floaters drifted with the scenario's true current for 8 s per plan (those that left
the water dropped, and some collected: up to half of them by the last plan), their predictions
integrated with the same current over 120 s at 1 s (RK4, covariance growing with time, as the
predictor publishes them), the boat at the start for the first plan, else at a seeded free point
(every fourth one inside the safety margin: the start escape), heading and yaw rate seeded, moving
at the cruise speed, a lead time of 0.5-1.5 s; the target the previous plan headed for is
``prefer_first``; the segment's final target. Timed with the thread's CPU time around the call
(one core), each plan made --repeat times (it must come out the same each time) and its least time
counted: on a shared machine that is the one least disturbed. The map's own caches (visibility
graph, clearance grid) are built with the map, as the node builds them when a water map arrives;
what a plan's points see is forgotten before each repetition. Leg quality: leg/opt over every
successful leg without key nodes; "searched" over those the RRT searched for (not the straight
ones, nor those along the graph's path: "legs (graph)" counts them, the plan's RRT iteration
budget spent or the RRT without a solution), each against the visibility-graph optimum between
its ends. Per map: median / p95 / max of the CPU time.

Progress goes to stderr; tables to stdout.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import shapely  # noqa: E402
import yaml  # noqa: E402

from asv_world.scenario import load_scenario, parse_scenario  # noqa: E402
from drift_predictor.query import PredictionQuery, TrackPrediction  # noqa: E402
from global_planner.collision import CollisionSettings, CollisionWorld  # noqa: E402
from global_planner.node import PlannerNodeSettings  # noqa: E402
from global_planner.ordering import OrderSettings  # noqa: E402
from global_planner.planner import BoatMotion, PlanRequest, heading_target, plan_mission  # noqa: E402
from global_planner.rrt import RrtSettings, plan_rrt  # noqa: E402
from global_planner.visibility import VisibilityGraph  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MAPS = {"paper": ("uniform_0p10", 0.5), "channel": ("bench_channel", 1.0), "lake": ("bench_lake", 20.0)}
VARIANTS = {
    "rrt_star": ("rrt_star", {}),
    "improved": ("improved", {}),
    "improved-band": ("improved", {"use_band": False}),
    "improved-apf": ("improved", {"use_apf": False}),
    "improved-shortcut": ("improved", {"use_shortcut": False}),
}
TIME_BUDGET_S = 10.0     # per run: a run that has not solved by then counts as unsolved
PAPER_CLAIMS = {"iterations": 66.6, "path_length": 9.1, "nodes": 33.3}    # % fewer than RRT*, section 3.2.2


def map_settings(step: float, clearance: float) -> dict:
    return dict(step_size_m=step, goal_tolerance_m=step, rewire_radius_max_m=3.0 * step, delta_s_m=step,
                rho0_m=clearance + 2.0 * step, max_iterations=50000, refine_iterations=500,
                time_budget_s=TIME_BUDGET_S)


def progress(msg: str) -> None:
    sys.stderr.write(msg + "\n")
    sys.stderr.flush()


def median(xs) -> float:
    return float(np.median(xs)) if len(xs) else math.nan


def run_ours(world, start, goal, base: dict, variant: str, overrides: dict, seeds: int, opt: float) -> dict:
    rows = []
    for seed in range(seeds):
        st = RrtSettings.for_variant(variant, **base, seed=seed, **overrides)
        r = plan_rrt(world, start, goal, st)
        if r.success:
            check = world.path_is_free(r.path)
            if not check.ok:
                raise SystemExit(f"BUG: returned path not collision-free: {check.reason}")
        rows.append(r)
    good = [r for r in rows if r.success]
    return {"runs": len(rows), "solved": len(good),
            "iterations_median": median([r.iterations_to_first_solution for r in good]),
            "path_length_median": median([r.length_m for r in good]),
            "nodes_median": median([r.node_count for r in good]),
            "waypoints_median": median([r.waypoint_count for r in good]),
            "wall_ms_median": median([1e3 * r.wall_time_s for r in good]),
            "length_ratio_to_optimal_median": median([r.length_m / opt for r in good])}


def ompl_available():
    try:
        from ompl import base, geometric, util  # noqa: F401
        return True
    except ImportError:
        return False


def run_ompl(world, start, goal, step: float, planner: str, budget_s: float, runs: int, opt: float) -> dict:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou
    ou.setLogLevel(ou.LOG_NONE)
    x0, y0, x1, y1 = world.bounds
    rows = []
    for seed in range(runs):
        ou.RNG.setSeed(seed + 1)   # OMPL only honours the first seed set in a process: runs differ by RNG state
        space = ob.RealVectorStateSpace(2)
        b = ob.RealVectorBounds(2)
        b.setLow(0, x0), b.setHigh(0, x1), b.setLow(1, y0), b.setHigh(1, y1)
        space.setBounds(b)
        si = ob.SpaceInformation(space)

        class Valid(ob.StateValidityChecker):
            def isValid(self, s):
                return world.point_free((s[0], s[1]))

        class Motion(ob.MotionValidator):
            def checkMotion(self, s1, s2, *rest):
                return world.segment_free((s1[0], s1[1]), (s2[0], s2[1]))

        sv, mv = Valid(si), Motion(si)
        si.setStateValidityChecker(sv)
        si.setMotionValidator(mv)
        si.setup()
        pdef = ob.ProblemDefinition(si)
        s, g = space.allocState(), space.allocState()
        s[0], s[1], g[0], g[1] = float(start[0]), float(start[1]), float(goal[0]), float(goal[1])
        pdef.setStartAndGoalStates(s, g, step)
        pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        p = getattr(og, planner)(si)
        p.setProblemDefinition(pdef)
        p.setRange(step)
        p.setup()
        t = time.perf_counter()
        p.solve(budget_s)
        wall = time.perf_counter() - t
        if not pdef.hasExactSolution():
            rows.append(None)
            continue
        path = pdef.getSolutionPath()
        n = path.getStateCount()
        pts = np.array([[path.getState(i)[0], path.getState(i)[1]] for i in range(n)])
        if not np.allclose(pts[-1], goal):
            pts = np.vstack([pts, goal])
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        pd = ob.PlannerData(si)
        p.getPlannerData(pd)
        rows.append({"length": length, "nodes": pd.numVertices(), "iterations": p.numIterations(), "wall": wall,
                     "free": world.path_is_free(pts).ok})
    good = [r for r in rows if r is not None]
    return {"runs": len(rows), "solved": len(good), "iterations_median": median([r["iterations"] for r in good]),
            "path_length_median": median([r["length"] for r in good]),
            "nodes_median": median([r["nodes"] for r in good]), "waypoints_median": math.nan,
            "wall_ms_median": median([1e3 * r["wall"] for r in good]),
            "length_ratio_to_optimal_median": median([r["length"] / opt for r in good]),
            "collision_free": all(r["free"] for r in good), "budget_s": budget_s}


# ------------------------------------------------------------------ whole-mission plans
SCENARIO_DIR = REPO / "bringup" / "scenarios"
PAPER_SCENARIOS = tuple(sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml") if not p.stem.startswith(("bench_", "harbour"))))
HARBOUR_SCENARIOS = tuple(sorted(p.stem for p in SCENARIO_DIR.glob("harbour*.yaml")))   # maps not tuned on
HARBOUR = {
    "name": "harbour",
    "description": "bench: 20 m x 12 m harbour, two piers from the banks, a breakwater, a rock; 7 floaters; "
                   "eastward current 0.05 m/s with a tidal swing",
    "area": {"x_min": 0.0, "y_min": 0.0, "x_max": 20.0, "y_max": 12.0},
    "reefs": [
        {"name": "pier_west", "polygon": [[5.0, 0.0], [6.0, 0.0], [6.0, 5.0], [5.0, 5.0]]},
        {"name": "pier_east", "polygon": [[12.0, 6.5], [13.0, 6.5], [13.0, 12.0], [12.0, 12.0]]},
        {"name": "breakwater", "polygon": [[14.5, 3.0], [18.5, 2.2], [18.8, 3.2], [14.8, 4.0]]},
        {"name": "rock", "polygon": [[9.4, 8.0], [8.95, 8.78], [8.05, 8.78], [7.6, 8.0], [8.05, 7.22], [8.95, 7.22]]},
    ],
    "boat": {"start": {"x": 1.5, "y": 1.5, "yaw_deg": 45.0}, "max_speed_mps": 0.8, "max_accel_mps2": 0.8,
             "hull_radius_m": 0.25, "capture_radius_m": 0.35},
    "mission": {"final_target": [18.5, 10.5], "arrive_radius_m": 0.4, "timeout_s": 400.0},
    "floaters": {"positions": [[3.0, 6.0], [7.5, 2.5], [9.5, 5.5], [10.5, 9.5], [15.0, 6.0], [17.5, 8.5],
                               [16.5, 1.2]]},
    "flow": [{"type": "uniform", "velocity_mps": [0.05, 0.0]},
             {"type": "periodic", "amplitude_mps": [0.0, 0.03], "period_s": 90.0}],
}
MISSION_MAPS = (*PAPER_SCENARIOS, "harbour", *HARBOUR_SCENARIOS)
MOMENT_STEP_S = 8.0          # plan k is made at t = k * 8 s of drift
PREDICTION_HORIZON_S = 120.0
PREDICTION_STEP_S = 1.0


def mission_scenario(name: str):
    if name == "harbour":
        return parse_scenario(HARBOUR, file="bench/planner.py:HARBOUR", name="harbour")
    return load_scenario(SCENARIO_DIR / f"{name}.yaml")


def node_config(sc):
    """The node's settings as it runs on this scenario: dataclass defaults, the overrides of
    bringup/config/global_planner.yaml, the orchestrator's boat values."""
    doc = yaml.safe_load((REPO / "bringup" / "config" / "global_planner.yaml").read_text()) or {}
    params = doc.get("global_planner", {}).get("ros__parameters", {}) or {}

    def pick(cls):
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in params.items() if k in names})
    node = dataclasses.replace(pick(PlannerNodeSettings), hull_radius_m=sc.hull_radius_m,
                               capture_radius_m=sc.capture_radius_m, boat_speed_mps=sc.max_speed_mps)
    return node, pick(RrtSettings), pick(OrderSettings)


def drifted(sc, world: CollisionWorld, t_s: float) -> dict[int, np.ndarray]:
    """Floater id -> true position after t_s of drift (RK4 at the prediction step), for those
    still in the water (inside the area, outside every reef)."""
    xy = np.array(sc.floaters, dtype=float).reshape(-1, 2)
    t = 0.0
    while t < t_s - 1e-9:
        h = min(PREDICTION_STEP_S, t_s - t)
        xy = sc.flow.advect_rk4(xy, t, h)
        t += h
    wet = [world.boundary.contains(shapely.Point(p)) and not any(r.contains(shapely.Point(p)) for r in world.reefs)
           for p in xy]
    return {i: xy[i] for i in range(len(xy)) if wet[i]}


def drift_query(sc, floaters: dict[int, np.ndarray], t0_s: float) -> PredictionQuery | None:
    """Predictions as the predictor publishes them: the current integrated over the horizon (RK4),
    the covariance growing with the lead time; None without floaters."""
    ids = sorted(floaters)
    if not ids:
        return None
    times = t0_s + np.arange(0.0, PREDICTION_HORIZON_S + 1e-9, PREDICTION_STEP_S)
    traj = np.empty((len(times), len(ids), 2))
    traj[0] = [floaters[i] for i in ids]
    for k in range(len(times) - 1):
        traj[k + 1] = sc.flow.advect_rk4(traj[k], float(times[k]), PREDICTION_STEP_S)
    tau = times - t0_s
    var = 0.05 ** 2 + 0.006 ** 2 * tau + (0.01 * tau) ** 2
    cov = var[:, None, None] * np.eye(2)
    return PredictionQuery(TrackPrediction(tid, times, traj[:, j], cov) for j, tid in enumerate(ids))


def margin_point(world: CollisionWorld, rng) -> np.ndarray:
    """A point inside the safety margin of a reef or the bank but clear of the hull (where a boat
    that caught a floater near a reef plans from)."""
    hull = world.settings.hull_radius_m
    inner = world.boundary.buffer(-(hull + 0.05))
    x0, y0, x1, y1 = world.bounds
    for _ in range(100000):
        p = rng.uniform((x0, y0), (x1, y1))
        pt = shapely.Point(p)
        if world.point_free(p) or not inner.contains(pt):
            continue
        if all(r.distance(pt) >= hull + 0.05 for r in world.reefs):
            return p
    raise RuntimeError("no point inside the safety margin found")


def free_point(world: CollisionWorld, rng) -> np.ndarray:
    x0, y0, x1, y1 = world.bounds
    while True:
        p = rng.uniform((x0, y0), (x1, y1))
        if world.point_free(p):
            return p


def mission_cases(sc, world: CollisionWorld, node: PlannerNodeSettings, plans: int, map_index: int):
    """(k, t [s], boat xy, BoatMotion, floaters {id: xy}, final target) for each plan."""
    finals = [np.asarray(s.final_target, dtype=float) for s in sc.segments]
    cruise = node.cruise_speed_mps
    for k in range(plans):
        rng = np.random.default_rng([map_index, k])
        t = MOMENT_STEP_S * k
        floaters = drifted(sc, world, t)
        n_gone = (k * len(sc.floaters)) // (2 * plans)
        for tid in rng.permutation(sorted(floaters))[:n_gone]:
            floaters.pop(int(tid))
        if k == 0:
            boat, yaw, speed = np.asarray(sc.start_xy, dtype=float), sc.start_yaw_rad, 0.0
        else:
            boat = margin_point(world, rng) if k % 4 == 3 else free_point(world, rng)
            yaw, speed = float(rng.uniform(-math.pi, math.pi)), cruise
        motion = BoatMotion(yaw, (speed * math.cos(yaw), speed * math.sin(yaw)),
                            float(rng.uniform(-0.3, 0.3)) if k else 0.0,
                            lead_time_s=min(float(rng.uniform(0.5, 1.5)) if k else 0.0, node.start_lead_max_s),
                            turn_rate_radps=node.turn_rate_radps)
        final = finals[min(len(finals) - 1, (k * len(finals)) // plans)]
        yield k, t, boat, motion, floaters, final


def node_plan(world, vis, node: PlannerNodeSettings, rrt_base: RrtSettings, order: OrderSettings,
              boat, t_s: float, final, query, ids: list[int], previous, motion: BoatMotion, plan_id: int):
    """GlobalPlannerNode._make_plan's call of plan_mission (the bench has no moving obstacles: no traffic)."""
    rrt = rrt_base if node.variant == "custom" else RrtSettings.for_variant(node.variant, base=rrt_base)
    rrt = dataclasses.replace(rrt, seed=(rrt_base.seed + plan_id) % (2**31))
    heading = heading_target(previous, ids)
    return plan_mission(PlanRequest(world, np.array(boat), t_s, final, query if ids else None, rrt, node.cruise_speed_mps,
                                    vis=vis, track_ids=list(ids), order=order,
                                    allow_start_escape=node.allow_start_escape,
                                    reach_tolerance_m=node.reach_tolerance_m,
                                    prefer_first=heading.track_id if heading is not None else None,
                                    prefer_first_xy=heading.xy if heading is not None else None,
                                    sprint_speed_mps=node.sprint_speed_mps, motion=motion))


def leg_ratios(vis: VisibilityGraph, plan, searched: bool = False) -> list[float]:
    """Length / visibility-graph optimum of each successful leg without key nodes (searched: only
    those the RRT searched for, not the straight ones nor those along the graph's path)."""
    out = []
    for leg in plan.legs:
        if not leg.success or leg.key_points or len(leg.path) < 2:
            continue
        if searched and (leg.iterations == 0 or leg.failure_reason):
            continue
        opt = vis.shortest_path(leg.path[0], leg.path[-1]).length_m
        if math.isfinite(opt) and opt > 1e-6:
            out.append(leg.length_m / opt)
    return out


def graph_legs(plan) -> int:
    """Legs along the visibility graph's path (the plan's RRT budget spent, or the RRT found nothing)."""
    return sum(1 for leg in plan.legs if leg.success and "visibility-graph path" in leg.failure_reason)


def pct(xs, q: float) -> float:
    return float(np.percentile(xs, q)) if len(xs) else math.nan


def run_missions(name: str, map_index: int, plans: int, repeat: int = 1) -> dict:
    sc = mission_scenario(name)
    node, rrt_base, order = node_config(sc)
    world = CollisionWorld.from_scenario(sc, CollisionSettings(hull_radius_m=node.hull_radius_m,
                                                              safety_margin_m=node.safety_margin_m))
    t = time.thread_time()
    vis = VisibilityGraph(world)
    world.clearance_grid                   # the map's own caches, built when the map arrives
    vis_cpu = time.thread_time() - t
    rows, previous = [], None
    for k, t_s, boat, motion, floaters, final in mission_cases(sc, world, node, plans, map_index):
        query = drift_query(sc, floaters, t_s)
        ids = sorted(floaters)
        cpu = wall = math.inf
        plan = None
        for _ in range(repeat):            # the same plan again: the quickest is the least disturbed
            vis.forget_points()            # no help from the repetition before
            c0, w0 = time.thread_time(), time.perf_counter()
            again = node_plan(world, vis, node, rrt_base, order, boat, t_s, final, query, ids, previous, motion, k)
            cpu, wall = min(cpu, time.thread_time() - c0), min(wall, time.perf_counter() - w0)
            if plan is not None and not (np.array_equal(again.path, plan.path) and again.iterations == plan.iterations):
                raise SystemExit(f"BUG: the same request gave another plan ({name}, plan {k})")
            plan = again
        if plan.success:
            previous = plan
        rows.append({"plan": k, "t_s": t_s, "targets": len(ids), "success": plan.success,
                     "planned": plan.planned_count if plan.success else 0, "cpu_ms": 1e3 * cpu, "wall_ms": 1e3 * wall,
                     "length_m": plan.length_m if plan.success else math.nan, "legs": len(plan.legs),
                     "escaped": plan.start_escaped, "sprinted": plan.sprinted, "leg_ratios": leg_ratios(vis, plan),
                     "searched_leg_ratios": leg_ratios(vis, plan, searched=True), "graph_legs": graph_legs(plan),
                     "iterations": plan.iterations, "failure": plan.failure_reason})
        progress(f"[missions {name}] plan {k}: {len(ids)} targets, {'ok' if plan.success else 'FAILED'} "
                 f"{rows[-1]['planned']} planned, {rows[-1]['cpu_ms']:.0f} ms cpu"
                 + (f" ({plan.failure_reason})" if not plan.success else ""))
    cpu = [r["cpu_ms"] for r in rows]
    ratios = [x for r in rows for x in r["leg_ratios"]]
    searched = [x for r in rows for x in r["searched_leg_ratios"]]
    return {"plans": len(rows), "succeeded": sum(r["success"] for r in rows),
            "targets": sum(r["targets"] for r in rows), "planned": sum(r["planned"] for r in rows),
            "cpu_ms_median": median(cpu), "cpu_ms_p95": pct(cpu, 95.0), "cpu_ms_max": max(cpu),
            "wall_ms_median": median([r["wall_ms"] for r in rows]),
            "legs": sum(r["legs"] for r in rows), "graph_legs": sum(r["graph_legs"] for r in rows),
            "leg_ratio_median": median(ratios), "leg_ratio_max": max(ratios) if ratios else math.nan,
            "searched_leg_ratio_median": median(searched), "searched_leg_ratio_p95": pct(searched, 95.0),
            "legs_compared": len(ratios), "visibility_graph_cpu_ms": 1e3 * vis_cpu, "rows": rows}


def print_missions(results: dict) -> None:
    print("\n== whole-mission plans (plan_mission as the node calls it; CPU time of the thread, ms) ==")
    print(f"{'map':14s} {'plans':>6s} {'ok':>4s} {'planned':>9s} {'median':>8s} {'p95':>8s} {'max':>8s} "
          f"{'leg/opt med':>12s} {'leg/opt max':>12s} {'searched med/p95':>17s} {'legs (graph)':>13s}")
    for name, r in results.items():
        print(f"{name:14s} {r['plans']:>6d} {r['succeeded']:>4d} {r['planned']:>4d}/{r['targets']:<4d} "
              f"{fmt(r['cpu_ms_median'], 0):>8s} {fmt(r['cpu_ms_p95'], 0):>8s} {fmt(r['cpu_ms_max'], 0):>8s} "
              f"{fmt(r['leg_ratio_median'], 3):>12s} {fmt(r['leg_ratio_max'], 3):>12s} "
              f"{fmt(r.get('searched_leg_ratio_median'), 3):>8s}/{fmt(r.get('searched_leg_ratio_p95'), 3):<8s} "
              f"{r.get('legs', 0):>6d} ({r.get('graph_legs', 0)})")
    paper = [x["cpu_ms"] for n, r in results.items() if n in PAPER_SCENARIOS for x in r["rows"]]
    if paper:
        print(f"{'paper maps':14s} {len(paper):>6d} {'':>4s} {'':>9s} {fmt(median(paper), 0):>8s} "
              f"{fmt(pct(paper, 95.0), 0):>8s} {fmt(max(paper), 0):>8s}")


def fmt(v, nd=1) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def run_legs(maps: list[str], seeds: int, ompl_runs: int) -> dict:
    have_ompl = ompl_runs > 0 and ompl_available()
    results: dict = {}
    for m in maps:
        scen, step = MAPS[m]
        sc = load_scenario(SCENARIO_DIR / f"{scen}.yaml")
        world = CollisionWorld.from_scenario(sc, CollisionSettings(hull_radius_m=0.25, safety_margin_m=0.5))
        t = time.perf_counter()
        opt = VisibilityGraph(world).shortest_path(sc.start_xy, sc.final_target).length_m
        progress(f"[{m}] {world.describe()}; visibility-graph optimum {opt:.3f} m ({time.perf_counter() - t:.1f} s)")
        base = map_settings(step, world.clearance_m)
        results[m] = {}
        for name, (variant, over) in VARIANTS.items():
            t = time.perf_counter()
            results[m][name] = run_ours(world, sc.start_xy, sc.final_target, base, variant, over, seeds, opt)
            progress(f"[{m}] {name}: {results[m][name]['solved']}/{seeds} solved in {time.perf_counter() - t:.1f} s")
        if have_ompl:
            budget = results[m]["improved"]["wall_ms_median"] / 1e3
            for planner in ("RRTstar", "InformedRRTstar"):
                t = time.perf_counter()
                results[m][f"ompl_{planner}"] = run_ompl(world, sc.start_xy, sc.final_target, step, planner, budget,
                                                         ompl_runs, opt)
                progress(f"[{m}] ompl {planner}: {time.perf_counter() - t:.1f} s")
        results[m]["_optimum_m"] = opt
    return results


def print_legs(results: dict) -> None:
    maps = list(results)
    head = f"{'variant':22s} {'solved':>8s} {'iter1st':>9s} {'length':>10s} {'/opt':>7s} {'nodes':>8s} {'waypts':>7s} {'wall ms':>9s}"
    for m in maps:
        print(f"\n== {m}: optimum {results[m]['_optimum_m']:.3f} m (visibility graph), step {MAPS[m][1]} m ==")
        print(head)
        for name, r in results[m].items():
            if name.startswith("_"):
                continue
            print(f"{name:22s} {r['solved']:>4d}/{r['runs']:<3d} {fmt(r['iterations_median'], 0):>9s} "
                  f"{fmt(r['path_length_median'], 3):>10s} {fmt(r['length_ratio_to_optimal_median'], 3):>7s} "
                  f"{fmt(r['nodes_median'], 0):>8s} {fmt(r['waypoints_median'], 0):>7s} {fmt(r['wall_ms_median'], 1):>9s}")
        if "ompl_RRTstar" in results[m]:
            print(f"(OMPL: time budget {results[m]['ompl_RRTstar']['budget_s'] * 1e3:.0f} ms = median wall time of improved; "
                  f"iterations = OMPL's total, not to the first solution)")
    print("\n== improved vs rrt_star: % fewer (medians); paper section 3.2.2 claims in brackets ==")
    print(f"{'map':10s} {'iterations':>18s} {'path length':>18s} {'tree nodes':>18s} {'path waypoints':>15s}")
    for m in maps:
        t, i = results[m]["rrt_star"], results[m]["improved"]
        red = lambda k: 100.0 * (1.0 - i[k] / t[k]) if t[k] else math.nan  # noqa: E731
        print(f"{m:10s} {fmt(red('iterations_median')):>9s} [{PAPER_CLAIMS['iterations']:>5.1f}]  "
              f"{fmt(red('path_length_median')):>9s} [{PAPER_CLAIMS['path_length']:>5.1f}]  "
              f"{fmt(red('nodes_median')):>9s} [{PAPER_CLAIMS['nodes']:>5.1f}]  {fmt(red('waypoints_median')):>14s}")


def _names(ap, text: str, allowed, what: str) -> list[str]:
    names = list(allowed) if text == "all" else [m.strip() for m in text.split(",") if m.strip()]
    for m in names:
        if m not in allowed:
            ap.error(f"unknown {what} {m!r} (choose from {', '.join(allowed)})")
    return names


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sections", default="legs,missions", help="comma-separated subset of legs,missions")
    ap.add_argument("--seeds", type=int, default=100, help="legs: seeds per map and variant (default 100)")
    ap.add_argument("--maps", default="paper,channel,lake", help="legs: comma-separated subset of paper,channel,lake")
    ap.add_argument("--ompl-runs", type=int, default=20, help="legs: runs per OMPL planner and map (0: skip OMPL)")
    ap.add_argument("--plans", type=int, default=12, help="missions: plans per map (default 12)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="missions: each plan made this often, its least CPU time counted (default 3)")
    ap.add_argument("--mission-maps", default="all",
                    help=f"missions: comma-separated subset of {','.join(MISSION_MAPS)} (default all)")
    ap.add_argument("--json", type=Path, default=None, help="write the results as JSON here")
    a = ap.parse_args()
    sections = _names(ap, a.sections, ("legs", "missions"), "section")
    maps = _names(ap, a.maps, tuple(MAPS), "map") if "legs" in sections else []
    mission_maps = _names(ap, a.mission_maps, MISSION_MAPS, "mission map") if "missions" in sections else []
    t_all = time.perf_counter()
    legs = run_legs(maps, a.seeds, a.ompl_runs) if maps else {}
    missions = {m: run_missions(m, MISSION_MAPS.index(m), a.plans, a.repeat) for m in mission_maps}
    progress(f"total {time.perf_counter() - t_all:.1f} s")
    if legs:
        print_legs(legs)
    if missions:
        print_missions(missions)
    if a.json:
        keys = ("runs", "solved", "iterations_median", "path_length_median", "nodes_median", "wall_ms_median",
                "length_ratio_to_optimal_median")
        out = {"legs": {m: {name: {k: r[k] for k in keys} for name, r in legs[m].items() if not name.startswith("_")}
                        for m in legs},
               "missions": missions}
        a.json.write_text(json.dumps(out, indent=2, allow_nan=True))
        progress(f"wrote {a.json}")
    sys.stdout.flush()
    sys.stderr.flush()
    return 0


if __name__ == "__main__":
    rc = main()
    if "ompl" in sys.modules:
        # the ompl 2.0 nanobind module reports "leaked instances" at interpreter exit; skip that noise
        os._exit(rc)
    sys.exit(rc)
