"""The instantaneous laser features of a segment: the paper's 11 (§5.1, f_lsr1 … f_lsr11) and
5 extensions of ours (columns 11–15).

All are computed from one segment's returns in base_link, in beam order, plus the track's
speed, heading and running maxima. The paper names its features; the exact definitions below
are ours where it gives none (marked "ours"). With c the centroid, d_i = p_i − c the centred
returns, N their number:

 0 ``n_points``      N.
 1 ``norm_cov_x``    (1/N) Σ d_ix²   (m²): the point covariance in base_link X normalised by N
                     (the population variance; "normalised": per point, not summed; ours).
 2 ``norm_cov_y``    (1/N) Σ d_iy²   (m²), likewise in Y.
 3 ``range``         ‖c − s‖ (m), s the laser's position in base_link.
 4 ``cross_section`` ‖p_last − p_first‖ (m), first and last return in beam order (ours).
 5 ``linear_error``  mean orthogonal distance (m) of the returns to their total-least-squares
                     line (through c along the principal axis of the scatter).
 6 ``quad_error``    mean |v_i − (a u_i² + b u_i + e)| (m), with (u, v) the returns in the
                     principal-axis frame (u along the major axis, v along the minor axis,
                     v pointing away from the laser) and (a, b, e) the least-squares fit.
 7 ``curvature``     a (1/m), the 2nd-order coefficient of that fit: positive when the segment
                     bulges towards the laser (the arc of a circle of radius R seen from
                     outside gives a ≈ 1/(2R)). 0 for N < 3.
 8 ``l_shape_error`` mean orthogonal distance (m) to the best L: two perpendicular lines, the
                     first fitted to returns 1..k and the second to k+1..N (beam order). The
                     split k and the orientation minimise the summed squared distances,
                     solved in closed form for every k at once (for a unit normal n of the
                     first line the cost is nᵀ(S_A − S_B)n + tr(S_B), S the part's scatter
                     matrix); k = N (one straight line) is a candidate, so the L never fits
                     worse than the line in the squared sense.
 9 ``speed``         ‖v‖ (m/s), the track's speed at this scan (given).
10 ``max_speed``     the track's running maximum speed up to this scan (given): by default
                     (``samples.max_speed_hold_s`` 0.5) the *held* maximum, the running max over
                     its scans of the lowest ``speed`` over the last 0.5 s (the highest speed it
                     kept that long, ``features.laser_speed.HeldSpeedMax``); with 0 the running max
                     of the per-scan ``speed`` (the paper's).

Extensions (ours, not the paper's). Why: the paper's 11 cannot tell a bike from a car or a
pedestrian by its size once the view hides it (a bike from behind is as narrow as a walker, a
car's rear as short as a bike's side); measured on the held-out campus logs (5-fold CV by
track), the laser SVM with the paper's 11 features had a bike recall of ~45 % even on true
labels. The heading h is the unit direction of the track's velocity in base_link when its speed
is at least ``HEADING_MIN_SPEED_MPS``, else the last such direction (held in odom, so the
ego's turning does not turn it), else none (the front end's ``FrontEnd._history``); without a
heading the segment's major principal axis is used. Measured and not kept (session 8): no velocity heading
before a track is 0.5 s old (a newborn filter's velocity can be far off: on held-out campus
3101 a motorbike pulling away got one 117 degrees off at its second scan, and its running
``max_across_extent`` stayed a car's 1.39 m): on campus 3101/3102 laser SVM UL 93.1 -> 92.3 %,
combined 95.5 -> 95.4 %, bike samples called car 17.0 -> 20.2 %. With h⊥ = (−h_y, h_x):

11 ``along_extent``      max_i p_i·h − min_i p_i·h (m): the segment's length along the heading.
12 ``across_extent``     max_i p_i·h⊥ − min_i p_i·h⊥ (m): its width across the heading.
13 ``max_along_extent``  the track's running statistic of ``along_extent`` over its
                         observations so far, this scan included (every scan the tracker
                         updated the track, not only the sampled ones): by default
                         (``samples.extent_statistic = "median"``, ``RunningExtents``) the running
                         median over the scans whose segment has at least ``MEDIAN_MIN_POINTS``
                         returns (this scan's value before the first such scan); with ``"max"``
                         the running maximum (the name is that variant's).
14 ``max_across_extent`` likewise of ``across_extent``.
15 ``max_n_points``      the running maximum of ``n_points``.
16 ``occluded_frac``     the share of the track's observations so far, this one included, whose
                         segment has an occluded edge (the beam beside an end hits something more
                         than 0.3 m nearer, or the end is the field of view's:
                         ``stamps.features.occluded_edges``, the front end's
                         ``TrackBuffer.edge_occluded``); the labeller's per-track ``occluded_frac``,
                         causal. Why: a segment seen in part (a car's corner beside a parked car, a
                         bike's wheel behind a walker) has the size of a smaller class; the share
                         tells the classifier that the shape features are lower bounds.

All are causal (past and current scans of the track only), in the spirit of the paper's running
max speed, so the classifier stays instantaneous and usable online. The front end keeps the
running statistics per track (``pipeline.frontend.TrackBuffer.history``, order ``HISTORY_NAMES``)
and hands them to each sample; ``laser_features_batch`` takes them as ``history``.

Why the running median (session 9, issue 7): a running maximum keeps the worst scan of a track
for the rest of its life. A newborn filter's velocity can be far off (a motorbike pulling away
on campus 3101 got a heading 117 degrees off at its second scan, and its ``max_across_extent``
stayed a car's 1.39 m), and a segment merged for one scan with a neighbour or a parked car does
the same; the median over the track's scans (as the stamps' ``motion_extents``) ignores such
scans once the track has a few more. Measured with the reproduce plan (600 s campus, camera,
5-fold CV by track, persistent samples; the front end's inputs recorded once and the extensions
replayed, ``experiments/cv.py`` folds), tuning pair campus 3201/3202, running max -> median:
laser SVM UL 95.5 +- 1.0 -> 97.0 +- 0.6 % (every fold up), combined UL 98.4 -> 98.8 %, general
97.9 -> 98.2 %, laser SVM bike recall 80 -> 84 %, combined bikes called car 3 -> 3 %; no speed
unchanged (96.8 %: it drops both extents). Tried on the same pair and not kept: the 0.75 / 0.9
quantiles (laser SVM 96.5 / 96.3 %), median across with 0.9 quantile along (96.3 %), the
running max restarted once the track is 0.5 s old or has moved 1 m / 2 m (95.7 / 95.7 / 95.9 %),
the heading from the centroid's displacement over 1 s instead of the velocity (95.5 %; with the
median 96.3 %; bikes called car 8 %). Checked once, at the end, on the held-out pair 3101/3102
(same plan; the real front end, not the replay): laser SVM UL 93.1 +- 2.3 -> 93.5 +- 2.5 %,
combined UL 95.5 -> 95.7 %, general 94.4 -> 94.6 %, no speed 92.2 -> 92.2 %; its bikes called car
stay (laser SVM 18 -> 20 %, combined 17 -> 18 %): they are one motorbike (ground-truth object 73
of 3101, 43 % of the pair's persistent bike samples, up to 11 m/s estimated), whose running
``max_across_extent`` on the current front end is no longer a car's (0.64 m before, 0.43 m with
the median); what makes it a car is its car-like speed and a sibling track (1054 scans) that the
unsupervised labels call car (posterior 0.74, across 0.47 m, along 0.79 m: seen end-on), from
which the classifiers learn that this motorbike is a car.

Measured (laser SVM, 5-fold CV by track, UL / TL, paper's 11 -> all 16): evaluation seeds
3001+3002 92.6 / 92.8 -> 94.7 / 95.1 % (bike recall UL 43 -> 68 %); held-out seeds 3101+3102
(600 s campus, not used for any choice) 91.7 / 92.3 -> 94.4 / 95.0 % (bike 66 -> 81 %); the
fused laser + vision accuracy (persistent samples) 95.9 -> 97.5 % on 3001+3002 and 95.6 -> 97.1 %
on 3101+3102. The heading speed (0.5 m/s, with the hold) was compared on 3001+3002 with 0 m/s
(always the velocity, no hold) and 1 m/s: 94.7 / 94.9 / 95.1 % UL, within the folds' spread (± 3).

Speed-derived features (``SPEED_FEATURES``): ``speed``, ``max_speed`` and the four heading
extents 11–14 (the heading is the velocity's direction); Table 8's "without speed" variant
drops all six. ``max_n_points`` uses no velocity and stays.

Extra columns measured and not kept (session 14, laser SVM on the shipped labeller's UL labels,
5-fold CV by track, tuning pairs campus 3201/3202 | 3401/3402, base 97.13 | 94.68 %), each one
added to the 16: n_points·range 97.02 | 94.75, max_n_points·range 97.13 | 94.59, cross_section /
range 97.10 | 94.71, max_along / max_across 96.95 | 94.82, speed / max_speed 97.09 | 94.54; a
proxy of a causal running median of ``speed`` (over the track's 0.5 s samples, not its scans)
97.15 | 94.87, running mean 97.02 | 94.91: all within ±0.2 of base (fold sd 1.3–2.2).

Measured for issue 7 (session 16, laser LogitBoost / SVM on true labels, same CV, tuning pairs
3201/3202 | 3401/3402, base LogitBoost TL 97.18 | 95.38, SVM TL 97.17 | 94.63; details in
``learning/classifiers.py``): a 17th column of the object's *true* aspect (|cos| of its heading
to the line of sight, from the ground truth, an upper bound of an aspect feature from the
track's heading) 97.24 | 95.96, SVM 97.37 | 94.34: not worth a layout change. The *true* speed
as a 17th column 98.59 | 96.84 (its running max 98.40 | 98.08): the tracker's speed and its
running max (walkers over 2.5 m/s at 16-22 % of their samples) are what limits these features.

Session 17 (issue 7, laser classifiers on true labels below Table 2): the held max speed (10)
and ``occluded_frac`` (16). Measured first offline (the front end's per-scan speeds and
occlusion flags dumped once per log, the columns replaced / added; same folds and labels as the
fast CV, laser LogitBoost / SVM, UL then TL), tuning pairs 3201/3202 | 3401/3402, base LB 96.98 /
97.18, SVM 97.05 / 97.17 | LB 94.44 / 95.38, SVM 94.62 / 94.63 (fold sd 1.1-2.5):

* max_speed as a running quantile of the per-scan speed (walkers above 2.5 m/s: running max 23 /
  17 % of their samples, q75 2 / 1 %, q90 6 / 3 %): q75 LB 97.35 / 97.43, SVM 97.21 / 97.24 | LB
  95.01 / 95.44, SVM 95.04 / 94.75 (q60 / q70 / q80 / q90 alike or lower); the running max of a
  rolling median of 19 scans 97.05 / 97.13, 97.16 / 97.29 | 95.00 / 95.10, 95.08 / 94.91; the
  held max (rolling minimum of 9 / 19 scans, then the running max) alone: in the combinations
  below; the per-scan ``speed`` replaced by a rolling median of 5 / 9 scans: lower (LB UL 96.61 |
  94.53);
* ``occluded_frac`` as a 17th column: 97.58 / 97.40, 97.92 / 97.60 | 95.05 / 95.84, 95.28 /
  95.32; this scan's flag instead: (with q75) 97.49 / 97.41, 97.56 / 97.81 | 95.34 / 95.77, 95.36
  / 95.56; both: no better than the share; the track's age as a column: SVM 95.46 (one fold 89);
* the held max by observation count (rolling minimum of the last N observations, then the
  running max) + ``occluded_frac``: N = 9 / 13 / 19 / 27 / 37: 97.61 / 97.71, 97.88 / 97.81 |
  96.09 / 96.47, 95.62 / 95.32; 97.91 / 97.66, 97.84 / 97.92 | 96.21 / 96.80, 95.62 / 95.46; 97.79 /
  97.55, 98.03 / 97.96 | 96.28 / 96.54, 95.75 / 95.60; 97.51 / 98.03, 97.81 / 98.07 | 95.97 / 96.72,
  95.62 / 95.86; 97.77 / 97.88, 97.89 / 97.99 | 96.47 / 96.82, 96.02 / 96.10 (q75 + share: 97.51 /
  97.58, 98.03 / 98.11 | 95.37 / 96.25, 95.41 / 95.39; q75 + share + held 19 as an 18th column
  97.90 / 97.79, 98.14 / 98.15 | 96.11 / 96.50, 95.58 / 95.72: not worth a second new column);
* kept, the held max over the last 0.5 s (by time, ``HeldSpeedMax``) + ``occluded_frac``: 97.41 /
  97.43, 97.96 / 97.89 | 95.95 / 96.57, 95.56 / 95.21 (1 s: 97.48 / 97.50, 97.78 / 97.74 | 95.87 /
  96.50, 95.32 / 95.15). The 19-observation window measured 0.1-0.4 higher on 7 of the 8 figures
  (within one fold sd; it also keeps a window's older observations over a gap in the track's
  observations, where the 0.5 s window after a 0.7 s gap holds one scan); the time window is the
  one checked on the held-out pair (below), so it stays; the count is a lead for later.

The kept pair through the whole fast CV (the same offline sets, equal to the front end's columns
bit for bit on 3101/3102 except ``occluded_frac`` at 26 track-ending samples where the dump had no
flag; the lead's base of session 16), 3201/3202 | 3401/3402: laser LD UL / TL 94.07 / 94.60 ->
94.63 / 94.96 | 91.87 / 92.40 -> 92.03 / 92.46; laser SVM UL general 96.08 -> 97.21 | 93.80 -> 94.90;
combined UL 98.69 -> 98.95 | 97.90 -> 98.17; general (Table 7) 98.14 -> 98.73 | 97.43 -> 97.80;
general of every track 95.48 -> 96.97 | 95.54 -> 96.72; no speed (Table 8, ``occluded_frac``
stays in it) 96.63 -> 97.32 | 96.19 -> 96.65; labels and vision unchanged.

Checked once on the second held-out pair 3101/3102 (re-streamed with this front end, fast CV;
before: ``/tmp/DATA/h3101/results.json``, session 16's HEAD), paper in brackets: laser LogitBoost
UL 94.84 -> 97.00 (93.37), TL 95.28 -> 96.84 +- 1.71 (97.37: still below, within one fold sd); SVM
UL 94.97 -> 97.29 (94.51), TL 95.11 -> 97.35 (96.02); LD UL 93.05 -> 93.29 (82.41), TL 93.01 ->
93.60 (92.04); combined UL 98.41 -> 98.90 (96.49); Table 7 97.33 -> 98.15 (95.78); Table 8 95.67 ->
97.24 (94.46); labels 98.06 and vision 97.84 unchanged.

A single return has all shape features 0 (no NaN). Segments of the batch are processed
together: concatenated returns, per-segment sums by ``np.add.reduceat``, no Python loop.
"""

