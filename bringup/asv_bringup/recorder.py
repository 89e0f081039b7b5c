"""Recorder node: every topic of its stack into a rosbag2-compatible MCAP bag (no rosbag2 needed).

    python -m asv_bringup.recorder --ros-args -p output_dir:=OUT/bag -p use_sim_time:=true \
        -p metadata_json:='{"seed": 3}' [-p exclude_topics:="['/rosout']"] [-p compression:=lz4]

- Discovers topics on a steady timer (a sim-time timer would never fire before /clock exists)
  and subscribes to each with raw=True (CDR bytes), the message class imported by name.
- Records its own stack only (``run_all.py --namespace``: the recorder runs in the stack's
  namespace): a topic with a publisher in that namespace, under its name on the wire
  (``/asv2/asv/odom``, ``/asv2/clock``); of the global topics every node writes to (``/rosout``,
  ``/parameter_events``) only the records of the stack's own nodes. The root stack's recorder
  leaves out what nodes in other namespaces publish.
- Subscription QoS from the publishers' offered QoS: reliable only if every publisher is
  reliable, transient local only if every publisher is (a transient-local or reliable reader does
  not match a volatile or best-effort writer in DDS); re-subscribes when a later publisher needs a
  weaker QoS. Depth ``queue_depth``.
- Callbacks stamp the message with the node's clock (sim time) and queue it; a steady timer
  writes the queue into the bag (bag.BagWriter: chunks go to disk as they fill, and at least every
  ``flush_period_s``), so a SIGKILL loses at most the unfinished chunk.
- On SIGINT/SIGTERM/shutdown the MCAP is finished (summary, footer) and metadata.yaml written.
- ``resume:=true`` (the orchestrator's restart after a crash or a SIGKILL): a bag already in
  output_dir is continued -- its unfinished file re-indexed in place, the recording going on in
  a new file of the same bag, listed in metadata.yaml (bag.BagWriter resume).
"""
from __future__ import annotations

import collections
import sys
from dataclasses import dataclass, field
from typing import Iterable

import rclpy.logging
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from asv_bringup import bag
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding, require, spec
from asv_common.validate import RejectCounter


@dataclass(frozen=True)
class RecorderSettings:
    output_dir: str = field(default="", metadata=spec(
        "bag directory to create (must not exist or be empty, unless resume)", read_only=True))
    resume: bool = field(default=False, metadata=spec(
        "continue a bag already in output_dir (a restart): re-index its unfinished file, record into "
        "the next file of the same bag", read_only=True))
    metadata_json: str = field(default="", metadata=spec(
        "run parameters and seed as a JSON object; stored as MCAP metadata 'run_parameters' and "
        "metadata.yaml custom_data", read_only=True))
    exclude_topics: tuple[str, ...] = field(default=(), metadata=spec(
        "topics not to record (exact names)"))
    compression: str = field(default="zstd", metadata=spec(
        "MCAP chunk compression: zstd, lz4 or none", read_only=True))
    chunk_size: int = field(default=1 << 20, metadata=spec(
        "MCAP chunk size [bytes]; a chunk is written to disk when it is this full", 256, 1 << 28,
        read_only=True))
    flush_period_s: float = field(default=5.0, metadata=spec(
        "write the current chunk at least this often [wall s] (bounds the loss on a hard kill)",
        0.1, 3600.0))
    discovery_period_s: float = field(default=0.5, metadata=spec(
        "period of the topic discovery [wall s]", 0.05, 60.0))
    write_period_s: float = field(default=0.05, metadata=spec(
        "period at which queued messages are written into the bag [wall s]", 0.005, 5.0))
    queue_depth: int = field(default=100, metadata=spec(
        "subscription history depth per topic (topics subscribed later use a new value)", 1, 100000))

    def __post_init__(self) -> None:
        require(bool(self.output_dir.strip()), "output_dir", "must be set (the bag directory to create)")
        require(self.compression in bag.COMPRESSIONS, "compression",
                f"'{self.compression}' is not one of {sorted(bag.COMPRESSIONS)}")
        require(self.chunk_size >= 256, "chunk_size", f"must be >= 256 bytes, got {self.chunk_size}")
        require(self.flush_period_s > 0.0, "flush_period_s", "must be > 0")
        require(self.discovery_period_s > 0.0, "discovery_period_s", "must be > 0")
        require(self.write_period_s > 0.0, "write_period_s", "must be > 0")
        require(self.queue_depth >= 1, "queue_depth", "must be >= 1")
        require(all(t.startswith("/") for t in self.exclude_topics), "exclude_topics",
                "topic names must be absolute (start with '/')")
        bag.run_parameters_map(self.metadata_json)  # raises ValueError naming metadata_json


# ---- QoS conversion (rclpy <-> rosbag2 dicts) --------------------------------------------------

def qos_to_dict(q: QoSProfile) -> dict:
    return bag.qos_dict(
        history=q.history.name, depth=q.depth, reliability=q.reliability.name,
        durability=q.durability.name, deadline_ns=q.deadline.nanoseconds,
        lifespan_ns=q.lifespan.nanoseconds, liveliness=q.liveliness.name,
        liveliness_lease_duration_ns=q.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions)


