"""3-DOF surface vessel (surge u, sway v, yaw rate r) in a water current (pure Python).

Frames: the body frame is FLU (x forward, y left), the map is ENU, yaw from east, CCW.
The state's ``u, v`` are velocities *through the water*; the ground velocity is
``R(yaw) [u, v] + current(x, y, t)``. With velocities relative to an (irrotational, slowly
varying) current the equations of motion are the still-water ones (Fossen's relative-velocity
form)::

    m  (du/dt - v r) = T - X_u u - X_uu |u| u          (surge: thrust T)
    m  (dv/dt + u r) =   - Y_v v - Y_vv |v| v          (sway: strongly damped, no lateral thruster)
    Iz  dr/dt        = N - N_r r - N_rr |r| r          (yaw: moment N)

The damping terms are *derived* from the limits (paper section 4.1: 0.8 m/s top speed,
0.8 m/s^2 acceleration): the full forward thrust is ``m * max_accel_mps2`` (so the acceleration
from rest at full thrust is exactly ``max_accel_mps2``) and the surge drag at ``max_speed_mps``
equals that thrust (so the top speed through the water is exactly ``max_speed_mps``). The yaw
axis is derived the same way from ``max_yaw_accel_radps2`` and ``max_yaw_rate_radps``.

Integration: semi-implicit Euler at ``dt`` -- the damping is treated implicitly, so the model is
stable for any dt (it stays accurate for dt up to ~0.1 s); the pose is advanced with the new
velocities.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from asv_common.geometry import wrap_angle


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@dataclass(frozen=True)
class VesselParams:
    """Vessel limits, damping split and autopilot inner-loop gains (SI units)."""
    mass_kg: float = 165.0  # boat mass (paper prototype: 165 kg) [kg]
    max_speed_mps: float = 0.8  # top surge speed through water [m/s]
    max_accel_mps2: float = 0.8  # acceleration from rest at full thrust [m/s^2]
    max_yaw_rate_radps: float = 1.0  # top yaw rate [rad/s]
    max_yaw_accel_radps2: float = 2.0  # yaw acceleration from rest at full moment [rad/s^2]
    hull_radius_m: float = 0.25  # hull disc radius (also the yaw radius of gyration) [m]
    linear_damping_fraction: float = 0.3  # share of the drag at top speed that is linear (rest quadratic)
    sway_damping_per_s: float = 10.0  # linear sway damping Y_v / m [1/s]
    sway_quadratic_damping_per_m: float = 10.0  # quadratic sway damping Y_vv / m [1/m]
    reverse_thrust_ratio: float = 0.5  # astern thrust limit as a fraction of the ahead limit
    speed_kp_per_s: float = 3.0  # surge speed loop P gain (thrust / m per m/s error) [1/s]
    speed_ki_per_s2: float = 1.0  # surge speed loop I gain [1/s^2]
    yaw_rate_kp_per_s: float = 6.0  # yaw rate loop P gain (moment / Iz per rad/s error) [1/s]
    yaw_rate_ki_per_s2: float = 2.0  # yaw rate loop I gain [1/s^2]

    def __post_init__(self) -> None:
        for f in ("mass_kg", "max_speed_mps", "max_accel_mps2", "max_yaw_rate_radps",
                  "max_yaw_accel_radps2", "hull_radius_m", "sway_damping_per_s"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{f}: must be a finite number > 0, got {v!r}")
        for f in ("sway_quadratic_damping_per_m", "speed_kp_per_s", "speed_ki_per_s2",
                  "yaw_rate_kp_per_s", "yaw_rate_ki_per_s2"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{f}: must be a finite number >= 0, got {v!r}")
        for f in ("linear_damping_fraction", "reverse_thrust_ratio"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"{f}: must be in [0, 1], got {v!r}")

    @classmethod
    def from_scenario(cls, scenario, **overrides) -> "VesselParams":
        """Limits and hull size from a Scenario (asv_world.scenario); other fields default."""
        kw = dict(max_speed_mps=scenario.max_speed_mps, max_accel_mps2=scenario.max_accel_mps2,
                  hull_radius_m=scenario.hull_radius_m)
        kw.update(overrides)
        return cls(**kw)

    # ---- derived terms (the damping that makes the limits hold) ----
    @property
    def max_thrust_n(self) -> float:
        return self.mass_kg * self.max_accel_mps2

    @property
    def min_thrust_n(self) -> float:
        return -self.reverse_thrust_ratio * self.max_thrust_n

    @property
    def surge_linear_damping_kgps(self) -> float:          # X_u [kg/s]
        return self.linear_damping_fraction * self.max_thrust_n / self.max_speed_mps

    @property
    def surge_quadratic_damping_kgpm(self) -> float:       # X_uu [kg/m]
        return (1.0 - self.linear_damping_fraction) * self.max_thrust_n / self.max_speed_mps ** 2

    @property
    def inertia_kgm2(self) -> float:                        # Iz [kg m^2]
        return self.mass_kg * self.hull_radius_m ** 2

    @property
    def max_moment_nm(self) -> float:
        return self.inertia_kgm2 * self.max_yaw_accel_radps2

    @property
    def yaw_linear_damping(self) -> float:                  # N_r [N m s]
        return self.linear_damping_fraction * self.max_moment_nm / self.max_yaw_rate_radps

    @property
    def yaw_quadratic_damping(self) -> float:               # N_rr [N m s^2]
        return (1.0 - self.linear_damping_fraction) * self.max_moment_nm / self.max_yaw_rate_radps ** 2

    @property
    def max_reverse_speed_mps(self) -> float:
        """Terminal astern speed at the astern thrust limit."""
        a, b, t = self.surge_quadratic_damping_kgpm, self.surge_linear_damping_kgps, -self.min_thrust_n
        if a <= 0.0:
            return t / b
        return (-b + math.sqrt(b * b + 4.0 * a * t)) / (2.0 * a)

    def surge_drag_n(self, u: float) -> float:
        return self.surge_linear_damping_kgps * u + self.surge_quadratic_damping_kgpm * abs(u) * u

    def yaw_drag_nm(self, r: float) -> float:
        return self.yaw_linear_damping * r + self.yaw_quadratic_damping * abs(r) * r


@dataclass
class VesselState:
    x: float = 0.0      # map ENU [m]
    y: float = 0.0      # map ENU [m]
    yaw: float = 0.0    # ENU [rad], from east, CCW, wrapped to [-pi, pi)
    u: float = 0.0      # surge through water, FLU [m/s]
    v: float = 0.0      # sway through water, FLU (left positive) [m/s]
    r: float = 0.0      # yaw rate, CCW positive [rad/s]


class Vessel:
    """The boat: dynamics plus the autopilot's inner speed / yaw-rate loops."""

    def __init__(self, params: VesselParams, state: VesselState) -> None:
        self.params = params
        self.state = state
        self.thrust_n = 0.0          # last applied (clamped) thrust [N]
        self.moment_nm = 0.0         # last applied (clamped) yaw moment [N m]
        self._i_speed = 0.0          # integrator of the speed loop [N]
        self._i_yaw = 0.0            # integrator of the yaw-rate loop [N m]

    @property
    def throttle(self) -> float:
        """Last thrust as a fraction of the ahead limit, in [-reverse_thrust_ratio, 1]."""
        return self.thrust_n / self.params.max_thrust_n

    def reset_controller(self) -> None:
        self._i_speed = 0.0
        self._i_yaw = 0.0

    def ground_velocity(self, current_enu) -> tuple[float, float]:
        s = self.state
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        return (c * s.u - sn * s.v + float(current_enu[0]), sn * s.u + c * s.v + float(current_enu[1]))

    def step(self, thrust_n: float, moment_nm: float, current_enu, dt: float) -> None:
        """Advance dt seconds with thrust and yaw moment (clamped to the limits) in a current (ENU m/s)."""
        if not dt > 0.0:
            raise ValueError(f"dt: must be > 0, got {dt}")
        p, s = self.params, self.state
        thrust = _clamp(float(thrust_n), p.min_thrust_n, p.max_thrust_n) if math.isfinite(thrust_n) else 0.0
        moment = _clamp(float(moment_nm), -p.max_moment_nm, p.max_moment_nm) if math.isfinite(moment_nm) else 0.0
        self.thrust_n, self.moment_nm = thrust, moment
        m, iz = p.mass_kg, p.inertia_kgm2
        u, v, r = s.u, s.v, s.r
        # semi-implicit Euler: forcing explicit, damping implicit (unconditionally stable)
        u_n = (u + dt * (thrust / m + v * r)) / (1.0 + dt * (p.surge_linear_damping_kgps
                                                              + p.surge_quadratic_damping_kgpm * abs(u)) / m)
        v_n = (v - dt * u * r) / (1.0 + dt * (p.sway_damping_per_s + p.sway_quadratic_damping_per_m * abs(v)))
        r_n = (r + dt * moment / iz) / (1.0 + dt * (p.yaw_linear_damping + p.yaw_quadratic_damping * abs(r)) / iz)
        yaw = s.yaw + dt * r_n
        c, sn = math.cos(yaw), math.sin(yaw)
        s.x += dt * (c * u_n - sn * v_n + float(current_enu[0]))
        s.y += dt * (sn * u_n + c * v_n + float(current_enu[1]))
        s.yaw = wrap_angle(yaw)
        s.u, s.v, s.r = u_n, v_n, r_n

    def step_velocity_setpoint(self, u_ref_mps: float, r_ref_radps: float, current_enu, dt: float) -> None:
        """The autopilot's inner loops: feed-forward + PI surge speed -> thrust and feed-forward +
        PI yaw rate -> moment (saturated, conditional-integration anti-windup), then step()."""
        p, s = self.params, self.state
        u_ref = _clamp(float(u_ref_mps), -p.max_reverse_speed_mps, p.max_speed_mps) if math.isfinite(u_ref_mps) else 0.0
        r_ref = _clamp(float(r_ref_radps), -p.max_yaw_rate_radps, p.max_yaw_rate_radps) if math.isfinite(r_ref_radps) else 0.0
        e_u = u_ref - s.u
        t_cmd = p.surge_drag_n(u_ref) + p.mass_kg * p.speed_kp_per_s * e_u + self._i_speed
        if p.min_thrust_n < t_cmd < p.max_thrust_n:
            self._i_speed += p.mass_kg * p.speed_ki_per_s2 * e_u * dt
        e_r = r_ref - s.r
        n_cmd = p.yaw_drag_nm(r_ref) + p.inertia_kgm2 * p.yaw_rate_kp_per_s * e_r + self._i_yaw
        if -p.max_moment_nm < n_cmd < p.max_moment_nm:
            self._i_yaw += p.inertia_kgm2 * p.yaw_rate_ki_per_s2 * e_r * dt
        self.step(t_cmd, n_cmd, current_enu, dt)