from __future__ import annotations

import math
from bisect import insort
from collections.abc import Sequence

import numpy as np
from numba import njit

from trackstamp.tracking.measurements import _pairwise_sum

PAPER_FEATURE_NAMES: tuple[str, ...] = (
    "n_points",
    "norm_cov_x",
    "norm_cov_y",
    "range",
    "cross_section",
    "linear_error",
    "quad_error",
    "curvature",
    "l_shape_error",
    "speed",
    "max_speed",
)
EXTENSION_FEATURE_NAMES: tuple[str, ...] = (
    "along_extent",
    "across_extent",
    "max_along_extent",
    "max_across_extent",
    "max_n_points",
    "occluded_frac",
)
FEATURE_NAMES: tuple[str, ...] = PAPER_FEATURE_NAMES + EXTENSION_FEATURE_NAMES
N_FEATURES = len(FEATURE_NAMES)
N_PAPER_FEATURES = len(PAPER_FEATURE_NAMES)
HISTORY_NAMES: tuple[str, ...] = ("max_along_extent", "max_across_extent", "max_n_points")
"""The running maxima the front end keeps per track (``pipeline.frontend.TrackBuffer.history``)."""
N_HISTORY = len(HISTORY_NAMES)
HEADING_MIN_SPEED_MPS = 0.5
"""Below this speed the track's velocity direction is not used as its heading (the last one is held)."""
SPEED_FEATURES: tuple[str, ...] = ("speed", "max_speed", "along_extent", "across_extent", "max_along_extent",
                                   "max_across_extent")
