"""The tracker on synthetic scenes: known trajectories -> segments -> tracks, CLEAR MOT."""

import numpy as np
import pandas as pd
import pytest

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, Segment
from trackstamp.tracking.measurements import group_segments
from trackstamp.tracking.synthetic import clear_mot, make_scene
from trackstamp.tracking.tracker import Tracker


def _run(scene, **over):
    tr = Tracker.from_config(TrackerConfig(**over), PersistencyConfig())
    rows, all_obs = [], []
    for s in scene.scans:
        obs = tr.step(s.stamp_s, s.segments, s.odom_T_base)
        all_obs.extend(obs)
        for o in obs:
            c = o.segment.centroid_base_m
            rows.append((o.stamp_s, o.track_id, c[0], c[1], o.persistency, o.redetected, o.speed_mps))
    df = pd.DataFrame(rows, columns=["t_s", "track_id", "x_m", "y_m", "persistency", "redetected", "speed_mps"])
    return tr, df, all_obs


@pytest.mark.parametrize("seed", [101, 102])
def test_passing_pedestrians_keep_identity(seed):
    """Two pedestrians pass each other 1.3 m apart: their gates overlap for seconds (gate 1.5 m),
    so both tracks compete for both segments; JPDA must keep each on its own person."""
    trajs = [dict(label="pedestrian", xy0=(9.35, -5.0), vel=(0.0, 1.3)),
             dict(label="pedestrian", xy0=(10.65, 5.0), vel=(0.0, -1.3))]
    scene = make_scene(duration_s=7.0, seed=seed, trajectories=trajs, n_bushes=0, n_noisy_bushes=0)
    tr, obs, _ = _run(scene)
    m = clear_mot(obs, scene.groundtruth)
    assert m["num_switches"] == 0, (seed, m)
    assert m["mota"] > 0.9 and m["idf1"] > 0.9, (seed, m)
    summ = tr.finish()
    assert sum(s.persistent for s in summ) == 2


def test_one_track_per_target_and_persistency():
    seed = 202
    trajs = [dict(label="car", xy0=(15.0, -10.0), vel=(0.0, 7.0)),
             dict(label="bike", xy0=(6.0, 8.0), vel=(2.5, -3.0)),
             dict(label="pedestrian", xy0=(9.0, 3.0), vel=(-0.2, -1.3))]
    # a noisy bush: static, but the motion detector flags it now and then
    scene = make_scene(duration_s=5.0, seed=seed, trajectories=trajs, n_bushes=1, n_noisy_bushes=1,
                       p_flag_noisy=0.05)
    tr, obs, all_obs = _run(scene)
    # CLEAR MOT of confirmed tracks over three seeds (one seed's MOTA moves by ~0.05 with the
    # particles' draws); known weakness: a car whose visible sides change shape can be lost
    # and re-acquired
    mots = [_confirmed_mot(tr, obs, scene)]
    for s in (seed + 1, seed + 2):
        other = make_scene(duration_s=5.0, seed=s, trajectories=trajs, n_bushes=1, n_noisy_bushes=1,
                           p_flag_noisy=0.05)
        mots.append(_confirmed_mot(*_run(other)[:2], other))
    mota, idf1 = np.mean([m["mota"] for m in mots]), np.mean([m["idf1"] for m in mots])
    assert mota > 0.75 and idf1 > 0.7 and min(m["mota"] for m in mots) > 0.7, (seed, mots)
    summ = tr.finish()
    ids = [s.track_id for s in summ]
    assert ids == sorted(set(ids))
    # every track began on a segment the motion detector flagged dynamic (the tracker's rule:
    # mean P >= 0.6 or 3rd largest P >= 0.7, init_rule_dynamic)
    first = {}
    for o in all_obs:
        first.setdefault(o.track_id, o)
    assert all((o.segment.mean_p_dynamic >= 0.6 or np.sort(o.segment.p_dynamic)[-min(3, o.segment.p_dynamic.size)]
                >= 0.7) and o.redetected for o in first.values())
    # moving targets' tracks end persistent; tracks of the static bush do not
    bush_tracks = [s for s in summ if s.n_scans >= 3 and s.track_id not in _moving_track_ids(obs, scene)]
    moving = [s for s in summ if s.track_id in _moving_track_ids(obs, scene)]
    assert moving and all(s.persistent for s in moving if s.n_scans > 30)
    assert all(not s.persistent for s in bush_tracks), bush_tracks
    # speed estimate of the car
    # (the visible sides' centroid slows while the car passes in front of the laser: median)
    car = obs[obs.track_id.isin(_moving_track_ids(obs, scene, label="car"))]
    assert abs(car["speed_mps"].iloc[20:].median() - 7.0) < 1.5


def _confirmed_mot(tr, obs, scene) -> dict:
    confirmed = {s.track_id for s in tr.finished_tracks(include_live=True) if s.persistent}
    return clear_mot(obs[obs.track_id.isin(confirmed)], scene.groundtruth)


