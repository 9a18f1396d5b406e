"""The camera corruption of Fig. 7–8 (paper §6.2).

"Additive i.i.d. random noise with unit variance to each of the RGB channels in the ROI
images, prior to obtaining the visual features": each ROI's channels are scaled to [0, 1],
N(0, 1) noise is added to every pixel and channel independently, the result is clipped to
[0, 1] and requantised to uint8 (the vision features take uint8 RGB).

We corrupt the ROI crops as the pipeline keeps them (``roi_size_px`` square, 64 px by
default), not the full-resolution image region: the harsher case, since resizing a large
noisy ROI down would average part of the noise away.

A share ``s`` of corrupted ROIs is a *prefix* of one fixed random order of the ROIs
(``corruption_order``), so the corrupted sets are nested (10 % ⊂ 20 % ⊂ …) and every level
can reuse the features of one fully corrupted pass.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def corrupt_roi(roi_rgb: np.ndarray, rng: np.random.Generator, sigma: float = 1.0) -> np.ndarray:
    """(h, w, 3) uint8 → (h, w, 3) uint8: clip(roi / 255 + N(0, sigma²), 0, 1) · 255, rounded."""
    a = np.asarray(roi_rgb)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"expected an (h, w, 3) RGB image, got shape {a.shape}")
    x = a.astype(np.float64) / 255.0 + rng.normal(0.0, sigma, size=a.shape)
    return np.rint(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)


def corrupt_rois(rois: Sequence[np.ndarray], seed: int, sigma: float = 1.0) -> list[np.ndarray]:
    """Every ROI corrupted with its own noise, reproducibly from ``seed``."""
    rng = np.random.default_rng(seed)
    return [corrupt_roi(r, rng, sigma) for r in rois]


def corruption_order(n: int, seed: int) -> np.ndarray:
    """(n,) a fixed random permutation: ROI ``order[k]`` is the k-th to be corrupted."""
    return np.random.default_rng(seed).permutation(n)


def corrupted_mask(n: int, share: float, order: np.ndarray) -> np.ndarray:
    """(n,) bool: which of n ROIs are corrupted at ``share`` ∈ [0, 1] (a prefix of ``order``)."""
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"share must be in [0, 1], got {share}")
    k = int(round(share * n))
    mask = np.zeros(n, dtype=bool)
    mask[np.asarray(order)[:k]] = True
    return mask


def mix_features(X_clean: np.ndarray, X_corrupt: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Rows of ``X_corrupt`` where ``mask``, else of ``X_clean`` (same shapes)."""
    return np.where(np.asarray(mask, dtype=bool)[:, None], X_corrupt, X_clean)
