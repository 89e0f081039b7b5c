"""The recorder node as a real process: what it writes is read back with rosbags and mcap_ros2."""
from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from std_msgs.msg import String
from test_bag import (_closure, make_plan, make_pose, make_water_map, mcap_decode_all,  # noqa: F401
                      rosbags_decode_all, to_plain)

from asv_bringup import bag
from asv_common import qos

RUN = {"seed": 42, "scenario": "uniform_0p10", "rtf": 4.0, "variant": "improved"}


def yaml_str(s: str) -> str:
    """A -p value that the ROS argument parser (YAML) keeps as this exact string."""
    return "'" + s.replace("'", "''") + "'"


def start_recorder(ros, bag_dir: Path, **params):
    p = {"output_dir": str(bag_dir), "use_sim_time": True, "metadata_json": yaml_str(json.dumps(RUN)), **params}
    return ros.start("asv_bringup.recorder", params=p, name="recorder")


class Clock:
    """Publishes /clock from the test node like the simulator does."""

    def __init__(self, node, t0_s: float) -> None:
        from rosgraph_msgs.msg import Clock as ClockMsg
        self._msg = ClockMsg()
        self._pub = node.create_publisher(ClockMsg, "/clock", qos.CLOCK)
        self.t_ns = int(t0_s * 1e9)
        self.first_ns = self.t_ns

    def tick(self, dt_s: float = 0.0) -> bool:
        self.t_ns += int(dt_s * 1e9)
        self._msg.clock.sec, self._msg.clock.nanosec = divmod(self.t_ns, 1_000_000_000)
        self._pub.publish(self._msg)
        return True


def _subscribed(ros, topics: dict[str, int]) -> bool:
    return all(ros.node.count_subscribers(t) >= n for t, n in topics.items())


def _recorded_counts(bag_dir: Path) -> dict[str, int]:
    """Per-topic counts from the metadata.yaml the recorder refreshes at every flush."""
    try:
        info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return {}
    return {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}


