"""A new track's measurements from before its birth (``Tracker``'s ``backfill``; session 22).

A track starts only once a measurement looks dynamic and no track explains it, so an object is
seen for a while before its track exists: a walker at ~25 m for ~0.3 s, longer at the edge of the
laser's reach. Those scans are misses of the track ("before the first match": ~4.9 MOTA points a
log on the tuning replays). Once a track is ``fit_s`` old, its first updates' centroids (odom)
give a straight line, position and velocity at its birth. The scans before the birth are then
walked back along that line, newest first: in each, the nearest measurement that no track took,
within ``gate_m`` of the line's place at that stamp, is the track's, and the line is moved halfway
to it (its velocity kept). The walk ends ``back_s`` before the birth or after ``max_missed`` scans in a
row without one. What it finds is reported as observations like the tracker's own, ``fit_s``
late (``Tracker.last_backfilled``); nothing of the track's filter, HMM or verdict changes, and a
measurement taken this way is taken for the next track's walk too.

Why a walk along a fitted line and not a re-association of the past with the filter: the line
is fitted on 0.3-0.6 s of the track's own updates, which fix its velocity far better than the
particles' spread at birth (session 19: the untaken centroids linked *forward* before a birth,
without a velocity, jump between the object and nearby blobs, median residual 0.29 m), and over
2 s a walker or a car is close to a line. Written by hand: Stone Soup's smoothers smooth a
track's own states; none picks up measurements the track never had.

Measured, offline prototype on the replays' recorded input (the tracker's measurements, owners
by proximity; ``fit_s`` 0.6, ``back_s`` 2, ``gate_m`` 0.5, ``max_missed`` 8): tuning logs (campus
12/77/31, crowded 5/12), tracker seed 0: MOTA 0.737 -> 0.782, IDF1 0.736 -> 0.757, false
positives 266 -> 306 a log; seeds 1-3: 0.730 -> 0.774; validation (campus 53/44, crowded 41),
seeds 0-1: 0.783 -> 0.815, IDF1 0.744 -> 0.757. Around those settings (seed 0): ``back_s`` 1 / 4
0.777 / 0.784, ``gate_m`` 0.35 / 0.7 0.780 / 0.782, ``max_missed`` 4 / 20 0.781 / 0.782,
``fit_s`` 1.0 0.783; walking back only the tracks that end persistent: the same MOTA. The line
moved to each measurement taken / kept where it was fitted / moved halfway: 0.782 / 0.776 / 0.782,
false positives 306 / 287 / 296 (halfway kept: a bush beside the path held the moved line).

Shipped (the tracker's own rows unchanged, ``tests/tracking/test_backfill.py``), tracker replays
(``replay_seeds.py``, the persistent tracks' rows, moving objects within 30 m), tuning logs seeds
0-3 / 4-7: MOTA 0.732 -> 0.775 / 0.731 -> 0.775, IDF1 0.732 -> 0.752 / 0.728 -> 0.746, false
positives 288 -> 318 / 300 -> 341 a log (a second track's rows on an object, `fp_decompose.py`:
"dup" 98 -> 120), moving persistent and clutter unchanged; validation once, seeds 0-3: MOTA
0.783 -> 0.815 (campus 53 0.768, campus 44 0.884, crowded 41 0.791). MOTA's misses before an
object's first match (``miss_decompose.py``) 4.9 -> 1.6 points a log; most of what is left is cars.
The datmo bags (real, motion capture): 22-61 more rows a bag on the other car, all within 1 m of
it, RMS unchanged (``tests/perception/test_perception_real_logs.py``). Cost on the bench's crowded
log: ~17 us a scan in the stream (``push`` without walks 8.7, walks 8.5: ~50 us a walk of ~9 rows,
130 walks in 750 scans; a row's records ~5 us of it).

Not kept (prototype, seed 0, against 0.782): a gate growing with the fitted speed (+0.05 / +0.1 m
per m/s) 0.783 / 0.781 with more false positives; a second gate about the fitted line (0.5 / 0.8
m) 0.775 / 0.778 (targets turn); ending or skipping the walk where another track's measurement
lies within 0.3-0.5 m of the line 0.780-0.782; filling a track's own gaps (coasting scans) the same
way 0.785 but false positives 296 -> 331.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trackstamp.records import Pose2D, SegmentBatch, TrackObservation

_ROW0, _NAN1, _FALSE1 = [0], [math.nan], [False]  # SegmentBatch.observations' per-track lists for one row


@njit(cache=True)
def _walk_kernel(stamps, cent, count, owner, newest, tid, t0, fit_s, back_s, gate_m, max_missed, min_updates,
                 min_span_s, out_slot, out_j):  # pragma: no cover - compiled
    """Fit track ``tid``'s first ``fit_s`` of updates (its ``owner`` entries), then walk the scans
    before ``t0`` back (ring slots from ``newest`` down); returns how many it took (slot, index in
    ``out_slot`` / ``out_j``) and writes ``tid`` into their ``owner`` entries."""
    n_slots = stamps.shape[0]
    eps = 1e-9
    sw = st = stt = sx = stx = sy = sty = 0.0
    t_hi = -np.inf
    for q in range(n_slots):
        s = (newest - q) % n_slots
        ts = stamps[s]
        if not ts == ts:  # an empty slot
            break
        if ts < t0 - eps:
            break
        if ts > t0 + fit_s + eps:
            continue
        for j in range(count[s]):
            if owner[s, j] == tid:
                dt = ts - t0
                sw += 1.0
                st += dt
                stt += dt * dt
                sx += cent[s, j, 0]
                stx += dt * cent[s, j, 0]
                sy += cent[s, j, 1]
                sty += dt * cent[s, j, 1]
                t_hi = max(t_hi, dt)
    if sw < min_updates or t_hi < min_span_s:
        return 0
    det = sw * stt - st * st
    if det <= 0.0:
        return 0
    vx = (sw * stx - st * sx) / det
    vy = (sw * sty - st * sy) / det
    ax = (sx - vx * st) / sw
    ay = (sy - vy * st) / sw
    at = t0
    k = 0
    missed = 0
    gate2 = gate_m * gate_m
    for q in range(n_slots):
        s = (newest - q) % n_slots
        ts = stamps[s]
        if not ts == ts:
            break
        if ts >= t0 - eps:
            continue
        if t0 - ts > back_s or missed >= max_missed:
            break
        px = ax + vx * (ts - at)
        py = ay + vy * (ts - at)
        best = -1
        d_best = gate2
        for j in range(count[s]):
            if owner[s, j] >= 0:
                continue
            dx = cent[s, j, 0] - px
            dy = cent[s, j, 1] - py
            d = dx * dx + dy * dy
            if d < d_best:
                d_best = d
                best = j
        if best < 0:
            missed += 1
            continue
        owner[s, best] = tid
        ax = 0.5 * (px + cent[s, best, 0])  # halfway: one static blob beside the path does not capture the line
        ay = 0.5 * (py + cent[s, best, 1])
        at = ts
        missed = 0
        out_slot[k] = s
        out_j[k] = best
        k += 1
    return k


@njit(cache=True)
def _push_kernel(stamps, cent, count, owner, s, stamp, centroids, ids, seg, max_id, new_ids):  # pragma: no cover
    """Slot ``s`` := this scan (its stamp, centroids, owners); the ids above ``max_id`` (new
    tracks), ascending and once each, into ``new_ids``; returns how many."""
    m = centroids.shape[0]
    stamps[s] = stamp
    count[s] = m
    for j in range(m):
        cent[s, j, 0] = centroids[j, 0]
        cent[s, j, 1] = centroids[j, 1]
    for j in range(m):
        owner[s, j] = -1
    n_new = 0
    for i in range(ids.shape[0]):
        owner[s, seg[i]] = ids[i]
        if ids[i] > max_id:
            new_ids[n_new] = ids[i]
            n_new += 1
    new_ids[:n_new].sort()
    k = 0
    for i in range(n_new):  # once each (a track has one observation a scan, but be safe)
        if k == 0 or new_ids[i] != new_ids[k - 1]:
            new_ids[k] = new_ids[i]
            k += 1
    return k


class PreBirthBackfill:
    """The tracker's recent measurements (a ring of scans) and its young tracks, walked back once
    each is ``fit_s`` old (see the module docstring). ``push`` once per tracker step."""

    def __init__(self, back_s: float = 2.0, fit_s: float = 0.6, gate_m: float = 0.5, max_missed: int = 8,
                 min_updates: int = 4, min_span_s: float = 0.3, n_slots: int = 128, width: int = 64) -> None:
        if not (back_s > 0 and fit_s > 0 and gate_m > 0 and max_missed >= 1 and min_updates >= 2):
            raise ValueError("PreBirthBackfill: back_s, fit_s, gate_m > 0, max_missed >= 1, min_updates >= 2")
        self.back_s, self.fit_s, self.gate_m = float(back_s), float(fit_s), float(gate_m)
        self.max_missed, self.min_updates, self.min_span_s = int(max_missed), int(min_updates), float(min_span_s)
        self._stamps = np.full(n_slots, np.nan)
        self._cent = np.zeros((n_slots, width, 2))
        self._count = np.zeros(n_slots, dtype=np.int64)
        self._owner = np.full((n_slots, width), -1, dtype=np.int64)
        self._scans: list[tuple[SegmentBatch, Pose2D] | None] = [None] * n_slots
        self._newest = -1
        self._max_id = -1
        self._pending: list[tuple[int, float]] = []  # (track id, first stamp), in birth order
        self._out_slot = np.zeros(n_slots, dtype=np.int64)
        self._out_j = np.zeros(n_slots, dtype=np.int64)
        self._new_ids = np.zeros(16, dtype=np.int64)

    def push(self, stamp_s: float, batch: SegmentBatch, odom_T_base: Pose2D, centroids_odom_m: np.ndarray,
             ids: np.ndarray, seg: np.ndarray) -> list[TrackObservation]:
        """Keep this step's measurements (``batch``, their centroids (M, 2) in odom) with their
        owners (track ``ids[i]`` took measurement ``seg[i]``); returns the observations found for
        the tracks that are now ``fit_s`` old (stamps before their births)."""
        m = int(centroids_odom_m.shape[0])
        self._make_room(stamp_s, m)
        s = self._newest = (self._newest + 1) % self._stamps.size
        if self._new_ids.size < ids.size:
            self._new_ids = np.zeros(2 * ids.size, dtype=np.int64)
        n_new = _push_kernel(self._stamps, self._cent, self._count, self._owner, s, float(stamp_s),
                             centroids_odom_m, ids, seg, self._max_id, self._new_ids)
        if n_new:
            new = self._new_ids[:n_new].tolist()
            self._pending.extend((tid, float(stamp_s)) for tid in new)
            self._max_id = new[-1]  # track ids rise: the ones above the largest seen are new
        self._scans[s] = (batch, odom_T_base)
        if not self._pending or stamp_s < self._pending[0][1] + self.fit_s:
            return []
        out: list[TrackObservation] = []
        while self._pending and stamp_s >= self._pending[0][1] + self.fit_s:
            tid, t0 = self._pending.pop(0)
            out.extend(self._walk(tid, t0))
        return out

    def _walk(self, tid: int, t0: float) -> list[TrackObservation]:
        k = _walk_kernel(self._stamps, self._cent, self._count, self._owner, self._newest, tid, t0, self.fit_s,
                         self.back_s, self.gate_m, self.max_missed, self.min_updates, self.min_span_s,
                         self._out_slot, self._out_j)
        if not k:
            return []
        rows: list[TrackObservation] = []
        stamps = self._stamps[self._out_slot[:k]].tolist()
        for s, j, t in zip(self._out_slot[:k].tolist(), self._out_j[:k].tolist(), stamps, strict=True):
            batch, pose = self._scans[s]
            rows.extend(batch.observations(_ROW0, [j], t, [tid], pose, _NAN1, _FALSE1, _NAN1))
        rows.reverse()  # oldest first
        return rows

    def _make_room(self, stamp_s: float, m: int) -> None:
        """Widen the ring for a scan of ``m`` measurements; lengthen it while it does not reach
        ``back_s + fit_s`` (and a scan) into the past."""
        n_slots, width = self._owner.shape
        grow_w = m > width
        nxt = (self._newest + 1) % n_slots
        oldest = self._stamps[nxt]
        grow_s = oldest == oldest and stamp_s - oldest < self.back_s + self.fit_s + 0.1
        if not (grow_w or grow_s):
            return
        order = [(self._newest + 1 + q) % n_slots for q in range(n_slots)]  # oldest first
        new_s = 2 * n_slots if grow_s else n_slots
        new_w = max(width, m + 32) if grow_w else width
        stamps = np.full(new_s, np.nan)
        cent = np.zeros((new_s, new_w, 2))
        count = np.zeros(new_s, dtype=np.int64)
        owner = np.full((new_s, new_w), -1, dtype=np.int64)
        scans: list = [None] * new_s
        stamps[:n_slots] = self._stamps[order]
        cent[:n_slots, :width] = self._cent[order]
        count[:n_slots] = self._count[order]
        owner[:n_slots, :width] = self._owner[order]
        for q, o in enumerate(order):
            scans[q] = self._scans[o]
        valid = ~np.isnan(stamps[:n_slots])
        self._newest = int(np.flatnonzero(valid)[-1]) if valid.any() else -1
        self._stamps, self._cent, self._count, self._owner, self._scans = stamps, cent, count, owner, scans
        self._out_slot = np.zeros(new_s, dtype=np.int64)
        self._out_j = np.zeros(new_s, dtype=np.int64)
