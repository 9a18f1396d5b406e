"""Segmentation of a scan's returns: single-linkage agglomerative clustering at 0.3 m (paper §4.1.2).

Single linkage cut at distance ``d`` is exactly the connected components of the graph whose
edges join the points closer than ``d`` (the minimum spanning tree argument). We build that
graph directly instead of calling ``scipy.cluster.hierarchy.linkage``, which needs the O(N²)
condensed distance matrix and the whole dendrogram: on an ordered scan most edges join
consecutive beams, so we first chain consecutive returns, then a ``cKDTree.query_pairs``
finds the remaining (cross-chain) edges and ``scipy.sparse.csgraph.connected_components``
merges the chains.

Threshold convention: two returns are linked when their Euclidean distance is ``<= d``
(inclusive), which is the convention of ``fcluster(Z, t=d, criterion="distance")`` (a flat
cluster has no cophenetic distance *greater* than ``t``). Distances are computed as
``sqrt(dx*dx + dy*dy)`` like ``scipy.spatial.distance.pdist``, so the partition agrees with
scipy's bit for bit, also for pairs exactly at the threshold.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from trackstamp.records import Pose2D, Segment

__all__ = ["single_linkage_labels", "segment_scan"]

# query_pairs is run at a slightly larger radius and the pairs are then filtered with the exact
# pdist-style distance, so that rounding inside the tree never drops a pair at the threshold.
_RADIUS_SLACK = 1e-9


def _pair_distance(points: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    d = points[i] - points[j]
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])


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

    if n_chains > 1:
        tree = cKDTree(p)
        pairs = tree.query_pairs(distance_threshold_m * (1.0 + _RADIUS_SLACK) + 1e-12,
                                 output_type="ndarray")
        if pairs.size:
            ci, cj = chain[pairs[:, 0]], chain[pairs[:, 1]]
            cross = ci != cj
            pairs, ci, cj = pairs[cross], ci[cross], cj[cross]
            keep = _pair_distance(p, pairs[:, 0], pairs[:, 1]) <= distance_threshold_m
            ci, cj = ci[keep], cj[keep]
        else:
            ci = cj = np.zeros(0, dtype=np.int64)
        graph = coo_matrix((np.ones(ci.size, dtype=np.int8), (ci, cj)), shape=(n_chains, n_chains))
        _, chain_label = connected_components(graph, directed=False)
        labels = chain_label[chain]
    else:
        labels = chain

    # Renumber in order of first appearance, so labels are deterministic.
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    return rank[inverse.ravel()]


def segment_scan(points_m: np.ndarray, beam_indices: np.ndarray, p_dynamic: np.ndarray | None,
                 stamp_s: float, distance_threshold_m: float = 0.3, min_points: int = 1,
                 base_T_laser: Pose2D | None = None) -> list[Segment]:
    """Cluster one scan's returns into Segments (points in base_link, each in beam order).

    ``points_m`` (N, 2): the valid returns in beam order, in base_link, or in the laser frame
    when ``base_T_laser`` is given (they are then moved into base_link first).
    ``beam_indices`` (N,): each return's beam index in the scan. ``p_dynamic`` (N,): the motion
    detector's P(dynamic) per return, or None (0.5 everywhere). Clusters with fewer than
    ``min_points`` returns are dropped. Segments are ordered by their first return.
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    n = p.shape[0]
    bi = np.asarray(beam_indices, dtype=np.int64).reshape(-1)
    pd = np.full(n, 0.5) if p_dynamic is None else np.asarray(p_dynamic, dtype=np.float64).reshape(-1)
    if bi.shape != (n,) or pd.shape != (n,):
        raise ValueError(f"segment_scan: {n} points but {bi.shape[0]} beam indices and {pd.shape[0]} p_dynamic")
    if n == 0:
        return []
    if base_T_laser is not None:
        p = base_T_laser.apply(p)
    labels = single_linkage_labels(p, distance_threshold_m, ordered=True)
    order = np.argsort(labels, kind="stable")  # stable: beam order kept inside each cluster
    counts = np.bincount(labels)
    bounds = np.concatenate([[0], np.cumsum(counts)])
    segments: list[Segment] = []
    for k in range(counts.size):  # one iteration per cluster, not per point
        if counts[k] < min_points:
            continue
        sel = order[bounds[k]:bounds[k + 1]]
        segments.append(Segment(stamp_s=float(stamp_s), points_base_m=p[sel],
                                beam_indices=bi[sel], p_dynamic=pd[sel]))
    return segments
