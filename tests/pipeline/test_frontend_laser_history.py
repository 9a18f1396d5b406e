"""The front end's laser-sample inputs: the tracks' velocities in base_link, the heading of
the laser extents (held in odom while a track is slow) and the causal running maxima."""

from __future__ import annotations

import json

import numpy as np
import pytest

from trackstamp.errors import InputError
from trackstamp.features.laser import HISTORY_NAMES, N_FEATURES, heading_extents_batch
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

H = {n: i for i, n in enumerate(HISTORY_NAMES)}


class _OneTrack:
    """Track 5 observed at every scan (its segment: ``segments[k]``), with the odom velocity
    ``vel_odom[k]``; at scans in ``gone`` the tracker no longer holds it after the update."""

    def __init__(self, vel_odom, gone=()):
        self.vel_odom = np.asarray(vel_odom, dtype=np.float64)
        self.gone = set(gone)
        self.k = -1

    def step(self, stamp_s, segments, odom_T_base):
        self.k += 1
        return [TrackObservation(stamp_s, 5, segments[0], odom_T_base, float(np.hypot(*self.vel_odom[self.k])),
                                 True, 0.9)]

    @property
    def track_ids(self):
        return np.array([], dtype=np.int64) if self.k in self.gone else np.array([3, 5], dtype=np.int64)

    def state_estimates(self):
        v = np.zeros((2, 2)) if self.k in self.gone else np.vstack([[9.0, 9.0], self.vel_odom[self.k]])
        return np.zeros_like(v), v

    def pop_finished(self):
        return []

    def finish(self):
        pass


class _NoMotion:
    def update(self, scan, odom_T_laser):
        return np.zeros(int(scan.valid.sum()))

    def set_last_pose(self, pose):
        pass


def _run(vel_odom, yaws, segs, gone=(), extent_statistic="median"):
    it = iter(segs)

    def segmenter(points, beams, p_dyn, stamp):
        pts = next(it)
        return [Segment(stamp, pts, np.arange(pts.shape[0]), np.zeros(pts.shape[0]))]

    fe = FrontEnd(Calibration(base_T_laser=Transform3D.identity()), _NoMotion(), segmenter,
                  _OneTrack(vel_odom, gone), laser_sample_interval_s=0.01, extent_statistic=extent_statistic)
    n_beams = max([20] + [len(p) for p in segs])  # every segment's beam indices lie in the scan
    out = []
    for k, yaw in enumerate(yaws):
        scan = LaserScan(0.1 * k, -0.5, 0.05, np.full(n_beams, 5.0))
        out.append(fe.process(Frame(k, scan, Pose2D(1.0, 2.0, yaw), None)))
    return fe, out


def _rect(length, width):
    """Outline points of a length x width box centred at (8, 0) in base_link, axes x / y."""
    t = np.linspace(-0.5, 0.5, 11)
    sides = [np.column_stack([t * length, np.full(11, s * width / 2)]) for s in (-1, 1)]
    ends = [np.column_stack([np.full(11, s * length / 2), t * width]) for s in (-1, 1)]
    return np.vstack(sides + ends) + [8.0, 0.0]


