"""Identity hand-over (``tracker.handover_s``, ``tracking/handover.py``): one object, one id."""

import numpy as np
import pytest

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, Segment
from trackstamp.tracking.handover import IdentityHandover
from trackstamp.tracking.tracker import Tracker

RATE_HZ = 37.5


def _walker_pts(rng, x, y):
    return np.array([[x, y - 0.1], [x, y], [x, y + 0.1]]) + rng.normal(0, 0.02, (3, 2))


def _scene(seed, back: bool, n_scans=260):
    """A walker 10 m ahead crossing the view at 1.3 m/s (y = -4 + 1.3 t), hidden while -1 < y < 1.6
    (2 s behind a parked van) and, with ``back``, seen again after it, flagged dynamic at 90 %
    throughout; without ``back`` it never comes out, and another walker starts where the first
    was hidden (10, -1) 1.5 s after, walking the other way (y = -1 - 1.3 (t - t_hide - 1.5)). A third
    walker 7 m away from the hiding place from t = 3 s in either case."""
    rng = np.random.default_rng(seed)
    pose = Pose2D.identity()
    t_hide = 3.0 / 1.3
    for k in range(n_scans):
        t = k / RATE_HZ
        segs = []
        y = -4.0 + 1.3 * t
        if y <= -1.0 or (back and y >= 1.6):
            segs.append(Segment(t, _walker_pts(rng, 10.0, y), np.arange(3), np.full(3, 0.9 if rng.random() < 0.9
                                                                                       else 0.3)))
        if not back and t >= t_hide + 1.5:
            y2 = -1.0 - 1.3 * (t - t_hide - 1.5)
            segs.append(Segment(t, _walker_pts(rng, 10.0, y2), np.arange(10, 13),
                                np.full(3, 0.9 if rng.random() < 0.9 else 0.3)))
        if t >= 3.0:
            y3 = -7.0 + 1.3 * (t - 3.0)
            segs.append(Segment(t, _walker_pts(rng, 17.0, y3), np.arange(20, 23),
                                np.full(3, 0.9 if rng.random() < 0.9 else 0.3)))
        yield t, segs, pose


def _run(seed, back, handover_s):
    tr = Tracker.from_config(TrackerConfig(handover_s=handover_s, random_state=seed), PersistencyConfig())
    near, far = {}, set()
    for t, segs, pose in _scene(seed, back):
        for o in tr.step(t, segs, pose):
            c = o.segment.centroid_base_m
            if abs(c[0] - 10.0) < 0.5:
                near.setdefault(o.track_id, []).append(c[1])
            else:
                far.add(o.track_id)
    pers = {s.track_id: s.persistent for s in tr.finish()}
    return tr.handovers, near, far, pers


@pytest.mark.parametrize("seed", [801, 802, 803])
def test_walker_back_from_behind_a_van_keeps_one_id(seed):
    """Off: the walker's two halves are two persistent tracks. On: the second continues the
    first (``Tracker.handovers``); the walker 7 m away continues nothing."""
    ho, near, far, pers = _run(seed, True, 0.0)
    before = [i for i in near if pers[i] and np.median(near[i]) < -1.0]
    after = [i for i in near if pers[i] and np.median(near[i]) > 1.6]
    assert before and after and not ho, (near.keys(), pers)
    ho, near, far, pers = _run(seed, True, 10.0)
    before = [i for i in near if pers[i] and np.median(near[i]) < -1.0]
    after = [i for i in near if pers[i] and np.median(near[i]) > 1.6]
    assert after and all(ho.get(b) in before for b in after), (ho, before, after)
    assert not any(f in ho for f in far), (ho, far)


@pytest.mark.parametrize("seed", [801, 802])
def test_another_walker_where_the_first_was_hidden_keeps_its_own_id(seed):
    """A different walker starting where the first was hidden, walking the other way: the
    first's fitted velocity puts its continuation 1.95 m along its way, outside the 1.45 m gate."""
    ho, near, far, pers = _run(seed, False, 10.0)
    assert any(pers[i] and np.median(near[i]) < -1.5 and near[i][-1] < near[i][0] for i in near), (near, pers)
    assert not ho, ho


