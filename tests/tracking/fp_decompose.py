"""Experiment helper (not a test module): MOTA's and IDF1's loss terms, and where the false positives lie.

On the recorded tracker input of ``replay_tracker.py``, scored exactly as it scores (confirmed moving
objects within 30 m, persistent tracks only, box distance, 1 m), per log and tracker seed:
MOTA = 1 - (miss + fp + switches) / objects, and IDF1's IDFP / IDFN beside IDTP; the number of
tracks per object (fragments) and objects per track.
Each false-positive row (a persistent track's observation the moving subset does not match) is
put in the first category that applies:
``dup`` (within 1 m of a moving object another hypothesis matched in that scan: a second track on
one object), ``near`` (1-2 m of a moving object: a centroid off the box), ``static_obj`` (within 1 m
of a static ground-truth object, e.g. a parked car), ``on_true_track`` (clutter rows of a track
whose rows are mostly matched: the head or tail of a real track on scenery), ``false_track`` (a
track whose rows are mostly unmatched: a persistent track on scenery).

Run: ``/work/venv/bin/python tests/tracking/fp_decompose.py LOG [LOG ...] [--seeds N] [--set JSON]``
"""

from __future__ import annotations

from pathlib import Path

import motmetrics as mm
import numpy as np
import pandas as pd
from replay_tracker import (  # sibling script
    moving_events,
    over_seeds,
    replay_job,
    score,
    seeded_parser,
)

from trackstamp.evaluation import metrics as M

CATS = ("dup", "near", "static_obj", "on_true_track", "false_track")


def decompose(log: Path, data: dict, obs: pd.DataFrame, tracks: pd.DataFrame) -> dict:
    _gt, inp, pairs, e = moving_events(log, data, obs, tracks)
    row = mm.metrics.create().compute(e.set_index(["FrameId", "Event"]), metrics=["mota", "idf1", "num_objects", "num_misses", "num_false_positives",
                                                   "num_switches", "idtp", "idfp", "idfn", "num_fragmentations"],
                                      return_dataframe=False)
    # per observation (pairs.obs order): nearest moving-in-subset distance, nearest static-object distance
    mov_s = inp.masks["moving"][pairs.gt]
    d_mov = M._segment_min(np.where(mov_s, pairs.dist, np.inf), pairs.n_gt_of_obs)
    stat = inp.g_known[pairs.gt] & ~inp.g_moving[pairs.gt]
    d_stat = M._segment_min(np.where(stat, pairs.dist, np.inf), pairs.n_gt_of_obs)
    # nearest moving object id per observation (within 1 m)
    near_obj = np.full(pairs.obs.size, -1, dtype=np.int64)
    okp = mov_s & (pairs.dist <= 1.0)
    if okp.any():
        k = np.flatnonzero(okp)
        order = np.lexsort((pairs.dist[k], pairs.obs_pos[k]))
        k = k[order]
        first = np.r_[True, pairs.obs_pos[k][1:] != pairs.obs_pos[k][:-1]]
        near_obj[pairs.obs_pos[k[first]]] = pairs.gt_id[pairs.gt[k[first]]]
    fp = e[e["Type"] == "FP"][["FrameId", "HId"]].to_numpy(np.int64)
    matched = e[e["Type"].isin(["MATCH", "SWITCH"])][["FrameId", "HId", "OId"]].to_numpy(np.int64)
    # map (frame, hyp) -> position in pairs.obs order
    pos = {(int(f), int(h)): i for i, (f, h) in enumerate(zip(pairs.obs_frame, pairs.obs_id, strict=True))}
    matched_obj = {(int(f), int(o)) for f, _h, o in matched}
    hyp_rows = pd.Series(pairs.obs_id[inp.hyp_ok["moving"][pairs.obs]]).value_counts()
    hyp_matched = pd.Series(matched[:, 1]).value_counts()
    share = (hyp_matched.reindex(hyp_rows.index).fillna(0) / hyp_rows)
    cats = dict.fromkeys(CATS, 0)
    fp_tracks: dict[int, int] = {}
    for f, h in fp:
        i = pos[(int(f), int(h))]
        if near_obj[i] >= 0 and (int(f), int(near_obj[i])) in matched_obj:
            c = "dup"
        elif d_mov[i] <= 2.0:
            c = "near"
        elif d_stat[i] <= 1.0:
            c = "static_obj"
        elif share.get(int(h), 0.0) >= 0.5:
            c = "on_true_track"
        else:
            c = "false_track"
            fp_tracks[int(h)] = fp_tracks.get(int(h), 0) + 1
        cats[c] += 1
    # fragments: distinct persistent tracks matched per object; objects matched per track
    mt = pd.DataFrame(matched, columns=["f", "h", "o"])
    tr_per_obj = mt.groupby("o")["h"].nunique()
    obj_per_tr = mt.groupby("h")["o"].nunique()
    out = {k: float(row[k]) for k in row}
    out.update(cats)
    out["n_false_tracks"] = len(fp_tracks)
    out["tracks_per_obj"] = float(tr_per_obj.mean())
    out["objs_with_2plus"] = int((tr_per_obj > 1).sum())
    out["n_objs"] = int(tr_per_obj.size)
    out["tracks_2plus_objs"] = int((obj_per_tr > 1).sum())
    return out


def _one(job: tuple[str, int, str]) -> tuple[str, int, dict]:
    log, data, obs, tracks = replay_job(job)
    out = decompose(log, data, obs, tracks)
    p = score(log, data, obs, tracks)["persistency"] or {}
    out["pers_mov"] = p.get("fraction_moving_persistent", np.nan)
    out["pers_stat"] = p.get("fraction_static_persistent", np.nan)
    return log.name, job[1], out


def main() -> None:
    args = seeded_parser(4, "parquet of every (log, seed) row").parse_args()
    res = over_seeds(_one, args)
    df = pd.DataFrame([{"log": n, "seed": s, **d} for n, s, d in res])
    if args.out is not None:
        df.to_parquet(args.out)
    cols = ["mota", "idf1", "num_objects", "num_misses", "num_false_positives", "num_switches", "idtp", "idfp",
            "idfn", "num_fragmentations", *CATS, "n_false_tracks", "tracks_per_obj", "objs_with_2plus", "n_objs",
            "tracks_2plus_objs", "pers_mov", "pers_stat"]
    per = df.groupby("log", sort=False)[cols].mean()
    per.loc["mean"] = per.mean()
    with pd.option_context("display.width", 250, "display.max_columns", 40, "display.precision", 3):
        print(per.rename(columns={"num_objects": "gt", "num_misses": "miss", "num_false_positives": "fp",
                                  "num_switches": "sw", "num_fragmentations": "frag"}))


if __name__ == "__main__":
    main()
