"""Session-14 tracker option ``pair_inherit_persistency`` (helper PAIR2): a track started on a cut
run of :func:`~trackstamp.tracking.tracker.split_pairs` takes its established parent's P maximum
once it has had ``pair_inherit_min_redetected`` Redetected observations of its own within the
persistency's ``min_age_s``; a run that does not move (a pole beside a walker) earns nothing."""

import numpy as np

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, SegmentBatch
from trackstamp.tracking.tracker import Tracker

_DT = 1 / 37.5


def _batch(blocks, stamp):
    """A SegmentBatch of (points (N, 2), P(dynamic)) blocks, beams in order."""
    pts = np.concatenate([b[0] for b in blocks])
    pdyn = np.concatenate([np.full(len(b[0]), b[1]) for b in blocks])
    bounds = np.concatenate([[0], np.cumsum([len(b[0]) for b in blocks])])
    return SegmentBatch(stamp, pts, np.arange(len(pts)), pdyn, bounds)


def _walker(x, y, n=6):
    return np.column_stack([np.full(n, x), np.linspace(-0.15, 0.15, n) + y])


def _tracker(inherit, k=4, **over):
    cfg = TrackerConfig(pair_span_m=0.55, pair_inherit_persistency=inherit, pair_inherit_min_redetected=k,
                        random_state=3, **over)
    return Tracker.from_config(cfg, PersistencyConfig())


def _pair_run(inherit, flagged_scans=10_000, k=4, **over):
    """Two walkers 0.55 m abreast at 1.2 m/s 8 m ahead: the first alone for 2 s (its track is
    established), then the second joins abreast (one measurement, cut), its returns flagged
    dynamic (0.9) for ``flagged_scans`` scans, static (0.1) after. Per scan {id: P maximum} of
    the tracks younger than min_age_s; the summaries; per track its observations' centroid y."""
    tr = _tracker(inherit, k, **over)
    pose, young, ys = Pose2D(0.0, 0.0, 0.0), [], {}
    for k in range(150):
        t = k * _DT
        x = 8.0 + 1.2 * t
        blocks = [(_walker(x, -0.275), 0.9)]
        if k >= 75:
            blocks.append((_walker(x, 0.275), 0.9 if k - 75 < flagged_scans else 0.1))
        for o in tr.step(t, _batch(blocks, t), pose):
            ys.setdefault(o.track_id, []).append(float(o.segment.points_base_m[:, 1].mean()))
        age = t - tr._t_start
        young.append({int(i): float(p) for i, p, a in zip(tr._ids, tr._p_max, age, strict=True) if 0 < a < 0.76})
    return young, tr.finish(), ys


def _heirs_best(young):
    heirs = [d for d in young if d]
    assert heirs, "no track started on the cut run"
    return max(max(d.values()) for d in heirs)


def test_second_walker_of_a_pair_takes_the_established_pair_track_s_verdict_before_its_age():
    """On: a track started on the second walker's run (its first observation that walker's
    returns, y ~ +0.275) holds its parent's P maximum (>= the threshold) while still younger than
    min_age_s, and ends persistent; off none has any P maximum there (0 before that age)."""
    young_off, summaries_off, _ = _pair_run(False)
    assert _heirs_best(young_off) == 0.0
    young, summaries, ys = _pair_run(True)
    assert _heirs_best(young) >= 0.5
    heirs = {i for d in young for i, p in d.items() if p >= 0.5}
    by_id = {s.track_id: s for s in summaries}
    for tid in heirs:
        assert abs(ys[tid][0] - 0.275) < 0.02
        assert by_id[tid].persistent
    assert sum(s.persistent for s in summaries) > sum(s.persistent for s in summaries_off)


def test_a_run_that_does_not_show_motion_itself_earns_no_inherited_verdict():
    """The second walker flagged dynamic in its first 2 scans only (enough to start its track),
    static after, so the measurements it shares with the first one are not dynamic either (mean
    0.5; the k-th largest rule off): with fewer than pair_inherit_min_redetected Redetected no
    track younger than min_age_s takes the parent's P maximum; with the count at 2 one does."""
    young, _, _ = _pair_run(True, flagged_scans=2, redetect_kth_p_dynamic=1.0)
    assert _heirs_best(young) == 0.0
    young, _, _ = _pair_run(True, flagged_scans=2, k=2, redetect_kth_p_dynamic=1.0)
    assert _heirs_best(young) >= 0.5


def test_split_pairs_cuts_only_runs_abreast_of_a_moving_claiming_track():
    """The same block (two runs of 6 returns, centroids 0.55 m apart along y) claimed by a track
    at its centroid: cut when the track moves along x (the runs abreast of it) or slower than
    dir_min_speed_mps; kept when it moves along y (one walker's legs apart in mid-stride, seen
    from the side), or at 45 degrees with max_cos 0.7 (|cos| 0.71)."""
    from trackstamp.tracking.tracker import split_pairs

    ys = np.concatenate([np.linspace(-0.15, 0.15, 6) - 0.275, np.linspace(-0.15, 0.15, 6) + 0.275])
    batch = _batch([(np.column_stack([np.full(12, 8.0), ys]), 0.9)], 0.0)
    cut = dict(claim_m=0.5, min_span_m=0.55, max_span_m=1.2, min_sep_m=0.4, part_max_span_m=0.6, max_cos=0.7,
               dir_min_speed_mps=0.5)
    pos, ok = np.array([[8.0, 0.0]]), np.array([True])
    for vel, n_blocks in (([1.2, 0.0], 2), ([0.3, 0.3], 2), ([0.0, 1.2], 1), ([0.85, 0.85], 1), ([0.0, -1.2], 1)):
        out, _ = split_pairs(batch, pos, ok, track_vel_base_mps=np.array([vel]), **cut)
        assert len(out) == n_blocks, (vel, len(out))
    out, _ = split_pairs(batch, pos, ok, **{**cut, "max_cos": 1.0}, track_vel_base_mps=np.array([[0.0, 1.2]]))
    assert len(out) == 2  # not checked