def test_velocity_skips_the_last_samples_and_the_gate_grows_with_the_gap():
    """The fit ignores the samples of the last ``fit_skip_s`` (an occluder's edge sliding over
    the object); a continuation is decided once, for the nearest ended track in its gate."""
    h = IdentityHandover(window_s=10.0, gate_m=0.7, gate_mps=0.2, fit_skip_s=0.3)
    t = np.arange(12) * 0.1
    xy = np.column_stack([1.5 * t, np.zeros(12)])
    xy[-3:, 0] -= np.array([0.2, 0.4, 0.6])  # the last 0.3 s slide back
    np.testing.assert_allclose(h.velocity(t, xy, 1.1), [1.5, 0.0], atol=1e-9)
    t[:9] = np.nan
    np.testing.assert_allclose(h.velocity(t, xy, 1.1), [0.0, 0.0])  # too few samples: no velocity
    h.departed(1.1, np.array([4, 5]), np.array([1.1, 1.1]), np.array([[0.0, 0.0], [0.0, 3.0]]),
               np.array([[1.5, 0.0], [0.0, 0.0]]))
    ids = np.array([9, 10, 11])
    first = np.array([[3.0 + 1.0, 0.0], [0.0, 3.0 + 1.2], [30.0, 0.0]])  # born 2 s after: 4's at 3 m
    h.settle(ids, np.array([True, True, True]), np.full(3, 3.1), first)
    assert h.continued == {9: 4}, h.continued  # 10 lies 1.2 m off 5's place, outside 0.7 + 0.2 x 2
    h.settle(ids, np.array([True, True, True]), np.full(3, 3.1), first * 0)  # decided once each
    assert h.continued == {9: 4}


def test_a_moving_track_is_continued_only_within_the_moving_window():
    """A stopped object (a car at a crossing) may be continued up to ``window_s`` later; a moving
    one only up to ``moving_window_s`` (its prediction's error grows with the gap)."""
    h = IdentityHandover(window_s=10.0, gate_m=1.0, gate_mps=0.3, moving_window_s=4.0)
    h.departed(0.0, np.array([1, 2]), np.zeros(2), np.array([[0.0, 0.0], [20.0, 0.0]]),
               np.array([[1.0, 0.0], [0.0, 0.0]]))
    h.settle(np.array([7, 8]), np.array([True, True]), np.full(2, 6.0), np.array([[6.0, 0.0], [20.5, 0.0]]))
    assert h.continued == {8: 2}, h.continued
    h2 = IdentityHandover(window_s=10.0, gate_m=1.0, gate_mps=0.3)
    h2.departed(0.0, np.array([1]), np.zeros(1), np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]))
    h2.settle(np.array([7]), np.array([True]), np.full(1, 6.0), np.array([[6.0, 0.0]]))
    assert h2.continued == {7: 1}, h2.continued


def test_handover_on_by_default_and_off_by_config():
    assert TrackerConfig().handover_s == 10.0
    assert Tracker.from_config(TrackerConfig(), PersistencyConfig()).handover is not None
    assert Tracker.from_config(TrackerConfig(handover_s=0.0), PersistencyConfig()).handovers == {}


@pytest.mark.parametrize("back", [True, False])
def test_handover_changes_no_observation(back):
    """The hand-over only decides ids to map: the tracker's observations (stamps, ids,
    centroids, verdict inputs) and summaries are the same with it on as off."""
    runs = []
    for handover_s in (0.0, 10.0):
        tr = Tracker.from_config(TrackerConfig(handover_s=handover_s, random_state=804), PersistencyConfig())
        rows = []
        for t, segs, pose in _scene(804, back):
            rows += [(o.stamp_s, o.track_id, *o.segment.centroid_base_m, o.redetected, o.persistency, o.speed_mps)
                     for o in tr.step(t, segs, pose)]
        runs.append((rows, tr.finish(), tr.handovers))
    assert runs[0][0] == runs[1][0] and runs[0][1] == runs[1][1]
    assert not runs[0][2] and (runs[1][2] or not back)