def _moving_track_ids(obs, scene, label=None):
    gt = scene.groundtruth if label is None else scene.groundtruth[scene.groundtruth.label == label]
    mg = obs.merge(gt, on="t_s", suffixes=("", "_gt"))
    near = np.hypot(mg.x_m - mg.x_m_gt, mg.y_m - mg.y_m_gt) < 3.0
    counts = mg[near].groupby("track_id").size()
    return set(counts[counts > 10].index)


def test_static_clutter_persistency_falls_and_track_is_deleted():
    tr = Tracker.from_config(TrackerConfig(), PersistencyConfig())
    rng = np.random.default_rng(303)
    pose = Pose2D.identity()
    p_hist = []
    for k in range(80):
        pts = np.array([[6.0, 1.0]]) + rng.normal(0, 0.05, (4, 2))
        pdyn = np.full(4, 0.9 if k == 0 else 0.1)  # flagged dynamic once, then static
        obs = tr.step(k / 37.5, [Segment(k / 37.5, pts, np.arange(4), pdyn)], pose)
        p_hist.extend(o.persistency for o in obs)
    assert p_hist[0] == pytest.approx(2 / 3)
    assert p_hist[-1] < p_hist[0] and min(p_hist) < 0.05
    assert tr.n_tracks == 0  # deleted: never persistent and P(Persistent) fell low
    (s,) = tr.finished_tracks()
    assert not s.persistent and s.n_steps >= 10


def test_deleted_after_max_missed_and_time_gap_never_teleports():
    cfg = TrackerConfig(max_missed_s=0.5)
    tr = Tracker.from_config(cfg, PersistencyConfig())
    pose = Pose2D.identity()
    x = 5.0
    for k in range(40):  # a pedestrian walking at 1.2 m/s, always flagged dynamic
        x += 1.2 / 37.5
        tr.step(k / 37.5, [Segment(k / 37.5, np.array([[x, 0.0], [x, 0.1]]), np.arange(2), np.full(2, 0.9))], pose)
    assert tr.n_tracks == 1
    tid = int(tr.track_ids[0])
    # the object vanishes: the track coasts, then is dropped after max_missed_s
    t = 40 / 37.5
    for k in range(10):
        tr.step(t + k / 37.5, [], pose)
    assert tr.n_tracks == 1
    for k in range(10, 30):
        tr.step(t + k / 37.5, [], pose)
    assert tr.n_tracks == 0 and tr.finished_tracks()[0].track_id == tid
    assert [x.track_id for x in tr.pop_finished()] == [tid] and tr.pop_finished() == []
    # a 2 s gap: an old track must not jump onto a segment far from where it was
    tr2 = Tracker.from_config(cfg, PersistencyConfig())
    tr2.step(0.0, [Segment(0.0, np.array([[5.0, 0.0], [5.0, 0.1]]), np.arange(2), np.full(2, 0.9))], pose)
    obs = tr2.step(2.0, [Segment(2.0, np.array([[5.5, 0.0], [5.5, 0.1]]), np.arange(2), np.full(2, 0.9))], pose)
    assert [o.track_id for o in obs] == [1]  # a new track, not track 0
    # repeated stamp and empty scans are harmless
    tr2.step(2.0, [], pose)
    tr2.step(2.0, [Segment(2.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0))], pose)


def test_crowd_of_twenty_mot():
    seed = 404
    scene = make_scene(n_targets=20, duration_s=6.0, seed=seed)
    tr, obs, _ = _run(scene)
    pers = {s.track_id for s in tr.finish() if s.persistent}
    gt = scene.groundtruth[scene.groundtruth.moving]
    m = clear_mot(obs[obs.track_id.isin(pers)], gt)
    # a hard scene (20 targets in 25 x 36 m, cars fragmenting at range): a regression floor
    assert m["mota"] > 0.6 and m["idf1"] > 0.55, (seed, m)


def test_group_segments_merges_neighbours_only():
    a = Segment(0.0, np.array([[5.0, 0.0], [5.0, 0.1]]), np.array([10, 11]), np.full(2, 0.9))
    b = Segment(0.0, np.array([[5.0, 0.5], [5.0, 0.6]]), np.array([14, 15]), np.full(2, 0.1))
    c = Segment(0.0, np.array([[5.0, 3.0]]), np.array([30]), np.full(1, 0.9))
    out = group_segments([c, b, a], 0.8)
    assert len(out) == 2
    np.testing.assert_array_equal(out[0].beam_indices, [10, 11, 14, 15])
    assert out[0].mean_p_dynamic == pytest.approx(0.5)
    assert group_segments([a, b, c], 0.0) == [a, b, c]


