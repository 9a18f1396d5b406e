"""Session-7 tracker options: Y_k's displacement-from-start evidence (``tracker.redetect_start_m``,
off: a walker the motion detector rarely flags becomes persistent by walking away from where its
track started, a bush whose centroid jitters around its place, flagged as often, does not) and
rule (b)'s long deletion age kept for pedestrian-sized tracks (``delete_min_age_max_extent_m``)."""

import numpy as np
import pytest

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, Segment
from trackstamp.tracking.tracker import Tracker

RATE_HZ = 37.5


def _scene(seed, p_flag=0.25, n_scans=225):
    """A walker crossing 8 m ahead at 1.2 m/s (3 returns) and a bush 6 m to the left whose 3
    returns wander by up to +-0.35 m (seen from a new side each scan), both flagged dynamic at
    ``p_flag`` of the scans (a quarter; the first scan always, so both start tracks)."""
    rng = np.random.default_rng(seed)
    pose = Pose2D.identity()
    for k in range(n_scans):
        t = k / RATE_HZ
        y = -3.0 + 1.2 * t
        walker = np.array([[8.0, y - 0.1], [8.0, y], [8.0, y + 0.1]]) + rng.normal(0, 0.02, (3, 2))
        bush = np.array([[3.0, 6.0], [3.1, 6.1], [3.2, 6.0]]) + rng.uniform(-0.35, 0.35, (1, 2))
        fw = k == 0 or rng.random() < p_flag
        fb = k == 0 or rng.random() < p_flag
        yield t, [Segment(t, walker, np.arange(3), np.full(3, 0.9 if fw else 0.3)),
                  Segment(t, bush, np.arange(40, 43), np.full(3, 0.9 if fb else 0.3))], pose


def _verdicts(seed, start_m):
    cfg = TrackerConfig(redetect_start_m=start_m, redetect_vacated_m=0.3, redetect_max_radius_m=1.0,
                        random_state=seed)
    tr = Tracker.from_config(cfg, PersistencyConfig())
    where: dict[int, list[float]] = {}
    for t, segs, pose in _scene(seed):
        for o in tr.step(t, segs, pose):
            where.setdefault(o.track_id, []).append(float(o.segment.centroid_base_m[0]))
    pers = {s.track_id: s.persistent for s in tr.finish()}
    walker = [i for i, xs in where.items() if abs(np.median(xs) - 8.0) < 0.5 and len(xs) > 30]
    bush = [i for i, xs in where.items() if abs(np.median(xs) - 3.1) < 0.6]
    return any(pers[i] for i in walker), any(pers[i] for i in bush), walker, bush


@pytest.mark.parametrize("seed", [801, 802, 803])
def test_rarely_flagged_walker_persistent_by_leaving_its_start_bush_not(seed):
    w_on, b_on, walker, bush = _verdicts(seed, 1.5)
    assert walker and bush
    assert w_on, "the walker left its start by > 1.5 m, a place now empty: Redetected"
    assert not b_on, "the bush's centroid never leaves its start by 1.5 m"
    w_off, b_off, _, _ = _verdicts(seed, 0.0)
    assert not w_off and not b_off, "flagged at 25 % of the scans: the paper's B keeps both unpersistent"


def test_redetect_start_off_is_the_default():
    """It made static clutter persistent on the simulated logs (config docstring): off."""
    assert TrackerConfig().redetect_start_m == 0.0


def test_deleter_long_age_only_for_pedestrian_sized_tracks():
    """``min_age_max_extent_m``: rule (b)'s long ``min_age_s`` is kept for moving-looking
    pedestrian-sized tracks; a larger one (a car's never-persistent track beside the ego, which
    would keep a better track from starting on the car) goes at ``min_age_static_s``."""
    from trackstamp.tracking.tracker import PersistencyDeleter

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
