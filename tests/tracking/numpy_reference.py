"""The numpy versions of the sample-JPDA steps that ``tracking/association.py`` runs compiled
(session 6), and of the tracker steps made faster in session 7 (``duplicates``, ``segment_stats``, ``group_consecutive``,
``segment_record``): the references the package's versions are tested against bit for bit
(``test_kernels_compiled.py``, ``test_speed2_exact.py``), kept here, out of the package,
because nothing there calls them."""

from __future__ import annotations

import numpy as np


def gate_segments(track_pos_m: np.ndarray, track_spread_m: np.ndarray, centroids_m: np.ndarray,
                  gate_m: float, gate_spread_factor: float = 2.0) -> np.ndarray:
    """(T, M) bool: segment j's centroid within ``gate_m + factor * spread_t`` of track t's
    mean position. ``track_pos_m`` (T, 2), ``track_spread_m`` (T,), ``centroids_m`` (M, 2)."""
    if track_pos_m.shape[0] == 0 or centroids_m.shape[0] == 0:
        return np.zeros((track_pos_m.shape[0], centroids_m.shape[0]), dtype=bool)
    d2 = ((track_pos_m[:, None, :] - centroids_m[None, :, :]) ** 2).sum(-1)
    radius = gate_m + gate_spread_factor * np.asarray(track_spread_m)
    return d2 <= (radius ** 2)[:, None]


def particle_likelihoods(particles_xy_m: np.ndarray, centroids_m: np.ndarray, track_idx: np.ndarray,
                         seg_idx: np.ndarray, sigma_m: float) -> np.ndarray:
    """(K, P) ``l_tj(p)`` for the K gated pairs (track_idx[k], seg_idx[k]).
    ``particles_xy_m`` (T, P, 2)."""
    c = centroids_m[seg_idx]
    dx = particles_xy_m[track_idx, :, 0] - c[:, 0:1]
    dy = particles_xy_m[track_idx, :, 1] - c[:, 1:2]
    d2 = dx * dx  # dx^2 + dy^2, in place
    d2 += dy * dy
    d2 *= -0.5
    d2 /= sigma_m ** 2
    out = np.exp(d2, out=d2)
    out /= 2.0 * np.pi * sigma_m ** 2
    return out


