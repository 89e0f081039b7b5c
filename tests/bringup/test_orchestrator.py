"""The orchestrator (bringup/run_all.py): flags, parameter table, summary, process supervision.

Unit tests run the pure parts (node selection, -p literals, the parameter table against
docs/ARCHITECTURE.md, the summary); the CLI tests run `bringup/run_all.py` as a real process, the
integration tests with the real sim_node and mavlink_bridge on the test's own domain.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import psutil
import pytest
import yaml

from asv_bringup import bag
from asv_bringup import orchestrator as orch
from asv_bringup import summary as summ
from asv_bringup.random_scenario import generate
from asv_world.scenario import SCENARIO_DIR, load_scenario

REPO = Path(__file__).resolve().parents[2]
RUN_ALL = REPO / "bringup" / "run_all.py"
DEFAULT_SCENARIO = SCENARIO_DIR / "uniform_0p10.yaml"


def _have(*modules: str) -> bool:
    return not orch.missing_modules([orch.NodeSpec(m, m) for m in modules])


needs_sim = pytest.mark.skipif(not _have("asv_sim.sim_node", "asv_mavlink.bridge_node"),
                               reason="asv_sim.sim_node / asv_mavlink.bridge_node not written yet")
needs_recorder = pytest.mark.skipif(not _have("asv_sim.sim_node", "asv_mavlink.bridge_node", "asv_bringup.recorder"),
                                    reason="sim_node, bridge or recorder not written yet")


# ------------------------------------------------------------------------------------------
# pure parts


@pytest.mark.parametrize("arg, expected", [
    (None, [n.name for n in orch.STACK]),
    ("asv_sim", ["sim_node"]),
    ("dwa_controller, sim_node", ["sim_node", "dwa_controller"]),        # start order, not flag order
    ("mavlink_bridge,asv_sim,sim_node", ["sim_node", "mavlink_bridge"]),  # alias and name: once
])
def test_select_nodes_resolves_aliases_in_start_order(arg, expected):
    assert [n.name for n in orch.select_nodes(arg)] == expected


@pytest.mark.parametrize("arg", ["sim_nod", "sim_node,planner", ",", ""])
def test_select_nodes_rejects_unknown_or_empty(arg):
    with pytest.raises(orch.UsageError, match="--nodes"):
        orch.select_nodes(arg)


@pytest.mark.parametrize("value", [
    "plain", "true", "1.5", "42", "", "it's", '{"seed": 0, "flags": {"rtf": 4.0}}', "/a/b: c.yaml", "[1, 2]",
    0, -3, 7, 4.0, 0.1, 1e-7, -2.5e16, 123456789.125, True, False,
    [9.0, 2.0], [1e-9, 3.0, -4.5], [1, 2], ["a", "true"], [True, False],
])
def test_param_literal_is_yaml_of_the_same_type(value):
    """ROS reads `-p k:=<literal>` as YAML: the literal must come back as the same value and type."""
    back = yaml.safe_load(orch.param_literal(value))
    assert back == value
    assert type(back) is type(value)
    if isinstance(value, list):
        assert [type(x) for x in back] == [type(x) for x in value]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), [], {"a": 1}, None])
def test_param_literal_refuses_what_ros_cannot_take(bad):
    with pytest.raises((ValueError, TypeError)):
        orch.param_literal(bad)


def _contract_table() -> dict[str, set[str]]:
    """docs/ARCHITECTURE.md, section 'Parameters the orchestrator passes': node -> parameter names."""
    text = (REPO / "docs" / "ARCHITECTURE.md").read_text()
    section = text.split("## Parameters the orchestrator passes", 1)[1].split("\n## ", 1)[0]
    table = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 2 or cells[0] in ("node", "") or set(cells[0]) <= {"-"}:
            continue
        names = re.sub(r"\([^)]*\)", "", cells[1])
        table[cells[0]] = {n.strip() for n in names.split(",") if n.strip()}
    return table


def _opts(tmp_path: Path, scenario_path: Path = DEFAULT_SCENARIO, *extra: str):
    ns = orch.build_parser().parse_args(["--scenario", str(scenario_path), "--out", str(tmp_path / "out"),
                                         "--mavlink-port", str(_free_port()), *extra])
    return orch.resolve_options(ns)


def test_overrides_match_the_architecture_contract(tmp_path):
    opts, scenario = _opts(tmp_path)
    ov = orch.node_overrides(scenario, opts, "{}")
    contract = _contract_table()
    assert set(contract) >= {"sim_node", "mavlink_bridge", "recorder", "global_planner", "dwa_controller"}
    for node in [n.name for n in orch.STACK] + [orch.RECORDER.name]:
        assert set(ov[node]) == contract.get(node, set()), node


def test_overrides_carry_the_scenario_and_flags(tmp_path):
    scen = tmp_path / "two_segments.yaml"
    data = yaml.safe_load(DEFAULT_SCENARIO.read_text())
    data["boat"].update(max_speed_mps=0.6, max_accel_mps2=0.5, hull_radius_m=0.3, capture_radius_m=0.4)
    data["mission"].update(final_target=[9.0, 9.0], arrive_radius_m=0.5, timeout_s=123.0,
                           segments=[{"final_target": [9.0, 2.0]}, {"final_target": [9.0, 9.0], "resurvey": True}])
    scen.write_text(yaml.safe_dump(data))
    opts, scenario = _opts(tmp_path, scen, "--seed", "7", "--rtf", "2.5", "--predict", "uniform",
                           "--planner", "rrt_star")
    ov = orch.node_overrides(scenario, opts, '{"k": 1}')
    assert ov["sim_node"] == {"scenario_path": str(scen.resolve()), "seed": 7, "rtf": 2.5,
                              "mavlink_port": opts.mavlink_port, "timeout_s": 123.0}
    assert ov["mavlink_bridge"] == {"connection": f"tcp:127.0.0.1:{opts.mavlink_port}", "auto_arm": True,
                                    "origin_lat_deg": scenario.home_lat_deg, "origin_lon_deg": scenario.home_lon_deg}
    assert ov["global_planner"] == {"variant": "rrt_star", "seed": 7, "final_targets_xy": [9.0, 2.0, 9.0, 9.0],
                                    "arrive_radius_m": 0.5, "hull_radius_m": 0.3, "capture_radius_m": 0.4,
                                    "boat_speed_mps": 0.6}
    assert ov["dwa_controller"] == {"max_speed_mps": 0.6, "max_accel_mps2": 0.5, "hull_radius_m": 0.3,
                                    "capture_radius_m": 0.4, "arrive_radius_m": 0.5}
    assert ov["drift_predictor"] == {"mode": "uniform"}
    assert ov["recorder"] == {"output_dir": str(tmp_path / "out" / "bag"), "metadata_json": '{"k": 1}', "resume": True}
    # --timeout overrides the scenario's; the recorder starts first
    opts2, _ = _opts(tmp_path, scen, "--timeout", "9")
    assert orch.node_overrides(scenario, opts2, "{}")["sim_node"]["timeout_s"] == 9.0
    assert opts2.nodes[0] == orch.RECORDER and [n.name for n in opts2.nodes[1:]] == [n.name for n in orch.STACK]
    opts3, _ = _opts(tmp_path, scen, "--no-record", "--nodes", "asv_sim")
    assert [n.name for n in opts3.nodes] == ["sim_node"]


def test_lockstep_overrides(tmp_path):
    """--lockstep: every stack node but the simulator takes part; the simulator learns whom to wait
    for, is held until the release, waits for the bridge's link and runs uncapped unless --rtf."""
    opts, scenario = _opts(tmp_path, DEFAULT_SCENARIO, "--lockstep")
    assert opts.lockstep and opts.rtf == 0.0
    ov = orch.node_overrides(scenario, opts, "{}")
    participants = [n.name for n in orch.STACK if n.name != "sim_node"]
    for name in participants:
        assert ov[name]["lockstep"] is True, name
        assert ov[name]["start_type_description_service"] is False, name
    from global_planner.replan import PlannerNodeSettings
    assert ov["global_planner"]["planning_latency_s"] == PlannerNodeSettings().planning_latency_s > 0.0
    sim = ov["sim_node"]
    assert "rtf" not in sim
    assert sim["lockstep"] is True and sim["lockstep_gates"] == ["/run_all"] and sim["lockstep_max_rtf"] == 0.0
    assert sim["lockstep_participants"] == ["/" + n for n in participants]
    assert sim["lockstep_mavlink_clients"] == 1
    assert "lockstep" not in ov["recorder"]   # it only listens
    # lockstep nodes take the barriers' time, not /clock
    dwa = next(n for n in orch.STACK if n.name == "dwa_controller")
    cmd = orch.node_command(dwa, ov["dwa_controller"], python="PY", config_dir=tmp_path)
    assert "use_sim_time:=true" not in cmd and "lockstep:=true" in cmd
    # --rtf caps the pace; the boat alone has no participant and no MAVLink client to wait for
    opts2, _ = _opts(tmp_path, DEFAULT_SCENARIO, "--lockstep", "--rtf", "3", "--nodes", "asv_sim")
    sim2 = orch.node_overrides(scenario, opts2, "{}")["sim_node"]
    assert sim2["lockstep_max_rtf"] == 3.0 and sim2["lockstep_mavlink_clients"] == 0
    assert "lockstep_participants" not in sim2
    # without the flag: real-time pacing at the default rtf
    opts3, _ = _opts(tmp_path)
    assert not opts3.lockstep and opts3.rtf == orch.DEFAULT_RTF


