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
