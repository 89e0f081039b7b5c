"""The controller's per-cycle decisions (pure numpy): :class:`LocalController`.

One :meth:`LocalController.step` is one control cycle. The node, the closed-loop harness
(``asv_bringup.closed_loop``) and the tests all call it; nothing of it exists elsewhere.

    inputs (ControllerInputs: odometry, plan, water map, moving obstacles, current, tracks,
    bin-sensor events, the time)
      -> stale-input guard: zero command without fresh odometry (or with a rejected one), without a
         plan (or with one older than ``plan_timeout_s``), without a water map (``require_map``)
      -> segment manager (segments.py): which key node, which local goal (seen past reefs and, with
         segments.sight_traffic (off), past the moving obstacles in time: traffic_sight.py); segments
         done ask the planner for a new plan (never rate limited)
      -> final target reached: hold (zero command) unless a moving obstacle is predicted closer
         than ``hold_evade_margin_m`` to the holding boat (then the DWA moves it)
      -> a recovery manoeuvre running (progress.py): its command
      -> hold back (segments.py): a meeting not to be reached before its not-before time caps the
         top speed (logged), unless a moving obstacle would come within hold_back_clearance_m of
         the boat staying where it is (then the DWA keeps its full speed to keep away)
      -> give way (give_way.py): a moving obstacle about to cross the straight way to the local goal,
         with waiting safe, caps the DWA's top speed so that the boat lets it pass (off in general;
         on while the boat holds back, the way judged at the hold-back speed: while_held_back)
      -> the DWA (dwa.py) from the boat's surge through the water (surge.py); blocked, stuck or
         oscillating ask for a replan, at most every ``replan_min_interval_s`` per reason; stuck
         and oscillating start a recovery
    -> ControllerOutput: command, replan requests, log events, the cycle's DwaResult and
       SegmentStatus.

Log events are throttled here, on the input clock (sim time), so the same inputs give the same
events on an idle and on a loaded machine. Times are seconds of the input clock.
"""
from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Generic, Mapping, TypeVar

import numpy as np

from asv_common.spec import require as _require
from asv_common.spec import spec as _spec
from asv_common.validate import age_fault

from .costmap import DistanceField
from .critics import CRITIC_TYPES, ObstacleSet, default_critics
from .dwa import BoatState, Current, DwaPlanner, DwaResult, DwaSettings, LocalProblem, as_current_fn, hold_threatened
from .give_way import Conflict, GiveWaySettings, GiveWayTimer, give_way
from .progress import OscillationChecker, ProgressChecker, ProgressSettings, Recovery, stale_reason
from .segments import CollectedEvent, PlanInput, SegmentManager, SegmentSettings, SegmentStatus, TrackInfo
from .surge import SurgeEstimator
from .traffic_sight import TrafficSight, TrafficSightSettings

# replan request reasons (= asv_uav_msgs/ReplanRequest.REASON_*)
REPLAN_STUCK, REPLAN_OSCILLATING, REPLAN_BLOCKED, REPLAN_SEGMENT_DONE = 0, 1, 2, 3
REPLAN_NAMES = {REPLAN_STUCK: "stuck", REPLAN_OSCILLATING: "oscillating", REPLAN_BLOCKED: "blocked",
                REPLAN_SEGMENT_DONE: "segment done"}

# what the cycle commanded
MODE_STOPPED = "stopped"      # an input is missing, stale or rejected: zero command
MODE_HOLDING = "holding"      # the final target is reached: zero command
MODE_RECOVERY = "recovery"    # a recovery manoeuvre (progress.Recovery)
MODE_DWA = "dwa"              # the DWA's command (also when it moves a threatened holding boat)

COLLECTED_BUFFER = 100        # bin-sensor events kept while the controller cannot use them

T = TypeVar("T")


