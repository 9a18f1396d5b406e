"""Experiment helper (not a test module): what the ``no_track_static`` misses and the moving tracks
that never end persistent are (session 20, helper TRK10, issue 4).

Reads ``replay_diagnose.py``'s tables (``$TRK_DIAG``: cats_/obs_/tracks_<log>.parquet, one tracker
seed) and the recorded tracker input (``$TRK_CACHE``/<log>.pkl), and prints:
1. each ``no_track_static`` row (a moving object, a segment centroid within 1 m, not dynamic by
   the tracker's rule, no confirmed track) by its nearest segment: ``merged_neighbour`` (over 30 %
   of the segment's returns in another object's box + 0.3 m), ``merged_scenery`` (under half in
   its own), ``far_1_2_returns`` (the object has 1-2 returns), ``slow<0.6`` (under 0.6 m/s),
   ``other``; against the object's confirmed span (before / between / after / never) and the
   median returns, P(dynamic), speed, range per class;
2. each moving track that did not end persistent: ``duplicate`` (over half its updates at scans
   where a persistent track is on the same object), ``far_1_2_returns``, ``slow<0.6``, ``other``.

Run: ``python tests/tracking/trk10_fates.py DIAG_DIR CACHE_DIR LOG_NAME [LOG_NAME ...]`` (logs in
/tmp/DATA/track; the per-row tables go to ``$TRK_DIAG``/fates_*.parquet).
"""
import os
import pickle
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.evaluation.truth import MOVING_SPEED_MPS
from trackstamp.geometry.boxes import distance_points_to_boxes, points_in_boxes
from trackstamp.io.groundtruth import read_groundtruth

DIAG = Path(sys.argv[1])
CACHE = Path(sys.argv[2])
LOGS = sys.argv[3:]


def key(t):
    return np.round(np.asarray(t, np.float64) * 1e6).astype(np.int64)


