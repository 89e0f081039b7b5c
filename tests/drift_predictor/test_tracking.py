"""Floater tracker against simulated truth (asv_world.flow.FlowModel) seen by the UAV camera model."""
import math

import numpy as np
import pytest

from asv_world.flow import FlowModel, UniformFlow, VortexFlow
from asv_world.scenario import DEFAULT_SCENARIO, load_scenario, resolve_scenario
from drift_predictor.tracking import (DetectionFrame, GridFlow, Tracker, TrackerSettings, TrackStatus,
                                      ou_model)
from uav_flow_sensor.camera import CameraSettings, capture

UAV = (5.0, 5.0, 12.0)            # hovering over the paper map: the footprint covers it all
CONFIRMED = {TrackStatus.CONFIRMED}


def truth_flow_fn(flow: FlowModel, std: float = 0.01):
    return lambda xy: (flow.velocity(np.asarray(xy), 0.0), np.full(2, std))


def run_scene(flows, starts, n_frames, *, seed, camera=CameraSettings(), tracker=None, dt=1.0, checkpoints=(),
              on_frame=None):
    """Truth floaters (one FlowModel each), a camera frame every dt; returns (tracker, {t: nearest ids}, truth)."""
    rng = np.random.default_rng(seed)
    tracker = tracker or Tracker(TrackerSettings())
    truth = np.array(starts, dtype=float)
    seen = {}
    for k in range(n_frames):
        t = k * dt
        f = capture(t, UAV, truth, None, camera, rng)
        tracker.update(DetectionFrame(t, f.xy, f.std_m, f.footprint))
        if k in checkpoints:
            seen[k] = nearest_confirmed(tracker, truth)
        if on_frame is not None:
            on_frame(k, t, truth, tracker)
        truth = np.array([fl.advect_rk4(p, t, dt) for fl, p in zip(flows, truth)])
    return tracker, seen, truth


def nearest_confirmed(tracker, truth):
    conf = tracker.tracks(statuses=CONFIRMED)
    out = []
    for p in truth:
        d = [math.hypot(*(s.xy - p)) for s in conf]
        out.append((conf[int(np.argmin(d))].id, min(d)) if conf else (None, math.inf))
    return out


# ---- process model ---------------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [0.0, 0.1, 1.0, 10.0, 1000.0])
@pytest.mark.parametrize("tau", [0.5, 10.0])
def test_ou_model_is_exact_and_positive(dt, tau):
    sigma = np.array([0.05, 0.2])
    F, Q, g = ou_model(dt, tau, sigma, 0.0)
    a = math.exp(-dt / tau)
    assert F[2, 2] == pytest.approx(a) and F[0, 2] == pytest.approx(tau * (1 - a)) and g == pytest.approx(tau * (1 - a))
    assert np.all(np.linalg.eigvalsh(Q) >= -1e-12)
    assert Q[2, 2] == pytest.approx(sigma[0] ** 2 * (1 - a * a)) and Q[3, 3] == pytest.approx(sigma[1] ** 2 * (1 - a * a))
    if dt == 0.0:
        assert np.allclose(F, np.eye(4)) and np.allclose(Q, 0.0)


def test_ou_velocity_variance_matches_a_monte_carlo_of_the_process():
    # integrate dv = -v/tau dt + sqrt(q) dW finely and compare with the exact one-step Q
    rng = np.random.default_rng(0)
    tau, sigma, dt, n, steps = 4.0, 0.1, 2.0, 4000, 400
    h = dt / steps
    v = np.zeros(n)
    x = np.zeros(n)
    for _ in range(steps):
        x += v * h
        v += -v / tau * h + math.sqrt(2 * sigma ** 2 / tau * h) * rng.standard_normal(n)
    _, Q, _ = ou_model(dt, tau, np.array([sigma, sigma]), 0.0)
    assert np.var(v) == pytest.approx(Q[2, 2], rel=0.08)
    assert np.var(x) == pytest.approx(Q[0, 0], rel=0.08)
    assert np.mean(x * v) == pytest.approx(Q[0, 2], rel=0.1)


@pytest.mark.parametrize("flow", [FlowModel((UniformFlow((0.0, 0.1)),)), FlowModel((UniformFlow((0.08, -0.05)),)),
                                  FlowModel((VortexFlow((5.0, 5.0), 0.6, 0.8),))])
