"""Drift prediction of tracked floaters over a horizon (pure numpy).

Three modes (``DriftPredictionArray.MODE_*``):

- ``none``: the floater stays at its last estimated position (a static target, the baseline the
  paper argues against). Covariance: the track's own plus the diffusion term; it knows nothing of
  the flow.
- ``uniform``: the paper's equation 1, ``(x + Vm cos(a) t, y + Vm sin(a) t)``, with ``Vm`` and
  ``a`` from the readings (``field.fit_uniform``: the inverse-variance weighted mean of every
  reading's velocity vector; ``Vm`` its length, ``a`` its direction). Covariance: the track's
  own + ``(sigma_v t)^2`` per axis (sigma_v: the uniform estimate's 1-sigma) + diffusion.
- ``field``: classical RK4 through the estimated time-varying field (``field.FlowEstimate``,
  its mean at each stage's position and time). Covariance, per step ``dt``:

  an unscented transform over the start position (the track's covariance) and the field's
  spatial error, which is taken as fully correlated along the path (an error in the estimated
  current is a bias, so its 1-sigma adds up linearly in time, not as a random walk): 9 sigma
  points per track follow the nonlinear flow ``mean(x, t) + diag(b(x, t)) e``; the covariance
  is their spread about the centre trajectory, plus the integrated signed temporal errors
  (trend, periodic coefficients, period: an amplitude error oscillates and cancels, it does not
  add up) and the diffusion ``q^2 tau`` for motion the flow model does not explain (wind, the
  floater's own random walk). See ``FlowEstimate.error_basis``. A linearised propagation (flow
  Jacobian) was tried first: in the vortex case it stretched the ellipses into needles that the
  truth missed (coverage 0.3 at 120 s); the sigma points follow the real divergence (0.9).

With no flow estimate yet (``state == NO_ESTIMATE``) every mode predicts zero drift with the
large covariance ``(no_flow_speed_std_mps t)^2`` per axis (plus the track's own and diffusion).

The calibration (``bench/prediction.py``) checks that the truth lies inside the predicted 95 %
ellipse 85-99 % of the time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from asv_common.spec import require, spec

from asv_common.status import TrackStatus

from .field import NO_ESTIMATE, FlowEstimateLike
from .query import TrackPrediction

MODE_NONE, MODE_UNIFORM, MODE_FIELD = 0, 1, 2          # = DriftPredictionArray.MODE_*
MODES = {"none": MODE_NONE, "uniform": MODE_UNIFORM, "field": MODE_FIELD}


@dataclass(frozen=True)
class PredictionSettings:
    mode: str = field(default="field", metadata=spec("prediction mode: none | uniform | field"))
    horizon_s: float = field(default=120.0, metadata=spec("prediction horizon, counted from now [s]", 1.0, 3600.0))
    step_s: float = field(default=1.0, metadata=spec("spacing of the predicted points [s]", 0.05, 60.0))
    diffusion_std_m_per_sqrt_s: float = field(default=0.006, metadata=spec(
        "random-walk 1-sigma of motion the flow model does not explain [m/sqrt(s)]", 0.0, 10.0))
    no_flow_speed_std_mps: float = field(default=0.3, metadata=spec(
        "1-sigma of the unknown drift speed before any flow reading [m/s]", 0.0, 10.0))
    max_points: int = field(default=2000, metadata=spec("most points per prediction [-]", 2, 100000))

    def __post_init__(self) -> None:
        require(self.mode in MODES, "mode", f"must be one of {', '.join(MODES)}, got {self.mode!r}")
        for name in ("horizon_s", "step_s"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("diffusion_std_m_per_sqrt_s", "no_flow_speed_std_mps"):
            v = getattr(self, name)
            require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        require(self.max_points >= 2, "max_points", f"must be >= 2, got {self.max_points}")

    @property
    def mode_id(self) -> int:
        return MODES[self.mode]


@dataclass(frozen=True, eq=False)
class TrackState:
    """A tracker's estimate of one floater (FloaterTrack), map ENU."""
    track_id: int
    xy: np.ndarray              # (2,) [m]
    velocity: np.ndarray        # (2,) [m/s]
    cov: np.ndarray             # (4, 4) covariance of [x, y, vx, vy]
    status: int = TrackStatus.CONFIRMED

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy, dtype=float).reshape(2)
        vel = np.asarray(self.velocity, dtype=float).reshape(2)
        cov = np.asarray(self.cov, dtype=float).reshape(4, 4)
        for name, a in (("xy", xy), ("velocity", vel), ("cov", cov)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: must be finite (track {self.track_id})")
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "velocity", vel)
        object.__setattr__(self, "cov", cov)

    @property
    def position_cov(self) -> np.ndarray:
        """(2, 2) position block, symmetrised and clipped to positive semi-definite."""
        c = 0.5 * (self.cov[:2, :2] + self.cov[:2, :2].T)
        w, v = np.linalg.eigh(c)
        return (v * np.maximum(w, 0.0)) @ v.T


