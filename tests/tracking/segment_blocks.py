"""Test helper (not a test module): hand-made tracker input from blocks of returns."""

import numpy as np

from trackstamp.records import SegmentBatch

SCAN_DT_S = 1 / 37.5
"""The simulated laser's scan period (37.5 Hz)."""


def block_batch(blocks, stamp=0.0):
    """A SegmentBatch of (points (N, 2), P(dynamic)) blocks, one segment each, beams in that order."""
    pts = np.concatenate([b[0] for b in blocks])
    pdyn = np.concatenate([np.full(len(b[0]), b[1]) for b in blocks])
    bounds = np.concatenate([[0], np.cumsum([len(b[0]) for b in blocks])])
    return SegmentBatch(stamp, pts, np.arange(len(pts)), pdyn, bounds)


def body_returns(x, y, n=6):
    """(n, 2) returns of a 0.3 m wide body across x at (x, y)."""
    return np.column_stack([np.full(n, x), np.linspace(-0.15, 0.15, n) + y])


def walker_with_companion(cfg, second_body, n_scans, speed_mps=1.2, second_every=1):
    """Run a ``Tracker`` of ``cfg`` on a body walking along x at ``speed_mps`` 8 m ahead (P 0.9),
    alone for 2 s; from scan 75 also a static 2-return block 6 m further and ``second_body(x)``
    (the companion's (N, 2) returns for the walker at x), flagged dynamic (P 0.9) in one scan of
    ``second_every``, else P 0.2. Returns the summaries and, per track id, (stamp s, centroid
    (2,)) of its first observation."""
    from trackstamp.config import PersistencyConfig
    from trackstamp.records import Pose2D
    from trackstamp.tracking.tracker import Tracker

    tr = Tracker.from_config(cfg, PersistencyConfig())
    pose, first = Pose2D(0.0, 0.0, 0.0), {}
    for k in range(n_scans):
        t = k * SCAN_DT_S
        x = 8.0 + speed_mps * t
        blocks = [(body_returns(x, 0.0), 0.9)]
        if k >= 75:
            p2 = 0.9 if k % second_every == 0 else 0.2
            blocks += [(body_returns(x + 6.0, 0.3, n=2), 0.0), (second_body(x), p2)]
        for o in tr.step(t, block_batch(blocks, t), pose):
            first.setdefault(o.track_id, (t, o.segment.points_base_m.mean(axis=0)))
    return tr.finish(), first