def test_deleter_rules():
    from trackstamp.tracking.deleter import PersistencyDeleter

    d = PersistencyDeleter(max_missed_s=1.0, p_delete=0.05, min_age_s=0.3, max_unpersistent_s=1.0,
                           static_speed_mps=0.5, max_unpersistent_moving_s=5.0)
    np.testing.assert_array_equal(d.missed(10.0, np.array([8.5, 9.5])), [True, False])
    t_start = np.array([9.8, 9.0, 5.0, 5.0, 5.0])
    p = np.array([0.01, 0.01, 0.01, 0.01, 0.5])
    ever = np.array([False, False, True, True, True])
    low_since = np.array([9.9, 9.9, 7.0, 7.0, np.nan])
    speed = np.array([0.0, 0.0, 0.1, 2.0, 0.0])
    # (b) never persistent, old enough; (c) established, low 3 s, slow; a fast one is kept
    np.testing.assert_array_equal(d.unpersistent(10.0, t_start, p, ever, low_since, speed),
                                  [False, True, True, False, False])
    np.testing.assert_array_equal(d.unpersistent(12.5, t_start, p, ever, low_since, speed)[3], True)
    pos = np.array([[0.0, 0.0], [0.3, 0.0], [1.6, 0.0], [10.0, 0.0]])
    vel = np.array([[1.0, 0.0], [1.2, 0.0], [1.0, 0.0], [1.0, 0.0]])
    t0 = np.array([0.0, 1.0, 2.0, 0.5])
    np.testing.assert_array_equal(d.duplicates(pos, vel, t0), [False, True, False, False])
    # with car-sized extents the track 1.6 m away on the same car is a duplicate too
    np.testing.assert_array_equal(d.duplicates(pos, vel, t0, np.array([2.0, 2.0, 2.0, 2.0])),
                                  [False, True, True, False])


def test_deleter_min_age_static():
    """Rule (b) waits ``min_age_s`` for a moving-looking never-persistent track, only
    ``min_age_static_s`` for one slower than ``static_speed_mps``."""
    from trackstamp.tracking.deleter import PersistencyDeleter

    d = PersistencyDeleter(min_age_s=1.6, min_age_static_s=0.3, static_speed_mps=0.5)
    t_start = np.array([4.5, 4.5, 3.4])
    p = np.full(3, 0.01)
    never = np.zeros(3, dtype=bool)
    speed = np.array([0.1, 1.3, 1.3])
    np.testing.assert_array_equal(d.unpersistent(5.0, t_start, p, never, np.full(3, 4.0), speed),
                                  [True, False, True])
    same = PersistencyDeleter(min_age_s=1.6, static_speed_mps=0.5)  # default: one threshold
    np.testing.assert_array_equal(same.unpersistent(5.0, t_start, p, never, np.full(3, 4.0), speed),
                                  [False, False, True])


def test_persistency_and_deletion_ages_are_durations_not_step_counts():
    """The verdict's and rule (b)'s defaults are ages: on a 37.5 Hz laser they fall at HMM
    steps 30 and 60 (the simulated logs' tuned values), on a 12.8 Hz one at the same durations
    (steps 11 and 21), not at 2.3 s and 4.7 s. A static spot seen at every scan, flagged
    dynamic at its first only: its track's verdict starts counting at the 30th / 11th step and
    the track is dropped at the 60th / 21st."""
    for rate_hz, verdict_step, delete_step in ((37.5, 30, 60), (12.8, 11, 21)):
        tr = Tracker.from_config(TrackerConfig(), PersistencyConfig())
        rng = np.random.default_rng(306)
        pose = Pose2D.identity()
        p_max = []
        for k in range(200):
            t = k / rate_hz
            spot = np.array([[8.0, 2.0]]) + rng.normal(0, 0.02, (3, 2))
            tr.step(t, [Segment(t, spot, np.arange(3), np.full(3, 0.9 if k == 0 else 0.1))], pose)
            if not tr.n_tracks:
                break
            p_max.append(float(tr._p_max[0]))
        s = tr.finish()
        assert len(s) == 1 and s[0].n_steps == delete_step, (rate_hz, s)
        assert not s[0].persistent
        assert p_max[verdict_step - 2] == 0.0 and p_max[verdict_step - 1] > 0.0, (rate_hz, p_max)


def test_early_burst_of_false_alarms_does_not_make_a_static_spot_persistent():
    """A static spot flagged dynamic in the first 12 scans of its track (a burst of false
    alarms), then rarely: with the verdict taken from age 0.23 s on (steps >= 10 at 37.5 Hz)
    the burst alone makes the track persistent; from 0.76 s (steps >= 30, the default) it does
    not. A walker flagged at 70 % of the scans is persistent either way."""
    seed = 305
    out = {}
    for min_scans, min_age_s in ((10, 0.23), (30, 0.76)):
        rng = np.random.default_rng(seed)
        # no speed condition on Y_k: the verdict rule alone (far clutter's centroid jitters fast)
        tr = Tracker.from_config(TrackerConfig(redetect_min_speed_mps=0.0), PersistencyConfig(min_age_s=min_age_s))
        pose = Pose2D.identity()
        for k in range(150):
            t = k / 37.5
            spot = np.array([[8.0, 2.0]]) + rng.normal(0, 0.03, (2, 2))
            walker = np.array([[6.0, -4.0 + 1.2 * t]]) + rng.normal(0, 0.03, (3, 2))
            f_spot = k < 12 or rng.random() < 0.1
            f_walk = k == 0 or rng.random() < 0.7
            segs = [Segment(t, walker, np.arange(3), np.full(3, 0.9 if f_walk else 0.3)),
                    Segment(t, spot, np.arange(10, 12), np.full(2, 0.9 if f_spot else 0.3))]
            tr.step(t, segs, pose)
        s = tr.finish()
        spot_tracks = [x for x in s if x.n_scans > 12 and x.max_speed_mps < 0.8]
        moving = [x for x in s if x.max_speed_mps > 0.8 and x.n_scans > 50]
        out[min_scans] = (any(x.persistent for x in spot_tracks), any(x.persistent for x in moving))
    assert out[10] == (True, True), out
    assert out[30] == (False, True), out


