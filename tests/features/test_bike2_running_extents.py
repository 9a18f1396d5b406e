"""The running median of the heading extents (features.laser.RunningExtents): one wrong scan of a
track (a newborn filter's heading, a segment merged with a neighbour) must not stay in its
features, as it does in a running maximum."""

import numpy as np
import pytest

from trackstamp.features.laser import N_HISTORY, RunningExtents


def _feed(stat: str, rows) -> np.ndarray:
    r = RunningExtents(stat)
    return np.array([r.update(*row) for row in rows])


def test_a_wrong_early_scan_is_forgotten_by_the_median_not_by_the_max():
    # a motorbike: scan 2 seen across a wrong heading (1.4 m wide), then 0.5 m wide, 1.9 m long
    rows = [(1.9, 0.5, 6), (0.6, 1.4, 6)] + [(1.9, 0.5, 8)] * 9
    med, mx = _feed("median", rows), _feed("max", rows)
    assert mx[-1, 1] == pytest.approx(1.4)  # the running max keeps the wrong scan
    assert med[-1, 1] == pytest.approx(0.5) and med[-1, 0] == pytest.approx(1.9)
    np.testing.assert_array_equal(med[:, 2], mx[:, 2])  # the point count is a running max in both
    assert med[-1, 2] == 8


def test_median_is_the_upper_middle_of_the_scans_with_two_returns():
    rows = [(0.0, 0.0, 1), (1.0, 0.1, 3), (3.0, 0.3, 2), (2.0, 0.2, 5), (9.0, 0.9, 1), (4.0, 0.4, 4)]
    out = _feed("median", rows)
    # the first scan has one return: its own (zero) values; one-return scans never enter the median
    np.testing.assert_allclose(out[0], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(out[:, 0], [0.0, 1.0, 3.0, 2.0, 2.0, 3.0])
    np.testing.assert_allclose(out[:, 1], [0.0, 0.1, 0.3, 0.2, 0.2, 0.3])
    assert out.shape == (len(rows), N_HISTORY)


def test_max_matches_a_cumulative_maximum():
    rng = np.random.default_rng(3)
    rows = np.column_stack([rng.uniform(0, 4, 50), rng.uniform(0, 2, 50), rng.integers(1, 30, 50)])
    np.testing.assert_allclose(_feed("max", rows), np.maximum.accumulate(rows, axis=0))


def test_bad_statistic():
    with pytest.raises(ValueError, match="statistic"):
        RunningExtents("mean")
    with pytest.raises(ValueError, match="min_points"):
        RunningExtents("median", min_points=0)


# -- the front end keeps the statistic per track (pipeline.frontend.FrontEnd extent_statistic) --------------------
def _front_end_history(statistic: str, segs) -> np.ndarray:
    from tests.pipeline.test_frontend_laser_history import _NoMotion, _OneTrack
    from trackstamp.pipeline.frontend import FrontEnd
    from trackstamp.records import Calibration, Frame, LaserScan, Pose2D, Segment, Transform3D

    it = iter(segs)

    def segmenter(points, beams, p_dyn, stamp):
        pts = next(it)
        return [Segment(stamp, pts, np.arange(pts.shape[0]), np.zeros(pts.shape[0]))]

    fe = FrontEnd(Calibration(base_T_laser=Transform3D.identity()), _NoMotion(), segmenter,
                  _OneTrack([[2.0, 0.0]] * len(segs)), laser_sample_interval_s=0.01, extent_statistic=statistic)
    n_beams = max([20] + [len(p) for p in segs])  # every segment's beam indices lie in the scan
    out = []
    for k in range(len(segs)):
        res = fe.process(Frame(k, LaserScan(0.1 * k, -0.5, 0.05, np.full(n_beams, 5.0)), Pose2D(0.0, 0.0, 0.0), None))
        out.append(res.samples[0].history)
    return np.array(out)


def test_front_end_median_forgets_one_merged_scan():
    from tests.pipeline.test_frontend_laser_history import _rect

    small, merged = _rect(1.8, 0.6), _rect(4.5, 1.9)  # a motorbike; once merged with a parked car
    segs = [small, merged] + [small] * 4
    med, mx = _front_end_history("median", segs), _front_end_history("max", segs)
    np.testing.assert_allclose(mx[-1, :2], [4.5, 1.9], atol=1e-9)
    np.testing.assert_allclose(med[1, :2], [4.5, 1.9], atol=1e-9)  # two scans: the upper of the two
    np.testing.assert_allclose(med[-1, :2], [1.8, 0.6], atol=1e-9)
    np.testing.assert_allclose(med[:, 2], mx[:, 2])


def test_front_end_refuses_an_unknown_statistic():
    with pytest.raises(ValueError, match="statistic"):
        _front_end_history("mean", [np.zeros((3, 2))])
