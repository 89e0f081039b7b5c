"""Flow-field estimation core (drift_predictor.field) against analytic truth."""
import math

import numpy as np
import pytest

from asv_world.flow import AcceleratingFlow, FlowModel, PeriodicFlow, UniformFlow, VortexFlow
from drift_predictor.field import (ESTIMATED, NO_ESTIMATE, FieldSettings, FlowSamples, GridSpec,
                                   NoFlowEstimate, SampleStore, component_std, fit_field, fit_uniform,
                                   select_for_fit)

AREA = (0.0, 0.0, 10.0, 10.0)


def survey(flow: FlowModel, rng, *, t0=0.0, n_lines=5, per_line=7, dwell=3.0, noise=0.01, passes=1):
    """Lawnmower-like readings: dwell-averaged truth (5 sub-samples) + Gaussian noise per component."""
    t, xy, v = [], [], []
    tt = t0
    for p in range(passes):
        for i, y in enumerate(np.linspace(0.5, 9.5, n_lines)):
            xs = np.linspace(0.5, 9.5, per_line)
            for x in (xs if (i + p) % 2 == 0 else xs[::-1]):
                tt += dwell + 0.7
                sub = np.linspace(tt - dwell, tt, 5)
                v.append(np.mean([flow.velocity(np.array([x, y]), s) for s in sub], axis=0))
                t.append(tt)
                xy.append((x, y))
    v = np.array(v) + noise * rng.standard_normal((len(t), 2))
    return FlowSamples(np.array(t), np.array(xy), v, np.full((len(t), 2), noise), np.full(len(t), dwell))


def grid_points(n=15):
    g = np.linspace(0.5, 9.5, n)
    gx, gy = np.meshgrid(g, g)
    return np.column_stack([gx.ravel(), gy.ravel()])


@pytest.mark.parametrize("velocity", [(0.0, 0.10), (0.05, -0.03), (0.0, 0.0)])
@pytest.mark.parametrize("seed", [0, 1])
def test_uniform_field_is_exact_within_noise(velocity, seed):
    rng = np.random.default_rng(seed)
    flow = FlowModel((UniformFlow(velocity),))
    s = survey(flow, rng)
    est = fit_field(s)
    assert est.state == ESTIMATED and est.sample_count == len(s)
    assert est.trend_mps2 is None and est.period_s is None          # no invented temporal terms
    pts = grid_points()
    mean, std = est.velocity(pts, float(s.t_s[-1]))
    err = mean - np.asarray(velocity)
    # 35 readings with 0.01 m/s noise: within one reading's noise everywhere, ~ the mean's error on average
    assert np.max(np.abs(err)) < 0.01
    assert np.sqrt(np.mean(err ** 2)) < 0.004
    assert np.all(std < 0.01)
    assert np.mean((err / std) ** 2) < 4.0                           # std is not overconfident


def test_std_grows_away_from_the_data_and_with_extrapolated_time():
    rng = np.random.default_rng(3)
    flow = FlowModel((UniformFlow((0.0, 0.05)), VortexFlow((5.0, 5.0), 1.0, 1.2)))
    s = survey(flow, rng)
    est = fit_field(s)
    t_last = float(s.t_s[-1])
    _, std_in = est.velocity(np.array([[5.0, 5.0]]), t_last)
    _, std_far = est.velocity(np.array([[30.0, 30.0]]), t_last)
    assert np.all(std_far > 1.5 * std_in)
    _, std_later = est.velocity(np.array([[5.0, 5.0]]), t_last + 300.0)
    assert np.all(std_later > std_in)


def test_spatial_structure_is_resolved():
    """A broad vortex (core 1.5 m) sampled every 1.5 m: the GP beats the mean by a wide margin."""
    rng = np.random.default_rng(4)
    flow = FlowModel((UniformFlow((0.0, 0.05)), VortexFlow((5.0, 5.0), 1.5, 1.5)))
    s = survey(flow, rng, n_lines=7, per_line=7)
    est = fit_field(s)
    pts = grid_points()
    truth = flow.velocity(pts, 0.0)
    err_gp = np.sqrt(np.mean((est.mean(pts, float(s.t_s[-1])) - truth) ** 2))
    err_uniform = np.sqrt(np.mean((fit_uniform(s).mean_mps - truth) ** 2))
    assert err_gp < 0.35 * err_uniform


