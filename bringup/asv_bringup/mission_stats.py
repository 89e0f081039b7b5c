"""Statistics of mission runs (pure Python + scipy): the cells of ``bench/missions.py``.

A run is one ``bringup/run_all.py`` mission: a :class:`RunResult` holds its scenario, mode
(``<predict>/<planner>``), seed and summary.json (None when the run crashed or overran its wall
budget: a failure with unknown numbers). :func:`cell_stats` turns the runs of one cell into
:class:`CellStats`; :func:`aggregate` gives every (scenario, mode) cell plus summary rows per mode
over all scenarios (and over the random and the named scenarios separately when both occur).

Success is the summary's ``success`` (every floater collected, the final target reached, no
collision). Its interval is the Wilson score interval at 95 % (scipy.stats.binomtest): unlike
the normal approximation it stays inside [0, 1] and is not empty at 0 or n successes. A summary
row pools the runs of different scenarios as if they were one sample: its interval is the one of
that pooled rate, not of a mean over scenarios.
"""
from __future__ import annotations

import math
import statistics
from dataclasses import asdict, dataclass
from typing import Iterable, Sequence

from scipy.stats import binomtest

RANDOM_PREFIX = "random:"
ALL = "ALL"
ALL_RANDOM = "ALL random"
ALL_NAMED = "ALL named"


@dataclass(frozen=True)
class RunResult:
    scenario: str                  # the --scenarios entry (name, file stem or random:SEED)
    mode: str                      # "<predict>/<planner>"
    seed: int
    summary: dict | None           # summary.json; None: the run gave none (crash, over budget)
    floaters: int                  # floaters of the scenario (counted as not collected without a summary)
    oracle: dict | None = None     # the oracle's run of the same scenario, seed and planner (oracle_result)


@dataclass(frozen=True)
class CellStats:
    runs: int
    successes: int
    success_rate: float | None
    success_ci95: tuple[float, float] | None      # Wilson score interval, 95 %
    collected: int                 # floaters collected, summed over the runs
    total: int                     # floaters, summed over the runs
    contacts: int                  # runs with at least one collision (reef or moving obstacle)
    no_summary: int                # runs without a summary (crashed or over the wall budget)
    mission_time_s_median: float | None   # over the successful runs
    path_length_m_median: float | None    # over the successful runs
    min_clearance_m_min: float | None     # over every run with a summary
    prediction_error_m_median: float | None
    time_vs_oracle_median: float | None = None    # mission time / the oracle's, runs where both succeeded
    path_vs_oracle_median: float | None = None    # path length / the oracle's, the same runs
    oracle_successes: int | None = None           # runs whose oracle succeeded (None: no oracle)

    def to_json(self) -> dict:
        d = asdict(self)
        d["success_ci95"] = list(self.success_ci95) if self.success_ci95 is not None else None
        return d


def wilson_ci95(successes: int, runs: int) -> tuple[float, float] | None:
    """Wilson score interval (95 %) of a success rate; None for no runs."""
    if isinstance(successes, bool) or isinstance(runs, bool) or not 0 <= successes <= runs:
        raise ValueError(f"need 0 <= successes <= runs, got {successes} of {runs}")
    if runs == 0:
        return None
    ci = binomtest(int(successes), int(runs)).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(ci.low), float(ci.high))


def _median(xs: Iterable) -> float | None:
    v = [float(x) for x in xs if x is not None and math.isfinite(float(x))]
    return statistics.median(v) if v else None


def oracle_result(success: bool, mission_time_s: float, path_length_m: float) -> dict:
    """What a run's oracle contributes: the closed-loop harness (asv_bringup.closed_loop: the same
    planner and controller cores with the true floater futures and current, no perception, no
    latency) on the same scenario, seed and planner."""
    return {"success": bool(success), "mission_time_s": float(mission_time_s), "path_length_m": float(path_length_m)}


def _ratios(runs: Sequence[RunResult], key: str) -> list[float]:
    """summary[key] / oracle[key] of every run where both succeeded."""
    out = []
    for r in runs:
        if r.summary is None or r.oracle is None or r.summary.get("success") is not True \
                or not r.oracle.get("success"):
            continue
        num, den = r.summary.get(key), r.oracle.get(key)
        if num is not None and den is not None and float(den) > 0.0:
            out.append(float(num) / float(den))
    return out


def cell_stats(runs: Sequence[RunResult]) -> CellStats:
    s = [r.summary for r in runs if r.summary is not None]
    good = [x for x in s if x.get("success") is True]
    n, k = len(runs), len(good)
    clear = [x.get("min_clearance_m") for x in s if x.get("min_clearance_m") is not None]
    total = sum(int(r.summary.get("total") or 0) if r.summary is not None else r.floaters for r in runs)
    return CellStats(
        runs=n, successes=k, success_rate=k / n if n else None, success_ci95=wilson_ci95(k, n),
        collected=sum(int(x.get("collected") or 0) for x in s), total=total,
        contacts=sum(1 for x in s if (x.get("collisions") or 0) > 0), no_summary=n - len(s),
        mission_time_s_median=_median(x.get("mission_time_s") for x in good),
        path_length_m_median=_median(x.get("path_length_m") for x in good),
        min_clearance_m_min=min(clear) if clear else None,
        prediction_error_m_median=_median(x.get("prediction_error_m_median") for x in s),
        time_vs_oracle_median=_median(_ratios(runs, "mission_time_s")),
        path_vs_oracle_median=_median(_ratios(runs, "path_length_m")),
        oracle_successes=(sum(1 for r in runs if r.oracle and r.oracle.get("success"))
                          if any(r.oracle is not None for r in runs) else None))


