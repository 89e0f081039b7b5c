"""True surface-current models of the simulator (pure numpy).

A flow model is a sum of terms, each a function of position (map ENU, metres) and sim time
(seconds) returning the surface velocity (m/s, ENU). Terms follow the paper's cases
(section 4): uniform flow, a periodic fluctuation, a non-periodic accelerating flow and local
vortices.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np


def _vec2(v: Sequence[float], name: str) -> tuple[float, float]:
    if len(v) != 2:
        raise ValueError(f"{name}: expected [x, y], got {list(v)!r}")
    x, y = float(v[0]), float(v[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name}: values must be finite, got {list(v)!r}")
    return (x, y)


@dataclass(frozen=True)
class UniformFlow:
    velocity_mps: tuple[float, float]  # ENU [m/s]

    def __post_init__(self) -> None:
        object.__setattr__(self, "velocity_mps", _vec2(self.velocity_mps, "velocity_mps"))

    def velocity(self, xy: np.ndarray, t: float) -> np.ndarray:
        out = np.empty(np.shape(xy), dtype=float)
        out[..., 0] = self.velocity_mps[0]
        out[..., 1] = self.velocity_mps[1]
        return out


@dataclass(frozen=True)
class PeriodicFlow:
    """v(t) = amplitude * sin(2 pi t / period + phase), the same everywhere."""
    amplitude_mps: tuple[float, float]  # ENU [m/s]
    period_s: float
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude_mps", _vec2(self.amplitude_mps, "amplitude_mps"))
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise ValueError(f"period_s: must be > 0, got {self.period_s}")
        if not math.isfinite(self.phase_rad):
            raise ValueError(f"phase_rad: must be finite, got {self.phase_rad}")

    def velocity(self, xy: np.ndarray, t: float) -> np.ndarray:
        s = math.sin(2.0 * math.pi * t / self.period_s + self.phase_rad)
        out = np.empty(np.shape(xy), dtype=float)
        out[..., 0] = self.amplitude_mps[0] * s
        out[..., 1] = self.amplitude_mps[1] * s
        return out


@dataclass(frozen=True)
class AcceleratingFlow:
    """v(t) = acceleration * max(0, t - start_s), magnitude capped at max_speed_mps."""
    acceleration_mps2: tuple[float, float]  # ENU [m/s^2]
    start_s: float = 0.0
    max_speed_mps: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "acceleration_mps2", _vec2(self.acceleration_mps2, "acceleration_mps2"))
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            raise ValueError(f"start_s: must be >= 0, got {self.start_s}")
        if not (math.isfinite(self.max_speed_mps) and self.max_speed_mps > 0.0):
            raise ValueError(f"max_speed_mps: must be > 0, got {self.max_speed_mps}")

    def velocity(self, xy: np.ndarray, t: float) -> np.ndarray:
        ax, ay = self.acceleration_mps2
        dt = max(0.0, t - self.start_s)
        vx, vy = ax * dt, ay * dt
        mag = math.hypot(vx, vy)
        if mag > self.max_speed_mps:
            vx, vy = vx * self.max_speed_mps / mag, vy * self.max_speed_mps / mag
        out = np.empty(np.shape(xy), dtype=float)
        out[..., 0] = vx
        out[..., 1] = vy
        return out


@dataclass(frozen=True)
class VortexFlow:
    """Lamb-Oseen vortex: v_theta(r) = Gamma / (2 pi r) * (1 - exp(-r^2 / rc^2)); CCW for Gamma > 0."""
    center: tuple[float, float]  # map ENU [m]
    circulation_m2ps: float       # Gamma [m^2/s]
    core_radius_m: float          # rc [m]

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec2(self.center, "center"))
        if not math.isfinite(self.circulation_m2ps):
            raise ValueError(f"circulation_m2ps: must be finite, got {self.circulation_m2ps}")
        if not (math.isfinite(self.core_radius_m) and self.core_radius_m > 0.0):
            raise ValueError(f"core_radius_m: must be > 0, got {self.core_radius_m}")

    def tangential_speed(self, r: np.ndarray) -> np.ndarray:
        r = np.asarray(r, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            v = self.circulation_m2ps / (2.0 * np.pi * r) * (1.0 - np.exp(-(r * r) / self.core_radius_m ** 2))
        return np.where(r > 1e-12, v, 0.0)

    def velocity(self, xy: np.ndarray, t: float) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        dx = xy[..., 0] - self.center[0]
        dy = xy[..., 1] - self.center[1]
        r = np.hypot(dx, dy)
        vt = self.tangential_speed(r)
        with np.errstate(divide="ignore", invalid="ignore"):
            ux = np.where(r > 1e-12, -dy / r, 0.0)
            uy = np.where(r > 1e-12, dx / r, 0.0)
        out = np.empty(xy.shape, dtype=float)
        out[..., 0] = vt * ux
        out[..., 1] = vt * uy
        return out


FlowTerm = UniformFlow | PeriodicFlow | AcceleratingFlow | VortexFlow

FLOW_TERM_TYPES: dict[str, type] = {
    "uniform": UniformFlow,
    "periodic": PeriodicFlow,
    "accelerating": AcceleratingFlow,
    "vortex": VortexFlow,
}


@dataclass(frozen=True)
class FlowModel:
    """Sum of flow terms. An empty model is still water."""
    terms: tuple[FlowTerm, ...] = ()

    def velocity(self, xy, t: float) -> np.ndarray:
        """Surface velocity at xy (shape (..., 2), map ENU m) and sim time t [s] -> (..., 2) m/s."""
        xy = np.asarray(xy, dtype=float)
        out = np.zeros(xy.shape, dtype=float)
        for term in self.terms:
            out += term.velocity(xy, t)
        return out

    def advect_rk4(self, xy, t: float, dt: float) -> np.ndarray:
        """One classical RK4 step of dx/dt = v(x, t)."""
        xy = np.asarray(xy, dtype=float)
        k1 = self.velocity(xy, t)
        k2 = self.velocity(xy + 0.5 * dt * k1, t + 0.5 * dt)
        k3 = self.velocity(xy + 0.5 * dt * k2, t + 0.5 * dt)
        k4 = self.velocity(xy + dt * k3, t + dt)
        return xy + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def describe(self) -> str:
        if not self.terms:
            return "still water"
        return " + ".join(type(t).__name__.replace("Flow", "").lower() for t in self.terms)
