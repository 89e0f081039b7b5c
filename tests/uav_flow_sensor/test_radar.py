"""Radar readings against the true flow: unbiased, noise max(0.01, 5 %), dropouts, dead band."""
import math

import numpy as np
import pytest

from asv_world.flow import AcceleratingFlow, FlowModel, PeriodicFlow, UniformFlow
from uav_flow_sensor.radar import UNKNOWN_DIRECTION_STD_RAD, RadarSettings, measure

N = 3000


def _readings(flow, settings, seed, n=N, xy=(3.0, 4.0), t=10.0):
    rng = np.random.default_rng(seed)
    return [measure(flow, xy, t, settings, rng) for _ in range(n)]


@pytest.mark.parametrize("speed", [0.05, 0.1, 0.2, 0.5, 1.5])
@pytest.mark.parametrize("seed", [1, 2])
def test_speed_error_is_unbiased_with_the_specified_std(speed, seed):
    heading = 0.7
    flow = FlowModel((UniformFlow((speed * math.cos(heading), speed * math.sin(heading))),))
    s = RadarSettings(dropout_probability=0.0)
    readings = _readings(flow, s, seed)
    speeds = np.array([np.hypot(*r.velocity) for r in readings])
    err = speeds - speed
    expected = max(0.01, 0.05 * speed)
    assert abs(err.mean()) < 4 * expected / math.sqrt(N)
    assert err.std() == pytest.approx(expected, rel=0.08)
    # the reported std is the noise model at the measured speed
    assert np.median([r.speed_std_mps for r in readings]) == pytest.approx(expected, rel=0.05)
    heading_err = np.array([math.atan2(r.velocity[1], r.velocity[0]) for r in readings]) - heading
    assert abs(heading_err.mean()) < 4 * math.radians(3.0) / math.sqrt(N)
    assert heading_err.std() == pytest.approx(math.radians(3.0), rel=0.08)
    assert all(r.direction_std_rad == pytest.approx(math.radians(3.0)) for r in readings[:10])


@pytest.mark.parametrize("p", [0.0, 0.05, 0.3, 1.0])
def test_dropout_rate(p):
    flow = FlowModel((UniformFlow((0.0, 0.1)),))
    readings = _readings(flow, RadarSettings(dropout_probability=p), seed=7)
    rate = sum(r is None for r in readings) / N
    assert abs(rate - p) <= 4 * math.sqrt(p * (1 - p) / N) + 1e-12


@pytest.mark.parametrize("speed,detected", [(0.0, False), (0.015, False), (0.0199, False), (0.0201, True), (0.03, True)])
def test_below_the_min_detectable_speed_reports_zero(speed, detected):
    flow = FlowModel((UniformFlow((speed, 0.0)),))
    s = RadarSettings(dropout_probability=0.0)
    readings = _readings(flow, s, seed=3, n=50)
    if detected:
        assert np.mean([np.hypot(*r.velocity) for r in readings]) == pytest.approx(speed, abs=0.004)
    for r in readings:
        if detected:                               # a noisy reading (the speed may round to 0 after noise)
            assert r.direction_std_rad == pytest.approx(math.radians(3.0))
        else:
            assert np.all(r.velocity == 0.0)
            assert r.speed_std_mps == s.min_detectable_speed_mps
            assert r.direction_std_rad == pytest.approx(UNKNOWN_DIRECTION_STD_RAD)


def test_reading_averages_the_truth_over_the_dwell():
    quiet = RadarSettings(speed_noise_floor_mps=0.0, speed_noise_fraction=0.0, direction_noise_deg=0.0,
                          dropout_probability=0.0, dwell_s=3.0)
    accel = FlowModel((AcceleratingFlow((0.0, 0.01)),))
    r = measure(accel, (1.0, 1.0), 10.0, quiet, np.random.default_rng(0))
    assert r.velocity == pytest.approx([0.0, 0.01 * 8.5])          # the window's mid-time velocity
    assert (r.t_s, r.dwell_s) == (10.0, 3.0) and np.allclose(r.xy, [1.0, 1.0])
    # a fluctuation whose period equals the dwell averages out; without a dwell it does not
    wave = FlowModel((UniformFlow((0.0, 0.1)), PeriodicFlow((0.0, 0.05), period_s=3.0, phase_rad=0.4)))
    assert measure(wave, (0, 0), 7.0, quiet, np.random.default_rng(0)).velocity[1] == pytest.approx(0.1, abs=1e-12)
    instant = RadarSettings(**{**quiet.__dict__, "dwell_s": 0.0})
    v = measure(wave, (0, 0), 7.0, instant, np.random.default_rng(0)).velocity[1]
    assert v == pytest.approx(0.1 + 0.05 * math.sin(2 * math.pi * 7.0 / 3.0 + 0.4))


def test_seeded_stream_is_reproducible_and_aligned():
    flow = FlowModel((UniformFlow((0.05, 0.1)),))
    s = RadarSettings(dropout_probability=0.3)
    a = _readings(flow, s, seed=11, n=200)
    b = _readings(flow, s, seed=11, n=200)
    assert [None if r is None else tuple(r.velocity) for r in a] == [None if r is None else tuple(r.velocity) for r in b]
    rng = np.random.default_rng(5)
    measure(flow, (0, 0), 1.0, s, rng)
    ref = np.random.default_rng(5)
    ref.random(3)                                  # every call draws exactly three numbers
    assert rng.random() == ref.random()


@pytest.mark.parametrize("field_name,value", [("speed_noise_floor_mps", -0.01), ("speed_noise_fraction", math.nan),
                                              ("direction_noise_deg", 200.0), ("min_detectable_speed_mps", -1.0),
                                              ("dropout_probability", 1.5), ("dwell_s", -3.0)])
def test_settings_reject_bad_values_naming_the_field(field_name, value):
    with pytest.raises(ValueError, match=field_name):
        RadarSettings(**{field_name: value})
