"""Camera frames: footprint from altitude and field of view, misses, noise, false positives on water."""
import math

import numpy as np
import pytest
import shapely

from asv_world.scenario import DEFAULT_SCENARIO, load_scenario, resolve_scenario
from uav_flow_sensor.camera import CameraSettings, capture, footprint
from uav_flow_sensor.mapping import water_map_from_scenario, water_region

FRAMES = 2000


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(resolve_scenario(DEFAULT_SCENARIO))


@pytest.fixture(scope="module")
def water(scenario):
    wm = water_map_from_scenario(scenario)
    region = water_region(wm.boundary, wm.obstacles)
    shapely.prepare(region)
    return region


@pytest.mark.parametrize("alt,fov,half", [(12.0, 90.0, 12.0), (5.0, 60.0, 5.0 * math.tan(math.radians(30))),
                                          (0.0, 90.0, 0.0), (100.0, 10.0, 100.0 * math.tan(math.radians(5)))])
def test_footprint_from_altitude_and_field_of_view(alt, fov, half):
    fp = footprint((5.0, 5.0, alt), fov)
    assert np.allclose(fp, [[5 - half, 5 - half], [5 + half, 5 - half], [5 + half, 5 + half], [5 - half, 5 + half]])
    assert shapely.Polygon(fp).exterior.is_ccw or half == 0.0


def test_default_footprint_sees_the_whole_paper_map():
    fp = shapely.Polygon(footprint((5.0, 5.0, 12.0), CameraSettings().field_of_view_deg))
    assert fp.contains(shapely.box(0, 0, 10, 10))


@pytest.mark.parametrize("miss", [0.0, 0.1, 0.5])
def test_misses_and_position_noise(miss):
    s = CameraSettings(miss_probability=miss, false_positive_rate=0.0, position_sigma_m=0.1)
    rng = np.random.default_rng(4)
    truth = np.array([[2.0, 3.0], [8.0, 8.0], [40.0, 40.0]])          # the last one is outside the footprint
    seen = np.zeros(3)
    errors = []
    for k in range(FRAMES):
        f = capture(float(k), (5.0, 5.0, 12.0), truth, None, s, rng)
        assert np.all(f.source >= 0) and np.all(f.confidence >= 0.6) and np.all(f.std_m == 0.1)
        for xy, src in zip(f.xy, f.source):
            seen[src] += 1
            errors.append(xy - truth[src])
    rate = seen[:2] / FRAMES
    assert np.all(np.abs(rate - (1 - miss)) <= 4 * math.sqrt(max(miss * (1 - miss), 1e-9) / FRAMES) + 1e-12)
    assert seen[2] == 0
    errors = np.array(errors)
    assert np.abs(errors.mean(axis=0)).max() < 4 * 0.1 / math.sqrt(len(errors))
    assert errors.std(axis=0) == pytest.approx([0.1, 0.1], rel=0.06)


@pytest.mark.parametrize("rate", [0.05, 0.5, 3.0])
def test_false_positives_are_poisson_and_on_water_inside_the_footprint(rate, scenario, water):
    s = CameraSettings(false_positive_rate=rate, miss_probability=0.0)
    rng = np.random.default_rng(9)
    reefs = shapely.union_all([r.shape for r in scenario.reefs])
    counts, pts = [], []
    for k in range(FRAMES):
        uav = (rng.uniform(0, 10), rng.uniform(0, 10), rng.uniform(2.0, 12.0))   # partly outside the area
        f = capture(float(k), uav, np.zeros((0, 2)), water, s, rng)
        assert np.all(f.source == -1) and np.all(f.confidence <= 0.7)
        counts.append(len(f.xy))
        assert shapely.intersects_xy(shapely.Polygon(f.footprint), f.xy[:, 0], f.xy[:, 1]).all()
        pts.extend(f.xy)
    counts = np.array(counts)
    assert counts.mean() == pytest.approx(rate, abs=4 * math.sqrt(rate / FRAMES))
    assert counts.var() == pytest.approx(rate, rel=0.25)                      # Poisson: variance = mean
    pts = np.array(pts)
    assert not shapely.contains_xy(reefs, pts[:, 0], pts[:, 1]).any()
    assert np.all((pts >= 0.0) & (pts <= 10.0))


def test_detections_carry_no_identity_order(scenario):
    s = CameraSettings(miss_probability=0.0, false_positive_rate=0.0)
    rng = np.random.default_rng(2)
    truth = np.array(scenario.floaters)
    firsts = {int(capture(float(k), (5, 5, 12), truth, None, s, rng).source[0]) for k in range(50)}
    assert len(firsts) > 2                                                   # shuffled every frame


def test_seeded_frames_are_reproducible(scenario, water):
    truth = np.array(scenario.floaters)
    a = [capture(float(k), (5, 5, 12), truth, water, CameraSettings(false_positive_rate=1.0), np.random.default_rng(3))
         for k in range(3)]
    b = [capture(float(k), (5, 5, 12), truth, water, CameraSettings(false_positive_rate=1.0), np.random.default_rng(3))
         for k in range(3)]
    assert all(np.array_equal(x.xy, y.xy) and np.array_equal(x.source, y.source) for x, y in zip(a, b))


@pytest.mark.parametrize("field_name,value", [("position_sigma_m", -0.1), ("miss_probability", 1.1),
                                              ("false_positive_rate", math.nan), ("field_of_view_deg", 180.0),
                                              ("frame_rate_hz", 0.0)])
def test_settings_reject_bad_values_naming_the_field(field_name, value):
    with pytest.raises(ValueError, match=field_name):
        CameraSettings(**{field_name: value})
