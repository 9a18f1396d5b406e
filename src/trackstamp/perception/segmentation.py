"""Segmentation of a scan's returns: single-linkage agglomerative clustering at 0.3 m (paper §4.1.2).

Single linkage cut at distance ``d`` is exactly the connected components of the graph whose
edges join the points closer than ``d`` (the minimum spanning tree argument). We build that
graph directly instead of calling ``scipy.cluster.hierarchy.linkage``, which needs the O(N²)
condensed distance matrix and the whole dendrogram: on an ordered scan most edges join
consecutive beams, so we first chain consecutive returns, then a ``cKDTree.query_pairs``
finds the remaining (cross-chain) edges and the chains are merged by min-label propagation
(the connected components of a graph of ~100 chains and a handful of edges; building a
``scipy.sparse`` matrix for ``csgraph.connected_components`` costs more than that).

Threshold convention: two returns are linked when their Euclidean distance is ``<= d``
(inclusive), which is the convention of ``fcluster(Z, t=d, criterion="distance")`` (a flat
cluster has no cophenetic distance *greater* than ``t``). Distances are computed as
``sqrt(dx*dx + dy*dy)`` like ``scipy.spatial.distance.pdist``, so the partition agrees with
scipy's bit for bit, also for pairs exactly at the threshold.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from trackstamp.records import Pose2D, Segment, SegmentBatch

__all__ = ["single_linkage_labels", "segment_scan", "segment_batch"]

# query_pairs is run at a slightly larger radius and the pairs are then filtered with the exact
# pdist-style distance, so that rounding inside the tree never drops a pair at the threshold.
_RADIUS_SLACK = 1e-9


def _pair_distance(points: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    d = points[i] - points[j]
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])


def _cross_chain_edges_tree(p: np.ndarray, chain: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
    """Chain pairs joined by some point pair within ``d``: all pairs from a KD-tree."""
    # an unbalanced, non-compact tree builds faster, and a scan has only a few hundred points
    tree = cKDTree(p, leafsize=16, balanced_tree=False, compact_nodes=False)
    pairs = tree.query_pairs(d * (1.0 + _RADIUS_SLACK) + 1e-12, output_type="ndarray")
    if pairs.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    ci, cj = chain[pairs[:, 0]], chain[pairs[:, 1]]
    cross = ci != cj
    pairs, ci, cj = pairs[cross], ci[cross], cj[cross]
    keep = _pair_distance(p, pairs[:, 0], pairs[:, 1]) <= d
    return ci[keep], cj[keep]


def _components(n_nodes: int, ci: np.ndarray, cj: np.ndarray) -> np.ndarray:
    """(n_nodes,) smallest node id of each node's connected component (min-label propagation
    with pointer jumping; the graphs here have a few edges, where this beats building a
    scipy.sparse matrix for ``connected_components``)."""
    lab = np.arange(n_nodes)
    if ci.size == 0:
        return lab
    while True:
        m = np.minimum(lab[ci], lab[cj])
        new = lab.copy()
        np.minimum.at(new, ci, m)
        np.minimum.at(new, cj, m)
        new = new[new]
        if np.array_equal(new, lab):
            return lab
        lab = new


def single_linkage_labels(points_m: np.ndarray, distance_threshold_m: float = 0.3,
                          ordered: bool = True) -> np.ndarray:
    """(N,) int64 cluster labels of single-linkage clustering cut at ``distance_threshold_m``.

    Two points share a label iff a chain of points joins them with every step ``<= d``.
    Labels are numbered 0.. in order of each cluster's first point. ``ordered=True`` uses the
    input order (beam order of a scan) to chain consecutive points first; the result is the
    same either way, only the work differs.
    """
    p = np.asarray(points_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points_m must be (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points_m must be finite")
    if distance_threshold_m <= 0 or not np.isfinite(distance_threshold_m):
        raise ValueError("distance_threshold_m must be positive and finite")
    n = p.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if n == 1:
        return np.zeros(1, dtype=np.int64)

    if ordered:
        # Chains of consecutive returns closer than d: chain id increases at every gap.
        idx = np.arange(n - 1)
        gap = _pair_distance(p, idx, idx + 1) > distance_threshold_m
        chain = np.concatenate([[0], np.cumsum(gap)]).astype(np.int64)
    else:
        chain = np.arange(n, dtype=np.int64)
    n_chains = int(chain[-1]) + 1
    if n_chains == 1:
        return np.zeros(n, dtype=np.int64)

    ci, cj = _cross_chain_edges_tree(p, chain, distance_threshold_m)
    labels = _components(n_chains, ci, cj)[chain]

    # Each label is the smallest chain id of its cluster and chain ids grow along the input, so
    # ranking the labels numbers the clusters in order of their first point.
    return np.unique(labels, return_inverse=True)[1].ravel().astype(np.int64)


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
    first return, each in beam order. Everything is vectorised: no per-segment Python work.
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    n = p.shape[0]
    bi = np.asarray(beam_indices, dtype=np.int64).reshape(-1)
    pd = np.full(n, 0.5) if p_dynamic is None else np.asarray(p_dynamic, dtype=np.float64).reshape(-1)
    if bi.shape != (n,) or pd.shape != (n,):
        raise ValueError(f"segment_scan: {n} points but {bi.shape[0]} beam indices and {pd.shape[0]} p_dynamic")
    t = float(stamp_s)
    if n == 0:
        return SegmentBatch(t, np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0), np.zeros(1, np.int64))
    if origin_base_m is None:
        origin_base_m = (np.zeros(2) if base_T_laser is None
                         else np.array([base_T_laser.x_m, base_T_laser.y_m]))
    if base_T_laser is not None:
        p = base_T_laser.apply(p)
    labels = single_linkage_labels(p, distance_threshold_m, ordered=True)
    order = np.argsort(labels, kind="stable")  # stable: beam order kept inside each cluster
    ps, bs, ds = p[order], bi[order], pd[order]
    counts = np.bincount(labels)
    keep = counts >= min_points
    if np.isfinite(max_range_m):
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        r = np.hypot(ps[:, 0] - origin_base_m[0], ps[:, 1] - origin_base_m[1])
        keep &= np.minimum.reduceat(r, starts) <= max_range_m
    if not keep.all():
        rows = np.repeat(keep, counts)
        ps, bs, ds, counts = ps[rows], bs[rows], ds[rows], counts[keep]
    return SegmentBatch(t, ps, bs, ds, np.concatenate([[0], np.cumsum(counts)]))


def segment_scan(points_m: np.ndarray, beam_indices: np.ndarray, p_dynamic: np.ndarray | None,
                 stamp_s: float, distance_threshold_m: float = 0.3, min_points: int = 1,
                 base_T_laser: Pose2D | None = None) -> list[Segment]:
    """:func:`segment_batch` as a list of Segment records (same arguments, no range limit)."""
    return segment_batch(points_m, beam_indices, p_dynamic, stamp_s, distance_threshold_m, min_points,
                         base_T_laser).to_list()
