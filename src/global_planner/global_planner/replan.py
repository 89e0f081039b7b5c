"""When the global planner plans (pure numpy): :class:`ReplanPolicy`.

The planner node's decisions, and nothing of ROS: the node, the closed-loop harness
(``asv_bringup.closed_loop``) and the tests call :meth:`ReplanPolicy.step` once per planner
cycle and :meth:`ReplanPolicy.plan_landed` with every plan that comes back.

A cycle plans when there is a reason:

- the first plan -- once a confirmed target is known, or ``first_plan_wait_s`` after the start
  (straight to the final target then);
- a new water map; the next mission segment (the boat within ``arrive_radius_m`` of the current
  final target with nothing left to collect; a re-survey is requested then, ``request_resurvey``);
- reasons noted since the last plan (:meth:`ReplanInputs.events`: a floater collected, a controller
  request, a survey done, parameters changed, a failed plan, targets changed while planning);
- the set of confirmed targets differs from the plan's; a prediction moved a planned intercept
  still ahead by more than ``replan_intercept_shift_m``; every ``retry_skipped_s`` while the plan skips a confirmed
  target; the boat more than ``replan_path_deviation_m`` off the path.

Plans are at least ``replan_min_interval_s`` apart (input time), except urgent ones (the first
plan, a new map, a new segment) unless the last attempt failed; the reasons stay pending meanwhile.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from asv_common.geometry import point_polyline_distance

from .collision import check
from .latency import PLANNING_LATENCY_S
from .ordering import OrderSettings
from .planner import STATUS_PLANNED, MissionPlan, catch_reach_m
from .rrt import VARIANTS, RrtSettings
from .traffic import TrafficSettings


def _spec(description: str, lo=None, hi=None) -> dict:
    return {"description": description, "lo": lo, "hi": hi}


@dataclass(frozen=True)
class PlannerNodeSettings:
    """The planner node's parameters (no prefix); ReplanPolicy uses the replan ones."""
    variant: str = field(default="improved", metadata=_spec("rrt_star | improved | custom (custom: the use_* parameters)"))
    final_targets_xy: tuple[float, ...] = field(default=(), metadata=_spec("segment final targets [x0, y0, x1, y1, ...], map ENU [m]"))
    arrive_radius_m: float = field(default=0.4, metadata=_spec("the boat has reached a final target within this [m]", 0.01, 1000.0))
    hull_radius_m: float = field(default=0.25, metadata=_spec("boat hull radius [m]", 0.01, 10.0))
    safety_margin_m: float = field(default=0.5, metadata=_spec("clearance kept beyond the hull [m] (hull + margin = paper's 0.75 m)", 0.0, 50.0))
    boat_speed_mps: float = field(default=0.8, metadata=_spec("boat maximum speed [m/s]", 0.01, 20.0))
    capture_radius_m: float = field(default=0.35, metadata=_spec("the boat collects a floater this close to its centre [m]", 0.0, 10.0))
    catch_margin_m: float = field(default=0.3, metadata=_spec(
        "hull-to-reef/bank clearance the controller comes down to while homing on a floater (its "
        "homing clearance): an intercept inside the safety margin counts as reachable when a point "
        "within capture_radius_m of it keeps this clearance [m]", 0.0, 50.0))
    cruise_speed_fraction: float = field(default=0.75, metadata=_spec("fraction of boat_speed_mps used to time intercepts", 0.05, 1.0))
    sprint: bool = field(default=True, metadata=_spec(
        "a plan that skips a target is made again with intercepts timed at sprint_speed_fraction x "
        "boat_speed_mps, taken when it collects more (a floater about to leave the area may be catchable "
        "only at full speed)"))
    sprint_speed_fraction: float = field(default=1.0, metadata=_spec(
        "fraction of boat_speed_mps the sprint plan is timed at", 0.05, 1.0))
    rate_hz: float = field(default=4.0, metadata=_spec("decision timer rate [1/sim s]", 0.1, 100.0))
    replan_intercept_shift_m: float = field(default=1.0, metadata=_spec("replan when a planned intercept moved more than this [m]", 0.0, 1000.0))
    replan_path_deviation_m: float = field(default=2.0, metadata=_spec(
        "replan when the boat is this far off the path [m]; more than the controller's homing_radius_m "
        "(1.5 m): homing on a floater and turning round leave the path on purpose", 0.0, 1000.0))
    replan_min_interval_s: float = field(default=2.0, metadata=_spec("least time between replans [sim s]", 0.0, 3600.0))
    odom_max_age_s: float = field(default=2.0, metadata=_spec("older odometry is rejected [sim s]", 0.01, 3600.0))
    predictions_max_age_s: float = field(default=10.0, metadata=_spec("older predictions are rejected [sim s]", 0.01, 3600.0))
    allow_start_escape: bool = field(default=True, metadata=_spec("a start inside the safety margin (not the reef) escapes to free space first"))
    start_lead_max_s: float = field(default=3.0, metadata=_spec(
        "the plan starts where the boat will be when the plan reaches it: the odometry's arc over the "
        "last plan's planning time (sim s), at most this [s]; 0 = from where the boat is", 0.0, 60.0))
    turn_rate_radps: float = field(default=1.0, metadata=_spec(
        "the boat's top yaw rate (the controller's max_yaw_rate_radps): an escape from the safety "
        "margin is the quickest one, its turn from the boat's heading included [rad/s]", 0.01, 100.0))
    request_resurvey: bool = field(default=True, metadata=_spec("ask for a re-survey (/uav/survey_request) when the next segment starts"))
    retry_skipped_s: float = field(default=5.0, metadata=_spec(
        "a plan that skipped a confirmed target is re-planned this often: a floater out of reach now "
        "(behind a reef, in a sliver along a bank) may come within reach [sim s]; 0 = never", 0.0, 3600.0))
    first_plan_wait_s: float = field(default=5.0, metadata=_spec("before the first confirmed track, wait this long (sim time) before planning straight to the final target [s]", 0.0, 3600.0))
    planning_latency_s: float = field(default=PLANNING_LATENCY_S, metadata=_spec(
        "lockstep: a plan lands (is published) this long after its request in sim time, however long "
        "it took to compute; the sim waits for it there [s]", 0.0, 60.0))

    def __post_init__(self) -> None:
        check(self.variant in (*VARIANTS, "custom"), "variant", f"must be rrt_star, improved or custom, got {self.variant!r}")
        check(len(self.final_targets_xy) % 2 == 0, "final_targets_xy", "needs pairs [x0, y0, x1, y1, ...]")
        check(all(math.isfinite(v) for v in self.final_targets_xy), "final_targets_xy", "must be finite")
        for name in ("arrive_radius_m", "hull_radius_m", "boat_speed_mps", "cruise_speed_fraction",
                     "sprint_speed_fraction", "rate_hz",
                     "odom_max_age_s", "predictions_max_age_s", "turn_rate_radps"):
            check(math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0, name, "must be > 0")
        for name in ("safety_margin_m", "capture_radius_m", "catch_margin_m", "replan_intercept_shift_m",
                     "replan_path_deviation_m", "replan_min_interval_s", "start_lead_max_s", "retry_skipped_s",
                     "first_plan_wait_s", "planning_latency_s"):
            check(math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0, name, "must be >= 0")

    @property
    def cruise_speed_mps(self) -> float:
        """The speed intercepts and legs are timed at [m/s]."""
        return self.boat_speed_mps * self.cruise_speed_fraction

    @property
    def sprint_speed_mps(self) -> float | None:
        """The sprint plan's speed (None: no sprint) [m/s]."""
        return self.boat_speed_mps * self.sprint_speed_fraction if self.sprint else None

    @property
    def reach_tolerance_m(self) -> float:
        return catch_reach_m(self.capture_radius_m, self.safety_margin_m, self.catch_margin_m)

    @property
    def final_targets(self) -> list[tuple[float, float]]:
        v = self.final_targets_xy
        return [(v[i], v[i + 1]) for i in range(0, len(v), 2)]