@dataclass(frozen=True)
class NodeSettings:
    """The controller node's own parameters (no prefix). The decisions use the timeouts,
    require_map, hold_evade_margin_m, replan_min_interval_s and surge_model_tolerance_mps; the
    node the rest (timer rate, distance-field resolution, debug output)."""
    rate_hz: float = field(default=10.0, metadata=_spec("control rate [1/sim s]", 0.1, 200.0))
    odom_timeout_s: float = field(default=1.0, metadata=_spec(
        "odometry older than this stops the boat (10+ missed 20 Hz updates) [sim s]", 0.01, 60.0))
    plan_timeout_s: float = field(default=0.0, metadata=_spec("a plan older than this stops the boat; 0 = never stale [sim s]", 0.0, 1e6))
    obstacles_timeout_s: float = field(default=1.0, metadata=_spec("obstacle lists older than this are dropped [sim s]", 0.01, 60.0))
    flow_timeout_s: float = field(default=120.0, metadata=_spec("a current estimate older than this counts as none [sim s]", 0.1, 1e6))
    tracks_timeout_s: float = field(default=5.0, metadata=_spec("track lists older than this are not used [sim s]", 0.1, 1e6))
    replan_min_interval_s: float = field(default=3.0, metadata=_spec("least time between two replan requests of one reason [sim s]", 0.0, 1e4))
    map_resolution_m: float = field(default=0.05, metadata=_spec("distance-field cell size [m]", 0.01, 5.0))
    map_max_cells: int = field(default=1_000_000, metadata=_spec(
        "most distance-field grid nodes: a bigger map gets coarser cells (logged) [-]", 4, 100_000_000))
    evaluation_every_n: int = field(default=5, metadata=_spec(
        "publish /dwa/evaluation (every sample: serialising it costs ~10-25 ms) every n-th cycle (0 = never)", 0, 1000))
    marker_rollouts: int = field(default=12, metadata=_spec("rollouts drawn in /dwa/markers besides the best", 0, 1000))
    markers_every_n: int = field(default=2, metadata=_spec(
        "publish /dwa/markers every n-th cycle (0 = never): building them costs as much as a cycle", 0, 1000))
    require_map: bool = field(default=True, metadata=_spec(
        "hold (zero command) until a water map arrived: without it reefs and banks are unknown"))
    hold_evade_margin_m: float = field(default=0.15, metadata=_spec(
        "holding at the final target, an obstacle predicted closer than this makes the DWA move away [m]", 0.0, 10.0))
    surge_model_tolerance_mps: float = field(default=0.3, metadata=_spec(
        "the window starts from the modelled response to the last command while it is within this of the measured "
        "surge (ground velocity minus the estimated current, off where the current estimate is) [m/s]; 0 = measured",
        0.0, 10.0))

    def __post_init__(self) -> None:
        for name in ("rate_hz", "odom_timeout_s", "obstacles_timeout_s", "flow_timeout_s",
                     "tracks_timeout_s", "map_resolution_m"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("plan_timeout_s", "replan_min_interval_s", "hold_evade_margin_m", "surge_model_tolerance_mps"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        _require(self.map_max_cells >= 4, "map_max_cells", f"must be >= 4, got {self.map_max_cells}")
        _require(self.evaluation_every_n >= 0, "evaluation_every_n", f"must be >= 0, got {self.evaluation_every_n}")
        _require(self.marker_rollouts >= 0, "marker_rollouts", f"must be >= 0, got {self.marker_rollouts}")
        _require(self.markers_every_n >= 0, "markers_every_n", f"must be >= 0, got {self.markers_every_n}")


# the node's parameter groups: (ControllerConfig field or "critics.<name>", parameter prefix, settings)
PARAMETER_GROUPS: tuple[tuple[str, str, type], ...] = (
    ("node", "", NodeSettings), ("dwa", "", DwaSettings), ("segments", "", SegmentSettings),
    ("progress", "progress.", ProgressSettings), ("give_way", "give_way.", GiveWaySettings),
    *((f"critics.{name}", f"critics.{name}.", scls) for name, (_cls, scls) in CRITIC_TYPES.items()))


@dataclass(frozen=True)
class ControllerConfig:
    """Every settings group of the controller (the node's parameter groups)."""
    node: NodeSettings = field(default_factory=NodeSettings)
    dwa: DwaSettings = field(default_factory=DwaSettings)
    segments: SegmentSettings = field(default_factory=SegmentSettings)
    progress: ProgressSettings = field(default_factory=ProgressSettings)
    give_way: GiveWaySettings = field(default_factory=GiveWaySettings)
    critics: Mapping[str, object] = field(default_factory=dict)    # critic name -> its settings (missing: defaults)

    def __post_init__(self) -> None:
        for name, s in self.critics.items():
            _require(name in CRITIC_TYPES, "critics", f"unknown critic {name!r} (known: {', '.join(CRITIC_TYPES)})")
            _require(isinstance(s, CRITIC_TYPES[name][1]), "critics",
                     f"{name}: expected {CRITIC_TYPES[name][1].__name__}, got {type(s).__name__}")

    @classmethod
    def from_groups(cls, groups: Mapping[str, object]) -> "ControllerConfig":
        """From settings keyed like PARAMETER_GROUPS (missing groups: defaults)."""
        kw = {k: v for k, v in groups.items() if not k.startswith("critics.")}
        critics = {k[len("critics."):]: v for k, v in groups.items() if k.startswith("critics.")}
        return cls(**kw, critics=critics)

    def groups(self) -> dict[str, object]:
        """The settings of every parameter group, keyed like PARAMETER_GROUPS."""
        out = {"node": self.node, "dwa": self.dwa, "segments": self.segments, "progress": self.progress,
               "give_way": self.give_way}
        out.update({f"critics.{name}": self.critics.get(name) or scls()
                    for name, (_cls, scls) in CRITIC_TYPES.items()})
        return out


@dataclass(frozen=True)
class Stamped(Generic[T]):
    """An input and the time it was observed (its header stamp)."""
    t_s: float
    value: T


@dataclass(frozen=True)
class OdomSample:
    """Odometry in core types: pose map ENU, velocity over ground in base_link FLU."""
    t_s: float
    x: float
    y: float
    yaw: float
    vx_body: float
    vy_body: float
    wz: float

    def finite(self) -> bool:
        return all(math.isfinite(q) for q in (self.t_s, self.x, self.y, self.yaw, self.vx_body, self.vy_body, self.wz))


@dataclass(frozen=True)
class ControllerInputs:
    """What one cycle sees: the latest accepted value of every input (None: none yet)."""
    now_s: float
    odom: OdomSample | None = None
    odom_rejected: str | None = None             # why the latest odometry was rejected (None once one is accepted)
    plan: Stamped[PlanInput] | None = None
    distance_field: DistanceField | None = None  # the water map: reefs and banks
    obstacles: Stamped[ObstacleSet] | None = None
    current: Stamped[Current] | None = None      # the current estimate; value None = none
    tracks: Stamped[Mapping[int, TrackInfo]] | None = None
    collected: tuple[CollectedEvent, ...] = ()   # bin-sensor events since the last step


def _finite(*values) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(v, dtype=float)))) for v in values if v is not None)


