"""Mission benchmark: the scenario suite end to end through ``bringup/run_all.py``.

Every scenario of bringup/scenarios/ (except bench_*.yaml) x every mode x every seed is run as
``python3 bringup/run_all.py --scenario S --seed K --predict P --planner L --lockstep [--rtf R] --out DIR``,
each on a free ROS domain and a free MAVLink port, each in
``<--out>/<scenario>/<predict>_<planner>/seed<K>/`` (summary.json, bag, logs, recording.rrd, PNGs;
a ``random:SEED`` scenario in ``random_SEED/``, with the generated OUT/scenario.yaml). Modes are
``<predict>/<planner>``; the default set is field/improved, uniform/improved, none/improved and
field/rrt_star. Every mode gets the same runs (scenarios x seeds); the runs go seed by seed, so
an interrupted bench still has about as many runs in every cell.

``--scenarios`` takes names, YAML files, ``random:SEED`` (a scenario generated from the seed, see
asv_bringup.random_scenario) and ranges ``random:FIRST-LAST`` (inclusive).

Printed at the end: ONE table (asv_bringup.mission_stats), per scenario and mode, then summary
rows per mode over all scenarios (``ALL``; ``ALL random`` and ``ALL named`` as well when both
kinds are in the bench): runs, successes and success rate (all floaters collected, final target
reached, no collision: the summary's ``success``) with its 95 % Wilson interval, floaters
collected / total over the runs, contacts (runs with a collision), median mission time and path
length (over the successful runs only: a timed-out run has no mission time), smallest min
clearance (hull to reef or moving obstacle, over every run), median prediction error at
collection time (every run). ``--json PATH`` writes {scenario: {"<predict>/<planner>": {"runs": n,
"successes": k, "success_rate": x, "success_ci95": [low, high], "collected": n, "total": n,
"contacts": n, "no_summary": n, "mission_time_s_median": x, "path_length_m_median": x,
"min_clearance_m_min": x, "prediction_error_m_median": x, "oracle_successes": n,
"time_vs_oracle_median": x, "path_vs_oracle_median": x}}} (null where no run gave the number),
the summary rows under their names; ``--markdown PATH`` writes the table as Markdown (for the README).

The oracle (``--oracle``, default on): each scenario, seed and planner also runs once in the
closed-loop harness (asv_bringup.closed_loop.oracle: the same planner and controller cores with the
true floater futures and current, no perception, no latency; kept in
``<--out>/<scenario>/oracle_<planner>/seed<K>.json``); the table gives its successes and the
medians of mission time and path length over the oracle's, over the runs where both succeeded.

    python3 bench/missions.py [--scenarios uniform_0p10 vortex random:0-49] [--modes field/improved none/improved]
                              [--seeds 0 1 2 | --n-seeds 3] [--no-lockstep [--rtf 2]] [--no-record]
                              [--jobs 1] [--out runs/bench-missions] [--json out.json] [--markdown out.md]

Runs are in lockstep time (run_all.py --lockstep: the results depend on the seed alone, not on
the machine's load, so ``--jobs N`` may run N missions at once); ``--no-lockstep`` runs them in
real-time pacing at ``--rtf`` (then the runs slow each other and change the results: use --jobs 1).
``--no-record`` skips the bag (and so the prediction-error column and the .rrd/PNGs): faster, the
same outcomes in lockstep. A run that crashes or exceeds its wall budget (lockstep: scenario
timeout / 0.5 + 120 s; real time: timeout / rtf x 2 + 120 s) counts as a failure (its numbers are
left out). Ctrl-C stops the current runs (run_all.py shuts its nodes down) and prints what was
measured.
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
import subprocess  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from datetime import datetime  # noqa: E402

from asv_bringup import mission_stats as ms  # noqa: E402
from asv_bringup.random_scenario import generate, random_seed  # noqa: E402
from asv_world.scenario import SCENARIO_DIR, load_scenario, resolve_scenario  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RUN_ALL = REPO / "bringup" / "run_all.py"
DEFAULT_MODES = ("field/improved", "uniform/improved", "none/improved", "field/rrt_star")
PREDICTS = ("none", "uniform", "field")
PLANNERS = ("rrt_star", "improved")
DEFAULT_RTF = 2.0   # real-time pacing (--no-lockstep), as bringup/run_all.py
LOCKSTEP_MIN_RTF = 0.5        # lockstep runs go at 1-10x: the wall budget assumes at least this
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


@dataclass(frozen=True)
class ScenarioInfo:
    label: str            # table row and summary name: the entry as given (file entries: the stem)
    arg: str              # what run_all.py gets as --scenario
    folder: str           # folder name under --out
    timeout_s: float
    floaters: int


def scenario_info(entry: str, known: set[str]) -> ScenarioInfo:
    """Label, run_all.py argument, folder, timeout and floater count of one --scenarios entry;
    ValueError if it names no scenario."""
    seed = random_seed(entry)
    if seed is not None:
        s = generate(seed)
        return ScenarioInfo(entry, entry, f"random_{seed}", s.timeout_s, len(s.floaters))
    if entry in known:
        s = load_scenario(SCENARIO_DIR / f"{entry}.yaml")
        return ScenarioInfo(entry, entry, entry, s.timeout_s, len(s.floaters))
    if Path(entry).is_file():
        s = load_scenario(entry)
        return ScenarioInfo(Path(entry).stem, str(Path(entry).resolve()), Path(entry).stem, s.timeout_s, len(s.floaters))
    raise ValueError(f"unknown scenario {entry!r} (known: {', '.join(sorted(known))}, a YAML file, "
                     f"random:SEED or random:FIRST-LAST)")


def plan_jobs(infos: list[ScenarioInfo], modes: list[tuple[str, str]], seeds: list[int]) -> list[tuple]:
    """(scenario info, predict, planner, seed) of every run, seed by seed: every mode gets the same
    runs, and an interrupted bench keeps the cells about even."""
    return [(info, pr, pl, k) for k in seeds for info in infos for pr, pl in modes]


def run_dir(out_root: Path, folder: str, predict: str, planner: str, seed: int) -> Path:
    return out_root / folder / f"{predict}_{planner}" / f"seed{seed}"


class Runner:
    """Starts run_all.py processes; stop() forwards Ctrl-C to the running ones."""

    def __init__(self, rtf: float | None, lockstep: bool, record: bool = True, resume: bool = False) -> None:
        self.rtf, self.lockstep, self.record, self.resume = rtf, lockstep, record, resume
        self._live: set[subprocess.Popen] = set()
        self._lock = threading.Lock()
        self.stopping = False

    def stop(self) -> None:
        self.stopping = True
        with self._lock:
            for proc in self._live:
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)

    def run_one(self, scenario: str, predict: str, planner: str, seed: int, out: Path,
                wall_budget_s: float) -> tuple[dict | None, int | None, float, str]:
        """One run_all.py run. Returns (summary or None, exit code or None, wall s, note). With
        ``resume``, a run folder that already holds a summary.json is read instead."""
        if self.resume and (out / "summary.json").is_file():
            try:
                return json.loads((out / "summary.json").read_text()), 0, 0.0, "read from an earlier bench"
            except json.JSONDecodeError:
                pass
            # unreadable: run_all.py refuses the folder, so the run counts as failed with its reason
        out.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, str(RUN_ALL), "--scenario", scenario, "--seed", str(seed), "--predict", predict,
               "--planner", planner, "--out", str(out), "--mavlink-port", str(free_port())]
        if self.rtf is not None:
            cmd += ["--rtf", str(self.rtf)]
        if self.lockstep:
            cmd.append("--lockstep")
        if not self.record:
            cmd.append("--no-record")
        t0 = time.monotonic()
        note = ""
        with open(out / "run_all.out", "w") as log:
            proc = subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            with self._lock:
                self._live.add(proc)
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
            finally:
                with self._lock:
                    self._live.discard(proc)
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


def oracle_path(out_root: Path, folder: str, planner: str, seed: int) -> Path:
    return out_root / folder / f"oracle_{planner}" / f"seed{seed}.json"


def run_oracle(job: tuple[str, str, int, str]) -> dict:
    """One oracle run (asv_bringup.closed_loop.oracle), in a worker process; kept in its JSON file,
    which a later bench into the same --out reads instead of running it again."""
    from asv_bringup.closed_loop import oracle
    arg, planner, seed, path = job
    p = Path(path)
    if p.is_file():
        return json.loads(p.read_text())
    rnd = random_seed(arg)
    scenario = generate(rnd) if rnd is not None else load_scenario(resolve_scenario(arg))
    res = oracle(scenario, seed, planner)
    result = ms.oracle_result(res.success, res.mission.elapsed_s, res.mission.distance_travelled_m)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(result) + "\n")
    return result


def add_oracles(rows: list[ms.RunResult], jobs, out_root: Path, n_jobs: int) -> list[ms.RunResult]:
    """Every row with the oracle of its scenario, seed and planner (one oracle per such triple,
    shared by the modes that differ only in the prediction)."""
    infos = {info.label: info for info, *_ in jobs}
    keys = sorted({(r.scenario, r.mode.split("/")[1], r.seed) for r in rows})
    work = [(infos[s].arg, pl, k, str(oracle_path(out_root, infos[s].folder, pl, k))) for s, pl, k in keys]
    print(f"[missions] {len(work)} oracle runs (closed-loop harness: true futures, no latency)", flush=True)
    with ProcessPoolExecutor(max_workers=n_jobs) as pool:
        found = dict(zip(keys, pool.map(run_oracle, work)))
    return [replace(r, oracle=found[(r.scenario, r.mode.split("/")[1], r.seed)]) for r in rows]


def describe(summary: dict | None) -> str:
    if summary is None:
        return "FAIL (no summary)"
    return (f"{'ok  ' if summary.get('success') else 'FAIL'} collected {summary.get('collected')}/"
            f"{summary.get('total')} collisions {summary.get('collisions')} "
            f"time {summary.get('mission_time_s') or 0:.1f} s rtf {summary.get('realtime_factor_achieved') or 0:.1f}")


def parse_args(argv):
    p = argparse.ArgumentParser(prog="missions.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                   help="scenarios: names, YAML files, random:SEED, random:FIRST-LAST "
                        "(default: every bringup/scenarios/*.yaml except bench_*)")
    p.add_argument("--modes", nargs="+", type=parse_mode, default=None, metavar="PREDICT/PLANNER",
                   help=f"modes (default: {' '.join(DEFAULT_MODES)})")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", nargs="+", type=int, default=None, metavar="K", help="seeds to run")
    seeds.add_argument("--n-seeds", type=int, default=3, metavar="N", help="seeds 0..N-1 (default 3)")
    p.add_argument("--rtf", type=float, default=None,
                   help=f"real-time factor of each run (--no-lockstep, default {DEFAULT_RTF}); with lockstep the "
                        "most a run may go at (default: as fast as it can)")
    p.add_argument("--lockstep", action=argparse.BooleanOptionalAction, default=True,
                   help="lockstep time (default: on; --no-lockstep: real-time pacing at --rtf)")
    p.add_argument("--record", action=argparse.BooleanOptionalAction, default=True,
                   help="record each run's bag (default: on; the prediction-error column needs it)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="runs at the same time (default 1)")
    p.add_argument("--resume", action="store_true",
                   help="--out holds an earlier bench of these runs: read the runs that have a summary.json, "
                        "run only the others")
    p.add_argument("--oracle", action=argparse.BooleanOptionalAction, default=True,
                   help="also run each scenario, seed and planner in the closed-loop harness with the true "
                        "floater futures and no latency, and report time and path over the oracle's (default: on)")
    p.add_argument("--out", type=Path, default=None,
                   help="bench folder (default runs/bench-missions-<YYYYmmdd-HHMMSS>)")
    p.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the table as JSON")
    p.add_argument("--markdown", type=Path, default=None, metavar="PATH", help="write the table as Markdown")
    return p, p.parse_args(argv)


def main(argv=None) -> int:
    p, args = parse_args(argv)
    known = set(suite_scenarios()) | {q.stem for q in SCENARIO_DIR.glob("bench_*.yaml")}
    try:
        infos = [scenario_info(e, known) for e in ms.expand_scenarios(args.scenarios or suite_scenarios())]
    except (ValueError, RuntimeError) as exc:
        p.error(str(exc))
    modes = args.modes or [parse_mode(m) for m in DEFAULT_MODES]
    seed_list = args.seeds if args.seeds is not None else list(range(args.n_seeds))
    if not seed_list or (args.rtf is not None and args.rtf <= 0) or args.jobs < 1:
        p.error("need at least one seed, --rtf > 0 and --jobs >= 1")
    lockstep = args.lockstep
    rtf = args.rtf if (args.rtf is not None or lockstep) else DEFAULT_RTF
    out_root = (args.out or REPO / "runs" / f"bench-missions-{datetime.now():%Y%m%d-%H%M%S}").resolve()
    jobs = plan_jobs(infos, modes, seed_list)
    dirs = [run_dir(out_root, info.folder, pr, pl, k) for info, pr, pl, k in jobs]
    used = [d for d in dirs if (d / "summary.json").exists() or (d / "bag").exists()]
    if used and not args.resume:   # run_all.py would refuse them and their old summary.json would count as this run's
        p.error(f"{len(used)} run folder(s) under {out_root} already hold a run (e.g. {used[0]}): choose another --out")
    if args.jobs > 1 and not lockstep:
        print(f"[missions] warning: --jobs {args.jobs} without lockstep: the runs share the cores in real-time "
              "pacing, which changes their results", flush=True)
    pace = ("lockstep" + (f", rtf cap {rtf:g}" if rtf else "")) if lockstep else f"real time at rtf {rtf:g}"
    print(f"[missions] {len(jobs)} runs ({len(infos)} scenarios x {len(modes)} modes x {len(seed_list)} seeds) "
          f"in {pace}, {args.jobs} at a time, into {out_root}", flush=True)
    rows, interrupted = run_all_jobs(jobs, dirs, Runner(rtf, lockstep, args.record, resume=args.resume), args.jobs)
    if args.oracle and rows and not interrupted:
        rows = add_oracles(rows, jobs, out_root, args.jobs)
    table = ms.aggregate(rows)
    print(ms.format_table(table))
    note = (f"{len(rows)} runs, seeds {seed_list}, {pace}; success = all "
            f"floaters collected, final target reached, no collision; 95 % CI: Wilson score interval (ALL rows: the "
            f"runs of every scenario pooled); contacts = runs with a collision; time and path: medians over the "
            f"successful runs; min clearance = smallest hull clearance to a reef or moving obstacle; pred. err = "
            f"median distance at collection time between the prediction made >= 10 s before and the truth; "
            f"oracle: the closed-loop harness (same planner and controller, true floater futures and current, no "
            f"perception, no latency) on the same scenario, seed and planner: oracle ok = its successes, "
            f"time/oracle and path/oracle = median ratios over the runs where both succeeded.")
    if args.json:
        args.json.write_text(json.dumps(ms.table_json(table), indent=2) + "\n")
        print(f"[missions] wrote {args.json}")
    if args.markdown:
        args.markdown.write_text(ms.format_markdown(table, note))
        print(f"[missions] wrote {args.markdown}")
    return 130 if interrupted else 0


def run_all_jobs(jobs, dirs, runner: Runner, n_jobs: int) -> tuple[list[ms.RunResult], bool]:
    """Run the jobs, n_jobs at a time; results in job order. Ctrl-C stops the running ones."""
    results: dict[int, ms.RunResult] = {}
    t_start = time.monotonic()

    def one(i: int):
        info, predict, planner, seed = jobs[i]
        if runner.stopping:
            return i, None
        budget = (info.timeout_s / LOCKSTEP_MIN_RTF if runner.lockstep else info.timeout_s / runner.rtf * 2.0) \
            + WALL_SLACK_S
        return i, runner.run_one(info.arg, predict, planner, seed, dirs[i], budget)

    interrupted = False
    with ThreadPoolExecutor(max_workers=n_jobs) as pool:
        pending = {pool.submit(one, i) for i in range(len(jobs))}
        while pending:
            try:
                done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            except KeyboardInterrupt:
                if not interrupted:
                    print("\n[missions] interrupted: stopping the running runs; the table holds the finished ones",
                          flush=True)
                interrupted = True
                runner.stop()
                continue
            for fut in done:
                i, res = fut.result()
                if res is None or interrupted:
                    continue
                summary, _rc, wall, note = res
                info, predict, planner, seed = jobs[i]
                results[i] = ms.RunResult(info.label, f"{predict}/{planner}", seed, summary, info.floaters)
                elapsed = time.monotonic() - t_start
                eta = elapsed / len(results) * (len(jobs) - len(results))
                print(f"[missions] {len(results):3d}/{len(jobs)} {info.label} {predict}/{planner} seed {seed}: "
                      f"{describe(summary)}  ({wall:.0f} s wall{'; ' + note if note else ''}; eta {eta / 60:.0f} min)",
                      flush=True)
    return [results[i] for i in sorted(results)], interrupted


if __name__ == "__main__":
    sys.exit(main())