@pytest.mark.integration
def test_record_round_trip(ros, tmp_path):
    from asv_uav_msgs.msg import CleaningPlan, WaterMap
    from geometry_msgs.msg import PoseStamped
    node = ros.node
    bag_dir = tmp_path / "run" / "bag"
    clock = Clock(node, 100.0)
    pubs = {"/chatter": node.create_publisher(String, "/chatter", qos.STATE),
            "/uav/pose": node.create_publisher(PoseStamped, "/uav/pose", qos.SENSOR),
            "/planner/plan": node.create_publisher(CleaningPlan, "/planner/plan", qos.LATCHED),
            "/uav/water_map": node.create_publisher(WaterMap, "/uav/water_map", qos.LATCHED)}
    water = make_water_map()
    pubs["/uav/water_map"].publish(water)   # before the recorder exists: latched pick-up
    rec = start_recorder(ros, bag_dir, flush_period_s=0.3)
    ros.wait_for(lambda: clock.tick() and _subscribed(ros, {"/clock": 2, **{t: 1 for t in pubs}}),
                 30.0, "recorder subscriptions")
    for _ in range(10):  # let the recorder's time source take the clock before data flows
        ros.wait_for(lambda: clock.tick(0.01), 1.0)
    t_data_ns = clock.t_ns
    sent: dict[str, list] = {t: [] for t in pubs}
    sent["/uav/water_map"].append(water)
    for i in range(12):
        clock.tick(0.1)
        msgs = {"/chatter": String(data=f"msg {i} ✓"), "/uav/pose": make_pose(i)}
        if i in (3, 8):
            msgs["/planner/plan"] = make_plan(i)
        for topic, m in msgs.items():
            pubs[topic].publish(m)
            sent[topic].append(m)
        ros.spin_once(0.02)
    ros.wait_for(lambda: clock.tick() and _recorded_counts(bag_dir).get("/chatter", 0) == 12
                 and _recorded_counts(bag_dir).get("/planner/plan", 0) == 2, 20.0, "messages in the bag")
    last_clock_ns = clock.t_ns
    assert rec.stop(timeout=20.0) == 0, rec.log_path.read_text()
    assert "bag closed" in rec.log_path.read_text()

    # rosbags: every message of every topic (incl. /rosout, /parameter_events) deserializes
    conns, got = rosbags_decode_all(bag_dir)
    by_topic: dict[str, list] = {}
    for topic, t_ns, plain in got:
        by_topic.setdefault(topic, []).append((t_ns, plain))
    assert [p for _, p in by_topic["/chatter"]] == [to_plain(m) for m in sent["/chatter"]]
    assert [p for _, p in by_topic["/planner/plan"]] == [to_plain(m) for m in sent["/planner/plan"]]
    assert [p for _, p in by_topic["/uav/water_map"]] == [to_plain(water)]
    poses = [p for _, p in by_topic["/uav/pose"]]  # best effort: nothing invented, little lost
    assert len(poses) >= 10 and all(p in [to_plain(m) for m in sent["/uav/pose"]] for p in poses)
    assert len(by_topic["/clock"]) >= 10 and "/rosout" in by_topic
    for topic in ("/chatter", "/uav/pose", "/planner/plan"):
        times = [t for t, _ in by_topic[topic]]
        assert times == sorted(times) and t_data_ns <= times[0] and times[-1] <= last_clock_ns, topic
    clock_values = [p["clock"]["sec"] * 10**9 + p["clock"]["nanosec"] for _, p in by_topic["/clock"]]
    assert clock_values == sorted(clock_values) and clock_values[0] >= clock.first_ns

    # mcap_ros2 decodes the same messages
    decoded = mcap_decode_all(bag_dir / "bag_0.mcap")
    assert len(decoded) == len(got)
    assert [p for t, _, p in decoded if t == "/planner/plan"] == [to_plain(m) for m in sent["/planner/plan"]]

    # channels, schemas, metadata record
    with open(bag_dir / "bag_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2" and "asv_uav" in header.library
    assert meta["run_parameters"] == bag.run_parameters_map(json.dumps(RUN))
    channels = {c.topic: c for c in summary.channels.values()}
    schemas = {s.id: s for s in summary.schemas.values()}
    for topic, type_name in (("/planner/plan", "asv_uav_msgs/msg/CleaningPlan"), ("/chatter", "std_msgs/msg/String"),
                             ("/uav/water_map", "asv_uav_msgs/msg/WaterMap")):
        ch = channels[topic]
        schema = schemas[ch.schema_id]
        assert (schema.name, schema.encoding, ch.message_encoding) == (type_name, "ros2msg", "cdr")
        text = schema.data.decode()
        assert text.count("=" * 80 + "\nMSG: ") == len(_closure(type_name))
        for dep in _closure(type_name):
            assert f"\n{'=' * 80}\nMSG: {dep}\n" in text
        assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
    assert "MSG: nav_msgs/Path" in schemas[channels["/planner/plan"].schema_id].data.decode()
    offered = {t: bag.parse_qos(c.metadata["offered_qos_profiles"])[0] for t, c in channels.items()}
    assert offered["/uav/water_map"]["durability"] == "transient_local"
    assert offered["/uav/pose"]["reliability"] == "best_effort" and offered["/chatter"]["reliability"] == "reliable"
    assert all(c.compression == "zstd" for c in summary.chunk_indexes)
    with open(bag_dir / "bag_0.mcap", "rb") as f:
        seqs = [m.sequence for _, _, m in make_reader(f).iter_messages(topics=["/chatter"])]
    assert seqs == list(range(1, 13))

    # metadata.yaml as Jazzy writes it
    info = bag.read_metadata(bag_dir)
    assert (info["version"], info["storage_identifier"], info["ros_distro"]) == (9, "mcap", "jazzy")
    assert info["relative_file_paths"] == ["bag_0.mcap"] and info["message_count"] == len(got)
    assert info["custom_data"] == meta["run_parameters"]
    assert (info["compression_format"], info["compression_mode"]) == ("", "")
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert {k: counts[k] for k in pubs} == {k: len(by_topic[k]) for k in pubs}
    plan_meta = next(t["topic_metadata"] for t in info["topics_with_message_count"]
                     if t["topic_metadata"]["name"] == "/planner/plan")
    assert plan_meta["type"] == "asv_uav_msgs/msg/CleaningPlan" and plan_meta["serialization_format"] == "cdr"
    assert plan_meta["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert plan_meta["type_description_hash"] == channels["/planner/plan"].metadata["topic_type_hash"]
    assert conns["/planner/plan"].msgcount == 2


@pytest.mark.integration
def test_hard_kill_keeps_written_chunks(ros, tmp_path):
    node = ros.node
    bag_dir = tmp_path / "bag"
    clock = Clock(node, 10.0)
    pub = node.create_publisher(String, "/chatter", qos.STATE)
    rec = start_recorder(ros, bag_dir, chunk_size=4096, flush_period_s=3600.0, compression="lz4")
    ros.wait_for(lambda: clock.tick() and _subscribed(ros, {"/chatter": 1}), 30.0, "recorder subscription")
    mcap_path = bag_dir / "bag_0.mcap"
    start_size = mcap_path.stat().st_size
    sent = []
    rng = np.random.default_rng(7)

    def publish_some() -> bool:
        clock.tick(0.05)
        m = String(data=f"{len(sent):05d} " + rng.bytes(200).hex())  # ~400 B, lz4 cannot shrink it much
        pub.publish(m)
        sent.append(m.data)
        return mcap_path.stat().st_size > start_size + 3 * 4096   # at least 3 chunks on disk

    ros.wait_for(publish_some, 30.0, "chunks written to disk")
    os.killpg(rec.proc.pid, signal.SIGKILL)
    rec.proc.wait(timeout=10)
    assert not bag.is_finished(mcap_path)

    # mcap's own streaming reader decodes every message up to the unfinished end
    decoded = []
    with open(mcap_path, "rb") as f:
        with pytest.raises(McapError):  # the file has no footer: the stream ends mid-way
            for _, ch, msg, dec in NonSeekingReader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                    log_time_order=False):
                if ch.topic == "/chatter":
                    decoded.append(dec.data)
    # three chunks hold at least a few /chatter messages (other topics share them: /clock, /rosout)
    assert len(decoded) >= 8
    assert decoded == sent[:len(decoded)]
    # our reader (also used by replay) sees the same, and the repaired bag opens in rosbags
    ours = [m for m in bag.iter_messages(bag_dir) if m.topic == "/chatter"]
    assert len(ours) == len(decoded)
    assert bag.read_run_parameters(bag_dir) == bag.run_parameters_map(json.dumps(RUN))
    bag.repair_bag(bag_dir, tmp_path / "repaired")
    _, got = rosbags_decode_all(tmp_path / "repaired")
    assert [p["data"] for t, _, p in got if t == "/chatter"] == decoded


@pytest.mark.integration
@pytest.mark.parametrize("case,needle", [("non_empty_dir", "not empty"), ("bad_json", "metadata_json")])
def test_bad_parameters_fail_clearly(ros, tmp_path, case, needle):
    bag_dir = tmp_path / "bag"
    params = {}
    if case == "non_empty_dir":
        bag_dir.mkdir()
        (bag_dir / "old.mcap").write_bytes(b"keep me")
    else:
        params["metadata_json"] = yaml_str("{seed: 3")
    rec = start_recorder(ros, bag_dir, **params)
    rc = rec.proc.wait(timeout=30)
    assert rc == 2 and needle in rec.log()
    if case == "non_empty_dir":
        assert sorted(p.name for p in bag_dir.iterdir()) == ["old.mcap"]


# ---- pure parts of the node module --------------------------------------------------------------

@pytest.mark.parametrize("kw,field", [({"output_dir": ""}, "output_dir"), ({"compression": "gzip"}, "compression"),
                                      ({"chunk_size": 10}, "chunk_size"), ({"metadata_json": "[1]"}, "metadata_json"),
                                      ({"exclude_topics": ("rosout",)}, "exclude_topics"),
                                      ({"flush_period_s": 0.0}, "flush_period_s")])
def test_settings_reject_bad_values(kw, field):
    from asv_bringup.recorder import RecorderSettings
    with pytest.raises(ValueError, match=field):
        RecorderSettings(**{"output_dir": "/tmp/x", **kw})


@pytest.mark.parametrize("offered,reliable,latched", [
    ([("reliable", "transient_local")], True, True),
    ([("reliable", "transient_local"), ("reliable", "volatile")], True, False),
    ([("best_effort", "volatile"), ("reliable", "volatile")], False, False),
    ([("reliable", "volatile")], True, False),
])
def test_subscription_qos_matches_every_publisher(offered, reliable, latched):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from asv_bringup.recorder import subscription_qos
    q = subscription_qos([bag.qos_dict(reliability=r, durability=d) for r, d in offered], depth=100)
    assert (q.reliability == ReliabilityPolicy.RELIABLE) == reliable
    assert (q.durability == DurabilityPolicy.TRANSIENT_LOCAL) == latched
    assert q.depth == 100


def test_qos_to_dict_uses_rosbag2_names():
    from rclpy.duration import Duration

    from asv_bringup.recorder import qos_to_dict
    d = qos_to_dict(qos.LATCHED)
    assert (d["history"], d["depth"], d["reliability"], d["durability"]) == ("keep_last", 1, "reliable", "transient_local")
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    d = qos_to_dict(QoSProfile(depth=3, reliability=ReliabilityPolicy.BEST_EFFORT, lifespan=Duration(seconds=2.5)))
    assert (d["depth"], d["reliability"], d["lifespan"]) == (3, "best_effort", {"sec": 2, "nsec": 500_000_000})
