"""The TF tree of a short run, as RViz, Foxglove and rosbag readers see it: the bag's /tf holds
tf2_msgs/msg/TFMessage with the official type hash, decoded by rosbags with its own Jazzy type
store (independent of the project's definitions), ``map <- odom <- base_link`` at the odometry's
pose and ``map <- uav_base_link``; /tf_static holds the UAV camera. And the orchestrator's
/diagnostics (diagnostic_msgs) name every node of the run."""
from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

REPO = Path(__file__).resolve().parents[2]
TF_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"   # rosbags' Jazzy store


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stamp(h) -> int:
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


@pytest.mark.integration
@pytest.mark.timeout(450)
def test_short_run_bag_has_the_tf_tree(domain_id, tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, str(REPO / "bringup" / "run_all.py"), "--scenario", "static", "--lockstep",
           "--timeout", "10", "--domain-id", str(domain_id), "--mavlink-port", str(free_port()), "--out", str(out)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert (out / "bag" / "metadata.yaml").is_file(), proc.stderr[-3000:]

    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([out / "bag"], default_typestore=store) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        for topic in ("/tf", "/tf_static"):
            assert topic in by_topic, f"no {topic} in the bag ({sorted(by_topic)})"
            assert by_topic[topic].msgtype == "tf2_msgs/msg/TFMessage"
            assert by_topic[topic].digest == TF_HASH
        tf = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages([by_topic["/tf"]])]
        static = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages([by_topic["/tf_static"]])]
        diagnostics = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages([by_topic["/diagnostics"]])]
        odom = {_stamp(m.header): m.pose.pose for m in
                (reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages([by_topic["/asv/odom"]]))}

    # the orchestrator's node health: every node of the run, running
    assert diagnostics, "no /diagnostics"
    last = {st.name: st for st in diagnostics[-1].status}
    assert set(last) == {f"run_all: {n}" for n in ("recorder", "sim_node", "mavlink_bridge", "uav_flow_sensor",
                                                   "floater_tracker", "drift_predictor", "global_planner",
                                                   "dwa_controller")}, sorted(last)
    assert all(st.level == 0 and st.message == "running" for st in last.values()), last

    edges = {(t.header.frame_id, t.child_frame_id) for m in tf for t in m.transforms}
    assert edges == {("map", "odom"), ("odom", "base_link"), ("map", "uav_base_link")}
    assert {(t.header.frame_id, t.child_frame_id) for m in static for t in m.transforms} == {("uav_base_link", "uav_camera")}

    boat = [t for m in tf for t in m.transforms if t.child_frame_id == "base_link"]
    assert len(boat) >= 20                                     # the odometry runs at several Hz
    matched = 0
    for t in boat:
        pose = odom.get(_stamp(t.header))
        if pose is None:
            continue
        matched += 1
        tr, q = t.transform.translation, t.transform.rotation
        assert (tr.x, tr.y, tr.z) == pytest.approx((pose.position.x, pose.position.y, pose.position.z), abs=1e-9)
        assert (q.x, q.y, q.z, q.w) == pytest.approx((pose.orientation.x, pose.orientation.y,
                                                      pose.orientation.z, pose.orientation.w), abs=1e-9)
    assert matched == len(boat)                               # every transform is an odometry pose
    first, last = boat[0].transform.translation, boat[-1].transform.translation
    assert abs(last.x - first.x) + abs(last.y - first.y) > 0.5     # the boat moved, and its frame with it
    for m in tf:
        for t in m.transforms:
            if t.child_frame_id == "odom":
                tr, q = t.transform.translation, t.transform.rotation
                assert (tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w) == (0, 0, 0, 0, 0, 0, 1)
