"""Experiment helper (not a test module): why the chains' motion test did not make an update Redetected.

Replays the tracker on recorded input and, at every call of ``MotionChains.moving`` (the
NonRedetected updates of tracks fast enough and with a measurement's mean P(dynamic) over the
chains' floor), records per chain the first test that failed, as ``_chain_moving_kernel`` and
:func:`vacated` decide them: ``young`` (no sample ``window_s`` old), ``disp``, ``line``, ``fill``,
``radius``, ``near`` (a return within ``vacated_m`` of the old place), ``hidden_own`` (only a
return of the track's own measurement, within 1 m of its newest sample, lies in front of the old
place: an object walking towards the laser hides its own old place), ``hidden`` (another return),
``ok``. Joined with the persistency budget's truth (``pers7_budget.py``) per track.

Run: ``/work/venv/bin/python tests/tracking/pers7_chains.py LOG... [--seeds 0] [--set JSON]``
"""

from __future__ import annotations

import argparse
import json
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
from pers7_budget import budget  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.learning.profile import load_default_profile
from trackstamp.tracking import chains as chains_mod


def _why(ch: chains_mod.MotionChains, stamp: float, r: int, pts: np.ndarray, base_T_odom) -> str:
    t, xy = ch.t[r], ch.xy[r]
    valid = ~np.isnan(t)
    old = valid & (t <= stamp - ch.window_s)
    if not old.any() or ch.last_t[r] != stamp:
        return "young"
    ref = int(np.flatnonzero(old)[np.argmax(t[old])])
    newest = int(np.flatnonzero(valid)[np.argmax(t[valid])])
    d = xy[newest] - xy[ref]
    disp = float(np.hypot(*d))
    if not disp >= ch.min_displacement_m:
        return "disp"
    u = d / max(disp, 1e-9)
    sel = valid & (t >= t[ref])
    rel = xy[sel] - xy[ref]
    along = rel @ u
    perp = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
    if (perp > ch.line_tol_m).any() or (along < -ch.line_tol_m).any() or (along > disp + ch.line_tol_m).any():
        return "line"
    n_l = ch.n_links[r, newest] - ch.n_links[r, ref]
    n_s = ch.n_scans[r, newest] - ch.n_scans[r, ref]
    if not n_l >= ch.min_fill * max(n_s, 1):
        return "fill"
    if ch.radius[r] > ch.max_radius_m:
        return "radius"
    p0 = base_T_odom.apply(xy[ref][None])[0]
    pn = base_T_odom.apply(xy[newest][None])[0]
    if pts.shape[0] == 0:
        return "ok"
    if (np.hypot(*(pts - p0).T) < ch.vacated_m).any():
        return "near"
    if chains_mod.vacated(p0[None], pts, ch.vacated_m)[0]:
        return "ok"
    others = pts[np.hypot(*(pts - pn).T) > 1.0]
    return "hidden_own" if chains_mod.vacated(p0[None], others, ch.vacated_m)[0] else "hidden"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--set", default="{}")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    pd.set_option("display.width", 250)
    a = load_default_profile().transition_array()
    rows = []
    orig = chains_mod.MotionChains.moving

    def moving(self, stamp_s, rws, pts, base_T_odom):
        out = orig(self, stamp_s, rws, pts, base_T_odom)
        for r, o in zip(np.asarray(rws).tolist(), out.tolist(), strict=True):
            why = "ok" if o else _why(self, stamp_s, r, pts, base_T_odom)
            rows.append((ctx["log"], ctx["seed"], int(self.owner[r]), stamp_s, why))
        return out

    chains_mod.MotionChains.moving = moving
    ctx: dict = {}
    tracks = []
    for log in args.logs:
        for seed in (int(s) for s in args.seeds.split(",")):
            ctx.update(log=log.name, seed=seed)
            cfg = TrackstampConfig().updated(json.loads(args.set)).updated({"tracker": {"random_state": seed}})
            df, _, _ = budget(log, cfg, a)
            df["seed"] = seed
            tracks.append(df)
    tr = pd.concat(tracks, ignore_index=True)
    ch = pd.DataFrame(rows, columns=["log", "seed", "track_id", "t_s", "why"])
    ch = ch.merge(tr[["log", "seed", "track_id", "truth", "cause"]], on=["log", "seed", "track_id"], how="left")
    print(pd.crosstab([ch["truth"], ch["cause"]], ch["why"], margins=True).to_string())
    print(Counter(ch["why"]))


if __name__ == "__main__":
    main()
