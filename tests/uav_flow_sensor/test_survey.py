"""Survey flight: the lawnmower covers the area; each radar reading is due exactly once."""
import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from uav_flow_sensor.survey import SurveyFlight, SurveySettings, coarse_first, lawnmower, sample_points

AREAS = [(0.0, 0.0, 10.0, 10.0), (-5.0, 2.0, 20.0, 7.0), (0.0, 0.0, 3.0, 40.0), (1.0, 1.0, 1.6, 1.4)]


@pytest.mark.parametrize("area", AREAS)
@pytest.mark.parametrize("spacing,margin", [(2.5, 0.5), (1.0, 0.0), (7.0, 1.0), (0.3, 2.0)])
def test_lawnmower_covers_the_area(area, spacing, margin):
    wps = lawnmower(area, spacing, margin)
    x0, y0, x1, y1 = area
    path = LineString(wps) if len(wps) > 1 else Point(wps[0])
    # every waypoint inside the area, inset by the (clamped) margin
    mx, my = min(margin, (x1 - x0) / 2), min(margin, (y1 - y0) / 2)
    assert np.all(wps[:, 0] >= x0 + mx - 1e-9) and np.all(wps[:, 0] <= x1 - mx + 1e-9)
    assert np.all(wps[:, 1] >= y0 + my - 1e-9) and np.all(wps[:, 1] <= y1 - my + 1e-9)
    # every point of the area lies within half a line spacing (plus the margin corner) of the path
    gx, gy = np.meshgrid(np.linspace(x0, x1, 41), np.linspace(y0, y1, 41))
    worst = max(path.distance(Point(x, y)) for x, y in zip(gx.ravel(), gy.ravel()))
    assert worst <= math.hypot(spacing / 2 + my, mx) + 1e-9
    # lines along x, evenly spaced at most `spacing` apart, alternating direction
    ys = np.unique(np.round(wps[:, 1], 9))
    if len(ys) > 1:
        assert np.diff(ys).max() <= spacing + 1e-9
        assert np.allclose(np.diff(ys), np.diff(ys)[0])
    firsts = wps[::2, 0]
    if len(firsts) > 1 and x1 - x0 > 2 * mx:
        assert firsts[0] != firsts[1]


@pytest.mark.parametrize("bad", [dict(area=(0, 0, 0, 5)), dict(spacing_m=0.0), dict(spacing_m=math.nan),
                                 dict(margin_m=-1.0), dict(area=(0, 0, math.inf, 5))])
def test_lawnmower_rejects_bad_input(bad):
    args = dict(area=(0.0, 0.0, 10.0, 10.0), spacing_m=2.5, margin_m=0.5) | bad
    with pytest.raises(ValueError):
        lawnmower(args["area"], args["spacing_m"], args["margin_m"])


@pytest.mark.parametrize("spacing", [0.7, 2.0, 5.0, 50.0])
def test_sample_points_keep_vertices_and_spacing(spacing):
    wps = lawnmower((0.0, 0.0, 10.0, 10.0), 2.5, 0.5)
    pts = sample_points(wps, spacing)
    gaps = np.hypot(*np.diff(pts, axis=0).T)
    assert gaps.max() <= spacing + 1e-9 and gaps.min() > 0
    for w in wps:
        assert np.min(np.hypot(*(pts - w).T)) < 1e-9


def _flight(t0=5.0, start=None, **kw):
    s = SurveySettings(**kw)
    return SurveyFlight(lawnmower((0.0, 0.0, 10.0, 10.0), s.line_spacing_m, s.margin_m), s, t0, start_xy=start), s


@pytest.mark.parametrize("seed", range(5))
def test_samples_due_returns_each_sample_once_across_any_slicing(seed):
    flight, s = _flight()
    rng = np.random.default_rng(seed)
    cuts = np.sort(np.concatenate([[0.0, flight.end_s + 10.0],
                                   rng.uniform(0.0, flight.end_s + 10.0, 60),
                                   flight.sample_end_s[rng.integers(0, len(flight.points), 5)]]))  # exact edges too
    got = [d for a, b in zip(cuts[:-1], cuts[1:]) for d in flight.samples_due(a, b)]
    assert [t for t, _ in got] == pytest.approx(list(flight.sample_end_s))
    assert np.allclose([xy for _, xy in got], flight.points)
    assert flight.samples_due(3.0, 3.0) == [] and flight.samples_due(10.0, 2.0) == []


