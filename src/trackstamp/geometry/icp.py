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
``[s, 1, sx^2, sy^2] @ A(pose) @ [q; |q|^2; 1]``, with both factors built once per call: per
iteration it costs a few microseconds, where building a ``cKDTree`` costs 10-200 us and each
query 20-100 us (measured here). Larger problems, or a caller's tree (egomotion reuses one per
map), use ``cKDTree.query`` with ``distance_upper_bound``.

Why the loop is written the way it is (its cost is numpy's per-call overhead, ~0.5-1 us a
call, not arithmetic): per iteration there are five numpy calls (two products and an argmin
for the partners, one ``take`` and one product for all the moments of the inlier pairs), the
gate is a virtual target point at exactly the gate distance (no boolean masks), and the 2 x 2
algebra is plain Python floats. Source and target are taken about their first point, not their
mean (no reduction needed, and coordinates stay within the set's extent for precision far from
the frame's origin). The residual is summed from the last pairs' moments at the final
estimate, so the converged call ends without another distance matrix.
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
    estimate (inf when there are none): when converged the pairs of the last step (found at
    most ``tolerance`` away, or exactly there when they repeated), else the pairs found at the
    estimate; ``n_inliers`` counts those source points with a target point within
    ``max_correspondence_m``; ``inlier_fraction = n_inliers / n_source``.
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


def _degeneracy_of_sums(n: float, sx: float, sy: float, sxx: float, sxy: float, syy: float
                        ) -> str:
    """``_degeneracy_of`` the principal axes of n points given their sums (about any origin
    near them): of x, y, x^2, xy and y^2."""
    mx, my = sx / n, sy / n
    cxx, cxy, cyy = sxx / n - mx * mx, sxy / n - mx * my, syy / n - my * my
    mid = 0.5 * (cxx + cyy)
    rad = math.hypot(0.5 * (cxx - cyy), cxy)
    return _degeneracy_of(math.sqrt(max(mid + rad, 0.0)), math.sqrt(max(mid - rad, 0.0)))


def degeneracy(points_xy: np.ndarray) -> str:
    """``""`` if the (N, 2) set constrains a rigid 2D alignment, else why not."""
    if points_xy.shape[0] < 2:
        return "degenerate: fewer than 2 points"
    return _degeneracy_of(*principal_stds(points_xy))


class IcpTarget:
    """A target point set prepared once for any number of ``icp_2d`` calls, growable.

    Holds ``g = [q; |q|^2; 1]`` (4, M) of the points ``q`` about a fixed origin (the first
    point given: coordinates stay within the set's extent, so the dense squared distances and
    the moment sums keep their precision however far the set is from the frame's origin), and
    its transpose ``rows`` (M, 4), each with one spare column / row for the gate (``gated``).
    ``g`` is the dense squared distances' factor (contiguous for the matrix product), ``rows``
    taken at the partners the Kabsch moments' side; ``g @ g^T`` gives the sums of the
    degeneracy test. ``extend`` appends points into capacity-doubling buffers, so an
    accumulating reference (the stamp builder's) costs O(new points) per segment, not O(all)
    per ICP call.
    """

    def __init__(self, points_xy: np.ndarray) -> None:
        pts = np.asarray(points_xy, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"IcpTarget needs (M, 2) points, got {pts.shape}")
        self.origin = (0.0, 0.0)
        self.n = 0
        self._xy = pts  # grows into a buffer on the first extend
        cap = pts.shape[0] + 1  # one spare column / row for the gate
        self._g = np.empty((4, cap))
        self._rows = np.empty((cap, 4))
        self._gram: list | None = None  # g @ g^T as nested lists, when up to date
        self._tree: cKDTree | None = None
        self._fill(pts)

    def _fill(self, pts: np.ndarray) -> None:
        n0, n1 = self.n, self.n + pts.shape[0]
        blk = self._g[:, n0:n1]
        q = blk[:2]
        if n0 == 0 and n1:
            ox, oy = pts[0].tolist()
            if math.isfinite(ox) and math.isfinite(oy):
                self.origin = (ox, oy)
                np.subtract(pts.T, pts[:1].T, out=q)
            else:
                q[...] = pts.T
        else:
            np.subtract(pts.T, np.array(self.origin)[:, None], out=q)
        np.multiply(q, q, out=blk[2:])
        np.add(blk[2], blk[3], out=blk[2])
        blk[3] = 1.0
        self._rows[n0:n1] = blk.T
        self._g[:, n1] = 0.0  # the gate's column / row (``gated``)
        self._rows[n1] = 0.0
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
        if n1 + 1 > self._rows.shape[0] or self._xy.shape[0] < self._rows.shape[0]:
            cap = max(2 * self._rows.shape[0], n1 + 1, 64)
            g, rows, xy = np.empty((4, cap)), np.empty((cap, 4)), np.empty((cap, 2))
            g[:, :n0], rows[:n0], xy[:n0] = self._g[:, :n0], self._rows[:n0], self._xy[:n0]
            self._g, self._rows, self._xy = g, rows, xy
        self._xy[n0:n1] = pts
        self._fill(pts)

    def _moments(self) -> list:
        """``g @ g^T`` (4 x 4 nested lists): [0][3], [1][3] the coordinate sums, [3][3] the
        count, [0][0], [0][1], [1][1] the second moments (about ``origin``)."""
        if self._gram is None:
            g = self._g[:, : self.n]
            self._gram = np.dot(g, g.T).tolist()
        return self._gram

    @property
    def finite(self) -> bool:
        """Whether all points are finite (the sum of the |q|^2, all >= 0, is finite)."""
        return math.isfinite(self._moments()[2][3])

    @property
    def points_xy(self) -> np.ndarray:
        """(M, 2) the points, as given."""
        return self._xy[: self.n]

    @property
    def g(self) -> np.ndarray:
        """(4, M) ``[q; |q|^2; 1]``, q the points minus ``origin``."""
        return self._g[:, : self.n]

    def gated(self, max_d2: float) -> tuple[np.ndarray, np.ndarray]:
        """(``g`` (4, M + 1), ``rows`` (M + 1, 4)) with a virtual last point
        ``[0, 0, max_d2, 0]``: against the source factor ``[s, 1, sx^2, sy^2] A(pose)`` (the
        1 meets ``max_d2``) it is at squared distance exactly ``max_d2`` whatever the pose, so
        ``argmin`` lands on index M (no partner) just when every real target point is farther
        than the gate (real ones win ties); in the moment sums its zeros leave out the
        unpaired source points."""
        n = self.n
        self._g[2, n] = self._rows[n, 2] = max_d2
        return self._g[:, : n + 1], self._rows[: n + 1]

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
        (qxx, qxy, _, qx), (_, qyy, _, qy) = self._moments()[:2]
        return _degeneracy_of_sums(n, qx, qy, qxx, qxy, qyy)


def _failed(tx: float, ty: float, yaw: float, n_src: int, reason: str, n_it: int,
            n_in: int = 0, rmse: float = math.inf) -> IcpResult:
    """The result of an alignment that did not converge, at its last estimate."""
    return IcpResult(Pose2D(tx, ty, math.remainder(yaw, 2.0 * math.pi)), False, rmse, n_it,
                     n_in, n_in / n_src if n_src else 0.0, reason)


def _set_pose(a: np.ndarray, c: float, s: float, ux: float, uy: float) -> None:
    """Fill the pose entries of A (5, 4): ``[s, 1, sx^2, sy^2] @ A @ [q; |q|^2; 1]`` is then
    ``|R s + u - q|^2`` (R = [[c, -s], [s, c]]); the constant entries are set once."""
    a[0, 0] = a[1, 1] = -2.0 * c
    a[0, 1] = -2.0 * s
    a[1, 0] = 2.0 * s
    a[0, 3] = 2.0 * (c * ux + s * uy)  # 2 R^T u
    a[1, 3] = 2.0 * (c * uy - s * ux)
    a[2, 0] = -2.0 * ux
    a[2, 1] = -2.0 * uy
    a[2, 3] = ux * ux + uy * uy


def _tree_partners(tree: cKDTree, sm: np.ndarray, a3: np.ndarray, c: float, s: float,
                   tx: float, ty: float, max_d: float) -> np.ndarray:
    """Partner index (N,) from the tree (tree.n where none within max_d) of the source
    ``sm[:2]`` (about s0) moved by rotation (c, s) and translation (tx, ty) into the tree's
    frame."""
    a3[0, 0] = a3[1, 1] = c
    a3[0, 1] = s
    a3[1, 0] = -s
    a3[2, 0] = tx
    a3[2, 1] = ty
    return tree.query(sm[:3].T @ a3, k=1, distance_upper_bound=max_d)[1]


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
    if not tgt.finite:
        return _failed(tx, ty, yaw, n_src, "non-finite input points", 0)
    need = max(int(min_inliers), 2)
    if n_src < need or n_tgt < need:
        if not math.isfinite(float(src.sum())):
            return _failed(tx, ty, yaw, n_src, "non-finite input points", 0)
        return _failed(tx, ty, yaw, n_src,
                       f"too few points (source {n_src}, target {n_tgt}, need {need})", 0)
    # the source about its first point s0 (coordinates within the segment's extent, whatever
    # the frame): sm (5, N) = [sx; sy; 1; sx^2; sy^2]. Transposed, it is the dense squared
    # distances' source factor; times the partners' target rows, the moments of the pairs
    sm = np.empty((5, n_src))
    np.subtract(src.T, src[:1].T, out=sm[:2])
    sm[2] = 1.0
    np.multiply(sm[:2], sm[:2], out=sm[3:])
    (sxx, sxy, sx), (_, syy, sy), _ = np.dot(sm[:3], sm[:3].T).tolist()
    s0x, s0y = src[0].tolist()
    if not math.isfinite(sxx + syy + s0x + s0y):  # squares >= 0: finite iff all points are
        return _failed(tx, ty, yaw, n_src, "non-finite input points", 0)
    why = _degeneracy_of_sums(n_src, sx, sy, sxx, sxy, syy)
    if why:
        return _failed(tx, ty, yaw, n_src, f"source {why}", 0)
    why = tgt.degeneracy()
    if why:
        return _failed(tx, ty, yaw, n_src, f"target {why}", 0)
    if target_tree is not None and target_tree.n != n_tgt:
        raise ValueError("target_tree does not hold target_xy")
    ox, oy = tgt.origin
    max_d = float(max_correspondence_m)
    max_d2 = max_d * max_d
    # g_tgt (4, M + 1) = [q; |q|^2; 1] about the target's origin (ox, oy) and the gate's
    # virtual partner, rows (M + 1, 4) its transpose: squared distances are
    # [s, 1, sx^2, sy^2] @ A(pose) @ g_tgt, the moments of the pairs sm @ rows[partners]
    g_tgt, rows = tgt.gated(max_d2)
    take = rows.take
    dot, cos, sin, atan2 = np.dot, math.cos, math.sin, math.atan2
    f_src = sm.T
    a = np.zeros((5, 4))  # A(pose), refilled in place
    a[2, 2] = a[3, 3] = a[4, 3] = 1.0
    a3 = np.zeros((3, 2))  # tree path: the moved source is [s, 1] @ a3, in the target's frame

    # the estimate is kept both as (yaw, tx, ty), target_T_source in the given frames, and as
    # (c, s, ux, uy): its rotation and the translation u = R s0 + t - o between the source
    # about s0 and the target about o
    c, s = cos(yaw), sin(yaw)
    ux, uy = c * s0x - s * s0y + tx - ox, s * s0x + c * s0y + ty - oy
    dense = target_tree is None and n_src * n_tgt <= BRUTE_FORCE_MAX_PAIRS
    d2 = np.empty((n_src, n_tgt + 1) if dense else (0, 0))  # squared distances, refilled
    converged = False
    n_it = 0
    tol = float(tolerance)
    prev_key = b""
    mom: list = []
    for n_it in range(1, int(max_iterations) + 1):
        # partners: index of each source point's nearest target point, n_tgt (the virtual
        # one) when none is within max_d
        if dense:
            a[0, 0] = a[1, 1] = -2.0 * c  # as _set_pose, inlined (most of the call's time)
            a[0, 1] = -2.0 * s
            a[1, 0] = 2.0 * s
            a[0, 3] = 2.0 * (c * ux + s * uy)
            a[1, 3] = 2.0 * (c * uy - s * ux)
            a[2, 0] = -2.0 * ux
            a[2, 1] = -2.0 * uy
            a[2, 3] = ux * ux + uy * uy
            idx = dot(dot(f_src, a), g_tgt, out=d2).argmin(axis=1)
        else:
            idx = _tree_partners(target_tree if target_tree is not None else tgt.tree(), sm, a3,
                                 c, s, ux + ox, uy + oy, max_d)
        key = idx.tobytes()
        if key == prev_key:
            # the same pairs as the last step, whose exact solution is the current estimate:
            # the next increment would be zero
            converged = True
            break
        prev_key = key
        # moments of the inlier pairs (the virtual partner's zeros drop the others): rows
        # sx, sy, 1, sx^2, sy^2 of the source times columns qx, qy, |q|^2, 1 of the partners
        mom = dot(sm, take(idx, axis=0)).tolist()
        (pxqx, pxqy, _, px), (pyqx, pyqy, _, py), (qx, qy, _, n_in) = mom[:3]
        if n_in < n_src:
            n_in = int(n_in)
            if n_in < need:
                return _failed(tx, ty, yaw, n_src, f"too few inliers ({n_in} < {need}) within "
                               f"{max_correspondence_m} m", n_it, n_in)
            inl = idx < n_tgt
            why = _degeneracy_of_sums(n_in, px, py, mom[3][3], float(dot(sm[0, inl], sm[1, inl])),
                                      mom[4][3])
            if why:
                return _failed(tx, ty, yaw, n_src, f"inliers {why}", n_it, n_in)
        # Kabsch in closed form (as ``_kabsch_moments``); the increment new ∘ old^-1 has
        # rotation (cd, sd) and translation (dx, dy)
        h_sin = pxqy - pyqx - (px * qy - py * qx) / n_in
        h_cos = pxqx + pyqy - (px * qx + py * qy) / n_in
        if math.hypot(h_sin, h_cos) >= ROTATION_MIN_STRENGTH_M2 * n_in:
            theta = atan2(h_sin, h_cos)
            cn, sn = cos(theta), sin(theta)
            cd, sd = cn * c + sn * s, sn * c - cn * s
            dth = atan2(sd, cd)
            c, s = cn, sn
        else:
            # every inlier pairs with one target point: any rotation fits as well, and
            # atan2(0, 0) would turn the source arbitrarily. Keep the current rotation and move
            # the inliers' centroid onto that point (the least-squares step closest to the
            # current estimate, as ICP keeps the start along any unobservable direction)
            cd, sd, dth = 1.0, 0.0, 0.0
        ux = (qx - c * px + s * py) / n_in
        uy = (qy - s * px - c * py) / n_in
        # the new estimate in the given frames: t = u + o - R s0
        tx_new = ux + ox - (c * s0x - s * s0y)
        ty_new = uy + oy - (s * s0x + c * s0y)
        dx = tx_new - (cd * tx - sd * ty)
        dy = ty_new - (sd * tx + cd * ty)
        tx, ty = tx_new, ty_new
        yaw += dth
        if abs(dx) < tol and abs(dy) < tol and abs(dth) < tol:
            converged = True
            break

    if not converged:
        # the pairs at the final estimate
        if dense:
            _set_pose(a, c, s, ux, uy)
            idx = dot(dot(f_src, a), g_tgt, out=d2).argmin(axis=1)
        else:
            idx = _tree_partners(target_tree if target_tree is not None else tgt.tree(), sm, a3,
                                 c, s, ux + ox, uy + oy, max_d)
        mom = dot(sm, take(idx, axis=0)).tolist()
    # the inlier pairs' squared distances at the final estimate, summed from their moments:
    # when converged these are the last solved pairs (exactly the pairs there when they
    # repeated; else the estimate moved less than the tolerance since they were found)
    (pxqx, pxqy, _, px), (pyqx, pyqy, _, py), (qx, qy, q2, n_in) = mom[:3]
    n_in = int(n_in)
    if n_in:
        ssq = (mom[3][3] + mom[4][3] + q2 - (n_src - n_in) * max_d2 + n_in * (ux * ux + uy * uy)
               + 2.0 * ((c * ux + s * uy) * px + (c * uy - s * ux) * py)
               - 2.0 * (c * (pxqx + pyqy) + s * (pxqy - pyqx)) - 2.0 * (ux * qx + uy * qy))
        rmse = math.sqrt(max(ssq, 0.0) / n_in)
    else:
        rmse = math.inf
    if not converged:
        return _failed(tx, ty, yaw, n_src, f"no convergence within {max_iterations} iterations",
                       n_it, n_in, rmse)
    return IcpResult(Pose2D(tx, ty, math.remainder(yaw, 2.0 * math.pi)), True, rmse, n_it, n_in,
                     n_in / n_src, "")