def input_fault(inp: ControllerInputs) -> str | None:
    """A non-finite value in the cycle's inputs (the nodes filter first; the core fails closed
    too): which one, or None. Odometry and time are checked before, the plan by PlanInput."""
    for name, st in (("plan", inp.plan), ("obstacles", inp.obstacles), ("current", inp.current),
                     ("tracks", inp.tracks)):
        if st is not None and not math.isfinite(st.t_s):
            return f"non-finite {name} stamp"
    if inp.obstacles is not None:
        o = inp.obstacles.value
        if not _finite(o.xy, o.vel, o.radius_m, o.age_s):
            return "non-finite obstacle"
    cur = None if inp.current is None else inp.current.value
    if cur is not None and not callable(cur) and not _finite(cur):
        return "non-finite current"
    if callable(cur) and inp.odom is not None and not _finite(cur(np.array([[inp.odom.x, inp.odom.y]]))):
        return "non-finite current at the boat"
    if inp.tracks is not None and not all(_finite(t.xy, t.vel) for t in inp.tracks.value.values()):
        return "non-finite track"
    if not all(_finite(e.t_s, e.xy) for e in inp.collected):
        return "non-finite collection event"
    return None


@dataclass(frozen=True)
class ReplanAsk:
    """A replan request for the planner (asv_uav_msgs/ReplanRequest)."""
    reason: int                  # REPLAN_*
    detail: str

    @property
    def name(self) -> str:
        return REPLAN_NAMES[self.reason]


