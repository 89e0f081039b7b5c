"""bench/missions.py without missions: its scenario list, run plan and run folders."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from asv_bringup.random_scenario import generate
from asv_world.scenario import SCENARIO_DIR, load_scenario

REPO = Path(__file__).resolve().parents[2]
BENCH = REPO / "bench" / "missions.py"


@pytest.fixture(scope="module")
def missions():
    spec = importlib.util.spec_from_file_location("bench_missions", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_scenario_entries(missions, tmp_path):
    known = set(missions.suite_scenarios())
    info = missions.scenario_info("random:7", known)
    s = generate(7)
    assert (info.label, info.arg, info.folder) == ("random:7", "random:7", "random_7")
    assert (info.timeout_s, info.floaters) == (s.timeout_s, len(s.floaters))
    static = missions.scenario_info("static", known)
    assert static.floaters == len(load_scenario(SCENARIO_DIR / "static.yaml").floaters)
    f = tmp_path / "mine.yaml"
    f.write_text((SCENARIO_DIR / "static.yaml").read_text())
    mine = missions.scenario_info(str(f), known)
    assert (mine.label, mine.folder, mine.arg) == ("mine", "mine", str(f.resolve()))
    with pytest.raises(ValueError, match="unknown scenario"):
        missions.scenario_info("no_such_scenario_q7", known)


def test_every_mode_gets_the_same_runs_seed_by_seed(missions):
    known = set(missions.suite_scenarios())
    infos = [missions.scenario_info(e, known) for e in ("static", "vortex")]
    modes = [("field", "improved"), ("none", "improved"), ("field", "rrt_star")]
    jobs = missions.plan_jobs(infos, modes, [3, 1])
    assert len(jobs) == 2 * 3 * 2
    runs = {m: sorted((j[0].label, j[3]) for j in jobs if (j[1], j[2]) == m) for m in modes}
    assert runs[modes[0]] == runs[modes[1]] == runs[modes[2]] == sorted(
        (s, k) for s in ("static", "vortex") for k in (3, 1))
    assert [j[3] for j in jobs[:6]] == [3] * 6 and [j[3] for j in jobs[6:]] == [1] * 6   # seed by seed
    assert missions.run_dir(Path("/b"), "random_7", "field", "improved", 2) == Path("/b/random_7/field_improved/seed2")


def test_bad_entries_are_refused_before_any_run(tmp_path):
    for args in (["--scenarios", "random:3-1"], ["--scenarios", "nope_q7"], ["--jobs", "0"]):
        r = subprocess.run([sys.executable, str(BENCH), *args, "--out", str(tmp_path / "b")], capture_output=True,
                           text=True, timeout=120, cwd=REPO)
        assert r.returncode == 2, (args, r.stderr)
        assert not (tmp_path / "b").exists()


def test_resume_reads_finished_runs_and_oracles_are_kept(missions, tmp_path):
    """--resume reads a run folder's summary.json instead of running it; an oracle file is read,
    not recomputed (both are what a resumed bench relies on)."""
    out = tmp_path / "static" / "field_improved" / "seed0"
    out.mkdir(parents=True)
    (out / "summary.json").write_text('{"success": true, "collected": 3, "total": 3}')
    runner = missions.Runner(None, True, record=False, resume=True)
    summary, rc, wall, note = runner.run_one("static", "field", "improved", 0, out, wall_budget_s=1.0)
    assert summary == {"success": True, "collected": 3, "total": 3} and rc == 0 and "earlier bench" in note
    path = missions.oracle_path(tmp_path, "static", "improved", 0)
    path.parent.mkdir(parents=True)
    path.write_text('{"success": true, "mission_time_s": 50.0, "path_length_m": 20.0}')
    assert missions.run_oracle(("static", "improved", 0, str(path))) == \
        {"success": True, "mission_time_s": 50.0, "path_length_m": 20.0}

