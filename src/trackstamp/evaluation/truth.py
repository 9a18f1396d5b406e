"""True labels for a run's observations, samples and tracks, by the Contract 2 rule.

An observation (a track updated by a segment at a scan) belongs to the object whose box, grown
by 0.3 m, holds most of the segment's returns at that scan (``association``). A track's true
object is the one most of its observations belong to; its true label is that object's, and it
is *moving* when that object's median ground speed over those observations exceeds
``moving_speed_mps``. Ground-truth rows are matched to scans by stamp (nearest within
``stamp_tolerance_s``), so logs whose truth was sampled on the same clock work unchanged.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from trackstamp.evaluation.association import associate_point_sets_to_boxes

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
    px = obs["points_x_m"].to_numpy()
    py = obs["points_y_m"].to_numpy()
    order = np.argsort(gt_t, kind="stable")
    valid = order[~np.isnan(gt_t[order])]
    if valid.size:
        splits = np.flatnonzero(np.diff(gt_t[valid])) + 1
        for group in np.split(valid, splits):
            lo, hi = np.searchsorted(g_t, gt_t[group[0]], side="left"), np.searchsorted(g_t, gt_t[group[0]], side="right")
            sets = [np.column_stack([np.asarray(px[i], dtype=np.float64), np.asarray(py[i], dtype=np.float64)])
                    for i in group]
            owners = associate_point_sets_to_boxes(sets, g_xy[lo:hi], *(b[lo:hi] for b in g_box), g_ids[lo:hi].tolist())
            for i, oid in zip(group.tolist(), owners, strict=True):
                ids[i] = oid
    key = groundtruth.set_index(["t_s", "object_id"])
    labels = np.full(len(obs), None, dtype=object)
    speeds = np.full(len(obs), np.nan)
    have = [i for i, o in enumerate(ids) if o is not None]
    if have:
        idx = pd.MultiIndex.from_arrays([gt_t[have], [ids[i] for i in have]])
        sub = key.loc[idx]
        labels[have] = sub["label"].to_numpy()
        speeds[have] = sub["speed_mps"].to_numpy(dtype=np.float64)
    return pd.DataFrame({"gt_object_id": pd.Series(ids, dtype=object), "gt_label": labels,
                         "gt_speed_mps": speeds}, index=obs.index)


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
