"""Experiment helper (not a test module): what the tracker saw of a walker beside another (session 21, PAIR11).

Replays one log (``replay_tracker.py``'s recorded input, one tracker seed) with the initiator's
``select`` wrapped, and for every scan and every moving ground-truth walker with a moving walker
0.35-0.8 m away (a group member: the simulator's groups walk 0.55 m abreast) records how the
tracker's measurements (after the grouping and any cut) hold its returns (box grown 0.15 m):
``kind`` ``shared`` (a measurement also holding the companion's), ``separate`` (one of its own) or
``none``; for ``separate``: the initiator's view of that measurement (mean P(dynamic), the
tracker's dynamic rule, sum of betas, taken by a track, started a track, cut run, the return rule's
exclusion, the nearest track); for ``shared``: its returns, end-to-end span, the best two-run cut's
centroid separation and run spans (``split_pairs``' tests), the claiming tracks and the largest
extent among them; ``own``: a track within 0.3 m of the walker and nearer to it than to the companion.
Join with ``miss_decompose.py --out`` on (t_s, object_id) to read the ``pers_taken`` rows.

Run: ``python tests/tracking/pair_rows.py LOG SEED [--set JSON] --out ROWS.parquet``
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


def _shared(rec: dict, mp: np.ndarray, in_me: np.ndarray, in_other: np.ndarray, tpos_b: np.ndarray,
            ext: np.ndarray) -> None:
    """The shared measurement's returns ``mp`` against split_pairs' tests, into ``rec``."""
    n = mp.shape[0]
    rec.update(npts=int(n), span=float(np.hypot(*(mp[-1] - mp[0]))), n_me_in=int(in_me.sum()),
               n_other_in=int(in_other.sum()))
    if n >= 4:
        cs, cq = np.cumsum(mp, 0), np.cumsum((mp ** 2).sum(1))
        kk = np.arange(2, n - 1)
        c1, c2 = cs[kk - 1] / kk[:, None], (cs[-1] - cs[kk - 1]) / (n - kk)[:, None]
        cost = ((cq[kk - 1] - (cs[kk - 1] ** 2).sum(1) / kk)
                + ((cq[-1] - cq[kk - 1]) - ((cs[-1] - cs[kk - 1]) ** 2).sum(1) / (n - kk)))
        b = int(np.argmin(cost))
        k = kk[b]
        rec.update(cut_sep=float(np.hypot(*(c1[b] - c2[b]))), run1=float(np.hypot(*(mp[k - 1] - mp[0]))),
                   run2=float(np.hypot(*(mp[-1] - mp[k]))),
                   cut_right=bool((in_me[:k].mean() > 0.8 and in_other[k:].mean() > 0.8)
                                  or (in_other[:k].mean() > 0.8 and in_me[k:].mean() > 0.8)))
    cl = (np.hypot(*(tpos_b[:, None] - mp[None]).transpose(2, 0, 1)).min(1) <= 0.5 if tpos_b.shape[0]
          else np.zeros(0, bool))
    rec.update(n_claim=int(cl.sum()), claim_ext=float(ext[cl].max()) if cl.any() else np.nan)


def pair_rows(log: Path, seed: int, overrides: dict) -> pd.DataFrame:
    """One row per (scan, walker with a companion 0.35-0.8 m away); see the module docstring."""
    data, cfg, tr, gtk = seeded_tracker(log, seed, overrides)
    cap: dict = {}
    select = tr.initiator.select

    def wrapped(centroids, mean_pdyn, counts, beta_sum, pos, ext, points_m, dynamic, taken, upd, peeled, *rest):
        new = select(centroids, mean_pdyn, counts, beta_sum, pos, ext, points_m, dynamic, taken, upd, peeled, *rest)
        act = ~tr._lost
        cap.update(centroids=centroids.copy(), pdyn=mean_pdyn.copy(), dyn=None if dynamic is None else dynamic.copy(),
                   beta=beta_sum.copy(), taken=taken.copy(), pos=pos.copy(), ext=ext.copy(), upd=upd.copy(),
                   ids=tr._ids[act].copy(), est=(tr._p_max >= cfg.persistency.threshold)[act].copy(),
                   bounds=points_m.bounds.copy(), pts=points_m.array.copy(), new=set(new.tolist()),
                   peeled=None if peeled is None else peeled.copy())
        return new

    tr.initiator.select = wrapped
    rows = []
    for stamp, pts, beams, pdyn, bounds, pose in data["scans"]:
        cap.clear()
        p = Pose2D(*pose)
        tr.step(stamp, SegmentBatch(stamp, pts, beams, pdyn, bounds), p)
        g = gtk.get(round(stamp * 1e6))
        if g is None or not cap:
            continue
        mov = g[(g.speed_mps > 0.3) & (g.label.astype(str) == "pedestrian")]
        if len(mov) < 2:
            continue
        xy = mov[["x_m", "y_m"]].to_numpy()
        d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        tpos_b = p.inverse().apply(cap["pos"]) if cap["pos"].shape[0] else np.zeros((0, 2))
        bp, bb = cap["pts"], cap["bounds"]
        seg = np.repeat(np.arange(len(bb) - 1), np.diff(bb))
        for i in range(len(mov)):
            j = int(np.argmin(d[i]))
            if not 0.35 <= d[i, j] <= 0.8:
                continue
            me, ot = mov.iloc[i], mov.iloc[j]
            inb = points_in_boxes(bp, np.array([[me.x_m, me.y_m], [ot.x_m, ot.y_m]]), np.array([me.yaw_rad, ot.yaw_rad]),
                                  np.array([me.length_m, ot.length_m]), np.array([me.width_m, ot.width_m]), 0.15)
            sa, sb = set(seg[inb[:, 0]].tolist()), set(seg[inb[:, 1]].tolist())
            kind = "none" if not sa else ("shared" if sa & sb else "separate")
            dt = np.hypot(*(tpos_b - [me.x_m, me.y_m]).T) if tpos_b.shape[0] else np.zeros(0)
            do = np.hypot(*(tpos_b - [ot.x_m, ot.y_m]).T) if tpos_b.shape[0] else np.zeros(0)
            own = np.flatnonzero((dt < 0.3) & (dt < do))
            rec = dict(t_s=stamp, object_id=int(me.object_id), other_id=int(ot.object_id), sep_m=float(d[i, j]),
                       kind=kind, n_me=int(inb[:, 0].sum()), own=int(cap["ids"][own[0]]) if own.size else -1,
                       n_near=int((dt < 0.8).sum()))
            if kind == "separate":
                s = max(sa - sb, key=lambda q: int((seg[inb[:, 0]] == q).sum()))
                rec.update(pdyn=float(cap["pdyn"][s]), dyn=bool(cap["dyn"][s]) if cap["dyn"] is not None else False,
                           beta=float(cap["beta"][s]), taken=bool(cap["taken"][s]), born=s in cap["new"],
                           npts=int(bb[s + 1] - bb[s]),
                           peeled=bool(cap["peeled"][s]) if cap["peeled"] is not None else False)
                if cap["pos"].shape[0]:
                    dc = np.hypot(*(cap["pos"] - cap["centroids"][s]).T)
                    q = int(np.argmin(dc))
                    po = p.apply(bp[bb[s]:bb[s + 1]])
                    dr = np.hypot(*(po[:, None] - cap["pos"][None]).transpose(2, 0, 1)).min(0)
                    rec.update(d_track_m=float(dc[q]), near_ext_m=float(cap["ext"][q]), near_upd=bool(cap["upd"][q]),
                               near_est=bool(cap["est"][q]),
                               ret_excl=bool(np.any(dr < tr.initiator.exclusion_m + cap["ext"])))
            elif kind == "shared":
                q = max(sa & sb, key=lambda q: int((seg[inb[:, 0]] == q).sum()))
                a0, b0 = bb[q], bb[q + 1]
                rec.update(peeled=bool(cap["peeled"][q]) if cap["peeled"] is not None else False)
                _shared(rec, bp[a0:b0], inb[a0:b0, 0], inb[a0:b0, 1], tpos_b, cap["ext"])
            rows.append(rec)
    tracks = tr.finish()
    df = pd.DataFrame(rows)
    fin = pd.DataFrame({"own": [s.track_id for s in tracks], "own_persistent": [s.persistent for s in tracks]})
    return df.merge(fin, on="own", how="left")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("log", type=Path)
    ap.add_argument("seed", type=int)
    ap.add_argument("--set", default="{}")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    df = pair_rows(args.log, args.seed, json.loads(args.set))
    df.to_parquet(args.out)
    print(df.groupby("kind").size().to_string())


if __name__ == "__main__":
    main()
