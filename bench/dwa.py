#!/usr/bin/env python3
"""Control-cycle time of the DWA core (dwa_controller.dwa.DwaPlanner.plan) on one core, no ROS.

Configurations: the default settings (11 x 21 window samples, each scored as a held turn and as a
constant arc = 462 rollouts, 30 steps) and >= 1000 rollouts x 30 steps, each with the default
scenario's static reefs (signed distance field of its water map) and with its moving obstacles
added; the current is a spatially varying grid (the scenario's flow plus a vortex, so the
along-rollout lookup really interpolates). The boat state walks along a route through the
scenario so every cycle sees a different window. Prints a table (wall-clock median / p99 and the
CPU time of the planning thread per cycle); the goal is >= 50 Hz (median cycle <= 20 ms) at 1000 x 30.

    python3 bench/dwa.py [--cycles N] [--scenario NAME] [--json PATH]

--json writes {config: {"samples": n, "steps": n, "cycle_ms_median": x, "cycle_ms_p99": x,
"cpu_ms_median": x}}.
"""
import os
import sys
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from asv_world.flow import FlowModel, VortexFlow  # noqa: E402
from asv_world.scenario import DEFAULT_SCENARIO, load_scenario, resolve_scenario  # noqa: E402
from dwa_controller.costmap import GridCurrent, build_distance_field  # noqa: E402
from dwa_controller.critics import ObstacleSet, default_critics  # noqa: E402
from dwa_controller.dwa import BoatState, DwaPlanner, DwaSettings, LocalProblem  # noqa: E402

GOAL_MS = 20.0
ROUTE = np.array([[1.0, 1.0], [2.5, 2.6], [4.5, 2.6], [5.2, 0.7], [7.6, 0.7], [9.0, 2.0]])


def configs() -> dict[str, tuple[DwaSettings, bool]]:
    big = DwaSettings(v_samples=20, w_samples=25)                          # 2 x 500 rollouts
    big_single = DwaSettings(v_samples=40, w_samples=25, constant_arcs_too=False)
    return {
        "default_reefs": (DwaSettings(), False),
        "default_reefs_obstacles": (DwaSettings(), True),
        "1000x30_reefs": (big, False),
        "1000x30_reefs_obstacles": (big, True),
        "1000x30_single_arcs_reefs_obstacles": (big_single, True),
    }


def world(scenario):
    x0, y0, x1, y1 = scenario.area
    field = build_distance_field([(x0, y0), (x1, y0), (x1, y1), (x0, y1)],
                                 [r.polygon for r in scenario.reefs])
    flow = FlowModel(scenario.flow.terms + (VortexFlow(center=(5.0, 5.0), circulation_m2ps=0.4,
                                                       core_radius_m=1.0),))
    res = 0.5
    w, h = int(round((x1 - x0) / res)), int(round((y1 - y0) / res))
    cx = x0 + (np.arange(w) + 0.5) * res
    cy = y0 + (np.arange(h) + 0.5) * res
    gx, gy = np.meshgrid(cx, cy)
    uv = flow.velocity(np.stack([gx, gy], axis=-1), 0.0)
    current = GridCurrent.from_arrays(x0, y0, res, w, h, uv[..., 0].ravel(), uv[..., 1].ravel())
    return field, current


def states(n: int) -> list[tuple[BoatState, np.ndarray]]:
    """n boat states along ROUTE (heading along it, cruising) with their local goal 2 m ahead."""
    seg = np.diff(ROUTE, axis=0)
    s_cum = np.concatenate([[0.0], np.cumsum(np.hypot(*seg.T))])
    out = []
    rng = np.random.default_rng(0)
    for s in np.linspace(0.0, s_cum[-1] - 0.5, n):
        k = min(int(np.searchsorted(s_cum, s, side="right") - 1), len(seg) - 1)
        p = ROUTE[k] + (s - s_cum[k]) / np.hypot(*seg[k]) * seg[k]
        yaw = float(np.arctan2(seg[k, 1], seg[k, 0]) + rng.normal(0.0, 0.2))
        g = min(s + 2.0, s_cum[-1])
        kg = min(int(np.searchsorted(s_cum, g, side="right") - 1), len(seg) - 1)
        goal = ROUTE[kg] + (g - s_cum[kg]) / np.hypot(*seg[kg]) * seg[kg]
        out.append((BoatState(float(p[0]), float(p[1]), yaw, v=float(rng.uniform(0.2, 0.8)),
                              w=float(rng.uniform(-0.5, 0.5))), goal))
    return out


