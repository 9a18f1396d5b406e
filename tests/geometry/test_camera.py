"""Camera projection and segment ROIs on a synthetic camera with known geometry."""

import cv2
import numpy as np
import pytest

from trackstamp.geometry.camera import (
    RoiBox,
    crop_roi,
    project_base_points,
    project_points,
    segment_roi,
)
from trackstamp.records import CameraModel, Transform3D

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
CAMERA = CameraModel(width_px=640, height_px=480, K_px=K)
CAMERA_HEIGHT_M = 1.5


def forward_camera(height_m: float = CAMERA_HEIGHT_M) -> Transform3D:
    """base_T_camera for a camera at (0, 0, height) looking along base x (optical z)."""
    m = np.eye(4)
    m[:3, 0] = (0.0, -1.0, 0.0)  # camera x (right) = -base y
    m[:3, 1] = (0.0, 0.0, -1.0)  # camera y (down) = -base z
    m[:3, 2] = (1.0, 0.0, 0.0)  # camera z (forward) = base x
    m[:3, 3] = (0.0, 0.0, height_m)
    return Transform3D(m)


def test_known_point_lands_on_known_pixel():
    uv, valid = project_points(np.array([[0.5, -0.2, 5.0]]), CAMERA)
    assert valid[0]
    np.testing.assert_allclose(uv[0], [500 * 0.1 + 320, 500 * -0.04 + 240])


def test_base_point_straight_ahead_projects_to_principal_point_row():
    # A point at camera height, 10 m ahead, 1 m left: u = cx - f * 1/10, v = cy.
    uv, valid = project_base_points(np.array([[10.0, 1.0, CAMERA_HEIGHT_M]]), forward_camera(), CAMERA)
    assert valid[0]
    np.testing.assert_allclose(uv[0], [320 - 50.0, 240.0], atol=1e-9)


def test_round_trip_pixels_back_to_rays():
    rng = np.random.default_rng(6)
    p = np.column_stack([rng.uniform(-2, 2, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(3, 30, 200)])
    uv, valid = project_points(p, CAMERA)
    rays = np.linalg.solve(K, np.column_stack([uv, np.ones(len(uv))]).T).T
    back = rays * p[:, 2:3]
    np.testing.assert_allclose(back[valid], p[valid], atol=1e-9)
    assert valid.sum() > 100


def test_distortion_matches_opencv():
    rng = np.random.default_rng(7)
    d = np.array([-0.2, 0.05, 0.001, -0.002, 0.01])
    cam = CameraModel(width_px=640, height_px=480, K_px=K, D=d)
    p = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), rng.uniform(2, 10, 50)])
    uv, _ = project_points(p, cam)
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), K, d)
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-6)


def test_behind_and_outside_are_invalid():
    uv, valid = project_points(np.array([[0.0, 0.0, -5.0], [100.0, 0.0, 1.0], [0.0, 0.0, 4.0]]), CAMERA)
    assert valid.tolist() == [False, False, True]
    assert np.all(np.isnan(uv[0]))


def test_roi_size_scales_with_inverse_range():
    seg = np.column_stack([np.full(5, 10.0), np.linspace(-0.3, 0.3, 5)])
    r10 = segment_roi(seg, 0.8, forward_camera(), CAMERA, margin=0.0)
    r20 = segment_roi(seg + [10.0, 0.0], 0.8, forward_camera(), CAMERA, margin=0.0)
    assert r10 is not None and r20 is not None
    # Ground to 1.8 m at 10 m: 500 * 1.8 / 10 = 90 px (±1 for the integer rounding).
    assert abs(r10.height_px - 90) <= 2
    assert abs(r10.width_px - 500 * 0.6 / 10) <= 2
    assert abs(r20.height_px - 45) <= 2
    # Bottom of the box is the ground line: v = cy + f * 1.5 / 10.
    assert abs(r10.y1 - (240 + 500 * 1.5 / 10)) <= 1


def test_roi_margin_grows_box():
    seg = np.column_stack([np.full(3, 8.0), np.linspace(-0.3, 0.3, 3)])
    a = segment_roi(seg, 0.8, forward_camera(), CAMERA, margin=0.0)
    b = segment_roi(seg, 0.8, forward_camera(), CAMERA, margin=0.15)
    assert b.width_px > a.width_px and b.height_px > a.height_px
    assert b.x0 <= a.x0 and b.x1 >= a.x1


