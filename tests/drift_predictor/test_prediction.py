"""Drift prediction core (drift_predictor.prediction) against closed-form motion."""
import math

import numpy as np
import pytest

from asv_world.flow import FlowModel, UniformFlow, VortexFlow
from drift_predictor.field import (ESTIMATED, FlowSamples, NoFlowEstimate, UniformEstimate, fit_field,
                                   fit_uniform)
from drift_predictor.prediction import (MODES, PredictionSettings, TrackState, confirmed, predict,
                                        prediction_times)
from drift_predictor.query import PredictionQuery

CHI2_2_95 = 5.991464547107979


class AnalyticField:
    """A known flow (asv_sim FlowModel or a velocity function) as a flow estimate with no error."""
    state = ESTIMATED
    sample_count = 1
    model = "analytic"

    def __init__(self, velocity_fn):
        self._v = velocity_fn

    def mean(self, xy, t_s):
        return self._v(np.asarray(xy, float).reshape(-1, 2), t_s)

    def velocity(self, xy, t_s):
        m = self.mean(xy, t_s)
        return m, np.zeros_like(m)

    def error_basis(self, xy, t_s):
        m = self.mean(xy, t_s)
        return m, np.zeros((len(m), 2, 2))


def track(i, xy, std=0.0, status=1):
    cov = np.zeros((4, 4))
    cov[0, 0] = cov[1, 1] = std ** 2
    return TrackState(i, xy, (0.0, 0.0), cov, status)


EXACT = PredictionSettings(diffusion_std_m_per_sqrt_s=0.0)


def orbit_error(radius: float, step_s: float) -> tuple[float, float]:
    """Largest position and radius error of a field-mode prediction against the closed-form orbit."""
    vortex = VortexFlow((3.5, 4.0), 1.0, 0.6)
    field = AnalyticField(lambda xy, t: FlowModel((vortex,)).velocity(xy, t))
    settings = PredictionSettings(diffusion_std_m_per_sqrt_s=0.0, step_s=step_s)
    pred = predict([track(1, (3.5 + radius, 4.0))], field, settings, 0.0, 120.0, mode="field")[0]
    omega = float(vortex.tangential_speed(np.array([radius]))[0]) / radius      # v_theta(r) / r
    ang = omega * pred.t_s
    expected = np.column_stack([3.5 + radius * np.cos(ang), 4.0 + radius * np.sin(ang)])
    r = np.hypot(pred.xy[:, 0] - 3.5, pred.xy[:, 1] - 4.0)
    return float(np.max(np.hypot(*(pred.xy - expected).T))), float(np.max(np.abs(r - radius)))


@pytest.mark.parametrize("radius", [0.3, 0.6, 1.0, 2.5])
def test_rk4_through_a_vortex_follows_the_circular_orbit(radius):
    pos_err, radius_err = orbit_error(radius, 1.0)
    assert pos_err < 5e-3 and radius_err < 1e-3      # 120 s, up to 7 turns (r = 0.3: omega dt = 0.39)


def test_rk4_converges_at_fourth_order():
    coarse, _ = orbit_error(0.3, 1.0)
    fine, _ = orbit_error(0.3, 0.5)
    assert coarse / fine > 10.0                      # RK4: at least 2^4 = 16 asymptotically


def test_field_mode_propagates_the_track_covariance_through_shear():
    """u = g y: F = [[1, g t], [0, 1]], so P(t) = F P0 F^T exactly (the flow is linear)."""
    g = 0.05
    field = AnalyticField(lambda xy, t: np.column_stack([g * xy[:, 1], np.zeros(len(xy))]))
    p0 = np.array([[0.04, 0.01], [0.01, 0.09]])
    cov4 = np.zeros((4, 4))
    cov4[:2, :2] = p0
    pred = predict([TrackState(1, (0.0, 2.0), (0.0, 0.0), cov4)], field, EXACT, 0.0, 60.0, mode="field")[0]
    for i in (10, 30, 60):
        f = np.array([[1.0, g * pred.t_s[i]], [0.0, 1.0]])
        assert pred.cov[i] == pytest.approx(f @ p0 @ f.T, abs=1e-9)
        assert pred.xy[i] == pytest.approx([g * 2.0 * pred.t_s[i], 2.0])


