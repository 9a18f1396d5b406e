"""Camera: projection consistent with CameraInfo + tf_static; objects drawn where they are;
classes look different; degradation; distortion maps."""

import cv2
import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from trackstamp.config import SimConfig
from trackstamp.records import Transform3D
from trackstamp.sim import ego as ego_mod
from trackstamp.sim import simulate_log
from trackstamp.sim.agents import BIKE, CAR, PED, Snapshot
from trackstamp.sim.camera import Renderer, agent_looks
from trackstamp.sim.simulate import ego_base_pose, make_world

CFG = SimConfig(camera_width_px=320, camera_height_px=256, image_noise_sigma=0.0)


def _project(K, base_T_cam, p_base):
    cam_T_base = np.linalg.inv(base_T_cam)
    pc = p_base @ cam_T_base[:3, :3].T + cam_T_base[:3, 3]
    uv = pc[:, :2] / pc[:, 2:3] @ np.diag([K[0, 0], K[1, 1]]) + K[:2, 2]
    return uv, pc[:, 2]


def _world_with(kind_obj, seed=2):
    world, rngs = make_world("campus", 30.0, seed, CFG)
    tr = world.traffic
    for _ in range(20):
        tr.step()
    snap = tr.snapshot()
    base = ego_base_pose(snap, tr)
    ids = snap.ids[snap.kind == kind_obj]
    return world, rngs, tr, snap, base, int(ids[0])


@pytest.mark.parametrize("kind,colour_slot,z", [(CAR, 0, 0.6), (PED, 0, None), (BIKE, 1, 1.3)])
def test_object_drawn_at_projected_centre(kind, colour_slot, z):
    world, rngs, tr, snap, base, oid = _world_with(kind)
    if z is None:  # mid-torso of this walker
        z = 0.67 * tr.f["height"][oid]
    # put the object 9 m ahead of base_link, facing across the view, in a unique colour
    x_b, y_b = 9.0, 0.3
    c, s = np.cos(base.yaw_rad), np.sin(base.yaw_rad)
    wx, wy = base.x_m + c * x_b - s * y_b, base.y_m + s * x_b + c * y_b
    magenta = np.array([255.0, 0.0, 255.0])
    tr.rgb[oid, colour_slot] = magenta
    sn = Snapshot(0.0, np.array([0, oid]), np.array([0, kind]), np.array([snap.x_m[0], wx]),
                  np.array([snap.y_m[0], wy]), np.array([snap.yaw_rad[0], base.yaw_rad + np.pi / 2]),
                  np.array([0.0, 0.0]), np.array([0.0, 1.0]))
    r = Renderer(world.scene, tr, CFG, ego_mod.base_T_camera(), rngs[5])
    img = r.render(sn, base, 0.0, agent_looks(tr, sn))
    uv, depth = _project(r.K, ego_mod.base_T_camera().matrix, np.array([[x_b, y_b, z]]))
    u, v = np.round(uv[0]).astype(int)
    assert depth[0] > 0 and 0 <= u < CFG.camera_width_px and 0 <= v < CFG.camera_height_px
    win = img[v - 2:v + 3, u - 2:u + 3].reshape(-1, 3).astype(float)
    # lit magenta: red and blue high, green low
    mag = (win[:, 1] < 0.35 * win[:, 0]) & (win[:, 1] < 0.35 * win[:, 2]) & (win[:, 0] > 60)
    assert mag.mean() > 0.5, win
    # and the same place without the object is not magenta
    empty = Snapshot(0.0, np.array([0]), np.array([0]), sn.x_m[:1], sn.y_m[:1], sn.yaw_rad[:1], sn.v_mps[:1],
                     sn.s_m[:1])
    img0 = r.render(empty, base, 0.0, agent_looks(tr, empty))
    w0 = img0[v - 2:v + 3, u - 2:u + 3].reshape(-1, 3).astype(float)
    assert ((w0[:, 1] < 0.35 * w0[:, 0]) & (w0[:, 1] < 0.35 * w0[:, 2])).mean() < 0.2


def test_camera_info_and_tf_static_match_renderer(tmp_path):
    out = tmp_path / "log"
    simulate_log(out, duration_s=1.0, seed=4, config=CFG)
    with AnyReader([out]) as rd:
        info = tf = None
        for c, _, raw in rd.messages():
            m = rd.deserialize(raw, c.msgtype)
            if c.topic == "/camera/camera_info" and info is None:
                info = m
            if c.topic == "/tf_static":
                tf = {t.child_frame_id: t for t in m.transforms}
    K = np.asarray(info.k).reshape(3, 3)
    assert (info.width, info.height) == (320, 256) and info.header.frame_id == "camera_optical"
    t = tf["camera_optical"].transform
    b_T_c = Transform3D.from_translation_quaternion(
        (t.translation.x, t.translation.y, t.translation.z), (t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w))
    np.testing.assert_allclose(b_T_c.matrix, ego_mod.base_T_camera().matrix, atol=1e-9)
    # optical axes: z forward (base x), x right (base -y), y down (base -z), within the pitch
    R = b_T_c.matrix[:3, :3]
    assert R[0, 2] > 0.99 and R[1, 0] < -0.99 and R[2, 1] < -0.99
    world, rngs = make_world("campus", 1.0, 4, CFG)
    r = Renderer(world.scene, world.traffic, CFG, ego_mod.base_T_camera(), rngs[5])
    np.testing.assert_allclose(K, r.K)
    # a point on the optical axis projects to the principal point
    p = b_T_c.apply(np.array([[0.0, 0.0, 10.0]]))
    uv, _ = r.project_base(p)
    np.testing.assert_allclose(uv[0], K[:2, 2], atol=1e-6)


