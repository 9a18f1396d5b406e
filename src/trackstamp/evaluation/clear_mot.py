"""CLEAR MOT events of a whole sequence at once, in motmetrics' events-table format.

Written by hand because motmetrics' ``MOTAccumulator.update`` costs ~0.3 ms per frame (set
differences, ``isin`` and a Hungarian solve in every call, events appended row by row): the
demo's 22,500 scans times the 8 evaluated subsets made ~40 s per scoring. Here every event that
does not depend on earlier frames (RAW rows, misses, false positives) is built with array
operations over all frames; only the matching, whose state runs from frame to frame, is a Python
loop, over the frames that have a candidate pair, and it needs no solver when a frame's open
pairs are unambiguous (each object and hypothesis in at most one of them).

The table is the one ``MOTAccumulator(auto_id=False).events`` (motmetrics 1.4.0) holds after one
``update`` per frame, row for row (event ids, order, distances), so that
``motmetrics.metrics.create().compute`` computes MOTA, IDF1, fragmentations, ... from it. Per
frame (Bernardin & Stiefelhagen 2008, as motmetrics implements it):

1. RAW rows: one empty row; one per finite (object, hypothesis) distance, object-major; one per
   object, then per hypothesis, in no finite pair.
2. An object whose last assigned hypothesis is present at a finite distance: MATCH.
3. The other objects and hypotheses: minimum-cost assignment over the finite distances, solved by
   motmetrics' own LAP solver on the matrix motmetrics would build (so ties break the same way).
   A pair whose object was last assigned another hypothesis is a SWITCH (ASCEND before it when the
   hypothesis was never matched); a pair whose hypothesis was last assigned in this step to another
   object adds a TRANSFER (MIGRATE before it when the object was never matched); else MATCH.
4. Objects left: MISS; hypotheses left: FP.

motmetrics' ``max_switch_time`` is not supported (its default, no limit, is what this does).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from motmetrics.lap import linear_sum_assignment

__all__ = ["EVENT_TYPES", "clear_mot_events"]

EVENT_TYPES = ("RAW", "FP", "MISS", "SWITCH", "MATCH", "TRANSFER", "ASCEND", "MIGRATE")  # motmetrics' order
_RAW, _FP, _MISS, _SWITCH, _MATCH, _TRANSFER, _ASCEND, _MIGRATE = range(len(EVENT_TYPES))
_ABSENT = object()  # "no entry" in the matching state (any id, 0 included, is a value)


def _frame_starts(frame: np.ndarray, frames: np.ndarray) -> np.ndarray:
    return np.searchsorted(frame, frames, side="left")


def clear_mot_events(obj_frame: np.ndarray, obj_id: np.ndarray, hyp_frame: np.ndarray, hyp_id: np.ndarray,
                     pair_obj: np.ndarray, pair_hyp: np.ndarray, pair_dist: np.ndarray,
                     frames: np.ndarray | None = None) -> pd.DataFrame:
    """The events table of a sequence, as motmetrics' accumulator would hold it.

    ``obj_frame, obj_id`` (O,): each object occurrence's integer frame id and numeric object id,
    sorted by frame (within a frame in the order an ``update`` call would list them); ``hyp_frame,
    hyp_id`` (H,) likewise for hypotheses (ids unique within a frame). ``pair_obj, pair_hyp,
    pair_dist`` (P,): the candidate pairs, indices into the occurrences of one frame and their
    distance; other pairs, and non-finite distances, are "do not pair". ``frames``: the frame ids
    to record, sorted (default: every frame with an object or a hypothesis); an empty frame still
    gets its RAW row, as an ``update`` with no ids does.
    """
    obj_frame = np.asarray(obj_frame, dtype=np.int64).reshape(-1)
    hyp_frame = np.asarray(hyp_frame, dtype=np.int64).reshape(-1)
    obj_id = np.asarray(obj_id).reshape(-1)
    hyp_id = np.asarray(hyp_id).reshape(-1)
    pair_obj = np.asarray(pair_obj, dtype=np.int64).reshape(-1)
    pair_hyp = np.asarray(pair_hyp, dtype=np.int64).reshape(-1)
    pair_dist = np.asarray(pair_dist, dtype=np.float64).reshape(-1)
    n_obj, n_hyp = obj_frame.size, hyp_frame.size
    if obj_id.size != n_obj or hyp_id.size != n_hyp:
        raise ValueError("clear_mot_events: ids and frames differ in length")
    if not (pair_obj.size == pair_hyp.size == pair_dist.size):
        raise ValueError("clear_mot_events: pair arrays differ in length")
    if np.any(np.diff(obj_frame) < 0) or np.any(np.diff(hyp_frame) < 0):
        raise ValueError("clear_mot_events: occurrences are not sorted by frame")
    if pair_obj.size and (pair_obj.min() < 0 or pair_obj.max() >= n_obj
                          or pair_hyp.min() < 0 or pair_hyp.max() >= n_hyp):
        raise ValueError("clear_mot_events: a pair index is out of range")
    if np.any(obj_frame[pair_obj] != hyp_frame[pair_hyp]):
        raise ValueError("clear_mot_events: a pair joins occurrences of different frames")
    dup = np.lexsort((hyp_id, hyp_frame))
    same = (hyp_frame[dup][1:] == hyp_frame[dup][:-1]) & (hyp_id[dup][1:] == hyp_id[dup][:-1])
    if same.any():
        k = dup[1:][same][0]
        raise ValueError(f"clear_mot_events: hypothesis {hyp_id[k]} twice in frame {hyp_frame[k]}")
    all_frames = np.union1d(obj_frame, hyp_frame)
    if frames is None:
        frames = all_frames
    else:
        frames = np.asarray(frames, dtype=np.int64).reshape(-1)
        if np.any(np.diff(frames) <= 0):
            raise ValueError("clear_mot_events: frames are not sorted and unique")
        if not np.isin(all_frames, frames).all():
            raise ValueError("clear_mot_events: an object or hypothesis lies in a frame not in frames")

    finite = np.isfinite(pair_dist)
    pair_obj, pair_hyp, pair_dist = pair_obj[finite], pair_hyp[finite], pair_dist[finite]
    order = np.lexsort((pair_hyp, pair_obj))  # object-major within each frame, as np.where on a matrix
    pair_obj, pair_hyp, pair_dist = pair_obj[order], pair_hyp[order], pair_dist[order]
    if pair_obj.size > 1 and np.any((pair_obj[1:] == pair_obj[:-1]) & (pair_hyp[1:] == pair_hyp[:-1])):
        raise ValueError("clear_mot_events: a pair is given twice")

    ev_o, ev_h, ev_d, ev_type, matched_o, matched_h = _match(obj_frame, obj_id, hyp_frame, hyp_id,
                                                             pair_obj, pair_hyp, pair_dist)
    paired_o = np.bincount(pair_obj, minlength=n_obj) > 0
    paired_h = np.bincount(pair_hyp, minlength=n_hyp) > 0
    is_matched_o = np.zeros(n_obj, dtype=bool)
    is_matched_o[matched_o] = True
    is_matched_h = np.zeros(n_hyp, dtype=bool)
    is_matched_h[matched_h] = True
    ev_o = np.asarray(ev_o, dtype=np.int64)

    # Rows of every block, sorted at the end by (frame, block, rank within block).
    obj_f = obj_id.astype(np.float64)
    hyp_f = hyp_id.astype(np.float64)
    o_idx = np.arange(n_obj)
    h_idx = np.arange(n_hyp)
    nan_o, nan_h = np.full(n_obj, np.nan), np.full(n_hyp, np.nan)
    blocks = [  # (frame, rank, type, oid, hid, distance)
        (frames, np.zeros(frames.size, np.int64), _RAW, np.full(frames.size, np.nan), np.full(frames.size, np.nan),
         np.full(frames.size, np.nan)),
        (obj_frame[pair_obj], np.arange(pair_obj.size), _RAW, obj_f[pair_obj], hyp_f[pair_hyp], pair_dist),
        (obj_frame[~paired_o], o_idx[~paired_o], _RAW, obj_f[~paired_o], nan_o[~paired_o], nan_o[~paired_o]),
        (hyp_frame[~paired_h], h_idx[~paired_h], _RAW, nan_h[~paired_h], hyp_f[~paired_h], nan_h[~paired_h]),
        (obj_frame[ev_o], np.arange(ev_o.size), np.asarray(ev_type, dtype=np.int8), obj_f[ev_o],
         hyp_f[np.asarray(ev_h, dtype=np.int64)], np.asarray(ev_d, dtype=np.float64)),
        (obj_frame[~is_matched_o], o_idx[~is_matched_o], _MISS, obj_f[~is_matched_o], nan_o[~is_matched_o],
         nan_o[~is_matched_o]),
        (hyp_frame[~is_matched_h], h_idx[~is_matched_h], _FP, nan_h[~is_matched_h], hyp_f[~is_matched_h],
         nan_h[~is_matched_h]),
    ]
    frame = np.concatenate([b[0] for b in blocks])
    rank = np.concatenate([b[1] for b in blocks])
    block = np.concatenate([np.full(b[0].size, i, dtype=np.int8) for i, b in enumerate(blocks)])
    etype = np.concatenate([np.broadcast_to(np.asarray(b[2], dtype=np.int8), b[0].shape) for b in blocks])
    oid = np.concatenate([b[3] for b in blocks])
    hid = np.concatenate([b[4] for b in blocks])
    dist = np.concatenate([b[5] for b in blocks])
    order = np.lexsort((rank, block, frame))
    frame, etype, oid, hid, dist = frame[order], etype[order], oid[order], hid[order], dist[order]
    event = np.arange(frame.size) - _frame_starts(frame, frame)

    df = pd.concat([pd.Series(pd.Categorical.from_codes(etype, categories=list(EVENT_TYPES)), name="Type"),
                    pd.Series(oid, dtype=float, name="OId"), pd.Series(hid, dtype=float, name="HId"),
                    pd.Series(dist, dtype=float, name="D")], axis=1)
    df.index = pd.MultiIndex.from_arrays([frame, event], names=["FrameId", "Event"])
    return df


def _match(obj_frame, obj_id, hyp_frame, hyp_id, pair_obj, pair_hyp, pair_dist):
    """Steps 2-3 over the frames with candidate pairs: the MATCH / SWITCH / TRANSFER / ASCEND /
    MIGRATE events in order, as (object index, hypothesis index, distance, type) lists, and the
    matched object and hypothesis indices."""
    ev_o: list[int] = []
    ev_h: list[int] = []
    ev_d: list[float] = []
    ev_type: list[int] = []
    matched_o: list[int] = []
    matched_h: list[int] = []
    if pair_obj.size == 0:
        return ev_o, ev_h, ev_d, ev_type, matched_o, matched_h
    pf = obj_frame[pair_obj]
    cut = np.flatnonzero(np.diff(pf)) + 1
    starts = np.concatenate([[0], cut]).tolist()
    ends = np.concatenate([cut, [pf.size]]).tolist()
    seg_frames = pf[starts]
    o_first = _frame_starts(obj_frame, seg_frames).tolist()
    h_first = _frame_starts(hyp_frame, seg_frames).tolist()
    o_count = (np.searchsorted(obj_frame, seg_frames, side="right") - np.asarray(o_first)).tolist()
    h_count = (np.searchsorted(hyp_frame, seg_frames, side="right") - np.asarray(h_first)).tolist()
    po, ph, pdist = pair_obj.tolist(), pair_hyp.tolist(), pair_dist.tolist()
    oid, hid = obj_id.tolist(), hyp_id.tolist()

    last_hyp: dict = {}  # object id -> hypothesis last assigned (motmetrics' m)
    last_obj: dict = {}  # hypothesis id -> object last assigned in step 3 (res_m)
    obj_matched: set = set()  # object ids ever matched (last_match)
    hyp_matched: set = set()  # hypothesis ids ever matched (hypHistory)

    for s, (a, b) in enumerate(zip(starts, ends, strict=True)):
        used_o: set = set()
        used_h: set = set()
        # 2. carry forward: hypothesis ids are unique in a frame, so an object has at most one
        # pair with its last hypothesis; objects in order, as motmetrics scans them
        if last_hyp:
            for k in range(a, b):
                o, h = oid[po[k]], hid[ph[k]]
                if last_hyp.get(o, _ABSENT) == h and ph[k] not in used_h:
                    used_o.add(po[k])
                    used_h.add(ph[k])
                    obj_matched.add(o)
                    hyp_matched.add(h)
                    ev_o.append(po[k])
                    ev_h.append(ph[k])
                    ev_d.append(pdist[k])
                    ev_type.append(_MATCH)
        if used_o:
            rest = [k for k in range(a, b) if po[k] not in used_o and ph[k] not in used_h]
        else:
            rest = list(range(a, b))
        if not rest:
            matched_o.extend(used_o)
            matched_h.extend(used_h)
            continue
        # 3. assignment: a set of disjoint pairs is its own optimum (motmetrics' expensive edges
        # make every solver take as many finite pairs as it can), in row order as the solvers return
        if len({po[k] for k in rest}) < len(rest) or len({ph[k] for k in rest}) < len(rest):
            rest = _solve(rest, po, ph, pdist, o_first[s], o_count[s], h_first[s], h_count[s])
        for k in rest:
            i, j = po[k], ph[k]
            o, h = oid[i], hid[j]
            prev = last_hyp.get(o, _ABSENT)
            switch = prev is not _ABSENT and prev != h
            if switch and h not in hyp_matched:
                ev_o.append(i)
                ev_h.append(j)
                ev_d.append(pdist[k])
                ev_type.append(_ASCEND)
            owner = last_obj.get(h, _ABSENT)
            if owner is not _ABSENT and owner != o:
                if o not in obj_matched:
                    ev_o.append(i)
                    ev_h.append(j)
                    ev_d.append(pdist[k])
                    ev_type.append(_MIGRATE)
                ev_o.append(i)
                ev_h.append(j)
                ev_d.append(pdist[k])
                ev_type.append(_TRANSFER)
            hyp_matched.add(h)
            obj_matched.add(o)
            ev_o.append(i)
            ev_h.append(j)
            ev_d.append(pdist[k])
            ev_type.append(_SWITCH if switch else _MATCH)
            used_o.add(i)
            used_h.add(j)
            last_hyp[o] = h
            last_obj[h] = o
        matched_o.extend(used_o)
        matched_h.extend(used_h)
    return ev_o, ev_h, ev_d, ev_type, matched_o, matched_h


def _solve(rest, po, ph, pdist, o0, n_o, h0, n_h) -> list[int]:
    """The pairs (indices into ``po``) motmetrics' LAP solver assigns, in its order, on the frame's
    full (objects, hypotheses) matrix with every other entry NaN."""
    cost = np.full((n_o, n_h), np.nan)
    where = {}
    for k in rest:
        i, j = po[k] - o0, ph[k] - h0
        cost[i, j] = pdist[k]
        where[(i, j)] = k
    rids, cids = linear_sum_assignment(cost)
    return [where[(i, j)] for i, j in zip(rids.tolist(), cids.tolist(), strict=True) if np.isfinite(cost[i, j])]
