"""Lockstep time (``run_all.py --lockstep``): the simulator advances only when every node that has
work due at that sim time has done it. Models: CARLA's synchronous mode, PX4/Gazebo lockstep.

Two topics, both reliable and transient local (``TICK_QOS`` / ``READY_QOS``), in the stack's
namespace (``--ros-args -r __ns:=/asv2``: ``/asv2/lockstep/ready``, ...), so the simulator of a
stack coordinates only that stack's nodes:

* ``<ns>/lockstep/tick/<node>`` (asv_uav_msgs/LockstepTick, from sim_node; one topic per node, e.g.
  ``/lockstep/tick/dwa_controller``, so a barrier costs only the due nodes anything): the simulator
  stopped at a *barrier* at sim time T, after it published everything of T (/clock, truth, the lidar, the
  MAVLink frames of T), and names the nodes that are due. It announces, for every topic, the
  publication sequence number of the last message published on it so far (by the simulator or
  by any lockstep node), and for each MAVLink client the time of the last frame sent to it.
* ``<ns>/lockstep/ready`` (asv_uav_msgs/LockstepReady, from each lockstep node): its answer, or its
  registration when it starts.
* ``<ns>/lockstep/stalled`` (LockstepTick, from sim_node, 1 Hz wall while a barrier has waited more
  than a second): ``due`` lists the nodes it still waits for (sim_node itself: the bridge's
  MAVLink frame). The orchestrator names them when it gives up on a run.

A due node handles a barrier in three steps, all at sim time T (``now_sec(node)`` is T throughout,
whatever /clock says meanwhile):

1. *inputs*: it waits until, on every topic it subscribes to, it has received the announced
   message (by its publication sequence number, from rclpy's MessageInfo), and every external
   input (the bridge's MAVLink link) has its announced frame; then it delivers exactly those
   messages to its callbacks, topic by topic in subscription order, each in publication order.
   Later messages wait for a later barrier.
2. *work*: its timers due at or before T run (each once, in creation order), then its one-shot
   calls (:meth:`LockstepNode.call_at`) due at or before T. A call may report that it is not
   finished (a plan still being computed): the barrier then waits until the node calls
   :meth:`LockstepNode.lockstep_wake` and the call reports done.
3. *answer*: it publishes a LockstepReady with the sequence number of its last message per topic,
   its next due time and its wake topics.

The simulator steps on once every due node answered (and the MAVLink frames the bridge said it
sent have arrived, :class:`Barriers` + sim_node). A node is due at a barrier when a timer or a
call of it is due, when it just (re)started, or when a message was announced on one of its wake
topics since its last barrier (the bridge wakes on every MAVLink frame sent to it).

Every message a node sees and every decision it takes is therefore a function of sim time
alone: the same seed gives the same mission on an idle or a loaded machine. A message published
at a barrier reaches its readers at their next barrier (one physics step later at the soonest);
compute time costs no sim time unless a node charges it (the planner: ``planning_latency_s``).

Outside lockstep (``lockstep:=false``, the default) :class:`LockstepNode` is a plain rclpy Node.
"""
from __future__ import annotations

import inspect
import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Iterable, Protocol

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor

TICK_TOPIC = "lockstep/tick"       # relative (the stack's namespace) + "/" + the node's name
READY_TOPIC = "lockstep/ready"      # relative: each stack (namespace) coordinates its own nodes
STALLED_TOPIC = "lockstep/stalled"  # LockstepTick, due = whom a barrier still waits for (1 Hz wall while > 1 s)
MAVLINK_KEY = "mavlink:"            # + client port: time [ns] of the last frame the simulator sent to it
MAVLINK_SYNC_KEY = "mavlink_sync:"  # + client port: time [ns] of the last barrier whose MAVLink output it flushed
EPS_NS = 1000                       # due times within 1 us of a barrier count as due
STALL_LOG_WALL_S = 5.0              # a barrier waiting this long on an input is logged (which one)

# never gated (names as the node code gives them, before remapping): the protocol itself, the
# clock, the global topics, and TF (several writers per topic by convention, no lockstep reader;
# its publishers still publish only inside barriers, from timers and callbacks)
UNGATED_TOPICS = frozenset({"/clock", "/parameter_events", "/rosout", "/tf", "/tf_static",
                            READY_TOPIC, STALLED_TOPIC})


