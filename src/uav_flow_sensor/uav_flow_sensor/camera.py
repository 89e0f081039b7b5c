"""The UAV's downward camera and floater detector (pure numpy + shapely).

The footprint on the water is the square seen by a nadir camera with a square field of view:
half-side = altitude * tan(fov / 2), axis-aligned in the map frame (the gimbal keeps north up).
A frame reports

- every true floater inside the footprint, except with probability ``miss_probability``, at its
  true position plus N(0, position_sigma_m) on each axis, confidence uniform in [0.6, 1.0];
- false positives: a Poisson number (mean ``false_positive_rate``) of points uniform on the water
  inside the footprint (never on a reef, never outside the area), confidence uniform in [0.2, 0.7];
- no identities: the detections are shuffled.

``CameraFrame.source`` keeps the index of the true floater behind each detection (-1 for a false
positive) for tests and evaluation; the node does not publish it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from asv_common.spec import require, spec

TRUE_CONFIDENCE = (0.6, 1.0)
FALSE_CONFIDENCE = (0.2, 0.7)


@dataclass(frozen=True)
class CameraSettings:
    position_sigma_m: float = field(default=0.1, metadata=spec("detection position 1-sigma per axis [m]", 0.0, 10.0))
    miss_probability: float = field(default=0.1, metadata=spec("probability to miss a floater in the footprint", 0.0, 1.0))
    false_positive_rate: float = field(default=0.05, metadata=spec("expected false detections per frame", 0.0, 100.0))
    field_of_view_deg: float = field(default=90.0, metadata=spec("full field of view of the nadir camera [deg]", 1.0, 170.0))
    frame_rate_hz: float = field(default=1.0, metadata=spec("camera frames per second [Hz, sim time]", 0.01, 50.0))

    def __post_init__(self) -> None:
        for name in ("position_sigma_m", "false_positive_rate"):
            v = getattr(self, name)
            require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        p = self.miss_probability
        require(math.isfinite(p) and 0.0 <= p <= 1.0, "miss_probability", f"must be in [0, 1], got {p}")
        fov = self.field_of_view_deg
        require(math.isfinite(fov) and 0.0 < fov < 180.0, "field_of_view_deg", f"must be in (0, 180), got {fov}")
        r = self.frame_rate_hz
        require(math.isfinite(r) and r > 0.0, "frame_rate_hz", f"must be finite and > 0, got {r}")


@dataclass(frozen=True, eq=False)
class CameraFrame:
    t_s: float                 # capture time [s sim]
    footprint: np.ndarray      # (4, 2) counter-clockwise corners, map ENU [m]
    xy: np.ndarray             # (M, 2) detected positions
    std_m: np.ndarray          # (M,) 1-sigma per axis [m]
    confidence: np.ndarray     # (M,) in [0, 1]
    source: np.ndarray         # (M,) index of the true floater, -1 = false positive (not published)


def footprint(uav_xyz, field_of_view_deg: float) -> np.ndarray:
    """(4, 2) corners (counter-clockwise) of the camera footprint of a UAV at (x, y, altitude)."""
    x, y, z = (float(v) for v in np.asarray(uav_xyz, dtype=float).reshape(3))
    h = max(z, 0.0) * math.tan(math.radians(field_of_view_deg) / 2.0)
    return np.array([[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]])


def _uniform_on(region, bounds: tuple[float, float, float, float], n: int,
                rng: np.random.Generator, max_rounds: int = 50) -> np.ndarray:
    """n points uniform on region (a shapely geometry; None = everywhere) inside the box bounds,
    by rejection (fewer than n when the region's part of the box is tiny or empty)."""
    if n == 0:
        return np.zeros((0, 2))
    x0, y0, x1, y1 = bounds
    out = np.zeros((0, 2))
    for _ in range(max_rounds):
        cand = np.column_stack([rng.uniform(x0, x1, 4 * n), rng.uniform(y0, y1, 4 * n)])
        if region is not None:
            cand = cand[shapely.contains_xy(region, cand[:, 0], cand[:, 1])]
        out = np.vstack([out, cand])
        if len(out) >= n:
            break
    return out[:n]


def capture(t_s: float, uav_xyz, floaters_xy, water, settings: CameraSettings,
            rng: np.random.Generator) -> CameraFrame:
    """One camera frame at t_s of a UAV at uav_xyz over true floaters (N, 2).

    water: shapely geometry of the navigable water (area minus reefs) where false positives may
    appear (prepare it with shapely.prepare for speed); None means anywhere in the footprint.
    """
    fp = footprint(uav_xyz, settings.field_of_view_deg)
    floaters = np.asarray(floaters_xy, dtype=float).reshape(-1, 2)
    fx0, fy0 = fp[0]
    fx1, fy1 = fp[2]
    inside = ((floaters[:, 0] >= fx0) & (floaters[:, 0] <= fx1)
              & (floaters[:, 1] >= fy0) & (floaters[:, 1] <= fy1))
    seen = inside & (rng.random(len(floaters)) >= settings.miss_probability)
    idx = np.flatnonzero(seen)
    true_xy = floaters[idx] + settings.position_sigma_m * rng.standard_normal((len(idx), 2))
    true_conf = rng.uniform(*TRUE_CONFIDENCE, len(idx))

    n_false = int(rng.poisson(settings.false_positive_rate)) if settings.false_positive_rate > 0 else 0
    false_xy = _uniform_on(water, (fx0, fy0, fx1, fy1), n_false, rng)   # the footprint is its own bounding box
    false_conf = rng.uniform(*FALSE_CONFIDENCE, len(false_xy))

    xy = np.vstack([true_xy, false_xy])
    source = np.concatenate([idx, -np.ones(len(false_xy), dtype=int)]).astype(int)
    conf = np.concatenate([true_conf, false_conf])
    order = rng.permutation(len(xy))
    return CameraFrame(float(t_s), fp, xy[order], np.full(len(xy), settings.position_sigma_m),
                       conf[order], source[order])