@dataclass(frozen=True)
class ControllerEvent:
    """A line for the node's log."""
    level: str                   # "info" | "warning"
    text: str


@dataclass(frozen=True)
class ControllerOutput:
    v_mps: float                             # command: surge through the water (base_link FLU)
    w_radps: float                           # yaw rate, CCW
    mode: str                                # MODE_*
    stop_reason: str | None = None           # why the command is zero (MODE_STOPPED / MODE_HOLDING)
    replan: tuple[ReplanAsk, ...] = ()
    events: tuple[ControllerEvent, ...] = ()
    status: SegmentStatus | None = None      # the segment manager's answer (None when stopped before it)
    dwa: DwaResult | None = None             # the DWA's cycle (MODE_DWA)
    state: BoatState | None = None           # what the dynamic window started from (MODE_DWA)
    new_plan: bool = False                   # the plan changed this cycle (segments restarted)
    recovery_started: str | None = None      # Recovery.ROTATE (stuck) / Recovery.STOP (oscillating)
    give_way: Conflict | None = None         # the moving obstacle the boat gives way to (MODE_DWA)


# event kinds throttled like the node's log calls used to be [s of input time]
_THROTTLE_S = {"stop_warning": 5.0, "stop_info": 10.0, "hold_evade": 5.0, "blocked": 5.0, "give_way": 5.0,
              "hold_back": 5.0}


