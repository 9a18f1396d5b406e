"""Experiment helper (not a test module): the tracker's error budget on replayed tracker input.

Scores a replay exactly as ``replay_tracker.score`` does (confirmed = ending-persistent tracks'
observations, moving objects within 30 m, box distance, 1 m) from the evaluator's own CLEAR MOT
events, then puts every MISS, every FALSE POSITIVE and every identity loss in one cause:

misses (first that applies)
  ``hyp_taken``      a confirmed observation within 1 m was matched to another object (one track, two objects)
  ``hyp_dropped``    a confirmed observation within 1 m was dropped (nearer a don't-care object)
  ``unconf_short``   only a track that ends non-persistent is within 1 m, and it has < 15 observations
  ``unconf_long``    ... and it has >= 15 observations
  ``far_1_2m``       a track's observation lies 1-2 m from the box (reported position off)
  ``coast_seg``      a live track's mean lies within 1.5 m, not updated, a segment centroid within 1 m
  ``coast_noseg``    ... no segment centroid within 1 m (occluded, merged, or split into returns too far)
  ``init_delay``     no live track; a confirmed track of this object starts within the next 1 s
  ``notrack_dyn``    no live track; a dynamic segment (the tracker's rule) within 1 m
  ``notrack_static`` no live track; only a static segment within 1 m
  ``noseg``          no live track and no segment centroid within 1 m
false positives: ``dup`` (within 1 m of a counted moving object, which another hypothesis has),
  ``off_1_2m`` (1-2 m from one), ``clutter`` (farther from every counted object)
identity: per object, matched rows on tracks other than its dominant one (``frag_rows``), and
  each hand-over from one track to the next classified by whether the old track was still alive
  when the new one began (``overlap``: a second track started beside it) or had been removed
  (``reinit``), with the gap in scans.

Run: ``/work/venv/bin/python tests/tracking/trkq7_budget.py LOG [LOG ...] [--seeds N] [--set JSON]``
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import motmetrics as mm
import numpy as np
import pandas as pd
from replay_tracker import load  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.evaluation import metrics as M
from trackstamp.geometry.boxes import distance_points_to_boxes
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.learning.profile import load_default_profile
from trackstamp.records import Pose2D, SegmentBatch
from trackstamp.tracking.tracker import Tracker

MISS_CAUSES = ("hyp_taken", "hyp_dropped", "unconf_short", "unconf_long", "far_1_2m", "coast_seg", "coast_noseg",
               "init_delay", "notrack_dyn", "notrack_static", "noseg")


def _replay(data: dict, cfg: TrackstampConfig, a: np.ndarray):
    tracker = Tracker.from_config(cfg.tracker, cfg.persistency, a)
    obs, live = [], []
    for stamp, pts, beams, pdyn, bounds, pose in data["scans"]:
        p = Pose2D(*pose)
        out = tracker.step(stamp, SegmentBatch(stamp, pts, beams, pdyn, bounds), p)
        key = int(round(stamp * 1e6))
        for o in out:
            c = o.segment.points_base_m.mean(axis=0)
            obs.append((stamp, key, o.track_id, float(c[0]), float(c[1])))
        if tracker.n_tracks:
            pos, _ = tracker.state_estimates()
            pb = p.inverse().apply(pos)
            for tid, xy in zip(tracker.track_ids.tolist(), pb, strict=True):
                live.append((key, tid, xy[0], xy[1]))
    summ = tracker.finish()
    obs = pd.DataFrame(obs, columns=["t_s", "key", "track_id", "x_m", "y_m"])
    live = pd.DataFrame(live, columns=["key", "track_id", "x_m", "y_m"])
    tracks = pd.DataFrame({"track_id": [s.track_id for s in summ], "persistent": [s.persistent for s in summ],
                           "t_start_s": [s.t_start_s for s in summ], "t_end_s": [s.t_end_s for s in summ]})
    return obs, live, tracks


def budget(log: Path, cfg: TrackstampConfig, a: np.ndarray, seed: int) -> dict:
    data = load(log, TrackstampConfig(), a)
    cfg = cfg.updated({"tracker": {"random_state": seed}})
    obs, live, tracks = _replay(data, cfg, a)
    gt = read_groundtruth(log / "groundtruth.parquet")
    inp = M._inputs(obs, gt, max_range_m=30.0, fov_deg=180.5, moving_speed_mps=0.3,
                    tracks=tracks[["track_id", "persistent"]], base_T_sensor=Pose2D(*data["base_T_laser"]),
                    min_returns=1, persistent_only=True)
    pairs = M._all_pairs(inp)
    mask = inp.masks["moving"]
    hyp_ok = inp.hyp_ok["moving"][pairs.obs]
    ev = M._subset_events(mask, hyp_ok, True, pairs, 1.0)
    ev = ev.reset_index()
    summary = M._summaries({"moving": ev.set_index(["FrameId", "Event"])})["moving"]
    idm = mm.metrics.create().compute(ev.set_index(["FrameId", "Event"]), metrics=["idtp", "idfn", "idfp"],
                                      return_dataframe=False)
    tid_codes = pd.factorize(obs["track_id"])[1].to_numpy()  # code -> track id
    g_frame = np.searchsorted(inp.keys, inp.gt_key)
    gt_row_of = {(int(f), int(o)): i for i, (f, o) in enumerate(zip(g_frame, inp.g_ids, strict=True)) if mask[i]}
    pers = tracks.set_index("track_id")["persistent"]
    nobs = obs.groupby("track_id").size()
    # per frame: observations, live tracks, segment centroids
    obs_by = {k: g for k, g in obs.groupby("key")}
    live_by = {k: g for k, g in live.groupby("key")}
    tc = cfg.tracker
    segs = {}
    for stamp, pts, _b, pdyn, bounds, _pose in data["scans"]:
        cnt = np.diff(bounds)
        nz = cnt > 0
        if not nz.any():
            continue
        st = bounds[:-1][nz]
        cen = np.add.reduceat(pts, st, axis=0) / cnt[nz, None]
        mp = np.add.reduceat(pdyn, st) / cnt[nz]
        segs[int(round(stamp * 1e6))] = (cen, mp >= tc.redetect_p_dynamic)
    matched = ev[ev["Type"].isin(["MATCH", "SWITCH"])]
    # first confirmed-track match per object (for init_delay)
    m_obj = matched.assign(key=inp.keys[matched["FrameId"].to_numpy()], oid=matched["OId"].astype(int),
                           tid=tid_codes[matched["HId"].astype(int).to_numpy()])
    matched_pairs = set(zip(m_obj["FrameId"].astype(int), m_obj["oid"], strict=True))
    hyp_matched_in_frame = set(zip(m_obj["FrameId"].astype(int), m_obj["tid"], strict=True))
    starts = tracks.set_index("track_id")["t_start_s"]
    obj_tracks = m_obj.groupby("oid")["tid"].unique()
    causes = Counter()
    misses = ev[ev["Type"] == "MISS"]
    for f, o in zip(misses["FrameId"].astype(int), misses["OId"].astype(int), strict=True):
        gi = gt_row_of[(f, o)]
        key = int(inp.keys[f])
        box = (inp.g_xy[gi:gi + 1], inp.g_yaw[gi:gi + 1], inp.g_len[gi:gi + 1], inp.g_wid[gi:gi + 1])
        ob = obs_by.get(key)
        cause = None
        if ob is not None:
            d = distance_points_to_boxes(ob[["x_m", "y_m"]].to_numpy(), *box)[:, 0]
            tids = ob["track_id"].to_numpy()
            conf = pers.reindex(tids).fillna(False).to_numpy(bool)
            near_c = (d <= 1.0) & conf
            if near_c.any():
                taken = any((f, t) in hyp_matched_in_frame for t in tids[near_c])
                cause = "hyp_taken" if taken else "hyp_dropped"
            elif ((d <= 1.0) & ~conf).any():
                t = tids[(d <= 1.0) & ~conf][0]
                cause = "unconf_short" if nobs[t] < 15 else "unconf_long"
            elif (d <= 2.0).any():
                cause = "far_1_2m"
        if cause is None:
            sg = segs.get(key)
            seg_near = sg is not None and (distance_points_to_boxes(sg[0], *box)[:, 0] <= 1.0)
            lv = live_by.get(key)
            if lv is not None and (distance_points_to_boxes(lv[["x_m", "y_m"]].to_numpy(), *box)[:, 0] <= 1.5).any():
                cause = "coast_seg" if sg is not None and seg_near.any() else "coast_noseg"
            else:
                t_s = key / 1e6
                later = [t for t in obj_tracks.get(o, []) if 0 <= starts[t] - t_s <= 1.0]
                if later:
                    cause = "init_delay"
                elif sg is not None and seg_near.any():
                    cause = "notrack_dyn" if sg[1][seg_near].any() else "notrack_static"
                else:
                    cause = "noseg"
        causes[cause] += 1
    # false positives
    fps = ev[ev["Type"] == "FP"]
    fpc = Counter()
    in_s = mask[pairs.gt]
    near_s = M._segment_min(np.where(in_s, pairs.dist, np.inf), pairs.n_gt_of_obs)
    hyp_near = {}
    for pos_i in np.flatnonzero(hyp_ok):
        hyp_near[(int(pairs.obs_frame[pos_i]), int(pairs.obs_id[pos_i]))] = near_s[pos_i]
    for f, h in zip(fps["FrameId"].astype(int), fps["HId"].astype(int), strict=True):
        d = hyp_near.get((f, h), np.inf)
        fpc["dup" if d <= 1.0 else "off_1_2m" if d <= 2.0 else "clutter"] += 1
    # identity: dominant track per object, hand-overs
    live_span = live.groupby("track_id")["key"].agg(["min", "max"])
    frag_rows = 0
    hand = Counter()
    gaps = []
    counted = pd.DataFrame({"frame": g_frame[mask], "oid": inp.g_ids[mask]})
    counted_by = {o: np.sort(g["frame"].to_numpy()) for o, g in counted.groupby("oid")}
    for o, g in m_obj.sort_values("FrameId").groupby("oid"):
        cnt = g["tid"].value_counts()
        frag_rows += int(cnt.sum() - cnt.iloc[0])
        seq = g["tid"].to_numpy()
        fr = g["FrameId"].to_numpy()
        ch = np.flatnonzero(seq[1:] != seq[:-1])
        cf = counted_by[o]
        for c in ch:
            old, new = seq[c], seq[c + 1]
            new_start = live_span.loc[new, "min"]
            alive = live_span.loc[old, "max"] >= new_start
            # counted rows of the object strictly between the two matches: 0 = it left the view
            between = int(np.searchsorted(cf, fr[c + 1]) - np.searchsorted(cf, fr[c], side="right"))
            kind = ("overlap" if alive else "reinit") + ("_outofview" if between == 0 and fr[c + 1] - fr[c] > 1
                                                         else "")
            back = (seq[c + 1:] == old).any()  # the old track comes back to the object later
            hand[kind + ("_back" if back else "")] += 1
            gaps.append(int(fr[c + 1] - fr[c]))
    return {"log": log.name, "seed": seed, "mota": summary["mota"], "idf1": summary["idf1"],
            "num_misses": summary["num_misses"], "num_fp": summary["num_false_positives"],
            "num_switches": summary["num_switches"], "num_objects": summary["num_objects"],
            "miss": dict(causes), "fp": dict(fpc), "frag_rows": frag_rows,
            "idtp": int(idm["idtp"]), "idfn": int(idm["idfn"]), "idfp": int(idm["idfp"]), "hand": dict(hand),
            "gap_median": float(np.median(gaps)) if gaps else None, "n_matched_pairs": len(matched_pairs)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--set", default="{}")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    cfg = TrackstampConfig().updated(json.loads(args.set))
    a = load_default_profile().transition_array()
    res = []
    for log in args.logs:
        for s in range(args.seeds):
            r = budget(log, cfg, a, s)
            res.append(r)
            tot = sum(r["miss"].values())
            print(f"{r['log']:10s} s{s} MOTA {r['mota']:.3f} IDF1 {r['idf1']:.3f} miss {r['num_misses']} "
                  f"(classified {tot}) fp {r['num_fp']} sw {r['num_switches']} of {r['num_objects']}", flush=True)
            print("   miss " + " ".join(f"{k} {r['miss'].get(k, 0)}" for k in MISS_CAUSES))
            print(f"   fp {r['fp']}  idtp {r['idtp']} idfn {r['idfn']} idfp {r['idfp']} frag_rows {r['frag_rows']} hand-overs {r['hand']} median gap "
                  f"{r['gap_median']} scans", flush=True)
    agg = Counter()
    for r in res:
        agg.update(r["miss"])
    n = len(res)
    print("mean miss per run: " + " ".join(f"{k} {agg.get(k, 0) / n:.0f}" for k in MISS_CAUSES))
    if args.json:
        args.json.write_text(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
