"""Laser feature 16, occluded_frac: the share of the track's observations so far whose segment
has an occluded edge (the front end's per-observation flags, TrackBuffer.edge_occluded)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.pipeline.test_frontend_laser_history import _NoMotion
from tests.pipeline.test_lspeed_frontend_hook import _Walker
from trackstamp.features.laser import (
    FEATURE_NAMES,
    N_FEATURES,
    laser_features,
    laser_features_batch,
)
from trackstamp.pipeline.frontend import FrontEnd, TrackBuffer
from trackstamp.pipeline.run import sample_rows_features
from trackstamp.pipeline.tables import SampleRows
from trackstamp.records import Calibration, Frame, LaserScan, Pose2D, Segment, Transform3D

BEAMS = np.arange(8, 12)


def _stream(n=40, hidden=lambda k: k % 3 == 0):
    """The walker's segment on beams 8-11 of a 20-beam scan at 5 m; at the scans ``hidden(k)``
    beam 7 (beside its first return) hits something 1 m away: an occluded edge there."""
    rng = np.random.default_rng(4)
    segs = [np.array([2.0 + 0.14 * k, 1.0]) + rng.normal(0, 0.05, (4, 2)) for k in range(n)]
    it = iter(segs)

    def segmenter(points, beams, p_dyn, stamp):
        pts = next(it)
        return [Segment(stamp, pts, BEAMS.copy(), np.zeros(pts.shape[0]))]

    fe = FrontEnd(Calibration(base_T_laser=Transform3D.identity()), _NoMotion(), segmenter, _Walker(),
                  laser_sample_interval_s=0.25)
    results = []
    for k in range(n):
        ranges = np.full(20, 5.0)
        if hidden(k):
            ranges[7] = 1.0
        results.append(fe.process(Frame(k, LaserScan(0.1 * k, -0.5, 0.05, ranges), Pose2D(1.0, 2.0, 0.0), None)))
    return results, fe


def test_samples_carry_the_running_share():
    results, fe = _stream()
    flags = fe.buffers[5].edge_occluded
    assert flags == [k % 3 == 0 for k in range(40)]
    samples = [(k, s) for k, r in enumerate(results) for s in r.samples]
    assert len(samples) >= 10
    for k, s in samples:
        assert s.occluded_frac == pytest.approx(np.mean(flags[:k + 1]), rel=1e-12)
    rows = SampleRows()
    for r in results:
        rows.add(r)
    X = sample_rows_features(rows, np.zeros(2))
    col = FEATURE_NAMES.index("occluded_frac")
    assert X.shape == (len(samples), N_FEATURES) and col == 16
    np.testing.assert_array_equal(X[:, col], [s.occluded_frac for _, s in samples])
    never, _ = _stream(hidden=lambda k: False)
    assert all(s.occluded_frac == 0.0 for r in never for s in r.samples)


def test_buffer_share_counts_only_new_flags():
    buf = TrackBuffer(3)
    assert buf.occluded_share() == 0.0
    buf.edge_occluded += [True, False, False, True]
    assert buf.occluded_share() == 0.5
    buf.edge_occluded += [True] * 4
    assert buf.occluded_share() == 0.75


def test_feature_column_given_or_zero():
    pts = [np.array([[1.0, 0.0], [1.1, 0.1]]), np.array([[3.0, 1.0]])]
    X = laser_features_batch(pts, np.zeros(2), np.ones(2), np.ones(2), occluded_frac=np.array([0.25, 1.0]))
    np.testing.assert_array_equal(X[:, 16], [0.25, 1.0])
    np.testing.assert_array_equal(X[:, :16], laser_features_batch(pts, np.zeros(2), np.ones(2), np.ones(2))[:, :16])
    assert laser_features(pts[0], np.zeros(2), 1.0, 1.0)[16] == 0.0
    with pytest.raises(ValueError, match="occluded_frac"):
        laser_features_batch(pts, np.zeros(2), np.ones(2), np.ones(2), occluded_frac=np.zeros(3))
