"""MAVProxy itself (1.8.75, from PyPI, in the test's own virtual environment) against sim_node.

What a ground-station user sees on connect and at the prompt: the whole parameter list (MAVLink
FTP is refused at once, so it falls back to the parameter protocol without a timeout), no phantom
"fence breach", the mission and fence lists answered, GUIDED and arm acknowledged, a write outside
ArduPilot's range refused, and MAVProxy's ``velocity`` command (a LOCAL_NED target) moving the boat
north in the simulator's truth. Skipped, saying why, only when MAVProxy cannot be installed.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time

import pytest

from asv_sim.ap_params import TABLE

from rostest_helpers import REPO
from test_autopilot_mavlink import SCENARIO, free_port

MAVPROXY = "mavproxy==1.8.75"


@pytest.fixture(scope="session")
def mavproxy():
    """The command running MAVProxy from a venv of its own (it brings its own pymavlink; nothing
    leaks into ours), kept in build/ (git-ignored) once it installed."""
    cache = REPO / "build" / "test-tools" / MAVPROXY.replace("==", "-")
    cache.mkdir(parents=True, exist_ok=True)
    venv = cache / "venv"
    cmd = [str(venv / "bin" / "python"), "-m", "MAVProxy.mavproxy"]
    if (venv / "installed").is_file():
        return cmd
    building = cache / f"venv.{os.getpid()}"
    shutil.rmtree(building, ignore_errors=True)
    try:
        subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(building)], check=True,
                       capture_output=True, timeout=300)
        subprocess.run([str(building / "bin" / "python"), "-m", "pip", "install", "-q", MAVPROXY], check=True,
                       capture_output=True, timeout=600)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        shutil.rmtree(building, ignore_errors=True)
        out = getattr(exc, "stderr", b"") or b""
        pytest.skip(f"cannot install {MAVPROXY} into a test venv: {out.decode(errors='replace')[-300:]}")
    (building / "installed").write_text(MAVPROXY + "\n")
    shutil.rmtree(venv, ignore_errors=True)
    building.rename(venv)                     # `python -m` needs no script shebang with the old path
    return cmd


class Console:
    """MAVProxy's prompt over pipes; its output collected line by line by a reader thread."""

    def __init__(self, cmd: list[str], port: int, state_dir) -> None:
        self.proc = subprocess.Popen([*cmd, "--master", f"tcp:127.0.0.1:{port}", "--state-basedir",
                                      str(state_dir)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, cwd=state_dir)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def text(self) -> str:
        return "\n".join(self.lines)

    def send(self, command: str) -> int:
        mark = len(self.lines)
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return mark

    def wait(self, ros, fragment: str, since: int = 0, timeout_s: float = 30.0) -> str:
        found = []

        def seen():
            found[:] = [ln for ln in self.lines[since:] if fragment in ln]
            return bool(found) or self.proc.poll() is not None
        ros.wait_for(seen, timeout_s, f"MAVProxy printing {fragment!r}")
        assert found, f"MAVProxy exited without {fragment!r}:\n{self.text()[-3000:]}"
        return found[0]

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send("exit")
                self.proc.wait(timeout=15)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(timeout=10)


@pytest.mark.integration
def test_mavproxy_sees_a_rover_boat_and_drives_it(ros, tmp_path, mavproxy):
    from nav_msgs.msg import Odometry

    from asv_common import qos

    path = tmp_path / "open_water.yaml"
    path.write_text(SCENARIO)
    port = free_port()
    ros.start("asv_sim.sim_node", params={"scenario_path": str(path), "rtf": 2.0, "mavlink_port": port},
              name="sim_node", log_dir=tmp_path)
    truth = []
    ros.node.create_subscription(Odometry, "/sim/odom", lambda m: truth.append(m.pose.pose.position), qos.STATE)
    ros.wait_for(lambda: bool(truth), 60.0, "/sim/odom")
    state = tmp_path / "mavproxy"
    state.mkdir()
    con = Console(mavproxy, port, state)
    try:
        started = time.monotonic()
        con.wait(ros, f"Received {len(TABLE)} parameters", timeout_s=60.0)
        params_s = time.monotonic() - started
        mark = con.send("wp list")
        assert "Requesting 0 waypoints" in con.wait(ros, "waypoints", mark)
        mark = con.send("fence list")
        assert "Requesting 0 fence items" in con.wait(ros, "fence", mark)
        mark = con.send("param show FRAME_CLASS")
        assert con.wait(ros, "FRAME_CLASS", mark).split()[-1] == "2.0"
        mark = con.send("param set GUID_TIMEOUT 100")
        con.wait(ros, "Param write denied (GUID_TIMEOUT", mark)
        mark = con.send("mode GUIDED")
        con.wait(ros, "DO_SET_MODE: ACCEPTED", mark)
        mark = con.send("arm throttle")
        con.wait(ros, "COMPONENT_ARM_DISARM: ACCEPTED", mark)
        y0 = truth[-1].y

        def moved_north():
            if len(truth) % 10 == 0:
                con.send("velocity 0.5 0 0")                 # north 0.5 m/s, LOCAL_NED; GUID_TIMEOUT 3 s
            return truth[-1].y - y0 > 1.0
        ros.wait_for(moved_north, 60.0, "the boat 1 m north under MAVProxy's velocity command")
        text = con.text().lower()
        assert "fence breach" not in text and "arming checks disabled" not in text
        assert params_s < 30.0                                # no FTP timeout before the parameter list
    finally:
        con.close()