def test_field_mode_in_a_uniform_estimate_equals_equation_1():
    """A linear flow: the sigma points reproduce the closed form of the uniform mode exactly."""
    est = UniformEstimate(np.array([0.02, 0.1]), np.array([0.004, 0.006]), 30)
    tr = [track(1, (2.0, 3.0), std=0.1), track(2, (7.0, 1.0), std=0.2)]
    s = PredictionSettings(diffusion_std_m_per_sqrt_s=0.005)
    a = predict(tr, est, s, 5.0, mode="uniform")
    b = predict(tr, est, s, 5.0, mode="field")
    for pa, pb in zip(a, b):
        assert pa.xy == pytest.approx(pb.xy, abs=1e-9)
        assert pa.cov == pytest.approx(pb.cov, abs=1e-9)


def test_uniform_mode_is_equation_1_with_the_mean_sample_velocity():
    rng = np.random.default_rng(1)
    n = 30
    v = np.array([0.03, 0.09]) + 0.01 * rng.standard_normal((n, 2))
    s = FlowSamples(np.arange(n) * 4.0, rng.uniform(0, 10, (n, 2)), v, np.full((n, 2), 0.01), np.full(n, 3.0))
    u = fit_uniform(s)
    assert u.mean_mps == pytest.approx(v.mean(axis=0))               # equal weights: the plain mean
    vm, alpha = u.speed_mps, u.direction_rad
    pred = predict([track(4, (1.0, 2.0))], u, PredictionSettings(), 200.0, mode="uniform")[0]
    t = pred.t_s - 200.0
    assert pred.xy[:, 0] == pytest.approx(1.0 + vm * math.cos(alpha) * t)
    assert pred.xy[:, 1] == pytest.approx(2.0 + vm * math.sin(alpha) * t)


def test_none_mode_stays_put():
    est = UniformEstimate(np.array([0.0, 0.1]), np.array([0.01, 0.01]), 10)
    pred = predict([track(1, (4.0, 4.0), std=0.1)], est, PredictionSettings(), 0.0, mode="none")[0]
    assert np.all(pred.xy == [4.0, 4.0])
    assert pred.cov[0] == pytest.approx(0.01 * np.eye(2))
    assert np.all(np.diff(pred.cov[:, 0, 0]) > 0.0)                  # diffusion still grows


@pytest.mark.parametrize("mode", list(MODES))
def test_no_flow_estimate_gives_zero_drift_and_large_covariance(mode):
    s = PredictionSettings(no_flow_speed_std_mps=0.3)
    pred = predict([track(1, (4.0, 4.0), std=0.1)], NoFlowEstimate(), s, 10.0, mode=mode)[0]
    assert np.all(pred.xy == [4.0, 4.0])
    assert pred.t_s[-1] == pytest.approx(130.0)
    assert pred.cov[-1, 0, 0] >= (0.3 * 120.0) ** 2
    assert pred.cov[-1, 1, 1] >= (0.3 * 120.0) ** 2