class LocalController:
    """The controller's mission state (segments, progress, recovery, surge model, replan
    timestamps) and its cycle."""

    def __init__(self, config: ControllerConfig = ControllerConfig()) -> None:
        self.config = config
        self.segments = SegmentManager(config.segments)
        self._progress = ProgressChecker(config.progress)
        self._oscillation = OscillationChecker(config.progress)
        self._recovery = Recovery(config.progress)
        self._give_way = GiveWayTimer()
        self.planner = DwaPlanner(config.dwa, default_critics(dict(config.critics)))
        self._surge = SurgeEstimator(config.dwa.max_accel_mps2, config.node.surge_model_tolerance_mps)
        self._collected: deque[CollectedEvent] = deque(maxlen=COLLECTED_BUFFER)
        self._last_replan: dict[int, float] = {}
        self._last_event: dict[str, float] = {}
        self._hold_logged = False
        # the cycle being built
        self._events: list[ControllerEvent] = []
        self._replan: list[ReplanAsk] = []

    def configure(self, config: ControllerConfig) -> None:
        """New settings (parameter changes); the mission state is kept."""
        old, self.config = self.config, config
        if (old.dwa, dict(old.critics)) != (config.dwa, dict(config.critics)):
            self.planner = DwaPlanner(config.dwa, default_critics(dict(config.critics)))
        if (old.dwa.max_accel_mps2, old.node.surge_model_tolerance_mps) != \
                (config.dwa.max_accel_mps2, config.node.surge_model_tolerance_mps):
            self._surge = SurgeEstimator(config.dwa.max_accel_mps2, config.node.surge_model_tolerance_mps)
        self.segments.settings = config.segments
        for part in (self._progress, self._oscillation, self._recovery):
            part.settings = config.progress

    # --- the cycle ------------------------------------------------------------------------------
    def step(self, inp: ControllerInputs) -> ControllerOutput:
        self._events, self._replan = [], []
        self._collected.extend(e for e in inp.collected if _finite(e.t_s, e.xy))   # a bad one stops the cycle below
        now = float(inp.now_s)
        why, warn = self._unusable(inp)
        if why is not None:
            return self._stop(now, why, warn=warn)
        new_plan = self.segments.set_plan(inp.plan.value)
        if new_plan:
            self._on_new_plan(inp.plan.value)
        odom = inp.odom
        xy = (odom.x, odom.y)
        obstacles = self._obstacles_now(inp.obstacles, now)
        status = self._update_segments(inp, now, xy, obstacles)
        if status.finished and not self._hold_threatened(now, xy, obstacles):
            return self._stop(now, "final target reached", warn=False, status=status, mode=MODE_HOLDING,
                              new_plan=new_plan)
        if self._recovery.active(now):
            v, w = self._recovery.command(now, xy, odom.yaw, status.goal_xy)
            return self._output(now, v, w, MODE_RECOVERY, status=status, new_plan=new_plan)
        current = self._fresh(inp.current, now, self.config.node.flow_timeout_s)
        current_here = self._current_at(current, xy)
        state = self._boat_state(odom, current_here, now)
        cap, held = (None, False) if status.finished else self._held_back(now, xy, status, obstacles)
        conflict = None if status.finished else self._conflict(now, xy, status.goal_xy, obstacles, current_here,
                                                               cap if held else None)
        if conflict is not None:
            cap = min(self.config.give_way.speed_cap_mps, math.inf if cap is None else cap)
        problem = LocalProblem(goal_xy=tuple(status.goal_xy), path_xy=status.path_xy,
                               distance_field=inp.distance_field, obstacles=obstacles, current=current,
                               speed_cap_mps=cap, goal_velocity_mps=status.goal_velocity_mps, homing=status.homing)
        res = self.planner.plan(state, problem)
        if res.fault is not None:
            return self._stop(now, f"DWA input rejected: {res.fault}", warn=True, status=status, new_plan=new_plan)
        started = self._judge(now, xy, res, status)
        return self._output(now, res.v_mps, res.w_radps, MODE_DWA, status=status, dwa=res, state=state,
                            new_plan=new_plan, recovery_started=started, give_way=conflict)

    def _unusable(self, inp: ControllerInputs) -> tuple[str | None, bool]:
        """Why the inputs allow no control (None: they do), and whether that is worth a warning."""
        ns = self.config.node
        now = inp.now_s
        if not math.isfinite(now):
            return f"non-finite time {now}", True
        if inp.odom_rejected is not None:
            return f"odometry rejected: {inp.odom_rejected}", True
        odom = inp.odom
        if odom is not None and not odom.finite():
            return "odometry rejected: non-finite value", True
        why = stale_reason("odometry", None if odom is None else odom.t_s, now, ns.odom_timeout_s)
        if why is not None:
            return why, odom is not None
        plan = inp.plan
        why = stale_reason("plan", None if plan is None else plan.t_s, now, ns.plan_timeout_s)
        if why is not None:
            return why, plan is not None
        if ns.require_map and inp.distance_field is None:
            return "no water map yet (reefs unknown)", False
        why = input_fault(inp)
        if why is not None:
            return f"input rejected: {why}", True
        return None, False

    def _on_new_plan(self, plan: PlanInput) -> None:
        self._event("info", f"following plan {plan.plan_id}: {len(plan.key_node_indices)} segment(s), "
                            f"{len(plan.path_xy)} poses")
        self._progress.reset()
        self._oscillation.reset()
        self._recovery.cancel()
        self._give_way.reset()
        self._hold_logged = False

    def _update_segments(self, inp: ControllerInputs, now: float, xy,
                         obstacles: ObstacleSet | None) -> SegmentStatus:
        tracks = self._fresh(inp.tracks, now, self.config.node.tracks_timeout_s)
        events = list(self._collected)
        self._collected.clear()
        status = self.segments.update(xy, now, tracks, events, self._line_of_sight(inp.distance_field, obstacles))
        for d in status.done:
            what = "final target" if d.track_id is None else f"track {d.track_id}"
            self._event("info", f"segment {d.index} ({what}) done: {d.reason}")
            self._request(now, REPLAN_SEGMENT_DONE, f"segment {d.index} ({what}) {d.reason}", force=True)
            self._progress.reset()
            self._oscillation.reset()
        return status

    def _line_of_sight(self, field_: DistanceField | None, obstacles: ObstacleSet | None):
        """The local goal's line of sight: clear of reefs and banks, and with segments.sight_traffic
        of the moving obstacles for a boat at the DWA's top speed (traffic_sight.py); None without
        a water map."""
        seg = self.config.segments
        if field_ is None:
            return None
        sight = field_.line_of_sight(seg.sight_clearance_m)
        if not seg.sight_traffic or obstacles is None or len(obstacles) == 0 or self.config.dwa.max_speed_mps <= 0.0:
            return sight
        ts = TrafficSightSettings(speed_mps=self.config.dwa.max_speed_mps, margin_m=seg.sight_traffic_margin_m,
                                  horizon_s=seg.sight_traffic_horizon_s, step_s=seg.sight_traffic_step_s,
                                  hull_radius_m=self.config.dwa.hull_radius_m)
        return TrafficSight(sight, ts, obstacles)

    def _hold_threatened(self, now: float, xy, obstacles: ObstacleSet | None) -> bool:
        """At the final target: is holding unsafe (a moving obstacle coming)?"""
        if not self._hold_logged:
            self._event("info", "final target reached: holding (zero command)")
            self._hold_logged = True
        if not hold_threatened(self.config.dwa, xy, obstacles, self.config.node.hold_evade_margin_m):
            return False
        self._event("warning", "holding at the final target: a moving obstacle is coming, moving out of its way",
                    kind="hold_evade", now=now)
        return True

    def _held_back(self, now: float, xy, status: SegmentStatus,
                   obstacles: ObstacleSet | None) -> tuple[float | None, bool]:
        """The cycle's speed cap and whether it holds the boat back: the segment's cap, lowered to
        the hold-back speed for a meeting's not-before time (logged when below the top speed)
        unless a moving obstacle would come within segments.hold_back_clearance_m of the boat
        staying where it is. (The progress check stays on: at hold_back_min_speed_mps the boat
        moves on.)"""
        cap, hold = status.speed_cap_mps, status.hold_back_cap_mps
        if hold is None or hold >= (self.config.dwa.max_speed_mps if cap is None else cap):
            return cap, False
        if hold_threatened(self.config.dwa, xy, obstacles, self.config.segments.hold_back_clearance_m):
            return cap, False
        self._event("info", f"holding back for the meeting with track {status.track_id}: due in "
                            f"{status.held_back_s:.1f} s, top speed {hold:.2f} m/s", kind="hold_back", now=now)
        return hold, True

    def _conflict(self, now: float, xy, goal_xy, obstacles: ObstacleSet | None,
                  drift: np.ndarray | None, held_back_mps: float | None) -> Conflict | None:
        """The moving obstacle to give way to this cycle (give_way.py), or None; drift: the current
        at the boat; held_back_mps: the hold-back speed while the boat holds back for a meeting
        (give_way.while_held_back: giving way then, its course judged at that speed). Waiting for
        it is not a lack of progress: the progress baseline restarts while the boat gives way."""
        gs = self.config.give_way
        if held_back_mps is not None and gs.while_held_back:
            gs = dataclasses.replace(gs, enabled=True, course_speed_mps=max(held_back_mps, 1e-3))
        if not gs.enabled:
            self._give_way.reset()
            return None
        found = give_way(gs, xy, goal_xy, obstacles, self.config.dwa.hull_radius_m, drift)
        if not self._give_way.allow(gs, now, found is not None):
            return None
        self._progress.reset()
        self._event("info", f"giving way to moving obstacle {found.index}: the straight way to the local goal "
                            f"passes {found.gap_m:.2f} m from it in {found.t_s:.1f} s", kind="give_way", now=now)
        return found

    def _judge(self, now: float, xy, res: DwaResult, status: SegmentStatus) -> str | None:
        """Blocked, stuck and oscillating: replan requests and recoveries. -> the recovery started."""
        if res.blocked:
            if res.evading:
                self._event("warning", "every DWA sample meets a reef or a moving obstacle within the horizon: "
                                       "taking the least-bad one (latest contact / largest clearance)",
                            kind="blocked", now=now)
            else:
                self._event("warning", "every DWA sample collides and no clearance is known: stopping",
                            kind="blocked", now=now)
            self._request(now, REPLAN_BLOCKED, f"all {res.total.size} samples invalid at ({xy[0]:.2f}, {xy[1]:.2f})")
            self._progress.reset()
            return None
        if status.finished:            # (evading while holding is no lack of progress)
            return None
        ps = self.config.progress
        if self._progress.check(xy, now, status.progress_m, (status.index, status.homing)):
            self._event("warning", "no progress: rotating towards the goal and asking for a replan")
            self._recovery.start(Recovery.ROTATE, now)
            self._request(now, REPLAN_STUCK, f"moved < {ps.required_movement_radius_m} m in "
                                             f"{ps.movement_time_allowance_s} s")
            return Recovery.ROTATE
        if self._oscillation.add(now, res.w_radps):
            self._event("warning", "oscillating: stopping briefly and asking for a replan")
            self._recovery.start(Recovery.STOP, now)
            self._request(now, REPLAN_OSCILLATING, "yaw-rate sign flips")
            return Recovery.STOP
        return None

    # --- pieces ---------------------------------------------------------------------------------
    @staticmethod
    def _fresh(item: Stamped | None, now: float, timeout_s: float):
        """The value while fresh (a future stamp is not: asv_common.validate.age_fault)."""
        if item is None or age_fault("input", item.t_s, now, timeout_s) is not None:
            return None
        return item.value

    def _obstacles_now(self, item: Stamped[ObstacleSet] | None, now: float) -> ObstacleSet | None:
        ob = self._fresh(item, now, self.config.node.obstacles_timeout_s)
        if ob is None:
            return None
        return ObstacleSet(ob.xy, ob.vel, ob.radius_m, age_s=max(0.0, now - item.t_s))

    @staticmethod
    def _current_at(current: Current, xy) -> np.ndarray | None:
        """The current estimate at xy, (2,) [m/s], or None without one."""
        fn = as_current_fn(current)
        return None if fn is None else np.asarray(fn(np.array([xy[0], xy[1]])), dtype=float).reshape(2)

    def _boat_state(self, odom: OdomSample, current_here: np.ndarray | None, now: float) -> BoatState:
        """Surge through the water: the ground velocity minus the current at the boat
        (current_here), along the bow, or the modelled response to the last command while the two
        agree (surge.py)."""
        c, s = math.cos(odom.yaw), math.sin(odom.yaw)
        gx = c * odom.vx_body - s * odom.vy_body
        gy = s * odom.vx_body + c * odom.vy_body
        if current_here is not None:
            gx, gy = gx - float(current_here[0]), gy - float(current_here[1])
        return BoatState(odom.x, odom.y, odom.yaw, self._surge.estimate(now, c * gx + s * gy), odom.wz)

    def _request(self, now: float, reason: int, detail: str, force: bool = False) -> None:
        last = self._last_replan.get(reason, -math.inf)
        if not force and now - last < self.config.node.replan_min_interval_s:
            return
        self._last_replan[reason] = now
        self._replan.append(ReplanAsk(reason, detail))

    def _event(self, level: str, text: str, *, kind: str | None = None, now: float = 0.0) -> None:
        if kind is not None:
            last = self._last_event.get(kind)
            if last is not None and last <= now < last + _THROTTLE_S[kind]:
                return
            self._last_event[kind] = now
        self._events.append(ControllerEvent(level, text))

    def _stop(self, now: float, why: str, *, warn: bool, status: SegmentStatus | None = None,
              mode: str = MODE_STOPPED, new_plan: bool = False) -> ControllerOutput:
        kind = "stop_warning" if warn else "stop_info"
        self._event("warning" if warn else "info", f"zero command: {why}", kind=kind, now=now)
        self._progress.reset()
        self._oscillation.reset()
        return self._output(now, 0.0, 0.0, mode, stop_reason=why, status=status, new_plan=new_plan)

    def _output(self, now: float, v: float, w: float, mode: str, **kw) -> ControllerOutput:
        self._surge.commanded(v)
        return ControllerOutput(float(v), float(w), mode, replan=tuple(self._replan), events=tuple(self._events), **kw)
