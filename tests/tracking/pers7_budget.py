"""Experiment helper (not a test module): the persistency error budget, by cause, with counts.

Replays the tracker on recorded input (``replay_tracker.py``'s cache, with
``pers_breakdown.instrumented_replay``) and sorts

- every track the persistency metric calls "moving" that does not end persistent into one cause,
  first that applies: ``young`` (ended before ``persistency.min_age_s``), ``second`` (another
  persistent track is on the same object at >= half of its observations: fragmentation, the
  tracker's matter), ``mixed`` (under 80 % of its evaluated observations on a moving object: a
  track that slid on or off one), then ``low_redet`` split by why its observations were
  NonRedetected (``seg_static``: the motion detector's P fails the segment rule; ``slow_est``:
  the segment is dynamic but the track's estimated speed is under ``redetect_min_speed_mps``;
  ``coast``: half its HMM steps or more had no update at all);
- every track called "static" that ends persistent, by what it sat on (``near_moving``: some of
  its observations within 1 m of a moving box, ``near_agent``: within 3 m of an agent's box,
  ``scenery``: neither).

For the observations of moving objects (persistent tracks and not) it also prints why the
segment was not dynamic: the share of its returns at the prior exactly (no evidence: occluded
in every earlier scan, mixed pixel), below it (static evidence) or between the prior and 0.6,
against the object's geometry (speed, |cos| of its heading to the line of sight, range,
bearing, returns, time since the track started).

Run: ``/work/venv/bin/python tests/tracking/pers7_budget.py LOG... [--seeds 0,1] [--set JSON]``
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
from pers_breakdown import instrumented_replay, scan_box_distances  # sibling script
from replay_tracker import load  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.evaluation.metrics import _in_view
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.learning.profile import load_default_profile
from trackstamp.records import Pose2D


def nearest_rows(obs: pd.DataFrame, gt: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Per observation: the ground-truth row of the nearest box (-1: no box that scan) and its distance."""
    row = np.full(len(obs), -1, dtype=np.int64)
    dist = np.full(len(obs), np.inf)
    for oi, gi, d in scan_box_distances(obs, gt):
        # nearest moving box first within 1 m (as the metric's truth), else the nearest box
        mov = gt["speed_mps"].to_numpy(float)[gi] > 0.3
        dm = np.where(mov[None], d, np.inf)
        j = np.where(dm.min(axis=1) <= 1.0, np.argmin(dm, axis=1), np.argmin(d, axis=1))
        row[oi] = gi[j]
        dist[oi] = d[np.arange(len(oi)), j]
    return row, dist


def _rule_dynamic(pdyn: list[np.ndarray], p_mean: float, k: int, p_kth: float) -> np.ndarray:
    return np.array([(p.mean() >= p_mean) or (p.size >= k and np.sort(p)[-k] >= p_kth) for p in pdyn])


