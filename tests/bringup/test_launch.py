"""bringup/launch/cleanup.launch.py run by ROS 2's own launch (real ``launch``/``launch_ros`` when
installed, else the Jazzy sources in ../shared/ros-launch), in lockstep and in real time in a
namespace: the mission runs (the boat moves, a floater is collected, the monitor reports the end)
and every process finishes cleanly."""
from __future__ import annotations

import importlib.util
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from asv_bringup import orchestrator as orch

REPO = Path(__file__).resolve().parents[2]
SHARED_LAUNCH = REPO.parent / "shared" / "ros-launch"
LAUNCH_FILE = REPO / "bringup" / "launch" / "cleanup.launch.py"
RUNNER = ("import sys; from ros2launch.api import launch_a_launch_file; "
          "sys.exit(launch_a_launch_file(launch_file_path=sys.argv[1], launch_file_arguments=sys.argv[2:], "
          "noninteractive=True))")


def launch_pythonpath() -> list[str] | None:
    """Extra PYTHONPATH entries for launch: none with a real ROS 2 install, the sources of
    ../shared/ros-launch otherwise; None when neither exists."""
    if importlib.util.find_spec("launch_ros") is not None and importlib.util.find_spec("ros2launch") is not None:
        return []
    src = SHARED_LAUNCH / "src"
    if not src.is_dir():
        return None
    return [str(src / p) for p in ("launch", "launch_ros", "ros2launch", "launch_xml", "launch_yaml")] + \
        [str(SHARED_LAUNCH / "stub")]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_launch(args: list[str], domain_id: int, tmp_path: Path, timeout_s: float = 420.0) -> subprocess.CompletedProcess:
    extra = launch_pythonpath()
    if extra is None:
        pytest.skip("neither ROS 2 launch (import launch_ros) nor ../shared/ros-launch is available")
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(tmp_path / "ros_log"))
    env["PYTHONPATH"] = os.pathsep.join(extra + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return subprocess.run([sys.executable, "-c", RUNNER, str(LAUNCH_FILE), *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=timeout_s)


def boat_track(bag_dir: Path, topic: str = "/asv/odom") -> list[tuple[float, float]]:
    with open(bag_dir / "bag_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.pose.pose.position.x, m.pose.pose.position.y)
                for _s, _c, _m, m in reader.iter_decoded_messages(topics=[topic])]


@pytest.mark.integration
@pytest.mark.timeout(600)
@pytest.mark.parametrize("mode, namespace, timeout_s", [
    ("lockstep", "/", 40),          # the same mission on any machine load
    ("real time", "/asv2", 60),     # the default pacing (mission_monitor releases sim_node's rtf), a namespace
])
def test_cleanup_launch_runs_the_mission_and_shuts_down_cleanly(mode, namespace, timeout_s, domain_id, tmp_path):
    out = tmp_path / "out"
    args = ["scenario:=static", "seed:=1", f"timeout:={timeout_s}", f"out:={out}", f"namespace:={namespace}"]
    proc = run_launch(args + (["lockstep:=true"] if mode == "lockstep" else []), domain_id, tmp_path)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-4000:]
    ended = re.search(r"\[mission_monitor\] mission (completed|timeout): collected (\d+)/(\d+)", log)
    assert ended, log[-4000:]
    assert int(ended.group(2)) >= 1, ended.group(0)                       # a floater collected
    started = re.findall(r"process started with pid \[(\d+)\]", log)
    finished = re.findall(r"process has finished cleanly \[pid (\d+)\]", log)
    # the stack's nodes, the recorder and the monitor
    assert len(started) == len(orch.STACK) + 2 and sorted(finished) == sorted(started), log[-4000:]
    assert "process has died" not in log and "failed to terminate" not in log, log[-4000:]

    prefix = "" if namespace == "/" else namespace
    track = boat_track(out / "bag", prefix + "/asv/odom")
    assert len(track) > 50
    x0, y0 = track[0]
    assert max(abs(x - x0) + abs(y - y0) for x, y in track) > 2.0          # the boat moved
