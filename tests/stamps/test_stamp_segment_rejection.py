"""Segments of another object are left out of the stamp, with their reason: one ICP aligns with
too few of its returns on the reference (``icp_min_inlier_fraction``), one whose centroid is far
off the smoothed track in the motion alignment (``motion_max_residual_m``)."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.stamps.build import build_stamp
from trackstamp.stamps.synthetic import synthetic_track


def _merged_walker(seed: int, k: int = 20):
    """A car pass whose segment ``k`` also holds as many returns of a walker 2.5 m beside it."""
    tr = synthetic_track("car", np.random.default_rng(seed), n_scans=40, dt_s=0.1)
    segs = list(tr.segments_odom)
    n = segs[k].shape[0]
    blob = segs[k].mean(axis=0) + np.array([0.0, 2.5]) + np.random.default_rng(seed + 100).normal(0, 0.1, (n, 2))
    segs[k] = np.vstack([segs[k], blob])
    return tr, segs


@pytest.mark.parametrize("seed", [2, 3])
def test_segment_with_merged_object_is_left_out(seed: int) -> None:
    tr, segs = _merged_walker(seed)
    kw = dict(alignment="icp")
    clean = build_stamp(list(tr.segments_odom), tr.sensor_origins_odom, tr.speed_mps, icp_min_inlier_fraction=0.0,
                        **kw)
    merged = build_stamp(segs, tr.sensor_origins_odom, tr.speed_mps, icp_min_inlier_fraction=0.0, **kw)
    kept = build_stamp(segs, tr.sensor_origins_odom, tr.speed_mps, **kw)  # default 0.8
    # ICP converges on the car's half of the returns: without the test the walker goes in
    assert merged.used[20] and merged.icp_results[20].inlier_fraction < 0.6
    cells = [int(r.stamp.levels[0].sum()) for r in (clean, merged, kept)]
    assert cells[1] >= cells[0] + 10
    assert not kept.used[20] and kept.skipped[20].startswith("icp: inlier fraction 0.")
    assert kept.icp_results[20] is not None and kept.icp_results[20].converged
    assert kept.n_used == len(segs) - 1
    assert abs(cells[2] - cells[0]) <= 3


def test_clean_car_pass_loses_no_segment_to_the_inlier_test() -> None:
    """On a clean pass every segment fits the reference with nearly all its returns: the test
    at 0.8 leaves none out and gives the same stamp as no test."""
    tr = synthetic_track("car", np.random.default_rng(1), n_scans=30, dt_s=0.1)
    a = build_stamp(tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps, alignment="icp",
                    icp_min_inlier_fraction=0.0)
    b = build_stamp(tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps, alignment="icp",
                    icp_min_inlier_fraction=0.8)
    assert a.used.all() and b.used.all()
    for la, lb in zip(a.stamp.levels, b.stamp.levels, strict=True):
        np.testing.assert_array_equal(la, lb)


def test_motion_alignment_leaves_out_a_neighbours_segments() -> None:
    """A few-return walker whose track holds ten scans of a neighbour 1.5 m to its side (an
    association swap): with the residual test they are left out and the stamp stays compact."""
    rng = np.random.default_rng(11)
    n, dt = 300, 1 / 37.5
    t = np.arange(n) * dt
    centre = np.column_stack([8.0 + 1.4 * t, np.full(n, 5.0)])
    segs = []
    for k in range(n):
        ang = rng.uniform(0, 2 * np.pi, int(rng.integers(1, 3)))
        segs.append(centre[k] + 0.25 * np.column_stack([np.cos(ang), np.sin(ang)]))
    swapped = list(range(15, n, 30))
    for k in swapped:
        segs[k] = segs[k] + np.array([0.0, 1.5])
    origins = np.zeros((n, 2))
    plain = build_stamp(segs, origins, 1.4, stamps_s=t, alignment="motion", motion_max_residual_m=0.0)
    tested = build_stamp(segs, origins, 1.4, stamps_s=t, alignment="motion")  # default 0.5
    assert plain.used[swapped].all()
    assert not tested.used[swapped].any() and tested.n_used == n - len(swapped)
    assert all(tested.skipped[k].startswith("motion: centroid more than 0.5 m") for k in swapped)
    assert int(tested.stamp.levels[0].sum()) < int(plain.stamp.levels[0].sum())
    pts = np.vstack(tested.aligned_stamp_frame())
    assert np.hypot(pts[:, 0], pts[:, 1]).max() < 0.6