def test_classes_look_different():
    """Mean colour statistics differ: a car region is large and uniform, a pedestrian tall
    and narrow: compare the shapes of the non-background masks."""
    shapes = {}
    for kind in (CAR, PED, BIKE):
        world, rngs, tr, snap, base, oid = _world_with(kind, seed=6)
        c, s = np.cos(base.yaw_rad), np.sin(base.yaw_rad)
        wx, wy = base.x_m + c * 10.0, base.y_m + s * 10.0
        sn = Snapshot(0.0, np.array([0, oid]), np.array([0, kind]), np.array([snap.x_m[0], wx]),
                      np.array([snap.y_m[0], wy]), np.array([snap.yaw_rad[0], base.yaw_rad + np.pi / 2]),
                      np.array([0.0, 1.0]), np.array([0.0, 1.0]))
        empty = Snapshot(0.0, sn.ids[:1], sn.kind[:1], sn.x_m[:1], sn.y_m[:1], sn.yaw_rad[:1], sn.v_mps[:1], sn.s_m[:1])
        r = Renderer(world.scene, tr, CFG, ego_mod.base_T_camera(), rngs[5])
        a = r.render(sn, base, 0.0, agent_looks(tr, sn)).astype(int)
        b = r.render(empty, base, 0.0, agent_looks(tr, empty)).astype(int)
        mask = np.abs(a - b).sum(axis=2) > 30
        ys, xs = np.nonzero(mask)
        shapes[kind] = ((xs.max() - xs.min() + 1) / (ys.max() - ys.min() + 1), mask.sum())
    assert shapes[CAR][1] > 3 * shapes[PED][1]  # cars are much bigger in the image
    assert shapes[PED][0] < 0.7  # pedestrians are tall and narrow
    assert shapes[BIKE][0] > shapes[PED][0]  # a bike seen from the side is wider than a walker


def test_degradation_from_time():
    cfg = CFG.model_copy(update={"degrade_from_s": 5.0, "degrade_kind": "noise", "degrade_strength": 0.3})
    world, rngs = make_world("campus", 10.0, 1, cfg)
    tr = world.traffic
    for _ in range(10):
        tr.step()
    snap = tr.snapshot()
    base = ego_base_pose(snap, tr)
    r = Renderer(world.scene, tr, cfg, ego_mod.base_T_camera(), rngs[5])
    clean = r.render(snap, base, 4.0).astype(float)
    noisy = r.render(snap, base, 6.0).astype(float)
    lap_c = np.abs(cv2.Laplacian(clean, cv2.CV_64F)).mean()
    lap_n = np.abs(cv2.Laplacian(noisy, cv2.CV_64F)).mean()
    assert lap_n > 5 * lap_c
    cfg_d = cfg.model_copy(update={"degrade_kind": "dark", "degrade_strength": 0.7})
    r = Renderer(world.scene, tr, cfg_d, ego_mod.base_T_camera(), rngs[5])
    assert r.render(snap, base, 6.0).mean() < 0.5 * r.render(snap, base, 4.0).mean()


def test_distortion_consistent_with_projection():
    cfg = CFG.model_copy(update={"camera_k1": -0.2})
    world, rngs = make_world("campus", 5.0, 1, cfg)
    r = Renderer(world.scene, world.traffic, cfg, ego_mod.base_T_camera(), rngs[5])
    assert r.camera_model.D[0] == pytest.approx(-0.2)
    # the remap takes a distorted pixel from the ideal image point that projects onto it
    pts = np.array([[5.0, 2.0, 1.0], [8.0, -3.0, 0.5], [12.0, 4.0, 2.0]]) + [ego_mod.CAMERA_X_M, 0, 0]
    uv_d, _ = r.project_base(pts)
    ideal, _ = _project(r.K, ego_mod.base_T_camera().matrix, pts)
    mx, my = r._maps
    for (ud, vd), (ui, vi) in zip(uv_d, ideal, strict=True):
        iu, iv = int(round(ud)), int(round(vd))
        assert abs(mx[iv, iu] - ui) < 1.5 and abs(my[iv, iu] - vi) < 1.5
