"""A small reader for KITTI raw data: calibration, Velodyne clouds, colour images, and a
virtual 2D laser scan cut from the cloud.

KITTI gives a 3D Velodyne (HDL-64E) and rectified colour images, not a 2D scanner, so a
``LaserScan`` is made the way a planar scanner would see the street: the returns in a height
band above the ground (default 0.5–1.0 m, sensor 1.73 m above the ground), binned by bearing,
nearest return per beam. The Velodyne frame (x forward, y left, z up) serves as base_link and
as the laser frame. The camera is the left colour camera (``image_02``): its projection
``P2 · R0_rect · Tr_velo_to_cam`` is split into a ``CameraModel`` (K = P2[:, :3], no
distortion: the images are rectified) and ``base_T_camera`` = (``[I | K⁻¹ P2[:, 3]]`` ·
R0_rect · Tr_velo_to_cam)⁻¹, so ``geometry.camera`` projects exactly as P2 does.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from trackstamp.errors import InputError
from trackstamp.records import Calibration, CameraModel, LaserScan, Transform3D

VELODYNE_HEIGHT_M = 1.73
KITTI_RATE_HZ = 10.0


def read_calib(path: Path | str) -> dict[str, np.ndarray]:
    """The matrices of a KITTI calibration file: ``P0``–``P3`` (3, 4), ``R0_rect`` (3, 3),
    ``Tr_velo_to_cam`` and ``Tr_imu_to_velo`` (3, 4). Both ``key: v ...`` and ``key v ...``
    (tracking-benchmark ``R_rect``/``Tr_velo_cam``) spellings are accepted."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise InputError(f"cannot read KITTI calibration ({e.strerror})", path=p) from None
    aliases = {"R_rect": "R0_rect", "Tr_velo_cam": "Tr_velo_to_cam", "Tr_imu_velo": "Tr_imu_to_velo"}
    out: dict[str, np.ndarray] = {}
    for line in text.splitlines():
        parts = line.replace(":", " ").split()
        if len(parts) < 2:
            continue
        key = aliases.get(parts[0], parts[0])
        try:
            vals = np.array([float(v) for v in parts[1:]])
        except ValueError:
            continue
        if vals.size == 12:
            out[key] = vals.reshape(3, 4)
        elif vals.size == 9:
            out[key] = vals.reshape(3, 3)
    for need in ("P2", "R0_rect", "Tr_velo_to_cam"):
        if need not in out:
            raise InputError(f"KITTI calibration lacks {need}", path=p)
    return out


