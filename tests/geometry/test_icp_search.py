"""ICP's compiled nearest-neighbour grid search is exact (the same partners as comparing all
pairs, ties to the first target point, a point exactly at the gate kept), on big and sparse
targets too; and its compiled code is reused from the on-disk cache by a fresh process."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from trackstamp.geometry import icp
from trackstamp.records import Pose2D


def all_pairs_partners(sp: np.ndarray, tq: np.ndarray, c: float, s: float, ux: float,
                       uy: float, max_d: float) -> np.ndarray:
    """Reference: each moved source point's nearest target point over all pairs (first index
    on ties), M when none is within max_d (inclusive)."""
    mx = c * sp[:, 0] - s * sp[:, 1] + ux
    my = s * sp[:, 0] + c * sp[:, 1] + uy
    dx = mx[:, None] - tq[None, :, 0]
    dy = my[:, None] - tq[None, :, 1]
    dd = dx * dx + dy * dy
    j = dd.argmin(axis=1)
    return np.where(dd[np.arange(sp.shape[0]), j] <= max_d * max_d, j, tq.shape[0])


def grid_partners(sp, tq, c, s, ux, uy, max_d, start_idx=None) -> np.ndarray:
    grid = icp._build_grid(tq, max_d)
    idx = np.full(sp.shape[0], -1, np.int64) if start_idx is None else start_idx.copy()
    icp._partners(sp, tq, c, s, ux, uy, max_d * max_d, *grid, idx)
    return idx


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("n_tgt", "extent_m", "max_d"),
                         [(5, 2.0, 0.5), (60, 4.0, 0.5), (2000, 30.0, 0.5), (300, 3.0, 0.05),
                          (40, 5.0, 5.0), (12, 1000.0, 0.5),
                          (40, 5.0, np.inf)])
def test_grid_search_matches_all_pairs(seed: int, n_tgt: int, extent_m: float,
                                       max_d: float) -> None:
    rng = np.random.default_rng(seed)
    tq = rng.uniform(-extent_m / 2, extent_m / 2, (n_tgt, 2))
    # sources near target points, anywhere in and around the box, and far outside it
    sp = np.vstack([tq[rng.integers(0, n_tgt, 40)] + rng.normal(0, min(max_d, 2.0), (40, 2)),
                    rng.uniform(-extent_m, extent_m, (40, 2)),
                    rng.uniform(-3 * extent_m, 3 * extent_m, (10, 2))])
    yaw = rng.uniform(-0.3, 0.3)
    c, s = np.cos(yaw), np.sin(yaw)
    ux, uy = rng.normal(0, 0.2, 2)
    ref = all_pairs_partners(sp, tq, c, s, ux, uy, max_d)
    np.testing.assert_array_equal(grid_partners(sp, tq, c, s, ux, uy, max_d), ref)
    # starting from wrong last partners (the warm start) changes nothing
    wrong = rng.integers(0, n_tgt + 1, sp.shape[0])
    np.testing.assert_array_equal(grid_partners(sp, tq, c, s, ux, uy, max_d, wrong), ref)


def test_grid_search_ties_and_gate_boundary() -> None:
    """A lattice (exact binary coordinates): source points halfway between target points pair
    with the first of the equally near ones, and a point exactly at the gate is an inlier."""
    g = np.arange(0.0, 8.0, 0.5)
    tq = np.array([(x, y) for y in g for x in g])  # index order: rows of y
    tq = tq[np.random.default_rng(5).permutation(tq.shape[0])]
    sp = np.array([[1.25, 1.0], [1.25, 1.25], [3.0, 3.0], [8.0, 3.5], [8.25, 3.5], [-0.75, 0.0]])
    ref = all_pairs_partners(sp, tq, 1.0, 0.0, 0.0, 0.0, 0.5)
    got = grid_partners(sp, tq, 1.0, 0.0, 0.0, 0.0, 0.5)
    np.testing.assert_array_equal(got, ref)
    m = tq.shape[0]
    # [8.0, 3.5] is 0.5 from [7.5, 3.5]: kept; [8.25, 3.5] and [-0.75, 0] are beyond the gate
    assert got[3] < m and got[4] == m and got[5] == m
    # the two ties pair with the first of their equally near target points
    for i in (0, 1):
        d = np.hypot(*(tq - sp[i]).T)
        assert got[i] == np.flatnonzero(d == d.min())[0]


def test_big_target_alignment_recovers_transform() -> None:
    """An ego-motion-sized map (5000 points over 60 m, a street's two walls and posts)."""
    rng = np.random.default_rng(8)
    walls = np.vstack([np.column_stack([rng.uniform(-30, 30, 2000), np.full(2000, -6.0)]),
                       np.column_stack([rng.uniform(-30, 30, 2000), np.full(2000, 7.0)]),
                       np.column_stack([np.repeat(np.arange(-30, 30, 6.0), 100),
                                        np.tile(np.linspace(-6, -4, 100), 10)])])
    target = walls + rng.normal(0, 0.01, walls.shape) + np.array([250.0, -120.0])
    true = Pose2D(3.0, -2.0, 0.03)
    pick = rng.choice(target.shape[0], 600, replace=False)
    source = true.inverse().apply(target[pick]) + rng.normal(0, 0.01, (600, 2))
    start = Pose2D(true.x_m + 0.3, true.y_m - 0.2, true.yaw_rad + 0.002)  # ~0.4 m off
    res = icp.icp_2d(source, target, start, max_correspondence_m=1.0)
    assert res.converged, res.reason
    np.testing.assert_allclose(res.target_T_source.apply(source), true.apply(source), atol=0.02)


def test_compiled_code_is_loaded_from_the_cache_in_a_fresh_process() -> None:
    """cache=True: after this process has compiled it (and saved it beside the module), a new
    process loads the kernel from disk instead of compiling it (joblib workers, later runs)."""
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(30, 2))
    assert icp.icp_2d(pts + 0.01, pts).converged  # compiled (or loaded) and saved here
    code = textwrap.dedent("""
        import numpy as np
        from trackstamp.geometry import icp
        pts = np.random.default_rng(0).normal(size=(30, 2))
        assert icp.icp_2d(pts + 0.01, pts).converged
        st = icp._icp_kernel.stats
        print(sum(st.cache_hits.values()), sum(st.cache_misses.values()))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    hits, misses = map(int, out.stdout.split())
    assert hits == 1 and misses == 0, out.stdout + out.stderr
