"""asv_bringup.bag: message definitions, QoS text, the bag writer and the tolerant reader.

Ground truth: the generated Python message classes (their field types give the dependency
closure), rclpy's own CDR serialization, and two independent readers of rosbag2/MCAP data
(`rosbags` and `mcap_ros2`).
"""
from __future__ import annotations

import array
import dataclasses
import importlib
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.rosbag2.metadata import parse_qos as rosbags_parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from asv_bringup import bag

# ---- helpers shared with test_recorder.py / test_replay.py --------------------------------------


def to_plain(obj):
    """rclpy, rosbags or mcap_ros2 message -> nested dicts/lists of Python scalars."""
    if hasattr(obj, "get_fields_and_field_types"):                       # rclpy message
        return {k: to_plain(getattr(obj, k)) for k in obj.get_fields_and_field_types()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):      # rosbags message
        # rosbags keeps __msgtype__ and the constants (upper case, ROS naming rule) as fields
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.name.startswith("__") and not f.name.isupper()}
    if hasattr(obj, "__slots__") and type(obj).__module__.startswith("mcap_ros2"):  # mcap_ros2
        return {k: to_plain(getattr(obj, k)) for k in obj.__slots__}
    if isinstance(obj, (list, tuple, np.ndarray, array.array)):
        return [to_plain(x) for x in obj]
    if isinstance(obj, (bytes, bytearray)):
        return list(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    return obj


def rosbags_decode_all(bag_dir: Path) -> tuple[dict, list[tuple[str, int, dict]]]:
    """Open a bag with rosbags, register every schema it carries, deserialize every message."""
    store = get_typestore(Stores.EMPTY)
    out = []
    with RosbagsReader(bag_dir) as reader:
        for conn in reader.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        conns = {c.topic: c for c in reader.connections}
        for conn, t_ns, raw in reader.messages():
            out.append((conn.topic, t_ns, to_plain(store.deserialize_cdr(raw, conn.msgtype))))
    return conns, out


def mcap_decode_all(mcap_path: Path, seeking: bool = True) -> list[tuple[str, int, dict]]:
    """Decode every message of an MCAP file with mcap_ros2's ros2msg decoder."""
    out = []
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()]) if seeking else None
        if reader is None:
            from mcap.reader import NonSeekingReader
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=seeking):
            out.append((channel.topic, message.log_time, to_plain(decoded)))
    return out


# ---- sample messages ----------------------------------------------------------------------------

def _stamp(t_s: float):
    from builtin_interfaces.msg import Time
    sec = int(t_s)
    return Time(sec=sec, nanosec=int(round((t_s - sec) * 1e9)))


def make_pose(i: int):
    from geometry_msgs.msg import PoseStamped
    m = PoseStamped()
    m.header.frame_id = "map"
    m.header.stamp = _stamp(100.0 + i)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = 1.5 * i, -2.25 * i, 0.125
    m.pose.orientation.z, m.pose.orientation.w = 0.6, 0.8
    return m


def make_plan(i: int):
    from asv_uav_msgs.msg import CleaningPlan, CleaningTarget
    from geometry_msgs.msg import PoseStamped
    plan = CleaningPlan()
    plan.header.frame_id = "map"
    plan.header.stamp = _stamp(50.5 + i)
    plan.plan_id = 7 + i
    plan.planner = "improved"
    plan.replan_reason = f"test plan {i} with ünïcode"
    for k in range(3):
        t = CleaningTarget(track_id=10 + k, status=CleaningTarget.STATUS_SKIPPED if k == 2 else 0,
                           intercept_std_m=0.5 * k, reason="unreachable" if k == 2 else "")
        t.intercept.x, t.intercept.y = 3.0 * k, 4.0 * k
        t.eta = _stamp(60.0 + k)
        plan.targets.append(t)
    plan.final_target.x, plan.final_target.y = 99.0, -1.0
    plan.path.header.frame_id = "map"
    for k in range(4):
        p = PoseStamped()
        p.header.frame_id = "map"
        p.pose.position.x = float(k)
        p.pose.orientation.w = 1.0
        plan.path.poses.append(p)
    plan.key_node_indices = [1, 3]
    plan.eta_final = _stamp(120.25)
    plan.planning_time_s = 0.0125
    plan.iterations = 4000 + i
    plan.node_count = 1234
    return plan


