"""The ``box_size`` block: the ROI box's log width, log height and log aspect in camera pixels reach
the features through ``RoiCrops``, equal the box's own sizes and do not move under Fig. 8's noise."""

import numpy as np
import pytest

from trackstamp.experiments.corruption import corrupt_roi
from trackstamp.features.vision import (
    LAYOUT_VERSION,
    RoiCrops,
    VisionFeatures,
    block_columns,
    box_size_features,
    feature_blocks,
    feature_names,
    prepare_rois,
)


def scenes(seed: int, n: int, side: int = 64) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [np.clip(rng.integers(0, 255, 3) + rng.normal(0, 30, (side, side, 3)), 0, 255).astype(np.uint8)
            for _ in range(n)]


@pytest.fixture(scope="module")
def fitted():
    return VisionFeatures(random_state=0, n_jobs=1).fit(RoiCrops.native(scenes(1, 20)))


def test_box_columns_are_the_log_box_sizes(fitted):
    boxes = np.array([[10, 20, 58, 150], [0, 0, 640, 512], [300, 7, 317, 24]])
    X = fitted.transform(RoiCrops(scenes(2, 3), boxes))
    box = block_columns(X, "box_size")
    w, h = np.array([48.0, 640.0, 17.0]), np.array([130.0, 512.0, 17.0])
    np.testing.assert_allclose(box, np.column_stack([np.log(w), np.log(h), np.log(w) - np.log(h)]))
    np.testing.assert_allclose(box_size_features(boxes), box)
    assert feature_blocks()[-1] == ("box_size", 3) and X.shape[1] == 943
    assert feature_names()[-3:] == ["box_size_0", "box_size_1", "box_size_2"]
    assert LAYOUT_VERSION == 3


def test_only_the_box_block_tells_two_box_sizes_of_one_crop_apart(fitted):
    """The crop is resized before every other block: two boxes with the same 64 px crop differ in
    the last 3 columns only, which is why the box has to reach the transformer."""
    crop = scenes(3, 1)[0]
    X = fitted.transform(RoiCrops([crop, crop], [(0, 0, 30, 60), (100, 40, 220, 280)]))
    np.testing.assert_array_equal(X[0, :940], X[1, :940])
    np.testing.assert_allclose(X[1, 940:] - X[0, 940:], [np.log(4.0), np.log(4.0), 0.0])


def test_corruption_changes_the_crop_columns_not_the_box_columns(fitted):
    rng = np.random.default_rng(4)
    natives = scenes(5, 4, side=40)
    noisy = [corrupt_roi(c, rng) for c in natives]
    boxes = np.array([[5, 5, 45, 85], [60, 10, 100, 50], [0, 100, 40, 140], [200, 0, 240, 400]])
    clean_X = fitted.transform(RoiCrops(prepare_rois(natives, 64), boxes))
    noisy_X = fitted.transform(RoiCrops(prepare_rois(noisy, 64), boxes))
    np.testing.assert_array_equal(block_columns(clean_X, "box_size"), block_columns(noisy_X, "box_size"))
    assert np.abs(clean_X[:, :940] - noisy_X[:, :940]).max() > 0.1


def test_native_crops_are_their_own_boxes(fitted):
    crops = [np.zeros((30, 50, 3), np.uint8), np.zeros((17, 16), np.uint8)]
    r = RoiCrops.native(crops)
    np.testing.assert_array_equal(r.boxes_px, [[0, 0, 50, 30], [0, 0, 16, 17]])
    np.testing.assert_allclose(block_columns(fitted.transform(r), "box_size")[1],
                               [np.log(16), np.log(17), np.log(16 / 17)])


def test_concatenate_keeps_each_crop_with_its_box_in_order():
    a = RoiCrops.native([np.zeros((30, 50, 3), np.uint8)])
    b = RoiCrops([np.ones((8, 8, 3), np.uint8), np.full((9, 9, 3), 2, np.uint8)], [(1, 2, 11, 22), (3, 4, 5, 6)])
    r = RoiCrops.concatenate([a, b])
    np.testing.assert_array_equal(r.boxes_px, [[0, 0, 50, 30], [1, 2, 11, 22], [3, 4, 5, 6]])
    assert [c.shape[0] for c in r.crops] == [30, 8, 9] and r.crops[2].max() == 2
    assert len(RoiCrops.concatenate([])) == 0


def test_from_samples_takes_each_rows_box_in_index_order():
    import cv2

    from trackstamp.pipeline.tables import SampleRows

    rows = SampleRows()
    for k, box in enumerate([(0, 0, 10, 20), None, (5, 6, 70, 90)]):
        img = np.full((64, 64, 3), 40 * k, np.uint8)
        rows.roi_jpeg.append(None if box is None else cv2.imencode(".jpg", img)[1].tobytes())
        rows.roi_box.append(box)
    r = RoiCrops.from_samples(rows, np.array([2, 0]))
    np.testing.assert_array_equal(r.boxes_px, [[5, 6, 70, 90], [0, 0, 10, 20]])
    assert len(r) == 2 and r.crops[0].shape == (64, 64, 3) and r.crops[0].mean() > r.crops[1].mean()
    with pytest.raises(ValueError, match="sample row 1 has no ROI"):
        RoiCrops.from_samples(rows, np.array([0, 1]))
    sub = r.take([1])
    np.testing.assert_array_equal(sub.boxes_px, [[0, 0, 10, 20]])
    assert sub.crops[0] is r.crops[1]


def test_bad_input_is_refused_with_a_clear_error(fitted):
    crops = scenes(6, 2)
    with pytest.raises(TypeError, match="RoiCrops"):
        fitted.transform(crops)
    with pytest.raises(TypeError, match="RoiCrops"):
        VisionFeatures().fit(crops)
    with pytest.raises(ValueError, match="2 crops but 1 boxes"):
        RoiCrops(crops, [(0, 0, 5, 5)])
    with pytest.raises(ValueError, match="box 1 .* empty"):
        RoiCrops(crops, [(0, 0, 5, 5), (3, 3, 3, 9)])
    with pytest.raises(ValueError, match=r"\(n, 4\)"):
        RoiCrops(crops, [(0, 0, 5), (0, 0, 5)])
    r = RoiCrops(crops, [(0, 0, 5, 5), (1, 1, 9, 9)])
    with pytest.raises(ValueError):
        r.boxes_px[0, 0] = 3  # frozen: the record cannot be changed after the features were computed
    assert fitted.transform(RoiCrops([], np.zeros((0, 4)))).shape == (0, 943)
