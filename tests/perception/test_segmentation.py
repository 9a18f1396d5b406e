"""Segmentation must give exactly scipy's single-linkage clusters cut at the threshold."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import pdist

from trackstamp.perception.segmentation import segment_scan, single_linkage_labels
from trackstamp.records import Pose2D


def _scipy_labels(points: np.ndarray, t: float) -> np.ndarray:
    if points.shape[0] < 2:
        return np.zeros(points.shape[0], dtype=np.int64)
    # condensed distances: a (2, 2) array would be taken for a square distance matrix
    return fcluster(linkage(pdist(points), method="single"), t=t, criterion="distance")


def _same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Two labelings define the same partition iff the label pairs are in bijection."""
    if a.shape != b.shape:
        return False
    pairs = np.unique(np.column_stack([a, b]), axis=0)
    return len(pairs) == len(np.unique(a)) == len(np.unique(b))


coords = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 60), st.just(2)), elements=coords),
       st.sampled_from([0.3, 0.5, 1.0]))
def test_random_points_match_scipy(points, t):
    ours = single_linkage_labels(points, t, ordered=True)
    assert _same_partition(ours, _scipy_labels(points, t))
    assert _same_partition(single_linkage_labels(points, t, ordered=False), ours)


@settings(max_examples=100, deadline=None)
@given(arrays(np.int64, st.tuples(st.integers(2, 40), st.just(2)), elements=st.integers(-6, 6)))
def test_grid_points_at_exact_threshold_match_scipy(cells):
    """Points on a 0.1 m grid: many pairs sit exactly at (float) 0.3 m, the inclusive edge."""
    points = cells * 0.1
    assert _same_partition(single_linkage_labels(points, 0.3), _scipy_labels(points, 0.3))


def test_threshold_is_inclusive():
    points = np.array([[0.0, 0.0], [0.3, 0.0], [0.3 + 0.30000001, 0.0]])
    labels = single_linkage_labels(points, 0.3)
    assert labels[0] == labels[1] != labels[2]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_scan_like_points_match_scipy(seed):
    rng = np.random.default_rng(seed)
    n = 361
    angles = np.deg2rad(np.linspace(-90, 90, n))
    # piecewise-constant "objects" at random ranges with noise, plus random dropouts
    n_pieces = rng.integers(1, 30)
    cuts = np.sort(rng.choice(np.arange(1, n), size=n_pieces - 1, replace=False))
    piece_range = rng.uniform(0.5, 20.0, n_pieces)
    ranges = np.repeat(piece_range, np.diff(np.concatenate([[0], cuts, [n]])))
    ranges = ranges + rng.normal(0, 0.03, n)
    valid = rng.random(n) > 0.1
    pts = np.column_stack([ranges * np.cos(angles), ranges * np.sin(angles)])[valid]
    assert _same_partition(single_linkage_labels(pts, 0.3), _scipy_labels(pts, 0.3))


def test_segment_scan_records_and_frames():
    seed = 7
    rng = np.random.default_rng(seed)
    # two legs 0.5 m apart and a wall, in the laser frame
    leg1 = np.array([2.0, 0.0]) + rng.normal(0, 0.02, (6, 2))
    leg2 = np.array([2.0, 0.5]) + rng.normal(0, 0.02, (6, 2))
    wall = np.column_stack([np.full(30, 6.0), np.linspace(-3, 3, 30)])
    pts = np.vstack([leg1, leg2, wall])
    beams = np.arange(pts.shape[0]) * 2
    pdyn = np.concatenate([np.full(12, 0.9), np.full(30, 0.1)])
    base_T_laser = Pose2D(0.5, 0.1, 0.2)
    segs = segment_scan(pts, beams, pdyn, 12.5, base_T_laser=base_T_laser)
    assert len(segs) == 3
    assert [s.n_points for s in segs] == [6, 6, 30]
    np.testing.assert_allclose(segs[0].points_base_m, base_T_laser.apply(leg1))
    np.testing.assert_array_equal(segs[1].beam_indices, beams[6:12])
    assert segs[2].mean_p_dynamic == pytest.approx(0.1)
    assert all(s.stamp_s == 12.5 for s in segs)
    assert len(segment_scan(pts, beams, None, 0.0, min_points=7)) == 1
    assert segment_scan(np.zeros((0, 2)), np.zeros(0), np.zeros(0), 0.0) == []
    with pytest.raises(ValueError):
        segment_scan(pts, beams[:-1], pdyn, 0.0)


def test_segment_batch_matches_records_and_drops_far_segments():
    seed = 8
    rng = np.random.default_rng(seed)
    near = np.array([3.0, 0.0]) + rng.normal(0, 0.02, (5, 2))
    mid = np.array([20.0, 1.0]) + rng.normal(0, 0.02, (4, 2))
    far = np.array([60.0, -2.0]) + rng.normal(0, 0.02, (3, 2))
    pts = np.vstack([near, mid, far])
    beams = np.arange(12)
    pdyn = rng.random(12)
    from trackstamp.perception.segmentation import segment_batch

    batch = segment_batch(pts, beams, pdyn, 3.0)
    recs = segment_scan(pts, beams, pdyn, 3.0)
    assert len(batch) == len(recs) == 3
    for j, s in enumerate(recs):
        np.testing.assert_array_equal(batch.segment(j).points_base_m, s.points_base_m)
        np.testing.assert_array_equal(batch.segment(j).p_dynamic, s.p_dynamic)
    # range measured from the sensor origin: the 60 m cluster goes, so does the 20 m one from 50 m back
    lim = segment_batch(pts, beams, pdyn, 3.0, max_range_m=45.0)
    assert len(lim) == 2 and lim.counts.tolist() == [5, 4]
    np.testing.assert_array_equal(lim.beam_indices, beams[:9])
    shifted = segment_batch(pts, beams, pdyn, 3.0, max_range_m=45.0, origin_base_m=np.array([-30.0, 0.0]))
    assert shifted.counts.tolist() == [5]
    assert len(segment_batch(np.zeros((0, 2)), np.zeros(0), None, 0.0)) == 0