@pytest.mark.parametrize("seed", [0, 1, 3])
def test_kf_with_the_flow_model_converges_to_the_flow_velocity(flow, seed):
    errors, nees = [], []

    def check(k, t, truth, tracker):
        if k >= 15:                                         # after the burn-in
            (st,) = tracker.tracks(statuses=CONFIRMED)
            e = np.concatenate([st.xy - truth[0], st.x[2:] - flow.velocity(truth[0], t)])
            errors.append(e)
            nees.append(e @ np.linalg.solve(st.P, e))

    tracker, _, _ = run_scene([flow], [(5.0, 3.5)], 61, seed=seed, on_frame=check,
                              # the true flow as the estimate: a small model spread is right here
                              tracker=Tracker(TrackerSettings(flow_model_std_mps=0.02), truth_flow_fn(flow)),
                              camera=CameraSettings(miss_probability=0.0, false_positive_rate=0.0))
    errors = np.array(errors)
    assert np.hypot(*errors[:, 2:].mean(axis=0)) < 0.01      # the velocity estimate centres on the flow
    assert np.sqrt((errors[:, :2] ** 2).sum(axis=1).mean()) < 0.1
    (st,) = tracker.tracks()
    assert np.sqrt(st.P[2, 2]) < 0.02 and np.sqrt(st.P[0, 0]) < 0.07
    assert 1.0 < np.mean(nees) < 8.0                         # consistent covariance (4 dof: expect ~4)


def test_prediction_relaxes_to_the_flow_mean_and_without_flow_keeps_a_large_velocity_variance():
    s = TrackerSettings(flow_model_std_mps=0.02)           # the true flow as the estimate
    still = Tracker(s)
    still.update(DetectionFrame(0.0, np.array([[2.0, 2.0]])))
    (st,) = still.tracks(t_s=5.0)
    assert np.allclose(st.x[2:], 0.0) and np.sqrt(st.P[2, 2]) == pytest.approx(s.no_flow_velocity_std_mps, rel=0.01)
    flow = FlowModel((UniformFlow((0.0, 0.1)),))
    moving = Tracker(s)
    moving.update(DetectionFrame(0.0, np.array([[2.0, 2.0]])))
    moving.flow_fn = truth_flow_fn(flow)
    (st,) = moving.tracks(t_s=10 * s.flow_time_constant_s)
    assert st.x[2:] == pytest.approx([0.0, 0.1], abs=1e-4)
    assert np.sqrt(st.P[3, 3]) < 0.05                       # pulled in by the flow's confidence


# ---- life cycle ---------------------------------------------------------------------------------
@pytest.mark.parametrize("m,n", [(3, 5), (2, 3), (1, 1), (4, 4)])
def test_confirms_after_m_hits_in_n_frames(m, n):
    tracker = Tracker(TrackerSettings(confirm_hits=m, confirm_window=n))
    p = np.array([[3.0, 3.0]])
    for k in range(m):
        res = tracker.update(DetectionFrame(float(k), p))
        (st,) = tracker.tracks()
        assert (st.status == TrackStatus.CONFIRMED) == (k == m - 1)
        assert (st.id in res.confirmed) == (k == m - 1)


def test_tentative_track_that_misses_its_window_is_deleted():
    tracker = Tracker(TrackerSettings(confirm_hits=3, confirm_window=5))
    pattern = [True, False, True, False, False, False]        # 2 hits in the first 5 covered frames
    for k, hit in enumerate(pattern):
        res = tracker.update(DetectionFrame(float(k), np.array([[3.0, 3.0]]) if hit else np.zeros((0, 2))))
    assert tracker.tracks() == [] and res.deleted == () and 1 not in [s.id for s in tracker.tracks()]
    late = Tracker(TrackerSettings(confirm_hits=3, confirm_window=5))
    for k, hit in enumerate([True, False, True, False, True]):   # 3 hits within 5 frames confirm
        late.update(DetectionFrame(float(k), np.array([[3.0, 3.0]]) if hit else np.zeros((0, 2))))
    assert [s.status for s in late.tracks()] == [TrackStatus.CONFIRMED]


