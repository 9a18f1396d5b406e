"""Dev script (not a test module): does a spot that flickers tell vegetation from far walkers?

Session 24 (issue 4, moving tracks ending persistent): every more sensitive motion test tried for
far one-return walkers (``neighbour_beams`` 0, static evidence from the centre beam only, longer
lags) lost to the simulator's bushes, whose leaves drop out at random scan to scan, so a beam
passes where a leaf is a scan later: the free-space test's "free then, hit now". A walker's spot
is hit in one run while it passes; a bush's spot is hit, missed, hit again. This script counts,
for every return, the separate runs of scans in which its odometry-frame cell held a return over
the ``--window`` scans before (from ``motion_returns.py --save``'s tables), by truth.

Measured (window 40 scans = 1.07 s at 37.5 Hz, 0.25 m cells; share of returns whose cell had >= 4
runs), campus 12 / crowded 5: bush returns flagged P > 0.6 0.859 / 0.867 (all bush returns 0.734
/ 0.747); moving walkers >= 20 m flagged 0.009 / 0.064 (all 0.052 / 0.076); walkers < 20 m flagged
0.007 / 0.022; moving cars flagged 0.041 / 0.033. So a "flickering cell" rule (>= 4 runs in the
last second: no free-space evidence) would remove most bush flags at a few per cent of the
movers', which might let a more sensitive test for far walkers through. Not built yet.

Run: ``python tests/perception/motion_returns.py /tmp/DATA/track/campus12 --save`` first, then
``python tests/perception/flicker_runs.py campus12 [crowded5 ...] [--window 40] [--cell 0.25]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

CACHE = Path("/tmp/motion_returns_cache")


def cell_keys(x_m: np.ndarray, y_m: np.ndarray, cell_m: float) -> np.ndarray:
    """(N,) int64 key of each position's ``cell_m`` square cell (positions within 25 km)."""
    return ((np.floor(x_m / cell_m).astype(np.int64) + 100_000) * 200_000
            + np.floor(y_m / cell_m).astype(np.int64) + 100_000)


def cell_runs(k: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, window: int, cell_m: float) -> np.ndarray:
    """(N,) per return (scan index ``k``, odometry position): the separate runs of consecutive
    scans in which its cell held a return among the ``window`` scans before its own."""
    cid = cell_keys(x_m, y_m, cell_m)
    key = cid * 100_000 + k
    u = np.unique(key)  # (cell, scan) pairs with a return, sorted by cell then scan
    uc, uk = u // 100_000, u % 100_000
    start = np.ones(u.size, dtype=bool)
    start[1:] = (uc[1:] != uc[:-1]) | (uk[1:] - uk[:-1] > 1)
    cum = np.cumsum(start)
    lo = np.searchsorted(u, cid * 100_000 + (k - window))
    hi = np.searchsorted(u, key)
    lo_c = np.minimum(lo, u.size - 1)
    return np.where(hi > lo, cum[np.maximum(hi - 1, 0)] - cum[lo_c] + start[lo_c], 0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="+", help="log names whose motion_returns table is saved (e.g. campus12)")
    ap.add_argument("--window", type=int, default=40)
    ap.add_argument("--cell", type=float, default=0.25)
    args = ap.parse_args()
    for log in args.logs:
        df = pd.read_parquet(CACHE / f"returns_{log}.parquet")
        runs = cell_runs(df["k"].to_numpy().astype(np.int64), df["x_odom_m"].to_numpy(), df["y_odom_m"].to_numpy(),
                         args.window, args.cell)
        flag = df["p"].to_numpy() > 0.6
        walker = (df["cat"] == "moving").to_numpy() & (df["label"] == "pedestrian").to_numpy()
        far = df["range_m"].to_numpy() >= 20
        groups = {"bush, flagged": (df["cat"] == "bush").to_numpy() & flag,
                  "bush, all": (df["cat"] == "bush").to_numpy(),
                  "walker >= 20 m, flagged": walker & far & flag,
                  "walker >= 20 m, all": walker & far,
                  "walker < 20 m, flagged": walker & ~far & flag,
                  "car moving, flagged": (df["cat"] == "moving").to_numpy() & (df["label"] == "car").to_numpy() & flag}
        print(f"== {log}: window {args.window} scans, cell {args.cell} m; share of returns with >= 2 / 3 / 4 / 6 runs")
        for name, sel in groups.items():
            r = runs[sel]
            shares = " ".join(f"{np.mean(r >= m):.3f}" if r.size else "-" for m in (2, 3, 4, 6))
            print(f"  {name:26s} n={r.size:7d}  {shares}")


if __name__ == "__main__":
    main()
