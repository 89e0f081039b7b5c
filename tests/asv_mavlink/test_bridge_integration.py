"""The MAVLink bridge against the simulator's autopilot, both as real processes on a private domain.

Ground truth: the scenario (start pose, uniform current) and the simulator's /sim/odom.
"""
from __future__ import annotations

import math
import socket

import pytest
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger

from asv_common import qos
from asv_common.timeutil import to_sec
from asv_common.frames import body_to_world, quaternion_to_yaw, wrap_pi
from asv_world.scenario import load_scenario
from asv_uav_msgs.msg import VehicleState
from rostest_helpers import REPO

SCENARIO = REPO / "bringup" / "scenarios" / "uniform_0p10.yaml"
CONFIG = REPO / "bringup" / "config" / "mavlink_bridge.yaml"
RTF = 4.0
SC = load_scenario(SCENARIO)
START_XY, START_YAW = SC.start_xy, SC.start_yaw_rad            # (1, 1), 0 = east
CURRENT_ENU = tuple(float(c) for c in SC.flow.velocity(START_XY, 0.0).reshape(-1)[:2])  # (0, 0.1)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def yaw_of(odom: Odometry) -> float:
    q = odom.pose.pose.orientation
    return quaternion_to_yaw(q.x, q.y, q.z, q.w)


def ground_velocity(odom: Odometry) -> tuple[float, float]:
    t = odom.twist.twist.linear
    return body_to_world(yaw_of(odom), t.x, t.y)


class Probe:
    """The test's view: latest /asv/state and /asv/odom, /sim/odom history, a cmd_vel publisher."""

    def __init__(self, ros) -> None:
        self.ros = ros
        node = ros.node
        node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])  # stamps in sim time
        self.state: VehicleState | None = None
        self.odom: Odometry | None = None
        self.odom_count = 0
        self.truth: list[tuple[float, float, float, float]] = []   # (t, x, y, yaw)
        node.create_subscription(VehicleState, "/asv/state", self._on_state, qos.STATE)
        node.create_subscription(Odometry, "/asv/odom", self._on_odom, qos.STATE)
        node.create_subscription(Odometry, "/sim/odom", self._on_truth, qos.STATE)
        from diagnostic_msgs.msg import DiagnosticArray
        self.link_diag: list = []                  # the bridge's /diagnostics link lines, in order
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self.link_diag.extend(
            st for st in m.status if st.name == "mavlink_bridge: link"), qos.STATE)
        self.pub = node.create_publisher(TwistStamped, "/asv/cmd_vel", qos.COMMAND)
        self.arm = node.create_client(SetBool, "/asv/arm")
        self.guided = node.create_client(Trigger, "/asv/set_guided")
        self.hold = node.create_client(Trigger, "/asv/hold")

    def _on_state(self, m):
        self.state = m

    def _on_odom(self, m):
        self.odom = m
        self.odom_count += 1

    def _on_truth(self, m):
        p = m.pose.pose
        self.truth.append((to_sec(m.header.stamp), p.position.x, p.position.y, yaw_of(m)))
        del self.truth[:-400]

    def truth_gap(self, odom: Odometry) -> tuple[float, float]:
        """(distance from the odometry to the nearest /sim/odom sample, yaw difference there).

        Nearest in space, not in time: the MAVLink path and /clock have their own latencies."""
        p = odom.pose.pose.position
        t, tx, ty, tyaw = min(self.truth, key=lambda s: math.hypot(p.x - s[1], p.y - s[2]))
        return math.hypot(p.x - tx, p.y - ty), abs(wrap_pi(yaw_of(odom) - tyaw))

    def on_truth(self, odom: Odometry | None = None, tol_m: float = 0.1, tol_rad: float = 0.05) -> bool:
        d, dyaw = self.truth_gap(odom or self.odom)
        return d < tol_m and dyaw < tol_rad

    def wait_on_truth(self, odom: Odometry, what: str) -> None:
        """This odometry sample lies on the simulator's trajectory (its truth may still be in flight)."""
        try:
            self.ros.wait_for(lambda: self.on_truth(odom), 20.0, what)
        except AssertionError:
            d, dyaw = self.truth_gap(odom)
            raise AssertionError(f"{what}: odometry {d:.3f} m / {dyaw:.3f} rad off the truth") from None

    def ready(self) -> bool:
        s = self.state
        sim_clock = self.ros.node.get_clock().now().nanoseconds > 0     # our stamps are sim time
        return (s is not None and s.connected and s.armed and s.mode == "GUIDED"
                and self.odom is not None and bool(self.truth) and sim_clock)

    def send(self, vx: float, wz: float, frame: str = "base_link") -> None:
        m = TwistStamped()
        m.header.stamp = self.ros.node.get_clock().now().to_msg()
        m.header.frame_id = frame
        m.twist.linear.x = vx
        m.twist.angular.z = wz
        self.pub.publish(m)

    def drive_until(self, vx: float, wz: float, cond, timeout_s: float, what: str, frame="base_link"):
        """Publish the command at the harness' spin rate (~20 Hz) until cond() holds."""
        def step():
            self.send(vx, wz, frame)
            return cond()
        self.ros.wait_for(step, timeout_s, what)

    def call(self, client, request, what: str):
        assert client.wait_for_service(timeout_sec=10.0), f"{what}: service not available"
        fut = client.call_async(request)
        self.ros.wait_for(fut.done, 15.0, what)
        return fut.result()