def test_mavlink_key_file_goes_to_the_autopilot_and_the_bridge(tmp_path):
    key = tmp_path / "mavlink.key"
    key.write_text("5a" * 32 + "\n")
    opts, scenario = _opts(tmp_path, DEFAULT_SCENARIO, "--mavlink-key-file", str(key))
    ov = orch.node_overrides(scenario, opts, "{}")
    assert ov["sim_node"]["mavlink_key_file"] == ov["mavlink_bridge"]["mavlink_key_file"] == str(key.resolve())
    assert ov["sim_node"]["sysid_enforce"] is True
    opts2, _ = _opts(tmp_path, DEFAULT_SCENARIO)
    ov2 = orch.node_overrides(scenario, opts2, "{}")
    assert "mavlink_key_file" not in ov2["sim_node"] and "mavlink_key_file" not in ov2["mavlink_bridge"]


@pytest.mark.parametrize("content", ["5a" * 31, "not a key", "00" * 32, None])
def test_bad_mavlink_key_files_are_usage_errors_that_do_not_show_the_key(tmp_path, content):
    key = tmp_path / "mavlink.key"
    if content is not None:
        key.write_text(content)
    with pytest.raises(orch.UsageError, match="--mavlink-key-file") as info:
        _opts(tmp_path, DEFAULT_SCENARIO, "--mavlink-key-file", str(key))
    assert content is None or content not in str(info.value)