def prediction_times(t0_s: float, t_end_s: float, settings: PredictionSettings) -> np.ndarray:
    """t0, t0 + step, ... up to the first point >= t_end (at least two points, at most max_points)."""
    n = int(math.ceil(max(t_end_s - t0_s, settings.step_s) / settings.step_s - 1e-9))
    n = min(max(n, 1), settings.max_points - 1)
    return t0_s + settings.step_s * np.arange(n + 1)


def predict(tracks: list[TrackState], flow: FlowEstimateLike, settings: PredictionSettings,
            t0_s: float, t_end_s: float | None = None, mode: str | None = None) -> list[TrackPrediction]:
    """Predictions of the given tracks from their state at t0_s up to t_end_s (default t0 + horizon).

    ``flow`` is the estimate the mode needs (``fit_uniform`` for uniform, ``fit_field`` for field;
    ignored by none unless it is the no-estimate state). ``mode`` overrides ``settings.mode``.
    """
    mode = settings.mode if mode is None else mode
    if mode not in MODES:
        raise ValueError(f"mode: must be one of {', '.join(MODES)}, got {mode!r}")
    if not tracks:
        return []
    t_end = t0_s + settings.horizon_s if t_end_s is None else float(t_end_s)
    times = prediction_times(float(t0_s), t_end, settings)
    tau = times - times[0]
    x0 = np.stack([tr.xy for tr in tracks])                     # (N, 2)
    p0 = np.stack([tr.position_cov for tr in tracks])           # (N, 2, 2)
    q2 = settings.diffusion_std_m_per_sqrt_s ** 2
    eye = np.eye(2)
    diffusion = q2 * tau[None, :, None, None] * eye             # (1, K, 2, 2)

    if flow.state == NO_ESTIMATE:
        xy = np.repeat(x0[:, None, :], len(times), axis=1)
        cov = p0[:, None] + diffusion + (settings.no_flow_speed_std_mps * tau)[None, :, None, None] ** 2 * eye
    elif mode == "none":
        xy = np.repeat(x0[:, None, :], len(times), axis=1)
        cov = p0[:, None] + diffusion
    elif mode == "uniform":
        v, sd = flow.velocity(x0, float(t0_s))                  # (N, 2) each
        xy = x0[:, None, :] + v[:, None, :] * tau[None, :, None]
        var = (sd[:, None, :] * tau[None, :, None]) ** 2        # (N, K, 2)
        cov = p0[:, None] + diffusion + var[..., None] * eye
    else:
        xy, cov = _integrate_field(x0, p0, flow, times, q2)
    return [TrackPrediction(tr.track_id, times.copy(), xy[i], cov[i]) for i, tr in enumerate(tracks)]


_UT_SCALE = 2.0   # sigma points at +-2 sigma along each axis of the augmented state, weights 1/8


