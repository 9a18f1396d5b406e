"""2D point-to-point ICP (Besl & McKay 1992) with outlier rejection, compiled with numba.

Why by hand rather than a library's ICP: the one maintained ICP installed, small_gicp, works on
3D clouds: its plane-based modes return an identity that reports "converged" on planar
(z = 0) data, its point-to-point mode needs a 3D cloud and a k-d tree built per call, and it
does not say *why* an alignment failed (too few inliers, no convergence, degenerate geometry),
which the stamp builder records per segment. ``trackstamp bench icp`` compares both on the same
pairs (same answers; small_gicp's converged flag is false on 5 % of them).

Why compiled (numba, ``cache=True``): the sets are small (a track segment of tens of points
against a segment or a track's thinned accumulated reference of up to ~1000), so a numpy loop's
cost was numpy's per-call overhead (~0.5-1 us a call, five calls an iteration), not arithmetic;
it stayed 1.4-1.5x slower than small_gicp's C++. The whole alignment is now one compiled call
(``_icp_kernel``); the compiled code is cached on disk next to this file, so other processes
(joblib workers, later runs) load it instead of compiling again.

Each iteration: map the source with the current estimate, find each source point's nearest
target point (pairs farther apart than ``max_correspondence_m`` are outliers and dropped; a
point exactly at the gate is kept; among equally near target points the first one), and solve
the rigid transform minimising the squared distances of the inlier pairs in closed form
(Kabsch / Umeyama without scale). In 2D the SVD solution with the reflection correction reduces
exactly to ``theta = atan2(H01 - H10, H00 + H11)`` with ``H = sum (p - p_mean)(q - q_mean)^T``;
it is always a proper rotation, so no SVD. The closed form is solved from the *original* source
points to their current partners (the absolute transform). It stops when the increment (each
translation component and the rotation) is below ``tolerance``, or the partners repeat exactly
(the next increment would be zero). Source and target are taken about their first point
(coordinates stay within the set's extent, for precision far from the frame's origin).

Nearest neighbours: a uniform grid of the target, built per call (a counting sort, O(M);
cells about two point spacings wide, at least a quarter of the gate), searched from each
point's cell outwards ring by ring until no unsearched cell can hold a nearer point, starting
from the last partner's distance. It is exact: the same partners as comparing all pairs (ties
to the first target point). Measured (``trackstamp bench icp`` pairs, 17k recorded stamp-builder
calls): comparing all pairs below a size threshold saved nothing at any threshold, and for all
sizes was 1.9x / 4.6x slower; so there is one search. Not scipy's cKDTree: compiled code
cannot call it, and building one costs 10-200 us per call, the whole budget here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from trackstamp.records import Pose2D

#: A point set is degenerate (collinear or coincident) when its minor-axis standard deviation is
#: below this fraction of its major-axis one: rotation or translation along the line is then
#: unobservable and any answer would only echo the initial guess.
DEGENERATE_AXIS_RATIO = 1e-3
#: Points closer than this (m) to each other count as one: a set with all points within it is
#: degenerate whatever its shape.
DEGENERATE_SPREAD_M = 1e-6
#: The search grid has at most this many cells per target point (plus GRID_MIN_CELLS): its
#: cells grow when the target is sparse over a large extent.
GRID_CELLS_PER_POINT = 4
GRID_MIN_CELLS = 64
#: Grid cells are at least ``max_correspondence_m / GRID_MAX_RINGS`` wide: a point with no
#: partner searches at most about that many rings of cells around its own.
GRID_MAX_RINGS = 4.0
#: Rotation is unobservable when ``hypot(H01 - H10, H00 + H11)`` of the Kabsch moments is below
#: this many m^2 per pair: all source points then pair with one target point (H is 0 up to
#: rounding, ~1e-15 m^2 per pair; real pairings give >= 1e-6 m^2 per pair, mm spreads) and
#: atan2(0, 0) would be an arbitrary turn; the step then keeps the current rotation.
ROTATION_MIN_STRENGTH_M2 = 1e-12

# (The constants above are compiled into the kernels: changing them at run time has no effect.
# ``error_model="numpy"`` only drops the division-by-zero checks: no divisor here can be zero,
# the cell width is > 0 and point counts are >= 2.)

# outcomes of ``_icp_kernel`` (its first return value)
_CONVERGED, _NON_FINITE, _TOO_FEW_POINTS, _SOURCE_DEGENERATE, _TARGET_DEGENERATE = 0, 1, 2, 3, 4
_TOO_FEW_INLIERS, _INLIERS_DEGENERATE, _NO_CONVERGENCE = 5, 6, 7
#: ``_degeneracy_code`` -> reason
_DEGENERACY = ("", "degenerate: all points coincide",
               "degenerate: points are collinear (translation along the line is unobservable)")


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


@njit(cache=True, error_model="numpy")
def _degeneracy_code(n, sx, sy, sxx, sxy, syy):  # pragma: no cover - compiled
    """0 if n points with these sums (about any origin near them: of x, y, x^2, xy, y^2)
    constrain a rigid alignment, 1 if they coincide, 2 if collinear (index of _DEGENERACY)."""
    mx, my = sx / n, sy / n
    cxx, cxy, cyy = sxx / n - mx * mx, sxy / n - mx * my, syy / n - my * my
    mid = 0.5 * (cxx + cyy)
    rad = math.hypot(0.5 * (cxx - cyy), cxy)
    major, minor = math.sqrt(max(mid + rad, 0.0)), math.sqrt(max(mid - rad, 0.0))
    if major < DEGENERATE_SPREAD_M:
        return 1
    if minor < DEGENERATE_AXIS_RATIO * major:
        return 2
    return 0


@njit(cache=True, error_model="numpy")
def _rotation_moments(n, px, py, qx, qy, pxqx, pxqy, pyqx, pyqy):  # pragma: no cover
    """(H01 - H10, H00 + H11) of the centred cross-covariance of n pairs from their sums
    (of p, q and the products p_a q_b): the rotation is ``atan2`` of them."""
    return (pxqy - pyqx - (px * qy - py * qx) / n, pxqx + pyqy - (px * qx + py * qy) / n)


@njit(cache=True, error_model="numpy")
def _build_grid(tq, max_d):  # pragma: no cover - compiled
    """(x0, y0, cell_m, nx, ny, start (nx * ny + 1,), order (M,)) of the (M, 2) points ``tq``:
    the points of cell (ix, iy) are ``order[start[ix * ny + iy]:start[ix * ny + iy + 1]]``,
    in increasing index. Cells are about two point spacings wide for points along curves
    (``2 (width + height) / M``), at least ``max_d / GRID_MAX_RINGS`` (a point with no partner
    searches at most that many rings) and few enough (``GRID_CELLS_PER_POINT``)."""
    m = tq.shape[0]
    x0 = x1 = tq[0, 0]
    y0 = y1 = tq[0, 1]
    for j in range(1, m):
        x0, x1 = min(x0, tq[j, 0]), max(x1, tq[j, 0])
        y0, y1 = min(y0, tq[j, 1]), max(y1, tq[j, 1])
    h = max(2.0 * ((x1 - x0) + (y1 - y0)) / m, 1e-9)
    if max_d < math.inf:
        h = max(h, max_d / GRID_MAX_RINGS)
    max_cells = GRID_CELLS_PER_POINT * m + GRID_MIN_CELLS
    while (math.floor((x1 - x0) / h) + 1.0) * (math.floor((y1 - y0) / h) + 1.0) > max_cells:
        h *= 2.0
    nx, ny = int((x1 - x0) / h) + 1, int((y1 - y0) / h) + 1
    cell = np.empty(m, np.int64)
    start = np.zeros(nx * ny + 1, np.int64)
    for j in range(m):
        k = int((tq[j, 0] - x0) / h) * ny + int((tq[j, 1] - y0) / h)
        cell[j] = k
        start[k + 1] += 1
    for k in range(nx * ny):
        start[k + 1] += start[k]
    fill = start[:-1].copy()
    order = np.empty(m, np.int64)
    for j in range(m):
        order[fill[cell[j]]] = j
        fill[cell[j]] += 1
    return x0, y0, h, nx, ny, start, order


@njit(cache=True, error_model="numpy")
def _scan(k0, k1, order, tq, mx, my, best, bj):  # pragma: no cover - compiled
    """(best, bj) updated with the target points ``order[k0:k1]``: the squared distance and
    index of the nearest to (mx, my), ties to the first index."""
    for k in range(k0, k1):
        j = order[k]
        dx, dy = mx - tq[j, 0], my - tq[j, 1]
        dd = dx * dx + dy * dy
        if dd < best or (dd == best and j < bj):
            best, bj = dd, j
    return best, bj


@njit(cache=True, error_model="numpy")
def _partners(sp, tq, c, s, ux, uy, max_d2, x0, y0, h, nx, ny, start, order,
              idx):  # pragma: no cover - compiled
    """Write into ``idx`` (N,) each source point's nearest target point (M when none is within
    the gate; ties: the first index), the source ``sp`` (N, 2) moved by rotation (c, s) and
    translation (ux, uy); True if ``idx`` did not change.

    The search goes from the point's cell of the grid (``_build_grid``) outwards ring by ring,
    until the nearest a point outside the rings searched can be is farther than the best so
    far (at most the gate), which starts at the last partner's distance (ICP moves little
    between iterations)."""
    n_tgt = tq.shape[0]
    same = True
    for i in range(sp.shape[0]):
        mx = c * sp[i, 0] - s * sp[i, 1] + ux
        my = s * sp[i, 0] + c * sp[i, 1] + uy
        best, bj = max_d2, n_tgt
        j = idx[i]
        if 0 <= j < n_tgt:
            dx, dy = mx - tq[j, 0], my - tq[j, 1]
            dd = dx * dx + dy * dy
            if dd <= best:
                best, bj = dd, j
        fx, fy = (mx - x0) / h, (my - y0) / h
        # beyond the gate from the grid's box: no partner (also catches nan)
        lim = math.sqrt(max_d2) / h + 1.0
        if fx > -lim and fx < nx + lim and fy > -lim and fy < ny + lim:
            ix = min(max(int(math.floor(fx)), 0), nx - 1)
            iy = min(max(int(math.floor(fy)), 0), ny - 1)
            r = 0
            while True:  # ring r: the cells at Chebyshev distance r from (ix, iy)
                for cx in range(max(ix - r, 0), min(ix + r + 1, nx)):
                    col = cx * ny
                    if cx == ix - r or cx == ix + r:  # a whole column of the ring
                        best, bj = _scan(start[col + max(iy - r, 0)],
                                         start[col + min(iy + r, ny - 1) + 1], order, tq,
                                         mx, my, best, bj)
                    else:  # its bottom and top cells
                        if iy - r >= 0:
                            best, bj = _scan(start[col + iy - r], start[col + iy - r + 1],
                                             order, tq, mx, my, best, bj)
                        if iy + r < ny:
                            best, bj = _scan(start[col + iy + r], start[col + iy + r + 1],
                                             order, tq, mx, my, best, bj)
                # the nearest a point outside the rings searched can be (cells beyond the
                # grid's edge hold none), shrunk a little against rounding
                lb = math.inf
                if ix - r > 0:
                    lb = min(lb, fx - (ix - r))
                if ix + r + 1 < nx:
                    lb = min(lb, (ix + r + 1) - fx)
                if iy - r > 0:
                    lb = min(lb, fy - (iy - r))
                if iy + r + 1 < ny:
                    lb = min(lb, (iy + r + 1) - fy)
                lb *= h * (1.0 - 1e-9)
                if lb * lb > best:
                    break
                r += 1
        if idx[i] != bj:
            same = False
            idx[i] = bj
    return same


@njit(cache=True, error_model="numpy")
def _all_finite(xy):  # pragma: no cover - compiled
    """Whether every coordinate of the (N, 2) points is finite."""
    for j in range(xy.shape[0]):
        if not (math.isfinite(xy[j, 0]) and math.isfinite(xy[j, 1])):
            return False
    return True


@njit(cache=True, error_model="numpy")
def _about_first_point(xy):  # pragma: no cover - compiled
    """(xy - xy[0] (N, 2), its ``_degeneracy_code``) of (N, 2) points."""
    n = xy.shape[0]
    out = np.empty((n, 2))
    sx = sy = sxx = sxy = syy = 0.0
    for i in range(n):
        a, b = xy[i, 0] - xy[0, 0], xy[i, 1] - xy[0, 1]
        out[i, 0], out[i, 1] = a, b
        sx, sy, sxx, sxy, syy = sx + a, sy + b, sxx + a * a, sxy + a * b, syy + b * b
    return out, _degeneracy_code(float(n), sx, sy, sxx, sxy, syy)


@njit(cache=True, error_model="numpy")
def _icp_kernel(src, tgt, yaw, tx, ty, max_iterations, max_d, tol, need):  # pragma: no cover - compiled
    """The whole alignment of ``src`` (N, 2) onto ``tgt`` (M, 2) from ``target_T_source`` =
    (yaw, tx, ty): (outcome, degeneracy code, yaw, tx, ty, iterations, inliers, rmse) with
    the outcome one of the ``_CONVERGED``... constants (``icp_2d`` turns it into a reason)."""
    n_src, n_tgt = src.shape[0], tgt.shape[0]
    inf = math.inf
    if not (_all_finite(src) and _all_finite(tgt)):
        return _NON_FINITE, 0, yaw, tx, ty, 0, 0, inf
    if n_src < need or n_tgt < need:
        return _TOO_FEW_POINTS, 0, yaw, tx, ty, 0, 0, inf
    # both sets about their first point: sp = source - s0, tq = target - o
    s0x, s0y, ox, oy = src[0, 0], src[0, 1], tgt[0, 0], tgt[0, 1]
    sp, code = _about_first_point(src)
    if code:
        return _SOURCE_DEGENERATE, code, yaw, tx, ty, 0, 0, inf
    tq, code = _about_first_point(tgt)
    if code:
        return _TARGET_DEGENERATE, code, yaw, tx, ty, 0, 0, inf
    max_d2 = max_d * max_d
    x0, y0, h, nx, ny, start, order = _build_grid(tq, max_d)
    idx = np.full(n_src, -1, np.int64)

    # the estimate is kept both as (yaw, tx, ty), target_T_source in the given frames, and as
    # (c, s, ux, uy): its rotation and the translation u = R s0 + t - o between sp and tq
    c, s = math.cos(yaw), math.sin(yaw)
    ux, uy = c * s0x - s * s0y + tx - ox, s * s0x + c * s0y + ty - oy
    converged = False
    n_it = 0
    for it in range(1, max_iterations + 1):
        n_it = it
        if _partners(sp, tq, c, s, ux, uy, max_d2, x0, y0, h, nx, ny, start, order,
                     idx):
            # the same pairs as the last step, whose exact solution is the current estimate:
            # the next increment would be zero
            converged = True
            break
        # sums over the inlier pairs (p = sp, q = tq at the partner)
        n_in = 0
        px = py = qx = qy = pxqx = pxqy = pyqx = pyqy = pxx = pxy = pyy = 0.0
        for i in range(n_src):
            j = idx[i]
            if j < n_tgt:
                a, b, e, f = sp[i, 0], sp[i, 1], tq[j, 0], tq[j, 1]
                n_in += 1
                px, py, qx, qy = px + a, py + b, qx + e, qy + f
                pxqx, pxqy, pyqx, pyqy = pxqx + a * e, pxqy + a * f, pyqx + b * e, pyqy + b * f
                pxx, pxy, pyy = pxx + a * a, pxy + a * b, pyy + b * b
        if n_in < n_src:
            if n_in < need:
                return _TOO_FEW_INLIERS, 0, yaw, tx, ty, n_it, n_in, inf
            code = _degeneracy_code(float(n_in), px, py, pxx, pxy, pyy)
            if code:
                return _INLIERS_DEGENERATE, code, yaw, tx, ty, n_it, n_in, inf
        # Kabsch in closed form; the increment new o old^-1 has rotation (cd, sd) and
        # translation (dx, dy)
        h_sin, h_cos = _rotation_moments(float(n_in), px, py, qx, qy, pxqx, pxqy, pyqx, pyqy)
        if math.hypot(h_sin, h_cos) >= ROTATION_MIN_STRENGTH_M2 * n_in:
            theta = math.atan2(h_sin, h_cos)
            cn, sn = math.cos(theta), math.sin(theta)
            cd, sd = cn * c + sn * s, sn * c - cn * s
            dth = math.atan2(sd, cd)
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

    if not converged:  # the pairs at the final estimate
        _partners(sp, tq, c, s, ux, uy, max_d2, x0, y0, h, nx, ny, start, order, idx)
    # the inlier pairs' squared distances at the final estimate: when converged these are the
    # last solved pairs (exactly the pairs there when they repeated; else the estimate moved
    # less than the tolerance since they were found)
    n_in = 0
    ssq = 0.0
    for i in range(n_src):
        j = idx[i]
        if j < n_tgt:
            n_in += 1
            dx = c * sp[i, 0] - s * sp[i, 1] + ux - tq[j, 0]
            dy = s * sp[i, 0] + c * sp[i, 1] + uy - tq[j, 1]
            ssq += dx * dx + dy * dy
    rmse = math.sqrt(ssq / n_in) if n_in else inf
    return (_CONVERGED if converged else _NO_CONVERGENCE), 0, yaw, tx, ty, n_it, n_in, rmse


def kabsch_2d(p_xy: np.ndarray, q_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid (R (2, 2), t (2,)) with ``q ≈ R p + t`` for paired (N, 2) points
    (the closed form ICP solves each iteration)."""
    p = np.asarray(p_xy, dtype=np.float64)
    q = np.asarray(q_xy, dtype=np.float64)
    n = p.shape[0]
    (px, py), (qx, qy) = p.sum(axis=0).tolist(), q.sum(axis=0).tolist()
    (pxqx, pxqy), (pyqx, pyqy) = (p.T @ q).tolist()
    theta = math.atan2(*_rotation_moments(float(n), px, py, qx, qy, pxqx, pxqy, pyqx, pyqy))
    c, s = math.cos(theta), math.sin(theta)
    return (np.array([[c, -s], [s, c]]),
            np.array([(qx - c * px + s * py) / n, (qy - s * px - c * py) / n]))