# the node's parameter groups: (name, parameter prefix, settings)
PARAMETER_GROUPS: tuple[tuple[str, str, type], ...] = (
    ("node", "", PlannerNodeSettings), ("rrt", "", RrtSettings), ("order", "", OrderSettings),
    ("traffic", "traffic.", TrafficSettings))


def leg_settings(settings: PlannerNodeSettings, base: RrtSettings, plan_id: int) -> RrtSettings:
    """The RRT settings of the plan after plan_id: the variant's switches (``custom``: base's own)
    and a seed of its own per plan (base.seed + plan_id)."""
    rrt = base if settings.variant == "custom" else RrtSettings.for_variant(settings.variant, base=base)
    return dataclasses.replace(rrt, seed=(base.seed + plan_id) % (2**31))


# --- the reasons noted between cycles (ReplanInputs.events) -------------------------------------
PARAMETERS_CHANGED = "parameters changed"
RETRY_FAILED = "retry after a failed plan"
TARGETS_CHANGED_WHILE_PLANNING = "targets changed while planning"


def collected_reason(total: int) -> str:
    return f"floater collected (total {total})"


def controller_reason(name: str, detail: str = "") -> str:
    """A controller's replan request (``name``: stuck, oscillating, blocked, segment done)."""
    return f"controller: {name} {detail}".strip()


