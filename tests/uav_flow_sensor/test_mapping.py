"""Water map and occupancy grid from the scenario."""
import numpy as np
import pytest
import shapely

from asv_world.scenario import list_scenarios, load_scenario, resolve_scenario
from uav_flow_sensor.mapping import (FREE, OCCUPIED, MappingSettings, occupancy_grid, water_map_from_scenario,
                                     water_region)


def _small(name):
    a = load_scenario(resolve_scenario(name)).area
    return (a[2] - a[0]) * (a[3] - a[1]) <= 1e4


@pytest.mark.parametrize("name", [n for n, _ in list_scenarios() if _small(n)])
def test_grid_marks_reef_cells_and_water(name):
    sc = load_scenario(resolve_scenario(name))
    wm = water_map_from_scenario(sc)
    assert wm.obstacle_names == tuple(r.name for r in sc.reefs)
    assert (wm.origin_latitude_deg, wm.origin_longitude_deg) == (sc.home_lat_deg, sc.home_lon_deg)
    g = occupancy_grid(wm.boundary, wm.obstacles, MappingSettings(resolution_m=0.1))
    x0, y0, x1, y1 = sc.area
    assert g.origin_xy == (x0, y0) and g.data.dtype == np.int8
    assert (g.width, g.height) == (round((x1 - x0) / 0.1), round((y1 - y0) / 0.1))
    assert set(np.unique(g.data)) <= {FREE, OCCUPIED}
    # every cell agrees with the reef polygons at its centre
    jj, ii = np.nonzero(np.ones_like(g.data))
    cx, cy = x0 + (ii + 0.5) * 0.1, y0 + (jj + 0.5) * 0.1
    reefs = shapely.union_all([r.shape for r in sc.reefs]) if sc.reefs else shapely.Polygon()
    in_reef = shapely.contains_xy(reefs, cx, cy) if sc.reefs else np.zeros(len(cx), bool)
    assert np.array_equal(g.data[jj, ii] == OCCUPIED, in_reef)
    # occupied area matches the reef area (within one cell along each reef perimeter)
    occ_area = (g.data == OCCUPIED).sum() * 0.01
    assert occ_area == pytest.approx(reefs.area, abs=reefs.length * 0.1 + 1e-9)


def test_paper_map_cells_and_water_region():
    sc = load_scenario(resolve_scenario("uniform_0p10"))
    wm = water_map_from_scenario(sc)
    g = occupancy_grid(wm.boundary, wm.obstacles, MappingSettings())
    def cell(x, y):
        return g.data[int(y / 0.1), int(x / 0.1)]
    assert cell(3.5, 1.25) == OCCUPIED and cell(6.5, 2.0) == OCCUPIED and cell(1.0, 1.0) == FREE
    water = water_region(wm.boundary, wm.obstacles)
    assert water.area == pytest.approx(100.0 - sum(r.shape.area for r in sc.reefs))
    assert not water.contains(shapely.Point(3.5, 1.25)) and water.contains(shapely.Point(9.0, 2.0))


def test_big_maps_get_coarser_cells():
    boundary = np.array([[0.0, 0.0], [1000.0, 0.0], [1000.0, 1000.0], [0.0, 1000.0]])
    island = np.array([[100.0, 100.0], [300.0, 100.0], [300.0, 200.0]])
    g = occupancy_grid(boundary, [island], MappingSettings(resolution_m=0.1, max_cells=10_000))
    assert g.width * g.height <= 10_000 and g.resolution_m == pytest.approx(10.0)   # sqrt(area / max_cells)
    centres = (np.arange(g.width) + 0.5) * g.resolution_m
    inside = g.data[np.ix_(centres < 1000.0, centres < 1000.0)]          # the last column/row overhangs: occupied
    assert np.all(g.data[:, centres > 1000.0] == OCCUPIED)
    assert (inside == OCCUPIED).sum() * g.resolution_m ** 2 == pytest.approx(10_000.0, rel=0.3)


@pytest.mark.parametrize("res", [0.0, -0.1, float("nan")])
def test_settings_reject_bad_resolution(res):
    with pytest.raises(ValueError, match="resolution_m"):
        MappingSettings(resolution_m=res)