def test_roi_out_of_view_or_tiny_is_none():
    behind = np.array([[-5.0, 0.0], [-5.2, 0.1]])
    assert segment_roi(behind, 0.8, forward_camera(), CAMERA) is None
    far_left = np.array([[1.0, 30.0]])
    assert segment_roi(far_left, 0.8, forward_camera(), CAMERA) is None
    very_far = np.array([[400.0, 0.0]])  # 1.8 m at 400 m: about 2 px
    assert segment_roi(very_far, 0.8, forward_camera(), CAMERA) is None


def test_roi_clipped_to_image():
    near = np.column_stack([np.full(5, 2.0), np.linspace(-0.5, 0.5, 5)])
    r = segment_roi(near, 0.8, forward_camera(), CAMERA)
    assert r is not None
    assert 0 <= r.x0 < r.x1 <= 640 and 0 <= r.y0 < r.y1 <= 480


def test_crop_roi_shapes_and_content():
    img = np.zeros((480, 640, 3), dtype=np.uint8)
    img[100:200, 300:400] = (255, 0, 0)
    roi = RoiBox(300, 100, 400, 200)
    crop = crop_roi(img, roi)
    assert crop.shape == (100, 100, 3) and np.all(crop[..., 0] == 255)
    small = crop_roi(img, roi, out_size_px=64)
    assert small.shape == (64, 64, 3) and small.dtype == np.uint8
    with pytest.raises(ValueError):
        crop_roi(img, RoiBox(700, 10, 720, 30))
    with pytest.raises(ValueError):
        RoiBox(5, 5, 5, 10)


def test_width_prior_keeps_a_narrow_far_segment():
    leg = np.array([[20.0, 0.1], [20.02, 0.15]])  # a pedestrian's leg at 20 m: about 2 px wide
    assert segment_roi(leg, 0.8, forward_camera(), CAMERA, margin=0.0) is None
    r = segment_roi(leg, 0.8, forward_camera(), CAMERA, margin=0.0, min_width_m=0.8)
    assert r is not None
    # 0.8 m across the line of sight at 20 m: 500 * 0.8 / 20 = 20 px, centred on the segment.
    assert abs(r.width_px - 20) <= 2
    assert abs(0.5 * (r.x0 + r.x1) - (320 - 500 * 0.125 / 20)) <= 1.5
    wide = np.column_stack([np.full(5, 10.0), np.linspace(-1.0, 1.0, 5)])
    a = segment_roi(wide, 0.8, forward_camera(), CAMERA, margin=0.0)
    b = segment_roi(wide, 0.8, forward_camera(), CAMERA, margin=0.0, min_width_m=0.8)
    assert a == b  # a segment wider than the prior keeps its own box


def test_box_mostly_beside_the_image_is_dropped():
    """A car beside the field of view, just in front of the camera, projects far to the left:
    clipped, its box is a frame-high strip at the edge with the car mostly not in it."""
    beside = np.column_stack([np.linspace(1.0, 5.0, 9), np.full(9, 2.5)])
    clipped = segment_roi(beside, 0.8, forward_camera(), CAMERA)
    assert clipped is not None and clipped.x0 == 0  # kept without the share test
    assert segment_roi(beside, 0.8, forward_camera(), CAMERA, min_inside_share=0.5) is None
    ahead = np.column_stack([np.full(5, 10.0), np.linspace(-0.3, 0.3, 5)])
    full = segment_roi(ahead, 0.8, forward_camera(), CAMERA)
    assert segment_roi(ahead, 0.8, forward_camera(), CAMERA, min_inside_share=0.999) == full
    half = np.column_stack([np.full(5, 10.0), np.linspace(6.0, 7.2, 5)])  # its box straddles the left edge
    box = segment_roi(half, 0.8, forward_camera(), CAMERA, margin=0.0)
    assert box is not None and box.x0 == 0
    # u from 320 - 50 * 7.2 = -40 to 320 - 50 * 6 = 20 px: a third of it inside the image
    assert segment_roi(half, 0.8, forward_camera(), CAMERA, margin=0.0, min_inside_share=0.3) == box
    assert segment_roi(half, 0.8, forward_camera(), CAMERA, margin=0.0, min_inside_share=0.36) is None
