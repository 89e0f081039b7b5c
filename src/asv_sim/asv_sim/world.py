"""World truth of a scenario (pure numpy): the boat, floaters, moving obstacles, reefs, mission.

One :meth:`World.step` advances a fixed physics step ``dt_s`` (default ``scenario.dt_s``):

1. the boat (:class:`~asv_sim.vessel.Vessel`) moves under the held command in the current at its
   position (``set_command(u_ref, r_ref)`` = the autopilot's velocity setpoint, ``None`` = unpowered);
2. active floaters are advected by the true flow (``FlowModel.advect_rk4``) plus a seeded random
   walk of ``scenario.floater_random_walk_std`` m/sqrt(s);
3. moving obstacles move (straight mode bounces off the area bounds, waypoint mode loops);
4. a floater within ``capture_radius_m`` of the boat centre is COLLECTED (once); an active floater
   outside the area or inside a reef is LOST (stranded), never collected later;
5. the hull disc (``hull_radius_m``) is checked against every reef polygon (vectorised distance
   to the polygon edges + crossing-number inside test) and every obstacle disc; each contact
   episode (per reef / per obstacle) counts one collision; min clearances are tracked
   (negative = overlap). Contacts are counted, not resolved: reefs and obstacles do not stop
   the boat (an evaluation sim: any contact is a failure to report, never hidden);
6. mission: segment targets are reached in order (within ``arrive_radius_m``); the mission is
   COMPLETED when the last segment's target is reached with no floater remaining; TIMEOUT at
   ``timeout_s``. Once ended, :meth:`World.mission` returns the frozen end-of-mission snapshot.

Every frame is map ENU [m], times are sim seconds since the mission start.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from asv_common.status import MissionState, TrackStatus

from asv_world.scenario import Scenario
from .vessel import Vessel, VesselParams, VesselState

# floater status in the world: asv_uav_msgs/FloaterTrack's numbers (an active floater is CONFIRMED)
ACTIVE, COLLECTED, LOST = TrackStatus.CONFIRMED, TrackStatus.COLLECTED, TrackStatus.LOST
# mission state: asv_uav_msgs/MissionStatus's numbers
STARTING, RUNNING, COMPLETED, TIMEOUT = (MissionState.STARTING, MissionState.RUNNING, MissionState.COMPLETED,
                                         MissionState.TIMEOUT)


@dataclass(frozen=True)
class WorldEvent:
    kind: str          # "collected" | "lost" | "reef_collision" | "obstacle_collision" | "segment_reached" | "completed" | "timeout"
    t_s: float         # sim time of the event [s]
    index: int         # floater index / reef index / obstacle id / segment index (-1: none)
    xy: tuple[float, float]   # boat position (collection, collisions, mission) or floater position (lost)
    detail: str = ""   # e.g. reef name, reason of a loss


@dataclass(frozen=True)
class MissionSnapshot:
    state: int
    t_s: float
    total: int
    collected: int
    lost: int
    remaining: int
    elapsed_s: float
    distance_travelled_m: float
    collisions: int
    reef_collisions: int
    obstacle_collisions: int
    min_clearance_reef_m: float
    min_clearance_obstacle_m: float
    final_target_reached: bool
    segment_index: int


class _ReefGeometry:
    """Reef polygons prepared for fast tests: per-reef edge lists (pure Python, for the single boat
    point), flat edge arrays (numpy, for many floaters) and bounding boxes (lower bounds)."""

    def __init__(self, reefs) -> None:
        self.n = len(reefs)
        self.names = [rf.name for rf in reefs]
        self.edges = []          # per reef: [(ax, ay, dx, dy, len2), ...]
        self.bbox = np.zeros((self.n, 4))
        a, b = [], []
        for k, rf in enumerate(reefs):
            pts = [(float(x), float(y)) for x, y in rf.polygon]
            e = []
            for j, (ax, ay) in enumerate(pts):
                bx, by = pts[(j + 1) % len(pts)]
                e.append((ax, ay, bx - ax, by - ay, max((bx - ax) ** 2 + (by - ay) ** 2, 1e-18)))
            self.edges.append(e)
            arr = np.asarray(pts)
            self.bbox[k] = (arr[:, 0].min(), arr[:, 1].min(), arr[:, 0].max(), arr[:, 1].max())
            a.append(arr)
            b.append(np.roll(arr, -1, axis=0))
        self.bbox_list = [tuple(map(float, bb)) for bb in self.bbox]
        if self.n:
            self.a = np.concatenate(a)
            self.d = np.concatenate(b) - self.a
            self.starts = np.cumsum([0] + [len(q) for q in a[:-1]])
            dy = self.d[:, 1]
            self.dy_safe = np.where(np.abs(dy) > 1e-15, dy, 1e-15)

    def point_distances(self, x: float, y: float, cutoff: float = math.inf) -> list[tuple[float, bool]]:
        """(distance to the boundary, inside) of every reef for one point. A reef whose bounding
        box is at least ``cutoff`` away gets that box distance (a lower bound) and inside=False."""
        out = []
        for (x0, y0, x1, y1), edges in zip(self.bbox_list, self.edges):
            ddx = x0 - x if x < x0 else x - x1 if x > x1 else 0.0
            ddy = y0 - y if y < y0 else y - y1 if y > y1 else 0.0
            lb = math.hypot(ddx, ddy)
            if lb >= cutoff:
                out.append((lb, False))
                continue
            best = math.inf
            inside = False
            for ax, ay, dx, dy, l2 in edges:
                px, py = x - ax, y - ay
                t = (px * dx + py * dy) / l2
                t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
                ex, ey = px - t * dx, py - t * dy
                d2 = ex * ex + ey * ey
                if d2 < best:
                    best = d2
                if (ay > y) != (ay + dy > y) and x < ax + (y - ay) * dx / dy:
                    inside = not inside
            out.append((math.sqrt(best), inside))
        return out

    def inside_any(self, xy: np.ndarray) -> np.ndarray:
        """(P, 2) points -> index of the reef each is inside, -1 for none (crossing number)."""
        res = np.full(len(xy), -1, dtype=int)
        if self.n == 0 or len(xy) == 0:
            return res
        bb = self.bbox
        cand = ((xy[:, None, 0] >= bb[:, 0]) & (xy[:, None, 0] <= bb[:, 2])
                & (xy[:, None, 1] >= bb[:, 1]) & (xy[:, None, 1] <= bb[:, 3]))
        rows = np.flatnonzero(cand.any(axis=1))
        if rows.size == 0:
            return res
        p = xy[rows][:, None, :]
        py = p[..., 1]
        ay = self.a[:, 1]
        cond = (ay > py) != (ay + self.d[:, 1] > py)
        x_int = self.a[:, 0] + (py - ay) * self.d[:, 0] / self.dy_safe
        cross = (cond & (p[..., 0] < x_int)).astype(np.int32)
        inside = (np.add.reduceat(cross, self.starts, axis=1) % 2) == 1
        hit = inside.any(axis=1)
        res[rows[hit]] = np.argmax(inside[hit], axis=1)
        return res


class World:
    """The simulator's truth. Attributes are read by the sim node and tests; use step() to advance."""

    def __init__(self, scenario: Scenario, *, seed: int = 0, dt_s: float | None = None,
                 timeout_s: float | None = None, vessel_params: VesselParams | None = None) -> None:
        self.scenario = scenario
        self.dt_s = float(dt_s if dt_s else scenario.dt_s)
        if not (math.isfinite(self.dt_s) and 0.0 < self.dt_s <= 1.0):
            raise ValueError(f"dt_s: must be in (0, 1] s, got {self.dt_s}")
        self.timeout_s = float(timeout_s if timeout_s else scenario.timeout_s)
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0.0):
            raise ValueError(f"timeout_s: must be > 0, got {self.timeout_s}")
        self.rng = np.random.default_rng(seed)
        self.flow = scenario.flow
        self.area = scenario.area
        self.vessel_params = vessel_params or VesselParams.from_scenario(scenario)
        sx, sy = scenario.start_xy
        self.boat = Vessel(self.vessel_params, VesselState(x=sx, y=sy, yaw=scenario.start_yaw_rad))
        self.command: tuple[float, float] | None = None        # (u_ref m/s, r_ref rad/s) or unpowered
        self.current_at_boat = np.zeros(2)
        self.steps = 0
        self.t_s = 0.0

        self.floater_xy = np.array(scenario.floaters, dtype=float).reshape(-1, 2)
        self.floater_status = np.full(len(self.floater_xy), ACTIVE, dtype=np.int8)
        self.floater_velocity = np.zeros_like(self.floater_xy)  # ground velocity over the last step
        self.floater_event_t = np.full(len(self.floater_xy), np.nan)
        self._rw_sigma = scenario.floater_random_walk_std * math.sqrt(self.dt_s)

        obs = scenario.obstacles
        self.obstacle_ids = np.array([o.id for o in obs], dtype=int)
        self.obstacle_radius = np.array([o.radius_m for o in obs], dtype=float)
        self.obstacle_xy = np.array([o.start for o in obs], dtype=float).reshape(-1, 2)
        self.obstacle_velocity = np.zeros_like(self.obstacle_xy)
        self._obs_target = []
        for k, o in enumerate(obs):
            if o.velocity_mps is not None:
                self.obstacle_velocity[k] = o.velocity_mps
                self._obs_target.append(-1)
            else:
                at_first = math.dist(o.start, o.waypoints[0]) < 1e-9
                self._obs_target.append(1 % len(o.waypoints) if at_first else 0)

        self.reefs = _ReefGeometry(scenario.reefs)
        self._reef_contact = [False] * self.reefs.n
        self._obs_contact = [False] * len(obs)
        self._obs_radius_list = [float(o.radius_m) for o in obs]
        self.collected = 0
        self.lost = 0
        self.reef_collisions = 0
        self.obstacle_collisions = 0
        self.min_clearance_reef_m = math.inf
        self.min_clearance_obstacle_m = math.inf
        self.distance_m = 0.0
        self.segment_index = 0
        self.final_target_reached = False
        self.state = STARTING
        self._end: MissionSnapshot | None = None
        self._update_contacts([])   # clearances at t = 0

    # ------------------------------------------------------------------ inputs
    def set_command(self, u_ref_mps: float | None, r_ref_radps: float = 0.0) -> None:
        """Velocity setpoint for the boat's inner loops (through-water surge, yaw rate); None = unpowered."""
        self.command = None if u_ref_mps is None else (float(u_ref_mps), float(r_ref_radps))

    # ------------------------------------------------------------------ queries
    @property
    def total(self) -> int:
        return len(self.floater_xy)

    @property
    def remaining(self) -> int:
        return int(np.count_nonzero(self.floater_status == ACTIVE))

    @property
    def collisions(self) -> int:
        return self.reef_collisions + self.obstacle_collisions

    def boat_ground_velocity(self) -> tuple[float, float]:
        return self.boat.ground_velocity(self.current_at_boat)

    def mission(self) -> MissionSnapshot:
        if self._end is not None:
            return replace(self._end, t_s=self.t_s)
        return self._snapshot()

    def _snapshot(self) -> MissionSnapshot:
        return MissionSnapshot(
            state=self.state, t_s=self.t_s, total=self.total, collected=self.collected,
            lost=self.lost, remaining=self.remaining, elapsed_s=self.t_s,
            distance_travelled_m=self.distance_m, collisions=self.collisions,
            reef_collisions=self.reef_collisions, obstacle_collisions=self.obstacle_collisions,
            min_clearance_reef_m=self.min_clearance_reef_m,
            min_clearance_obstacle_m=self.min_clearance_obstacle_m,
            final_target_reached=self.final_target_reached, segment_index=self.segment_index)

    # ------------------------------------------------------------------ physics
    def step(self) -> list[WorldEvent]:
        """Advance one physics step of dt_s; return the events of this step."""
        dt, t0 = self.dt_s, self.t_s
        events: list[WorldEvent] = []
        if self.state == STARTING:
            self.state = RUNNING
        s = self.boat.state
        x0, y0 = s.x, s.y
        cur = self.flow.velocity(np.array([x0, y0]), t0)
        self.current_at_boat = cur
        cx, cy = float(cur[0]), float(cur[1])
        if self.command is None:
            self.boat.reset_controller()
            self.boat.step(0.0, 0.0, (cx, cy), dt)
        else:
            self.boat.step_velocity_setpoint(self.command[0], self.command[1], (cx, cy), dt)
        self.distance_m += math.hypot(s.x - x0, s.y - y0)

        self._step_floaters(t0, dt)
        self._step_obstacles(dt)
        self.steps += 1
        self.t_s = self.steps * dt
        self.current_at_boat = self.flow.velocity(np.array([s.x, s.y]), self.t_s)

        self._check_floaters(events)
        self._update_contacts(events)
        self._update_mission(events)
        return events

    def _step_floaters(self, t0: float, dt: float) -> None:
        act = self.floater_status == ACTIVE
        if not act.any():
            self.floater_velocity[:] = 0.0
            return
        old = self.floater_xy[act]
        new = self.flow.advect_rk4(old, t0, dt)
        if self._rw_sigma > 0.0:
            new = new + self.rng.normal(0.0, self._rw_sigma, size=new.shape)
        self.floater_xy[act] = new
        self.floater_velocity[act] = (new - old) / dt
        self.floater_velocity[~act] = 0.0

    def _step_obstacles(self, dt: float) -> None:
        x_min, y_min, x_max, y_max = self.area
        for k, o in enumerate(self.scenario.obstacles):
            x, y = float(self.obstacle_xy[k, 0]), float(self.obstacle_xy[k, 1])
            if o.velocity_mps is not None:
                # straight line, mirrored at the area bounds (the disc stays inside)
                v = [float(self.obstacle_velocity[k, 0]), float(self.obstacle_velocity[k, 1])]
                q = [x + v[0] * dt, y + v[1] * dt]
                r = o.radius_m
                for ax, lo, hi in ((0, x_min, x_max), (1, y_min, y_max)):
                    if hi - lo <= 2.0 * r:
                        q[ax] = 0.5 * (lo + hi)
                    elif q[ax] < lo + r:
                        q[ax] = 2.0 * (lo + r) - q[ax]
                        v[ax] = abs(v[ax])
                    elif q[ax] > hi - r:
                        q[ax] = 2.0 * (hi - r) - q[ax]
                        v[ax] = -abs(v[ax])
                self.obstacle_xy[k] = q
                self.obstacle_velocity[k] = v
                continue
            # waypoint mode: move speed*dt along the closed loop, carrying over at each waypoint
            travel = o.speed_mps * dt
            wps = o.waypoints
            px, py = x, y
            for _ in range(len(wps) + 1):
                tx, ty = wps[self._obs_target[k]]
                dist = math.hypot(tx - px, ty - py)
                if dist >= travel:
                    if dist > 1e-12:
                        px += (tx - px) * (travel / dist)
                        py += (ty - py) * (travel / dist)
                    break
                px, py = tx, ty
                travel -= dist
                self._obs_target[k] = (self._obs_target[k] + 1) % len(wps)
            self.obstacle_xy[k] = (px, py)
            self.obstacle_velocity[k] = ((px - x) / dt, (py - y) / dt)

    def _check_floaters(self, events: list[WorldEvent]) -> None:
        act = np.flatnonzero(self.floater_status == ACTIVE)
        if act.size == 0:
            return
        s = self.boat.state
        xy = self.floater_xy[act]
        d2 = (xy[:, 0] - s.x) ** 2 + (xy[:, 1] - s.y) ** 2
        got = d2 <= self.scenario.capture_radius_m ** 2
        if got.any():
            for i in act[got]:
                self.floater_status[i] = COLLECTED
                self.floater_event_t[i] = self.t_s
                self.collected += 1
                events.append(WorldEvent("collected", self.t_s, int(i), (s.x, s.y)))
            act, xy = act[~got], xy[~got]
        x_min, y_min, x_max, y_max = self.area
        outside = (xy[:, 0] < x_min) | (xy[:, 0] > x_max) | (xy[:, 1] < y_min) | (xy[:, 1] > y_max)
        reef = self.reefs.inside_any(xy)
        gone = outside | (reef >= 0)
        if not gone.any():
            return
        for j in np.flatnonzero(gone):
            i = act[j]
            reason = "left the area" if outside[j] else f"stranded on {self.reefs.names[reef[j]]}"
            self.floater_status[i] = LOST
            self.floater_event_t[i] = self.t_s
            self.lost += 1
            events.append(WorldEvent("lost", self.t_s, int(i), (float(xy[j, 0]), float(xy[j, 1])), reason))

    def hull_clearances(self, cutoff_m: float = math.inf) -> tuple[list[float], list[float]]:
        """Signed hull clearance to each reef and each obstacle [m] (negative = overlap). Reefs
        farther than cutoff_m (hull to bounding box) may report a lower bound instead."""
        s = self.boat.state
        hull = self.vessel_params.hull_radius_m
        reef_c = [(-d if inside else d) - hull
                  for d, inside in self.reefs.point_distances(s.x, s.y, cutoff_m + hull)]
        obs_c = [math.hypot(ox - s.x, oy - s.y) - hull - r
                 for (ox, oy), r in zip(self.obstacle_xy.tolist(), self._obs_radius_list)]
        return reef_c, obs_c

    def _update_contacts(self, events: list[WorldEvent]) -> None:
        s = self.boat.state
        # exact values are needed only where they can change a contact or the minimum clearance
        reef_c, obs_c = self.hull_clearances(cutoff_m=max(0.0, self.min_clearance_reef_m))
        for k, c in enumerate(reef_c):
            if c < self.min_clearance_reef_m:
                self.min_clearance_reef_m = c
            contact = c < 0.0
            if contact and not self._reef_contact[k]:
                self.reef_collisions += 1
                events.append(WorldEvent("reef_collision", self.t_s, k, (s.x, s.y), self.reefs.names[k]))
            self._reef_contact[k] = contact
        for k, c in enumerate(obs_c):
            if c < self.min_clearance_obstacle_m:
                self.min_clearance_obstacle_m = c
            contact = c < 0.0
            if contact and not self._obs_contact[k]:
                self.obstacle_collisions += 1
                oid = int(self.obstacle_ids[k])
                events.append(WorldEvent("obstacle_collision", self.t_s, oid, (s.x, s.y), f"obstacle {oid}"))
            self._obs_contact[k] = contact

    def _update_mission(self, events: list[WorldEvent]) -> None:
        if self.state != RUNNING:
            return
        s = self.boat.state
        segs = self.scenario.segments
        last = len(segs) - 1
        arrive = self.scenario.arrive_radius_m
        if self.segment_index < last:
            tx, ty = segs[self.segment_index].final_target
            if math.hypot(s.x - tx, s.y - ty) <= arrive:
                events.append(WorldEvent("segment_reached", self.t_s, self.segment_index, (s.x, s.y)))
                self.segment_index += 1
        if self.segment_index == last and self.remaining == 0:
            tx, ty = segs[last].final_target
            if math.hypot(s.x - tx, s.y - ty) <= arrive:
                self.final_target_reached = True
                self.state = COMPLETED
                self._end = self._snapshot()
                events.append(WorldEvent("completed", self.t_s, last, (s.x, s.y)))
                return
        if self.t_s >= self.timeout_s - 1e-9:
            self.state = TIMEOUT
            self._end = self._snapshot()
            events.append(WorldEvent("timeout", self.t_s, -1, (s.x, s.y)))
