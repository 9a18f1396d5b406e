"""Tracking evaluation: CLEAR MOT (motmetrics) with the distance to the ground-truth *box*.

A track is seen at its segment centroid, which lies on the near sides of an object: ~1.5 m
from a car's centre. So the distance from a hypothesis to an object is the distance to the
object's box (0 inside it), and a match needs that distance <= ``match_threshold_m`` (1 m).

Subsets (moving objects, one class) are evaluated with "don't care" regions, as KITTI does
with its DontCare boxes: objects outside the subset (static ones, other classes, labels other
than bike/pedestrian/car, objects out of the evaluated field of view) are not counted as
misses, and a hypothesis that lies near such an object (within the match threshold, and
nearer to it than to any object of the subset) is dropped instead of being counted as a false
positive. Hypotheses outside the field of view / range are dropped; objects outside it become
don't-care. The field of view is about base_link: bearing ``atan2(y, x)``, range ``hypot``,
of the box centre for objects and of the centroid for hypotheses.

"Moving" means ``speed_mps > moving_speed_mps`` (0.3 m/s by default) in that ground-truth
row: an object that stops for a while is don't-care while it stands. Without a
``speed_mps`` column the moving figures are None.

Per class: when the observations carry a non-null ``label`` column, a class's subset holds only
the hypotheses of that label; without labels, per-class figures leave false positives out.

Persistency is scored per track: the truth is "the track follows a moving object" when more
than half of its (evaluated) observations lie within the match threshold of a moving object's
box (nearest box); the prediction is the track's *final* ``persistent`` flag. Written by hand
around motmetrics because its distance helpers only know points and IoU, not point-to-box.
"""

from __future__ import annotations

import logging
import math
import warnings

import motmetrics as mm
import numpy as np
import pandas as pd

from trackstamp.geometry.boxes import distance_points_to_boxes
from trackstamp.records import LABELS, Pose2D

__all__ = ["evaluate_tracking", "MOT_METRICS"]

log = logging.getLogger(__name__)

MOT_METRICS = ("mota", "motp", "idf1", "idp", "idr", "precision", "recall", "num_switches",
               "num_false_positives", "num_misses", "num_matches", "num_objects",
               "num_predictions", "num_unique_objects", "mostly_tracked", "partially_tracked",
               "mostly_lost", "num_fragmentations", "num_frames")

_TIME_KEY_SCALE = 1e6  # stamps are matched to the microsecond


def _time_keys(t_s: pd.Series) -> np.ndarray:
    return np.round(t_s.to_numpy(dtype=np.float64) * _TIME_KEY_SCALE).astype(np.int64)


def _in_view(x: np.ndarray, y: np.ndarray, max_range_m: float | None, fov_deg: float | None,
             base_T_sensor: Pose2D | None = None) -> np.ndarray:
    if base_T_sensor is not None and x.size:
        local = base_T_sensor.inverse().apply(np.column_stack([x, y]))
        x, y = local[:, 0], local[:, 1]
    ok = np.ones(x.shape, dtype=bool)
    if max_range_m is not None:
        ok &= np.hypot(x, y) <= max_range_m
    if fov_deg is not None:
        ok &= np.abs(np.arctan2(y, x)) <= 0.5 * np.deg2rad(fov_deg)
    return ok


def _clean(value: object) -> object:
    """JSON-ready: numpy scalars to Python, non-finite floats to None."""
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


class _Subset:
    """One evaluated subset: an accumulator fed frame by frame."""

    def __init__(self, name: str, keep_unmatched: bool = True) -> None:
        self.name = name
        self.keep_unmatched = keep_unmatched
        self.acc = mm.MOTAccumulator(auto_id=False)
        self.n_frames_used = 0

    def update(self, frame_id: int, hyp_ids: np.ndarray, hyp_in_view: np.ndarray,
               dist_subset: np.ndarray, dist_dontcare: np.ndarray, obj_ids: list,
               threshold: float) -> None:
        """``dist_subset`` (H, S) to the subset's objects, ``dist_dontcare`` (H, E) to the rest.

        A hypothesis out of view still counts when it matches an object in view (its centre is
        in view, the near side of its box need not be); one near a don't-care object is dropped.
        """
        if hyp_ids.size:
            inf = np.full(hyp_ids.size, np.inf)
            near_s = dist_subset.min(axis=1) if dist_subset.shape[1] else inf
            near_dc = dist_dontcare.min(axis=1) if dist_dontcare.shape[1] else inf
            keep = (hyp_in_view | (near_s <= threshold)) & ~((near_dc <= threshold) & (near_dc < near_s))
            if not self.keep_unmatched:
                keep &= near_s <= threshold
            hyp_ids, dist_subset = hyp_ids[keep], dist_subset[keep]
        if hyp_ids.size == 0 and len(obj_ids) == 0:
            return
        d = np.where(dist_subset <= threshold, dist_subset, np.nan).T  # (S, H)
        self.acc.update(list(obj_ids), hyp_ids.tolist(), d, frameid=frame_id)
        self.n_frames_used += 1