@pytest.mark.parametrize("flag, value", [("--lockstep-grace", "0"), ("--lockstep-grace", "nan"), ("--rtf", "-1"),
                                         ("--planning-latency", "-0.1"), ("--planning-latency", "inf")])
def test_lockstep_flags_are_checked(tmp_path, flag, value):
    with pytest.raises(orch.UsageError, match=flag):
        _opts(tmp_path, DEFAULT_SCENARIO, "--lockstep", flag, value)


def test_random_scenario_is_written_to_out_and_given_to_the_nodes(tmp_path):
    opts, scenario = _opts(tmp_path, "random:5")
    written = (tmp_path / "out" / "scenario.yaml").resolve()
    assert opts.scenario_path == written and written.is_file()
    assert opts.scenario_name == scenario.name == "random:5"
    assert dataclasses.replace(scenario, path="") == dataclasses.replace(generate(5), path="")
    ov = orch.node_overrides(scenario, opts, "{}")
    assert ov["sim_node"]["scenario_path"] == ov["uav_flow_sensor"]["scenario_path"] == str(written)
    assert ov["global_planner"]["final_targets_xy"] == list(generate(5).final_target)
    # the written file re-runs the same scenario
    _, again = _opts(tmp_path / "again", written)
    assert dataclasses.replace(again, path="") == dataclasses.replace(scenario, path="")


def test_random_scenario_default_out_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(orch, "RUNS_DIR", tmp_path / "runs")
    ns = orch.build_parser().parse_args(["--scenario", "random:3", "--mavlink-port", str(_free_port())])
    opts, _ = orch.resolve_options(ns, now=datetime(2026, 1, 2, 3, 4, 5))
    assert opts.out_dir == (tmp_path / "runs" / "20260102-030405-random_3").resolve()
    assert opts.scenario_path == opts.out_dir / "scenario.yaml" and opts.scenario_path.is_file()


def test_node_command_shape(tmp_path):
    (tmp_path / "mavlink_bridge.yaml").write_text("mavlink_bridge:\n  ros__parameters: {}\n")
    sim, bridge = orch.STACK[0], orch.STACK[1]
    cmd = orch.node_command(bridge, {"connection": "tcp:127.0.0.1:5760", "auto_arm": True},
                            python="PY", config_dir=tmp_path)
    assert cmd == ["PY", "-m", "asv_mavlink.bridge_node", "--ros-args", "-r", "__node:=mavlink_bridge",
                   "--params-file", str(tmp_path / "mavlink_bridge.yaml"), "-p", "use_sim_time:=true",
                   "-p", "connection:='tcp:127.0.0.1:5760'", "-p", "auto_arm:=true"]
    cmd = orch.node_command(sim, {"rtf": 4.0}, python="PY", config_dir=tmp_path)
    assert cmd == ["PY", "-m", "asv_sim.sim_node", "--ros-args", "-r", "__node:=sim_node", "-p", "rtf:=4.0"]


def test_missing_modules_names_the_node():
    specs = [orch.NodeSpec("global_planner", "no_such_package_h3b.node"), orch.NodeSpec("summary", "asv_bringup.summary")]
    assert orch.missing_modules(specs) == ["global_planner (no_such_package_h3b.node)"]


def _status(**kw) -> dict:
    st = dict(state=summ.STATE_COMPLETED, total=5, collected=5, lost=0, remaining=0, elapsed_s=101.5,
              distance_travelled_m=23.25, collisions=0, reef_collisions=0, obstacle_collisions=0,
              min_clearance_reef_m=0.42, min_clearance_obstacle_m=0.31, final_target_reached=True)
    st.update(kw)
    return st


@pytest.mark.parametrize("status, ok", [
    (_status(), True),
    (_status(collected=4, lost=1), False),            # a lost floater is not a clean sweep
    (_status(final_target_reached=False), False),
    (_status(collisions=1, reef_collisions=1), False),
    (_status(total=0, collected=0), True),             # nothing to collect, target reached
    (None, False),
])
def test_mission_success(status, ok):
    assert summ.mission_success(status) is ok


def _summary(status, **kw):
    args = dict(run={"scenario": "s", "seed": 3, "domain_id": 42}, outcome="completed", status=status,
                sim_duration_s=120.0, wall_duration_s=31.0, realtime_factor_achieved=3.9,
                node_restarts={"sim_node": 0, "mavlink_bridge": 2}, nodes_started=["sim_node", "mavlink_bridge"])
    args.update(kw)
    return summ.build_summary(**args)


def test_summary_fields_from_the_last_status(tmp_path):
    s = _summary(_status(min_clearance_obstacle_m=float("inf"), collected=4, lost=1))
    assert (s["collected"], s["total"], s["lost"], s["success"]) == (4, 5, 1, False)
    assert s["mission_time_s"] == 101.5 and s["path_length_m"] == 23.25
    assert s["min_clearance_obstacle_m"] is None and s["min_clearance_m"] == 0.42   # inf (no obstacle) -> none
    assert s["mission_state"] == "COMPLETED" and s["node_restarts"] == {"sim_node": 0, "mavlink_bridge": 2}
    assert _summary(_status())["min_clearance_m"] == 0.31
    path = summ.write_summary(tmp_path / "summary.json", s)
    back = json.loads(path.read_text())                 # strict JSON: no Infinity/NaN tokens
    assert back == json.loads(json.dumps(summ.jsonable(s)))
    table = summ.format_table(s)
    for text in ("4 / 5", "101.5 s", "23.25 m", "0.42 m", "mavlink_bridge=2", "completed"):
        assert text in table


