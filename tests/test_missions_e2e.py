"""End to end: whole missions through ``python3 bringup/run_all.py`` (every node a real process).

For each scenario: the mission succeeds (every floater collected, the final target reached, no
contact; exit code 0), the summary's fields present and consistent with the bag (read with
mcap_ros2, a decoder independent of the project's), OUT/recording.rrd readable by rerun's own
reader with the expected entities and the final collected count, the PNGs written. The two
shortest scenarios in lockstep time, on the test's own ROS domain and a free MAVLink port.

And lockstep's promise: the default scenario twice with the same seed, the second time with a
CPU hog on one core beside it, gives the same mission.
"""
from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import rerun as rr
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("static", "uniform_0p05")
TIMEOUT_S = 150.0   # sim s: bounds the test's wall time (both missions take 55-80 s when they succeed)
MIN_RTF = 0.3       # wall budget of a run: its sim time at this pace (lockstep runs at 1-5x here) plus start-up
SUMMARY_KEYS = ("success", "collected", "total", "lost", "collisions", "mission_time_s", "path_length_m",
                "min_clearance_m", "realtime_factor_achieved", "cross_track_error_m_mean", "plan_count",
                "planning_time_s_median", "dwa_cycle_time_ms_median", "prediction_error_m_median", "collections",
                "recording_rrd", "plots")
ENTITIES = ("/map/scenario/reefs", "/map/reefs", "/map/boat/truth", "/map/boat/truth_track", "/map/boat/estimate",
            "/map/planner/path", "/map/planner/targets", "/map/floaters/truth", "/map/floaters/tracks",
            "/map/floaters/predicted/paths", "/map/floaters/predicted/ellipses95", "/map/flow/truth",
            "/map/flow/estimated", "/map/obstacles/truth", "/map/dwa/rollouts", "/map/collected",
            "/plots/speed_mps", "/plots/heading_deg", "/plots/nearest_obstacle_m", "/plots/collected")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def last_mission_status(bag_dir: Path) -> dict:
    last = None
    with open(bag_dir / "bag_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, _c, _m, msg in reader.iter_decoded_messages(topics=["/sim/mission_status"], log_time_order=True):
            last = msg
    assert last is not None, "no /sim/mission_status in the bag"
    return {k: getattr(last, k) for k in ("state", "total", "collected", "lost", "collisions", "elapsed_s",
                                          "distance_travelled_m", "final_target_reached")}


@pytest.mark.integration
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_mission_end_to_end(scenario, domain_id, tmp_path):
    from asv_world.scenario import load_scenario, resolve_scenario
    timeout_s = load_scenario(resolve_scenario(scenario)).timeout_s
    out = tmp_path / scenario
    cmd = [sys.executable, str(REPO / "bringup" / "run_all.py"), "--scenario", scenario, "--lockstep",
           "--domain-id", str(domain_id), "--mavlink-port", str(free_port()), "--out", str(out),
           "--timeout", str(min(timeout_s, TIMEOUT_S))]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=min(timeout_s, TIMEOUT_S) / MIN_RTF + 180)
    tail = (proc.stdout[-2500:] + "\n" + proc.stderr[-2500:])
    summary = json.loads((out / "summary.json").read_text())
    assert "evaluation_error" not in summary, summary["evaluation_error"]
    for key in SUMMARY_KEYS:
        assert key in summary, f"summary.json has no {key}"

    # the summary agrees with the bag (whatever the outcome)
    st = last_mission_status(out / "bag")
    assert (summary["collected"], summary["total"], summary["collisions"]) == (st["collected"], st["total"],
                                                                            st["collisions"])
    assert summary["mission_time_s"] == pytest.approx(st["elapsed_s"], abs=0.01)
    assert summary["path_length_m"] == pytest.approx(st["distance_travelled_m"], abs=0.01)
    assert len(summary["collections"]) == summary["collected"]
    assert summary["plan_count"] >= 1 and summary["dwa_cycles"] > 0
    assert summary["realtime_factor_from_bag"] == pytest.approx(summary["realtime_factor_achieved"], rel=0.25)

    # the rerun recording, opened with rerun's own reader
    rrd = out / "recording.rrd"
    assert Path(summary["recording_rrd"]) == rrd
    store = rr.chunk.RrdReader(rrd).store()
    entities = {c.entity_path for c in store.schema().component_columns()}
    missing = [e for e in ENTITIES if e not in entities]
    assert not missing, f"{rrd} lacks {missing} (has {sorted(entities)})"
    collected = []
    for chunk in store.stream():
        if chunk.entity_path == "/plots/collected":
            rb = chunk.to_record_batch()
            if "Scalars:scalars" in rb.schema.names:
                t = rb.column("sim_time").cast("int64").to_pylist()
                collected += zip(t, (v[0] for v in rb.column("Scalars:scalars").to_pylist()))
    assert max(collected)[1] == summary["collected"]                        # the last value in sim time

    # the plots
    for name in ("trajectory.png", "speed_heading.png"):
        png = out / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000

    # the mission itself: every floater collected, the final target reached, no contact
    assert summary["outcome"] == "completed" and summary["success"], tail
    assert proc.returncode == 0, tail
    assert summary["collected"] == summary["total"] == 5 and summary["lost"] == 0, tail
    assert summary["collisions"] == 0 and summary["min_clearance_m"] > 0.0, tail
    assert st["state"] == 2 and st["final_target_reached"]                  # COMPLETED
    ids = [c["floater_id"] for c in summary["collections"]]
    assert sorted(ids) == list(range(summary["total"]))
    assert 0 < summary["prediction_error_count"] <= summary["collected"]


OUTCOME_KEYS = ("collected", "lost", "collisions", "reef_collisions", "obstacle_collisions", "success",
                "final_target_reached")


@pytest.mark.integration
def test_lockstep_same_seed_same_mission_on_a_loaded_machine(domain_id, tmp_path):
    """The default scenario, seed 3, twice in lockstep: idle, then with a process burning one core.
    The same collected, lost, collisions and success; mission time within 1 %, path length within
    2 % (lockstep makes them equal: every input a node sees is a function of sim time alone)."""
    summaries = []
    for label in ("idle", "loaded"):
        out = tmp_path / label
        hog = (subprocess.Popen([sys.executable, "-c", "while True: pass"]) if label == "loaded" else None)
        try:
            cmd = [sys.executable, str(REPO / "bringup" / "run_all.py"), "--lockstep", "--seed", "3",
                   "--no-record", "--domain-id", str(domain_id), "--mavlink-port", str(free_port()),
                   "--out", str(out), "--timeout", str(TIMEOUT_S)]
            proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=TIMEOUT_S / MIN_RTF + 180)
        finally:
            if hog is not None:
                hog.kill()
                hog.wait(timeout=10)
        summary = json.loads((out / "summary.json").read_text())
        assert summary["lockstep"] is True and summary["outcome"] in ("completed", "timeout"), \
            proc.stdout[-2000:] + proc.stderr[-2000:]
        summaries.append(summary)
    idle, loaded = summaries
    assert {k: loaded[k] for k in OUTCOME_KEYS} == {k: idle[k] for k in OUTCOME_KEYS}
    assert loaded["mission_time_s"] == pytest.approx(idle["mission_time_s"], rel=0.01)
    assert loaded["path_length_m"] == pytest.approx(idle["path_length_m"], rel=0.02)