def budget(log: Path, cfg: TrackstampConfig, a: np.ndarray) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    data = load(log, TrackstampConfig(), a)
    seg_p: list[np.ndarray] = []
    obs, tracks = instrumented_replay(data, cfg, a, seg_p)
    gt = read_groundtruth(log / "groundtruth.parquet")
    sensor = Pose2D(*data["base_T_laser"])
    sx, sy = data["sensor"]
    view = _in_view(obs["x_m"].to_numpy(float), obs["y_m"].to_numpy(float), 30.0, 180.5, sensor)
    row, dist = nearest_rows(obs, gt)
    ok = row >= 0
    g = gt.iloc[np.where(ok, row, 0)].reset_index(drop=True)
    moving_box = ok & (dist <= 1.0) & (g["speed_mps"].to_numpy() > 0.3)
    bearing = np.arctan2(g["y_m"].to_numpy() - sy, g["x_m"].to_numpy() - sx)
    tc = cfg.tracker
    dyn = _rule_dynamic(seg_p, tc.redetect_p_dynamic, tc.redetect_kth, tc.redetect_kth_p_dynamic)
    prior = cfg.motion.prior
    at_prior = np.array([np.mean(np.abs(q - prior) < 1e-9) for q in seg_p])
    below = np.array([np.mean(q < prior - 1e-9) for q in seg_p])
    weak = np.array([np.mean((q > prior + 1e-9) & (q < 0.6)) for q in seg_p])
    inf_mean = np.array([q[np.abs(q - prior) >= 1e-9].mean() if (np.abs(q - prior) >= 1e-9).any() else np.nan
                         for q in seg_p])
    first_t = obs.groupby("track_id")["t_s"].transform("min")
    obs = obs.assign(view=view, mov=moving_box, agent3=ok & (dist <= 3.0), near1=ok & (dist <= 1.0),
                     obj=np.where(ok, g["object_id"].to_numpy(), -1), label=np.where(ok, g["label"], "?"),
                     obj_speed=g["speed_mps"].to_numpy(), range_m=np.hypot(g["x_m"] - sx, g["y_m"] - sy).to_numpy(),
                     bearing_deg=np.degrees(bearing), radial=np.abs(np.cos(g["yaw_rad"].to_numpy() - bearing)),
                     n_ret=g["n_returns"].to_numpy(), seg_dyn=dyn, at_prior=at_prior, inf_mean=inf_mean, below=below, weak=weak,
                     age_s=obs["t_s"] - first_t)
    ev = obs[obs["view"]]
    share = ev.groupby("track_id")["mov"].mean()
    truth = share > 0.5
    tr = tracks.set_index("track_id")
    pers = tr["persistent"].astype(bool).reindex(truth.index).fillna(False)
    key = (ev["t_s"] * 1e6).round().astype(np.int64)
    selp = ev["track_id"].map(pers).fillna(False).to_numpy(bool) & (ev["obj"].to_numpy() >= 0)
    by_obj_t = set(zip(key[selp], ev["obj"][selp], strict=True))
    rows = []
    min_age = cfg.persistency.min_age_s
    for tid in truth.index:
        t = tr.loc[tid]
        e = ev[ev["track_id"] == tid]
        dur = t["t_end_s"] - t["t_start_s"]
        ke = (e["t_s"] * 1e6).round().astype(np.int64)
        shared = np.mean([(k, ob) in by_obj_t for k, ob in zip(ke, e["obj"], strict=True)]) if len(e) else 0.0
        nonred = ~e["redetected"]
        seg_static = (nonred & ~e["seg_dyn"]).mean()
        slow_est = (nonred & e["seg_dyn"]).mean()
        coast = 1.0 - t["n_scans"] / max(t["n_steps"], 1)
        if truth[tid]:
            if pers[tid]:
                cause = "ok"
            elif dur < min_age:
                cause = "young"
            elif shared >= 0.5:
                cause = "second"
            elif share[tid] < 0.8:
                cause = "mixed"
            elif coast >= 0.5:
                cause = "low_redet:coast"
            elif seg_static >= slow_est:
                cause = "low_redet:seg_static"
            else:
                cause = "low_redet:slow_est"
        else:
            if not pers[tid]:
                cause = "static_ok"
            elif e["near1"].any() and e["mov"].any():
                cause = "static:near_moving"
            elif e["agent3"].mean() > 0.5:
                cause = "static:near_agent"
            else:
                cause = "static:scenery"
        m = e[e["mov"]]
        rows.append({"log": log.name, "track_id": tid, "truth": "moving" if truth[tid] else "static",
                     "pers": bool(pers[tid]), "cause": cause, "end": t["end"], "dur_s": dur, "n_obs": len(e),
                     "n_steps": t["n_steps"], "coast": coast, "mov_share": share[tid],
                     "redet": e["redetected"].mean(), "seg_static": seg_static, "slow_est": slow_est,
                     "p_max": t["persistency"], "shared": shared,
                     "label": m["label"].mode().iloc[0] if len(m) else "?",
                     "obj_speed": m["obj_speed"].median(), "radial": m["radial"].median(),
                     "range_m": m["range_m"].median(), "abs_bearing": m["bearing_deg"].abs().median(),
                     "n_ret": m["n_ret"].median(), "at_prior": m["at_prior"].median(),
                     "below": m["below"].median()})
    return pd.DataFrame(rows), obs, tracks


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--set", default="{}")
    ap.add_argument("--out", type=Path, default=Path("/tmp/PERS/budget"))
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    pd.set_option("display.width", 250)
    a = load_default_profile().transition_array()
    allt, allo = [], []
    for log in args.logs:
        for seed in (int(s) for s in args.seeds.split(",")):
            cfg = TrackstampConfig().updated(json.loads(args.set)).updated({"tracker": {"random_state": seed}})
            df, obs, _ = budget(log, cfg, a)
            df["seed"] = seed
            obs = obs.assign(log=log.name, seed=seed)
            allt.append(df)
            allo.append(obs)
            mv = df[df["truth"] == "moving"]
            st = df[df["truth"] == "static"]
            print(f"{log.name:10s} s{seed} moving {len(mv)} pers {mv['pers'].mean():.3f} | static {len(st)} pers "
                  f"{st['pers'].mean():.3f}", flush=True)
    df = pd.concat(allt, ignore_index=True)
    obs = pd.concat(allo, ignore_index=True)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_parquet(args.out / "tracks.parquet")
    obs.drop(columns=[c for c in obs.columns if obs[c].dtype == object and c not in ("label", "log")]).to_parquet(
        args.out / "obs.parquet")
    n_seeds = df["seed"].nunique()
    print(f"\nper cause (counts summed over logs, divided by {n_seeds} seeds):")
    cols = ["n_obs", "dur_s", "redet", "seg_static", "slow_est", "coast", "mov_share", "obj_speed", "radial",
            "range_m", "abs_bearing", "n_ret", "at_prior", "below"]
    agg = df.groupby(["truth", "cause"]).agg(n=("track_id", "size"), **{c: (c, "median") for c in cols})
    agg["n"] = agg["n"] / n_seeds
    print(agg.round(2).to_string())
    print(pd.crosstab([df["truth"], df["cause"]], df["end"]).div(n_seeds).round(1).to_string())
    print(pd.crosstab([df["truth"], df["cause"]], df["label"]).div(n_seeds).round(1).to_string())


if __name__ == "__main__":
    main()
