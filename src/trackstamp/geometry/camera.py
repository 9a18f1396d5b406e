"""Pinhole camera projection (plumb_bob distortion) and laser-segment regions of interest.

The paper (§5.1) projects a segment's laser returns into the image with the camera–laser
calibration and sizes the ROI "according to the mean range". Here the projection does the
sizing: the ROI spans the segment's projected horizontal extent and, vertically, from the
ground up to a class-independent height prior placed at the segment's points, so a far
object gets a small box and a near one a large box, with no per-class guess.

Written with numpy rather than ``cv2.projectPoints`` so that points behind the camera are
masked out (OpenCV projects them anyway, mirrored) and a whole batch is one vectorised call.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from trackstamp.records import CameraModel, Transform3D

_MIN_DEPTH_M = 1e-3


@dataclass(frozen=True)
class RoiBox:
    """An axis-aligned image box in pixels, ``[x0, x1) × [y0, y1)``, clipped to the image."""

    x0: int
    y0: int
    x1: int
    y1: int

    def __post_init__(self) -> None:
        if self.x1 <= self.x0 or self.y1 <= self.y0:
            raise ValueError(f"empty RoiBox ({self.x0}, {self.y0}, {self.x1}, {self.y1})")

    @property
    def width_px(self) -> int:
        return self.x1 - self.x0

    @property
    def height_px(self) -> int:
        return self.y1 - self.y0

    def as_tuple(self) -> tuple[int, int, int, int]:
        return (self.x0, self.y0, self.x1, self.y1)


def distort_normalised(xy: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Apply plumb_bob distortion ``D = (k1, k2, p1, p2[, k3])`` to (N, 2) normalised coordinates."""
    d = np.zeros(5)
    d[: min(5, D.size)] = D[:5]
    k1, k2, p1, p2, k3 = d
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.column_stack([xd, yd])


def project_points(points_camera_m: np.ndarray, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, 3) points in ``camera_optical`` (x right, y down, z forward) to pixels.

    Returns ``uv_px`` (N, 2) float (NaN where the point is behind the camera) and ``valid`` (N,)
    bool: in front (z > 1 mm) and inside ``[0, width) × [0, height)``.
    """
    p = np.asarray(points_camera_m, dtype=np.float64).reshape(-1, 3)
    z = p[:, 2]
    front = z > _MIN_DEPTH_M
    uv = np.full((p.shape[0], 2), np.nan)
    if np.any(front):
        xy = p[front, :2] / z[front, None]
        if np.any(camera.D != 0):
            xy = distort_normalised(xy, camera.D)
        k = camera.K_px
        u = k[0, 0] * xy[:, 0] + k[0, 1] * xy[:, 1] + k[0, 2]
        v = k[1, 1] * xy[:, 1] + k[1, 2]
        uv[front] = np.column_stack([u, v])
    with np.errstate(invalid="ignore"):
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < camera.width_px) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height_px)
    return uv, front & inside


def project_base_points(points_base_m: np.ndarray, base_T_camera: Transform3D,
                        camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, 3) points given in ``base_link`` (see ``project_points`` for the outputs)."""
    camera_T_base = base_T_camera.inverse()
    return project_points(camera_T_base.apply(np.asarray(points_base_m, dtype=np.float64).reshape(-1, 3)), camera)


