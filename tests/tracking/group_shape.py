"""Experiment helper (not a test module): the shape of the measurements that update tracks, across and along
the track's heading, by what the measurement holds in ground truth (session 22, GROUP12, issue 4).

Replays one log (``replay_tracker.py``'s recorded input, one tracker seed) and for every observation (a
track updated by a measurement) records the measurement's extent across and along its track's heading
(the track's mean velocity, rotated into base_link), its end-to-end span, returns, the widest step
between consecutive returns across the heading, the track's speed, maximum speed, extent and age, and
``kind``: what the measurement's returns hold (ground-truth boxes grown 0.15 m, at least 2 returns a
box): ``car``, ``bike`` (any), else ``ped1``-``ped4`` (walkers), ``none`` (scenery). ``--rules`` then
prints, per kind, how many updates of walking tracks (0.3-2.2 m/s, never above 2.5, >= 5 updates) a
shape rule selects, per update and over the track's last 20 updates (median across).

What it measured (session 22, tracker defaults, seed 0, campus 12 + crowded 5): the groups' updates
are few (ped2 / ped3 / ped4 847 / 135 / 49 against ped1 7822, car 10 799, scenery 14 493) and not
narrow along their heading (median along 0.43 / 0.86 / 0.97 m: the simulator staggers a group's
members by up to +-0.6 m along their way); across >= 0.45 m and along <= 0.6 m selects 33 / 16 / 8 %
of them but also 381 single walkers, 378 car and 457 scenery updates (301 group updates of 1517);
over the last 20 updates (median across >= 0.45) 241 group rows against 1349 car, 613 scenery and
322 single-walker rows (slow cars seen end-on are as wide and as narrow). No shape rule separates
them.

Run: ``python tests/tracking/group_shape.py LOG [LOG ...] --seed 0 [--set JSON] [--out ROWS.parquet] [--rules]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
from replay_tracker import seeded_tracker  # sibling script

from trackstamp.geometry.boxes import points_in_boxes
from trackstamp.records import Pose2D, SegmentBatch


def shape_rows(log: Path, seed: int, overrides: dict) -> pd.DataFrame:
    """One row per observation of the replay; see the module docstring."""
    data, cfg, tr, gtk = seeded_tracker(log, seed, overrides)
    threshold = cfg.persistency.threshold
    rows = []
    for stamp, pts, beams, pdyn, bounds, pose in data["scans"]:
        p = Pose2D(*pose)
        tr.step(stamp, SegmentBatch(stamp, pts, beams, pdyn, bounds), p)
        _, ids_o, seg_o, batch, _ = tr.last_observed
        g = gtk.get(round(stamp * 1e6))
        if g is None or ids_o.size == 0:
            continue
        _, vel = tr.state_estimates()
        yaw = p.inverse().yaw_rad
        c, s = np.cos(yaw), np.sin(yaw)
        bp, bb = batch.points_base_m, batch.bounds
        inb = points_in_boxes(bp, g[["x_m", "y_m"]].to_numpy(), g["yaw_rad"].to_numpy(), g["length_m"].to_numpy(),
                              g["width_m"].to_numpy(), 0.15)
        lab = g["label"].astype(str).to_numpy()
        row_of = {t: k for k, t in enumerate(tr._ids.tolist())}
        for tid, j in zip(ids_o.tolist(), seg_o.tolist(), strict=True):
            k = row_of.get(tid)
            if k is None:
                continue
            mp = bp[bb[j]:bb[j + 1]]
            v = vel[k]
            vb = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])
            sp = float(np.hypot(*vb))
            h = vb / sp if sp > 0 else np.array([1.0, 0.0])
            along, across = mp @ h, mp @ np.array([-h[1], h[0]])
            hit = inb[bb[j]:bb[j + 1]].sum(0) >= 2
            nped = int((hit & (lab == "pedestrian")).sum())
            kind = ("none" if not hit.any() else "car" if (hit & (lab == "car")).any()
                    else "bike" if (hit & (lab == "bike")).any() else f"ped{min(nped, 4)}")
            rows.append(dict(t_s=stamp, track_id=tid, kind=kind, nped=nped, npts=int(mp.shape[0]),
                             along=float(np.ptp(along)), across=float(np.ptp(across)),
                             span=float(np.hypot(*(mp[-1] - mp[0]))), speed=sp, max_speed=float(tr._max_speed[k]),
                             extent=float(tr._extent[k]), n_scans=int(tr._n_scans[k]),
                             est=bool(tr._p_max[k] >= threshold),
                             gap_across=float(np.abs(np.diff(across)).max()) if mp.shape[0] > 1 else 0.0,
                             range_m=float(np.hypot(*mp.mean(0)))))
    return pd.DataFrame(rows)


def rules(df: pd.DataFrame) -> None:
    """Per kind: the walking tracks' updates a shape rule selects (per update, over the last 20)."""
    df = df.sort_values(["log", "track_id", "t_s"]).copy()
    g = df.groupby(["log", "track_id"])
    df["across_med"] = g["across"].transform(lambda x: x.rolling(20, min_periods=10).median())
    df["along_med"] = g["along"].transform(lambda x: x.rolling(20, min_periods=10).median())
    walk = df[(df.n_scans >= 5) & (df.speed >= 0.3) & (df.speed <= 2.2) & (df.max_speed <= 2.5)]
    tests = {"walking": np.ones(len(walk), bool), "across>=0.45": walk.across >= 0.45,
             "across>=0.45 along<=0.6": (walk.across >= 0.45) & (walk.along <= 0.6),
             "last 20: across>=0.45": walk.across_med >= 0.45,
             "last 20: across>=0.45 along<=0.6": (walk.across_med >= 0.45) & (walk.along_med <= 0.6)}
    tab = pd.DataFrame({name: walk[np.asarray(sel)].kind.value_counts() for name, sel in tests.items()}).fillna(0)
    print(tab.astype(int).T.to_string())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", default="{}")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--rules", action="store_true")
    args = ap.parse_args()
    df = pd.concat([shape_rows(lg, args.seed, json.loads(args.set)).assign(log=lg.name) for lg in args.logs],
                   ignore_index=True)
    if args.out is not None:
        df.to_parquet(args.out)
    walk = df[(df.n_scans >= 5) & (df.speed >= 0.5)]
    with pd.option_context("display.width", 250):
        print(walk.groupby("kind")[["along", "across", "span", "speed", "extent", "npts"]]
              .quantile([0.1, 0.5, 0.9]).unstack().round(2).to_string())
    if args.rules:
        rules(df)


if __name__ == "__main__":
    main()
