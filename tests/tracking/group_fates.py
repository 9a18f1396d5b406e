"""Experiment helper (not a test module): what the tracks the walkers' switches start beside a walker
become (session 24, helper GROUP13, issue 4).

Replays one tracker seed on the recorded input (``replay_diagnose.diagnose``, so each track's truth is
the persistency figures'), with the tracker instrumented: per track its start (``heir``: a parent
established at its birth, ``_Heir``; ``par_noest``: a parent not yet established; ``plain``: none), its
heir's settling (``inherited``, ``few_redet``, ``parent_far``, ``fast`` (``centre_heir_walkers``),
``gone`` (ended before), ...), how it ended (``a_missed``, ``b_never``, ``c_stale``, ``d_dup``, ``end`` of
the log) and, for a track with a parent, whether its first five rows lie on another moving object than
its parent's rows of the same scans (``companion``) or on the same one (``same_obj``: a second track on
the parent's walker), and the share of its first 0.8 s in which both were updated by different
measurements (``own08``).

Run (from tests/tracking): ``python group_fates.py OUT.parquet SEED LOG [LOG ...] [--set JSON]``

Measured (session 24, HEAD d0f3416, tuning logs, seed 0, the switch set of ``duplicate_abreast_m``'s
description): moving tracks 333 -> 419, ending persistent 278 -> 332 (0.835 -> 0.792): of the 86 more,
105 have a parent (62 heirs, 45 persistent; 43 with a parent not yet established, 31), plain tracks 333
-> 314 at 0.835 -> 0.815. Of the 29 non-persistent ones with a parent, 15 are ``same_obj`` (34 such
tracks: a 2-return segment 0.4-0.6 m off a walker's mean on the same walker, its far side or a mixed
pixel; in the walker's true frame 0.36 m along and 0.40 across its way, companions 0.17 / 0.55, but the
estimated velocity's |cos| is 0.45 / 0.42: the centre rule cannot tell them at birth), 11 companions
(few Redetected, left behind, ended before settling). The extra false positives (fp_decompose) are all
``dup`` (120 -> 221 rows a log, seeds 0-1): seed 0, 442 of the ~550 more rows are heirs' and
parent-not-established tracks' rows within 1 m of the object their parent matched, 213 of them with no
other object within 1 m (a second track on one walker); ``same_obj`` tracks had a measurement of their
own in a median 43 % of their first 0.8 s, companions 83 %. Rows two persistent tracks report from one
measurement (the same centroid in one scan; seed 0, HEAD -> the switches): matched 161 -> 701 of 37 208
-> 39 155 (28 % of the extra matches: a group's one measurement, its centroid within 1 m of two walkers,
scored once per track), false positives 46 -> 218 of 1 481 -> 1 971.

Tried on it (``handover_replay.py``, seeds 0-1, "1" columns; HEAD 0.780 / fp 310 / moving persistent
0.830, the switches 0.812 / 411 / 0.789), none kept (patches in /tmp/GROUP13): ending a graced track
with a parent as its duplicate when its grace ends with its own measurement in < 50 % (65 %) of the
scans, the parent's centre rule off for 2 s after: 0.810 / 446 / 0.780 (0.807 / 438 / 0.787; the ended
tracks still count as non-persistent moving tracks, and companions go too); after the grace, ending one
after 10 updates in a row on its parent's measurement: 0.812 / 417 / 0.791 (the far-side tracks have
measurements of their own); both: 0.813 / 428 / 0.783; heirs of a parent established only by their
settling (``pair_inherit_late``): 0.813 / 412 / 0.792; ``init_centre_exclusion_m`` 0.45 / 0.5: 0.810 /
418 / 0.795, 0.804 / 444 / 0.807; subsets: ``init_explained_beta`` 0.1 0.805 / 439 / 0.781, no
``duplicate_abreast_m`` 0.802 / 424 / 0.789, no ``pair_span_m`` 0.802 / 439 / 0.808, ``pair_span_m`` +
``duplicate_abreast_m`` only 0.804 / 400 / 0.813. Over more seeds (the same script, paired per seed
against HEAD, seeds 0-3 / 4-7): the switches MOTA +0.032 / +0.034,
false positives +120 / +100 a log, moving persistent -0.018 / -0.028 (per-seed sd of the paired
difference 0.028 / 0.013: seeds 0-1 alone read -0.041); the centre rule also off behind a small track as
the laser sees it (the offset from its mean pointing away from the laser by more than its part across the
line of sight; seed 0: non-persistent tracks with a parent 29 -> 18, same-walker ones 15 -> 3, but plain
ones 58 -> 64) +0.033 / +0.031, +129 / +125, -0.015 / -0.015: within the seeds' spread of the switches'
figures, not kept (/tmp/GROUP13/centre_behind_on_abdd05c.diff). A trap: holding a graced track's
rows until its grace ends and reporting them then as backfilled rows gave 0.812 / 411 / 0.816 with the very same rows
matched: the persistency figures read a track's truth from its rows that are not backfilled, so the
heirs whose own rows all fell in their first 0.76 s left the count; it measures nothing about tracking.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import replay_diagnose as RD  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.evaluation.truth import MOVING_SPEED_MPS
from trackstamp.geometry.boxes import distance_points_to_boxes
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.learning.profile import load_default_profile
from trackstamp.tracking import tracker as TM
from trackstamp.tracking.deleter import PersistencyDeleter

INFO: dict[int, dict] = {}
_CUR: dict = {}
_rules, _remove, _initiate = PersistencyDeleter.rules, TM.Tracker._remove, TM.Tracker._initiate
_settle, _best = TM.Tracker._settle_heirs, TM.Tracker._best_segments


def _rules_noting(self, stamp_s, t_start_s, p, established, low_since, speed, extent, pos, vel, lost):
    gone = _rules(self, stamp_s, t_start_s, p, established, low_since, speed, extent, pos, vel, lost)
    unp = self.unpersistent(stamp_s, t_start_s, p, established, low_since, speed, extent) & ~lost
    _CUR["rules"] = (gone.copy(), unp, np.asarray(established, bool).copy())
    return gone


def _remove_noting(self, mask):
    pend = _CUR.pop("rules", None)
    for i in np.flatnonzero(mask).tolist():
        if self._finishing:
            why = "end"
        elif pend is not None and pend[0].shape == mask.shape and (pend[0] == mask).all():
            why = ("c_stale" if pend[2][i] else "b_never") if pend[1][i] else "d_dup"
        else:
            why = "a_missed"
        INFO.setdefault(int(self._ids[i]), {}).update(end=why, pmax=float(self._p_max[i]))
    b = _CUR.get("best")
    if b is not None and b[0].shape[0] == mask.shape[0]:
        _CUR["best"] = tuple(x[~mask] for x in b)
    return _remove(self, mask)


def _initiate_noting(self, stamp_s, new, centroids, batch, odom_T_base, parents=None):
    first = self._next_id
    out = _initiate(self, stamp_s, new, centroids, batch, odom_T_base, parents)
    for k in range(new.size):
        d = INFO.setdefault(first + k, {})
        d.update(born=stamp_s, parent=-1, heir=(first + k) in self._pair_heirs)
        if parents is not None and parents[k] >= 0:
            d["parent"] = int(self._ids[parents[k]])
    return out


def _best_noting(self, *args, **kw):
    out = _best(self, *args, **kw)
    best, upd = out[1], out[2]
    idx = {t: i for i, t in enumerate(self._ids.tolist())}
    for t, k in idx.items():
        d = INFO.get(t)
        if d is None or d.get("parent", -1) < 0 or self._last_stamp_s - d["born"] > 0.8:
            continue
        q = idx.get(d["parent"])
        d["n08"] = d.get("n08", 0) + 1
        d["own08"] = d.get("own08", 0) + int(q is not None and upd[k] and upd[q] and best[k] != best[q])
    _CUR["best"] = (best.copy(),)
    return out


def _settle_noting(self, stamp_s, updated, redetected, est, pos_m):
    before = {t: (r.redetected, r.parent_id) for t, r in self._pair_heirs.items()}
    pm = dict(zip(self._ids.tolist(), self._p_max.tolist(), strict=True))
    _settle(self, stamp_s, updated, redetected, est, pos_m)
    ids = self._ids.tolist()
    pm2 = dict(zip(ids, self._p_max.tolist(), strict=True))
    for t, (n_red, par) in before.items():
        if t in self._pair_heirs:
            continue
        if t not in pm2:
            why = "gone"
        elif pm2[t] > pm[t]:
            why = "inherited"
        elif n_red < self.pair_inherit_min_redetected:
            why = "few_redet"
        elif par not in pm2:
            why = "parent_gone"
        elif np.hypot(*(pos_m[ids.index(t)] - pos_m[ids.index(par)])) > self.pair_parent_m:
            why = "parent_far"
        elif max(self._max_speed[ids.index(t)], self._max_speed[ids.index(par)]) > self.peel_max_speed_mps:
            why = "fast"
        else:
            why = "already"
        INFO.setdefault(t, {})["settle"] = why


def _nearest_moving(log: Path, obs: pd.DataFrame) -> np.ndarray:
    """(n,) per observation the nearest moving object's id within 1 m (box distance), -1 for none."""
    gt = read_groundtruth(log / "groundtruth.parquet")
    gt = gt.assign(key=RD._key(gt["t_s"]))
    by = dict(tuple(gt.groupby("key")))
    out = np.full(len(obs), -1, dtype=np.int64)
    for k, o in obs.groupby("key"):
        g = by.get(k)
        if g is None:
            continue
        d = distance_points_to_boxes(o[["x_m", "y_m"]].to_numpy(), g[["x_m", "y_m"]].to_numpy(),
                                     g["yaw_rad"].to_numpy(), g["length_m"].to_numpy(), g["width_m"].to_numpy())
        d = np.where((g["speed_mps"].to_numpy() > MOVING_SPEED_MPS)[None], d, np.inf)
        j = d.argmin(axis=1)
        out[obs.index.get_indexer(o.index)] = np.where(d[np.arange(len(o)), j] <= 1.0, g["object_id"].to_numpy()[j], -1)
    return out


