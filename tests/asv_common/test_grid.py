"""asv_common.grid.capped_grid: grids sized from the area within a memory cap."""
import math

import pytest

from asv_common.grid import capped_grid


@pytest.mark.parametrize("ex,ey,res,cap,nodes", [
    (10.0, 10.0, 0.05, 1_000_000, True),        # the default map: as asked
    (10.0, 10.0, 0.5, 40_000, False),
    (1000.0, 1000.0, 0.05, 1_000_000, True),    # bench_lake at the DWA's 0.05 m: 4e8 nodes asked
    (2000.0, 2000.0, 0.1, 4_000_000, False),    # the largest area the scenario caps allow
    (2000.0, 3.0, 0.01, 10_000, False),         # a thin channel
    (0.0, 5.0, 0.1, 100, True),
])
def test_grid_fits_the_cap_and_is_the_finest_that_does(ex, ey, res, cap, nodes):
    g = capped_grid(ex, ey, res, cap, nodes=nodes)
    assert g.cells <= cap and g.resolution_m >= res
    plus = 1 if nodes else 0
    assert g.width >= math.ceil(ex / g.resolution_m - 1e-9) + plus and g.height >= math.ceil(ey / g.resolution_m - 1e-9) + plus
    if g.coarsened:                    # 1.5 % finer would not fit (growth steps are 1 %)
        finer = capped_grid(ex, ey, g.resolution_m / 1.015, 10**12, nodes=nodes)
        assert finer.cells > cap
        assert "coarsened from" in g.describe("grid")
    else:
        assert g.resolution_m == res and "coarsened" not in g.describe("grid")


def test_the_cap_is_what_changes_the_size():
    fine = capped_grid(1000.0, 1000.0, 0.05, 10**9, nodes=True)
    capped = capped_grid(1000.0, 1000.0, 0.05, 1_000_000, nodes=True)
    assert fine.cells == 20001 * 20001 and not fine.coarsened
    assert capped.coarsened and capped.cells <= 1_000_000 and capped.resolution_m == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("args,name", [
    ((math.nan, 1.0, 0.1), "extent_x_m"), ((1.0, math.inf, 0.1), "extent_y_m"), ((1.0, 1.0, 0.0), "resolution_m"),
    ((1.0, 1.0, math.nan), "resolution_m"), ((-1.0, 1.0, 0.1), "extent_x_m"),
])
def test_bad_input_is_refused_naming_it(args, name):
    with pytest.raises(ValueError, match=name):
        capped_grid(*args)