def test_flight_hovers_over_each_point_for_the_dwell_and_respects_the_speed():
    flight, s = _flight(t0=2.0, dwell_s=2.0, speed_mps=1.5)
    for t_end, xy in zip(flight.sample_end_s, flight.points):
        for t in np.linspace(t_end - s.dwell_s, t_end, 4):
            assert np.allclose(flight.position(t)[:2], xy)
    ts = np.linspace(flight.t0_s, flight.end_s, 3000)
    p = np.array([flight.position(t) for t in ts])
    assert np.all(p[:, 2] == s.altitude_m)
    speed = np.hypot(*np.diff(p[:, :2], axis=0).T) / np.diff(ts)
    assert speed.max() <= s.speed_mps * (1 + 1e-6)
    n = len(flight.points)
    travel = np.hypot(*np.diff(flight.points, axis=0).T).sum() / s.speed_mps
    assert flight.end_s == pytest.approx(2.0 + n * s.dwell_s + travel)
    assert np.allclose(flight.position(flight.end_s + 100.0)[:2], flight.points[-1])   # hovers after the end


def test_flight_from_a_start_position_transits_first():
    flight, s = _flight(t0=10.0, start=np.array([9.5, 9.5]))
    assert np.allclose(flight.position(10.0)[:2], [9.5, 9.5])
    assert np.allclose(flight.position(0.0)[:2], [9.5, 9.5])            # before t0: at the start
    transit = math.hypot(9.5 - flight.points[0][0], 9.5 - flight.points[0][1]) / s.speed_mps
    assert flight.sample_end_s[0] == pytest.approx(10.0 + transit + s.dwell_s)


@pytest.mark.parametrize("field_name,value", [("altitude_m", 0.0), ("speed_mps", -1.0), ("line_spacing_m", math.nan),
                                              ("sample_spacing_m", 0.0), ("dwell_s", -0.1), ("margin_m", math.inf),
                                              ("resurvey_period_s", -5.0), ("coarse_spacing_m", -1.0)])
def test_settings_reject_bad_values_naming_the_field(field_name, value):
    with pytest.raises(ValueError, match=field_name):
        SurveySettings(**{field_name: value})


@pytest.mark.parametrize("area", AREAS)
@pytest.mark.parametrize("coarse", [0.0, 1.0, 3.5, 8.0])
def test_coarse_first_reorders_the_same_points_into_a_covering_first_pass(area, coarse):
    pts = sample_points(lawnmower(area, 2.5, 0.5), 2.0)
    out = coarse_first(pts, coarse)
    assert sorted(map(tuple, out)) == sorted(map(tuple, pts))                   # a permutation
    if coarse == 0.0 or len(pts) < 3:
        assert np.array_equal(out, pts)
        return
    d = np.linalg.norm(out[:, None] - out[None], axis=2)
    n1 = next((k for k in range(1, len(out)) if d[k, :k].min() < coarse), len(out))  # first pass length
    assert np.array_equal(out[0], pts[0])
    first = out[:n1]
    assert all(d[k, :k].min() >= coarse for k in range(1, n1))                   # spread out ...
    assert np.linalg.norm(pts[:, None] - first[None], axis=2).min(axis=1).max() < coarse   # ... and covering
    rest_idx = [int(np.flatnonzero((pts == p).all(axis=1))[0]) for p in out[n1:]]
    assert rest_idx == sorted(rest_idx, reverse=True)                             # the rest flown back


def test_coarse_first_measures_the_whole_paper_map_early():
    coarse, _ = _flight(t0=0.0)
    plain, _ = _flight(t0=0.0, coarse_spacing_m=0.0)
    assert len(coarse.points) == len(plain.points)

    def all_within(flight, radius):          # first time every cell of the map has a reading this close
        grid = np.stack(np.meshgrid(np.linspace(0, 10, 21), np.linspace(0, 10, 21)), -1).reshape(-1, 2)
        near = np.linalg.norm(grid[:, None] - flight.points[None], axis=2) < radius
        return flight.sample_end_s[int(np.max(np.argmax(near, axis=1)))]

    assert all_within(coarse, 4.0) < 45.0 < 90.0 < all_within(plain, 4.0)
    assert coarse.end_s < 1.2 * plain.end_s