def tick_topic(node_fqn: str) -> str:
    """The tick topic of one node, from its fully qualified name: ``/ns/name`` ->
    ``/ns/lockstep/tick/name`` (``/name`` -> ``/lockstep/tick/name``): in the node's namespace,
    which is its stack's, like every other topic of the stack."""
    ns, _, name = node_fqn.rpartition("/")
    if not name:
        raise ValueError(f"not a fully qualified node name: {node_fqn!r}")
    return f"{ns}/{TICK_TOPIC}/{name}"


def _ungated(topic: str) -> bool:
    return topic in UNGATED_TOPICS or topic.startswith((TICK_TOPIC + "/", "/" + TICK_TOPIC + "/"))


def no_event_callbacks(kind: str):
    """No default QoS-event handlers: between lockstep nodes every QoS is gated_qos (they cannot
    be incompatible), and each handler costs every executor wait."""
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    cls = PublisherEventCallbacks if kind == "pub" else SubscriptionEventCallbacks
    return cls(use_default_callbacks=False)

# writers keep their last message for late joiners; readers keep enough for every node at once
TICK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
READY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
READER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
MIN_DEPTH = 10
MAX_HELD = 10000                    # messages held per subscription at most


def gated_qos(profile: QoSProfile | int) -> QoSProfile:
    """The QoS of a topic between lockstep nodes: reliable (a lost message would stall the barrier)
    and transient local (a reader that matched its writer late still gets what it missed)."""
    if isinstance(profile, int):
        profile = QoSProfile(depth=profile)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(int(profile.depth), MIN_DEPTH),
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def to_ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def first_multiple_after(t_ns: int, period_ns: int) -> int:
    """The smallest k * period_ns (k >= 1) strictly later than t_ns (within EPS_NS)."""
    return ((t_ns + EPS_NS) // period_ns + 1) * period_ns


# ------------------------------------------------------------------------------------------------
# the simulator's side (pure: no rclpy)


@dataclass
class ReadyInfo:
    """A LockstepReady as plain values."""
    node: str
    registering: bool
    barrier: int
    done_ns: int
    next_due_ns: int | None
    wake_topics: tuple[str, ...] = ()
    outputs: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Barrier:
    number: int
    t_ns: int
    due: tuple[str, ...]
    announced: dict[str, int]


@dataclass
class _Peer:
    next_due_ns: int | None = None
    due_now: bool = True                 # just (re)started: due at the next barrier
    wake_topics: tuple[str, ...] = ()
    seen: dict[str, int] = field(default_factory=dict)   # wake-topic counts of its last barrier


class Barriers:
    """Who is due, who answered, what has been announced: the simulator's bookkeeping.

    ``expected`` nodes must register before the first barrier; others may join later. ``gates``
    (the orchestrator) must register too but are never due: their registration only releases the
    start."""

    def __init__(self, expected: Iterable[str], gates: Iterable[str] = ()) -> None:
        self.expected = tuple(expected)
        self.gates = tuple(gates)
        self.gates_open: set[str] = set()
        self.peers: dict[str, _Peer] = {}
        self.announced: dict[str, int] = {}
        self.owner: dict[str, str] = {}           # topic -> the node that announced it
        self.current: Barrier | None = None
        self.answered: set[str] = set()
        self.count = 0
        self.conflicts: list[str] = []

    # --- inputs -----------------------------------------------------------------------------
    def announce(self, topic: str, count: int, owner: str = "") -> None:
        prev = self.owner.setdefault(topic, owner)
        if prev != owner and f"{topic}: {prev}/{owner}" not in self.conflicts:
            self.conflicts.append(f"{topic}: {prev}/{owner}")    # two writers: counts would mix
            self.owner[topic] = owner
        self.announced[topic] = int(count)

    def on_ready(self, r: ReadyInfo) -> None:
        if r.node in self.gates:
            self.gates_open.add(r.node)
            return
        peer = self.peers.get(r.node)
        if r.registering or peer is None:
            peer = self.peers[r.node] = _Peer()
            if self.current is not None and r.node in self.current.due:
                self.answered.discard(r.node)    # a restart while due: its answer is still wanted
        peer.next_due_ns = r.next_due_ns
        peer.wake_topics = tuple(r.wake_topics)
        for topic, n in r.outputs.items():
            self.announce(topic, n, r.node)
        if not r.registering and self.current is not None and r.barrier == self.current.number:
            self.answered.add(r.node)

    # --- queries ----------------------------------------------------------------------------
    def missing(self) -> list[str]:
        """Expected nodes and gates that have not registered yet."""
        return [n for n in self.expected if n not in self.peers] + [g for g in self.gates if g not in self.gates_open]

    def waiting_for(self) -> list[str]:
        if self.current is None:
            return []
        return [n for n in self.current.due if n not in self.answered]

    def complete(self) -> bool:
        return self.current is not None and not self.waiting_for()

    def next_due_ns(self) -> int | None:
        times = [p.next_due_ns for p in self.peers.values() if p.next_due_ns is not None]
        return min(times) if times else None

    def _is_due(self, p: _Peer, t_ns: int) -> bool:
        if p.due_now or (p.next_due_ns is not None and p.next_due_ns <= t_ns + EPS_NS):
            return True
        return any(self.announced.get(k, 0) > p.seen.get(k, 0) for k in p.wake_topics)

    # --- barriers -----------------------------------------------------------------------------
    def open(self, t_ns: int) -> Barrier | None:
        """The barrier at t_ns when some node is due there (None: step on). The previous one must
        be complete."""
        if self.current is not None and not self.complete():
            raise RuntimeError(f"barrier {self.current.number} is still waiting for {self.waiting_for()}")
        due = tuple(sorted(n for n, p in self.peers.items() if self._is_due(p, t_ns)))
        self.current, self.answered = None, set()
        if not due:
            return None
        for n in due:
            p = self.peers[n]
            p.due_now = False
            p.seen = {k: self.announced.get(k, 0) for k in p.wake_topics}
        self.current = Barrier(self.count, t_ns, due, dict(self.announced))
        self.count += 1
        return self.current

    def close(self) -> None:
        self.current, self.answered = None, set()


# ------------------------------------------------------------------------------------------------
# the nodes' side


class ExternalInput(Protocol):
    """A non-ROS input gated like a topic (the bridge's MAVLink link)."""

    def key(self) -> str | None:
        """The announcement to wait for (None: none yet)."""

    def has(self, count: int) -> bool:
        """Has the frame announced as ``count`` arrived?"""

    def deliver(self, count: int) -> None:
        """Handle everything up to and including that frame."""


class _GatedSub:
    """A subscription whose messages are held until a barrier announces them."""

    def __init__(self, callback: Callable, index: int) -> None:
        self.callback = callback
        self.index = index
        self.topic = ""
        self.subscription = None
        self.buffer: deque[tuple[int, int, object]] = deque()    # (epoch, seq, msg)
        self.epoch = 0
        self.max_seq = 0

    def receive(self, msg, info) -> None:
        seq = int(info["publication_sequence_number"] or 0)
        if seq < self.max_seq:
            self.epoch += 1          # a new writer (its publisher restarted): numbering starts again
        self.max_seq = seq
        self.buffer.append((self.epoch, seq, msg))
        if len(self.buffer) > MAX_HELD:
            self.buffer.popleft()    # never announced (a writer outside lockstep): bounded

    def has(self, want: int) -> bool:
        return self.max_seq >= want

    def take(self, want: int) -> list:
        out = []
        while self.buffer and (self.buffer[0][0] < self.epoch or self.buffer[0][1] <= want):
            out.append(self.buffer.popleft()[2])
        return out


class _MessageWithInfo:
    """A subscription callback that gets each message with its MessageInfo from either executor.

    Its signature has two parameters, so rclpy's Subscription asks for the MessageInfo
    (``CallbackType.WithMessageInfo``); rclpy's own executors then call it with ``(msg, info)``,
    while rclpy's EventsExecutor (Jazzy 7.1) passes the one ``(msg, info)`` tuple it took."""

    __signature__ = inspect.Signature([inspect.Parameter("msg", inspect.Parameter.POSITIONAL_ONLY),
                                       inspect.Parameter("info", inspect.Parameter.POSITIONAL_ONLY)])

    def __init__(self, receive: Callable[[object, dict], None]) -> None:
        self._receive = receive

    def __call__(self, *args) -> None:
        msg, info = args if len(args) == 2 else args[0]
        self._receive(msg, info)


class LockstepTimer:
    """What ``create_timer`` returns in lockstep: a periodic task run at barriers (sim time)."""

    def __init__(self, period_s: float, callback: Callable[[], None], owner: "_Participant") -> None:
        self._owner = owner
        self.callback = callback
        self._period_ns = max(1, to_ns(period_s))
        self.next_due_ns: int | None = None          # set at the first barrier
        self._canceled = False

    @property
    def timer_period_ns(self) -> int:
        return self._period_ns

    @timer_period_ns.setter
    def timer_period_ns(self, value: int) -> None:
        self._period_ns = max(1, int(value))
        self.next_due_ns = None

    def cancel(self) -> None:
        self._canceled = True

    def reset(self) -> None:
        self._canceled = False
        self.next_due_ns = None

    def is_canceled(self) -> bool:
        return self._canceled

    def destroy(self) -> None:
        self._canceled = True
        self._owner.remove_timer(self)


class _CountingPublisher:
    """A publisher that counts its messages (their publication sequence numbers)."""

    def __init__(self, publisher, owner: "_Participant") -> None:
        self._publisher = publisher
        self._owner = owner
        self.topic = publisher.topic_name
        self.count = 0
        self._lock = threading.Lock()

    def publish(self, msg) -> None:
        with self._lock:
            self._publisher.publish(msg)
            self.count += 1
        self._owner.published(self.topic)

    def __getattr__(self, name):
        return getattr(self._publisher, name)


@dataclass
class _Call:
    t_ns: int
    order: int
    fn: Callable[[], bool | None]


class _Participant:
    """The lockstep machinery of one node (created by LockstepNode when lockstep:=true)."""

    def __init__(self, node: "LockstepNode", stamp_msgs) -> None:
        self.node = node
        self.name = node.get_fully_qualified_name()
        self._Tick, self._Ready = stamp_msgs
        self.group = MutuallyExclusiveCallbackGroup()
        self.subs: list[_GatedSub] = []
        self.externals: list[ExternalInput] = []
        self.publishers: list[_CountingPublisher] = []
        self.timers: list[LockstepTimer] = []
        self.calls: list[_Call] = []
        self._call_order = 0
        self.end_hooks: list[Callable[[float], None]] = []
        self.wake_topics: tuple[str, ...] = ()
        self.now_s: float | None = None
        self.in_barrier = False
        self.last_barrier = -1
        self._pending = None                 # the LockstepTick being handled
        self._stage = 0                      # 0 inputs, 1 timers, 2 calls
        self._wait_started = 0.0
        self._logged_wait = False
        self._registered = False
        self._hold_registration: Callable[[], bool] | None = None
        self._warned_outside: set[str] = set()
        self.output_hooks: list[Callable[[], dict[str, int]]] = []
        self._lock = threading.RLock()
        Node.create_subscription(node, self._Tick, tick_topic(self.name), self._on_tick, READER_QOS,
                                 callback_group=self.group, event_callbacks=no_event_callbacks("sub"))
        self._ready_pub = Node.create_publisher(node, self._Ready, READY_TOPIC, READY_QOS,
                                                event_callbacks=no_event_callbacks("pub"))
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._register_timer = Node.create_timer(node, 0.05, self._try_register, callback_group=self.group,
                                                 clock=self._steady)

    # --- building ------------------------------------------------------------------------------
    def subscribe(self, msg_type, topic: str, callback, qos, **kwargs):
        gs = _GatedSub(callback, len(self.subs))
        kwargs.pop("callback_group", None)
        kwargs.setdefault("event_callbacks", no_event_callbacks("sub"))
        sub = Node.create_subscription(self.node, msg_type, topic,
                                       _MessageWithInfo(lambda m, i: self._receive(gs, m, i)),
                                       gated_qos(qos), callback_group=self.group, **kwargs)
        gs.topic, gs.subscription = sub.topic_name, sub
        self.subs.append(gs)
        return sub

    def unsubscribe(self, sub) -> None:
        self.subs = [g for g in self.subs if g.subscription is not sub]

    def publisher(self, publisher) -> _CountingPublisher:
        cp = _CountingPublisher(publisher, self)
        self.publishers.append(cp)
        return cp

    def timer(self, period_s: float, callback) -> LockstepTimer:
        t = LockstepTimer(period_s, callback, self)
        self.timers.append(t)
        return t

    def remove_timer(self, timer: LockstepTimer) -> None:
        self.timers = [t for t in self.timers if t is not timer]

    def call_at(self, t_s: float, fn: Callable[[], bool | None]) -> None:
        with self._lock:
            self.calls.append(_Call(to_ns(t_s), self._call_order, fn))
            self._call_order += 1

    def published(self, topic: str) -> None:
        if not self.in_barrier and self._registered and topic not in self._warned_outside:
            self._warned_outside.add(topic)
            self.node.get_logger().warning(
                f"lockstep: {topic} published outside a barrier (its timing is not reproducible)")

    # --- registration ------------------------------------------------------------------------
    def _try_register(self) -> None:
        if self._registered:
            return
        if self._hold_registration is not None and not self._hold_registration():
            return
        self._registered = True
        self._register_timer.cancel()
        self._publish_ready(registering=True, barrier=0, t_ns=0)
        self.node.get_logger().info(f"lockstep: registered as {self.name}")

    # --- the barrier -------------------------------------------------------------------------
    def _receive(self, gs: _GatedSub, msg, info) -> None:
        gs.receive(msg, info)
        if self._pending is not None:
            self._advance()

    def _on_tick(self, tick) -> None:
        if tick.barrier <= self.last_barrier and self.last_barrier >= 0:
            return                                   # a repeat (transient local) of a handled one
        if self.name not in tick.due:
            return
        if self._pending is not None:
            self.node.get_logger().error(
                f"lockstep: barrier {tick.barrier} arrived while {self._pending.barrier} is unfinished")
        self._pending = tick
        self._stage = 0
        self._wait_started = self._steady.now().nanoseconds * 1e-9
        self._logged_wait = False
        self._advance()

    def wake(self, only_if_waiting: bool = False) -> None:
        """Re-check the pending barrier (from any thread). ``only_if_waiting``: only when a barrier
        is pending (set what it waits for before calling: the check and _advance share the lock)."""
        if only_if_waiting:
            with self._lock:
                if self._pending is None:
                    return
        executor = self.node.executor
        if executor is not None:
            executor.create_task(self._advance)     # thread-safe; runs on the executor (no guard
                                                    # condition: the EventsExecutor has none)

    def _missing_inputs(self, announced: dict[str, int]) -> list[str]:
        out = []
        for gs in self.subs:
            want = announced.get(gs.topic)
            if want is not None and not gs.has(want):
                out.append(f"{gs.topic} #{want} (have #{gs.max_seq})")
        for ext in self.externals:
            key = ext.key()
            want = announced.get(key) if key else None
            if want is not None and not ext.has(want):
                out.append(f"{key} {want}")
        return out

    def _advance(self) -> None:
        with self._lock:
            tick = self._pending
            if tick is None:
                return
            t_ns = stamp_ns(tick.stamp)
            announced = dict(zip(tick.topics, (int(c) for c in tick.counts)))
            self.now_s = t_ns * 1e-9
            self.in_barrier = True
            try:
                if self._stage == 0:
                    missing = self._missing_inputs(announced)
                    if missing:
                        self._log_wait(tick, "inputs " + ", ".join(missing))
                        return
                    self._deliver(announced)
                    self._stage = 1
                if self._stage == 1:
                    self._run_timers(t_ns)
                    self._stage = 2
                if self._stage == 2:
                    waiting = self._run_calls(t_ns)
                    if waiting:
                        self._log_wait(tick, waiting)
                        return
                for hook in self.end_hooks:
                    hook(self.now_s)
            finally:
                self.in_barrier = False
            self.last_barrier = int(tick.barrier)
            self._pending = None
            self._publish_ready(registering=False, barrier=int(tick.barrier), t_ns=t_ns)

    def _log_wait(self, tick, what: str) -> None:
        waited = self._steady.now().nanoseconds * 1e-9 - self._wait_started
        if waited > STALL_LOG_WALL_S and not self._logged_wait:
            self._logged_wait = True
            self.node.get_logger().warning(
                f"lockstep: barrier {tick.barrier} (t = {stamp_ns(tick.stamp) * 1e-9:.2f} s) has waited "
                f"{waited:.0f} s for {what}")

    def _deliver(self, announced: dict[str, int]) -> None:
        for ext in self.externals:
            key = ext.key()
            if key and key in announced:
                ext.deliver(announced[key])
        for gs in self.subs:
            want = announced.get(gs.topic)
            if want is None:
                continue
            for msg in gs.take(want):
                gs.callback(msg)

    def _run_timers(self, t_ns: int) -> None:
        for timer in list(self.timers):
            if timer.next_due_ns is None:
                timer.next_due_ns = first_multiple_after(t_ns, timer.timer_period_ns)
                continue
            if timer.is_canceled() or timer.next_due_ns > t_ns + EPS_NS:
                continue
            timer.next_due_ns = first_multiple_after(t_ns, timer.timer_period_ns)
            timer.callback()

    def _run_calls(self, t_ns: int) -> str | None:
        """Run the calls due; the first unfinished one stops the barrier (its description)."""
        while True:
            with self._lock:
                due = sorted((c for c in self.calls if c.t_ns <= t_ns + EPS_NS), key=lambda c: (c.t_ns, c.order))
            if not due:
                return None
            call = due[0]
            if call.fn() is False:
                return f"a pending call due at {call.t_ns * 1e-9:.2f} s ({getattr(call.fn, '__name__', 'call')})"
            with self._lock:
                self.calls.remove(call)

    def next_due_ns(self) -> int | None:
        times = [t.next_due_ns for t in self.timers if not t.is_canceled() and t.next_due_ns is not None]
        times += [c.t_ns for c in self.calls]
        if any(t.next_due_ns is None and not t.is_canceled() for t in self.timers):
            return 0
        return min(times) if times else None

    def _publish_ready(self, *, registering: bool, barrier: int, t_ns: int) -> None:
        from .timeutil import from_ns
        r = self._Ready()
        r.node = self.name
        r.registering = registering
        r.barrier = barrier
        r.done = from_ns(t_ns)
        nd = self.next_due_ns()
        r.has_next_due = nd is not None
        r.next_due = from_ns(nd if nd is not None else 0)
        r.wake_topics = list(self.wake_topics)
        for p in self.publishers:
            r.topics.append(p.topic)
            r.counts.append(p.count)
        for key, value in self.extra_outputs().items():
            r.topics.append(key)
            r.counts.append(int(value))
        self._ready_pub.publish(r)

    def extra_outputs(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for fn in self.output_hooks:
            out.update(fn())
        return out


def drop_parameter_services(node: Node) -> None:
    """In lockstep a node's parameters are fixed for the run (a change mid-mission would land at a
    machine-dependent moment): its six parameter services go. Every entity in a node's wait set
    costs every executor wait."""
    prefix = node.get_fully_qualified_name().strip("/") + "/"
    names = {prefix + n for n in ("describe_parameters", "get_parameter_types", "get_parameters",
                                  "list_parameters", "set_parameters", "set_parameters_atomically")}
    for srv in list(node.services):
        if srv.srv_name.lstrip("/") in names:         # rclpy keeps the name relative ("node/get_...")
            node.destroy_service(srv)
    drop_event_handlers(node, node._parameter_event_publisher)


def drop_event_handlers(node: Node, entity) -> None:
    """Remove the default QoS-event handlers rclpy made for a publisher or subscription created
    without ``event_callbacks`` (``Node.__init__``'s parameter-event publisher): each is a waitable
    every executor wait builds into its wait set."""
    if entity is None:
        return
    for handler in list(entity.event_handlers):
        node.remove_waitable(handler)
        handler.destroy()
    entity.event_handlers = []


def gate_registration(msg_type, node_name: str):
    """The LockstepReady by which a gate (the orchestrator) releases the start."""
    r = msg_type()
    r.node = node_name
    r.registering = True
    return r


class LockstepNode(Node):
    """An rclpy Node that takes part in lockstep time when its ``lockstep`` parameter is true.

    Node code stays as it is: ``create_subscription`` (messages held until a barrier announces
    them), ``create_publisher`` (counted), ``create_timer`` without an explicit clock (a periodic
    task at barriers) and ``asv_common.timeutil.now_sec`` (the barrier's sim time) change their
    behaviour in lockstep only. Subscriptions, publishers and timers made inside
    ``Node.__init__`` (clock, parameter events) are never gated.
    """

    def __init__(self, node_name: str, **kwargs) -> None:
        self._lockstep: _Participant | None = None
        super().__init__(node_name, **kwargs)
        enabled = self.declare_parameter("lockstep", False, ParameterDescriptor(
            description="take part in lockstep time (run_all.py --lockstep; asv_common.lockstep)",
            read_only=True)).value
        if enabled:
            from asv_uav_msgs.msg import LockstepReady, LockstepTick
            self._drop_parameter_services()
            self._lockstep = _Participant(self, (LockstepTick, LockstepReady))

    def _drop_parameter_services(self) -> None:
        drop_parameter_services(self)

    # --- queries ------------------------------------------------------------------------------
    @property
    def lockstep(self) -> bool:
        return getattr(self, "_lockstep", None) is not None

    def lockstep_time(self) -> float | None:
        """The sim time of the barrier being (or last) handled; None outside lockstep or before the first."""
        ls = getattr(self, "_lockstep", None)
        return None if ls is None else ls.now_s

    # --- lockstep-only API ----------------------------------------------------------------------
    def call_at(self, t_s: float, fn: Callable[[], bool | None]) -> None:
        """Lockstep: run ``fn`` at the first barrier at or after sim time t_s; while it returns
        False the barrier waits (call lockstep_wake() when it may be done)."""
        self._require().call_at(t_s, fn)

    def lockstep_wake(self, only_if_waiting: bool = False) -> None:
        """Thread-safe: re-check a barrier that waits (an input or a call may be ready now)."""
        if self.lockstep:
            self._lockstep.wake(only_if_waiting)

    def lockstep_add_input(self, ext: ExternalInput) -> None:
        self._require().externals.append(ext)

    def lockstep_set_wake_topics(self, topics: Iterable[str]) -> None:
        self._require().wake_topics = tuple(topics)

    def lockstep_on_barrier_end(self, fn: Callable[[float], None]) -> None:
        """``fn(t_s)`` runs at the end of every barrier this node handles, before its answer."""
        self._require().end_hooks.append(fn)

    def lockstep_add_outputs(self, fn: Callable[[], dict[str, int]]) -> None:
        """``fn()`` -> extra announcements (key -> count) sent with every answer."""
        self._require().output_hooks.append(fn)

    def lockstep_hold_registration(self, ready: Callable[[], bool]) -> None:
        """Register (and so let the mission start) only once ``ready()`` is true."""
        self._require()._hold_registration = ready

    def _require(self) -> _Participant:
        if not self.lockstep:
            raise RuntimeError(f"{self.get_name()}: not in lockstep (lockstep:=false)")
        return self._lockstep

    # --- gated construction -------------------------------------------------------------------
    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        ls = getattr(self, "_lockstep", None)
        if ls is None or _ungated(topic) or kwargs.get("raw"):
            return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)
        return ls.subscribe(msg_type, topic, callback, qos_profile, **kwargs)

    def destroy_subscription(self, subscription) -> bool:
        ls = getattr(self, "_lockstep", None)
        if ls is not None:
            ls.unsubscribe(subscription)
        return super().destroy_subscription(subscription)

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        ls = getattr(self, "_lockstep", None)
        if ls is None or _ungated(topic):
            return super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        kwargs.setdefault("event_callbacks", no_event_callbacks("pub"))
        return ls.publisher(super().create_publisher(msg_type, topic, gated_qos(qos_profile), **kwargs))

    def destroy_publisher(self, publisher) -> bool:
        real = getattr(publisher, "_publisher", publisher)
        ls = getattr(self, "_lockstep", None)
        if ls is not None:
            ls.publishers = [p for p in ls.publishers if p is not publisher]
        return super().destroy_publisher(real)

    def create_timer(self, timer_period_sec, callback, callback_group=None, clock=None, autostart=True):
        ls = getattr(self, "_lockstep", None)
        if ls is None or clock is not None:
            return super().create_timer(timer_period_sec, callback, callback_group, clock, autostart)
        if not (math.isfinite(timer_period_sec) and timer_period_sec > 0.0):
            raise ValueError(f"timer period must be > 0, got {timer_period_sec}")
        t = ls.timer(timer_period_sec, callback)
        if not autostart:
            t.cancel()
        return t

    def destroy_timer(self, timer) -> bool:
        if isinstance(timer, LockstepTimer):
            timer.destroy()
            return True
        return super().destroy_timer(timer)
