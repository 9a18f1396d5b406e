"""Segmentation of a scan's returns: single-linkage agglomerative clustering at 0.3 m (paper §4.1.2).

Single linkage cut at distance ``d`` is exactly the connected components of the graph whose
edges join the points closer than ``d`` (the minimum spanning tree argument). We find those
components by hand, compiled (numba, ``cache=True``), instead of with a library: scipy's
``linkage`` + ``fcluster`` needs the O(N²) condensed distances and the whole dendrogram, and
scikit-learn's ``DBSCAN(eps=d, min_samples=1)`` (the same components) costs its per-call
overhead; on the bench's 349-return scans 0.65 and 2.3 ms, this 0.03-0.05 ms. (The numpy
version before, chains of consecutive beams joined through a ``cKDTree``, was limited by the
overhead of its ~25 numpy calls: ``segment_batch`` on held-out logs 0.37 -> 0.12-0.15 ms a
scan, the same segments on all 13,500 scans of crowded5 and campus77.) ``segment_batch`` checks
the points' finiteness in the kernel and makes its batch without ``SegmentBatch``'s checks (the
kernel's arrays satisfy them): on 1500 scans of campus seed 12, 76 -> 49 µs a scan (session 9,
the same batches: ``tests/perception/test_speedp_exact.py``). Session 14 (helper SPEEDO): the cell
keys are ordered by two stable counting passes (rows, then columns: ``_cell_order``, numpy's
stable argsort's permutation) instead of a merge sort, each cell's root is found once instead of
once per point, and ``segment_batch`` skips its conversions when handed float64 / int64 arrays
(the front end's): the kernel 32 -> 26-27 us a scan on the bench's crowded log (alone, loaded
machine), the stage 0.058-0.061 -> 0.048-0.050 ms (``trackstamp bench``, alternating runs); the
same clusters (scipy on both sides of the counting sort's size switch,
``tests/perception/test_speedo_exact.py``).

The points are sorted into square cells of side just under ``d / sqrt(2)``, so all points of
a cell are within ``d`` of each other and the cell is one node; two cells at most two cells
apart (a 5 x 5 neighbourhood) are joined when some pair of their points is within ``d``
(checked only while they are not yet joined, and not when their points' bounding boxes are
farther apart; stopping at the first such pair), by union-find. No cell array is allocated:
the occupied cells come from sorting the points' cell keys, so far returns cost nothing.

Threshold convention: two returns are linked when their Euclidean distance is ``<= d``
(inclusive), which is the convention of ``fcluster(Z, t=d, criterion="distance")`` (a flat
cluster has no cophenetic distance *greater* than ``t``). Distances are computed as
``sqrt(dx*dx + dy*dy)`` like ``scipy.spatial.distance.pdist``, so the partition agrees with
scipy's bit for bit, also for pairs exactly at the threshold. The cell side keeps a margin
larger than the rounding of the cell keys, so that "same cell" really means
"closer than d" and no pair within ``d`` is more than two cells apart (for any threshold
above ~1e-13 of the points' extent, i.e. any real one).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trackstamp.records import Pose2D, Segment, SegmentBatch

__all__ = ["single_linkage_labels", "segment_scan", "segment_batch"]

_EPS = float(np.finfo(np.float64).eps)
_F8, _I8 = np.dtype(np.float64), np.dtype(np.int64)


@njit(cache=True, error_model="numpy")
def _find(parent, a):  # pragma: no cover - compiled
    """Root of ``a`` in the union-find forest ``parent`` (path halving)."""
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True, error_model="numpy")
def _cells_linked(p, order, a0, a1, b0, b1, d):  # pragma: no cover - compiled
    """Whether some point of ``order[a0:a1]`` and some of ``order[b0:b1]`` are within ``d``."""
    for u in range(a0, a1):
        i = order[u]
        for v in range(b0, b1):
            j = order[v]
            dx, dy = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1]
            if math.sqrt(dx * dx + dy * dy) <= d:
                return True
    return False


@njit(cache=True, error_model="numpy")
def _counting_pass(key, order_in, n_keys, order_out):  # pragma: no cover - compiled
    """``order_in`` stably sorted by ``key`` (values in [0, n_keys)) into ``order_out``."""
    start = np.zeros(n_keys + 1, np.int64)
    for u in range(order_in.shape[0]):
        start[key[order_in[u]] + 1] += 1
    for k in range(n_keys):
        start[k + 1] += start[k]
    for u in range(order_in.shape[0]):
        i = order_in[u]
        order_out[start[key[i]]] = i
        start[key[i]] += 1


@njit(cache=True, error_model="numpy")
def _cell_order(cx, cy, nx, ny):  # pragma: no cover - compiled
    """The points' order by cell key ``cx * ny + cy`` (``cy`` < ``ny``), increasing index inside a
    cell: ``np.argsort(keys, kind="mergesort")``'s permutation (a stable sort), by two stable
    counting passes (least significant digit first) in O(n + nx + ny) instead of O(n log n)
    (session 14; ``tests/perception/test_speedo_exact.py``)."""
    n = cx.shape[0]
    by_row = np.empty(n, np.int64)
    _counting_pass(cy, np.arange(n), ny, by_row)
    order = np.empty(n, np.int64)
    _counting_pass(cx, by_row, nx, order)
    return order


@njit(cache=True, error_model="numpy")
def _clusters(p, d):  # pragma: no cover - compiled
    """(labels (N,), order (N,), bounds (K + 1,)) of single linkage cut at ``d`` of the (N, 2)
    finite points ``p`` (N >= 1): clusters numbered 0.. in order of their first point; cluster
    k's points are ``order[bounds[k]:bounds[k + 1]]``, in increasing index."""
    n = p.shape[0]
    x0 = x1 = p[0, 0]
    y0 = y1 = p[0, 1]
    for i in range(1, n):
        x0, x1 = min(x0, p[i, 0]), max(x1, p[i, 0])
        y0, y1 = min(y0, p[i, 1]), max(y1, p[i, 1])
    # cells of side h < d / sqrt(2) by more than the keys' rounding (in cells: a few eps of
    # the extent over h), so points sharing a cell are closer than d and points within d are
    # at most two cells apart (three cells apart, they are >= 2 h > d apart)
    h0 = d / math.sqrt(2.0)
    margin = min(1e-9 + 16.0 * _EPS * (max(x1 - x0, y1 - y0) / h0 + 1.0), 0.25)
    h = h0 * (1.0 - margin)
    ny = int((y1 - y0) / h) + 3  # two spare rows: offsets -2..2 never alias into a filled cell
    nx = int((x1 - x0) / h) + 1
    keys = np.empty(n, np.int64)
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    for i in range(n):
        cx[i] = int((p[i, 0] - x0) / h)
        cy[i] = int((p[i, 1] - y0) / h)
        keys[i] = cx[i] * ny + cy[i]
    if nx + ny <= 8 * n + 4096:  # the stable order of the keys by two counting passes (rows, then columns)
        order = _cell_order(cx, cy, nx, ny)
    else:  # a sparse, huge extent
        order = np.argsort(keys, kind="mergesort")  # stable: increasing index inside a cell
    # the occupied cells in key order: key, first and end position in ``order``
    ck = np.empty(n, np.int64)
    c0 = np.empty(n + 1, np.int64)
    m = 0
    for u in range(n):
        k = keys[order[u]]
        if m == 0 or k != ck[m - 1]:
            ck[m] = k
            c0[m] = u
            m += 1
    c0[m] = n
    ck = ck[:m]
    # each cell's bounding box: cell pairs whose boxes are farther apart than d are skipped
    box = np.empty((m, 4))
    for a in range(m):
        i = order[c0[a]]
        bx0 = bx1 = p[i, 0]
        by0 = by1 = p[i, 1]
        for u in range(c0[a] + 1, c0[a + 1]):
            i = order[u]
            bx0, bx1 = min(bx0, p[i, 0]), max(bx1, p[i, 0])
            by0, by1 = min(by0, p[i, 1]), max(by1, p[i, 1])
        box[a, 0], box[a, 1], box[a, 2], box[a, 3] = bx0, bx1, by0, by1
    d_box = d * (1.0 + 1e-9)  # the boxes' gap is a lower bound up to rounding
    parent = np.arange(m)
    first = np.zeros(3, np.int64)  # per column offset, the first cell not below the window
    for a in range(m):
        ka = ck[a]
        # forward half of the 5 x 5 neighbourhood: (0, 1), (0, 2), then (1 or 2, -2..2); the
        # windows' keys grow with a, so their first cells are found by moving forward
        for dx in range(3):
            lo = ka + 1 if dx == 0 else ka + dx * ny - 2
            hi = ka + dx * ny + 2
            b = first[dx]
            while b < m and ck[b] < lo:
                b += 1
            first[dx] = b
            while b < m and ck[b] <= hi:
                gx = max(box[b, 0] - box[a, 1], box[a, 0] - box[b, 1], 0.0)
                gy = max(box[b, 2] - box[a, 3], box[a, 2] - box[b, 3], 0.0)
                if gx * gx + gy * gy <= d_box * d_box:
                    ra, rb = _find(parent, a), _find(parent, b)
                    if ra != rb and _cells_linked(p, order, c0[a], c0[a + 1], c0[b], c0[b + 1],
                                                  d):
                        parent[max(ra, rb)] = min(ra, rb)
                b += 1
    # labels in order of each cluster's first point, then a counting sort by label
    root_of = np.empty(n, np.int64)  # per point its cell's root (one find per cell)
    for a in range(m):
        r = _find(parent, a)
        for u in range(c0[a], c0[a + 1]):
            root_of[order[u]] = r
    label_of_root = np.full(m, -1, np.int64)
    labels = np.empty(n, np.int64)
    n_labels = 0
    bounds = np.zeros(m + 1, np.int64)  # at most m labels; the counts by label as they are given
    for i in range(n):
        r = root_of[i]
        if label_of_root[r] < 0:
            label_of_root[r] = n_labels
            n_labels += 1
        labels[i] = label_of_root[r]
        bounds[labels[i] + 1] += 1
    bounds = bounds[:n_labels + 1]
    for k in range(n_labels):
        bounds[k + 1] += bounds[k]
    fill = bounds[:-1].copy()
    grouped = np.empty(n, np.int64)
    for i in range(n):
        grouped[fill[labels[i]]] = i
        fill[labels[i]] += 1
    return labels, grouped, bounds


