"""The dwa_controller node as a real process: the test publishes /clock, a water map, a cleaning
plan and the boat's odometry (a kinematic boat driven by the node's own /asv/cmd_vel) and checks
that the node steers the boat to the first key node, stops it when the odometry stops or turns
NaN, drives again on valid odometry and moves to the next segment on a bin-sensor event."""
from __future__ import annotations

import math
from pathlib import Path as FsPath

import pytest
from geometry_msgs.msg import Point32, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock

from asv_common import qos
from asv_common.timeutil import from_sec, to_sec
from asv_uav_msgs.msg import (CleaningPlan, CleaningTarget, DwaEvaluation, FloaterCollected,
                              ReplanRequest, WaterMap)

REPO = FsPath(__file__).resolve().parents[2]
DT = 0.05                        # sim step per harness tick [s] (wall tick 50 ms: real time)
START = (1.0, 1.0, math.pi / 2)  # facing north; the first key node lies east
KEY = (5.0, 1.0)


class KinematicBoat:
    """Unicycle with acceleration limits, commanded by the node (FLU: v forward, w CCW)."""

    def __init__(self) -> None:
        self.x, self.y, self.yaw = START
        self.v = self.w = 0.0
        self.cmd = (0.0, 0.0)

    def step(self, dt: float) -> None:
        dv = max(-0.8 * dt, min(0.8 * dt, self.cmd[0] - self.v))
        dw = max(-2.0 * dt, min(2.0 * dt, self.cmd[1] - self.w))
        self.v += dv
        self.w += dw
        self.yaw += self.w * dt
        self.x += self.v * math.cos(self.yaw) * dt
        self.y += self.v * math.sin(self.yaw) * dt


def polygon(pts):
    from geometry_msgs.msg import Polygon
    return Polygon(points=[Point32(x=float(x), y=float(y), z=0.0) for x, y in pts])


def make_plan(stamp) -> CleaningPlan:
    m = CleaningPlan()
    m.header.stamp = stamp
    m.header.frame_id = "map"
    m.plan_id = 1
    m.planner = "improved"
    pts = [(1.0, 1.0), (3.0, 1.0), KEY, (5.0, 4.0), (8.0, 4.0)]
    m.path.header = m.header
    for x, y in pts:
        ps = PoseStamped()
        ps.header = m.header
        ps.pose.position.x, ps.pose.position.y = x, y
        ps.pose.orientation.w = 1.0
        m.path.poses.append(ps)
    t = CleaningTarget(track_id=5, status=CleaningTarget.STATUS_PLANNED)
    t.intercept.x, t.intercept.y = KEY
    m.targets = [t]
    m.final_target.x, m.final_target.y = 8.0, 4.0
    m.key_node_indices = [2, 4]
    return m