def test_covariance_is_symmetric_psd_and_grows_with_field_uncertainty():
    rng = np.random.default_rng(2)
    flow = FlowModel((UniformFlow((0.0, 0.05)), VortexFlow((5.0, 5.0), 1.0, 0.8)))
    xy = rng.uniform(0.5, 9.5, (40, 2))
    t = np.arange(40) * 3.7
    v = flow.velocity(xy, 0.0) + 0.01 * rng.standard_normal((40, 2))
    est = fit_field(FlowSamples(t, xy, v, np.full((40, 2), 0.01), np.full(40, 3.0)))
    preds = predict([track(i, p, std=0.1) for i, p in enumerate([(2.0, 2.0), (5.0, 6.5), (8.0, 3.0)])],
                    est, PredictionSettings(), float(t[-1]))
    for p in preds:
        assert np.allclose(p.cov, np.transpose(p.cov, (0, 2, 1)))
        assert np.all(np.linalg.eigvalsh(p.cov) >= -1e-12)
        tr = np.trace(p.cov, axis1=1, axis2=2)
        assert tr[-1] > tr[10] > tr[0]


def test_predicted_ellipses_cover_the_truth_in_uniform_flow(speed=0.10):
    """Noisy survey -> field estimate -> prediction; the truth (with random walk) lies inside the
    95 % ellipse for 85-99 % of (floater, horizon) pairs and within the capture radius at 60 s."""
    flow = FlowModel((UniformFlow((0.0, speed)),))
    inside, err60 = [], []
    for seed in range(10):                 # each seed is one draw of the field's error: many seeds
        rng = np.random.default_rng(seed)
        xy = np.column_stack([np.tile(np.linspace(0.5, 9.5, 7), 5), np.repeat(np.linspace(0.5, 9.5, 5), 7)])
        n = len(xy)
        t = 3.7 * np.arange(1, n + 1)
        speed_std = np.maximum(0.01, 0.05 * speed)
        v = flow.velocity(xy, 0.0) + speed_std * rng.standard_normal((n, 2))
        est = fit_field(FlowSamples(t, xy, v, np.full((n, 2), speed_std), np.full(n, 3.0)))
        start = rng.uniform(0.5, 9.5, (10, 2))
        tracks = [track(i, start[i] + 0.1 * rng.standard_normal(2), std=0.1) for i in range(10)]
        q = PredictionQuery(predict(tracks, est, PredictionSettings(), float(t[-1]), float(t[-1]) + 60.0))
        for h in (10.0, 30.0, 60.0):
            truth = start + np.array([0.0, speed * h]) + 0.003 * math.sqrt(h) * rng.standard_normal((10, 2))
            for i in range(10):
                p, c = q.position(i, float(t[-1]) + h)
                e = truth[i] - p
                inside.append(e @ np.linalg.solve(c, e) <= CHI2_2_95)
                if h == 60.0:
                    err60.append(np.hypot(*e))
    assert 0.85 <= np.mean(inside) <= 0.99
    assert np.median(err60) < 0.35


def test_only_confirmed_tracks_and_the_time_grid():
    tracks = [track(1, (0, 0), status=1), track(2, (1, 1), status=0), track(3, (2, 2), status=2)]
    assert [t.track_id for t in confirmed(tracks)] == [1]
    s = PredictionSettings(step_s=0.5)
    times = prediction_times(10.0, 12.2, s)
    assert times[0] == 10.0 and times[-1] >= 12.2 and np.allclose(np.diff(times), 0.5)
    assert predict([], NoFlowEstimate(), s, 0.0) == []


@pytest.mark.parametrize("kwargs,name", [({"mode": "magic"}, "mode"), ({"horizon_s": 0.0}, "horizon_s"),
                                         ({"step_s": math.inf}, "step_s"),
                                         ({"diffusion_std_m_per_sqrt_s": -1.0}, "diffusion_std_m_per_sqrt_s")])