def start_sim(ros, port):
    return ros.start("asv_sim.sim_node", name="sim_node",
                     params={"scenario_path": str(SCENARIO), "rtf": RTF, "mavlink_port": port})


def start_bridge(ros, port, **extra):
    return ros.start("asv_mavlink.bridge_node", name="mavlink_bridge", params_file=CONFIG,
                     params={"connection": f"tcp:127.0.0.1:{port}", "auto_arm": True,
                             "use_sim_time": True, **extra})


def test_drive_turn_stop_and_mode_services(ros):
    port = free_port()
    start_sim(ros, port)
    start_bridge(ros, port)
    probe = Probe(ros)
    ros.wait_for(probe.ready, 90.0, "bridge connected, auto GUIDED + armed, odometry")

    # the bridge's odometry is the simulator's truth seen through NED/ENU twice
    o0 = probe.odom
    assert o0.header.frame_id == "map" and o0.child_frame_id == "base_link"
    yaw0 = yaw_of(o0)
    assert abs(wrap_pi(yaw0 - START_YAW)) < 0.05                   # scenario: yaw_deg 0 = east
    x0, y0 = o0.pose.pose.position.x, o0.pose.pose.position.y
    t_now = ros.node.get_clock().now().nanoseconds * 1e-9   # sim time (the odometry is older)
    # idle or holding so far: drifted with the (northward) current at most since the start
    assert x0 == pytest.approx(START_XY[0], abs=0.05)
    assert START_XY[1] - 0.02 < y0 < START_XY[1] + CURRENT_ENU[1] * t_now + 0.05
    ros.wait_for(probe.on_truth, 30.0, "odometry on the /sim/odom trajectory")

    # forward 0.5 m/s: moves along its heading (east), the current adds 0.1 m/s to the left
    probe.drive_until(0.5, 0.0, lambda: math.hypot(probe.odom.pose.pose.position.x - x0,
                                                   probe.odom.pose.pose.position.y - y0) > 1.2,
                      60.0, "1.2 m forward")
    o = probe.odom
    assert o.pose.pose.position.x - x0 > 1.0                        # east
    vx, vy = ground_velocity(o)                                     # through the water: along the heading
    assert math.atan2(vy - CURRENT_ENU[1], vx - CURRENT_ENU[0]) == pytest.approx(yaw0, abs=0.1)
    assert o.twist.twist.linear.x == pytest.approx(0.5, abs=0.08)   # surge, body FLU
    assert o.twist.twist.linear.y == pytest.approx(CURRENT_ENU[1], abs=0.05)  # current: to the left
    assert abs(wrap_pi(yaw_of(o) - yaw0)) < 0.1
    probe.wait_on_truth(o, "odometry driving straight")

    # turning left (wz > 0, CCW): the yaw in map ENU increases
    yaw_a = yaw_of(probe.odom)
    turned = []                               # signed yaw change, unwrapped odometry sample by sample

    def turned_left():
        turned.append(wrap_pi(yaw_of(probe.odom) - yaw_a))
        return turned[-1] > 0.6 or turned[-1] < -0.3
    probe.drive_until(0.3, 0.3, turned_left, 60.0, "a 0.6 rad turn")
    assert turned[-1] > 0.6, f"turned right: {turned[-1]:.2f} rad"
    assert probe.odom.twist.twist.angular.z > 0.1
    probe.wait_on_truth(probe.odom, "odometry turning")

    # invalid commands (NaN, wrong frame) are rejected: no more sends, GUID_TIMEOUT stops the boat
    sent = probe.state.commands_sent
    assert sent > 0
    bad = iter(range(10**9))

    def bad_command_then(cond):
        def step():
            if next(bad) % 2:
                probe.send(math.nan, 0.0)
            else:
                probe.send(0.5, 0.0, frame="map")
            return cond()
        return step

    def stopped():   # through the water: ground velocity minus the known current
        vx, vy = ground_velocity(probe.odom)
        return math.hypot(vx - CURRENT_ENU[0], vy - CURRENT_ENU[1]) < 0.05
    ros.wait_for(bad_command_then(stopped), 60.0, "speed through the water ~0 after GUID_TIMEOUT")
    settled = probe.state.commands_sent
    assert settled - sent <= 10                                     # at most cmd_timeout_s of re-sends
    ros.wait_for(bad_command_then(lambda: probe.state.heartbeat_age_s < 0.3), 30.0, "a fresh state")
    assert probe.state.commands_sent == settled

    # services: HOLD, GUIDED, disarm, arm -- each acknowledged and seen in the heartbeat
    r = probe.call(probe.hold, Trigger.Request(), "/asv/hold")
    assert r.success, r.message
    ros.wait_for(lambda: probe.state.mode == "HOLD", 30.0, "mode HOLD")
    r = probe.call(probe.guided, Trigger.Request(), "/asv/set_guided")
    assert r.success, r.message
    ros.wait_for(lambda: probe.state.mode == "GUIDED", 30.0, "mode GUIDED")
    r = probe.call(probe.arm, SetBool.Request(data=False), "/asv/arm false")
    assert r.success, r.message
    ros.wait_for(lambda: not probe.state.armed, 30.0, "disarmed")
    assert probe.state.mode == "GUIDED" and probe.state.connected   # auto_arm leaves it alone now
    r = probe.call(probe.arm, SetBool.Request(data=True), "/asv/arm true")
    assert r.success, r.message
    ros.wait_for(lambda: probe.state.armed, 30.0, "armed again")


