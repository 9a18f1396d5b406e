"""The compiled grid single linkage is exactly scipy's where the grid is stressed: many points
per cell, pairs exactly at the threshold along the diagonal, sets far from the origin or
spread over kilometres, and thresholds from centimetres to metres."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import pdist

from trackstamp.perception.segmentation import segment_batch, single_linkage_labels


def scipy_labels(points: np.ndarray, t: float) -> np.ndarray:
    return fcluster(linkage(pdist(points), method="single"), t=t, criterion="distance")


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    pairs = np.unique(np.column_stack([a, b]), axis=0)
    return len(pairs) == len(np.unique(a)) == len(np.unique(b))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("t", [0.02, 0.3, 2.5])
def test_dense_blobs_and_sparse_points_match_scipy(seed: int, t: float) -> None:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-10 * t, 10 * t, (8, 2))
    blobs = centres[rng.integers(0, 8, 300)] + rng.normal(0, 0.4 * t, (300, 2))  # dense cells
    loose = rng.uniform(-15 * t, 15 * t, (60, 2))
    pts = np.vstack([blobs, loose])[rng.permutation(360)]
    ours = single_linkage_labels(pts, t)
    assert same_partition(ours, scipy_labels(pts, t))
    # labels number the clusters in order of their first point
    first = np.unique(ours, return_index=True)[1]
    assert np.all(np.diff(first) > 0) and ours[0] == 0


@pytest.mark.parametrize("offset", [0.0, 1e5])
def test_diagonal_pairs_at_the_threshold_match_scipy(offset: float) -> None:
    """0.3 m apart along both axes and along diagonals of a 3-4-5 lattice, where the cell
    side (just under d / sqrt(2)) is the tightest: exactly-at-threshold pairs are linked
    just when scipy links them."""
    rng = np.random.default_rng(12)
    k = rng.integers(-6, 7, (120, 2))
    pts = np.column_stack([k[:, 0] * 0.18 + k[:, 1] * 0.24, k[:, 1] * 0.18]) + offset
    pts = np.vstack([pts, pts[:20] + [0.18, 0.24], pts[20:40] + [0.3, 0.0]])
    for t in (0.3, 0.18, 0.24):
        assert same_partition(single_linkage_labels(pts, t), scipy_labels(pts, t))


def test_points_spread_over_kilometres_match_scipy() -> None:
    rng = np.random.default_rng(3)
    groups = rng.uniform(-2000, 2000, (30, 2))
    pts = groups[rng.integers(0, 30, 200)] + rng.normal(0, 0.2, (200, 2))
    assert same_partition(single_linkage_labels(pts, 0.3), scipy_labels(pts, 0.3))


def test_segment_batch_groups_filters_and_keeps_beam_order() -> None:
    """Segments: scipy's clusters in order of their first return, returns in beam order, the
    ones with fewer than min_points or nearest return beyond max_range dropped."""
    rng = np.random.default_rng(9)
    ang = np.linspace(-1.5, 1.5, 300)
    r = np.repeat(rng.uniform(1, 40, 30), 10) + rng.normal(0, 0.02, 300)
    pts = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    keep = rng.random(300) > 0.3
    pts, beams = pts[keep], np.flatnonzero(keep)
    pdyn = rng.random(pts.shape[0])
    lab = scipy_labels(pts, 0.3)
    batch = segment_batch(pts, beams, pdyn, 1.0, min_points=3, max_range_m=25.0)
    want = []
    for c in lab[np.sort(np.unique(lab, return_index=True)[1])]:
        rows = np.flatnonzero(lab == c)
        if rows.size >= 3 and np.hypot(*pts[rows].T).min() <= 25.0:
            want.append(rows)
    assert len(batch) == len(want) > 3
    for j, rows in enumerate(want):
        sl = slice(batch.bounds[j], batch.bounds[j + 1])
        np.testing.assert_array_equal(batch.beam_indices[sl], beams[rows])
        np.testing.assert_array_equal(batch.points_base_m[sl], pts[rows])
        np.testing.assert_array_equal(batch.p_dynamic[sl], pdyn[rows])


@pytest.mark.parametrize("offset", [0.0, 3.7, -1e4])
def test_pairs_just_beyond_the_threshold_across_a_cell_are_not_linked(offset: float) -> None:
    """Two points a hair more than d apart along the diagonal of a cell that starts at the
    first of them (the grid starts at the points' minimum): separate, as in scipy; a hair
    less: linked."""
    d = 0.3
    for f in (1.0 + 1e-12, 1.0 + 1e-6, 1.001, 1.01, 1.05):
        a = d / np.sqrt(2.0) * f
        pts = np.array([[0.0, 0.0], [a, a]]) + offset
        lab = single_linkage_labels(pts, d)
        # linked exactly when the (pdist-style) distance of the rounded points is <= d
        assert (lab[0] == lab[1]) == (np.sqrt(np.sum((pts[0] - pts[1]) ** 2)) <= d), f
        if f > 1.0 + 1e-9:  # far above the rounding at this offset
            assert lab[0] != lab[1]
    for f in (1.0 - 1e-9, 0.999, 0.9):
        a = d / np.sqrt(2.0) * f
        lab = single_linkage_labels(np.array([[0.0, 0.0], [a, a]]) + offset, d)
        assert lab[0] == lab[1]


def test_pairs_two_cells_apart_are_linked() -> None:
    """Returns 0.29 m apart along a line whose first point sits at the top of its cell: the
    next one is two cells on (cells are ~0.21 m), and still linked."""
    h = 0.3 / np.sqrt(2.0)
    for frac in (0.5, 0.8, 0.95, 0.999):
        pts = np.array([[-frac * h, 0.0], [0.0, 0.0], [0.29, 0.0], [0.29, 0.29]])
        assert np.all(single_linkage_labels(pts, 0.3) == 0)
