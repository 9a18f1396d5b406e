"""Multi-target tracker: sample-based JPDA over segments, with HMM persistency (paper §4.1.2).

Stone Soup style: the motion model, associator, initiator, deleter and persistency filter are
collaborators handed to :class:`Tracker`; :meth:`Tracker.from_config` builds the defaults.
All tracks' particles live in one (T, P, 5) array in the fixed odom frame, so prediction,
association and the HMM update run once per scan for every track together.

Per scan (``step``):

1. tracks unobserved for more than ``max_missed_s`` are dropped *before* anything else, so
   after a time gap tracks coast and are dropped, never jump onto far-away segments; with
   ``revive_s > 0`` an established (once persistent) one is *lost* instead, for ``revive_s``
   more: it takes no part in association, deletion rules (b)-(e) or the initiator's
   exclusions, and a segment that would start a new track within its revival gate revives it
   (:meth:`Tracker._revive`: a walker back from behind an occluder keeps its id and verdict);
2. every particle is predicted to the scan's stamp (a repeated stamp predicts nothing);
3. neighbouring segments are merged into measurements (:func:`group_segments`); with
   ``split_margin_m > 0`` a measurement that two or more tracks claim is split among them
   (:func:`split_claimed`); with ``peel_m > 0`` instead :func:`peel_claimed` also peels off the
   returns of a measurement too far from the pedestrian-sized track that claims it (a second
   walker abreast), as a measurement of its own that may start a track; their
   centroids (base_link) are mapped into odom with ``odom_T_base`` and associated
   (:class:`~trackstamp.tracking.association.SampleJPDA`);
4. a track is *updated* by its most probable segment j* = argmax_j beta_tj when
   beta_tj* >= ``assoc_min_beta``; it then emits a :class:`~trackstamp.records.TrackObservation`;
5. the HMM observation of every live track is Y_k = Redetected when it was updated by a
   *dynamic* segment (mean P(dynamic) >= ``redetect_p_dynamic``, or its ``redetect_kth``-th
   largest P(dynamic) >= ``redetect_kth_p_dynamic``: a car's long sides, moving along
   themselves, get static evidence and drag the mean down) *and* the track's estimated speed (norm of
   its particles' mean velocity, after this scan's update) is at least
   ``redetect_min_speed_mps``; NonRedetected otherwise (not updated, updated by a
   static-looking segment, or a track that does not move). Why the speed: the motion
   detector's false alarms on static things (thin poles beside dropouts, mixed pixels, range
   noise at 30+ m) repeat at random scans on the same spot, and a track on such a spot keeps a
   mean velocity near 0, whereas "persistent" means "a moving object"; a tracked thing that
   stops is NonRedetected, as its truth says. With ``redetect_displacement_m > 0`` an updated
   track is also Redetected when the updating segment's centroid lies at least that far from
   the track's centroid recorded ``redetect_window_s`` earlier and that earlier place is seen
   empty now (:func:`vacated`: no return near it, none in front of it): the motion detector's
   free-space test cannot see an object walking straight away from the laser, its returns fall
   where it stood a moment ago, and such a pedestrian is flagged in about half the scans, fewer
   than the > 61 % the paper's B needs. B and the HMM are unchanged, only the observation is
   completed. With ``chain_redetect_all`` (the shipped default) every track keeps a
   :class:`MotionChains` chain of the measurements that update it, and an update is also
   Redetected when that chain has moved steadily along a line over the chain window, its old
   place seen empty (a walker heading away from the laser; clutter jitters in place). The deleter's ``min_age_s`` keeps a never-persistent track that long before
   rule (b) can drop it, so that this evidence has time to come. The forward filter advances all tracks at once;
6. the deleter drops tracks (see :class:`PersistencyDeleter`);
7. new tracks start from segments with mean P(dynamic) >= ``min_p_dynamic`` (with
   ``init_rule_dynamic`` also those step 5's rule calls dynamic) and at least
   ``min_points`` returns that no track explains (sum_t beta_tj < ``explained_beta`` and no
   track mean within ``exclusion_m``, or with the initiator's ``centre_exclusion_m`` the
   centroid rule of :meth:`DynamicSegmentInitiator.select`); their first HMM observation is
   Redetected.

Compiled (session 9): a step is a handful of compiled calls, one per phase: the measurements'
values (``_scan_stats_kernel``), the association (``association._associate_kernel``), the best
segments with the tracks' means (``_best_segments_kernel``), the HMM step with its bookkeeping
(``_hmm_step_kernel``), the deleter's rules (``_rules_kernel``) and the initiator's shipped rules
(``_select_kernel``); the random draws stay numpy calls in their order. Each phase's previous code
is kept as a ``*_reference`` method (``Tracker._compiled = False``), equal bit for bit
(``tests/tracking/test_speedt_exact.py``; the replays of campus 12/31 and crowded 5, tracker seeds
0/1, give identical observation and track tables). Measured replaying the recorded tracker input
(the session-8 step and this one interleaved scan by scan in one process, CPU time, best of 4,
busy machine): campus 12 0.59 -> 0.39 ms per scan, crowded 5 0.70 -> 0.50. About half of what is
left is arithmetic (sampled): the prediction's normal draws (~15 %, 4 per particle) and its sin
and sincos per particle (~11 %), the association's likelihood exponentials (~10 %), the means'
sincos per particle (~8 %); the rest is the calls themselves, the chains', the records made.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from trackstamp.records import Pose2D, Segment, SegmentBatch, TrackObservation
from trackstamp.tracking.association import SampleJPDA
from trackstamp.tracking.association import _pairwise_sum as _assoc_pairwise_sum
from trackstamp.tracking.chains import MotionChains, vacated
from trackstamp.tracking.motion_model import (
    STATE_DIM,
    CoordinatedTurnModel,
    _weighted_mean_kernel,
    weighted_mean_state,
)
from trackstamp.tracking.persistency import HMMPersistency, forward_update_kernel

logger = logging.getLogger(__name__)

_HISTORY_SLOTS = 6
"""Centroids kept per track for the displacement part of Y_k (see ``Tracker._record``)."""


_NO_ROWS = np.zeros(0, dtype=np.int64)
_NO_ROWS.flags.writeable = False

_FAST_RECORDS = (not hasattr(TrackObservation, "__post_init__") and not hasattr(TrackObservation, "__slots__")
                 and TrackObservation.__dataclass_params__.frozen)


def _observation(stamp_s: float, track_id: int, segment: Segment, odom_T_base: Pose2D, speed_mps: float,
                 redetected: bool, persistency: float) -> TrackObservation:
    """A TrackObservation without the frozen dataclass's ``__init__`` (its fields set at once; it
    checks nothing: ~0.5 instead of ~2.5 us, ~5 a scan); the constructor if the record changes."""
    if not _FAST_RECORDS:
        return TrackObservation(stamp_s, track_id, segment, odom_T_base, speed_mps, redetected, persistency)
    obs = object.__new__(TrackObservation)
    obs.__dict__.update(stamp_s=stamp_s, track_id=track_id, segment=segment, odom_T_base=odom_T_base,
                        speed_mps=speed_mps, redetected=redetected, persistency=persistency)
    return obs


def group_batch(batch: SegmentBatch, group_m: float, lag: int = 1, lag_m: float | None = None) -> SegmentBatch:
    """Merge neighbouring segments into one measurement each: consecutive segments (ordered by
    their first beam) whose facing ends are closer than ``group_m`` join, transitively. With
    ``lag >= 2`` also segments up to ``lag`` places apart in that order join when any of their
    end returns (first or last of each) are closer than ``lag_m`` (default ``group_m``; a
    walker's legs are at most ~0.5 m apart) and every segment between
    them lies behind both (its nearest return farther from base_link than their farthest end
    return plus ``group_m``): a beam passing between a pedestrian's legs hits the background
    and makes a segment between the two legs, which then are not consecutive (and the second
    leg starts a second track); a thing in front of two others is not seen between them.

    Why: at the paper's 0.3 m segmentation a distant car seen at a grazing angle breaks into
    several segments and a pedestrian's legs into two; the tracker's one-measurement-per-target
    model needs one measurement per object. A merged measurement holds the union of the
    returns (segment after segment), so a TrackObservation still carries real returns. Empty
    segments are dropped. ``group_m <= 0`` only drops the empty ones. All array work: the
    segments are blocks of the batch's arrays, merging joins neighbouring blocks.
    """
    if lag >= 2 and group_m > 0:
        counts = batch.counts
        if counts.size and np.all(counts > 0) and counts.size < 2:
            return batch
        return _group_lagged(batch, group_m, lag, group_m if lag_m is None else lag_m)
    # the consecutive rule (also where the batch needs no merging: the kernel then keeps its bounds)
    out = np.empty(batch.bounds.size, dtype=np.int64)
    n_out = _group_bounds_kernel(batch.bounds, batch.beam_indices, batch.points_base_m, group_m > 0,
                                 float(group_m) ** 2, out)
    if n_out > 0:  # blocks already in first-beam order (the segmenter's): only the bounds change
        return SegmentBatch.trusted(batch.stamp_s, batch.points_base_m, batch.beam_indices, batch.p_dynamic,
                                    out[:n_out])
    counts = batch.counts
    if counts.size and np.all(counts > 0) and (group_m <= 0 or counts.size < 2):
        return batch
    return _group_numpy(batch, group_m)


def _group_numpy(batch: SegmentBatch, group_m: float) -> SegmentBatch:
    """:func:`group_batch`'s consecutive rule as array work: the blocks sorted by first beam
    (empty ones dropped), then joined (the path for blocks out of order, and the reference of
    ``_group_bounds_kernel``)."""
    counts = batch.counts
    first_row = batch.bounds[:-1]
    nonempty = counts > 0
    order = np.flatnonzero(nonempty)
    order = order[np.argsort(batch.beam_indices[first_row[order]], kind="stable")]
    pts, cnt = batch.points_base_m, counts[order]
    if not np.array_equal(order, np.arange(counts.size)):
        # reorder the blocks: rows of block order[k] in sequence
        starts = first_row[order]
        rows = np.repeat(starts - np.concatenate([[0], np.cumsum(cnt)[:-1]]), cnt) + np.arange(cnt.sum())
        pts, beams, pdyn = pts[rows], batch.beam_indices[rows], batch.p_dynamic[rows]
    else:
        beams, pdyn = batch.beam_indices, batch.p_dynamic
    bounds = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int64)
    if group_m > 0 and cnt.size >= 2:
        first, last = pts[bounds[:-1]], pts[bounds[1:] - 1]
        link = ((first[1:] - last[:-1]) ** 2).sum(-1) < group_m ** 2
        bounds = np.concatenate([[0], bounds[1:-1][~link], [bounds[-1]]])
    return SegmentBatch(batch.stamp_s, pts, beams, pdyn, bounds)


@njit(cache=True, error_model="numpy")
def _group_bounds_kernel(bounds, beams, pts, link, group_m2, out):  # pragma: no cover - compiled
    """:func:`group_batch`'s consecutive rule in one pass when the non-empty blocks are in
    first-beam order already (then its reordering keeps every row where it is): writes the
    merged bounds into ``out`` and returns their number, or 0 when the blocks are out of order
    (the numpy path sorts them). Empty blocks are dropped; with ``link`` consecutive blocks join
    when the first return of one lies closer than ``sqrt(group_m2)`` to the last of the one
    before (``dx * dx + dy * dy``, as the numpy sum of squares)."""
    out[0] = 0
    k = 0
    prev_last = -1
    prev_beam = 0
    for j in range(bounds.shape[0] - 1):
        a, b = bounds[j], bounds[j + 1]
        if a == b:
            continue
        if prev_last >= 0:
            if beams[a] < prev_beam:
                return 0
            dx = pts[a, 0] - pts[prev_last, 0]
            dy = pts[a, 1] - pts[prev_last, 1]
            if not (link and dx * dx + dy * dy < group_m2):
                k += 1
                out[k] = a
        prev_beam = beams[a]
        prev_last = b - 1
    if prev_last >= 0:
        k += 1
        out[k] = bounds[bounds.shape[0] - 1]
    return k + 1


def _group_lagged(batch: SegmentBatch, group_m: float, lag: int, lag_m: float) -> SegmentBatch:
    """:func:`group_batch` with ``lag >= 2``: links between segments up to ``lag`` places apart
    (by first beam), connected components, each component's returns segment after segment."""
    base = group_batch(batch, 0.0)  # non-empty, beam order
    m = len(base)
    if m < 2:
        return base
    pts, bounds = base.points_base_m, base.bounds
    ends = np.stack([pts[bounds[:-1]], pts[bounds[1:] - 1]], axis=1)  # (M, 2 ends, 2)
    end_far = np.hypot(ends[..., 0], ends[..., 1]).max(axis=1)  # (M,)
    near = np.minimum.reduceat(np.hypot(pts[:, 0], pts[:, 1]), bounds[:-1])  # (M,)
    between_near = np.full(m, np.inf)  # nearest range of the segments between j and j + k
    src, dst = [], []
    for k in range(1, min(lag, m - 1) + 1):  # a few lags, each all pairs at once
        a, b = ends[:-k], ends[k:]
        d2 = ((a[:, :, None, :] - b[:, None, :, :]) ** 2).sum(-1).reshape(m - k, 4)
        if k == 1:  # consecutive: facing ends, as without lag
            hit = d2[:, 2] < group_m ** 2  # last of j vs first of j + 1
        else:
            between_near = np.minimum(between_near[:m - k], near[k - 1:m - 1])
            behind = between_near > np.maximum(end_far[:-k], end_far[k:]) + group_m
            hit = (d2.min(axis=1) < lag_m ** 2) & behind
        i = np.flatnonzero(hit)
        src.append(i)
        dst.append(i + k)
    if sum(i.size for i in src[1:]) == 0:  # no link beyond neighbours: the consecutive rule
        return group_batch(base, group_m)
    src, dst = np.concatenate(src), np.concatenate(dst)
    graph = coo_matrix((np.ones(src.size), (src, dst)), shape=(m, m))
    _, label = connected_components(graph, directed=False)
    # components in order of their first segment; segments in beam order inside
    first_seg = np.full(label.max() + 1, m)
    np.minimum.at(first_seg, label, np.arange(m))
    order = np.lexsort((np.arange(m), first_seg[label]))
    cnt = base.counts[order]
    starts = bounds[:-1][order]
    rows = np.repeat(starts - np.concatenate([[0], np.cumsum(cnt)[:-1]]), cnt) + np.arange(cnt.sum())
    lab = label[order]
    new_b = np.concatenate([[0], np.cumsum(cnt)])
    cut = np.concatenate([[True], lab[1:] != lab[:-1]])
    out_bounds = np.concatenate([new_b[:-1][cut], [new_b[-1]]]).astype(np.int64)
    return SegmentBatch(batch.stamp_s, pts[rows], base.beam_indices[rows], base.p_dynamic[rows], out_bounds)


def split_claimed(batch: SegmentBatch, track_pos_base_m: np.ndarray, margin_m: float) -> SegmentBatch:
    """Split each measurement that two or more tracks claim among them: track t claims
    measurement j when one of j's returns lies within ``margin_m`` of its (predicted) mean
    position; the returns of a measurement claimed by several tracks are partitioned by their
    nearest claiming track, one sub-measurement per track that gets returns.

    Why: two pedestrians walking 0.55 m apart are one segment (0.3 m single linkage; the
    tracker's grouping joins them further), and one measurement can update one track only, so
    the second member's track starves. Its own returns keep each track on its own person.
    ``track_pos_base_m`` (T, 2) in base_link, like the batch. All array work: (T, N) distances.
    """
    t = track_pos_base_m.shape[0]
    m = len(batch)
    if t < 2 or m == 0:
        return batch
    pts = batch.points_base_m
    counts = batch.counts
    seg = np.repeat(np.arange(m), counts)
    d2 = ((track_pos_base_m[:, None, :] - pts[None]) ** 2).sum(-1)  # (T, N)
    claims = np.minimum.reduceat(d2, batch.bounds[:-1], axis=1) <= margin_m ** 2  # (T, M)
    multi = claims.sum(axis=0) >= 2
    if not multi.any():
        return batch
    d2 = np.where(claims[:, seg], d2, np.inf)
    owner = np.where(multi[seg], np.argmin(d2, axis=0), -1)
    key = seg * (t + 1) + owner + 1
    order = np.argsort(key, kind="stable")  # measurement after measurement, beam order inside
    key = key[order]
    starts = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
    bounds = np.concatenate([starts, [key.size]]).astype(np.int64)
    return SegmentBatch(batch.stamp_s, pts[order], batch.beam_indices[order], batch.p_dynamic[order], bounds)


def peel_claimed(batch: SegmentBatch, track_pos_base_m: np.ndarray, small: np.ndarray, peel_m: float,
                 claim_m: float = 0.0, min_points: int = 2) -> tuple[SegmentBatch, np.ndarray]:
    """Split measurements by the tracks that claim them and peel off what a small track cannot
    explain: (the new batch, (M',) bool: block is a peeled remainder).

    Track t claims measurement j when one of j's returns lies within ``max(peel_m, claim_m)``
    of its (predicted) mean; each return of a claimed measurement goes to its nearest claiming
    track, except that a return farther than ``peel_m`` from its nearest claiming track, when
    that track is ``small`` (T,) bool (a pedestrian: no return of a walker lies farther than
    ~0.35 m from its centre), is *remainder*. Remainder returns that are consecutive in the
    measurement (beam order) form one block each; a measurement with fewer than
    ``min_points`` remainder returns keeps them with their tracks. A measurement claimed by
    one track with no remainder is unchanged; one claimed by several is partitioned as by
    :func:`split_claimed`.

    Why: two walkers 0.55 m abreast (simulated groups; people walking together) are one
    segment (their inner legs are ~0.2 m apart, below the 0.3 m segmentation) and one
    measurement: the first walker's track takes it and explains it, so the second walker
    never gets a track. The remainder is a measurement of its own, which starts the second
    walker's track (the initiator's ``peeled`` rule) and then updates it.
    ``track_pos_base_m`` (T, 2) in base_link, like the batch. All array work: (T, N) distances.
    """
    t = track_pos_base_m.shape[0]
    m = len(batch)
    if t == 0 or m == 0:
        return batch, np.zeros(m, dtype=bool)
    pts = batch.points_base_m
    counts = batch.counts
    seg = np.repeat(np.arange(m), counts)
    d2 = ((track_pos_base_m[:, None, :] - pts[None]) ** 2).sum(-1)  # (T, N)
    claim = max(peel_m, claim_m)
    claims = np.minimum.reduceat(d2, batch.bounds[:-1], axis=1) <= claim ** 2  # (T, M)
    n_claims = claims.sum(axis=0)
    if not n_claims.any():
        return batch, np.zeros(m, dtype=bool)
    d2 = np.where(claims[:, seg], d2, np.inf)
    owner = np.argmin(d2, axis=0)  # (N,) nearest claiming track
    dmin = d2[owner, np.arange(pts.shape[0])]
    claimed = n_claims[seg] > 0
    rest = claimed & np.asarray(small, dtype=bool)[owner] & (dmin > peel_m ** 2)
    n_rest = np.bincount(seg[rest], minlength=m)
    rest &= n_rest[seg] >= min_points
    change = (n_claims >= 2) | (np.bincount(seg[rest], minlength=m) > 0)
    if not change.any():
        return batch, np.zeros(m, dtype=bool)
    # group of each return: 0 unchanged measurement, 1 + owner, or T + 1 + remainder run
    new_run = rest & ~np.concatenate([[False], rest[:-1] & (seg[1:] == seg[:-1])])
    run = np.cumsum(new_run) - 1
    group = np.where(change[seg], np.where(rest, t + 1 + run, owner + 1), 0)
    order = np.lexsort((np.arange(seg.size), group, seg))  # measurement, group, beam order inside
    sk, gk = seg[order], group[order]
    starts = np.flatnonzero(np.concatenate([[True], (sk[1:] != sk[:-1]) | (gk[1:] != gk[:-1])]))
    bounds = np.concatenate([starts, [sk.size]]).astype(np.int64)
    out = SegmentBatch(batch.stamp_s, pts[order], batch.beam_indices[order], batch.p_dynamic[order], bounds)
    return out, gk[starts] > t


def group_segments(segments: list[Segment], group_m: float, lag: int = 1) -> list[Segment]:
    """:func:`group_batch` on a list of Segments, as a list (``group_m <= 0``: unchanged)."""
    if group_m <= 0 or len(segments) < 2:
        return list(segments)
    stamp = segments[0].stamp_s
    return group_batch(SegmentBatch.from_segments(segments, stamp), group_m, lag).to_list()


@njit(cache=True, error_model="numpy")
def _pairwise_sum(a, lo, n):  # pragma: no cover - compiled
    """``a[lo:lo + n].sum()`` as numpy's add reduction sums (pairwise: 8 accumulators per block
    of at most 128, halves above), so the same value bit for bit."""
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        full = n - n % 8
        for i in range(lo + 8, lo + full, 8):
            r0 += a[i]
            r1 += a[i + 1]
            r2 += a[i + 2]
            r3 += a[i + 3]
            r4 += a[i + 4]
            r5 += a[i + 5]
            r6 += a[i + 6]
            r7 += a[i + 7]
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        for i in range(lo + full, lo + n):
            res += a[i]
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_sum(a, lo, n2) + _pairwise_sum(a, lo + n2, n - n2)

@njit(cache=True, error_model="numpy")
def _segment_stats_kernel(x, y, pdyn, bounds, cent, mean_pdyn, radius):  # pragma: no cover - compiled
    """:func:`segment_stats` per segment: first value plus the pairwise sum of the rest (as
    ``np.add.reduceat``), divided by the count; the radius a running ``np.maximum``."""
    for j in range(bounds.shape[0] - 1):
        a, b = bounds[j], bounds[j + 1]
        n = b - a
        cx = (x[a] + _pairwise_sum(x, a + 1, n - 1)) / n
        cy = (y[a] + _pairwise_sum(y, a + 1, n - 1)) / n
        cent[j, 0] = cx
        cent[j, 1] = cy
        mean_pdyn[j] = (pdyn[a] + _pairwise_sum(pdyn, a + 1, n - 1)) / n
        r = np.hypot(x[a] - cx, y[a] - cy)
        for i in range(a + 1, b):
            d = np.hypot(x[i] - cx, y[i] - cy)
            r = r if (r >= d or r != r) else d
        radius[j] = r


def segment_stats(points_m: np.ndarray, p_dynamic: np.ndarray, bounds: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per non-empty segment j (rows ``bounds[j]:bounds[j + 1]``): its centroid (M, 2), its mean
    P(dynamic) (M,) and its radius (M,), the distance of its farthest return from the centroid.
    One compiled pass; the values are those of the numpy reductions (``np.add.reduceat``,
    ``np.hypot``, ``np.maximum.reduceat``) bit for bit (``tests/tracking/test_speed2_exact.py``),
    which cost ~10 array passes per scan."""
    m = bounds.shape[0] - 1
    cent, mean_pdyn, radius = np.empty((m, 2)), np.empty(m), np.empty(m)
    pts = np.asarray(points_m, dtype=np.float64)
    _segment_stats_kernel(pts[:, 0], pts[:, 1], np.asarray(p_dynamic, dtype=np.float64),
                          np.asarray(bounds, dtype=np.int64), cent, mean_pdyn, radius)
    return cent, mean_pdyn, radius


def kth_largest_per_segment(values: np.ndarray, bounds: np.ndarray, k: int) -> np.ndarray:
    """(M,) the k-th largest of each segment's values (its smallest when it has fewer than k);
    segment j is ``values[bounds[j]:bounds[j + 1]]``, all non-empty. One lexsort, no loop."""
    counts = np.diff(bounds)
    seg = np.repeat(np.arange(counts.size), counts)
    order = np.lexsort((values, seg))  # by segment, ascending values inside
    pos = bounds[1:] - np.minimum(k, counts)
    return values[order][pos]


def kth_largest_at_least(values: np.ndarray, bounds: np.ndarray, k: int, threshold: float) -> np.ndarray:
    """(M,) bool: ``kth_largest_per_segment(values, bounds, k) >= threshold``, without sorting.

    With q_j = min(k, n_j): segment j's k-th largest (its smallest when n_j < k) is the q_j-th
    of its values in descending order, NaN sorting above every number (as the lexsort puts
    them); that value is a number >= threshold exactly when fewer than q_j values are NaN and
    at least q_j are NaN or >= threshold. Two counts per segment instead of a sort of the scan.
    """
    if (isinstance(values, np.ndarray) and values.dtype == np.float64 and values.ndim == 1
            and isinstance(bounds, np.ndarray) and bounds.dtype == np.int64):
        out = np.empty(bounds.size - 1, dtype=bool)
        if _kth_at_least_kernel(values, bounds, int(k), float(threshold), out):
            return out
    counts = np.diff(bounds)
    starts = bounds[:-1]
    q = np.minimum(k, counts)
    nan = np.isnan(values)
    high = (values >= threshold) | nan
    n_high = np.add.reduceat(high.astype(np.int64), starts)
    ok = n_high >= q
    if nan.any():
        ok &= np.add.reduceat(nan.astype(np.int64), starts) < q
    return ok


@njit(cache=True, error_model="numpy")
def _kth_at_least_kernel(values, bounds, k, threshold, out):  # pragma: no cover - compiled
    """:func:`kth_largest_at_least`'s two counts per segment in one pass; False (the numpy path)
    for an empty segment, whose ``np.add.reduceat`` count is its neighbour's value."""
    for j in range(bounds.shape[0] - 1):
        a, b = bounds[j], bounds[j + 1]
        if b <= a:
            return False
        out[j] = _kth_at_least_one(values, a, b, k, threshold)
    return True


@njit(cache=True, error_model="numpy")
def _kth_at_least_one(values, a, b, k, threshold):  # pragma: no cover - compiled
    """:func:`kth_largest_at_least` for the non-empty segment of rows ``a:b``: fewer than q =
    min(k, b - a) NaN values and at least q that are NaN or >= ``threshold``."""
    q = k if k < b - a else b - a
    n_high = 0
    n_nan = 0
    for i in range(a, b):
        v = values[i]
        if v != v:
            n_nan += 1
            n_high += 1
        elif v >= threshold:
            n_high += 1
    return n_high >= q and n_nan < q


@njit(cache=True, error_model="numpy")
def _scan_stats_kernel(pts, pdyn, bounds, c, s, x, y, p_dynamic, use_kth, kth, kth_p_dynamic):  # pragma: no cover
    """:meth:`Tracker.step`'s per-segment values in one call (session 9): ``segment_stats``, the
    centroids mapped into odom as :meth:`Pose2D.apply` maps them (``c * px - s * py + x``), the
    dynamic rule (mean P(dynamic) >= ``p_dynamic``, or with ``use_kth`` the k-th largest rule of
    ``_kth_at_least_kernel``, segments non-empty) and the counts: (centroids odom (M, 2), mean
    P(dynamic) (M,), radius (M,), dynamic (M,) bool, counts (M,))."""
    m = bounds.shape[0] - 1
    base = np.empty((m, 2))
    mean_pdyn = np.empty(m)
    radius = np.empty(m)
    _segment_stats_kernel(pts[:, 0], pts[:, 1], pdyn, bounds, base, mean_pdyn, radius)
    cent = np.empty((m, 2))
    dynamic = np.empty(m, dtype=np.bool_)
    counts = np.empty(m, dtype=np.int64)
    for j in range(m):
        px, py = base[j, 0], base[j, 1]
        cent[j, 0] = c * px - s * py + x
        cent[j, 1] = s * px + c * py + y
        counts[j] = bounds[j + 1] - bounds[j]
        dyn = mean_pdyn[j] >= p_dynamic
        if use_kth and not dyn:
            dyn = _kth_at_least_one(pdyn, bounds[j], bounds[j + 1], kth, kth_p_dynamic)
        dynamic[j] = dyn
    return cent, mean_pdyn, radius, dynamic, counts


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
def _after_update_kernel(stamp, min_age, p_delete, has_m, updated, radius_best, speed, p, t_start, n_steps,
                         t_last_step, p_max, low_since, t_last_update, n_scans, extent,
                         max_speed):  # pragma: no cover - compiled
    """:meth:`Tracker.step`'s bookkeeping after the HMM update, per track in place: the step
    count and stamps, the P maximum from ``min_age`` on, the stamp since which P is low, the
    updated tracks' counts, extents and maximum speeds; ``np.maximum`` as ``a if a >= b or a is
    NaN else b`` (NaN wins), so the values of the numpy expressions bit for bit."""
    for i in range(p.shape[0]):
        n_steps[i] += 1
        t_last_step[i] = stamp
        enough = (stamp - t_start[i]) >= min_age
        if enough:
            a, b = p_max[i], p[i]
            p_max[i] = a if (a >= b or a != a) else b
        if p[i] < p_delete:
            if low_since[i] != low_since[i]:
                low_since[i] = stamp
        else:
            low_since[i] = np.nan
        if updated[i]:
            t_last_update[i] = stamp
            n_scans[i] += 1
            if has_m:
                a, b = 0.95 * extent[i], radius_best[i]
                extent[i] = a if (a >= b or a != a) else b
            if enough:
                a, b = max_speed[i], speed[i]
                max_speed[i] = a if (a >= b or a != a) else b


@njit(cache=True, error_model="numpy")
def _best_segments_kernel(beta, particles, weights, dynamic, mean_pdyn, centroids, radius, min_beta, min_speed,
                          chain_min_p_dynamic):  # pragma: no cover - compiled
    """:meth:`Tracker.step` from the betas to the chains' test (session 9), for T >= 1 tracks: the
    column sums of ``beta`` (as ``beta.sum(axis=0)``: row after row, or for one column numpy's
    pairwise sum of it), each track's most probable segment (``np.argmax``: the first maximum, a
    NaN first), whether it updates the track, the segments taken, the tracks' means
    (``_weighted_mean_kernel``) and speeds (``np.hypot``), Y's dynamic part, the best segments'
    centroids and radii, and the tracks the chains' test may still make Redetected (before the
    chain look-up): (beta_sum, best, updated, taken, pos, vel, speed, redetected, z, radius_best,
    chain_test)."""
    t, m = beta.shape
    beta_sum = np.zeros(m)
    if m == 1:
        col = np.empty(t)
        for i in range(t):
            col[i] = beta[i, 0]
        beta_sum[0] = _assoc_pairwise_sum(col, t)
    elif m > 1:
        for j in range(m):
            beta_sum[j] = beta[0, j]
        for i in range(1, t):
            for j in range(m):
                beta_sum[j] = beta_sum[j] + beta[i, j]
    pos = np.empty((t, 2))
    vel = np.empty((t, 2))
    _weighted_mean_kernel(particles, weights, pos, vel)
    best = np.zeros(t, dtype=np.int64)
    updated = np.zeros(t, dtype=np.bool_)
    taken = np.zeros(m, dtype=np.bool_)
    speed = np.empty(t)
    redetected = np.zeros(t, dtype=np.bool_)
    chain_test = np.zeros(t, dtype=np.bool_)
    z = np.zeros((t, 2))
    radius_best = np.zeros(t)
    for i in range(t):
        speed[i] = np.hypot(vel[i, 0], vel[i, 1])
        k = 0
        top = 0.0
        if m:
            top = beta[i, 0]
            if top == top:
                for j in range(1, m):
                    v = beta[i, j]
                    if v != v:
                        k, top = j, v
                        break
                    if v > top:
                        k, top = j, v
        best[i] = k
        updated[i] = top >= min_beta
        if m:
            z[i, 0] = centroids[k, 0]
            z[i, 1] = centroids[k, 1]
            radius_best[i] = radius[k]
            if updated[i]:
                taken[k] = True
                redetected[i] = dynamic[k]
            chain_test[i] = (updated[i] and not redetected[i] and speed[i] >= min_speed
                             and mean_pdyn[k] >= chain_min_p_dynamic)
    return beta_sum, best, updated, taken, pos, vel, speed, redetected, z, radius_best, chain_test


@njit(cache=True, error_model="numpy")
def _hmm_step_kernel(stamp, min_speed, transition_matrix, observation_model, min_age, p_delete, threshold, has_m,
                     updated, radius_best, speed, redetected, p, t_start, n_steps, t_last_step, p_max, low_since,
                     t_last_update, n_scans, extent, max_speed, small_extent, small_speed):  # pragma: no cover
    """:meth:`Tracker.step` from Y to the deleter (session 9): Y's speed part (``redetected`` in
    place), the HMM update (``forward_update_kernel``), ``_after_update_kernel``'s bookkeeping, and
    per track what the deleter and the initiator read: (P(Persistent) (T,), established (T,),
    extent capped at 3 m as ``np.minimum`` (T,), :meth:`Tracker._small` (T,))."""
    t = p.shape[0]
    for i in range(t):
        redetected[i] = redetected[i] and speed[i] >= min_speed
    p_new = np.empty(t)
    forward_update_kernel(p, redetected, transition_matrix, observation_model, p_new)
    _after_update_kernel(stamp, min_age, p_delete, has_m, updated, radius_best, speed, p_new, t_start, n_steps,
                         t_last_step, p_max, low_since, t_last_update, n_scans, extent, max_speed)
    established = np.empty(t, dtype=np.bool_)
    extent3 = np.empty(t)
    small = np.empty(t, dtype=np.bool_)
    for i in range(t):
        established[i] = p_max[i] >= threshold
        e = extent[i]
        extent3[i] = e if (e <= 3.0 or e != e) else 3.0
        small[i] = e <= small_extent and speed[i] <= small_speed
    return p_new, established, extent3, small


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


@dataclass(frozen=True)
class TrackSummary:
    """One track, for ``tracks.parquet``.

    ``n_scans`` counts the scans where a segment updated the track, ``n_steps`` its HMM steps;
    ``persistency`` is the maximum of P(Persistent) over the HMM steps at which the track was at
    least the persistency's ``min_age_s`` old (stamp minus ``t_start_s``; the last value for a
    track whose last step came younger), ``persistent`` is ``persistency >= threshold`` for a
    track that reached that age. ``max_speed_mps`` is the largest estimated speed at an update
    from that age on (0 before).
    """

    track_id: int
    t_start_s: float
    t_end_s: float
    n_scans: int
    n_steps: int
    persistency: float
    persistent: bool
    max_speed_mps: float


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
                 centre_max_extent_m: float = 0.4) -> None:
        self.n_particles = n_particles
        self.centre_exclusion_m = centre_exclusion_m
        self.centre_max_extent_m = centre_max_extent_m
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
               peel_m: float = 0.0) -> np.ndarray:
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
        tracks keep the return rule (a car's far side, a track whose segment is not seen).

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

    def particles(self, centroids_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(N, P, 5) initial particles for N new tracks at (N, 2) centroids (odom)."""
        n, p = centroids_m.shape[0], self.n_particles
        out = np.zeros((n, p, STATE_DIM))
        out[..., :2] = centroids_m[:, None, :] + self.position_sigma_m * rng.standard_normal((n, p, 2))
        radius = np.where(np.arange(p) % 2 == 0, self.speed_slow_mps, self.speed_max_mps)
        out[..., 3] = radius[None, :] * np.sqrt(rng.random((n, p)))
        out[..., 2] = rng.uniform(-np.pi, np.pi, (n, p))
        return out


@njit(cache=True, error_model="numpy")
def _duplicates_kernel(pos, vel, ext, rank, duplicate_m, speed2, out):  # pragma: no cover - compiled
    """:meth:`PersistencyDeleter.duplicates` over the (T, T) pairs without its (T, T) arrays:
    track i is a duplicate when an older one (lower ``rank``) lies within
    ``max(duplicate_m, min(ext_i, ext_j))`` and its velocity within ``sqrt(speed2)``; the numpy
    version's operations in its order (NaN extents: never close), so the same verdicts
    (``tests/tracking/test_speed2_exact.py``)."""
    t = pos.shape[0]
    for i in range(t):
        for j in range(t):
            if rank[i] > rank[j] and _duplicate_pair(pos, vel, ext, i, j, duplicate_m, speed2):
                out[i] = True
                break


@njit(cache=True, error_model="numpy")
def _duplicate_pair(pos, vel, ext, i, j, duplicate_m, speed2):  # pragma: no cover - compiled
    """Rule (d)'s test of track i against track j: means within ``max(duplicate_m, min(ext_i,
    ext_j))`` (NaN extents: never) and velocities within ``sqrt(speed2)``."""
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
    return ux * ux + uy * uy < speed2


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
                  use_moving, max_unpersistent_moving, duplicate_m, speed2, shadow2, out):  # pragma: no cover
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
                                                                          speed2):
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
                 min_age_static_s: float | None = None, min_age_max_extent_m: float = np.inf) -> None:
        self.max_missed_s = max_missed_s
        self.p_delete = p_delete
        self.max_unpersistent_s = max_unpersistent_s
        self.duplicate_m = duplicate_m
        self.duplicate_speed_mps = duplicate_speed_mps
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
        ``duplicate_speed_mps``."""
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
                           float(self.duplicate_m), float(self.duplicate_speed_mps) ** 2, out)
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
                      out)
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