def test_summary_without_status_and_bad_outcome():
    s = _summary(None, outcome="failed", failure="sim_node did not come up; log:\n" + "x" * 500,
                 realtime_factor_achieved=None)
    assert s["success"] is False and s["collected"] is None and s["min_clearance_m"] is None
    table = summ.format_table(s)
    assert "sim_node did not come up" in table and "x" * 100 not in table      # first line only
    assert max(len(line) for line in table.splitlines()) < 120
    with pytest.raises(ValueError, match="outcome"):
        _summary(None, outcome="done")


def test_merge_metrics_keeps_core_keys():
    s = _summary(_status())
    assert summ.merge_metrics(s, {"collected": 0, "energy_j": 12.5, "path_length_m": 23.2504,
                                  "final_target_reached": True}) == ["collected"]   # rounding is no conflict
    assert s["collected"] == 5 and s["energy_j"] == 12.5 and s["path_length_m"] == 23.25


_STUBBORN = r"""
import signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
esc = subprocess.Popen(["sleep", "300"], start_new_session=True)   # escapes the process group
print(esc.pid, flush=True)
while True:
    time.sleep(0.2)
"""


def test_stop_children_escalates_and_leaves_no_orphans(tmp_path):
    """A child that ignores SIGINT gets SIGTERM; a grandchild that left the group is swept."""
    # polite says when it is up: a SIGINT during the interpreter's start-up ends it with 1, not -SIGINT
    polite = orch.Child(orch.NodeSpec("polite", "x"),
                        [sys.executable, "-c", "import time; print('up', flush=True); time.sleep(300)"],
                        dict(os.environ), tmp_path / "polite.log")
    stubborn = orch.Child(orch.NodeSpec("stubborn", "x"), [sys.executable, "-c", _STUBBORN],
                          dict(os.environ), tmp_path / "stubborn.log")
    kids = [polite, stubborn]
    for c in kids:
        c.start()
    deadline = time.monotonic() + 30
    while not (re.search(r"^\d+$", stubborn.log_path.read_text(), re.M)
               and re.search(r"^up$", polite.log_path.read_text(), re.M)) and time.monotonic() < deadline:
        time.sleep(0.05)
    escapee = int(re.findall(r"^(\d+)$", stubborn.log_path.read_text(), re.M)[0])
    said = []
    try:
        killed = orch.stop_children(kids, said.append, sigint_timeout_s=1.0, sigterm_timeout_s=2.0)
    finally:
        for pid in [escapee, polite.proc.pid, stubborn.proc.pid]:
            if psutil.pid_exists(pid):
                os.kill(pid, signal.SIGKILL)
    assert killed == [escapee]
    assert polite.returncode == -signal.SIGINT and stubborn.returncode == -signal.SIGTERM
    assert not psutil.pid_exists(escapee) or psutil.Process(escapee).status() == psutil.STATUS_ZOMBIE
    assert any("stubborn still running: sending SIGTERM" in m for m in said)


# ------------------------------------------------------------------------------------------
# the CLI as a process


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run_cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(RUN_ALL), *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)


