"""Surface-current estimation from the UAV's radar samples (pure numpy/scipy).

Model (per velocity component c in {east, north})::

    v_c(x, t) = h(t)^T beta_c + f_c(x) + noise,     f_c ~ GP(0, sf^2 exp(-|x - x'|^2 / (2 l^2)))

- ``h(t)`` is the common-mode temporal basis, the same everywhere in the area: a constant, and
  when the data support them a linear trend ``(t - t_ref)`` and a sinusoid
  ``sin/cos(2 pi (t - t_ref) / P)``. Every basis column is averaged over each reading's dwell
  window, as the radar averages the current over the dwell.
- ``f_c(x)`` is the spatial part: Gaussian-process regression with a squared-exponential (RBF)
  kernel. Why RBF: at the scale of a 10 m pond a surface current is smooth (no fronts), RBF gives
  a smooth, differentiable mean (RK4 through it behaves), and with a length scale chosen by
  marginal likelihood it covers both a near-uniform field (long l: the GP collapses to the basis)
  and vortices (short l). (Matern 3/2 and 5/2 were tried on the bench's vortex case: the same
  error and no better calibration, so the simpler kernel stays.)
- noise: each reading's own stated 1-sigma, converted from (speed_std, direction_std) into
  east/north components, plus ``model_noise_mps`` in quadrature (model error), plus a
  micro-scale variance (the geostatistical nugget: variability below the sampling resolution,
  chosen by marginal likelihood from a small grid; on the bench it is 0 in uniform flow and
  0.02 m/s in the vortex case, whose 0.6 m cores the 2 m survey cannot resolve). The micro-scale
  part is real flow, so it also adds to the predicted variance at new points.

Fitting is GP regression with explicit basis functions (Rasmussen & Williams 2006, section 2.7):
``beta`` by generalised least squares, the GP on the residual. Hyperparameters ``(l, sf, micro)``
come from the profile marginal likelihood on a small grid; the temporal model is chosen by BIC
(profile log-likelihood minus ``0.5 k ln n``, minus extra penalties: for a period, the search
over many periods; for a trend, that one lawnmower survey confounds time with the position
along the pattern): no trend and no period unless the data support them. On the bench's
survey (about 32 readings) spurious gains stayed below 4.3 nats (trend) and 6.8 (period) and
true ones above 30, so the thresholds (about 8 and 12 nats) sit in between. The period ``P`` is
found by a least-squares periodogram over a uniform frequency grid (oversampled relative to the
data span), refined by a bounded 1-D search; its 1-sigma comes from the curvature of the profile
log-likelihood.

:meth:`FlowEstimate.velocity` gives mean and 1-sigma at any points and any time ``t``, also in
the future. The 1-sigma includes the GP's spatial uncertainty, the uncertainty of the basis
coefficients (so an extrapolated trend grows more uncertain with time), of the period, and an
unmodelled-change term that grows with the square root of the time since the newest reading.
:meth:`FlowEstimate.error_basis` gives the same uncertainty as signed error columns (used by the
drift prediction's sigma points). The time-independent spatial parts are tabulated once per
fit on fine grids (bilinear), so evaluations along many trajectories stay cheap.

Cost is bounded: at most ``max_samples`` readings are used (newest first per ``location_cell_m``
cell, then the next newest, ...), readings older than ``max_sample_age_s`` are dropped, and the
model selection runs on at most ``hyper_samples`` of them.

Before any reading there is :class:`NoFlowEstimate`: an explicit no-estimate state that never
invents a flow (zero mean, large 1-sigma, empty grid).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dpotrf, dpotrs, dtrtrs

from asv_common.grid import DEFAULT_MAX_GRID_CELLS, capped_grid
from asv_common.geometry import BilinearGrid
from asv_common.spec import require, spec

NO_ESTIMATE = 0          # = FlowField.STATE_NO_ESTIMATE = DriftPredictionArray.FLOW_NONE
ESTIMATED = 1            # = FlowField.STATE_ESTIMATED = DriftPredictionArray.FLOW_ESTIMATED
_LOG_2PI = math.log(2.0 * math.pi)


# --------------------------------------------------------------------------------------------
# samples
# --------------------------------------------------------------------------------------------

def component_std(velocity: np.ndarray, speed_std_mps: np.ndarray,
                  direction_std_rad: np.ndarray) -> np.ndarray:
    """(N, 2) east/north 1-sigma of readings given as speed and direction 1-sigmas.

    Along the measured direction the error is the speed error, across it ``speed * dir_std``;
    both are rotated onto the axes. A zero reading (no direction) gets ``speed_std`` on both.
    """
    v = np.asarray(velocity, dtype=float).reshape(-1, 2)
    s_std = np.asarray(speed_std_mps, dtype=float).reshape(-1)
    d_std = np.asarray(direction_std_rad, dtype=float).reshape(-1)
    speed = np.hypot(v[:, 0], v[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        ex = np.where(speed > 1e-9, v[:, 0] / speed, 1.0)
        ey = np.where(speed > 1e-9, v[:, 1] / speed, 0.0)
    along = s_std ** 2
    across = (speed * d_std) ** 2
    var_x = np.where(speed > 1e-9, along * ex ** 2 + across * ey ** 2, along)
    var_y = np.where(speed > 1e-9, along * ey ** 2 + across * ex ** 2, along)
    return np.sqrt(np.column_stack([var_x, var_y]))


@dataclass(frozen=True, eq=False)
class FlowSamples:
    """Radar readings as arrays. Map ENU metres, m/s, sim seconds."""
    t_s: np.ndarray          # (N,) end of each reading's dwell [s]
    xy: np.ndarray           # (N, 2) sampled point [m]
    velocity: np.ndarray     # (N, 2) measured surface velocity [m/s]
    std: np.ndarray          # (N, 2) east/north 1-sigma [m/s]
    dwell_s: np.ndarray      # (N,) integration time [s]

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        n = len(t)
        arrays = {"t_s": t,
                  "xy": np.asarray(self.xy, dtype=float).reshape(n, 2),
                  "velocity": np.asarray(self.velocity, dtype=float).reshape(n, 2),
                  "std": np.asarray(self.std, dtype=float).reshape(n, 2),
                  "dwell_s": np.asarray(self.dwell_s, dtype=float).reshape(n)}
        for name, a in arrays.items():
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: must be finite")
            object.__setattr__(self, name, a)
        if np.any(arrays["std"] < 0.0):
            raise ValueError("std: must be >= 0")
        if np.any(arrays["dwell_s"] < 0.0):
            raise ValueError("dwell_s: must be >= 0")

    @classmethod
    def empty(cls) -> "FlowSamples":
        return cls(np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))

    @classmethod
    def from_radar(cls, t_s, xy, velocity, speed_std_mps, direction_std_rad, dwell_s) -> "FlowSamples":
        """From the radar's (speed_std, direction_std) form (FlowSample message, FlowReading)."""
        velocity = np.asarray(velocity, dtype=float).reshape(-1, 2)
        return cls(t_s, xy, velocity, component_std(velocity, speed_std_mps, direction_std_rad), dwell_s)

    def __len__(self) -> int:
        return len(self.t_s)

    def take(self, idx) -> "FlowSamples":
        return FlowSamples(self.t_s[idx], self.xy[idx], self.velocity[idx], self.std[idx], self.dwell_s[idx])

    def concat(self, other: "FlowSamples") -> "FlowSamples":
        return FlowSamples(np.concatenate([self.t_s, other.t_s]), np.vstack([self.xy, other.xy]),
                           np.vstack([self.velocity, other.velocity]), np.vstack([self.std, other.std]),
                           np.concatenate([self.dwell_s, other.dwell_s]))


