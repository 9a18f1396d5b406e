"""A new track's measurements from before its birth (tracking/backfill.py, ``Tracker.last_backfilled``)."""

import numpy as np
import pandas as pd
import pytest

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, Segment, SegmentBatch
from trackstamp.tracking.backfill import PreBirthBackfill
from trackstamp.tracking.synthetic import box_distance_m, make_scene
from trackstamp.tracking.tracker import Tracker

RATE_HZ = 37.5


def _batch(stamp, centroids):
    """One measurement of three returns around each centroid (base_link = odom here)."""
    c = np.asarray(centroids, dtype=np.float64).reshape(-1, 2)
    pts = np.repeat(c, 3, axis=0) + np.tile([[-0.05, 0.0], [0.0, 0.0], [0.05, 0.0]], (len(c), 1))
    n = pts.shape[0]
    return SegmentBatch(stamp, pts, np.arange(n), np.full(n, 0.5), np.arange(0, n + 1, 3)), c


def _feed(bf, scans):
    """scans: (stamp, centroids (M, 2), {measurement index: track id}) -> every returned row."""
    out = []
    for stamp, cents, owners in scans:
        batch, c = _batch(stamp, cents)
        seg = np.array(list(owners), dtype=np.int64)
        ids = np.array([owners[j] for j in owners], dtype=np.int64)
        out.extend(bf.push(stamp, batch, Pose2D.identity(), c, ids, seg))
    return out


def _walker(t, t_birth=2.0):
    return np.array([5.0 + 1.2 * (t - t_birth), 3.0 + 0.4 * (t - t_birth)])


@pytest.mark.parametrize("bush, taken", [(True, False), (False, True)])
def test_walks_back_along_the_line_past_a_bush_and_what_others_took(bush, taken):
    """A walker's measurements before its birth are found scan by scan back to ``back_s``: a
    bush 0.35 m beside its path, farther from the line than the walker's own measurement, is
    never chosen; a measurement another track took is never taken (the walk goes on past it)."""
    rng = np.random.default_rng(7)
    print("seed 7")
    bf = PreBirthBackfill(back_s=1.5, fit_s=0.6, gate_m=0.5, max_missed=8)
    stamps = np.arange(0, 120) / RATE_HZ
    t_birth = stamps[75]
    blob = _walker(stamps[55], t_birth) + [0.0, 0.35]
    scans, walker = [], {}
    for k, t in enumerate(stamps):
        w = _walker(t, t_birth) + rng.normal(0, 0.02, 2)
        owners = {}
        if t >= t_birth:
            owners[0] = 5  # track 5 is born at t_birth on the walker
        if taken and k % 10 == 0 and t < t_birth:
            owners[0] = 2  # another track took the walker's measurement at these scans
        scans.append((t, [w, blob] if bush else [w], owners))
        walker[round(t * 1e6)] = (k, w)
    rows = _feed(bf, scans)
    assert rows and all(r.track_id == 5 for r in rows)
    st = np.array([r.stamp_s for r in rows])
    assert np.all(np.diff(st) > 0) and st.max() < t_birth and t_birth - st.min() <= 1.5 + 1e-9
    for r in rows:
        k, w = walker[round(r.stamp_s * 1e6)]
        assert np.hypot(*(r.segment.points_base_m.mean(axis=0) - w)) < 1e-9, k  # the walker's
    kept = sorted(walker[round(s * 1e6)][0] for s in st)
    want = [k for k, t in enumerate(stamps) if t < t_birth and t_birth - t <= 1.5 + 1e-9 and not (taken and k % 10 == 0)]
    assert kept == want


def test_the_walk_ends_after_max_missed_scans_without_a_measurement():
    bf = PreBirthBackfill(back_s=2.0, fit_s=0.6, gate_m=0.5, max_missed=4)
    stamps = np.arange(0, 110) / RATE_HZ
    t_birth = stamps[80]
    scans = []
    for k, t in enumerate(stamps):
        gone = 60 <= k < 66  # six scans without the walker (occluded)
        cents = [] if gone else [_walker(t, t_birth)]
        scans.append((t, cents, {0: 9} if t >= t_birth else {}))
    rows = _feed(bf, scans)
    st = np.array([r.stamp_s for r in rows])
    assert st.size == 80 - 66 and st.min() == pytest.approx(stamps[66])