def test_static_spot_flagged_at_random_scans_never_becomes_persistent():
    """A static spot the motion detector flags at half the scans (a pole beside dropouts, mixed
    pixels): with the speed condition on Y_k its track stays unpersistent; without it, it
    becomes persistent. A target walking at 1.2 m/s flagged as often does become persistent."""
    seed = 304
    out = {}
    for v_min in (0.0, 0.3):
        rng = np.random.default_rng(seed)
        # the speed condition alone: the travel test (travel_min_m) would also end the spot's verdict
        tr = Tracker.from_config(TrackerConfig(redetect_min_speed_mps=v_min, travel_min_m=0.0), PersistencyConfig())
        pose = Pose2D.identity()
        for k in range(150):
            t = k / 37.5
            flag = rng.random() < 0.5
            spot = np.array([[8.0, 2.0]]) + rng.normal(0, 0.03, (2, 2))
            walker = np.array([[6.0, -4.0 + 1.2 * t]]) + rng.normal(0, 0.03, (3, 2))
            segs = [Segment(t, walker, np.arange(3), np.full(3, 0.9 if rng.random() < 0.5 or k == 0 else 0.3)),
                    Segment(t, spot, np.arange(10, 12), np.full(2, 0.9 if flag or k == 0 else 0.3))]
            tr.step(t, segs, pose)
        s = tr.finish()
        near_spot = [x for x in s if x.n_scans > 50 and x.max_speed_mps < 0.5]
        moving = [x for x in s if x.max_speed_mps > 0.8]
        out[v_min] = (any(x.persistent for x in near_spot), any(x.persistent for x in moving))
    assert out[0.0] == (True, True)
    assert out[0.3] == (False, True)


def test_batch_input_equals_list_input():
    from trackstamp.records import SegmentBatch

    scene = make_scene(n_targets=6, duration_s=3.0, seed=305)
    tr_a = Tracker.from_config(TrackerConfig(), PersistencyConfig())
    tr_b = Tracker.from_config(TrackerConfig(), PersistencyConfig())
    for s in scene.scans:
        oa = tr_a.step(s.stamp_s, s.segments, s.odom_T_base)
        ob = tr_b.step(s.stamp_s, SegmentBatch.from_segments(s.segments, s.stamp_s), s.odom_T_base)
        assert [(o.track_id, o.segment.n_points) for o in oa] == [(o.track_id, o.segment.n_points) for o in ob]
    assert len(tr_a.finish()) == len(tr_b.finish()) > 0


def _walkers(seed, p_flag, n_scans=225, rate=37.5):
    """A pedestrian walking straight away from the laser at 1.2 m/s (3 returns on its back)
    flagged dynamic at ``p_flag`` of the scans, and a static post 2 m to its side flagged as
    often (2 returns) in front of a wall that always returns (the post's place stays occupied)."""
    rng = np.random.default_rng(seed)
    pose = Pose2D.identity()
    for k in range(n_scans):
        t = k / rate
        walker = np.array([[5.0 + 1.2 * t, -0.1], [5.0 + 1.2 * t, 0.0], [5.0 + 1.2 * t, 0.1]])
        walker = walker + rng.normal(0, 0.02, walker.shape)
        post = np.array([[8.0, 2.0], [8.0, 2.1]]) + rng.normal(0, 0.02, (2, 2))
        flag_w = k == 0 or rng.random() < p_flag
        flag_p = k == 0 or rng.random() < p_flag
        segs = [Segment(t, walker, np.arange(3), np.full(3, 0.9 if flag_w else 0.3)),
                Segment(t, post, np.arange(10, 12), np.full(2, 0.9 if flag_p else 0.3))]
        yield t, segs, pose


