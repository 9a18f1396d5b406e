"""The numpy versions of the sample-JPDA steps that ``tracking/association.py`` runs compiled
(session 6): the references its kernels are tested against bit for bit
(``test_kernels_compiled.py``), kept here, out of the package, because nothing there calls them."""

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