def _birth_class(obs: pd.DataFrame, per: pd.DataFrame) -> pd.Series:
    """Per track with a parent: ``companion`` / ``same_obj`` / ``unclear`` by its first five rows."""
    o = obs[~obs["backfilled"]] if "backfilled" in obs.columns else obs
    ob = o.set_index(["track_id", "key"])["obj"]
    out = {}
    for tid, r in per[per["parent"] >= 0].iterrows():
        first = o[o["track_id"] == tid].sort_values("t_s").iloc[:5]
        par = ob.reindex(list(zip([int(r["parent"])] * len(first), first["key"], strict=True))).to_numpy()
        mine = first["obj"].to_numpy()
        both = (mine >= 0) & (par >= 0)
        diff, same = np.mean(both & (mine != par)), np.mean(both & (mine == par))
        out[tid] = "companion" if diff >= 0.6 else ("same_obj" if same >= 0.6 else "unclear")
    return pd.Series(out, dtype=object)


def main() -> None:
    out, seed, *rest = sys.argv[1:]
    sets = "{}"
    if "--set" in rest:
        i = rest.index("--set")
        sets, rest = rest[i + 1], rest[:i] + rest[i + 2:]
    PersistencyDeleter.rules = _rules_noting  # this script's process only
    TM.Tracker._remove, TM.Tracker._initiate = _remove_noting, _initiate_noting
    TM.Tracker._best_segments, TM.Tracker._settle_heirs = _best_noting, _settle_noting
    cfg = TrackstampConfig().updated(json.loads(sets)).updated({"tracker": {"random_state": int(seed)}})
    a = load_default_profile().transition_array()
    tables = []
    for name in rest:
        INFO.clear()
        log = Path(name)
        _, per, obs = RD.diagnose(log, cfg, a)
        per = per.join(pd.DataFrame.from_dict(INFO, orient="index"), how="left")
        per["parent"] = per["parent"].fillna(-1).astype(np.int64)
        obs["obj"] = _nearest_moving(log, obs)
        per["cls"] = _birth_class(obs, per)
        per["log"] = log.name
        tables.append(per.rename_axis("track_id").reset_index())
    df = pd.concat(tables, ignore_index=True)
    df["kind"] = np.where(df["heir"].fillna(False).astype(bool), "heir",
                          np.where(df["parent"] >= 0, "par_noest", "plain"))
    df["own08_share"] = df["own08"] / df["n08"]
    df.to_parquet(out)
    m = df[df["truth"] == "moving"]
    pd.set_option("display.width", 220)
    print(f"moving tracks {len(m)}, ending persistent {m['pers'].mean():.3f}")
    print(pd.crosstab([m["kind"], m["pers"]], m["end"], margins=True))
    print(pd.crosstab([m["kind"], m["pers"]], m["settle"].fillna("-"), margins=True))
    p = m[m["parent"] >= 0]
    print(pd.crosstab([p["kind"], p["cls"]], p["pers"], margins=True))
    print(p.groupby("cls")["own08_share"].describe().round(2))


if __name__ == "__main__":
    main()