def test_link_loss_and_automatic_reconnect(ros):
    port = free_port()
    sim = start_sim(ros, port)
    bridge = start_bridge(ros, port, reconnect_max_s=1.0)
    probe = Probe(ros)
    ros.wait_for(probe.ready, 90.0, "bridge connected, auto GUIDED + armed")
    reconnects = probe.state.reconnects
    assert reconnects == 0
    ok = bytes([0])
    ros.wait_for(lambda: probe.link_diag and probe.link_diag[-1].level == ok, 30.0, "/diagnostics: link OK")
    assert "armed, mode GUIDED" in probe.link_diag[-1].message

    sim.stop()
    ros.processes.remove(sim)                 # stopped on purpose: not a crash
    ros.wait_for(lambda: not probe.state.connected, 30.0, "state connected=false after the sim stopped")
    assert not probe.state.armed
    ros.wait_for(lambda: probe.link_diag[-1].level == bytes([2]), 30.0, "/diagnostics: link ERROR")
    assert "link down" in probe.link_diag[-1].message

    probe.odom_count = 0
    probe.truth.clear()
    bridge_log = bridge.log()
    start_sim(ros, port)                      # same port: the bridge reconnects by itself
    ros.wait_for(lambda: probe.state.connected and probe.odom_count > 5 and len(probe.truth) > 5, 90.0,
                 "reconnected, odometry flowing")
    assert probe.state.reconnects == reconnects + 1
    ros.wait_for(probe.on_truth, 30.0, "odometry on the new simulator's trajectory")
    # auto_arm engaged once, at the mission start: the vehicle that came back is left as it is
    assert not probe.state.armed and probe.state.mode == "MANUAL"
    assert bridge.log().count("auto_arm: requesting") == bridge_log.count("auto_arm: requesting")
    r = probe.call(probe.guided, Trigger.Request(), "/asv/set_guided")
    assert r.success, r.message
    r = probe.call(probe.arm, SetBool.Request(data=True), "/asv/arm true")
    assert r.success, r.message
    ros.wait_for(probe.ready, 30.0, "GUIDED + armed again through the services")


def test_parameters_inputs_and_services_without_a_link(ros):
    """The node in-process with nobody at its address: bad parameters and inputs are rejected,
    the services answer at once, the state says disconnected."""
    from asv_mavlink.bridge_node import MavlinkBridgeNode
    node = MavlinkBridgeNode(context=ros.context, parameter_overrides=[
        Parameter("connection", value=f"tcp:127.0.0.1:{free_port()}"),
        Parameter("use_sim_time", value=True)])          # no /clock here: sim time stays 0 for both
    ros.executor.add_node(node)
    try:
        for name, value in (("command_mode", "position"), ("cmd_rate_hz", 5.0),
                            ("connection", "localhost"), ("link_timeout_s", float("nan"))):
            res = node.set_parameters([Parameter(name, value=value)])[0]
            assert not res.successful, (name, value)
            assert node.get_parameter(name).value != value
        assert node.set_parameters([Parameter("cmd_rate_hz", value=20.0)])[0].successful
        assert node._rate_timers["cmd_rate_hz"].timer_period_ns == 50_000_000

        probe = Probe(ros)
        ros.wait_for(lambda: probe.state is not None, 30.0, "/asv/state")
        assert not probe.state.connected and not probe.state.armed and probe.state.heartbeat_age_s == -1.0
        for client, req in ((probe.arm, SetBool.Request(data=True)), (probe.guided, Trigger.Request()),
                            (probe.hold, Trigger.Request())):
            r = probe.call(client, req, client.srv_name)
            assert not r.success and "no MAVLink link" in r.message

        def rejected(fragment):
            return any(src == "/asv/cmd_vel" and fragment in reason for src, reason in node._rejects.counts)
        ros.wait_for(lambda: probe.send(0.5, 0.0, frame="map") or rejected("frame_id 'map'"), 30.0,
                     "wrong-frame command rejected")
        ros.wait_for(lambda: probe.send(math.inf, 0.0) or rejected("non-finite"), 30.0,
                     "non-finite command rejected")
        assert node._cmd is None                         # nothing accepted, nothing to send
    finally:
        ros.executor.remove_node(node)
        node.destroy_node()