def _summaries(subsets: list[_Subset]) -> dict[str, dict | None]:
    out: dict[str, dict | None] = {}
    used = [s for s in subsets if s.n_frames_used > 0]
    for s in subsets:
        if s.n_frames_used == 0:
            out[s.name] = None
    if not used:
        return out
    mh = mm.metrics.create()
    with warnings.catch_warnings():
        # motmetrics divides by zero counts on empty subsets (a class never seen): those
        # figures are reported as None below, the warnings carry no extra information.
        warnings.simplefilter("ignore", RuntimeWarning)
        # compute() per subset, not compute_many(): the latter logs timings on the root logger
        for s in used:
            row = mh.compute(s.acc, metrics=list(MOT_METRICS), name=s.name, return_dataframe=False)
            out[s.name] = {m: _clean(row[m]) for m in MOT_METRICS}
    return out


def evaluate_tracking(observations: pd.DataFrame, groundtruth: pd.DataFrame, *,
                      match_threshold_m: float = 1.0, max_range_m: float | None = None,
                      fov_deg: float | None = None, moving_speed_mps: float = 0.3,
                      tracks: pd.DataFrame | None = None, base_T_sensor: Pose2D | None = None,
                      min_returns: int = 1, persistent_only: bool = False) -> dict:
    """CLEAR MOT and persistency figures of a run against Contract 2 ground truth.

    ``observations``: one row per track and scan (``t_s, track_id, x_m, y_m`` in base_link,
    optionally ``persistent``). ``groundtruth``: Contract 2 rows. ``tracks``: optional
    Contract 3 tracks table (``track_id, persistent``), which overrides the observations'
    ``persistent`` column for the persistency figures.
    Returns a plain dict: ``all``, ``moving``, ``per_class`` {label: ...}, ``moving_per_class``,
    ``persistency``, and the settings used. Each figure block holds ``MOT_METRICS``.
    ``base_T_sensor``: measure the field of view and range from this sensor pose in base_link
    (e.g. a laser on the front bumper) instead of base_link's origin. When the ground truth
    has an ``n_returns`` column (laser returns in the object's grown box at that scan), objects
    with fewer than ``min_returns`` are don't-care: fully occluded objects are not misses.
    ``persistent_only``: the hypotheses are the observations of tracks that end persistent
    (the tracks the rest of the pipeline uses); persistency figures still use every track.
    """
    obs = observations
    gt = groundtruth
    for col in ("t_s", "track_id", "x_m", "y_m"):
        if col not in obs.columns:
            raise ValueError(f"observations: missing column {col!r}")
    for col in ("t_s", "object_id", "label", "x_m", "y_m", "yaw_rad", "length_m", "width_m"):
        if col not in gt.columns:
            raise ValueError(f"groundtruth: missing column {col!r}")
    has_speed = "speed_mps" in gt.columns
    o_hyp = np.ones(len(obs), dtype=bool)  # observations used as hypotheses
    if persistent_only:
        final = _final_persistent(obs, tracks)
        if final is None:
            raise ValueError("persistent_only needs a persistent column (observations or tracks)")
        o_hyp = obs["track_id"].isin(final.index[final.astype(bool).to_numpy()]).to_numpy()

    obs_key = _time_keys(obs["t_s"]) if len(obs) else np.zeros(0, np.int64)
    gt_key = _time_keys(gt["t_s"]) if len(gt) else np.zeros(0, np.int64)
    keys = np.union1d(obs_key, gt_key)

    o_x, o_y = obs["x_m"].to_numpy(float), obs["y_m"].to_numpy(float)
    # motmetrics casts ids to float: hand it integer codes (ids may be strings, Contract 2)
    o_tid = pd.factorize(obs["track_id"])[0].astype(np.int64)
    o_view = _in_view(o_x, o_y, max_range_m, fov_deg, base_T_sensor)
    g_xy = gt[["x_m", "y_m"]].to_numpy(float)
    g_yaw, g_len, g_wid = (gt[c].to_numpy(float) for c in ("yaw_rad", "length_m", "width_m"))
    g_label = gt["label"].astype(str).to_numpy()
    g_ids = pd.factorize(gt["object_id"])[0].tolist()
    g_known = np.isin(g_label, LABELS)
    g_view = _in_view(g_xy[:, 0], g_xy[:, 1], max_range_m, fov_deg, base_T_sensor) & g_known
    if "n_returns" in gt.columns:
        g_view &= gt["n_returns"].to_numpy() >= min_returns
    g_moving = (gt["speed_mps"].to_numpy(float) > moving_speed_mps) if has_speed else np.zeros(len(gt), bool)

    # Subsets: name -> boolean mask over GT rows of the objects that count.
    masks: dict[str, np.ndarray] = {"all": g_view}
    if has_speed:
        masks["moving"] = g_view & g_moving
    for lab in LABELS:
        masks[f"class:{lab}"] = g_view & (g_label == lab)
        if has_speed:
            masks[f"moving:{lab}"] = g_view & (g_label == lab) & g_moving
    # Per class: hypotheses carry a class when observations have a non-null ``label``; then
    # only that class's hypotheses enter its subset. Without labels a false track has no
    # class, so per-class figures leave false positives out (misses, switches, MOTP count).
    o_label = obs["label"].astype(object).to_numpy() if "label" in obs.columns else None
    labelled = o_label is not None and bool(pd.notna(o_label).any())
    subsets = {name: _Subset(name, keep_unmatched=not name.startswith(("class:", "moving:")) or labelled)
               for name in masks}

    obs_order = np.argsort(obs_key, kind="stable")
    gt_order = np.argsort(gt_key, kind="stable")
    o_bounds = np.searchsorted(obs_key[obs_order], keys, side="left"), np.searchsorted(obs_key[obs_order], keys, side="right")
    g_bounds = np.searchsorted(gt_key[gt_order], keys, side="left"), np.searchsorted(gt_key[gt_order], keys, side="right")

    # Per observation: nearest GT box distance and whether that object is moving (persistency).
    obs_near_moving = np.zeros(len(obs), dtype=bool)
    obs_evaluated = np.zeros(len(obs), dtype=bool)

    for f in range(keys.size):  # one iteration per scan; the work inside is vectorised
        oi = obs_order[o_bounds[0][f]:o_bounds[1][f]]
        gi = gt_order[g_bounds[0][f]:g_bounds[1][f]]
        obs_evaluated[oi[o_view[oi]]] = True
        if gi.size and oi.size:
            dist = distance_points_to_boxes(np.column_stack([o_x[oi], o_y[oi]]), g_xy[gi],
                                            g_yaw[gi], g_len[gi], g_wid[gi])  # (H, G)
            nearest = np.argmin(dist, axis=1)
            near_d = dist[np.arange(oi.size), nearest]
            obs_near_moving[oi] = (near_d <= match_threshold_m) & g_moving[gi[nearest]] & g_known[gi[nearest]]
        else:
            dist = np.zeros((oi.size, gi.size))
        hyp_ids = o_tid[oi]
        for name, mask in masks.items():
            sel = mask[gi]
            h = o_hyp[oi]
            if labelled and name.startswith(("class:", "moving:")):
                h = h & (o_label[oi] == name.split(":", 1)[1])
            subsets[name].update(f, hyp_ids[h], o_view[oi][h], dist[h][:, sel], dist[h][:, ~sel],
                                 [g_ids[j] for j in gi[sel]], match_threshold_m)

    blocks = _summaries(list(subsets.values()))
    result: dict = {
        "match_threshold_m": float(match_threshold_m),
        "max_range_m": None if max_range_m is None else float(max_range_m),
        "fov_deg": None if fov_deg is None else float(fov_deg),
        "moving_speed_mps": float(moving_speed_mps),
        "base_T_sensor": None if base_T_sensor is None else [float(v) for v in base_T_sensor.as_array()],
        "min_returns": int(min_returns) if "n_returns" in gt.columns else None,
        "n_scans": int(keys.size),
        "all": blocks["all"],
        "moving": blocks.get("moving"),
        "per_class": {lab: blocks[f"class:{lab}"] for lab in LABELS},
        "moving_per_class": {lab: blocks.get(f"moving:{lab}") for lab in LABELS},
        "persistent_only": bool(persistent_only),
        "persistency": _persistency(obs, obs_evaluated, obs_near_moving, tracks),
    }
    return result