@pytest.mark.parametrize("seed", [501, 502])
def test_walker_flagged_at_a_third_of_scans_stays_persistent(seed):
    """Y_k with the displacement evidence: a pedestrian the motion detector flags at only 35 %
    of the scans (walking straight away from the laser) is redetected by its own displacement
    from where it was 1 s ago, a place now seen empty, so its P(Persistent) stays high; without
    that evidence (the paper's B needs > 61 % redetections) it stays low. A static post flagged
    as often stays unpersistent either way: its centroid does not move."""
    out = {}
    for disp in (0.0, 0.5):
        cfg = TrackerConfig(redetect_displacement_m=disp, redetect_window_s=1.0, redetect_vacated_m=0.3,
                            delete_min_age_s=1.56, chain_redetect_all=False)  # chains: test_init_chains.py
        tr = Tracker.from_config(cfg, PersistencyConfig())
        p_walker = []
        for t, segs, pose in _walkers(seed, 0.35):
            obs = tr.step(t, segs, pose)
            p_walker += [o.persistency for o in obs if t > 2.0 and np.hypot(
                *(o.segment.centroid_base_m - [5.0 + 1.2 * t, 0.0])) < 0.5]
        s = tr.finish()
        moving = [x for x in s if x.max_speed_mps > 0.8 and x.n_scans > 50]
        post = [x for x in s if x.n_scans > 20 and x.max_speed_mps < 0.8]
        out[disp] = (np.mean(np.array(p_walker) >= 0.5), any(x.persistent for x in moving),
                     any(x.persistent for x in post))
    assert out[0.5][0] > 0.9 and out[0.5][1], out
    assert out[0.0][0] < 0.5, out
    assert not out[0.5][2] and not out[0.0][2], out


def test_vacated_spots():
    from trackstamp.tracking.chains import vacated

    pts = np.array([[5.0, 0.0], [5.0, 0.1], [3.0, 2.0]])
    spots = np.array([[5.05, 0.05],   # a return within 0.3 m: occupied
                      [8.0, -3.0],    # nothing near, nothing in front: empty
                      [6.0, 4.0]])    # behind the return at (3, 2) on the same bearing: hidden
    np.testing.assert_array_equal(vacated(spots, pts, 0.3), [False, True, False])
    assert vacated(spots, np.zeros((0, 2)), 0.3).all()


def test_split_claimed_partitions_by_nearest_track():
    from trackstamp.records import SegmentBatch
    from trackstamp.tracking.measurements import split_claimed

    a = np.array([[5.0, -0.3], [5.0, -0.2], [5.0, 0.2], [5.0, 0.3]])  # two people, one segment
    far = np.array([[9.0, 4.0], [9.0, 4.1]])
    batch = SegmentBatch.from_segments([Segment(0.0, a, np.arange(4), np.full(4, 0.9)),
                                        Segment(0.0, far, np.arange(20, 22), np.full(2, 0.1))], 0.0)
    out = split_claimed(batch, np.array([[5.1, -0.25], [5.1, 0.25], [20.0, 0.0]]), 0.3)
    assert len(out) == 3
    np.testing.assert_array_equal(out.counts, [2, 2, 2])
    np.testing.assert_allclose(out.segment(0).centroid_base_m, [5.0, -0.25])
    np.testing.assert_allclose(out.segment(1).centroid_base_m, [5.0, 0.25])
    # one claiming track: unchanged
    assert split_claimed(batch, np.array([[5.1, -0.25], [20.0, 0.0]]), 0.3) is batch


def _track_counts_on_walkers(cfg: TrackerConfig, seed: int, scene) -> list[int]:
    """Tracks within 0.2 m of each walker after 6 s (225 scans at 37.5 Hz) of walkers moving
    along x at 1.2 m/s from x = 6 m. ``scene(k, t_s, x_m, rng)`` gives the scan's segments as
    (returns (N, 2), beam indices (N,)) and the walkers' y (W,) at that scan."""
    rng = np.random.default_rng(seed)
    tr = Tracker.from_config(cfg, PersistencyConfig())
    for k in range(225):
        t = k / 37.5
        x = 6.0 + 1.2 * t
        parts, ys = scene(k, t, x, rng)
        tr.step(t, [Segment(t, p, i, np.full(len(p), 0.9)) for p, i in parts], Pose2D.identity())
    pos, _ = tr.state_estimates()
    return [int((np.hypot(pos[:, 0] - x, pos[:, 1] - y) < 0.2).sum()) for y in ys]


@pytest.mark.parametrize("seed", [601, 602])
def test_two_pedestrians_walking_abreast_tracked_as_two_with_split(seed):
    """Two pedestrians walking away from the laser close in and then walk abreast 0.55 m apart:
    their returns make one segment. With ``split_margin_m`` the measurement is split by nearest
    track and both tracks live on, each on its own person; without it one track is left for
    the two (or both sit on the merged centroid between them)."""
    def scene(k, t, x, rng):
        y_b = max(0.55, 2.0 - 0.8 * t)
        legs = np.array([-0.15, 0.0, 0.15])
        a = np.column_stack([np.full(3, x), legs]) + rng.normal(0, 0.02, (3, 2))
        b = np.column_stack([np.full(3, x), y_b + legs]) + rng.normal(0, 0.02, (3, 2))
        pts = np.concatenate([a, b])
        cut = np.flatnonzero(np.diff(pts[:, 1]) > 0.3) + 1  # 0.3 m single linkage
        return list(zip(np.split(pts, cut), np.split(np.arange(6), cut), strict=True)), (0.0, y_b)

    out = {margin: _track_counts_on_walkers(TrackerConfig(split_margin_m=margin, duplicate_m=0.3, pair_span_m=0.0),
                                           seed, scene)
           for margin in (0.0, 0.3)}
    assert out[0.3] == [1, 1], out
    assert out[0.0] != [1, 1], out