"""The features derived from the track's velocity estimate, dropped for the paper's "no speed"
variant (Table 8): its two speed features and the four extents along and across the heading
(the heading is the velocity's direction). ``max_n_points`` and ``occluded_frac`` do not use the
velocity and stay."""
LAYOUT_VERSION = 4
"""The feature layout a saved laser model was trained on: 1 the paper's 11 features (models of
earlier versions), 2 the 11 and the 5 extensions (``FEATURE_NAMES``) with running maxima of the
extents, 3 the same with the extents' running statistic of ``samples.extent_statistic`` (the
median by default), 4 the 17 of ``FEATURE_NAMES`` (``occluded_frac`` added; ``max_speed`` the
held max of ``samples.max_speed_hold_s``). A model folder of another layout is refused at load
(``pipeline.classify.SupervisedModels.load``)."""
EXTENT_STATISTICS: tuple[str, ...] = ("max", "median")
"""The running statistics of the heading extents a track may keep (``RunningExtents``)."""
MEDIAN_MIN_POINTS = 2
"""The running median takes the extents of segments with at least this many returns (one return
has no extent)."""


class RunningExtents:
    """One track's running statistics of ``HISTORY_NAMES`` (module docstring, columns 13-15).

    ``update(along_m, across_m, n_points)`` adds one scan and returns the (``N_HISTORY``,) values
    with it included: the running maximum or median (``statistic``, ``EXTENT_STATISTICS``) of the
    two extents and the running maximum of the point count. The median keeps the extents of the
    scans with at least ``min_points`` returns in sorted lists (the upper middle one of an even
    count; this scan's values until the first such scan): O(log n) per scan plus the insert
    (about 0.02 ms per scan on campus, 5.5 tracks observed per scan).
    """

    def __init__(self, statistic: str = "median", min_points: int = MEDIAN_MIN_POINTS) -> None:
        if statistic not in EXTENT_STATISTICS:
            raise ValueError(f"RunningExtents: statistic must be one of {EXTENT_STATISTICS}, got {statistic!r}")
        if min_points < 1:
            raise ValueError(f"RunningExtents: min_points must be >= 1, got {min_points}")
        self.statistic = statistic
        self.min_points = int(min_points)
        self._along: list[float] = []
        self._across: list[float] = []
        self._last: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def update(self, along_m: float, across_m: float, n_points: float) -> tuple[float, float, float]:
        """Add one scan; the (``N_HISTORY``,) values with it included (plain floats: the front end
        calls this per track and scan, so no array is made here)."""
        along_m, across_m, n_points = float(along_m), float(across_m), float(n_points)
        a0, c0, n0 = self._last
        n_max = n0 if n0 >= n_points else n_points
        if self.statistic == "max":
            value = (a0 if a0 >= along_m else along_m, c0 if c0 >= across_m else across_m, n_max)
        else:
            if n_points >= self.min_points:
                insort(self._along, along_m)
                insort(self._across, across_m)
            if self._along:
                mid = len(self._along) // 2
                value = (self._along[mid], self._across[mid], n_max)
            else:
                value = (along_m, across_m, n_max)
        self._last = value
        return value

    @property
    def value(self) -> np.ndarray:
        """(``N_HISTORY``,) the values after the last ``update`` (zeros before any)."""
        return np.array(self._last)