class SampleStore:
    """Every reading received so far (exact duplicates dropped), oldest dropped beyond max_stored."""

    def __init__(self, max_stored: int = 20000) -> None:
        if max_stored < 1:
            raise ValueError(f"max_stored: must be >= 1, got {max_stored}")
        self._max = int(max_stored)
        self._samples = FlowSamples.empty()
        self._keys: set[tuple[int, int, int]] = set()
        self.version = 0            # increments whenever new readings were added

    @property
    def samples(self) -> FlowSamples:
        return self._samples

    def __len__(self) -> int:
        return len(self._samples)

    @staticmethod
    def _key(t: float, xy: np.ndarray) -> tuple[int, int, int]:
        return (int(round(t * 1e6)), int(round(xy[0] * 1e6)), int(round(xy[1] * 1e6)))

    def retain(self, mask: np.ndarray) -> None:
        """Keep only the readings where mask is true (e.g. inside a water map that came later)."""
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        if mask.all():
            return
        self._samples = self._samples.take(np.nonzero(mask)[0])
        self._keys = {self._key(self._samples.t_s[i], self._samples.xy[i]) for i in range(len(self._samples))}
        self.version += 1

    def add(self, new: FlowSamples) -> int:
        """Add readings; returns how many were new."""
        fresh = []
        for i in range(len(new)):
            k = self._key(new.t_s[i], new.xy[i])
            if k not in self._keys:
                self._keys.add(k)
                fresh.append(i)
        if not fresh:
            return 0
        merged = self._samples.concat(new.take(np.asarray(fresh)))
        if len(merged) > self._max:
            order = np.argsort(merged.t_s, kind="stable")[-self._max:]
            merged = merged.take(np.sort(order))
            self._keys = {self._key(merged.t_s[i], merged.xy[i]) for i in range(len(merged))}
        self._samples = merged
        self.version += 1
        return len(fresh)