def summary_groups(scenarios: Iterable[str]) -> dict[str, set[str]]:
    """Summary row -> scenarios it pools: ALL always; ALL random / ALL named when both kinds occur."""
    names = set(scenarios)
    rnd = {s for s in names if s.startswith(RANDOM_PREFIX)}
    groups = {ALL: names}
    if rnd and rnd != names:
        groups[ALL_RANDOM] = rnd
        groups[ALL_NAMED] = names - rnd
    return groups


def aggregate(rows: Sequence[RunResult]) -> dict[str, dict[str, CellStats]]:
    """{scenario: {mode: CellStats}} in first-seen order, then the summary rows {ALL...: {mode: ...}}."""
    cells: dict[str, dict[str, list[RunResult]]] = {}
    for r in rows:
        cells.setdefault(r.scenario, {}).setdefault(r.mode, []).append(r)
    table = {scen: {mode: cell_stats(runs) for mode, runs in modes.items()} for scen, modes in cells.items()}
    modes = list(dict.fromkeys(r.mode for r in rows))
    for name, members in summary_groups(cells).items():
        table[name] = {m: cell_stats([r for r in rows if r.mode == m and r.scenario in members]) for m in modes}
    return table


def table_json(table: dict[str, dict[str, CellStats]]) -> dict:
    return {scen: {mode: st.to_json() for mode, st in modes.items()} for scen, modes in table.items()}


# ------------------------------------------------------------------------------------------
# text


COLUMNS = ("scenario", "mode", "runs", "success", "95 % CI", "collected", "contacts", "time [s]", "path [m]",
           "min clear. [m]", "pred. err [m]", "oracle ok", "time/oracle", "path/oracle")


def _f(v: float | None, digits: int = 2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def table_rows(table: dict[str, dict[str, CellStats]]) -> list[list[str]]:
    rows = []
    for scen, modes in table.items():
        for mode, st in modes.items():
            rate = "-" if st.success_rate is None else f"{st.successes}/{st.runs} ({100 * st.success_rate:.0f} %)"
            ci = "-" if st.success_ci95 is None else f"{100 * st.success_ci95[0]:.0f}-{100 * st.success_ci95[1]:.0f} %"
            rows.append([scen, mode, str(st.runs), rate, ci, f"{st.collected}/{st.total}", str(st.contacts),
                         _f(st.mission_time_s_median, 1), _f(st.path_length_m_median, 1),
                         _f(st.min_clearance_m_min), _f(st.prediction_error_m_median),
                         "-" if st.oracle_successes is None else f"{st.oracle_successes}/{st.runs}",
                         _f(st.time_vs_oracle_median), _f(st.path_vs_oracle_median)])
    return rows


def format_table(table: dict[str, dict[str, CellStats]]) -> str:
    rows = table_rows(table)
    widths = [max([len(c)] + [len(r[i]) for r in rows]) for i, c in enumerate(COLUMNS)]
    line = "  ".join("-" * w for w in widths)
    out = [line, "  ".join(c.ljust(w) for c, w in zip(COLUMNS, widths)), line]
    out += ["  ".join(v.ljust(w) if i < 2 else v.rjust(w) for i, (v, w) in enumerate(zip(r, widths))) for r in rows]
    return "\n".join(out + [line])


def format_markdown(table: dict[str, dict[str, CellStats]], note: str) -> str:
    rows = table_rows(table)
    out = ["| " + " | ".join(COLUMNS) + " |", "|" + "|".join(["---"] * 2 + ["---:"] * (len(COLUMNS) - 2)) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out) + f"\n\n{note}\n"


# ------------------------------------------------------------------------------------------
# scenario lists


def expand_scenarios(entries: Iterable[str]) -> list[str]:
    """``random:A-B`` -> random:A ... random:B (inclusive); other entries as given; duplicates
    dropped (first kept). ValueError on a malformed random entry."""
    out: list[str] = []
    for e in entries:
        if not e.startswith(RANDOM_PREFIX):
            out.append(e)
            continue
        body = e[len(RANDOM_PREFIX):]
        lo, sep, hi = body.partition("-")
        if not lo.isdigit() or (sep and not hi.isdigit()):
            raise ValueError(f"{e!r}: expected random:SEED or random:FIRST-LAST (non-negative integers)")
        a, b = int(lo), int(hi) if sep else int(lo)
        if b < a:
            raise ValueError(f"{e!r}: LAST must be >= FIRST")
        out.extend(f"{RANDOM_PREFIX}{k}" for k in range(a, b + 1))
    return list(dict.fromkeys(out))
