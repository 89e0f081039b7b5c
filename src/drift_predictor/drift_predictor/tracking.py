"""Multi-target floater tracker (pure numpy + scipy + shapely).

Each track is a Kalman filter on the state [x, y, vx, vy] (map ENU, m and m/s). The process
model pulls the velocity towards the local surface-current estimate: per axis an
Ornstein-Uhlenbeck process

    dv = -(v - u) / tau dt + sqrt(q) dW,    dx = v dt (+ a small position random walk),

with u the flow mean at the track's position, tau = ``flow_time_constant_s`` and
q = 2 sigma^2 / tau so that the stationary spread of v around u is sigma, where
sigma^2 = flow std^2 + ``flow_model_std_mps``^2 (0.12 m/s: the estimate's own std misses what the
2 m survey cannot resolve; in the vortex case it was 0.2 m/s off inside the 0.6 m cores at a stated
0.02 m/s, and with 0.02 m/s here the filter trusted it, its tracks drifted off their floaters between
frames and were lost: 23-27 tracks for 5 floaters; with 0.12 m/s, 5, and 0.01-0.03 m more position
error in the other cases). Without a flow estimate u = 0,
sigma = ``no_flow_velocity_std_mps`` (large: the velocity is unknown) and
q = ``no_flow_velocity_walk_mps15``^2 (the velocity still changes slowly, so
tau = 2 sigma^2 / q is long and the model is nearly constant-velocity). The discretisation is
exact (the Singer model).

Per camera frame (:meth:`Tracker.update`, frames in time order):

1. every live track is predicted to the frame time;
2. detections near a recently collected track are dropped (the floater is in the boat's bin);
3. gating on the Mahalanobis distance d^2 = r' S^-1 r <= ``gate_chi2`` (9.21 = chi-square 99 %,
   2 dof); LOST tracks also need |r| <= ``reacquire_max_distance_m``;
4. global assignment (scipy.optimize.linear_sum_assignment) minimising d^2 + ln det S over the
   gated pairs, as a cascade: CONFIRMED tracks first, then LOST, then TENTATIVE tracks on the
   detections left over (so a tentative duplicate spawned by an outlier starves and dies);
5. life cycle: a TENTATIVE track is CONFIRMED after ``confirm_hits`` hits within its first
   ``confirm_window`` covered frames and deleted if it fails (or is unseen for
   ``tentative_timeout_s``). A CONFIRMED track becomes LOST after ``lost_misses`` consecutive
   covered frames without a detection spanning at least ``lost_timeout_s``. A miss counts only
   when the frame's footprint contains the track's predicted position. A detection in the gate
   of a LOST track re-acquires it under the same id (CONFIRMED again);
6. unassigned detections start TENTATIVE tracks.

:meth:`Tracker.collect` handles the boat's bin sensor (an event has a time and the capture point
but no identity): the nearest CONFIRMED track within ``collect_radius_m`` of the event (at the
event time) is marked COLLECTED (falling back to any live track in the radius); it is never
associated again. Track ids are 1, 2, 3... in creation order; everything is deterministic.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.optimize import linear_sum_assignment
from shapely.geometry import Polygon

from asv_common.spec import require, spec
from asv_common.status import TrackStatus

FlowFn = Callable[[np.ndarray], "tuple[np.ndarray, np.ndarray] | None"]
_INFEASIBLE = 1e12


@dataclass(frozen=True)
class TrackerSettings:
    gate_chi2: float = field(default=9.21, metadata=spec("Mahalanobis gate d^2 (chi-square, 2 dof; 9.21 = 99 %)", 0.1, 1000.0))
    confirm_hits: int = field(default=3, metadata=spec("M: hits needed to confirm a track", 1, 100))
    confirm_window: int = field(default=5, metadata=spec("N: covered frames within which the M hits must come", 1, 100))
    lost_misses: int = field(default=5, metadata=spec("consecutive covered misses before a confirmed track is LOST", 1, 1000))
    lost_timeout_s: float = field(default=5.0, metadata=spec("and at least this long without a detection [s]", 0.0, 1e4))
    tentative_timeout_s: float = field(default=10.0, metadata=spec("delete a tentative track unseen this long [s]", 0.1, 1e4))
    measurement_std_m: float = field(default=0.1, metadata=spec("detection 1-sigma used when a detection gives none [m]", 1e-4, 100.0))
    flow_time_constant_s: float = field(default=10.0, metadata=spec("tau: relaxation time of the velocity to the flow [s]", 0.01, 1e4))
    flow_model_std_mps: float = field(default=0.12, metadata=spec(
        "velocity spread around the flow estimate, added to its std [m/s]; large because the estimate's own std "
        "misses what the survey cannot resolve (0.6 m vortex cores: 0.2 m/s off at 0.02 m/s std)", 0.0, 10.0))
    no_flow_velocity_std_mps: float = field(default=0.3, metadata=spec("velocity spread without a flow estimate [m/s]", 1e-4, 10.0))
    no_flow_velocity_walk_mps15: float = field(default=0.01, metadata=spec(
        "velocity random walk without a flow estimate [m/s per sqrt(s)]; tau = 2 std^2 / walk^2", 1e-5, 10.0))
    position_diffusion_mps05: float = field(default=0.005, metadata=spec("position random walk [m / sqrt(s)]", 0.0, 10.0))
    reacquire_max_distance_m: float = field(default=3.0, metadata=spec("largest jump that re-acquires a LOST track [m]", 0.0, 1e4))
    collect_radius_m: float = field(default=1.0, metadata=spec("a collection event matches tracks this close [m]", 0.0, 100.0))
    collect_suppress_radius_m: float = field(default=0.5, metadata=spec("ignore detections this close to a just-collected track [m]", 0.0, 100.0))
    collect_suppress_s: float = field(default=5.0, metadata=spec("... for frames within this time of the collection [s]", 0.0, 1e4))

    def __post_init__(self) -> None:
        for f in ("gate_chi2", "measurement_std_m", "flow_time_constant_s", "no_flow_velocity_std_mps",
                  "no_flow_velocity_walk_mps15", "tentative_timeout_s"):
            v = getattr(self, f)
            require(math.isfinite(v) and v > 0.0, f, f"must be finite and > 0, got {v}")
        for f in ("lost_timeout_s", "flow_model_std_mps", "position_diffusion_mps05",
                  "reacquire_max_distance_m", "collect_radius_m", "collect_suppress_radius_m",
                  "collect_suppress_s"):
            v = getattr(self, f)
            require(math.isfinite(v) and v >= 0.0, f, f"must be finite and >= 0, got {v}")
        for f in ("confirm_hits", "confirm_window", "lost_misses"):
            v = getattr(self, f)
            require(isinstance(v, int) and v >= 1, f, f"must be an integer >= 1, got {v!r}")
        require(self.confirm_hits <= self.confirm_window, "confirm_hits",
                f"M={self.confirm_hits} must be <= confirm_window N={self.confirm_window}")


@dataclass(frozen=True, eq=False)
class DetectionFrame:
    t_s: float                          # capture time [s sim]
    xy: np.ndarray                      # (M, 2) map ENU [m]
    std_m: np.ndarray | None = None     # (M,) 1-sigma per axis [m]; None/<=0 -> settings.measurement_std_m
    footprint: np.ndarray | None = None  # (K, 2) polygon; None: the frame covers every track


@dataclass(frozen=True, eq=False)
class TrackState:
    id: int
    status: TrackStatus
    t_s: float                          # time the state refers to
    x: np.ndarray                       # (4,) [x, y, vx, vy]
    P: np.ndarray                       # (4, 4)
    last_update_s: float                # time of the last associated detection
    hits: int
    misses: int                         # consecutive covered frames without a detection

    @property
    def xy(self) -> np.ndarray:
        return self.x[:2]


@dataclass(frozen=True, eq=False)
class UpdateResult:
    assignments: dict[int, int]         # track id -> detection index
    created: tuple[int, ...]            # ids of new tentative tracks
    confirmed: tuple[int, ...]          # ids that became CONFIRMED (incl. re-acquired LOST)
    lost: tuple[int, ...]               # ids that became LOST
    deleted: tuple[int, ...]            # tentative ids that were dropped
    suppressed: tuple[int, ...]         # detection indices ignored near collected tracks
    rejected: tuple[int, ...] = ()      # detection indices ignored as non-finite (the node filters
                                        # first; the core fails closed too: no track is fed a NaN)


def ou_model(dt: float, tau: float, sigma: np.ndarray, diffusion: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Exact discretisation of the OU velocity model over dt.

    Returns (F (4, 4), Q (4, 4), g) with x' = F x + (offset from the flow mean), where the flow
    mean u enters as x_pos += u * (dt - g), v += u * (1 - a), g = tau (1 - a), a = exp(-dt / tau).
    sigma: (2,) stationary velocity std per axis.
    """
    a = math.exp(-dt / tau)
    g = tau * (1.0 - a)
    F = np.eye(4)
    F[0, 2] = F[1, 3] = g
    F[2, 2] = F[3, 3] = a
    Q = np.zeros((4, 4))
    for k in range(2):
        q = 2.0 * sigma[k] ** 2 / tau
        qvv = q * tau / 2.0 * (1.0 - a * a)
        qxv = q * tau ** 2 / 2.0 * (1.0 - a) ** 2
        qxx = q * tau ** 3 / 2.0 * (2.0 * dt / tau - 3.0 + 4.0 * a - a * a)
        Q[k, k] = max(qxx, 0.0) + diffusion ** 2 * dt
        Q[k, 2 + k] = Q[2 + k, k] = qxv
        Q[2 + k, 2 + k] = qvv
    return F, Q, g