class RunningExtentsPool:
    """The running medians of ``RunningExtents`` (``"median"``) of many tracks, one compiled call
    per scan (``update``): each track holds a slot (``acquire`` / ``release``), a row of sorted
    along / across extents. The same values as one ``RunningExtents`` per track, bit for bit
    (the same ``bisect.insort_right`` positions, the same comparisons;
    ``tests/features/test_speedx_extents_exact.py``); the front end's default. Memory: slots x
    the longest live track's scans (rounded up to a power of two) x 16 bytes."""

    def __init__(self, min_points: int = MEDIAN_MIN_POINTS, slots: int = 16, capacity: int = 64) -> None:
        if min_points < 1:
            raise ValueError(f"RunningExtentsPool: min_points must be >= 1, got {min_points}")
        self.min_points = int(min_points)
        self._along = np.zeros((slots, capacity))
        self._across = np.zeros((slots, capacity))
        self._count = np.zeros(slots, dtype=np.int64)
        self._last = np.zeros((slots, N_HISTORY))
        self._free = list(range(slots - 1, -1, -1))

    def acquire(self) -> int:
        """A free slot, emptied (its track's first scan comes next)."""
        if not self._free:
            n = self._count.shape[0]
            self._along = np.concatenate([self._along, np.zeros_like(self._along)])
            self._across = np.concatenate([self._across, np.zeros_like(self._across)])
            self._count = np.concatenate([self._count, np.zeros_like(self._count)])
            self._last = np.concatenate([self._last, np.zeros_like(self._last)])
            self._free = list(range(2 * n - 1, n - 1, -1))
        slot = self._free.pop()
        self._count[slot] = 0
        self._last[slot] = 0.0
        return slot

    def release(self, slot: int) -> None:
        """Give back a slot (its track ended)."""
        self._free.append(int(slot))

    def update(self, slots: np.ndarray, current: np.ndarray, out: np.ndarray) -> None:
        """Add one scan of the tracks in ``slots`` (n,): ``current`` (n, 3) their (along, across,
        n_points); ``out`` (n, ``N_HISTORY``) gets ``RunningExtents.update``'s values."""
        if slots.shape[0] == 0:
            return
        self.reserve(slots)
        _median_pool_kernel(self._along, self._across, self._count, self._last, slots,
                            np.ascontiguousarray(current, dtype=np.float64), float(self.min_points), out)

    def reserve(self, slots: np.ndarray) -> None:
        """Room for one more scan of each track in ``slots`` (n,) (rows grown to a power of two).
        The common case (room enough) is one compiled call (``_reserve_need_kernel``: the fancy
        index and ``max`` took ~4 us every scan; session 13)."""
        cap = self._along.shape[1]
        need = _reserve_need_kernel(self._count, slots)
        if need > cap:
            while cap < need:
                cap *= 2
            for name in ("_along", "_across"):
                old = getattr(self, name)
                grown = np.zeros((old.shape[0], cap))
                grown[:, :old.shape[1]] = old
                setattr(self, name, grown)