def test_bad_scenario_is_refused_before_anything_starts(tmp_path):
    data = yaml.safe_load(DEFAULT_SCENARIO.read_text())
    data["boat"]["start"] = {"x": 3.5, "y": 1.0}                    # inside reef_a
    bad = tmp_path / "bad_start.yaml"
    bad.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    r = _run_cli("--scenario", str(bad), "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert str(bad) in r.stderr and "boat.start" in r.stderr and "reef_a" in r.stderr
    assert not out.exists()                                         # nothing was started or written
    r = _run_cli("--scenario", "no_such_scenario_h3b", "--out", str(out))
    assert r.returncode == 2 and "no_such_scenario_h3b.yaml" in r.stderr and not out.exists()


def _oversized(kind: str) -> tuple[dict, str]:
    """The default scenario made too big in one way; (data, the field the refusal must name)."""
    data = yaml.safe_load(DEFAULT_SCENARIO.read_text())
    if kind == "latitude 90":
        data["home"] = {"latitude_deg": 90.0, "longitude_deg": 0.0}
        return data, "home.latitude_deg"
    if kind == "1e9 m area":
        data["area"]["x_max"] = 1e9
        return data, "area.x_max"
    if kind == "100000 floaters":
        data["floaters"]["positions"] = [[1.0 + (i % 80) * 0.1, 6.0 + (i // 80) * 1e-3] for i in range(100_000)]
        return data, "floaters.positions"
    data["reefs"] = [{"name": "big", "polygon": "RING"}]      # written as flow text below (200 000 vertices)
    return data, "reefs[0].polygon"


def _write_yaml(path: Path, data: dict) -> None:
    text = yaml.dump(data, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper), default_flow_style=None)
    if "RING" in text:
        a = np.linspace(0.0, 2.0 * np.pi, 200_000, endpoint=False)
        ring = ", ".join(f"[{x:.4f}, {y:.4f}]" for x, y in zip(5.0 + 1.5 * np.cos(a), 5.0 + 1.5 * np.sin(a)))
        text = text.replace("RING", f"[{ring}]")
    path.write_text(text)


@pytest.mark.parametrize("kind", ["latitude 90", "1e9 m area", "100000 floaters", "200000-vertex reef"])
def test_oversized_scenario_is_refused_quickly(tmp_path, kind):
    """Each refused with exit 2 naming the field, by run_all.py (within the 60 s the CLI gets) and
    by resolve_options (UsageError), before anything starts."""
    data, field = _oversized(kind)
    path = tmp_path / "oversized.yaml"
    _write_yaml(path, data)
    out = tmp_path / "out"
    r = _run_cli("--scenario", str(path), "--out", str(out), timeout=60)
    assert r.returncode == 2, r.stderr[-2000:]
    assert str(path) in r.stderr and field in r.stderr, r.stderr
    assert ("must be <= 85" if kind == "latitude 90" else "cap of") in r.stderr, r.stderr
    assert not out.exists()
    with pytest.raises(orch.UsageError, match=re.escape(field)):
        _opts(tmp_path, path)


def test_malformed_random_scenario_is_refused(tmp_path):
    out = tmp_path / "out"
    r = _run_cli("--scenario", "random:x1", "--out", str(out))
    assert r.returncode == 2 and "random:SEED" in r.stderr and not out.exists()


def test_unknown_node_is_refused(tmp_path):
    r = _run_cli("--nodes", "sim_node,autopilot", "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "autopilot" in r.stderr and not (tmp_path / "out").exists()


def test_list_scenarios():
    r = _run_cli("--list-scenarios")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    files = sorted(SCENARIO_DIR.glob("*.yaml"))
    assert len(lines) == len(files)
    for line, f in zip(lines, files):
        name, desc = line.split(None, 1)
        assert name == f.stem and desc.strip() == load_scenario(f).description


# ------------------------------------------------------------------------------------------
# real runs


class Orchestrator:
    """bringup/run_all.py as a process on the test's domain; its children found with psutil."""

    def __init__(self, tmp_path: Path, domain_id: int, *args: str) -> None:
        self.out = tmp_path / "run"
        self.port = _free_port()
        self.cmd = [sys.executable, str(RUN_ALL), "--domain-id", str(domain_id), "--out", str(self.out),
                    "--mavlink-port", str(self.port), *args]
        self.log = open(tmp_path / "run_all.out", "w")
        self.proc = subprocess.Popen(self.cmd, stdout=self.log, stderr=subprocess.STDOUT, cwd=REPO,
                                     start_new_session=True)
        self.ps = psutil.Process(self.proc.pid)
        self.seen: dict[int, psutil.Process] = {}

    def children(self) -> list[psutil.Process]:
        try:
            kids = self.ps.children(recursive=True)
        except psutil.NoSuchProcess:
            return []
        for k in kids:
            self.seen.setdefault(k.pid, k)
        return kids

    def child(self, module: str) -> psutil.Process | None:
        for k in self.children():
            try:
                if module in k.cmdline():
                    return k
            except psutil.Error:
                pass
        return None

    def output(self) -> str:
        self.log.flush()
        return Path(self.log.name).read_text(errors="replace")

    def wait(self, timeout: float) -> int:
        """Wait for the exit, noting every child process seen meanwhile (for the orphan check)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.children()
            try:
                return self.proc.wait(timeout=0.2)
            except subprocess.TimeoutExpired:
                pass
        raise AssertionError(f"run_all.py did not end within {timeout} s:\n{self.output()[-3000:]}")

    def summary(self) -> dict:
        return json.loads((self.out / "summary.json").read_text())

    def close(self) -> None:
        self.children()
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        for p in self.seen.values():
            try:
                p.kill()
            except psutil.Error:
                pass
        self.log.close()


@pytest.fixture
def orchestrator(tmp_path, domain_id):
    runs = []

    def start(*args: str) -> Orchestrator:
        o = Orchestrator(tmp_path, domain_id, *args)
        runs.append(o)
        return o

    yield start
    for o in runs:
        o.close()


def _alive(p: psutil.Process) -> bool:
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def _wait_graph(ros, names: set[str], run: Orchestrator, timeout_s: float = 40.0) -> None:
    def up():
        assert run.proc.poll() is None, f"run_all.py ended early:\n{run.output()[-3000:]}"
        run.children()
        return names <= {n for n, _ in ros.node.get_node_names_and_namespaces()}
    ros.wait_for(up, timeout_s, f"nodes {sorted(names)} in the graph")


@needs_sim
def test_drive_through_the_bridge_then_ctrl_c(ros, orchestrator):
    """sim_node + bridge started by run_all.py; cmd_vel forward moves /asv/odom east (start yaw 0);
    Ctrl-C ends the run with code 130, summary 'interrupted', and no child process left."""
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from asv_common import qos

    run = orchestrator("--nodes", "sim_node,mavlink_bridge", "--no-record", "--rtf", "4")
    odom, clock = [], [None]
    ros.node.create_subscription(Odometry, "/asv/odom", lambda m: odom.append(m), qos.STATE)
    ros.node.create_subscription(Clock, "/clock", lambda m: clock.__setitem__(0, m.clock), qos.CLOCK)
    pub = ros.node.create_publisher(TwistStamped, "/asv/cmd_vel", qos.COMMAND)

    def send():
        if clock[0] is not None and odom:          # from the first odometry on: it shows the start
            msg = TwistStamped()
            msg.header.stamp, msg.header.frame_id = clock[0], "base_link"
            msg.twist.linear.x = 0.5
            pub.publish(msg)

    ros.node.create_timer(0.1, send)
    _wait_graph(ros, {"sim_node", "mavlink_bridge"}, run)
    ros.wait_for(lambda: len(odom) > 0, 30, "/asv/odom")
    scenario = load_scenario(DEFAULT_SCENARIO)
    assert abs(odom[0].pose.pose.position.x - scenario.start_xy[0]) < 0.3     # the current only drifts north
    ros.wait_for(lambda: odom[-1].twist.twist.linear.x > 0.3, 40, "the boat under way (forward speed)")
    first = odom[-1]
    x0, y0 = first.pose.pose.position.x, first.pose.pose.position.y
    ros.wait_for(lambda: odom[-1].pose.pose.position.x > x0 + 1.0, 40, "odom moving east")
    last = odom[-1]
    dt = (last.header.stamp.sec - first.header.stamp.sec) + (last.header.stamp.nanosec - first.header.stamp.nanosec) * 1e-9
    current = scenario.flow.velocity([[x0, y0]], 0.0).reshape(-1)[:2]          # uniform 0.1 m/s north
    dx = last.pose.pose.position.x - x0 - current[0] * dt
    dy = last.pose.pose.position.y - y0 - current[1] * dt
    assert dt > 0 and dx > 4 * abs(dy), (dx, dy, dt)       # through the water: east = heading (yaw 0)

    kids = run.children()
    assert {"asv_sim.sim_node", "asv_mavlink.bridge_node"} <= {a for k in kids for a in k.cmdline()}
    os.kill(run.proc.pid, signal.SIGINT)
    assert run.wait(40) == 130
    assert not [p.pid for p in run.seen.values() if _alive(p)], "orphaned child processes"
    s = run.summary()
    assert s["outcome"] == "interrupted" and s["success"] is False
    assert s["nodes_started"] == ["sim_node", "mavlink_bridge"]
    assert s["node_restarts"] == {"sim_node": 0, "mavlink_bridge": 0}
    assert s["domain_id"] == ros.domain_id and s["bag"] is None
    assert s["sim_duration_s"] > 1.0
    assert s["path_length_m"] is not None and s["path_length_m"] > 0.9      # from /sim/mission_status
    assert (run.out / "logs" / "sim_node.log").stat().st_size > 0


@needs_recorder
def test_killed_node_is_restarted_and_recording_finalised(ros, orchestrator):
    """SIGKILL the bridge: run_all.py restarts it and counts it; SIGTERM ends the run; the bag is
    finalised (metadata.yaml, readable MCAP with /clock)."""
    from mcap.reader import make_reader

    run = orchestrator("--nodes", "sim_node,mavlink_bridge", "--rtf", "4")
    _wait_graph(ros, {"recorder", "sim_node", "mavlink_bridge"}, run)
    ros.wait_for(lambda: "all 3 nodes up" in run.output(), 30, "run_all.py done starting")
    # the recorder discovers topics on its own (under load, sim_node's a few seconds after the
    # orchestrator saw the node): the bag can hold /clock only once it records it (the full suite
    # once ended the run before that)
    recorder_log = run.out / "logs" / "recorder.log"
    ros.wait_for(lambda: "recording /clock" in recorder_log.read_text(errors="replace"), 30,
                 "the recorder recording /clock")
    bridge = run.child("asv_mavlink.bridge_node")
    assert bridge is not None
    bridge.kill()

    def restarted():
        b = run.child("asv_mavlink.bridge_node")
        return b is not None and b.pid != bridge.pid
    ros.wait_for(restarted, 20, "a new bridge process")
    bridge_log = run.out / "logs" / "mavlink_bridge.log"

    def second_bridge_running():      # the restarted process logs as the node (after 'start #2')
        return "[mavlink_bridge]" in bridge_log.read_text(errors="replace").partition("start #2:")[2].partition("\n")[2]
    ros.wait_for(second_bridge_running, 30, "the restarted bridge running as mavlink_bridge")
    assert "restart 1/3" in run.output()
    run.children()
    os.kill(run.proc.pid, signal.SIGTERM)
    assert run.wait(60) == 128 + signal.SIGTERM
    assert not [p.pid for p in run.seen.values() if _alive(p)], "orphaned child processes"
    s = run.summary()
    assert s["outcome"] == "interrupted"
    assert s["node_restarts"] == {"recorder": 0, "sim_node": 0, "mavlink_bridge": 1}
    assert len(s["node_pids"]["mavlink_bridge"]) == 2
    bag = Path(s["bag"])
    assert (bag / "metadata.yaml").is_file()
    mcaps = sorted(bag.glob("*.mcap"))
    assert mcaps
    with open(mcaps[0], "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None, "MCAP not finalised (no summary section)"
    topics = {ch.topic for ch in summary.channels.values()}
    assert "/clock" in topics


@needs_sim
def test_run_ends_by_itself_on_timeout(orchestrator):
    run = orchestrator("--nodes", "asv_sim", "--no-record", "--rtf", "4", "--timeout", "16")
    rc = run.wait(45)
    out = run.output()
    assert run.seen, "no child process was seen"
    assert rc == 1, out[-3000:]
    s = run.summary()
    assert s["outcome"] == "timeout" and s["success"] is False, out[-3000:]
    assert s["sim_duration_s"] >= 16.0 and s["nodes_started"] == ["sim_node"]
    assert s["realtime_factor_achieved"] is not None and s["realtime_factor_achieved"] > 1.0
    assert "sim " in out and "outcome" in out                   # progress line and summary table
    # the simulator was held at HOLD_RTF while starting, released at (nearly) sim t = 0
    released = re.search(r"simulator released: rtf [\d.]+ -> 4.0 at sim t = ([\d.]+) s", out)
    assert released and float(released.group(1)) < 1.0, out[-3000:]
    assert not [p.pid for p in run.seen.values() if _alive(p)]


@needs_sim
def test_random_scenario_runs_from_its_written_file(orchestrator):
    run = orchestrator("--scenario", "random:11", "--nodes", "asv_sim", "--no-record", "--rtf", "4", "--timeout", "3")
    rc = run.wait(60)
    s = run.summary()
    assert rc == 1 and s["outcome"] == "timeout", run.output()[-3000:]
    assert s["scenario"] == "random:11" and s["scenario_path"] == str((run.out / "scenario.yaml").resolve())
    assert s["total"] == len(generate(11).floaters)              # sim_node simulated the generated scenario


@needs_sim
def test_node_that_does_not_come_up_fails_the_start(orchestrator):
    run = orchestrator("--nodes", "sim_node,mavlink_bridge", "--no-record", "--start-timeout", "0.05")
    assert run.wait(30) == 1
    s = run.summary()
    assert s["outcome"] == "failed" and s["success"] is False
    assert "sim_node did not appear in the ROS graph within" in s["failure"]
    assert s["nodes_started"] == ["sim_node"]                   # the bridge was never started
    pids = s["node_pids"]["sim_node"]
    assert len(pids) == 1 and not psutil.pid_exists(pids[0])     # stopped (and reaped)


@needs_sim
def test_lockstep_run_names_the_node_that_holds_a_barrier(orchestrator):
    """--lockstep with a bridge that stops answering (SIGSTOP): after --lockstep-grace wall seconds
    the run fails naming mavlink_bridge, and stops cleanly (no process left)."""
    run = orchestrator("--nodes", "sim_node,mavlink_bridge", "--no-record", "--lockstep",
                       "--lockstep-grace", "6", "--timeout", "120")
    deadline = time.monotonic() + 90

    def sim_time() -> float:       # from the progress lines: the mission is under way once it moves
        times = re.findall(r"\[run_all\] sim\s+([\d.]+) s", run.output())
        return float(times[-1]) if times else 0.0
    while sim_time() < 1.0:
        assert time.monotonic() < deadline and run.proc.poll() is None, run.output()[-3000:]
        time.sleep(0.2)
    bridge = None
    while bridge is None and time.monotonic() < deadline:
        bridge = run.child("asv_mavlink.bridge_node")
    bridge.send_signal(signal.SIGSTOP)
    try:
        rc = run.wait(90)
    finally:
        if _alive(bridge):
            bridge.send_signal(signal.SIGCONT)
    s = run.summary()
    assert rc == 1 and s["outcome"] == "failed", run.output()[-3000:]
    assert "lockstep: sim time stuck" in s["failure"] and "/mavlink_bridge" in s["failure"], s["failure"]
    assert s["lockstep"] is True and "planning_latency_s = 0.3 s" in s["latency_rule"]
    assert s["sim_duration_s"] > 0.0                       # it did run until the bridge stopped
    assert not [p.pid for p in run.seen.values() if _alive(p)], "orphaned child processes"


# ------------------------------------------------------------------------------------------
# faults: a killed recorder, a dead simulator, a bounded stop


def _sim_time(run: Orchestrator) -> float:
    """The last sim time of the progress lines (0 before the first)."""
    times = re.findall(r"\[run_all\] sim\s+([\d.]+) s", run.output())
    return float(times[-1]) if times else 0.0


def _wait_sim_time(run: Orchestrator, t_s: float, wall_s: float = 180.0) -> None:
    deadline = time.monotonic() + wall_s
    while _sim_time(run) < t_s:
        assert time.monotonic() < deadline and run.proc.poll() is None, run.output()[-3000:]
        run.children()
        time.sleep(0.2)


@needs_recorder
@pytest.mark.integration
@pytest.mark.timeout(900)
def test_recorder_killed_mid_mission_restarts_into_the_same_bag_and_the_mission_ends(orchestrator):
    """SIGKILL of the recorder 20 s into a lockstep mission: restarted, it continues the bag in a
    new file; the mission runs to its end; every file of the bag is read by rosbags (the bag) and
    by mcap_ros2 (each file, through its summary), the counts in metadata.yaml are the files'."""
    from mcap.reader import make_reader
    from test_bag import mcap_decode_all, rosbags_decode_all

    run = orchestrator("--scenario", "static", "--lockstep", "--timeout", "150")
    _wait_sim_time(run, 20.0)
    rec = run.child("asv_bringup.recorder")
    assert rec is not None
    rec.kill()
    rc = run.wait(600)
    s = run.summary()
    assert s["outcome"] == "completed", run.output()[-3000:]
    assert rc == (0 if s["success"] else 1)
    assert s["node_restarts"]["recorder"] == 1 and len(s["node_pids"]["recorder"]) == 2
    assert "evaluation_error" not in s, s.get("evaluation_error")
    bag_dir = Path(s["bag"])
    info = bag.read_metadata(bag_dir)
    assert info["relative_file_paths"] == ["bag_0.mcap", "bag_1.mcap"], info["relative_file_paths"]
    per_file = []
    for name in info["relative_file_paths"]:
        with open(bag_dir / name, "rb") as fh:
            assert make_reader(fh).get_summary() is not None, f"{name} not finished (no summary)"
        per_file.append(mcap_decode_all(bag_dir / name))
    assert [f["message_count"] for f in info["files"]] == [len(m) for m in per_file]
    assert all(len(m) > 100 for m in per_file)
    _, everything = rosbags_decode_all(bag_dir)
    assert len(everything) == info["message_count"] == sum(len(m) for m in per_file)
    last = [p for t, _, p in per_file[1] if t == "/sim/mission_status"][-1]
    assert last["state"] == 2 and last["collected"] == s["collected"]      # the end is in the new file


@needs_sim
@pytest.mark.integration
def test_sim_node_death_ends_the_run_as_failed_with_its_collisions_kept(ros, orchestrator):
    """The boat driven east into reef_a (a contact), then SIGKILL of sim_node: not restarted (a new
    world would start from zero and forget the contact); the run fails at once (exit 1), the
    summary keeps the last mission status (the collision, the distance)."""
    from geometry_msgs.msg import TwistStamped
    from rosgraph_msgs.msg import Clock
    from asv_common import qos
    from asv_uav_msgs.msg import MissionStatus

    run = orchestrator("--nodes", "sim_node,mavlink_bridge", "--no-record", "--rtf", "4")
    seen: list = []
    clock = [None]
    ros.node.create_subscription(MissionStatus, "/sim/mission_status", seen.append, qos.STATE)
    ros.node.create_subscription(Clock, "/clock", lambda m: clock.__setitem__(0, m.clock), qos.CLOCK)
    pub = ros.node.create_publisher(TwistStamped, "/asv/cmd_vel", qos.COMMAND)

    def send():
        if clock[0] is not None:
            msg = TwistStamped()
            msg.header.stamp, msg.header.frame_id = clock[0], "base_link"
            msg.twist.linear.x = 0.5                       # east from (1, 1): reef_a at x = 3
            pub.publish(msg)

    ros.node.create_timer(0.1, send)
    _wait_graph(ros, {"sim_node", "mavlink_bridge"}, run)
    # ten statuses with the contact (0.5 s wall at 20 per s): the orchestrator's own subscription
    # has had one of them too before the kill (it takes them in its own process, on a loaded machine later)
    ros.wait_for(lambda: sum(1 for m in seen if m.collisions >= 1) >= 10, 90, "the boat against reef_a")
    sim = run.child("asv_sim.sim_node")
    sim.kill()
    killed_at = time.monotonic()
    ros.wait_for(lambda: run.proc.poll() is not None, 40, "run_all.py ending")   # (spins: the last statuses)
    rc = run.wait(5)
    s = run.summary()
    assert rc == 1 and s["outcome"] == "failed" and s["success"] is False, run.output()[-3000:]
    assert "sim_node exited" in s["failure"] and "cannot be restarted mid-mission" in s["failure"]
    assert s["node_restarts"]["sim_node"] == 0 and len(s["node_pids"]["sim_node"]) == 1
    assert s["sim_clock_resets"] == 0
    last = seen[-1]
    assert s["collisions"] == last.collisions >= 1 and s["reef_collisions"] == last.reef_collisions >= 1
    assert s["path_length_m"] == pytest.approx(last.distance_travelled_m, abs=0.05)
    assert s["mission_time_s"] == pytest.approx(last.elapsed_s, abs=0.6)
    assert time.monotonic() - killed_at < 40.0
    assert not [p.pid for p in run.seen.values() if _alive(p)], "orphaned child processes"


@needs_recorder
@pytest.mark.integration
@pytest.mark.parametrize("budget", [None, 3.0])
def test_sigterm_ends_the_run_within_the_stop_budget(orchestrator, budget):
    """SIGTERM in a whole-stack lockstep mission: every node and the orchestrator end within the
    stop budget (30 s by default); with a budget too short for the evaluation, the summary says it
    was skipped or cut instead of running on."""
    args = ["--scenario", "uniform_0p05", "--lockstep", "--timeout", "150"]
    run = orchestrator(*args, *(["--stop-budget", str(budget)] if budget else []))
    _wait_sim_time(run, 25.0)
    run.children()
    t0 = time.monotonic()
    os.kill(run.proc.pid, signal.SIGTERM)
    limit = budget or orch.DEFAULT_STOP_BUDGET_S
    rc = run.wait(limit + 30.0)
    took = time.monotonic() - t0
    assert rc == 128 + signal.SIGTERM
    assert took < limit + 1.0, (took, run.output()[-3000:])        # the interpreter's own exit: < 1 s
    assert not [p.pid for p in run.seen.values() if _alive(p)], "orphaned child processes"
    s = run.summary()
    assert s["outcome"] == "interrupted"
    if budget is None and "post_processing" not in s:          # the evaluation fitted in the budget
        assert s.get("recording_rrd") and "evaluation_error" not in s, s.get("evaluation_error")
    else:                     # it did not (3 s: never; 30 s: a loaded machine): said, no artifacts
        assert s["post_processing"]["evaluation"].startswith(("cut after", "skipped")), s["post_processing"]
        assert "recording_rrd" not in s


@pytest.mark.parametrize("alive, rc, restarts, level, message", [
    (True, None, 0, 0, "running"),
    (True, None, 2, 1, "running, restarted 2 time(s)"),
    (False, -11, 1, 2, "not running (exit code -11)"),
])
def test_node_health_levels(alive, rc, restarts, level, message):
    h = orch.node_health("dwa_controller", alive, rc, restarts, 123, 4.5)
    assert (h.name, h.level, h.message) == ("dwa_controller", level, message)
    assert dict(h.values) == {"pid": "123", "restarts": str(restarts), "cpu_s": "4.50"}
