"""Experiment helper (not a test module): what the tracks started from peeled remainders
(``tracker.peel_m``, :func:`trackstamp.tracking.tracker.peel_claimed`) follow.

Replays the recorded tracker input (``replay_tracker.py``) with the config's overrides, notes
which tracks the initiator started from a peeled block, and prints per origin (peeled or not)
and per persistent flag: tracks, observations in view, and the share of those within 1 m of a
moving box, of a static ground-truth object only, or of nothing (scenery), with the label of
the nearest moving object, and the share of in-view observations of persistent tracks whose
nearest moving object is also the nearest of another persistent track's observation in that scan
(a duplicate).

Run: ``/work/venv/bin/python tests/tracking/diagnose_peel.py LOG [LOG ...] [--set JSON]``
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from frontend_harness import log_arguments  # sibling script
from replay_tracker import load, replay  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.evaluation.truth import MOVING_SPEED_MPS
from trackstamp.geometry.boxes import distance_points_to_boxes
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.tracking import tracker as tracker_mod


def replay_spied(data: dict, cfg: TrackstampConfig, a: np.ndarray) -> tuple[pd.DataFrame, pd.DataFrame, set[int]]:
    """``replay`` plus the ids of the tracks the initiator started from peeled blocks."""
    born: set[int] = set()
    orig_select = tracker_mod.DynamicSegmentInitiator.select
    orig_initiate = tracker_mod.Tracker._initiate
    last: dict[str, object] = {}

    def spy_select(self_i, *a_, **k_):
        last["peeled"] = a_[10] if len(a_) > 10 else None  # the tracker passes ``peeled`` 11th
        return orig_select(self_i, *a_, **k_)

    def spy_initiate(self, stamp_s, new, centroids, batch, odom_T_base):
        peeled = last.get("peeled")
        if peeled is not None:
            born.update(self._next_id + k for k, j in enumerate(new) if peeled[j])
        return orig_initiate(self, stamp_s, new, centroids, batch, odom_T_base)

    tracker_mod.DynamicSegmentInitiator.select = spy_select
    tracker_mod.Tracker._initiate = spy_initiate
    try:
        obs, tracks, _ = replay(data, cfg, a)
    finally:
        tracker_mod.DynamicSegmentInitiator.select = orig_select
        tracker_mod.Tracker._initiate = orig_initiate
    return obs, tracks, born


def main() -> None:
    args, cfg, a = log_arguments()
    pd.set_option("display.width", 200)
    for log in args.logs:
        data = load(log, TrackstampConfig(), a)
        obs, tracks, born_peeled = replay_spied(data, cfg, a)
        gt = read_groundtruth(log / "groundtruth.parquet")
        sx, sy = data["sensor"]
        key_o = np.round(obs["t_s"].to_numpy() * 1e6).astype(np.int64)
        key_g = np.round(gt["t_s"].to_numpy() * 1e6).astype(np.int64)
        gt = gt.assign(key=key_g)
        obs = obs.assign(key=key_o)
        r = np.hypot(obs["x_m"] - sx, obs["y_m"] - sy)
        ang = np.degrees(np.arctan2(obs["y_m"] - sy, obs["x_m"] - sx))
        obs = obs[(r <= 30) & (np.abs(ang) <= 90)].copy()
        pers = tracks.set_index("track_id")["persistent"]
        obs["pers"] = pers.reindex(obs["track_id"]).to_numpy(bool)
        obs["peeled"] = obs["track_id"].isin(born_peeled)
        gt_by = dict(tuple(gt.groupby("key")))
        cat = np.full(len(obs), "none", dtype=object)
        lab = np.full(len(obs), "", dtype=object)
        obj = np.full(len(obs), -1, dtype=np.int64)
        for key, o in obs.groupby("key"):
            g = gt_by.get(key)
            if g is None:
                continue
            box = (g[["x_m", "y_m"]].to_numpy(), g["yaw_rad"].to_numpy(), g["length_m"].to_numpy(),
                   g["width_m"].to_numpy())
            d = distance_points_to_boxes(o[["x_m", "y_m"]].to_numpy(), *box)
            moving = g["speed_mps"].to_numpy() > MOVING_SPEED_MPS
            dm = np.where(moving[None], d, np.inf)
            near_m = dm.min(axis=1) <= 1.0
            near_s = d.min(axis=1) <= 1.0
            rows = obs.index.get_indexer(o.index)
            cat[rows] = np.where(near_m, "moving", np.where(near_s, "static_obj", "none"))
            k = np.argmin(dm, axis=1)
            lab[rows] = np.where(near_m, g["label"].to_numpy()[k], "")
            obj[rows] = np.where(near_m, g["object_id"].to_numpy()[k], -1)
        obs["cat"], obs["label"], obs["obj"] = cat, lab, obj
        pm = obs[obs["pers"] & (obs["obj"] >= 0)]
        dup = pm.duplicated(["key", "obj"], keep=False)
        obs["dup"] = False
        obs.loc[pm.index[dup.to_numpy()], "dup"] = True
        print(f"== {log.name}: {len(born_peeled)} tracks born peeled of {len(tracks)}")
        print(obs.groupby(["peeled", "pers", "cat"]).size().unstack(fill_value=0).to_string())
        print("moving obs by label:")
        print(obs[obs["cat"] == "moving"].groupby(["peeled", "pers", "label"]).size().unstack(fill_value=0).to_string())
        print("persistent obs on an object another persistent track also covers:",
              obs[obs["pers"]].groupby("peeled")["dup"].mean().round(3).to_dict())
        obs.to_parquet(f"/tmp/trk/peelobs_{log.name}.parquet")


if __name__ == "__main__":
    main()
