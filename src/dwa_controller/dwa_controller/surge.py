"""Surge through the water for the dynamic window (pure python).

The dynamic window is built around the boat's present surge through the water. Measured, that is
the ground velocity minus the estimated current along the bow; where the current estimate is off
(in the vortex case by up to 0.2 m/s inside the cores the UAV survey cannot resolve) the window
sits around a wrong speed: the boat commanded 0.1 m/s, its "measured" surge read 0.03 m/s, the
next window topped out near 0.08 m/s, and it crept for 10 s. The autopilot tracks the commanded
surge with a bounded acceleration, so the controller's own model of that response -- the last
estimate ramped towards the last command at ``max_accel_mps2`` -- is the better estimate, as long
as it agrees with the measurement to within ``tolerance_mps``; beyond that (the boat was held,
pushed, or the link was down) the measurement wins and the model restarts from it.
"""
from __future__ import annotations

import math


class SurgeEstimator:
    def __init__(self, max_accel_mps2: float, tolerance_mps: float) -> None:
        if not (math.isfinite(max_accel_mps2) and max_accel_mps2 > 0.0):
            raise ValueError(f"max_accel_mps2: must be finite and > 0, got {max_accel_mps2}")
        if not (math.isfinite(tolerance_mps) and tolerance_mps >= 0.0):
            raise ValueError(f"tolerance_mps: must be finite and >= 0, got {tolerance_mps}")
        self.max_accel_mps2 = float(max_accel_mps2)
        self.tolerance_mps = float(tolerance_mps)
        self._v: float | None = None       # estimate at _t [m/s]
        self._t: float | None = None
        self._cmd: float | None = None     # last commanded surge [m/s]
        self.model_used = False            # the last estimate came from the model

    def estimate(self, t_s: float, measured_mps: float) -> float:
        """Surge at t_s given the measured one (ground velocity minus current, along the bow)."""
        v = float(measured_mps)
        self.model_used = False
        if self._v is not None and self._t is not None and self._cmd is not None and t_s >= self._t:
            step = self.max_accel_mps2 * (t_s - self._t)
            model = self._v + min(max(self._cmd - self._v, -step), step)
            if abs(model - v) <= self.tolerance_mps:
                v, self.model_used = model, True
        self._v, self._t = v, float(t_s)
        return v

    def commanded(self, v_mps: float) -> None:
        self._cmd = float(v_mps)

    def reset(self) -> None:
        self._v = self._t = self._cmd = None
        self.model_used = False
