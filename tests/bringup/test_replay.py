"""Replay: the pure pieces (pacing, QoS choice, topic selection) and bringup/replay.py as a process."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from asv_bringup import bag
from asv_bringup.replay import Pacer, ReplaySettings, latched_before, replay_qos, select_topics
from asv_common import qos

REPO = Path(__file__).resolve().parents[2]
LATCHED = [bag.qos_dict(history="unknown", depth=0, reliability="reliable", durability="transient_local")]
VOLATILE = [bag.qos_dict(history="unknown", depth=0, reliability="reliable", durability="volatile")]
BEST_EFFORT = [bag.qos_dict(history="unknown", depth=0, reliability="best_effort", durability="volatile")]


# ---- pure parts --------------------------------------------------------------------------------

@pytest.mark.parametrize("rate", [0.5, 1.0, 2.0, 10.0])
def test_pacer_scales_bag_time_by_rate(rate):
    p = Pacer(bag0_ns=5_000_000_000, wall0_s=100.0, rate=rate)
    assert p.wall_for(5_000_000_000) == pytest.approx(100.0)
    assert p.wall_for(7_000_000_000) == pytest.approx(100.0 + 2.0 / rate)
    assert p.bag_at(100.0 + 2.0 / rate) == pytest.approx(7_000_000_000, abs=2)
    assert p.bag_at(50.0) == 5_000_000_000      # before the start: clamped to bag0


@pytest.mark.parametrize("rate", [0.0, -1.0])
def test_pacer_rejects_bad_rate(rate):
    with pytest.raises(ValueError):
        Pacer(0, 0.0, rate)


@pytest.mark.parametrize("offered,expected", [
    (LATCHED, (True, True, 1)),
    (VOLATILE, (True, False, 10)),
    (BEST_EFFORT, (False, False, 10)),
    (LATCHED + VOLATILE, (True, False, 10)),       # one volatile writer: a latched reader would not match
    (VOLATILE + BEST_EFFORT, (False, False, 10)),
    ([], (True, False, 10)),
    ([bag.qos_dict(depth=50)], (True, False, 50)),
])
def test_replay_qos_follows_recorded_offers(offered, expected):
    q = replay_qos(offered)
    assert (q.reliable, q.latched, q.depth) == expected


def _topics(*names):
    return {n: bag.TopicRecord(n, "std_msgs/msg/String", VOLATILE) for n in names}


def test_select_topics():
    topics = _topics("/clock", "/a", "/b")
    assert set(select_topics(topics, [], clock=True)) == {"/a", "/b"}
    assert set(select_topics(topics, [], clock=False)) == {"/clock", "/a", "/b"}
    assert set(select_topics(topics, ["/a", "/clock"], clock=True)) == {"/a"}
    with pytest.raises(ValueError, match="/nope"):
        select_topics(topics, ["/nope"], clock=True)


@pytest.mark.parametrize("kw,field", [({"rate": 0.0}, "rate"), ({"rate": float("nan")}, "rate"),
                                      ({"start_offset_s": -1.0}, "start_offset_s"),
                                      ({"clock_rate_hz": 0.0}, "clock_rate_hz"), ({"delay_s": -0.1}, "delay_s"),
                                      ({"topics": ("chatter",)}, "topics")])
def test_settings_reject_bad_values(kw, field):
    with pytest.raises(ValueError, match=field):
        ReplaySettings(**kw)


# ---- a bag written by the test ------------------------------------------------------------------

CHATTER_T0_NS = 10_000_000_000
CHATTER_DT_NS = 200_000_000
N_CHATTER = 10


def write_bag(bag_dir: Path) -> Path:
    """/chatter every 0.2 s from t=10 s, a latched /map at 10.05 s and 10.3 s, a recorded /clock
    with values (999 s) that a replay with its own clock must never publish."""
    w = bag.BagWriter(bag_dir, custom_data={"seed": "1"})
    chatter = w.add_topic("/chatter", "std_msgs/msg/String", VOLATILE)
    map_ = w.add_topic("/map", "std_msgs/msg/String", LATCHED)
    clock = w.add_topic("/clock", "rosgraph_msgs/msg/Clock", BEST_EFFORT)
    for i in range(N_CHATTER):
        t = CHATTER_T0_NS + i * CHATTER_DT_NS
        w.write(chatter, t, serialize_message(String(data=f"chatter {i}")))
        c = Clock()
        c.clock.sec, c.clock.nanosec = 999, i
        w.write(clock, t, serialize_message(c))
    w.write(map_, 10_050_000_000, serialize_message(String(data="map v1")))
    w.write(map_, 10_300_000_000, serialize_message(String(data="map v2")))
    w.close()
    return bag_dir


def test_latched_before_gives_last_latched_message(tmp_path):
    b = write_bag(tmp_path / "bag")
    topics = bag.read_topics(b)
    got = latched_before(b, topics, 10_500_000_000)
    assert [(m.topic, m.log_time_ns) for m in got] == [("/map", 10_300_000_000)]
    assert latched_before(b, topics, 10_000_000_000) == []


# ---- play() in process, on a simulated wall clock that oversleeps (a loaded machine) ------------

@pytest.mark.integration
def test_play_on_late_wall_clock_keeps_order_and_clock_bounds(ros, tmp_path):
    from asv_bringup.replay import ReplayNode, play
    b = write_bag(tmp_path / "bag")
    topics = select_topics(bag.read_topics(b), [], clock=True)
    rx = Received(ros.node)
    node = ReplayNode(topics, clock=True, context=ros.context, node_name="replay_in_test")
    fake = {"t": 1000.0, "slept": 0.0}

    def sleep(dt: float) -> None:   # wakes 30 ms late every time
        fake["t"] += dt + 0.03
        fake["slept"] += dt

    lines: list[str] = []
    try:
        ros.wait_for(lambda: all(node.node.count_subscribers(t) >= 1 and ros.node.count_publishers(t) >= 1
                                 for t in ("/chatter", "/map", "/clock")), 10.0, "in-process match")
        # a clock tick at every wake-up: the late wake before the last message must not pass the end
        stats = play(b, ReplaySettings(rate=1.0, delay_s=0.0, clock_rate_hz=1000.0, progress_period_s=0.5), node,
                     topics, progress=lines.append, now=lambda: fake["t"], sleep=sleep)
        end_ns = CHATTER_T0_NS + (N_CHATTER - 1) * CHATTER_DT_NS
        ros.wait_for(lambda: len(rx.chatter) == N_CHATTER and rx.maps[-1:] == ["map v2"]
                     and rx.clock[-1:] == [end_ns], 10.0, "replayed messages")
    finally:
        node.destroy()
    assert stats.published == N_CHATTER + 2 and stats.per_topic == {"/chatter": N_CHATTER, "/map": 2}
    assert [d for _, d in rx.chatter] == [f"chatter {i}" for i in range(N_CHATTER)]
    assert rx.maps in (["map v1", "map v2"], ["map v2"])  # depth-1 latched writer: v2 may replace v1 in a burst
    assert rx.clock == sorted(rx.clock) and max(rx.clock) == end_ns and min(rx.clock) >= CHATTER_T0_NS
    assert 1.0 <= fake["t"] - 1000.0 <= 1.8 + 3.0   # the bag's 1.8 s, plus the late wake-ups
    assert lines[0].startswith("[replay]") and lines[-1] == f"[replay] done: {N_CHATTER + 2} messages published"
    assert any("bag time" in ln for ln in lines)


# ---- the CLI as a process -----------------------------------------------------------------------

class Received:
    def __init__(self, node) -> None:
        self.chatter: list[tuple[float, str]] = []
        self.maps: list[str] = []
        self.clock: list[int] = []
        node.create_subscription(String, "/chatter", lambda m: self.chatter.append((time.monotonic(), m.data)),
                                 qos.STATE)
        node.create_subscription(String, "/map", lambda m: self.maps.append(m.data), qos.LATCHED)
        node.create_subscription(Clock, "/clock",
                                 lambda m: self.clock.append(m.clock.sec * 10**9 + m.clock.nanosec),
                                 QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                                            reliability=ReliabilityPolicy.BEST_EFFORT,
                                            durability=DurabilityPolicy.VOLATILE))


def start_replay(domain_id: int, log: Path, *args: str) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)                   # the domain comes from --domain-id
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return subprocess.Popen([sys.executable, str(REPO / "bringup" / "replay.py"), *args,
                             "--domain-id", str(domain_id)],
                            env=env, cwd=REPO, stdout=open(log, "w"), stderr=subprocess.STDOUT)


def _wait_exit(ros, proc: subprocess.Popen, timeout_s: float, log: Path) -> int:
    try:
        ros.wait_for(lambda: proc.poll() is not None, timeout_s, "replay to exit")
    except AssertionError:
        proc.kill()
        proc.wait()
        raise AssertionError(f"replay did not exit:\n{log.read_text()}")
    return proc.returncode


@pytest.mark.integration
def test_replay_cli_timing_clock_latched(ros, tmp_path):
    b = write_bag(tmp_path / "bag")
    rx = Received(ros.node)
    log = tmp_path / "replay.log"
    # --delay (as ros2 bag play's): time for discovery to match the replay's publishers with our
    # subscriptions; 2 s was too short once on a loaded machine (no message arrived)
    proc = start_replay(ros.domain_id, log, str(b), "--rate", "2", "--start-offset", "0.5", "--delay", "5.0")
    assert _wait_exit(ros, proc, 30.0, log) == 0, log.read_text()
    ros.wait_for(lambda: len(rx.chatter) >= 7, 5.0, "chatter messages")
    out = log.read_text()
    assert "[replay]" in out and "done: 8 messages published" in out, out
    # the messages from the offset on, in order (i = 3..9: log times 10.6 .. 11.8 s)
    assert [d for _, d in rx.chatter] == [f"chatter {i}" for i in range(3, N_CHATTER)]
    gaps = [b_ - a for (a, _), (b_, _) in zip(rx.chatter, rx.chatter[1:])]
    span = rx.chatter[-1][0] - rx.chatter[0][0]      # 6 gaps of 0.2 s bag time at rate 2: 0.6 s
    assert 0.3 <= span <= 1.5 and min(gaps) > 0.02, gaps
    # the latched map before the offset is published at the start: the newest one only
    assert rx.maps == ["map v2"]
    # our own /clock: bag time, non-decreasing, from the offset to the bag end, not the recorded one
    assert len(rx.clock) >= 10
    assert rx.clock == sorted(rx.clock)
    assert rx.clock[0] >= CHATTER_T0_NS + 500_000_000 - 1
    assert rx.clock[-1] == CHATTER_T0_NS + (N_CHATTER - 1) * CHATTER_DT_NS
    assert all(t // 10**9 != 999 for t in rx.clock)


@pytest.mark.integration
def test_replay_cli_loop_no_clock_topics_and_ctrl_c(ros, tmp_path):
    b = write_bag(tmp_path / "bag")
    rx = Received(ros.node)
    log = tmp_path / "replay.log"
    proc = start_replay(ros.domain_id, log, str(b), "--rate", "5", "--loop", "--no-clock",
                        "--topics", "/chatter", "/clock", "--delay", "1.0")
    try:
        ros.wait_for(lambda: len(rx.chatter) >= N_CHATTER + 3, 30.0, "a second loop")
    finally:
        proc.send_signal(signal.SIGINT)
    assert _wait_exit(ros, proc, 15.0, log) == 0, log.read_text()
    assert "interrupted" in log.read_text()
    # in order across the loop restart (the very first ones may go before discovery matched)
    idx = [int(d.split()[1]) for _, d in rx.chatter]
    assert all(b_ == (a + 1) % N_CHATTER for a, b_ in zip(idx, idx[1:])), idx
    assert idx.count(N_CHATTER - 1) >= 1 and idx.count(0) >= 1
    # --no-clock: the recorded /clock is replayed as recorded; /map was not asked for
    assert rx.clock and all(t // 10**9 == 999 for t in rx.clock)
    assert rx.maps == []


@pytest.mark.integration
def test_replay_cli_rejects_unknown_topic_and_missing_bag(ros, tmp_path):
    b = write_bag(tmp_path / "bag")
    log = tmp_path / "replay.log"
    proc = start_replay(ros.domain_id, log, str(b), "--topics", "/nope")
    assert _wait_exit(ros, proc, 30.0, log) == 1 and "/nope" in log.read_text()
    proc = start_replay(ros.domain_id, log, str(tmp_path / "missing"))
    assert _wait_exit(ros, proc, 30.0, log) == 1 and "does not exist" in log.read_text()