@pytest.mark.parametrize("seed", range(3))
def test_false_positives_never_confirm(seed, ):
    sc = load_scenario(resolve_scenario(DEFAULT_SCENARIO))
    truth = np.array(sc.floaters)
    flows = [sc.flow] * len(truth)
    cam = CameraSettings(false_positive_rate=1.0, miss_probability=0.1)
    tracker, _, truth = run_scene(flows, truth, 40, seed=seed, camera=cam,
                                  tracker=Tracker(TrackerSettings(), truth_flow_fn(sc.flow)))
    conf = tracker.tracks(statuses=CONFIRMED)
    assert len(conf) == len(truth)
    last = flows[0].advect_rk4(truth, 39.0, -1.0)
    assert all(d < 0.3 for _, d in nearest_confirmed(tracker, last))
    only_clutter = Tracker(TrackerSettings())
    run_scene([], np.zeros((0, 2)), 100, seed=seed, camera=CameraSettings(false_positive_rate=2.0), tracker=only_clutter)
    assert only_clutter.tracks(statuses=CONFIRMED) == []


@pytest.mark.parametrize("seed", range(4))
def test_keeps_ids_through_misses_on_the_paper_scene(seed):
    sc = load_scenario(resolve_scenario(DEFAULT_SCENARIO))
    flows = [sc.flow] * len(sc.floaters)
    cam = CameraSettings(miss_probability=0.3, false_positive_rate=0.3)
    _, seen, _ = run_scene(flows, sc.floaters, 51, seed=seed, camera=cam,
                           tracker=Tracker(TrackerSettings(flow_model_std_mps=0.02), truth_flow_fn(sc.flow)),
                           checkpoints=(10, 30, 50))
    ids = [[tid for tid, _ in seen[k]] for k in (10, 30, 50)]
    assert ids[0] == ids[1] == ids[2] and len(set(ids[0])) == len(sc.floaters)
    assert max(d for k in seen for _, d in seen[k]) < 0.3


@pytest.mark.parametrize("seed", range(3))
def test_keeps_ids_in_a_vortex_the_flow_estimate_does_not_resolve(seed):
    # Floaters 0.7 m from a Lamb-Oseen core (0.2 m/s, turning), seen every 2 s with misses; the
    # tracker's flow estimate is the smooth one a 2 m survey gives there (about the mean flow,
    # with a small stated std). The default model spread keeps one track per floater; with
    # 0.02 m/s the filter trusts the estimate, predicts the floaters off and loses them.
    vortex = FlowModel((VortexFlow((5.0, 5.0), 1.0, 0.6),))
    starts = [(5.7, 5.0), (5.0, 5.7), (4.3, 5.0), (5.0, 4.3)]
    smooth = lambda xy: (np.zeros(2), np.full(2, 0.02))            # noqa: E731
    cam = CameraSettings(miss_probability=0.2, false_positive_rate=0.0)

    def confirmed(settings):       # tracks ever confirmed (CONFIRMED or LOST now), nearest at the end
        tracker, seen, _ = run_scene([vortex] * 4, starts, 41, seed=seed, camera=cam, dt=1.0,
                                     tracker=Tracker(settings, smooth), checkpoints=(40,))
        return len(tracker.tracks(statuses={TrackStatus.CONFIRMED, TrackStatus.LOST})), seen[40]

    n_default, seen = confirmed(TrackerSettings())
    assert n_default == len(starts) and max(d for _, d in seen) < 0.3
    assert confirmed(TrackerSettings(flow_model_std_mps=0.02))[0] > len(starts)


@pytest.mark.parametrize("seed", range(5))
def test_keeps_ids_through_two_crossing_floaters(seed):
    # A drifts east along y = 5, B north along x = 5; their paths cross at (5, 5), B passes 0.5 m
    # behind A (its closest approach), with no flow estimate (each keeps its own velocity).
    speed, sep = 0.1, 0.5
    lag = sep * math.sqrt(2) / speed
    flows = [FlowModel((UniformFlow((speed, 0.0)),)), FlowModel((UniformFlow((0.0, speed)),))]
    starts = [(5.0 - 20 * speed, 5.0), (5.0, 5.0 - (20 + lag) * speed)]
    _, seen, _ = run_scene(flows, starts, 46, seed=seed, checkpoints=(12, 45))
    before, after = [[tid for tid, _ in seen[k]] for k in (12, 45)]
    assert before == after and len(set(after)) == 2
    assert max(d for _, d in seen[45]) < 0.3


