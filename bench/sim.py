#!/usr/bin/env python3
"""Physics speed of the simulator: World.step on one core, no ROS, no MAVLink.

Drives the boat with a fixed controller (steer at the final target at 0.6 m/s through the water)
for N steps and prints steps per second and the achieved real-time factor (sim s per wall s).
Goal: >= 50x real time.

    python3 bench/sim.py [--scenario NAME_OR_PATH] [--steps N] [--repeats R] [--json PATH]
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

from asv_world.scenario import DEFAULT_SCENARIO, load_scenario, resolve_scenario  # noqa: E402
from asv_sim.world import World  # noqa: E402

GOAL_RTF = 50.0


def run_once(scenario, steps: int, seed: int) -> tuple[float, World]:
    world = World(scenario, seed=seed)
    tx, ty = scenario.final_target
    t0 = time.perf_counter()
    for _ in range(steps):
        s = world.boat.state
        err = (math.atan2(ty - s.y, tx - s.x) - s.yaw + math.pi) % (2.0 * math.pi) - math.pi
        world.set_command(0.6, 2.0 * err)
        world.step()
    return time.perf_counter() - t0, world


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=DEFAULT_SCENARIO, help="scenario name or YAML path")
    ap.add_argument("--steps", type=int, default=6000, help="physics steps per repeat")
    ap.add_argument("--repeats", type=int, default=3, help="repeats (best is reported)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="write {steps_per_s, realtime_factor} here")
    a = ap.parse_args()
    scenario = load_scenario(resolve_scenario(a.scenario))
    rows = []
    for k in range(a.repeats):
        wall, world = run_once(scenario, a.steps, a.seed)
        rows.append((k, wall, a.steps / wall, a.steps * world.dt_s / wall, world))
    best = max(rows, key=lambda r: r[2])
    w = best[4]
    print(f"scenario {scenario.name}: {w.total} floaters, {len(scenario.reefs)} reefs, "
          f"{len(scenario.obstacles)} obstacles, flow {scenario.flow.describe()}, dt {w.dt_s} s, {a.steps} steps")
    print(f"{'run':>3} {'wall s':>8} {'steps/s':>10} {'RTF':>9}")
    for k, wall, sps, rtf, _ in rows:
        print(f"{k:>3} {wall:8.3f} {sps:10.0f} {rtf:8.0f}x")
    ms = w.mission()
    print(f"best: {best[2]:.0f} steps/s = {best[3]:.0f}x real time (goal >= {GOAL_RTF:.0f}x): "
          f"{'OK' if best[3] >= GOAL_RTF else 'BELOW GOAL'}")
    print(f"end of the last best run: sim t {w.t_s:.1f} s, collected {ms.collected}, lost {ms.lost}, "
          f"collisions {ms.collisions}, state {ms.state}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"steps_per_s": best[2], "realtime_factor": best[3]}))
    return 0 if best[3] >= GOAL_RTF else 1


if __name__ == "__main__":
    sys.exit(main())
