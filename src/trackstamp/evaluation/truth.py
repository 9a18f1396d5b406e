"""True labels for a run's observations, samples and tracks, by the Contract 2 rule.

An observation (a track updated by a segment at a scan) belongs to the object whose box, grown
by 0.3 m, holds most of the segment's returns at that scan (``association``). A track's true
object is the one most of its observations belong to; its true label is that object's, and it
is *moving* when that object's median ground speed over those observations exceeds
``moving_speed_mps``. Ground-truth rows are matched to scans by stamp (nearest within
``stamp_tolerance_s``), so logs whose truth was sampled on the same clock work unchanged.
Every observation is associated at once (``association``'s rule, the same figures as one call
per scan; the demo's 22,500 scans took ~8 s one by one).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from trackstamp.geometry.boxes import points_in_boxes_paired

MOVING_SPEED_MPS = 0.3


def _gt_stamp_index(gt: pd.DataFrame, t_s: np.ndarray, tolerance_s: float) -> np.ndarray:
    """For each query stamp, the nearest ground-truth stamp (NaN when farther than tolerance)."""
    stamps = np.unique(gt["t_s"].to_numpy())
    if stamps.size == 0:
        return np.full(t_s.shape, np.nan)
    j = np.clip(np.searchsorted(stamps, t_s), 1, max(stamps.size - 1, 1))
    lo = stamps[np.maximum(j - 1, 0)]
    hi = stamps[np.minimum(j, stamps.size - 1)]
    near = np.where(np.abs(t_s - lo) <= np.abs(hi - t_s), lo, hi)
    return np.where(np.abs(near - t_s) <= tolerance_s, near, np.nan)


def observation_truth(observations: pd.DataFrame, groundtruth: pd.DataFrame,
                      stamp_tolerance_s: float = 1e-3) -> pd.DataFrame:
    """Per observation row: ``gt_object_id`` (None: no object), ``gt_label``, ``gt_speed_mps``.

    ``observations`` needs ``t_s`` and the segment's returns as ``points_x_m``/``points_y_m``
    list columns (base_link), as ``trackstamp run`` writes them.
    """
    obs = observations
    gt_t = _gt_stamp_index(groundtruth, obs["t_s"].to_numpy(dtype=np.float64), stamp_tolerance_s)
    ids: list[object | None] = [None] * len(obs)
    g_order = np.argsort(groundtruth["t_s"].to_numpy(), kind="stable")
    g_t = groundtruth["t_s"].to_numpy()[g_order]
    g_xy = groundtruth[["x_m", "y_m"]].to_numpy(dtype=np.float64)[g_order]
    g_box = [groundtruth[c].to_numpy(dtype=np.float64)[g_order] for c in ("yaw_rad", "length_m", "width_m")]
    g_ids = groundtruth["object_id"].to_numpy(dtype=object)[g_order]
    order = np.argsort(gt_t, kind="stable")
    valid = order[~np.isnan(gt_t[order])]
    if valid.size:
        with np.errstate(invalid="ignore"):  # a NaN return: NaN centroid and distances, as one scan at a time
            owner = _owners(valid, gt_t, g_t, g_xy, g_box, obs["points_x_m"].to_numpy(),
                            obs["points_y_m"].to_numpy())
        for i, b in zip(valid.tolist(), owner.tolist(), strict=True):
            if b >= 0:
                ids[i] = g_ids[b]
    key = groundtruth.set_index(["t_s", "object_id"])
    labels = np.full(len(obs), None, dtype=object)
    speeds = np.full(len(obs), np.nan)
    have = [i for i, o in enumerate(ids) if o is not None]
    if have:
        idx = pd.MultiIndex.from_arrays([gt_t[have], [ids[i] for i in have]])
        sub = key.loc[idx]
        labels[have] = sub["label"].to_numpy()
        speeds[have] = sub["speed_mps"].to_numpy(dtype=np.float64)
    # the ids on obs' own index: a Series on a fresh one would be aligned on it (other rows' ids)
    return pd.DataFrame({"gt_object_id": pd.Series(ids, dtype=object, index=obs.index), "gt_label": labels,
                         "gt_speed_mps": speeds}, index=obs.index)


_TESTS_PER_CHUNK = 4_000_000  # (return, box) tests held in memory at once


def _owners(valid: np.ndarray, gt_t: np.ndarray, g_t: np.ndarray, g_xy: np.ndarray, g_box: list,
            px: np.ndarray, py: np.ndarray, margin_m: float = 0.3, min_fraction: float = 0.5) -> np.ndarray:
    """``associate_point_sets_to_boxes`` for every observation ``valid`` (sorted by ground-truth
    stamp ``gt_t``) against the boxes of its stamp at once: the owning row of the stamp-sorted
    ground truth, -1 for none. The same figures, element by element, as one call per scan; a
    (set, box) pair too far apart for any return to lie in the box is not tested (count 0)."""
    lo = np.searchsorted(g_t, gt_t[valid], side="left")
    n_box = np.searchsorted(g_t, gt_t[valid], side="right") - lo
    xs, ys = px[valid].tolist(), py[valid].tolist()
    sizes = np.fromiter((len(x) for x in xs), dtype=np.int64, count=len(xs))
    pts = np.column_stack([np.concatenate(xs).astype(np.float64, copy=False),
                           np.concatenate(ys).astype(np.float64, copy=False)]) if sizes.sum() else np.zeros((0, 2))
    pt_set = np.repeat(np.arange(valid.size), sizes)
    pt_first = np.cumsum(sizes) - sizes
    # centroids as the per-scan rule sums them (returns in order), and each set's radius about it
    centroids = np.zeros((valid.size, 2))
    np.add.at(centroids, pt_set, pts)
    centroids /= np.maximum(sizes, 1)[:, None]
    radius = np.zeros(valid.size)
    if pts.size:
        np.maximum.at(radius, pt_set, np.hypot(*(pts - centroids[pt_set]).T))
    pair_set = np.repeat(np.arange(valid.size), n_box)  # (set, box) pairs, boxes in stamp order
    pair_box = np.repeat(lo, n_box) + (np.arange(pair_set.size) - np.repeat(np.cumsum(n_box) - n_box, n_box))
    dist = np.linalg.norm(centroids[pair_set] - g_xy[pair_box], axis=-1)
    reach = np.hypot(0.5 * g_box[1] + margin_m, 0.5 * g_box[2] + margin_m)  # farthest point of a grown box
    maybe = ~(dist > (radius[pair_set] + reach[pair_box]) * (1 + 1e-9) + 1e-9) & (sizes[pair_set] > 0)  # NaN: test
    counts = np.zeros(pair_set.size, dtype=np.int64)
    todo = np.flatnonzero(maybe)
    tests = sizes[pair_set[todo]]
    ends = np.cumsum(tests)
    start = 0
    while start < todo.size:  # returns of each set inside each grown box, in chunks
        stop = max(int(np.searchsorted(ends, ends[start] - tests[start] + _TESTS_PER_CHUNK, side="right")), start + 1)
        t = tests[start:stop]
        t_pair = np.repeat(todo[start:stop], t)
        t_pt = pt_first[pair_set[t_pair]] + (np.arange(t_pair.size) - np.repeat(np.cumsum(t) - t, t))
        b = pair_box[t_pair]
        inside = points_in_boxes_paired(pts[t_pt], g_xy[b], g_box[0][b], g_box[1][b], g_box[2][b], margin_m=margin_m)
        counts[todo[start:stop]] = np.add.reduceat(inside.astype(np.int64), np.cumsum(t) - t) if t.size else 0
        start = stop
    # tie-break by centre distance: subtract a fraction < 1 so it never beats a count difference
    score = counts - 0.5 * dist / (1.0 + dist)
    # the first best box of each set (the first NaN if any, as argmax)
    best = np.maximum.reduceat(score, np.cumsum(n_box) - n_box)
    nan_best = np.isnan(best)[pair_set]
    cand = np.flatnonzero(np.where(nan_best, np.isnan(score), score == best[pair_set]))
    first = cand[np.r_[True, pair_set[cand][1:] != pair_set[cand][:-1]]]
    ok = (sizes > 0) & (counts[first] > min_fraction * sizes)
    return np.where(ok, pair_box[first], -1)

def track_truth(observations: pd.DataFrame, obs_truth: pd.DataFrame,
                moving_speed_mps: float = MOVING_SPEED_MPS) -> pd.DataFrame:
    """Per track: its majority object, label, purity (share of its observations on that object),
    and whether that object was moving. Tracks with no observation on any object get None."""
    df = pd.DataFrame({"track_id": observations["track_id"].to_numpy(),
                       "oid": obs_truth["gt_object_id"].to_numpy(),
                       "label": obs_truth["gt_label"].to_numpy(),
                       "speed": obs_truth["gt_speed_mps"].to_numpy()})
    n_obs = df.groupby("track_id").size()
    on = df[df["oid"].notna()].copy()
    on["oid_key"] = on["oid"].astype(str)
    rows = []
    for tid, g in on.groupby("track_id", sort=True):
        counts = g.groupby("oid_key").size()
        best = counts.idxmax()
        gb = g[g["oid_key"] == best]
        rows.append((tid, gb["oid"].iloc[0], gb["label"].iloc[0], counts.max() / n_obs[tid],
                     bool(np.nanmedian(gb["speed"].to_numpy(dtype=np.float64)) > moving_speed_mps)
                     if gb["speed"].notna().any() else False))
    out = pd.DataFrame(rows, columns=["track_id", "gt_object_id", "gt_label", "gt_purity", "gt_moving"])
    all_ids = pd.DataFrame({"track_id": n_obs.index.to_numpy()})
    out = all_ids.merge(out, on="track_id", how="left")
    out["gt_moving"] = out["gt_moving"].astype("boolean").fillna(False).astype(bool)
    return out
