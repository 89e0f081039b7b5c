"""Floater tracks as flow readings (drift_predictor.drifters): the sampler, and what the readings do
to a field fit whose survey confounds time with position."""
from __future__ import annotations

import math

import numpy as np
import pytest

from asv_common.status import TrackStatus
from drift_predictor.drifters import DrifterSampler, DrifterSettings
from drift_predictor.field import FieldSettings, FlowSamples, fit_field
from drift_predictor.prediction import TrackState

_COV = np.diag([0.01, 0.01, 0.06 ** 2, 0.05 ** 2])
ON = DrifterSettings(enabled=True)


def _track(tid: int, status: int = TrackStatus.CONFIRMED, vel_std: float = 0.06) -> TrackState:
    cov = _COV.copy()
    cov[2, 2] = vel_std ** 2
    return TrackState(tid, [1.0 + tid, 2.0], [0.01, 0.1 * tid], cov, status)


def test_a_reading_is_the_tracks_position_velocity_and_scaled_std():
    s = ON
    got = DrifterSampler(s).take([_track(1), _track(2)], 12.0)
    assert len(got) == 2
    np.testing.assert_allclose(got.t_s, [12.0, 12.0])
    np.testing.assert_allclose(got.xy, [[2.0, 2.0], [3.0, 2.0]])
    np.testing.assert_allclose(got.velocity, [[0.01, 0.1], [0.01, 0.2]])
    np.testing.assert_allclose(got.std, [[0.06 * s.std_scale, 0.05 * s.std_scale]] * 2)
    np.testing.assert_allclose(got.dwell_s, [s.dwell_s] * 2)


@pytest.mark.parametrize("status", [TrackStatus.TENTATIVE, TrackStatus.LOST, TrackStatus.COLLECTED])
def test_only_confirmed_tracks_give_readings(status):
    assert len(DrifterSampler(ON).take([_track(1, status)], 5.0)) == 0


def test_a_track_unsure_of_its_velocity_gives_none():
    s = ON
    sampler = DrifterSampler(s)
    assert len(sampler.take([_track(1, vel_std=s.max_velocity_std_mps * 1.01)], 5.0)) == 0
    assert len(sampler.take([_track(1, vel_std=s.max_velocity_std_mps * 0.99)], 10.0)) == 1


@pytest.mark.parametrize("offset", [0.0, 0.3])
def test_every_track_once_per_period_at_the_first_message_of_it(offset):
    sampler = DrifterSampler(DrifterSettings(enabled=True, period_s=5.0))
    times = offset + np.arange(0.0, 20.01, 0.5)
    counts = [len(sampler.take([_track(1), _track(2)], float(t))) for t in times]
    assert [round(t, 6) for t, c in zip(times, counts) if c] == [round(offset + k, 6) for k in (0.0, 5.0, 10.0, 15.0, 20.0)]
    assert set(counts) == {0, 2}


def test_a_track_confirmed_mid_period_waits_for_the_next():
    sampler = DrifterSampler(DrifterSettings(enabled=True, period_s=5.0))
    assert len(sampler.take([_track(1)], 5.0)) == 1
    assert len(sampler.take([_track(1), _track(2)], 6.0)) == 0
    assert len(sampler.take([_track(1), _track(2)], 10.0)) == 2


def test_off_by_default_gives_nothing():
    assert not DrifterSettings().enabled
    assert len(DrifterSampler().take([_track(1)], 5.0)) == 0


@pytest.mark.parametrize("kw,name", [({"period_s": 0.0}, "period_s"), ({"std_scale": 0.5}, "std_scale"),
                                     ({"max_velocity_std_mps": math.nan}, "max_velocity_std_mps"),
                                     ({"dwell_s": -1.0}, "dwell_s")])
def test_settings_reject_bad_values(kw, name):
    with pytest.raises(ValueError, match=name):
        DrifterSettings(**kw)


def _truth_v(t):
    return 0.05 + 0.002 * np.asarray(t)          # the accelerating scenario's northward current [m/s]


def _survey(t_now: float, rng) -> FlowSamples:
    """The radar along three lawnmower lines, one reading every 4.2 s: time and y go together."""
    pts = np.array([(x, y) for y, xs in ((0.5, (0.5, 4.1, 7.7)), (5.0, (7.7, 4.1, 0.5)), (9.5, (0.5, 4.1, 7.7)))
                    for x in xs])
    t = 3.1 + 4.2 * np.arange(len(pts))
    k = t <= t_now
    n = int(k.sum())
    vel = np.c_[np.zeros(n), _truth_v(t[k]) + rng.normal(0.0, 0.005, n)]
    return FlowSamples(t[k], pts[k], vel, np.full((n, 2), 0.006), np.full(n, 3.0))


def _drifters(t_now: float, rng) -> FlowSamples:
    """Five floaters drifting with the current, tracked at 2 Hz with 0.03 m/s velocity error."""
    sampler, out = DrifterSampler(ON), FlowSamples.empty()
    xy0 = rng.uniform(1.0, 9.0, (5, 2))
    cov = np.diag([0.01, 0.01, 0.06 ** 2, 0.06 ** 2])
    for t in np.arange(5.0, t_now + 1e-9, 0.5):
        tracks = [TrackState(i + 1, xy0[i] + [0.0, 0.05 * t + 0.001 * t * t],
                             [rng.normal(0.0, 0.03), float(_truth_v(t)) + rng.normal(0.0, 0.03)], cov)
                  for i in range(5)]
        out = out.concat(sampler.take(tracks, float(t)))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("t_now", [30.0, 40.0])
def test_drifters_catch_the_acceleration_a_single_survey_confounds(seed, t_now):
    # the survey alone reads the acceleration as a north-south gradient and lags the current at the
    # area's centre by 0.02-0.04 m/s; with the tracks' readings the fit takes the trend
    rng = np.random.default_rng(seed)
    fs = FieldSettings(signal_stds_mps=(0.002, 0.005, 0.01, 0.02, 0.05, 0.12))   # the node's file
    radar = _survey(t_now, rng)
    centre = np.array([[5.0, 5.0]])
    truth = float(_truth_v(t_now))
    alone = float(fit_field(radar, fs, t_now).mean(centre, t_now)[0, 1])
    fused = float(fit_field(radar.concat(_drifters(t_now, rng)), fs, t_now).mean(centre, t_now)[0, 1])
    assert truth - alone > 0.015
    assert abs(fused - truth) < 0.015