def test_group_lag_joins_legs_around_a_background_return():
    """A beam between a pedestrian's legs hits the wall behind: in beam order leg, background,
    leg. Consecutive grouping keeps the legs apart; ``lag=2`` joins them (and only them)."""
    from trackstamp.records import SegmentBatch
    from trackstamp.tracking.measurements import group_batch

    rng = np.random.default_rng(701)
    leg1 = np.array([[17.0, 0.0], [17.0, 0.15]]) + rng.normal(0, 0.01, (2, 2))
    wall = np.array([[25.0, 0.35]])
    leg2 = np.array([[17.4, 0.45], [17.4, 0.6]]) + rng.normal(0, 0.01, (2, 2))
    far = np.array([[10.0, 5.0], [10.0, 5.1]])
    segs = [Segment(0.0, leg1, np.array([100, 101]), np.full(2, 0.9)),
            Segment(0.0, wall, np.array([102]), np.full(1, 0.1)),
            Segment(0.0, leg2, np.array([103, 104]), np.full(2, 0.9)),
            Segment(0.0, far, np.array([150, 151]), np.full(2, 0.1))]
    batch = SegmentBatch.from_segments(segs, 0.0)
    np.testing.assert_array_equal(group_batch(batch, 0.8).counts, [2, 1, 2, 2])
    out = group_batch(batch, 0.8, lag=2)
    np.testing.assert_array_equal(out.counts, [4, 1, 2])
    np.testing.assert_array_equal(out.segment(0).beam_indices, [100, 101, 103, 104])
    np.testing.assert_array_equal(out.segment(1).beam_indices, [102])
    # lag 2 on segments that are all far apart changes nothing
    spread = SegmentBatch.from_segments([Segment(0.0, leg1, np.array([100, 101]), np.full(2, 0.9)),
                                         Segment(0.0, far, np.array([150, 151]), np.full(2, 0.1))], 0.0)
    np.testing.assert_array_equal(group_batch(spread, 0.8, lag=3).counts, [2, 2])


def test_shadowed_rule():
    from trackstamp.tracking.deleter import PersistencyDeleter

    d = PersistencyDeleter(shadow_m=1.0)
    pos = np.array([[0.0, 0.0], [0.6, 0.0], [5.0, 0.0], [5.5, 0.0]])
    t0 = np.array([0.0, 1.0, 2.0, 2.5])
    est = np.array([True, False, False, False])
    # track 1: young, never persistent, 0.6 m from established track 0; 3 is near 2, which is
    # not established
    np.testing.assert_array_equal(d.shadowed(pos, t0, est), [False, True, False, False])
    assert not PersistencyDeleter().shadowed(pos, t0, est).any()


def _striding_walker(seed, n_scans=225, rate=37.5):
    """A pedestrian 15 m away crossing the beams at 1.3 m/s whose two legs (2 returns each,
    flagged dynamic at 80 % of the scans) are apart along the beam by 0 to 0.9 m as it strides;
    the beam between them hits a wall 25 m away, so in beam order: near leg, wall, far leg."""
    rng = np.random.default_rng(seed)
    pose = Pose2D.identity()
    for k in range(n_scans):
        t = k / rate
        y = -2.0 + 1.3 * t
        sep = 0.9 * abs(np.sin(np.pi * 0.9 * t))
        b = np.arctan2(y, 15.0)
        u = np.array([np.cos(b), np.sin(b)])
        n = np.array([-u[1], u[0]])
        c = 15.0 / np.cos(b) * u
        near = c - sep / 2 * u + np.outer([-0.06, 0.06], n) + rng.normal(0, 0.02, (2, 2))
        far = c + sep / 2 * u + np.outer([0.14, 0.26], n) + rng.normal(0, 0.02, (2, 2))
        wall = 25.0 / np.cos(b) * u + 0.1 * n
        flag = rng.random(2) < 0.8
        segs = [Segment(t, near, np.array([100, 101]), np.full(2, 0.9 if flag[0] else 0.3)),
                Segment(t, wall[None], np.array([102]), np.full(1, 0.05)),
                Segment(t, far, np.array([103, 104]), np.full(2, 0.9 if flag[1] else 0.3))]
        yield t, segs, pose


@pytest.mark.parametrize("seed", [801, 802])
def test_striding_walker_with_legs_as_two_segments_gets_one_track(seed):
    """The far leg, not next to the near one in beam order, was a second measurement and
    started a second track that became persistent (a false track on a moving object); grouping
    over a few segments (``group_lag``, opt-in) makes the legs one measurement: exactly one
    track."""
    out = {}
    for lag in (1, 3):
        # numpy's stream (fast_predict off): written against it; over tracker seeds 0-5 the property holds in
        # 10 of 12 runs with it, 9 of 12 with the fused prediction's (session 11)
        # and 0.25 m for every track (helper DATMO: with centroid_noise the property holds in 8 of 12 of those runs)
        tr = Tracker.from_config(TrackerConfig(group_lag=lag, fast_predict=False, centroid_noise=False,
                                               pair_span_m=0.0),
                                 PersistencyConfig())
        for t, segs, pose in _striding_walker(seed):
            tr.step(t, segs, pose)
        out[lag] = [(s.n_scans, s.persistent) for s in tr.finish()]
    assert len(out[3]) == 1 and out[3][0][1] and out[3][0][0] > 200, out
    assert sum(p for _, p in out[1]) >= 2, out  # the failure it fixes