def survey_done_reason(status: str) -> str:
    return f"survey done ({status})"


def point_to_polyline_distance(p: np.ndarray, path: np.ndarray) -> float:
    """The boat's distance to the plan's path (inf for an empty path)."""
    return float(point_polyline_distance(p, path))


@dataclass(frozen=True)
class ReplanInputs:
    """What one planner cycle sees."""
    now_s: float
    boat_xy: np.ndarray | None                 # None: no odometry yet
    map_ready: bool                            # a usable water map (collision world) exists
    target_ids: tuple[int, ...] = ()           # confirmed tracks the predictions cover: what a plan targets
    query: object | None = None                # drift_predictor.query.PredictionQuery (None: no predictions)
    map_changed: bool = False                  # the water map was (re)built since the last cycle
    events: tuple[str, ...] = ()               # reasons noted since the last cycle (see the module doc)
    mission_segment: int | None = None         # the mission's current segment as the simulator reports it
                                               # (MissionStatus.segment_index; None: not known, a real boat)


@dataclass(frozen=True)
class ReplanDecision:
    plan: bool                                 # start a plan now
    final_xy: np.ndarray | None = None         # its final target (the current segment's)
    segment: int = 0                           # the current mission segment
    target_ids: tuple[int, ...] = ()           # the targets to plan for
    reason: str = ""                           # why ("; "-joined reasons)
    request_survey: bool = False               # the next segment started: ask the UAV for a re-survey
    warning: str | None = None                 # a configuration problem that keeps the planner idle


@dataclass(frozen=True)
class PlanLanded:
    """What plan_landed made of a returned plan."""
    accepted: bool                             # the plan replaces the current one (publish it)
    plan_id: int                               # the accepted plan's id (the last accepted one otherwise)
    error: str | None = None                   # the planner raised


