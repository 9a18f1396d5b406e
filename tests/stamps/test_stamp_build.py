"""Stamps of synthetic tracks: alignment recovered, car stamps bigger and longer than pedestrians'."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.geometry.icp import kabsch_2d
from trackstamp.records import Pose2D
from trackstamp.stamps.build import build_stamp
from trackstamp.stamps.features import FEATURE_NAMES, stamp_features
from trackstamp.stamps.synthetic import synthetic_track


def _build(tr, **kw):
    return build_stamp(tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps, 3, **kw)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_car_alignment_recovers_object_shape(seed: int) -> None:
    """Aligned returns match the true object-frame returns up to one rigid transform (the
    reference frame is arbitrary), to within a fraction of a level-0 cell."""
    print("seed", seed)
    tr = synthetic_track("car", np.random.default_rng(seed), n_scans=50, dt_s=0.1)
    res = _build(tr)
    assert res.ok and res.n_used == len(tr.segments_odom)
    ks = np.flatnonzero(res.used)
    truth = np.vstack([tr.odom_T_object[k].inverse().apply(tr.segments_odom[k]) for k in ks])
    est = np.vstack([res.ref_T_odom[k].apply(tr.segments_odom[k]) for k in ks])
    r, t = kabsch_2d(truth, est)
    d = truth @ r.T + t - est
    err = np.hypot(d[:, 0], d[:, 1])
    assert np.median(err) < 0.15
    assert np.percentile(err, 90) < 0.3


def test_stamp_levels_shapes_and_frame() -> None:
    tr = synthetic_track("car", np.random.default_rng(0), n_scans=50, dt_s=0.1)
    res = _build(tr)
    st = res.stamp
    assert [lv.shape for lv in st.levels] == [(80, 80), (40, 40), (20, 20)]
    assert [lo.shape for lo in st.log_odds] == [(80, 80), (40, 40), (20, 20)]
    assert st.track_id == 3 and st.res0_m == 0.15 and st.max_speed_mps == tr.speed_mps
    for lv, lo in zip(st.levels, st.log_odds, strict=True):
        np.testing.assert_array_equal(lv, lo > 0)
    # principal axis: the stamp frame's x spread dominates, centroid at the origin
    pts = np.vstack(res.aligned_stamp_frame())
    np.testing.assert_allclose(pts.mean(axis=0), 0.0, atol=1e-9)
    assert pts[:, 0].std() > 2 * pts[:, 1].std()
    # the car box is 4.5 m long: occupied extent along x at level 0 close to it
    ii = np.nonzero(st.levels[0])[0]
    assert 3.8 < (ii.max() - ii.min() + 1) * 0.15 < 5.5


def test_car_bigger_and_longer_than_pedestrian() -> None:
    rng = np.random.default_rng(42)
    cars = [stamp_features(_build(synthetic_track("car", rng, n_scans=40)).stamp) for _ in range(4)]
    peds = [stamp_features(_build(synthetic_track("pedestrian", rng, n_scans=40)).stamp)
            for _ in range(4)]
    cars, peds = np.array(cars), np.array(peds)
    i_cells = FEATURE_NAMES.index("max_num_cells")
    i_asp = FEATURE_NAMES.index("min_asp_ratio")
    i_speed = FEATURE_NAMES.index("max_speed")
    assert cars[:, i_cells].min() > peds[:, i_cells].max()
    assert cars[:, i_asp].max() < peds[:, i_asp].min()
    assert cars[:, i_speed].min() > peds[:, i_speed].max()


def test_failed_icp_segment_is_counted_and_left_out() -> None:
    tr = synthetic_track("bike", np.random.default_rng(5), n_scans=30)
    segs = list(tr.segments_odom)
    rng = np.random.default_rng(6)
    c = segs[10].mean(axis=0)
    segs[10] = c + rng.uniform(-15, 15, (25, 2))  # clutter, not the bike: no correspondences
    res = build_stamp(segs, tr.sensor_origins_odom, tr.speed_mps)
    assert res.ok and not res.used[10]
    assert res.skipped[10].startswith("icp: too few inliers")
    assert res.icp_results[10] is not None and not res.icp_results[10].converged
    assert res.n_failed == 1 and res.n_used == len(segs) - 1
    clean = build_stamp(list(tr.segments_odom), tr.sensor_origins_odom, tr.speed_mps)
    # the bad segment did not leak into the grid
    assert abs(int(res.stamp.levels[0].sum()) - int(clean.stamp.levels[0].sum())) <= 3


def test_single_segment_track_builds() -> None:
    seg = np.array([[5.0, 0.0], [5.0, 0.1], [5.1, 0.2], [5.2, 0.2]])
    res = build_stamp([seg], np.zeros((1, 2)), 1.0)
    assert res.ok and res.n_used == 1 and res.icp_results == (None,)
    assert res.stamp.levels[0].sum() >= 1


def test_tiny_and_collinear_segments_give_no_stamp_with_reason() -> None:
    tiny = [np.array([[1.0, 1.0]]), np.array([[1.0, 1.0], [1.1, 1.0]])]
    res = build_stamp(tiny, np.zeros((2, 2)), 1.0)
    assert not res.ok and res.stamp is None and "no segment" in res.reason
    assert res.skipped[0].startswith("too few points")
    x = np.linspace(0, 2, 20)
    line = np.column_stack([x, 2 * x + 1])
    res = build_stamp([line, line + 0.1], np.zeros((2, 2)), 1.0)
    assert not res.ok and "collinear" in res.skipped[0]


def test_short_segments_after_reference_are_skipped() -> None:
    tr = synthetic_track("car", np.random.default_rng(2), n_scans=10)
    segs = list(tr.segments_odom)
    segs[3] = segs[3][:2]
    res = build_stamp(segs, tr.sensor_origins_odom, tr.speed_mps)
    assert not res.used[3] and res.skipped[3] == "too few points (2 < 3)"
    assert res.icp_results[3] is None


def test_bad_input_raises() -> None:
    seg = np.random.default_rng(0).normal(size=(5, 2))
    with pytest.raises(ValueError, match="sensor origins"):
        build_stamp([seg, seg], np.zeros((1, 2)), 1.0)
    with pytest.raises(ValueError, match="non-finite"):
        build_stamp([np.full((3, 2), np.nan)], np.zeros((1, 2)), 1.0)
    with pytest.raises(ValueError, match="divisible"):
        build_stamp([seg], np.zeros((1, 2)), 1.0, size_cells=81)
    with pytest.raises(ValueError, match="max_speed"):
        build_stamp([seg], np.zeros((1, 2)), float("nan"))


def test_identity_reference_frame() -> None:
    tr = synthetic_track("bike", np.random.default_rng(8), n_scans=12)
    res = _build(tr)
    assert res.ref_T_odom[res.reference_index] == Pose2D.identity()


@pytest.mark.parametrize("seed", [0, 4])
def test_end_on_approach_with_few_returns_stays_aligned(seed) -> None:
    """A car front (1.3 m, slightly curved) approaching end-on at 4.5 m/s, 37.5 scans/s, with
    3-4 returns at first and 1-2 for a few scans: a few centimetres of ICP slip along the face
    over one scan period must not derail the motion prior (seed 4 used to keep 2 of 200)."""
    print("seed", seed)
    rng = np.random.default_rng(seed)
    dt, n, v = 1 / 37.5, 200, 4.5
    sizes = [4, 3, 3, 2, 1, 2, 2, 1] + list(rng.integers(3, 9, n - 8))
    segs, ts = [], []
    for k in range(n):
        y = 30.0 - v * k * dt
        xs = np.sort(rng.uniform(-0.65, 0.65, int(sizes[k])))
        ys = y + 0.25 * (xs / 0.65) ** 2
        segs.append(np.column_stack([xs + 2.0, ys]) + rng.normal(0, 0.03, (xs.size, 2)))
        ts.append(k * dt)
    r = build_stamp(segs, np.zeros((n, 2)), 4.5, stamps_s=np.array(ts))
    n_big = sum(s.shape[0] >= 3 for s in segs)
    assert r.n_used >= 0.95 * n_big, (r.n_used, n_big)
    pts = np.vstack(r.aligned_stamp_frame())
    extent = np.percentile(pts, 98, axis=0) - np.percentile(pts, 2, axis=0)
    assert extent[0] < 1.5 and extent[1] < 0.45, extent  # the face, not a smear along the path