def test_kth_largest_threshold_by_counts_equals_sorting():
    """The counting rule of the redetection test equals thresholding the sorted k-th largest
    (NaNs sorting above numbers), on random segments with ties at the threshold and NaNs."""
    from trackstamp.tracking.measurements import kth_largest_at_least, kth_largest_per_segment
    rng = np.random.default_rng(21)
    for trial in range(500):
        counts = rng.integers(1, 8, int(rng.integers(1, 15)))
        bounds = np.concatenate([[0], np.cumsum(counts)])
        v = rng.choice([0.0, 0.3, 0.6, 0.7, 1.0], bounds[-1])
        if trial % 2:
            v[rng.random(v.size) < 0.2] = np.nan
        k, thr = int(rng.integers(1, 6)), float(rng.choice([0.6, 0.65]))
        with np.errstate(invalid="ignore"):
            want = kth_largest_per_segment(v, bounds, k) >= thr
        assert np.array_equal(kth_largest_at_least(v, bounds, k, thr), want)


def _car_along_itself(seed, n_scans=150, rate=37.5):
    """A car's 4 m side 12 m away, driving along itself at 5 m/s: the motion detector flags only
    its front end (5 of 30 returns at P 0.9, the rest at 0.3: mean 0.4, 3rd largest 0.9)."""
    rng = np.random.default_rng(seed)
    pose = Pose2D.identity()
    for k in range(n_scans):
        t = k / rate
        x = np.linspace(-2.0, 2.0, 30) + 5.0 * t - 5.0
        pts = np.column_stack([x, np.full(30, 12.0)]) + rng.normal(0, 0.02, (30, 2))
        p = np.full(30, 0.3)
        p[-5:] = 0.9
        yield t, [Segment(t, pts, np.arange(30), p)], pose


@pytest.mark.parametrize("seed", [901, 902])
def test_car_flagged_at_its_front_only_starts_a_track_with_init_rule_dynamic(seed):
    """The Redetected rule calls the car dynamic (3rd largest P >= 0.7), the initiator's mean
    rule (mean P >= 0.6) does not: with ``init_rule_dynamic`` the car gets one track that ends
    persistent, without it none ever starts."""
    out = {}
    for on in (False, True):
        tr = Tracker.from_config(TrackerConfig(init_rule_dynamic=on), PersistencyConfig())
        for t, segs, pose in _car_along_itself(seed):
            tr.step(t, segs, pose)
        out[on] = [(s.n_scans, s.persistent) for s in tr.finish()]
    assert out[False] == [], out
    assert len(out[True]) == 1 and out[True][0][1] and out[True][0][0] > 140, out


@pytest.mark.parametrize("seed", [911, 912])
def test_second_walker_abreast_gets_a_track_with_centre_exclusion(seed):
    """Two pedestrians walk away from the laser 0.55 m apart, each its own segment (a beam
    between them hits the wall behind). The return rule (any return within 0.8 m + extent of a
    track's mean) never lets the second one start a track; the centre rule (``init_centre_
    exclusion_m``: centroid within 0.4 m of a small updated track's mean) gives each its own."""
    out = {}
    for centre in (0.0, 0.4):
        rng = np.random.default_rng(seed)
        # numpy's stream (fast_predict off): over tracker seeds 0-5, 9 of 12 runs pass with it, 8 of 12 with the
        # fused prediction's (session 11)
        tr = Tracker.from_config(TrackerConfig(init_centre_exclusion_m=centre, init_explained_beta=0.5,
                                               fast_predict=False), PersistencyConfig())
        pose = Pose2D.identity()
        for k in range(150):
            t = k / 37.5
            x = 6.0 + 1.2 * t
            legs = np.array([-0.1, 0.0, 0.1])
            a = np.column_stack([np.full(3, x), legs]) + rng.normal(0, 0.02, (3, 2))
            b = np.column_stack([np.full(3, x), 0.55 + legs]) + rng.normal(0, 0.02, (3, 2))
            wall = np.array([[25.0, 0.55 * 25.0 / x / 2]])
            segs = [Segment(t, a, np.arange(3), np.full(3, 0.9)), Segment(t, wall, np.array([3]), np.full(1, 0.1)),
                    Segment(t, b, np.arange(4, 7), np.full(3, 0.9))]
            tr.step(t, segs, pose)
        pos, _ = tr.state_estimates()
        out[centre] = [int((np.hypot(pos[:, 0] - x, pos[:, 1] - y) < 0.2).sum()) for y in (0.0, 0.55)]
    assert out[0.4] == [1, 1], out
    assert out[0.0] != [1, 1], out