def make_water_map():
    from asv_uav_msgs.msg import WaterMap
    from geometry_msgs.msg import Point32, Polygon
    m = WaterMap()
    m.header.frame_id = "map"
    m.header.stamp = _stamp(1.0)
    m.boundary.points = [Point32(x=x, y=y) for x, y in [(0.0, 0.0), (100.0, 0.0), (100.0, 50.0), (0.0, 50.0)]]
    m.obstacles = [Polygon(points=[Point32(x=10.0, y=10.0), Point32(x=12.5, y=10.0), Point32(x=11.0, y=13.0)])]
    m.obstacle_names = ["reef"]
    m.origin_latitude_deg, m.origin_longitude_deg = 30.5, 114.25
    return m


def make_tracks():
    from asv_uav_msgs.msg import FloaterTrack, FloaterTrackArray
    m = FloaterTrackArray()
    m.header.frame_id = "map"
    tr = FloaterTrack(id=4, status=FloaterTrack.STATUS_CONFIRMED, hits=3)
    tr.covariance = [float(k) * 0.5 for k in range(16)]  # float64[16]
    m.tracks = [tr]
    return m


# ---- message definitions ------------------------------------------------------------------------

def _field_deps(cls) -> set[str]:
    out = set()
    for t in cls.get_fields_and_field_types().values():
        inner = re.sub(r"^sequence<([^,>]+).*>$", r"\1", t)
        inner = re.sub(r"\[\d+\]$", "", inner)
        if "/" in inner:
            out.add(inner)
    return out


def _closure(type_name: str) -> set[str]:
    """Dependency closure from the generated classes (independent of .msg parsing)."""
    pkg, _, name = type_name.split("/")
    todo = list(_field_deps(getattr(importlib.import_module(f"{pkg}.msg"), name)))
    seen: set[str] = set()
    while todo:
        dep = todo.pop()
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, dname = dep.split("/")
        todo.extend(_field_deps(getattr(importlib.import_module(f"{dpkg}.msg"), dname)))
    return seen


@pytest.mark.parametrize("type_name", [
    "std_msgs/msg/String", "geometry_msgs/msg/PoseStamped", "asv_uav_msgs/msg/CleaningPlan",
    "asv_uav_msgs/msg/WaterMap", "visualization_msgs/msg/MarkerArray", "rosgraph_msgs/msg/Clock",
])
def test_definition_has_every_dependency_once_in_rosbag2_form(type_name):
    enc, text = bag.message_definition(type_name)
    assert enc == "ros2msg"
    sections = bag.split_definition(text)
    pkg, _, name = type_name.split("/")
    root_file = bag.find_interface_file(pkg, "msg", name, "msg")
    assert root_file is not None and sections[0][1].rstrip("\n") == root_file.read_text().rstrip("\n")
    names = [n for n, _ in sections[1:]]
    assert len(names) == len(set(names))
    assert set(names) == _closure(type_name)
    assert text.count("=" * 80 + "\nMSG: ") == len(names)
    for dep, body in sections[1:]:
        dpkg, dname = dep.split("/")
        assert body.rstrip("\n") == bag.find_interface_file(dpkg, "msg", dname, "msg").read_text().rstrip("\n")
    if names:  # rosbag2 order: depth first, a type's dependencies sorted by name
        assert names[0] == min(_field_deps(getattr(importlib.import_module(f"{pkg}.msg"), name)))


@pytest.mark.parametrize("make", [make_pose, make_plan, make_water_map, make_tracks])
def test_definition_lets_independent_readers_decode_rclpy_cdr(make, tmp_path):
    msg = make(1) if make in (make_pose, make_plan) else make()
    type_name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
    _, text = bag.message_definition(type_name)
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, type_name))
    raw = serialize_message(msg)
    assert to_plain(store.deserialize_cdr(raw, type_name)) == to_plain(msg)
    for cls_name in store.fielddefs:  # constants parsed right (values from the generated classes)
        pkg, _, name = cls_name.split("/")
        ours = getattr(importlib.import_module(f"{pkg}.msg"), name)
        consts = {k: v for k, v in vars(store.types[cls_name]).items() if k.isupper()}
        assert consts == {k: getattr(ours, k) for k in dir(ours) if k.isupper() and not k.startswith("_")
                          and not k.endswith("__DEFAULT")
                          and isinstance(getattr(ours, k), (bool, int, float, str))}
    from mcap_ros2._dynamic import generate_dynamic
    decoder = generate_dynamic(type_name, text)[type_name]
    assert to_plain(decoder(raw)) == to_plain(msg)


