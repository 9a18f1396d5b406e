"""Identity hand-over: a new track that continues an ended established track is given its id.

Why (session 23, helper IDENT13, issue 4): IDF1 0.752 against 0.8 although MOTA does not lose the
objects: one object's persistent track ends and another persistent track takes over. What ended
the first one (``/tmp/IDENT13/why_end.py``, tuning logs, tracker seeds 0-1, 81 such pairs): rule (a)
47 (34 with the object out of sight for most of the missed second: occluded or out of view, 11
with the object seen but the track's mean > 1.5 m off it), rule (c) 32 (about 20 a car, bike or
walker that really stopped for 1-12 s: the track ends 1 s after its P falls, a new one starts
when it moves off), rule (d) 2. Where the second starts: after an occlusion the first track's last
rows are corrupted (the visible part's centroid slides along the occluder's edge, its velocity
reversed in several cases), so its own prediction misses by 2-8 m and ``revive_s`` (the lost
track's particles, predicted) revives few and wrong ones (revive_s 3, seeds 0-3: IDF1 0.752 ->
0.746); the velocity fitted to its measured centroids from before the last ``fit_skip_s`` (the
chain's samples) predicts the re-appearance within ~1 m.

Rule: when a persistent track ends (any deletion rule, not the end of the log), its last
measured centroid, stamp and that velocity are kept for ``window_s``; a track that becomes
established later and was born ``gap`` s after such a track's last update, 0 < gap <= ``window_s``
(``moving_window_s`` for an ended track fitted at least ``moving_mps`` fast),
with its first measured centroid within ``gate_m + gate_mps * gap`` of the ended track's centroid
+ velocity * gap, is its continuation (nearest such one; each ended track continued once). The
decision waits for the new track's verdict, so a new track that never becomes persistent takes
no id; an ended track is kept only with a persistent verdict (an established one that is not,
e.g. by ``travel_min_m``, would bring its false rows into the id: crowded 12 false positives +49).

Measured offline first (``/tmp/IDENT13/stitch_v.py``: the rule on the replays' observation
tables), tracker seeds 0-1: window 10 s, gate 0.7 m + 0.2 m/s, fit 0.3-1.3 s before the end: IDF1
tuning 0.756 -> 0.794, validation 0.757 -> 0.817, MOTA unchanged; window 4 s: 0.776 / 0.760 (the
stopped cars and bikes are the long gaps). Online (``tests/tracking/handover_replay.py``: the
replay's observations relabelled by ``Tracker.handovers``, an id persistent when a piece is), seeds
0-1 tuning, IDF1 from 0.756: 10 s, 0.7 m + 0.2 m/s 0.793; 15 s 0.792; 6 s 0.784; 0.5 + 0.1 0.783;
1.0 + 0.3 0.796; 1.5 + 0.4 0.797 (6.0 hand-overs a log against 4.8); 1.0 + 0.5 0.795; fit skip
0.5 s 0.790. With 10 s, 1.0 m + 0.3 m/s (the config's gate), before -> after: tuning seeds 0-3
IDF1 0.752 -> 0.791, MOTA 0.775 -> 0.776, false positives 318 -> 319 a log, moving persistent
0.825 -> 0.813 (two persistent tracks of one object count once), clutter 0.021 -> 0.020; seeds 4-7
0.746 -> 0.785, 0.775 -> 0.775, 341 -> 342, 0.829 -> 0.817, 0.024 -> 0.023; validation (campus
53/44, crowded 41) seeds 0-3 0.748 -> 0.806 (campus 44 0.736 -> 0.893, campus 53 +0.007, crowded
41 +0.010), MOTA 0.815 -> 0.815, false positives 317 -> 313, clutter 0.022 -> 0.022. 4.7 hand-overs
a tuning log, of which ~1.5 join tracks whose majority objects differ (crowded logs mostly,
gaps of 2-9 s with errors of 1-3 m: neighbours of a group; IDF1 rose on every log all the same).
Hence ``moving_window_s`` (``TrackerConfig.handover_moving_s`` 4 s): an ended track fitted at least
0.5 m/s fast is continued only 4 s (stopped ones 10 s): tuning seeds 0-3 IDF1 0.789 (0.791
without), MOTA 0.776, false positives 319, moving persistent 0.814, clutter 0.020; seeds 4-7 0.785
(0.785), 0.775, 342, 0.817, 0.023; validation seeds 0-3 0.806 (0.806), 0.815, 313, 0.837, 0.022;
hand-overs 3.9 / 4.3 / 2.1 a log (4.7 / 4.9 / 2.6 without), joining two objects 1.10 / 1.35 / 0.67
(1.45 / 1.60 / 0.83). Cost (crowded 5's replay, on and off interleaved, 4 rounds): ~0.007 ms a scan.
"""

from __future__ import annotations

import numpy as np