def test_centre_exclusion_keeps_a_walkers_second_leg_and_a_cars_far_side_out():
    """The centre rule still excludes a segment whose centroid lies within
    ``centre_exclusion_m`` of a small updated track (a walker's second leg), a segment that
    updated a track, and anything near a large track by the return rule (a car's far side)."""
    from trackstamp.tracking.initiator import DynamicSegmentInitiator

    init = DynamicSegmentInitiator(centre_exclusion_m=0.4, centre_max_extent_m=0.4, explained_beta=0.5)
    pts = [np.array([[5.0, 0.0], [5.0, 0.1]]),    # 0: updated the walker's track
           np.array([[5.2, 0.25], [5.2, 0.3]]),   # 1: its second leg, centroid 0.29 m from the mean
           np.array([[5.0, 0.6], [5.0, 0.7]]),    # 2: a second walker, 0.6 m from the mean
           np.array([[12.0, 3.0], [12.2, 3.0]]),  # 3: 1.6 m from the car's mean: its far side
           np.array([[20.0, 0.0], [20.0, 0.1]])]  # 4: alone
    cen = np.array([p.mean(axis=0) for p in pts])
    n = np.full(5, 2)
    track_pos = np.array([[5.05, 0.1], [10.5, 3.0]])
    ext = np.array([0.2, 2.0])
    args = (cen, np.full(5, 0.9), n, np.zeros(5), track_pos, ext, pts)
    taken = np.array([True, False, False, False, False])
    np.testing.assert_array_equal(init.select(*args, taken=taken, track_updated=np.array([True, True])), [2, 4])
    # without the centre rule the second walker is excluded too (and the taken segment by the return rule)
    np.testing.assert_array_equal(DynamicSegmentInitiator(explained_beta=0.5).select(*args), [4])


def test_peel_claimed_peels_the_part_a_small_track_cannot_explain():
    """A measurement holding two walkers abreast, claimed by the first one's (small) track:
    the returns farther than ``peel_m`` from its mean are peeled off as a block of their own;
    a large track (a car) keeps its whole measurement; two claiming tracks partition it."""
    from trackstamp.records import SegmentBatch
    from trackstamp.tracking.measurements import peel_claimed

    two = np.array([[5.0, -0.1], [5.0, 0.0], [5.0, 0.1], [5.0, 0.45], [5.0, 0.55], [5.0, 0.65]])
    car = np.array([[10.0, 3.0], [10.5, 3.0], [11.0, 3.0], [11.5, 3.0], [12.0, 3.0]])
    batch = SegmentBatch.from_segments([Segment(0.0, two, np.arange(6), np.full(6, 0.9)),
                                        Segment(0.0, car, np.arange(10, 15), np.full(5, 0.9))], 0.0)
    tracks = np.array([[5.05, 0.0], [10.2, 3.0]])
    out, peeled = peel_claimed(batch, tracks, np.array([True, False]), 0.35)
    np.testing.assert_array_equal(out.counts, [3, 3, 5])
    np.testing.assert_array_equal(peeled, [False, True, False])
    np.testing.assert_allclose(out.segment(1).centroid_base_m, [5.0, 0.55])
    # the car's track treated as small: its far returns would be peeled too; as large, not
    out2, peeled2 = peel_claimed(batch, tracks, np.array([True, True]), 0.35)
    assert peeled2.sum() == 2
    # a remainder of fewer than min_points returns stays with its track
    _, p3 = peel_claimed(batch, tracks, np.array([True, False]), 0.35, min_points=4)
    assert not p3.any()
    # a second track on the second walker: partitioned by nearest track, nothing peeled
    out4, p4 = peel_claimed(batch, np.array([[5.05, 0.0], [5.05, 0.55], [10.2, 3.0]]),
                            np.array([True, True, False]), 0.35)
    np.testing.assert_array_equal(out4.counts, [3, 3, 5])
    assert not p4.any()
    # no track near: unchanged
    b5, p5 = peel_claimed(batch, np.array([[30.0, 0.0]]), np.array([True]), 0.35)
    assert b5 is batch and not p5.any()


@pytest.mark.parametrize("seed", [931, 932])
def test_second_walker_abreast_in_one_segment_gets_a_track_with_peel(seed):
    """A walker is tracked alone; a second one joins it and walks 0.55 m abreast, their returns
    one segment. Without peeling the second never gets a track; with ``peel_m`` its returns are
    peeled off the first one's measurement and start its own track, and both live on."""
    def scene(k, t, x, rng):
        legs = np.array([-0.1, 0.0, 0.1])
        pts = np.column_stack([np.full(3, x), legs]) + rng.normal(0, 0.02, (3, 2))
        if k >= 60:  # the second walker appears beside the first, one segment with it
            b = np.column_stack([np.full(3, x), 0.55 + legs]) + rng.normal(0, 0.02, (3, 2))
            pts = np.concatenate([pts, b])
        return [(pts, np.arange(len(pts)))], (0.0, 0.55)

    out = {peel: _track_counts_on_walkers(TrackerConfig(peel_m=peel, duplicate_m=0.35, pair_span_m=0.0), seed, scene)
           for peel in (0.0, 0.4)}
    assert out[0.4] == [1, 1], out
    assert out[0.0] != [1, 1], out
