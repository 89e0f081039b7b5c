#!/usr/bin/env python3
"""Controller and planner on whole missions, without ROS: ``asv_bringup.closed_loop``.

The global planner's and the DWA controller's cores closed around the simulator in one process,
with perfect perception (true floater positions and velocities, true current) and planning that
costs no sim time -- so what fails here is the planner's or the controller's own doing. The whole
system with perception, prediction, MAVLink and real timing is ``bench/missions.py``.

Prints one row per scenario and seed (collected, lost, collisions, mission time, min clearances,
stuck recoveries, mean speed over ground) and a summary line; ``--json PATH`` writes the rows.

    python3 bench/closed_loop.py [--scenarios uniform_0p10 vortex] [--seeds 0 1 2] [--planner improved]
                                 [--set dwa.window_time_s=1.0 --set critics.apf.weight=0.5 ...]
                                 [--jobs 2] [--json out.json]
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402

from asv_bringup.closed_loop import ClosedLoop, LoopSettings  # noqa: E402
from asv_world.scenario import SCENARIO_DIR, load_scenario, resolve_scenario  # noqa: E402
from dwa_controller.controller import ControllerConfig  # noqa: E402


def suite_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml") if not p.stem.startswith("bench_"))


def _typed(old, text: str):
    if isinstance(old, bool):
        return text.lower() in ("1", "true", "yes")
    return type(old)(text)


def build_settings(assignments: list[str], planner: str) -> LoopSettings:
    """--set group.name=value: group is node, dwa, segments, progress or critics.<critic> (the
    controller's), planner, rrt, order or traffic (the planner's), or prediction."""
    s = LoopSettings.from_config().with_variant(planner)
    groups = s.controller.groups()
    for a in assignments:
        key, sep, value = a.partition("=")
        if not sep:
            raise SystemExit(f"--set {a!r}: expected group.name=value")
        group, _, attr = key.rpartition(".")
        if group in groups:
            base = groups[group]
            groups[group] = dataclasses.replace(base, **{attr: _typed(getattr(base, attr), value)})
        elif group in ("planner", "rrt", "order", "traffic", "prediction"):
            base = getattr(s, group)
            s = dataclasses.replace(s, **{group: dataclasses.replace(base, **{attr: _typed(getattr(base, attr), value)})})
        else:
            raise SystemExit(f"--set {a!r}: unknown group (node, dwa, segments, progress, critics.<name>, "
                             f"planner, rrt, order, traffic, prediction)")
    return dataclasses.replace(s, controller=ControllerConfig.from_groups(groups))


def run_one(job):
    name, seed, settings = job
    t0 = time.perf_counter()
    res = ClosedLoop(load_scenario(resolve_scenario(name)), seed=seed, settings=settings).run()
    return res, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=None, help="scenario names (default: the suite)")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--planner", choices=("rrt_star", "improved"), default="improved")
    ap.add_argument("--set", action="append", default=[], metavar="GROUP.NAME=VALUE")
    ap.add_argument("--jobs", type=int, default=2, help="parallel processes (2 cores here)")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    settings = build_settings(a.set, a.planner)
    jobs = [(n, k, settings) for n in (a.scenarios or suite_scenarios()) for k in a.seeds]
    print(f"{'scenario':<14} {'seed':>4} {'ok':>3} {'coll':>5} {'lost':>4} {'hits':>4} {'time s':>7} "
          f"{'reef m':>6} {'obst m':>6} {'stuck':>5} {'plans':>5} {'v m/s':>5} {'wall s':>6}", flush=True)
    rows = []
    with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as pool:
        for res, wall in pool.map(run_one, jobs):
            m = res.mission
            rows.append({**dataclasses.asdict(res), "success": res.success, "wall_s": wall})
            print(f"{res.scenario:<14} {res.seed:>4} {'yes' if res.success else 'NO':>3} "
                  f"{m.collected:>2}/{m.total:<2} {m.lost:>4} {m.collisions:>4} {m.t_s:7.1f} "
                  f"{m.min_clearance_reef_m:6.2f} {m.min_clearance_obstacle_m:6.2f} {res.stuck_events:>5} "
                  f"{res.plans:>5} {res.mean_speed_mps:5.2f} {wall:6.1f}", flush=True)
    ok = sum(r["success"] for r in rows)
    ms = [r["mission"] for r in rows]
    print(f"success {ok}/{len(rows)}; collected {sum(m['collected'] for m in ms)}/{sum(m['total'] for m in ms)}; "
          f"collisions {sum(m['collisions'] for m in ms)}")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