def subscription_qos(offered: list[dict], depth: int) -> QoSProfile:
    """The QoS that matches every offered profile with the strongest guarantees possible."""
    reliable = bool(offered) and all(p["reliability"] == "reliable" for p in offered)
    latched = bool(offered) and all(p["durability"] == "transient_local" for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _qos_key(q: QoSProfile) -> tuple:
    return (q.reliability, q.durability, q.depth)


GLOBAL_TOPICS = ("/rosout", "/parameter_events")    # every node of every stack writes here


def in_namespace(node_ns: str, ns: str) -> bool:
    """Does a node in ``node_ns`` belong to the stack in ``ns`` (the same namespace or below it;
    the root stack: only the root namespace)?"""
    return node_ns == ns or (ns != "/" and node_ns.startswith(ns + "/"))


def _logger_prefix(ns: str) -> str:
    """The logger-name prefix of the nodes in a namespace: /asv2 -> 'asv2.' (rcl's rule)."""
    return ns.strip("/").replace("/", ".") + "."


def own_record(topic: str, msg, ns: str, other_namespaces: Iterable[str] = ()) -> bool:
    """Does a /rosout or /parameter_events record come from a node of the stack in ``ns``?
    ``other_namespaces``: the other stacks' namespaces seen in the graph (the root stack's loggers
    have no namespace prefix, so it tells them apart by the others')."""
    if topic == "/parameter_events":
        node_ns = msg.node.rpartition("/")[0] or "/"
        return in_namespace(node_ns, ns)
    name = str(msg.name)
    if ns != "/":
        return name.startswith(_logger_prefix(ns))
    return not any(name.startswith(_logger_prefix(o)) for o in other_namespaces if o != "/")


@dataclass
class _Topic:
    name: str
    type_name: str
    channel_id: int
    qos: QoSProfile
    subscription: object = None
    received: int = 0
    msg_class: object = None       # global topics: decoded to keep only the stack's own records


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        self._binding = SettingsBinding(self, RecorderSettings, on_change=self._settings_changed)
        s = self._binding.settings
        self._rejects = RejectCounter(self.get_logger(), "recorder")
        custom = bag.run_parameters_map(s.metadata_json)
        try:
            self._bag = bag.BagWriter(s.output_dir, compression=s.compression, chunk_size=s.chunk_size,
                                      custom_data=custom, resume=s.resume)
        except bag.BagError as exc:
            raise RuntimeError(f"recorder: {exc}") from exc
        self._topics: dict[str, _Topic] = {}
        self._failed: dict[str, str] = {}          # topic -> why it is not recorded (logged once)
        self._queue: collections.deque = collections.deque()
        self._last_flush_count = 0
        self._namespace = self.get_namespace()
        self._other_namespaces: set[str] = set()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discover_timer = self.create_timer(s.discovery_period_s, self._discover, clock=steady)
        self._write_timer = self.create_timer(s.write_period_s, self._write_queue, clock=steady)
        self._flush_timer = self.create_timer(s.flush_period_s, self._flush, clock=steady)
        self._report_timer = self.create_timer(10.0, self._report, clock=steady)
        self._closed = False
        self.get_logger().info(f"recording the stack in {self._namespace} into {self._bag.bag_dir} ({s.compression}, chunks of "
                               f"{s.chunk_size} B, run parameters: {sorted(custom)})")
        self._discover()

    def _settings_changed(self, s: RecorderSettings) -> None:
        self._discover_timer.timer_period_ns = int(s.discovery_period_s * 1e9)
        self._write_timer.timer_period_ns = int(s.write_period_s * 1e9)
        self._flush_timer.timer_period_ns = int(s.flush_period_s * 1e9)

    # -- discovery ----------------------------------------------------------------------------
    def _discover(self) -> None:
        s = self._binding.settings
        for name in [n for n, t in self._topics.items() if n in s.exclude_topics and t.subscription]:
            self.destroy_subscription(self._topics[name].subscription)   # excluded at run time
            self._topics[name].subscription = None
            self.get_logger().info(f"stopped recording {name} (now in exclude_topics)")
        self._other_namespaces = {ns for _n, ns in self.get_node_names_and_namespaces()
                                  if not in_namespace(ns, self._namespace)}
        for name, types in self.get_topic_names_and_types():
            if name in s.exclude_topics or name in self._failed:
                continue
            if self.resolve_topic_name(name) != name:
                # one of our remappings (/clock -> /asv2/clock): the graph query and the subscription
                # would follow it to the wire name, which is recorded under its own name
                continue
            infos = self.get_publishers_info_by_topic(name)
            if name not in GLOBAL_TOPICS:
                infos = [i for i in infos if in_namespace(i.node_namespace, self._namespace)]
            if not infos:
                continue  # subscribers only, or another stack's topic: nothing to record
            offered = [qos_to_dict(i.qos_profile) for i in infos]
            qos = subscription_qos(offered, s.queue_depth)
            topic = self._topics.get(name)
            if topic is None:
                type_name = types[0]
                if len(types) > 1:
                    self.get_logger().warning(f"{name} has several types {types}; recording {type_name}")
                type_hash = next((str(i.topic_type_hash) for i in infos
                                  if i.topic_type == type_name and i.topic_type_hash.version > 0), "")
                try:
                    msg_class = bag.import_message_type(type_name)
                    cid = self._bag.add_topic(name, type_name, offered, type_hash)
                except bag.BagError as exc:
                    self._failed[name] = str(exc)
                    self.get_logger().error(f"not recording {name}: {exc}")
                    continue
                topic = _Topic(name, type_name, cid, qos, msg_class=msg_class if name in GLOBAL_TOPICS else None)
                topic.subscription = self._subscribe(topic, msg_class)
                self._topics[name] = topic
                self.get_logger().info(
                    f"recording {name} [{type_name}] ({qos.reliability.name.lower()}, "
                    f"{qos.durability.name.lower()})")
            elif topic.subscription is None:
                topic.qos = qos   # excluded earlier, no longer: record again
                topic.subscription = self._subscribe(topic, bag.import_message_type(topic.type_name))
                self.get_logger().info(f"recording {name} again")
            elif _qos_key(qos) != _qos_key(topic.qos) and _weaker(qos, topic.qos):
                # a new publisher offers less: the old subscription would not match it
                self.get_logger().warning(
                    f"{name}: a publisher offers {qos.reliability.name.lower()}/"
                    f"{qos.durability.name.lower()}; re-subscribing with it")
                self.destroy_subscription(topic.subscription)
                topic.qos = qos
                topic.subscription = self._subscribe(topic, bag.import_message_type(topic.type_name))

    def _subscribe(self, topic: _Topic, msg_class):
        return self.create_subscription(msg_class, topic.name,
                                        lambda data, t=topic: self._on_message(t, data),
                                        topic.qos, raw=True)

    # -- data path ----------------------------------------------------------------------------
    def _on_message(self, topic: _Topic, data: bytes) -> None:
        """Stamp with the node's clock (sim time) and queue; the write timer does the writing."""
        if not isinstance(data, (bytes, bytearray)) or len(data) < 4:  # CDR has a 4-byte header
            self._rejects.reject(topic.name, "empty or truncated serialized message")
            return
        if topic.msg_class is not None and not self._own(topic, data):
            return
        topic.received += 1
        self._queue.append((topic.channel_id, self.get_clock().now().nanoseconds, data))

    def _own(self, topic: _Topic, data: bytes) -> bool:
        from rclpy.serialization import deserialize_message
        try:
            msg = deserialize_message(data, topic.msg_class)
        except Exception:  # noqa: BLE001 - undecodable: recorded as it is
            return True
        return own_record(topic.name, msg, self._namespace, self._other_namespaces)

    def _write_queue(self) -> None:
        if self._closed:
            return
        q = self._queue
        while q:
            cid, t_ns, data = q.popleft()
            self._bag.write(cid, t_ns, data)

    def _flush(self) -> None:
        if self._closed:
            return
        self._write_queue()
        if self._bag.message_count != self._last_flush_count:
            self._bag.flush()
            self._last_flush_count = self._bag.message_count

    def _report(self) -> None:
        self.get_logger().info(f"recorded {self._bag.message_count} messages on {len(self._topics)} topics")

    # -- shutdown -----------------------------------------------------------------------------
    def close_bag(self) -> None:
        if self._closed:
            return
        self._write_queue()
        self._closed = True
        self._bag.close()
        counts = ", ".join(f"{t.name}: {self._bag.topics[t.channel_id].message_count}"
                           for t in sorted(self._topics.values(), key=lambda t: t.name))
        # after SIGINT the context is gone: a logger without a /rosout publisher avoids rcl's
        # "publisher's context is invalid" complaint
        logger = self.get_logger() if self.context.ok() else rclpy.logging.get_logger("recorder_shutdown")
        logger.info(f"bag closed: {self._bag.message_count} messages in {self._bag.mcap_path} ({counts})")

    def destroy_node(self):
        try:
            self.close_bag()
        finally:
            super().destroy_node()


def _weaker(new: QoSProfile, old: QoSProfile) -> bool:
    """True when new asks less than old in reliability or durability (old would not match)."""
    return ((old.reliability == ReliabilityPolicy.RELIABLE and new.reliability != ReliabilityPolicy.RELIABLE)
            or (old.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and new.durability != DurabilityPolicy.TRANSIENT_LOCAL))


def main(args=None) -> None:
    try:
        run_node(lambda: RecorderNode(), args)
    except (RuntimeError, ValueError) as exc:  # bad parameters or output_dir: say so, exit 2
        import rclpy.logging
        rclpy.logging.get_logger("recorder").fatal(str(exc))
        sys.exit(2)


if __name__ == "__main__":
    main()
