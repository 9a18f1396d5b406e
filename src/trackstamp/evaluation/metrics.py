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
around motmetrics because its distance helpers only know points and IoU, not point-to-box; the
per-frame events are built by ``clear_mot`` (motmetrics' accumulator, without its per-frame cost),
the figures by motmetrics from those events. Box distances are computed once for every
(observation, object) pair of equal stamps.
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass

import motmetrics as mm
import numpy as np
import pandas as pd

from trackstamp.evaluation.clear_mot import clear_mot_events
from trackstamp.geometry.boxes import distance_points_to_boxes_paired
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


@dataclass(frozen=True)
class _Pairs:
    """Every (observation, ground-truth row) pair of equal stamps and its box distance.

    Observations are taken in stamp order (rows of one stamp in table order): ``obs`` their
    rows, ``obs_frame`` / ``obs_id`` / ``obs_in_view`` per observation in that order. The pairs
    of an observation are consecutive, ``n_gt_of_obs`` of them, in the same order over the
    ground truth (``gt_sorted``): ``obs_pos`` (position in ``obs``), ``gt`` (row), ``dist``.
    """

    obs: np.ndarray
    obs_frame: np.ndarray
    obs_id: np.ndarray
    obs_in_view: np.ndarray
    n_gt_of_obs: np.ndarray
    gt_sorted: np.ndarray
    gt_frame: np.ndarray  # per ground-truth row
    gt_id: np.ndarray  # per ground-truth row
    obs_pos: np.ndarray
    gt: np.ndarray
    dist: np.ndarray


def _segment_min(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Minimum of each run of ``counts`` consecutive values (NaN if one is NaN, as ``min``; inf if empty)."""
    out = np.full(counts.size, np.inf)
    full = counts > 0
    if values.size:
        out[full] = np.minimum.reduceat(values, (np.cumsum(counts) - counts)[full])
    return out


def _subset_events(gt_in: np.ndarray, hyp_ok: np.ndarray, keep_unmatched: bool, pairs: _Pairs,
                   threshold: float) -> pd.DataFrame | None:
    """One subset's CLEAR MOT events (None when no frame has an object or hypothesis of it).

    ``gt_in``: the ground-truth rows that count; ``hyp_ok``: the observations that may be its
    hypotheses (per observation, in ``pairs.obs`` order). A hypothesis out of view still counts
    when it matches an object in view (its centre is in view, the near side of its box need not
    be); one near a don't-care object (nearer to it than to any object of the subset) is dropped.
    """
    in_s = gt_in[pairs.gt]
    near_s = _segment_min(np.where(in_s, pairs.dist, np.inf), pairs.n_gt_of_obs)
    near_dc = _segment_min(np.where(in_s, np.inf, pairs.dist), pairs.n_gt_of_obs)
    keep = hyp_ok & (pairs.obs_in_view | (near_s <= threshold)) & ~((near_dc <= threshold) & (near_dc < near_s))
    if not keep_unmatched:
        keep &= near_s <= threshold
    hyp_pos = np.full(keep.size, -1, dtype=np.int64)
    hyp_pos[keep] = np.arange(int(keep.sum()))
    obj_rows = pairs.gt_sorted[gt_in[pairs.gt_sorted]]
    obj_pos = np.full(gt_in.size, -1, dtype=np.int64)
    obj_pos[obj_rows] = np.arange(obj_rows.size)
    ok = in_s & keep[pairs.obs_pos] & (pairs.dist <= threshold)
    obj_frame, hyp_frame = pairs.gt_frame[obj_rows], pairs.obs_frame[keep]
    if obj_frame.size == 0 and hyp_frame.size == 0:
        return None
    return clear_mot_events(obj_frame, pairs.gt_id[obj_rows], hyp_frame, pairs.obs_id[keep],
                            obj_pos[pairs.gt[ok]], hyp_pos[pairs.obs_pos[ok]], pairs.dist[ok])


def _summaries(events: dict[str, pd.DataFrame | None]) -> dict[str, dict | None]:
    out: dict[str, dict | None] = {name: None for name, ev in events.items() if ev is None}
    used = {name: ev for name, ev in events.items() if ev is not None}
    if not used:
        return out
    mh = mm.metrics.create()
    with warnings.catch_warnings():
        # motmetrics divides by zero counts on empty subsets (a class never seen): those
        # figures are reported as None below, the warnings carry no extra information.
        warnings.simplefilter("ignore", RuntimeWarning)
        # compute() per subset, not compute_many(): the latter logs timings on the root logger
        for name, ev in used.items():
            row = mh.compute(ev, metrics=list(MOT_METRICS), name=name, return_dataframe=False)
            out[name] = {m: _clean(row[m]) for m in MOT_METRICS}
    return out


@dataclass(frozen=True)
class _Inputs:
    """The checked inputs as arrays (per observation ``o_*``, per ground-truth row ``g_*``), the
    stamps as integer keys (``keys``: all stamps, one frame each), and per subset the objects that
    count (``masks``), the observations that may be its hypotheses (``hyp_ok``) and whether a
    hypothesis on no object of it counts as a false positive (``keep_unmatched``)."""

    obs_key: np.ndarray
    gt_key: np.ndarray
    keys: np.ndarray
    o_x: np.ndarray
    o_y: np.ndarray
    o_tid: np.ndarray
    o_view: np.ndarray
    g_xy: np.ndarray
    g_yaw: np.ndarray
    g_len: np.ndarray
    g_wid: np.ndarray
    g_ids: np.ndarray
    g_known: np.ndarray
    g_moving: np.ndarray
    masks: dict
    hyp_ok: dict
    keep_unmatched: dict


def _inputs(obs: pd.DataFrame, gt: pd.DataFrame, *, max_range_m, fov_deg, moving_speed_mps, tracks,
            base_T_sensor, min_returns, persistent_only) -> _Inputs:
    """Check the tables (one-line errors naming the column or row) and gather them as arrays."""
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
    twice = pd.DataFrame({"key": obs_key, "track": o_tid}).duplicated().to_numpy()
    if twice.any():
        i = int(np.argmax(twice))
        raise ValueError(f"observations: track {obs['track_id'].iloc[i]!r} has two rows at t_s={obs['t_s'].iloc[i]}")
    o_view = _in_view(o_x, o_y, max_range_m, fov_deg, base_T_sensor)
    g_xy = gt[["x_m", "y_m"]].to_numpy(float)
    g_yaw, g_len, g_wid = (gt[c].to_numpy(float) for c in ("yaw_rad", "length_m", "width_m"))
    g_label = gt["label"].astype(str).to_numpy()
    g_ids = pd.factorize(gt["object_id"])[0].astype(np.int64)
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

    hyp_ok, keep_unmatched = {}, {}
    for name in masks:
        per_class = name.startswith(("class:", "moving:"))
        hyp_ok[name] = o_hyp & (o_label == name.split(":", 1)[1]) if labelled and per_class else o_hyp
        keep_unmatched[name] = not per_class or labelled
    return _Inputs(obs_key=obs_key, gt_key=gt_key, keys=keys, o_x=o_x, o_y=o_y, o_tid=o_tid, o_view=o_view,
                   g_xy=g_xy, g_yaw=g_yaw, g_len=g_len, g_wid=g_wid, g_ids=g_ids, g_known=g_known,
                   g_moving=g_moving, masks=masks, hyp_ok=hyp_ok, keep_unmatched=keep_unmatched)


def _all_pairs(inp: _Inputs) -> _Pairs:
    """Every (observation, ground-truth row) pair of one stamp, its box distance computed once."""
    o_frame, g_frame = np.searchsorted(inp.keys, inp.obs_key), np.searchsorted(inp.keys, inp.gt_key)
    obs_order = np.argsort(inp.obs_key, kind="stable")
    gt_order = np.argsort(inp.gt_key, kind="stable")
    g_count = np.bincount(g_frame, minlength=inp.keys.size)
    g_first = np.cumsum(g_count) - g_count
    n_pairs = g_count[o_frame[obs_order]]
    obs_pos = np.repeat(np.arange(obs_order.size), n_pairs)
    within = np.arange(obs_pos.size) - np.repeat(np.cumsum(n_pairs) - n_pairs, n_pairs)
    pair_gt = gt_order[np.repeat(g_first[o_frame[obs_order]], n_pairs) + within]
    pair_obs = obs_order[obs_pos]
    dist = distance_points_to_boxes_paired(np.column_stack([inp.o_x[pair_obs], inp.o_y[pair_obs]]),
                                           inp.g_xy[pair_gt], inp.g_yaw[pair_gt], inp.g_len[pair_gt],
                                           inp.g_wid[pair_gt])
    return _Pairs(obs=obs_order, obs_frame=o_frame[obs_order], obs_id=inp.o_tid[obs_order],
                  obs_in_view=inp.o_view[obs_order], n_gt_of_obs=n_pairs, gt_sorted=gt_order, gt_frame=g_frame,
                  gt_id=inp.g_ids, obs_pos=obs_pos, gt=pair_gt, dist=dist)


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
    Rows flagged in an optional ``backfilled`` column (found for a track before its birth) count
    for CLEAR MOT but not for whether the track follows a moving object.
    """
    inp = _inputs(observations, groundtruth, max_range_m=max_range_m, fov_deg=fov_deg,
                  moving_speed_mps=moving_speed_mps, tracks=tracks, base_T_sensor=base_T_sensor,
                  min_returns=min_returns, persistent_only=persistent_only)
    pairs = _all_pairs(inp)
    # Per observation: whether its nearest GT box (the first of equal ones) is a moving object
    # within the threshold (persistency); observations in view are the evaluated ones.
    obs_near_moving = np.zeros(len(observations), dtype=bool)
    near = _segment_min(pairs.dist, pairs.n_gt_of_obs)  # per observation in stamp order
    at_min = np.flatnonzero(pairs.dist == near[pairs.obs_pos])
    first = at_min[np.r_[True, pairs.obs_pos[at_min][1:] != pairs.obs_pos[at_min][:-1]]] if at_min.size else at_min
    g_near = pairs.gt[first]
    obs_near_moving[pairs.obs[pairs.obs_pos[first]]] = ((pairs.dist[first] <= match_threshold_m)
                                                        & inp.g_moving[g_near] & inp.g_known[g_near])

    events = {name: _subset_events(mask, inp.hyp_ok[name][pairs.obs], inp.keep_unmatched[name], pairs,
                                   match_threshold_m) for name, mask in inp.masks.items()}
    blocks = _summaries(events)
    result: dict = {
        "match_threshold_m": float(match_threshold_m),
        "max_range_m": None if max_range_m is None else float(max_range_m),
        "fov_deg": None if fov_deg is None else float(fov_deg),
        "moving_speed_mps": float(moving_speed_mps),
        "base_T_sensor": None if base_T_sensor is None else [float(v) for v in base_T_sensor.as_array()],
        "min_returns": int(min_returns) if "n_returns" in groundtruth.columns else None,
        "n_scans": int(inp.keys.size),
        "all": blocks["all"],
        "moving": blocks.get("moving"),
        "per_class": {lab: blocks[f"class:{lab}"] for lab in LABELS},
        "moving_per_class": {lab: blocks.get(f"moving:{lab}") for lab in LABELS},
        "persistent_only": bool(persistent_only),
        "persistency": _persistency(observations, inp.o_view & ~_backfilled(observations), obs_near_moving, tracks),
    }
    return result


def _backfilled(obs: pd.DataFrame) -> np.ndarray:
    """(n,) the rows a ``backfilled`` column flags (none without one)."""
    if "backfilled" not in obs.columns:
        return np.zeros(len(obs), dtype=bool)
    return obs["backfilled"].to_numpy(dtype=bool)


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