@pytest.mark.integration
def test_node_steers_to_the_first_key_node_and_stops_on_stale_odometry(ros):
    node = ros.node
    boat = KinematicBoat()
    sim = {"t": 0.0, "odom": True, "nan": False}
    cmds: list[tuple[float, float, float, str]] = []
    evals: list[DwaEvaluation] = []

    pub_clock = node.create_publisher(Clock, "/clock", qos.CLOCK)
    pub_odom = node.create_publisher(Odometry, "/asv/odom", qos.STATE)
    pub_map = node.create_publisher(WaterMap, "/uav/water_map", qos.LATCHED)
    pub_plan = node.create_publisher(CleaningPlan, "/planner/plan", qos.LATCHED)
    pub_path = node.create_publisher(Path, "/planner/path", qos.LATCHED)

    def on_cmd(m: TwistStamped) -> None:
        cmds.append((to_sec(m.header.stamp), m.twist.linear.x, m.twist.angular.z, m.header.frame_id))
        boat.cmd = (m.twist.linear.x, m.twist.angular.z)

    node.create_subscription(TwistStamped, "/asv/cmd_vel", on_cmd, qos.COMMAND)
    node.create_subscription(DwaEvaluation, "/dwa/evaluation", evals.append, qos.SENSOR)
    replans: list[ReplanRequest] = []
    node.create_subscription(ReplanRequest, "/dwa/replan_request", replans.append, qos.COMMAND)
    pub_collected = node.create_publisher(FloaterCollected, "/asv/collected", qos.STATE)

    def tick() -> None:
        sim["t"] += DT
        boat.step(DT)
        stamp = from_sec(sim["t"])
        pub_clock.publish(Clock(clock=stamp))
        if sim["odom"]:
            o = Odometry()
            o.header.stamp = stamp
            o.header.frame_id = "map"
            o.child_frame_id = "base_link"
            o.pose.pose.position.x, o.pose.pose.position.y = (math.nan if sim["nan"] else boat.x), boat.y
            o.pose.pose.orientation.z = math.sin(boat.yaw / 2)
            o.pose.pose.orientation.w = math.cos(boat.yaw / 2)
            o.twist.twist.linear.x = boat.v
            o.twist.twist.angular.z = boat.w
            pub_odom.publish(o)

    node.create_timer(DT, tick)

    wm = WaterMap()
    wm.header.frame_id = "map"
    wm.boundary = polygon([(0, 0), (10, 0), (10, 10), (0, 10)])
    wm.obstacles = [polygon([(6.5, 6.5), (8.0, 6.5), (8.0, 8.0), (6.5, 8.0)])]
    wm.obstacle_names = ["reef"]
    pub_map.publish(wm)
    ODOM_TIMEOUT_S = 0.5  # noqa: N806
    plan = make_plan(from_sec(0.0))
    pub_plan.publish(plan)
    pub_path.publish(plan.path)

    ros.start("dwa_controller.node", name="dwa_controller",
              params_file=REPO / "bringup" / "config" / "dwa_controller.yaml",
              params={"use_sim_time": True, "max_speed_mps": 0.8, "max_accel_mps2": 0.8,
                      "hull_radius_m": 0.25, "arrive_radius_m": 0.4, "odom_timeout_s": ODOM_TIMEOUT_S})

    def dist_to_key() -> float:
        return math.hypot(boat.x - KEY[0], boat.y - KEY[1])

    d0 = math.hypot(START[0] - KEY[0], START[1] - KEY[1])
    ros.wait_for(lambda: any(abs(c[2]) > 0.05 or c[1] > 0.05 for c in cmds), 40.0, "a non-zero /asv/cmd_vel")
    assert all(c[3] == "base_link" for c in cmds)
    first = next(c for c in cmds if abs(c[2]) > 0.05 or c[1] > 0.05)
    assert first[2] < 0.0, f"first command {first}: the key node is to the right (clockwise)"

    ros.wait_for(lambda: dist_to_key() < d0 - 2.0, 40.0, "the boat closing on the first key node")
    assert abs(math.remainder(boat.yaw, 2 * math.pi)) < 0.6, f"heading {boat.yaw} is not roughly east"
    assert abs(boat.y - 1.0) < 1.0

    ros.wait_for(lambda: len(evals) > 0, 10.0, "/dwa/evaluation")
    ev = evals[-1]
    assert list(ev.critic_names) == ["heading", "reef", "obstacles", "path", "velocity", "apf",
                                     "progress", "twirling"]
    # 11 x 21 window samples, each as a held turn and as a constant arc
    assert len(ev.samples) == 2 * 11 * 21 and 0 <= ev.best_index < len(ev.samples)
    assert ev.samples[ev.best_index].valid
    assert len(ev.samples[0].critic_costs) == len(ev.critic_names)
    assert (ev.segment_target.x, ev.segment_target.y) == KEY and ev.segment_index == 0

    # stop the odometry: within odom_timeout_s the commands go to zero and stay there
    sim["odom"] = False
    t_stop = sim["t"]
    late = lambda: [c for c in cmds if c[0] > t_stop + ODOM_TIMEOUT_S + 0.1]  # noqa: E731
    ros.wait_for(lambda: len(late()) >= 10, 20.0, "commands after the odometry stopped")
    assert all(c[1] == 0.0 and c[2] == 0.0 for c in late()), late()[:5]

    # odometry back, but with a NaN pose: still zero; then valid again: it drives again
    sim["odom"], sim["nan"] = True, True
    t_nan = sim["t"]
    ros.wait_for(lambda: len([c for c in cmds if c[0] > t_nan + 0.3]) >= 5, 20.0, "commands on NaN odometry")
    assert all(c[1] == 0.0 and c[2] == 0.0 for c in cmds if c[0] > t_nan + 0.3)
    sim["nan"] = False
    t_ok = sim["t"]
    ros.wait_for(lambda: any(c[0] > t_ok and c[1] > 0.05 for c in cmds), 20.0, "driving on valid odometry again")

    # the bin sensor reports a floater collected at the first key node: segment 0 is done
    ev_count = len(evals)
    fc = FloaterCollected()
    fc.header.stamp = from_sec(sim["t"])
    fc.header.frame_id = "map"
    fc.position.x, fc.position.y = KEY
    fc.count = 1
    pub_collected.publish(fc)
    ros.wait_for(lambda: any(r.reason == ReplanRequest.REASON_SEGMENT_DONE for r in replans), 20.0,
                 "a SEGMENT_DONE replan request")
    ros.wait_for(lambda: any(e.segment_index == 1 for e in evals[ev_count:]), 20.0, "segment 1 in /dwa/evaluation")
    ev = next(e for e in evals[ev_count:] if e.segment_index == 1)
    assert (ev.segment_target.x, ev.segment_target.y) == (8.0, 4.0)


@pytest.mark.parametrize("sec,nanosec,expected", [(0, 0, None), (12, 500_000_000, 12.5), (0, 1, 1e-9)])
def test_a_targets_not_before_stamp_becomes_a_time_or_none(sec, nanosec, expected):
    from builtin_interfaces.msg import Time
    from dwa_controller.node import _not_before
    t = CleaningTarget(track_id=5, status=CleaningTarget.STATUS_PLANNED, not_before=Time(sec=sec, nanosec=nanosec))
    assert _not_before(t) == (None if expected is None else pytest.approx(expected))
