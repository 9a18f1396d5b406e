"""Track deletion (:meth:`trackstamp.tracking.tracker.Tracker.step`, steps 1 and 6).

:class:`PersistencyDeleter` decides which tracks end: unobserved too long, never persistent, no
longer persistent, duplicating or shadowed by an older track. Its rules (b)-(e) run as compiled
kernels (``_rules_kernel``), the numpy code kept as the reference.

Session 11 (helper PERS, ``tests/tracking/pers_breakdown.py``, tracker seed 0, 8 held-out logs): of
the 104 tracks of moving objects that did not end persistent, 71 had too few Redetected scans
(median share 0.25 against 0.74-0.86 for those that did; segments of median 2 returns whose mean
P(dynamic) reached 0.6 in 27 % of their scans, the speed gate failing in 6 %: the motion detector's
misses, not the HMM); 55 of those ended by rule (b) at ``min_age_static_s`` (1.56 s), often
restarting on the same walker. Not landed: ``delete_min_age_static_s`` 3 s, tracker replay seeds
0-3, tuning logs: moving tracks ending persistent 0.814 -> 0.838 but static clutter 0.034 ->
0.049 and MOTA 0.709 -> 0.701 (false positives 291 -> 433 per log).

Session 12 (helper WALK), on the session-12 motion detector's recorded input (``MotionConfig``
range_sigma_fraction 0.003, free_margin_m 0.2) and the 08:50 working tree's tracker, seeds 0-3,
tuning logs: ``delete_min_age_static_s`` 3 s MOTA 0.720 -> 0.721, IDF1 0.724 -> 0.715, moving
tracks ending persistent 0.789 -> 0.832, static clutter 0.029 -> 0.031: not landed. A walker-like
chain as a reason for the long age: ``chains.MotionChains``'s docstring (not landed).

Session 20 (helper FAR11, issue 4: far walkers ended by rule (b) at 1.56 s, TRK10), tracker replay
``replay_seeds.py``, tuning logs (campus 12/77/31, crowded 5/12), with ``travel_min_m`` 1.5 m; the
baseline seeds 0-3 / 4-7: MOTA 0.732 / 0.731, IDF1 0.732 / 0.728, false positives a log 288 / 300,
moving persistent 0.825 / 0.829, static clutter 0.021 / 0.024. Tried, not landed (commit ``tracker.
leave_exempt_m`` on branch s20-far11, then reverted):
- Rule (b) exemption: a never-persistent track whose updating centroids got ``leave_exempt_m`` from
  its first one gets ``min_age_s`` (8 s) instead of ``min_age_static_s`` (the deleter's speed lifted
  to ``static_speed_mps``). 1.5 m, seeds 0-3: MOTA 0.732, IDF1 0.730, false positives 310, moving
  persistent 0.838, clutter 0.022; seeds 4-7: 0.728, 0.721, 275, 0.829, 0.026 (no gain: kept alive,
  the walker is still Redetected in ~29 % of its updates and the HMM does not lift it); 1.0 m /
  2.0 m seeds 0-3: MOTA 0.733 / 0.732, moving persistent 0.846 / 0.831, clutter 0.026 / 0.027.
  Why it lifted so few (crowded 5, seed 0, the 53 tracks deleted at 1.5-1.7 s): their travel
  median 1.25 m (10 % under 0.36 m, 25 % over 4.85 m: jumps, not walks), 25 of them with an
  extent over ``min_age_max_extent_m`` (the extent cap, not the speed, gave them 1.56 s), one
  lifted. Lifting the extent cap too (rule (b)'s extent 0 for those tracks, rule (d)'s kept),
  seeds 0-3: MOTA 0.725, IDF1 0.721, false positives 346, moving persistent 0.858, clutter 0.027;
  and only for tracks whose travel is at most 2.5 m/s over their updates' span (no jumpers):
  seeds 0-3 MOTA 0.729, IDF1 0.725, false positives 296, moving persistent 0.851, clutter 0.021;
  seeds 4-7 0.725, 0.723, 380, 0.849, 0.030. Moving persistent +0.02-0.03 for MOTA -0.003 /
  -0.006 and clutter +0.000 / +0.006: the trade again (the lift only up to an age of 3 s, seeds
  0-3: MOTA 0.727, IDF1 0.722, false positives 323, moving persistent 0.836, clutter 0.025); not landed (the patch on d5585aa:
  /tmp/FAR11/exempt_extent_vmax_on_d5585aa.diff, session 20).
- With it, track-level Redetected evidence (a young never-persistent track updated by a small
  segment at least ``leave_exempt_m`` from its first centroid, at a net speed over its age of at
  least v): 1.5 m, 0.6 m/s, any age: MOTA 0.566, clutter 0.240, false positives 1840, moving
  persistent 0.885; + age <= 3 s, never established, 0.8 m/s: 0.605 / 0.219; + the first place seen
  empty (``chains.vacated``) and still leaving (distance >= 0.8 of the farthest): 0.696 / 0.079
  (false positives 629, moving persistent 0.849); 2.0 m at 1.0 m/s: 0.696 / 0.082; + no
  established track within 1.5 m: 0.700 / 0.072; + a return seen beyond the first place on its
  bearing (observed free, not unobserved: most of the leak was first places out of view): 0.721 /
  0.041, false positives 409, moving persistent 0.835 (seeds 0-3). The evidence that lifts far
  walkers lifts as much scenery, as session 7's displacement from the first centroid did
  (``TrackerConfig.redetect_displacement_m``).

Session 23 (helper EXT14, issue 4; FAR13's finding: far walkers' tracks updated by a measurement
that joins the walkers of a far group get an extent of 1.1-2.8 m, so the short age). The extent rule
(b) reads is the tracker's ``_extent``, ``max(0.95 * extent, radius of the updating measurement)``
(``_after_update_kernel``): one large measurement keeps it over ``min_age_max_extent_m`` for ~7-17
updates, and a never-persistent track older than ``min_age_static_s`` with low P is cut at the
first such scan. Tried, not landed (patch on c1bf1f3: /tmp/EXT14/small_share_on_c1bf1f3.diff): a
count of each track's updates by measurements of radius <= ``min_age_max_extent_m`` (birth
included), rule (b) reading ``min(extent, cap)`` for tracks with at least a share q of such updates
(q 0.5: the median radius; q 0.01: ~the running minimum). Tracker replays (``replay_seeds.py``
jobs, 5 tuning logs), baseline seeds 0-3 / 4-7 MOTA 0.775 / 0.775, IDF1 0.752 / 0.746, false
positives 318 / 341, moving persistent 0.825 / 0.829, clutter 0.021 / 0.024; paired per-seed
differences: q 0.5 seeds 0-3 MOTA +0.001 (sd 0.008), IDF1 -0.008 (sd 0.006), false positives +10,
moving persistent +0.017 (sd 0.019), clutter +0.001; seeds 4-7 MOTA -0.005, IDF1 -0.009, false
positives -21, moving persistent -0.001, clutter 0.000. q 0.3 / 0.8 / 0.01 (seeds 0-3): MOTA -0.004
/ -0.007 / -0.007, IDF1 -0.006 / -0.006 / -0.009, moving persistent +0.013 / +0.009 / +0.012. q 0.5
with the duplicate rule (d) also reading the capped extent: as q 0.5 (false positives +1). q 0.5
only for tracks of at most 2.5 m/s (cars excluded: the IDF1 loss came from them), seeds 0-7: MOTA
-0.000, IDF1 -0.001, moving persistent -0.003 (sd 0.021). Why nothing moves (seed 0, q 0.5, the 5
logs): the rule kept 148 tracks past a step where the current extent would have cut them, 4 of
them ending persistent; of the 65 at walker speeds (median 1.4 m/s, extent 1.2 m, age 1.60 s), 2:
P was 0.0046 (median) when they were kept, its maximum over the track's life median 0.03, and they
ended a median 0.37 s later all the same (``/tmp/EXT14/lift.py``). The cut does not keep those walkers from persistency; the floor of P does (a re-born track
starts again at the birth P): the evidence (Redetected), not the age.

Session 24 (helper DUP14, issue 4: ``fp_decompose.py``'s ``dup`` rows, a second persistent track on
one object). Why rule (d) does not remove them: at tracker seed 0 on the 5 tuning logs it ends 16
tracks in all, 5 of them beyond ``duplicate_m`` by the extents' radius (2 of those on another
walker: the inflated extents FAR13 noticed matter little); the long-lived same-object pairs are cars
seen as two segments whose tracks move together (campus 77: a 4.1 m car's rear corners, means 1.5 m
apart, velocities 0.4 m/s apart, extents 0.08 / 0.13 m, 81 dup rows; crowded 5: a 4.7 m car's front
3.4 m from its track's mean, 89 rows; buses' two halves 6.9-8.1 m apart, velocities 3.6-5.5 m/s
apart), so the radius stays 0.5 m. Tried, not landed (patch on d0f3416:
/tmp/DUP14/all_options_on_d0f3416.diff), tracker replays (``handover_replay.py``), tuning logs,
baseline seeds 0-3 MOTA 0.776, IDF1 0.789, false positives 318.5, moving persistent 0.814, clutter
0.020: a radius ``duplicate_fast_m`` 3 m for two tracks both at least 2 m/s fast: MOTA 0.777, IDF1
0.785, false positives 285, moving persistent 0.792 (the car's other end, still unexplained, starts a
track again: campus 77 seed 0, four tracks on one car each ended young); with the older partner
excluding births within 3 m for 2 s after such an end: MOTA 0.772, moving persistent 0.803 (crowded 5:
established walkers' tracks estimated at 2-4.8 m/s ended as other walkers' duplicates); + one of the
two at least 0.8 m in extent: MOTA 0.770, IDF1 0.779, moving persistent 0.802. Each changes the
tracker's path (paired per-seed sd 0.005-0.010 in MOTA). Also tried (branch s24-dup14): keeping the
second track but withholding its reports (within 4 m of an older established reporting track, both
>= 2 m/s, velocities within ``duplicate_speed_mps``): seeds 0-3 / 4-7 MOTA +0.0010 / +0.0010 (sd
0.0005), false positives 318 -> 302 / 342 -> 325, IDF1 and persistency unchanged, validation 0.8148 ->
0.8147, labels in CV on 3201/3202 97.79 -> 97.67 (sd 0.35). Not landed: a hidden track beside a
shown one is a special case on top; the fix is joining a car's segments (shape evidence at birth).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def _unpersistent_kernel(stamp, t_start, p, ever, low_since, speed, extent, p_delete, need_long, need_short,
                         split_need, use_extent, max_extent, max_unpersistent, static_speed, use_moving,
                         max_unpersistent_moving, out):  # pragma: no cover - compiled
    """:meth:`PersistencyDeleter.unpersistent` per track, its numpy expressions element by element."""
    for i in range(p.shape[0]):
        low = p[i] < p_delete
        need = need_long
        if split_need:
            long = speed[i] >= static_speed
            if use_extent:
                long = long and extent[i] <= max_extent
            need = need_long if long else need_short
        never = low and not ever[i] and (stamp - t_start[i]) >= need
        low_for = stamp - low_since[i]
        stale = low and ever[i] and low_for > max_unpersistent
        if use_moving:
            stale = stale and (not speed[i] >= static_speed or low_for > max_unpersistent_moving)
        out[i] = never or stale


@njit(cache=True, error_model="numpy")
def _duplicates_kernel(pos, vel, ext, rank, duplicate_m, speed2, out, abreast_m=0.0, abreast_cos=1.0,
                       abreast_speed=0.0):  # pragma: no cover - compiled
    """:meth:`PersistencyDeleter.duplicates` over the (T, T) pairs without its (T, T) arrays:
    track i is a duplicate when an older one (lower ``rank``) lies within
    ``max(duplicate_m, min(ext_i, ext_j))`` and its velocity within ``sqrt(speed2)``; the numpy
    version's operations in its order (NaN extents: never close), so the same verdicts
    (``tests/tracking/test_speed2_exact.py``)."""
    t = pos.shape[0]
    for i in range(t):
        for j in range(t):
            if rank[i] > rank[j] and _duplicate_pair(pos, vel, ext, i, j, duplicate_m, speed2, abreast_m, abreast_cos,
                                                     abreast_speed):
                out[i] = True
                break


@njit(cache=True, error_model="numpy")
def _duplicate_pair(pos, vel, ext, i, j, duplicate_m, speed2, abreast_m, abreast_cos,
                    abreast_speed):  # pragma: no cover - compiled
    """Rule (d)'s test of track i against track j: means within ``max(duplicate_m, min(ext_i,
    ext_j))`` (NaN extents: never) and velocities within ``sqrt(speed2)``; with ``abreast_m > 0``
    not when their means lie ``abreast_m`` to ``duplicate_m`` apart abreast of their mean velocity
    (|cos| at most ``abreast_cos``, at least ``abreast_speed`` fast: two walkers of a group)."""
    ei, ej = ext[i], ext[j]
    if ei != ei or ej != ej:
        return False
    r = ei if ei < ej else ej
    if duplicate_m > r:
        r = duplicate_m
    dx, dy = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1]
    if not dx * dx + dy * dy < r * r:
        return False
    ux, uy = vel[i, 0] - vel[j, 0], vel[i, 1] - vel[j, 1]
    if not ux * ux + uy * uy < speed2:
        return False
    d2 = dx * dx + dy * dy
    if abreast_m > 0 and abreast_m * abreast_m <= d2 < duplicate_m * duplicate_m:  # (a car's sides stay)
        mx, my = 0.5 * (vel[i, 0] + vel[j, 0]), 0.5 * (vel[i, 1] + vel[j, 1])
        sp = np.hypot(mx, my)
        if sp >= abreast_speed and abs(dx * mx + dy * my) <= abreast_cos * np.hypot(dx, dy) * sp:
            return False
    return True


@njit(cache=True, error_model="numpy")
def _older(t_start, j, i):  # pragma: no cover - compiled
    """Track j sorts before track i in ``np.lexsort((np.arange(t), t_start))`` (NaN last)."""
    a, b = t_start[j], t_start[i]
    if a != a:
        return b != b and j < i
    if b != b or a < b:
        return True
    return a == b and j < i


@njit(cache=True, error_model="numpy")
def _rules_kernel(stamp, t_start, p, established, low_since, speed, extent, extent3, pos, vel, lost, p_delete,
                  need_long, need_short, split_need, use_extent, max_extent, max_unpersistent, static_speed,
                  use_moving, max_unpersistent_moving, duplicate_m, speed2, shadow2, out, abreast_m=0.0,
                  abreast_cos=1.0, abreast_speed=0.0):  # pragma: no cover
    """:meth:`PersistencyDeleter.rules` in one pass: rules (b)/(c) (``_unpersistent_kernel``), then
    among the tracks that are not ``lost`` rule (d) (``_duplicates_kernel``'s tests, older by the
    lexsort's order) and with ``shadow2 > 0`` rule (e) (:meth:`PersistencyDeleter.shadowed`'s)."""
    t = p.shape[0]
    _unpersistent_kernel(stamp, t_start, p, established, low_since, speed, extent, p_delete, need_long, need_short,
                         split_need, use_extent, max_extent, max_unpersistent, static_speed, use_moving,
                         max_unpersistent_moving, out)
    for i in range(t):
        if lost[i]:
            out[i] = False
            continue
        dup = False
        for j in range(t):
            if not lost[j] and _older(t_start, j, i) and _duplicate_pair(pos, vel, extent3, i, j, duplicate_m,
                                                                          speed2, abreast_m, abreast_cos,
                                                                          abreast_speed):
                dup = True
                break
        if dup:
            out[i] = True
        elif shadow2 > 0 and not established[i]:
            for j in range(t):
                if lost[j] or not established[j] or not t_start[j] < t_start[i]:
                    continue
                dx, dy = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1]
                if dx * dx + dy * dy < shadow2:
                    out[i] = True
                    break


class PersistencyDeleter:
    """Decides which tracks end.

    A track is deleted when (a) no segment updated it for more than ``max_missed_s``; or (b) it
    is at least ``min_age_s`` old (s since its first step; ``min_age_static_s`` when its
    estimated speed is below ``static_speed_mps`` or its extent above ``min_age_max_extent_m``:
    the long age is for walkers), never became persistent, and P(Persistent) fell below
    ``p_delete`` (a false detection of a static thing: it keeps being seen, never redetected as
    dynamic); or (c) it was persistent once (established) and P(Persistent) has stayed below
    ``p_delete`` for more than ``max_unpersistent_s`` (a moving object that became static: a
    short stop, e.g. a pedestrian waiting, keeps its track) -- with ``static_speed_mps > 0``
    this applies to tracks estimated slower than that, and a faster one (a car driving along its
    own length, whose returns the motion detector does not flag) gets
    ``max_unpersistent_moving_s``; or (d) it duplicates an older
    track (:meth:`duplicates`); or (e) with ``shadow_m > 0``, it was never persistent and lies
    within ``shadow_m`` of an older established track, whatever its velocity (:meth:`shadowed`).
    """

    def __init__(self, max_missed_s: float = 1.0, p_delete: float = 0.05, min_age_s: float = 1.56,
                 max_unpersistent_s: float = 1.0, duplicate_m: float = 0.5,
                 duplicate_speed_mps: float = 1.0, static_speed_mps: float = 0.0,
                 max_unpersistent_moving_s: float = 5.0, shadow_m: float = 0.0,
                 min_age_static_s: float | None = None, min_age_max_extent_m: float = np.inf,
                 duplicate_abreast_m: float = 0.0, duplicate_abreast_max_cos: float = 0.7,
                 duplicate_abreast_min_speed_mps: float = 0.5) -> None:
        self.max_missed_s = max_missed_s
        self.p_delete = p_delete
        self.max_unpersistent_s = max_unpersistent_s
        self.duplicate_m = duplicate_m
        self.duplicate_speed_mps = duplicate_speed_mps
        self.duplicate_abreast_m = duplicate_abreast_m  # > 0: walkers abreast this far apart are no duplicates
        self.duplicate_abreast_max_cos = duplicate_abreast_max_cos
        self.duplicate_abreast_min_speed_mps = duplicate_abreast_min_speed_mps
        self.static_speed_mps = static_speed_mps
        self.max_unpersistent_moving_s = max_unpersistent_moving_s
        self.min_age_s = min_age_s
        self.shadow_m = shadow_m
        self.min_age_static_s = min_age_s if min_age_static_s is None else min_age_static_s
        self.min_age_max_extent_m = min_age_max_extent_m

    def shadowed(self, pos_m: np.ndarray, t_start_s: np.ndarray, established: np.ndarray) -> np.ndarray:
        """(T,) bool: rule (e), a never-persistent track whose mean lies within ``shadow_m`` of
        an older established (once persistent) track's mean. Why: a walker's second leg, a
        car's far end, is a second dynamic segment next to the object's track; a track started
        on it has particles of any velocity, so rule (d)'s velocity test does not see it as a
        duplicate until it has converged, by which time it has often become persistent too.
        ``shadow_m <= 0``: never."""
        t = pos_m.shape[0]
        if t < 2 or self.shadow_m <= 0:
            return np.zeros(t, dtype=bool)
        est = np.asarray(established, dtype=bool)
        close = ((pos_m[:, None] - pos_m[None]) ** 2).sum(-1) < self.shadow_m ** 2
        older = np.asarray(t_start_s)[None, :] < np.asarray(t_start_s)[:, None]
        return ~est & np.any(close & older & est[None, :], axis=1)

    def duplicates(self, pos_m: np.ndarray, vel_mps: np.ndarray, t_start_s: np.ndarray,
                   extent_m: np.ndarray | None = None) -> np.ndarray:
        """(T,) bool: rule (d), the younger of two tracks that have coalesced onto one object:
        mean positions within ``max(duplicate_m, min(extent_i, extent_j))`` (two tracks on one
        car's two sides are a car's half-length apart) and velocities within
        ``duplicate_speed_mps``; with ``duplicate_abreast_m > 0`` not two whose means lie
        ``duplicate_abreast_m`` to ``duplicate_m`` apart abreast of their mean velocity (|cos| at most
        ``duplicate_abreast_max_cos``, at least ``duplicate_abreast_min_speed_mps`` fast): two walkers
        of a group 0.55 m abreast, not one walker tracked twice (session 22, config.py's figures)."""
        t = pos_m.shape[0]
        if t < 2:
            return np.zeros(t, dtype=bool)
        ext = np.zeros(t) if extent_m is None else np.asarray(extent_m, dtype=np.float64)
        order = np.lexsort((np.arange(t), t_start_s))  # older first
        rank = np.empty(t, dtype=np.int64)
        rank[order] = np.arange(t)
        out = np.zeros(t, dtype=bool)
        _duplicates_kernel(np.ascontiguousarray(pos_m, dtype=np.float64),
                           np.ascontiguousarray(vel_mps, dtype=np.float64), np.ascontiguousarray(ext), rank,
                           float(self.duplicate_m), float(self.duplicate_speed_mps) ** 2, out,
                           float(self.duplicate_abreast_m), float(self.duplicate_abreast_max_cos),
                           float(self.duplicate_abreast_min_speed_mps))
        return out

    def rules(self, stamp_s: float, t_start_s: np.ndarray, p_persistent: np.ndarray, established: np.ndarray,
              low_since_s: np.ndarray, speed_mps: np.ndarray, extent_m: np.ndarray, pos_m: np.ndarray,
              vel_mps: np.ndarray, lost: np.ndarray) -> np.ndarray:
        """(T,) bool: the tracks that end by rules (b)-(e) at a step, as the tracker asks for them:
        :meth:`unpersistent` (``extent_m`` the tracks' extents), then among the tracks that are
        not ``lost`` :meth:`duplicates` (extents capped at 3 m) and :meth:`shadowed`. One compiled
        call (``_rules_kernel``; its reference :meth:`rules_reference`, the three methods: a change
        to them must go into the kernel too, ``tests/tracking/test_speedt_exact.py`` compares)."""
        t = p_persistent.shape[0]
        out = np.empty(t, dtype=bool)
        _rules_kernel(float(stamp_s), t_start_s, p_persistent, established, low_since_s, speed_mps, extent_m,
                      np.minimum(extent_m, 3.0), pos_m, vel_mps, lost, float(self.p_delete), float(self.min_age_s),
                      float(self.min_age_static_s), self.min_age_static_s != self.min_age_s,
                      bool(np.isfinite(self.min_age_max_extent_m)), float(self.min_age_max_extent_m),
                      float(self.max_unpersistent_s), float(self.static_speed_mps), self.static_speed_mps > 0,
                      float(self.max_unpersistent_moving_s), float(self.duplicate_m),
                      float(self.duplicate_speed_mps) ** 2, float(self.shadow_m) ** 2 if self.shadow_m > 0 else 0.0,
                      out, float(self.duplicate_abreast_m), float(self.duplicate_abreast_max_cos),
                      float(self.duplicate_abreast_min_speed_mps))
        return out

    def rules_reference(self, stamp_s: float, t_start_s: np.ndarray, p_persistent: np.ndarray,
                        established: np.ndarray, low_since_s: np.ndarray, speed_mps: np.ndarray,
                        extent_m: np.ndarray, pos_m: np.ndarray, vel_mps: np.ndarray,
                        lost: np.ndarray) -> np.ndarray:
        """:meth:`rules` by the three methods, as the tracker called them before session 9."""
        gone = self.unpersistent(stamp_s, t_start_s, p_persistent, established, low_since_s, speed_mps, extent_m)
        act = ~lost  # a lost track ends by rule (a) only, or is revived, and shadows none
        gone &= act
        sel = act if lost.any() else slice(None)  # no lost track (always without revive_s): no row copies
        gone[sel] |= self.duplicates(pos_m[sel], vel_mps[sel], t_start_s[sel], np.minimum(extent_m[sel], 3.0))
        gone[sel] |= self.shadowed(pos_m[sel], t_start_s[sel], established[sel])
        return gone

    def missed(self, stamp_s: float, t_last_update_s: np.ndarray) -> np.ndarray:
        """(T,) bool: rule (a)."""
        return (stamp_s - t_last_update_s) > self.max_missed_s

    def unpersistent(self, stamp_s: float, t_start_s: np.ndarray, p_persistent: np.ndarray,
                     ever_persistent: np.ndarray, low_since_s: np.ndarray,
                     speed_mps: np.ndarray | None = None, extent_m: np.ndarray | None = None) -> np.ndarray:
        """(T,) bool: rules (b) and (c). ``t_start_s`` (T,) the tracks' first stamps (rule (b)
        waits until a track is ``min_age_s`` old: time for the displacement evidence of Y_k to
        build up); ``low_since_s`` = stamp since which P has been below ``p_delete`` (NaN when
        it is not); ``speed_mps`` (T,) the tracks' estimated speeds; ``extent_m`` (T,) their extents:
        only tracks of at most ``min_age_max_extent_m`` get ``min_age_s`` (pedestrian-sized; a
        larger one goes at ``min_age_static_s``)."""
        arrays = [t_start_s, p_persistent, ever_persistent, low_since_s, speed_mps, extent_m]
        t = np.shape(p_persistent)[0] if np.ndim(p_persistent) == 1 else -1
        if t >= 0 and all(a is None or (isinstance(a, np.ndarray) and a.shape == (t,)) for a in arrays):
            split = speed_mps is not None and self.min_age_static_s != self.min_age_s
            f64 = [np.ascontiguousarray(a if a is not None else np.zeros(t), dtype=np.float64)
                   for a in (t_start_s, p_persistent, low_since_s, speed_mps, extent_m)]
            out = np.empty(t, dtype=bool)
            _unpersistent_kernel(float(stamp_s), f64[0], f64[1], np.ascontiguousarray(ever_persistent, dtype=bool),
                                 f64[2], f64[3], f64[4], float(self.p_delete), float(self.min_age_s),
                                 float(self.min_age_static_s), split,
                                 extent_m is not None and bool(np.isfinite(self.min_age_max_extent_m)),
                                 float(self.min_age_max_extent_m), float(self.max_unpersistent_s),
                                 float(self.static_speed_mps), speed_mps is not None and self.static_speed_mps > 0,
                                 float(self.max_unpersistent_moving_s), out)
            return out
        return self._unpersistent_numpy(stamp_s, t_start_s, p_persistent, ever_persistent, low_since_s,
                                        speed_mps, extent_m)

    def _unpersistent_numpy(self, stamp_s, t_start_s, p_persistent, ever_persistent, low_since_s,
                            speed_mps=None, extent_m=None) -> np.ndarray:
        """:meth:`unpersistent` as array work (other inputs than (T,) arrays; the reference of
        ``_unpersistent_kernel``)."""
        low = p_persistent < self.p_delete
        need = self.min_age_s
        if speed_mps is not None and self.min_age_static_s != self.min_age_s:
            # a track that does not move (clutter) goes at min_age_static_s; a moving-looking one
            # (a re-acquired walker flagged in half the scans) gets min_age_s to be redetected
            long = np.asarray(speed_mps) >= self.static_speed_mps
            if extent_m is not None and np.isfinite(self.min_age_max_extent_m):
                long &= np.asarray(extent_m) <= self.min_age_max_extent_m
            need = np.where(long, self.min_age_s, self.min_age_static_s)
        never = low & ~ever_persistent & ((stamp_s - np.asarray(t_start_s)) >= need)
        with np.errstate(invalid="ignore"):
            low_for = stamp_s - low_since_s
            stale = low & ever_persistent & (low_for > self.max_unpersistent_s)
            if speed_mps is not None and self.static_speed_mps > 0:
                # a track still moving keeps going (longer) on static-looking segments
                moving = np.asarray(speed_mps) >= self.static_speed_mps
                stale &= ~moving | (low_for > self.max_unpersistent_moving_s)
        return never | stale
