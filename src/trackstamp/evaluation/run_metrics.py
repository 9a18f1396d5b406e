"""``trackstamp evaluate``: a run's figures against ground truth, for ``metrics.json``.

Tracking (CLEAR MOT, persistency), unsupervised track labels, and the classification of
samples and tracks. Truth comes from the Contract 2 rule (``truth``); accuracy is always
against true labels, over the rows that have one (a segment on no labelled object has none).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.evaluation.metrics import evaluate_tracking
from trackstamp.evaluation.truth import observation_truth, track_truth
from trackstamp.records import LABELS, Pose2D


def classification_scores(y_true: np.ndarray, y_pred: np.ndarray) -> dict:
    """Accuracy, the confusion matrix (rows true, columns predicted, in LABELS order) and
    per-class precision and recall; None figures where a class never occurs."""
    y_true = np.asarray(y_true, dtype=object)
    y_pred = np.asarray(y_pred, dtype=object)
    n = int(y_true.size)
    cm = np.zeros((len(LABELS), len(LABELS)), dtype=np.int64)
    for i, a in enumerate(LABELS):
        for j, b in enumerate(LABELS):
            cm[i, j] = int(np.sum((y_true == a) & (y_pred == b)))
    per_class = {}
    for i, c in enumerate(LABELS):
        tp, col, row = cm[i, i], cm[:, i].sum(), cm[i, :].sum()
        per_class[c] = {"precision": float(tp / col) if col else None,
                        "recall": float(tp / row) if row else None, "support": int(row)}
    return {"n": n, "accuracy": float(np.mean(y_true == y_pred)) if n else None,
            "confusion": cm.tolist(), "labels": list(LABELS), "per_class": per_class}


def evaluate_run_tables(tracks: pd.DataFrame, observations: pd.DataFrame, samples: pd.DataFrame,
                        groundtruth: pd.DataFrame, *, match_threshold_m: float = 1.0,
                        max_range_m: float | None = None, fov_deg: float | None = None,
                        moving_speed_mps: float = 0.3, base_T_sensor: Pose2D | None = None) -> dict:
    """All figures of a run. Tracking is scored twice: every track (``tracking``) and only the
    tracks confirmed persistent (``tracking_confirmed``, the tracker's output as a user sees it).
    The field of view and range are measured from ``base_T_sensor`` (the laser); ground-truth
    rows with ``n_returns`` 0 (fully occluded) are don't-care. A track's truth (its class, moving
    or not) comes from the segments that updated it, not from its ``backfilled`` rows; tracking
    scores every row."""
    own = observations[~observations["backfilled"].to_numpy(dtype=bool)] if "backfilled" in observations.columns \
        else observations
    obs_truth = observation_truth(own, groundtruth)
    ttruth = track_truth(own, obs_truth, moving_speed_mps=moving_speed_mps)
    tr = tracks.merge(ttruth, on="track_id", how="left")

    kw = dict(match_threshold_m=match_threshold_m, max_range_m=max_range_m, fov_deg=fov_deg,
              moving_speed_mps=moving_speed_mps, tracks=tracks[["track_id", "persistent"]],
              base_T_sensor=base_T_sensor)
    hyp = observations[[c for c in ("t_s", "track_id", "x_m", "y_m", "backfilled") if c in observations.columns]]
    # one after the other: ~5 s each on the demo's 22,500 scans; two worker processes cost more
    # (start-up, copying the ground truth) than they saved (measured 23 s vs 15 s under load)
    mot, mot_confirmed = (evaluate_tracking(hyp, groundtruth, persistent_only=p, **kw) for p in (False, True))

    labelled = tr["label_unsupervised"].notna() & tr["gt_label"].notna()
    moving_pers = labelled & tr["persistent"] & tr["gt_moving"]
    labels = {
        "persistent_tracks": int(tr["persistent"].sum()),
        "with_stamp_label": int(tr["label_unsupervised"].notna().sum()),
        "all_labelled": classification_scores(tr.loc[labelled, "gt_label"], tr.loc[labelled, "label_unsupervised"]),
        "moving_persistent": classification_scores(tr.loc[moving_pers, "gt_label"],
                                                   tr.loc[moving_pers, "label_unsupervised"]),
    }

    have = tr["gt_label"].notna()
    track_cls = {
        "all": classification_scores(tr.loc[have, "gt_label"], tr.loc[have, "label"]),
        "persistent": classification_scores(tr.loc[have & tr["persistent"], "gt_label"],
                                            tr.loc[have & tr["persistent"], "label"]),
    }

    key = pd.DataFrame({"t_s": own["t_s"], "track_id": own["track_id"], "gt_label": obs_truth["gt_label"]})
    s = samples.merge(key, on=["t_s", "track_id"], how="left")
    ok = s["gt_label"].notna()
    sample_cls = {}
    for name, mask in (("general", ok), ("persistent", ok & s["persistent"].astype(bool))):
        block = {"fused": classification_scores(s.loc[mask, "gt_label"], s.loc[mask, "label"])}
        for sensor in ("laser", "vision"):
            cols = [f"p_{sensor}_{c}" for c in LABELS]
            if all(c in s.columns for c in cols):
                p = s.loc[mask, cols].to_numpy(dtype=np.float64)
                have_p = ~np.isnan(p).any(axis=1)
                pred = np.array(LABELS, dtype=object)[np.argmax(np.nan_to_num(p[have_p], nan=-1), axis=1)]
                block[sensor] = classification_scores(s.loc[mask, "gt_label"].to_numpy()[have_p], pred)
        sample_cls[name] = block
    return {"tracking": mot, "tracking_confirmed": mot_confirmed, "labels": labels, "tracks": track_cls, "samples": sample_cls,
            "settings": {"match_threshold_m": match_threshold_m, "max_range_m": max_range_m, "fov_deg": fov_deg,
                         "moving_speed_mps": moving_speed_mps}}


def evaluate_run_dir(run_dir, groundtruth: pd.DataFrame, config) -> dict:
    """Read a run folder's tables and evaluate them with the config's evaluation settings."""
    from trackstamp.io.outputs import read_run_table

    ev = config.evaluation
    info = {}
    run_json = Path(run_dir) / "run.json"
    if run_json.is_file():
        info = json.loads(run_json.read_text())
    mount = Pose2D(*info["base_T_laser_2d"]) if "base_T_laser_2d" in info else None
    fov = ev.fov_deg if ev.fov_deg is not None else info.get("laser_fov_deg")
    return evaluate_run_tables(read_run_table(run_dir, "tracks.parquet"),
                               read_run_table(run_dir, "observations.parquet"),
                               read_run_table(run_dir, "samples.parquet"), groundtruth,
                               match_threshold_m=ev.match_threshold_m, max_range_m=ev.max_range_m,
                               fov_deg=fov, moving_speed_mps=ev.moving_speed_mps, base_T_sensor=mount)
