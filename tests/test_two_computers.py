"""Two computers: the UAV's nodes (uav_flow_sensor, floater_tracker, drift_predictor) in one Linux
network namespace, the boat's (sim_node with its autopilot, mavlink_bridge, global_planner,
dwa_controller, the recorder) in another, joined only by a veth pair whose two
addresses exist only inside those namespaces. DDS discovery crosses the link through
ROS_STATIC_PEERS (the other side's address; discovery range stays LOCALHOST, no multicast, as over
a radio link), and the mission works: the boat gets the UAV's map, tracks and predictions, plans
and collects floaters. docs/deploy.md says how to do the same on two real computers.

Needs root (``ip netns add``); skipped, saying why, where that is not allowed.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[1]
UAV_NODES = "uav_flow_sensor,floater_tracker,drift_predictor"
BOAT_NODES = "sim_node,mavlink_bridge,global_planner,dwa_controller"
SIM_TIMEOUT_S = 120.0


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)


@pytest.fixture
def two_hosts():
    """Two network namespaces with a veth pair between them: (uav ns, boat ns, uav addr, boat addr)."""
    if os.geteuid() != 0:
        pytest.skip("needs root for ip netns")
    tag = f"{os.getpid() % 100000}"
    uav, boat = f"asvu{tag}", f"asvb{tag}"
    addr = {uav: "10.213.7.1", boat: "10.213.7.2"}
    made = []
    try:
        for ns in (uav, boat):
            r = _ip("netns", "add", ns)
            if r.returncode != 0:
                pytest.skip(f"ip netns add is not allowed here: {r.stderr.strip()}")
            made.append(ns)
        steps = [("link", "add", f"vu{tag}", "type", "veth", "peer", "name", f"vb{tag}"),
                 ("link", "set", f"vu{tag}", "netns", uav), ("link", "set", f"vb{tag}", "netns", boat)]
        for ns, dev in ((uav, f"vu{tag}"), (boat, f"vb{tag}")):
            steps += [("-n", ns, "link", "set", "lo", "up"), ("-n", ns, "addr", "add", f"{addr[ns]}/30", "dev", dev),
                      ("-n", ns, "link", "set", dev, "up")]
        for step in steps:
            r = _ip(*step)
            assert r.returncode == 0, f"ip {' '.join(step)}: {r.stderr}"
        yield uav, boat, addr[uav], addr[boat], f"vb{tag}"
    finally:
        for ns in made:
            _ip("netns", "del", ns)


def _run_all(ns: str, peer: str, domain_id: int, out: Path, nodes: str, record: bool) -> subprocess.Popen:
    # UDP only: without it Fast DDS would carry the data through shared memory (/dev/shm is shared
    # by the namespaces), which two real computers do not have
    env = dict(os.environ, ROS_STATIC_PEERS=peer, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               FASTDDS_BUILTIN_TRANSPORTS="UDPv4")
    cmd = ["ip", "netns", "exec", ns, sys.executable, str(REPO / "bringup" / "run_all.py"), "--scenario", "static",
           "--nodes", nodes, "--timeout", str(SIM_TIMEOUT_S), "--domain-id", str(domain_id), "--out", str(out)]
    if not record:
        cmd.append("--no-record")
    return subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _topic_counts(bag_dir: Path) -> dict[str, int]:
    with open(bag_dir / "bag_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    return {ch.topic: summary.statistics.channel_message_counts.get(cid, 0) for cid, ch in summary.channels.items()}


@pytest.mark.integration
@pytest.mark.timeout(900)
def test_uav_and_boat_on_two_hosts(two_hosts, domain_id, tmp_path):
    uav_ns, boat_ns, uav_addr, boat_addr, boat_dev = two_hosts
    # each host has only its loopback and its end of the link, and no route out
    for ns in (uav_ns, boat_ns):
        links = json.loads(subprocess.run(["ip", "-n", ns, "-j", "link"], capture_output=True, text=True).stdout)
        assert len(links) == 2 and {ln["ifname"] for ln in links} >= {"lo"}, links
        routes = subprocess.run(["ip", "-n", ns, "route"], capture_output=True, text=True).stdout
        assert "default" not in routes, routes

    boat = _run_all(boat_ns, uav_addr, domain_id, tmp_path / "boat", BOAT_NODES, record=True)
    uav = _run_all(uav_ns, boat_addr, domain_id, tmp_path / "uav", UAV_NODES, record=False)
    try:
        boat_log = boat.communicate(timeout=SIM_TIMEOUT_S / 1.0 + 300)[0]
    finally:
        if uav.poll() is None:
            uav.send_signal(2)
        uav_log = uav.communicate(timeout=120)[0]
    link = subprocess.run(["ip", "-n", boat_ns, "-s", "-j", "link", "show", "dev", boat_dev],
                          capture_output=True, text=True).stdout
    received = json.loads(link)[0]["stats64"]["rx"]["bytes"]
    summary = json.loads((tmp_path / "boat" / "summary.json").read_text())
    tail = boat_log[-3000:] + "\n--- uav ---\n" + uav_log[-3000:]
    assert summary.get("failure") is None, tail
    counts = _topic_counts(tmp_path / "boat" / "bag")
    for topic in ("/uav/water_map", "/tracker/tracks", "/predictor/predictions"):     # from the UAV's host
        assert counts.get(topic, 0) > 0, f"{topic} did not cross the link: {tail}"
    assert counts.get("/planner/plan", 0) > 0, tail
    assert received > 100_000, f"only {received} bytes crossed the link"
    assert summary["collected"] >= 1 and summary["path_length_m"] > 2.0, tail           # the mission works
