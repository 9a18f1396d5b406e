"""The initiator's sibling rule (session 23, helper FAR13): no new track from a fragment just
beyond the grouping's reach of a large measurement that updated a track this scan."""
import numpy as np

from trackstamp.records import Pose2D
from trackstamp.tracking.initiator import DynamicSegmentInitiator, _Blocks, near_siblings


def _scene(gap_m: float, seed: int = 0):
    """A car's side (20 returns along x at y = 20 m, radius ~2 m) and a one-return... two-return
    fragment ``gap_m`` beyond its last return along the side."""
    rng = np.random.default_rng(seed)
    print("seed", seed)
    car = np.column_stack([np.linspace(10.0, 14.0, 20), 20.0 + rng.normal(0, 0.01, 20)])
    frag = np.array([[14.0 + gap_m, 20.0], [14.0 + gap_m + 0.1, 20.0]])
    pts = np.concatenate([car, frag])
    bounds = np.array([0, 20, 22], dtype=np.int64)
    return pts, bounds


def test_near_siblings_by_return_distance():
    pts, bounds = _scene(0.9)
    blocks = _Blocks(pts, bounds, Pose2D(1.0, -2.0, 0.7))
    assert near_siblings(blocks, np.array([1]), np.array([0]), 1.0).tolist() == [True]
    assert near_siblings(blocks, np.array([1]), np.array([0]), 0.85).tolist() == [False]
    # a list of arrays (any frame) gives the same verdicts
    as_list = [pts[:20], pts[20:]]
    assert near_siblings(as_list, np.array([1]), np.array([0]), 1.0).tolist() == [True]
    assert near_siblings(blocks, np.array([1]), np.zeros(0, dtype=np.int64), 1.0).tolist() == [False]


def _select(init, pts, bounds, taken, speed=None):
    pose = Pose2D(0.0, 0.0, 0.0)
    blocks = _Blocks(pts, bounds, pose)
    cent = np.array([pts[:20].mean(0), pts[20:].mean(0)])
    radius = np.array([np.hypot(*(pts[:20] - cent[0]).T).max(), np.hypot(*(pts[20:] - cent[1]).T).max()])
    track_pos = cent[:1]
    return init.select(cent, np.array([0.9, 0.9]), np.array([20, 2], dtype=np.int64), np.array([1.0, 0.0]),
                       track_pos, np.array([0.5]), blocks, taken=taken, radius_m=radius, taken_speed_mps=speed)


def test_select_drops_the_fragment_of_a_large_taken_measurement():
    pts, bounds = _scene(0.9)
    taken = np.array([True, False])
    base = DynamicSegmentInitiator(sibling_m=0.0)
    on = DynamicSegmentInitiator(sibling_m=1.0, sibling_min_radius_m=0.8)
    assert _select(base, pts, bounds, taken).tolist() == [1]  # the fragment starts a track without the rule
    assert _select(on, pts, bounds, taken).tolist() == []
    # farther than sibling_m, or the large segment updated no track: the fragment starts one
    far_pts, far_b = _scene(1.3)
    assert _select(on, far_pts, far_b, taken).tolist() == [1]
    assert _select(on, pts, bounds, np.array([False, False])).tolist() == [1]
    # a small measurement (radius under sibling_min_radius_m) is no sibling
    assert _select(DynamicSegmentInitiator(sibling_m=1.0, sibling_min_radius_m=3.0), pts, bounds, taken).tolist() == [1]
    # with a speed floor, only a fast track's measurement counts
    fast = DynamicSegmentInitiator(sibling_m=1.0, sibling_min_speed_mps=0.5)
    assert _select(fast, pts, bounds, taken, np.array([0.2, 0.0])).tolist() == [1]
    assert _select(fast, pts, bounds, taken, np.array([3.0, 0.0])).tolist() == []
