"""Experiment helper (not a test module): why moving objects are missed by the front end.

For every ground-truth row of a moving object within 30 m and in view with laser returns, the
row is put in the first category that applies:
``confirmed`` (a persistent track within 1 m of its box), ``unconfirmed`` (only a track that
never became persistent), ``no_track_dynamic`` (a segment whose centroid is within 1 m and is
flagged dynamic, but no track), ``no_track_static`` (such a segment, not flagged dynamic),
``merged`` (returns of the object are in a segment whose centroid is farther than 1 m),
``no_segment`` (no return in the grown box: occluded by the evaluation's rule but not ours).

Run: ``/work/venv/bin/python tests/tracking/diagnose_misses.py LOG [LOG ...] [--set JSON]``
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
from frontend_harness import instrumented_stream, log_arguments  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.evaluation.truth import MOVING_SPEED_MPS
from trackstamp.geometry.boxes import distance_points_to_boxes
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.perception.motion import segment_dynamic_score


def stream_recording(log: Path, config: TrackstampConfig, a: np.ndarray, wrap_detector=None):
    """The pipeline's laser-only stream over ``log``, with every scan's SegmentBatch kept by
    stamp (rounded to the microsecond): ``(stream, batches)``. ``wrap_detector(update) ->
    update`` may wrap the motion detector's ``update`` too."""
    batches: dict[float, object] = {}

    def instrument(fe) -> None:
        seg = fe.segmenter

        def rec(points, beams, p_dyn, stamp_s):
            out = seg(points, beams, p_dyn, stamp_s)
            batches[round(float(stamp_s), 6)] = out
            return out

        fe.segmenter = rec
        if wrap_detector is not None:
            fe.motion_detector.update = wrap_detector(fe.motion_detector.update)

    stream = instrumented_stream(log, config, a, instrument)
    return stream, batches


def _usec(t: pd.Series) -> np.ndarray:
    return np.round(t.to_numpy(np.float64) * 1e6).astype(np.int64)


def diagnose(log: Path, config: TrackstampConfig, a: np.ndarray) -> pd.DataFrame:
    stream, batches = stream_recording(log, config, a)
    tracks = stream.collector.summary_frame().set_index("track_id")["persistent"]
    obs = stream.observations
    obs = obs.assign(pers=tracks.reindex(obs["track_id"]).fillna(False).to_numpy(bool),
                     key=_usec(obs["t_s"]))
    gt = read_groundtruth(log / "groundtruth.parquet")
    sx, sy = stream.sensor_xy_base_m
    r = np.hypot(gt["x_m"] - sx, gt["y_m"] - sy)
    ang = np.degrees(np.arctan2(gt["y_m"] - sy, gt["x_m"] - sx))
    sel = (gt["speed_mps"] > MOVING_SPEED_MPS) & (r <= 30) & (np.abs(ang) <= 90) & (gt["n_returns"] >= 1)
    gt = gt[sel]
    gt = gt.assign(key=_usec(gt["t_s"]))
    # integer microseconds: pandas and Python round floats near 1.7e9 to 6 decimals differently
    batches = {int(round(k * 1e6)): v for k, v in batches.items()}
    obs_by = dict(tuple(obs.groupby("key")))
    seg_thr = config.motion.segment_dynamic_threshold
    k = config.motion.segment_score_k
    rows = []
    for key, g in gt.groupby("key"):
        b = batches.get(key)
        o = obs_by.get(key)
        box = (g[["x_m", "y_m"]].to_numpy(), g["yaw_rad"].to_numpy(), g["length_m"].to_numpy(),
               g["width_m"].to_numpy())
        d_conf = d_any = np.full(len(g), np.inf)
        if o is not None and len(o):
            d = distance_points_to_boxes(o[["x_m", "y_m"]].to_numpy(), *box)
            d_any = d.min(axis=0)
            pc = o["pers"].to_numpy()
            d_conf = d[pc].min(axis=0) if pc.any() else d_conf
        if b is not None and len(b.bounds) > 1:
            pts = b.points_base_m
            seg_id = np.repeat(np.arange(len(b.bounds) - 1), np.diff(b.bounds))
            n_seg = len(b.bounds) - 1
            cx = np.bincount(seg_id, pts[:, 0], n_seg) / np.maximum(np.bincount(seg_id, None, n_seg), 1)
            cy = np.bincount(seg_id, pts[:, 1], n_seg) / np.maximum(np.bincount(seg_id, None, n_seg), 1)
            score = np.array([segment_dynamic_score(b.p_dynamic[b.bounds[j]:b.bounds[j + 1]], k)
                              for j in range(n_seg)])
            dc = distance_points_to_boxes(np.column_stack([cx, cy]), *box)  # (S, G)
            dp = distance_points_to_boxes(pts, *box, margin_m=0.0)  # (N, G)
        for i in range(len(g)):
            row = g.iloc[i]
            if d_conf[i] <= 1.0:
                cat = "confirmed"
            elif d_any[i] <= 1.0:
                cat = "unconfirmed"
            elif b is None or len(b.bounds) <= 1:
                cat = "no_segment"
            else:
                near = np.flatnonzero(dc[:, i] <= 1.0)
                if near.size:
                    cat = "no_track_dynamic" if (score[near] > seg_thr).any() else "no_track_static"
                elif (dp[:, i] <= 0.3).any():
                    cat = "merged"
                else:
                    cat = "no_segment"
            rows.append((row["object_id"], row["label"], float(row["speed_mps"]), float(np.hypot(row["x_m"], row["y_m"])),
                         int(row["n_returns"]), cat))
    return pd.DataFrame(rows, columns=["object_id", "label", "speed_mps", "range_m", "n_returns", "category"])


def main() -> None:
    args, cfg, a = log_arguments()
    for log in args.logs:
        df = diagnose(log, cfg, a)
        print(f"== {log.name}: {len(df)} rows")
        print(pd.crosstab(df["label"], df["category"], margins=True).to_string())
        miss = df[df["category"] != "confirmed"]
        per_obj = miss.groupby("object_id")["category"].agg(lambda s: Counter(s).most_common(1)[0][0])
        print("objects by main miss cause:", dict(Counter(per_obj)))
        df.to_parquet(Path("/tmp") / f"diag_{log.name}.parquet")


if __name__ == "__main__":
    main()
