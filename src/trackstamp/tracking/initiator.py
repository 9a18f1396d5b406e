"""Track initiation (:meth:`trackstamp.tracking.tracker.Tracker.step`, step 7).

:class:`DynamicSegmentInitiator` starts tracks from dynamic segments that no track explains;
its shipped rules run as one compiled call (``_select_kernel``), the array code kept as the
reference (``DynamicSegmentInitiator._compiled = False``; ``tests/tracking/test_speedt_exact.py``).

Not landed (session 10, patch kept outside the repo): a *parked memory* for cars that restart.
Where an established car-sized track (extent >= 0.8 m, speed <= 1 m/s) ended, its last
measurement's outline (16 returns, odom) was kept for 30 s, and an unexplained measurement with
a return within 0.8 m of that outline started a track when >= 3 (and >= 20 %) of the outline's
spots in view were seen empty (``chains.vacated``, 0.2 m; in 1-4 scans running) or, a variant,
when one of its returns had P(dynamic) >= 0.5. Tracker replay (seeds 0/1): tuning MOTA 0.704 ->
0.703 / 0.703; the restart rows (cars over 0.3 m/s within 2 s of standing, campus 12/77/31, in
view) covered by a persistent track 55.6 -> 55.2 %, by any track 57.1 -> 58.4 %. Why it cannot
help much: the shipped tracker already starts a track 0.2-1.0 s after a car moves off (campus 12:
11 of 12 restarts; the 12th creeps at 0.3 m/s), when the car has moved 0.05-0.3 m, too little for
its old outline to be seen empty; of its 10 firings on campus 12, 4 were on moving objects, 3 on
cars still standing (0.03-0.2 m/s), 3 on nothing.

Session 12 (helper WALK), on the session-12 motion detector's recorded input and the 08:50 working
tree's tracker, seeds 0-3, tuning logs: ``init_min_points`` 1 (a far walker's one return starts a
track) MOTA 0.720 -> 0.720, IDF1 0.724 -> 0.718, misses 2430 -> 2205 but false positives 281 ->
461, moving tracks ending persistent 0.789 -> 0.717 (many more short tracks): not landed.

Not landed (session 19, helper BIRTH; code on branch ``s19-birth``): a new track's velocity at
birth. The centroids no track took over the 0.5 s before a birth were linked back scan by scan
(nearest first, within the largest speed x the gap + 0.3 m) and a least-squares line fitted; with
>= 4 points over >= 0.2 s and a residual <= 0.12 m, 25 % of the track's particles were drawn
around that velocity (0.5 m/s per axis), the rest from the discs. The estimate exists for 33 % of
births on moving objects (median vector error 0.58 against 1.29 m/s for 0) and 18 % of the
others (a fifth of those above 3.4 m/s): most walkers' pre-birth chains jump between the object
and nearby blobs (median residual 0.29 m). Tracker replays, tuning logs, off -> on, seeds 0-3 /
4-7: MOTA 0.725 -> 0.727 / 0.725 -> 0.723, IDF1 0.729 -> 0.722 / 0.725 -> 0.725, moving
persistent 0.827 -> 0.834 / 0.830 -> 0.824, clutter 0.031 -> 0.029 / 0.034 -> 0.031; validation
once MOTA 0.782 -> 0.785, clutter 0.028 -> 0.036. Re-streamed 3201/3202 / 3401/3402: labels
97.63 -> 97.01 / 96.42 -> 96.54, laser LogitBoost on true labels 97.85 -> 97.96 / 97.01 -> 96.53,
combined 98.89 -> 99.13 / 98.17 -> 98.32. Reporting the estimate as the birth observation's
speed alone (same tracks): the held max speed of a first sample stays 0 in 2404 of 2951 (was
2887), laser figures within a fold sd. Also tried: half the particles seeded (MOTA 0.724,
clutter 0.036); links predicted by the chain's own velocity (estimates for 42 % of moving births
but 32 % of the others); the chain's oldest place required seen empty (12 % of moving births
keep one: a walker coming towards the laser hides its old place).

Not landed (session 23, helper FAR13, issue 4; code in commit 7f843ce on branch ``s23-far13``, then
reverted): a *sibling* rule, no new track from a candidate with a return within 1.0 m of a return of
a measurement of radius >= 0.8 m that updated a track this scan. Why it was tried: of the moving
tracks that never end persistent and that the evaluation counts (tuning logs, tracker seed 0: 54 of
332; ``replay_diagnose.py``'s older table also counted 30 tracks with no row in the evaluation's
30 m view, most of the "cars at 29.9 m"), 16 are cars: 6 slow cars (median 0.3-1.1 m/s, Redetected
in 6-27 % of updates; 4 ended by rule (b) at ~1.57 s, the short age of slow or car-sized tracks), 7
1-2-return fragments born while a persistent track held the car, 3 of them 0.8-1.0 m from the
returns of the car's measurement (just beyond ``group_m``), the others 2-6 m from it (a long
vehicle's far end; the initiator's extent is capped at 3 m). Tracker replays, tuning logs, off -> on, seeds 0-3 / 4-7:
MOTA 0.775 -> 0.779 / 0.775 -> 0.775, IDF1 0.752 -> 0.745 / 0.746 -> 0.749, false positives a log
318 -> 327 / 341 -> 344, moving persistent 0.825 -> 0.836 / 0.829 -> 0.835, clutter 0.021 -> 0.021 /
0.024 -> 0.022; paired per seed (0-7) moving persistent +0.009 (sd 0.021), MOTA +0.002 (sd 0.004),
IDF1 -0.002 (sd 0.006); validation once (campus 53/44, crowded 41, seeds 0-3): MOTA 0.815 -> 0.816,
IDF1 0.748 -> 0.749, moving persistent 0.842 -> 0.837 (campus 53 0.830 -> 0.810), clutter 0.022 ->
0.026 (crowded 41 0.023 -> 0.034): within seed noise. Variants, seeds 0-3 / 4-7: 1.5 m MOTA 0.780 /
0.773, moving persistent 0.836 / 0.832; radius 1.2 m 0.781 / 0.774, 0.833 / 0.832; only
measurements of tracks at >= 0.5 m/s 0.780 / 0.775, 0.835 / 0.829. With ``chain_large_max_radius_m`` 3
(alone: seeds 0-3 / 4-7 MOTA 0.778 / 0.774, moving persistent 0.834 / 0.832, clutter 0.023 / 0.022),
paired per seed 0-7: MOTA +0.004 (sd 0.005), moving persistent +0.011 (sd 0.021), clutter +0.001,
false positives -1 a log; but validation (seeds 0-3, paired) MOTA -0.007 (every seed down), false
positives +117 a log, moving persistent -0.001, clutter +0.006 (session 9's finding for the outline
test). Offline (seed 0 births), an
exclusion along a fast large track's way (|along| <= extent + 2-4 m, |across| <= extent + 0.5-0.8
m, >= 1 m/s, established) would drop 2-3 such births against 6-17 that end persistent (cars'
handovers, walkers behind a car): not run. A birth next to a coasting established track (a lost
walker re-born) is rare: within 1.5 m of one not updated that scan, 5 births of 955, 3 of them
ending persistent anyway. The far walkers' fragments (17 of the 54, 13 walkers, median 1.1 s in view,
Redetected 23 %) are not lost walkers either: 12 end by rule (b) while being updated (6 slower than
``static_speed_mps`` by their particles, 6 with an extent of 1.1-2.8 m from measurements that join
the walkers of a far group, so the short age of car-sized tracks; crowded 5's group of four at 20-38
m: tracks of 1.57 s, each re-born 0.03-0.35 s after the last ended), 5 by rule (a) or the log's end;
keeping them alive is the deleter's rule (b) (session 20, FAR11, in ``deleter.py``).

Not landed (session 24, helper DUP14; patch on d0f3416: /tmp/DUP14/all_options_on_d0f3416.diff):
where the second tracks on a car start. Of 1268 births at tracker seed 0 on the tuning logs, 50 are
on the same car as the nearest live track (23 of them end persistent), 1.3-11.7 m from its mean
(median ~3 m, beyond ``exclusion_m`` + the track's extent, 0.1-3 m), most next to a track itself
young and not yet established (a car entering the view as 2-3 segments, each starting a track one
scan after the other). An exclusion around established tracks at least 2 m/s fast (a return within
3 m of the mean: the initiator's extent raised to 3 m - ``exclusion_m`` for them) would have blocked
12 births at seed 0 (5 on the car, 2 persistent tracks of other objects); replays, tuning logs, seeds
0-3: MOTA 0.776 -> 0.774, IDF1 0.789 -> 0.783, false positives 318 -> 321, moving persistent 0.814 ->
0.827 (sd 0.026), clutter 0.020 -> 0.024; with rule (d)'s 3 m radius for such pairs
(``deleter.py``'s session-24 note) seeds 0-3 / 4-7 MOTA 0.776 -> 0.775 / 0.775 -> 0.772, false
positives 318 -> 282 / 342 -> 290, moving persistent 0.814 -> 0.826 / 0.817 -> 0.805; at 2.5 m/s
(seeds 0-3) MOTA 0.774, moving persistent 0.818. Within seed noise or worse.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trackstamp.records import Pose2D
from trackstamp.tracking.motion_model import (
    STATE_DIM,
)


@njit(cache=True, error_model="numpy")
def _mapped_block(pts, a, b, c, s, x, y, out):  # pragma: no cover - compiled
    """Rows ``a:b`` of ``pts`` mapped as :meth:`Pose2D.apply` maps them (``c * px - s * py + x``,
    ``s * px + c * py + y``) into ``out[:b - a]``."""
    for i in range(a, b):
        px, py = pts[i, 0], pts[i, 1]
        out[i - a, 0] = c * px - s * py + x
        out[i - a, 1] = s * px + c * py + y


@njit(cache=True, error_model="numpy")
def _blocks_near_kernel(pts, bounds, idx, c, s, x, y, centres, r2, out):  # pragma: no cover - compiled
    """``out[k]``: a return of block ``idx[k]`` (mapped) lies within ``sqrt(r2[t])`` of
    ``centres[t]`` for some t (``dx * dx + dy * dy < r2``, numpy's squares and sum of two)."""
    buf = np.empty((bounds[bounds.shape[0] - 1] - bounds[0] + 1, 2))
    for k in range(idx.shape[0]):
        a, b = bounds[idx[k]], bounds[idx[k] + 1]
        _mapped_block(pts, a, b, c, s, x, y, buf)
        hit = False
        for i in range(b - a):
            for t in range(centres.shape[0]):
                dx = buf[i, 0] - centres[t, 0]
                dy = buf[i, 1] - centres[t, 1]
                if dx * dx + dy * dy < r2[t]:
                    hit = True
                    break
            if hit:
                break
        out[k] = hit


@njit(cache=True, error_model="numpy")
def _accept_kernel(pts, bounds, idx, n_points, c, s, x, y, ex2, accepted, support):  # pragma: no cover
    """:meth:`DynamicSegmentInitiator.select`'s greedy pass over candidates ``idx`` (most
    points first): a candidate joins the first accepted one whose returns come closer than
    ``sqrt(ex2)`` (the minimum pair distance, NaN when any is: then not closer, as ``np.min``),
    adding its points to that one's support, or is accepted. Returns the number accepted."""
    n_acc = 0
    total = bounds[bounds.shape[0] - 1] - bounds[0] + 1
    bj = np.empty((total, 2))
    ba = np.empty((total, 2))
    for q in range(idx.shape[0]):
        j = idx[q]
        a, b = bounds[j], bounds[j + 1]
        _mapped_block(pts, a, b, c, s, x, y, bj)
        joined = False
        for ai in range(n_acc):
            g = accepted[ai]
            a2, b2 = bounds[g], bounds[g + 1]
            _mapped_block(pts, a2, b2, c, s, x, y, ba)
            close = False
            nan = False
            for u in range(b - a):
                for v in range(b2 - a2):
                    dx = bj[u, 0] - ba[v, 0]
                    dy = bj[u, 1] - ba[v, 1]
                    d2 = dx * dx + dy * dy
                    if d2 != d2:
                        nan = True
                    elif d2 < ex2:
                        close = True
            if close and not nan:
                support[ai] += n_points[j]
                joined = True
                break
        if not joined:
            accepted[n_acc] = j
            support[n_acc] = n_points[j]
            n_acc += 1
    return n_acc


@njit(cache=True, error_model="numpy")
def _select_kernel(pts, bounds, c, s, x, y, mean_pdyn, dynamic, use_dynamic, beta_sum, n_points, track_pos,
                   track_extent, min_p_dynamic, explained_beta, exclusion_m, ex2, min_points):  # pragma: no cover
    """:meth:`DynamicSegmentInitiator.select` without the centre and peel rules, in one call
    (session 9): the candidates, the return test (``_blocks_near_kernel``, radii squared as
    numpy squares), most points first (a stable sort), the greedy merge (``_accept_kernel``),
    the accepted ones with enough support in ascending order."""
    m = mean_pdyn.shape[0]
    idx = np.empty(m, dtype=np.int64)
    k = 0
    for j in range(m):
        free = beta_sum[j] < explained_beta
        cand = (mean_pdyn[j] >= min_p_dynamic and free) or (use_dynamic and dynamic[j] and free)
        if cand and n_points[j] > 0:
            idx[k] = j
            k += 1
    idx = idx[:k]
    if k == 0:
        return idx
    t = track_pos.shape[0]
    if t:
        r2 = np.empty(t)
        for i in range(t):
            r = exclusion_m + track_extent[i]
            r2[i] = r * r
        near = np.zeros(k, dtype=np.bool_)
        _blocks_near_kernel(pts, bounds, idx, c, s, x, y, track_pos, r2, near)
        n = 0
        for q in range(k):
            if not near[q]:
                idx[n] = idx[q]
                n += 1
        idx = idx[:n]
        k = n
        if k == 0:
            return idx
    for q in range(1, k):  # most points first, ties in index order (np.argsort(-n, kind="stable"))
        v = idx[q]
        r = q - 1
        while r >= 0 and n_points[idx[r]] < n_points[v]:
            idx[r + 1] = idx[r]
            r -= 1
        idx[r + 1] = v
    accepted = np.empty(k, dtype=np.int64)
    support = np.empty(k, dtype=np.int64)
    n_acc = _accept_kernel(pts, bounds, idx, n_points, c, s, x, y, ex2, accepted, support)
    out = np.empty(n_acc, dtype=np.int64)
    n = 0
    for q in range(n_acc):
        if support[q] >= min_points:
            out[n] = accepted[q]
            n += 1
    return np.sort(out[:n])


class _Blocks:
    """``blocks[j]``: rows ``bounds[j]:bounds[j + 1]`` of ``array`` (segment j's returns), made
    only when asked for (the initiator looks at a handful of candidates per scan), mapped by
    ``pose`` when given (row by row, so the values of mapping the whole array)."""

    def __init__(self, array: np.ndarray, bounds: np.ndarray, pose: Pose2D | None = None) -> None:
        self.array = array
        self.bounds = bounds
        self.pose = pose
        self._done: dict[int, np.ndarray] = {}

    def _pose(self) -> tuple[float, float, float, float]:
        c, s = np.cos(self.pose.yaw_rad), np.sin(self.pose.yaw_rad)
        return float(c), float(s), float(self.pose.x_m), float(self.pose.y_m)

    def near(self, idx: np.ndarray, centres_m: np.ndarray, r2_m2: np.ndarray) -> np.ndarray:
        """(K,) bool: a return of block ``idx[k]`` (mapped) lies closer than ``sqrt(r2_m2[t])``
        to ``centres_m[t]`` (compiled; the values of the initiator's numpy test)."""
        out = np.zeros(idx.size, dtype=bool)
        if idx.size and centres_m.shape[0]:
            _blocks_near_kernel(self.array, self.bounds, np.asarray(idx, dtype=np.int64), *self._pose(),
                                np.ascontiguousarray(centres_m, dtype=np.float64),
                                np.ascontiguousarray(r2_m2, dtype=np.float64), out)
        return out

    def accept(self, idx: np.ndarray, n_points: np.ndarray, ex2_m2: float) -> tuple[np.ndarray, np.ndarray]:
        """The initiator's greedy merge of candidates ``idx`` (in their order): (accepted blocks,
        their supports), compiled (``_accept_kernel``)."""
        accepted = np.empty(idx.size, dtype=np.int64)
        support = np.empty(idx.size, dtype=np.int64)
        n = _accept_kernel(self.array, self.bounds, np.asarray(idx, dtype=np.int64),
                           np.asarray(n_points, dtype=np.int64), *self._pose(), float(ex2_m2), accepted, support)
        return accepted[:n], support[:n]

    def __getitem__(self, j) -> np.ndarray:
        if self.pose is None:
            return self.array[self.bounds[j]:self.bounds[j + 1]]
        j = int(j)
        out = self._done.get(j)
        if out is None:
            out = self._done[j] = self.pose.apply(self.array[self.bounds[j]:self.bounds[j + 1]])
        return out

    def __len__(self) -> int:
        return int(self.bounds.size - 1)


class DynamicSegmentInitiator:
    """Starts tracks from dynamic segments that no track explains (see module docstring, 7).

    Particles: position = centroid + N(0, position_sigma_m^2 I); velocity uniform over a disc
    of radius ``speed_slow_mps`` for half the particles (pedestrians, bikes) and
    ``speed_max_mps`` for the other half (cars); turn rate 0.
    """

    _compiled = True
    """:meth:`select`'s shipped rules as one compiled call (False: the array code, the reference)."""

    def __init__(self, n_particles: int = 200, min_p_dynamic: float = 0.6, min_points: int = 2,
                 exclusion_m: float = 0.8, explained_beta: float = 0.1, position_sigma_m: float = 0.1,
                 speed_slow_mps: float = 2.5, speed_max_mps: float = 12.0, centre_exclusion_m: float = 0.0,
                 centre_max_extent_m: float = 0.4, centre_max_cos: float = 1.0,
                 centre_dir_min_speed_mps: float = 0.5) -> None:
        self.n_particles = n_particles
        self.centre_exclusion_m = centre_exclusion_m
        self.centre_max_extent_m = centre_max_extent_m
        self.centre_max_cos = centre_max_cos  # the centre rule only abreast of a moving small track (1: anywhere)
        self.centre_dir_min_speed_mps = centre_dir_min_speed_mps  # ... one moving at least this fast
        self.min_p_dynamic = min_p_dynamic
        self.min_points = min_points
        self.exclusion_m = exclusion_m
        self.explained_beta = explained_beta
        self.position_sigma_m = position_sigma_m
        self.speed_slow_mps = speed_slow_mps
        self.speed_max_mps = speed_max_mps

    def select(self, centroids_m: np.ndarray, mean_p_dynamic: np.ndarray, n_points: np.ndarray,
               beta_sum: np.ndarray, track_pos_m: np.ndarray, track_extent_m: np.ndarray,
               points_m: list[np.ndarray], dynamic: np.ndarray | None = None,
               taken: np.ndarray | None = None, track_updated: np.ndarray | None = None,
               peeled: np.ndarray | None = None, track_small: np.ndarray | None = None,
               peel_m: float = 0.0, track_vel_mps: np.ndarray | None = None) -> np.ndarray:
        """Indices of the segments that start tracks.

        (M,) / (M, 2) per-segment arrays and ``points_m`` the M segments' (N_j, 2) returns, all
        in odom; ``track_pos_m`` (T, 2) mean positions and ``track_extent_m`` (T,) extents
        (radius of the track's recent segments) of the live tracks. A candidate is excluded
        when any of its returns lies within ``exclusion_m + extent`` of a track's mean (a car
        seen as two segments, a pedestrian's second leg); among candidates whose returns come
        closer than ``exclusion_m`` to each other, the one with most points wins, and the
        returns of the others count towards its ``min_points`` (two one-return legs of a
        distant pedestrian make two points). ``dynamic`` (M,) bool: segments the tracker's
        rule calls dynamic, also candidates.

        With ``centre_exclusion_m > 0`` (and ``taken`` (M,) bool, the segments that updated a
        track this scan, and ``track_updated`` (T,) bool, given), a small track (extent at most
        ``centre_max_extent_m``: a pedestrian, not a car) that was updated this scan excludes
        only candidates whose *centroid* lies within ``centre_exclusion_m`` of its mean, and a
        segment that updated a track is never a candidate. Why: the returns of a second
        pedestrian walking 0.55 m beside the first (its own segment: a beam passing between
        them hits the background) lie within ``exclusion_m + extent`` of the first one's track,
        so the return rule never lets it have a track, whereas its centroid is 0.55 m from the
        first's mean and a walker's own second leg lies within ~0.25 m of it. Large or coasting
        tracks keep the return rule (a car's far side, a track whose segment is not seen). With
        ``centre_max_cos`` < 1 (and ``track_vel_mps`` (T, 2) given) a small track moving at
        ``centre_dir_min_speed_mps`` or faster relaxes the return rule only for candidates abreast
        of it (|cos| of the angle between the offset from its mean and its velocity at most
        ``centre_max_cos``): a companion walks beside a walker, whereas the fragments of a bike
        seen end-on (a small track too) lie ahead of or behind its mean, along its way.

        ``peeled`` (M,) bool marks remainders of :func:`peel_claimed` (returns of a measurement
        too far from the small track that claims it: a second walker abreast). Such a block is a
        candidate when it is dynamic (by either rule) and updated no track, whatever the betas
        (it lies ``peel_m`` or more from its track, whose own part is its best segment); it is
        excluded when its centroid lies within ``peel_m`` of a track's mean, or one of its
        returns within ``exclusion_m + extent`` of a track that is not ``track_small`` (T,).
        """
        # the tracker's lazily mapped blocks: the return tests compiled (same verdicts)
        fast = (isinstance(points_m, _Blocks) and points_m.pose is not None and points_m.array.dtype == np.float64
                and np.asarray(n_points).dtype.kind in "iu")
        if (fast and self._compiled and self.centre_exclusion_m <= 0 and (peeled is None or peel_m <= 0)
                and isinstance(n_points, np.ndarray) and n_points.dtype == np.int64
                and isinstance(beta_sum, np.ndarray) and beta_sum.dtype == np.float64):
            # the shipped rules: all of the below in one compiled call; a change below must go into
            # _select_kernel too (tests/tracking/test_speedt_exact.py compares the two)
            return _select_kernel(points_m.array, points_m.bounds, *points_m._pose(),
                                  np.ascontiguousarray(mean_p_dynamic, dtype=np.float64),
                                  np.zeros(0, dtype=bool) if dynamic is None else np.asarray(dynamic, dtype=bool),
                                  dynamic is not None, beta_sum, n_points,
                                  np.ascontiguousarray(track_pos_m, dtype=np.float64),
                                  np.ascontiguousarray(track_extent_m, dtype=np.float64), float(self.min_p_dynamic),
                                  float(self.explained_beta), float(self.exclusion_m), float(self.exclusion_m) ** 2,
                                  int(self.min_points))
        cand = (mean_p_dynamic >= self.min_p_dynamic) & (beta_sum < self.explained_beta)
        is_dyn = mean_p_dynamic >= self.min_p_dynamic
        if dynamic is not None:  # the tracker's segment rule (mean or k-th largest P), if given
            cand |= np.asarray(dynamic, dtype=bool) & (beta_sum < self.explained_beta)
            is_dyn = is_dyn | np.asarray(dynamic, dtype=bool)
        cand &= n_points > 0
        peel_idx = np.zeros(0, dtype=np.int64)
        if peeled is not None and peel_m > 0:
            peeled = np.asarray(peeled, dtype=bool)
            cand &= ~peeled
            pc = peeled & is_dyn & (n_points > 0)
            if taken is not None:
                pc &= ~np.asarray(taken, dtype=bool)
            peel_idx = np.flatnonzero(pc)
            if peel_idx.size and track_pos_m.shape[0]:
                d2c = ((centroids_m[peel_idx][:, None, :] - track_pos_m[None]) ** 2).sum(-1)  # (K, T)
                ok = ~np.any(d2c < peel_m ** 2, axis=1)
                big = ~np.asarray(track_small, dtype=bool) if track_small is not None else np.ones(
                    track_pos_m.shape[0], dtype=bool)
                if big.any():
                    rb = (self.exclusion_m + track_extent_m[big]) ** 2
                    ok &= np.array([not np.any(((points_m[j][:, None, :] - track_pos_m[big][None]) ** 2).sum(-1)
                                               < rb[None]) for j in peel_idx])  # a handful per scan
                peel_idx = peel_idx[ok]
        centre = self.centre_exclusion_m > 0 and taken is not None and track_updated is not None
        if centre:
            cand &= ~np.asarray(taken, dtype=bool)
        idx = np.flatnonzero(cand)
        if idx.size == 0 and peel_idx.size == 0:
            return idx
        if track_pos_m.shape[0] and idx.size:
            radius = self.exclusion_m + track_extent_m
            if centre:
                small = np.asarray(track_updated, dtype=bool) & (track_extent_m <= self.centre_max_extent_m)
                d2c = ((centroids_m[idx][:, None, :] - track_pos_m[None]) ** 2).sum(-1)  # (K, T)
                by_centre = np.any(small[None] & (d2c < self.centre_exclusion_m ** 2), axis=1)
                if self.centre_max_cos < 1.0 and track_vel_mps is not None and small.any():
                    by_centre |= self._along(centroids_m[idx], track_pos_m, track_vel_mps, radius, small,
                                             idx, points_m)
                by_returns = track_pos_m[~small]
                radius = radius[~small]
            else:
                by_centre = np.zeros(idx.size, dtype=bool)
                by_returns = track_pos_m
            if fast:
                keep = ~by_centre & ~points_m.near(idx, by_returns, radius ** 2)
            else:
                keep = np.array([
                    not by_centre[k] and not np.any(((points_m[j][:, None, :] - by_returns[None]) ** 2).sum(-1)
                                                    < radius[None] ** 2)
                    for k, j in enumerate(idx)])  # a handful of candidates per scan
            idx = idx[keep]
        idx = np.concatenate([idx, peel_idx]).astype(np.int64)
        if idx.size == 0:
            return idx
        idx = idx[np.argsort(-n_points[idx], kind="stable")]
        if fast:
            accepted_a, support_a = points_m.accept(idx, n_points, self.exclusion_m ** 2)
            return np.sort(accepted_a[support_a >= self.min_points])
        accepted: list[int] = []
        support: list[int] = []
        for j in idx:  # a handful of candidates per scan
            pj = points_m[j]
            for a_i, a in enumerate(accepted):
                if ((pj[:, None, :] - points_m[a][None]) ** 2).sum(-1).min() < self.exclusion_m ** 2:
                    support[a_i] += int(n_points[j])  # the second leg counts for the first
                    break
            else:
                accepted.append(int(j))
                support.append(int(n_points[j]))
        ok = np.array(support) >= self.min_points
        return np.sort(np.array(accepted, dtype=np.int64)[ok])

    def _along(self, cand_m: np.ndarray, track_pos_m: np.ndarray, track_vel_mps: np.ndarray, radius_m: np.ndarray,
               small: np.ndarray, idx: np.ndarray, points_m) -> np.ndarray:
        """(K,) the candidates ``idx`` (centroids ``cand_m``) that the return rule of a small moving
        track excludes because they lie along its way (``centre_max_cos``): one of their returns
        within ``radius_m`` of the mean of such a track whose velocity makes |cos| above
        ``centre_max_cos`` with the offset to the candidate's centroid."""
        v = np.asarray(track_vel_mps, dtype=np.float64)
        sp = np.hypot(v[:, 0], v[:, 1])
        off = cand_m[:, None, :] - track_pos_m[None]  # (K, T, 2)
        dist = np.hypot(off[..., 0], off[..., 1])
        dot = np.abs(off[..., 0] * v[None, :, 0] + off[..., 1] * v[None, :, 1])
        along = (small & (sp >= self.centre_dir_min_speed_mps))[None] & (dot > self.centre_max_cos * dist * sp[None])
        out = np.zeros(idx.size, dtype=bool)
        for k in np.flatnonzero(along.any(axis=1)):  # a handful of candidates per scan
            t = np.flatnonzero(along[k])
            d2 = ((points_m[int(idx[k])][:, None, :] - track_pos_m[t][None]) ** 2).sum(-1)
            out[k] = bool(np.any(d2 < radius_m[t][None] ** 2))
        return out

    def particles(self, centroids_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(N, P, 5) initial particles for N new tracks at (N, 2) centroids (odom)."""
        n, p = centroids_m.shape[0], self.n_particles
        out = np.zeros((n, p, STATE_DIM))
        out[..., :2] = centroids_m[:, None, :] + self.position_sigma_m * rng.standard_normal((n, p, 2))
        radius = np.where(np.arange(p) % 2 == 0, self.speed_slow_mps, self.speed_max_mps)
        out[..., 3] = radius[None, :] * np.sqrt(rng.random((n, p)))
        out[..., 2] = rng.uniform(-np.pi, np.pi, (n, p))
        return out