@pytest.mark.parametrize("accel", [0.002, 0.001])
def test_trend_is_recovered(accel):
    rng = np.random.default_rng(5)
    flow = FlowModel((UniformFlow((0.0, 0.05)), AcceleratingFlow((0.0, accel))))
    s = survey(flow, rng)
    est = fit_field(s)
    assert est.trend_mps2 is not None and est.period_s is None
    assert est.trend_mps2[1] == pytest.approx(accel, rel=0.1)
    assert abs(est.trend_mps2[0]) < 0.1 * accel
    t_future = float(s.t_s[-1]) + 60.0                               # predicted, not averaged
    mean, std = est.velocity(np.array([[5.0, 5.0]]), t_future)
    truth = flow.velocity(np.array([[5.0, 5.0]]), t_future)
    assert abs(mean[0, 1] - truth[0, 1]) < max(3.0 * std[0, 1], 0.01)


@pytest.mark.parametrize("period_s,phase", [(30.0, 0.0), (45.0, 1.0), (20.0, 2.5)])
def test_period_is_recovered(period_s, phase):
    rng = np.random.default_rng(6)
    flow = FlowModel((UniformFlow((0.0, 0.10)), PeriodicFlow((0.0, 0.05), period_s, phase)))
    s = survey(flow, rng)
    est = fit_field(s)
    assert est.period_s == pytest.approx(period_s, rel=0.03)
    assert est.trend_mps2 is None
    assert est.amplitude_mps[1] == pytest.approx(0.05, rel=0.15)
    assert est.temporal.period_std_s > 0.0
    t_future = float(s.t_s[-1]) + np.linspace(0.0, 30.0, 7)
    pred = np.array([est.mean(np.array([[5.0, 5.0]]), t)[0, 1] for t in t_future])
    truth = np.array([flow.velocity(np.array([[5.0, 5.0]]), t)[0, 1] for t in t_future])
    assert np.max(np.abs(pred - truth)) < 0.015                      # the phase is right, not averaged out


def test_repeated_samples_over_time_find_the_period():
    """Two passes over the same points: the temporal model uses the repeats."""
    rng = np.random.default_rng(7)
    flow = FlowModel((UniformFlow((0.02, 0.08)), PeriodicFlow((0.03, 0.0), 60.0)))
    s = survey(flow, rng, n_lines=4, per_line=5, passes=2)
    est = fit_field(s)
    assert est.period_s == pytest.approx(60.0, rel=0.05)


def test_no_samples_is_the_explicit_no_estimate_state():
    est = fit_field(FlowSamples.empty())
    assert isinstance(est, NoFlowEstimate) and est.state == NO_ESTIMATE and est.sample_count == 0
    mean, std = est.velocity(grid_points(3), 10.0)
    assert np.all(mean == 0.0) and np.all(std > 0.1)
    assert fit_uniform(FlowSamples.empty()).state == NO_ESTIMATE


def test_one_sample_gives_an_estimate_near_it():
    s = FlowSamples([5.0], [[2.0, 2.0]], [[0.0, 0.1]], [[0.01, 0.01]], [3.0])
    est = fit_field(s)
    mean, std = est.velocity(np.array([[2.0, 2.0]]), 5.0)
    assert mean[0] == pytest.approx([0.0, 0.1], abs=0.01)
    assert np.all(np.isfinite(std))


def test_grid_export_layout():
    rng = np.random.default_rng(8)
    flow = FlowModel((UniformFlow((0.0, 0.05)), VortexFlow((5.0, 5.0), 1.5, 1.5)))
    est = fit_field(survey(flow, rng, n_lines=7, per_line=7))
    spec = GridSpec.covering(*AREA, 0.5)
    assert (spec.width, spec.height) == (20, 20)
    g = est.grid(spec, 100.0)
    assert g.u_mean.shape == (20, 20) and g.sample_count == est.sample_count and g.model == est.model
    # row-major (j, i): cell (i=3, j=12) is centred at (1.75, 6.25)
    m, _ = est.velocity(np.array([[1.75, 6.25]]), 100.0)
    assert g.u_mean[12, 3] == pytest.approx(m[0, 0]) and g.v_mean[12, 3] == pytest.approx(m[0, 1])
    # bilinear lookup reproduces the field between cell centres
    pts = np.array([[2.0, 6.0], [7.3, 3.1]])
    gm, _ = g.velocity(pts)
    assert np.allclose(gm, est.mean(pts, 100.0), atol=0.01)