def degeneracy(points_xy: np.ndarray) -> str:
    """``""`` if the (N, 2) set constrains a rigid 2D alignment, else why not (the test
    ``icp_2d`` applies to its source and target)."""
    pts = np.asarray(points_xy, dtype=np.float64)
    if pts.shape[0] < 2:
        return "degenerate: fewer than 2 points"
    d = pts - pts[0]
    (sxx, sxy), (_, syy) = (d.T @ d).tolist()
    sx, sy = d.sum(axis=0).tolist()
    return _DEGENERACY[_degeneracy_code(float(pts.shape[0]), sx, sy, sxx, sxy, syy)]


class IcpTarget:
    """A target point set for any number of ``icp_2d`` calls, growable: ``extend`` appends into
    a capacity-doubling buffer, so an accumulating reference (the stamp builder's) costs
    O(new points) per segment, not a copy of all of them per ICP call."""

    def __init__(self, points_xy: np.ndarray) -> None:
        pts = np.asarray(points_xy, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"IcpTarget needs (M, 2) points, got {pts.shape}")
        self.n = pts.shape[0]
        self._xy = np.empty((max(2 * self.n, 64), 2))
        self._xy[: self.n] = pts

    def extend(self, points_xy: np.ndarray) -> None:
        """Append (K, 2) points."""
        pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        n0, n1 = self.n, self.n + pts.shape[0]
        if n1 > self._xy.shape[0]:
            xy = np.empty((max(2 * self._xy.shape[0], n1), 2))
            xy[:n0] = self._xy[:n0]
            self._xy = xy
        self._xy[n0:n1] = pts
        self.n = n1

    @property
    def points_xy(self) -> np.ndarray:
        """(M, 2) the points, as given (a view of the buffer)."""
        return self._xy[: self.n]

    def degeneracy(self) -> str:
        """``""`` if the set constrains a rigid alignment, else why not (as ``degeneracy``)."""
        return degeneracy(self.points_xy)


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
    """Align ``source_xy`` (N, 2) onto ``target_xy`` (M, 2, or an ``IcpTarget``); returns
    ``target_T_source``.

    ``initial`` is the starting ``target_T_source`` (identity if None). ``tolerance`` bounds the
    last increment's translation (m) and rotation (rad). ``target_tree`` (a cKDTree of
    ``target_xy``, which callers such as the ego-motion map keep) is only checked against the
    target: the compiled search needs no tree. Never raises on bad geometry: the result says it
    did not converge and why. A step where every inlier pairs with one and the same target
    point (rotation unobservable) keeps the current rotation and moves their centroid onto it.
    """
    src = np.ascontiguousarray(source_xy, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 2:
        raise ValueError(f"icp_2d needs (N, 2) source points, got {src.shape}")
    if isinstance(target_xy, IcpTarget):
        tgt = target_xy.points_xy
    else:
        tgt = np.ascontiguousarray(target_xy, dtype=np.float64)
        if tgt.ndim != 2 or tgt.shape[1] != 2:
            raise ValueError(f"icp_2d needs (M, 2) target points, got {tgt.shape}")
    n_src, n_tgt = src.shape[0], tgt.shape[0]
    if target_tree is not None and target_tree.n != n_tgt:
        raise ValueError("target_tree does not hold target_xy")
    if initial is None:
        yaw = tx = ty = 0.0
    else:
        yaw, tx, ty = float(initial.yaw_rad), float(initial.x_m), float(initial.y_m)
    need = max(int(min_inliers), 2)
    out, code, yaw, tx, ty, n_it, n_in, rmse = _icp_kernel(
        src, tgt, yaw, tx, ty, int(max_iterations), float(max_correspondence_m),
        float(tolerance), need)
    pose = Pose2D(tx, ty, math.remainder(yaw, 2.0 * math.pi))
    if out == _CONVERGED:
        return IcpResult(pose, True, rmse, n_it, n_in, n_in / n_src, "")
    if out == _NON_FINITE:
        reason = "non-finite input points"
    elif out == _TOO_FEW_POINTS:
        reason = f"too few points (source {n_src}, target {n_tgt}, need {need})"
    elif out == _SOURCE_DEGENERATE:
        reason = f"source {_DEGENERACY[code]}"
    elif out == _TARGET_DEGENERATE:
        reason = f"target {_DEGENERACY[code]}"
    elif out == _TOO_FEW_INLIERS:
        reason = f"too few inliers ({n_in} < {need}) within {max_correspondence_m} m"
    elif out == _INLIERS_DEGENERATE:
        reason = f"inliers {_DEGENERACY[code]}"
    else:
        reason = f"no convergence within {max_iterations} iterations"
    return IcpResult(pose, False, rmse, n_it, n_in, n_in / n_src if n_src else 0.0, reason)
