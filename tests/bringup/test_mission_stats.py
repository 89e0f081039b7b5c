"""Statistics of mission runs (asv_bringup.mission_stats) on synthetic run results: the Wilson
interval against published values, the cell numbers, the summary rows, the tables, the
scenario lists of bench/missions.py."""
from __future__ import annotations

import json
import math

import pytest

from asv_bringup import mission_stats as ms


# Newcombe (1998), "Two-sided confidence intervals for the single proportion", Table I, method 3
# (Wilson score interval without continuity correction)
@pytest.mark.parametrize("k, n, low, high", [
    (81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718),
    (29, 29, 0.8830, 1.0),
])
def test_wilson_interval_matches_published_values(k, n, low, high):
    lo, hi = ms.wilson_ci95(k, n)
    assert lo == pytest.approx(low, abs=5e-5) and hi == pytest.approx(high, abs=5e-5)


@pytest.mark.parametrize("k, n", [(0, 1), (1, 1), (3, 7), (10, 20), (19, 20), (0, 50)])
def test_wilson_interval_holds_the_rate_and_narrows_with_more_runs(k, n):
    lo, hi = ms.wilson_ci95(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0 and hi - lo > 0.0
    lo4, hi4 = ms.wilson_ci95(4 * k, 4 * n)
    assert hi4 - lo4 < hi - lo


def test_wilson_interval_of_no_runs_and_bad_counts():
    assert ms.wilson_ci95(0, 0) is None
    for k, n in [(-1, 3), (4, 3), (True, 2)]:
        with pytest.raises(ValueError):
            ms.wilson_ci95(k, n)


def summary(success, collected, total, collisions=0, time_s=None, path_m=None, clearance=0.5, pred=None):
    return {"success": success, "collected": collected, "total": total, "collisions": collisions,
            "mission_time_s": time_s, "path_length_m": path_m, "min_clearance_m": clearance,
            "prediction_error_m_median": pred}


def run(scenario, mode, seed, s, floaters=5):
    return ms.RunResult(scenario, mode, seed, s, floaters)


CELL = [
    run("static", "field/improved", 0, summary(True, 5, 5, time_s=70.0, path_m=30.0, clearance=0.4, pred=0.2)),
    run("static", "field/improved", 1, summary(True, 5, 5, time_s=90.0, path_m=34.0, clearance=0.3, pred=0.4)),
    run("static", "field/improved", 2, summary(True, 5, 5, time_s=80.0, path_m=50.0, clearance=0.6, pred=0.3)),
    run("static", "field/improved", 3, summary(False, 5, 5, collisions=2, time_s=60.0, path_m=20.0,
                                               clearance=-0.1, pred=0.5)),           # a contact: not a success
    run("static", "field/improved", 4, summary(False, 3, 5, pred=1.0)),             # timed out
    run("static", "field/improved", 5, None),                                        # crashed: no summary
]


def test_cell_numbers_from_synthetic_runs():
    st = ms.cell_stats(CELL)
    assert (st.runs, st.successes, st.no_summary, st.contacts) == (6, 3, 1, 1)
    assert st.success_rate == pytest.approx(0.5)
    assert st.success_ci95 == pytest.approx(ms.wilson_ci95(3, 6))
    assert (st.collected, st.total) == (23, 30)            # the crashed run: its 5 floaters, none collected
    assert st.mission_time_s_median == pytest.approx(80.0)   # successful runs only
    assert st.path_length_m_median == pytest.approx(34.0)
    assert st.min_clearance_m_min == pytest.approx(-0.1)     # every run with a summary
    assert st.prediction_error_m_median == pytest.approx(0.4)


def test_cell_without_successes_has_no_medians_but_an_interval():
    st = ms.cell_stats([run("x", "none/improved", k, summary(False, 1, 5)) for k in range(4)])
    assert st.successes == 0 and st.success_rate == 0.0 and st.success_ci95[0] == 0.0 and st.success_ci95[1] > 0.3
    assert st.mission_time_s_median is None and st.path_length_m_median is None


def test_oracle_ratios_over_runs_where_both_succeeded():
    orc = ms.oracle_result
    runs = [ms.RunResult("static", "field/improved", 0, summary(True, 5, 5, time_s=80.0, path_m=30.0), 5,
                         orc(True, 64.0, 25.0)),                     # 1.25, 1.2
            ms.RunResult("static", "field/improved", 1, summary(True, 5, 5, time_s=60.0, path_m=33.0), 5,
                         orc(True, 60.0, 30.0)),                     # 1.0, 1.1
            ms.RunResult("static", "field/improved", 2, summary(True, 5, 5, time_s=99.0, path_m=40.0), 5,
                         orc(True, 45.0, 20.0)),                     # 2.2, 2.0
            ms.RunResult("static", "field/improved", 3, summary(True, 5, 5, time_s=70.0, path_m=30.0), 5,
                         orc(False, 10.0, 5.0)),                     # the oracle failed: no ratio
            ms.RunResult("static", "field/improved", 4, summary(False, 4, 5, time_s=90.0, path_m=30.0), 5,
                         orc(True, 10.0, 5.0)),                      # the run failed: no ratio
            ms.RunResult("static", "field/improved", 5, None, 5, orc(True, 10.0, 5.0))]
    st = ms.cell_stats(runs)
    assert st.oracle_successes == 5
    assert st.time_vs_oracle_median == pytest.approx(1.25)
    assert st.path_vs_oracle_median == pytest.approx(1.2)
    line = next(r for r in ms.table_rows({"static": {"field/improved": st}}))
    assert line[-3:] == ["5/6", "1.25", "1.20"]


def test_cells_without_oracle_say_so():
    st = ms.cell_stats(CELL)
    assert st.oracle_successes is None and st.time_vs_oracle_median is None and st.path_vs_oracle_median is None
    assert ms.table_rows({"static": {"field/improved": st}})[0][-3:] == ["-", "-", "-"]


def _rows():
    rows = list(CELL)
    for seed in range(6):
        rows.append(run("static", "none/improved", seed, summary(seed < 2, 5 if seed < 2 else 2, 5)))
        rows.append(run("random:3", "field/improved", seed, summary(seed != 0, 7 if seed else 4, 7), floaters=7))
        rows.append(run("random:3", "none/improved", seed, summary(False, 3, 7), floaters=7))
    return rows


def test_aggregate_cells_and_summary_rows():
    table = ms.aggregate(_rows())
    assert list(table) == ["static", "random:3", ms.ALL, ms.ALL_RANDOM, ms.ALL_NAMED]
    assert table["static"]["field/improved"] == ms.cell_stats(CELL)
    f_all = table[ms.ALL]["field/improved"]
    assert (f_all.runs, f_all.successes) == (12, 3 + 5)       # pooled over both scenarios
    assert f_all.success_ci95 == pytest.approx(ms.wilson_ci95(8, 12))
    assert (f_all.collected, f_all.total) == (23 + 4 + 5 * 7, 30 + 42)
    n_all = table[ms.ALL]["none/improved"]
    assert (n_all.runs, n_all.successes) == (12, 2)
    assert table[ms.ALL_RANDOM]["field/improved"] == table["random:3"]["field/improved"]
    assert table[ms.ALL_NAMED]["none/improved"] == table["static"]["none/improved"]


def test_named_only_bench_has_one_summary_row():
    table = ms.aggregate([r for r in _rows() if r.scenario == "static"])
    assert list(table) == ["static", ms.ALL]
    assert table[ms.ALL]["field/improved"] == table["static"]["field/improved"]


def test_json_and_text_tables():
    table = ms.aggregate(_rows())
    data = json.loads(json.dumps(ms.table_json(table)))
    cell = data["static"]["field/improved"]
    assert cell["runs"] == 6 and cell["successes"] == 3 and cell["success_rate"] == 0.5
    lo, hi = cell["success_ci95"]
    assert math.isclose(lo, ms.wilson_ci95(3, 6)[0]) and math.isclose(hi, ms.wilson_ci95(3, 6)[1])
    assert {"collected", "total", "contacts", "no_summary", "mission_time_s_median", "path_length_m_median"} <= set(cell)
    text = ms.format_table(table)
    lo_pct, hi_pct = (f"{100 * v:.0f}" for v in ms.wilson_ci95(3, 6))
    line = next(ln for ln in text.splitlines() if ln.startswith("static ") and "field/improved" in ln)
    assert "3/6 (50 %)" in line and f"{lo_pct}-{hi_pct} %" in line and "23/30" in line and "80.0" in line
    md = ms.format_markdown(table, "note").splitlines()
    assert md[0].count("|") == md[1].count("|") == md[2].count("|") == len(ms.COLUMNS) + 1
    assert any(ln.startswith(f"| {ms.ALL} | field/improved | 12 | 8/12 (67 %)") for ln in md)


@pytest.mark.parametrize("entries, expected", [
    (["static", "random:3"], ["static", "random:3"]),
    (["random:0-3"], ["random:0", "random:1", "random:2", "random:3"]),
    (["random:2-2", "random:1-3", "vortex"], ["random:2", "random:1", "random:3", "vortex"]),
    (["x.yaml", "x.yaml"], ["x.yaml"]),
])
def test_expand_scenarios(entries, expected):
    assert ms.expand_scenarios(entries) == expected


@pytest.mark.parametrize("bad", ["random:", "random:a", "random:3-", "random:-3", "random:5-2", "random:1-2-3"])
def test_expand_scenarios_refuses_malformed_ranges(bad):
    with pytest.raises(ValueError, match="random"):
        ms.expand_scenarios([bad])
