"""The streaming front end (paper §4.1): one Frame in, tracks, observations and samples out.

Per scan: ego pose (from the log, or registered scans) → motion detection → 0.3 m
segmentation → SMC-JPDA tracking with HMM persistency. Per camera frame (or at the laser-only
sample rate): a sample of every tracked segment, with its ROI cut from the image when the
segment is in view. Finished tracks are handed to ``on_track_end`` at once, so their per-scan
points are dropped and memory stays bounded by the number of live tracks. Every scan also
updates, per observed track, what the laser feature extensions need (``features.laser``): the
track's velocity in base_link, its heading (held while slow) and the running statistics of its
extents and point count (``TrackBuffer.history``), so a sample's features are causal.

Speed (session 14, helper SPEEDO): the observed tracks' velocities, buffers and running
statistics are one compiled call between two loops over the observations (``_track_rows``,
``_tracks_kernel``), the laser pose reuses the scan's cos / sin (``_laser_pose``), and the frame
result and samples are made without their frozen ``__init__``: the same outputs bit for bit
(``tests/pipeline/test_speedo_exact.py``, against the step-by-step calls, also alternating with
them). The four calls it replaces took ~112 us a scan on the bench's crowded log (17
observations a scan, wall-clock median, loaded machine), ``_track_rows`` ~84 us.

Session 15 (helper SPEED): the held headings are one store, ``HeadingStore`` (a row per live
track, ``TrackBuffer.heading_slot``), which the compiled call and the step-by-step path write
and ``TrackBuffer.heading_odom`` reads (no second copy to keep in step). Where numpy's
``hypot`` / ``arctan2`` differ from libm's (``features.laser.AXIS_EXTENTS_EXACT`` False: numpy's
AVX-512 loops, this project's machine: ``arctan2``), ``_track_rows`` no longer declines: three
compiled parts (``_tracks_head_kernel``, ``_tracks_mid_kernel``, ``_tracks_tail_kernel``) with
the reference's numpy ``hypot`` (speeds, heading norms), ``arctan2``, ``cos``, ``sin`` calls
between them, on arrays laid out as the reference's (the same strides and length), so the same
values (``tests/pipeline/test_speed5_frontend_exact.py``). The bench's crowded log: "other"
0.112-0.131 -> 0.076-0.087 ms a scan (alternating runs, session 14's tree against this).

Session 16 (helper SPEED2): on this machine only numpy's ``arctan2`` differs from libm's (7.7 % of
random pairs; ``hypot``, ``cos``, ``sin`` equal), and ``arctan2`` is needed only for a segment
without a heading (its principal axis: 24 % of the bench's scans have one). Where the compiled
``np.hypot`` is numpy's (:data:`_HYPOT_EXACT`, checked at import), the split path is one call
(``_tracks_split_kernel``) in the other scans, and two with numpy's ``arctan2`` between them in
those (``tests/pipeline/test_speed6_frontend_exact.py``: the same values as the three calls and
the step-by-step calls). The bench's crowded log, in one process, the paths interleaved (24 runs
each, load 3-4): "other" 0.092 -> 0.085 ms a scan (min; medians 0.098 -> 0.089); forcing
``AXIS_EXTENTS_EXACT`` True (the one-kernel path, other values here) saved ~0.018 against the
three calls, so about half of what the split costs is left.

Session 20 (helper SPEED7; bit for bit, ``tests/pipeline/test_speed7_exact.py``, the bench stream's
digests identical): ``_record_occlusion`` takes the buffers, beam indices and counts ``_track_rows``
gathered (no second list of beams, no ``np.fromiter``, no buffer looked up again), and the one-call
split path writes its nine arrays into arrays made here (``_tracks_split_into``: not boxed by numba
on return, ~0.35 us an array). Measured with the tracker's part (its module docstring): "other"
-0.005 ms a scan, interleaved in one process (loaded machine). What is left of "other" is per
observation (~17 a scan): ``_track_rows``' two loops (~0.5 and ~1 us an observation: the buffers'
look-ups and appends, a copy of its points), the records' reading, the samples (a held-speed call
each, ~9 us).

Session 21 (helper SPEED8; bit for bit, ``tests/pipeline/test_speed8_exact.py``, the bench stream's
digests and the eight tracker logs' replays, seeds 0-3, identical): the tracker hands the scan's
observations over as arrays too (``Tracker.last_observed``: track ids, segment indices into its
batch, the batch, the pose), so ``_track_rows`` reads no record to gather them
(``_track_arrays``): the points, beams and counts are one compiled gather from the batch
(``_gather_kernel``), the buffers' heading rows and extents slots one look-up by track id
(``_slots_by_id``, ``_slots_of_kernel``), and the edge-occlusion flags are appended in the one loop
left (the buffers' appends). HEAD and this tree in one process, interleaved scan by scan (the
bench's crowded log, 8 rounds, order alternating, load ~1.5-2.5 on 2 cores; with the tracker's
part): the front end 0.704 -> 0.691 ms a scan (-0.013; -0.017 in an earlier 8 rounds), "other"
0.117 -> 0.107, tracking 0.423 -> 0.419; the bench, 5 alternating runs of each tree (loaded, +-25 %
a run): "other" per the unchanged motion stage 0.95 -> 0.83. What is left of "other" per
observation is that loop (~0.6 us an observation: five appends, a copy of its points), the records
themselves (the tracker's ``SegmentBatch.observations``, ~0.9 us each: three slices, two objects,
two dict updates), the samples (``HeldSpeedMax.update`` each); a new buffer costs ~8-18 us in the
stream (0.7 us alone: cold code) and an ended one ~25-45 us (its arrays freed), ~10 us a scan
together.
"""

from __future__ import annotations

import inspect
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

import trackstamp.features.laser as _laser
import trackstamp.stamps.features as _stamp_features
from trackstamp.features.laser import (
    HEADING_MIN_SPEED_MPS,
    N_HISTORY,
    RunningExtents,
    RunningExtentsPool,
    heading_extents_batch,
    heading_extents_packed,
)
from trackstamp.features.laser_speed import SPEED_ESTIMATORS, CentroidSpeeds, HeldSpeedMax
from trackstamp.records import Calibration, Frame, Pose2D, TrackObservation
from trackstamp.stamps.features import occluded_edges_packed
from trackstamp.tracking.tracker import TrackSummary

log = logging.getLogger(__name__)
_STAMP_EPS_S = 1e-6


_NO_HEADING = (np.nan, np.nan)
_TWO_PI = 2.0 * math.pi
_F8, _I8 = np.dtype(np.float64), np.dtype(np.int64)
_NO_IDS = np.zeros(0, dtype=np.int64)
_NO_VEL = np.zeros((0, 2))
_OCCLUSION_DONE = ("edge occlusion recorded",)
"""``FrontEnd._track_rows``' last item when it recorded the scan's edge-occlusion flags itself."""
_NO_RANGES = np.zeros(0)
"""``_gather_slots_kernel``'s ranges when the edge-occlusion flags are not wanted there."""
_OCCLUSION_MARGIN_M = float(inspect.signature(occluded_edges_packed).parameters["margin_m"].default)
"""``occluded_edges_packed``'s default margin, which the front end's flags take (``_track_arrays``)."""
_MAX_SLOT_IDS = 1 << 22
"""Track ids below this have a row in ``FrontEnd._slots_by_id`` (at most 64 MB; the tracker's ids
count up from 0, ~6 new tracks a second on the bench's crowded log)."""


@njit(cache=True, error_model="numpy")
def _headings_kernel(held_odom, vel_base, speed, c, s, min_speed, headings, unit_odom, fresh):  # pragma: no cover
    """``FrontEnd._history``'s per-track headings in one pass: a track at least ``min_speed``
    fast takes its velocity (base_link) as heading and its direction in odom as the new held
    one (``unit_odom``); a slower one (or NaN speed) takes its held odom heading rotated into
    base_link (NaN when none). The numpy expressions' operations in their order (rotations
    ``c * x + s * y``, ``-s * x + c * y``; ``(c * vx - s * vy) / speed``), so the same values
    bit for bit (``tests/perception/test_speed_exact.py``)."""
    for k in range(held_odom.shape[0]):
        f = speed[k] >= min_speed
        fresh[k] = f
        vx, vy = vel_base[k, 0], vel_base[k, 1]
        if f:
            headings[k, 0], headings[k, 1] = vx, vy
            unit_odom[k, 0] = (c * vx - s * vy) / speed[k]
            unit_odom[k, 1] = (s * vx + c * vy) / speed[k]
        else:
            headings[k, 0] = c * held_odom[k, 0] + s * held_odom[k, 1]
            headings[k, 1] = -s * held_odom[k, 0] + c * held_odom[k, 1]
            unit_odom[k, 0] = 0.0
            unit_odom[k, 1] = 0.0


