"""Surge estimate for the dynamic window: the modelled response to the commands, unless the
measurement (ground velocity minus the estimated current) disagrees by more than the tolerance."""
import math

import pytest

from dwa_controller.surge import SurgeEstimator


def test_follows_the_command_at_the_acceleration_limit_while_the_measurement_agrees():
    est = SurgeEstimator(max_accel_mps2=0.2, tolerance_mps=0.3)
    assert est.estimate(0.0, 0.02) == pytest.approx(0.02) and not est.model_used   # no command yet
    est.commanded(0.7)
    v = [est.estimate(0.1 * k, 0.02) for k in range(1, 11)]
    # the model ramps 0.02 m/s per 0.1 s although the (current-biased) measurement stays at 0.02
    assert v == pytest.approx([0.02 + 0.02 * k for k in range(1, 11)]) and est.model_used


def test_the_measurement_wins_when_it_disagrees_beyond_the_tolerance():
    est = SurgeEstimator(max_accel_mps2=0.8, tolerance_mps=0.3)
    est.estimate(0.0, 0.5)
    est.commanded(0.6)
    assert est.estimate(0.1, 0.1) == pytest.approx(0.1) and not est.model_used     # held back: 0.48 off
    est.commanded(0.6)
    assert est.estimate(0.2, 0.1) == pytest.approx(0.18) and est.model_used        # restarts from it


def test_model_reaches_the_command_and_stays_there():
    est = SurgeEstimator(max_accel_mps2=1.0, tolerance_mps=1.0)
    est.estimate(0.0, 0.0)
    est.commanded(0.3)
    assert est.estimate(5.0, 0.2) == pytest.approx(0.3)
    est.commanded(0.0)
    assert est.estimate(5.1, 0.2) == pytest.approx(0.2)
    est.reset()
    assert est.estimate(6.0, 0.05) == pytest.approx(0.05) and not est.model_used


@pytest.mark.parametrize("tolerance", [0.0, 1e-9])
def test_zero_tolerance_means_measured(tolerance):
    est = SurgeEstimator(max_accel_mps2=0.5, tolerance_mps=tolerance)
    est.estimate(0.0, 0.1)
    est.commanded(0.5)
    assert est.estimate(0.1, 0.1) == pytest.approx(0.1)


@pytest.mark.parametrize("accel,tol", [(0.0, 0.3), (-1.0, 0.3), (math.nan, 0.3), (0.5, -0.1), (0.5, math.inf)])
def test_rejects_bad_settings(accel, tol):
    with pytest.raises(ValueError):
        SurgeEstimator(accel, tol)
