"""Stamp features (paper §4.3, eq. 6-9): four per level, min and max over levels, + max speed.

Exact definitions, for one level's occupancy grid with ``A`` occupied cells (cells off the grid
count as free; all values are in cell units, so they do not depend on the level's cell size):

* ``num_cells`` = A.
* ``connect`` (8-connectivity) = the mean, over occupied cells, of the number of occupied cells
  among their 8 neighbours ("counting the n neighbours for each of the cells, adding the count
  and normalising", §4.3). In [0, 8].
* ``compact`` (eq. 7, perimeter / area) = P / A with the perimeter P the number of
  (occupied cell, free 8-neighbour) pairs and the area A the number of occupied cells. Hence
  ``compact = 8 - connect`` exactly; this is what Table 1 shows (each row's compactness and
  connectivity add up to 8), and why the paper finds the two interchangeable (Comb1/Comb2).
* ``asp_ratio`` (eq. 6, minor / major axis) = MinorAxisLength / MajorAxisLength of the ellipse
  with the same second moments as the occupied cells taken as unit squares (Matlab's
  ``regionprops`` convention): with the cell-centre covariance ``C`` of the occupied cells and
  ``M = C + I/12``, ``asp_ratio = sqrt(lambda_min(M) / lambda_max(M))``. A filled a x b
  rectangle gives exactly b/a, a straight line of n cells 1/n, a disc about 1, one cell 1.

An empty level (no occupied cell) gives NaN for all four: such a stamp carries no shape.

The stamp feature vector (eq. 8-9), in the order of ``FEATURE_NAMES``: min and max over the
levels of asp_ratio, compact, connect, num_cells, then the track's max speed (m/s).

Two extra track features (``EXTRA_FEATURE_NAMES``, not the paper's; ``motion_extents``): the
object's visible extent across and along its direction of motion, in metres. Why: the paper's
shape features are invariant to the stamp's orientation, so they cannot tell which face of the
object the laser saw. On streets most objects move along the line of sight and are seen end-on:
a car's rear is a 1.7-2.5 m line, a bike seen obliquely a 1.5-1.8 m line along its frame, and
the two get the same aspect ratio and similar cell counts (measured on held-out campus logs: 42
of 299 cars labelled bike, 16 of 51 bikes labelled car). The direction of motion says which face
it is: a car's extent across its motion is its width (>= 1.65 m) whenever its front or rear is
in view, a bike's never exceeds its handlebar and legs (~0.4 m); along its motion a bike shows
at most its length (< 2.2 m), a car seen side-on its length (>= 3.6 m).

One viewing-condition feature (``COVARIATE_NAMES``, ``track_range``): the track's median range
from the laser, in metres. It says nothing about the class by itself (an object may be near or
far), but every shape feature depends on it: far away an object gives few returns (a car at
35 m seen through a gap between parked cars shows 2-5), so its extents and cells shrink. The
unsupervised labels therefore use it as a covariate only: each class Gaussian is conditioned
on it (``learning.clustering.AnchoredGaussianMixture`` ``covariates``), so a small extent far
away is less evidence against a car than the same extent near by.

Three viewing-quality features (``VIEW_FEATURE_NAMES``, ``view_features``; session 15, not in
``ALL_FEATURE_NAMES``, never class evidence): the track's median number of returns per segment,
how end-on it is seen (the median |cos| between its direction of motion and the line of sight)
and the time span of its segments. They say which of the other features the track can show at
all: a far bike seen end-on (one return a scan at 30-40 m) has no measurable length along its
motion, and a track shorter than the speed window has only a whole-span mean speed, a third of
a second of centroid jumps for an impure track. The unsupervised labeller leaves those
features out of such a track's evidence (``learning.unsupervised.label_tracks``: ``hide_*``).

A fourth viewing-quality feature (session 16, ``occluded_frac``): the share of the track's segments
with an occluded edge (``occluded_edges``: the beam just outside the segment's first or last return
hits something nearer, or that return is at the edge of the field of view). Such a segment shows
only part of its object, so its extents are lower bounds: a car 25-40 m ahead, half hidden by
something nearer, shows 2-3 returns, 0.2-0.5 m of its 1.8 m rear, a walker's width, and a car
passing behind obstacles 0.7-1.5 m of its side, a bike's length. The labeller then takes such a
track's extents as censored (the object is at least that wide and long;
``learning.clustering.AnchoredGaussianMixture`` ``censored``) instead of as measured. It needs the front end to record each observation's flag
(``TrackBuffer.edge_occluded``); without it the feature is NaN and nothing is censored.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from trackstamp.records import Stamp
from trackstamp.stamps.motion import local_linear_fit, segment_centroids

FEATURE_NAMES: tuple[str, ...] = (
    "min_asp_ratio", "max_asp_ratio", "min_compact", "max_compact",
    "min_connect", "max_connect", "min_num_cells", "max_num_cells", "max_speed",
)
"""The 9 stamp features of eq. (9), in this fixed order (columns of tracks.parquet)."""

LEVEL_FEATURE_NAMES: tuple[str, ...] = ("asp_ratio", "compact", "connect", "num_cells")

EXTRA_FEATURE_NAMES: tuple[str, ...] = ("across_extent", "along_extent", "median_range")
"""Track features beyond the paper's 9 (``motion_extents``, ``track_range``; metres)."""