@njit(cache=True, error_model="numpy")
def _history_kernel(held, vel, c, s, min_speed, pts, counts, along, across, count, last, slots,
                    min_points, headings, unit, fresh, history):  # pragma: no cover - compiled
    """``FrontEnd._history`` with the running median in one call: the speeds (``hypot``, libm's
    as numpy's), ``_headings_kernel``, the heading extents (``features.laser._axis_extents_kernel``)
    and the point counts, then ``features.laser._median_pool_kernel`` on the tracks' slots: the
    step-by-step path's kernels in its order, so the same values bit for bit
    (``tests/features/test_speedx_extents_exact.py``)."""
    n = held.shape[0]
    speed = np.empty(n)
    for k in range(n):
        speed[k] = math.hypot(vel[k, 0], vel[k, 1])
    _headings_kernel(held, vel, speed, c, s, min_speed, headings, unit, fresh)
    ext = np.empty((n, 2))
    _laser._axis_extents_kernel(pts, counts, headings, ext)
    current = np.empty((n, 3))
    for k in range(n):
        current[k, 0] = ext[k, 0]
        current[k, 1] = ext[k, 1]
        current[k, 2] = counts[k]
    _laser._median_pool_kernel(along, across, count, last, slots, current, min_points, history)


@njit(cache=True, error_model="numpy")
def _velocities_kernel(ids, want, vel_odom, c, s, out):  # pragma: no cover - compiled
    """``FrontEnd.velocities``: per wanted track id, the row of ``ids`` (unique) holding it and
    its odom velocity rotated into base_link (``c * vx + s * vy``, ``-s * vx + c * vy``, as the
    numpy version); rows of ``out`` for ids not held stay as they are (NaN)."""
    for k in range(want.shape[0]):
        for r in range(ids.shape[0]):
            if ids[r] == want[k]:
                vx, vy = vel_odom[r, 0], vel_odom[r, 1]
                out[k, 0] = c * vx + s * vy
                out[k, 1] = -s * vx + c * vy
                break


@njit(cache=True, error_model="numpy")
def _maximum_kernel(a, b, out):  # pragma: no cover - compiled
    """``np.maximum(a, b, out=out)`` for 2-D arrays (NaN propagates), without its dispatch."""
    for k in range(a.shape[0]):
        for j in range(a.shape[1]):
            x, y = a[k, j], b[k, j]
            out[k, j] = x if (x >= y or x != x) else y


@njit(cache=True, error_model="numpy")
def _returns_kernel(ranges, beams, points, c, s, tx, ty):  # pragma: no cover - compiled
    """(whether ``beams`` are exactly the scan's finite ranges, in order (``FrontEnd._returns``'
    check); ``points`` mapped as ``Pose2D.apply`` does: ``c * x - s * y + tx``,
    ``s * x + c * y + ty``)."""
    n = ranges.shape[0]
    m = beams.shape[0]
    n_finite = 0
    for b in range(n):
        n_finite += math.isfinite(ranges[b])
    if n_finite != m:
        return False, np.empty((m, 2))
    for i in range(m):
        b = beams[i]
        if b < 0 or b >= n or not math.isfinite(ranges[b]):
            return False, np.empty((m, 2))
    return True, _apply_kernel(points, c, s, tx, ty)


@njit(cache=True, error_model="numpy")
def _apply_kernel(points, c, s, tx, ty):  # pragma: no cover - compiled
    """``Pose2D.apply`` of (M, 2) ``points`` with its cos / sin ``c``, ``s`` (numpy's) given:
    ``c * x - s * y + tx``, ``s * x + c * y + ty``, the same values bit for bit."""
    out = np.empty((points.shape[0], 2))
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        out[i, 0] = c * x - s * y + tx
        out[i, 1] = s * x + c * y + ty
    return out


@njit(cache=True, error_model="numpy")
def _tracks_kernel(ids, want, vel_odom, cv, sv, pts, counts, cp, sp, px, py, heading_pool, hslots, slots,
                   min_speed, along, across, count, last, min_points):  # pragma: no cover - compiled
    """``FrontEnd``'s per-scan track bookkeeping in one call (``FrontEnd._track_rows``): the
    observed tracks' velocities (``_velocities_kernel``, NaN rows for ids not held), their
    points mapped into odom (``_apply_kernel``), their held headings read from ``heading_pool``
    (rows by heading slot ``hslots``, NaN: none yet; these three as the split path's
    ``_tracks_head_kernel``), then ``_history_kernel`` (running median by
    extents slot ``slots``); the fresh headings are
    written back to the pool. The same kernels on the same values as ``velocities``,
    ``_buffer`` and ``_history_fused``, so the same values bit for bit
    (``tests/pipeline/test_speedo_exact.py``). Returns (velocities, odom points, headings,
    unit odom headings, fresh, history)."""
    n = want.shape[0]
    vel, odom, held = _tracks_head_kernel(ids, want, vel_odom, cv, sv, pts, cp, sp, px, py, heading_pool, hslots)
    headings, unit, history = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, last.shape[1]))
    fresh = np.empty(n, dtype=np.bool_)
    _history_kernel(held, vel, cv, sv, min_speed, pts, counts, along, across, count, last, slots, min_points,
                    headings, unit, fresh, history)
    for k in range(n):
        if fresh[k]:
            heading_pool[hslots[k], 0] = unit[k, 0]
            heading_pool[hslots[k], 1] = unit[k, 1]
    return vel, odom, headings, unit, fresh, history


@njit(cache=True, error_model="numpy")
def _moments_kernel(pts, counts, h, mom, done):  # pragma: no cover - compiled
    """Per segment k whose heading ``h[k]`` has no finite non-zero ``hypot`` (libm's): the
    principal axis' ``atan2`` arguments ``2 sxy`` and ``sxx - syy`` into ``mom[:, k]`` (``done[k]``
    True), as ``features.laser._axis_extents_kernel`` computes them (``np.add.reduceat``'s sums,
    ``_reduceat_sum``), ``mom`` (2, n): two contiguous rows for ``np.arctan2`` (numpy's SIMD
    loops are for contiguous arrays, as the reference's); other rows are left as they are."""
    n = counts.shape[0]
    longest = 0
    for k in range(n):
        longest = max(longest, counts[k])
    col = np.empty((3, longest))
    i0 = 0
    for k in range(n):
        m = counts[k]
        norm = math.hypot(h[k, 0], h[k, 1])
        done[k] = not (math.isfinite(norm) and norm > 0)
        if done[k]:
            for i in range(m):
                col[0, i] = pts[i0 + i, 0]
                col[1, i] = pts[i0 + i, 1]
            cx = _laser._reduceat_sum(col[0], 0, m) / m
            cy = _laser._reduceat_sum(col[1], 0, m) / m
            for i in range(m):
                dx = pts[i0 + i, 0] - cx
                dy = pts[i0 + i, 1] - cy
                col[0, i] = dx * dx
                col[1, i] = dx * dy
                col[2, i] = dy * dy
            sxx = _laser._reduceat_sum(col[0], 0, m)
            sxy = _laser._reduceat_sum(col[1], 0, m)
            syy = _laser._reduceat_sum(col[2], 0, m)
            mom[0, k] = 2.0 * sxy
            mom[1, k] = sxx - syy
        i0 += m


@njit(cache=True, error_model="numpy")
def _tracks_head_kernel(ids, want, vel_odom, cv, sv, pts, cp, sp, px, py, heading_pool,
                        hslots):  # pragma: no cover - compiled
    """The first part of the split path (``FrontEnd._track_rows`` where
    ``features.laser.AXIS_EXTENTS_EXACT`` is False): the velocities (``_velocities_kernel``, NaN
    rows for ids not held), the points mapped into odom (``_apply_kernel``), the held headings
    (read from ``heading_pool`` by ``hslots``). Returns (velocities, odom points, held)."""
    n = want.shape[0]
    vel = np.empty((n, 2))
    vel[:] = np.nan
    _velocities_kernel(ids, want, vel_odom, cv, sv, vel)
    odom = _apply_kernel(pts, cp, sp, px, py)
    held = np.empty((n, 2))
    for k in range(n):
        held[k, 0] = heading_pool[hslots[k], 0]
        held[k, 1] = heading_pool[hslots[k], 1]
    return vel, odom, held


@njit(cache=True, error_model="numpy")
def _tracks_mid_kernel(held, vel, speed, cv, sv, min_speed, pts, counts):  # pragma: no cover - compiled
    """The second part of the split path, after numpy's ``hypot`` of the velocities (``speed``,
    as ``FrontEnd._history``): the headings and fresh unit headings (``_headings_kernel``), the
    principal axis' ``atan2`` arguments of the segments without a heading (``_moments_kernel``).
    Returns (headings, unit odom headings, fresh, moments (2, n), moments done (n,))."""
    n = held.shape[0]
    headings, unit = np.empty((n, 2)), np.empty((n, 2))
    fresh = np.empty(n, dtype=np.bool_)
    _headings_kernel(held, vel, speed, cv, sv, min_speed, headings, unit, fresh)
    mom = np.zeros((2, n))
    done = np.empty(n, dtype=np.bool_)
    _moments_kernel(pts, counts, headings, mom, done)
    return headings, unit, fresh, mom, done


