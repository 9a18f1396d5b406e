"""A steadier speed for the instantaneous laser features 9 and 10 (``speed``, ``max_speed``).

The default since session 17 is the tracker's speed with its *held* max (``HeldSpeedMax``, end of
this module; ``samples.max_speed_hold_s``); the centroid speeds below stay selectable
(``samples.speed_estimator``).

The tracker's per-scan velocity is a poor speed feature: on pure walker tracks of the tuning
pairs its running maximum is above 2.5 m/s in 16-22 % of the samples although no walker
exceeds 1.9 m/s (a leg or a neighbour joining the segment moves the centroid by a body width
in one scan, and the filter follows it). Here the speed is measured, causally (past and current
scans only), from the track's own segments, as the stamps' robust max speed does
(``stamps/speed.py``) for whole tracks:

* ``c_k`` is the centroid of the k-th segment's returns in odom, at ``t_k``;
* the speed at scan e is the norm of the least-squares slope of ``c`` against ``t`` over the
  scans of the last ``window_s`` (``t_e - window_s <= t_k <= t_e``): a one-scan jump of d moves
  that slope by about 6 d / (n window_s) for n scans in the window, not by d per scan period;
* the running max is the maximum of those speeds over the track's scans so far whose window
  spans at least ``min_span_share`` of ``window_s`` (a newborn track's two-scan slope does not
  set it); before the first such window it is the current speed. With ``consistency_tol_m``
  set, a window counts only if its centroids fit one straight motion (RMS distance from their
  line in time at most that, ``stamps.speed.line_fit_rms``), as the stamps' spans.

``CentroidSpeeds`` keeps per track the centroids, stamps and the running max, and is fed the
new scans of the track's buffer at each sample (the front end's ``TrackBuffer.stamps_s`` /
``points_odom_m``): the work per sample is the new scans plus one window.

Measured (session 16, helper LSPEED; the front end's centroids dumped once per pair and the two
features replaced offline, same values as the online path to 6e-9; 5-fold CV by track, laser
LogitBoost / SVM, TL | UL), tuning pairs 3201/3202 ; 3401/3402, base LB 97.18 | 96.66, SVM
97.17 | 97.21 ; LB 95.38 | 94.57, SVM 94.63 | 94.75:

* walkers' running max above 2.5 m/s: tracker 32 % ; 36 % of their persistent samples, centroid
  (1 s) 12 %, with the straightness test (2 s, 0.15 m) 5 % ; 5 %;
* ``centroid`` (both features, 1 s window): LB 97.05 | 96.76, SVM 96.83 | 96.72 ; LB 95.18 | 94.71,
  SVM 94.65 | 94.26 (windows 0.5 s / 2 s on 3201: SVM UL 96.53 / 96.75): the windowed slope lags
  and is worse than the tracker's current speed, not kept;
* ``centroid_max`` (tracker speed, centroid running max, 2 s, 0.15 m): LB 97.08 | 96.99, SVM
  97.23 | 97.21 ; LB 95.47 | 94.92, SVM 94.98 | 94.72: within noise (fold sd 1.3-2.2); combined UL
  98.98 -> 98.75 ; 97.77 -> 97.88, Table 7 98.34 -> 98.16 ; 97.24 -> 97.28 (sd 0.5-1.3); without the
  straightness test (1 s) 96.95 | 96.77, 96.99 | 97.08 on 3201;
* both as extra columns 17-18 (not in this layout): 2 s, 0.15 m LB 97.40 | 96.81, SVM 97.56 | 97.27
  ; LB 95.50 | 95.06, SVM 94.93 | 95.00; 1 s without the test: no gain.

Checked once on 3101/3102 (fast CV, base -> ``centroid_max`` 2 s 0.15 m): laser LB TL 95.28 -> 96.14,
UL 95.29 -> 95.83, SVM TL 95.11 -> 96.38, UL 94.80 -> 95.50, LD TL 93.01 -> 93.50, UL 93.32 -> 93.95,
combined UL 97.84 -> 97.76, Table 7 96.60 -> 96.47, Table 8 95.11 -> 95.11 (it drops both). The
laser classifiers gain, the fusion does not: ``config.SamplesConfig.speed_estimator`` stays "tracker".
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from trackstamp.stamps.speed import line_fit_rms

SPEED_ESTIMATORS: tuple[str, ...] = ("tracker", "centroid", "centroid_max")
"""``config.SamplesConfig.speed_estimator``: the tracker's velocity norm and its running max
(the paper's, the default); the centroids' windowed slope and its running max (this module); or
the tracker's speed with the centroids' running max."""


def segment_centroids(segments: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """((K,) bool: segment has returns, (k, 2) centroids of those) of ``segments[i]`` (N_i, 2)."""
    sizes = np.fromiter((len(s) for s in segments), dtype=np.int64, count=len(segments))
    keep = sizes > 0
    if not keep.any():
        return keep, np.zeros((0, 2))
    pts = np.concatenate([s for s in segments if len(s)], axis=0).astype(np.float64, copy=False).reshape(-1, 2)
    n = sizes[keep]
    starts = np.concatenate([[0], np.cumsum(n)[:-1]])
    return keep, np.add.reduceat(pts, starts, axis=0) / n[:, None]


def window_speeds(stamps_s: np.ndarray, centroids_m: np.ndarray, ends: np.ndarray, window_s: float,
                  consistency_tol_m: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each index e of ``ends``: (speed (m/s) of the least-squares slope of ``centroids_m``
    over the scans with ``t_e - window_s <= t <= t_e``, the span t_e - t_start (s), whether the
    window is straight (always True without ``consistency_tol_m``)). One scan: speed 0, span 0.
    Prefix sums over the scans, no loop."""
    t = np.asarray(stamps_s, dtype=np.float64)
    c = np.asarray(centroids_m, dtype=np.float64)
    ends = np.asarray(ends, dtype=np.int64)
    starts = np.searchsorted(t, t[ends] - window_s - 1e-9, side="left")
    t0 = t - t.mean()
    c0 = c - c.mean(axis=0)
    cols = np.column_stack([np.ones_like(t0), t0, t0 * t0, c0, t0[:, None] * c0])
    cum = np.vstack([np.zeros((1, cols.shape[1])), np.cumsum(cols, axis=0)])
    s = cum[ends + 1] - cum[starts]
    n, st, stt, sc, stc = s[:, 0], s[:, 1], s[:, 2], s[:, 3:5], s[:, 5:7]
    var_t = stt - st * st / n
    cov = stc - st[:, None] * sc / n[:, None]
    ok = (n >= 2) & (var_t > 1e-12)
    slope = np.where(ok[:, None], cov / np.where(ok, var_t, 1.0)[:, None], 0.0)
    speed = np.hypot(slope[:, 0], slope[:, 1])
    span = t[ends] - t[starts]
    if consistency_tol_m is None:
        straight = np.ones(ends.shape[0], dtype=bool)
    else:
        straight = line_fit_rms(c, t, starts, ends) <= consistency_tol_m
    return speed, span, straight


@dataclass
class _TrackState:
    stamps_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    centroids_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    n_seen: int = 0
    """Buffer entries (segments, empty ones included) consumed so far."""
    run_max_mps: float = -np.inf
    """Max of the counted windows' speeds so far (-inf: none counted yet)."""
    last_speed_mps: float = 0.0
    """The speed of the window ending at the last scan with returns."""


class CentroidSpeeds:
    """Causal windowed centroid speed and its running max per track (module doc)."""

    def __init__(self, window_s: float = 1.0, min_span_share: float = 0.5,
                 consistency_tol_m: float | None = None) -> None:
        if not window_s > 0 or not 0.0 <= min_span_share <= 1.0:
            raise ValueError("CentroidSpeeds: need window_s > 0 and 0 <= min_span_share <= 1")
        if consistency_tol_m is not None and not consistency_tol_m >= 0:
            raise ValueError("CentroidSpeeds: need consistency_tol_m >= 0 (or None)")
        self.window_s = float(window_s)
        self.min_span_share = float(min_span_share)
        self.consistency_tol_m = consistency_tol_m
        self._tracks: dict[int, _TrackState] = {}

    def update(self, track_id: int, stamps_s: Sequence[float], points_odom_m: Sequence[np.ndarray]) -> tuple[float, float]:
        """(speed, running max speed) (m/s) of the track at its last buffered scan, from its
        buffer's stamps and segments in odom (all so far; only the unseen tail is read)."""
        st = self._tracks.get(track_id)
        if st is None:
            st = self._tracks[track_id] = _TrackState()
        n_all = len(stamps_s)
        if len(points_odom_m) != n_all or n_all < st.n_seen:
            raise ValueError(f"CentroidSpeeds: track {track_id}: {len(points_odom_m)} segments, {n_all} stamps, "
                             f"{st.n_seen} seen")
        if n_all > st.n_seen:
            keep, cen = segment_centroids(points_odom_m[st.n_seen:])
            new_t = np.asarray(stamps_s[st.n_seen:], dtype=np.float64)[keep]
            st.n_seen = n_all
            if new_t.size:
                k0 = st.stamps_s.size
                lo = int(np.searchsorted(st.stamps_s, new_t[0] - self.window_s - 1e-9, side="left"))
                st.stamps_s = np.concatenate([st.stamps_s, new_t])
                st.centroids_m = np.concatenate([st.centroids_m, cen], axis=0)
                t, c = st.stamps_s[lo:], st.centroids_m[lo:]
                speed, span, straight = window_speeds(t, c, np.arange(k0 - lo, t.size), self.window_s,
                                                      self.consistency_tol_m)
                counted = (span >= self.min_span_share * self.window_s - 1e-9) & straight
                if counted.any():
                    st.run_max_mps = max(st.run_max_mps, float(speed[counted].max()))
                st.last_speed_mps = float(speed[-1])
        if st.stamps_s.size == 0:
            return 0.0, 0.0
        cur = st.last_speed_mps
        return cur, (st.run_max_mps if st.run_max_mps > -np.inf else cur)

    def release(self, track_id: int) -> None:
        """Forget an ended track."""
        self._tracks.pop(track_id, None)

    def __len__(self) -> int:
        return len(self._tracks)



class HeldSpeedMax:
    """The causal "held" maximum speed of one track: the running maximum, over the track's scans
    so far, of the lowest per-scan speed of the last ``hold_s`` seconds (the highest speed the track
    has kept for ``hold_s``): the laser feature ``max_speed`` with ``samples.max_speed_hold_s`` > 0
    (``features/laser.py``'s module docstring has what was measured).

    Why: the tracker's per-scan speed jumps for a few scans when a leg or a neighbour joins the
    segment; its running max keeps the worst jump for the rest of the track (walkers above 2.5 m/s
    at 16-22 % of their samples although none exceeds 1.9), while a jump shorter than ``hold_s``
    never lowers the window's minimum below a real speed, so it never sets the held max.

    The front end appends each scan's speed to the track's buffer (``TrackBuffer.speeds_mps``, as
    ``stamps_s``); ``update(stamps_s, speeds_mps, hold_s)`` at a sample reads the scans not seen
    yet (~7 a sample at 37.5 scans/s and 5 samples/s), each a window of ~19 values, in one
    compiled call (``_held_kernel``; ~9 us a sample on this machine under load, 29 us as a Python
    loop). Windows at the start of a track hold its scans so far.
    """

    __slots__ = ("_n_seen", "_max")

    def __init__(self) -> None:
        self._n_seen = 0
        self._max = -math.inf

    def update(self, stamps_s: Sequence[float], speeds_mps: Sequence[float], hold_s: float) -> float:
        """The held max (m/s) after the last of ``speeds_mps`` (all of the track's so far, in
        scan order with their ``stamps_s``; only the unseen tail is read); 0.0 with none."""
        n = len(speeds_mps)
        if len(stamps_s) != n or n < self._n_seen:
            raise ValueError(f"HeldSpeedMax: {n} speeds, {len(stamps_s)} stamps, {self._n_seen} seen already")
        if not hold_s >= 0:
            raise ValueError(f"HeldSpeedMax: hold_s must be >= 0, got {hold_s}")
        seen = self._n_seen
        if n > seen:
            start = bisect_left(stamps_s, stamps_s[seen] - hold_s, 0, seen)  # the first scan any new window holds
            self._max = _held_kernel(np.asarray(stamps_s[start:n], dtype=np.float64),
                                     np.asarray(speeds_mps[start:n], dtype=np.float64), seen - start,
                                     float(hold_s), self._max)
            self._n_seen = n
        return self._max if n else 0.0

    def __len__(self) -> int:
        return self._n_seen


@njit(cache=True)
def _held_kernel(t, v, first, hold_s, best):  # pragma: no cover - compiled
    """``HeldSpeedMax.update``'s loop: for each scan e >= ``first`` of the stamps ``t`` (sorted)
    and speeds ``v``, the minimum of ``v`` over the scans with ``t[e] - hold_s <= t <= t[e]``,
    and the maximum of those and ``best``."""
    for e in range(first, t.shape[0]):
        thr = t[e] - hold_s
        low = v[e]
        k = e - 1
        while k >= 0 and t[k] >= thr:
            if v[k] < low:
                low = v[k]
            k -= 1
        if low > best:
            best = low
    return best