def test_grid_is_the_velocity_at_the_cell_centres_to_the_last_bit():
    rng = np.random.default_rng(9)
    flow = FlowModel((UniformFlow((0.0, 0.05)), VortexFlow((5.0, 5.0), 1.5, 1.5)))
    est = fit_field(survey(flow, rng, n_lines=5, per_line=5))
    for spec in (GridSpec.covering(*AREA, 0.5), GridSpec.covering(*AREA, 0.5), GridSpec(-30.0, -2.0, 1.5, 40, 9)):
        for t in (100.0, 100.5, 1e4):                 # the time-independent parts are kept per spec
            g = est.grid(spec, t)
            mean, std = est.velocity(spec.centres().reshape(-1, 2), t)
            for got, want in ((g.u_mean, mean[:, 0]), (g.v_mean, mean[:, 1]), (g.u_std, std[:, 0]),
                              (g.v_std, std[:, 1])):
                np.testing.assert_array_equal(got, want.reshape(spec.height, spec.width))


def test_component_std_rotates_speed_and_direction_errors():
    std = component_std(np.array([[0.0, 0.2], [0.2, 0.0], [0.0, 0.0]]),
                        np.array([0.01, 0.01, 0.02]), np.array([0.1, 0.1, 1.8]))
    assert std[0] == pytest.approx([0.02, 0.01])        # across = 0.2 * 0.1 along x
    assert std[1] == pytest.approx([0.01, 0.02])
    assert std[2] == pytest.approx([0.02, 0.02])        # no direction: speed std on both


def test_sample_cap_keeps_every_location_newest_first():
    t = np.arange(40, dtype=float)
    xy = np.array([[i % 10, 0.0] for i in range(40)], dtype=float) + 0.25   # 10 cells, 4 repeats each
    s = FlowSamples(t, xy, np.zeros((40, 2)), np.full((40, 2), 0.01), np.zeros(40))
    kept = select_for_fit(s, FieldSettings(max_samples=15), t_now_s=40.0)
    assert len(kept) == 15
    assert len(np.unique(kept.xy[:, 0])) == 10                       # every location kept
    assert set(kept.t_s[kept.t_s >= 30]) == set(range(30, 40))       # the newest of each first
    aged = select_for_fit(s, FieldSettings(max_sample_age_s=5.0), t_now_s=40.0)
    assert aged.t_s.min() >= 35.0


def test_sample_store_drops_duplicates_and_counts_versions():
    store = SampleStore()
    s = FlowSamples([1.0, 2.0], [[1, 1], [2, 2]], [[0, 0.1], [0, 0.1]], [[0.01, 0.01]] * 2, [3.0, 3.0])
    assert store.add(s) == 2 and store.version == 1
    assert store.add(s) == 0 and store.version == 1
    store.retain(np.array([True, False]))
    assert len(store) == 1 and store.version == 2


@pytest.mark.parametrize("kwargs,name", [
    ({"length_scales_m": ()}, "length_scales_m"),
    ({"signal_stds_mps": (0.01, -1.0)}, "signal_stds_mps"),
    ({"model_noise_mps": math.nan}, "model_noise_mps"),
    ({"max_period_s": 5.0}, "max_period_s"),
    ({"max_samples": 0}, "max_samples"),
])
def test_settings_reject_bad_values_naming_the_field(kwargs, name):
    with pytest.raises(ValueError, match=name):
        FieldSettings(**kwargs)


def test_samples_reject_non_finite_values():
    with pytest.raises(ValueError, match="velocity"):
        FlowSamples([1.0], [[1.0, 1.0]], [[math.nan, 0.0]], [[0.01, 0.01]], [3.0])


def _bilinear_fn(pts):
    """Two columns in span{1, x, y, xy}: a bilinear table reproduces them exactly."""
    x, y = pts[:, 0], pts[:, 1]
    return np.column_stack([0.3 + 0.02 * x - 0.05 * y + 0.004 * x * y, -0.1 + 0.01 * x * y])