EDGE_MSG = """# a comment naming geometry_msgs/Polygon must not become a dependency
int32 ANSWER=42            # constant with a trailing comment
string GREETING="hello # not a comment"
uint8[4] fixed
float64[<=3] bounded
string<=10 short_name
wstring wide
string named "default value"
int32[] listed [1, 2, 3]
bool flag true
Inner inner                # same package, no package prefix
Inner[2] inner_pair
geometry_msgs/Point[<=2] points
"""
INNER_MSG = "float32 v 1.5\nbuiltin_interfaces/Time t\n"


@pytest.fixture
def edge_prefix(tmp_path):
    d = tmp_path / "prefix" / "share" / "edge_msgs" / "msg"
    d.mkdir(parents=True)
    (d / "Edge.msg").write_text(EDGE_MSG)
    (d / "Inner.msg").write_text(INNER_MSG)
    return [tmp_path / "prefix", *bag.ament_prefixes()]


def test_edge_case_msg_syntax_parses(edge_prefix):
    assert bag.msg_dependencies("edge_msgs", "Edge", EDGE_MSG) == ["edge_msgs/Inner", "geometry_msgs/Point"]
    enc, text = bag.message_definition("edge_msgs/msg/Edge", edge_prefix)
    assert enc == "ros2msg"
    assert [n for n, _ in bag.split_definition(text)] == [
        "", "edge_msgs/Inner", "builtin_interfaces/Time", "geometry_msgs/Point"]
    types = get_types_from_msg(text, "edge_msgs/msg/Edge")
    assert {"edge_msgs/msg/Edge", "edge_msgs/msg/Inner", "builtin_interfaces/msg/Time",
            "geometry_msgs/msg/Point"} <= set(types)
    from mcap_ros2._dynamic import generate_dynamic
    assert "edge_msgs/msg/Edge" in generate_dynamic("edge_msgs/msg/Edge", text)


def test_missing_type_gives_empty_definition(edge_prefix):
    assert bag.message_definition("edge_msgs/msg/Nope", edge_prefix) == ("", "")


def test_idl_fallback_for_types_without_msg(tmp_path):
    d = tmp_path / "share" / "act_msgs" / "action"
    d.mkdir(parents=True)
    (d / "Go.idl").write_text('#include "builtin_interfaces/msg/Time.idl"\nmodule act_msgs {};\n')
    enc, text = bag.message_definition("act_msgs/action/Go", [tmp_path, *bag.ament_prefixes()])
    assert enc == "ros2idl"
    assert text.startswith("=" * 80 + "\nIDL: act_msgs/action/Go\n")
    assert "\n" + "=" * 80 + "\nIDL: builtin_interfaces/msg/Time\n" in text


@pytest.mark.parametrize("name,expected", [
    ("std_msgs/msg/String", ("std_msgs", "msg", "String")),
    ("std_msgs/String", ("std_msgs", "msg", "String")),
    ("act/action/Go_Feedback", ("act", "action", "Go_Feedback")),
])
def test_split_type_name(name, expected):
    assert bag.split_type_name(name) == expected


@pytest.mark.parametrize("name", ["String", "", "a//b", "a/b/c/d", "/std_msgs/String"])
def test_split_type_name_rejects(name):
    with pytest.raises(bag.BagError):
        bag.split_type_name(name)


# ---- QoS and metadata helpers ------------------------------------------------------------------

def test_qos_yaml_is_what_rosbags_parses():
    profiles = [bag.qos_dict(history="unknown", depth=0, reliability="best_effort", durability="volatile"),
                bag.qos_dict(reliability="reliable", durability="transient_local", lifespan_ns=10_500_000_000)]
    parsed = rosbags_parse_qos(bag.dump_qos_yaml(profiles))
    assert [p.reliability.name for p in parsed] == ["BEST_EFFORT", "RELIABLE"]
    assert [p.durability.name for p in parsed] == ["VOLATILE", "TRANSIENT_LOCAL"]
    assert parsed[0].history.name == "UNKNOWN" and parsed[1].depth == 10
    assert (parsed[1].lifespan.sec, parsed[1].lifespan.nsec) == (10, 500_000_000)
    assert (parsed[0].deadline.sec, parsed[0].deadline.nsec) == (9223372036, 854775807)
    assert bag.parse_qos(bag.dump_qos_yaml(profiles)) == profiles
    assert bag.dump_qos_yaml([]) == "" and bag.parse_qos("") == []