def gate_clusters(gated: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """Connected components of the bipartite gate graph: (n, track_label (T,), seg_label (M,)),
    labels 0..n-1. Segments gated by no track get their own singleton labels.

    Two tracks are neighbours when they share a gated segment; components of that small (T, T)
    graph come from min-label propagation (a few vectorised passes, as many as the widest
    cluster's diameter), cheaper here than building a scipy sparse graph every scan.
    """
    t, m = gated.shape
    g = gated.astype(np.float64)
    shared = (g @ g.T) > 0
    np.fill_diagonal(shared, True)
    label = np.arange(t)
    while True:
        new = np.where(shared, label[None, :], t).min(axis=1)
        if np.array_equal(new, label):
            break
        label = new
    has = gated.any(axis=0)
    first = np.argmax(gated, axis=0)
    raw_seg = np.where(has, label[first] if t else 0, t + np.arange(m))
    # rank of each label among the distinct labels (all in 0..t+m-1): np.unique's inverse
    vals = np.concatenate([label, raw_seg])
    present = np.zeros(t + m, dtype=bool)
    present[vals] = True
    rank = np.cumsum(present) - 1
    inv = rank[vals]
    return int(inv.max() + 1) if inv.size else 0, inv[:t], inv[t:]


def two_track_marginals(g1: np.ndarray, g2: np.ndarray, b: float
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact marginals of K clusters of two tracks, in closed form: (K, m) factors ``g1``, ``g2``
    of the first and second track (0 where not gated). The events are both missed (b^2), one
    track on j (g_1j b or b g_2j), both on different segments (g_1j g_2k, j != k), so with
    s = the row sums the total is W = b^2 + b (s1 + s2) + s1 s2 - sum_j g_1j g_2j and
    beta_1j = g_1j (b + s2 - g_2j) / W, beta_10 = b (b + s2) / W (and symmetrically).
    Returns (beta1 (K, m), beta2 (K, m), beta10 (K,), beta20 (K,))."""
    s1, s2 = g1.sum(axis=1), g2.sum(axis=1)
    w = b * b + b * (s1 + s2) + s1 * s2 - (g1 * g2).sum(axis=1)
    beta1 = g1 * (b + s2[:, None] - g2) / w[:, None]
    beta2 = g2 * (b + s1[:, None] - g1) / w[:, None]
    return beta1, beta2, b * (b + s2) / w, b * (b + s1) / w


def systematic_resample(particles: np.ndarray, weights: np.ndarray, rng: np.random.Generator,
                        ess_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resample (systematically) the tracks whose ESS < ``ess_fraction * P``.

    ``particles`` (T, P, D), ``weights`` (T, P) normalised. Returns new particles, weights and
    the (T,) bool mask of resampled tracks. One ``searchsorted`` over all tracks: row r's
    cumulative weights are offset by r so that the rows do not mix.
    """
    t, p = weights.shape
    ess = 1.0 / np.maximum((weights ** 2).sum(axis=1), 1e-300)
    mask = ess < ess_fraction * p
    if not mask.any():
        return particles, weights, mask
    w = weights[mask]
    r = w.shape[0]
    cum = np.cumsum(w, axis=1)
    cum[:, -1] = 1.0
    offsets = np.arange(r)[:, None]
    u = (rng.random((r, 1)) + np.arange(p)[None, :]) / p
    idx = np.searchsorted((cum + offsets).ravel(), (u + offsets).ravel(), side="right")
    idx = np.clip(idx - np.repeat(np.arange(r) * p, p), 0, p - 1).reshape(r, p)
    particles = particles.copy()
    weights = weights.copy()
    rows = np.flatnonzero(mask)
    particles[rows] = particles[rows[:, None], idx]
    weights[rows] = 1.0 / p
    return particles, weights, mask


def duplicates(self, pos_m: np.ndarray, vel_mps: np.ndarray, t_start_s: np.ndarray,
               extent_m: np.ndarray | None = None) -> np.ndarray:
    """``PersistencyDeleter.duplicates`` (``self``) as numpy (T, T) arrays, before its kernel
    (session 7)."""
    t = pos_m.shape[0]
    if t < 2:
        return np.zeros(t, dtype=bool)
    ext = np.zeros(t) if extent_m is None else np.asarray(extent_m)
    radius = np.maximum(self.duplicate_m, np.minimum(ext[:, None], ext[None, :]))
    close = (((pos_m[:, None] - pos_m[None]) ** 2).sum(-1) < radius ** 2)
    close &= (((vel_mps[:, None] - vel_mps[None]) ** 2).sum(-1) < self.duplicate_speed_mps ** 2)
    order = np.lexsort((np.arange(t), t_start_s))  # older first
    rank = np.empty(t, dtype=np.int64)
    rank[order] = np.arange(t)
    younger = rank[:, None] > rank[None, :]
    return np.any(close & younger, axis=1)


def segment_record(self, j: int):
    """``SegmentBatch.segment`` (``self``) through ``Segment``'s checks, before session 7."""
    from trackstamp.records import Segment

    a, b = int(self.bounds[j]), int(self.bounds[j + 1])
    return Segment(stamp_s=self.stamp_s, points_base_m=self.points_base_m[a:b],
                   beam_indices=self.beam_indices[a:b], p_dynamic=self.p_dynamic[a:b])


def segment_stats(points_m: np.ndarray, p_dynamic: np.ndarray, bounds: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``tracker.segment_stats`` as the numpy reductions ``Tracker.step`` ran before session 7:
    (centroids (M, 2), mean P(dynamic) (M,), radius (M,)) of non-empty segments."""
    counts = np.diff(bounds)
    starts = bounds[:-1]
    centroids = np.add.reduceat(points_m, starts, axis=0) / counts[:, None]
    mean_pdyn = np.add.reduceat(p_dynamic, starts) / counts
    d = np.hypot(*(points_m - np.repeat(centroids, counts, axis=0)).T)
    return centroids, mean_pdyn, np.maximum.reduceat(d, starts)



def group_consecutive(batch, group_m: float):
    """``tracker.group_batch`` with ``lag = 1`` before session 7's bounds kernel: its early return,
    then always the array path (``measurements._group_numpy``, unchanged)."""
    from trackstamp.tracking.measurements import _group_numpy

    counts = batch.counts
    if counts.size and np.all(counts > 0) and (group_m <= 0 or counts.size < 2):
        return batch
    return _group_numpy(batch, group_m)
