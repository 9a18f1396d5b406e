"""The front end's samples take max_speed as the held max of the tracker's per-scan speeds
(config samples.max_speed_hold_s; 0: the running max, the paper's)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.pipeline.test_frontend_laser_history import _NoMotion
from tests.pipeline.test_lspeed_frontend_hook import _Walker
from trackstamp.config import TrackstampConfig
from trackstamp.features.laser_speed import HeldSpeedMax
from trackstamp.pipeline.frontend import FrontEnd
from trackstamp.records import Calibration, Frame, LaserScan, Pose2D, Segment, Transform3D


def _samples(hold_s, n=40):
    rng = np.random.default_rng(4)
    segs = [np.array([2.0 + 0.14 * k, 1.0]) + rng.normal(0, 0.05, (4, 2)) for k in range(n)]
    it = iter(segs)

    def segmenter(points, beams, p_dyn, stamp):
        pts = next(it)
        return [Segment(stamp, pts, np.arange(pts.shape[0]), np.zeros(pts.shape[0]))]

    fe = FrontEnd(Calibration(base_T_laser=Transform3D.identity()), _NoMotion(), segmenter, _Walker(),
                  laser_sample_interval_s=0.01, max_speed_hold_s=hold_s)
    out = [fe.process(Frame(k, LaserScan(0.1 * k, -0.5, 0.05, np.full(20, 5.0)), Pose2D(1.0, 2.0, 0.0), None))
           for k in range(n)]
    return [s for r in out for s in r.samples], fe


def test_hold_ignores_one_scan_spike():
    """The walker's tracker speed reads 6 m/s at one scan (20) of 0.1 s: the running max keeps
    it, the held max (0.25 s) stays at the walker's 1.4 m/s; the current speed is the tracker's
    in both, and each sample's value is HeldSpeedMax's over the speeds up to its scan."""
    mx, _ = _samples(0.0)
    held, fe = _samples(0.25)
    assert [s.speed_mps for s in mx] == [s.speed_mps for s in held]
    assert mx[-1].max_speed_mps == 6.0
    assert all(s.max_speed_mps == 1.4 for s in held)
    speeds = [1.4] * 20 + [6.0] + [1.4] * 19
    assert fe.buffers[5].speeds_mps == speeds  # every scan's speed, in order
    t = [0.1 * k for k in range(40)]
    short, _ = _samples(0.05)  # shorter than a scan gap: every window is one scan, the running max
    want = [HeldSpeedMax().update(t[:k + 1], speeds[:k + 1], 0.05) for k in range(40)]
    assert [s.max_speed_mps for s in short] == want == [s.max_speed_mps for s in mx]


def test_config_and_bad_value():
    assert TrackstampConfig().samples.max_speed_hold_s == pytest.approx(0.5)
    with pytest.raises(ValueError):
        _samples(-0.1)