# --------------------------------------------------------------------------------------------
# settings
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FieldSettings:
    length_scales_m: tuple[float, ...] = field(default=(1.0, 1.5, 2.5, 4.0, 8.0), metadata=spec(
        "candidate RBF length scales, chosen by marginal likelihood [m]"))
    signal_stds_mps: tuple[float, ...] = field(default=(0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.12), metadata=spec(
        "candidate GP signal 1-sigmas (spatial variability), chosen by marginal likelihood [m/s]"))
    micro_scale_stds_mps: tuple[float, ...] = field(default=(0.0, 0.02), metadata=spec(
        "candidate 1-sigmas of micro-scale variability (below the sampling resolution), chosen by "
        "marginal likelihood: a nugget in the fit that adds to the predicted variance [m/s]"))
    model_noise_mps: float = field(default=0.005, metadata=spec(
        "model error added in quadrature to each reading's stated 1-sigma [m/s]", 0.0, 1.0))
    min_sample_std_mps: float = field(default=0.002, metadata=spec(
        "floor of a reading's 1-sigma per component [m/s]", 1e-6, 1.0))
    max_samples: int = field(default=300, metadata=spec(
        "most readings used in one fit (newest per location first) [-]", 1, 5000))
    hyper_samples: int = field(default=100, metadata=spec(
        "most readings used to choose hyperparameters and temporal model (every k-th in time) [-]", 10, 5000))
    location_cell_m: float = field(default=0.5, metadata=spec(
        "cell size that defines 'the same location' for the sample cap [m]", 0.01, 100.0))
    max_sample_age_s: float = field(default=1800.0, metadata=spec(
        "readings older than this are not used [s]", 1.0, 1e7))
    temporal_model: bool = field(default=True, metadata=spec(
        "fit a trend and a period when the data support them"))
    min_samples_temporal: int = field(default=10, metadata=spec(
        "fewest readings before trend or period are considered [-]", 3, 100000))
    min_span_s: float = field(default=20.0, metadata=spec(
        "shortest data time span before trend or period are considered [s]", 0.0, 1e6))
    min_period_s: float = field(default=8.0, metadata=spec("shortest period searched [s]", 0.1, 1e6))
    max_period_s: float = field(default=600.0, metadata=spec("longest period searched [s]", 0.1, 1e7))
    min_cycles: float = field(default=1.0, metadata=spec(
        "a period is searched only if the data span at least this many cycles [-]", 0.1, 100.0))
    period_oversampling: float = field(default=5.0, metadata=spec(
        "frequency-grid oversampling of the period search (1 / (k span) spacing) [-]", 1.0, 50.0))
    max_period_candidates: int = field(default=200, metadata=spec(
        "most candidate periods on the search grid [-]", 4, 5000))
    trend_extra_penalty: float = field(default=4.0, metadata=spec(
        "extra BIC penalty for a trend (a single survey confounds time with position) [nats]", 0.0, 1000.0))
    periodic_extra_penalty: float = field(default=6.0, metadata=spec(
        "extra BIC penalty for a period found by search (look-elsewhere effect) [nats]", 0.0, 1000.0))
    unmodelled_change_mps_per_sqrt_s: float = field(default=0.0002, metadata=spec(
        "1-sigma of unmodelled change of the flow since the newest reading [m/s/sqrt(s)]", 0.0, 1.0))

    def __post_init__(self) -> None:
        for name in ("length_scales_m", "signal_stds_mps"):
            vals = getattr(self, name)
            object.__setattr__(self, name, tuple(float(v) for v in vals))
            require(len(vals) >= 1, name, "needs at least one candidate")
            require(all(math.isfinite(v) and v > 0.0 for v in vals), name,
                    f"candidates must be finite and > 0, got {vals}")
        vals = tuple(float(v) for v in self.micro_scale_stds_mps)
        object.__setattr__(self, "micro_scale_stds_mps", vals)
        require(len(vals) >= 1 and all(math.isfinite(v) and v >= 0.0 for v in vals), "micro_scale_stds_mps",
                f"needs at least one finite candidate >= 0, got {vals}")
        for name in ("model_noise_mps", "min_span_s", "trend_extra_penalty", "periodic_extra_penalty",
                     "unmodelled_change_mps_per_sqrt_s"):
            v = getattr(self, name)
            require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        for name in ("min_sample_std_mps", "location_cell_m", "max_sample_age_s", "min_period_s",
                     "max_period_s", "min_cycles"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        require(self.period_oversampling >= 1.0, "period_oversampling", f"must be >= 1, got {self.period_oversampling}")
        require(self.max_period_s > self.min_period_s, "max_period_s",
                f"must exceed min_period_s ({self.min_period_s}), got {self.max_period_s}")
        require(self.max_samples >= 1, "max_samples", f"must be >= 1, got {self.max_samples}")
        require(self.hyper_samples >= 10, "hyper_samples", f"must be >= 10, got {self.hyper_samples}")
        require(self.max_period_candidates >= 4, "max_period_candidates",
                f"must be >= 4, got {self.max_period_candidates}")
        require(self.min_samples_temporal >= 3, "min_samples_temporal",
                f"must be >= 3, got {self.min_samples_temporal}")


# --------------------------------------------------------------------------------------------
# estimates (all share mean(xy, t) and velocity(xy, t) -> (mean, std))
# --------------------------------------------------------------------------------------------

class FlowEstimateLike(Protocol):
    state: int
    sample_count: int
    model: str

    def velocity(self, xy, t_s: float) -> tuple[np.ndarray, np.ndarray]: ...

    def mean(self, xy, t_s: float) -> np.ndarray: ...

    def error_basis(self, xy, t_s: float) -> tuple[np.ndarray, np.ndarray]: ...

    # optional: error_columns(xy, t_s) -> error_basis(xy, t_s)[1] without computing the mean



def _points(xy) -> np.ndarray:
    return np.asarray(xy, dtype=float).reshape(-1, 2)


class NoFlowEstimate:
    """No reading yet: zero mean, ``prior_std_mps`` 1-sigma. Never invents a flow."""
    state = NO_ESTIMATE
    sample_count = 0
    model = "none"

    def __init__(self, prior_std_mps: float = 0.3) -> None:
        self.prior_std_mps = float(prior_std_mps)

    def mean(self, xy, t_s: float) -> np.ndarray:
        return np.zeros((len(_points(xy)), 2))

    def velocity(self, xy, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        n = len(_points(xy))
        return np.zeros((n, 2)), np.full((n, 2), self.prior_std_mps)


@dataclass(frozen=True, eq=False)
class UniformEstimate:
    """The paper's equation-1 flow: one velocity Vm at direction alpha everywhere, at all times.

    ``mean_mps`` is the inverse-variance weighted mean of all readings (per component);
    ``std_mps`` is the standard error of that mean plus the readings' spread beyond their stated
    noise (the flow's real variability, which equation 1 ignores), in quadrature.
    """
    mean_mps: np.ndarray      # (2,)
    std_mps: np.ndarray       # (2,)
    sample_count: int
    state: int = ESTIMATED
    model: str = "uniform"

    @property
    def speed_mps(self) -> float:
        return float(np.hypot(*self.mean_mps))

    @property
    def direction_rad(self) -> float:
        """alpha: direction the water flows to, ENU (from east, counter-clockwise)."""
        return float(math.atan2(self.mean_mps[1], self.mean_mps[0]))

    def mean(self, xy, t_s: float) -> np.ndarray:
        return np.tile(self.mean_mps, (len(_points(xy)), 1))

    def velocity(self, xy, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        n = len(_points(xy))
        return np.tile(self.mean_mps, (n, 1)), np.tile(self.std_mps, (n, 1))

    def error_basis(self, xy, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Mean (N, 2) and error basis (N, 2, 2): one constant-sign error per component."""
        return self.mean(xy, t_s), self.error_columns(xy, t_s)

    def error_columns(self, xy, t_s: float) -> np.ndarray:
        return np.tile(np.diag(self.std_mps), (len(_points(xy)), 1, 1))


def fit_uniform(samples: FlowSamples, settings: FieldSettings | None = None,
                t_now_s: float | None = None) -> UniformEstimate | NoFlowEstimate:
    """Vm and alpha of equation 1 from the readings (the same readings the field fit uses)."""
    settings = settings or FieldSettings()
    s = select_for_fit(samples, settings, t_now_s)
    if len(s) == 0:
        return NoFlowEstimate()
    var = np.maximum(s.std, settings.min_sample_std_mps) ** 2 + settings.model_noise_mps ** 2
    w = 1.0 / var
    mean = np.sum(w * s.velocity, axis=0) / np.sum(w, axis=0)
    var_of_mean = 1.0 / np.sum(w, axis=0)
    if len(s) > 1:
        spread = np.sum(w * (s.velocity - mean) ** 2, axis=0) / np.sum(w, axis=0) * len(s) / (len(s) - 1)
        excess = np.maximum(0.0, spread - len(s) / np.sum(w, axis=0))
    else:
        excess = np.zeros(2)
    return UniformEstimate(mean, np.sqrt(var_of_mean + excess), len(s))


@dataclass(frozen=True)
class TemporalModel:
    """The common-mode temporal basis: constant [+ trend] [+ sin/cos of period_s]."""
    t_ref_s: float
    trend: bool = False
    period_s: float | None = None
    period_std_s: float = 0.0

    @property
    def n_basis(self) -> int:
        return 1 + int(self.trend) + (2 if self.period_s is not None else 0)

    def basis(self, t_end_s, dwell_s=0.0) -> np.ndarray:
        """(N, p) basis averaged over [t_end - dwell, t_end] (instantaneous when dwell = 0)."""
        t_end = np.asarray(t_end_s, dtype=float).reshape(-1)
        d = np.broadcast_to(np.asarray(dwell_s, dtype=float), t_end.shape)
        cols = [np.ones_like(t_end)]
        if self.trend:
            cols.append(t_end - 0.5 * d - self.t_ref_s)
        if self.period_s is not None:
            cols.extend(_periodic_cols(t_end - self.t_ref_s, d, self.period_s))
        return np.column_stack(cols)

    def basis_at(self, t_s: float) -> np.ndarray:
        """(p,) instantaneous basis at one time (the fast path of basis(t, 0))."""
        out = [1.0]
        tau = t_s - self.t_ref_s
        if self.trend:
            out.append(tau)
        if self.period_s is not None:
            a = 2.0 * math.pi * tau / self.period_s
            out.extend((math.sin(a), math.cos(a)))
        return np.array(out)

    def describe(self) -> str:
        out = ""
        if self.trend:
            out += "+trend"
        if self.period_s is not None:
            out += f"+period={self.period_s:.1f}s"
        return out


def _periodic_cols(tau_end: np.ndarray, dwell: np.ndarray, period_s: float) -> list[np.ndarray]:
    """sin and cos of 2 pi tau / P averaged over [tau_end - dwell, tau_end]."""
    w = 2.0 * math.pi / period_s
    wd = w * dwell
    small = wd < 1e-6
    a = tau_end - dwell
    with np.errstate(invalid="ignore", divide="ignore"):
        s_avg = np.where(small, np.sin(w * tau_end), (np.cos(w * a) - np.cos(w * tau_end)) / np.where(small, 1.0, wd))
        c_avg = np.where(small, np.cos(w * tau_end), (np.sin(w * tau_end) - np.sin(w * a)) / np.where(small, 1.0, wd))
    return [s_avg, c_avg]


def select_for_fit(samples: FlowSamples, settings: FieldSettings, t_now_s: float | None = None) -> FlowSamples:
    """Readings used in a fit: not older than max_sample_age_s, at most max_samples of them.

    Beyond the cap the newest reading of every location cell is kept first, then the second
    newest of every cell, and so on, so the whole area stays covered while old repeats go first.
    """
    if len(samples) == 0:
        return samples
    t_now = float(np.max(samples.t_s)) if t_now_s is None else float(t_now_s)
    keep = np.nonzero(samples.t_s >= t_now - settings.max_sample_age_s)[0]
    s = samples.take(keep)
    if len(s) <= settings.max_samples:
        return s
    cells = np.floor(s.xy / settings.location_cell_m).astype(np.int64)
    _, cell_id = np.unique(cells, axis=0, return_inverse=True)
    cell_id = cell_id.reshape(-1)
    order = np.lexsort((-s.t_s, cell_id))               # by cell, newest first within a cell
    rank = np.empty(len(s), dtype=np.int64)
    sorted_cells = cell_id[order]
    starts = np.r_[0, np.nonzero(np.diff(sorted_cells))[0] + 1]
    run_start = np.repeat(starts, np.diff(np.r_[starts, len(s)]))
    rank[order] = np.arange(len(s)) - run_start
    chosen = np.lexsort((-s.t_s, rank))[: settings.max_samples]
    return s.take(np.sort(chosen))


@dataclass(frozen=True, eq=False)
class _ComponentFit:
    chol: tuple                 # cho_factor of K
    alpha: np.ndarray           # (n,) K^-1 (y - H beta)
    beta: np.ndarray            # (p,)
    ki_h: np.ndarray            # (n, p) K^-1 H
    a_inv_sqrt: np.ndarray      # (p, p) S with S S^T = (H^T K^-1 H)^-1, the coefficients' covariance


def _cell_terms(v: np.ndarray) -> np.ndarray:
    """(2, 2, C, cells) BilinearGrid's cell terms of node values v (height, width, C), height and
    width >= 2: ``[0, dj]`` the value of node (i, j + dj), ``[1, dj]`` the difference to node
    (i + 1, j + dj), cell ``j (width - 1) + i``. Values first, then differences: each half is one
    contiguous block of a lookup's gather."""
    h, w, c = v.shape
    terms = np.empty((2, 2, c, (h - 1) * (w - 1)))
    for dj in (0, 1):
        left = np.moveaxis(v[dj:h - 1 + dj, :w - 1], 2, 0).reshape(c, -1)
        terms[0, dj] = left
        terms[1, dj] = np.moveaxis(v[dj:h - 1 + dj, 1:], 2, 0).reshape(c, -1) - left
    return terms


class _Table:
    """Bilinear lookup of per-point values (C columns) tabulated on a grid over [lo, hi] (at most
    _MAX_CELLS a side). Outside the grid: ``far`` when every border value is within ``tol`` of it
    (the quantity has reached its far-field value), else the exact function.

    The lookup is ``asv_common.geometry.BilinearGrid`` on the table's cell centres (grid
    coordinates: the centres at integers), to the last bit: its cell terms and its arithmetic,
    step by step (:meth:`_interior`), in the cheapest numpy loops (see :meth:`__call__`)."""
    _MAX_CELLS = 200
    _SHAPES = 16                 # point counts whose constants are kept (a prediction needs one or two)

    def __init__(self, lo, hi, res_m: float, exact, far: np.ndarray, tol: np.ndarray) -> None:
        res = max(float(res_m), float(np.max(np.asarray(hi) - np.asarray(lo))) / self._MAX_CELLS)
        self.spec = GridSpec.covering(lo[0], lo[1], hi[0], hi[1], res)
        if self.spec.width < 2 or self.spec.height < 2:
            self.spec = GridSpec(self.spec.origin_x, self.spec.origin_y, res, max(2, self.spec.width),
                                 max(2, self.spec.height))
        self.values = exact(self.spec.centres().reshape(-1, 2))           # (height * width, C)
        v = self.values.reshape(self.spec.height, self.spec.width, -1)
        border = np.concatenate([v[0], v[-1], v[:, 0], v[:, -1]])
        self.far = far if np.all(np.abs(border - far) <= tol) else None
        self.exact = exact
        self._res = self.spec.resolution_m
        self._terms = _cell_terms(v)
        self._origin = np.array([[self.spec.origin_x], [self.spec.origin_y]])
        self._upper = np.array([[self.spec.width - 1.0], [self.spec.height - 1.0]])   # the last cell centres
        self._last = np.array([[self.spec.width - 2], [self.spec.height - 2]])        # the last cell
        self._row = self.spec.width - 1                                               # cells per row
        self._consts: dict[int, tuple[np.ndarray, ...]] = {}
        self._far_row = None if self.far is None else np.asarray(self.far, dtype=float).reshape(1, -1)

    def _constants(self, n: int) -> tuple[np.ndarray, ...]:
        """origin, upper, last (2, n) and row (n,), repeated for n points."""
        c = self._consts.get(n)
        if c is None:
            if len(self._consts) >= self._SHAPES:
                self._consts.clear()
            c = self._consts[n] = (self._origin.repeat(n, axis=1), self._upper.repeat(n, axis=1),
                                   self._last.repeat(n, axis=1), np.full(n, self._row))
        return c

    def __call__(self, pts: np.ndarray) -> np.ndarray:
        # Called four times per RK4 step on a few dozen points, some of them often outside the
        # table (floaters far from the readings so far): the number of numpy operations is what
        # costs, and their kind: an operation on arrays of one shape and layout costs a third of
        # one that broadcasts (numpy's contiguous fast path). Hence components apart, (2, N) (the RK4's members are the
        # transpose of such arrays), and the per-axis constants repeated for N points. Points
        # outside are moved onto the table and then replaced by ``far``.
        origin, upper, last, row = self._constants(len(pts))
        g = pts.T - origin                                                 # (2, N) grid coordinates
        g /= self._res
        g -= 0.5
        ok = g >= 0.0                                                      # NaN: outside
        ok &= g <= upper
        if np.count_nonzero(ok) == ok.size:
            return self._interior(g, last, row)
        inside = ok[0] & ok[1]
        if self.far is None:
            return self._with_exact_outside(pts, g, inside)
        if not np.count_nonzero(inside):
            return self._far_row.repeat(len(pts), axis=0)
        val = self._interior(np.where(inside, g, 0.0), last, row)         # any cell will do
        return np.where(inside[:, None], val, self.far)

    def _interior(self, g: np.ndarray, last: np.ndarray, row: np.ndarray | int) -> np.ndarray:
        """Values (N, C) at grid coordinates g (2, N) within [0, upper], as BilinearGrid computes
        them: on the cell holding the point, the last cell for a point on the far edge. ``last``
        and ``row`` as from :meth:`_constants` (or broadcasting to it)."""
        i = g.astype(np.intp)
        np.minimum(i, last, out=i)
        t = g - i.astype(float)                                            # tx, ty
        cell = i[1] * row
        cell += i[0]
        c = self._terms.take(cell, axis=3)                                 # (2, 2, C, N)
        ab = c[1] * t[0]                                                   # along x on rows j and j + 1
        ab += c[0]
        out = ab[1] - ab[0]
        out *= t[1]
        out += ab[0]
        return out.T

    def _with_exact_outside(self, pts: np.ndarray, g: np.ndarray, inside: np.ndarray) -> np.ndarray:
        out = np.empty((len(pts), self.values.shape[1]))
        if inside.any():
            out[inside] = self._interior(g[:, inside], self._last, self._row)
        out[~inside] = self.exact(pts[~inside])
        return out


class FlowEstimate:
    """A fitted field: GP (RBF) in space + common-mode temporal basis. See the module docstring."""
    state = ESTIMATED
    _TEMPORAL_MEMO_SIZE = 1024

    def __init__(self, xy: np.ndarray, length_scale_m: float, signal_std_mps: float,
                 micro_scale_std_mps: float, temporal: TemporalModel, comps: tuple[_ComponentFit, _ComponentFit],
                 t_first_s: float, t_last_s: float, sample_count: int, log_likelihood: float,
                 unmodelled_change: float) -> None:
        self._xy = xy
        self.length_scale_m = float(length_scale_m)
        self.signal_std_mps = float(signal_std_mps)
        self.micro_scale_std_mps = float(micro_scale_std_mps)
        self.temporal = temporal
        self._comps = comps
        self.t_first_s = float(t_first_s)
        self.t_last_s = float(t_last_s)
        self.sample_count = int(sample_count)
        self.log_likelihood = float(log_likelihood)
        self._q = float(unmodelled_change)
        self._cache: tuple[_Table, _Table] | None = None
        self._temporal_memo: dict[float, np.ndarray] = {}
        self._centres: tuple[GridSpec, np.ndarray, np.ndarray] | None = None
        micro = f",micro={self.micro_scale_std_mps:g}mps" if self.micro_scale_std_mps > 0.0 else ""
        self.model = (f"gp(rbf,l={self.length_scale_m:g}m,sf={self.signal_std_mps:g}mps{micro})"
                      + temporal.describe())

    # -- temporal parameters, for inspection and tests
    @property
    def trend_mps2(self) -> np.ndarray | None:
        """(2,) fitted linear trend [m/s^2], None when the model has no trend."""
        if not self.temporal.trend:
            return None
        return np.array([c.beta[1] for c in self._comps])

    @property
    def period_s(self) -> float | None:
        return self.temporal.period_s

    @property
    def amplitude_mps(self) -> np.ndarray | None:
        """(2,) amplitude of the periodic term per component [m/s], None without a period."""
        if self.temporal.period_s is None:
            return None
        i = 1 + int(self.temporal.trend)
        return np.array([math.hypot(c.beta[i], c.beta[i + 1]) for c in self._comps])

    def _kstar(self, pts: np.ndarray) -> np.ndarray:
        d2 = _sqdist(pts, self._xy)
        return self.signal_std_mps ** 2 * np.exp(-0.5 * d2 / self.length_scale_m ** 2)

    # The spatial parts do not depend on time, so they are tabulated once per fit (lazily) and
    # read bilinearly: the mean k*^T alpha on l/8 cells, the GP variance and the projection
    # H^T K^-1 k* (for the coefficient errors) on l/2 cells, over the data +- 4 l. Beyond that
    # the GP has decayed to its prior (checked along the tables' border; if not, exact values).
    def _exact_mean(self, pts: np.ndarray) -> np.ndarray:
        ks = self._kstar(pts)
        return np.column_stack([ks @ c.alpha for c in self._comps])

    def _exact_error(self, pts: np.ndarray) -> np.ndarray:
        """(N, 2 + 2p): GP variance of each component, then H^T K^-1 k* of each component."""
        ks = self._kstar(pts)
        var, proj = [], []
        for c in self._comps:
            lmat, lower = c.chol
            v = _solve_factor(lmat, lower, ks.T)
            var.append(np.maximum(self.signal_std_mps ** 2 - np.sum(v * v, axis=0), 0.0))
            proj.append(ks @ c.ki_h)
        return np.column_stack(var + proj)

    def _tables(self) -> tuple["_Table", "_Table"]:
        if self._cache is None:
            ell = self.length_scale_m
            lo = self._xy.min(axis=0) - 4.0 * ell
            hi = self._xy.max(axis=0) + 4.0 * ell
            p = self.temporal.n_basis
            far_err = np.r_[np.full(2, self.signal_std_mps ** 2), np.zeros(2 * p)]
            tol_err = np.r_[np.full(2, 1e-3 * self.signal_std_mps ** 2), np.full(2 * p, 1e-3)]
            self._cache = (_Table(lo, hi, ell / 8.0, self._exact_mean, np.zeros(2), np.full(2, 1e-4)),
                           _Table(lo, hi, ell / 2.0, self._exact_error, far_err, tol_err))
        return self._cache

    def mean(self, xy, t_s: float) -> np.ndarray:
        """Mean (N, 2) [m/s] at xy (N, 2) and time t_s."""
        return self._tables()[0](_points(xy)) + self._temporal_mean(float(t_s))

    def _temporal_mean(self, t: float) -> np.ndarray:
        """(2,) h(t)^T beta of each component; remembered per t (an RK4 step asks for each of
        its times twice or more)."""
        v = self._temporal_memo.get(t)
        if v is None:
            if len(self._temporal_memo) >= self._TEMPORAL_MEMO_SIZE:
                self._temporal_memo.clear()
            h = self.temporal.basis_at(t)
            v = self._temporal_memo[t] = np.array([h @ c.beta for c in self._comps])
        return v

    @property
    def error_dim(self) -> int:
        """D of :meth:`error_basis`."""
        return 2 + 2 * self.temporal.n_basis + (1 if self.temporal.period_s is not None else 0)

    def error_basis(self, xy, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Mean (N, 2) and error basis B (N, 2, D): velocity error = B z with z ~ N(0, I_D).

        Columns: 0-1 the spatial part of each component (GP, micro-scale and unmodelled change;
        its sign does not change with time), then per component the basis-coefficient errors
        ``R^T chol(A^-1)`` (R = h(t) - H^T K^-1 k*: signed, they follow h(t), so an amplitude
        error of the periodic term oscillates instead of adding up), last the period error
        ``(d mean / d P) sigma_P`` (shared by both components). ``sum_k B[:, c, k]^2`` is the
        variance of component c, so the columns are a square root of the full covariance.
        """
        pts = _points(xy)
        return self.mean(pts, t_s), self.error_columns(pts, t_s)

    def error_columns(self, xy, t_s: float) -> np.ndarray:
        """B of :meth:`error_basis` alone (N, 2, D)."""
        return self._columns(np.ascontiguousarray(self._tables()[1](_points(xy))), float(t_s))

    def _columns(self, err: np.ndarray, t: float) -> np.ndarray:
        """B (N, 2, D) at time t from the error table's values err (N, 2 + 2p), C-contiguous (the
        products' order as ever)."""
        h = self.temporal.basis_at(t)
        p = len(h)
        n, d = len(err), self.error_dim
        b = np.zeros((n, 2, d))
        outside = max(0.0, t - self.t_last_s) + max(0.0, self.t_first_s - t)
        b.reshape(n, 2 * d)[:, ::d + 1] = np.sqrt(err[:, :2] + self.micro_scale_std_mps ** 2
                                                  + self._q ** 2 * outside)       # b[:, 0, 0], b[:, 1, 1]
        for j, c in enumerate(self._comps):
            b[:, j, 2 + j * p: 2 + (j + 1) * p] = (h - err[:, 2 + j * p: 2 + (j + 1) * p]) @ c.a_inv_sqrt
        if self.temporal.period_s is not None:
            b[:, 0, -1] = self._period_sigma(self._comps[0], t)
            b[:, 1, -1] = self._period_sigma(self._comps[1], t)
        return b

    def velocity(self, xy, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Mean and 1-sigma (N, 2) [m/s] of the surface velocity at xy (N, 2) and time t_s."""
        mean, b = self.error_basis(xy, t_s)
        return mean, np.sqrt(np.sum(b * b, axis=2))

    def _period_sigma(self, c: _ComponentFit, t: float) -> float:
        """(d mean / d P) sigma_P at time t (delta method, coefficients held)."""
        tm = self.temporal
        i = 1 + int(tm.trend)
        a, b = c.beta[i], c.beta[i + 1]
        tau = t - tm.t_ref_s
        w = 2.0 * math.pi / tm.period_s
        d_dp = (a * math.cos(w * tau) - b * math.sin(w * tau)) * tau * (-2.0 * math.pi / tm.period_s ** 2)
        return float(d_dp * tm.period_std_s)

    def grid(self, spec_: "GridSpec", t_s: float) -> "GridField":
        """:meth:`velocity` at the cell centres of spec_, as a GridField."""
        spatial_mean, err = self._at_centres(spec_)
        t = float(t_s)
        mean = spatial_mean + self._temporal_mean(t)
        b = self._columns(err, t)
        std = np.sqrt(np.sum(b * b, axis=2))
        shape = (spec_.height, spec_.width)
        return GridField(ESTIMATED, float(t_s), spec_, mean[:, 0].reshape(shape), mean[:, 1].reshape(shape),
                         std[:, 0].reshape(shape), std[:, 1].reshape(shape), self.sample_count, self.model)

    def _at_centres(self, spec_: "GridSpec") -> tuple[np.ndarray, np.ndarray]:
        """The tables' (time-independent) values at the cell centres of spec_: kept for the last
        spec (the predictor publishes the same grid at every cycle)."""
        if self._centres is None or self._centres[0] != spec_:
            pts = spec_.centres().reshape(-1, 2)
            mean_table, err_table = self._tables()
            self._centres = (spec_, mean_table(pts), np.ascontiguousarray(err_table(pts)))
        return self._centres[1], self._centres[2]


def _sqdist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d2 = np.sum(a * a, axis=1)[:, None] + np.sum(b * b, axis=1)[None, :] - 2.0 * a @ b.T
    return np.maximum(d2, 0.0)


def _cho_factor(a: np.ndarray) -> tuple[np.ndarray, bool]:
    """scipy.linalg.cho_factor(a, lower=True, check_finite=False): the same LAPACK call (dpotrf),
    without the wrapper's per-call overhead (a fit makes hundreds of these calls)."""
    c, info = dpotrf(a, lower=True, overwrite_a=False, clean=False)
    if info > 0:
        raise LinAlgError(f"{info}-th leading minor of the array is not positive definite")
    if info < 0:
        raise ValueError(f"LAPACK reported an illegal value in {-info}-th argument on entry to POTRF")
    return c, True


def _solve_factor(c: np.ndarray, lower: bool, b: np.ndarray) -> np.ndarray:
    """L^-1 b for the factor c of :func:`_cho_factor` (K = L L^T): scipy.linalg.solve_triangular(c,
    b, lower=lower, trans=0 if lower else 1, check_finite=False), the same LAPACK call (dtrtrs on
    the Fortran-ordered factor), without the wrapper's per-call overhead (the exact error outside
    the tables makes two calls per lookup)."""
    if b.size == 0:
        return np.empty_like(b)
    x, info = dtrtrs(c, b, overwrite_b=False, lower=lower, trans=0 if lower else 1, unitdiag=False)
    if info > 0:
        raise LinAlgError(f"singular matrix: resolution failed at diagonal {info - 1}")
    if info < 0:
        raise ValueError(f"illegal value in {-info}-th argument of internal trtrs")
    return x


def _cho_solve(c_and_lower: tuple[np.ndarray, bool], b: np.ndarray) -> np.ndarray:
    """scipy.linalg.cho_solve(c_and_lower, b, check_finite=False): the same LAPACK call (dpotrs)."""
    c, lower = c_and_lower
    x, info = dpotrs(c, b, lower=lower, overwrite_b=False)
    if info != 0:
        raise ValueError(f"illegal value in {-info}th argument of internal potrs")
    return x


class _Scorer:
    """Cholesky factors for one (l, sf) and the profile log-likelihood of any basis."""

    def __init__(self, d2: np.ndarray, noise_var: np.ndarray, y: np.ndarray, ell: float, sf: float) -> None:
        n = len(y)
        r = sf ** 2 * np.exp(-0.5 * d2 / ell ** 2)
        self.chols = []
        self.kiy = []
        self.ykiy = np.empty(2)
        self.logdet = np.empty(2)
        for j in range(2):
            k = r + np.diag(noise_var[:, j]) + 1e-12 * np.eye(n)
            ch = _cho_factor(k)
            self.chols.append(ch)
            kiy = _cho_solve(ch, y[:, j])
            self.kiy.append(kiy)
            self.ykiy[j] = y[:, j] @ kiy
            self.logdet[j] = 2.0 * np.sum(np.log(np.diag(ch[0])))
        self.n = n
        self.y = y

    def loglik(self, h: np.ndarray) -> float:
        """Profile log-likelihood (beta at its GLS optimum), both components, basis h (n, p)."""
        total = 0.0
        for j in range(2):
            ki_h = _cho_solve(self.chols[j], h)
            a = h.T @ ki_h
            b = ki_h.T @ self.y[:, j]
            beta = np.linalg.solve(a + 1e-12 * np.trace(a) * np.eye(len(a)), b)
            quad = self.ykiy[j] - b @ beta
            total += -0.5 * quad - 0.5 * self.logdet[j] - 0.5 * self.n * _LOG_2PI
        return float(total)

    def loglik_many(self, hs: np.ndarray) -> np.ndarray:
        """Profile log-likelihoods of M bases at once, hs (M, n, p)."""
        m, n, p = hs.shape
        flat = np.transpose(hs, (1, 0, 2)).reshape(n, m * p)
        total = np.zeros(m)
        for j in range(2):
            ki_h = _cho_solve(self.chols[j], flat).reshape(n, m, p).transpose(1, 0, 2)
            a = np.einsum("mnp,mnq->mpq", hs, ki_h)
            b = np.einsum("mnp,n->mp", ki_h, self.y[:, j])
            ridge = 1e-12 * np.trace(a, axis1=1, axis2=2)[:, None, None] * np.eye(p)[None]
            beta = np.linalg.solve(a + ridge, b[:, :, None])[:, :, 0]
            quad = self.ykiy[j] - np.sum(b * beta, axis=1)
            total += -0.5 * quad - 0.5 * self.logdet[j] - 0.5 * n * _LOG_2PI
        return total

    def component_fits(self, h: np.ndarray) -> tuple[_ComponentFit, _ComponentFit]:
        out = []
        for j in range(2):
            ch = self.chols[j]
            ki_h = _cho_solve(ch, h)
            a = h.T @ ki_h
            a_inv = np.linalg.inv(a + 1e-12 * np.trace(a) * np.eye(len(a)))
            beta = a_inv @ (ki_h.T @ self.y[:, j])
            alpha = _cho_solve(ch, self.y[:, j] - h @ beta)
            w, vec = np.linalg.eigh(0.5 * (a_inv + a_inv.T))
            out.append(_ComponentFit(ch, alpha, beta, ki_h, vec * np.sqrt(np.maximum(w, 0.0))))
        return tuple(out)


def _bic(loglik: float, n_params: int, n_obs: int) -> float:
    return loglik - 0.5 * n_params * math.log(max(n_obs, 2))


def fit_field(samples: FlowSamples, settings: FieldSettings | None = None,
              t_now_s: float | None = None) -> FlowEstimate | NoFlowEstimate:
    """Fit the flow field to the readings (see the module docstring). No readings -> NoFlowEstimate.

    Hyperparameters and temporal model are chosen on at most ``hyper_samples`` readings (every
    k-th in time order, so the time span and the area stay covered); the final GP uses all the
    selected readings (at most ``max_samples``).
    """
    settings = settings or FieldSettings()
    s = select_for_fit(samples, settings, t_now_s)
    n = len(s)
    if n == 0:
        return NoFlowEstimate()
    order = np.argsort(s.t_s, kind="stable")
    stride = int(math.ceil(n / settings.hyper_samples))
    sub = s.take(np.sort(order[::stride])) if stride > 1 else s
    key, tm = _select_model(sub, settings)
    t_first = float(np.min(s.t_s - s.dwell_s))
    t_last = float(np.max(s.t_s))
    sc = _Scorer(_sqdist(s.xy, s.xy), _noise_var(s, settings) + key[2] ** 2, s.velocity, key[0], key[1])
    h = tm.basis(s.t_s, s.dwell_s)
    return FlowEstimate(s.xy.copy(), key[0], key[1], key[2], tm, sc.component_fits(h), t_first, t_last, n,
                        sc.loglik(h), settings.unmodelled_change_mps_per_sqrt_s)


def _noise_var(s: FlowSamples, settings: FieldSettings) -> np.ndarray:
    return np.maximum(s.std, settings.min_sample_std_mps) ** 2 + settings.model_noise_mps ** 2


def _select_model(s: FlowSamples, settings: FieldSettings) -> tuple[tuple[float, float, float], TemporalModel]:
    """((l, sf, micro), temporal model) with the best BIC score on the readings s."""
    n = len(s)
    noise_var = _noise_var(s, settings)
    d2 = _sqdist(s.xy, s.xy)
    t_ref = float(np.mean(s.t_s - 0.5 * s.dwell_s))
    span = float(np.max(s.t_s) - np.min(s.t_s - s.dwell_s))
    n_obs = 2 * n
    cache: dict[tuple[float, float, float], _Scorer] = {}

    def scorer(key: tuple[float, float, float]) -> _Scorer:
        if key not in cache:
            ell, sf, micro = key
            cache[key] = _Scorer(d2, noise_var + micro ** 2, s.velocity, ell, sf)
        return cache[key]

    base = [TemporalModel(t_ref)]
    temporal_ok = settings.temporal_model and n >= settings.min_samples_temporal and span >= settings.min_span_s
    if temporal_ok:
        base.append(TemporalModel(t_ref, trend=True))

    def score(tm: TemporalModel, key) -> float:
        ll = scorer(key).loglik(tm.basis(s.t_s, s.dwell_s))
        extra = (settings.periodic_extra_penalty if tm.period_s is not None else 0.0) + \
            (settings.trend_extra_penalty if tm.trend else 0.0)
        k = 2 * tm.n_basis + (1 if tm.period_s is not None else 0)
        return _bic(ll, k, n_obs) - extra

    best = {"key": None, "tm": base[0], "score": -math.inf}

    def improve(keys, tms) -> None:
        for key in keys:
            for tm in tms:
                v = score(tm, key)
                if v > best["score"]:
                    best.update(key=key, tm=tm, score=v)

    keys = [(ell, sf, micro) for ell in settings.length_scales_m for sf in settings.signal_stds_mps
            for micro in settings.micro_scale_stds_mps]
    # hyperparameter grid with the base models -> period search -> grid again with the chosen model
    improve(keys, base)
    if temporal_ok:
        p_max = min(settings.max_period_s, span / settings.min_cycles)
        if p_max > settings.min_period_s:
            for trend in (False, True):
                improve([best["key"]], [_search_period(scorer(best["key"]), s, t_ref, trend,
                                                       settings.min_period_s, p_max, span, settings)])
        improve(keys, [best["tm"]])
    return best["key"], best["tm"]


def _search_period(sc: _Scorer, s: FlowSamples, t_ref: float, trend: bool, p_min: float, p_max: float,
                   span: float, settings: FieldSettings) -> TemporalModel | None:
    """Least-squares periodogram on a uniform frequency grid, refined by a bounded 1-D search."""
    f_lo, f_hi = 1.0 / p_max, 1.0 / p_min
    df = 1.0 / (settings.period_oversampling * max(span, 1e-6))
    m = int(min(settings.max_period_candidates, max(4, math.ceil((f_hi - f_lo) / df) + 1)))
    freqs = np.linspace(f_lo, f_hi, m)
    base = TemporalModel(t_ref, trend=trend)
    h0 = base.basis(s.t_s, s.dwell_s)
    tau = s.t_s - t_ref
    hs = np.empty((m, len(s), h0.shape[1] + 2))
    hs[:, :, : h0.shape[1]] = h0[None]
    for i, f in enumerate(freqs):
        sn, cs = _periodic_cols(tau, s.dwell_s, 1.0 / f)
        hs[i, :, -2] = sn
        hs[i, :, -1] = cs
    ll = sc.loglik_many(hs)
    i_best = int(np.argmax(ll))

    def neg(f: float) -> float:
        return -sc.loglik(np.column_stack([h0, *_periodic_cols(tau, s.dwell_s, 1.0 / f)]))

    lo = freqs[max(i_best - 1, 0)]
    hi = freqs[min(i_best + 1, m - 1)]
    f_best = freqs[i_best]
    if hi > lo:
        from scipy.optimize import minimize_scalar     # here: the planner imports this module, never fits
        res = minimize_scalar(neg, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * f_best})
        if res.success and -res.fun >= ll[i_best]:
            f_best = float(res.x)
    # 1-sigma of the period from the curvature of the profile log-likelihood in f
    hf = max(1e-4 * f_best, 0.02 * df)
    c = (neg(f_best + hf) - 2.0 * neg(f_best) + neg(f_best - hf)) / hf ** 2    # = -(d2 ll / df2) > 0
    f_std = 1.0 / math.sqrt(c) if c > 0 else df
    p = 1.0 / f_best
    return TemporalModel(t_ref, trend=trend, period_s=p, period_std_s=p * p * f_std)


# --------------------------------------------------------------------------------------------
# grid export (FlowField message arrays) and a bilinear reader of it
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GridSpec:
    """Regular grid; cell (i, j) (column i along x, row j along y) centred at
    (origin_x + (i + 0.5) res, origin_y + (j + 0.5) res), as in asv_uav_msgs/FlowField."""
    origin_x: float
    origin_y: float
    resolution_m: float
    width: int
    height: int

    def __post_init__(self) -> None:
        require(math.isfinite(self.origin_x) and math.isfinite(self.origin_y), "origin", "must be finite")
        require(math.isfinite(self.resolution_m) and self.resolution_m > 0.0, "resolution_m",
                f"must be > 0, got {self.resolution_m}")
        require(self.width >= 0 and self.height >= 0, "width", "width and height must be >= 0")

    @classmethod
    def covering(cls, x_min: float, y_min: float, x_max: float, y_max: float, resolution_m: float,
                 max_cells: int = DEFAULT_MAX_GRID_CELLS) -> "GridSpec":
        """The smallest grid of resolution_m cells from (x_min, y_min) covering up to (x_max, y_max);
        coarser cells when it would need more than max_cells (asv_common.grid.capped_grid)."""
        size = capped_grid(x_max - x_min, y_max - y_min, resolution_m, max_cells)
        return cls(float(x_min), float(y_min), float(size.resolution_m), size.width, size.height)

    def centres(self) -> np.ndarray:
        """(height, width, 2) cell centres."""
        xs = self.origin_x + (np.arange(self.width) + 0.5) * self.resolution_m
        ys = self.origin_y + (np.arange(self.height) + 0.5) * self.resolution_m
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx, gy], axis=-1)


@dataclass(frozen=True, eq=False)
class GridField:
    """A flow estimate sampled on a grid at one time (the FlowField message, as arrays (height, width))."""
    state: int
    t_s: float
    spec: GridSpec
    u_mean: np.ndarray
    v_mean: np.ndarray
    u_std: np.ndarray
    v_std: np.ndarray
    sample_count: int = 0
    model: str = "none"

    @classmethod
    def no_estimate(cls, t_s: float, spec_: GridSpec) -> "GridField":
        z = np.zeros((0, 0))
        return cls(NO_ESTIMATE, float(t_s), GridSpec(spec_.origin_x, spec_.origin_y, spec_.resolution_m, 0, 0),
                   z, z, z, z, 0, "none")

    def velocity(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear mean and 1-sigma (N, 2) at xy (N, 2); clamped at the grid's edge cells.

        NO_ESTIMATE (or an empty grid): zero mean and infinite 1-sigma.
        """
        pts = _points(xy)
        if self.state != ESTIMATED or self.u_mean.size == 0:
            return np.zeros((len(pts), 2)), np.full((len(pts), 2), np.inf)
        v = self._grid(pts)                                                # (N, 4)
        return v[:, :2], v[:, 2:]

    @functools.cached_property
    def _grid(self) -> BilinearGrid:
        sp = self.spec
        return BilinearGrid((sp.origin_x, sp.origin_y), sp.resolution_m,
                            np.stack([self.u_mean, self.v_mean, self.u_std, self.v_std], axis=-1), offset=0.5)