@pytest.mark.parametrize("far_known", [False, True])
def test_table_is_bilinear_inside_and_far_or_exact_outside(far_known):
    from drift_predictor.field import _Table
    far = np.array([7.0, -7.0])
    tol = np.full(2, np.inf if far_known else 0.0)           # inf: the border counts as far-field
    tab = _Table((-1.0, 2.0), (5.0, 6.0), 0.25, _bilinear_fn, far, tol)
    assert (tab.far is not None) == far_known
    sp = tab.spec
    lo = np.array([sp.origin_x, sp.origin_y]) + 0.5 * sp.resolution_m      # first and last cell centres
    hi = lo + (np.array([sp.width, sp.height]) - 1) * sp.resolution_m
    rng = np.random.default_rng(4)
    inside = rng.uniform(lo, hi, (40, 2))
    border = np.array([lo, hi, [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], 0.5 * (lo[1] + hi[1])]])
    outside = np.array([[lo[0] - 1e-9, 3.0], [hi[0] + 0.1, 3.0], [2.0, lo[1] - 5.0], [2.0, hi[1] + 1e-6],
                        [np.nan, 3.0], [40.0, 40.0]])
    for pts in (inside, border, outside, np.vstack([inside, outside, border])[rng.permutation(51)], inside[:1],
                np.zeros((0, 2))):
        got = tab(pts)
        assert got.shape == (len(pts), 2)
        g = (pts - lo) / sp.resolution_m
        is_in = np.all((g >= 0.0) & (g <= np.array([sp.width, sp.height]) - 1), axis=1)
        np.testing.assert_allclose(got[is_in], _bilinear_fn(pts[is_in]), rtol=0.0, atol=1e-12)
        want_out = np.tile(far, (int(np.sum(~is_in)), 1)) if far_known else _bilinear_fn(pts[~is_in])
        np.testing.assert_array_equal(got[~is_in], want_out)


def _wavy_fn(pts):
    """Three columns no bilinear table reproduces (rounding shows in every lookup)."""
    x, y = pts[:, 0], pts[:, 1]
    return np.column_stack([np.sin(1.3 * x) * np.cos(0.7 * y), np.exp(-0.1 * (x * x + y * y)), 0.01 * x - y])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_table_lookup_is_the_shared_bilinear_grid_to_the_last_bit(seed):
    from asv_common.geometry import BilinearGrid
    from drift_predictor.field import _Table
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-5.0, 0.0, 2)
    hi = lo + rng.uniform(0.6, 8.0, 2)
    tab = _Table(lo, hi, float(rng.uniform(0.1, 0.5)), _wavy_fn, np.zeros(3), np.full(3, np.inf))
    sp = tab.spec
    ref = BilinearGrid((sp.origin_x, sp.origin_y), sp.resolution_m,
                       tab.values.reshape(sp.height, sp.width, 3), offset=0.5)
    upper = np.array([sp.width, sp.height]) - 1.0
    nodes = np.vstack([rng.uniform(0.0, upper, (200, 2)), [0.0, 0.0], upper, [0.0, upper[1]], [upper[0], 0.0],
                       upper - 1e-12, [upper[0] - 1e-12, 0.0], [0.0, upper[1] - 1e-12],
                       np.floor(rng.uniform(0.0, upper, (20, 2)))])        # grid coordinates, cell centres at integers
    pts = np.array([sp.origin_x, sp.origin_y]) + (nodes + 0.5) * sp.resolution_m
    g = (pts - np.array([sp.origin_x, sp.origin_y])) / sp.resolution_m - 0.5     # the table's own coordinates
    keep = np.all((g >= 0.0) & (g <= upper), axis=1)
    assert np.count_nonzero(keep) >= 200 and np.any(keep[200:])                  # some on the edges
    for layout in (pts[keep], np.asfortranarray(pts[keep]), pts[keep][::2]):
        g = (layout - np.array([sp.origin_x, sp.origin_y])) / sp.resolution_m - 0.5
        np.testing.assert_array_equal(tab(layout), ref.at_nodes(g))

    # the same bits where some points are outside the table (far value there) or all are
    out = pts[keep][:40] + rng.choice([-1.0, 1.0], (40, 2)) * (upper + 1.0) * sp.resolution_m
    mixed = np.vstack([pts[keep], out])[rng.permutation(int(np.count_nonzero(keep)) + 40)]
    for layout in (mixed, np.asfortranarray(mixed), out):
        g = (layout - np.array([sp.origin_x, sp.origin_y])) / sp.resolution_m - 0.5
        is_in = np.all((g >= 0.0) & (g <= upper), axis=1)
        got = tab(layout)
        np.testing.assert_array_equal(got[is_in], ref.at_nodes(g[is_in]))
        np.testing.assert_array_equal(got[~is_in], np.zeros((int(np.count_nonzero(~is_in)), 3)))
