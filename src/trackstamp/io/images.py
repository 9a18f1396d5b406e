"""Decoding camera images (CompressedImage jpeg/png, Image rgb8/bgr8/mono8) to RGB arrays."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from trackstamp.records import CameraImage

RAW_ENCODINGS = ("rgb8", "bgr8", "mono8")
COMPRESSED_FORMATS = ("jpeg", "png")


def decode_image(image: CameraImage) -> np.ndarray:
    """(H, W, 3) uint8 RGB; ValueError naming the image's source when the data is bad."""
    enc = image.encoding
    if enc in COMPRESSED_FORMATS:
        buf = np.frombuffer(image.data, dtype=np.uint8)
        bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
        if bgr is None:
            raise ValueError(f"{image.source}: cannot decode {enc} image")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    if enc in RAW_ENCODINGS:
        ch = 1 if enc == "mono8" else 3
        h, w = image.height_px, image.width_px
        step = image.step or w * ch
        if h <= 0 or w <= 0 or step < w * ch or len(image.data) < step * h:
            raise ValueError(f"{image.source}: {enc} image of {w}x{h} (step {step}) needs "
                             f"{step * h} bytes, has {len(image.data)}")
        arr = np.frombuffer(image.data, dtype=np.uint8)[: step * h].reshape(h, step)[:, : w * ch]
        if ch == 1:
            return np.repeat(arr.reshape(h, w, 1), 3, axis=2)
        arr = arr.reshape(h, w, 3)
        return arr[:, :, ::-1].copy() if enc == "bgr8" else arr.copy()
    raise ValueError(f"{image.source}: unsupported image encoding {enc!r}")


def compressed_format(fmt: str) -> str | None:
    """Map a CompressedImage ``format`` string ('jpeg', 'rgb8; jpeg compressed bgr8', 'png') to
    'jpeg' / 'png', or None."""
    f = fmt.lower()
    if "png" in f:
        return "png"
    if "jpeg" in f or "jpg" in f:
        return "jpeg"
    return None
