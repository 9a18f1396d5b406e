"""``TrackerConfig.travel_min_m``: a track that never leaves its birth place is not persistent.

Two hand-made segment streams (12.5 Hz, 3 returns each, P(dynamic) 0.95, base_link = odom): a
"bush" whose centroid hops within +-0.35 m of one spot for 4 s, and a walker at 1.2 m/s. With
``redetect_min_speed_mps`` 0 both tracks end persistent by their P; the travel test must take the
verdict from the bush only, and only once the bush was tracked for ``travel_min_age_s``.
"""

import numpy as np
import pytest

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, Segment
from trackstamp.tracking.tracker import Tracker


def _stream(kind: str, seed: int, duration_s: float = 4.0):
    rng = np.random.default_rng(seed)
    n = int(duration_s * 12.5)
    for k in range(n):
        t = 100.0 + k / 12.5
        if kind == "bush":
            c = np.array([12.0, 3.0]) + rng.uniform(-0.35, 0.35, 2)
        else:
            c = np.array([10.0, -4.0]) + np.array([0.0, 1.2]) * (t - 100.0) + rng.normal(0, 0.03, 2)
        pts = c + np.array([[0.0, -0.1], [0.0, 0.0], [0.0, 0.1]])
        yield t, [Segment(t, pts, np.arange(3) + 200, np.full(3, 0.95))]


def _verdicts(kind: str, seed: int, duration_s: float = 4.0, travel_min_m: float = 0.0) -> list[bool]:
    cfg = TrackerConfig(redetect_min_speed_mps=0.0, random_state=seed, travel_min_m=travel_min_m)
    tr = Tracker.from_config(cfg, PersistencyConfig())
    for t, segs in _stream(kind, seed, duration_s):
        tr.step(t, segs, Pose2D(0.0, 0.0, 0.0))
    return [s.persistent for s in tr.finish() if s.n_scans >= 10]


@pytest.mark.parametrize("seed", [3, 4])
def test_travel_takes_the_verdict_from_a_track_that_stays(seed):
    assert any(_verdicts("bush", seed)), "the bush's track must be persistent by its P without the test"
    assert not any(_verdicts("bush", seed, travel_min_m=1.5))
    # younger than travel_min_age_s when it ends: the test does not apply
    assert any(_verdicts("bush", seed, duration_s=1.6, travel_min_m=1.5))
    assert any(_verdicts("walker", seed)) and any(_verdicts("walker", seed, travel_min_m=1.5))


def test_travel_is_on_by_default():
    assert TrackerConfig().travel_min_m == 1.5 and TrackerConfig().travel_min_age_s == 2.0
