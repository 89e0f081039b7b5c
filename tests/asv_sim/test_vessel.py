"""3-DOF vessel model (asv_sim.vessel): the paper's limits, current coupling, stability."""
import math

import numpy as np
import pytest

from asv_world.scenario import parse_scenario
from asv_sim.vessel import Vessel, VesselParams, VesselState

DT = 0.05


def run(vessel, seconds, dt=DT, *, u_ref=None, r_ref=0.0, thrust=None, moment=0.0, current=(0.0, 0.0)):
    for _ in range(int(round(seconds / dt))):
        if thrust is not None:
            vessel.step(thrust, moment, current, dt)
        else:
            vessel.step_velocity_setpoint(u_ref, r_ref, current, dt)
    return vessel.state


@pytest.mark.parametrize("vmax, amax", [(0.8, 0.8), (0.5, 0.2), (1.5, 1.0)])
def test_top_speed_is_the_limit(vmax, amax):
    p = VesselParams(max_speed_mps=vmax, max_accel_mps2=amax)
    v = Vessel(p, VesselState())
    speeds = []
    for _ in range(int(60.0 / DT)):
        v.step_velocity_setpoint(10.0 * vmax, 0.0, (0.0, 0.0), DT)    # far beyond the limit
        speeds.append(v.state.u)
    assert max(speeds) <= vmax + 1e-9
    assert speeds[-1] == pytest.approx(vmax, rel=0.01)
    # full thrust alone also ends at exactly the top speed
    w = Vessel(p, VesselState())
    assert run(w, 60.0, thrust=1e9).u == pytest.approx(vmax, rel=1e-3)


def test_default_boat_reaches_0p8_within_seconds():
    v = Vessel(VesselParams(), VesselState())
    s = run(v, 5.0, u_ref=0.8)
    assert 0.78 <= s.u <= 0.8 + 1e-9


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.1])
def test_acceleration_from_rest_is_the_limit(dt):
    p = VesselParams()                      # 0.8 m/s^2 (paper)
    v = Vessel(p, VesselState())
    v.step(1e9, 0.0, (0.0, 0.0), dt)        # clamped to the thrust limit
    assert v.state.u / dt == pytest.approx(0.8, rel=0.05)
    assert v.thrust_n == pytest.approx(p.max_thrust_n)
    # the speed loop commands full thrust from rest: mean acceleration over the first 0.2 s
    w = Vessel(p, VesselState())
    s = run(w, 0.2, dt, u_ref=0.8)
    assert 0.9 * 0.8 <= s.u / 0.2 <= 0.8 + 1e-9


@pytest.mark.parametrize("current", [(0.0, 0.0), (0.1, 0.0), (0.0, 0.15), (-0.07, 0.05)])
def test_unpowered_drifts_with_the_current(current):
    v = Vessel(VesselParams(), VesselState(x=1.0, y=2.0, yaw=0.3))
    s = run(v, 30.0, thrust=0.0, current=current)
    assert s.x == pytest.approx(1.0 + current[0] * 30.0, abs=1e-9)
    assert s.y == pytest.approx(2.0 + current[1] * 30.0, abs=1e-9)
    assert v.ground_velocity(current) == pytest.approx(current, abs=1e-12)


def test_coasting_boat_ends_at_the_current_speed():
    c = (0.05, 0.1)
    v = Vessel(VesselParams(), VesselState(u=0.8, v=0.1, r=0.5))
    run(v, 60.0, thrust=0.0, current=c)
    gv = v.ground_velocity(c)
    assert math.hypot(gv[0] - c[0], gv[1] - c[1]) < 1e-3
    assert math.hypot(*gv) == pytest.approx(math.hypot(*c), abs=1e-3)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_yaw_rate_limit_and_yaw_acceleration(sign):
    p = VesselParams()                      # 1 rad/s, 2 rad/s^2
    v = Vessel(p, VesselState())
    v.step(0.0, sign * 1e9, (0.0, 0.0), DT)
    assert abs(v.state.r) / DT == pytest.approx(2.0, rel=0.05)
    w = Vessel(p, VesselState())
    rates = []
    for _ in range(int(20.0 / DT)):
        w.step_velocity_setpoint(0.8, sign * 5.0, (0.0, 0.0), DT)
        rates.append(w.state.r)
    assert max(abs(r) for r in rates) <= 1.0 + 1e-9
    assert rates[-1] == pytest.approx(sign * 1.0, rel=0.01)
    assert abs(w.state.v) < 0.1            # strong sway damping: little side slip at full turn


def test_moves_along_its_heading_with_enu_yaw():
    yaw = math.radians(120.0)
    v = Vessel(VesselParams(), VesselState(yaw=yaw))
    s = run(v, 10.0, u_ref=0.5)
    assert math.atan2(s.y, s.x) == pytest.approx(yaw, abs=1e-6)
    assert s.u == pytest.approx(0.5, rel=0.01)


@pytest.mark.parametrize("dt", [0.05, 0.1, 0.2])
def test_stable_under_aggressive_commands(dt):
    rng = np.random.default_rng(7)
    v = Vessel(VesselParams(), VesselState())
    p = v.params
    for _ in range(int(60.0 / dt)):
        v.step_velocity_setpoint(rng.uniform(-2, 2), rng.uniform(-5, 5), tuple(rng.uniform(-0.2, 0.2, 2)), dt)
        s = v.state
        assert all(math.isfinite(q) for q in (s.x, s.y, s.yaw, s.u, s.v, s.r))
        assert -p.max_reverse_speed_mps - 1e-9 <= s.u <= p.max_speed_mps + 1e-9
        assert abs(s.r) <= p.max_yaw_rate_radps + 1e-9
        assert -math.pi <= s.yaw < math.pi


def test_non_finite_commands_do_not_poison_the_state():
    v = Vessel(VesselParams(), VesselState(u=0.5))
    v.step(float("nan"), float("inf"), (0.0, 0.0), DT)
    v.step_velocity_setpoint(float("nan"), float("nan"), (0.0, 0.0), DT)
    s = v.state
    assert all(math.isfinite(q) for q in (s.x, s.y, s.yaw, s.u, s.v, s.r))


@pytest.mark.parametrize("field, value", [
    ("mass_kg", 0.0), ("max_speed_mps", -0.8), ("max_accel_mps2", float("nan")),
    ("max_yaw_rate_radps", 0.0), ("hull_radius_m", float("inf")), ("linear_damping_fraction", 1.5),
    ("reverse_thrust_ratio", -0.1), ("speed_kp_per_s", -1.0),
])
def test_params_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        VesselParams(**{field: value})


def test_params_from_scenario_and_derived_damping():
    sc = parse_scenario({
        "description": "d", "area": {"x_min": 0, "y_min": 0, "x_max": 10, "y_max": 10},
        "boat": {"start": {"x": 1, "y": 1}, "max_speed_mps": 0.7, "max_accel_mps2": 0.2, "hull_radius_m": 0.3},
        "mission": {"final_target": [9, 9]}, "floaters": {"positions": []}})
    p = VesselParams.from_scenario(sc)
    assert (p.max_speed_mps, p.max_accel_mps2, p.hull_radius_m) == (0.7, 0.2, 0.3)
    # the derived drag balances the full thrust exactly at top speed
    assert p.surge_drag_n(p.max_speed_mps) == pytest.approx(p.max_thrust_n)
    assert p.yaw_drag_nm(p.max_yaw_rate_radps) == pytest.approx(p.max_moment_nm)
