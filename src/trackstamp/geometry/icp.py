"""2D point-to-point ICP (Besl & McKay 1992) with outlier rejection.

Written by hand rather than taken from small_gicp because small_gicp works on 3D clouds: its
plane-based modes return an identity that reports "converged" on planar (z = 0) data, and its
point-to-point mode needs a 3D cloud and tree per call. Track segments are tens of points, and
it reports *why* an alignment failed (too few inliers, no convergence, degenerate geometry),
which the stamp builder records per segment. ``trackstamp bench icp`` compares both on the same
pairs.

Each iteration: map the source with the current estimate, find each source point's nearest
target point (pairs farther apart than ``max_correspondence_m`` are rejected as outliers), and
solve the rigid transform minimising the squared distances of the inlier pairs in closed form
(Kabsch / Umeyama without scale). In 2D the SVD solution with the reflection correction
reduces exactly to ``theta = atan2(H01 - H10, H00 + H11)`` with
``H = sum (p - p_mean)(q - q_mean)^T``; it is always a proper rotation, so no SVD call is
needed. The closed form is solved from the *original* source points to their current partners
(the absolute transform, the same minimiser as the increment from the moved points).

Why the nearest neighbours are mostly not a KD-tree: a track segment (tens of points) against
a segment or a track's accumulated reference (up to ~1000 points) is at most a few ten
thousand pairs, and the whole matrix of squared distances is one matrix product,
``[s, 1, |s|^2] @ A(pose) @ [q; |q|^2; 1]``, with both factors built once per call: per
iteration it costs a few microseconds, where building a ``cKDTree`` costs 10-200 us and each
query 20-100 us (measured here). Larger problems, or a caller's tree (egomotion reuses one per
map), use ``cKDTree.query`` with ``distance_upper_bound``.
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
#: Up to this many source x target pairs (and no tree given), nearest neighbours come from the
#: dense matrix of squared distances; above it from a cKDTree built for the call.
BRUTE_FORCE_MAX_PAIRS = 60_000
#: Rotation is unobservable when ``hypot(H01 - H10, H00 + H11)`` of the Kabsch moments is below
#: this many m^2 per pair: all source points then pair with one target point (H is 0 up to
#: rounding, ~1e-15 m^2 per pair; real pairings give >= 1e-6 m^2 per pair, mm spreads) and
#: atan2(0, 0) would be an arbitrary turn; the step then keeps the current rotation.
ROTATION_MIN_STRENGTH_M2 = 1e-12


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
    n = p_xy.shape[0]
    a = np.ones((n, 3))
    a[:, :2] = p_xy
    b = np.ones((n, 4))
    b[:, :2] = q_xy
    theta, tx, ty, _ = _kabsch_moments((a.T @ b).tolist())
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]]), np.array([tx, ty])


def _kabsch_moments(m: list) -> tuple[float, float, float, float]:
    """(theta, tx, ty, strength) of the least-squares rigid ``q ≈ R(theta) p + t`` from the
    moment matrix ``m = sum [p, 1]^T [q, z, 1]`` (3 x 4 as nested lists; the column of z, any
    per-point value, is ignored). ``strength`` =
    ``hypot(H01 - H10, H00 + H11)`` (m^2): zero when the rotation is undetermined (all partners
    ``q`` in one point)."""
    (pxqx, pxqy, _, px), (pyqx, pyqy, _, py), (qx, qy, _, n) = m
    h00 = pxqx - px * qx / n
    h01 = pxqy - px * qy / n
    h10 = pyqx - py * qx / n
    h11 = pyqy - py * qy / n
    theta = math.atan2(h01 - h10, h00 + h11)
    c, s = math.cos(theta), math.sin(theta)
    return (theta, (qx - c * px + s * py) / n, (qy - s * px - c * py) / n,
            math.hypot(h01 - h10, h00 + h11))


def _axis_stds(cxx: float, cxy: float, cyy: float) -> tuple[float, float]:
    """(major, minor) standard deviations from the entries of a 2 x 2 covariance."""
    mid = 0.5 * (cxx + cyy)
    rad = math.hypot(0.5 * (cxx - cyy), cxy)
    return math.sqrt(max(mid + rad, 0.0)), math.sqrt(max(mid - rad, 0.0))


def principal_stds(points_xy: np.ndarray) -> tuple[float, float]:
    """(major, minor) standard deviations of an (N, 2) set along its principal axes."""
    d = points_xy - points_xy.mean(axis=0)
    (cxx, cxy), (_, cyy) = (d.T @ d / points_xy.shape[0]).tolist()
    return _axis_stds(cxx, cxy, cyy)


def _degeneracy_of(major: float, minor: float) -> str:
    if major < DEGENERATE_SPREAD_M:
        return "degenerate: all points coincide"
    if minor < DEGENERATE_AXIS_RATIO * major:
        return "degenerate: points are collinear (translation along the line is unobservable)"
    return ""


def degeneracy(points_xy: np.ndarray) -> str:
    """``""`` if the (N, 2) set constrains a rigid 2D alignment, else why not."""
    if points_xy.shape[0] < 2:
        return "degenerate: fewer than 2 points"
    return _degeneracy_of(*principal_stds(points_xy))


class IcpTarget:
    """A target point set prepared once for any number of ``icp_2d`` calls, growable.

    Holds ``g = [q; |q|^2; 1]`` (4, M), the points ``q`` about a fixed origin (the mean of the
    first points given): its columns are both the dense squared distances' factor and, taken
    at the partners, the Kabsch moments' side; ``g @ g^T`` gives the sums of the degeneracy
    test. ``extend`` appends points into capacity-doubling buffers, so an accumulating
    reference (the stamp builder's) costs O(new points) per segment, not O(all) per ICP call.
    """

    def __init__(self, points_xy: np.ndarray) -> None:
        pts = np.asarray(points_xy, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"IcpTarget needs (M, 2) points, got {pts.shape}")
        n = pts.shape[0]
        ox, oy = (np.add.reduce(pts, axis=0) / n).tolist() if n else (0.0, 0.0)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            ox = oy = 0.0
        self.origin = (ox, oy)
        self.n = 0
        self._xy = pts  # grows into a buffer on the first extend
        self._g = np.empty((4, n + 1))  # one spare column for the gate (``g_gated``)
        self._gram: list | None = None  # g @ g^T as nested lists, when up to date
        self._tree: cKDTree | None = None
        self._fill(pts)

    def _fill(self, pts: np.ndarray) -> None:
        n0, n1 = self.n, self.n + pts.shape[0]
        blk = self._g[:, n0:n1]
        np.subtract(pts.T, ((self.origin[0],), (self.origin[1],)), out=blk[:2])
        blk[2] = np.einsum("ij,ij->j", blk[:2], blk[:2])
        blk[3] = 1.0
        self.n = n1
        self._gram = None
        self._tree = None

    def extend(self, points_xy: np.ndarray) -> None:
        """Append (K, 2) points."""
        pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        k = pts.shape[0]
        if k == 0:
            return
        n0, n1 = self.n, self.n + k
        if n1 + 1 > self._g.shape[1] or self._xy.shape[0] < self._g.shape[1]:
            cap = max(2 * self._g.shape[1], n1 + 1, 64)
            g, xy = np.empty((4, cap)), np.empty((cap, 2))
            g[:, :n0], xy[:n0] = self._g[:, :n0], self._xy[:n0]
            self._g, self._xy = g, xy
        self._xy[n0:n1] = pts
        self._fill(pts)

    def _moments(self) -> list:
        if self._gram is None:
            g = self.g
            self._gram = (g @ g.T).tolist()
        return self._gram

    @property
    def finite(self) -> bool:
        """Whether all points are finite."""
        return math.isfinite(sum(map(sum, self._moments())))

    @property
    def points_xy(self) -> np.ndarray:
        """(M, 2) the points, as given."""
        return self._xy[: self.n]

    @property
    def g(self) -> np.ndarray:
        """(4, M) ``[q; |q|^2; 1]``, q the points minus ``origin``."""
        return self._g[:, : self.n]

    def g_gated(self, max_d2: float) -> np.ndarray:
        """(4, M + 1) ``g`` and a last column ``[0, 0, max_d2, 0]``: with the source factor
        ``[s, 1, |s|^2]`` (the 1 meets ``max_d2``) it is a virtual partner at squared distance
        exactly ``max_d2`` whatever the pose, so ``argmin`` lands on index M (no partner) just
        when every real target point is farther than the gate (real ones win ties)."""
        n = self.n
        self._g[:, n] = (0.0, 0.0, max_d2, 0.0)
        return self._g[:, : n + 1]

    def tree(self) -> cKDTree:
        """A cKDTree of the points (built on first use after a change)."""
        if self._tree is None:
            self._tree = cKDTree(self.points_xy)
        return self._tree

    def degeneracy(self) -> str:
        """``""`` if the set constrains a rigid alignment, else why not (as ``degeneracy``)."""
        n = self.n
        if n < 2:
            return "degenerate: fewer than 2 points"
        m = self._moments()
        sx, sy = m[0][3] / n, m[1][3] / n
        return _degeneracy_of(*_axis_stds(m[0][0] / n - sx * sx, m[0][1] / n - sx * sy,
                                          m[1][1] / n - sy * sy))


def icp_2d(
    source_xy: np.ndarray,
    target_xy: np.ndarray | IcpTarget,
    initial: Pose2D | None = None,
    *,
    max_iterations: int = 50,
    max_correspondence_m: float = 0.5,
    tolerance: float = 1e-6,
    min_inliers: int = 3,
    target_tree: cKDTree | None = None,
) -> IcpResult:
    """Align ``source_xy`` (N, 2) onto ``target_xy`` (M, 2, or an ``IcpTarget`` prepared for
    many calls); returns ``target_T_source``.

    ``initial`` is the starting ``target_T_source`` (identity if None). ``tolerance`` bounds the
    last increment's translation (m) and rotation (rad). Pass ``target_tree`` (a cKDTree of
    ``target_xy``) to reuse a tree across calls. Never raises on bad geometry: the result says
    it did not converge and why. A step where every inlier pairs with one and the same target
    point (rotation unobservable) keeps the current rotation and moves their centroid onto it.
    """
    src = np.asarray(source_xy, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 2:
        raise ValueError(f"icp_2d needs (N, 2) source points, got {src.shape}")
    tgt = target_xy if isinstance(target_xy, IcpTarget) else IcpTarget(target_xy)
    if initial is None:
        yaw = tx = ty = 0.0
    else:
        yaw, tx, ty = float(initial.yaw_rad), float(initial.x_m), float(initial.y_m)
    n_src, n_tgt = src.shape[0], tgt.n

    def fail(reason: str, n_it: int, n_in: int = 0, rmse: float = float("inf")) -> IcpResult:
        frac = n_in / n_src if n_src else 0.0
        return IcpResult(Pose2D(tx, ty, math.remainder(yaw, 2.0 * math.pi)), False, rmse, n_it,
                         n_in, frac, reason)

    if not tgt.finite:
        return fail("non-finite input points", 0)
    need = max(int(min_inliers), 2)
    if n_src < need or n_tgt < need:
        if not math.isfinite(float(src.sum())):
            return fail("non-finite input points", 0)
        return fail(f"too few points (source {n_src}, target {n_tgt}, need {need})", 0)
    # the source about its mean (sx, sy): f_t (4, N) = [s; 1; |s|^2]
    sx, sy = (np.add.reduce(src, axis=0) / n_src).tolist()
    if not (math.isfinite(sx) and math.isfinite(sy)):
        return fail("non-finite input points", 0)
    f_t = np.empty((4, n_src))
    s_c = f_t[:2]
    np.subtract(src.T, ((sx,), (sy,)), out=s_c)
    f_t[2] = 1.0
    f_t[3] = np.einsum("ij,ij->j", s_c, s_c)
    (cxx, cxy), (_, cyy) = (s_c @ s_c.T).tolist()
    why = _degeneracy_of(*_axis_stds(cxx / n_src, cxy / n_src, cyy / n_src))
    if why:
        return fail(f"source {why}", 0)
    why = tgt.degeneracy()
    if why:
        return fail(f"target {why}", 0)
    if target_tree is not None and target_tree.n != n_tgt:
        raise ValueError("target_tree does not hold target_xy")
    s_t = f_t[:3]  # [s; 1]
    ox, oy = tgt.origin
    # g_tgt (4, M) = [q; |q|^2; 1], q about the target's origin (ox, oy): squared distances are
    # f_t^T @ A(pose) @ g_tgt, and the Kabsch moments s_t @ g_tgt[:, partners]^T
    g_tgt = tgt.g
    max_d = float(max_correspondence_m)
    max_d2 = max_d * max_d
    dense = target_tree is None and n_src * n_tgt <= BRUTE_FORCE_MAX_PAIRS
    a = np.zeros((4, 4))  # A(pose), refilled in place
    if dense:
        f_src = f_t.T
        g_gate = tgt.g_gated(max_d2)
        a[2, 2] = a[3, 3] = 1.0
    else:
        tree = target_tree if target_tree is not None else tgt.tree()
        a3 = a[:3, :2]
        s_h = s_t.T

    def nearest(c: float, s: float, ux: float, uy: float) -> tuple[np.ndarray, np.ndarray, bool]:
        """(squared distances: (N, M + 1) matrix or (N,) to the partners, partner index (N,),
        n_tgt where none within max_d, whether all have one) with the centred source moved to
        ``R s + u`` (R = [[c, -s], [s, c]]), in the target's centred frame."""
        if dense:
            a[0, 0] = a[1, 1] = -2.0 * c
            a[0, 1] = -2.0 * s
            a[1, 0] = 2.0 * s
            a[0, 3] = 2.0 * (c * ux + s * uy)  # 2 R^T u
            a[1, 3] = 2.0 * (c * uy - s * ux)
            a[2, 0] = -2.0 * ux
            a[2, 1] = -2.0 * uy
            a[2, 3] = ux * ux + uy * uy
            d2m = (f_src @ a) @ g_gate
            idx = d2m.argmin(axis=1)
            return d2m, idx, bool(idx.max() < n_tgt)
        a3[0, 0] = a3[1, 1] = c
        a3[0, 1] = s
        a3[1, 0] = -s
        a3[2, 0] = ux + ox
        a3[2, 1] = uy + oy
        dist, idx = tree.query(s_h @ a3, k=1, distance_upper_bound=max_d)
        return dist * dist, idx, bool(idx.max() < n_tgt)

    # the estimate is kept both as (yaw, tx, ty), target_T_source in the given frames, and as
    # (c, s, ux, uy): its rotation and the centred translation u = R s_mean + t - o
    c, s = math.cos(yaw), math.sin(yaw)
    ux, uy = c * sx - s * sy + tx - ox, s * sx + c * sy + ty - oy
    converged = False
    n_it = 0
    tol = float(tolerance)
    two_pi = 2.0 * math.pi
    prev_key = b""
    for n_it in range(1, int(max_iterations) + 1):
        d2, idx, all_in = nearest(c, s, ux, uy)
        key = idx.tobytes()
        if key == prev_key:
            # the same pairs as the last step, whose exact solution is the current estimate:
            # the next increment would be zero
            converged = True
            break
        prev_key = key
        if all_in:
            n_in = n_src
            mom = (s_t @ g_tgt.take(idx, axis=1).T).tolist()
        else:
            inl = idx < n_tgt
            n_in = int(np.count_nonzero(inl))
            if n_in < need:
                return fail(f"too few inliers ({n_in} < {need}) within {max_correspondence_m} m",
                            n_it, n_in)
            p = s_t[:, inl]
            (pxx, pxy, px), (_, pyy, py), _ = (p @ p.T).tolist()
            mx, my = px / n_in, py / n_in
            why = _degeneracy_of(*_axis_stds(pxx / n_in - mx * mx, pxy / n_in - mx * my,
                                             pyy / n_in - my * my))
            if why:
                return fail(f"inliers {why}", n_it, n_in)
            mom = (p @ g_tgt.take(idx[inl], axis=1).T).tolist()
        theta, ux, uy, strength = _kabsch_moments(mom)
        if strength < ROTATION_MIN_STRENGTH_M2 * n_in:
            # every inlier pairs with one target point: any rotation fits as well, and
            # atan2(0, 0) would turn the source arbitrarily. Keep the current rotation and move
            # the inliers' centroid onto that point (the least-squares step closest to the
            # current estimate, as ICP keeps the start along any unobservable direction)
            (_, _, _, px), (_, _, _, py), (qx, qy, _, _) = mom
            theta = yaw
            ux = (qx - (c * px - s * py)) / n_in
            uy = (qy - (s * px + c * py)) / n_in
        # the new absolute estimate, in the given frames: t = u + o - R s_mean
        c, s = math.cos(theta), math.sin(theta)
        tx_new = ux + ox - (c * sx - s * sy)
        ty_new = uy + oy - (s * sx + c * sy)
        # the increment new ∘ old^-1, for the convergence test
        dth = math.remainder(theta - yaw, two_pi)
        cd, sd = math.cos(dth), math.sin(dth)
        dx = tx_new - (cd * tx - sd * ty)
        dy = ty_new - (sd * tx + cd * ty)
        tx, ty = tx_new, ty_new
        yaw += dth
        if abs(dx) < tol and abs(dy) < tol and abs(dth) < tol:
            converged = True
            break

    if not converged:
        d2, idx, all_in = nearest(c, s, ux, uy)
    # when converged, the last pairs' distances are those at the final estimate (to within the
    # tolerance, or exactly when the pairs repeated): no extra query
    if dense:
        d2 = d2[np.arange(n_src), idx]
    if all_in:
        n_in = n_src
        rmse = math.sqrt(max(float(np.add.reduce(d2)), 0.0) / n_src)
    else:
        inl = idx < n_tgt
        n_in = int(np.count_nonzero(inl))
        rmse = (math.sqrt(max(float(np.add.reduce(d2[inl])), 0.0) / n_in) if n_in
                else float("inf"))
    if not converged:
        return fail(f"no convergence within {max_iterations} iterations", n_it, n_in, rmse)
    return IcpResult(Pose2D(tx, ty, math.remainder(yaw, 2.0 * math.pi)), True, rmse, n_it, n_in,
                     n_in / n_src, "")