@njit(cache=True, error_model="numpy")
def _segments(p, bi, pd, d, min_points, max_range, ox, oy):  # pragma: no cover - compiled
    """(points (N', 2), beams (N',), p_dynamic (N',), bounds (K' + 1,)) of the clusters of
    ``p`` (``_clusters``) with at least ``min_points`` points and a point within
    ``max_range`` of (ox, oy), grouped by cluster in order of their first point."""
    _, order, bounds = _clusters(p, d)
    k_all = bounds.shape[0] - 1
    keep = np.zeros(k_all, np.bool_)
    n_out = 0
    k_out = 0
    for k in range(k_all):
        if bounds[k + 1] - bounds[k] < min_points:
            continue
        near = not math.isfinite(max_range)  # no range limit
        for u in range(bounds[k], bounds[k + 1]):
            if near:
                break
            i = order[u]
            near = math.hypot(p[i, 0] - ox, p[i, 1] - oy) <= max_range
        if near:
            keep[k] = True
            n_out += bounds[k + 1] - bounds[k]
            k_out += 1
    ps = np.empty((n_out, 2))
    bs = np.empty(n_out, np.int64)
    ds = np.empty(n_out)
    out_bounds = np.zeros(k_out + 1, np.int64)
    v = 0
    k_out = 0
    for k in range(k_all):
        if keep[k]:
            for u in range(bounds[k], bounds[k + 1]):
                i = order[u]
                ps[v, 0], ps[v, 1], bs[v], ds[v] = p[i, 0], p[i, 1], bi[i], pd[i]
                v += 1
            k_out += 1
            out_bounds[k_out] = v
    return ps, bs, ds, out_bounds


