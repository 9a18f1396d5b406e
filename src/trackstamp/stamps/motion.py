"""Alignment of a track's segments by the track's own motion (for stamps of small objects).

ICP needs a few well-spread returns per segment. A pedestrian at 10-30 m gives 1-3 returns a
scan: most of its segments cannot be aligned by ICP at all, and the ones that can slip by a
few centimetres each, which over hundreds of scans smears the stamp into a trail metres long
(measured on the design scenario: pure pedestrian tracks of 450-600 segments with 46-65
level-0 cells, the size of a car's stamp). Here every segment, whatever its number of returns,
is placed in the object's frame given by the smoothed motion of the segment centroids:

* ``c_k`` is the centroid of segment k's returns (fixed frame), at time ``t_k``;
* the object's position and velocity at ``t_k`` are the intercept and slope of a least-squares
  line fitted to the ``(t_j, c_j)`` with ``|t_j - t_k| <= window_s / 2`` (local linear
  regression with a box kernel; computed for all k at once from prefix sums);
* the object's heading at ``t_k`` is the direction of that velocity when its speed is at least
  ``min_speed_mps``; otherwise the heading of the nearest earlier segment that had one (the
  first such heading before it; 0 if the track never moves that fast);
* segment k's alignment ``ref_T_odom`` is the inverse of the object pose
  ``(position, heading)``: its returns land in a frame that moves and turns with the object.

Why not the raw centroids: a pedestrian's legs swing the centroid by a stride every half
second; the box fit over ``window_s`` (1 s) follows the body instead.
"""

from __future__ import annotations

import numpy as np

from trackstamp.records import Pose2D


def local_linear_fit(t_s: np.ndarray, values: np.ndarray, window_s: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(fit (K, d), slope (K, d)) of a box-kernel local linear regression of ``values`` (K, d)
    on increasing times ``t_s`` (K,): at each ``t_k`` the least-squares line through the samples
    with ``|t_j - t_k| <= window_s / 2``, evaluated at ``t_k``. A window holding one time only
    gives the mean of its samples and slope 0."""
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    v = np.asarray(values, dtype=np.float64).reshape(t.size, -1)
    if not window_s > 0:
        raise ValueError(f"local_linear_fit: window_s must be > 0, got {window_s}")
    t0 = t - t[0] if t.size else t
    h = window_s / 2.0
    lo = np.searchsorted(t0, t0 - h, side="left")
    hi = np.searchsorted(t0, t0 + h, side="right")

    def prefix(a: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros((1,) + a.shape[1:]), np.cumsum(a, axis=0)])

    c1, ct, ctt = prefix(np.ones_like(t0)), prefix(t0), prefix(t0 * t0)
    cv, ctv = prefix(v), prefix(t0[:, None] * v)
    n = c1[hi] - c1[lo]
    s_t, s_tt = ct[hi] - ct[lo], ctt[hi] - ctt[lo]
    s_v, s_tv = cv[hi] - cv[lo], ctv[hi] - ctv[lo]
    # centre on t_k: sums of (t_j - t_k)
    u1 = s_t - n * t0
    u2 = s_tt - 2 * t0 * s_t + n * t0 * t0
    uv = s_tv - t0[:, None] * s_v
    var = u2 - u1 * u1 / n
    ok = var > 1e-12 * np.maximum(u2, 1e-300)
    slope = np.where(ok[:, None], (uv - u1[:, None] * s_v / n[:, None]) / np.where(ok, var, 1.0)[:, None], 0.0)
    fit = (s_v - slope * u1[:, None]) / n[:, None]
    return fit, slope


def segment_centroids(segments: tuple[np.ndarray, ...] | list[np.ndarray]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(keep (K,) indices of the non-empty segments, their centroids (K, 2)), in one pass."""
    sizes = np.array([s.shape[0] for s in segments], dtype=np.int64)
    keep = np.flatnonzero(sizes > 0)
    if keep.size == 0:
        return keep, np.empty((0, 2))
    pts = np.concatenate([segments[k] for k in keep.tolist()])
    starts = np.cumsum(sizes[keep]) - sizes[keep]
    return keep, np.add.reduceat(pts, starts, axis=0) / sizes[keep][:, None]


def motion_poses(segments: tuple[np.ndarray, ...] | list[np.ndarray], stamps_s: np.ndarray, *,
                 window_s: float = 1.0, min_speed_mps: float = 0.3,
                 centroids: tuple[np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(keep (K,) indices of the non-empty segments, position (K, 2), heading (K,)) of the
    object pose ``odom_T_object`` at each of them (definition in the module doc).
    ``centroids``: ``segment_centroids(segments)`` if already computed."""
    keep, cents = segment_centroids(segments) if centroids is None else centroids
    if keep.size == 0:
        return keep, np.empty((0, 2)), np.empty(0)
    t = np.asarray(stamps_s, dtype=np.float64).reshape(-1)[keep]
    pos, vel = local_linear_fit(t, cents, window_s)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    valid = speed >= min_speed_mps
    heading = np.arctan2(vel[:, 1], vel[:, 0])
    if valid.any():
        last = np.maximum.accumulate(np.where(valid, np.arange(keep.size), -1))
        last = np.where(last < 0, int(np.flatnonzero(valid)[0]), last)
        heading = heading[last]
    else:
        heading = np.zeros(keep.size)
    return keep, pos, heading


def motion_alignment(segments: tuple[np.ndarray, ...] | list[np.ndarray], stamps_s: np.ndarray, *,
                     window_s: float = 1.0, min_speed_mps: float = 0.3) -> list[Pose2D | None]:
    """Per segment, ``ref_T_odom`` placing its returns in the moving object frame (definition
    in the module doc); None for an empty segment."""
    keep, pos, heading = motion_poses(segments, stamps_s, window_s=window_s,
                                      min_speed_mps=min_speed_mps)
    out: list[Pose2D | None] = [None] * len(segments)
    for k, p, yaw in zip(keep.tolist(), pos.tolist(), heading.tolist(), strict=True):
        out[k] = Pose2D(p[0], p[1], yaw).inverse()
    return out
