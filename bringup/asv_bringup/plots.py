"""Per-run PNG figures in the spirit of the paper's figures 9, 14, 16, 18 and 19 (matplotlib, Agg).

:func:`write_plots` ``(out_dir, run_data, metrics) -> [paths]`` writes

- ``OUT/trajectory.png``: the map (area, reefs, start, final target(s)), the floaters' true drift
  tracks (start circle, end at the collection point, a green cross) and where the predictor put
  them (the predicted paths of the last prediction made before the first plan, else of the first
  prediction that holds tracks; dashed), the first
  and the last planned path, the moving obstacles' tracks and the boat's true trajectory (one
  colour per mission segment when the scenario has several);
- ``OUT/speed_heading.png``: true ground speed, heading (ENU yaw, unwrapped) and hull clearance to
  the nearest reef / moving obstacle over sim time, collections marked.

``run_data`` is an :class:`asv_bringup.evaluation.RunData`; ``metrics`` the dict of
:func:`asv_bringup.evaluation.metrics` (used for the titles). Uses matplotlib's object API
(``matplotlib.figure.Figure``), so no pyplot state and no display are involved.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle

SEGMENT_COLORS = ("tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


def segment_splits(t: np.ndarray, xy: np.ndarray, targets: list, radius_m: float) -> list[int]:
    """Indices where the track first reaches each segment target in turn (all but the last
    segment's); the track's pieces between them are the segments."""
    splits, start = [], 0
    for tx, ty in targets[:-1]:
        d = np.hypot(xy[start:, 0] - tx, xy[start:, 1] - ty)
        hit = np.flatnonzero(d <= radius_m)
        if not len(hit):
            break
        start += int(hit[0])
        splits.append(start)
    return splits


def _title(m: dict, scenario) -> str:
    name = getattr(scenario, "name", "run")
    parts = [f"{name}: collected {m.get('collected')}/{m.get('total')}", f"collisions {m.get('collisions')}"]
    if m.get("mission_time_s") is not None:
        parts.append(f"{m['mission_time_s']:.1f} s")
    if m.get("path_length_m") is not None:
        parts.append(f"{m['path_length_m']:.1f} m")
    return ", ".join(parts)


def plot_trajectory(path: Path, d, m: dict) -> Path:
    fig = Figure(figsize=(9.5, 7.0), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    sc = d.scenario
    if sc is not None:
        x0, y0, x1, y1 = sc.area
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.4", lw=1)
        ax.set_xlim(x0 - 0.3, x1 + 0.3)
        ax.set_ylim(y0 - 0.3, y1 + 0.3)
    elif d.boundary is not None and len(d.boundary):
        b = np.vstack([d.boundary, d.boundary[:1]])
        ax.plot(b[:, 0], b[:, 1], color="0.4", lw=1)
    for k, (name, poly) in enumerate(d.reefs):
        ax.fill(poly[:, 0], poly[:, 1], color="0.25", alpha=0.85, label="reef" if k == 0 else None)
    for k, (oid, (t, xy, radius)) in enumerate(sorted(d.obstacles.items())):
        ax.plot(xy[:, 0], xy[:, 1], color="gold", lw=4, alpha=0.5, label="moving obstacle track" if k == 0 else None)
        ax.add_patch(Circle(tuple(xy[-1]), radius, color="goldenrod", alpha=0.6))
    for k, (fid, (t, xy)) in enumerate(sorted(d.floater_tracks.items())):
        ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=1.2, label="floater drift (truth)" if k == 0 else None)
        ax.plot(xy[0, 0], xy[0, 1], "o", color="tab:blue", ms=5, mfc="none")
    first_plan_t = d.plans[0].t_s if d.plans else None
    with_tracks = [p for p in d.predictions if p.tracks]
    before = [p for p in with_tracks if first_plan_t is None or p.t_s <= first_plan_t]
    pred = before[-1] if before else (with_tracks[0] if with_tracks else None)
    if pred is not None:
        for k, (tid, (t, xy, cov)) in enumerate(sorted(pred.tracks.items())):
            ax.plot(xy[:, 0], xy[:, 1], "--", color="tab:cyan", lw=1.2,
                    label=f"predicted drift (t={pred.stamp_s:.0f} s)" if k == 0 else None)
    if d.paths:
        p0 = d.paths[0][1]
        ax.plot(p0[:, 0], p0[:, 1], ":", color="tab:orange", lw=1.5, label="first planned path")
        if len(d.paths) > 1:
            p1 = d.paths[-1][1]
            ax.plot(p1[:, 0], p1[:, 1], "-", color="tab:orange", lw=1.0, alpha=0.8, label="last planned path")
    if len(d.boat_xy):
        targets = [s.final_target for s in sc.segments] if sc is not None else []
        radius = getattr(sc, "arrive_radius_m", 0.4)
        cuts = [0] + segment_splits(d.boat_t, d.boat_xy, targets, radius) + [len(d.boat_xy)]
        for k in range(len(cuts) - 1):
            seg = d.boat_xy[cuts[k]:cuts[k + 1] + 1]
            label = "ASV trajectory" if len(cuts) == 2 else f"ASV segment {k + 1}"
            ax.plot(seg[:, 0], seg[:, 1], color=SEGMENT_COLORS[k % len(SEGMENT_COLORS)], lw=2, label=label)
    if d.collected:
        c = np.array([xy for _, xy, _ in d.collected])
        ax.plot(c[:, 0], c[:, 1], "x", color="tab:green", ms=10, mew=2.5, label="collection point")
    if sc is not None:
        ax.plot(*sc.start_xy, "o", color="red", ms=10, label="start")
        for k, s in enumerate(sc.segments):
            ax.plot(*s.final_target, "*", color="green", ms=16, label="final target" if k == 0 else None)
            if len(sc.segments) > 1:
                ax.annotate(f"{k + 1}", s.final_target, textcoords="offset points", xytext=(8, 6))
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.grid(True, alpha=0.3)
    ax.set_title(_title(m, sc), fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def plot_speed_heading(path: Path, d, m: dict) -> Path:
    from asv_bringup.evaluation import clearance_series
    fig = Figure(figsize=(8, 7), dpi=110)
    axes = fig.subplots(3, 1, sharex=True)
    t = d.boat_t
    if len(t):
        axes[0].plot(t, d.boat_speed, color="tab:blue", lw=1.2)
        axes[1].plot(t, np.degrees(np.unwrap(d.boat_yaw)), color="tab:orange", lw=1.2)
        clear = clearance_series(d)
        if np.isfinite(clear).any():
            axes[2].plot(t, np.where(np.isfinite(clear), clear, np.nan), color="tab:red", lw=1.2)
        axes[2].axhline(0.0, color="k", lw=0.8)
    for tc, _xy, _n in d.collected:
        for ax in axes:
            ax.axvline(tc, color="tab:green", lw=0.8, alpha=0.6)
    axes[0].set_ylabel("speed [m/s]")
    axes[1].set_ylabel("heading [deg]\n(ENU yaw, unwrapped)")
    axes[2].set_ylabel("clearance [m]\n(nearest reef/obstacle)")
    axes[2].set_xlabel("sim time [s] (green: collections)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title(_title(m, d.scenario), fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def write_plots(out_dir: Path, d, m: dict) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [plot_trajectory(out_dir / "trajectory.png", d, m),
            plot_speed_heading(out_dir / "speed_heading.png", d, m)]
