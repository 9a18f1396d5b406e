"""The front end's samples take speed / max_speed from the chosen estimator (config
samples.speed_estimator; features/laser_speed.py)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.pipeline.test_frontend_laser_history import _NoMotion
from trackstamp.features.laser_speed import CentroidSpeeds
from trackstamp.pipeline.frontend import FrontEnd
from trackstamp.records import (
    Calibration,
    Frame,
    LaserScan,
    Pose2D,
    Segment,
    TrackObservation,
    Transform3D,
)


class _Walker:
    """Track 5, a walker at 1.4 m/s in x; at scan 20 a neighbour merges into its segment (the
    centroid jumps 0.8 m) and the tracker's speed reads 6 m/s."""

    def __init__(self):
        self.k = -1

    def step(self, stamp_s, segments, odom_T_base):
        self.k += 1
        return [TrackObservation(stamp_s, 5, segments[0], odom_T_base, 6.0 if self.k == 20 else 1.4, True, 0.9)]

    @property
    def track_ids(self):
        return np.array([5], dtype=np.int64)

    def state_estimates(self):
        return np.zeros((1, 2)), np.array([[6.0 if self.k == 20 else 1.4, 0.0]])

    def pop_finished(self):
        return []

    def finish(self):
        pass


def _samples(estimator, n=40):
    rng = np.random.default_rng(4)
    segs = [np.array([2.0 + 0.14 * k, 1.0]) + rng.normal(0, 0.05, (4, 2)) + (0.8 if k == 20 else 0.0)
            for k in range(n)]
    it = iter(segs)

    def segmenter(points, beams, p_dyn, stamp):
        pts = next(it)
        return [Segment(stamp, pts, np.arange(pts.shape[0]), np.zeros(pts.shape[0]))]

    fe = FrontEnd(Calibration(base_T_laser=Transform3D.identity()), _NoMotion(), segmenter, _Walker(),
                  laser_sample_interval_s=0.01, speed_estimator=estimator, speed_window_s=2.0,
                  speed_consistency_tol_m=0.15)
    out = [fe.process(Frame(k, LaserScan(0.1 * k, -0.5, 0.05, np.full(20, 5.0)), Pose2D(1.0, 2.0, 0.0), None))
           for k in range(n)]
    return [s for r in out for s in r.samples], segs


def test_estimators():
    tracker, _ = _samples("tracker")
    assert tracker[-1].max_speed_mps == 6.0 and tracker[-1].speed_mps == 1.4
    cmax, segs = _samples("centroid_max")
    assert [s.speed_mps for s in cmax] == [s.speed_mps for s in tracker]
    assert abs(cmax[-1].max_speed_mps - 1.4) < 0.3
    cen, _ = _samples("centroid")
    ref = CentroidSpeeds(2.0, consistency_tol_m=0.15)
    stamps = [0.1 * k for k in range(len(segs))]
    pts = [s + np.array([1.0, 2.0]) for s in segs]  # base -> odom at the pose (1, 2, 0)
    want = [ref.update(5, stamps[:k + 1], pts[:k + 1]) for k in range(len(segs))]
    np.testing.assert_allclose([(s.speed_mps, s.max_speed_mps) for s in cen], want, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError):
        _samples("kalman")
