"""Session-13 tracker option ``pair_span_m`` (helper CROWD): a measurement of two walkers abreast,
claimed by a pedestrian-sized track, is cut in two walker-sized runs, and the run that updates no
track may start the second walker's track (``tracker.split_pairs``)."""

import numpy as np

from tests.tracking.segment_blocks import block_batch as _batch
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D
from trackstamp.tracking.tracker import Tracker, split_pairs

_CUT = dict(claim_m=0.5, min_span_m=0.55, max_span_m=1.2, min_sep_m=0.4, part_max_span_m=0.6)


def _pair(x, lateral_m=0.55, n=6):
    """Returns of two walkers abreast seen from behind (each 0.3 m wide), one block."""
    ys = np.concatenate([np.linspace(-0.15, 0.15, n) - lateral_m / 2, np.linspace(-0.15, 0.15, n) + lateral_m / 2])
    return np.column_stack([np.full(2 * n, x), ys])


def test_split_pairs_cuts_a_pair_between_the_walkers():
    """The pair's block (0.85 m end to end) claimed by one small track at its centroid is cut at
    the gap: two runs of 6 returns, both flagged; the other block is untouched."""
    other = np.column_stack([np.full(4, 3.0), np.linspace(2.0, 2.3, 4)])
    batch = _batch([(_pair(8.0), 0.9), (other, 0.9)])
    out, flags = split_pairs(batch, np.array([[8.0, 0.0]]), np.array([True]), **_CUT)
    np.testing.assert_array_equal(out.bounds, [0, 6, 12, 16])
    np.testing.assert_array_equal(flags, [True, True, False])
    np.testing.assert_array_equal(out.points_base_m, batch.points_base_m)
    cen = [out.points_base_m[out.bounds[i]:out.bounds[i + 1]].mean(axis=0) for i in range(2)]
    np.testing.assert_allclose([c[1] for c in cen], [-0.275, 0.275], atol=1e-12)


def test_split_pairs_keeps_walkers_bikes_and_unclaimed_blocks():
    """No cut: a single walker's block (0.3 m), a pair claimed by a track that is not splittable
    (a bike: fast or large), a pair no track claims, two blobs too close to be two walkers."""
    walker = np.column_stack([np.full(6, 8.0), np.linspace(-0.15, 0.15, 6)])
    for block, ok, pos in ((walker, True, [8.0, 0.0]), (_pair(8.0), False, [8.0, 0.0]),
                           (_pair(8.0), True, [5.0, 0.0]), (_pair(8.0, lateral_m=0.3), True, [8.0, 0.0])):
        batch = _batch([(block, 0.9)])
        out, flags = split_pairs(batch, np.array([pos]), np.array([ok]), **_CUT)
        assert out is batch
        assert not flags.any()


def _run(pair_span_m):
    """Two walkers 0.55 m abreast at 1.2 m/s, 8 m ahead, seen as one segment for 4 s: the
    tracks' summaries and each scan's observations (track id, centroid y)."""
    cfg = TrackerConfig(pair_span_m=pair_span_m, pair_grace_s=0.76, pair_exclusion_m=0.3, random_state=5)
    tracker = Tracker.from_config(cfg, PersistencyConfig())
    dt, pose, obs = 1 / 37.5, Pose2D(0.0, 0.0, 0.0), []
    for k in range(150):
        t = k * dt
        out = tracker.step(t, _batch([(_pair(8.0 + 1.2 * t), 0.9)], t), pose)
        obs.extend((o.track_id, float(o.segment.points_base_m[:, 1].mean())) for o in out)
    return tracker.finish(), obs


def test_tracker_gives_each_walker_of_a_pair_a_persistent_track():
    """Off: one persistent track on the pair's centroid (y ~ 0, 0.275 m from either walker).
    On: two persistent tracks, each reporting one walker's returns (|y| ~ 0.275) at the end."""
    tracks_off, obs_off = _run(0.0)
    assert sum(s.persistent for s in tracks_off) == 1
    assert abs(obs_off[-1][1]) < 0.05
    tracks_on, obs_on = _run(0.55)
    persistent = {s.track_id for s in tracks_on if s.persistent}
    assert len(persistent) == 2
    last = {}
    for tid, y in obs_on:
        last[tid] = y
    ys = sorted(last[t] for t in persistent)
    np.testing.assert_allclose(ys, [-0.275, 0.275], atol=0.02)