@njit(cache=True)
def _reserve_need_kernel(count, slots):  # pragma: no cover - compiled
    """``int(count[slots].max()) + slots.shape[0]`` for slots within ``count`` (0 for none)."""
    if slots.shape[0] == 0:
        return 0
    top = count[slots[0]]
    for k in range(1, slots.shape[0]):
        v = count[slots[k]]
        if v > top:
            top = v
    return top + slots.shape[0]


@njit(cache=True, error_model="numpy")
def _insort_right(row, m, x):  # pragma: no cover - compiled
    """``bisect.insort_right`` of ``x`` into ``row[:m]`` (sorted): its binary search, then shift."""
    lo, hi = 0, m
    while lo < hi:
        mid = (lo + hi) // 2
        if x < row[mid]:
            hi = mid
        else:
            lo = mid + 1
    for i in range(m, lo, -1):
        row[i] = row[i - 1]
    row[lo] = x


@njit(cache=True, error_model="numpy")
def _median_pool_kernel(along, across, count, last, slots, current, min_points, out):  # pragma: no cover
    """``RunningExtents.update`` (median) per observation k, in order, for the track in slot
    ``slots[k]``: the running maximum of the point count as ``n0 if n0 >= n else n``; the
    extents inserted when the segment has at least ``min_points`` returns; the upper middle of
    the sorted extents, or this scan's while none are kept."""
    for k in range(slots.shape[0]):
        s = slots[k]
        a, c, n = current[k, 0], current[k, 1], current[k, 2]
        n0 = last[s, 2]
        n_max = n0 if n0 >= n else n
        m = count[s]
        if n >= min_points:
            _insort_right(along[s], m, a)
            _insort_right(across[s], m, c)
            m += 1
            count[s] = m
        if m > 0:
            a = along[s, m // 2]
            c = across[s, m // 2]
        last[s, 0], last[s, 1], last[s, 2] = a, c, n_max
        out[k, 0], out[k, 1], out[k, 2] = a, c, n_max


def _pack(segments_points: Sequence[np.ndarray], what: str) -> tuple[np.ndarray, np.ndarray]:
    """(all returns stacked (sum N_i, 2), N_i per segment (n,)); a segment without returns is an error."""
    arrays = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in segments_points]
    counts = np.array([a.shape[0] for a in arrays], dtype=np.int64)
    if np.any(counts == 0):
        raise ValueError(f"{what} need segments with at least one return")
    return np.concatenate(arrays, axis=0), counts


def _major_angle(a: np.ndarray, b: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Angle of the eigenvector of the larger eigenvalue of the symmetric [[a, b], [b, d]]."""
    return 0.5 * np.arctan2(2.0 * b, a - d)


def laser_features_batch(segments_points: Sequence[np.ndarray], sensor_xy_m: np.ndarray,
                         speeds: np.ndarray, max_speeds: np.ndarray, headings_base: np.ndarray | None = None,
                         history: np.ndarray | None = None, occluded_frac: np.ndarray | None = None) -> np.ndarray:
    """(n, ``N_FEATURES``) features (order ``FEATURE_NAMES``) of n segments.

    ``segments_points``: n arrays (N_i, 2), N_i ≥ 1, returns in base_link in beam order;
    ``sensor_xy_m`` (2,) the laser's position in base_link; ``speeds``, ``max_speeds`` (n,);
    ``headings_base`` (n, 2) the tracks' headings in base_link (None or NaN rows: the principal
    axis, see ``heading_extents_batch``); ``history`` (n, ``N_HISTORY``) the tracks' running
    statistics of ``HISTORY_NAMES`` with this scan included, as the front end keeps them
    (``RunningExtents``), taken as given for columns 13-15 (None: this segment is its track's
    only observation so far, and they are its own values); ``occluded_frac`` (n,) column 16 as
    given (``FrontEnd`` keeps it per track; None: 0, no occluded edge known).
    """
    n = len(segments_points)
    speeds = np.asarray(speeds, dtype=np.float64).reshape(-1)
    max_speeds = np.asarray(max_speeds, dtype=np.float64).reshape(-1)
    if speeds.shape != (n,) or max_speeds.shape != (n,):
        raise ValueError(f"speeds and max_speeds need shape ({n},), got {speeds.shape}, {max_speeds.shape}")
    if headings_base is None:
        headings_base = np.full((n, 2), np.nan)
    headings_base = np.asarray(headings_base, dtype=np.float64)
    if headings_base.shape != (n, 2):
        raise ValueError(f"headings_base needs shape ({n}, 2), got {headings_base.shape}")
    if history is not None:
        history = np.asarray(history, dtype=np.float64)
        if history.shape != (n, N_HISTORY):
            raise ValueError(f"history needs shape ({n}, {N_HISTORY}), got {history.shape}")
    if occluded_frac is not None:
        occluded_frac = np.asarray(occluded_frac, dtype=np.float64).reshape(-1)
        if occluded_frac.shape != (n,):
            raise ValueError(f"occluded_frac needs shape ({n},), got {occluded_frac.shape}")
    out = np.zeros((n, N_FEATURES))
    if n == 0:
        return out
    pts, counts = _pack(segments_points, "laser features")
    if not np.all(np.isfinite(pts)):
        raise ValueError("laser features need finite returns")
    sensor = np.asarray(sensor_xy_m, dtype=np.float64).reshape(2)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    ends = starts + counts - 1
    seg = np.repeat(np.arange(n), counts)
    cf = counts.astype(np.float64)

    centroid = np.add.reduceat(pts, starts, axis=0) / cf[:, None]
    d = pts - centroid[seg]
    dx, dy = d[:, 0], d[:, 1]
    sxx = np.add.reduceat(dx * dx, starts)
    syy = np.add.reduceat(dy * dy, starts)
    sxy = np.add.reduceat(dx * dy, starts)

    out[:, 0] = cf
    out[:, 1] = sxx / cf
    out[:, 2] = syy / cf
    to_seg = centroid - sensor
    out[:, 3] = np.hypot(to_seg[:, 0], to_seg[:, 1])
    chord = pts[ends] - pts[starts]
    out[:, 4] = np.hypot(chord[:, 0], chord[:, 1])

    # Principal-axis frame: e major axis, nrm minor axis pointing away from the laser.
    theta = _major_angle(sxx, sxy, syy)
    e = np.column_stack([np.cos(theta), np.sin(theta)])
    nrm = np.column_stack([-e[:, 1], e[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, to_seg) < 0
    nrm[flip] *= -1.0
    u = np.einsum("ij,ij->i", d, e[seg])
    v = np.einsum("ij,ij->i", d, nrm[seg])
    out[:, 5] = np.add.reduceat(np.abs(v), starts) / cf

    # Quadratic v = a u² + b u + e0 by normal equations, solved for every segment at once.
    u2 = u * u
    mom = np.add.reduceat(np.column_stack([np.ones_like(u), u, u2, u2 * u, u2 * u2, v, u * v, u2 * v]), starts)
    s0, s1, s2, s3, s4, tv, tuv, tu2v = mom.T
    ata = np.stack([np.stack([s4, s3, s2], -1), np.stack([s3, s2, s1], -1), np.stack([s2, s1, s0], -1)], -2)
    atb = np.stack([tu2v, tuv, tv], -1)
    fit3 = counts >= 3
    coef = np.zeros((n, 3))
    if np.any(fit3):
        coef[fit3] = np.einsum("nij,nj->ni", np.linalg.pinv(ata[fit3], rcond=1e-10), atb[fit3])
    resid = v - (coef[seg, 0] * u2 + coef[seg, 1] * u + coef[seg, 2])
    qerr = np.add.reduceat(np.abs(resid), starts) / cf
    out[:, 6] = np.where(fit3, qerr, 0.0)
    out[:, 7] = coef[:, 0]

    out[:, 8] = _l_shape_error(d, seg, starts, counts, np.column_stack([sxx, sxy, syy]))
    out[:, 9] = speeds
    out[:, 10] = max_speeds

    ext = heading_extents_packed(pts, counts, headings_base)
    out[:, 11:13] = ext
    out[:, 13:16] = np.column_stack([ext, cf]) if history is None else history  # own values: no history
    if occluded_frac is not None:
        out[:, 16] = occluded_frac
    return out


def _l_shape_error(d: np.ndarray, seg: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                   total_scatter: np.ndarray) -> np.ndarray:
    """Mean orthogonal distance to the best perpendicular two-line fit (see module docstring)."""
    n = counts.shape[0]
    cf = counts.astype(np.float64)
    dx, dy = d[:, 0], d[:, 1]
    cols = np.column_stack([dx, dy, dx * dx, dx * dy, dy * dy])
    cum = np.cumsum(cols, axis=0)
    before = np.zeros((n, 5))
    before[1:] = cum[starts[1:] - 1]
    a_sum = cum - before[seg]  # sums over returns start..j (part A), for every j
    tot = np.add.reduceat(cols, starts)
    b_sum = tot[seg] - a_sum
    k_a = (np.arange(d.shape[0]) - starts[seg] + 1).astype(np.float64)
    k_b = cf[seg] - k_a

    def scatter(sums: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        safe = np.maximum(k, 1.0)
        mx, my = sums[:, 0] / safe, sums[:, 1] / safe
        sxx = sums[:, 2] - sums[:, 0] * mx
        sxy = sums[:, 3] - sums[:, 0] * my
        syy = sums[:, 4] - sums[:, 1] * my
        empty = k < 0.5
        for s in (sxx, sxy, syy):
            s[empty] = 0.0
        return sxx, sxy, syy, mx, my

    axx, axy, ayy, amx, amy = scatter(a_sum, k_a)
    bxx, bxy, byy, bmx, bmy = scatter(b_sum, k_b)
    mxx, mxy, myy = axx - bxx, axy - bxy, ayy - byy
    lam_min = 0.5 * (mxx + myy) - np.sqrt((0.5 * (mxx - myy)) ** 2 + mxy**2)
    cost = lam_min + bxx + byy
    order = np.lexsort((cost, seg))
    best = order[starts]  # first index of each segment in (segment, cost) order = argmin
    theta = _major_angle(mxx[best], mxy[best], myy[best])
    n_a = np.column_stack([-np.sin(theta), np.cos(theta)])  # normal of line A (smallest eigvec)
    n_b = np.column_stack([-n_a[:, 1], n_a[:, 0]])
    in_a = np.arange(d.shape[0]) <= best[seg]
    centre = np.where(in_a[:, None], np.column_stack([amx[best], amy[best]])[seg],
                      np.column_stack([bmx[best], bmy[best]])[seg])
    normal = np.where(in_a[:, None], n_a[seg], n_b[seg])
    dist = np.abs(np.einsum("ij,ij->i", d - centre, normal))
    return np.add.reduceat(dist, starts) / cf


def laser_features(points_base_m: np.ndarray, sensor_xy_m: np.ndarray, speed_mps: float,
                   max_speed_mps: float, heading_base: np.ndarray | None = None,
                   history: np.ndarray | None = None, occluded_frac: float = 0.0) -> np.ndarray:
    """(``N_FEATURES``,) features of one segment (see ``laser_features_batch``)."""
    return laser_features_batch([points_base_m], sensor_xy_m, np.array([speed_mps]), np.array([max_speed_mps]),
                                None if heading_base is None else np.reshape(heading_base, (1, 2)),
                                None if history is None else np.reshape(history, (1, N_HISTORY)),
                                np.array([occluded_frac]))[0]


def heading_extents_batch(segments_points: Sequence[np.ndarray], headings_base: np.ndarray) -> np.ndarray:
    """(n, 2) extents (m) of n segments along and across their headings.

    ``segments_points``: n arrays (N_i, 2), N_i ≥ 1, base_link; ``headings_base`` (n, 2): a
    direction per segment in base_link (any non-zero length; normalised here). With h the unit
    heading and h⊥ = (−h_y, h_x): along = max_i p_i·h − min_i p_i·h, across = max_i p_i·h⊥ −
    min_i p_i·h⊥. A row whose heading is zero or not finite uses the segment's major principal
    axis (the eigenvector of the larger eigenvalue of its scatter) instead.
    """
    if len(segments_points) == 0:
        return np.zeros((0, 2))
    return heading_extents_packed(*_pack(segments_points, "heading extents"), headings_base)


def heading_extents_packed(pts: np.ndarray, counts: np.ndarray, headings_base: np.ndarray) -> np.ndarray:
    """``heading_extents_batch`` of segments already packed: ``pts`` (sum N_i, 2) the returns
    stacked, ``counts`` (n,) N_i >= 1 per segment (as ``_pack`` gives; the front end stacks
    its observations' points once per scan). One compiled call (``_axis_extents_kernel``, the
    principal axis included) where it gives ``heading_extents_reference``'s values on this
    build (``AXIS_EXTENTS_EXACT``), else that numpy path."""
    n = len(counts)
    h = np.asarray(headings_base, dtype=np.float64).reshape(n, 2)
    if n == 0 or not AXIS_EXTENTS_EXACT:
        return heading_extents_reference(pts, counts, h)
    out = np.empty((n, 2))
    _axis_extents_kernel(np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(counts, dtype=np.int64),
                         np.ascontiguousarray(h), out)
    return out


def heading_extents_reference(pts: np.ndarray, counts: np.ndarray, headings_base: np.ndarray) -> np.ndarray:
    """``heading_extents_packed`` as numpy calls (the principal axis by ``np.add.reduceat``),
    the spans compiled (``_extents_kernel``): the reference the fused kernel is checked against
    (``tests/features/test_speedx_extents_exact.py``)."""
    n = len(counts)
    out = np.zeros((n, 2))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    h = np.asarray(headings_base, dtype=np.float64).reshape(n, 2).copy()
    norm = np.hypot(h[:, 0], h[:, 1])
    bad = ~(np.isfinite(norm) & (norm > 0))
    if np.any(bad):
        seg = np.repeat(np.arange(n), counts)
        c = np.add.reduceat(pts, starts, axis=0) / counts[:, None]
        d = pts - c[seg]
        theta = _major_angle(np.add.reduceat(d[:, 0] ** 2, starts), np.add.reduceat(d[:, 0] * d[:, 1], starts),
                             np.add.reduceat(d[:, 1] ** 2, starts))
        h[bad] = np.column_stack([np.cos(theta), np.sin(theta)])[bad]
        norm[bad] = 1.0
    h /= norm[:, None]
    _extents_kernel(np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(starts, dtype=np.int64),
                    h, out)
    return out


@njit(cache=True, error_model="numpy")
def _reduceat_sum(a, i0, i1):  # pragma: no cover - compiled
    """``np.add.reduceat``'s sum of ``a[i0:i1]``: numpy copies the first element to the output,
    then its add loop, seeing a reduction, adds the pairwise sum of the rest to it (numpy's
    ``pairwise_sum``: from -0.0 below 8, eight lanes up to 128, halves at multiples of 8 above;
    ``tracking.measurements._pairwise_sum``)."""
    s = a[i0]
    if i1 - i0 > 1:
        s += _pairwise_sum(a, i0 + 1, i1 - i0 - 1)
    return s


@njit(cache=True, error_model="numpy")
def _axis_extents_kernel(pts, counts, h, out):  # pragma: no cover - compiled
    """``heading_extents_reference`` in one pass per segment: a heading whose ``hypot`` is zero
    or not finite is replaced by the major principal axis, computed as the reference's numpy
    calls do (centroid, then sums of dx², dx·dy, dy² in ``np.add.reduceat``'s order,
    ``_reduceat_sum``; ``0.5 * atan2(2 sxy, sxx - syy)``, its cos and sin, libm's as numpy's),
    the heading divided by its norm, then the spans as ``_extents_kernel``."""
    n = counts.shape[0]
    longest = 0
    for k in range(n):
        longest = max(longest, counts[k])
    col = np.empty((3, longest))
    i0 = 0
    for k in range(n):
        m = counts[k]
        i1 = i0 + m
        hx, hy = h[k, 0], h[k, 1]
        norm = math.hypot(hx, hy)
        if not (math.isfinite(norm) and norm > 0):
            for i in range(m):
                col[0, i] = pts[i0 + i, 0]
                col[1, i] = pts[i0 + i, 1]
            cx = _reduceat_sum(col[0], 0, m) / m
            cy = _reduceat_sum(col[1], 0, m) / m
            for i in range(m):
                dx = pts[i0 + i, 0] - cx
                dy = pts[i0 + i, 1] - cy
                col[0, i] = dx * dx
                col[1, i] = dx * dy
                col[2, i] = dy * dy
            sxx = _reduceat_sum(col[0], 0, m)
            sxy = _reduceat_sum(col[1], 0, m)
            syy = _reduceat_sum(col[2], 0, m)
            theta = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
            hx, hy = math.cos(theta), math.sin(theta)
            norm = 1.0
        hx /= norm
        hy /= norm
        out[k, 0], out[k, 1] = _spans(pts, i0, i1, hx, hy)
        i0 = i1


def _axis_extents_exact() -> bool:
    """Whether ``_axis_extents_kernel`` gives ``heading_extents_reference``'s values on this
    build and CPU (segments of 1 to 300 returns, every heading missing or zero, magnitudes over
    six decades): numpy's ``reduceat`` order, ``arctan2``, ``cos``, ``sin`` and ``hypot`` (libm's
    here; numpy's own SIMD versions on other CPUs might differ), else the reference runs."""
    rng = np.random.default_rng(2026)
    counts = np.array([1, 2, 3, 7, 8, 9, 16, 17, 100, 128, 129, 130, 137, 255, 256, 300], dtype=np.int64)
    for scale in (1e-3, 1.0, 1e3):
        pts = rng.normal(0.0, scale, (int(counts.sum()), 2)) + rng.normal(0.0, 10.0 * scale, 2)
        h = np.full((counts.size, 2), np.nan)
        h[::3] = 0.0
        h[1::4] = rng.normal(0.0, 1.0, (h[1::4].shape[0], 2))
        out = np.empty((counts.size, 2))
        _axis_extents_kernel(pts, counts, h, out)
        if out.tobytes() != heading_extents_reference(pts, counts, h).tobytes():
            return False
    return True


@njit(cache=True, error_model="numpy")
def _spans(pts, i0, i1, hx, hy):  # pragma: no cover - compiled
    """(span of p·h, span of p·h⊥) over rows ``i0:i1`` of ``pts``, h = (hx, hy): the products
    ``p_x h_x + p_y h_y``, ``p_y h_x - p_x h_y`` and running max / min as ``np.maximum`` /
    ``np.minimum`` (a NaN stays)."""
    a_lo = a_hi = pts[i0, 0] * hx + pts[i0, 1] * hy
    b_lo = b_hi = pts[i0, 1] * hx - pts[i0, 0] * hy
    for i in range(i0 + 1, i1):
        a = pts[i, 0] * hx + pts[i, 1] * hy
        b = pts[i, 1] * hx - pts[i, 0] * hy
        if a != a or a > a_hi:
            a_hi = a
        if a != a or a < a_lo:
            a_lo = a
        if b != b or b > b_hi:
            b_hi = b
        if b != b or b < b_lo:
            b_lo = b
    return a_hi - a_lo, b_hi - b_lo


@njit(cache=True, error_model="numpy")
def _extents_kernel(pts, starts, h, out):  # pragma: no cover - compiled
    """Per segment k (rows ``starts[k]`` up to the next start): the spans of p·h_k and of
    p·h_k⊥ into ``out[k]``. The products and sums of the numpy version before it
    (``a = einsum("ij,ij->i", pts, h[seg])``, ``b = p_y h_x - p_x h_y``, spans by
    ``np.maximum/minimum.reduceat``), so the same values bit for bit
    (``tests/perception/test_speed_exact.py``); compiled for the front end, which
    calls it every scan (~12 numpy calls on a few hundred returns cost ~0.1 ms)."""
    n = starts.shape[0]
    total = pts.shape[0]
    for k in range(n):
        i0 = starts[k]
        i1 = starts[k + 1] if k + 1 < n else total
        hx, hy = h[k, 0], h[k, 1]
        out[k, 0], out[k, 1] = _spans(pts, i0, i1, hx, hy)


def running_max_speed(track_ids: np.ndarray, speeds_mps: np.ndarray) -> np.ndarray:
    """(n,) running maximum of ``speeds_mps`` per track, rows given in time order."""
    ids = np.asarray(track_ids)
    sp = np.asarray(speeds_mps, dtype=np.float64)
    out = np.empty_like(sp)
    if sp.size == 0:
        return out
    _, inv = np.unique(ids, return_inverse=True)
    order = np.lexsort((np.arange(sp.size), inv))  # stable: by track, then time
    grouped = sp[order]
    g = inv[order]
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    # Offset each group by a large multiple so one global cumulative max stays within groups.
    span = float(np.nanmax(np.abs(grouped))) * 2.0 + 1.0 if np.all(np.isfinite(grouped)) else None
    if span is None:
        raise ValueError("running_max_speed needs finite speeds")
    offset = np.repeat(np.arange(starts.size) * span, np.diff(np.r_[starts, sp.size]))
    out[order] = np.maximum.accumulate(grouped + offset) - offset
    return out


AXIS_EXTENTS_EXACT = _axis_extents_exact()
"""``_axis_extents_kernel`` equals ``heading_extents_reference`` here (checked at import)."""
