"""Grids sized from the area, within a memory cap (pure Python).

Every node that allocates a grid over the mission area (the DWA distance field, the simulator's
/sim/flow_truth, the predictor's /predictor/flow_field, the UAV's /map) asks :func:`capped_grid`
for its cell size: the requested resolution when the grid fits in ``max_cells`` cells, else the
smallest coarser resolution that fits (``coarsened`` is then true and the node logs it). With
the scenario caps (asv_world.scenario: area side <= 2 km) no grid can outgrow its cap, whatever
resolution a parameter asks for.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

DEFAULT_MAX_GRID_CELLS = 1_000_000     # 8 MB of float64 per layer


@dataclass(frozen=True)
class GridSize:
    resolution_m: float          # the cell size to use [m]
    width: int                   # cells along x
    height: int                  # cells along y
    requested_m: float           # the cell size asked for [m]
    max_cells: int

    @property
    def cells(self) -> int:
        return self.width * self.height

    @property
    def coarsened(self) -> bool:
        return self.resolution_m > self.requested_m

    def describe(self, what: str) -> str:
        """One log line: what the grid is, and why it is coarser than asked when it is."""
        text = f"{what}: {self.width} x {self.height} cells of {self.resolution_m:.3g} m"
        if self.coarsened:
            text += (f" (coarsened from {self.requested_m:.3g} m: {self.max_cells} cells at most)")
        return text


def _cells_along(extent_m: float, resolution_m: float, nodes: bool) -> int:
    if nodes:                    # values at the corners: ceil(extent / res) + 1
        return int(math.ceil(extent_m / resolution_m)) + 1
    return max(1, int(math.ceil(extent_m / resolution_m - 1e-9)))


def capped_grid(extent_x_m: float, extent_y_m: float, resolution_m: float,
                max_cells: int = DEFAULT_MAX_GRID_CELLS, *, nodes: bool = False) -> GridSize:
    """The grid over extent_x_m x extent_y_m with cells of resolution_m, coarsened to fit max_cells.

    ``nodes``: the grid holds values at cell corners (extent / res + 1 per side, as the DWA
    distance field does) rather than at cell centres. Raises ValueError on a non-finite or
    non-positive input, naming it."""
    for name, v in (("extent_x_m", extent_x_m), ("extent_y_m", extent_y_m)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name}: must be finite and >= 0, got {v}")
    if not (math.isfinite(resolution_m) and resolution_m > 0.0):
        raise ValueError(f"resolution_m: must be finite and > 0, got {resolution_m}")
    if int(max_cells) < 4:
        raise ValueError(f"max_cells: must be >= 4, got {max_cells}")
    max_cells = int(max_cells)
    res = float(resolution_m)

    def size(r: float) -> tuple[int, int]:
        return _cells_along(extent_x_m, r, nodes), _cells_along(extent_y_m, r, nodes)

    w, h = size(res)
    if w * h > max_cells:
        # the area over max_cells gives the cell size to start from; the ceil of each side (and the
        # +1 of a node grid) can still overflow: grow by 1 % until it fits
        res = max(res, math.sqrt(max(extent_x_m, res) * max(extent_y_m, res) / max_cells))
        w, h = size(res)
        while w * h > max_cells:
            res *= 1.01
            w, h = size(res)
    return GridSize(res, w, h, float(resolution_m), max_cells)
