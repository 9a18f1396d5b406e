"""Experiment helper (not a test module): miss causes and track fates on replayed tracker input.

Uses the recorded tracker input of ``replay_tracker.py`` (so it runs the tracker only).
1. Every ground-truth row of a moving object within 30 m, in the laser's 180 deg and with
   returns is put in the first category that applies (as ``diagnose_misses.py``):
   ``confirmed``, ``unconfirmed``, ``no_track_dynamic`` / ``no_track_static`` (a segment
   centroid within 1 m, flagged dynamic by the tracker's rule or not), ``merged`` (returns of
   the object in a segment whose centroid lies farther), ``no_segment``.
2. Tracks: each track's truth is "moving" when most of its observations in the evaluation's
   view (30 m, the laser's 180 deg, not backfilled) lie within 1 m of a moving box ("unseen":
   none in view; the persistency figures do not count those); per truth and outcome (persistent or not) the count, median scans, median
   share of Redetected observations, and the share of tracks shorter than 15 updates.

Run: ``/work/venv/bin/python tests/tracking/replay_diagnose.py LOG [LOG ...] [--set JSON]``
(the tables go to ``$TRK_DIAG``, default /tmp/trk, as parquet per log)
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
from frontend_harness import log_arguments  # sibling script
from replay_tracker import load, replay  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.evaluation.metrics import _in_view
from trackstamp.evaluation.truth import MOVING_SPEED_MPS
from trackstamp.geometry.boxes import distance_points_to_boxes
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.records import Pose2D


def _key(t: pd.Series) -> np.ndarray:
    """Integer microsecond keys (rounding floats near 1.7e9 to 6 decimals is not exact)."""
    return np.round(t.to_numpy(np.float64) * 1e6).astype(np.int64)


def diagnose(log: Path, cfg: TrackstampConfig, a: np.ndarray) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    data = load(log, TrackstampConfig(), a)
    obs, tracks, _ = replay(data, cfg, a)
    pers = tracks.set_index("track_id")["persistent"]
    obs = obs.assign(pers=pers.reindex(obs["track_id"]).to_numpy(bool), key=_key(obs["t_s"]))
    gt = read_groundtruth(log / "groundtruth.parquet")
    sx, sy = data["sensor"]
    gt = gt.assign(key=_key(gt["t_s"]))
    r = np.hypot(gt["x_m"] - sx, gt["y_m"] - sy)
    ang = np.degrees(np.arctan2(gt["y_m"] - sy, gt["x_m"] - sx))
    evald = (r <= 30) & (np.abs(ang) <= 90) & (gt["n_returns"] >= 1)
    gt_by = dict(tuple(gt.groupby("key")))
    obs_by = dict(tuple(obs.groupby("key")))
    tcfg = cfg.tracker
    rows, obs_truth = [], {}
    for stamp, pts, _beams, pdyn, bounds, _pose in data["scans"]:
        key = int(round(stamp * 1e6))
        g = gt_by.get(key)
        o = obs_by.get(key)
        if g is None:
            continue
        box = (g[["x_m", "y_m"]].to_numpy(), g["yaw_rad"].to_numpy(), g["length_m"].to_numpy(),
               g["width_m"].to_numpy())
        moving = g["speed_mps"].to_numpy() > MOVING_SPEED_MPS
        d_conf = d_any = np.full(len(g), np.inf)
        if o is not None and len(o):
            d = distance_points_to_boxes(o[["x_m", "y_m"]].to_numpy(), *box)
            dm = np.where(moving[None], d, np.inf).min(axis=1)
            obs_truth.update(zip(o.index, dm <= 1.0, strict=True))
            d_any = d.min(axis=0)
            pc = o["pers"].to_numpy()
            if pc.any():
                d_conf = d[pc].min(axis=0)
        sel = np.flatnonzero(evald[g.index].to_numpy() & moving)
        if sel.size == 0:
            continue
        counts = np.diff(bounds)
        nz = counts > 0
        if nz.any():
            st = bounds[:-1][nz]
            cen = np.add.reduceat(pts, st, axis=0) / counts[nz, None]
            mean_p = np.add.reduceat(pdyn, st) / counts[nz]
            dyn = mean_p >= tcfg.redetect_p_dynamic
            dc = distance_points_to_boxes(cen, *box)
            dp = distance_points_to_boxes(pts, *box)
        for i in sel:
            if d_conf[i] <= 1.0:
                cat = "confirmed"
            elif d_any[i] <= 1.0:
                cat = "unconfirmed"
            elif not nz.any():
                cat = "no_segment"
            else:
                near = np.flatnonzero(dc[:, i] <= 1.0)
                if near.size:
                    cat = "no_track_dynamic" if dyn[near].any() else "no_track_static"
                elif (dp[:, i] <= 0.3).any():
                    cat = "merged"
                else:
                    cat = "no_segment"
            rows.append((key, g["object_id"].iloc[i], g["label"].iloc[i], cat))
    cats = pd.DataFrame(rows, columns=["key", "object_id", "label", "category"])
    obs["truth_moving"] = pd.Series(obs_truth).reindex(obs.index).fillna(False).to_numpy(bool)
    # the evaluation's view (evaluation.metrics: 30 m, 180.5 deg from the laser, no backfilled rows): a
    # track's truth is that of its rows in view, as the persistency figures count it; a track with none
    # is "unseen" (the figures do not count it; session 23, FAR13: with the view, tuning logs, tracker
    # seed 0, trk10_fates.py's non-persistent moving tracks 84 -> 55, far_1_2_returns 46 -> 28, other
    # 29 -> 18, its cars 21 -> 10: cars 38-47 m away, approaching, among the ones dropped)
    view = _in_view(obs["x_m"].to_numpy(), obs["y_m"].to_numpy(), 30.0, 180.5, Pose2D(*data["base_T_laser"]))
    if "backfilled" in obs.columns:
        view &= ~obs["backfilled"].to_numpy(bool)
    obs["in_view"] = view
    per = obs.groupby("track_id").agg(n=("t_s", "size"), redet=("redetected", "mean"), pers=("pers", "first"))
    seen = obs[view].groupby("track_id")["truth_moving"].mean()
    per["moving_share"] = seen.reindex(per.index)
    per["truth"] = np.where(per["moving_share"].isna(), "unseen",
                            np.where(per["moving_share"] > 0.5, "moving", "static"))
    return cats, per, obs


def main() -> None:
    args, cfg, a = log_arguments()
    pd.set_option("display.width", 200)
    for log in args.logs:
        cats, per, obs = diagnose(log, cfg, a)
        print(f"== {log.name}: {len(cats)} moving rows")
        print(pd.crosstab(cats["label"], cats["category"], margins=True).to_string())
        print(per.groupby(["truth", "pers"]).agg(tracks=("n", "size"), med_n=("n", "median"),
                                                  med_redet=("redet", "median"),
                                                  short=("n", lambda s: (s < 15).mean()),
                                                  obs=("n", "sum")).round(3).to_string())
        out = Path(os.environ.get("TRK_DIAG", "/tmp/trk"))
        out.mkdir(parents=True, exist_ok=True)
        per.to_parquet(out / f"tracks_{log.name}.parquet")
        obs.to_parquet(out / f"obs_{log.name}.parquet")
        cats.to_parquet(out / f"cats_{log.name}.parquet")


if __name__ == "__main__":
    main()