@njit(cache=True, error_model="numpy")
def _tracks_tail_kernel(pts, counts, h, norm, unit, fresh, heading_pool, hslots, along, across, count, last,
                        slots, min_points):  # pragma: no cover - compiled
    """The last part of the split path: ``h / norm`` per row (numpy's division: the same
    rounding), the spans (``features.laser._spans``), the point counts, the running median
    (``features.laser._median_pool_kernel``), the fresh headings written to ``heading_pool``.
    Returns the (n, ``N_HISTORY``) running statistics."""
    n = counts.shape[0]
    current = np.empty((n, 3))
    i0 = 0
    for k in range(n):
        i1 = i0 + counts[k]
        current[k, 0], current[k, 1] = _laser._spans(pts, i0, i1, h[k, 0] / norm[k], h[k, 1] / norm[k])
        current[k, 2] = counts[k]
        i0 = i1
    history = np.empty((n, last.shape[1]))
    _laser._median_pool_kernel(along, across, count, last, slots, current, min_points, history)
    for k in range(n):
        if fresh[k]:
            heading_pool[hslots[k], 0] = unit[k, 0]
            heading_pool[hslots[k], 1] = unit[k, 1]
    return history


@njit(cache=True, error_model="numpy")
def _tracks_split_kernel(ids, want, vel_odom, cv, sv, pts, counts, cp, sp, px, py, heading_pool, hslots,
                         min_speed, slots, along, across, count, last, min_points):  # pragma: no cover - compiled
    """The split path (``_tracks_head_kernel``, ``_tracks_mid_kernel``, ``_tracks_tail_kernel``) in
    one call where only numpy's ``arctan2`` differs from libm's (:data:`_HYPOT_EXACT`: the
    compiled ``np.hypot`` is numpy's, as on this project's AVX-512 machine): the speeds and the
    headings' norms by the compiled ``hypot``, and, when every heading has a finite non-zero norm
    (no principal axis, so no ``arctan2``), the tail too. Returns (done, velocities, odom points,
    headings, unit odom headings, fresh, moments, moments done, norms, history); ``done`` False:
    some row needs the principal axis, nothing written yet (the caller takes numpy's ``arctan2``
    of the moments, then ``_tracks_tail_kernel``). Why: three calls, two ``hypot`` and the norm
    tests were ~0.018 ms a scan on the bench's crowded log (session 16, helper SPEED2)."""
    vel, odom, held = _tracks_head_kernel(ids, want, vel_odom, cv, sv, pts, cp, sp, px, py, heading_pool, hslots)
    n = want.shape[0]
    speed = np.empty(n)
    for k in range(n):
        speed[k] = np.hypot(vel[k, 0], vel[k, 1])
    headings, unit, fresh, mom, done = _tracks_mid_kernel(held, vel, speed, cv, sv, min_speed, pts, counts)
    norm = np.empty(n)
    ok = True
    for k in range(n):
        v = np.hypot(headings[k, 0], headings[k, 1])
        norm[k] = v
        if not (math.isfinite(v) and v > 0):
            ok = False
    if not ok:
        return False, vel, odom, headings, unit, fresh, mom, done, norm, np.empty((0, last.shape[1]))
    history = _tracks_tail_kernel(pts, counts, headings, norm, unit, fresh, heading_pool, hslots, along, across,
                                  count, last, slots, min_points)
    return True, vel, odom, headings, unit, fresh, mom, done, norm, history


@njit(cache=True, error_model="numpy")
def _tracks_split_into(ids, want, vel_odom, cv, sv, pts, counts, cp, sp, px, py, heading_pool, hslots, min_speed,
                       slots, along, across, count, last, min_points, vel, odom, headings, unit, fresh, mom, done,
                       norm, history):  # pragma: no cover - compiled
    """:func:`_tracks_split_kernel`'s values copied into the caller's arrays (``history`` only when
    done); returns ``done``. Why (session 20): its nine arrays are then not boxed on return
    (~0.35 us each, a ``numba_unpickle`` call among it, against ~0.1 us for an ``np.empty``)."""
    ok, v, o, h, u, f, mo, dn, nr, hist = _tracks_split_kernel(
        ids, want, vel_odom, cv, sv, pts, counts, cp, sp, px, py, heading_pool, hslots, min_speed, slots, along,
        across, count, last, min_points)
    vel[:] = v
    odom[:] = o
    headings[:] = h
    unit[:] = u
    fresh[:] = f
    mom[:] = mo
    done[:] = dn
    norm[:] = nr
    if ok:
        history[:] = hist
    return ok


@njit(cache=True, error_model="numpy")
def _gather_kernel(points, beams, bounds, seg):  # pragma: no cover - compiled
    """The observations' segments gathered from their batch (segment ``seg[k]`` spans rows
    ``bounds[seg[k]]:bounds[seg[k] + 1]`` of ``points`` (N, 2) and ``beams`` (N,)), in order:
    (points stacked, beam indices stacked, counts (n,), ends (n,): the cumulated counts), the
    values ``_pack_observations`` and the beams' concatenation give (copies of the same rows),
    and whether a segment is empty."""
    n = seg.shape[0]
    counts, ends = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    total = 0
    empty = False
    for k in range(n):
        counts[k] = bounds[seg[k] + 1] - bounds[seg[k]]
        empty = empty or counts[k] == 0
        total += counts[k]
        ends[k] = total
    pts, bm = np.empty((total, 2)), np.empty(total, dtype=np.int64)
    w = 0
    for k in range(n):
        for r in range(bounds[seg[k]], bounds[seg[k] + 1]):
            pts[w, 0] = points[r, 0]
            pts[w, 1] = points[r, 1]
            bm[w] = beams[r]
            w += 1
    return pts, bm, counts, ends, empty


@njit(cache=True)
def _slots_of_kernel(by_id, want, hslots, slots):  # pragma: no cover - compiled
    """Per wanted track id its heading-store row and extents-pool slot (``by_id`` (K, 2), -1:
    none) into ``hslots``, ``slots``; returns how many ids have no buffer or no slot yet (ids
    beyond ``by_id``'s rows too)."""
    n_missing = 0
    for k in range(want.shape[0]):
        t = want[k]
        if t < 0 or t >= by_id.shape[0] or by_id[t, 0] < 0 or by_id[t, 1] < 0:
            hslots[k] = -1
            slots[k] = -1
            n_missing += 1
        else:
            hslots[k] = by_id[t, 0]
            slots[k] = by_id[t, 1]
    return n_missing


@njit(cache=True, error_model="numpy")
def _gather_slots_kernel(points, beams, bounds, seg, by_id, want, hslots, slots, ranges, margin, flags, count,
                         cap):  # pragma: no cover - compiled
    """``_gather_kernel``'s five values, ``_slots_of_kernel``'s count (its slots written into
    ``hslots``, ``slots``), with ``ranges`` (the scan's; empty: not wanted) the segments'
    edge-occlusion flags into ``flags`` (``stamps.features._occluded_kernel``, as
    ``occluded_edges_packed`` with ``margin``: its values) and whether its input checks passed
    (else the caller calls ``occluded_edges_packed`` for its error), and whether every slot is
    known and the extents pool (its ``count``, ``cap`` columns) has room for this scan
    (``RunningExtentsPool.reserve`` would change nothing: ``features.laser._reserve_need_kernel``),
    in one call (session 22: three dispatches fewer a scan; the same values)."""
    pts, bm, counts, ends, empty = _gather_kernel(points, beams, bounds, seg)
    missing = _slots_of_kernel(by_id, want, hslots, slots)
    ok = True
    if ranges.shape[0]:
        occ, ok = _stamp_features._occluded_kernel(ranges, bm, counts, margin)
        flags[:] = occ
    room = missing == 0 and _laser._reserve_need_kernel(count, slots) <= cap
    return pts, bm, counts, ends, empty, missing, ok, room


@njit(cache=True, error_model="numpy")
def _hypot_rows(x, y, out):  # pragma: no cover - compiled
    """``out[i] = np.hypot(x[i], y[i])`` compiled (for :func:`_hypot_exact`)."""
    for i in range(x.shape[0]):
        out[i] = np.hypot(x[i], y[i])


def _hypot_exact() -> bool:
    """Whether the compiled ``np.hypot`` gives numpy's values here (checked at import on pairs over
    twelve decades, zeros, infinities, NaN and subnormals, contiguous and strided as the front
    end's velocity columns): numpy's ``hypot`` is libm's on this project's machine, its
    ``arctan2`` is not (``features.laser.AXIS_EXTENTS_EXACT`` False)."""
    rng = np.random.default_rng(2016)
    xy = np.concatenate([rng.normal(0.0, 1.0, (4000, 2)) * 10.0 ** rng.integers(-6, 7, (4000, 1)),
                         rng.uniform(-30.0, 30.0, (4000, 2)),
                         np.array([[0.0, 0.0], [-0.0, 0.0], [np.inf, 1.0], [1.0, -np.inf], [np.nan, 1.0],
                                   [np.nan, np.inf], [5e-324, 0.0], [2.2e-308, 2.2e-308], [1e308, 1e308]])])
    for x, y in ((xy[:, 0], xy[:, 1]), (np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]))):
        out = np.empty(x.shape[0])
        _hypot_rows(x, y, out)
        if out.tobytes() != np.hypot(x, y).tobytes():
            return False
    return True


