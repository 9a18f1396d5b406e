"""Occupancy grid (eq. 5): known scans of known walls give known evidence counts."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.geometry.grid import cell_ij, evidence_counts, logit, occupancy_grid


def test_cell_convention() -> None:
    ij, inside = cell_ij(np.array([[0.0, 0.0], [-0.01, 0.29], [5.99, -6.0], [6.0, 0.0]]), 0.3, 40)
    np.testing.assert_array_equal(ij[:3], [[20, 20], [19, 20], [39, 0]])
    np.testing.assert_array_equal(inside, [True, True, True, False])


def test_single_beam_counts() -> None:
    # laser at (-3, 0.05) looking along +x, return at (1.05, 0.05): cells of x in [-? ..] crossed
    res, n = 0.1, 100
    hits = np.array([[1.05, 0.05], [1.05, 0.55]])
    scan = np.array([0, 0])
    origins = np.array([[-3.0, 0.05]])
    occ, free = evidence_counts(hits, scan, origins, res, n)
    assert occ.sum() == 2 and occ[60, 50] == 1 and occ[60, 55] == 1
    # box of hit cells grown by one: i 59..61, j 49..56; the first beam crosses i=59 at j=50
    assert free[59, 50] == 1
    assert free[60, 50] == 0  # the return's own cell
    assert free[58, 50] == 0  # outside the box: no evidence needed there
    assert free.sum() >= 2


def test_seen_through_cell_is_cleared() -> None:
    """A return that later scans see through gets free evidence and ends up free."""
    res, n = 0.15, 80
    wall = np.column_stack([np.full(11, 2.0), np.linspace(-0.75, 0.75, 11)])
    ghost = np.array([[1.0, 0.0]])  # one spurious return in front of the wall in scan 0
    hits = np.vstack([wall, ghost, wall, wall])
    scan = np.repeat([0, 1, 2], [12, 11, 11])
    origins = np.array([[-2.0, 0.0]] * 3)
    occupied, lo = occupancy_grid(hits, scan, origins, res, n)
    gi, gj = cell_ij(ghost, res, n)[0][0]
    # 0.847 - 2 * 0.405 > 0: two see-through scans are not enough to clear one return
    assert lo[gi, gj] == pytest.approx(logit(0.7) + 2 * logit(0.4))
    assert occupied[gi, gj]
    hits = np.vstack([hits, wall])
    scan = np.concatenate([scan, np.full(11, 3)])
    origins = np.array([[-2.0, 0.0]] * 4)
    occupied, lo = occupancy_grid(hits, scan, origins, res, n)
    assert lo[gi, gj] == pytest.approx(logit(0.7) + 3 * logit(0.4))
    assert not occupied[gi, gj]
    wi, wj = cell_ij(wall, res, n)[0].T
    assert occupied[wi, wj].all()
    assert lo[wi[5], wj[5]] == pytest.approx(4 * logit(0.7))
    assert occupied.sum() == len(set(zip(wi.tolist(), wj.tolist(), strict=True)))


def test_many_returns_in_one_cell_count_once_per_scan() -> None:
    hits = np.array([[0.01, 0.01], [0.02, 0.03], [0.05, 0.04]])
    occ, _ = evidence_counts(hits, np.zeros(3, int), np.array([[-5.0, 0.0]]), 0.15, 80)
    assert occ.sum() == 1


def test_bad_arguments() -> None:
    with pytest.raises(ValueError):
        evidence_counts(np.zeros((2, 2)), np.array([0, 3]), np.zeros((1, 2)), 0.1, 10)
    with pytest.raises(ValueError):
        occupancy_grid(np.zeros((1, 2)), np.array([0]), np.zeros((1, 2)), 0.1, 10, p_free=0.6)
    occ, lo = occupancy_grid(np.zeros((0, 2)), np.zeros(0, int), np.zeros((0, 2)), 0.1, 10)
    assert not occ.any() and not lo.any()