def _h(m: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[: m.shape[0], : m.shape[1]] = m
    return out


def kitti_camera(calib: dict[str, np.ndarray], width_px: int, height_px: int) -> tuple[CameraModel, Transform3D]:
    """(CameraModel of image_02, base_T_camera with the Velodyne frame as base)."""
    P2 = calib["P2"]
    K = P2[:, :3]
    t = np.linalg.solve(K, P2[:, 3])
    cam_T_rect = np.eye(4)
    cam_T_rect[:3, 3] = t
    cam_T_velo = cam_T_rect @ _h(calib["R0_rect"]) @ _h(calib["Tr_velo_to_cam"])
    camera = CameraModel(width_px=int(width_px), height_px=int(height_px), K_px=K, D=np.zeros(5),
                         frame_id="camera_optical")
    return camera, Transform3D(np.linalg.inv(cam_T_velo))


def read_velodyne(path: Path | str) -> np.ndarray:
    """(N, 4) float32 x, y, z (m, Velodyne frame), reflectance."""
    p = Path(path)
    try:
        size = p.stat().st_size
        raw = np.fromfile(p, dtype=np.float32)
    except OSError as e:
        raise InputError(f"cannot read Velodyne file ({e.strerror})", path=p) from None
    if size % 16:
        raise InputError(f"Velodyne file size {size} bytes is not a multiple of 16", path=p)
    return raw.reshape(-1, 4)


def read_image(path: Path | str) -> np.ndarray:
    """(H, W, 3) uint8 RGB."""
    p = Path(path)
    bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputError("cannot decode image", path=p)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def virtual_scan(points_velo: np.ndarray, stamp_s: float = 0.0, *, band_m: tuple[float, float] = (0.5, 1.0),
                 sensor_height_m: float = VELODYNE_HEIGHT_M, angle_increment_rad: float = np.deg2rad(0.5),
                 fov_rad: float = 2 * np.pi, range_min_m: float = 1.0, range_max_m: float = 80.0) -> LaserScan:
    """A planar ``LaserScan`` from a 3D cloud: the returns whose height above the ground
    (z + ``sensor_height_m``) lies in ``band_m``, binned into beams of ``angle_increment_rad``
    over ``fov_rad`` centred ahead, keeping the nearest horizontal range per beam (+inf when
    none). The scan lies in the Velodyne frame; its plane height is ``scan_plane_z_m``."""
    p = np.asarray(points_velo, dtype=np.float64)
    h = p[:, 2] + sensor_height_m
    keep = (h >= band_m[0]) & (h <= band_m[1])
    x, y = p[keep, 0], p[keep, 1]
    r = np.hypot(x, y)
    a = np.arctan2(y, x)
    n_beams = int(round(fov_rad / angle_increment_rad))
    angle_min = -0.5 * n_beams * angle_increment_rad
    beam = np.floor((a - angle_min) / angle_increment_rad).astype(np.int64)
    ok = (beam >= 0) & (beam < n_beams) & (r >= range_min_m) & (r <= range_max_m)
    ranges = np.full(n_beams, np.inf)
    np.minimum.at(ranges, beam[ok], r[ok])
    # Beam centres: a return at bearing a is reported on its beam's centre angle.
    return LaserScan(stamp_s=float(stamp_s), angle_min_rad=angle_min + 0.5 * angle_increment_rad,
                     angle_increment_rad=angle_increment_rad, ranges_m=ranges, range_min_m=range_min_m,
                     range_max_m=range_max_m, frame_id="velodyne")


def scan_plane_z_m(band_m: tuple[float, float] = (0.5, 1.0), sensor_height_m: float = VELODYNE_HEIGHT_M) -> float:
    """Height (z in the Velodyne frame) of a virtual scan's plane: the band's middle."""
    return 0.5 * (band_m[0] + band_m[1]) - sensor_height_m


@dataclass(frozen=True)
class KittiFrame:
    index: int
    stamp_s: float
    scan: LaserScan
    image_rgb: np.ndarray | None
    points_velo: np.ndarray


class KittiRaw:
    """A KITTI raw drive folder: ``calib.txt``, ``image_02/*.png``, ``velodyne_points/*.bin``.

    ``calibration`` is a ``records.Calibration`` (base = laser = Velodyne frame);
    ``frames()`` yields ``KittiFrame`` in index order (stamps at 10 Hz, KITTI raw's rate).
    """

    def __init__(self, root: Path | str, *, band_m: tuple[float, float] = (0.5, 1.0)) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputError("KITTI folder not found", path=self.root)
        self.band_m = band_m
        self.calib = read_calib(self.root / "calib.txt")
        self.velodyne_files = sorted((self.root / "velodyne_points").glob("*.bin"))
        self.image_files = {int(p.stem): p for p in sorted((self.root / "image_02").glob("*.png"))}
        if not self.velodyne_files:
            raise InputError("no velodyne_points/*.bin", path=self.root)
        first = next(iter(self.image_files.values()), None)
        if first is not None:
            h, w = read_image(first).shape[:2]
            camera, base_T_camera = kitti_camera(self.calib, w, h)
        else:
            camera, base_T_camera = None, None
        self.calibration = Calibration(base_T_laser=Transform3D.identity(), base_T_camera=base_T_camera,
                                       camera=camera, laser_mount_known=True)
        self.laser_height_m = scan_plane_z_m(band_m)
        self.ground_z_m = -VELODYNE_HEIGHT_M

    def __len__(self) -> int:
        return len(self.velodyne_files)

    def frames(self) -> Iterator[KittiFrame]:
        for f in self.velodyne_files:
            idx = int(f.stem)
            pts = read_velodyne(f)
            stamp = idx / KITTI_RATE_HZ
            img_path = self.image_files.get(idx)
            img = read_image(img_path) if img_path is not None else None
            yield KittiFrame(idx, stamp, virtual_scan(pts, stamp, band_m=self.band_m), img, pts)
