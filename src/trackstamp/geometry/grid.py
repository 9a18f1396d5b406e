"""Square occupancy grids updated by a binary Bayes filter in log-odds (Elfes 1989; paper eq. 5).

Grid convention: an ``n_cells`` x ``n_cells`` grid of ``res_m`` cells centred on the origin of
the frame its points are given in. Cell ``(i, j)`` covers ``x`` in
``[(i - n/2) res, (i - n/2 + 1) res)`` and ``y`` in ``[(j - n/2) res, (j - n/2 + 1) res)``;
arrays are indexed ``[i, j]`` (first index along x).

Laser sensor model, per scan (the observation ``b_k`` of eq. 5 is one scan of the track):
a cell holding at least one return of the scan receives the occupied evidence
``logit(p_occupied)`` once; a cell crossed by a beam of that scan between the laser and the
beam's return (the return's own cell excluded), and holding no return of that scan, receives
the free evidence ``logit(p_free)`` once. The log-odds of a cell are then the sum of its
evidence over scans (the log-odds form of the binary Bayes filter with prior 0.5, which is
order-independent), and the cell is occupied when its posterior exceeds ``threshold``.

Free evidence is only needed where a cell can be occupied: it is applied inside the bounding
box of the cells that hold returns (grown by one cell); outside it no cell ever gets occupied
evidence, so the thresholded grid is the same and beams far from the object cost nothing.
Beams are walked by sampling every ``res_m / 2`` along the ray, vectorised over all beams.
"""

from __future__ import annotations

import numpy as np


def logit(p: float) -> float:
    """log(p / (1 - p))."""
    return float(np.log(p / (1.0 - p)))


def cell_ij(points_xy: np.ndarray, res_m: float, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """(ij (N, 2) int64 cell indices, inside (N,) bool) of points in the centred grid."""
    ij = np.floor(np.asarray(points_xy, dtype=np.float64) / res_m + n_cells / 2).astype(np.int64)
    inside = np.all((ij >= 0) & (ij < n_cells), axis=1)
    return ij, inside


def evidence_counts(hits_xy: np.ndarray, hit_scan: np.ndarray, origins_xy: np.ndarray,
                    res_m: float, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, how many scans gave occupied and free evidence, ``(occ (n, n), free (n, n))``.

    ``hits_xy`` (P, 2) are all returns in the grid frame, ``hit_scan`` (P,) the index (0..S-1)
    of the scan each came from, ``origins_xy`` (S, 2) the laser position of each scan in the
    same frame. See the module docstring for the sensor model.
    """
    hits = np.asarray(hits_xy, dtype=np.float64).reshape(-1, 2)
    scan = np.asarray(hit_scan, dtype=np.int64)
    origins = np.asarray(origins_xy, dtype=np.float64).reshape(-1, 2)
    n_scans = origins.shape[0]
    occ = np.zeros((n_cells, n_cells), dtype=np.int64)
    free = np.zeros((n_cells, n_cells), dtype=np.int64)
    if hits.shape[0] == 0:
        return occ, free
    if scan.shape != (hits.shape[0],) or scan.min() < 0 or scan.max() >= n_scans:
        raise ValueError("hit_scan must give a scan index in [0, n_scans) for every hit")

    ij, inside = cell_ij(hits, res_m, n_cells)
    if not inside.any():
        return occ, free
    # work in the box of cells holding returns, grown by one cell: (bw, bh) cells from (i0, j0)
    i0, j0 = np.maximum(ij[inside].min(axis=0) - 1, 0)
    i1, j1 = np.minimum(ij[inside].max(axis=0) + 2, n_cells)
    bw, bh = int(i1 - i0), int(j1 - j0)
    nb = bw * bh
    hit_local = (ij[:, 0] - i0) * bh + (ij[:, 1] - j0)
    # occupied evidence: once per (scan, cell)
    occ_mark = np.zeros(n_scans * nb, dtype=bool)
    occ_mark[scan[inside] * nb + hit_local[inside]] = True
    occ_box = occ_mark.reshape(n_scans, nb).sum(axis=0)
    occ[i0:i1, j0:j1] = occ_box.reshape(bw, bh)

    # free evidence: sample each beam from where it enters the box up to its return
    lo = (np.array([i0, j0]) - n_cells / 2) * res_m
    hi = (np.array([i1, j1]) - n_cells / 2) * res_m
    o = origins[scan]
    d = hits - o
    rng_m = np.hypot(d[:, 0], d[:, 1])
    ok = inside & (rng_m > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = d / rng_m[:, None]
        inv = 1.0 / u
        t1 = (lo - o) * inv
        t2 = (hi - o) * inv
    t_enter = np.nanmax(np.minimum(t1, t2), axis=1)
    t_enter = np.maximum(np.where(np.isfinite(t_enter), t_enter, 0.0), 0.0)
    step = 0.5 * res_m
    n_samp = np.where(ok, np.ceil((rng_m - t_enter) / step), 0).clip(min=0).astype(np.int64)
    total = int(n_samp.sum())
    if total == 0:
        return occ, free
    beam = np.repeat(np.arange(hits.shape[0]), n_samp)
    first = np.cumsum(n_samp) - n_samp
    s = t_enter[beam] + (np.arange(total) - first[beam]) * step
    pts = o[beam] + u[beam] * s[:, None]
    si = np.floor(pts[:, 0] / res_m + n_cells / 2).astype(np.int64) - i0
    sj = np.floor(pts[:, 1] / res_m + n_cells / 2).astype(np.int64) - j0
    sloc = si * bh + sj
    keep = (si >= 0) & (si < bw) & (sj >= 0) & (sj < bh) & (sloc != hit_local[beam])
    free_mark = np.zeros(n_scans * nb, dtype=bool)
    free_mark[scan[beam[keep]] * nb + sloc[keep]] = True
    free_mark &= ~occ_mark
    free[i0:i1, j0:j1] = free_mark.reshape(n_scans, nb).sum(axis=0).reshape(bw, bh)
    return occ, free


def occupancy_grid(hits_xy: np.ndarray, hit_scan: np.ndarray, origins_xy: np.ndarray,
                   res_m: float, n_cells: int, *, p_occupied: float = 0.7, p_free: float = 0.4,
                   threshold: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """(occupied (n, n) bool, log_odds (n, n) float64) of the binary Bayes filter (eq. 5).

    ``log_odds = n_occ * logit(p_occupied) + n_free * logit(p_free)`` from ``evidence_counts``;
    a cell is occupied when ``sigmoid(log_odds) > threshold``.
    """
    if not (0.5 < p_occupied < 1.0 and 0.0 < p_free < 0.5 and 0.0 < threshold < 1.0):
        raise ValueError("need 0.5 < p_occupied < 1, 0 < p_free < 0.5, 0 < threshold < 1")
    occ, free = evidence_counts(hits_xy, hit_scan, origins_xy, res_m, n_cells)
    log_odds = occ * logit(p_occupied) + free * logit(p_free)
    return log_odds > logit(threshold), log_odds