def test_parse_qos_maps_v8_integers_to_names():
    v8 = [{"history": 1, "depth": 5, "reliability": 2, "durability": 1, "liveliness": 1,
           "deadline": {"sec": 0, "nsec": 0}, "lifespan": {"sec": 0, "nsec": 0},
           "liveliness_lease_duration": {"sec": 0, "nsec": 0}, "avoid_ros_namespace_conventions": False}]
    (p,) = bag.parse_qos(yaml.safe_dump(v8))
    assert (p["history"], p["reliability"], p["durability"], p["liveliness"]) == (
        "keep_last", "best_effort", "transient_local", "automatic")


@pytest.mark.parametrize("text,expected", [
    ("", {}),
    ('{"seed": 3, "scenario": "uniform_0p10", "rtf": 2.5, "targets": [1, 2]}',
     {"seed": "3", "scenario": "uniform_0p10", "rtf": "2.5", "targets": "[1, 2]"}),
])
def test_run_parameters_map(text, expected):
    assert bag.run_parameters_map(text) == expected


@pytest.mark.parametrize("text", ["{seed: 3}", "[1, 2]", '"just a string"'])
def test_run_parameters_map_rejects(text):
    with pytest.raises(ValueError, match="metadata_json"):
        bag.run_parameters_map(text)


def test_bag_dir_must_be_new_or_empty(tmp_path):
    (tmp_path / "empty").mkdir()
    assert bag.prepare_bag_dir(tmp_path / "empty").is_dir()
    assert bag.prepare_bag_dir(tmp_path / "new" / "bag").is_dir()
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(bag.BagError, match="not empty"):
        bag.prepare_bag_dir(tmp_path / "full")
    (tmp_path / "file").write_text("x")
    with pytest.raises(bag.BagError, match="not a directory"):
        bag.prepare_bag_dir(tmp_path / "file")


# ---- writer and readers -------------------------------------------------------------------------

def write_sample_bag(bag_dir: Path, *, compression="zstd", chunk_size=1 << 20):
    """A bag written with BagWriter; returns (writer, sent) with sent = [(topic, t_ns, msg, raw)]."""
    from std_msgs.msg import String
    w = bag.BagWriter(bag_dir, compression=compression, chunk_size=chunk_size,
                      custom_data={"seed": "7", "scenario": "uniform_0p10"})
    latched = [bag.qos_dict(history="unknown", depth=0, durability="transient_local")]
    cids = {"/chatter": w.add_topic("/chatter", "std_msgs/msg/String", [bag.qos_dict(depth=0)], "RIHS01_x"),
            "/pose": w.add_topic("/pose", "geometry_msgs/msg/PoseStamped"),
            "/plan": w.add_topic("/plan", "asv_uav_msgs/msg/CleaningPlan", latched),
            "/tracks": w.add_topic("/tracks", "asv_uav_msgs/msg/FloaterTrackArray")}
    sent = []
    order = [5, 0, 3, 1, 4, 2, 7, 6, 9, 8]   # written out of log_time order on purpose (order_index_of)
    for i in order:
        t_ns = 1_000_000_000 + i * 100_000_000
        for topic, msg in (("/chatter", String(data=f"hello {i}")), ("/pose", make_pose(i))):
            raw = serialize_message(msg)
            w.write(cids[topic], t_ns, raw)
            sent.append((topic, t_ns, msg, raw))
    for topic, t_ns, msg in (("/plan", 1_250_000_000, make_plan(0)), ("/tracks", 1_950_000_000, make_tracks())):
        raw = serialize_message(msg)
        w.write(cids[topic], t_ns, raw, publish_time_ns=5 if topic == "/plan" else None)
        sent.append((topic, t_ns, msg, raw))
    return w, sent


def order_index_of(i: int) -> int:
    """1-based write position of message i in write_sample_bag."""
    return [5, 0, 3, 1, 4, 2, 7, 6, 9, 8].index(i) + 1


