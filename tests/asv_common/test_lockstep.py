"""Lockstep time (asv_common.lockstep): the simulator's barrier bookkeeping, the gated inputs, and a
LockstepNode driven by hand-made ticks in one process (its own ROS domain)."""
from __future__ import annotations

import pytest

from asv_common.lockstep import (EPS_NS, Barriers, ReadyInfo, _GatedSub, first_multiple_after,
                                 gated_qos, to_ns)

MS = 1_000_000


@pytest.mark.parametrize("t_ns, period_ns, expected", [
    (0, 100 * MS, 100 * MS),
    (50 * MS, 100 * MS, 100 * MS),
    (100 * MS, 100 * MS, 200 * MS),          # exactly on a due time: the next one
    (100 * MS - EPS_NS // 2, 100 * MS, 200 * MS),   # within EPS of a due time counts as on it
    (349 * MS, 250 * MS, 500 * MS),
])
def test_first_multiple_after(t_ns, period_ns, expected):
    assert first_multiple_after(t_ns, period_ns) == expected


def ready(node, barrier=0, *, registering=False, next_due_s=None, wake=(), outputs=None):
    return ReadyInfo(node=node, registering=registering, barrier=barrier, done_ns=0,
                     next_due_ns=None if next_due_s is None else to_ns(next_due_s),
                     wake_topics=tuple(wake), outputs=dict(outputs or {}))


def test_barriers_start_when_every_expected_node_registered():
    b = Barriers(["/a", "/b"])
    assert b.missing() == ["/a", "/b"]
    b.on_ready(ready("/a", registering=True, next_due_s=0.1))
    assert b.missing() == ["/b"]
    b.on_ready(ready("/b", registering=True, next_due_s=0.25))
    assert b.missing() == []
    first = b.open(0)
    assert first.due == ("/a", "/b")              # a node that just registered is due at once
    assert b.waiting_for() == ["/a", "/b"]
    b.on_ready(ready("/a", first.number, next_due_s=0.1))
    assert not b.complete() and b.waiting_for() == ["/b"]
    b.on_ready(ready("/b", first.number, next_due_s=0.25))
    assert b.complete()


def test_barriers_gate_releases_the_start_and_is_never_due():
    b = Barriers(["/a"], gates=["/run_all"])
    b.on_ready(ready("/a", registering=True, next_due_s=0.1))
    assert b.missing() == ["/run_all"]
    b.on_ready(ready("/run_all", registering=True))
    assert b.missing() == []
    first = b.open(0)
    assert first.due == ("/a",)                      # the gate is not a participant
    b.on_ready(ready("/run_all", registering=True))  # a repeat (transient local) changes nothing
    assert b.waiting_for() == ["/a"]


@pytest.mark.parametrize("t_s, due", [(0.05, ()), (0.1, ("/a",)), (0.2, ("/a",)), (0.25, ("/a", "/b"))])
def test_barriers_due_by_next_due_time(t_s, due):
    b = Barriers(["/a", "/b"])
    for n, nd in (("/a", 0.1), ("/b", 0.25)):
        b.on_ready(ready(n, registering=True, next_due_s=nd))
    first = b.open(0)
    for n, nd in (("/a", 0.1), ("/b", 0.25)):
        b.on_ready(ready(n, first.number, next_due_s=nd))
    bar = b.open(to_ns(t_s))
    assert (bar.due if bar else ()) == due


def test_barriers_wake_topic_makes_a_node_due_only_on_a_new_announcement():
    b = Barriers(["/bridge"])
    b.on_ready(ready("/bridge", registering=True, wake=["mavlink:5"]))
    first = b.open(0)
    b.on_ready(ready("/bridge", first.number, wake=["mavlink:5"]))
    assert b.open(to_ns(0.05)) is None            # nothing new on its wake topic, no timer
    b.announce("mavlink:5", to_ns(0.1), "/sim")
    bar = b.open(to_ns(0.1))
    assert bar is not None and bar.due == ("/bridge",)
    assert bar.announced["mavlink:5"] == to_ns(0.1)
    b.on_ready(ready("/bridge", bar.number, wake=["mavlink:5"]))
    assert b.open(to_ns(0.15)) is None            # seen at its last barrier


def test_barriers_answers_to_an_old_barrier_do_not_count_and_a_restart_must_answer_again():
    b = Barriers(["/a", "/b"])
    for n in ("/a", "/b"):
        b.on_ready(ready(n, registering=True, next_due_s=0.05))
    b0 = b.open(0)
    for n in ("/a", "/b"):
        b.on_ready(ready(n, b0.number, next_due_s=0.05))
    b1 = b.open(to_ns(0.05))
    b.on_ready(ready("/a", b0.number, next_due_s=0.1))      # a late repeat of barrier 0's answer
    assert b.waiting_for() == ["/a", "/b"]
    b.on_ready(ready("/a", b1.number, next_due_s=0.1))
    b.on_ready(ready("/a", registering=True))                # /a restarted while the barrier waits
    assert b.waiting_for() == ["/a", "/b"]
    with pytest.raises(RuntimeError, match="still waiting"):
        b.open(to_ns(0.1))


def test_barriers_keep_the_latest_count_per_topic_and_report_two_writers():
    b = Barriers(["/a", "/b"])
    b.on_ready(ready("/a", registering=True, outputs={"/x": 3}))
    b.on_ready(ready("/a", registering=True, outputs={"/x": 5}))
    assert b.announced["/x"] == 5
    assert b.conflicts == []
    b.on_ready(ready("/b", registering=True, outputs={"/x": 1}))
    assert b.conflicts == ["/x: /a//b"]


def info(seq):
    return {"publication_sequence_number": seq}


def test_gated_sub_holds_messages_past_the_announcement():
    g = _GatedSub(callback=None, index=0)
    for seq in range(1, 6):
        g.receive(f"m{seq}", info(seq))
    assert g.has(5) and not g.has(6)
    assert g.take(3) == ["m1", "m2", "m3"]
    assert g.take(3) == []
    assert g.take(5) == ["m4", "m5"]


def test_gated_sub_a_restarted_writer_counts_from_one_again():
    g = _GatedSub(callback=None, index=0)
    for seq in (1, 2, 3):
        g.receive(f"old{seq}", info(seq))
    assert g.take(2) == ["old1", "old2"]
    g.receive("new1", info(1))                  # the publisher restarted
    assert g.has(1) and not g.has(2)
    assert g.take(1) == ["old3", "new1"]        # the old writer's last message is older: first


def test_gated_qos_is_reliable_and_transient_local_with_some_depth():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from asv_common import qos
    for profile in (qos.SENSOR, qos.LATCHED, qos.STATE, 1):
        q = gated_qos(profile)
        assert q.reliability == ReliabilityPolicy.RELIABLE
        assert q.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert q.depth >= 10
    assert gated_qos(QoSProfile(depth=50)).depth == 50


# ------------------------------------------------------------------------------------------------
# a LockstepNode driven by hand-made ticks


@pytest.fixture(params=["single-threaded", "events"])
def lockstep_ros(request, domain_id):
    """A harness spun by rclpy's SingleThreadedExecutor or by the EventsExecutor that lockstep nodes
    run in (node_main.lockstep_executor), which calls subscription callbacks otherwise."""
    from rclpy.executors import SingleThreadedExecutor
    from asv_common.node_main import lockstep_executor
    from rostest_helpers import RosHarness
    h = RosHarness(domain_id, SingleThreadedExecutor if request.param == "single-threaded" else lockstep_executor)
    try:
        yield h
    finally:
        h.close()


@pytest.fixture
def lockstep_node(lockstep_ros):
    """(harness, participant node, delivered messages, timer calls, readies, send_tick, pub_x)."""
    ros = lockstep_ros
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from asv_common import lockstep
    from asv_common.timeutil import from_ns, now_sec
    from asv_uav_msgs.msg import LockstepReady, LockstepTick

    class Participant(lockstep.LockstepNode):
        def __init__(self):
            super().__init__("participant", context=ros.context,
                             parameter_overrides=[Parameter("lockstep", value=True)])
            self.got, self.ticks = [], []
            self.create_subscription(String, "/x", lambda m: self.got.append((m.data, now_sec(self))), 10)
            self.pub_y = self.create_publisher(String, "/y", 10)
            self.create_timer(0.1, self._timer)

        def _timer(self):
            self.ticks.append(now_sec(self))
            self.pub_y.publish(String(data=f"y at {now_sec(self):.2f}"))

    node = Participant()
    ros.executor.add_node(node)
    readies = []
    ros.node.create_subscription(LockstepReady, lockstep.READY_TOPIC, readies.append, lockstep.READER_QOS)
    tick_pub = ros.node.create_publisher(LockstepTick, lockstep.tick_topic("/participant"), lockstep.TICK_QOS)
    pub_x = ros.node.create_publisher(String, "/x", lockstep.gated_qos(10))

    def send_tick(barrier, t_s, due=("/participant",), counts=None):
        m = LockstepTick(barrier=barrier, due=list(due))
        m.stamp = from_ns(to_ns(t_s))
        for k, v in (counts or {}).items():
            m.topics.append(k)
            m.counts.append(v)
        tick_pub.publish(m)

    ros.wait_for(lambda: any(r.registering for r in readies), 15.0, "the participant's registration")
    ros.wait_for(lambda: tick_pub.get_subscription_count() > 0 and pub_x.get_subscription_count() > 0,
                 15.0, "the participant's subscriptions")
    try:
        yield ros, node, readies, send_tick, pub_x
    finally:
        ros.executor.remove_node(node)
        node.destroy_node()


def answers(readies, barrier):
    return [r for r in readies if not r.registering and r.barrier == barrier]


@pytest.mark.integration
def test_lockstep_node_delivers_exactly_what_a_barrier_announces(lockstep_node):
    from std_msgs.msg import String
    ros, node, readies, send_tick, pub_x = lockstep_node
    reg = next(r for r in readies if r.registering)
    assert reg.node == "/participant" and reg.has_next_due
    for i in range(3):
        pub_x.publish(String(data=f"x{i}"))
    ros.wait_for(lambda: node._lockstep.subs[0].max_seq == 3, 10.0, "three /x messages held")
    assert node.got == []                                   # held: nothing announced yet
    send_tick(0, 0.0, counts={"/x": 2})
    ros.wait_for(lambda: answers(readies, 0), 10.0, "the answer to barrier 0")
    assert node.got == [("x0", 0.0), ("x1", 0.0)]           # exactly the announced two, at the barrier's time
    assert node.ticks == []                                  # timers start counting at the first barrier
    a0 = answers(readies, 0)[0]
    assert a0.next_due.sec == 0 and a0.next_due.nanosec == 100 * MS

    send_tick(1, 0.1, counts={"/x": 3})
    ros.wait_for(lambda: answers(readies, 1), 10.0, "the answer to barrier 1")
    assert node.got[-1] == ("x2", pytest.approx(0.1))
    assert node.ticks == [pytest.approx(0.1)]
    a1 = answers(readies, 1)[0]
    assert dict(zip(a1.topics, a1.counts))["/y"] == 1       # what it published, by sequence number


@pytest.mark.integration
def test_lockstep_node_waits_for_an_announced_message_not_yet_received(lockstep_node):
    from std_msgs.msg import String
    ros, node, readies, send_tick, pub_x = lockstep_node
    send_tick(0, 0.0, counts={"/x": 1})
    for _ in range(20):
        ros.spin_once(0.02)
    assert answers(readies, 0) == [] and node.got == []     # announced #1, not received: no answer
    pub_x.publish(String(data="late"))
    ros.wait_for(lambda: answers(readies, 0), 10.0, "the answer once the message arrived")
    assert node.got == [("late", 0.0)]


@pytest.mark.integration
def test_lockstep_node_ignores_ticks_not_naming_it_and_repeats(lockstep_node):
    ros, node, readies, send_tick, _pub = lockstep_node
    send_tick(0, 0.0, due=("/someone_else",))
    send_tick(1, 0.0)
    ros.wait_for(lambda: answers(readies, 1), 10.0, "the answer to barrier 1")
    assert answers(readies, 0) == []
    send_tick(1, 0.0)                                       # a repeat of a handled barrier
    send_tick(2, 0.1)
    ros.wait_for(lambda: answers(readies, 2), 10.0, "the answer to barrier 2")
    assert len(answers(readies, 1)) == 1


@pytest.mark.integration
def test_lockstep_call_at_holds_its_barrier_until_done(lockstep_node):
    ros, node, readies, send_tick, _pub = lockstep_node
    state = {"done": False, "calls": []}

    def landing():
        state["calls"].append(node.lockstep_time())
        return state["done"]

    send_tick(0, 0.0)
    ros.wait_for(lambda: answers(readies, 0), 10.0, "barrier 0")
    node.call_at(0.3, landing)
    send_tick(1, 0.1)
    ros.wait_for(lambda: answers(readies, 1), 10.0, "barrier 1")
    assert state["calls"] == []                              # not due before 0.3
    assert answers(readies, 1)[0].next_due.nanosec == 200 * MS   # the timer (0.2) comes first
    send_tick(2, 0.3)
    ros.wait_for(lambda: state["calls"], 10.0, "the call at 0.3")
    for _ in range(20):
        ros.spin_once(0.02)
    assert answers(readies, 2) == []                         # the call said "not yet"
    state["done"] = True
    node.lockstep_wake()
    ros.wait_for(lambda: answers(readies, 2), 10.0, "barrier 2 after the call finished")
    assert state["calls"][-1] == pytest.approx(0.3)


@pytest.mark.integration
def test_lockstep_node_has_no_parameter_services_and_no_qos_event_waitables(lockstep_node):
    """Every entity costs every executor wait: in lockstep the parameters are fixed (no parameter
    services) and no QoS-event handler is left in the wait set (the node's own publishers and
    subscriptions, the lockstep topics and Node.__init__'s parameter-event publisher)."""
    _ros, node, _readies, _send_tick, _pub_x = lockstep_node
    names = [s.srv_name for s in node.services]
    assert not [n for n in names if "parameter" in n], names
    assert list(node.waitables) == []
    assert {s.topic_name for s in node.subscriptions} >= {"/x", "/lockstep/tick/participant"}