def segment_roi(points_base_m: np.ndarray, laser_height_m: float, base_T_camera: Transform3D,
                camera: CameraModel, *, height_prior_m: float = 1.8, ground_z_m: float = 0.0,
                margin: float = 0.15, min_size_px: int = 16, min_width_m: float = 0.0,
                min_inside_share: float = 0.0) -> RoiBox | None:
    """The ROI of a laser segment, or None when it is out of view, smaller than ``min_size_px``
    or mostly outside the image (less than ``min_inside_share`` of the unclipped box's area in it).

    ``points_base_m`` (N, 2) are the segment's returns in base_link, lying in the laser plane at
    height ``laser_height_m`` (z in base_link). Each return is lifted to three 3D points: at the
    laser height, on the ground (``ground_z_m``) and at ``ground_z_m + height_prior_m``; the box
    is the bounding box of their projections (points behind the camera dropped), grown by
    ``margin`` × its width/height on each side, then clipped to the image. Because the box
    comes from projecting a fixed metric height, its pixel size scales as 1/range.
    ``min_width_m``: a class-independent width prior: two more points ``min_width_m / 2`` either
    side of the segment's centroid, across the camera's line of sight, so a segment narrower
    than an object (a pedestrian's leg, one return) still gets a box the object fits in.
    ``min_inside_share``: an object just beside the camera's field of view (in front of the
    camera but far off its axis) projects to a huge box far outside the image; clipped, it is a
    frame edge or the whole frame with the object mostly not in it, which teaches the vision
    classifier nothing (0: such boxes are kept).
    """
    pts = np.asarray(points_base_m, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return None
    if min_width_m > 0:
        c = pts.mean(axis=0)
        sight = c - base_T_camera.matrix[:2, 3]
        across = np.array([-sight[1], sight[0]]) / max(float(np.hypot(*sight)), _MIN_DEPTH_M)
        pts = np.vstack([pts, c + 0.5 * min_width_m * across, c - 0.5 * min_width_m * across])
    n = pts.shape[0]
    zs = np.array([laser_height_m, ground_z_m, ground_z_m + height_prior_m], dtype=np.float64)
    p3 = np.column_stack([np.repeat(pts, 3, axis=0), np.tile(zs, n)])
    camera_T_base = base_T_camera.inverse()
    pc = camera_T_base.apply(p3)
    front = pc[:, 2] > _MIN_DEPTH_M
    # The segment must itself be visible: at least one of its laser-height returns in front.
    if not np.any(front[0::3]):
        return None
    uv, _ = project_points(pc[front], camera)
    u0, v0 = np.nanmin(uv, axis=0)
    u1, v1 = np.nanmax(uv, axis=0)
    if not np.all(np.isfinite([u0, v0, u1, v1])):
        return None
    w, h = u1 - u0, v1 - v0
    u0, u1 = u0 - margin * w, u1 + margin * w
    v0, v1 = v0 - margin * h, v1 + margin * h
    if min_inside_share > 0:
        inside_w = max(0.0, min(u1, camera.width_px) - max(u0, 0.0))
        inside_h = max(0.0, min(v1, camera.height_px) - max(v0, 0.0))
        if inside_w * inside_h < min_inside_share * (u1 - u0) * (v1 - v0):
            return None
    x0 = int(np.clip(np.floor(u0), 0, camera.width_px))
    x1 = int(np.clip(np.ceil(u1), 0, camera.width_px))
    y0 = int(np.clip(np.floor(v0), 0, camera.height_px))
    y1 = int(np.clip(np.ceil(v1), 0, camera.height_px))
    if x1 - x0 < max(1, min_size_px) or y1 - y0 < max(1, min_size_px):
        return None
    return RoiBox(x0, y0, x1, y1)


def crop_roi(image_rgb: np.ndarray, roi: RoiBox, out_size_px: int | None = None) -> np.ndarray:
    """The (h, w, 3) uint8 crop of ``image_rgb`` inside ``roi``, resized to (out, out) if asked.

    Shrinking uses area averaging (no aliasing), enlarging bilinear interpolation.
    """
    img = np.asarray(image_rgb)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"crop_roi needs an (H, W, 3) image, got shape {img.shape}")
    x0, x1 = max(0, roi.x0), min(img.shape[1], roi.x1)
    y0, y1 = max(0, roi.y0), min(img.shape[0], roi.y1)
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"ROI {roi.as_tuple()} lies outside the {img.shape[1]}x{img.shape[0]} image")
    crop = np.ascontiguousarray(img[y0:y1, x0:x1])
    if out_size_px is None:
        return crop
    s = int(out_size_px)
    interp = cv2.INTER_AREA if (crop.shape[0] >= s and crop.shape[1] >= s) else cv2.INTER_LINEAR
    return cv2.resize(crop, (s, s), interpolation=interp)