def _by_topic(items):
    out: dict[str, list] = {}
    for topic, t_ns, plain in items:
        out.setdefault(topic, []).append((t_ns, plain))
    return {k: sorted(v, key=lambda x: (x[0], repr(x[1]))) for k, v in out.items()}


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_written_bag_reads_back_with_rosbags_and_mcap(tmp_path, compression):
    w, sent = write_sample_bag(tmp_path / "bag", compression=compression, chunk_size=2048)
    w.close()
    expected = _by_topic([(t, ns, to_plain(m)) for t, ns, m, _ in sent])
    conns, got = rosbags_decode_all(tmp_path / "bag")
    assert _by_topic(got) == expected
    assert [ns for _, ns, _ in got] == sorted(ns for _, ns, _ in got)
    assert conns["/plan"].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    assert _by_topic(mcap_decode_all(w.mcap_path)) == expected
    # our reader: log_time order, raw bytes unchanged
    ours = list(bag.iter_messages(tmp_path / "bag"))
    assert [m.log_time_ns for m in ours] == sorted(ns for _, ns, _, _ in sent)
    assert sorted((m.topic, m.log_time_ns, m.data) for m in ours) == sorted((t, ns, raw) for t, ns, _, raw in sent)
    plan = next(m for m in ours if m.topic == "/plan")
    assert plan.publish_time_ns == 5 and plan.publish_time_ns != plan.log_time_ns
    chatter = [m for m in ours if m.topic == "/chatter"]  # sequence = per-topic write order
    assert [m.sequence for m in sorted(chatter, key=lambda m: m.sequence)] == list(range(1, 11))
    assert chatter[0].sequence == order_index_of(0)
    topics = bag.read_topics(tmp_path / "bag")
    assert {n: t.message_count for n, t in topics.items()} == {"/chatter": 10, "/pose": 10, "/plan": 1, "/tracks": 1}
    assert topics["/chatter"].type_description_hash == "RIHS01_x"
    assert bag.read_run_parameters(tmp_path / "bag") == {"seed": "7", "scenario": "uniform_0p10"}
    assert bag.time_range(tmp_path / "bag") == (1_000_000_000, 1_950_000_000)
    with open(w.mcap_path, "rb") as f:
        r = make_reader(f)
        assert r.get_header().profile == "ros2"
        summary = r.get_summary()
        assert summary.chunk_indexes and all(c.compression == ("" if compression == "none" else compression)
                                             for c in summary.chunk_indexes)
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        assert all(set(c.metadata) == {"offered_qos_profiles", "topic_type_hash"} for c in summary.channels.values())


def test_metadata_yaml_is_rosbag2_v9(tmp_path):
    w, sent = write_sample_bag(tmp_path / "bag")
    provisional = bag.read_metadata(tmp_path / "bag")
    assert provisional["message_count"] == 0 and provisional["relative_file_paths"] == ["bag_0.mcap"]
    w.close()
    info = bag.read_metadata(tmp_path / "bag")
    assert set(info) == {"version", "storage_identifier", "duration", "starting_time", "message_count",
                         "topics_with_message_count", "compression_format", "compression_mode",
                         "relative_file_paths", "files", "custom_data", "ros_distro"}
    assert (info["version"], info["storage_identifier"], info["ros_distro"]) == (9, "mcap", "jazzy")
    assert info["message_count"] == len(sent)
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    assert info["duration"]["nanoseconds"] == 950_000_000
    assert info["files"][0]["message_count"] == len(sent) and info["files"][0]["path"] == "bag_0.mcap"
    assert info["custom_data"] == {"seed": "7", "scenario": "uniform_0p10"}
    for t in info["topics_with_message_count"]:
        assert set(t["topic_metadata"]) == {"name", "type", "serialization_format", "offered_qos_profiles",
                                            "type_description_hash"}
        assert t["topic_metadata"]["serialization_format"] == "cdr"
    with RosbagsReader(tmp_path / "bag") as r:
        assert r.message_count == len(sent) and r.ros_distro == "jazzy"


def _write_with_sizes(bag_dir: Path, n: int, chunk_size: int):
    """Write n String messages; return (writer, file size after each write, header size)."""
    from std_msgs.msg import String
    w = bag.BagWriter(bag_dir, chunk_size=chunk_size, custom_data={"seed": "1"})
    header_size = w.mcap_path.stat().st_size
    cid = w.add_topic("/chatter", "std_msgs/msg/String")
    sizes = []
    for i in range(n):
        w.write(cid, i * 1000, serialize_message(String(data=f"message number {i:04d} " + "x" * 40)))
        sizes.append(w.mcap_path.stat().st_size)
    return w, sizes, header_size


