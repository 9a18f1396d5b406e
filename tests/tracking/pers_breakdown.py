"""Experiment helper (not a test module): why tracks of moving objects do not end persistent.

Replays the tracker on recorded input (``replay_tracker.py``'s cache) and, for every track the
persistency metric calls "moving" (> half its evaluated observations within 1 m of a moving
object's box, :func:`trackstamp.evaluation.metrics._persistency`) whose final ``persistent`` flag
is False, finds one cause, first that applies:

- ``young``: it ended before the persistency's ``min_age_s`` (its verdict cannot be True);
- ``second``: another track that ends persistent is on the same object (nearest box) at the same
  stamps for at least half of this track's observations (a duplicate, a second leg, a far end);
- ``low_redet``: old enough, its P(Persistent) never reached the threshold after ``min_age_s``;
  reported with its Redetected share;
and how it ended (rule (a) missed, (b) never persistent, (c) stale, (d)/(e) duplicate or
shadowed, end of log), the object's class and median speed.

Run: ``/work/venv/bin/python tests/tracking/pers_breakdown.py LOG... [--seeds 0,1] [--set JSON] [--list]``
"""

from __future__ import annotations

import argparse
import json
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
from replay_tracker import load, score  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.evaluation.metrics import _in_view
from trackstamp.geometry.boxes import distance_points_to_boxes
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.learning.profile import load_default_profile
from trackstamp.records import Pose2D, SegmentBatch
from trackstamp.tracking.tracker import Tracker


def instrumented_replay(data: dict, cfg: TrackstampConfig, a: np.ndarray, seg_p: list | None = None):
    """Observations (with P and Redetected), summaries and each track's end reason (``seg_p``: a list
    that gets each observation's segment P(dynamic), in the observations' order)."""
    tracker = Tracker.from_config(cfg.tracker, cfg.persistency, a)
    ctx = {"reason": None, "rows": None}
    reasons: dict[int, str] = {}
    dele = tracker.deleter
    orig_missed, orig_rules, orig_remove = dele.missed, dele.rules, tracker._remove

    def missed(stamp_s, t_last):
        ctx["reason"] = "a_missed"
        return orig_missed(stamp_s, t_last)

    def rules(stamp_s, t_start, p, est, low_since, speed, extent, pos, vel, lost):
        out = orig_rules(stamp_s, t_start, p, est, low_since, speed, extent, pos, vel, lost)
        low = p < dele.p_delete
        with np.errstate(invalid="ignore"):
            why = np.where(low & ~est, "b_never", np.where(low & est, "c_stale", "de_duplicate"))
        ctx["reason"], ctx["rows"] = "rules", why
        return out

    def remove(mask):
        for i in np.flatnonzero(mask):
            r = ctx["reason"]
            if r == "rules":
                r = str(ctx["rows"][i])
            reasons[int(tracker._ids[i])] = r or "end_of_log"
        orig_remove(mask)
        ctx["reason"] = None

    dele.missed, dele.rules, tracker._remove = missed, rules, remove
    rows = []
    for stamp, pts, beams, pdyn, bounds, pose in data["scans"]:
        for o in tracker.step(stamp, SegmentBatch(stamp, pts, beams, pdyn, bounds), Pose2D(*pose)):
            c = o.segment.points_base_m.mean(axis=0)
            pdyn = o.segment.p_dynamic
            if seg_p is not None:
                seg_p.append(np.asarray(pdyn, dtype=np.float64))
            rows.append((o.stamp_s, o.track_id, float(c[0]), float(c[1]), bool(o.redetected),
                         float(o.persistency), float(o.speed_mps), float(pdyn.mean()), int(pdyn.size)))
    ctx["reason"] = None
    summaries = tracker.finish()
    obs = pd.DataFrame(rows, columns=["t_s", "track_id", "x_m", "y_m", "redetected", "p", "speed_mps",
                                     "seg_pdyn", "seg_n"])
    tracks = pd.DataFrame([s.__dict__ for s in summaries])
    tracks["end"] = tracks["track_id"].map(reasons).fillna("end_of_log")
    return obs, tracks


def scan_box_distances(obs: pd.DataFrame, gt: pd.DataFrame):
    """Per scan with both observations and boxes: (observation rows, box rows, (n, m) box distances)."""
    okey = np.round(obs["t_s"].to_numpy() * 1e6).astype(np.int64)
    gkey = np.round(gt["t_s"].to_numpy() * 1e6).astype(np.int64)
    gidx = pd.Series(np.arange(len(gt))).groupby(gkey).indices
    gx, gy, gyaw, gl, gw = (gt[c].to_numpy(float) for c in ("x_m", "y_m", "yaw_rad", "length_m", "width_m"))
    ox, oy = obs["x_m"].to_numpy(float), obs["y_m"].to_numpy(float)
    for key, oi in pd.Series(np.arange(len(obs))).groupby(okey).indices.items():
        gi = gidx.get(key)
        if gi is not None:
            yield oi, gi, distance_points_to_boxes(np.column_stack([ox[oi], oy[oi]]),
                                                   np.column_stack([gx[gi], gy[gi]]), gyaw[gi], gl[gi], gw[gi])