class Tracker:
    """Sample-based JPDA multi-target tracker with HMM persistency; see the module docstring.

    ``step(stamp_s, segments, odom_T_base)`` -> the TrackObservations of this scan.
    """

    _compiled = True
    """The step's phases as compiled calls (False: the numpy reference, for the exactness tests)."""

    def __init__(self, motion_model: CoordinatedTurnModel, associator: SampleJPDA,
                 initiator: DynamicSegmentInitiator, deleter: PersistencyDeleter,
                 persistency: HMMPersistency, assoc_min_beta: float = 0.3,
                 redetect_p_dynamic: float = 0.6, group_m: float = 0.8,
                 random_state: int | None = 0, redetect_min_speed_mps: float = 0.0,
                 redetect_kth: int = 3, redetect_kth_p_dynamic: float = 1.0,
                 redetect_displacement_m: float = 0.0, redetect_window_s: float = 1.0,
                 redetect_max_radius_m: float = np.inf, split_margin_m: float = 0.0,
                 split_min_scans: int = 5, redetect_vacated_m: float = 0.0, group_lag: int = 1,
                 group_lag_m: float = 0.8, init_rule_dynamic: bool = False, peel_m: float = 0.0,
                 peel_max_extent_m: float = 0.7, peel_max_speed_mps: float = 2.5,
                 peel_min_points: int = 2, revive_s: float = 0.0, revive_gate_m: float = 1.0,
                 revive_gate_mps: float = 0.5, chains: MotionChains | None = None,
                 chain_redetect_all: bool = False, chain_min_p_dynamic: float = 0.0,
                 chain_large_min_p_dynamic: float = 0.0) -> None:
        self.motion_model = motion_model
        self.associator = associator
        self.initiator = initiator
        self.deleter = deleter
        self.persistency = persistency
        self.assoc_min_beta = assoc_min_beta
        self.redetect_p_dynamic = redetect_p_dynamic
        self.redetect_min_speed_mps = redetect_min_speed_mps
        self.redetect_kth = redetect_kth
        self.redetect_kth_p_dynamic = redetect_kth_p_dynamic
        self.redetect_displacement_m = redetect_displacement_m
        self.redetect_window_s = redetect_window_s
        self.redetect_max_radius_m = redetect_max_radius_m
        self.split_margin_m = split_margin_m
        self.split_min_scans = split_min_scans
        self.redetect_vacated_m = redetect_vacated_m
        self.group_m = group_m
        self.group_lag = group_lag
        self.group_lag_m = group_lag_m
        self.init_rule_dynamic = init_rule_dynamic
        self.peel_m = peel_m
        self.peel_max_extent_m = peel_max_extent_m
        self.peel_max_speed_mps = peel_max_speed_mps
        self.peel_min_points = peel_min_points
        self.revive_s = revive_s
        self.revive_gate_m = revive_gate_m
        self.revive_gate_mps = revive_gate_mps
        self.chains = chains if chains is not None else MotionChains()
        self.chain_redetect_all = chain_redetect_all
        self.chain_min_p_dynamic = chain_min_p_dynamic
        self.chain_large_min_p_dynamic = chain_large_min_p_dynamic
        self.random_state = random_state
        self._rng = np.random.default_rng(random_state)
        self._next_id = 0
        self._last_stamp_s: float | None = None
        p = initiator.n_particles
        self._particles = np.zeros((0, p, STATE_DIM))
        self._weights = np.zeros((0, p))
        self._means: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        """(particles, weights, pos, vel) the means ``step`` last computed, of those particle
        arrays: ``state_estimates`` returns them while the arrays are the same objects."""
        self._ids = np.zeros(0, dtype=np.int64)
        self._t_start = np.zeros(0)
        self._t_last_update = np.zeros(0)
        self._t_last_step = np.zeros(0)
        self._n_scans = np.zeros(0, dtype=np.int64)
        self._n_steps = np.zeros(0, dtype=np.int64)
        self._p = np.zeros(0)
        self._p_max = np.zeros(0)
        self._low_since = np.zeros(0)
        self._lost = np.zeros(0, dtype=bool)  # established tracks missed too long, kept to be revived
        self._max_speed = np.zeros(0)
        self._extent = np.zeros(0)
        # measured centroids (odom) at updates, one slot per window / (slots - 2) at most
        self._hist_xy = np.zeros((0, _HISTORY_SLOTS, 2))
        self._hist_t = np.zeros((0, _HISTORY_SLOTS))
        self._finished: list[TrackSummary] = []
        self._n_popped = 0

    @classmethod
    def from_config(cls, cfg, persistency_cfg, transition_matrix: np.ndarray | None = None) -> Tracker:
        """Defaults from a ``TrackerConfig`` and ``PersistencyConfig``; ``transition_matrix``
        (2, 2) from the design profile (the placeholder default when None)."""
        motion = CoordinatedTurnModel(cfg.accel_sigma_mps2, cfg.turn_accel_sigma_radps2,
                                      cfg.position_sigma_mps, cfg.max_speed_mps, cfg.max_turn_rate_radps)
        assoc = SampleJPDA(cfg.p_detection, cfg.clutter_density_per_m2, cfg.measurement_sigma_m,
                           cfg.gate_m, cfg.gate_spread_factor, cfg.max_events, cfg.ess_fraction)
        init = DynamicSegmentInitiator(cfg.n_particles, cfg.init_p_dynamic, cfg.init_min_points,
                                       cfg.init_exclusion_m, cfg.init_explained_beta,
                                       cfg.init_position_sigma_m, cfg.init_speed_slow_mps,
                                       cfg.init_speed_max_mps, cfg.init_centre_exclusion_m,
                                       cfg.init_centre_max_extent_m)
        deleter = PersistencyDeleter(
            max_missed_s=cfg.max_missed_s, p_delete=cfg.delete_p_persistent,
            min_age_s=cfg.delete_min_age_s or persistency_cfg.min_age_s,
            min_age_static_s=cfg.delete_min_age_static_s or cfg.delete_min_age_s or persistency_cfg.min_age_s,
            min_age_max_extent_m=cfg.delete_min_age_max_extent_m,
            max_unpersistent_s=cfg.max_unpersistent_s, duplicate_m=cfg.duplicate_m,
            duplicate_speed_mps=cfg.duplicate_speed_mps, static_speed_mps=cfg.static_speed_mps,
            max_unpersistent_moving_s=cfg.max_unpersistent_moving_s, shadow_m=cfg.shadow_m)
        hmm = HMMPersistency.from_config(persistency_cfg, transition_matrix)
        chains = MotionChains(cfg.chain_window_s, cfg.chain_min_displacement_m, cfg.chain_line_tol_m,
                              cfg.chain_min_fill, cfg.chain_vacated_m, cfg.chain_max_radius_m,
                              large_max_radius_m=cfg.chain_large_max_radius_m,
                              outline_min_vacated=cfg.chain_outline_min_vacated)
        # by keyword: the options are many and of the same types, a shifted one would go unnoticed
        options = ("assoc_min_beta", "redetect_p_dynamic", "group_m", "random_state", "redetect_min_speed_mps",
                   "redetect_kth", "redetect_kth_p_dynamic", "redetect_displacement_m", "redetect_window_s",
                   "redetect_max_radius_m", "split_margin_m", "split_min_scans", "redetect_vacated_m",
                   "group_lag", "group_lag_m", "init_rule_dynamic", "peel_m", "peel_max_extent_m",
                   "peel_max_speed_mps", "peel_min_points", "revive_s", "revive_gate_m", "revive_gate_mps",
                   "chain_redetect_all", "chain_min_p_dynamic", "chain_large_min_p_dynamic")
        return cls(motion, assoc, init, deleter, hmm, chains=chains, **{k: getattr(cfg, k) for k in options})

    # --- state views -------------------------------------------------------------------------
    @property
    def n_tracks(self) -> int:
        return int(self._ids.size)

    @property
    def track_ids(self) -> np.ndarray:
        return self._ids.copy()

    def state_estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, 2) mean positions and (T, 2) mean velocities of the live tracks, odom frame
        (read-only after a step: the means the step computed, kept so that the front end does not
        compute them again)."""
        m = self._means
        if m is not None and m[0] is self._particles and m[1] is self._weights:
            return m[2], m[3]
        return weighted_mean_state(self._particles, self._weights)

    def _keep_means(self, pos: np.ndarray, vel: np.ndarray, revived_rows: np.ndarray) -> None:
        """Keep the end-of-step means for ``state_estimates``: ``pos``, ``vel`` of the tracks'
        first rows (computed after the association, deletions applied), with the revived rows and
        the new tracks' rows computed here (per row, so the values are those of a full
        ``weighted_mean_state`` bit for bit)."""
        n = self.n_tracks
        if pos.shape[0] == n and revived_rows.size == 0:  # no new or revived track (most scans)
            fresh = None
        else:
            fresh = np.zeros(n, dtype=bool)
            fresh[pos.shape[0]:] = True
            fresh[revived_rows] = True
        if fresh is not None and fresh.any():
            pos = np.concatenate([pos, np.empty((n - pos.shape[0], 2))])
            vel = np.concatenate([vel, np.empty((n - vel.shape[0], 2))])
            pos[fresh], vel[fresh] = weighted_mean_state(self._particles[fresh], self._weights[fresh])
        pos.flags.writeable = False
        vel.flags.writeable = False
        self._means = (self._particles, self._weights, pos, vel)

    @property
    def tracks(self) -> list[TrackSummary]:
        """Summaries of the live tracks (as they would be if they ended now)."""
        return [self._summary(i) for i in range(self.n_tracks)]

    def finished_tracks(self, include_live: bool = False) -> list[TrackSummary]:
        """Summaries of the ended tracks (and of the live ones with ``include_live``), by id."""
        out = list(self._finished) + (self.tracks if include_live else [])
        return sorted(out, key=lambda s: s.track_id)

    def pop_finished(self) -> list[TrackSummary]:
        """The tracks that ended since the last call, in the order they ended (a streaming
        consumer's view; ``finished_tracks`` still lists every ended track)."""
        out = self._finished[self._n_popped:]
        self._n_popped = len(self._finished)
        return out

    def finish(self) -> list[TrackSummary]:
        """End every live track (end of log); returns all summaries by id."""
        self._remove(np.ones(self.n_tracks, dtype=bool))
        return self.finished_tracks()

    def _summary(self, i: int) -> TrackSummary:
        steps = int(self._n_steps[i])
        enough = (self._t_last_step[i] - self._t_start[i]) >= self.persistency.min_age_s
        pers = float(self._p_max[i]) if enough else float(self._p[i])
        return TrackSummary(int(self._ids[i]), float(self._t_start[i]), float(self._t_last_update[i]),
                            int(self._n_scans[i]), steps, pers,
                            bool(enough and pers >= self.persistency.threshold), float(self._max_speed[i]))

    def _remove(self, mask: np.ndarray) -> None:
        for i in np.flatnonzero(mask):
            self._finished.append(self._summary(int(i)))
        keep = ~mask
        for name in ("_particles", "_weights", "_ids", "_t_start", "_t_last_update", "_t_last_step",
                     "_n_scans", "_n_steps", "_p", "_p_max", "_low_since", "_max_speed", "_extent",
                     "_hist_xy", "_hist_t", "_lost"):
            setattr(self, name, getattr(self, name)[keep])
        if self.chain_redetect_all:
            self.chains.release(self._ids)

    # --- the scan step -----------------------------------------------------------------------
    def step(self, stamp_s: float, segments: list[Segment] | SegmentBatch,
             odom_T_base: Pose2D) -> list[TrackObservation]:
        """Advance to ``stamp_s`` with this scan's segments (points in base_link) and the ego
        pose; returns one TrackObservation per track updated by a segment (new tracks too).
        Neighbouring segments are first merged into measurements (:func:`group_segments`);
        an observation's ``segment`` is the measurement that updated the track."""
        stamp_s = float(stamp_s)
        self._means = None
        if self._last_stamp_s is not None and stamp_s < self._last_stamp_s:
            logger.warning("stamp %.6f before previous %.6f: treated as repeated", stamp_s, self._last_stamp_s)
        dt = 0.0 if self._last_stamp_s is None else max(0.0, stamp_s - self._last_stamp_s)
        self._last_stamp_s = max(stamp_s, self._last_stamp_s or stamp_s)

        if self.chain_redetect_all:
            self.chains.tick(dt)
        # 1. drop tracks unobserved too long (before they could jump after a gap)
        if self._ids.size and (type(self.deleter).missed is not PersistencyDeleter.missed  # else: rule (a) for
                               or stamp_s - self._t_last_update.min() > self.deleter.max_missed_s):  # the oldest
            missed = self.deleter.missed(stamp_s, self._t_last_update)
            if self.revive_s > 0 and missed.any():
                # an established track missed too long is lost, not ended, for revive_s more
                established = self._p_max >= self.persistency.threshold
                self._lost |= missed & established
                missed &= ~established | (stamp_s - self._t_last_update > self.deleter.max_missed_s + self.revive_s)
            if missed.any():
                self._remove(missed)

        if not isinstance(segments, SegmentBatch):
            segments = SegmentBatch.from_segments(list(segments), stamp_s)
        batch = group_batch(segments, self.group_m, self.group_lag, self.group_lag_m)  # non-empty segments only
        peeled = None
        if self._ids.size:  # 2. predict (before the split, which needs the predicted means)
            self._particles = self.motion_model.predict(self._particles, dt, self._rng)
            if self.peel_m > 0 and len(batch):
                est = (self._n_scans >= self.split_min_scans) & ~self._lost
                pos, vel = self.state_estimates()
                batch, peeled = peel_claimed(batch, odom_T_base.inverse().apply(pos[est]),
                                             self._small(vel)[est], self.peel_m, self.split_margin_m,
                                             self.peel_min_points)
            elif self.split_margin_m > 0 and len(batch):
                est = (self._n_scans >= self.split_min_scans) & ~self._lost
                pos, _ = self.state_estimates()
                batch = split_claimed(batch, odom_T_base.inverse().apply(pos[est]), self.split_margin_m)
        m = len(batch)
        pts = batch.points_base_m
        centroids, mean_pdyn, radius, dynamic, counts = (self._segment_values if self._compiled
                                                         else self._segment_values_reference)(batch, odom_T_base)

        observations: list[TrackObservation] = []
        means = None  # the tracks' means after the association (pos, vel), for _keep_means
        revived_rows = _NO_ROWS
        t = self._ids.size
        if not t:
            beta_sum = np.zeros(m)
            taken = np.zeros(m, dtype=bool)  # segments that updated a track
            kept_updated = np.zeros(0, dtype=bool)
        else:
            # 3. associate
            beta = self._associate(centroids)
            # 4. the most probable segment per track
            beta_sum, best, updated, taken, pos, vel, speed, redetected, z, radius_best, chain_test = (
                self._best_segments if self._compiled else self._best_segments_reference)(
                beta, dynamic, mean_pdyn, centroids, radius)
            kept_updated = updated
            if m and self.redetect_displacement_m > 0:
                disp, ref = self._displacement(stamp_s, z)
                moved = updated & (disp >= self.redetect_displacement_m) & (radius_best <= self.redetect_max_radius_m)
                if self.redetect_vacated_m > 0 and moved.any():
                    k = np.flatnonzero(moved)
                    moved[k] = vacated(odom_T_base.inverse().apply(ref[k]), pts, self.redetect_vacated_m)
                redetected |= moved
                chain_test &= ~moved
                self._record(stamp_s, z, updated)
            if m and self.chain_redetect_all:
                rows = self.chains.follow(stamp_s, self._ids, updated, z, radius_best)
                if self.chains.large:  # car-sized measurements move by their outline, with their own P floor
                    self.chains.keep_outlines(stamp_s, np.where(updated, rows, -1), odom_T_base.apply(pts),
                                              batch.bounds, best)
                    chain_test = np.where(radius_best > self.chains.max_radius_m,
                                          updated & ~redetected & (speed >= self.redetect_min_speed_mps)
                                          & (mean_pdyn[best] >= self.chain_large_min_p_dynamic), chain_test)
                # the test only where it can change Y: not yet Redetected, fast enough
                k = np.flatnonzero(chain_test)
                if k.size:
                    k = k[rows[k] >= 0]
                    redetected[k[self.chains.moving(stamp_s, rows[k], pts, odom_T_base.inverse())]] = True
            # 5. HMM, all tracks at once (Y's speed part first)
            est, extent3, small = (self._hmm_step if self._compiled else self._hmm_step_reference)(
                stamp_s, m > 0, updated, radius_best, speed, redetected)
            ids_l, best_l, speed_l, red_l, p_l = (self._ids.tolist(), best.tolist(), speed.tolist(),
                                                  redetected.tolist(), self._p.tolist())
            for i in np.flatnonzero(updated).tolist():  # Python scalars (tolist), as int() / float() / bool() each
                observations.append(_observation(stamp_s, ids_l[i], batch.segment(best_l[i]), odom_T_base,
                                                 speed_l[i], red_l[i], p_l[i]))
            # 6. delete
            gone = (self.deleter.rules if self._compiled else self.deleter.rules_reference)(
                stamp_s, self._t_start, self._p, est, self._low_since, speed, self._extent, pos, vel, self._lost)
            if gone.any():
                self._remove(gone)
                keep = ~gone
                pos = pos[keep]  # the kept tracks' means (rows are independent)
                vel = vel[keep]
                kept_updated = updated[keep]
                extent3 = extent3[keep]
                small = small[keep]
            means = (pos, vel)

        # 7. initiate
        if m:
            if not t:
                pos, vel = np.zeros((0, 2)), np.zeros((0, 2))
                means = (pos, vel)
                extent3, small = np.zeros(0), np.zeros(0, dtype=bool)
            points_m = _Blocks(pts, batch.bounds, odom_T_base)
            lost = self._lost.any()
            act = ~self._lost if lost else slice(None)  # lost tracks neither explain nor exclude segments
            new = self.initiator.select(centroids, mean_pdyn, counts, beta_sum, pos[act], extent3[act], points_m,
                                        dynamic if self.init_rule_dynamic else None, taken, kept_updated[act],
                                        peeled, small[act], self.peel_m)
            if new.size and self._lost.any():
                new, revived = self._revive(stamp_s, new, centroids, pos)
                revived_rows = np.array([i for i, _ in revived], dtype=np.int64)
                for i, j in revived:
                    observations.append(TrackObservation(
                        stamp_s=stamp_s, track_id=int(self._ids[i]), segment=batch.segment(int(j)),
                        odom_T_base=odom_T_base, speed_mps=float(np.hypot(*vel[i])), redetected=True,
                        persistency=float(self._p[i])))
            if new.size:
                observations.extend(self._initiate(stamp_s, new, centroids, batch, odom_T_base))
                self._extent[-new.size:] = radius[new]
        if means is not None:
            self._keep_means(means[0], means[1], revived_rows)
        return observations

    # --- the step's phases: compiled, and the numpy reference (``_compiled = False``) ------------
    def _segment_values(self, batch: SegmentBatch, odom_T_base: Pose2D
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per measurement: centroid (odom), mean P(dynamic), radius, the dynamic rule, the count
        (one compiled call, ``_scan_stats_kernel``)."""
        c, s = np.cos(odom_T_base.yaw_rad), np.sin(odom_T_base.yaw_rad)  # as Pose2D.apply
        return _scan_stats_kernel(batch.points_base_m, batch.p_dynamic, batch.bounds, float(c), float(s),
                                  float(odom_T_base.x_m), float(odom_T_base.y_m), float(self.redetect_p_dynamic),
                                  self.redetect_kth_p_dynamic < 1.0, int(self.redetect_kth),
                                  float(self.redetect_kth_p_dynamic))

    def _segment_values_reference(self, batch: SegmentBatch, odom_T_base: Pose2D
                                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_segment_values` as the step computed them before session 9."""
        if len(batch):
            # centroids, mean P(dynamic), radius (farthest return from the centroid) per segment
            centroids_base, mean_pdyn, radius = segment_stats(batch.points_base_m, batch.p_dynamic, batch.bounds)
            centroids = odom_T_base.apply(centroids_base)
            dynamic = mean_pdyn >= self.redetect_p_dynamic
            if self.redetect_kth_p_dynamic < 1.0:
                dynamic |= kth_largest_at_least(batch.p_dynamic, batch.bounds, self.redetect_kth,
                                                self.redetect_kth_p_dynamic)
            return centroids, mean_pdyn, radius, dynamic, batch.counts
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool), batch.counts

    def _best_segments(self, beta: np.ndarray, dynamic: np.ndarray, mean_pdyn: np.ndarray, centroids: np.ndarray,
                       radius: np.ndarray) -> tuple:
        """From the betas: (beta_sum (M,), best (T,), updated (T,), taken (M,), pos (T, 2), vel
        (T, 2), speed (T,), Y's dynamic part (T,), the best segments' centroids (T, 2) and radii
        (T,), the tracks the chains' test may make Redetected (T,)); one compiled call
        (``_best_segments_kernel``)."""
        return _best_segments_kernel(np.ascontiguousarray(beta), self._particles, self._weights, dynamic, mean_pdyn,
                                     centroids, radius, float(self.assoc_min_beta),
                                     float(self.redetect_min_speed_mps), float(self.chain_min_p_dynamic))

    def _best_segments_reference(self, beta: np.ndarray, dynamic: np.ndarray, mean_pdyn: np.ndarray,
                                 centroids: np.ndarray, radius: np.ndarray) -> tuple:
        """:meth:`_best_segments` as the step computed them before session 9."""
        t, m = beta.shape
        beta_sum = beta.sum(axis=0)
        taken = np.zeros(m, dtype=bool)
        if m:
            best = np.argmax(beta, axis=1)
            best_beta = beta[np.arange(t), best]
        else:
            best = np.zeros(t, dtype=np.int64)
            best_beta = np.zeros(t)
        updated = best_beta >= self.assoc_min_beta
        if m:
            taken[best[updated]] = True
        pos, vel = weighted_mean_state(self._particles, self._weights)
        speed = np.hypot(vel[:, 0], vel[:, 1])
        redetected = updated & (dynamic[best] if m else False)
        z, radius_best = (centroids[best], radius[best]) if m else (np.zeros((t, 2)), np.zeros(t))
        chain_test = (updated & ~redetected & (speed >= self.redetect_min_speed_mps)
                      & ((mean_pdyn[best] >= self.chain_min_p_dynamic) if m else False))
        return beta_sum, best, updated, taken, pos, vel, speed, redetected, z, radius_best, chain_test

    def _hmm_step(self, stamp_s: float, has_m: bool, updated: np.ndarray, radius_best: np.ndarray,
                  speed: np.ndarray, redetected: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Y's speed part (``redetected`` in place), the HMM update of every track (``self._p``),
        the bookkeeping after it; returns (established (T,), extent capped at 3 m (T,), small
        (T,), :meth:`_small`). One compiled call (``_hmm_step_kernel``) for the shipped
        collaborators; others through their methods (:meth:`_hmm_step_reference`)."""
        hmm = self.persistency
        if type(hmm).update is not HMMPersistency.update:
            return self._hmm_step_reference(stamp_s, has_m, updated, radius_best, speed, redetected)
        self._p, est, extent3, small = _hmm_step_kernel(
            stamp_s, float(self.redetect_min_speed_mps), hmm.transition_matrix, hmm.observation_model,
            float(hmm.min_age_s), float(self.deleter.p_delete), float(hmm.threshold), has_m, updated, radius_best,
            speed, redetected, self._p, self._t_start, self._n_steps, self._t_last_step, self._p_max,
            self._low_since, self._t_last_update, self._n_scans, self._extent, self._max_speed,
            float(self.peel_max_extent_m), float(self.peel_max_speed_mps))
        return est, extent3, small

    def _hmm_step_reference(self, stamp_s: float, has_m: bool, updated: np.ndarray, radius_best: np.ndarray,
                            speed: np.ndarray, redetected: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_hmm_step` as the step computed it before session 9."""
        redetected &= speed >= self.redetect_min_speed_mps
        self._p = self.persistency.update(self._p, redetected)
        _after_update_kernel(stamp_s, float(self.persistency.min_age_s), float(self.deleter.p_delete), has_m,
                             updated, radius_best, speed, self._p, self._t_start,
                             self._n_steps, self._t_last_step, self._p_max, self._low_since,
                             self._t_last_update, self._n_scans, self._extent, self._max_speed)
        small = (self._extent <= self.peel_max_extent_m) & (speed <= self.peel_max_speed_mps)
        return self._p_max >= self.persistency.threshold, np.minimum(self._extent, 3.0), small

    def _associate(self, centroids_m: np.ndarray) -> np.ndarray:
        """(T, M) beta of every track (lost tracks: 0) after the associator's update of the
        tracks that are not lost."""
        if not self._lost.any():
            res = self.associator.associate(self._particles, self._weights, centroids_m, self._rng)
            self._particles, self._weights = res.particles, res.weights
            return res.beta
        act = ~self._lost
        beta = np.zeros((self.n_tracks, centroids_m.shape[0]))
        if act.any():
            res = self.associator.associate(self._particles[act], self._weights[act], centroids_m, self._rng)
            self._particles[act], self._weights[act] = res.particles, res.weights
            beta[act] = res.beta
        return beta

    def _revive(self, stamp_s: float, new: np.ndarray, centroids_m: np.ndarray,
                pos_m: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """Give lost tracks the new-track segments that lie within their revival gate
        (``revive_gate_m + revive_gate_mps`` x time since the last update, from the lost track's
        predicted mean ``pos_m``), nearest pairs first, one segment per track: (the segments
        that still start tracks, [(track row, segment)] revived).

        Why: a walker lost behind an occluder (a tree, a parked car) comes back as a new track
        whose HMM starts again from the prior; flagged in half the scans it does not confirm
        before it is deleted, and its identity is lost either way. A revived track keeps its id,
        its verdict (its P(Persistent) maximum) and its velocity particles; its positions move
        to the segment, its P(Persistent) restarts no lower than a new track's."""
        lost = np.flatnonzero(self._lost)
        d = np.hypot(*(centroids_m[new][:, None, :] - pos_m[lost][None]).transpose(2, 0, 1))  # (K, L)
        gate = self.revive_gate_m + self.revive_gate_mps * (stamp_s - self._t_last_update[lost])
        d = np.where(d <= gate[None], d, np.inf)
        pairs: list[tuple[int, int]] = []
        while np.isfinite(d).any():  # a handful of lost tracks and new segments per scan
            k, li = np.unravel_index(np.argmin(d), d.shape)
            pairs.append((int(lost[li]), int(new[k])))
            d[k, :] = np.inf
            d[:, li] = np.inf
        if not pairs:
            return new, pairs
        rows = np.array([i for i, _ in pairs])
        segs = np.array([j for _, j in pairs])
        parts = self._particles[rows]
        jitter = self.initiator.position_sigma_m * self._rng.standard_normal(parts[..., :2].shape)
        parts[..., :2] = centroids_m[segs][:, None, :] + jitter
        self._particles[rows] = parts
        self._weights[rows] = 1.0 / self._weights.shape[1]
        self._lost[rows] = False
        self._t_last_update[rows] = stamp_s
        self._n_scans[rows] += 1
        self._p[rows] = np.maximum(self._p[rows], self.persistency.initial(np.ones(rows.size, dtype=bool)))
        self._low_since[rows] = np.nan
        self._hist_t[rows] = np.nan
        self._hist_t[rows, 0] = stamp_s
        self._hist_xy[rows, 0] = centroids_m[segs]
        return np.setdiff1d(new, segs), pairs

    def _small(self, vel_mps: np.ndarray) -> np.ndarray:
        """(T,) bool: pedestrian-sized tracks for :func:`peel_claimed`: extent at most
        ``peel_max_extent_m`` and estimated speed at most ``peel_max_speed_mps`` (a bike seen
        from the side is as long as two walkers abreast, but faster)."""
        speed = np.hypot(vel_mps[:, 0], vel_mps[:, 1])
        return (self._extent <= self.peel_max_extent_m) & (speed <= self.peel_max_speed_mps)

    def _displacement(self, stamp_s: float, z_m: np.ndarray) -> np.ndarray:
        """(T,) distance from (T, 2) measured centroids ``z_m`` to each track's newest recorded
        centroid at least ``redetect_window_s`` old (NaN for a track younger than that), and
        (T, 2) those recorded centroids (odom)."""
        t = self._hist_t
        old = t <= stamp_s - self.redetect_window_s  # NaN slots compare False
        k = np.argmax(np.where(old, t, -np.inf), axis=1)
        ref = self._hist_xy[np.arange(t.shape[0]), k]
        d = np.hypot(*(z_m - ref).T)
        return np.where(old.any(axis=1), d, np.nan), ref

    def _record(self, stamp_s: float, z_m: np.ndarray, updated: np.ndarray) -> None:
        """Write the updated tracks' centroids into their oldest slot when their newest is at
        least ``redetect_window_s / (slots - 2)`` old (slots then span more than a window)."""
        t = self._hist_t
        newest = np.nanmax(np.where(np.isnan(t), -np.inf, t), axis=1)
        write = updated & (stamp_s - newest >= self.redetect_window_s / (_HISTORY_SLOTS - 2))
        if not write.any():
            return
        rows = np.flatnonzero(write)
        k = np.argmin(np.where(np.isnan(t[rows]), -np.inf, t[rows]), axis=1)
        self._hist_t[rows, k] = stamp_s
        self._hist_xy[rows, k] = z_m[rows]

    def _initiate(self, stamp_s: float, new: np.ndarray, centroids: np.ndarray, batch: SegmentBatch,
                  odom_T_base: Pose2D) -> list[TrackObservation]:
        n = new.size
        parts = self.initiator.particles(centroids[new], self._rng)
        p = parts.shape[1]
        ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64)
        self._next_id += n
        p0 = self.persistency.initial(np.ones(n, dtype=bool))
        self._particles = np.concatenate([self._particles, parts])
        self._weights = np.concatenate([self._weights, np.full((n, p), 1.0 / p)])
        self._ids = np.concatenate([self._ids, ids])
        self._t_start = np.concatenate([self._t_start, np.full(n, stamp_s)])
        self._t_last_update = np.concatenate([self._t_last_update, np.full(n, stamp_s)])
        self._t_last_step = np.concatenate([self._t_last_step, np.full(n, stamp_s)])
        self._n_scans = np.concatenate([self._n_scans, np.ones(n, dtype=np.int64)])
        self._n_steps = np.concatenate([self._n_steps, np.ones(n, dtype=np.int64)])
        self._p = np.concatenate([self._p, p0])
        self._p_max = np.concatenate([self._p_max, np.zeros(n)])
        self._low_since = np.concatenate([self._low_since, np.full(n, np.nan)])
        self._lost = np.concatenate([self._lost, np.zeros(n, dtype=bool)])
        self._max_speed = np.concatenate([self._max_speed, np.zeros(n)])
        self._extent = np.concatenate([self._extent, np.zeros(n)])
        hist_t = np.full((n, _HISTORY_SLOTS), np.nan)
        hist_t[:, 0] = stamp_s
        hist_xy = np.zeros((n, _HISTORY_SLOTS, 2))
        hist_xy[:, 0] = centroids[new]
        self._hist_t = np.concatenate([self._hist_t, hist_t])
        self._hist_xy = np.concatenate([self._hist_xy, hist_xy])
        return [_observation(stamp_s, i, batch.segment(j), odom_T_base, 0.0, True, pp)
                for i, j, pp in zip(ids.tolist(), new.tolist(), p0.tolist(), strict=True)]