@pytest.mark.parametrize("where", ["header_only", "at_chunk_end", "inside_next_chunk", "mid_next_chunk"])
def test_truncated_file_keeps_finished_chunks(tmp_path, where):
    w, sizes, header_size = _write_with_sizes(tmp_path / "bag", 60, chunk_size=600)
    flushes = [i for i in range(1, len(sizes)) if sizes[i] > sizes[i - 1]]
    assert len(flushes) >= 4, "the test needs several chunks on disk"
    k = flushes[1]                                   # messages 0..k are on disk after write k
    full = w.mcap_path.read_bytes()
    cut = {"header_only": header_size, "at_chunk_end": sizes[k], "inside_next_chunk": sizes[k] + 5,
           "mid_next_chunk": (sizes[k] + sizes[flushes[2]]) // 2}[where]
    expected = 0 if where == "header_only" else k + 1
    dst = tmp_path / "killed"
    dst.mkdir()
    shutil.copy(tmp_path / "bag" / "metadata.yaml", dst / "metadata.yaml")
    (dst / "bag_0.mcap").write_bytes(full[:cut])
    assert not bag.is_finished(dst / "bag_0.mcap")
    msgs = list(bag.iter_messages(dst))
    assert [m.log_time_ns for m in msgs] == [i * 1000 for i in range(expected)]
    assert bag.read_run_parameters(dst) == {"seed": "1"}
    if expected:
        assert bag.read_topics(dst)["/chatter"].message_count == expected
        fixed = bag.repair_bag(dst, tmp_path / "fixed")
        assert fixed["message_count"] == expected
        _, got = rosbags_decode_all(tmp_path / "fixed")
        assert [p["data"] for _, _, p in got] == [f"message number {i:04d} " + "x" * 40 for i in range(expected)]
    w.close()


def test_flush_writes_chunk_and_metadata(tmp_path):
    from std_msgs.msg import String
    w = bag.BagWriter(tmp_path / "bag")
    cid = w.add_topic("/a", "std_msgs/msg/String")
    w.write(cid, 5, serialize_message(String(data="a")))
    before = w.mcap_path.stat().st_size
    w.flush()
    assert w.mcap_path.stat().st_size > before
    assert bag.read_metadata(tmp_path / "bag")["message_count"] == 1
    assert [m.data for m in bag.iter_messages(w.mcap_path)] == [serialize_message(String(data="a"))]
    w.close()
    w.close()  # idempotent
    with pytest.raises(bag.BagError):
        w.write(cid, 6, b"\x00\x01\x00\x00")


def test_reader_rejects_non_bags(tmp_path):
    with pytest.raises(bag.BagError):
        list(bag.iter_messages(tmp_path / "missing"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(bag.BagError, match="no .mcap"):
        bag.read_topics(tmp_path / "empty")
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(bag.BagError, match="magic"):
        list(bag.iter_records(tmp_path / "x.mcap"))


def test_import_message_type():
    from asv_uav_msgs.msg import CleaningPlan
    assert bag.import_message_type("asv_uav_msgs/msg/CleaningPlan") is CleaningPlan
    with pytest.raises(bag.BagError):
        bag.import_message_type("no_such_pkg/msg/Thing")
    with pytest.raises(bag.BagError):
        bag.import_message_type("std_msgs/msg/NoSuchType")


def test_writer_rejects_bad_settings(tmp_path):
    with pytest.raises(bag.BagError, match="compression"):
        bag.BagWriter(tmp_path / "a", compression="gzip")
    with pytest.raises(bag.BagError, match="chunk_size"):
        bag.BagWriter(tmp_path / "b", chunk_size=0)


def test_iter_records_stream(tmp_path):
    """The record scan sees the same messages as mcap's own seeking reader on a finished file."""
    w, sent = write_sample_bag(tmp_path / "bag", chunk_size=1024)
    w.close()
    from mcap.records import Message
    ours = sorted((r.channel_id, r.log_time, r.data) for r in bag.iter_records(w.mcap_path)
                  if isinstance(r, Message))
    with open(w.mcap_path, "rb") as f:
        theirs = sorted((m.channel_id, m.log_time, m.data) for _, _, m in make_reader(f).iter_messages())
    assert ours == theirs and len(ours) == len(sent)


@pytest.mark.parametrize("where", ["header_only", "at_chunk_end", "mid_next_chunk", "finished"])
def test_a_resumed_bag_continues_in_a_new_file_every_file_readable(tmp_path, where):
    """A writer killed at `where` (its file cut there), then a writer resuming the bag: the killed
    file is re-indexed in place (rosbags and mcap_ros2 open it), the rest goes into bag_1.mcap,
    metadata.yaml lists both with the counts summed, and every message on disk reads back."""
    from std_msgs.msg import String
    w, sizes, header_size = _write_with_sizes(tmp_path / "run", 60, chunk_size=600)
    flushes = [i for i in range(1, len(sizes)) if sizes[i] > sizes[i - 1]]
    k = flushes[1]
    if where == "finished":
        w.close()
        kept = 60
    else:
        full = w.mcap_path.read_bytes()
        cut = {"header_only": header_size, "at_chunk_end": sizes[k],
               "mid_next_chunk": (sizes[k] + sizes[flushes[2]]) // 2}[where]
        kept = 0 if where == "header_only" else k + 1
        w.close()
        (tmp_path / "run" / "bag_0.mcap").write_bytes(full[:cut])     # as a SIGKILL leaves it
    r = bag.BagWriter(tmp_path / "run", chunk_size=600, custom_data={"seed": "1"}, resume=True)
    assert r.file_name == "bag_1.mcap" and bag.is_finished(tmp_path / "run" / "bag_0.mcap")
    cid = r.add_topic("/chatter", "std_msgs/msg/String")
    later = [f"after the restart {i}" for i in range(25)]
    for i, text in enumerate(later):
        r.write(cid, 10_000_000 + i * 1000, serialize_message(String(data=text)))
    r.close()
    before = [f"message number {i:04d} " + "x" * 40 for i in range(kept)]
    info = bag.read_metadata(tmp_path / "run")
    assert info["relative_file_paths"] == ["bag_0.mcap", "bag_1.mcap"]
    assert [f["message_count"] for f in info["files"]] == [kept, 25] and info["message_count"] == kept + 25
    assert [t["message_count"] for t in info["topics_with_message_count"]] == [kept + 25]
    _, got = rosbags_decode_all(tmp_path / "run")
    assert [p["data"] for _, _, p in got] == before + later
    for name, texts in (("bag_0.mcap", before), ("bag_1.mcap", later)):
        assert [p["data"] for _, _, p in mcap_decode_all(tmp_path / "run" / name)] == texts
    assert [m.log_time_ns for m in bag.iter_messages(tmp_path / "run")][:kept] == [i * 1000 for i in range(kept)]
    assert not list((tmp_path / "run").glob("*.reindex"))


def test_reindex_leaves_a_finished_file_alone(tmp_path):
    w, _, _ = _write_with_sizes(tmp_path / "bag", 10, chunk_size=600)
    w.close()
    before = w.mcap_path.read_bytes()
    assert bag.reindex_file(w.mcap_path) is False and w.mcap_path.read_bytes() == before


def test_a_resumed_bag_whose_topic_qos_changed_reads_whole_with_rosbags(tmp_path):
    """The restarted recorder sees other publishers (other offered QoS) for a topic: metadata.yaml
    lists the topic once per description, so rosbags, which matches each file's channels to those
    entries by QoS, still yields every message of both files."""
    from std_msgs.msg import String
    first = bag.BagWriter(tmp_path / "b", custom_data={"seed": "1"})
    cid = first.add_topic("/rosout", "std_msgs/msg/String", [bag.qos_dict(depth=0, durability="transient_local")])
    for i in range(7):
        first.write(cid, i, serialize_message(String(data=f"a{i}")))
    first.flush()                                   # then killed: no close
    second = bag.BagWriter(tmp_path / "b", custom_data={"seed": "1"}, resume=True)
    cid = second.add_topic("/rosout", "std_msgs/msg/String", [bag.qos_dict(depth=0, durability="transient_local"),
                                                             bag.qos_dict(depth=0)])
    for i in range(5):
        second.write(cid, 100 + i, serialize_message(String(data=f"b{i}")))
    second.close()
    info = bag.read_metadata(tmp_path / "b")
    assert [(t["topic_metadata"]["name"], t["message_count"]) for t in info["topics_with_message_count"]] == \
        [("/rosout", 7), ("/rosout", 5)]
    _, got = rosbags_decode_all(tmp_path / "b")
    assert [p["data"] for _, _, p in got] == [f"a{i}" for i in range(7)] + [f"b{i}" for i in range(5)]
    assert bag.read_topics(tmp_path / "b")["/rosout"].message_count == 12