VIEW_FEATURE_NAMES: tuple[str, ...] = ("median_returns", "end_on_cos", "span_s", "occluded_frac")
"""Viewing-quality features of a track (``view_features``; module doc): not searched, not
conditioned on, only used to hide features the track cannot show from the labeller's EM, or to take
its extents as lower bounds (``occluded_frac``)."""

COVARIATE_NAMES: tuple[str, ...] = ("median_range",)
"""Features of the viewing conditions, not of the object: used only to condition the class
models on (module doc), never searched as class evidence."""

ALL_FEATURE_NAMES: tuple[str, ...] = FEATURE_NAMES + EXTRA_FEATURE_NAMES
"""The paper's 9 stamp features, then the extra ones: the columns of a collector's feature frame."""


def occupied_neighbours(grid: np.ndarray) -> np.ndarray:
    """(n, m) int: for each cell, how many of its 8 neighbours are occupied (off-grid = free)."""
    g = np.asarray(grid, dtype=bool)
    p = np.pad(g, 1).astype(np.int16)
    n, m = g.shape
    total = np.zeros((n, m), dtype=np.int16)
    for di in (0, 1, 2):
        for dj in (0, 1, 2):
            if di == 1 and dj == 1:
                continue
            total += p[di:di + n, dj:dj + m]
    return total


def level_features(grid: np.ndarray) -> dict[str, float]:
    """The four per-level features of one (n, m) bool grid (definitions in the module doc)."""
    g = np.asarray(grid, dtype=bool)
    if g.ndim != 2:
        raise ValueError(f"level_features needs a 2-D grid, got shape {g.shape}")
    ii, jj = np.nonzero(g)
    a = ii.size
    if a == 0:
        return dict.fromkeys(LEVEL_FEATURE_NAMES, float("nan"))
    connect = float(occupied_neighbours(g)[ii, jj].sum()) / a
    x = np.column_stack([ii, jj]).astype(np.float64)
    x -= x.mean(axis=0)
    m = x.T @ x / a + np.eye(2) / 12.0
    lam = np.linalg.eigvalsh(m)
    return {
        "asp_ratio": float(np.sqrt(lam[0] / lam[1])),
        "compact": 8.0 - connect,
        "connect": connect,
        "num_cells": float(a),
    }


def level_feature_table(stamp: Stamp) -> np.ndarray:
    """(L, 4) per-level features (rows: levels fine to coarse; columns: LEVEL_FEATURE_NAMES),
    i.e. the paper's Table 1 for one stamp."""
    return np.array([[level_features(lv)[k] for k in LEVEL_FEATURE_NAMES] for lv in stamp.levels])


def stamp_features(stamp: Stamp) -> np.ndarray:
    """(9,) stamp feature vector of eq. (9), ordered as ``FEATURE_NAMES``."""
    t = level_feature_table(stamp)
    out = np.empty(9)
    out[0:8:2] = t.min(axis=0)
    out[1:8:2] = t.max(axis=0)
    out[8] = stamp.max_speed_mps
    return out


def stamp_features_dict(stamp: Stamp) -> dict[str, float]:
    """``stamp_features`` keyed by ``FEATURE_NAMES``."""
    return dict(zip(FEATURE_NAMES, stamp_features(stamp).tolist(), strict=True))


