"""Global planner benchmark: traditional vs improved RRT*, ablations, optimum, OMPL peers.

    python3 bench/planner.py [--seeds 100] [--maps paper,channel,lake] [--ompl-runs 20] [--json out.json]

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

Medians over the runs that solved. Progress goes to stderr; tables to stdout.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from asv_sim.scenario import load_scenario  # noqa: E402
from global_planner.collision import CollisionSettings, CollisionWorld  # noqa: E402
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
            ok, why = world.path_is_free(r.path)
            if not ok:
                raise SystemExit(f"BUG: returned path not collision-free: {why}")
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
                     "free": world.path_is_free(pts)[0]})
    good = [r for r in rows if r is not None]
    return {"runs": len(rows), "solved": len(good), "iterations_median": median([r["iterations"] for r in good]),
            "path_length_median": median([r["length"] for r in good]),
            "nodes_median": median([r["nodes"] for r in good]), "waypoints_median": math.nan,
            "wall_ms_median": median([1e3 * r["wall"] for r in good]),
            "length_ratio_to_optimal_median": median([r["length"] / opt for r in good]),
            "collision_free": all(r["free"] for r in good), "budget_s": budget_s}


def fmt(v, nd=1) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=100, help="seeds per map and variant (default 100)")
    ap.add_argument("--maps", default="paper,channel,lake", help="comma-separated subset of paper,channel,lake")
    ap.add_argument("--ompl-runs", type=int, default=20, help="runs per OMPL planner and map (0: skip OMPL)")
    ap.add_argument("--json", type=Path, default=None, help="write the results as JSON here")
    a = ap.parse_args()
    maps = [m.strip() for m in a.maps.split(",") if m.strip()]
    for m in maps:
        if m not in MAPS:
            ap.error(f"unknown map {m!r} (choose from {', '.join(MAPS)})")
    have_ompl = a.ompl_runs > 0 and ompl_available()
    results: dict = {}
    t_all = time.perf_counter()
    for m in maps:
        scen, step = MAPS[m]
        sc = load_scenario(REPO / "bringup" / "scenarios" / f"{scen}.yaml")
        world = CollisionWorld.from_scenario(sc, CollisionSettings(hull_radius_m=0.25, safety_margin_m=0.5))
        t = time.perf_counter()
        opt, _ = VisibilityGraph(world).shortest_path(sc.start_xy, sc.final_target)
        progress(f"[{m}] {world.describe()}; visibility-graph optimum {opt:.3f} m ({time.perf_counter() - t:.1f} s)")
        base = map_settings(step, world.clearance_m)
        results[m] = {}
        for name, (variant, over) in VARIANTS.items():
            t = time.perf_counter()
            results[m][name] = run_ours(world, sc.start_xy, sc.final_target, base, variant, over, a.seeds, opt)
            progress(f"[{m}] {name}: {results[m][name]['solved']}/{a.seeds} solved in {time.perf_counter() - t:.1f} s")
        if have_ompl:
            budget = results[m]["improved"]["wall_ms_median"] / 1e3
            for planner in ("RRTstar", "InformedRRTstar"):
                t = time.perf_counter()
                results[m][f"ompl_{planner}"] = run_ompl(world, sc.start_xy, sc.final_target, step, planner, budget,
                                                         a.ompl_runs, opt)
                progress(f"[{m}] ompl {planner}: {time.perf_counter() - t:.1f} s")
        results[m]["_optimum_m"] = opt
    progress(f"total {time.perf_counter() - t_all:.1f} s")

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
        if have_ompl:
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
    if a.json:
        keys = ("runs", "solved", "iterations_median", "path_length_median", "nodes_median", "wall_ms_median",
                "length_ratio_to_optimal_median")
        out = {m: {name: {k: r[k] for k in keys} for name, r in results[m].items() if not name.startswith("_")}
               for m in maps}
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
