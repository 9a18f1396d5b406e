"""The verdict of a track observed for less than the persistency's min_age_s (HMMPersistency.verdict)."""

import numpy as np
import pytest

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, Segment
from trackstamp.tracking.persistency import HMMPersistency
from trackstamp.tracking.tracker import Tracker


def test_verdict_rule():
    hmm = HMMPersistency(min_age_s=0.76, young_min_scans=8)
    # old enough: the maximum from min_age_s on decides, as before
    assert hmm.verdict(2.0, 1.5, 60, 0.7, 0.01, 0.2) == (0.7, True)
    assert hmm.verdict(2.0, 1.5, 60, 0.3, 0.01, 0.9) == (0.3, False)
    # last updated younger than min_age_s: P after its last update, given enough updates
    assert hmm.verdict(1.4, 0.4, 15, 0.02, 0.01, 0.9) == (0.9, True)
    assert hmm.verdict(1.4, 0.4, 15, 0.02, 0.01, 0.4)[1] is False
    assert hmm.verdict(1.1, 0.1, 5, 0.02, 0.01, 0.9)[1] is False  # too few updates
    assert HMMPersistency(young_min_scans=0).verdict(1.4, 0.4, 15, 0.02, 0.01, 0.9) == (0.02, False)
    with pytest.raises(ValueError, match="young_min_scans"):
        HMMPersistency(young_min_scans=-1)


def _scene(young_min_scans: int, seed: int, p_flag: float, n_seen: int):
    """A walker (1.2 m/s) seen for ``n_seen`` scans at 37.5 Hz, flagged dynamic at ``p_flag`` of
    them, then gone (occluded) for 2 s; returns the summaries of its tracks."""
    rng = np.random.default_rng(seed)
    tr = Tracker.from_config(TrackerConfig(), PersistencyConfig(young_min_scans=young_min_scans))
    pose = Pose2D.identity()
    for k in range(n_seen + 75):
        t = k / 37.5
        segs = []
        if k < n_seen:
            walker = np.array([[6.0, -4.0 + 1.2 * t]]) + rng.normal(0, 0.03, (3, 2))
            flag = k == 0 or rng.random() < p_flag
            segs.append(Segment(t, walker, np.arange(3), np.full(3, 0.9 if flag else 0.3)))
        tr.step(t, segs, pose)
    return tr.finish()


@pytest.mark.parametrize("seed", [401, 402])
def test_briefly_seen_walker_ends_persistent(seed):
    """Seen 0.4 s, redetected at 85 % of the scans, then coasting until rule (a) ends it: the
    shipped verdict (young_min_scans 8) calls it persistent, the maximum over the coasting steps
    alone (0: off) does not; the same walker flagged at 20 % of the scans, or seen only 5 scans,
    is not persistent."""
    on = _scene(8, seed, 0.85, 15)
    off = _scene(0, seed, 0.85, 15)
    assert len(on) == 1 and len(off) == 1, (on, off)
    assert on[0].persistent and not off[0].persistent, (on, off)
    assert not any(s.persistent for s in _scene(8, seed, 0.2, 15))
    assert not any(s.persistent for s in _scene(8, seed, 1.0, 5))
