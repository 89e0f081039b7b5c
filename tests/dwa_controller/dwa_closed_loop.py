"""Closed-loop harness for the DWA tests: the controller core (LocalController: the node's whole
cycle) drives the simulator's vessel model (asv_sim.vessel: dynamics + the autopilot's inner speed
/ yaw-rate loops) in a current, with moving obstacles on straight lines. Pure numpy, no ROS."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from asv_sim.vessel import Vessel, VesselParams, VesselState
from dwa_controller.controller import (MODE_DWA, ControllerConfig, ControllerInputs, LocalController, NodeSettings,
                                       OdomSample, Stamped)
from dwa_controller.critics import CRITIC_TYPES, ObstacleSet
from dwa_controller.dwa import DwaSettings
from dwa_controller.give_way import GiveWaySettings
from dwa_controller.segments import PlanInput, SegmentSettings


@dataclass
class MovingDisc:
    xy: tuple[float, float]
    vel: tuple[float, float]
    radius_m: float

    def at(self, t_s: float) -> np.ndarray:
        return np.asarray(self.xy) + t_s * np.asarray(self.vel)


@dataclass
class LoopResult:
    xy: np.ndarray                    # (N, 2) boat positions at every control cycle
    t_s: np.ndarray                   # (N,)
    cmd: np.ndarray                   # (N, 2) commanded (v, w)
    reached: bool                     # the segment manager finished the plan
    t_reached_s: float
    min_obstacle_gap_m: float         # smallest centre distance minus (hull + obstacle radius)
    blocked_cycles: int
    give_way_cycles: int = 0          # cycles the controller gave way to a moving obstacle
    heading: np.ndarray = field(default_factory=lambda: np.zeros(0))


def run_closed_loop(path_xy, *, start_yaw: float = 0.0, start_speed_mps: float = 0.0,
                    start_yaw_rate_radps: float = 0.0, settings: DwaSettings = DwaSettings(),
                    critics=None, seg_settings: SegmentSettings = SegmentSettings(),
                    give_way: GiveWaySettings = GiveWaySettings(),
                    distance_field=None, obstacles: list[MovingDisc] = (),
                    current: Callable[[np.ndarray], np.ndarray] | np.ndarray | None = None,
                    true_current: Callable[[np.ndarray], np.ndarray] | np.ndarray | None = "same",
                    duration_s: float = 60.0, control_dt_s: float = 0.1, sim_dt_s: float = 0.05,
                    odom_cutoff_s: float | None = None, odom_timeout_s: float = 0.5) -> LoopResult:
    """Drive from path_xy[0] along path_xy to its last point (one final segment), starting with
    the given heading, surge and yaw rate. critics: a list
    of critics (their settings are used) or None for the defaults; without a distance field the
    controller runs without a water map (require_map off)."""
    path_xy = np.asarray(path_xy, dtype=float)
    if isinstance(true_current, str):
        true_current = current
    truth = (lambda xy: np.zeros(2)) if true_current is None else \
        (true_current if callable(true_current) else (lambda xy, c=np.asarray(true_current): c))
    node = NodeSettings(odom_timeout_s=odom_timeout_s, require_map=distance_field is not None)
    crit = {} if critics is None else {c.name: c.settings for c in critics}
    assert set(crit) <= set(CRITIC_TYPES), crit
    ctl = LocalController(ControllerConfig(node=node, dwa=settings, segments=seg_settings, give_way=give_way,
                                           critics=crit))
    plan = Stamped(0.0, PlanInput.from_path(1, path_xy))
    vessel = Vessel(VesselParams(max_speed_mps=settings.max_speed_mps, max_accel_mps2=settings.max_accel_mps2,
                                 max_yaw_rate_radps=settings.max_yaw_rate_radps,
                                 max_yaw_accel_radps2=settings.max_yaw_accel_radps2,
                                 hull_radius_m=settings.hull_radius_m),
                    VesselState(x=float(path_xy[0, 0]), y=float(path_xy[0, 1]), yaw=start_yaw, u=start_speed_mps,
                                r=start_yaw_rate_radps))
    n_sub = max(1, int(round(control_dt_s / sim_dt_s)))
    xs, ts, cmds, hs = [], [], [], []
    min_gap = math.inf
    blocked = gave_way = 0
    reached, t_reached = False, math.nan
    odom = None
    t = 0.0
    while t < duration_s:
        s = vessel.state
        if odom_cutoff_s is None or t < odom_cutoff_s:
            # odometry over ground (base_link FLU): the vessel's velocity through the water plus the current
            c, sn = math.cos(s.yaw), math.sin(s.yaw)
            cur = np.asarray(truth(np.array([s.x, s.y])), dtype=float).reshape(2)
            gx, gy = c * s.u - sn * s.v + cur[0], sn * s.u + c * s.v + cur[1]
            odom = OdomSample(t, s.x, s.y, s.yaw, c * gx + sn * gy, -sn * gx + c * gy, s.r)
        obs = ObstacleSet(np.array([o.at(t) for o in obstacles]).reshape(-1, 2),
                          np.array([o.vel for o in obstacles], dtype=float).reshape(-1, 2),
                          np.array([o.radius_m for o in obstacles], dtype=float))
        out = ctl.step(ControllerInputs(now_s=t, odom=odom, plan=plan, distance_field=distance_field,
                                        obstacles=Stamped(t, obs), current=Stamped(t, current)))
        if out.status is not None and out.status.finished and not reached:
            reached, t_reached = True, t
        blocked += int(out.mode == MODE_DWA and out.dwa.blocked)
        gave_way += int(out.give_way is not None)
        cmd = (out.v_mps, out.w_radps)
        xs.append((s.x, s.y))
        ts.append(t)
        cmds.append(cmd)
        hs.append(s.yaw)
        for _ in range(n_sub):
            c = truth(np.array([vessel.state.x, vessel.state.y]))
            vessel.step_velocity_setpoint(cmd[0], cmd[1], c, sim_dt_s)
            t += sim_dt_s
            for o in obstacles:
                gap = math.hypot(*(np.array([vessel.state.x, vessel.state.y]) - o.at(t))) \
                    - o.radius_m - settings.hull_radius_m
                min_gap = min(min_gap, gap)
        if reached and odom_cutoff_s is None and t - t_reached > 2.0:
            break
    return LoopResult(np.array(xs), np.array(ts), np.array(cmds), reached, t_reached, min_gap, blocked,
                      gave_way, np.array(hs))