def test_settings_reject_bad_values_naming_the_field(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PredictionSettings(**kwargs)


def reference_field_prediction(tr: TrackState, flow, times: np.ndarray, q2: float):
    """The field mode restated one track and one sigma point at a time (the docstring of
    prediction._integrate_field, written out plainly): the vectorised integration must match it."""
    _, b0 = flow.error_basis(tr.xy[None], float(times[0]))
    d = b0.shape[2]
    chol = np.linalg.cholesky(tr.position_cov + 1e-12 * np.eye(2))
    start = [tr.xy.copy()] + [tr.xy + s * 2.0 * chol[:, a] for a in range(2) for s in (1.0, -1.0)]
    z = [np.zeros(d)] * 5 + [s * 2.0 * np.eye(d)[c] for c in range(d) for s in (1.0, -1.0)]
    members = start + [tr.xy.copy() for _ in range(2 * d)]
    xy, cov = [], []
    for i, t_i in enumerate(times):
        if i > 0:
            t, dt = float(times[i - 1]), float(t_i - times[i - 1])
            _, basis = flow.error_basis(members[0][None], t)
            moved = []
            for x, zj in zip(members, z):
                push = basis[0] @ zj

                def v(p, tt):
                    return flow.mean(p[None], tt)[0] + push
                k1 = v(x, t)
                k2 = v(x + 0.5 * dt * k1, t + 0.5 * dt)
                k3 = v(x + 0.5 * dt * k2, t + 0.5 * dt)
                k4 = v(x + dt * k3, t + dt)
                moved.append(x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
            members = moved
        dev = np.array(members[1:]) - members[0]
        xy.append(members[0])
        cov.append(dev.T @ dev / 8.0 + q2 * (t_i - times[0]) * np.eye(2))
    return np.array(xy), np.array(cov)


def random_fit(seed: int, *, trend: bool = False):
    """A field estimate from seeded readings over the lower half of a 10 m pond (vortex + drift),
    so tracks elsewhere start outside the estimate's tables and drift into them."""
    rng = np.random.default_rng(seed)
    flow = FlowModel((UniformFlow((0.02, 0.06)), VortexFlow((4.0, 2.5), 1.0, 0.8)))
    n = 30
    xy = rng.uniform((0.5, 0.5), (9.5, 4.5), (n, 2))
    t = np.arange(1, n + 1) * 3.7
    v = flow.velocity(xy, 0.0) + 0.01 * rng.standard_normal((n, 2))
    if trend:
        v[:, 1] += 0.002 * t
    return fit_field(FlowSamples(t, xy, v, np.full((n, 2), 0.01), np.full(n, 3.0))), float(t[-1])


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("trend", [False, True])
def test_field_mode_matches_the_per_track_per_sigma_point_reference(seed, trend):
    est, t0 = random_fit(seed, trend=trend)
    rng = np.random.default_rng(100 + seed)
    starts = np.vstack([rng.uniform(0.5, 9.5, (4, 2)), [[30.0, 30.0]]])      # the last far outside
    tracks = []
    for i, p in enumerate(starts):
        a = rng.normal(size=(4, 4)) * 0.1
        tracks.append(TrackState(i + 1, p, (0.0, 0.0), a @ a.T + 0.01 * np.eye(4)))
    s = PredictionSettings(horizon_s=40.0, step_s=1.0)
    preds = predict(tracks, est, s, t0)
    times = prediction_times(t0, t0 + s.horizon_s, s)
    for tr, p in zip(tracks, preds):
        xy, cov = reference_field_prediction(tr, est, times, s.diffusion_std_m_per_sqrt_s ** 2)
        assert p.t_s == pytest.approx(times, abs=0.0)
        np.testing.assert_allclose(p.xy, xy, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(p.cov, cov, rtol=1e-9, atol=1e-12)


def test_field_mode_of_many_tracks_equals_each_track_alone():
    est, t0 = random_fit(3)
    rng = np.random.default_rng(7)
    tracks = [track(i, p, std=0.1 + 0.05 * i) for i, p in enumerate(rng.uniform(-2.0, 12.0, (6, 2)))]
    together = predict(tracks, est, PredictionSettings(), t0)
    for tr, p in zip(tracks, together):
        alone = predict([tr], est, PredictionSettings(), t0)[0]
        np.testing.assert_allclose(p.xy, alone.xy, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(p.cov, alone.cov, rtol=1e-12, atol=1e-15)
