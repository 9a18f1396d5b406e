"""The camera corruption of Fig. 7–8 (paper §6.2).

"Additive i.i.d. random noise with unit variance to each of the RGB channels in the ROI
images, prior to obtaining the visual features": each ROI's channels are scaled to [0, 1],
N(0, 1) noise is added to every pixel and channel independently, the result is clipped to
[0, 1] and requantised to uint8 (the vision features take uint8 RGB).

Where the noise goes: the paper's ROI images are camera-resolution crops, and its features are
computed from them. Ours are too, but the pipeline first resizes every ROI to a
``roi_size_px`` square (64 px) and keeps it as JPEG (quality 95, ``pipeline.tables.SampleRows``).
So the faithful corruption is **before** those steps: ``corrupt_native_roi`` adds the noise to
the ROI box of the decoded camera image, then resizes it with ``geometry.camera.crop_roi``'s rule
and round-trips it through the same JPEG, giving the crop the pipeline would have kept had the
camera delivered the noisy ROI. (Corrupting the 64 px crop instead, ``corrupt_roi`` on a crop, is
harsher for ROIs larger than 64 px, whose noise the area-averaging resize would partly average
away; it remains the fall-back when the camera images are not at hand.)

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


def corrupt_native_roi(image_rgb: np.ndarray, box: tuple[int, int, int, int], out_size_px: int,
                       rng: np.random.Generator, sigma: float = 1.0, jpeg_quality: int | None = 95) -> np.ndarray:
    """The (out, out, 3) uint8 crop of ``box`` = (x0, y0, x1, y1) of a camera image, with the
    noise of ``corrupt_roi`` added at camera resolution, then resized as the pipeline resizes
    ROIs (``crop_roi``) and, with ``jpeg_quality``, JPEG-encoded and decoded as it stores them."""
    import cv2

    from trackstamp.geometry.camera import RoiBox, crop_roi

    x0, y0, x1, y1 = (int(v) for v in box)
    noisy = corrupt_roi(np.asarray(image_rgb)[y0:y1, x0:x1], rng, sigma)
    out = crop_roi(noisy, RoiBox(0, 0, noisy.shape[1], noisy.shape[0]), out_size_px=out_size_px)
    if jpeg_quality is None:
        return out
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:
        raise RuntimeError("JPEG encoding of a corrupted ROI failed")
    return cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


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
