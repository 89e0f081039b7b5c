"""Drift-prediction benchmark over the paper's flow cases, in-process (no ROS).

For every case (a scenario file) and seed:

1. the UAV flies its survey (uav_flow_sensor.survey, the scenario's area, default settings plus
   the scenario's ``uav`` overrides), starting at a random time in [0, --survey-start-max-s]
   (so the periodic case is seen at different phases), and the radar (uav_flow_sensor.radar)
   reads the scenario's true FlowModel with seeded noise and dropouts;
2. at the survey's end ``t_p``, ``--floaters`` floaters start at random points on the water (in
   the area, off the reefs); the truth advects them with FlowModel.advect_rk4 at the scenario's
   dt_s plus the scenario's random walk;
3. a track estimate = truth at ``t_p`` + the camera's noise (1-sigma 0.1 m per axis), covariance
   0.1^2 per axis;
4. each mode (none, uniform, field) predicts from ``t_p`` and is compared with the truth at the
   horizons 10, 30, 60 and 120 s. A floater that left the area or entered a reef before a
   horizon is excluded at that horizon and later ones (the ``n`` column says how many remain).

Printed per case and mode: median and 95th-percentile position error at each horizon and
coverage_95, the share of (floater, horizon) pairs whose truth lies inside the predicted 95 %
ellipse (Mahalanobis d^2 <= chi2_2(0.95) = 5.991), pooled over the horizons.
``--json PATH`` writes {case: {mode: {"median_error_m": {"10": e, ...}, "p95_error_m": {...},
"coverage_95": c}}} (null where no floater remained).

Also printed per case: the CPU of one field fit and of one field-mode prediction of 5 tracks over
the default horizon (what drift_predictor publishes twice a sim second), thread CPU time, median
over the seeds (the prediction's: of 5 calls per seed).

    python3 bench/prediction.py [--seeds 5] [--floaters 40] [--cases uniform_0p10 vortex] [--json out.json]
"""
import os
import sys
from pathlib import Path

# Before numpy loads: OpenBLAS's thread pool on 2 shared cores made one fit 50x slower.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
import zlib  # noqa: E402

import numpy as np  # noqa: E402
import shapely  # noqa: E402
from shapely.ops import unary_union  # noqa: E402

from asv_world.scenario import load_scenario, resolve_scenario  # noqa: E402
from drift_predictor.field import FieldSettings, FlowSamples, fit_field, fit_uniform  # noqa: E402
from drift_predictor.prediction import MODES, PredictionSettings, TrackState, predict  # noqa: E402
from drift_predictor.query import PredictionQuery  # noqa: E402
from uav_flow_sensor.radar import RadarSettings, measure  # noqa: E402
from uav_flow_sensor.survey import SurveyFlight, SurveySettings, lawnmower  # noqa: E402

CASES = ("uniform_0p05", "uniform_0p10", "uniform_0p15", "periodic", "accelerating", "vortex")
HORIZONS_S = (10, 30, 60, 120)
CAMERA_STD_M = 0.1
CHI2_2_95 = 5.991464547107979


def _overrides(cls, uav: dict):
    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in uav.items() if k in names})


def survey_samples(sc, rng: np.random.Generator, t0_s: float = 0.0) -> tuple[FlowSamples, float]:
    """The UAV's survey over the scenario's area from t0_s: readings and the survey's end time."""
    ss = _overrides(SurveySettings, sc.uav)
    rs = _overrides(RadarSettings, {**sc.uav, "dwell_s": ss.dwell_s})
    flight = SurveyFlight(lawnmower(sc.area, ss.line_spacing_m, ss.margin_m), ss, t0_s)
    readings = [measure(sc.flow, xy, t, rs, rng) for t, xy in flight.samples_due(t0_s - 1.0, flight.end_s)]
    readings = [r for r in readings if r is not None]
    s = FlowSamples.from_radar([r.t_s for r in readings], [r.xy for r in readings],
                               [r.velocity for r in readings], [r.speed_std_mps for r in readings],
                               [r.direction_std_rad for r in readings], [r.dwell_s for r in readings])
    return s, flight.end_s


def random_water_points(sc, n: int, rng: np.random.Generator) -> np.ndarray:
    x0, y0, x1, y1 = sc.area
    reefs = unary_union([r.shape for r in sc.reefs]) if sc.reefs else None
    out = np.empty((0, 2))
    while len(out) < n:
        p = rng.uniform([x0, y0], [x1, y1], (4 * n, 2))
        if reefs is not None:
            p = p[~shapely.contains_xy(reefs, p[:, 0], p[:, 1])]
        out = np.vstack([out, p])
    return out[:n]


def truth_at(sc, xy0: np.ndarray, t0: float, horizons, rng: np.random.Generator):
    """Truth positions (H, N, 2) at t0 + horizons and whether each floater is still free (H, N)."""
    x0, y0, x1, y1 = sc.area
    reefs = unary_union([r.shape for r in sc.reefs]) if sc.reefs else None
    dt = sc.dt_s
    x = xy0.copy()
    alive = np.ones(len(x), dtype=bool)
    out, ok = [], []
    t = t0
    n_steps = int(round(max(horizons) / dt))
    want = {int(round(h / dt)): h for h in horizons}
    for k in range(1, n_steps + 1):
        x = sc.flow.advect_rk4(x, t, dt) + sc.floater_random_walk_std * math.sqrt(dt) * rng.standard_normal(x.shape)
        t = t0 + k * dt
        inside = (x[:, 0] >= x0) & (x[:, 0] <= x1) & (x[:, 1] >= y0) & (x[:, 1] <= y1)
        if reefs is not None:
            inside &= ~shapely.contains_xy(reefs, x[:, 0], x[:, 1])
        alive &= inside
        if k in want:
            out.append(x.copy())
            ok.append(alive.copy())
    return np.array(out), np.array(ok)


