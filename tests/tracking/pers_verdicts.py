"""Experiment helper (not a test module): alternative end-of-track persistency verdicts, offline.

Replays the tracker (``pers_breakdown.instrumented_replay``: every emitted observation with its
P(Persistent) after that scan's HMM step) and scores, with the same metric as ``replay_tracker.py``,
the tracks table with ``persistent`` recomputed by each verdict:

- ``shipped``: the tracker's (max P over the steps at which the track is >= min_age_s old);
- ``last_obs``: P after the track's last observation >= threshold (its state when last seen,
  before coasting), for every track;
- ``young_last``: shipped, and a track that ended younger than min_age_s is persistent when
  its P after its last observation reached the threshold (and it has >= N observations);
- ``max_all``: max P over all its observations, whatever its age.

Run: ``/work/venv/bin/python tests/tracking/pers_verdicts.py LOG... [--seeds 0,1] [--set JSON]``
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import pandas as pd
from pers_breakdown import instrumented_replay  # sibling script
from replay_tracker import load, score  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.learning.profile import load_default_profile


def verdicts(obs: pd.DataFrame, tracks: pd.DataFrame, min_age_s: float, thr: float) -> dict[str, pd.Series]:
    g = obs.sort_values("t_s", kind="stable").groupby("track_id")
    p_last = g["p"].last()
    p_all = g["p"].max()
    n_obs = g.size()
    tr = tracks.set_index("track_id")
    young = (tr["t_end_s"] - tr["t_start_s"]) < min_age_s
    shipped = tr["persistent"].astype(bool)
    pl = p_last.reindex(tr.index).fillna(0.0)
    no = n_obs.reindex(tr.index).fillna(0)
    out = {"shipped": shipped, "last_obs": pl >= thr, "max_all": p_all.reindex(tr.index).fillna(0.0) >= thr}
    for k in (1, 8, 15):
        out[f"young_last{k}"] = shipped | (young & (pl >= thr) & (no >= k))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--set", default="{}")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    a = load_default_profile().transition_array()
    res: dict[str, list] = {}
    for log in args.logs:
        data = load(log, TrackstampConfig(), a)
        for seed in (int(s) for s in args.seeds.split(",")):
            cfg = TrackstampConfig().updated(json.loads(args.set)).updated({"tracker": {"random_state": seed}})
            obs, tracks = instrumented_replay(data, cfg, a)
            for name, flag in verdicts(obs, tracks, cfg.persistency.min_age_s, cfg.persistency.threshold).items():
                t2 = pd.DataFrame({"track_id": flag.index, "persistent": flag.to_numpy()})
                conf = score(log, data, obs[["t_s", "track_id", "x_m", "y_m"]], t2)
                mv, p = conf["moving"], conf["persistency"]
                res.setdefault(name, []).append((log.name, seed, mv["mota"], mv["idf1"],
                                                 p["fraction_moving_persistent"], p["fraction_static_persistent"]))
            print(log.name, seed, flush=True)
    for name, rows in res.items():
        df = pd.DataFrame(rows, columns=["log", "seed", "mota", "idf1", "mov", "stat"])
        per = df.groupby("log", sort=False)[["mota", "idf1", "mov", "stat"]].mean()
        m = per.mean()
        print(f"{name:12s} MOTA {m['mota']:.3f} IDF1 {m['idf1']:.3f} moving pers {m['mov']:.3f} "
              f"static pers {m['stat']:.3f} | " + " ".join(f"{lg}:{r.mota:.3f}/{r.mov:.2f}/{r.stat:.3f}"
                                                            for lg, r in per.iterrows()))


if __name__ == "__main__":
    main()
