"""The track's max speed (the 9th stamp feature, paper §4.3), estimated robustly from its motion.

The paper's motion feature is "the max speed of the track". The tracker's per-update speed
estimate is a poor source for a maximum: on pedestrians (1-3 returns a scan, centroids that
jump by a body width when a leg or a neighbour joins the segment) its maximum reaches 14 m/s
for people walking at 1.4 m/s, which puts pedestrians among cars and bikes. Here the speed of
the track is measured from the track's own segments over a time window, and its maximum is
taken as a high percentile:

* ``c_k`` is the centroid of the k-th segment's returns in a fixed frame (odom), at ``t_k``;
* for every k, ``j(k)`` is the first later segment with ``t_j >= t_k + window_s`` and
  ``v_k = |c_j - c_k| / (t_j - t_k)`` the mean speed over that span (segment noise and
  centroid jumps are divided by the span, not by one scan period);
* a span counts only if its centroid path is consistent with one motion: the RMS distance of
  the centroids ``c_k .. c_j`` from their least-squares line in time is at most
  ``consistency_tol_m`` plus ``consistency_extent_share`` times the track's median segment
  size (bounding-box diagonal: a car's visible outline slides along its body, a walker's does
  not). A span over a hop (the track coasting through a miss and picked up again on clutter
  or another walker metres away) is a step, not a line, and is left out. If no span passes,
  the median span speed is the track's (its path is inconsistent everywhere);
* the track's max speed is the ``quantile`` of the counted ``v_k`` (a high percentile: a single
  spurious jump, such as a track switching to a neighbour, cannot set it).

A track shorter than ``window_s`` gets its mean speed over its whole span; a track with fewer
than two segments with returns, or no elapsed time, gets 0.

Why the consistency test (session 12, helper SPIKE; laser-only streams of the tuning pairs,
true moving tracks with a stamp, true object by the Contract 2 rule): before it, 15 of 285
pedestrians on campus 3201/3202 and 29 of 262 on 3401/3402 had a max speed above 3 m/s (after:
9 and 13; figures for bikes and cars at ``config.StampConfig.speed_consistency_tol_m``). Their
causes, from the segments and the true object behind each: tracks that coast through a
0.3-1 s miss and are picked up again 4-9 m away on unlabelled returns (clutter; 3201 tracks 408,
929, 866, 1358: 5.3, 3.9, 12.9, 7.5 m/s), short tracks (under 1 s) whose whole-span mean
includes a start on clutter or a segment that merges a group of walkers (3201 tracks 12, 944:
6.4, 4.7 m/s; left as they are: a minimum span dropped 15 % of the bikes), and tracks hopping
between walkers of a group (3201 track 1365). Tried, not kept: splitting tracks at gaps over
0.2-0.5 s (short runs' whole-run means add pedestrians), the minimum of a span's halves
(vehicles' speeds drop by 30 %), the speed from only the segments the stamp used (8.7 % of the
vehicles drop), the smallest span speed when no span passes (a half-clutter bike falls to 0.4 m/s).
Session 15: the median or the 0.75 quantile of the counted span speeds instead of the 0.9 (labels in CV
on 3201/3202 / 3401/3402, max_speed's design statistics, 95.31 / 96.58 -> 95.12 / 96.67 and 95.31 / 96.67):
the far end-on bikes called pedestrian span 1-3 s, mostly under the window, so their speed is one
whole-span mean either way (``learning.unsupervised``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def robust_max_speed(segments_odom: Sequence[np.ndarray], stamps_s: np.ndarray, *,
                     window_s: float = 2.0, quantile: float = 0.9, consistency_tol_m: float | None = None,
                     consistency_extent_share: float = 0.0) -> float:
    """Robust max speed (m/s) of a track from its segments (definition in the module doc).

    ``segments_odom[k]`` (N_k, 2) returns of the k-th segment in a fixed frame, ``stamps_s``
    (K,) their times, increasing. Empty segments are ignored. ``consistency_tol_m`` None: every
    span counts (no consistency test). Raises ValueError for a count mismatch, ``window_s <= 0``,
    ``quantile`` outside [0, 1] or a negative consistency tolerance or share.
    """
    t = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    if t.shape[0] != len(segments_odom):
        raise ValueError(f"robust_max_speed: {len(segments_odom)} segments but {t.shape[0]} stamps")
    if not window_s > 0 or not 0.0 <= quantile <= 1.0:
        raise ValueError("robust_max_speed: need window_s > 0 and 0 <= quantile <= 1")
    if (consistency_tol_m is not None and not consistency_tol_m >= 0) or not consistency_extent_share >= 0:
        raise ValueError("robust_max_speed: need consistency_tol_m >= 0 (or None) and consistency_extent_share >= 0")
    sizes = np.array([np.asarray(s).reshape(-1, 2).shape[0] for s in segments_odom], dtype=np.int64)
    keep = sizes > 0
    if keep.sum() < 2:
        return 0.0
    kept = [np.asarray(s, dtype=np.float64).reshape(-1, 2) for s, k in zip(segments_odom, keep, strict=True) if k]
    pts = np.vstack(kept)
    idx = np.repeat(np.arange(len(kept)), sizes[keep])
    c = np.zeros((len(kept), 2))
    np.add.at(c, idx, pts)
    c /= sizes[keep][:, None]
    t = t[keep]
    span = t[-1] - t[0]
    if not span > 0:
        return 0.0
    if span < window_s:
        return float(np.linalg.norm(c[-1] - c[0]) / span)
    j = np.searchsorted(t, t + window_s, side="left")
    i = np.flatnonzero(j < t.size)
    j = j[i]
    v = np.linalg.norm(c[j] - c[i], axis=1) / (t[j] - t[i])
    if consistency_tol_m is None:
        return float(np.quantile(v, quantile))
    starts = np.concatenate([[0], np.cumsum(sizes[keep])[:-1]])
    size_m = np.median(np.linalg.norm(np.maximum.reduceat(pts, starts, axis=0)
                                      - np.minimum.reduceat(pts, starts, axis=0), axis=1))
    ok = line_fit_rms(c, t, i, j) <= consistency_tol_m + consistency_extent_share * size_m
    if not ok.any():
        return float(np.median(v))
    return float(np.quantile(v[ok], quantile))


def line_fit_rms(c: np.ndarray, t: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(S,) RMS distance (m) of the points ``c[i_s .. j_s]`` (inclusive) from their least-squares
    line in time ``c = a + b t``, for every span s, in O(K + S) from prefix sums.
    ``c`` (K, 2), ``t`` (K,), ``i <= j`` (S,) indices."""
    t0 = t - t.mean()
    c0 = c - c.mean(axis=0)
    cols = np.column_stack([np.ones_like(t0), t0, t0 * t0, c0, t0[:, None] * c0, (c0 * c0).sum(axis=1)])
    cum = np.vstack([np.zeros((1, cols.shape[1])), np.cumsum(cols, axis=0)])
    s = cum[j + 1] - cum[i]  # per span: n, sum t, sum t^2, sum c (2), sum t c (2), sum |c|^2
    n, st, stt, sc, stc, scc = s[:, 0], s[:, 1], s[:, 2], s[:, 3:5], s[:, 5:7], s[:, 7]
    var_t = stt - st * st / n
    cov = stc - st[:, None] * sc / n[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        explained = np.where(var_t > 0, (cov * cov).sum(axis=1) / var_t, 0.0)
    sse = scc - (sc * sc).sum(axis=1) / n - explained
    return np.sqrt(np.maximum(sse, 0.0) / n)