def _cpu_ms(fn, repeats: int = 5) -> float:
    """Median thread CPU time of fn() over repeats calls [ms] (CPU time: the machine may be shared)."""
    out = []
    for _ in range(repeats):
        t0 = time.thread_time()
        fn()
        out.append(1e3 * (time.thread_time() - t0))
    return float(np.median(out))


def run_case(name: str, seeds: int, n_floaters: int, field_settings: FieldSettings,
             pred_settings: PredictionSettings, survey_start_max_s: float = 30.0) -> tuple[dict, dict]:
    sc = load_scenario(resolve_scenario(name))
    errs = {m: {h: [] for h in HORIZONS_S} for m in MODES}
    inside = {m: [] for m in MODES}
    info = {"fit_ms": [], "models": [], "samples": [], "predict5_ms": []}
    for seed in range(seeds):
        rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
        samples, t_p = survey_samples(sc, rng, float(rng.uniform(0.0, survey_start_max_s)))
        xy0 = random_water_points(sc, n_floaters, rng)
        truth, alive = truth_at(sc, xy0, t_p, HORIZONS_S, rng)
        est_xy = xy0 + CAMERA_STD_M * rng.standard_normal(xy0.shape)
        cov = np.diag([CAMERA_STD_M ** 2] * 2 + [0.01, 0.01])
        tracks = [TrackState(i, est_xy[i], np.zeros(2), cov) for i in range(n_floaters)]
        t0 = time.thread_time()
        field_est = fit_field(samples, field_settings, t_p)
        info["fit_ms"].append(1e3 * (time.thread_time() - t0))
        predict(tracks[:5], field_est, pred_settings, t_p, mode="field")         # the tables, once per fit
        info["predict5_ms"].append(_cpu_ms(lambda: predict(tracks[:5], field_est, pred_settings, t_p, mode="field")))
        info["models"].append(field_est.model)
        info["samples"].append(len(samples))
        flows = {"none": field_est, "uniform": fit_uniform(samples, field_settings, t_p), "field": field_est}
        for mode in MODES:
            q = PredictionQuery(predict(tracks, flows[mode], pred_settings, t_p, t_p + max(HORIZONS_S), mode=mode))
            for hi, h in enumerate(HORIZONS_S):
                for i in np.nonzero(alive[hi])[0]:
                    xy, c = q.position(i, t_p + h)
                    e = truth[hi, i] - xy
                    errs[mode][h].append(float(np.hypot(*e)))
                    inside[mode].append(float(e @ np.linalg.solve(c, e)) <= CHI2_2_95)
    result = {}
    for mode in MODES:
        med = {str(h): (float(np.median(errs[mode][h])) if errs[mode][h] else None) for h in HORIZONS_S}
        p95 = {str(h): (float(np.percentile(errs[mode][h], 95)) if errs[mode][h] else None) for h in HORIZONS_S}
        cov95 = float(np.mean(inside[mode])) if inside[mode] else None
        result[mode] = {"median_error_m": med, "p95_error_m": p95, "coverage_95": cov95}
    info["n"] = {str(h): len(errs["field"][h]) for h in HORIZONS_S}
    return result, info


def _f(v, fmt="{:6.3f}") -> str:
    return " " * (len(fmt.format(0.0)) - 1) + "-" if v is None else fmt.format(v)


def print_table(name: str, result: dict, info: dict) -> None:
    print(f"\n== {name}: {info['samples'][0]}-{max(info['samples'])} readings/survey, "
          f"fit {np.median(info['fit_ms']):.0f} ms, 5-track prediction {np.median(info['predict5_ms']):.0f} ms "
          f"(CPU, median), field models: "
          + ", ".join(sorted(set(m.split(')', 1)[1] or 'const' for m in info['models']))))
    print("n per horizon: " + "  ".join(f"{h}s:{info['n'][str(h)]}" for h in HORIZONS_S))
    hdr = " ".join(f"med@{h:<4d}" for h in HORIZONS_S) + " " + " ".join(f"p95@{h:<4d}" for h in HORIZONS_S)
    print(f"{'mode':8s} {hdr} cov95")
    for mode, r in result.items():
        med = " ".join(_f(r["median_error_m"][str(h)], "{:8.3f}") for h in HORIZONS_S)
        p95 = " ".join(_f(r["p95_error_m"][str(h)], "{:8.3f}") for h in HORIZONS_S)
        print(f"{mode:8s} {med} {p95} {_f(r['coverage_95'], '{:5.2f}')}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--floaters", type=int, default=40, help="floaters per seed")
    ap.add_argument("--cases", nargs="+", default=list(CASES))
    ap.add_argument("--survey-start-max-s", type=float, default=30.0,
                    help="the survey starts at a random time in [0, this] [s]")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    t0 = time.perf_counter()
    out = {}
    for name in args.cases:
        result, info = run_case(name, args.seeds, args.floaters, FieldSettings(), PredictionSettings(),
                                args.survey_start_max_s)
        out[name] = result
        print_table(name, result, info)
    print(f"\n{args.seeds} seeds x {args.floaters} floaters per case; errors in m; "
          f"total {time.perf_counter() - t0:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
