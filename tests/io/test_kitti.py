"""KITTI reader on the shared real drive: calibration, virtual 2D scan, ROIs and vision features."""

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

from trackstamp.errors import InputError
from trackstamp.features.laser import laser_features_batch
from trackstamp.features.vision import RoiCrops, VisionFeatures
from trackstamp.geometry.camera import RoiBox, crop_roi, project_base_points, segment_roi
from trackstamp.io.kitti import KittiRaw, read_calib, read_velodyne, virtual_scan


@pytest.fixture
def kitti(shared_data: Path) -> Path:
    """The KITTI sample in ``../shared/data`` (skipped when absent)."""
    path = shared_data / "real" / "kitti_raw_2011_09_26"
    if not path.is_dir():
        pytest.skip(f"KITTI sample not found at {path}")
    return path


def clusters(points: np.ndarray, gap_m: float = 0.3) -> list[np.ndarray]:
    """Single-linkage clusters at ``gap_m`` (the paper's 0.3 m), as index arrays."""
    pairs = cKDTree(points).query_pairs(gap_m, output_type="ndarray")
    n = points.shape[0]
    adj = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, lab = connected_components(adj, directed=False)
    return [np.flatnonzero(lab == c) for c in range(lab.max() + 1)]


def test_virtual_scan_keeps_nearest_return_in_band():
    # Two returns on the same bearing inside the band and one outside it.
    pts = np.array([[10.0, 0.0, -1.0, 0.0], [6.0, 0.0, -0.9, 0.0], [3.0, 0.0, 0.5, 0.0],
                    [0.0, 5.0, -1.0, 0.0]], dtype=np.float32)
    scan = virtual_scan(pts, band_m=(0.5, 1.0), sensor_height_m=1.73)
    finite = np.isfinite(scan.ranges_m)
    assert finite.sum() == 2
    got = sorted(scan.ranges_m[finite].tolist())
    np.testing.assert_allclose(got, [5.0, 6.0], rtol=1e-6)
    xy = scan.points_laser()
    assert np.min(np.abs(np.arctan2(xy[:, 1], xy[:, 0]))) < np.deg2rad(0.5)


def test_bad_files(tmp_path):
    with pytest.raises(InputError):
        read_calib(tmp_path / "none.txt")
    (tmp_path / "calib.txt").write_text("P0: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    with pytest.raises(InputError, match="P2"):
        read_calib(tmp_path / "calib.txt")
    (tmp_path / "bad.bin").write_bytes(b"123")
    with pytest.raises(InputError):
        read_velodyne(tmp_path / "bad.bin")
    with pytest.raises(InputError):
        KittiRaw(tmp_path / "missing")


def test_camera_from_calib_projects_like_p2(kitti):
    drive = KittiRaw(kitti)
    c = drive.calib
    P = c["P2"] @ np.vstack([np.c_[c["R0_rect"], np.zeros(3)], [0, 0, 0, 1]]) @ np.vstack([c["Tr_velo_to_cam"], [0, 0, 0, 1]])
    rng = np.random.default_rng(50)
    X = rng.uniform([5, -5, -1.5], [40, 5, 1.0], (200, 3))
    h = (P @ np.c_[X, np.ones(len(X))].T).T
    ref = h[:, :2] / h[:, 2:]
    uv, valid = project_base_points(X, drive.calibration.base_T_camera, drive.calibration.camera)
    np.testing.assert_allclose(uv, ref, atol=1e-3)
    assert drive.calibration.camera.width_px == 1242 and drive.calibration.camera.height_px == 375
    assert valid.sum() > 50


def test_segments_rois_and_features_on_real_street(kitti):
    drive = KittiRaw(kitti)
    cal = drive.calibration
    obj_rois, bg_rois, frame_of, laser_rows = [], [], [], []
    for frame in drive.frames():
        if frame.index % 3:
            continue
        pts = frame.scan.points_laser()
        assert pts.shape[0] > 300  # a street seen over 360°
        segs = [pts[i] for i in clusters(pts) if i.size >= 5]
        # Compact objects (vehicles, posts, people) 4–30 m ahead; long walls are not.
        compact = [s for s in segs if np.ptp(s, axis=0).max() < 4.5 and 4.0 < s.mean(axis=0)[0] < 30.0]
        feats = laser_features_batch(compact, np.zeros(2), np.zeros(len(compact)), np.zeros(len(compact)))
        laser_rows.append(feats)
        for s in compact:
            roi = segment_roi(s, drive.laser_height_m, cal.base_T_camera, cal.camera, ground_z_m=drive.ground_z_m)
            if roi is None:
                continue
            # The ROI sits on the ground line, below the horizon, and holds the segment's returns.
            uv, ok = project_base_points(np.c_[s, np.full(len(s), drive.laser_height_m)], cal.base_T_camera, cal.camera)
            assert np.any(ok)  # partly out of view at the image sides is allowed
            u, v = uv[ok, 0], uv[ok, 1]
            assert np.all((u >= roi.x0) & (u < roi.x1) & (v >= roi.y0) & (v < roi.y1))
            obj_rois.append(crop_roi(frame.image_rgb, roi))
            # Background: the same box moved into the sky/trees band at the top of the image.
            h = min(roi.height_px, 120)
            bg_rois.append(crop_roi(frame.image_rgb, RoiBox(roi.x0, 0, roi.x1, max(16, h // 2))))
            frame_of.append(frame.index)
    assert len(obj_rois) >= 20
    assert np.all(np.isfinite(np.vstack(laser_rows)))
    vf = VisionFeatures(random_state=0).fit(RoiCrops.native(obj_rois + bg_rois))
    X = vf.transform(RoiCrops.native(obj_rois + bg_rois))
    assert X.shape == (2 * len(obj_rois), 943) and np.all(np.isfinite(X))
    y = np.r_[np.ones(len(obj_rois)), np.zeros(len(bg_rois))]
    f = np.r_[frame_of, frame_of]
    # A shrinkage linear discriminant trained on the first frames tells them apart on the last.
    train, test = f < 15, f >= 15
    mu, sd = X[train].mean(0), X[train].std(0) + 1e-9
    lda = LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto").fit((X[train] - mu) / sd, y[train])
    assert lda.score((X[test] - mu) / sd, y[test]) > 0.9
