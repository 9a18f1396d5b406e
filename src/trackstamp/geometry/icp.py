"""2D point-to-point ICP (Besl & McKay 1992) with a KD-tree and outlier rejection.

Written by hand rather than taken from small_gicp because small_gicp works on 3D clouds: its
plane-based modes return an identity that reports "converged" on planar (z = 0) data, and its
point-to-point mode needs a 3D cloud and tree per call. Track segments are tens of points, so a
small vectorised numpy loop with scipy's ``cKDTree`` is as fast, and it reports *why* an
alignment failed (too few inliers, no convergence, degenerate geometry), which the stamp
builder records per segment. ``trackstamp bench icp`` compares both on the same pairs.

Each iteration: map the source with the current estimate, find each source point's nearest
target point (``cKDTree.query`` with ``distance_upper_bound = max_correspondence_m``: pairs
farther apart are rejected as outliers), and solve the rigid transform minimising the squared
distances of the inlier pairs in closed form (Kabsch / Umeyama without scale). In 2D the SVD
solution with the reflection correction reduces exactly to
``theta = atan2(H01 - H10, H00 + H11)`` with ``H = sum (p - p_mean)(q - q_mean)^T``; it is
always a proper rotation, so no SVD call is needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from trackstamp.records import Pose2D

#: A point set is degenerate (collinear or coincident) when its minor-axis standard deviation is
#: below this fraction of its major-axis one: rotation or translation along the line is then
#: unobservable and any answer would only echo the initial guess.
DEGENERATE_AXIS_RATIO = 1e-3
#: Points closer than this (m) to each other count as one: a set with all points within it is
#: degenerate whatever its shape.
DEGENERATE_SPREAD_M = 1e-6
#: Below this many source x target pairs, nearest neighbours come from a dense distance matrix.
BRUTE_FORCE_MAX_PAIRS = 6000


@dataclass(frozen=True)
class IcpResult:
    """Outcome of one alignment.

    ``target_T_source`` maps source points into the target frame (the last estimate, also when
    not converged). ``rmse_m`` is the root-mean-square distance of the inlier pairs at that
    estimate (inf when there are none); ``n_inliers`` counts source points with a target point
    within ``max_correspondence_m``; ``inlier_fraction = n_inliers / n_source``.
    ``converged`` is True only when the increment (each translation component in m and the
    rotation in rad) fell below ``tolerance``, or the correspondences repeated exactly (the
    next increment would be zero), within
    ``max_iterations`` with at least ``min_inliers`` inliers; otherwise ``reason`` says why
    (it is ``""`` when converged).
    """

    target_T_source: Pose2D
    converged: bool
    rmse_m: float
    n_iterations: int
    n_inliers: int
    inlier_fraction: float
    reason: str = ""


def kabsch_2d(p_xy: np.ndarray, q_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid (R (2, 2), t (2,)) with ``q ≈ R p + t`` for paired (N, 2) points."""
    theta, tx, ty = _kabsch_params(p_xy, q_xy)
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]]), np.array([tx, ty])


def _kabsch_params(p_xy: np.ndarray, q_xy: np.ndarray) -> tuple[float, float, float]:
    """(theta, tx, ty) of the least-squares rigid transform, from one 3x3 moment matrix."""
    n = p_xy.shape[0]
    a = np.empty((n, 3))
    a[:, :2] = p_xy
    a[:, 2] = 1.0
    b = np.empty((n, 3))
    b[:, :2] = q_xy
    b[:, 2] = 1.0
    # m = [[sum p q^T, sum p], [sum q^T, n]]
    (pxqx, pxqy, px), (pyqx, pyqy, py), (qx, qy, _) = (a.T @ b).tolist()
    h00 = pxqx - px * qx / n
    h01 = pxqy - px * qy / n
    h10 = pyqx - py * qx / n
    h11 = pyqy - py * qy / n
    theta = math.atan2(h01 - h10, h00 + h11)
    c, s = math.cos(theta), math.sin(theta)
    return theta, (qx - c * px + s * py) / n, (qy - s * px - c * py) / n


def principal_stds(points_xy: np.ndarray) -> tuple[float, float]:
    """(major, minor) standard deviations of an (N, 2) set along its principal axes."""
    n = points_xy.shape[0]
    (sx, sy) = points_xy.sum(axis=0).tolist()
    (sxx, sxy), (_, syy) = (points_xy.T @ points_xy).tolist()
    a = sxx / n - (sx / n) ** 2
    b = sxy / n - (sx / n) * (sy / n)
    cc = syy / n - (sy / n) ** 2
    mid = 0.5 * (a + cc)
    rad = math.hypot(0.5 * (a - cc), b)
    return math.sqrt(max(mid + rad, 0.0)), math.sqrt(max(mid - rad, 0.0))


def degeneracy(points_xy: np.ndarray) -> str:
    """``""`` if the (N, 2) set constrains a rigid 2D alignment, else why not."""
    if points_xy.shape[0] < 2:
        return "degenerate: fewer than 2 points"
    major, minor = principal_stds(points_xy)
    if major < DEGENERATE_SPREAD_M:
        return "degenerate: all points coincide"
    if minor < DEGENERATE_AXIS_RATIO * major:
        return "degenerate: points are collinear (translation along the line is unobservable)"
    return ""


