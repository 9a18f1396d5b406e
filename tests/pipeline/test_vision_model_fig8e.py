"""A model folder with the layout-3 vision features (940 of the crop + the box's size) round-trips:
the loaded transformer and classifier give the saved ones' features and posteriors."""

import json

import numpy as np
import pytest

from trackstamp.config import TrackstampConfig
from trackstamp.errors import InputError
from trackstamp.features.vision import LAYOUT_VERSION, RoiCrops, VisionFeatures, block_columns
from trackstamp.pipeline.classify import SupervisedModels


def _rois(seed: int, n: int) -> tuple[RoiCrops, np.ndarray]:
    """Two kinds of ROI that differ in colour and in box shape (tall vs wide)."""
    rng = np.random.default_rng(seed)
    crops, boxes, y = [], [], []
    for i in range(n):
        kind = i % 2
        base = np.array([200, 60, 60]) if kind else np.array([60, 60, 200])
        crops.append(np.clip(base + rng.normal(0, 25, (64, 64, 3)), 0, 255).astype(np.uint8))
        w, h = (int(rng.integers(20, 40)), int(rng.integers(60, 120))) if kind else \
            (int(rng.integers(60, 120)), int(rng.integers(20, 40)))
        x0, y0 = int(rng.integers(0, 300)), int(rng.integers(0, 300))
        boxes.append((x0, y0, x0 + w, y0 + h))
        y.append("pedestrian" if kind else "car")
    return RoiCrops(crops, boxes), np.array(y, dtype=object)


def test_saved_model_round_trips_with_the_box_columns(tmp_path):
    cfg = TrackstampConfig()
    train, y = _rois(1, 40)
    vf = VisionFeatures.from_config(cfg.samples, random_state=0).set_params(n_jobs=1).fit(train)
    Xv = vf.transform(train)
    rng = np.random.default_rng(2)
    X_laser = rng.normal(size=(40, 16)) + (y == "car")[:, None]
    models = SupervisedModels().fit(X_laser, y, Xv, y, cfg.classifier, vision_features=vf)
    models.save(tmp_path / "model")
    params = json.loads(str(np.load(tmp_path / "model" / "vision_features.npz")["params"]))
    assert params["layout"] == LAYOUT_VERSION == 3
    back = SupervisedModels.load(tmp_path / "model")
    test, _ = _rois(3, 10)
    X_back = back.vision_features_.transform(test)
    np.testing.assert_array_equal(X_back, vf.transform(test))
    assert X_back.shape == (10, 943)
    np.testing.assert_allclose(block_columns(X_back, "box_size")[:, 0],
                               np.log(test.boxes_px[:, 2] - test.boxes_px[:, 0]))
    np.testing.assert_allclose(back.predict_vision(X_back), models.predict_vision(X_back))


def test_a_layout_2_model_folder_is_refused(tmp_path):
    cfg = TrackstampConfig()
    train, y = _rois(4, 20)
    vf = VisionFeatures(n_jobs=1, random_state=0).fit(train)
    models = SupervisedModels().fit(np.zeros((20, 16)) + (y == "car")[:, None], y, vf.transform(train), y,
                                    cfg.classifier, vision_features=vf)
    models.save(tmp_path / "model")
    path = tmp_path / "model" / "vision_features.npz"
    with np.load(path) as z:
        params, vocabulary = json.loads(str(z["params"])), z["vocabulary"]
    params["layout"] = 2  # as saved before the box_size block: its classifier saw 940 columns
    np.savez(path, params=np.array(json.dumps(params)), vocabulary=vocabulary)
    with pytest.raises(InputError, match="layout 2.*layout 3"):
        SupervisedModels.load(tmp_path / "model")