def _integrate_field(x0: np.ndarray, p0: np.ndarray, flow: FlowEstimateLike, times: np.ndarray,
                     q2: float) -> tuple[np.ndarray, np.ndarray]:
    """RK4 of sigma points through the field; the centre point is the prediction.

    Augmented state: start position (the track's covariance) and the D standard-normal
    coefficients z of the field's error ``B(x, t) z`` (``flow.error_basis``: spatial GP part,
    basis coefficients, period). Sigma points sit at +-2 sigma along each of the 2 + D axes;
    member j moves with ``mean(x_j, t) + B(centre, t) z_j``, so every error keeps its own sign
    structure (the spatial part and the mean level keep their sign, a periodic amplitude error
    oscillates) while the members follow the nonlinear flow, which widens the ellipse wherever
    shear or a vortex really spreads them. Covariance = sum over members of
    ``(x_j - x_centre)(x_j - x_centre)^T / 8`` (exact for a linear flow: +-2 sigma, weight 1/8)
    plus the diffusion q^2 tau.

    Every member of every track moves in one array (N M, 2): a step costs a fixed number of
    whole-array operations, whatever the number of tracks.
    """
    n, k = len(x0), len(times)
    _, b0 = flow.error_basis(x0, float(times[0]))
    d = b0.shape[2]
    m = 1 + 2 * (2 + d)                                       # members per track
    chol = np.linalg.cholesky(p0 + 1e-12 * np.eye(2))        # (N, 2, 2)
    off_x = np.zeros((n, m, 2))
    for a in range(2):
        off_x[:, 1 + 2 * a] = _UT_SCALE * chol[:, :, a]
        off_x[:, 2 + 2 * a] = -_UT_SCALE * chol[:, :, a]
    traj = np.empty((k, n * m, 2))                          # every member at every time
    traj[0] = (x0[:, None, :] + off_x).reshape(-1, 2)
    push = _Push(flow, n, m)
    t_list = times.tolist()
    x = np.asfortranarray(traj[0])                          # components apart: whole-array operations
    for i in range(1, k):
        t = t_list[i - 1]
        x = traj[i] = _rk4_step(flow, x, t, t_list[i] - t, push(x[::m], t))
    pts = traj.reshape(k, n, m, 2)
    dev = pts[:, :, 1:] - pts[:, :, :1]                    # (K, N, M - 1, 2) about the centres
    cov = np.einsum("knmi,knmj->knij", dev, dev) / (2.0 * _UT_SCALE ** 2) \
        + q2 * (times - times[0])[:, None, None, None] * np.eye(2)
    return np.ascontiguousarray(pts[:, :, 0].transpose(1, 0, 2)), np.ascontiguousarray(cov.transpose(1, 0, 2, 3))


class _Push:
    """Each member's field error ``B(centre, t) z_j`` (N M, 2), held over a step: members 0-4
    (centre and start-position points) get none, members 5 + 2c and 6 + 2c get +-2 sigma of
    error column c (z_j = +-2 e_c). One buffer, rewritten per step, components apart (the
    (N M, 2) transpose of a (2, N M) array, like the members)."""

    def __init__(self, flow: FlowEstimateLike, n: int, m: int) -> None:
        columns = getattr(flow, "error_columns", None)                    # without the mean
        self._basis = columns if columns is not None else (lambda xy, t: flow.error_basis(xy, t)[1])
        self._buf = np.zeros((2, n, m))
        self._flat = self._buf.reshape(2, n * m).T

    def __call__(self, centres: np.ndarray, t: float) -> np.ndarray:
        cols = self._basis(centres, t).transpose(1, 0, 2)                # (2, N, D)
        np.multiply(cols, _UT_SCALE, out=self._buf[:, :, 5::2])
        np.multiply(cols, -_UT_SCALE, out=self._buf[:, :, 6::2])
        return self._flat


def _rk4_step(flow: FlowEstimateLike, x: np.ndarray, t: float, dt: float, push: np.ndarray) -> np.ndarray:
    """One classical RK4 step of every member through mean(x, t) + push."""
    half = 0.5 * dt
    k1 = flow.mean(x, t) + push
    k2 = flow.mean(x + half * k1, t + half) + push
    k3 = flow.mean(x + half * k2, t + half) + push
    k4 = flow.mean(x + dt * k3, t + dt) + push
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def confirmed(tracks: list[TrackState]) -> list[TrackState]:
    return [t for t in tracks if t.status == TrackStatus.CONFIRMED]