def _affine_t(yaw: float, tx: float, ty: float) -> np.ndarray:
    """(3, 2) matrix M with [p, 1] @ M = R(yaw) p + t."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s], [-s, c], [tx, ty]])


def _nearest_fn(tgt: np.ndarray, n_src: int, max_d: float, tree: cKDTree | None):
    """A function (K, 2) -> (dist (K,), idx (K,)) of nearest target points, inf beyond max_d.

    Small problems (a segment onto a segment) use a dense distance matrix, which beats a
    KD-tree's per-call overhead; larger ones (or a given tree) use ``cKDTree.query``.
    """
    if tree is None and n_src * tgt.shape[0] <= BRUTE_FORCE_MAX_PAIRS:
        origin = tgt.mean(axis=0)
        tc = tgt - origin
        tt = np.einsum("ij,ij->i", tc, tc)
        rows = np.arange(n_src)
        max_d2 = max_d * max_d

        def dense(moved: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            m = moved - origin
            d2 = np.einsum("ij,ij->i", m, m)[:, None] - 2.0 * (m @ tc.T) + tt
            idx = d2.argmin(axis=1)
            best = np.maximum(d2[rows, idx], 0.0)
            dist = np.sqrt(best)
            dist[best > max_d2] = np.inf
            return dist, idx

        return dense
    if tree is None:
        tree = cKDTree(tgt)
    elif tree.n != tgt.shape[0]:
        raise ValueError("target_tree does not hold target_xy")

    def query(moved: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return tree.query(moved, k=1, distance_upper_bound=max_d)

    return query


def icp_2d(
    source_xy: np.ndarray,
    target_xy: np.ndarray,
    initial: Pose2D | None = None,
    *,
    max_iterations: int = 50,
    max_correspondence_m: float = 0.5,
    tolerance: float = 1e-6,
    min_inliers: int = 3,
    target_tree: cKDTree | None = None,
) -> IcpResult:
    """Align ``source_xy`` (N, 2) onto ``target_xy`` (M, 2); returns ``target_T_source``.

    ``initial`` is the starting ``target_T_source`` (identity if None). ``tolerance`` bounds the
    last increment's translation (m) and rotation (rad). Pass ``target_tree`` (a cKDTree of
    ``target_xy``) to reuse a tree across calls. Never raises on bad geometry: the result says
    it did not converge and why.
    """
    src = np.asarray(source_xy, dtype=np.float64)
    tgt = np.asarray(target_xy, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 2 or tgt.ndim != 2 or tgt.shape[1] != 2:
        raise ValueError(f"icp_2d needs (N, 2) and (M, 2) points, got {src.shape} and {tgt.shape}")
    if initial is None:
        yaw = tx = ty = 0.0
    else:
        yaw, tx, ty = float(initial.yaw_rad), float(initial.x_m), float(initial.y_m)
    n_src = src.shape[0]

    def pose() -> Pose2D:
        return Pose2D(tx, ty, math.atan2(math.sin(yaw), math.cos(yaw)))

    def fail(reason: str, n_it: int, n_in: int = 0, rmse: float = float("inf")) -> IcpResult:
        frac = n_in / n_src if n_src else 0.0
        return IcpResult(pose(), False, rmse, n_it, n_in, frac, reason)

    if not (math.isfinite(float(src.sum())) and math.isfinite(float(tgt.sum()))):
        return fail("non-finite input points", 0)
    need = max(int(min_inliers), 2)
    if n_src < need or tgt.shape[0] < need:
        return fail(f"too few points (source {n_src}, target {tgt.shape[0]}, need {need})", 0)
    for name, pts in (("source", src), ("target", tgt)):
        why = degeneracy(pts)
        if why:
            return fail(f"{name} {why}", 0)
    nearest = _nearest_fn(tgt, n_src, float(max_correspondence_m), target_tree)

    converged = False
    n_it = 0
    dist = np.empty(0)
    inl = np.empty(0, dtype=bool)
    tol = float(tolerance)
    src_h = np.empty((n_src, 3))
    src_h[:, :2] = src
    src_h[:, 2] = 1.0
    prev_pairs = None
    for n_it in range(1, int(max_iterations) + 1):
        moved = src_h @ _affine_t(yaw, tx, ty)
        dist, idx = nearest(moved)
        inl = dist < np.inf
        pairs = np.where(inl, idx, -1)
        if prev_pairs is not None and np.array_equal(pairs, prev_pairs):
            # the same pairs as the last step, whose exact solution is the current estimate:
            # the next increment would be zero
            converged = True
            break
        prev_pairs = pairs
        n_in = int(np.count_nonzero(inl))
        if n_in == n_src:
            p, q = moved, tgt[idx]
        else:
            if n_in < need:
                return fail(f"too few inliers ({n_in} < {need}) within {max_correspondence_m} m",
                            n_it, n_in)
            p, q = moved[inl], tgt[idx[inl]]
            why = degeneracy(p)
            if why:
                return fail(f"inliers {why}", n_it, n_in)
        dth, dx, dy = _kabsch_params(p, q)
        c, s = math.cos(dth), math.sin(dth)
        tx, ty = c * tx - s * ty + dx, s * tx + c * ty + dy
        yaw += dth
        if abs(dx) < tol and abs(dy) < tol and abs(dth) < tol:
            converged = True
            break

    if not converged:
        dist, _ = nearest(src_h @ _affine_t(yaw, tx, ty))
        inl = dist < np.inf
    # when converged, the last pairs' distances are those at the final estimate (to within the
    # tolerance, or exactly when the pairs repeated): no extra query
    n_in = int(np.count_nonzero(inl))
    rmse = float(np.sqrt(np.mean(dist[inl] ** 2))) if n_in else float("inf")
    if not converged:
        return fail(f"no convergence within {max_iterations} iterations", n_it, n_in, rmse)
    return IcpResult(pose(), True, rmse, n_it, n_in, n_in / n_src, "")
