"""Lost-track revival (``tracker.revive_s``): a walker back from behind an occluder keeps its track."""

import numpy as np
import pytest

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, Segment
from trackstamp.tracking.tracker import Tracker

RATE_HZ = 37.5


def _occluded_walker(seed, n_scans=225):
    """A walker 10 m ahead crossing the laser's view at 1.3 m/s (y = -4 + 1.3 t), hidden for
    1.5 s (|y| < 1 m: behind a tree) and flagged dynamic at 90 % of the scans before and 45 %
    after (a re-acquired walker: the motion detector saw no free space behind the tree), and a
    second walker that appears at t = 3 s, 7 m from where the first is hidden, flagged at 90 %."""
    rng = np.random.default_rng(seed)
    pose = Pose2D.identity()
    for k in range(n_scans):
        t = k / RATE_HZ
        segs = []
        y = -4.0 + 1.3 * t
        if abs(y) >= 1.0:
            flag = rng.random() < (0.9 if y < 0 else 0.45)
            pts = np.array([[10.0, y - 0.1], [10.0, y], [10.0, y + 0.1]]) + rng.normal(0, 0.02, (3, 2))
            segs.append(Segment(t, pts, np.arange(3), np.full(3, 0.9 if flag else 0.3)))
        if t >= 3.0:
            y2 = -7.0 + 1.3 * (t - 3.0)
            pts = np.array([[12.0, y2 - 0.1], [12.0, y2], [12.0, y2 + 0.1]]) + rng.normal(0, 0.02, (3, 2))
            flag = rng.random() < 0.9
            segs.append(Segment(t, pts, np.arange(20, 23), np.full(3, 0.9 if flag else 0.3)))
        yield t, segs, pose


def _run(seed, revive_s):
    # chain Redetected off: with it the re-acquired walker confirms by its steady motion alone
    tr = Tracker.from_config(TrackerConfig(revive_s=revive_s, random_state=seed, chain_redetect_all=False),
                             PersistencyConfig())
    first, second = set(), set()
    for t, segs, pose in _occluded_walker(seed):
        for o in tr.step(t, segs, pose):
            c = o.segment.centroid_base_m
            (first if abs(c[0] - 10.0) < 0.5 else second).add(o.track_id)
    pers = {s.track_id: s.persistent for s in tr.finish()}
    return first, second, pers


@pytest.mark.parametrize("seed", [701, 702, 703])
def test_walker_back_from_behind_an_occluder_keeps_its_track_with_revive(seed):
    """Without revival the walker's second half is a new track that does not confirm (flagged
    at 45 %, below the 61 % the paper's B needs), so its scans are misses and its id changes;
    with ``revive_s`` the first track takes it back: one id, persistent. The second walker,
    7 m away from the lost track, starts its own track."""
    first, second, pers = _run(seed, 0.0)
    assert len(first) >= 2 and not all(pers[i] for i in first), (first, pers)
    first, second, pers = _run(seed, 3.0)
    assert len(first) == 1 and pers[next(iter(first))], (first, pers)
    assert second and not (second & first), (first, second)
    assert any(pers[i] for i in second), (second, pers)


def test_revive_off_is_the_default_and_lost_tracks_end_after_revive_s():
    """Default off; with ``revive_s`` a lost track ends once missed for max_missed_s + revive_s
    (no segment within its gate), and a lost track neither blocks nor duplicates new tracks."""
    assert TrackerConfig().revive_s == 0.0
    tr = Tracker.from_config(TrackerConfig(revive_s=1.0), PersistencyConfig())
    rng = np.random.default_rng(7)
    for k in range(150):  # a walker seen for 4 s, then gone
        t = k / RATE_HZ
        pts = np.array([[8.0, -3.0 + 1.2 * t], [8.0, -2.9 + 1.2 * t]]) + rng.normal(0, 0.02, (2, 2))
        tr.step(t, [Segment(t, pts, np.arange(2), np.full(2, 0.9))], Pose2D.identity())
    assert tr.n_tracks == 1 and tr.tracks[0].persistent
    t_last = 149 / RATE_HZ
    for k in range(1, 80):  # 2.1 s of nothing: lost after 1 s, ended after 2 s
        t = t_last + k / RATE_HZ
        tr.step(t, [], Pose2D.identity())
        if t - t_last < 1.9:
            assert tr.n_tracks == 1, t - t_last
    assert tr.n_tracks == 0 and len(tr.finished_tracks()) == 1