def _final_persistent(obs: pd.DataFrame, tracks: pd.DataFrame | None) -> pd.Series | None:
    """Each track's final ``persistent`` flag (tracks table first, else the last observation)."""
    if tracks is not None and "persistent" in tracks.columns:
        return tracks.set_index("track_id")["persistent"]
    if "persistent" in obs.columns and len(obs):
        return obs.sort_values("t_s", kind="stable").groupby("track_id")["persistent"].last()
    return None


def _persistency(obs: pd.DataFrame, evaluated: np.ndarray, near_moving: np.ndarray,
                 tracks: pd.DataFrame | None) -> dict | None:
    """Track-level precision / recall of the final ``persistent`` flag against "moving"."""
    final = _final_persistent(obs, tracks)
    if final is None:
        return None
    df = pd.DataFrame({"track_id": obs["track_id"].to_numpy(), "moving": near_moving})[evaluated]
    if df.empty:
        return None
    truth = df.groupby("track_id")["moving"].mean() > 0.5
    pred = final.reindex(truth.index).fillna(False).astype(bool)
    tp = int((pred & truth).sum())
    fp = int((pred & ~truth).sum())
    fn = int((~pred & truth).sum())
    n_moving = int(truth.sum())
    n_static = int((~truth).sum())
    return {
        "n_tracks": int(truth.size),
        "n_tracks_moving": n_moving,
        "n_tracks_static": n_static,
        "n_persistent": int(pred.sum()),
        "precision": _clean(tp / (tp + fp)) if tp + fp else None,
        "recall": _clean(tp / (tp + fn)) if tp + fn else None,
        "fraction_moving_persistent": _clean(tp / n_moving) if n_moving else None,
        "fraction_static_persistent": _clean(fp / n_static) if n_static else None,
    }
