"""Pipeline pieces with stand-ins: sampling rules, track ends, posterior combination, truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

from trackstamp.evaluation.run_metrics import classification_scores
from trackstamp.evaluation.truth import observation_truth, track_truth
from trackstamp.io.atomic import atomic_dir
from trackstamp.pipeline.classify import combine_track_posteriors
from trackstamp.pipeline.frontend import FrontEnd
from trackstamp.records import (
    Calibration,
    CameraImage,
    Frame,
    LaserScan,
    Pose2D,
    Segment,
    TrackObservation,
    Transform3D,
)


@dataclass
class _Summary:
    track_id: int
    persistent: bool = True


class _StandInTracker:
    """Every segment is its own track (id = segment order); tracks end after ``life`` scans."""

    def __init__(self, life: int = 3) -> None:
        self.life = life
        self.k = 0
        self.finished: list[_Summary] = []

    def step(self, stamp_s, segments, odom_T_base):
        self.k += 1
        if self.k % self.life == 0:
            self.finished.append(_Summary(self.k))
        return [TrackObservation(stamp_s, i, s, odom_T_base, 1.0 + i, True, 0.9) for i, s in enumerate(segments)]

    def pop_finished(self):
        out, self.finished = self.finished, []
        return out

    def finish(self):
        self.finished.append(_Summary(-1))


class _NoMotion:
    def update(self, scan, odom_T_laser):
        return np.full(int(scan.valid.sum()), 0.7)

    def set_last_pose(self, pose):
        pass


def _segmenter(points, beams, p_dyn, stamp):
    half = points.shape[0] // 2
    return [Segment(stamp, points[:half], beams[:half], p_dyn[:half]),
            Segment(stamp, points[half:], beams[half:], p_dyn[half:])]


def _frames(n: int, with_image_every: int | None = None):
    for k in range(n):
        ranges = np.full(20, 5.0)
        ranges[3] = np.inf
        scan = LaserScan(0.1 * k, -0.5, 0.05, ranges)
        img = None
        if with_image_every and k % with_image_every == 0:
            img = CameraImage(0.1 * k, "rgb8", bytes(np.zeros((8, 8, 3), np.uint8)), 8, 8, 24)
        yield Frame(k, scan, Pose2D(0.1 * k, 0.0, 0.0), img)


def _front_end(**kw):
    ended = []
    cal = Calibration(base_T_laser=Transform3D.identity())
    fe = FrontEnd(cal, _NoMotion(), _segmenter, _StandInTracker(), on_track_end=lambda s, b: ended.append((s, b)),
                  **kw)
    return fe, ended


def test_laser_only_samples_at_the_laser_sample_rate():
    fe, _ = _front_end(laser_sample_interval_s=0.3)
    results = [fe.process(f) for f in _frames(10)]
    sampled = [r.stamp_s for r in results if r.samples]
    np.testing.assert_allclose(sampled, [0.0, 0.3, 0.6, 0.9], atol=1e-9)
    assert all(len(r.samples) == 2 for r in results if r.samples)
    assert all(s.roi_rgb is None for r in results for s in r.samples)


def test_camera_samples_only_at_images_and_at_most_every_min_interval():
    cal = Calibration(base_T_laser=Transform3D.identity())
    fe = FrontEnd(cal, _NoMotion(), _segmenter, _StandInTracker(life=100),
                  roi_cutter=lambda pts, img: (img[:4, :4], (0, 0, 4, 4)), sample_min_interval_s=0.35)
    results = [fe.process(f) for f in _frames(12, with_image_every=2)]
    stamps = [r.stamp_s for r in results if r.samples]
    np.testing.assert_allclose(stamps, [0.0, 0.4, 0.8], atol=1e-9)  # images at 0.2, 0.6, 1.0 too soon
    assert all(s.roi_rgb.shape == (4, 4, 3) for r in results for s in r.samples)


def test_track_end_hands_over_buffers_in_odom():
    fe, ended = _front_end()
    for f in _frames(3):
        fe.process(f)
    fe.finish()
    assert [s.track_id for s, _ in ended] == [3, -1]
    # buffers of ids 3 / -1 do not exist (stand-in ids differ); the live buffers hold odom points
    buf = fe.buffers[0]
    assert len(buf.points_odom_m) == 3
    np.testing.assert_allclose(buf.sensor_odom_m[2], [0.2, 0.0])
    assert buf.max_speed_mps == 1.0 and fe.buffers[1].max_speed_mps == 2.0


def test_combined_posterior_is_normalised_product():
    p = np.array([[0.6, 0.3, 0.1], [0.5, 0.4, 0.1], [0.1, 0.1, 0.8]])
    out = combine_track_posteriors(np.array([7, 7, 9]), p, np.array([7, 9, 11]), np.array([0.2, 0.3, 0.5]))
    expect = p[0] * p[1] / (p[0] * p[1]).sum()
    np.testing.assert_allclose(out[0], expect)
    np.testing.assert_allclose(out[1], p[2])
    np.testing.assert_allclose(out[2], [0.2, 0.3, 0.5])
    np.testing.assert_allclose(out.sum(axis=1), 1.0)


def test_classification_scores_confusion():
    s = classification_scores(np.array(["car", "car", "bike", "pedestrian"]),
                              np.array(["car", "bike", "bike", "car"]))
    assert s["accuracy"] == pytest.approx(0.5)
    assert s["confusion"][2] == [1, 0, 1]  # car row: 1 predicted bike, 1 car
    assert s["per_class"]["bike"]["precision"] == pytest.approx(0.5)
    assert s["per_class"]["pedestrian"]["recall"] == pytest.approx(0.0)


def test_truth_follows_contract_2():
    gt = pd.DataFrame({"t_s": [1.0, 1.0, 2.0], "object_id": [1, 2, 1], "label": ["car", "pedestrian", "car"],
                       "x_m": [10.0, 5.0, 11.0], "y_m": [0.0, 3.0, 0.0], "yaw_rad": 0.0, "length_m": [4.0, 0.5, 4.0],
                       "width_m": [2.0, 0.5, 2.0], "speed_mps": [5.0, 1.0, 0.0]})
    obs = pd.DataFrame({
        "t_s": [1.0, 1.0, 2.0, 2.0], "track_id": [1, 2, 1, 3],
        "points_x_m": [np.array([8.1, 8.2, 9.0]), np.array([5.0, 5.1]), np.array([9.1, 9.2]), np.array([30.0])],
        "points_y_m": [np.array([-1.2, 0.0, 1.1]), np.array([3.0, 3.1]), np.array([0.0, 0.5]), np.array([0.0])],
    })
    truth = observation_truth(obs, gt)
    assert truth["gt_object_id"].tolist() == [1, 2, 1, None]
    assert truth["gt_label"].tolist()[:3] == ["car", "pedestrian", "car"] and pd.isna(truth["gt_label"].iloc[3])
    tt = track_truth(obs, truth).set_index("track_id")
    assert tt.loc[1, "gt_label"] == "car" and tt.loc[1, "gt_purity"] == 1.0
    assert bool(tt.loc[1, "gt_moving"])  # median of 5 and 0 m/s is above 0.3
    assert pd.isna(tt.loc[3, "gt_label"]) and not tt.loc[3, "gt_moving"]


def test_atomic_dir_replaces_only_when_complete(tmp_path):
    target = tmp_path / "run"
    target.mkdir()
    (target / "old.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic_dir(target, replace=True) as tmp:
        (tmp / "new.txt").write_text("new")
        raise RuntimeError("interrupted")
    assert (target / "old.txt").read_text() == "old" and not (target / "new.txt").exists()
    with atomic_dir(target, replace=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == ["new.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


@pytest.mark.parametrize("layout", [None, 1, 2])
def test_vision_model_of_an_older_layout_is_refused_at_load(tmp_path, layout):
    """A model folder whose vision features were saved by an older layout (or before the layout
    was recorded; 2: the 940 columns without ``box_size``) gives an InputError naming the file,
    not silently different features."""
    import json

    from trackstamp.errors import InputError
    from trackstamp.features.vision import VisionFeatures
    from trackstamp.pipeline.classify import load_vision_features, save_vision_features

    vf = VisionFeatures()
    vf.vocabulary_ = np.zeros((4, 128))
    path = tmp_path / "vision_features.npz"
    save_vision_features(vf, path)
    assert load_vision_features(path).layout == vf.layout
    params = vf.get_params()
    if layout is None:
        params.pop("layout")
    else:
        params["layout"] = layout
    np.savez(path, params=np.array(json.dumps(params)), vocabulary=vf.vocabulary_)
    with pytest.raises(InputError, match=f"layout {layout or 1}"):
        load_vision_features(path)
