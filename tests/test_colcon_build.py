"""``colcon build`` of src/ and bringup/ in a fresh workspace (colcon from PyPI, the venv as the
only underlay) builds every package; nodes and data then come from that install tree: sim_node
finds its scenario under share/asv_bringup, tf_publisher (with the built tf2_msgs) publishes
/tf_static, and the launch file is installed. The interface packages' generated C code dominates
the build time (colcon from PyPI has only the sequential executor): 25 min wall on 2 cores under a
load average of 17, hence the long timeout."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)
PACKAGE_DIRS = sorted([p.parent for p in (REPO / "src").glob("*/package.xml")] + [REPO / "bringup"])
PYVER = f"python{sys.version_info.major}.{sys.version_info.minor}"


def _name(pkg_dir: Path) -> str:
    return ET.parse(pkg_dir / "package.xml").getroot().findtext("name")


def _copy_sources(ws: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build", "install", "log", ".pytest_cache")
    for pkg in PACKAGE_DIRS:
        shutil.copytree(pkg, ws / "src" / pkg.name, ignore=ignore)


def workspace_env(install: Path | None = None) -> dict:
    """The environment without the repository's own install/ and sources: the venv as the underlay,
    plus the workspace's merged install tree when given (what ``source install/setup.bash`` does)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH")}
    prefixes = ([str(install)] if install else []) + [str(VENV)]
    env["AMENT_PREFIX_PATH"] = env["CMAKE_PREFIX_PATH"] = os.pathsep.join(prefixes)
    libs = ([str(install / "lib")] if install else []) + [p for p in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep)
                                                          if p and not p.startswith(str(REPO / "install"))]
    env["LD_LIBRARY_PATH"] = os.pathsep.join(libs)
    if install:
        env["PYTHONPATH"] = str(install / "lib" / PYVER / "site-packages")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


@pytest.fixture(scope="module")
def built_workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp("colcon_ws")
    _copy_sources(ws)
    env = workspace_env()
    env["MAKEFLAGS"] = f"-j{os.cpu_count() or 1}"
    cmd = [sys.executable, "-m", "colcon", "--log-base", str(ws / "log"), "build", "--merge-install",
           "--base-paths", str(ws / "src"), "--build-base", str(ws / "build"), "--install-base", str(ws / "install"),
           "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}",
           "-DBUILD_TESTING=OFF"]
    proc = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=1500)
    return ws, proc


@pytest.mark.integration
@pytest.mark.timeout(2700)
def test_colcon_builds_every_package(built_workspace):
    ws, proc = built_workspace
    assert proc.returncode == 0, (proc.stdout[-3000:] + proc.stderr[-3000:])
    install = ws / "install"
    index = install / "share" / "ament_index" / "resource_index" / "packages"
    assert sorted(p.name for p in index.iterdir()) == sorted(_name(p) for p in PACKAGE_DIRS)
    share = install / "share" / "asv_bringup"
    assert (share / "launch" / "cleanup.launch.py").is_file()
    assert {p.name for p in (share / "config").glob("*.yaml")} == {p.name for p in (REPO / "bringup" / "config").glob("*.yaml")}
    assert (share / "scenarios" / "static.yaml").is_file()
    for pkg, exe in (("asv_sim", "sim_node"), ("asv_mavlink", "mavlink_bridge"), ("dwa_controller", "dwa_controller"),
                     ("asv_bringup", "recorder"), ("asv_bringup", "replay"), ("asv_bringup", "viewer"),
                     ("asv_bringup", "tf_publisher"), ("asv_bringup", "mission_monitor")):
        assert os.access(install / "lib" / pkg / exe, os.X_OK), f"lib/{pkg}/{exe}"


@pytest.mark.integration
@pytest.mark.timeout(2700)
def test_installed_tree_finds_its_data(built_workspace):
    ws, proc = built_workspace
    if proc.returncode != 0:
        pytest.fail("colcon build failed (see test_colcon_builds_every_package)")
    code = ("import asv_common.share as s, asv_world.scenario as sc, asv_bringup.config as c; "
            "print(s.__file__); print(s.bringup_share()); print(sc.resolve_scenario('static')); print(c.CONFIG_DIR)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ws, env=workspace_env(ws / "install"),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    module, share, scenario, config = out.stdout.split()
    install = ws / "install"
    assert Path(module).is_relative_to(install)                  # the installed module, not the source tree
    assert Path(share) == install / "share" / "asv_bringup"
    assert Path(scenario) == install / "share" / "asv_bringup" / "scenarios" / "static.yaml"
    assert Path(config) == install / "share" / "asv_bringup" / "config"


@pytest.mark.integration
@pytest.mark.timeout(2700)
def test_a_node_starts_from_the_install_tree(built_workspace, domain_id):
    ws, proc = built_workspace
    if proc.returncode != 0:
        pytest.fail("colcon build failed (see test_colcon_builds_every_package)")
    install = ws / "install"
    env = workspace_env(install)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    # a subscriber from the installed tf2_msgs gets the installed tf_publisher's latched /tf_static
    listener = ("import sys, rclpy; from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy; "
                "from tf2_msgs.msg import TFMessage; rclpy.init(); n = rclpy.create_node('listener'); got = []; "
                "q = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL); "
                "n.create_subscription(TFMessage, '/tf_static', lambda m: got.append(m), q); "
                "import time; t = time.monotonic()\n"
                "while not got and time.monotonic() - t < 60: rclpy.spin_once(n, timeout_sec=0.2)\n"
                "print(TFMessage.__module__, [(x.header.frame_id, x.child_frame_id) for m in got for x in m.transforms])")
    node = subprocess.Popen([str(install / "lib" / "asv_bringup" / "tf_publisher")], env=env, cwd=ws,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out = subprocess.run([sys.executable, "-c", listener], env=env, cwd=ws, capture_output=True, text=True,
                             timeout=120)
    finally:
        node.send_signal(2)
        try:
            node_out = node.communicate(timeout=20)[0]
        except subprocess.TimeoutExpired:
            node.kill()
            node_out = node.communicate()[0]
    assert out.returncode == 0, out.stderr[-2000:] + node_out[-2000:]
    assert "[('uav_base_link', 'uav_camera')]" in out.stdout, out.stdout + node_out[-2000:]
    assert node.returncode == 0, node_out[-2000:]
