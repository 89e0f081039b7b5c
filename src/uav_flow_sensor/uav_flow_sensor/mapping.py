"""The water map the UAV builds (pure numpy + shapely).

The UAV maps the navigable area's boundary and the reefs exactly as the scenario defines them
(a perfect mapper: the paper's UAV map is the planning ground truth). From them:

- :func:`water_map_from_scenario`: boundary and obstacle polygons (map ENU, metres);
- :func:`water_region`: the water as one shapely geometry (area minus reefs);
- :func:`occupancy_grid`: a grid of ``resolution_m`` cells, row-major (row j along y), 100 where
  the cell centre lies in a reef or outside the boundary, 0 on water. A map that would need more
  than ``max_cells`` cells (a 1 km lake at 0.1 m: 10^8) gets coarser cells instead.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.ops import unary_union

from asv_common.grid import capped_grid
from asv_common.spec import require, spec

OCCUPIED = 100
FREE = 0


@dataclass(frozen=True)
class MappingSettings:
    resolution_m: float = field(default=0.1, metadata=spec("occupancy grid cell size [m]", 0.01, 10.0))
    max_cells: int = field(default=4_000_000, metadata=spec("largest grid; bigger maps get coarser cells", 4, 100_000_000))

    def __post_init__(self) -> None:
        require(math.isfinite(self.resolution_m) and self.resolution_m > 0.0, "resolution_m",
                f"must be finite and > 0, got {self.resolution_m}")
        require(isinstance(self.max_cells, int) and self.max_cells >= 4, "max_cells",
                f"must be an integer >= 4, got {self.max_cells!r}")


@dataclass(frozen=True, eq=False)
class WaterMapData:
    boundary: np.ndarray                      # (K, 2) area corners, counter-clockwise
    obstacles: tuple[np.ndarray, ...]         # reef polygons (K_i, 2), not closed
    obstacle_names: tuple[str, ...]
    origin_latitude_deg: float
    origin_longitude_deg: float


@dataclass(frozen=True, eq=False)
class GridData:
    origin_xy: tuple[float, float]            # lower-left corner of cell (0, 0), map ENU [m]
    resolution_m: float
    data: np.ndarray                          # (height, width) int8, row j along y

    @property
    def width(self) -> int:
        return int(self.data.shape[1])

    @property
    def height(self) -> int:
        return int(self.data.shape[0])


def water_map_from_scenario(scenario) -> WaterMapData:
    """Boundary and reefs of an asv_world.scenario.Scenario, as the UAV maps them."""
    x0, y0, x1, y1 = scenario.area
    boundary = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    return WaterMapData(boundary=boundary,
                        obstacles=tuple(np.asarray(r.polygon, dtype=float) for r in scenario.reefs),
                        obstacle_names=tuple(r.name for r in scenario.reefs),
                        origin_latitude_deg=scenario.home_lat_deg,
                        origin_longitude_deg=scenario.home_lon_deg)


def water_region(boundary: np.ndarray, obstacles) -> "shapely.Geometry":
    """The navigable water: the boundary polygon minus every obstacle polygon."""
    area = Polygon(np.asarray(boundary, dtype=float))
    polys = [Polygon(np.asarray(o, dtype=float)) for o in obstacles]
    return area.difference(unary_union(polys)) if polys else area


def occupancy_grid(boundary: np.ndarray, obstacles, settings: MappingSettings) -> GridData:
    """Rasterise the water map: cell centre on water -> 0, in an obstacle or outside -> 100."""
    b = np.asarray(boundary, dtype=float)
    x0, y0 = b.min(axis=0)
    x1, y1 = b.max(axis=0)
    size = capped_grid(float(x1 - x0), float(y1 - y0), settings.resolution_m, settings.max_cells)
    res, width, height = size.resolution_m, size.width, size.height
    cx = x0 + (np.arange(width) + 0.5) * res
    cy = y0 + (np.arange(height) + 0.5) * res
    gx, gy = np.meshgrid(cx, cy)              # (height, width)
    water = water_region(b, obstacles)
    free = shapely.contains_xy(water, gx.ravel(), gy.ravel()).reshape(height, width)
    data = np.where(free, FREE, OCCUPIED).astype(np.int8)
    return GridData(origin_xy=(float(x0), float(y0)), resolution_m=res, data=data)

