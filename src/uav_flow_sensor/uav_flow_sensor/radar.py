"""The UAV's radar surface-velocity sensor (pure numpy).

A reading is the true surface velocity averaged over the dwell window [t_end - dwell, t_end]
(midpoints of ``SUB_SAMPLES`` equal sub-intervals: a sinusoid whose period equals the dwell
averages out exactly), then

- speed noise: N(0, max(speed_noise_floor_mps, speed_noise_fraction * speed)), the measured
  speed clipped at 0;
- direction noise: N(0, direction_noise_deg);
- below ``min_detectable_speed_mps`` (of the dwell-averaged true speed) the radar sees no Doppler
  shift: it reports zero velocity with ``speed_std_mps = min_detectable_speed_mps`` (the true
  speed is somewhere in [0, min)) and ``direction_std_rad = pi / sqrt(3)`` (the standard deviation
  of a direction uniform on the circle: the direction is unknown);
- with probability ``dropout_probability`` there is no reading at all (None).

The reported ``speed_std_mps`` is the noise model evaluated at the measured speed (what the
sensor can know), ``direction_std_rad`` the configured direction noise. Every call draws exactly
three random numbers from ``rng`` (dropout, speed noise, direction noise), so a seeded stream
stays aligned whatever the outcome.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from asv_common.spec import require, spec

SUB_SAMPLES = 5                               # sub-samples of the truth over one dwell
UNKNOWN_DIRECTION_STD_RAD = math.pi / math.sqrt(3.0)


@dataclass(frozen=True)
class RadarSettings:
    speed_noise_floor_mps: float = field(default=0.01, metadata=spec("speed noise 1-sigma floor [m/s]", 0.0, 10.0))
    speed_noise_fraction: float = field(default=0.05, metadata=spec("speed noise 1-sigma as a fraction of the speed", 0.0, 10.0))
    direction_noise_deg: float = field(default=3.0, metadata=spec("direction noise 1-sigma [deg]", 0.0, 180.0))
    min_detectable_speed_mps: float = field(default=0.02, metadata=spec("slowest surface speed the radar resolves [m/s]", 0.0, 10.0))
    dropout_probability: float = field(default=0.05, metadata=spec("probability that a reading fails", 0.0, 1.0))
    dwell_s: float = field(default=3.0, metadata=spec("integration time of one reading [s]", 0.0, 600.0))

    def __post_init__(self) -> None:
        for name in ("speed_noise_floor_mps", "speed_noise_fraction", "direction_noise_deg",
                     "min_detectable_speed_mps", "dwell_s"):
            v = getattr(self, name)
            require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        require(math.isfinite(self.direction_noise_deg) and self.direction_noise_deg <= 180.0,
                "direction_noise_deg", f"must be <= 180, got {self.direction_noise_deg}")
        p = self.dropout_probability
        require(math.isfinite(p) and 0.0 <= p <= 1.0, "dropout_probability", f"must be in [0, 1], got {p}")


@dataclass(frozen=True, eq=False)
class FlowReading:
    t_s: float                 # end of the dwell [s sim]
    xy: np.ndarray             # (2,) sampled point, map ENU [m]
    velocity: np.ndarray       # (2,) measured surface velocity, map ENU [m/s]
    speed_std_mps: float       # 1-sigma of the speed [m/s]
    direction_std_rad: float   # 1-sigma of the direction [rad]
    dwell_s: float             # integration time [s]


def speed_std(speed_mps: float, settings: RadarSettings) -> float:
    """1-sigma speed noise at a given speed: max(floor, fraction * speed)."""
    return max(settings.speed_noise_floor_mps, settings.speed_noise_fraction * abs(speed_mps))


def dwell_mean_velocity(flow, xy: np.ndarray, t_end_s: float, dwell_s: float) -> np.ndarray:
    """True velocity averaged over [t_end - dwell, t_end] (midpoint rule, SUB_SAMPLES sub-samples)."""
    times = (t_end_s - dwell_s * (np.arange(SUB_SAMPLES) + 0.5) / SUB_SAMPLES) if dwell_s > 0.0 else [t_end_s]
    return np.mean([flow.velocity(xy, float(t)) for t in times], axis=0)


def measure(flow, xy, t_end_s: float, settings: RadarSettings,
            rng: np.random.Generator) -> FlowReading | None:
    """One radar reading at xy completed at t_end_s; flow is the truth (asv_world.flow.FlowModel).

    None on dropout. See the module docstring for the noise model.
    """
    xy = np.asarray(xy, dtype=float).reshape(2)
    u_drop, z_speed, z_dir = rng.random(), rng.standard_normal(), rng.standard_normal()
    if u_drop < settings.dropout_probability:
        return None
    v_true = dwell_mean_velocity(flow, xy, float(t_end_s), settings.dwell_s)
    speed = float(np.hypot(v_true[0], v_true[1]))
    if speed < settings.min_detectable_speed_mps:
        return FlowReading(float(t_end_s), xy.copy(), np.zeros(2), settings.min_detectable_speed_mps,
                           UNKNOWN_DIRECTION_STD_RAD, settings.dwell_s)
    measured_speed = max(0.0, speed + speed_std(speed, settings) * z_speed)
    sigma_dir = math.radians(settings.direction_noise_deg)
    direction = math.atan2(v_true[1], v_true[0]) + sigma_dir * z_dir
    velocity = measured_speed * np.array([math.cos(direction), math.sin(direction)])
    return FlowReading(float(t_end_s), xy.copy(), velocity, speed_std(measured_speed, settings),
                       sigma_dir, settings.dwell_s)