def test_no_fit_no_rows_and_the_ring_reaches_back_at_a_high_rate():
    """A track updated fewer than 4 times in its first fit_s gets nothing; at 100 Hz (past the
    ring's first 128 slots) the walk still reaches back_s."""
    bf = PreBirthBackfill(back_s=2.0, fit_s=0.6)
    stamps = np.arange(0, 400) / 100.0
    t_birth = stamps[300]
    scans = []
    for t in stamps:
        own = {}
        if t >= t_birth:
            own[0] = 3
            if t < t_birth + 0.03:  # track 4: three updates only, on a second walker
                own[1] = 4
        scans.append((t, [_walker(t, t_birth), _walker(t, t_birth) + [0.0, 3.0]], own))
    rows = _feed(bf, scans)
    assert {r.track_id for r in rows} == {3}
    st = np.array([r.stamp_s for r in rows])
    assert t_birth - st.min() == pytest.approx(2.0, abs=0.011) and st.size == 200


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="PreBirthBackfill"):
        PreBirthBackfill(back_s=0.0)


def _late_scene(seed):
    """A walker and a bike whose segments the motion detector does not flag for their first
    1.2 s (far, slow to show): their tracks are born late."""
    trajs = [dict(label="pedestrian", xy0=(9.0, -6.0), vel=(0.2, 1.3)),
             dict(label="bike", xy0=(16.0, 8.0), vel=(0.0, -4.0))]
    scene = make_scene(duration_s=5.0, seed=seed, trajectories=trajs, n_bushes=1, n_noisy_bushes=0)
    scans = []
    for s in scene.scans:
        segs = s.segments
        if s.stamp_s < 1.2:
            segs = [Segment(g.stamp_s, g.points_base_m, g.beam_indices, np.zeros_like(g.p_dynamic)) for g in segs]
        scans.append((s.stamp_s, segs, s.odom_T_base))
    return scene, scans


def _stream(scans, **over):
    tr = Tracker.from_config(TrackerConfig(**over), PersistencyConfig())
    own, back = [], []
    for stamp, segs, pose in scans:
        own.extend((o.stamp_s, o.track_id, *o.segment.points_base_m.mean(axis=0)) for o in tr.step(stamp, segs, pose))
        back.extend((o.stamp_s, o.track_id, *o.segment.points_base_m.mean(axis=0)) for o in tr.last_backfilled)
    cols = ["t_s", "track_id", "x_m", "y_m"]
    return pd.DataFrame(own, columns=cols), pd.DataFrame(back, columns=cols), tr.finish()


@pytest.mark.parametrize("seed", [11, 12])
def test_tracker_backfills_late_births_without_changing_its_own_observations(seed):
    scene, scans = _late_scene(seed)
    own_off, back_off, _ = _stream(scans, backfill_s=0.0)
    own, back, summaries = _stream(scans)
    pd.testing.assert_frame_equal(own, own_off)  # the filter, HMM and verdicts see nothing of it
    assert back_off.empty and not back.empty
    birth = {s.track_id: s.t_start_s for s in summaries}
    assert (back["t_s"].to_numpy() < back["track_id"].map(birth).to_numpy()).all()
    assert not back.duplicated(["t_s", "track_id"]).any()
    # the persistent tracks' backfilled rows lie on a target's box (the scene's truth at that
    # stamp; the others' may be a wall's: those tracks are clutter)
    gt = scene.groundtruth
    pers = [s.track_id for s in summaries if s.persistent]
    mine = back[back.track_id.isin(pers)]
    d = [box_distance_m(np.array([r.x_m]), np.array([r.y_m]), gt[gt.t_s == r.t_s]).min() for r in mine.itertuples()]
    assert len(pers) == 2 and np.max(d) < 0.3, (seed, pers, np.max(d))
    # they cover most of the first 1.2 s of both targets, which no observation covered before
    early = gt[gt.t_s < 1.2]
    assert own.t_s.min() >= 1.2 and len(mine[mine.t_s < 1.2]) >= 0.7 * len(early), (len(mine), len(early))