def test_marks_collected_from_an_event_and_ignores_its_detections():
    s = TrackerSettings()
    tracker = Tracker(s)
    a, b = np.array([2.0, 2.0]), np.array([6.0, 6.0])
    for k in range(4):
        tracker.update(DetectionFrame(float(k), np.array([a, b])))
    ids = {tuple(np.round(st.xy)): st.id for st in tracker.tracks(statuses=CONFIRMED)}
    assert tracker.collect(4.0, (9.0, 9.0)) is None                           # nobody there
    got = tracker.collect(4.0, a + [0.3, -0.2])                               # the boat's capture point, no id
    assert got == ids[(2.0, 2.0)]
    status = {st.id: st.status for st in tracker.tracks()}
    assert status[got] == TrackStatus.COLLECTED and status[ids[(6.0, 6.0)]] == TrackStatus.CONFIRMED
    # a late frame from before the collection still shows it: ignored, no new track, not re-confirmed
    for k in range(5, 8):
        res = tracker.update(DetectionFrame(float(k), np.array([a, b])))
        assert res.suppressed == (0,) and res.created == ()
    assert {st.id: st.status for st in tracker.tracks()} == status
    assert tracker.collect(8.0, a) is None                                    # never collected twice


def test_collect_prefers_a_confirmed_track():
    tracker = Tracker(TrackerSettings())
    for k in range(3):
        tracker.update(DetectionFrame(float(k), np.array([[2.0, 2.0]])))
    tracker.update(DetectionFrame(3.0, np.array([[2.0, 2.0], [2.5, 2.0]])))   # a tentative newcomer
    by_status = {st.status: st.id for st in tracker.tracks()}
    assert tracker.collect(3.0, (2.4, 2.0)) == by_status[TrackStatus.CONFIRMED]


def test_lost_track_is_reacquired_with_the_same_id():
    flow = FlowModel((UniformFlow((0.0, 0.1)),))
    s = TrackerSettings()
    tracker = Tracker(s, truth_flow_fn(flow))
    p = np.array([4.0, 2.0])
    t = 0.0
    for _ in range(5):
        tracker.update(DetectionFrame(t, p[None]))
        p, t = flow.advect_rk4(p, t, 1.0), t + 1.0
    (st,) = tracker.tracks(statuses=CONFIRMED)
    lost_at = None
    for _ in range(12):                                       # unseen for 12 frames (the UAV is over it)
        res = tracker.update(DetectionFrame(t, np.zeros((0, 2))))
        if res.lost:
            lost_at = lost_at or t
        p, t = flow.advect_rk4(p, t, 1.0), t + 1.0
    assert lost_at is not None and lost_at - (t - 13.0) >= s.lost_timeout_s - 1e-9
    assert [x.status for x in tracker.tracks()] == [TrackStatus.LOST]
    res = tracker.update(DetectionFrame(t, p[None]))          # seen again where it drifted
    assert res.confirmed == (st.id,) and [(x.id, x.status) for x in tracker.tracks()] == [(st.id, TrackStatus.CONFIRMED)]


def test_misses_count_only_inside_the_footprint():
    tracker = Tracker(TrackerSettings())
    for k in range(3):
        tracker.update(DetectionFrame(float(k), np.array([[2.0, 2.0]])))
    away = np.array([[20.0, 20.0], [30.0, 20.0], [30.0, 30.0], [20.0, 30.0]])   # the camera looks elsewhere
    for k in range(3, 30):
        tracker.update(DetectionFrame(float(k), np.zeros((0, 2)), footprint=away))
    (st,) = tracker.tracks()
    assert st.status == TrackStatus.CONFIRMED and st.misses == 0


def test_a_duplicate_spawned_by_an_outlier_starves_and_dies():
    still_water = FlowModel()                         # a confident flow estimate: both tracks have small covariances
    tracker = Tracker(TrackerSettings(), truth_flow_fn(still_water))
    for k in range(4):
        tracker.update(DetectionFrame(float(k), np.array([[2.0, 2.0]])))
    res = tracker.update(DetectionFrame(4.0, np.array([[2.6, 2.0]])))      # an outlier, outside the gate
    assert len(res.created) == 1 and res.assignments == {}
    dup = res.created[0]
    deleted = ()
    for k in range(5, 11):                       # detections inside both gates, closer to the duplicate's
        res = tracker.update(DetectionFrame(float(k), np.array([[2.3, 2.0]])))
        assert dup not in res.assignments
        deleted += res.deleted
    assert dup in deleted
    assert [(st.id, st.status) for st in tracker.tracks()] == [(1, TrackStatus.CONFIRMED)]