class IdentityHandover:
    """Keeps the ended established tracks and decides which new track continues which.

    :meth:`departed` is told the tracks that end (their chains still held), :meth:`settle` the
    tracks that are established after a step; ``continued`` maps a new track's id to the id it
    continues (the first of a chain of hand-overs)."""

    def __init__(self, window_s: float = 10.0, gate_m: float = 1.0, gate_mps: float = 0.3,
                 fit_skip_s: float = 0.3, fit_min_span_s: float = 0.2, fit_min_samples: int = 4,
                 moving_window_s: float | None = None, moving_mps: float = 0.5) -> None:
        self.window_s = window_s
        self.moving_window_s = window_s if moving_window_s is None else min(moving_window_s, window_s)
        """An ended track fitted at least ``moving_mps`` fast is continued only this long (its
        prediction's error grows with the gap; the long gaps that pay are stopped objects)."""
        self.moving_mps = moving_mps
        self.gate_m = gate_m
        self.gate_mps = gate_mps
        self.fit_skip_s = fit_skip_s
        self.fit_min_span_s = fit_min_span_s
        self.fit_min_samples = fit_min_samples
        self.continued: dict[int, int] = {}
        """New track id -> the id it continues (a root: never itself continued)."""
        self._ended_id = np.zeros(0, dtype=np.int64)
        self._ended_t = np.zeros(0)
        self._ended_xy = np.zeros((0, 2))
        self._ended_v = np.zeros((0, 2))
        self._checked: set[int] = set()

    def velocity(self, t_s: np.ndarray, xy_m: np.ndarray, t_last_s: float) -> np.ndarray:
        """(2,) least-squares velocity of the samples (``t_s`` (S,), NaN: empty; ``xy_m`` (S, 2))
        no later than ``t_last_s - fit_skip_s``; zero when fewer than ``fit_min_samples`` spanning
        ``fit_min_span_s``. Why skip the last ones: an object going behind an occluder shows a
        part of itself whose centroid slides along the occluder's edge."""
        ok = np.isfinite(t_s) & (t_s <= t_last_s - self.fit_skip_s)
        if np.count_nonzero(ok) < self.fit_min_samples:
            return np.zeros(2)
        t, xy = t_s[ok], xy_m[ok]
        if t.max() - t.min() < self.fit_min_span_s:
            return np.zeros(2)
        tc = t - t.mean()
        return (tc[:, None] * (xy - xy.mean(axis=0))).sum(axis=0) / (tc * tc).sum()

    def departed(self, stamp_s: float, ids: np.ndarray, t_last_update_s: np.ndarray, last_xy_m: np.ndarray,
                 velocity_mps: np.ndarray) -> None:
        """Keep ended established tracks (``ids`` (K,), their last updates' stamps and measured
        centroids (odom), fitted velocities (K, 2)); forget those older than ``window_s``."""
        keep = stamp_s - self._ended_t <= self.window_s
        root = np.array([self.continued.get(int(i), int(i)) for i in ids], dtype=np.int64)
        self._ended_id = np.concatenate([self._ended_id[keep], root])
        self._ended_t = np.concatenate([self._ended_t[keep], t_last_update_s])
        self._ended_xy = np.concatenate([self._ended_xy[keep], last_xy_m])
        self._ended_v = np.concatenate([self._ended_v[keep], velocity_mps])

    def settle(self, ids: np.ndarray, established: np.ndarray, t_start_s: np.ndarray, first_xy_m: np.ndarray) -> None:
        """Decide for the tracks established now and not decided before: the nearest ended track
        whose predicted centroid at the new track's birth lies within the gate (see the module)."""
        rows = np.flatnonzero(established)
        if not rows.size:
            return
        est_ids = ids[rows].tolist()
        if self._checked.issuperset(est_ids):  # most scans: nothing newly established (no loop)
            return
        new = [r for r, t in zip(rows.tolist(), est_ids, strict=True) if t not in self._checked]
        for r in new:
            self._checked.add(int(ids[r]))
            if not self._ended_id.size:
                continue
            gap = t_start_s[r] - self._ended_t
            pred = self._ended_xy + self._ended_v * gap[:, None]
            e = np.hypot(*(first_xy_m[r] - pred).T)
            win = np.where(np.hypot(*self._ended_v.T) >= self.moving_mps, self.moving_window_s, self.window_s)
            ok = (gap > 0) & (gap <= win) & (e <= self.gate_m + self.gate_mps * gap)
            if not ok.any():
                continue
            k = int(np.argmin(np.where(ok, e, np.inf)))
            self.continued[int(ids[r])] = int(self._ended_id[k])
            keep = np.arange(self._ended_id.size) != k
            self._ended_id, self._ended_t = self._ended_id[keep], self._ended_t[keep]
            self._ended_xy, self._ended_v = self._ended_xy[keep], self._ended_v[keep]