def motion_extents(segments_odom: Sequence[np.ndarray], stamps_s: np.ndarray, *, window_s: float = 1.0,
                   min_speed_mps: float = 0.3, min_points: int = 2, across_quantile: float = 0.5,
                   along_quantile: float = 0.5) -> tuple[float, float]:
    """(across_extent_m, along_extent_m) of a track: its visible extent across and along its
    direction of motion (module doc: why).

    Exact definition. ``segments_odom[k]`` (N_k, 2) are the k-th segment's returns in a fixed
    frame at time ``stamps_s[k]`` (increasing).

    * Direction of motion u_k: the velocity of a box-kernel local linear fit of the segment
      centroids over ``window_s`` (``stamps.motion.local_linear_fit``, as the motion
      alignment), normalised, where its speed is at least ``min_speed_mps``; a slower segment
      takes the direction of the nearest earlier fast one (the first fast one if none is
      earlier). A track never that fast uses the major principal axis of each segment instead.
    * For every segment with at least ``min_points`` returns: a_k = max - min of the returns
      projected on the normal of u_k (across), b_k = max - min projected on u_k (along).
    * across_extent = the ``across_quantile`` of the a_k, along_extent = the ``along_quantile``
      of the b_k; both the median by default: an occasional segment merged with a neighbour
      must not make a pedestrian wide or long. (Chosen on the design scenario, leave one log
      out, anchored EM on {max_speed, across, along}: quantiles (across, along) (0.5, 0.5)
      91.4 %, (0.5, 0.75) 90.1 %, (0.5, 0.9) 88.1 %, (0.5, 1.0) 85.3 %, (0.9, 0.9) 88.3 %;
      ``min_points`` 3 instead of 2: 86.3 %.)

    A track with no segment of ``min_points`` returns gets (0, 0). Raises ValueError for a
    count mismatch or bad parameters.
    """
    t = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    if t.shape[0] != len(segments_odom):
        raise ValueError(f"motion_extents: {len(segments_odom)} segments but {t.shape[0]} stamps")
    if not window_s > 0 or not 0 <= across_quantile <= 1 or not 0 <= along_quantile <= 1 or min_points < 2:
        raise ValueError("motion_extents: need window_s > 0, quantiles in [0, 1], min_points >= 2")
    segs = [np.asarray(s, dtype=np.float64).reshape(-1, 2) for s in segments_odom]
    sizes = np.array([s.shape[0] for s in segs], dtype=np.int64)
    keep = np.flatnonzero(sizes > 0)
    use = np.flatnonzero(sizes[keep] >= min_points)  # positions in ``keep``
    if use.size == 0:
        return 0.0, 0.0
    cents = np.array([segs[k].mean(axis=0) for k in keep])
    _, vel = local_linear_fit(t[keep], cents, window_s)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    fast = speed >= min_speed_mps
    if fast.any():
        last = np.maximum.accumulate(np.where(fast, np.arange(keep.size), -1))
        last = np.where(last < 0, int(np.flatnonzero(fast)[0]), last)
        u = vel[last] / speed[last][:, None]
    else:
        u = np.array([_major_axis(segs[k]) for k in keep])
    pts = np.vstack([segs[keep[i]] for i in use])
    owner = np.repeat(np.arange(use.size), sizes[keep[use]])
    uu = u[use][owner]
    along = np.einsum("ij,ij->i", pts, uu)
    across = pts[:, 1] * uu[:, 0] - pts[:, 0] * uu[:, 1]
    a = _group_ptp(across, owner, use.size)
    b = _group_ptp(along, owner, use.size)
    return float(np.quantile(a, across_quantile)), float(np.quantile(b, along_quantile))


def track_range(segments_odom: Sequence[np.ndarray], sensor_odom_m: np.ndarray) -> float:
    """The track's median range (m): the median over its non-empty segments of the distance
    from the laser (``sensor_odom_m`` (K, 2), its position at each segment's scan, same fixed
    frame) to the centroid of the segment's returns (``segments_odom[k]`` (N_k, 2)). NaN for a
    track without a return. Raises ValueError for a count mismatch."""
    sensor = np.asarray(sensor_odom_m, dtype=np.float64).reshape(-1, 2)
    if sensor.shape[0] != len(segments_odom):
        raise ValueError(f"track_range: {len(segments_odom)} segments but {sensor.shape[0]} sensor positions")
    segs = [np.asarray(s, dtype=np.float64).reshape(-1, 2) for s in segments_odom]
    keep = [k for k, s in enumerate(segs) if s.shape[0] > 0]
    if not keep:
        return float("nan")
    cents = np.array([segs[k].mean(axis=0) for k in keep])
    return float(np.median(np.hypot(*(cents - sensor[keep]).T)))


