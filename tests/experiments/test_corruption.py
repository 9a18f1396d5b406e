"""Fig. 8's camera corruption: unit-variance noise on [0, 1] channels, clipped; nested shares."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from trackstamp.experiments.corruption import (
    corrupt_native_roi,
    corrupt_roi,
    corrupt_rois,
    corrupted_mask,
    corruption_order,
    mix_features,
)


def test_noise_is_unit_variance_iid_before_clipping():
    """On a mid-grey image the clipped noise is a censored N(0.5, 1): the shares at 0 and 1 and
    the mean and variance of the interior match the censored normal's."""
    seed = 5
    rng = np.random.default_rng(seed)
    roi = np.full((200, 200, 3), 128, dtype=np.uint8)
    out = corrupt_roi(roi, rng).astype(np.float64) / 255.0
    assert out.shape == roi.shape and out.min() >= 0.0 and out.max() <= 1.0
    x0 = 128 / 255.0
    p_low = stats.norm.cdf(0.0, loc=x0)
    p_high = stats.norm.sf(1.0, loc=x0)
    assert np.mean(out == 0.0) == pytest.approx(p_low, abs=0.01)
    assert np.mean(out == 1.0) == pytest.approx(p_high, abs=0.01)
    inner = out[(out > 0.01) & (out < 0.99)]
    tn = stats.truncnorm((0.01 - x0), (0.99 - x0), loc=x0)
    assert inner.mean() == pytest.approx(tn.mean(), abs=0.01)
    assert inner.var() == pytest.approx(tn.var(), rel=0.05)
    # independent across channels and pixels
    c = np.corrcoef(out.reshape(-1, 3).T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 0.02)
    assert abs(np.corrcoef(out[:, :-1, 0].ravel(), out[:, 1:, 0].ravel())[0, 1]) < 0.02


def test_small_sigma_keeps_the_image_and_clips_at_the_ends():
    rng = np.random.default_rng(6)
    roi = np.zeros((10, 10, 3), dtype=np.uint8)
    roi[:, :5] = 255
    out = corrupt_roi(roi, rng, sigma=0.01)
    assert out.dtype == np.uint8
    assert np.all(out[:, :5] >= 235) and np.all(out[:, 5:] <= 20)  # clipped, not wrapped


def test_corrupt_rois_is_reproducible_and_per_roi():
    rois = [np.full((8, 8, 3), 100, np.uint8), np.full((8, 8, 3), 100, np.uint8)]
    a = corrupt_rois(rois, seed=1)
    b = corrupt_rois(rois, seed=1)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], a[1])  # each ROI its own noise


def test_corruption_shares_are_nested_prefixes():
    order = corruption_order(100, seed=2)
    masks = [corrupted_mask(100, s, order) for s in (0.0, 0.2, 0.5, 1.0)]
    assert [m.sum() for m in masks] == [0, 20, 50, 100]
    for a, b in zip(masks, masks[1:], strict=False):
        assert np.all(b[a])  # a subset of the next level
    X = np.zeros((100, 2))
    Y = np.ones((100, 2))
    assert mix_features(X, Y, masks[2]).sum() == 100
    with pytest.raises(ValueError):
        corrupted_mask(10, 1.5, order[:10])


def test_native_corruption_is_averaged_by_the_resize_of_a_large_roi():
    """Noise added at camera resolution on a 256 px ROI, then area-resized to 64 px: the
    same mean as noise on the 64 px crop (the censored normal's), a quarter of the spread
    (16 camera pixels per crop pixel: sd / 4); a small ROI is enlarged, so its noise stays."""
    seed = 8
    rng = np.random.default_rng(seed)
    image = np.full((300, 300, 3), 128, dtype=np.uint8)
    big = corrupt_native_roi(image, (10, 20, 266, 276), 64, rng, jpeg_quality=None).astype(np.float64) / 255
    crop = corrupt_roi(np.full((64, 64, 3), 128, dtype=np.uint8), rng).astype(np.float64) / 255
    assert big.shape == crop.shape == (64, 64, 3)
    assert big.mean() == pytest.approx(crop.mean(), abs=0.02)
    assert big.std() == pytest.approx(crop.std() / 4.0, rel=0.15)
    small = corrupt_native_roi(image, (0, 0, 32, 48), 64, rng, jpeg_quality=None).astype(np.float64) / 255
    assert small.shape == (64, 64, 3) and small.std() > 0.5 * crop.std()
    stored = corrupt_native_roi(image, (10, 20, 266, 276), 64, rng)  # through the pipeline's JPEG
    assert stored.shape == (64, 64, 3) and stored.dtype == np.uint8
    assert stored.astype(np.float64).mean() / 255 == pytest.approx(big.mean(), abs=0.03)


def test_native_corruption_follows_the_image_content():
    """A dark and a bright half: each corrupted ROI keeps its side's (censored) mean."""
    rng = np.random.default_rng(9)
    image = np.zeros((100, 200, 3), dtype=np.uint8)
    image[:, 100:] = 230
    dark = corrupt_native_roi(image, (0, 0, 100, 100), 64, rng, jpeg_quality=None).mean() / 255
    bright = corrupt_native_roi(image, (100, 0, 200, 100), 64, rng, jpeg_quality=None).mean() / 255
    assert dark == pytest.approx(_censored_mean(0.0), abs=0.02)
    assert bright == pytest.approx(_censored_mean(230 / 255), abs=0.02)


def _censored_mean(x: float) -> float:
    """E[clip(x + N(0, 1), 0, 1)]."""
    a, b = -x, 1.0 - x  # the noise values that land on 0 and on 1
    return float(x * (stats.norm.cdf(b) - stats.norm.cdf(a)) + stats.norm.pdf(a) - stats.norm.pdf(b)
                 + stats.norm.sf(b))