allm, allt = [], []
for name in LOGS:
    log = Path("/tmp/DATA/track") / name
    data = pickle.load(open(CACHE / f"{name}.pkl", "rb"))
    cats = pd.read_parquet(DIAG / f"cats_{name}.parquet")
    obs = pd.read_parquet(DIAG / f"obs_{name}.parquet")
    per = pd.read_parquet(DIAG / f"tracks_{name}.parquet")
    gt = read_groundtruth(log / "groundtruth.parquet")
    gt = gt.assign(key=key(gt["t_s"]))
    sx, sy = data["sensor"]
    gt["range"] = np.hypot(gt["x_m"] - sx, gt["y_m"] - sy)
    gt_by = dict(tuple(gt.groupby("key")))
    obs_by = dict(tuple(obs.groupby("key")))
    miss = cats[cats.category == "no_track_static"]
    miss_by = dict(tuple(miss.groupby("key")))
    # object's confirmed span
    conf = cats[cats.category == "confirmed"].groupby("object_id")["key"].agg(["min", "max"])
    obs_obj = {}
    rows = []
    for stamp, pts, _b, pdyn, bounds, _pose in data["scans"]:
        k = int(round(stamp * 1e6))
        g = gt_by.get(k)
        if g is None:
            continue
        box = (g[["x_m", "y_m"]].to_numpy(), g["yaw_rad"].to_numpy(), g["length_m"].to_numpy(),
               g["width_m"].to_numpy())
        moving = g["speed_mps"].to_numpy() > MOVING_SPEED_MPS
        o = obs_by.get(k)
        if o is not None and len(o):
            d = distance_points_to_boxes(o[["x_m", "y_m"]].to_numpy(), *box)
            dm = np.where(moving[None], d, np.inf)
            j = dm.argmin(axis=1)
            ok = dm[np.arange(len(o)), j] <= 1.0
            for idx, jj, okk in zip(o.index, j, ok, strict=False):
                obs_obj[idx] = g["object_id"].iloc[jj] if okk else -1
        m = miss_by.get(k)
        if m is None:
            continue
        counts = np.diff(bounds)
        nz = counts > 0
        st = bounds[:-1][nz]
        cen = np.add.reduceat(pts, st, axis=0) / counts[nz, None]
        mean_p = np.add.reduceat(pdyn, st) / counts[nz]
        segid = np.repeat(np.arange(nz.sum()), counts[nz])
        dc = distance_points_to_boxes(cen, *box)
        inb = points_in_boxes(pts, *box, margin_m=0.3)  # (N, M)
        oid = g["object_id"].to_numpy()
        for _, r in m.iterrows():
            i = int(np.flatnonzero(oid == r.object_id)[0])
            near = np.flatnonzero(dc[:, i] <= 1.0)
            s = near[np.argmin(dc[near, i])]
            sel = segid == s
            npt = int(sel.sum())
            own = inb[sel, i].mean()
            other = (inb[sel][:, np.arange(len(oid)) != i].any(axis=1)).mean()
            # was there a moving-object neighbour within 1.0 m (box distance centre)
            dd = distance_points_to_boxes(g[["x_m", "y_m"]].to_numpy()[i:i + 1], *box)[0]
            dd[i] = np.inf
            nb = (dd <= 0.6).any()
            # phase relative to confirmed span
            if r.object_id in conf.index:
                lo, hi = conf.loc[r.object_id]
                phase = "before" if k < lo else ("after" if k > hi else "between")
            else:
                phase = "never"
            # tracked elsewhere at this time: a persistent obs of this object anywhere at this scan? (no: by def none within 1 m)
            rows.append(dict(log=name, key=k, object_id=r.object_id, label=r.label, npt=npt, pdyn=mean_p[s],
                             maxp=pdyn[sel].max(), own=own, other=other, nb=nb, phase=phase,
                             speed=g["speed_mps"].iloc[i], range=g["range"].iloc[i],
                             nret=g["n_returns"].iloc[i], dist=dc[s, i]))
    mm = pd.DataFrame(rows)
    allm.append(mm)
    obs["obj"] = pd.Series(obs_obj).reindex(obs.index).fillna(-1).astype(int)
    # per track: its object (mode), duplicate of a persistent track of the same object at same scans
    pobs = obs[obs.pers & (obs.obj >= 0)]
    pers_keys = set(zip(pobs.key, pobs.obj, strict=False))
    obs["dup"] = [(kk, ob) in pers_keys for kk, ob in zip(obs.key, obs.obj, strict=False)]
    gsp = gt.set_index(["key", "object_id"])
    tr = []
    for tid, ot in obs.groupby("track_id"):
        p = per.loc[tid]
        if p.truth != "moving" or p.pers:
            continue
        ob = ot.obj[ot.obj >= 0]
        obj = ob.mode().iloc[0]
        gi = gsp.reindex(list(zip(ot.key, [obj] * len(ot), strict=False)))
        lab = gt.loc[gt.object_id == obj, "label"].iloc[0]
        ever = (obj in conf.index)
        tr.append(dict(log=name, track=tid, obj=obj, label=lab, n=len(ot), redet=ot.redetected.mean(),
                       dup=ot.dup.mean(), speed=np.nanmedian(gi.speed_mps), range=np.nanmedian(gi["range"]),
                       nret=np.nanmedian(gi.n_returns), obj_ever_conf=ever,
                       dur=(ot.t_s.max() - ot.t_s.min())))
    allt.append(pd.DataFrame(tr))
M = pd.concat(allm)
T = pd.concat(allt)
OUT = Path(os.environ.get("TRK_DIAG", str(DIAG)))
M.to_parquet(OUT / "fates_misses.parquet")
T.to_parquet(OUT / "fates_tracks.parquet")
pd.set_option("display.width", 220)
pd.set_option("display.max_columns", 20)
print("no_track_static rows", len(M))
print(M.groupby(["log"]).size())
M["cls"] = np.select(
    [M.other > 0.3, M.own < 0.5, M.nret <= 2, M.speed < 0.6],
    ["merged_neighbour", "merged_scenery", "far_1_2_returns", "slow<0.6"], "other")
print(pd.crosstab([M.log], M.cls, margins=True))
print(pd.crosstab(M.cls, M.phase, margins=True))
print(M.groupby("cls")[["npt", "pdyn", "maxp", "speed", "range", "nret", "own", "other"]].median().round(2))
print(M.groupby("label")[["npt", "pdyn", "speed", "range", "nret"]].median().round(2))
print("non-persistent moving tracks", len(T))
T["cls"] = np.select([T.dup > 0.5, T.nret <= 2, T.speed < 0.6], ["duplicate", "far_1_2_returns", "slow<0.6"],
                     "other")
print(pd.crosstab(T.log, T.cls, margins=True))
print(T.groupby("cls")[["n", "redet", "dup", "speed", "range", "nret", "dur"]].median().round(2))
print(pd.crosstab(T.cls, T.obj_ever_conf))
print(pd.crosstab(T.cls, T.label))