def view_features(segments_odom: Sequence[np.ndarray], stamps_s: np.ndarray, sensor_odom_m: np.ndarray, *,
                  window_s: float = 1.0, min_speed_mps: float = 0.3) -> tuple[float, float, float]:
    """(median_returns, end_on_cos, span_s) of a track (``VIEW_FEATURE_NAMES``; module doc: why).

    Exact definition, over the track's non-empty segments k (``segments_odom[k]`` (N_k, 2) returns
    in a fixed frame at ``stamps_s[k]``, increasing; ``sensor_odom_m[k]`` (2,) the laser there):

    * median_returns = the median of N_k;
    * end_on_cos = the median, over the segments whose centroid velocity (the box-kernel local
      linear fit over ``window_s`` of ``motion_extents``) is at least ``min_speed_mps``, of
      |u_k . l_k|, u_k that velocity's direction and l_k the unit vector from the laser to the
      segment's centroid: 1 for an object moving along the line of sight (seen end-on), 0 for one
      crossing it; NaN when no segment is that fast (no direction of motion);
    * span_s = the time from the first to the last of them (0 for one segment).

    A track without a return gives (0, NaN, 0). Raises ValueError for a count mismatch or
    ``window_s <= 0``.
    """
    t = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    sensor = np.asarray(sensor_odom_m, dtype=np.float64).reshape(-1, 2)
    if t.shape[0] != len(segments_odom) or sensor.shape[0] != len(segments_odom):
        raise ValueError(f"view_features: {len(segments_odom)} segments, {t.shape[0]} stamps and "
                         f"{sensor.shape[0]} sensor positions")
    if not window_s > 0:
        raise ValueError(f"view_features: window_s must be > 0, got {window_s}")
    segs = [np.asarray(s, dtype=np.float64).reshape(-1, 2) for s in segments_odom]
    keep, cents = segment_centroids(segs)
    if keep.size == 0:
        return 0.0, float("nan"), 0.0
    sizes = np.array([segs[k].shape[0] for k in keep.tolist()], dtype=np.float64)
    tk = t[keep]
    _, vel = local_linear_fit(tk, cents, window_s)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    los = cents - sensor[keep]
    dist = np.hypot(los[:, 0], los[:, 1])
    fast = (speed >= min_speed_mps) & (dist > 0)
    if fast.any():
        cos = np.abs((vel[fast] * los[fast]).sum(axis=1)) / (speed[fast] * dist[fast])
        end_on = float(np.median(np.clip(cos, 0.0, 1.0)))
    else:
        end_on = float("nan")
    return float(np.median(sizes)), end_on, float(tk[-1] - tk[0])


def occluded_edges(ranges_m: np.ndarray, first_beam: np.ndarray, last_beam: np.ndarray, *,
                   margin_m: float = 0.3) -> np.ndarray:
    """(n,) bool: which of a scan's n segments have an occluded edge (module doc: why).

    ``ranges_m`` (B,) the scan's ranges; segment j's returns lie on beams ``first_beam[j]`` ..
    ``last_beam[j]`` (inclusive, ``first <= last``). Its first edge is occluded when beam
    ``first - 1`` has a finite positive range below ``ranges_m[first] - margin_m`` (something nearer
    hides what lies beyond the edge) or does not exist (the edge of the field of view); the last edge
    likewise with beam ``last + 1``. A beam without a return (inf, NaN, 0) hides nothing. Raises
    ValueError for beams outside the scan or ``first > last``."""
    r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
    b0 = np.asarray(first_beam, dtype=np.int64).reshape(-1)
    b1 = np.asarray(last_beam, dtype=np.int64).reshape(-1)
    n = r.shape[0]
    if b0.shape != b1.shape or (b0.size and (b0.min() < 0 or b1.max() >= n or np.any(b0 > b1))):
        raise ValueError(f"occluded_edges: segments' beams must satisfy 0 <= first <= last < {n}")
    out = (b0 == 0) | (b1 == n - 1)
    for edge, nb in ((b0, b0 - 1), (b1, b1 + 1)):
        inside = (nb >= 0) & (nb < n)
        q = r[np.clip(nb, 0, n - 1)]
        with np.errstate(invalid="ignore"):
            nearer = np.isfinite(q) & (q > 0) & (q < r[edge] - margin_m)
        out |= inside & nearer
    return out


