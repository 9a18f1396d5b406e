"""Experiment helper (not a test module): ``replay_tracker.py`` over several tracker seeds.

The tracker's particle filter is random; on these logs one seed's confirmed moving MOTA swings
by +-0.02 between runs that differ only in the random stream, so a tracker change is judged on
the mean over seeds (``tracker.random_state`` = 0..n-1) and logs. Two worker processes.

Run: ``/work/venv/bin/python tests/tracking/replay_seeds.py LOG [LOG ...] [--seeds N] [--set JSON]``
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from replay_tracker import load, replay, score  # sibling script
from threadpoolctl import threadpool_limits

from trackstamp.config import TrackstampConfig
from trackstamp.learning.profile import load_default_profile


def _one(job: tuple[str, int, str]) -> tuple:
    log, seed, overrides = job
    with threadpool_limits(1):
        a = load_default_profile().transition_array()
        cfg = TrackstampConfig().updated(json.loads(overrides))
        cfg = cfg.updated({"tracker": {"random_state": seed}})
        data = load(Path(log), TrackstampConfig(), a)
        obs, tracks, ms = replay(data, cfg, a)
        conf = score(Path(log), data, obs, tracks)
    mv, p = conf["moving"], conf["persistency"] or {}
    return (Path(log).name, seed, mv["mota"], mv["idf1"], mv["num_misses"], mv["num_false_positives"],
            mv["num_switches"], ms, *(np.nan if p.get(k) is None else p[k]
                                      for k in ("fraction_moving_persistent", "fraction_static_persistent")))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--set", default="{}")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seed-start", type=int, default=0, help="first tracker seed (seeds seed_start..+seeds-1)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    jobs = [(str(lg), s, args.set) for lg in args.logs for s in range(args.seed_start, args.seed_start + args.seeds)]
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with ProcessPoolExecutor(args.workers) as ex:
        res = list(ex.map(_one, jobs))
    per: dict[str, list] = {}
    for r in res:
        per.setdefault(r[0], []).append(r[2:])
    allm = []
    for name, rows in per.items():
        m = np.mean(rows, axis=0)
        allm.append(m)
        motas = " ".join(f"{r[0]:.3f}" for r in rows)
        print(f"{name:10s} MOTA {m[0]:.3f} ({motas}) IDF1 {m[1]:.3f} miss {m[2]:.0f} fp {m[3]:.0f} sw {m[4]:.0f} "
              f"| pers mov {m[6]:.3f} stat {m[7]:.3f} | track {m[5]:.2f} ms/scan", flush=True)
    m = np.mean(allm, axis=0)
    print(f"mean       MOTA {m[0]:.3f} IDF1 {m[1]:.3f} miss {m[2]:.0f} fp {m[3]:.0f} sw {m[4]:.0f} | pers mov "
          f"{m[6]:.3f} stat {m[7]:.3f} | track {m[5]:.2f}")


if __name__ == "__main__":
    main()