class _Track:
    __slots__ = ("id", "status", "t_s", "x", "P", "last_update_s", "hits", "misses",
                 "covered_frames", "collected_s")

    def __init__(self, track_id: int, t_s: float, x: np.ndarray, P: np.ndarray) -> None:
        self.id = track_id
        self.status = TrackStatus.TENTATIVE
        self.t_s = t_s
        self.x = x
        self.P = P
        self.last_update_s = t_s
        self.hits = 1
        self.misses = 0
        self.covered_frames = 1
        self.collected_s = math.nan

    def state(self) -> TrackState:
        return TrackState(self.id, self.status, self.t_s, self.x.copy(), self.P.copy(),
                          self.last_update_s, self.hits, self.misses)


class Tracker:
    """Floater tracker; see the module docstring. flow_fn(xy) -> (mean (2,), std (2,)) or None."""

    def __init__(self, settings: TrackerSettings | None = None, flow_fn: FlowFn | None = None) -> None:
        self.settings = settings or TrackerSettings()
        self.flow_fn = flow_fn
        self.t_s: float | None = None
        self._tracks: list[_Track] = []
        self._next_id = 1

    # ---- model ---------------------------------------------------------------------------------
    def _flow(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(mean, stationary velocity std, time constant) of the OU process at xy."""
        s = self.settings
        est = self.flow_fn(xy) if self.flow_fn is not None else None
        if est is not None:
            mean, std = (np.asarray(v, dtype=float).reshape(2) for v in est)
            if np.all(np.isfinite(mean)) and np.all(np.isfinite(std)):
                return mean, np.sqrt(std ** 2 + s.flow_model_std_mps ** 2), s.flow_time_constant_s
        tau = 2.0 * s.no_flow_velocity_std_mps ** 2 / s.no_flow_velocity_walk_mps15 ** 2
        return np.zeros(2), np.full(2, s.no_flow_velocity_std_mps), tau

    def predict_state(self, x: np.ndarray, P: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """State and covariance dt seconds ahead (dt >= 0), flow taken at the start position."""
        if dt <= 0.0:
            return x.copy(), P.copy()
        u, sigma, tau = self._flow(x[:2])
        F, Q, g = ou_model(dt, tau, sigma, self.settings.position_diffusion_mps05)
        xn = F @ x
        xn[:2] += u * (dt - g)
        xn[2:] += u * (1.0 - F[2, 2])
        return xn, F @ P @ F.T + Q

    def _predict_to(self, tr: _Track, t_s: float) -> None:
        if tr.status == TrackStatus.COLLECTED or t_s <= tr.t_s:
            return
        tr.x, tr.P = self.predict_state(tr.x, tr.P, t_s - tr.t_s)
        tr.t_s = t_s

    def _new_track(self, t_s: float, z: np.ndarray, r_var: float) -> _Track:
        u, sigma, _ = self._flow(z)
        P = np.diag([r_var, r_var, sigma[0] ** 2, sigma[1] ** 2])
        tr = _Track(self._next_id, t_s, np.array([z[0], z[1], u[0], u[1]]), P)
        self._next_id += 1
        self._tracks.append(tr)
        return tr

    # ---- public API -----------------------------------------------------------------------------
    def tracks(self, t_s: float | None = None, statuses=None) -> list[TrackState]:
        """Track states (predicted to t_s when given and later; nothing is changed), by id."""
        out = []
        for tr in sorted(self._tracks, key=lambda k: k.id):
            if statuses is not None and tr.status not in statuses:
                continue
            st = tr.state()
            if t_s is not None and tr.status != TrackStatus.COLLECTED and t_s > tr.t_s:
                x, P = self.predict_state(tr.x, tr.P, t_s - tr.t_s)
                st = TrackState(tr.id, tr.status, t_s, x, P, tr.last_update_s, tr.hits, tr.misses)
            out.append(st)
        return out

    def update(self, frame: DetectionFrame) -> UpdateResult:
        """Process one camera frame; frames must come in non-decreasing time order."""
        s = self.settings
        t = float(frame.t_s)
        if not math.isfinite(t):
            raise ValueError(f"frame time must be finite, got {t}")
        if self.t_s is not None and t < self.t_s:
            raise ValueError(f"frame at {t:.3f} s is older than the tracker time {self.t_s:.3f} s")
        self.t_s = t
        z = np.asarray(frame.xy, dtype=float).reshape(-1, 2)
        m = len(z)
        std = np.full(m, s.measurement_std_m) if frame.std_m is None else np.asarray(frame.std_m, dtype=float).reshape(m)
        std = np.where(np.isfinite(std) & (std > 0.0), std, s.measurement_std_m)

        for tr in self._tracks:
            self._predict_to(tr, t)

        # 2. non-finite detections out; suppression near freshly collected floaters
        finite = np.all(np.isfinite(z), axis=1)
        rejected = tuple(int(i) for i in np.flatnonzero(~finite))
        z = np.where(finite[:, None], z, 0.0)            # (never used: keeps the arithmetic below clean)
        keep = finite.copy()
        for tr in self._tracks:
            if tr.status == TrackStatus.COLLECTED and abs(t - tr.collected_s) <= s.collect_suppress_s and m:
                keep &= np.hypot(*(z - tr.x[:2]).T) > s.collect_suppress_radius_m
        suppressed = tuple(int(i) for i in np.flatnonzero(~keep & finite))
        det_idx = np.flatnonzero(keep)

        # 3./4. gating and global assignment, in priority cascade: CONFIRMED tracks first, then
        # LOST ones, then TENTATIVE ones get what is left (a tentative duplicate cannot starve a
        # confirmed track of its detections)
        live = [tr for tr in self._tracks if tr.status != TrackStatus.COLLECTED]
        assignments: dict[int, int] = {}
        free = list(det_idx)
        for group in (TrackStatus.CONFIRMED, TrackStatus.LOST, TrackStatus.TENTATIVE):
            members = [tr for tr in live if tr.status == group]
            if not members or not free:
                continue
            cost = self._cost(members, z[free], std[free])
            rows, cols = linear_sum_assignment(cost)
            taken = set()
            for a, b in zip(rows, cols):
                if cost[a, b] < _INFEASIBLE:
                    assignments[members[a].id] = int(free[b])
                    taken.add(b)
            free = [j for b, j in enumerate(free) if b not in taken]

        # 5. updates and life cycle
        covered = self._covered(frame.footprint, live)
        confirmed, lost, deleted = [], [], []
        for tr, cov in zip(live, covered):
            j = assignments.get(tr.id)
            if j is not None:
                self._kf_update(tr, z[j], std[j] ** 2)
                tr.last_update_s = t
                tr.hits += 1
                tr.misses = 0
                tr.covered_frames += 1
            elif cov:
                tr.misses += 1
                tr.covered_frames += 1
            if tr.status == TrackStatus.TENTATIVE:
                if tr.hits >= s.confirm_hits:
                    tr.status = TrackStatus.CONFIRMED
                    confirmed.append(tr.id)
                elif tr.covered_frames >= s.confirm_window or t - tr.last_update_s > s.tentative_timeout_s:
                    deleted.append(tr.id)
            elif tr.status == TrackStatus.LOST and j is not None:
                tr.status = TrackStatus.CONFIRMED
                confirmed.append(tr.id)
            elif tr.status == TrackStatus.CONFIRMED and tr.misses >= s.lost_misses \
                    and t - tr.last_update_s >= s.lost_timeout_s:
                tr.status = TrackStatus.LOST
                lost.append(tr.id)
        gone = set(deleted)
        self._tracks = [tr for tr in self._tracks if tr.id not in gone]

        # 6. new tentative tracks
        used = set(assignments.values())
        created = []
        for j in det_idx:
            if int(j) in used:
                continue
            tr = self._new_track(t, z[j], std[j] ** 2)
            if s.confirm_hits <= 1:
                tr.status = TrackStatus.CONFIRMED
                confirmed.append(tr.id)
            created.append(tr.id)
        return UpdateResult(assignments, tuple(created), tuple(confirmed), tuple(lost),
                            tuple(deleted), suppressed, rejected)

    def collect(self, t_s: float, xy) -> int | None:
        """A collection event at the boat's capture point xy at t_s: id of the collected track or None."""
        s = self.settings
        p = np.asarray(xy, dtype=float).reshape(2)
        best: dict[bool, tuple[float, _Track]] = {}
        for tr in self._tracks:
            if tr.status == TrackStatus.COLLECTED:
                continue
            x, _ = self.predict_state(tr.x, tr.P, t_s - tr.t_s)
            d = math.hypot(*(x[:2] - p))
            if d > s.collect_radius_m:
                continue
            key = tr.status == TrackStatus.CONFIRMED
            if key not in best or d < best[key][0]:
                best[key] = (d, tr)
        if not best:
            return None
        _, tr = best.get(True) or best[False]
        tr.x, tr.P = self.predict_state(tr.x, tr.P, t_s - tr.t_s)
        tr.x[2:] = 0.0
        tr.t_s = max(tr.t_s, float(t_s))
        tr.status = TrackStatus.COLLECTED
        tr.collected_s = float(t_s)
        return tr.id

    # ---- helpers -------------------------------------------------------------------------------
    def _cost(self, tracks: list[_Track], z: np.ndarray, std: np.ndarray) -> np.ndarray:
        """Assignment cost d^2 + ln det S per (track, detection); _INFEASIBLE outside the gate."""
        s = self.settings
        cost = np.full((len(tracks), len(z)), _INFEASIBLE)
        for a, tr in enumerate(tracks):
            r = z - tr.x[:2]
            for b in range(len(z)):
                S = tr.P[:2, :2] + np.eye(2) * std[b] ** 2
                d2 = float(r[b] @ np.linalg.solve(S, r[b]))
                if d2 > s.gate_chi2:
                    continue
                if tr.status == TrackStatus.LOST and math.hypot(*r[b]) > s.reacquire_max_distance_m:
                    continue
                cost[a, b] = d2 + math.log(np.linalg.det(S))
        return cost

    @staticmethod
    def _covered(footprint: np.ndarray | None, tracks: list[_Track]) -> np.ndarray:
        if footprint is None:
            return np.ones(len(tracks), dtype=bool)
        fp = np.asarray(footprint, dtype=float).reshape(-1, 2)
        if len(fp) < 3 or not tracks:
            return np.zeros(len(tracks), dtype=bool)
        xy = np.array([tr.x[:2] for tr in tracks])
        return shapely.contains_xy(Polygon(fp), xy[:, 0], xy[:, 1])

    @staticmethod
    def _kf_update(tr: _Track, z: np.ndarray, r_var: float) -> None:
        S = tr.P[:2, :2] + np.eye(2) * r_var
        K = np.linalg.solve(S, tr.P[:2, :]).T                  # (4, 2) = P H' S^-1
        tr.x = tr.x + K @ (z - tr.x[:2])
        I_KH = np.eye(4)
        I_KH[:, :2] -= K
        R = np.eye(2) * r_var
        tr.P = I_KH @ tr.P @ I_KH.T + K @ R @ K.T               # Joseph form
        tr.P = 0.5 * (tr.P + tr.P.T)


class GridFlow:
    """Bilinear lookup of a FlowField-style grid: cell (i, j) centred at
    origin + (i + 0.5, j + 0.5) * resolution, arrays (height, width); clamped at the edges.
    Callable as a tracker flow_fn: xy (2,) -> (mean (2,), std (2,))."""

    def __init__(self, origin_xy: tuple[float, float], resolution_m: float, u: np.ndarray, v: np.ndarray,
                 u_std: np.ndarray, v_std: np.ndarray) -> None:
        if not (math.isfinite(resolution_m) and resolution_m > 0.0):
            raise ValueError(f"resolution_m: must be finite and > 0, got {resolution_m}")
        self._grids = np.stack([np.asarray(g, dtype=float) for g in (u, v, u_std, v_std)], axis=-1)
        if self._grids.ndim != 3 or self._grids.shape[0] < 1 or self._grids.shape[1] < 1:
            raise ValueError(f"grids must be (height, width) with at least one cell, got {self._grids.shape[:-1]}")
        if not np.all(np.isfinite(self._grids)):
            raise ValueError("grids must be finite")
        self.origin_xy = (float(origin_xy[0]), float(origin_xy[1]))
        self.resolution_m = float(resolution_m)

    def values(self, xy: np.ndarray) -> np.ndarray:
        """(..., 4) [u, v, u_std, v_std] at xy (..., 2)."""
        xy = np.asarray(xy, dtype=float)
        h, w = self._grids.shape[:2]
        fx = np.clip((xy[..., 0] - self.origin_xy[0]) / self.resolution_m - 0.5, 0.0, w - 1.0)
        fy = np.clip((xy[..., 1] - self.origin_xy[1]) / self.resolution_m - 0.5, 0.0, h - 1.0)
        i0 = np.floor(fx).astype(int)
        j0 = np.floor(fy).astype(int)
        i1 = np.minimum(i0 + 1, w - 1)
        j1 = np.minimum(j0 + 1, h - 1)
        tx = (fx - i0)[..., None]
        ty = (fy - j0)[..., None]
        g = self._grids
        return ((1 - tx) * (1 - ty) * g[j0, i0] + tx * (1 - ty) * g[j0, i1]
                + (1 - tx) * ty * g[j1, i0] + tx * ty * g[j1, i1])

    def __call__(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        val = self.values(np.asarray(xy, dtype=float).reshape(2))
        return val[:2], val[2:]