def occluded_edges_packed(ranges_m: np.ndarray, beams: np.ndarray, counts: np.ndarray, *,
                          margin_m: float = 0.3) -> np.ndarray:
    """``occluded_edges`` of n segments given as their returns' beam indices stacked (``beams``,
    segment j the next ``counts[j]`` of them, any order inside) instead of first / last beams, in one
    compiled call (the front end's per-scan use: ~18 segments a scan). A segment with no return: False.
    The same flags as ``occluded_edges`` (tests/stamps/test_label4_occlusion.py)."""
    r = np.ascontiguousarray(ranges_m, dtype=np.float64).reshape(-1)
    b = np.ascontiguousarray(beams, dtype=np.int64).reshape(-1)
    c = np.ascontiguousarray(counts, dtype=np.int64).reshape(-1)
    out, ok = _occluded_kernel(r, b, c, float(margin_m))  # checks its input in the same pass (per scan)
    if not ok:
        raise ValueError(f"occluded_edges_packed: counts must be >= 0 and sum to the {b.shape[0]} beams given, "
                         f"beams in [0, {r.shape[0]})")
    return out


@njit(cache=True)
def _occluded_kernel(r, beams, counts, margin):  # pragma: no cover - compiled
    """(flags, ok): ``occluded_edges_packed``'s flags; ok False (flags unfinished) when the counts are
    negative, do not sum to the beams, or a beam lies outside the scan."""
    n = r.shape[0]
    out = np.zeros(counts.shape[0], dtype=np.bool_)
    a = 0
    for j in range(counts.shape[0]):
        c = counts[j]
        if c < 0 or a + c > beams.shape[0]:
            return out, False
        if c == 0:
            continue
        lo = beams[a]
        hi = beams[a]
        for k in range(a + 1, a + c):
            lo = min(lo, beams[k])
            hi = max(hi, beams[k])
        a += c
        if lo < 0 or hi >= n:
            return out, False
        if lo == 0 or hi == n - 1:
            out[j] = True
            continue
        q = r[lo - 1]
        if np.isfinite(q) and q > 0 and q < r[lo] - margin:
            out[j] = True
            continue
        q = r[hi + 1]
        if np.isfinite(q) and q > 0 and q < r[hi] - margin:
            out[j] = True
    return out, a == beams.shape[0]


def occluded_fraction(segments_odom: Sequence[np.ndarray], edge_occluded: Sequence[bool] | None) -> float:
    """``occluded_frac`` of a track (``VIEW_FEATURE_NAMES``): the share of its non-empty segments
    (``segments_odom[k]`` (N_k, 2)) whose ``edge_occluded[k]`` (``occluded_edges`` at that scan) is
    True. NaN without flags, with one per segment missing, or without a return."""
    if edge_occluded is None or len(edge_occluded) != len(segments_odom):
        return float("nan")
    sizes = np.array([np.asarray(s).reshape(-1, 2).shape[0] for s in segments_odom], dtype=np.int64)
    keep = sizes > 0
    if not keep.any():
        return float("nan")
    return float(np.mean(np.asarray(edge_occluded, dtype=bool)[keep]))


def _major_axis(points: np.ndarray) -> np.ndarray:
    """(2,) unit major principal axis of (N, 2) points (x axis for a single point)."""
    if points.shape[0] < 2:
        return np.array([1.0, 0.0])
    d = points - points.mean(axis=0)
    w, v = np.linalg.eigh(d.T @ d)
    return v[:, int(np.argmax(w))]


def _group_ptp(values: np.ndarray, owner: np.ndarray, n: int) -> np.ndarray:
    """(n,) max - min of ``values`` per group ``owner`` (every group non-empty)."""
    hi = np.full(n, -np.inf)
    lo = np.full(n, np.inf)
    np.maximum.at(hi, owner, values)
    np.minimum.at(lo, owner, values)
    return hi - lo