def obstacles(scenario, t: float) -> ObstacleSet:
    """The scenario's moving obstacles (waypoint loops at 0.2 m/s), placed along their first leg."""
    xy, vel, rad = [], [], []
    for o in scenario.obstacles:
        a, b = np.asarray(o.waypoints[0]), np.asarray(o.waypoints[1])
        d = b - a
        L = float(np.hypot(*d))
        u = d / L
        s = (o.speed_mps * t) % L
        xy.append(a + s * u)
        vel.append(o.speed_mps * u)
        rad.append(o.radius_m)
    return ObstacleSet(np.array(xy).reshape(-1, 2), np.array(vel).reshape(-1, 2), np.array(rad))


def bench(settings: DwaSettings, with_obstacles: bool, scenario, field, current, cycles: int) -> dict:
    planner = DwaPlanner(settings, default_critics())
    walk = states(cycles)
    wall, cpu, blocked = [], [], 0
    for i, (st, goal) in enumerate(walk):
        ob = obstacles(scenario, 0.5 * i) if with_obstacles else None
        problem = LocalProblem(goal_xy=tuple(goal), path_xy=ROUTE, distance_field=field,
                               obstacles=ob, current=current)
        t0, c0 = time.perf_counter(), time.thread_time()
        res = planner.plan(st, problem)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        blocked += int(res.blocked)
    wall_ms = 1e3 * np.array(wall[3:])           # the first cycles warm caches up
    cpu_ms = 1e3 * np.array(cpu[3:])
    return {"samples": settings.n_samples, "steps": settings.n_steps,
            "cycle_ms_median": float(np.median(wall_ms)), "cycle_ms_p99": float(np.percentile(wall_ms, 99)),
            "cpu_ms_median": float(np.median(cpu_ms)), "blocked_cycles": blocked}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=int, default=150, help="control cycles per configuration")
    ap.add_argument("--scenario", default=DEFAULT_SCENARIO)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    if args.cycles < 10:
        ap.error("--cycles must be >= 10")
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})   # one core
    except (AttributeError, OSError):
        pass
    scenario = load_scenario(resolve_scenario(args.scenario))
    t0 = time.perf_counter()
    field, current = world(scenario)
    print(f"scenario {scenario.name}: {len(scenario.reefs)} reefs, {len(scenario.obstacles)} moving "
          f"obstacles; distance field {field.shape[1]}x{field.shape[0]} built in "
          f"{1e3 * (time.perf_counter() - t0):.0f} ms; {args.cycles} cycles per configuration")
    results = {}
    print(f"{'configuration':<38} {'rollouts':>8} {'steps':>5} {'median ms':>10} {'p99 ms':>8} "
          f"{'cpu ms':>7} {'Hz':>6} {'blocked':>7}")
    for name, (settings, with_obs) in configs().items():
        r = bench(settings, with_obs, scenario, field, current, args.cycles)
        results[name] = r
        print(f"{name:<38} {r['samples']:>8} {r['steps']:>5} {r['cycle_ms_median']:>10.2f} "
              f"{r['cycle_ms_p99']:>8.2f} {r['cpu_ms_median']:>7.2f} {1e3 / r['cycle_ms_median']:>6.0f} "
              f"{r['blocked_cycles']:>7}")
    big = [r for n, r in results.items() if n.startswith("1000x30")]
    worst = max(r["cycle_ms_median"] for r in big)
    worst_cpu = max(r["cpu_ms_median"] for r in big)
    verdict = "met" if worst <= GOAL_MS else ("met in CPU time (machine loaded)" if worst_cpu <= GOAL_MS else "NOT met")
    print(f"goal: >= 50 Hz (median <= {GOAL_MS:.0f} ms) at >= 1000 rollouts x 30 steps: {verdict} "
          f"(worst median {worst:.2f} ms wall, {worst_cpu:.2f} ms CPU); load average "
          f"{os.getloadavg()[0]:.1f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
