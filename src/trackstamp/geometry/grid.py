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

    # per-axis 1-D arrays throughout: gathers and reductions on (N, 2) arrays cost 2-3x more
    hx, hy = hits[:, 0].copy(), hits[:, 1].copy()
    half = n_cells / 2
    ci = np.floor(hx / res_m + half).astype(np.int64)
    cj = np.floor(hy / res_m + half).astype(np.int64)
    inside = (ci >= 0) & (ci < n_cells) & (cj >= 0) & (cj < n_cells)
    if not inside.any():
        return occ, free
    # work in the box of cells holding returns, grown by one cell: (bw, bh) cells from (i0, j0)
    ci_in, cj_in = ci[inside], cj[inside]
    i0, j0 = max(int(ci_in.min()) - 1, 0), max(int(cj_in.min()) - 1, 0)
    i1, j1 = min(int(ci_in.max()) + 2, n_cells), min(int(cj_in.max()) + 2, n_cells)
    bw, bh = i1 - i0, j1 - j0
    nb = bw * bh
    hit_local = (ci - i0) * bh + (cj - j0)
    scan_base = scan * nb
    # occupied evidence: once per (scan, cell)
    occ_mark = np.zeros(n_scans * nb, dtype=bool)
    occ_mark[(scan_base + hit_local)[inside]] = True
    occ_box = occ_mark.reshape(n_scans, nb).sum(axis=0)
    occ[i0:i1, j0:j1] = occ_box.reshape(bw, bh)

    # free evidence: sample each beam from where it enters the box up to its return. (A
    # beam's own return cell needs no exclusion here: it holds a return of that scan, and
    # such cells are cleared from the free marks below.)
    lox, loy = (i0 - half) * res_m, (j0 - half) * res_m
    hix, hiy = (i1 - half) * res_m, (j1 - half) * res_m
    ox, oy = origins[:, 0][scan], origins[:, 1][scan]
    dx, dy = hx - ox, hy - oy
    rng_m = np.hypot(dx, dy)
    ok = inside & (rng_m > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux, uy = dx / rng_m, dy / rng_m
        inv_x, inv_y = 1.0 / ux, 1.0 / uy
        # entry parameter: the larger of the per-axis slab entries (NaN on an axis ignored)
        t_enter = np.fmax(np.minimum((lox - ox) * inv_x, (hix - ox) * inv_x),
                          np.minimum((loy - oy) * inv_y, (hiy - oy) * inv_y))
    t_enter = np.maximum(np.where(np.isfinite(t_enter), t_enter, 0.0), 0.0)
    step = 0.5 * res_m
    n_samp = np.where(ok, np.ceil((rng_m - t_enter) / step), 0).clip(min=0).astype(np.int64)
    total = int(n_samp.sum())
    if total == 0:
        return occ, free
    beam = np.repeat(np.arange(hits.shape[0]), n_samp)
    first = np.cumsum(n_samp) - n_samp
    s = t_enter[beam] + (np.arange(total) - first[beam]) * step
    si = np.floor((ox[beam] + ux[beam] * s) / res_m + half).astype(np.int64) - i0
    sj = np.floor((oy[beam] + uy[beam] * s) / res_m + half).astype(np.int64) - j0
    # in the box: unsigned views turn the two-sided tests into one comparison each
    keep = (si.view(np.uint64) < bw) & (sj.view(np.uint64) < bh)
    free_mark = np.zeros(n_scans * nb, dtype=bool)
    free_mark[(scan_base[beam] + si * bh + sj)[keep]] = True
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
