"""The tracker's measurements per scan (:meth:`trackstamp.tracking.tracker.Tracker.step`, step 3).

Neighbouring segments merged into measurements (:func:`group_batch`, :func:`group_segments`), a
measurement claimed by several tracks split among them (:func:`split_claimed`) or a second walker
peeled off (:func:`peel_claimed`), and the values the association and the HMM observation use:
centroids, mean P(dynamic), radii (:func:`segment_stats`) and the k-th largest P(dynamic) per
segment (:func:`kth_largest_at_least`). The hot paths are numba kernels, each equal bit for bit
to the numpy code kept beside it as its reference (``tests/tracking/test_speed*_exact.py``).

Not landed (session 23, helper FAR13): a smaller reach for one-return segments in the consecutive
rule (facing ends closer than 0.45 m instead of ``group_m`` when either segment has one return), so
that the walkers of a far group (one return each, ~0.55 m apart) stay apart and their tracks keep a
walker's extent (``initiator.py``'s note: such merged measurements give a far walker's track a
car-sized extent, hence the deleter's short age). Tracker replays, tuning logs, paired per seed 0-7:
MOTA -0.000 (sd 0.009), IDF1 -0.003, false positives +34 a log, moving persistent -0.023 (sd 0.028),
clutter -0.001 (a walker's two legs 0.45-0.8 m apart start two tracks).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from trackstamp.records import Segment, SegmentBatch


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


def withheld_fragments(updated: np.ndarray, best: np.ndarray, dynamic: np.ndarray, radius_best_m: np.ndarray,
                       extent_m: np.ndarray, small_since_s: np.ndarray, run_extent_m: np.ndarray, stamp_s: float,
                       ratio: float, min_extent_m: float, after_s: float) -> np.ndarray:
    """(T,) bool: the updated tracks whose observation is withheld this scan (the tracker's
    ``withhold_ratio``): the track's best measurement is not dynamic (``dynamic[best]`` False)
    and its radius is below ``ratio`` times the track's extent, the extent is at least
    ``min_extent_m``, and its measurements have been so for at least ``after_s``. During such a
    run the extent is the one it had when the run started (the tracker's extent decays towards
    the fragments' radius: 5 % per update, so by scans, not by time). ``small_since_s`` (T,) the
    stamp since which the run lasts (NaN: none) and ``run_extent_m`` (T,) that extent are updated
    here in place. The track itself is updated as usual; only what it reports is withheld.

    Why: a track whose object has left (a car driving out of view, behind an occluder) goes on
    being updated by a few static returns near where it went (datmo overtakes: the last 12-16
    observations of the red car's tracks, 1-6 returns, 0.4-1 m off the car, while rule (c) waits
    for P to stay low), and such observations are false positives or off-box hits. A walker's
    standing leg is such a fragment too, for a moment: hence ``after_s``."""
    t = updated.shape[0]
    if t == 0 or dynamic.shape[0] == 0:
        return np.zeros(t, dtype=bool)
    if (small_since_s.dtype == np.float64 and run_extent_m.dtype == np.float64 and extent_m.dtype == np.float64
            and radius_best_m.dtype == np.float64 and updated.dtype == bool and dynamic.dtype == bool
            and best.dtype == np.int64):  # session 11: one compiled pass (``_withheld_kernel``)
        out = np.empty(t, dtype=bool)
        _withheld_kernel(updated, best, dynamic, radius_best_m, extent_m, small_since_s, run_extent_m, float(stamp_s),
                         float(ratio), float(min_extent_m), float(after_s), out)
        return out
    return withheld_fragments_reference(updated, best, dynamic, radius_best_m, extent_m, small_since_s,
                                        run_extent_m, stamp_s, ratio, min_extent_m, after_s)


@njit(cache=True, error_model="numpy")
def _withheld_kernel(updated, best, dynamic, radius_best, extent, small_since, run_extent, stamp, ratio, min_extent,
                     after_s, out):  # pragma: no cover - compiled
    """:func:`withheld_fragments_reference` per track (its values: one product, one difference each)."""
    for i in range(updated.shape[0]):
        ss = small_since[i]
        ref = extent[i] if ss != ss else run_extent[i]
        small = updated[i] and not dynamic[best[i]] and ref >= min_extent and radius_best[i] < ratio * ref
        if updated[i] and not small:
            small_since[i] = np.nan
        elif small and ss != ss:
            small_since[i] = stamp
            run_extent[i] = extent[i]
        out[i] = small and stamp - small_since[i] >= after_s


def withheld_fragments_reference(updated: np.ndarray, best: np.ndarray, dynamic: np.ndarray,
                                 radius_best_m: np.ndarray, extent_m: np.ndarray, small_since_s: np.ndarray,
                                 run_extent_m: np.ndarray, stamp_s: float, ratio: float, min_extent_m: float,
                                 after_s: float) -> np.ndarray:
    """:func:`withheld_fragments` as array work: the reference of ``_withheld_kernel``."""
    t = updated.shape[0]
    if t == 0 or dynamic.shape[0] == 0:
        return np.zeros(t, dtype=bool)
    ref = np.where(np.isnan(small_since_s), extent_m, run_extent_m)
    small = updated & ~dynamic[best] & (ref >= min_extent_m) & (radius_best_m < ratio * ref)
    small_since_s[updated & ~small] = np.nan
    start = small & np.isnan(small_since_s)
    small_since_s[start] = stamp_s
    run_extent_m[start] = extent_m[start]
    return small & (stamp_s - small_since_s >= after_s)
