"""Mission benchmark: the scenario suite end to end through ``bringup/run_all.py``.

Every scenario of bringup/scenarios/ (except bench_*.yaml) x every mode x every seed is run as
``python3 bringup/run_all.py --scenario S --seed K --predict P --planner L --rtf R --out DIR``,
one run at a time (each on a free ROS domain and a free MAVLink port), each in
``<--out>/<scenario>/<predict>_<planner>/seed<K>/`` (summary.json, bag, logs, recording.rrd, PNGs).
Modes are ``<predict>/<planner>``; the default set is field/improved, uniform/improved,
none/improved and field/rrt_star.

Printed at the end: ONE table, per scenario and mode: runs, success rate (all floaters collected,
final target reached, no collision: the summary's ``success``), median mission time, median path
length (both over the successful runs only: a timed-out run has no mission time), smallest min
clearance (hull to reef or moving obstacle, over every run), median prediction error at collection
time (every run). ``--json PATH`` writes {scenario: {"<predict>/<planner>": {"runs": n,
"success_rate": x, "mission_time_s_median": x, "path_length_m_median": x,
"min_clearance_m_min": x, "prediction_error_m_median": x}}} (null where no run gave the number);
``--markdown PATH`` writes the table as Markdown (for the README).

    python3 bench/missions.py [--scenarios uniform_0p10 vortex] [--modes field/improved none/improved]
                              [--seeds 0 1 2 | --n-seeds 3] [--rtf 4] [--out runs/bench-missions]
                              [--json out.json] [--markdown out.md]

A run that crashes or exceeds its wall budget counts as a failure (its numbers are left out).
Ctrl-C stops the current run (run_all.py shuts its nodes down) and prints what was measured.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

import argparse  # noqa: E402
import json  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from datetime import datetime  # noqa: E402

from asv_sim.scenario import SCENARIO_DIR, load_scenario  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RUN_ALL = REPO / "bringup" / "run_all.py"
DEFAULT_MODES = ("field/improved", "uniform/improved", "none/improved", "field/rrt_star")
PREDICTS = ("none", "uniform", "field")
PLANNERS = ("rrt_star", "improved")
DEFAULT_RTF = 2.0   # as bringup/run_all.py: planning latency in sim time grows with it on 2 cores
WALL_SLACK_S = 120.0          # start-up, shutdown and evaluation on top of the sim time / rtf


def suite_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml") if not p.stem.startswith("bench_"))


def parse_mode(text: str) -> tuple[str, str]:
    predict, sep, planner = text.partition("/")
    if not sep or predict not in PREDICTS or planner not in PLANNERS:
        raise argparse.ArgumentTypeError(f"mode {text!r} is not <predict>/<planner> with predict in {PREDICTS} "
                                         f"and planner in {PLANNERS}")
    return predict, planner


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def aggregate(rows: list[dict]) -> dict:
    """Per-run rows -> {scenario: {mode: stats}} (the --json layout)."""
    out: dict = {}
    for r in rows:
        out.setdefault(r["scenario"], {}).setdefault(r["mode"], []).append(r)
    table: dict = {}
    for scen, modes in out.items():
        table[scen] = {}
        for mode, runs in modes.items():
            s = [r["summary"] for r in runs if r["summary"] is not None]
            good = [x for x in s if x.get("success")]
            clear = [x.get("min_clearance_m") for x in s if x.get("min_clearance_m") is not None]
            table[scen][mode] = {
                "runs": len(runs),
                "success_rate": len(good) / len(runs) if runs else None,
                "mission_time_s_median": _median([x.get("mission_time_s") for x in good]),
                "path_length_m_median": _median([x.get("path_length_m") for x in good]),
                "min_clearance_m_min": min(clear) if clear else None,
                "prediction_error_m_median": _median([x.get("prediction_error_m_median") for x in s]),
            }
    return table


COLUMNS = ("scenario", "mode", "runs", "success", "time [s]", "path [m]", "min clear. [m]", "pred. err [m]")


def table_rows(table: dict) -> list[list[str]]:
    def f(v, d=2):
        return "-" if v is None else f"{v:.{d}f}"
    rows = []
    for scen in sorted(table):
        for mode, st in table[scen].items():
            rate = st["success_rate"]
            rows.append([scen, mode, str(st["runs"]), "-" if rate is None else f"{100 * rate:.0f} %",
                         f(st["mission_time_s_median"], 1), f(st["path_length_m_median"], 1),
                         f(st["min_clearance_m_min"]), f(st["prediction_error_m_median"])])
    return rows


def format_table(table: dict) -> str:
    rows = table_rows(table)
    widths = [max(len(c), *(len(r[i]) for r in rows)) if rows else len(c) for i, c in enumerate(COLUMNS)]
    line = "  ".join("-" * w for w in widths)
    out = [line, "  ".join(c.ljust(w) for c, w in zip(COLUMNS, widths)), line]
    out += ["  ".join(v.ljust(w) if i < 2 else v.rjust(w) for i, (v, w) in enumerate(zip(r, widths))) for r in rows]
    return "\n".join(out + [line])


def format_markdown(table: dict, note: str) -> str:
    rows = table_rows(table)
    out = ["| " + " | ".join(COLUMNS) + " |", "|" + "|".join(["---"] * 2 + ["---:"] * (len(COLUMNS) - 2)) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out) + f"\n\n{note}\n"


def run_dir(out_root: Path, scenario: str, predict: str, planner: str, seed: int) -> Path:
    return out_root / Path(scenario).stem / f"{predict}_{planner}" / f"seed{seed}"


def run_one(scenario: str, predict: str, planner: str, seed: int, rtf: float, out: Path,
            wall_budget_s: float) -> tuple[dict | None, int | None, float, str]:
    """One run_all.py run. Returns (summary or None, exit code or None, wall s, note)."""
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, str(RUN_ALL), "--scenario", scenario, "--seed", str(seed), "--predict", predict,
           "--planner", planner, "--rtf", str(rtf), "--out", str(out), "--mavlink-port", str(free_port())]
    t0 = time.monotonic()
    note = ""
    with open(out / "run_all.out", "w") as log:
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        try:
            rc = proc.wait(timeout=wall_budget_s)
        except subprocess.TimeoutExpired:
            note = f"over the wall budget of {wall_budget_s:.0f} s: stopped"
            proc.send_signal(signal.SIGUSR1)          # run_all.py dumps its threads' stacks into run_all.out
            time.sleep(1.0)
            proc.send_signal(signal.SIGINT)           # run_all.py stops its nodes and writes the summary
            try:
                rc = proc.wait(timeout=90)
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait()
        except KeyboardInterrupt:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=120)
            raise
    wall = time.monotonic() - t0
    path = out / "summary.json"
    if note:                                           # over budget: a failure, numbers left out
        return None, rc, wall, note
    if not path.is_file():
        return None, rc, wall, f"no summary.json (exit code {rc}; see {out / 'run_all.out'})"
    try:
        return json.loads(path.read_text()), rc, wall, ""
    except json.JSONDecodeError:
        return None, rc, wall, "summary.json unreadable"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="missions.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                   help="scenarios (default: every bringup/scenarios/*.yaml except bench_*)")
    p.add_argument("--modes", nargs="+", type=parse_mode, default=None, metavar="PREDICT/PLANNER",
                   help=f"modes (default: {' '.join(DEFAULT_MODES)})")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", nargs="+", type=int, default=None, metavar="K", help="seeds to run")
    seeds.add_argument("--n-seeds", type=int, default=3, metavar="N", help="seeds 0..N-1 (default 3)")
    p.add_argument("--rtf", type=float, default=DEFAULT_RTF,
                   help=f"real-time factor of each run (default {DEFAULT_RTF})")
    p.add_argument("--out", type=Path, default=None,
                   help="bench folder (default runs/bench-missions-<YYYYmmdd-HHMMSS>)")
    p.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the table as JSON")
    p.add_argument("--markdown", type=Path, default=None, metavar="PATH", help="write the table as Markdown")
    args = p.parse_args(argv)

    scenarios = args.scenarios or suite_scenarios()
    known = set(suite_scenarios()) | {p.stem for p in SCENARIO_DIR.glob("bench_*.yaml")}
    unknown = [s for s in scenarios if s not in known and not Path(s).is_file()]
    if unknown:
        p.error(f"unknown scenario(s) {unknown} (known: {', '.join(sorted(known))})")
    modes = args.modes or [parse_mode(m) for m in DEFAULT_MODES]
    seed_list = args.seeds if args.seeds is not None else list(range(args.n_seeds))
    if not seed_list or args.rtf <= 0:
        p.error("need at least one seed and --rtf > 0")
    out_root = (args.out or REPO / "runs" / f"bench-missions-{datetime.now():%Y%m%d-%H%M%S}").resolve()
    timeouts = {s: load_scenario(SCENARIO_DIR / f"{s}.yaml" if not Path(s).is_file() else s).timeout_s
                for s in scenarios}
    jobs = [(s, pr, pl, k) for s in scenarios for pr, pl in modes for k in seed_list]
    used = [d for d in (run_dir(out_root, *j) for j in jobs) if (d / "summary.json").exists() or (d / "bag").exists()]
    if used:        # run_all.py would refuse them and their old summary.json would count as this run's
        p.error(f"{len(used)} run folder(s) under {out_root} already hold a run (e.g. {used[0]}): choose another --out")
    print(f"[missions] {len(jobs)} runs ({len(scenarios)} scenarios x {len(modes)} modes x {len(seed_list)} seeds) "
          f"at rtf {args.rtf:g} into {out_root}", flush=True)
    rows, t_start, interrupted = [], time.monotonic(), False
    for i, (scen, predict, planner, seed) in enumerate(jobs, 1):
        mode = f"{predict}/{planner}"
        budget = timeouts[scen] / args.rtf * 2.0 + WALL_SLACK_S
        out = run_dir(out_root, scen, predict, planner, seed)
        try:
            summary, rc, wall, note = run_one(scen, predict, planner, seed, args.rtf, out, budget)
        except KeyboardInterrupt:
            print("\n[missions] interrupted: the table holds the finished runs", flush=True)
            interrupted = True
            break
        rows.append({"scenario": Path(scen).stem, "mode": mode, "seed": seed, "summary": summary, "rc": rc})
        if summary is not None:
            res = (f"{'ok  ' if summary.get('success') else 'FAIL'} collected {summary.get('collected')}/"
                   f"{summary.get('total')} collisions {summary.get('collisions')} "
                   f"time {summary.get('mission_time_s') or 0:.1f} s "
                   f"rtf {summary.get('realtime_factor_achieved') or 0:.1f}")
        else:
            res = "FAIL (no summary)"
        elapsed = time.monotonic() - t_start
        eta = elapsed / i * (len(jobs) - i)
        print(f"[missions] {i:3d}/{len(jobs)} {scen} {mode} seed {seed}: {res}  ({wall:.0f} s wall"
              f"{'; ' + note if note else ''}; eta {eta / 60:.0f} min)", flush=True)
    table = aggregate(rows)
    print(format_table(table))
    note = (f"{len(rows)} runs, seeds {seed_list}, rtf {args.rtf:g}; success = all floaters collected, final "
            f"target reached, no collision; time and path: medians over the successful runs; min clearance = "
            f"smallest hull clearance to a reef or moving obstacle; pred. err = median distance at collection "
            f"time between the prediction made >= 10 s before and the truth.")
    if args.json:
        args.json.write_text(json.dumps(table, indent=2, sort_keys=True) + "\n")
        print(f"[missions] wrote {args.json}")
    if args.markdown:
        args.markdown.write_text(format_markdown(table, note))
        print(f"[missions] wrote {args.markdown}")
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
