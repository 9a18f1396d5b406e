"""Noise-adaptive smoothing of the vision features: the noise level is recovered, clean ROIs are
left alone, and Fig. 8's corrupted ROIs give features closer to the clean ones."""

import numpy as np
import pytest

from trackstamp.experiments.corruption import corrupt_roi
from trackstamp.features.vision import (
    NOISE_TARGET,
    NOISE_THRESHOLD,
    RoiCrops,
    VisionFeatures,
    block_columns,
    noise_level,
    prepare_rois,
    smooth_noisy,
    smoothing_sigma_px,
)


def flat_scenes(seed: int, n: int, side: int = 64) -> list[np.ndarray]:
    """Flat-shaded scenes (a background ramp and a few coloured rectangles), like rendered ROIs."""
    rng = np.random.default_rng(seed)
    out = []
    yy, xx = np.mgrid[0:side, 0:side]
    for _ in range(n):
        img = np.empty((side, side, 3))
        img[:] = rng.uniform(40, 200, 3)
        img += (rng.uniform(-0.5, 0.5) * xx + rng.uniform(-0.5, 0.5) * yy)[..., None]
        for _ in range(int(rng.integers(1, 4))):
            y0, x0 = rng.integers(0, side - 8, 2)
            h, w = rng.integers(6, side // 2, 2)
            img[y0:y0 + h, x0:x0 + w] = rng.uniform(0, 255, 3)
        out.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    return out


def _noisy_ramps(seed: int, sigma: float, same_in_all_channels: bool, n: int = 6) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:64, 0:64]
    base = 0.5 + 0.002 * (xx - 32) + 0.001 * (yy - 32)
    shape = (64, 64, 1) if same_in_all_channels else (64, 64, 3)
    return np.stack([np.clip(np.rint(255 * (base[..., None] + rng.normal(0, sigma, shape) + np.zeros(3))), 0, 255)
                     .astype(np.uint8) for _ in range(n)])


@pytest.mark.parametrize("sigma", [0.03, 0.06, 0.1])
def test_noise_level_recovers_white_noise(sigma):
    """The same noise of std sigma on R, G and B (grey noise sigma, like luminance texture)
    measures sigma / 2 on grey (2 x 2 means) and ~0 in colour; independent noise of std sigma
    per channel measures sigma / 2 in each opponent channel, sigma / sqrt(2) together."""
    grey, colour = noise_level(_noisy_ramps(int(sigma * 1000), sigma, True))
    np.testing.assert_allclose(grey, sigma / 2, rtol=0.15)
    assert np.all(colour < 0.004)  # rounding to uint8 only
    grey, colour = noise_level(_noisy_ramps(int(sigma * 1000) + 1, sigma, False))
    np.testing.assert_allclose(colour, sigma / np.sqrt(2), rtol=0.15)
    # grey = 0.299 R + 0.587 G + 0.114 B: independent noise shrinks by the weights' L2 norm
    np.testing.assert_allclose(grey, sigma / 2 * np.sqrt(0.299**2 + 0.587**2 + 0.114**2), rtol=0.15)


def test_clean_flat_scenes_are_left_alone():
    batch = prepare_rois(flat_scenes(1, 20), 64)
    assert np.all(noise_level(batch)[1] < NOISE_THRESHOLD)
    out, sig = smooth_noisy(batch)
    assert np.all(sig == 0) and out is batch
    fitted = VisionFeatures(random_state=0, denoise=True).fit(RoiCrops.native(flat_scenes(2, 20)))
    plain = VisionFeatures(random_state=0, denoise=False).fit(RoiCrops.native(flat_scenes(2, 20)))
    rois = flat_scenes(3, 6)
    np.testing.assert_array_equal(fitted.transform(RoiCrops.native(rois)), plain.transform(RoiCrops.native(rois)))


def test_grey_texture_is_not_taken_for_noise():
    """Strong luminance texture (the same in R, G and B) is not smoothed; colour noise is."""
    texture = _noisy_ramps(30, 0.15, True)
    assert np.all(smooth_noisy(texture)[1] == 0)
    assert np.all(smooth_noisy(_noisy_ramps(31, 0.15, False))[1] > 0)


def test_smoothing_rule():
    grey = np.array([0.0, 0.02, 0.02, 0.05, 1.0])
    colour = np.array([1.0, NOISE_THRESHOLD, 1.0, 1.0, 1.0])
    sig = smoothing_sigma_px(grey, colour, max_px=6.0)
    assert sig[0] == 0 and sig[1] == 0  # no grey noise; colour noise at the threshold: none
    assert sig[2] == pytest.approx(0.02 / (np.sqrt(np.pi) * NOISE_TARGET))
    assert sig[4] == 6.0 and np.all(np.diff(sig[1:]) >= 0)


def test_fig8_corruption_is_detected_on_small_and_large_rois():
    """The camera corruption of Fig. 8 on ROIs smaller (enlarged: correlated noise) and larger
    (shrunk by area averaging) than the ROI size is measured above the threshold."""
    rng = np.random.default_rng(5)
    for side in (20, 40, 64, 150):
        clean = flat_scenes(side, 4, side)
        noisy = [corrupt_roi(r, rng) for r in clean]
        assert np.all(noise_level(prepare_rois(clean, 64))[1] < NOISE_THRESHOLD), side
        assert np.all(noise_level(prepare_rois(noisy, 64))[1] > NOISE_THRESHOLD), side


def test_smoothing_brings_corrupted_features_back_towards_clean():
    """A bright upright body on a dark background, corrupted as in Fig. 8: with the smoothing
    its edge count and PHOG are closer to the clean ROI's than without. (Not its colours: the
    clipping of the noise pulls every channel towards 0.5, which no smoothing undoes.)"""
    img = np.full((64, 64, 3), 40, np.uint8)
    img[8:56, 24:40] = (220, 180, 60)
    rng = np.random.default_rng(11)
    noisy = [corrupt_roi(img, rng) for _ in range(4)]
    train = flat_scenes(12, 20)
    dist = {}
    for denoise in (False, True):
        vf = VisionFeatures(random_state=0, denoise=denoise).fit(RoiCrops.native(train))
        X = vf.transform(RoiCrops.native([img] + noisy))
        dist[denoise] = {name: np.abs(block_columns(X[1:], name) - block_columns(X[:1], name)).sum(axis=1).mean()
                         for name in ("canny_count", "phog")}
    assert all(dist[True][k] < dist[False][k] for k in dist[True]), dist


def test_denoise_option_survives_a_model_folder(tmp_path):
    """The option is a parameter of the fitted transformer, so a saved model computes the same features."""
    from trackstamp.pipeline.classify import load_vision_features, save_vision_features

    vf = VisionFeatures(random_state=0, denoise=True, noise_threshold=0.02).fit(RoiCrops.native(flat_scenes(40, 12)))
    save_vision_features(vf, tmp_path / "vision_features.npz")
    back = load_vision_features(tmp_path / "vision_features.npz")
    assert back.denoise is True and back.noise_threshold == 0.02
    rng = np.random.default_rng(41)
    rois = [corrupt_roi(r, rng) for r in flat_scenes(42, 3)]
    np.testing.assert_array_equal(back.transform(RoiCrops.native(rois)), vf.transform(RoiCrops.native(rois)))
