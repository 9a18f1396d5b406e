"""Session-10 tracker option ``withhold_ratio``: a track updated by small static fragments of its
extent for ``withhold_after_s`` emits no observation, and is updated all the same."""

import numpy as np

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, SegmentBatch
from trackstamp.tracking.measurements import withheld_fragments
from trackstamp.tracking.tracker import Tracker


def test_withheld_fragments_needs_small_static_measurements_for_a_while():
    """Track 0 (extent 0.4 m) on a static 0.05 m fragment is withheld once that has lasted 0.2 s,
    against the extent it had when the run began (the tracker's decays meanwhile); track 1's
    fragment is dynamic, track 2's measurement is large, track 3 is too small a track (a walker's
    leg), track 4 is not updated: none of those is withheld."""
    updated = np.array([True, True, True, True, False])
    best = np.arange(5)
    radius = np.array([0.05, 0.05, 0.35, 0.02, 0.05])
    extent = np.array([0.4, 0.4, 0.4, 0.1, 0.4])
    since, run = np.full(5, np.nan), np.zeros(5)
    dyn = np.array([False, True, False, False, False])
    args = (0.5, 0.15, 0.2)
    first = withheld_fragments(updated, best, dyn, radius, extent, since, run, 10.0, *args)
    np.testing.assert_array_equal(first, [False] * 5)  # not yet 0.2 s
    np.testing.assert_array_equal(np.isnan(since), [False, True, True, True, True])
    assert run[0] == 0.4
    decayed = np.array([0.08, 0.4, 0.4, 0.1, 0.4])  # below min_extent_m and 2 x the radius: the run's extent counts
    later = withheld_fragments(updated, best, dyn, radius, decayed, since, run, 10.25, *args)
    np.testing.assert_array_equal(later, [True, False, False, False, False])
    assert since[0] == 10.0  # the run started at 10.0
    # a large measurement ends the run: the next fragment starts a new one
    withheld_fragments(updated, best, np.zeros(5, dtype=bool), np.full(5, 0.35), extent, since, run, 10.3, *args)
    assert np.isnan(since[0])
    again = withheld_fragments(updated, best, np.zeros(5, dtype=bool), radius, extent, since, run, 10.35, *args)
    assert not again[0]


def _scan(stamp, blocks):
    """A SegmentBatch of (points (N, 2), P(dynamic)) blocks, beams in order."""
    pts = np.concatenate([b[0] for b in blocks])
    pdyn = np.concatenate([np.full(len(b[0]), b[1]) for b in blocks])
    bounds = np.concatenate([[0], np.cumsum([len(b[0]) for b in blocks])])
    return SegmentBatch(stamp, pts, np.arange(len(pts)), pdyn, bounds)


def _run(withhold_ratio):
    """A 0.8 m long object at 8 m, moving at 1 m/s for 2 s (flagged dynamic), then gone, leaving
    two static returns where it was for 0.8 s: (observations per scan, track summaries)."""
    cfg = TrackerConfig(withhold_ratio=withhold_ratio, random_state=3)
    tracker = Tracker.from_config(cfg, PersistencyConfig())
    dt = 1 / 37.5
    out, pose = [], Pose2D(0.0, 0.0, 0.0)
    for k in range(105):
        t = k * dt
        if t < 2.0:
            x = 8.0 + 1.0 * t
            body = np.column_stack([np.full(9, x), np.linspace(-0.4, 0.4, 9)])
            blocks = [(body, 0.9)]
        else:
            blocks = [(np.array([[10.0, 0.38], [10.0, 0.41]]), 0.0)]
        obs = tracker.step(t, _scan(t, blocks), pose)
        out.append(len(obs))
    return np.array(out), tracker.finish()


def test_tracker_withholds_the_static_tail_and_tracks_as_before():
    """With the rule the tail's observations stop 0.2 s into it; the tracker's tracks (ids,
    stamps, scan counts, verdicts) are those of the tracker without it."""
    off, tracks_off = _run(0.0)
    on, tracks_on = _run(0.5)
    assert tracks_on == tracks_off
    k_tail = int(np.ceil(2.0 * 37.5))
    np.testing.assert_array_equal(on[:k_tail], off[:k_tail])  # the object itself: every observation kept
    assert off[k_tail:].sum() >= 20  # the track follows the two static returns
    assert on[k_tail:k_tail + 7].sum() == off[k_tail:k_tail + 7].sum()  # under 0.2 s: still reported
    assert on[k_tail + 9:].sum() == 0  # then withheld
