"""Session-7 tracker option: rule (b)'s long deletion age kept for pedestrian-sized tracks
(``delete_min_age_max_extent_m``)."""

import numpy as np

from trackstamp.config import TrackerConfig
from trackstamp.tracking.deleter import PersistencyDeleter
from trackstamp.tracking.tracker import Tracker


def test_deleter_long_age_only_for_pedestrian_sized_tracks():
    """``min_age_max_extent_m``: rule (b)'s long ``min_age_s`` is kept for moving-looking
    pedestrian-sized tracks; a larger one (a car's never-persistent track beside the ego, which
    would keep a better track from starting on the car) goes at ``min_age_static_s``."""
    d = PersistencyDeleter(min_age_s=8.0, min_age_static_s=1.5, static_speed_mps=0.5, min_age_max_extent_m=0.7)
    t_start = np.full(4, 3.0)  # 2 s old at 5.0
    p = np.full(4, 0.01)
    never = np.zeros(4, dtype=bool)
    speed = np.array([1.3, 1.3, 0.1, 1.3])
    extent = np.array([0.3, 1.8, 0.3, 0.7])
    np.testing.assert_array_equal(d.unpersistent(5.0, t_start, p, never, np.full(4, 4.0), speed, extent),
                                  [False, True, True, False])
    np.testing.assert_array_equal(d.unpersistent(5.0, t_start, p, never, np.full(4, 4.0), speed),
                                  [False, False, True, False])  # no extents given: speed alone


def test_deleter_from_config_uses_the_extent_cap():
    """The shipped defaults reach the deleter: 8 s for walker-sized moving tracks, 1.56 s else."""
    from trackstamp.config import PersistencyConfig

    d = Tracker.from_config(TrackerConfig(), PersistencyConfig()).deleter
    t_start = np.zeros(2)
    args = (np.full(2, 0.01), np.zeros(2, dtype=bool), np.full(2, 2.0), np.full(2, 1.3), np.array([0.4, 2.0]))
    np.testing.assert_array_equal(d.unpersistent(2.0, t_start, *args), [False, True])
