"""Vision-feature speed: milliseconds per ROI (and ROIs per second) for the 943 features.

ROIs are cut from the real KITTI sample (``../shared/data/real/kitti_raw_2011_09_26``) around
the compact segments of a virtual 2D scan, when it is present; otherwise synthetic textured
ROIs of the same size range are used. No peer: there is no library computing this set. The
issue's target is at most 10 ms per ROI.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from trackstamp.bench.core import BenchResult, register, timed
from trackstamp.features.vision import RoiCrops, VisionFeatures

_KITTI = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "real" / "kitti_raw_2011_09_26"
TARGET_MS_PER_ROI = 10.0


def _kitti_rois(max_rois: int) -> list[np.ndarray]:
    """Crops at camera resolution (not resized: ``RoiCrops.native`` gives their boxes' size)."""
    from trackstamp.geometry.camera import crop_roi, segment_roi
    from trackstamp.io.kitti import KittiRaw

    drive = KittiRaw(_KITTI)
    cal = drive.calibration
    rois: list[np.ndarray] = []
    for frame in drive.frames():
        pts = frame.scan.points_laser()
        # Chaining returns closer than 0.3 m in beam order is enough to cut benchmark ROIs.
        gaps = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 0.3]
        labels = np.cumsum(gaps)
        for lab in np.unique(labels):
            s = pts[labels == lab]
            if s.shape[0] < 3 or np.ptp(s, axis=0).max() > 6.0:
                continue
            roi = segment_roi(s, drive.laser_height_m, cal.base_T_camera, cal.camera, ground_z_m=drive.ground_z_m)
            if roi is not None:
                rois.append(crop_roi(frame.image_rgb, roi))
        if len(rois) >= max_rois:
            break
    return rois[:max_rois]


def _synthetic_rois(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        h, w = int(rng.integers(24, 300)), int(rng.integers(24, 200))
        base = rng.integers(0, 255, 3)
        out.append(np.clip(base + rng.normal(0, 40, (h, w, 3)), 0, 255).astype(np.uint8))
    return out


@register("vision.features")
def bench_vision_features(quick: bool) -> list[BenchResult]:
    n = 120 if quick else 800
    source = "kitti"
    rois = _kitti_rois(n) if _KITTI.is_dir() else []
    if len(rois) < 20:
        rois, source = _synthetic_rois(n), "synthetic"
    while len(rois) < n:  # the sample is 30 frames: repeat its ROIs up to n
        rois = rois + rois[: n - len(rois)]
    rois = RoiCrops.native(rois)
    t_fit, vf = timed(lambda: VisionFeatures(n_jobs=1, random_state=0).fit(rois), repeat=1)
    vf.transform(rois.take(range(4)))  # imports and caches outside the timing
    c0 = time.process_time()
    t_serial, X = timed(lambda: vf.transform(rois), repeat=1)
    cpu_serial = time.process_time() - c0
    out = [
        BenchResult(f"vision features fit vocabulary ({len(rois)} {source} ROIs)", "fit time", "s", t_fit,
                    lower_is_better=True),
        BenchResult(f"vision features, 1 process ({source} ROIs)", "time per ROI", "ms",
                    t_serial / len(rois) * 1e3, target=TARGET_MS_PER_ROI, lower_is_better=True),
        BenchResult(f"vision features, 1 process ({source} ROIs)", "throughput", "ROIs/s", len(rois) / t_serial),
        # CPU time is what the ROI costs on an idle core; wall time grows with the machine's load.
        BenchResult(f"vision features, 1 process ({source} ROIs)", "CPU time per ROI", "ms",
                    cpu_serial / len(rois) * 1e3, target=TARGET_MS_PER_ROI, lower_is_better=True),
    ]
    if not quick:
        par = VisionFeatures(n_jobs=2, parallel_min_rois=1, random_state=0)
        par.vocabulary_, par.n_features_out_ = vf.vocabulary_, vf.n_features_out_
        par.transform(rois.take(range(8)))  # start the worker processes outside the timing
        t_par, Xp = timed(lambda: par.transform(rois), repeat=1)
        out.append(BenchResult(f"vision features, 2 processes ({source} ROIs)", "time per ROI", "ms",
                               t_par / len(rois) * 1e3, target=TARGET_MS_PER_ROI, lower_is_better=True))
    assert np.all(np.isfinite(X))
    return out
