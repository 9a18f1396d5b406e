"""ICP: generate a shape, move it by a known transform, recover the transform; failures say so."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from trackstamp.geometry.icp import IcpResult, icp_2d, kabsch_2d
from trackstamp.records import Pose2D


def l_shape(rng: np.random.Generator, n: int = 120, length: float = 4.5, width: float = 1.8,
            noise: float = 0.01) -> np.ndarray:
    """Points on the two near sides of a box (a car seen from a corner), with range noise."""
    n1 = int(n * length / (length + width))
    a = np.column_stack([rng.uniform(0, length, n1), np.zeros(n1)])
    b = np.column_stack([np.zeros(n - n1), rng.uniform(0, width, n - n1)])
    return np.vstack([a, b]) + rng.normal(0, noise, (n, 2))


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_recovers_known_transform(seed: int) -> None:
    rng = np.random.default_rng(seed)
    print("seed", seed)
    target = l_shape(rng) + np.array([10.0, -3.0])
    true = Pose2D(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2))
    # source = true^-1 applied to target points (subsampled, with fresh noise)
    pick = rng.choice(target.shape[0], 80, replace=False)
    source = true.inverse().apply(target[pick]) + rng.normal(0, 0.005, (80, 2))
    res = icp_2d(source, target, max_correspondence_m=1.0)
    assert isinstance(res, IcpResult)
    assert res.converged, res.reason
    est = res.target_T_source
    assert abs(est.x_m - true.x_m) < 0.02 and abs(est.y_m - true.y_m) < 0.02
    assert abs(est.yaw_rad - true.yaw_rad) < 0.01
    assert res.rmse_m < 0.03
    assert res.n_inliers == 80 and res.inlier_fraction == 1.0
    assert res.reason == ""


def test_initial_guess_and_tree_reuse() -> None:
    rng = np.random.default_rng(7)
    target = l_shape(rng)
    true = Pose2D(2.0, 1.0, 0.5)  # too far for identity start with a 0.5 m gate
    source = true.inverse().apply(target)
    tree = cKDTree(target)
    res = icp_2d(source, target, Pose2D(1.9, 1.1, 0.45), target_tree=tree)
    assert res.converged
    np.testing.assert_allclose(res.target_T_source.as_array(), true.as_array(), atol=1e-6)


def test_outliers_rejected() -> None:
    rng = np.random.default_rng(11)
    target = l_shape(rng)
    true = Pose2D(0.1, -0.05, 0.05)
    source = true.inverse().apply(target[:100])
    source = np.vstack([source, rng.uniform(5, 8, (10, 2))])  # 10 far outliers
    res = icp_2d(source, target, max_correspondence_m=0.3)
    assert res.converged
    assert res.n_inliers == 100
    assert res.inlier_fraction == pytest.approx(100 / 110)
    np.testing.assert_allclose(res.target_T_source.as_array(), true.as_array(), atol=1e-6)


def test_kabsch_matches_svd() -> None:
    rng = np.random.default_rng(3)
    p = rng.normal(size=(30, 2))
    q = Pose2D(0.4, -1.0, 2.5).apply(p) + rng.normal(0, 0.05, (30, 2))
    r, t = kabsch_2d(p, q)
    pc, qc = p.mean(0), q.mean(0)
    u, _, vt = np.linalg.svd((p - pc).T @ (q - qc))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r_svd = vt.T @ np.diag([1.0, d]) @ u.T
    np.testing.assert_allclose(r, r_svd, atol=1e-12)
    np.testing.assert_allclose(t, qc - r_svd @ pc, atol=1e-12)


def test_too_few_points_fails() -> None:
    res = icp_2d(np.array([[0.0, 0.0], [1.0, 0.0]]), np.random.default_rng(0).normal(size=(20, 2)))
    assert not res.converged and "too few points" in res.reason
    assert res.n_iterations == 0


def test_no_overlap_fails() -> None:
    rng = np.random.default_rng(5)
    target = l_shape(rng)
    res = icp_2d(target + 50.0, target)
    assert not res.converged and "too few inliers" in res.reason
    assert res.n_inliers == 0 and res.rmse_m == float("inf")


def test_collinear_is_degenerate() -> None:
    x = np.linspace(0, 3, 30)
    line = np.column_stack([x, 0.5 * x])
    rng = np.random.default_rng(2)
    res = icp_2d(line + 0.01, np.vstack([line, rng.normal(size=(10, 2))]))
    assert not res.converged and "collinear" in res.reason
    same = icp_2d(np.zeros((5, 2)), l_shape(rng))
    assert not same.converged and "coincide" in same.reason


def test_iteration_budget_reported() -> None:
    rng = np.random.default_rng(9)
    target = l_shape(rng)
    source = Pose2D(0.3, 0.2, 0.15).inverse().apply(target)
    res = icp_2d(source, target, max_iterations=1)
    assert not res.converged and "no convergence" in res.reason
    assert res.n_iterations == 1


def test_bad_shapes_raise() -> None:
    with pytest.raises(ValueError):
        icp_2d(np.zeros((5, 3)), np.zeros((5, 2)))
    nan = np.full((5, 2), np.nan)
    assert not icp_2d(nan, np.random.default_rng(0).normal(size=(5, 2))).converged


def test_prepared_target_and_tree_path_match_plain_call() -> None:
    """An IcpTarget (also one grown by extend) and a call given a cKDTree (only checked: the
    compiled search needs none) give the same alignment as the plain call."""
    from trackstamp.geometry.icp import IcpTarget

    rng = np.random.default_rng(21)
    target = l_shape(rng) + np.array([3.0, -1.2])
    true = Pose2D(0.2, -0.1, 0.08)
    source = true.inverse().apply(target[rng.choice(target.shape[0], 50, replace=False)])
    source += rng.normal(0, 0.005, source.shape)
    plain = icp_2d(source, target)
    grown = IcpTarget(target[:30])
    grown.extend(target[30:])
    assert grown.n == target.shape[0] and grown.degeneracy() == ""
    np.testing.assert_array_equal(grown.points_xy, target)
    tree = icp_2d(source, target, target_tree=cKDTree(target))
    for res in (plain, icp_2d(source, IcpTarget(target)), icp_2d(source, grown), tree):
        assert res.converged, res.reason
        np.testing.assert_allclose(res.target_T_source.as_array(), true.as_array(), atol=0.02)
        np.testing.assert_allclose(res.target_T_source.as_array(),
                                   plain.target_T_source.as_array(), atol=1e-9)
        assert res.n_iterations == plain.n_iterations and res.n_inliers == plain.n_inliers
        assert res.rmse_m == pytest.approx(plain.rmse_m, abs=1e-9)


def test_all_partners_in_one_point_keep_the_rotation() -> None:
    """Three source returns that all pair with one target point leave the rotation free
    (atan2(0, 0) of a zero moment matrix): the step keeps the start's rotation and moves the
    centroid onto that point, instead of an arbitrary turn."""
    target = np.array([[0.0, 0.0], [0.4, 0.1], [0.8, 0.35]])
    source = np.array([[0.35, 0.05], [0.45, 0.12], [0.41, 0.2]])  # all nearest to [0.4, 0.1]
    c = source.mean(axis=0)
    for yaw0 in (0.0, 0.3):
        # start: turned by yaw0 about the source centroid
        t0 = c - Pose2D(0.0, 0.0, yaw0).apply(c[None])[0]
        res = icp_2d(source, target, Pose2D(float(t0[0]), float(t0[1]), yaw0),
                     max_correspondence_m=0.2)
        assert res.converged, res.reason
        assert res.target_T_source.yaw_rad == pytest.approx(yaw0, abs=1e-12)
        np.testing.assert_allclose(res.target_T_source.apply(source).mean(axis=0), [0.4, 0.1],
                                   atol=1e-12)


def test_rmse_is_that_of_the_inlier_pairs_at_the_estimate() -> None:
    """The residual (summed from the pairs' moments) equals the RMS nearest-neighbour distance
    of the inlier source points at the returned estimate, computed directly."""
    rng = np.random.default_rng(31)
    target = l_shape(rng) + np.array([4.0, 2.0])
    true = Pose2D(0.15, -0.1, 0.06)
    source = true.inverse().apply(target[rng.choice(target.shape[0], 60, replace=False)])
    source = np.vstack([source + rng.normal(0, 0.01, source.shape), [[20.0, 20.0], [21.0, 19.0]]])
    res = icp_2d(source, target, max_correspondence_m=0.4, tolerance=1e-9)
    assert res.converged, res.reason
    d, _ = cKDTree(target).query(res.target_T_source.apply(source))
    inl = d <= 0.4
    assert res.n_inliers == int(inl.sum()) == 60
    assert res.rmse_m == pytest.approx(float(np.sqrt(np.mean(d[inl] ** 2))), rel=1e-9)


def test_far_from_the_origin_same_alignment_and_degeneracy() -> None:
    """Sets kilometres from the frame's origin align as near it (coordinates are taken about
    each set's first point), and coincident points there are still degenerate."""
    rng = np.random.default_rng(41)
    target = l_shape(rng)
    true = Pose2D(0.2, 0.1, 0.05)
    source = true.inverse().apply(target[rng.choice(target.shape[0], 70, replace=False)])
    near = icp_2d(source, target)
    shift = Pose2D(3000.0, -2000.0, 0.0)
    far = icp_2d(shift.apply(source), shift.apply(target))
    assert near.converged and far.converged
    # target_T_source far = shift ∘ near ∘ shift^-1: the same rotation, source points moved alike
    np.testing.assert_allclose(far.target_T_source.apply(shift.apply(source)),
                               shift.apply(near.target_T_source.apply(source)), atol=1e-6)
    assert far.n_iterations == near.n_iterations and far.rmse_m == pytest.approx(near.rmse_m,
                                                                                  abs=1e-7)
    same = icp_2d(np.full((6, 2), 3000.25), shift.apply(target))
    assert not same.converged and "coincide" in same.reason


def test_tree_of_another_set_raises() -> None:
    rng = np.random.default_rng(4)
    target = l_shape(rng)
    with pytest.raises(ValueError, match="target_tree"):
        icp_2d(target, target, target_tree=cKDTree(target[:10]))