_HYPOT_EXACT = _hypot_exact()
"""The compiled ``np.hypot`` equals numpy's here (checked at import): ``FrontEnd._track_rows``'s
split path then runs as one call in most scans (``_tracks_split_kernel``)."""


def _pack_observations(observations: list[TrackObservation]) -> tuple[np.ndarray, np.ndarray]:
    """(the observations' segment points stacked (N, 2) base_link, points per observation (n,)):
    stacked once per scan for the buffers (mapped into odom) and the heading extents."""
    if not observations:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    arrays = [o.segment.points_base_m for o in observations]
    return np.concatenate(arrays), np.array([a.shape[0] for a in arrays], dtype=np.int64)


class HeadingStore:
    """Per live track (row by ``TrackBuffer.heading_slot``) its held odom heading, NaN: none yet:
    the one copy of it, which the compiled per-scan call reads and writes in place
    (``_tracks_kernel``) and ``TrackBuffer.heading_odom`` reads. Rows are reused after a
    track ends (``release``); grown by doubling."""

    def __init__(self, capacity: int = 16) -> None:
        self.rows = np.full((capacity, 2), np.nan)
        self._free = list(range(capacity - 1, -1, -1))

    def acquire(self) -> int:
        """A free row (NaN), the store grown when none is left."""
        if not self._free:
            n = self.rows.shape[0]
            grown = np.full((2 * n, 2), np.nan)
            grown[:n] = self.rows
            self.rows = grown
            self._free = list(range(2 * n - 1, n - 1, -1))
        return self._free.pop()

    def get(self, slot: int) -> np.ndarray | None:
        """Row ``slot``'s heading (a copy), None when it holds none."""
        row = self.rows[slot]
        return None if row[0] != row[0] else row.copy()

    def release(self, slot: int) -> np.ndarray | None:
        """Free row ``slot`` (NaN again); returns the heading it held (``get``)."""
        held = self.get(slot)
        self.rows[slot] = _NO_HEADING
        self._free.append(slot)
        return held


@dataclass
class TrackBuffer:
    """What the back end needs of a live track: its segments in odom, sensor origins, speeds."""

    track_id: int
    points_odom_m: list[np.ndarray] = field(default_factory=list)
    sensor_odom_m: list[np.ndarray] = field(default_factory=list)
    stamps_s: list[float] = field(default_factory=list)
    max_speed_mps: float = 0.0
    speeds_mps: list[float] = field(default_factory=list)
    """The tracker's speed at each observation (as ``stamps_s``): ``FrontEnd.max_speed_hold_s``'s input."""
    held_speed: HeldSpeedMax = field(default_factory=HeldSpeedMax, repr=False, compare=False)
    """The held max of ``speeds_mps`` (``FrontEnd.max_speed_hold_s`` > 0)."""
    history: np.ndarray = field(default_factory=lambda: np.zeros(N_HISTORY))
    """(``N_HISTORY``,) the running statistics of ``features.laser.HISTORY_NAMES`` over the track's
    observations so far, this scan's included (``FrontEnd._history``)."""
    extents: RunningExtents | None = None
    """Their state when the front end keeps a running median (``extent_statistic``) by the
    reference path (``FrontEnd.pooled_extents`` False); else None."""
    extents_slot: int = -1
    """The track's slot in the front end's ``RunningExtentsPool`` (the median's default path); -1: none."""
    heading_slot: int = -1
    """The track's row in its front end's ``HeadingStore`` (``heading_odom``); -1: none (ended, or
    a buffer of no front end: ``heading_odom`` then is the value last held)."""
    store: HeadingStore | None = field(default=None, repr=False, compare=False)
    _held: np.ndarray | None = field(default=None, repr=False, compare=False)
    edge_occluded: list[bool] = field(default_factory=list, repr=False, compare=False)
    """Per observation (as ``points_odom_m``): whether its segment has an occluded edge
    (``stamps.features.occluded_edges``; the labeller's ``occluded_frac``)."""
    _occluded_count: tuple[int, int] = field(default=(0, 0), repr=False, compare=False)

    def occluded_share(self) -> float:
        """The share of ``edge_occluded`` that is True (0 before any): the laser feature
        ``occluded_frac`` at a sample, counted over the flags not seen at the last call only."""
        seen, count = self._occluded_count
        flags = self.edge_occluded
        n = len(flags)
        if n > seen:
            count += sum(flags[seen:])
            self._occluded_count = (n, count)
        return count / n if n else 0.0

    @property
    def heading_odom(self) -> np.ndarray | None:
        """(2,) unit direction of the track's last velocity estimate at or above the heading speed
        (odom), held while the track is slower; None before it first was. Read from the front
        end's ``HeadingStore`` (the one store every path writes; a copy), or the value held when
        the track ended."""
        if self.store is None or self.heading_slot < 0:
            return self._held
        return self.store.get(self.heading_slot)

    @heading_odom.setter
    def heading_odom(self, value: np.ndarray | None) -> None:
        if self.store is None or self.heading_slot < 0:
            self._held = None if value is None else np.array(value, dtype=np.float64)
        else:
            self.store.rows[self.heading_slot] = _NO_HEADING if value is None else value

    def add(self, obs: TrackObservation, odom_T_laser: Pose2D, points_odom_m: np.ndarray | None = None,
            sensor_odom_m: np.ndarray | None = None) -> None:
        """Append one observation; ``points_odom_m`` / ``sensor_odom_m``: its points and the
        sensor origin already in odom (the front end maps a whole scan's at once), else mapped here."""
        self.stamps_s.append(float(obs.stamp_s))
        self.points_odom_m.append(obs.odom_T_base.apply(obs.segment.points_base_m) if points_odom_m is None
                                  else points_odom_m)
        self.sensor_odom_m.append(np.array([odom_T_laser.x_m, odom_T_laser.y_m]) if sensor_odom_m is None
                                  else sensor_odom_m)
        self.speeds_mps.append(float(obs.speed_mps))
        self.max_speed_mps = max(self.max_speed_mps, float(obs.speed_mps))


@dataclass(frozen=True)
class SampleCandidate:
    """A tracked segment at a sample instant: its laser part, and its ROI crop if in view."""

    stamp_s: float
    track_id: int
    points_base_m: np.ndarray
    speed_mps: float
    max_speed_mps: float
    roi_rgb: np.ndarray | None
    roi_box: tuple[int, int, int, int] | None
    velocity_base_mps: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    """(2,) the track's mean velocity after this scan's update, in base_link (NaN: unknown)."""
    heading_base: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    """(2,) the heading of the laser features' extents, base_link (``FrontEnd._history``; NaN:
    none yet, the features then use the segment's principal axis)."""
    history: np.ndarray = field(default_factory=lambda: np.zeros(N_HISTORY))
    """(``N_HISTORY``,) the track's running statistics (``TrackBuffer.history``) at this scan."""
    occluded_frac: float = 0.0
    """The share of the track's observations so far, this one included, whose segment has an
    occluded edge (``TrackBuffer.occluded_share``; laser feature 16)."""


@dataclass(frozen=True)
class FrameResult:
    frame_index: int
    stamp_s: float
    odom_T_base: Pose2D
    observations: list[TrackObservation]
    samples: list[SampleCandidate]
    has_image: bool
    pose_estimated: bool
    velocities_base_mps: np.ndarray | None = None
    """(len(observations), 2) each observed track's velocity in base_link (``FrontEnd.velocities``)."""
    backfilled: Sequence[TrackObservation] = ()
    """Observations found this scan for young tracks at stamps before their births (the tracker's
    ``last_backfilled``, ``tracking/backfill.py``); each carries its own stamp and pose."""


