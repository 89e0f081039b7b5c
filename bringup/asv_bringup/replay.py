"""Replay of a recorded bag onto live topics (what ``ros2 bag play --clock`` does), for bringup/replay.py.

- Messages are republished as the recorded CDR bytes (``publisher.publish(bytes)``), in log_time
  order, paced by the wall clock scaled by ``rate``.
- Each topic's QoS comes from its recorded offered_qos_profiles: reliable if every recorded
  publisher was, transient local ("latched", depth 1) if every one was, else volatile (depth 10).
- ``/clock`` (rosgraph_msgs/Clock) is published from the bag's time at ``clock_rate_hz`` and before
  messages when due, unless ``clock`` is off; the recorded /clock topic itself is then skipped.
  With the clock off, a recorded /clock is replayed like any other topic. Topics keep their
  recorded names; a bag of a namespaced stack (``run_all.py --namespace /asv2``) replays onto
  ``/asv2/...`` with its clock on ``/asv2/clock``, as the live stack had it.
- ``start_offset_s`` skips the first seconds of the bag; the last message before the offset of
  each latched topic is still published at the start, so late maps/plans are not lost.

The pure part (settings, topic selection, QoS choice, pacing) has no rclpy; :class:`ReplayNode`
owns the publishers and :func:`play` runs the loop (a CLI loop, not a node callback).
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

from asv_bringup import bag
from asv_common.params import require, spec

CLOCK_TOPIC = "/clock"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"


@dataclass(frozen=True)
class ReplaySettings:
    rate: float = field(default=1.0, metadata=spec("playback speed factor (2 = twice as fast)", 1e-3, 1e3))
    topics: tuple[str, ...] = field(default=(), metadata=spec("topics to replay (empty: all)"))
    loop: bool = field(default=False, metadata=spec("start over when the bag ends"))
    start_offset_s: float = field(default=0.0, metadata=spec("skip this much bag time at the start [s]",
                                                             0.0, 1e9))
    clock: bool = field(default=True, metadata=spec("publish /clock from the bag time"))
    clock_rate_hz: float = field(default=40.0, metadata=spec("/clock publishing rate [wall Hz]", 0.1, 1000.0))
    delay_s: float = field(default=1.0, metadata=spec(
        "wall time between creating the publishers and the first message (lets subscribers match) [s]",
        0.0, 60.0))
    progress_period_s: float = field(default=1.0, metadata=spec("progress line period [wall s]", 0.05, 3600.0))

    def __post_init__(self) -> None:
        require(math.isfinite(self.rate) and self.rate > 0.0, "rate", f"must be > 0, got {self.rate}")
        require(math.isfinite(self.start_offset_s) and self.start_offset_s >= 0.0, "start_offset_s",
                f"must be >= 0, got {self.start_offset_s}")
        require(math.isfinite(self.clock_rate_hz) and self.clock_rate_hz > 0.0, "clock_rate_hz",
                f"must be > 0, got {self.clock_rate_hz}")
        require(math.isfinite(self.delay_s) and self.delay_s >= 0.0, "delay_s", f"must be >= 0, got {self.delay_s}")
        require(self.progress_period_s > 0.0, "progress_period_s", "must be > 0")
        require(all(t.startswith("/") for t in self.topics), "topics", "names must start with '/'")


@dataclass(frozen=True)
class TopicQos:
    reliable: bool
    latched: bool
    depth: int


def replay_qos(offered: list[dict]) -> TopicQos:
    """The publisher QoS for a topic from its recorded offered profiles (rosbag2's rule)."""
    reliable = not offered or all(p.get("reliability") == "reliable" for p in offered)
    latched = bool(offered) and all(p.get("durability") == "transient_local" for p in offered)
    depth = max([int(p.get("depth", 0)) for p in offered] + [0])
    return TopicQos(reliable, latched, 1 if latched else max(depth, 10))


def select_topics(topics: dict[str, bag.TopicRecord], wanted: Iterable[str], clock: bool,
                  clock_topic: str = CLOCK_TOPIC) -> dict[str, bag.TopicRecord]:
    """The recorded topics to republish: the wanted ones (all if none), without the clock topic
    when replay publishes its own clock. Unknown wanted names raise ValueError."""
    wanted = list(wanted)
    missing = [t for t in wanted if t not in topics]
    if missing:
        raise ValueError(f"topics not in the bag: {missing} (bag has {sorted(topics)})")
    chosen = {n: t for n, t in topics.items() if (not wanted or n in wanted)}
    if clock:
        chosen.pop(clock_topic, None)
    return chosen


class Pacer:
    """Maps bag time to wall time: wall = wall0 + (bag - bag0) / rate."""

    def __init__(self, bag0_ns: int, wall0_s: float, rate: float) -> None:
        if not rate > 0.0:
            raise ValueError(f"rate must be > 0, got {rate}")
        self.bag0_ns = int(bag0_ns)
        self.wall0_s = float(wall0_s)
        self.rate = float(rate)

    def wall_for(self, bag_ns: int) -> float:
        return self.wall0_s + (bag_ns - self.bag0_ns) * 1e-9 / self.rate

    def bag_at(self, wall_s: float) -> int:
        """Bag time at a wall time (never before bag0)."""
        return self.bag0_ns + max(0, int(round((wall_s - self.wall0_s) * self.rate * 1e9)))


def latched_before(path: Path, topics: dict[str, bag.TopicRecord], start_ns: int) -> list[bag.BagMessage]:
    """The last message before start_ns of every latched topic, in log_time order."""
    latched = [n for n, t in topics.items() if replay_qos(t.offered_qos_profiles).latched]
    if not latched:
        return []
    last: dict[str, bag.BagMessage] = {}
    for m in bag.iter_messages(path, topics=latched, stop_ns=start_ns):
        last[m.topic] = m
    return sorted(last.values(), key=lambda m: m.log_time_ns)


@dataclass
class PlayStats:
    published: int = 0
    loops: int = 0
    clock_ticks: int = 0
    interrupted: bool = False
    per_topic: dict[str, int] = field(default_factory=dict)


def clock_topic_of(path: Path) -> str:
    """Where the replayed clock goes: /clock, or the recorded stack's (``/asv2/clock``)."""
    return bag.wire_topic(CLOCK_TOPIC, bag.stack_namespace(path))


class ReplayNode:
    """Publishers for the replayed topics and /clock (an rclpy node, no sim time)."""

    def __init__(self, topics: dict[str, bag.TopicRecord], *, clock: bool, context=None,
                 node_name: str = "replay", clock_topic: str = CLOCK_TOPIC) -> None:
        import rclpy
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from asv_common import qos as named_qos
        self.node = rclpy.create_node(node_name, context=context)
        self._pubs = {}
        self.qos: dict[str, TopicQos] = {}
        for name, t in topics.items():
            q = replay_qos(t.offered_qos_profiles)
            profile = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=q.depth,
                reliability=ReliabilityPolicy.RELIABLE if q.reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if q.latched else DurabilityPolicy.VOLATILE)
            self._pubs[name] = self.node.create_publisher(bag.import_message_type(t.type), name, profile)
            self.qos[name] = q
        self._clock_pub = None
        if clock:
            from rosgraph_msgs.msg import Clock
            self._clock_msg = Clock()
            self._clock_pub = self.node.create_publisher(Clock, clock_topic, named_qos.CLOCK)

    def publish(self, topic: str, data: bytes) -> None:
        self._pubs[topic].publish(data)

    def publish_clock(self, t_ns: int) -> None:
        if self._clock_pub is not None:
            self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
            self._clock_pub.publish(self._clock_msg)

    def wait_acked(self, timeout_s: float) -> None:
        from rclpy.duration import Duration
        deadline = time.monotonic() + timeout_s
        for name, pub in self._pubs.items():
            if self.qos[name].reliable:
                left = max(0.0, deadline - time.monotonic())
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def destroy(self) -> None:
        self.node.destroy_node()


