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
* the track's max speed is the ``quantile`` of the ``v_k`` (a high percentile: a single
  spurious jump, such as a track switching to a neighbour, cannot set it).

A track shorter than ``window_s`` gets its mean speed over its whole span; a track with fewer
than two segments with returns, or no elapsed time, gets 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def robust_max_speed(segments_odom: Sequence[np.ndarray], stamps_s: np.ndarray, *,
                     window_s: float = 2.0, quantile: float = 0.9) -> float:
    """Robust max speed (m/s) of a track from its segments (definition in the module doc).

    ``segments_odom[k]`` (N_k, 2) returns of the k-th segment in a fixed frame, ``stamps_s``
    (K,) their times, increasing. Empty segments are ignored. Raises ValueError for a count
    mismatch, ``window_s <= 0`` or ``quantile`` outside [0, 1].
    """
    t = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    if t.shape[0] != len(segments_odom):
        raise ValueError(f"robust_max_speed: {len(segments_odom)} segments but {t.shape[0]} stamps")
    if not window_s > 0 or not 0.0 <= quantile <= 1.0:
        raise ValueError("robust_max_speed: need window_s > 0 and 0 <= quantile <= 1")
    sizes = np.array([np.asarray(s).reshape(-1, 2).shape[0] for s in segments_odom], dtype=np.int64)
    keep = sizes > 0
    if keep.sum() < 2:
        return 0.0
    pts = np.vstack([np.asarray(s, dtype=np.float64).reshape(-1, 2) for s, k in
                     zip(segments_odom, keep, strict=True) if k])
    idx = np.repeat(np.arange(int(keep.sum())), sizes[keep])
    c = np.zeros((int(keep.sum()), 2))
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
    return float(np.quantile(v, quantile))