@njit(cache=True, error_model="numpy")
def _segments_checked(p, bi, pd, d, min_points, max_range, ox, oy):  # pragma: no cover - compiled
    """(whether every point is finite, then ``_segments``' four arrays; empty when not)."""
    for i in range(p.shape[0]):
        if not (math.isfinite(p[i, 0]) and math.isfinite(p[i, 1])):
            return False, np.empty((0, 2)), np.empty(0, np.int64), np.empty(0), np.zeros(1, np.int64)
    ps, bs, ds, bounds = _segments(p, bi, pd, d, min_points, max_range, ox, oy)
    return True, ps, bs, ds, bounds


def _checked(points_m: np.ndarray, distance_threshold_m: float) -> np.ndarray:
    p = np.ascontiguousarray(points_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points_m must be (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points_m must be finite")
    if not distance_threshold_m > 0 or not np.isfinite(distance_threshold_m):
        raise ValueError("distance_threshold_m must be positive and finite")
    return p


def single_linkage_labels(points_m: np.ndarray, distance_threshold_m: float = 0.3,
                          ordered: bool = True) -> np.ndarray:
    """(N,) int64 cluster labels of single-linkage clustering cut at ``distance_threshold_m``.

    Two points share a label iff a chain of points joins them with every step ``<= d``.
    Labels are numbered 0.. in order of each cluster's first point. ``ordered`` (whether the
    input is in beam order) is accepted for callers that pass it; the grid search does not
    depend on the order.
    """
    p = _checked(points_m, distance_threshold_m)
    if p.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    return _clusters(p, float(distance_threshold_m))[0]


def segment_batch(points_m: np.ndarray, beam_indices: np.ndarray, p_dynamic: np.ndarray | None,
                  stamp_s: float, distance_threshold_m: float = 0.3, min_points: int = 1,
                  base_T_laser: Pose2D | None = None, max_range_m: float = np.inf,
                  origin_base_m: np.ndarray | None = None) -> SegmentBatch:
    """Cluster one scan's returns into a :class:`~trackstamp.records.SegmentBatch` (base_link).

    ``points_m`` (N, 2): the valid returns in beam order, in base_link, or in the laser frame
    when ``base_T_laser`` is given (they are then moved into base_link first).
    ``beam_indices`` (N,): each return's beam index in the scan. ``p_dynamic`` (N,): the motion
    detector's P(dynamic) per return, or None (0.5 everywhere). Clusters with fewer than
    ``min_points`` returns are dropped, and so are clusters whose nearest return lies farther
    than ``max_range_m`` from ``origin_base_m`` (the sensor in base_link; the laser's position
    when ``base_T_laser`` is given, else base_link's origin). Segments are ordered by their
    first return, each in beam order (one compiled call: no per-segment Python work).
    """
    if (type(points_m) is np.ndarray and points_m.ndim == 2 and points_m.shape[1] == 2 and points_m.dtype == _F8
            and type(beam_indices) is np.ndarray and beam_indices.ndim == 1 and beam_indices.dtype == _I8
            and type(p_dynamic) is np.ndarray and p_dynamic.ndim == 1 and p_dynamic.dtype == _F8):
        p, bi, pd = points_m, beam_indices, p_dynamic  # what the conversions below would give (the front end's)
        n = p.shape[0]
    else:
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
        n = p.shape[0]
        bi = np.asarray(beam_indices, dtype=np.int64).reshape(-1)
        pd = np.full(n, 0.5) if p_dynamic is None else np.asarray(p_dynamic, dtype=np.float64).reshape(-1)
    if bi.shape != (n,) or pd.shape != (n,):
        raise ValueError(f"segment_scan: {n} points but {bi.shape[0]} beam indices and {pd.shape[0]} p_dynamic")
    t = float(stamp_s)
    if n == 0:
        return SegmentBatch(t, np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0), np.zeros(1, np.int64))
    if not distance_threshold_m > 0 or not math.isfinite(distance_threshold_m):
        raise ValueError("distance_threshold_m must be positive and finite")
    if base_T_laser is not None:
        ox, oy = (base_T_laser.x_m, base_T_laser.y_m) if origin_base_m is None else origin_base_m
        p = base_T_laser.apply(p)
    else:
        ox, oy = (0.0, 0.0) if origin_base_m is None else origin_base_m
    finite, ps, bs, ds, bounds = _segments_checked(np.ascontiguousarray(p), np.ascontiguousarray(bi),
                                                   np.ascontiguousarray(pd), float(distance_threshold_m),
                                                   int(min_points), float(max_range_m), float(ox), float(oy))
    if not finite:
        raise ValueError("points_m must be finite")
    # the kernel's arrays are what SegmentBatch checks for (float64 (N', 2), int64 bounds from 0 to N'
    # non-decreasing): made without the checks, every scan
    return SegmentBatch.trusted(t, ps, bs, ds, bounds)


def segment_scan(points_m: np.ndarray, beam_indices: np.ndarray, p_dynamic: np.ndarray | None,
                 stamp_s: float, distance_threshold_m: float = 0.3, min_points: int = 1,
                 base_T_laser: Pose2D | None = None) -> list[Segment]:
    """:func:`segment_batch` as a list of Segment records (same arguments, no range limit)."""
    return segment_batch(points_m, beam_indices, p_dynamic, stamp_s, distance_threshold_m, min_points,
                         base_T_laser).to_list()