def nearest_objects(obs: pd.DataFrame, gt: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Per observation: the nearest box's object id (-1: none within 1 m) and whether it moves."""
    obj = np.full(len(obs), -1, dtype=np.int64)
    mov = np.zeros(len(obs), dtype=bool)
    gid = pd.factorize(gt["object_id"])[0]
    gm = gt["speed_mps"].to_numpy(float) > 0.3
    for oi, gi, d in scan_box_distances(obs, gt):
        j = np.argmin(d, axis=1)
        ok = d[np.arange(len(oi)), j] <= 1.0
        obj[oi] = np.where(ok, gid[gi][j], -1)
        mov[oi] = ok & gm[gi][j]
    return obj, mov


def breakdown(log: Path, cfg: TrackstampConfig, a: np.ndarray, min_age_s: float) -> tuple[pd.DataFrame, dict]:
    data = load(log, TrackstampConfig(), a)
    obs, tracks = instrumented_replay(data, cfg, a)
    gt = read_groundtruth(log / "groundtruth.parquet")
    conf = score(log, data, obs, tracks)
    sensor = Pose2D(*data["base_T_laser"])
    view = _in_view(obs["x_m"].to_numpy(float), obs["y_m"].to_numpy(float), 30.0, 180.5, sensor)
    obj, mov = nearest_objects(obs, gt)
    obs = obs.assign(obj=obj, mov=mov, view=view)
    ev = obs[obs["view"]]
    truth = ev.groupby("track_id")["mov"].mean() > 0.5
    tr = tracks.set_index("track_id")
    pers = tr["persistent"].astype(bool)
    labels = gt.drop_duplicates("object_id").set_index(pd.factorize(gt.drop_duplicates("object_id")["object_id"])[0])
    key = (ev["t_s"] * 1e6).round().astype(np.int64)
    sel = ev["track_id"].map(pers).fillna(False).to_numpy(bool)
    by_obj_t = set(zip(key[sel], ev["obj"][sel], strict=True))
    gspeed = gt.groupby(pd.factorize(gt["object_id"])[0])["speed_mps"].median()
    rows = []
    for tid in truth.index[truth.to_numpy()]:
        if pers.get(tid, False):
            continue
        t = tr.loc[tid]
        e = ev[ev["track_id"] == tid]
        dur = t["t_end_s"] - t["t_start_s"]
        o = e["obj"][e["obj"] >= 0]
        main_obj = int(o.mode().iloc[0]) if len(o) else -1
        ke = (e["t_s"] * 1e6).round().astype(np.int64)
        shared = np.mean([(k, ob) in by_obj_t for k, ob in zip(ke, e["obj"], strict=True)]) if len(e) else 0.0
        if dur < min_age_s:
            cause = "young"
        elif shared >= 0.5:
            cause = "second"
        else:
            cause = "low_redet"
        rows.append({"log": log.name, "track_id": tid, "cause": cause, "end": t["end"], "dur_s": dur,
                     "n_obs": len(e), "redet": e["redetected"].mean(), "p_max": t["persistency"],
                     "dyn06": (e["seg_pdyn"] >= 0.6).mean(), "slow": (e["speed_mps"] < 0.3).mean(),
                     "seg_n": e["seg_n"].median(),
                     "shared": shared, "obj": main_obj,
                     "label": labels["label"].get(main_obj, "?") if main_obj >= 0 else "?",
                     "obj_speed": gspeed.get(main_obj, np.nan), "trk_speed": e["speed_mps"].median()})
    p = conf["persistency"]
    share = ev.groupby("track_id")["redetected"].mean()
    head_ok = share[truth & truth.index.map(pers).fillna(False).astype(bool)]
    print(f"  redetected share, median: moving persistent {head_ok.median():.2f} (n {head_ok.size}), static "
          f"{share[~truth].median():.2f} (n {int((~truth).sum())}; >= 0.4: {(share[~truth] >= 0.4).mean():.2f})")
    head = {"moving_tracks": int(truth.sum()), "static_tracks": int((~truth).sum()),
            "frac_moving": p["fraction_moving_persistent"], "frac_static": p["fraction_static_persistent"],
            "mota": conf["moving"]["mota"], "idf1": conf["moving"]["idf1"]}
    return pd.DataFrame(rows), head


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--set", default="{}")
    ap.add_argument("--list", action="store_true", help="print every non-persistent moving track")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    a = load_default_profile().transition_array()
    allrows = []
    for log in args.logs:
        for seed in (int(s) for s in args.seeds.split(",")):
            cfg = TrackstampConfig().updated(json.loads(args.set)).updated({"tracker": {"random_state": seed}})
            df, head = breakdown(log, cfg, a, cfg.persistency.min_age_s)
            df["seed"] = seed
            allrows.append(df)
            c = Counter(df["cause"]) if len(df) else Counter()
            en = Counter(df["end"]) if len(df) else Counter()
            print(f"{log.name:10s} s{seed} MOTA {head['mota']:.3f} IDF1 {head['idf1']:.3f} moving tracks "
                  f"{head['moving_tracks']} pers {head['frac_moving']:.3f} static {head['static_tracks']} pers "
                  f"{head['frac_static']:.3f} | not persistent {len(df)}: {dict(c)} | ends {dict(en)}", flush=True)
            if args.list and len(df):
                print(df.drop(columns=["log", "seed"]).round(2).to_string(index=False))
    df = pd.concat(allrows)
    if len(df):
        print("\nby cause (all logs/seeds):")
        print(df.groupby("cause").agg(n=("track_id", "size"), dur=("dur_s", "median"), n_obs=("n_obs", "median"),
                                      redet=("redet", "median"), p_max=("p_max", "median"),
                                      dyn06=("dyn06", "median"), slow=("slow", "median"),
                                      seg_n=("seg_n", "median")).round(2).to_string())
        print(pd.crosstab(df["cause"], df["end"]).to_string())
        print(pd.crosstab(df["cause"], df["label"]).to_string())


if __name__ == "__main__":
    main()