class ReplanPolicy:
    def __init__(self, settings: PlannerNodeSettings = PlannerNodeSettings()) -> None:
        self.settings = settings
        self.plan: MissionPlan | None = None   # the plan being followed
        self.plan_id = 0                       # ids of accepted plans: 1, 2, ...
        self.segment = 0
        self._resumed = False                  # the mission segment was taken from the mission status
        self._plan_ids: set[int] = set()       # the targets the current plan was made for
        self._plan_t_s = -math.inf
        self._last_attempt_s = -math.inf
        self._last_failed = False
        self._pending: list[str] = []

    @property
    def pending(self) -> tuple[str, ...]:
        return tuple(self._pending)

    # --- the cycle ------------------------------------------------------------------------------
    def step(self, inp: ReplanInputs) -> ReplanDecision:
        s = self.settings
        self._pending.extend(inp.events)
        now = float(inp.now_s)
        reasons = ["water map"] if inp.map_changed else []
        if not inp.map_ready or inp.boat_xy is None or not math.isfinite(now):
            return ReplanDecision(False, segment=self.segment)
        finals = s.final_targets
        if not finals:
            return ReplanDecision(False, segment=self.segment, warning="no final_targets_xy set; not planning")
        ids = tuple(inp.target_ids)
        boat = np.asarray(inp.boat_xy, dtype=float).reshape(2)
        if not np.all(np.isfinite(boat)):
            return ReplanDecision(False, segment=self.segment, warning=f"non-finite boat position {boat}: not planning")
        if self._resume_segment(inp.mission_segment, len(finals)):
            reasons.append(f"resumed at mission segment {self.segment} (a restart)")
        if self.plan is None and not ids and now < s.first_plan_wait_s:
            return ReplanDecision(False, segment=self.segment)   # the first survey frames are on their way
        urgent = bool(reasons) or self.plan is None
        if self.plan is None:
            reasons.append("first plan")
        advanced = self._advance_segment(boat, ids, finals)
        if advanced:
            final = finals[self.segment]
            reasons.append(f"segment {self.segment} (final target {final[0]:.2f}, {final[1]:.2f})")
            urgent = True
        reasons.extend(self._pending)
        if self.plan is not None:
            reasons.extend(self._plan_reasons(now, boat, ids, inp.query))
        final_xy = np.asarray(finals[self.segment], dtype=float)
        survey = advanced and s.request_resurvey
        if not reasons or ((not urgent or self._last_failed) and now - self._last_attempt_s < s.replan_min_interval_s):
            # nothing to do, or too soon: the reasons stay pending until the interval passed
            return ReplanDecision(False, final_xy, self.segment, ids, "", survey)
        self._pending.clear()
        self._last_attempt_s = now
        return ReplanDecision(True, final_xy, self.segment, ids, "; ".join(reasons), survey)

    def _resume_segment(self, mission_segment: int | None, n_segments: int) -> bool:
        """A planner (re)started mid-mission takes the mission's segment from the simulator's
        mission status instead of starting again at segment 0: once, before its first plan (later
        the planner's own rule advances the segments, as without a simulator); never backwards."""
        if self.plan is not None or self._resumed or mission_segment is None:
            return False
        self._resumed = True
        if mission_segment <= self.segment:
            return False
        self.segment = min(int(mission_segment), n_segments - 1)
        return True

    def _advance_segment(self, boat: np.ndarray, ids: tuple[int, ...], finals) -> bool:
        """The next segment: the current final target reached with nothing left to collect."""
        self.segment = min(self.segment, len(finals) - 1)
        final = np.asarray(finals[self.segment], dtype=float)
        if self.segment < len(finals) - 1 and float(np.hypot(*(boat - final))) <= self.settings.arrive_radius_m \
                and not ids:
            self.segment += 1
            return True
        return False

    def _plan_reasons(self, now: float, boat: np.ndarray, ids: tuple[int, ...], query) -> list[str]:
        """Why the current plan is out of date (targets, intercepts, skipped targets, the boat's
        distance from the path)."""
        s = self.settings
        plan = self.plan
        out = []
        if set(ids) != self._plan_ids:
            out.append("confirmed tracks changed")
        shift = self._intercept_shift(now, query)
        if shift is not None:
            out.append(shift)
        if s.retry_skipped_s > 0.0 and now - self._plan_t_s >= s.retry_skipped_s:
            skipped = [tg.track_id for tg in plan.targets if tg.status != STATUS_PLANNED and tg.track_id in ids]
            if skipped:
                out.append(f"retry skipped track(s) {', '.join(str(i) for i in skipped)}")
        dev = point_to_polyline_distance(boat, plan.path)
        if dev > s.replan_path_deviation_m:
            out.append(f"boat {dev:.2f} m off the path")
        return out

    def _intercept_shift(self, now: float, query) -> str | None:
        """The first planned intercept still ahead that the prediction moved by more than
        replan_intercept_shift_m. An intercept time already past is left alone: the prediction
        starts now, so "where the floater is at the intercept time" would be where it is now --
        the measure would be the boat's lateness, not a new prediction; the controller homes on
        the floater it is late for (and gives it up after homing_timeout_s)."""
        if query is None or not self.plan.success:
            return None
        known = set(query.track_ids())
        for tg in self.plan.targets:
            if tg.status != STATUS_PLANNED or tg.track_id not in known:
                continue
            t_ic = tg.intercept_t_s if math.isfinite(tg.intercept_t_s) else tg.eta_s
            if not t_ic > now:
                continue
            xy, _ = query.position(tg.track_id, t_ic)
            shift = float(np.hypot(*(np.asarray(xy) - tg.xy)))
            if shift > self.settings.replan_intercept_shift_m:
                return f"intercept of track {tg.track_id} moved {shift:.2f} m"
        return None

    # --- a plan comes back ----------------------------------------------------------------------
    def plan_landed(self, plan: MissionPlan | Exception, started_s: float, planned_ids, current_ids) -> PlanLanded:
        """Book a returned plan (or the exception the planner raised). started_s: the decision's
        time; planned_ids: the targets it was planned for; current_ids: the targets now."""
        if isinstance(plan, Exception):
            self._last_failed = True
            self._note(RETRY_FAILED)
            return PlanLanded(False, self.plan_id, error=repr(plan))
        if set(current_ids) != set(planned_ids):
            # a target was collected or confirmed while planning: plan again at once. A successful
            # plan is still taken -- it is better than the one the controller follows now (a
            # collected target in it is skipped by the controller).
            self._note(TARGETS_CHANGED_WHILE_PLANNING)
            self._last_attempt_s = -math.inf
        self._last_failed = not plan.success
        if not plan.success:
            self._note(RETRY_FAILED)               # after replan_min_interval_s
            return PlanLanded(False, self.plan_id)
        self.plan = plan
        self._plan_t_s = float(started_s)
        self._plan_ids = set(planned_ids)
        self.plan_id += 1
        return PlanLanded(True, self.plan_id)

    def _note(self, reason: str) -> None:
        if reason not in self._pending:
            self._pending.append(reason)
