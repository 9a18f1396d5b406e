"""Experiment helper (not a test module): the tracker input recorded with a "flickering cell" cap.

Session 24's lead (``tests/perception/flicker_runs.py``): a return whose 0.25 m odometry-frame cell
held returns in at least ``RUNS`` separate runs of scans over the 40 scans before (a bush whose
leaves drop out at random, a surface that returns part of the time) gets P(dynamic) capped at the
prior (every return counts, where ``flicker_runs.py``'s tables hold those within 30 m). Done here by wrapping ``MotionDetector.update`` (numpy, ~40 ``isin`` a scan: too slow for
the front end, fine for a measurement); score the recordings with ``handover_replay.py``
(``TRK_CACHE=OUT``).

Measured (session 24, ``handover_replay.py``, "1" columns; tracker input re-recorded at RUNS 0
reproduces HEAD's figures exactly): tuning logs seeds 0-7, RUNS 0 -> 4: MOTA 0.7753 -> 0.7781, IDF1
0.7868 -> 0.7875, false positives 330 -> 267 a log, moving persistent 0.816 -> 0.814, static
clutter 0.021 -> 0.023; seeds 0-3 RUNS 5: 0.7792, 0.7937, 277, 0.806, 0.020; RUNS 6: 0.7780,
0.7826, 295, 0.820, 0.021; validation seeds 0-3 RUNS 0 -> 4: MOTA 0.8148 -> 0.8196, IDF1 0.806 ->
0.815, false positives 313 -> 259, moving persistent 0.837 -> 0.831, clutter 0.022 -> 0.033. With
``motion.neighbour_beams`` 0 (more sensitive to far walkers) the cap is not enough: tuning seeds
0-3 MOTA 0.767, false positives 568 (0.570 and 2312 without the cap).

Run (from tests/tracking): ``python flicker_record.py OUT RUNS '{"motion": {...}}' LOG [LOG ...]``
(RUNS 0: no cap, the shipped detector).
"""

from __future__ import annotations

import json
import sys
from collections import deque
from pathlib import Path

import numpy as np
import replay_tracker as R  # sibling script

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "perception"))
from flicker_runs import cell_keys  # noqa: E402  (dev script beside motion_returns.py)

from trackstamp.config import TrackstampConfig  # noqa: E402
from trackstamp.learning.profile import load_default_profile  # noqa: E402
from trackstamp.perception import motion as M  # noqa: E402

WINDOW_SCANS, CELL_M = 40, 0.25


def capped_update(runs_min: int):
    """``MotionDetector.update`` with returns in flickering cells capped at the prior."""
    update = M.MotionDetector.update

    def wrapped(self, scan, pose, *a, **k):
        p = update(self, scan, pose, *a, **k)
        hist = self.__dict__.setdefault("_flicker_cells", deque(maxlen=WINDOW_SCANS))
        beams = self.last_beam_indices
        r = scan.ranges_m[beams]
        ang = scan.angle_min_rad + scan.angle_increment_rad * beams
        xy = pose.apply(np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1))
        keys = cell_keys(xy[:, 0], xy[:, 1], CELL_M)
        if hist and keys.size:
            seen = np.stack([np.isin(keys, h) for h in hist])  # oldest scan first
            runs = seen[0].astype(int) + (seen[1:] & ~seen[:-1]).sum(axis=0)
            cap = runs >= runs_min
            if cap.any():
                p = p.copy()
                p[cap] = np.minimum(p[cap], self.prior)
        hist.append(np.unique(keys))
        return p

    return wrapped


def main() -> None:
    out, runs_min, overrides = Path(sys.argv[1]), int(sys.argv[2]), json.loads(sys.argv[3])
    if runs_min > 0:
        M.MotionDetector.update = capped_update(runs_min)
    R.CACHE = out
    a = load_default_profile().transition_array()
    cfg = TrackstampConfig().updated(overrides)
    for log in sys.argv[4:]:
        R.record(Path(log), cfg, a)
        print("recorded", log, flush=True)


if __name__ == "__main__":
    main()
