"""The run summary: OUT/summary.json and the table printed at the end of a run (pure Python).

The orchestrator hands in plain values (the last MissionStatus as a dict, timing, restarts);
nothing here imports rclpy, so the summary logic is testable on its own.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

from asv_common.status import MISSION_STATE_NAMES, MissionState

OUTCOMES = ("completed", "timeout", "interrupted", "failed")

# MissionStatus.state constants (asv_uav_msgs/MissionStatus), for the pure side.
STATE_NAMES = MISSION_STATE_NAMES
STATE_COMPLETED, STATE_TIMEOUT = MissionState.COMPLETED, MissionState.TIMEOUT

# MissionStatus field -> summary key, for the fields copied as they are.
_STATUS_FIELDS = {
    "collected": "collected",
    "total": "total",
    "lost": "lost",
    "collisions": "collisions",
    "reef_collisions": "reef_collisions",
    "obstacle_collisions": "obstacle_collisions",
    "elapsed_s": "mission_time_s",
    "distance_travelled_m": "path_length_m",
    "min_clearance_reef_m": "min_clearance_reef_m",
    "min_clearance_obstacle_m": "min_clearance_obstacle_m",
    "final_target_reached": "final_target_reached",
}


def mission_success(status: Mapping[str, Any] | None) -> bool:
    """All floaters collected, final target reached and zero collisions (False without a status)."""
    if not status:
        return False
    return (int(status["total"]) == int(status["collected"])
            and bool(status["final_target_reached"])
            and int(status["collisions"]) == 0)


def _finite_or_none(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def jsonable(obj: Any) -> Any:
    """Deep copy with non-finite floats as None (JSON has no inf/NaN) and tuples as lists."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def build_summary(*, run: Mapping[str, Any], outcome: str, status: Mapping[str, Any] | None,
                  sim_duration_s: float | None, wall_duration_s: float,
                  realtime_factor_achieved: float | None, node_restarts: Mapping[str, int],
                  nodes_started: list[str], failure: str | None = None) -> dict:
    """The summary dict. ``run`` holds the run's inputs (scenario, scenario_path, seed, predict,
    planner, domain_id, bag, ...) and is copied first; mission numbers come from ``status``."""
    if outcome not in OUTCOMES:
        raise ValueError(f"outcome must be one of {OUTCOMES}, got {outcome!r}")
    s: dict[str, Any] = dict(run)
    s["outcome"] = outcome
    s["success"] = mission_success(status)
    for key in _STATUS_FIELDS.values():
        s[key] = None
    s["mission_state"] = None
    s["min_clearance_m"] = None
    if status:
        for src, key in _STATUS_FIELDS.items():
            v = status[src]
            s[key] = v if isinstance(v, (bool, int)) else _finite_or_none(v)
        s["mission_state"] = STATE_NAMES.get(int(status["state"]), str(status["state"]))
        clear = [c for c in (s["min_clearance_reef_m"], s["min_clearance_obstacle_m"]) if c is not None]
        s["min_clearance_m"] = min(clear) if clear else None
    s["sim_duration_s"] = _finite_or_none(sim_duration_s)
    s["wall_duration_s"] = _finite_or_none(wall_duration_s)
    s["realtime_factor_achieved"] = _finite_or_none(realtime_factor_achieved)
    s["node_restarts"] = {k: int(v) for k, v in node_restarts.items()}
    s["nodes_started"] = list(nodes_started)
    s["failure"] = failure
    return s


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(float(a), float(b), rel_tol=1e-3, abs_tol=1e-3)   # metrics are rounded
    return a == b


def merge_metrics(summary: dict, metrics: Mapping[str, Any]) -> list[str]:
    """Add evaluation metrics; keys the summary already has keep the orchestrator's value.

    Returns the keys whose values disagree (so the caller can log them)."""
    conflicts = []
    for k, v in metrics.items():
        if k not in summary:
            summary[k] = v
        elif not _same(summary[k], v):
            conflicts.append(k)
    return conflicts


def write_summary(path: str | Path, summary: Mapping[str, Any]) -> Path:
    """Write JSON atomically (temp file + rename), strict (no NaN/inf), keys sorted."""
    path = Path(path)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(jsonable(summary), indent=2, sort_keys=True, allow_nan=False) + "\n")
    os.replace(tmp, path)
    return path


def _fmt(v: Any, unit: str = "", digits: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}{unit}"
    return f"{v}{unit}"


def format_table(s: Mapping[str, Any]) -> str:
    """A readable two-column table of the summary's main numbers."""
    restarts = s.get("node_restarts") or {}
    restart_txt = ", ".join(f"{k}={v}" for k, v in restarts.items() if v) or "none"
    rows = [
        ("scenario", f"{s.get('scenario')}  (seed {s.get('seed')})"),
        ("predict / planner", f"{s.get('predict')} / {s.get('planner')}"),
        ("outcome", f"{s.get('outcome')}  (mission state {_fmt(s.get('mission_state'))})"),
        ("success", _fmt(s.get("success"))),
        ("collected / total", f"{_fmt(s.get('collected'))} / {_fmt(s.get('total'))}"),
        ("lost", _fmt(s.get("lost"))),
        ("collisions (reef/obst.)", f"{_fmt(s.get('collisions'))} "
                                    f"({_fmt(s.get('reef_collisions'))}/{_fmt(s.get('obstacle_collisions'))})"),
        ("final target reached", _fmt(s.get("final_target_reached"))),
        ("mission time", _fmt(s.get("mission_time_s"), " s", 1)),
        ("path length", _fmt(s.get("path_length_m"), " m")),
        ("min clearance", f"{_fmt(s.get('min_clearance_m'), ' m')}  (reef {_fmt(s.get('min_clearance_reef_m'), ' m')}, "
                          f"obstacle {_fmt(s.get('min_clearance_obstacle_m'), ' m')})"),
        ("sim / wall duration", f"{_fmt(s.get('sim_duration_s'), ' s', 1)} / {_fmt(s.get('wall_duration_s'), ' s', 1)}"),
        ("real-time factor", _fmt(s.get("realtime_factor_achieved"), "x")
         + ("  (lockstep)" if s.get("lockstep") else "  (real-time pacing)" if "lockstep" in s else "")),
        ("node restarts", restart_txt),
        ("nodes", ", ".join(s.get("nodes_started") or []) or "-"),
        ("domain id", _fmt(s.get("domain_id"))),
        ("bag", _fmt(s.get("bag"))),
    ]
    if s.get("failure"):
        rows.append(("failure", str(s["failure"]).splitlines()[0]))     # the full text is in summary.json
    width = max(len(k) for k, _ in rows)
    line = "-" * min(100, width + 2 + max(len(v) for _, v in rows))
    return "\n".join([line] + [f"{k.ljust(width)}  {v}" for k, v in rows] + [line])
