"""Vision features: the 943 breakdown, each block on images with known content, no NaNs."""

import numpy as np
import pyrtools as pt
import pytest
from sklearn.exceptions import NotFittedError

from trackstamp.features.vision import (
    DEFAULT_N_WORDS,
    RoiCrops,
    VisionFeatures,
    _BatchSteerable,
    block_columns,
    feature_blocks,
    feature_names,
    phog_batch,
)


def textured_rois(seed: int, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        h, w = int(rng.integers(24, 160)), int(rng.integers(24, 160))
        base = rng.integers(0, 255, 3)
        img = np.clip(base + rng.normal(0, 40, (h, w, 3)), 0, 255).astype(np.uint8)
        out.append(img)
    return out


@pytest.fixture(scope="module")
def fitted():
    return VisionFeatures(random_state=0).fit(RoiCrops.native(textured_rois(40, 40)))


def test_breakdown_sums_to_943():
    sizes = dict(feature_blocks())
    assert sum(sizes.values()) == 943 and sizes["box_size"] == 3
    assert len(feature_names()) == 943 and len(set(feature_names())) == 943
    assert sizes["sift_bow"] == DEFAULT_N_WORDS
    assert VisionFeatures().n_features_out == 943


def test_transform_shape_and_finite(fitted):
    X = fitted.transform(RoiCrops.native(textured_rois(41, 7)))
    assert X.shape == (7, 943) and X.dtype == np.float64
    assert np.all(np.isfinite(X))
    assert fitted.get_feature_names_out().shape == (943,)


def test_blank_and_tiny_rois_have_no_nan(fitted):
    rois = [np.zeros((30, 30, 3), np.uint8), np.full((5, 3, 3), 200, np.uint8),
            np.zeros((1, 1, 3), np.uint8), np.full((64, 64), 90, np.uint8)]
    X = fitted.transform(RoiCrops.native(rois))
    assert np.all(np.isfinite(X))
    np.testing.assert_allclose(block_columns(X[0], "hist_rgb")[0], 1.0)  # all pixels in the darkest bin
    assert block_columns(X[0], "canny_count")[0] == 0 and block_columns(X[0], "mser")[0] == 0
    assert np.all(block_columns(X[0], "haar") == 0)
    with pytest.raises(ValueError):
        fitted.transform(RoiCrops([np.zeros((0, 5, 3), np.uint8)], [(0, 0, 5, 5)]))


def test_batched_pyramid_equals_pyrtools():
    rng = np.random.default_rng(42)
    grey = rng.random((3, 64, 64))
    bands = _BatchSteerable(64).bands(grey)
    for i in range(3):
        ref = list(pt.pyramids.SteerablePyramidFreq(grey[i], height=3, order=3).pyr_coeffs.values())
        assert len(ref) == len(bands) == 14
        for b, r in zip(bands, ref, strict=True):
            assert b[i].shape == r.shape
            np.testing.assert_allclose(b[i], r, atol=1e-5 * max(1.0, np.abs(r).max()))


def test_batched_phog_equals_skimage_hog():
    from skimage.feature import hog

    rng = np.random.default_rng(47)
    grey = rng.random((3, 64, 64))
    grey[1] = 0.0
    grey[1, 20:40, 10:50] = 1.0  # a bar: exact 0° / 90° gradients on the bin edges
    grey[2] = np.add.outer(np.arange(64), np.arange(64)) / 128.0  # a 45° ramp
    got = phog_batch(grey)
    for i in range(3):
        ref = np.concatenate([hog(grey[i], orientations=8, pixels_per_cell=(64 // c, 64 // c),
                                  cells_per_block=(1, 1), block_norm="L2-Hys") for c in (1, 2, 4)])
        # Same bins and cells; scikit-image accumulates in single precision (~1e-6).
        np.testing.assert_allclose(got[i], ref, atol=1e-5)


def test_colour_histograms_of_pure_colours(fitted):
    red = np.zeros((64, 64, 3), np.uint8)
    red[..., 0] = 255
    X = fitted.transform(RoiCrops.native([red]))
    rgb = block_columns(X[0], "hist_rgb")  # 3 bins per channel, R most significant
    assert rgb.shape == (27,) and rgb[2 * 9 + 0 * 3 + 0] == pytest.approx(1.0)
    hsv = block_columns(X[0], "hist_hsv")  # hue 0, full saturation and value
    assert hsv[0 * 16 + 3 * 4 + 3] == pytest.approx(1.0)


def test_lowpass_block_is_pyrtools_residual_of_each_channel(fitted):
    """The low-pass block is pyrtools' residual_lowpass of R, G, B in [0, 1]; a red left half
    and a blue right half come back as a coarse picture of exactly that."""
    img = np.zeros((64, 64, 3), np.uint8)
    img[:, :32, 0] = 255
    img[:, 32:, 2] = 255
    low = block_columns(fitted.transform(RoiCrops.native([img]))[0], "pyramid_lowpass").reshape(3, 8, 8)
    for c in range(3):
        ref = pt.pyramids.SteerablePyramidFreq(img[..., c] / 255.0, height=3, order=3).pyr_coeffs["residual_lowpass"]
        np.testing.assert_allclose(low[c], ref, atol=1e-4 * max(1.0, np.abs(ref).max()))
    assert np.all(low[0, :, :3] > low[0, :, 5:]) and np.all(low[2, :, 5:] > low[2, :, :3])
    np.testing.assert_allclose(low[1], 0.0, atol=1e-4)


def test_lowpass_survives_the_camera_corruption(fitted):
    """Fig. 8's noise (N(0, 1) on [0, 1] channels, clipped) swamps single pixels, but the
    low-pass picture of a bright object on a dark background keeps its shape."""
    from trackstamp.experiments.corruption import corrupt_roi

    img = np.full((64, 64, 3), 40, np.uint8)
    img[8:56, 24:40] = 220  # an upright bright body in the middle
    noisy = corrupt_roi(img, np.random.default_rng(7))
    X = fitted.transform(RoiCrops.native([img, noisy]))
    for x in X:
        low = block_columns(x, "pyramid_lowpass").reshape(3, 8, 8).mean(axis=0)
        assert low[2:6, 3:5].min() > low[2:6, [0, 7]].max()  # middle columns brighter than the sides


def test_haar_left_right_edge(fitted):
    img = np.zeros((64, 64, 3), np.uint8)
    img[:, :32] = 255
    haar = block_columns(fitted.transform(RoiCrops.native([img]))[0], "haar")
    # First feature: whole-ROI left-minus-right mean difference (1) over the grey std (0.5).
    assert haar[0] == pytest.approx(2.0, rel=1e-3)
    assert haar[1] == pytest.approx(0.0, abs=1e-9)  # top-bottom: no difference


def test_edges_lines_and_mser_on_a_square(fitted):
    img = np.zeros((64, 64, 3), np.uint8)
    img[12:52, 12:52] = 255
    X = fitted.transform(RoiCrops.native([img]))[0]
    assert block_columns(X, "canny_count")[0] == pytest.approx(4 * 40 / 64**2, rel=0.1)
    lines = block_columns(X, "hough_lines")
    assert lines[0] >= 2 and lines[1] >= 1 and lines[3] >= 1  # horizontal and vertical sides
    assert lines[2] == 0 and lines[4] == 0
    assert 0.3 <= lines[5] <= 40 / 64 + 0.05  # mean segment length / side: at most a side of the square
    grid = block_columns(X, "canny_grid").reshape(6, 6)  # cells of ~10.7 px: the square's sides cross the outer ring
    assert np.all(grid[2:4, 2:4] == 0) and grid[1, 1:5].min() > 0 and grid[1:5, 1].min() > 0
    mser = block_columns(X, "mser")
    assert mser[0] >= 1 and 0.2 < mser[4] < 0.6  # the square covers 39 % of the ROI


def test_sift_words_and_determinism():
    rois = textured_rois(43, 30)
    a = VisionFeatures(random_state=3).fit(RoiCrops.native(rois))
    b = VisionFeatures(random_state=3).fit(RoiCrops.native(rois))
    np.testing.assert_array_equal(a.vocabulary_, b.vocabulary_)
    assert a.vocabulary_.shape == (DEFAULT_N_WORDS, 128)
    bow = block_columns(a.transform(RoiCrops.native(rois[:5])), "sift_bow")
    np.testing.assert_allclose(bow.sum(axis=1), 1.0)


def test_tiny_training_set_smaller_vocabulary():
    vf = VisionFeatures().fit(RoiCrops.native([np.full((40, 40, 3), 128, np.uint8), textured_rois(44, 1)[0]]))
    assert vf.vocabulary_.shape[0] <= 25
    assert vf.transform(RoiCrops.native(textured_rois(45, 2))).shape == (2, 943)


def test_parallel_equals_serial(fitted):
    rois = textured_rois(46, 12)
    serial = fitted.transform(RoiCrops.native(rois))
    par = VisionFeatures(random_state=0, n_jobs=2, parallel_min_rois=2)
    par.vocabulary_ = fitted.vocabulary_
    par.n_features_out_ = 943
    np.testing.assert_allclose(par.transform(RoiCrops.native(rois)), serial)


def test_unfitted_raises():
    with pytest.raises(NotFittedError):
        VisionFeatures().transform(RoiCrops.native([np.zeros((8, 8, 3), np.uint8)]))
    with pytest.raises(ValueError):
        VisionFeatures(roi_size_px=20).fit(RoiCrops.native([np.zeros((8, 8, 3), np.uint8)]))


def test_pyrtools_fallback_gives_the_same_features(fitted, monkeypatch):
    import trackstamp.features.vision as vision

    rois = textured_rois(48, 4)
    fast = fitted.transform(RoiCrops.native(rois))
    monkeypatch.setitem(vision._CACHE, ("pyr", 64), None)  # as if pyrtools' internals were gone
    slow = fitted.transform(RoiCrops.native(rois))
    np.testing.assert_allclose(slow, fast, rtol=1e-4, atol=1e-5)


def test_older_layout_refuses_to_transform(fitted):
    """A transformer restored with another feature layout (an older model folder) raises."""
    from trackstamp.features.vision import LAYOUT_VERSION

    old = VisionFeatures(layout=LAYOUT_VERSION - 1)
    old.vocabulary_, old.n_features_out_ = fitted.vocabulary_, 943
    with pytest.raises(ValueError, match="layout"):
        old.transform(RoiCrops.native(textured_rois(49, 1)))
    with pytest.raises(ValueError, match="layout"):
        VisionFeatures(layout=LAYOUT_VERSION - 1).fit(RoiCrops.native(textured_rois(49, 3)))
