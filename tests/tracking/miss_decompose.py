"""Experiment helper (not a test module): what MOTA's misses are, row by row (session 21, issue 4).

On the recorded tracker input of ``replay_tracker.py``, scored exactly as it scores (moving objects
within 30 m, persistent tracks only, box distance, 1 m), each missed ground-truth row goes to the
first category that applies:
``pers_taken`` (a persistent track's row within 1 m, matched to another object), ``pers_off_box``
(a persistent track's row 1-2 m from the box: a centroid off it), ``nonpers`` (a row of a track
that does not end persistent within 1 m), then, with no row within 2 m, by the object's span of
matched rows: ``before_first`` (before its first match: initiation lag), ``gap_coast`` (between
two matches of one track: the track got no segment), ``gap_refrag`` (between matches of two
tracks: a fragment boundary), ``after_last``, ``never`` (the object is never matched).
Per category: rows, median range and returns, and the share of walkers.

Run: ``python tests/tracking/miss_decompose.py LOG [LOG ...] [--seeds N] [--set JSON]``
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from replay_tracker import moving_events, over_seeds, replay_job, seeded_parser  # sibling script

from trackstamp.records import Pose2D

CATS = ("pers_taken", "pers_off_box", "nonpers", "before_first", "gap_coast", "gap_refrag", "after_last", "never")


def decompose(log: Path, data: dict, obs: pd.DataFrame, tracks: pd.DataFrame) -> pd.DataFrame:
    """One row per missed ground-truth row: its category, class, range, returns."""
    gt, inp, pairs, ev = moving_events(log, data, obs, tracks)
    mask = inp.masks["moving"]
    hyp = inp.hyp_ok["moving"][pairs.obs][pairs.obs_pos]  # per pair
    n = len(gt)
    d_pers, d_non = np.full(n, np.inf), np.full(n, np.inf)
    np.minimum.at(d_pers, pairs.gt[hyp], pairs.dist[hyp])
    np.minimum.at(d_non, pairs.gt[~hyp], pairs.dist[~hyp])
    row_of = pd.Series(np.arange(n), index=pd.MultiIndex.from_arrays([pairs.gt_frame, pairs.gt_id]))
    miss = ev[ev["Type"] == "MISS"]
    rows = row_of.loc[list(zip(miss["FrameId"].astype(np.int64), miss["OId"].astype(np.int64), strict=True))]
    rows = rows.to_numpy()
    match = ev[ev["Type"].isin(["MATCH", "SWITCH"])][["FrameId", "OId", "HId"]].astype(np.int64)
    match = match.sort_values(["OId", "FrameId"])
    by_obj = {o: (g["FrameId"].to_numpy(), g["HId"].to_numpy()) for o, g in match.groupby("OId")}
    cat = np.empty(rows.size, dtype=object)
    for i, r in enumerate(rows):
        f, o = pairs.gt_frame[r], pairs.gt_id[r]
        if d_pers[r] <= 1.0:
            cat[i] = "pers_taken"
        elif d_pers[r] <= 2.0:
            cat[i] = "pers_off_box"
        elif d_non[r] <= 1.0:
            cat[i] = "nonpers"
        elif o not in by_obj:
            cat[i] = "never"
        else:
            fr, h = by_obj[o]
            k = np.searchsorted(fr, f)
            if k == 0:
                cat[i] = "before_first"
            elif k == fr.size:
                cat[i] = "after_last"
            else:
                cat[i] = "gap_coast" if h[k - 1] == h[k] else "gap_refrag"
    sx, sy = Pose2D(*data["base_T_laser"]).as_array()[:2]
    g = gt.iloc[rows]
    return pd.DataFrame({"cat": cat, "t_s": g["t_s"].to_numpy(), "object_id": g["object_id"].to_numpy(),
                         "label": g["label"].astype(str).to_numpy(), "d_pers_m": d_pers[rows], "d_nonpers_m": d_non[rows],
                         "range_m": np.hypot(g["x_m"].to_numpy() - sx, g["y_m"].to_numpy() - sy),
                         "n_returns": g["n_returns"].to_numpy() if "n_returns" in g else np.nan,
                         "n_moving": np.full(rows.size, int(mask.sum()))})


def _one(job: tuple[str, int, str]) -> tuple[str, int, pd.DataFrame]:
    log, data, obs, tracks = replay_job(job)
    return log.name, job[1], decompose(log, data, obs, tracks)


def main() -> None:
    args = seeded_parser(2, "parquet of every missed row").parse_args()
    res = over_seeds(_one, args)
    df = pd.concat([d.assign(log=n, seed=s) for n, s, d in res], ignore_index=True)
    if args.out is not None:
        df.to_parquet(args.out)
    nseed = df.groupby("log")["seed"].nunique()
    objs = df.groupby(["log", "seed"])["n_moving"].first().groupby("log").mean()
    tab = df.groupby(["log", "cat"]).size().unstack(fill_value=0).reindex(columns=list(CATS), fill_value=0)
    tab = tab.div(nseed, axis=0)
    pts = 100 * tab.div(objs, axis=0)  # MOTA points
    pts.loc["mean"] = pts.mean()
    with pd.option_context("display.width", 250, "display.precision", 2, "display.max_columns", 20):
        print("MOTA points lost to each kind of miss (per log, mean over seeds)")
        print(pts)
        print(df.groupby("cat").agg(rows=("cat", "size"), range_m=("range_m", "median"),
                                    returns=("n_returns", "median"),
                                    walkers=("label", lambda s: float((s == "pedestrian").mean()))))
        print(df.groupby(["cat", "label"]).size().unstack(fill_value=0))


if __name__ == "__main__":
    main()