class FrontEnd:
    """Stone Soup style: the detector, segmenter, tracker and ROI cutter are handed in.

    ``segmenter(points_base_m, beam_indices, p_dynamic, stamp_s) -> SegmentBatch | list[Segment]``
    (whatever ``tracker.step`` takes);
    ``roi_cutter(points_base_m, image_rgb) -> (crop, box) | None``; ``odometry`` (used only
    when a frame has no pose) has ``update(scan, p_dynamic) -> odom_T_laser``.
    """

    def __init__(self, calibration: Calibration, motion_detector, segmenter: Callable, tracker,
                 *, odometry=None, roi_cutter: Callable | None = None,
                 laser_sample_interval_s: float = 0.2, sample_min_interval_s: float = 0.0,
                 heading_min_speed_mps: float = HEADING_MIN_SPEED_MPS, extent_statistic: str = "median",
                 on_track_end: Callable[[TrackSummary, TrackBuffer | None], None] | None = None,
                 speed_estimator: str = "tracker", speed_window_s: float = 2.0,
                 speed_consistency_tol_m: float | None = 0.15, max_speed_hold_s: float = 0.0,
                 self_returns=None) -> None:
        if speed_estimator not in SPEED_ESTIMATORS:
            raise ValueError(f"speed_estimator must be one of {SPEED_ESTIMATORS}, got {speed_estimator!r}")
        if not max_speed_hold_s >= 0.0:
            raise ValueError(f"max_speed_hold_s must be >= 0, got {max_speed_hold_s}")
        self.max_speed_hold_s = float(max_speed_hold_s)
        """The samples' max_speed with the tracker's speed: the running max of the lowest speed
        of the last ``max_speed_hold_s`` (``HeldSpeedMax`` over ``TrackBuffer.speeds_mps``); 0 the
        running max of the per-scan speed (the paper's)."""
        self.speed_estimator = speed_estimator
        self._centroid_speeds = None if speed_estimator == "tracker" else \
            CentroidSpeeds(speed_window_s, consistency_tol_m=speed_consistency_tol_m)
        """The samples' speed / max_speed from the segments' centroids (features/laser_speed.py);
        None: the tracker's speed and its running max (``TrackBuffer.max_speed_mps``)."""
        self.calibration = calibration
        self.base_T_laser = calibration.base_T_laser.to_pose2d()
        self.laser_T_base = self.base_T_laser.inverse()
        self._base_cs = (float(np.cos(self.base_T_laser.yaw_rad)), float(np.sin(self.base_T_laser.yaw_rad)))
        """``Pose2D.apply``'s cos and sin of base_T_laser's yaw (numpy's), for ``_returns_base``."""
        self.motion_detector = motion_detector
        self.segmenter = segmenter
        self.tracker = tracker
        self.odometry = odometry
        self.self_returns = self_returns
        """``update(scan, odom_T_laser) -> (N,) bool | None``: the beams on the vehicle itself
        (``perception/self_returns.py``), left out of segmentation and scan odometry; None: none."""
        self.roi_cutter = roi_cutter
        self.laser_sample_interval_s = laser_sample_interval_s
        self.sample_min_interval_s = sample_min_interval_s
        self.heading_min_speed_mps = heading_min_speed_mps
        RunningExtents(extent_statistic)  # validates the name
        self.extent_statistic = extent_statistic
        self._extents_pool = RunningExtentsPool() if extent_statistic == "median" else None
        self._headings = HeadingStore()
        """The live tracks' held odom headings (``TrackBuffer.heading_odom`` reads them), one row
        each: the one store that every path reads and writes."""
        self.on_track_end = on_track_end
        self.buffers: dict[int, TrackBuffer] = {}
        self._slots_by_id = np.full((64, 2), -1, dtype=np.int64)
        """Per track id (row) its buffer's heading row and extents slot, -1: no buffer / none yet
        (``_track_arrays`` reads them for the whole scan in one call)."""
        self._last_laser_sample_s = -np.inf
        self._last_sample_s: dict[int, float] = {}
        self._last_odom_T_base = Pose2D.identity()
        self.n_pose_gaps = 0
        self._last_cs = (np.nan, np.nan, np.nan)

    redetect_registered = True
    """With scan odometry (a log without pose), P(dynamic) from the scan's registered pose: the
    detector runs again after the registration (False: from the constant-velocity prediction, as
    the registration's own exclusion of dynamic returns uses)."""
    fused_history = True
    """``_history`` with the running median as one compiled call (``_history_kernel``; False: the
    step-by-step calls, the same values)."""
    pooled_extents = True
    """The running median of the extents by one ``RunningExtentsPool`` call per scan (False: one
    ``RunningExtents`` per track, updated one by one: the reference, the same values)."""
    arrays_from_tracker = True
    """``_track_rows`` from the tracker's arrays of the scan's observations where it has them
    (``Tracker.last_observed``, ``_track_arrays``; False: read from the records, the same values)."""
    split_one_call = True
    """Where only numpy's ``arctan2`` differs from libm's (:data:`_HYPOT_EXACT`), ``_track_rows``'s
    split path as one compiled call unless a row needs the principal axis (``_tracks_split_kernel``;
    False: three calls with numpy's ``hypot`` between them, the same values)."""

    def _cos_sin(self, yaw_rad: float) -> tuple[float, float]:
        """``(np.cos(yaw_rad), np.sin(yaw_rad))`` as floats, kept for the last yaw asked (a scan
        asks three times for its pose's)."""
        yaw = float(yaw_rad)
        last = self._last_cs
        if last[0] != yaw or (yaw == 0.0 and math.copysign(1.0, yaw) != math.copysign(1.0, last[0])):
            # NaN: computed anew; -0.0 and 0.0 apart (their sines differ in sign)
            last = self._last_cs = (yaw, float(np.cos(yaw)), float(np.sin(yaw)))
        return last[1], last[2]

    def _pose(self, frame: Frame) -> tuple[Pose2D, bool]:
        """The log's pose; else the odometry's prediction; else (a gap in the log's poses) the
        last pose held."""
        if frame.odom_T_base is not None:
            self._last_odom_T_base = frame.odom_T_base
            return frame.odom_T_base, False
        if self.odometry is None:
            self.n_pose_gaps += 1
            return self._last_odom_T_base, False
        return self.odometry.predict(frame.scan.stamp_s).compose(self.laser_T_base), True

    def _laser_pose(self, odom_T_base: Pose2D) -> Pose2D:
        """``odom_T_base.compose(self.base_T_laser)``, the same values: its cos and sin (numpy's)
        from ``_cos_sin`` (the scan asks again for them), the yaw's wrap with Python floats (whose
        ``%`` is numpy's)."""
        c, s = self._cos_sin(odom_T_base.yaw_rad)
        b = self.base_T_laser
        return Pose2D(odom_T_base.x_m + c * b.x_m - s * b.y_m, odom_T_base.y_m + s * b.x_m + c * b.y_m,
                      (float(odom_T_base.yaw_rad) + b.yaw_rad + math.pi) % _TWO_PI - math.pi)

    def process(self, frame: Frame) -> FrameResult:
        scan = frame.scan
        odom_T_base, estimated = self._pose(frame)
        odom_T_laser = self._laser_pose(odom_T_base)
        p_dynamic = self.motion_detector.update(scan, odom_T_laser)
        own = None if self.self_returns is None else self.self_returns.update(scan, odom_T_laser)
        points_base, beams = self._returns_base(scan)  # (the scan's returns: the same whatever its pose)
        keep = None if own is None else ~own[beams]  # the vehicle's own returns: no segment, no registration
        if estimated:
            odom_T_laser = self.odometry.update(scan, p_dynamic if keep is None else np.where(keep, p_dynamic, 1.0))
            if self.redetect_registered:  # the scan's evidence again, from where it was registered
                self.motion_detector.forget_last()
                p_dynamic = self.motion_detector.update(scan, odom_T_laser)
            else:
                self.motion_detector.set_last_pose(odom_T_laser)
            odom_T_base = odom_T_laser.compose(self.laser_T_base)
        if keep is not None:
            points_base, beams, p_dynamic = points_base[keep], beams[keep], p_dynamic[keep]
        segments = self.segmenter(points_base, beams, p_dynamic, scan.stamp_s)
        observations = self.tracker.step(scan.stamp_s, segments, odom_T_base)
        rows = self._track_rows(observations, odom_T_base, odom_T_laser, scan) if observations else None
        if rows is None:  # the step-by-step calls (the reference; also no observation, mixed poses, empty segments)
            velocities = self.velocities(observations, odom_T_base)
            packed = _pack_observations(observations)
            bufs = self._buffer(observations, odom_T_laser, packed)
            headings, history = self._history(observations, velocities, odom_T_base, packed, bufs)
            packed = None
        else:
            velocities, headings, history, packed = rows
        if observations and packed is not _OCCLUSION_DONE:
            self._record_occlusion(scan, observations, packed)
        samples = self._samples(frame, observations, velocities, headings, history)
        self._flush_finished()
        out = object.__new__(FrameResult)  # FrameResult(...) without its frozen __init__ (nothing to check)
        out.__dict__.update(frame_index=frame.index, stamp_s=scan.stamp_s, odom_T_base=odom_T_base,
                            observations=observations, samples=samples, has_image=frame.image is not None,
                            pose_estimated=estimated, velocities_base_mps=velocities,
                            backfilled=getattr(self.tracker, "last_backfilled", ()))
        return out

    def _record_occlusion(self, scan, observations: list[TrackObservation],
                          packed: tuple[list, list, np.ndarray] | None = None) -> None:
        """Append each observation's edge-occlusion flag (``stamps.features.occluded_edges_packed``
        on this scan's ranges, one compiled call) to its track's buffer: a segment seen only in part
        shows extents that are lower bounds (the labeller's ``occluded_frac``). ``packed``: the
        observations' buffers, beam indices and counts as ``_track_rows`` gathered them (session 20:
        not gathered again, no buffer looked up again; ~3 us a scan)."""
        if packed is not None:
            bufs, beams, counts = packed
            flags = occluded_edges_packed(scan.ranges_m, np.concatenate(beams) if len(beams) > 1 else beams[0],
                                          counts).tolist()
            for buf, f in zip(bufs, flags, strict=True):
                buf.edge_occluded.append(f)
            return
        beams = [o.segment.beam_indices for o in observations]
        counts = np.fromiter(map(len, beams), dtype=np.int64, count=len(beams))
        flags = occluded_edges_packed(scan.ranges_m, np.concatenate(beams), counts).tolist()
        buffers = self.buffers
        for o, f in zip(observations, flags, strict=True):
            buf = buffers.get(o.track_id)
            if buf is not None:
                buf.edge_occluded.append(f)

    def _new_buffer(self, track_id: int) -> TrackBuffer:
        """A new track's buffer (in ``buffers``), with its row of the heading store."""
        buf = self.buffers[track_id] = TrackBuffer(track_id)
        buf.store = self._headings
        buf.heading_slot = self._headings.acquire()
        self._note_slots(buf)
        return buf

    def _track_rows(self, observations: list[TrackObservation], odom_T_base: Pose2D,
                    odom_T_laser: Pose2D, scan=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple] | None:
        """``velocities``, ``_buffer`` and ``_history`` (running median) of one scan's
        observations with one compiled call (``_tracks_kernel``) between two loops over them:
        (velocities, headings, history, (buffers, beam indices, counts) of the observations for
        ``_record_occlusion``), the same values and the same buffers bit for bit.
        None (nothing changed) where the step-by-step calls are needed: ``fused_history`` off,
        no extents pool, a non-exact extents build, observations of other poses, an empty segment."""
        pool = self._extents_pool
        if not (self.fused_history and self.pooled_extents and pool is not None):
            return None
        pose = observations[0].odom_T_base
        last = getattr(self.tracker, "last_observed", None)
        if (self.arrays_from_tracker and last is not None and last[0] is observations and last[4] is pose
                and last[1].shape[0] == len(observations)):  # the list the tracker returned, as it returned it
            return self._track_arrays(observations, odom_T_base, odom_T_laser, pool, last, scan)
        buffers = self.buffers
        arrays, counts, ends, tids, bufs, slots, hslots, beams = [], [], [], [], [], [], [], []
        n_pts = 0
        new = False
        for o in observations:  # the observations' points, counts and buffers (made as _buffer makes them)
            seg = o.segment
            pts = seg.points_base_m
            m = pts.shape[0]
            if o.odom_T_base is not pose or m == 0:
                return None
            arrays.append(pts)
            beams.append(seg.beam_indices)
            counts.append(m)
            n_pts += m
            ends.append(n_pts)
            tid = o.track_id
            tids.append(tid)
            buf = buffers.get(tid)
            if buf is None:
                buf = self._new_buffer(tid)
            bufs.append(buf)
            hslots.append(buf.heading_slot)
            slot = buf.extents_slot
            slots.append(slot)
            new = new or slot < 0
        slots = self._slots(bufs) if new else np.array(slots, dtype=np.int64)
        want = np.array(tids, dtype=np.int64)
        hslots = np.array(hslots, dtype=np.int64)
        counts = np.array(counts, dtype=np.int64)
        pts = np.ascontiguousarray(np.concatenate(arrays) if len(arrays) > 1 else arrays[0], dtype=np.float64)
        out = self._rows_kernels(odom_T_base, pose, pool, want, hslots, slots, pts, counts)
        if out is None:
            return None
        vel, odom_pts, headings, history = out
        return self._buffer_rows(observations, odom_T_laser, bufs, ends, odom_pts, vel, headings, history,
                                 (bufs, beams, counts))

    def _rows_kernels(self, odom_T_base: Pose2D, pose: Pose2D, pool: RunningExtentsPool, want: np.ndarray,
                      hslots: np.ndarray, slots: np.ndarray, pts: np.ndarray, counts: np.ndarray,
                      reserved: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """``_track_rows``' compiled part: (velocities, odom points, headings, history), or None
        where a row needs the step-by-step calls (a principal axis of a segment never seen).
        ``reserved``: the pool is known to have room for ``slots`` (``pool.reserve`` is skipped)."""
        tracker = self.tracker
        ids = np.asarray(tracker.track_ids, dtype=np.int64) if hasattr(tracker, "state_estimates") else _NO_IDS
        vel_odom = _NO_VEL if ids.size == 0 else np.ascontiguousarray(tracker.state_estimates()[1], dtype=np.float64)
        cv, sv = self._cos_sin(odom_T_base.yaw_rad)
        cp, sp = self._cos_sin(pose.yaw_rad)
        if not reserved:
            pool.reserve(slots)
        store = self._headings.rows
        if _laser.AXIS_EXTENTS_EXACT:
            vel, odom_pts, headings, unit, fresh, history = _tracks_kernel(
                ids, want, vel_odom, cv, sv, pts, counts, cp, sp, float(pose.x_m), float(pose.y_m), store, hslots,
                slots, float(self.heading_min_speed_mps), pool._along, pool._across, pool._count, pool._last,
                float(pool.min_points))
        else:  # numpy's hypot, arctan2, cos, sin may differ from libm's here: they stay numpy calls, between
            ok = False  # compiled parts
            if self.split_one_call and _HYPOT_EXACT:  # session 16: one call unless a row needs numpy's arctan2
                n, e = want.shape[0], np.empty  # the kernel's arrays, written into (_tracks_split_into)
                vel, odom_pts, headings, unit, fresh, mom, done, norm, history = (
                    e((n, 2)), e((pts.shape[0], 2)), e((n, 2)), e((n, 2)), e(n, dtype=np.bool_), e((2, n)),
                    e(n, dtype=np.bool_), e(n), e((n, pool._last.shape[1])))
                ok = _tracks_split_into(
                    ids, want, vel_odom, cv, sv, pts, counts, cp, sp, float(pose.x_m), float(pose.y_m), store,
                    hslots, float(self.heading_min_speed_mps), slots, pool._along, pool._across, pool._count,
                    pool._last, float(pool.min_points), vel, odom_pts, headings, unit, fresh, mom, done, norm, history)
            else:
                vel, odom_pts, held = _tracks_head_kernel(
                    ids, want, vel_odom, cv, sv, pts, cp, sp, float(pose.x_m), float(pose.y_m), store, hslots)
                headings, unit, fresh, mom, done = _tracks_mid_kernel(
                    held, vel, np.hypot(vel[:, 0], vel[:, 1]), cv, sv, float(self.heading_min_speed_mps), pts,
                    counts)
                norm = np.hypot(headings[:, 0], headings[:, 1])
            if not ok:
                h = headings.copy()  # as laser.heading_extents_reference: its norms, its principal axes
                bad = ~(np.isfinite(norm) & (norm > 0))
                if bad.any():
                    if (bad & ~done).any():  # a row whose moments were not taken (never seen): the reference
                        return None
                    theta = 0.5 * np.arctan2(mom[0], mom[1])
                    h[bad, 0] = np.cos(theta)[bad]
                    h[bad, 1] = np.sin(theta)[bad]
                    norm[bad] = 1.0
                history = _tracks_tail_kernel(pts, counts, h, norm, unit, fresh, store, hslots, pool._along,
                                              pool._across, pool._count, pool._last, slots, float(pool.min_points))
        return vel, odom_pts, headings, history

    point_views = True
    """``_buffer_rows`` appends each observation's points as a view of the scan's one array of them
    (the rows kernel's, which nothing else holds), not as a copy of its rows (False: copies, the
    same values; ``tests/pipeline/test_speed10_exact.py``). Why: ~16 observations a scan on the
    bench's crowded log, a slice and a copy each (~0.5 us of the loop's ~1.3 us an observation).
    Session 23, in the stream (``tests/pipeline/frontend_probe.py``, load ~4): ``_buffer_rows``
    25.0 / 25.5 / 29.7 / 21.3 -> 21.2 / 20.3 / 21.0 / 18.5 us a scan (front ends by turns); two
    front ends in one process scan by scan (10-12 rounds, three runs, load 2.7-5.5): "other"
    -0.018 / -0.019 / -0.014 ms a scan, the whole scan -0.034 / -0.005 / +0.008 (within its noise).
    What it costs: a scan's array of points lives until the last track observed in it ends (a
    few KB a scan of a live track's lifetime: ~45 MB for a track over a 600 s log at worst)."""

    def _buffer_rows(self, observations: list[TrackObservation], odom_T_laser: Pose2D, bufs: list[TrackBuffer],
                     ends: list, odom_pts: np.ndarray, vel: np.ndarray, headings: np.ndarray, history: np.ndarray,
                     packed: tuple, flags: list | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple]:
        """``_track_rows``' appends to the observations' buffers (``bufs``, in their order; ``ends``
        the cumulated point counts; ``flags``: their edge-occlusion flags, appended too when given);
        returns ``_track_rows``' result. ``odom_pts`` is the scan's own array (its rows are handed
        out as views, :attr:`point_views`)."""
        sensor = np.array([odom_T_laser.x_m, odom_T_laser.y_m])
        views = self.point_views
        a = 0
        for obs, buf, e, row, f in zip(observations, bufs, ends, history,
                                       (None,) * len(observations) if flags is None else flags, strict=True):
            # _buffer's appends (TrackBuffer.add written out), then _history's heading and row
            buf.stamps_s.append(float(obs.stamp_s))
            buf.points_odom_m.append(odom_pts[a:e] if views else odom_pts[a:e].copy())
            buf.sensor_odom_m.append(sensor)
            speed = float(obs.speed_mps)
            buf.speeds_mps.append(speed)
            if speed > buf.max_speed_mps:
                buf.max_speed_mps = speed
            buf.history = row  # (the fresh headings are in the store already)
            if f is not None:
                buf.edge_occluded.append(f)
            a = e
        return vel, headings, history, packed

    def _track_arrays(self, observations: list[TrackObservation], odom_T_base: Pose2D, odom_T_laser: Pose2D,
                      pool: RunningExtentsPool, last: tuple, scan=None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple] | None:
        """``_track_rows`` from the tracker's arrays of the scan's observations
        (``Tracker.last_observed``: track ids, segment indices, batch, pose), not from the records:
        the points, beams and counts gathered from the batch in one call (``_gather_kernel``), the
        buffers' heading rows and extents slots read by track id (``_slots_of_kernel`` on
        ``_slots_by_id``), so the one loop over the observations left is the buffers' appends,
        the edge-occlusion flags of ``scan`` (``_record_occlusion``'s) among them (the result's last
        item is then ``_OCCLUSION_DONE``); the same values and buffers bit for bit
        (``tests/pipeline/test_speed8_exact.py``)."""
        _, want, seg, batch, pose = last
        n = want.shape[0]
        hslots, slots = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        flags = np.empty(n, dtype=np.bool_)
        ranges = _NO_RANGES  # the edge-occlusion flags in the same call where they are recorded here
        if scan is not None and "_record_occlusion" not in self.__dict__:
            r = scan.ranges_m
            if type(r) is np.ndarray and r.dtype == _F8 and r.ndim == 1 and r.shape[0] and r.flags.c_contiguous:
                ranges = r
        pts, beams, counts, ends, empty, missing, occ_ok, room = _gather_slots_kernel(  # one call (session 22)
            batch.points_base_m, batch.beam_indices, batch.bounds, seg, self._slots_by_id, want, hslots, slots,
            ranges, _OCCLUSION_MARGIN_M, flags, pool._count, pool._along.shape[1])
        if empty:
            return None
        buffers = self.buffers
        if missing:  # a new track (or one without slots yet)
            for k in (hslots < 0).nonzero()[0].tolist():  # in the observations' order, as _track_rows / _slots
                tid = int(want[k])
                buf = buffers.get(tid)
                if buf is None:
                    buf = self._new_buffer(tid)
                if buf.extents_slot < 0:
                    buf.extents_slot = pool.acquire()
                    self._note_slots(buf)
                hslots[k], slots[k] = buf.heading_slot, buf.extents_slot
        out = self._rows_kernels(odom_T_base, pose, pool, want, hslots, slots, pts, counts, room)
        if out is None:
            return None
        vel, odom_pts, headings, history = out
        bufs = [buffers[t] for t in want.tolist()]
        if scan is None or "_record_occlusion" in self.__dict__:  # (a caller's own occlusion record: it runs)
            return self._buffer_rows(observations, odom_T_laser, bufs, ends.tolist(), odom_pts, vel, headings,
                                     history, (bufs, [beams], counts))
        if ranges is _NO_RANGES or not occ_ok:  # (not a float64 row of ranges; bad input: its error)
            flags = occluded_edges_packed(scan.ranges_m, beams, counts)
        return self._buffer_rows(observations, odom_T_laser, bufs, ends.tolist(), odom_pts, vel, headings, history,
                                 _OCCLUSION_DONE, flags.tolist())

    def _note_slots(self, buf: TrackBuffer) -> None:
        """Keep ``buf``'s heading row and extents slot in ``_slots_by_id`` (grown by doubling; an id
        of ``_MAX_SLOT_IDS`` or more, or below 0, is not kept: ``_track_arrays`` then finds its
        buffer by its id, the same slots)."""
        tid = buf.track_id
        if not 0 <= tid < _MAX_SLOT_IDS:
            return
        by_id = self._slots_by_id
        if tid >= by_id.shape[0]:
            grown = np.full((min(max(2 * by_id.shape[0], tid + 1), _MAX_SLOT_IDS), 2), -1, dtype=np.int64)
            grown[:by_id.shape[0]] = by_id
            by_id = self._slots_by_id = grown
        by_id[tid, 0], by_id[tid, 1] = buf.heading_slot, buf.extents_slot

    def velocities(self, observations: list[TrackObservation], odom_T_base: Pose2D) -> np.ndarray:
        """(n, 2) the observed tracks' mean velocities after this scan's update (the tracker's
        ``state_estimates``, odom), rotated into base_link at this scan; NaN rows for a track the
        tracker no longer holds (deleted at this scan) or a tracker without state estimates."""
        out = np.empty((len(observations), 2))
        out.fill(np.nan)  # np.full without its Python-level wrapper
        if not observations or not hasattr(self.tracker, "state_estimates"):
            return out
        ids = np.asarray(self.tracker.track_ids, dtype=np.int64)
        if ids.size == 0:
            return out
        _, vel_odom = self.tracker.state_estimates()
        want = np.array([o.track_id for o in observations], dtype=np.int64)
        c, s = self._cos_sin(odom_T_base.yaw_rad)
        _velocities_kernel(ids, want, np.ascontiguousarray(vel_odom, dtype=np.float64), float(c), float(s), out)
        return out

    def _history(self, observations: list[TrackObservation], velocities: np.ndarray,
                 odom_T_base: Pose2D, packed: tuple[np.ndarray, np.ndarray] | None = None,
                 bufs: list[TrackBuffer] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per observation (after ``_buffer``): the heading of its laser extents (n, 2) base_link,
        and its track's running statistics (n, ``N_HISTORY``) with this scan included.

        The heading is the track's velocity when its speed is at least ``heading_min_speed_mps``,
        else the last such velocity's direction (held in odom, so the ego's turning does not turn
        it), else NaN (no heading yet: the extents use the segment's principal axis). Causal: only
        this and earlier scans of the track are used, so a sample's features are known online.
        ``packed``: the observations' points stacked and their counts (``_pack_observations``);
        ``bufs``: the observations' buffers in their order (``_buffer``'s), else looked up here.
        """
        n = len(observations)
        if n == 0:
            return np.zeros((0, 2)), np.zeros((0, N_HISTORY))
        c, s = self._cos_sin(odom_T_base.yaw_rad)
        if bufs is None:
            bufs = [self.buffers[o.track_id] for o in observations]
        hslots = np.array([b.heading_slot for b in bufs], dtype=np.int64)
        held = self._headings.rows[hslots]  # NaN rows: none held
        pts, counts = _pack_observations(observations) if packed is None else packed
        if (self.fused_history and self.pooled_extents and self._extents_pool is not None
                and _laser.AXIS_EXTENTS_EXACT and np.count_nonzero(counts) == n):  # no empty segment
            return self._history_fused(bufs, hslots, held, velocities, float(c), float(s), pts, counts)
        speed = np.hypot(velocities[:, 0], velocities[:, 1])
        headings, unit = np.empty((n, 2)), np.empty((n, 2))
        fresh = np.empty(n, dtype=bool)
        _headings_kernel(held, np.ascontiguousarray(velocities, dtype=np.float64), speed, float(c), float(s),
                         float(self.heading_min_speed_mps), headings, unit, fresh)
        current = np.empty((n, N_HISTORY))
        current[:, :2] = (heading_extents_packed(pts, counts, headings) if counts.min() > 0
                          else heading_extents_batch([o.segment.points_base_m for o in observations], headings))
        current[:, 2] = counts
        history = np.empty((n, N_HISTORY))
        if self.extent_statistic == "max":
            _maximum_kernel(np.array([b.history for b in bufs]), current, history)
        elif self.pooled_extents:  # the running median of the extents, one compiled call
            self._extents_pool.update(self._slots(bufs), current, history)
        else:  # features.laser.RunningExtents per track: the reference
            rows = []
            for b, cur in zip(bufs, current.tolist(), strict=True):
                if b.extents is None:
                    b.extents = RunningExtents(self.extent_statistic)
                rows.append(b.extents.update(*cur))
            history[:] = rows
        self._headings.rows[hslots[fresh]] = unit[fresh]
        for b, row in zip(bufs, history, strict=True):
            b.history = row
        return headings, history

    def _slots(self, bufs: list[TrackBuffer]) -> np.ndarray:
        """(n,) int64 the buffers' slots in the running-median pool, a new track's taken now."""
        slots = [b.extents_slot for b in bufs]
        if min(slots) < 0:
            for k, b in enumerate(bufs):
                if b.extents_slot < 0:
                    b.extents_slot = slots[k] = self._extents_pool.acquire()
                    self._note_slots(b)
        return np.array(slots, dtype=np.int64)

    def _history_fused(self, bufs: list[TrackBuffer], hslots: np.ndarray, held: np.ndarray, velocities: np.ndarray, c: float,
                       s: float, pts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``_history`` (running median) as one compiled call (``_history_kernel``)."""
        n = len(bufs)
        pool = self._extents_pool
        slot_arr = self._slots(bufs)
        pool.reserve(slot_arr)
        headings, unit, history = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, N_HISTORY))
        fresh = np.empty(n, dtype=bool)
        _history_kernel(held, np.ascontiguousarray(velocities, dtype=np.float64), c, s,
                        float(self.heading_min_speed_mps), np.ascontiguousarray(pts, dtype=np.float64),
                        np.ascontiguousarray(counts, dtype=np.int64), pool._along, pool._across, pool._count,
                        pool._last, slot_arr, float(pool.min_points), headings, unit, fresh, history)
        self._headings.rows[hslots[fresh]] = unit[fresh]
        for b, row in zip(bufs, history, strict=True):
            b.history = row
        return headings, history

    def _returns(self, scan) -> tuple[np.ndarray, np.ndarray]:
        """(points (M, 2) laser frame, beam indices (M,)) of the scan's returns: the motion
        detector's own (``last_points_laser_m``, ``last_beam_indices``) when it has them for
        this scan, else projected here."""
        valid = scan.valid
        beams = getattr(self.motion_detector, "last_beam_indices", None)
        points = getattr(self.motion_detector, "last_points_laser_m", None)
        if beams is not None and points is not None and beams.shape[0] == points.shape[0] \
                and beams.shape[0] == np.count_nonzero(valid) and (beams.shape[0] == 0 or valid[beams].all()):
            return points, beams
        return scan.points_laser(), np.flatnonzero(valid)

    def _returns_base(self, scan) -> tuple[np.ndarray, np.ndarray]:
        """(points (M, 2) base_link, beam indices (M,)) of the scan's returns: ``_returns``
        mapped by ``base_T_laser.apply``, in one compiled call when the motion detector has this
        scan's returns (``_returns_kernel``: the same check and the same values bit for bit)."""
        beams = getattr(self.motion_detector, "last_beam_indices", None)
        points = getattr(self.motion_detector, "last_points_laser_m", None)
        if (isinstance(beams, np.ndarray) and isinstance(points, np.ndarray) and beams.dtype == _I8
                and points.dtype == _F8 and points.ndim == 2 and points.shape[1] == 2
                and beams.ndim == 1 and beams.shape[0] == points.shape[0] and scan.ranges_m.dtype == _F8):
            c, s = self._base_cs
            ok, out = _returns_kernel(np.ascontiguousarray(scan.ranges_m), np.ascontiguousarray(beams),
                                      np.ascontiguousarray(points), c, s, float(self.base_T_laser.x_m),
                                      float(self.base_T_laser.y_m))
            if ok:
                return out, beams
        points_laser, beams = self._returns(scan)
        return self.base_T_laser.apply(points_laser), beams

    def _buffer(self, observations: list[TrackObservation], odom_T_laser: Pose2D,
                packed: tuple[np.ndarray, np.ndarray] | None = None) -> list[TrackBuffer]:
        """Add the scan's observations to their tracks' buffers; their points are mapped into
        odom in one call when they share the scan's pose (they do: the tracker passes it on).
        Each buffer gets its own copy of its points; the sensor origin (never written) is shared.
        ``packed``: the observations' points stacked and their counts (``_pack_observations``).
        Returns the observations' buffers, in their order (for ``_history``)."""
        if not observations:
            return []
        pose = observations[0].odom_T_base
        shared = all(o.odom_T_base is pose for o in observations)
        if shared:
            sensor = np.array([odom_T_laser.x_m, odom_T_laser.y_m])
            pts, counts = _pack_observations(observations) if packed is None else packed
            c, s = self._cos_sin(pose.yaw_rad)
            odom_pts = _apply_kernel(np.ascontiguousarray(pts, dtype=np.float64), c, s, float(pose.x_m),
                                     float(pose.y_m))
            ends = np.cumsum(counts).tolist()
        buffers = self.buffers
        bufs = []
        a = 0
        for k, obs in enumerate(observations):
            buf = buffers.get(obs.track_id)
            if buf is None:
                buf = self._new_buffer(obs.track_id)
            bufs.append(buf)
            if shared:  # TrackBuffer.add with the points and sensor given, written out (~25 a scan)
                e = ends[k]
                buf.stamps_s.append(float(obs.stamp_s))
                buf.points_odom_m.append(odom_pts[a:e].copy())
                buf.sensor_odom_m.append(sensor)
                speed = float(obs.speed_mps)
                buf.speeds_mps.append(speed)
                if speed > buf.max_speed_mps:  # max(buf.max_speed_mps, speed): the first unless the second is larger
                    buf.max_speed_mps = speed
                a = e
            else:
                buf.add(obs, odom_T_laser)
        return bufs

    def _samples(self, frame: Frame, observations: list[TrackObservation], velocities: np.ndarray,
                 headings: np.ndarray, history: np.ndarray) -> list[SampleCandidate]:
        """At a camera frame (or, laser-only, every ``laser_sample_interval_s``) one sample per
        tracked segment; a track is sampled at most every ``sample_min_interval_s``.
        ``velocities`` and ``headings`` (n, 2) base_link, ``history`` (n, N_HISTORY) per
        observation (``velocities``, ``_history``)."""
        t = frame.scan.stamp_s
        if self.roi_cutter is not None:
            if frame.image is None:
                return []
        elif t - self._last_laser_sample_s < self.laser_sample_interval_s - _STAMP_EPS_S:
            return []
        else:
            self._last_laser_sample_s = t
        chosen = [(o, k) for k, o in enumerate(observations)
                  if t - self._last_sample_s.get(o.track_id, -np.inf) >= self.sample_min_interval_s - _STAMP_EPS_S]
        if not chosen:
            return []
        image_rgb = None
        if self.roi_cutter is not None and frame.image is not None:
            try:
                image_rgb = frame.image.decode()
            except ValueError as e:
                log.warning("%s: image skipped", e)
        out = []
        for o, k in chosen:
            self._last_sample_s[o.track_id] = t
            crop = box = None
            if image_rgb is not None:
                cut = self.roi_cutter(o.segment.points_base_m, image_rgb)
                if cut is not None:
                    crop, box = cut
            buf = self.buffers[o.track_id]
            if self._centroid_speeds is None:
                speed = float(o.speed_mps)
                hold = self.max_speed_hold_s
                max_speed = buf.max_speed_mps if hold <= 0.0 else \
                    buf.held_speed.update(buf.stamps_s, buf.speeds_mps, hold)
            else:
                speed, max_speed = self._centroid_speeds.update(o.track_id, buf.stamps_s, buf.points_odom_m)
                if self.speed_estimator == "centroid_max":
                    speed = float(o.speed_mps)
            sample = object.__new__(SampleCandidate)  # SampleCandidate(...) without its frozen __init__
            sample.__dict__.update(stamp_s=t, track_id=o.track_id, points_base_m=o.segment.points_base_m,
                                   speed_mps=speed, max_speed_mps=max_speed,
                                   roi_rgb=crop, roi_box=box, velocity_base_mps=velocities[k].copy(),
                                   heading_base=headings[k].copy(), history=history[k].copy(),
                                   occluded_frac=buf.occluded_share())
            out.append(sample)
        return out

    def _flush_finished(self) -> None:
        for summary in self.tracker.pop_finished():
            self._end(summary)

    def finish(self) -> None:
        """End of log: end every live track."""
        self.tracker.finish()
        self._flush_finished()

    def _end(self, summary: TrackSummary) -> None:
        buf = self.buffers.pop(summary.track_id, None)
        if 0 <= summary.track_id < self._slots_by_id.shape[0]:
            self._slots_by_id[summary.track_id] = -1
        if buf is not None and buf.extents_slot >= 0:
            self._extents_pool.release(buf.extents_slot)
            buf.extents_slot = -1
        if buf is not None and buf.heading_slot >= 0:  # the heading it held, kept by the buffer from now on
            buf._held = self._headings.release(buf.heading_slot)
            buf.heading_slot = -1
            buf.store = None
        self._last_sample_s.pop(summary.track_id, None)
        if self._centroid_speeds is not None:
            self._centroid_speeds.release(summary.track_id)
        if self.on_track_end is not None:
            self.on_track_end(summary, buf)