def test_velocity_is_rotated_into_base_link():
    _, res = _run([[0.0, 3.0]], [np.pi / 2], [_rect(1.0, 1.0)])
    np.testing.assert_allclose(res[0].velocities_base_mps, [[3.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(res[0].samples[0].velocity_base_mps, [3.0, 0.0], atol=1e-12)


def test_heading_is_held_in_odom_while_the_track_is_slow_or_unknown():
    box = _rect(4.0, 2.0)
    vel = [[2.0, 0.0], [0.1, 0.0], [0.0, 0.0], [0.0, 2.0]]
    yaws = [0.0, np.pi / 2, np.pi / 2, 0.0]  # the ego turns left by 90 degrees, then back
    _, res = _run(vel, yaws, [box] * 4, gone={2})
    heads = np.array([r.samples[0].heading_base for r in res])
    # scan 0: the velocity (2, 0); scan 1: slow, the odom +x heading held, i.e. base -y after the
    # ego's turn; scan 2: the tracker lost the track (no velocity), still held; scan 3: fresh +y
    np.testing.assert_allclose(heads[0], [2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(heads[1], [0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(heads[2], [0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(heads[3], [0.0, 2.0], atol=1e-12)
    assert np.isnan(res[2].samples[0].velocity_base_mps).all()
    ext = heading_extents_batch([box] * 4, heads)
    np.testing.assert_allclose(ext[:, 0], [4.0, 2.0, 2.0, 2.0], atol=1e-9)


def test_no_heading_before_the_track_first_moves():
    _, res = _run([[0.0, 0.0], [0.2, 0.1]], [0.0, 0.0], [_rect(1.0, 1.0)] * 2)
    assert all(np.isnan(r.samples[0].heading_base).all() for r in res)


def test_running_maxima_are_causal():
    small, big = _rect(1.0, 0.5), _rect(4.0, 2.0)
    segs = [small, big, small]
    fe, res = _run([[1.0, 0.0]] * 3, [0.0] * 3, segs, extent_statistic="max")
    hist = np.array([r.samples[0].history for r in res])
    np.testing.assert_allclose(hist[:, H["max_along_extent"]], [1.0, 4.0, 4.0], atol=1e-9)
    np.testing.assert_allclose(hist[:, H["max_across_extent"]], [0.5, 2.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(hist[:, H["max_n_points"]], [44, 44, 44])
    np.testing.assert_allclose(fe.buffers[5].history, hist[-1])


def test_sample_rows_features_match_online_and_batch():
    """The batch table (SampleRows) and the online call (SampleCandidate list) give the same
    laser features."""
    from trackstamp.pipeline.run import sample_rows_features
    from trackstamp.pipeline.tables import SampleRows

    segs = [_rect(1.0, 0.5), _rect(4.0, 2.0), _rect(2.0, 1.0)]
    _, res = _run([[1.0, 0.5]] * 3, [0.0, 0.3, 0.6], segs)
    rows = SampleRows()
    for r in res:
        rows.add(r)
    cands = [s for r in res for s in r.samples]
    a = sample_rows_features(rows, np.zeros(2))
    b = sample_rows_features(cands, np.zeros(2))
    np.testing.assert_allclose(a, b, atol=1e-5)  # SampleRows keeps the points as float32
    assert a.shape == (3, N_FEATURES) and np.all(np.isfinite(a))


@pytest.mark.parametrize("change", ["no_layout", "layout_1", "names"])
def test_laser_model_of_an_older_layout_is_refused_at_load(tmp_path, change):
    """A model folder saved with the paper's 11-feature laser layout (before the layout was
    recorded, or recording layout 1, or other feature names) is refused with an InputError."""
    from trackstamp.pipeline.classify import SupervisedModels

    m = SupervisedModels(laser_columns=[0, 1, 2])
    m.save(tmp_path)
    assert SupervisedModels.load(tmp_path).laser_columns == [0, 1, 2]
    meta = json.loads((tmp_path / "models.json").read_text())
    if change == "no_layout":
        meta.pop("laser_layout")
        meta.pop("laser_features")
    elif change == "layout_1":
        meta["laser_layout"] = 1
    else:
        meta["laser_features"] = meta["laser_features"][:11]
    (tmp_path / "models.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="retrain"):
        SupervisedModels.load(tmp_path)


def test_laser_columns_out_of_range_are_refused(tmp_path):
    from trackstamp.pipeline.classify import SupervisedModels

    SupervisedModels(laser_columns=[0, 99]).save(tmp_path)
    with pytest.raises(InputError, match="laser_columns"):
        SupervisedModels.load(tmp_path)