def test_out_of_order_frames_are_refused():
    tracker = Tracker()
    tracker.update(DetectionFrame(5.0, np.zeros((0, 2))))
    with pytest.raises(ValueError):
        tracker.update(DetectionFrame(4.0, np.zeros((0, 2))))


@pytest.mark.parametrize("kw,name", [(dict(confirm_hits=6, confirm_window=5), "confirm_hits"), (dict(gate_chi2=0.0), "gate_chi2"),
                                     (dict(lost_misses=0), "lost_misses"), (dict(collect_radius_m=-1.0), "collect_radius_m"),
                                     (dict(flow_time_constant_s=math.nan), "flow_time_constant_s")])
def test_settings_reject_bad_values_naming_the_field(kw, name):
    with pytest.raises(ValueError, match=name):
        TrackerSettings(**kw)


# ---- flow grid lookup ---------------------------------------------------------------------------------
def test_grid_flow_is_bilinear_and_clamped():
    h, w, res, ox, oy = 4, 6, 0.5, 1.0, 2.0
    cx = ox + (np.arange(w) + 0.5) * res
    cy = oy + (np.arange(h) + 0.5) * res
    gx, gy = np.meshgrid(cx, cy)
    u, v = 0.1 + 0.02 * gx - 0.03 * gy, -0.05 + 0.01 * gx * 0 + 0.04 * gy       # linear fields
    g = GridFlow((ox, oy), res, u, v, np.full((h, w), 0.01), np.full((h, w), 0.02))
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(cx[0], cx[-1], 50), rng.uniform(cy[0], cy[-1], 50)])
    val = g.values(pts)
    assert np.allclose(val[:, 0], 0.1 + 0.02 * pts[:, 0] - 0.03 * pts[:, 1])
    assert np.allclose(val[:, 1], -0.05 + 0.04 * pts[:, 1]) and np.allclose(val[:, 2:], [0.01, 0.02])
    mean, std = g(np.array([-100.0, 100.0]))                                         # clamped to the corner cell
    assert mean == pytest.approx([u[-1, 0], v[-1, 0]]) and std == pytest.approx([0.01, 0.02])
    one = GridFlow((0.0, 0.0), 1.0, [[0.2]], [[0.1]], [[0.0]], [[0.0]])
    assert one(np.array([7.0, -3.0]))[0] == pytest.approx([0.2, 0.1])
    with pytest.raises(ValueError):
        GridFlow((0.0, 0.0), 1.0, [[np.nan]], [[0.1]], [[0.0]], [[0.0]])


@pytest.mark.parametrize("bad", [(math.nan, 2.0), (3.0, math.inf), (-math.inf, math.nan)])
@pytest.mark.parametrize("where", [0, 1, 2])
def test_a_non_finite_detection_is_rejected_and_the_rest_tracked_as_without_it(bad, where):
    """The node filters first; the core fails closed too: a NaN/Inf detection is named in
    `rejected`, feeds no track and starts none; the other detections give the same tracks as a
    frame without it."""
    good = [np.array([2.0, 2.0]), np.array([6.0, 6.0])]
    ref, test = Tracker(TrackerSettings()), Tracker(TrackerSettings())
    for k in range(5):
        ref.update(DetectionFrame(float(k), np.array(good)))
        frame = list(good)
        frame.insert(where, np.array(bad))
        res = test.update(DetectionFrame(float(k), np.array(frame)))
        assert res.rejected == (where,) and where not in res.assignments.values()
    a, b = ref.tracks(), test.tracks()
    assert [(t.id, t.status) for t in a] == [(t.id, t.status) for t in b]
    assert all(np.all(np.isfinite(t.xy)) and np.allclose(t.xy, u.xy) for t, u in zip(a, b))
    assert all(t.status == TrackStatus.CONFIRMED for t in b) and len(b) == 2