def play(path: Path, settings: ReplaySettings, node: ReplayNode, topics: dict[str, bag.TopicRecord], *,
         progress: Callable[[str], None] = print, now: Callable[[], float] = time.monotonic,
         sleep: Callable[[float], None] = time.sleep) -> PlayStats:
    """Republish the bag's messages on the node's publishers with their recorded timing."""
    stats = PlayStats(per_topic={n: 0 for n in topics})
    span = bag.time_range(path)
    if span is None:
        progress("[replay] the bag has no messages")
        return stats
    bag_start, bag_end = span
    start_ns = bag_start + int(round(settings.start_offset_s * 1e9))
    clock_end = max(bag_end, start_ns)
    clock_dt = 1.0 / settings.clock_rate_hz
    total = sum(t.message_count for t in topics.values())
    names = sorted(topics)

    def wait_until(target: float, pacer: Pacer, state: dict) -> None:
        while True:
            t = now()
            if settings.clock and t >= state["next_clock"]:
                node.publish_clock(min(pacer.bag_at(t), clock_end))   # never past the bag's end
                stats.clock_ticks += 1
                state["next_clock"] = t + clock_dt
            if t >= state["next_progress"]:
                progress(f"[replay] bag time {(pacer.bag_at(t) - bag_start) * 1e-9:8.2f} / "
                         f"{(bag_end - bag_start) * 1e-9:.2f} s, {stats.published} messages published")
                state["next_progress"] = t + settings.progress_period_s
            if t >= target:
                return
            wake = min(target, state["next_clock"] if settings.clock else target, state["next_progress"])
            sleep(max(0.0, wake - t))

    def one_pass() -> None:
        t0 = now()
        pacer = Pacer(start_ns, t0 + settings.delay_s, settings.rate)
        state = {"next_clock": t0, "next_progress": t0 + settings.progress_period_s}
        wait_until(pacer.wall0_s, pacer, state)
        early: Iterator[bag.BagMessage] = iter(latched_before(path, topics, start_ns))
        for m in itertools.chain(early, bag.iter_messages(path, topics=names, start_ns=start_ns)):
            wait_until(pacer.wall_for(max(m.log_time_ns, start_ns)), pacer, state)
            node.publish(m.topic, m.data)
            stats.published += 1
            stats.per_topic[m.topic] += 1
        if settings.clock:  # the clock ends at the bag's end
            node.publish_clock(clock_end)
            stats.clock_ticks += 1
        stats.loops += 1

    progress(f"[replay] {path}: {total} messages on {len(topics)} topics, "
             f"{(bag_end - bag_start) * 1e-9:.2f} s of bag time at rate {settings.rate:g}"
             + (f", from +{settings.start_offset_s:g} s" if settings.start_offset_s else "")
             + (", looping" if settings.loop else ""))
    one_pass()
    while settings.loop:
        one_pass()
    progress(f"[replay] done: {stats.published} messages published")
    return stats

