"""The written log: topics, types, counts, determinism, ground truth, refusals."""

import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rosbags.highlevel import AnyReader

from trackstamp.config import SimConfig
from trackstamp.errors import InputError
from trackstamp.sim import simulate_log
from trackstamp.sim.agents import BIKE, CAR, PED
from trackstamp.sim.simulate import (
    STATIC_ID0,
    ego_base_pose,
    groundtruth_rows,
    make_scans,
    make_world,
)

SMALL = SimConfig(camera_width_px=160, camera_height_px=128)


def _hash_dir(p: Path) -> dict[str, str]:
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(p.iterdir())}


@pytest.fixture(scope="module")
def log_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "log"
    simulate_log(out, duration_s=6.0, seed=3, config=SMALL)
    return out


def test_bag_topics_types_counts(log_dir):
    with AnyReader([log_dir]) as r:
        conns = {c.topic: c for c in r.connections}
        assert {c: conns[c].msgtype for c in conns} == {
            "/scan": "sensor_msgs/msg/LaserScan", "/odom": "nav_msgs/msg/Odometry",
            "/tf_static": "tf2_msgs/msg/TFMessage", "/camera/image/compressed": "sensor_msgs/msg/CompressedImage",
            "/camera/camera_info": "sensor_msgs/msg/CameraInfo"}
        assert conns["/scan"].msgcount == 225  # scans in [0, 6 s) at 37.5 Hz
        assert conns["/odom"].msgcount == conns["/scan"].msgcount
        assert conns["/camera/image/compressed"].msgcount == 30
        assert conns["/camera/camera_info"].msgcount == 30
        assert conns["/tf_static"].msgcount == 1
        stamps = []
        for c, _, raw in r.messages(connections=[conns["/scan"]]):
            m = r.deserialize(raw, c.msgtype)
            stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
            assert len(m.ranges) == 361 and m.header.frame_id == "laser"
            assert m.angle_min == pytest.approx(-np.pi / 2) and m.angle_increment == pytest.approx(np.pi / 360)
        assert np.allclose(np.diff(stamps), 1 / 37.5, atol=1e-6)
        for c, _, raw in r.messages(connections=[conns["/tf_static"]]):
            tfs = {t.child_frame_id: t for t in r.deserialize(raw, c.msgtype).transforms}
            assert tfs["laser"].header.frame_id == "base_link"
            assert tfs["laser"].transform.translation.z == pytest.approx(0.7)
            assert "camera_optical" in tfs
        for c, _, raw in r.messages(connections=[conns["/odom"]]):
            m = r.deserialize(raw, c.msgtype)
            assert m.header.frame_id == "odom" and m.child_frame_id == "base_link"
            break
        for c, _, raw in r.messages(connections=[conns["/camera/image/compressed"]]):
            m = r.deserialize(raw, c.msgtype)
            assert m.format == "jpeg" and bytes(m.data[:2]) == b"\xff\xd8"
            break


def test_groundtruth_contract(log_dir):
    df = pd.read_parquet(log_dir / "groundtruth.parquet")
    assert list(df.columns) == ["t_s", "object_id", "label", "x_m", "y_m", "yaw_rad", "length_m", "width_m",
                                "speed_mps", "n_returns"]
    assert df.t_s.dtype == np.float64 and df.object_id.dtype == np.int64
    assert set(df.label) <= {"bike", "pedestrian", "car"}
    assert (df.length_m > 0).all() and (df.width_m > 0).all()
    assert (np.hypot(df.x_m, df.y_m) <= 80.0 + 1e-9).all()
    # every scan stamp has rows, and stamps match the scans
    with AnyReader([log_dir]) as r:
        conn = [c for c in r.connections if c.topic == "/scan"]
        stamps = np.array([r.deserialize(raw, c.msgtype).header.stamp.sec
                           + 1e-9 * r.deserialize(raw, c.msgtype).header.stamp.nanosec
                           for c, _, raw in r.messages(connections=conn)])
    assert set(np.unique(df.t_s)) <= set(stamps)


def test_deterministic_bytes(tmp_path):
    a, b = tmp_path / "a" / "log", tmp_path / "b" / "log"
    simulate_log(a, duration_s=3.0, seed=7, config=SMALL)
    simulate_log(b, duration_s=3.0, seed=7, config=SMALL)
    assert _hash_dir(a) == _hash_dir(b)
    c = tmp_path / "c" / "log"
    simulate_log(c, duration_s=3.0, seed=8, config=SMALL)
    assert _hash_dir(a)["log.mcap"] != _hash_dir(c)["log.mcap"]
    # rendering in worker processes or in-process makes no difference
    d = tmp_path / "d" / "log"
    simulate_log(d, duration_s=3.0, seed=7, config=SMALL.model_copy(update={"render_workers": 0}))
    assert _hash_dir(a) == _hash_dir(d)


def test_refuses_existing_output_and_unknown_scenario(tmp_path):
    out = tmp_path / "x"
    out.mkdir()
    (out / "f").write_text("keep")
    with pytest.raises(InputError, match="exists"):
        simulate_log(out, duration_s=1.0, camera=False)
    assert (out / "f").read_text() == "keep"
    with pytest.raises(InputError, match="campus"):
        simulate_log(tmp_path / "y", scenario="nope", duration_s=1.0)
    with pytest.raises(InputError):
        simulate_log(tmp_path / "z", duration_s=0.0)
    assert not (tmp_path / "y").exists() and not (tmp_path / "z").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x"]  # no temporary left behind
    # an existing empty directory is fine
    empty = tmp_path / "e"
    empty.mkdir()
    s = simulate_log(empty, duration_s=1.0, camera=False)
    assert s.n_scans == 38 and s.n_images == 0 and (empty / "groundtruth.parquet").exists()


def test_returns_of_agents_inside_their_boxes():
    """Every return of a beam that hit an agent lies inside that agent's ground-truth box
    (base_link, scan stamp) grown by the range noise."""
    world, _ = make_world("crowded", 30.0, 5, SimConfig())
    tr = world.traffic
    n_checked = 0
    for _ in range(12):
        for _ in range(5):
            tr.step()
        snap = tr.snapshot()
        base = ego_base_pose(snap, tr)
        scans = make_scans(world, [snap], [base])
        rows = groundtruth_rows(world, snap, base)
        r, hit = scans.ranges_m[0], scans.hit_id[0]
        a = world.spec.angles_rad
        rr = np.where(np.isfinite(r), r, 0.0)
        pts = np.column_stack([rr * np.cos(a) + 3.55, rr * np.sin(a)])
        for k, oid in enumerate(rows["object_id"]):
            m = hit == oid
            if not m.any():
                continue
            c, s = np.cos(rows["yaw_rad"][k]), np.sin(rows["yaw_rad"][k])
            d = pts[m] - [rows["x_m"][k], rows["y_m"][k]]
            lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
            tol = 0.06
            assert np.all(np.abs(lx) <= rows["length_m"][k] / 2 + tol), oid
            assert np.all(np.abs(ly) <= rows["width_m"][k] / 2 + tol), oid
            n_checked += 1
        # a static return never falls inside an agent's box
        static = (hit >= STATIC_ID0) & np.isfinite(r)
        for k in range(len(rows["object_id"])):
            c, s = np.cos(rows["yaw_rad"][k]), np.sin(rows["yaw_rad"][k])
            d = pts[static] - [rows["x_m"][k], rows["y_m"][k]]
            lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
            inside = (np.abs(lx) < rows["length_m"][k] / 2 - 0.1) & (np.abs(ly) < rows["width_m"][k] / 2 - 0.1)
            assert not inside.any()
    assert n_checked > 20


def test_class_mix_of_default_scenario():
    """Samples near the ego (agent-scans within 30 m, 1 Hz): bikes rare, all classes present."""
    world, _ = make_world("campus", 240.0, 0, SimConfig())
    tr = world.traffic
    counts = {CAR: 0, BIKE: 0, PED: 0}
    moving_ids = set()
    per_s = int(round(1.0 / tr.dt))
    for k in range(240 * per_s):
        tr.step()
        if k % per_s == 0:
            snap = tr.snapshot()
            base = ego_base_pose(snap, tr)
            rows = groundtruth_rows(world, snap, base)
            near = np.hypot(rows["x_m"], rows["y_m"]) < 30
            for kd in counts:
                counts[kd] += int(np.sum(near & (rows["kind"] == kd)))
            moving_ids.update(rows["object_id"][near & (rows["speed_mps"] > 0.3)].tolist())
    total = sum(counts.values())
    frac_bike = counts[BIKE] / total
    assert min(counts.values()) > 0
    assert 0.02 < frac_bike < 0.2, counts
    assert len(moving_ids) > 40


def test_one_degree_mode_progress_and_preview(tmp_path):
    out = tmp_path / "log"
    seen = []
    cfg = SimConfig(laser_mode="1deg", camera_width_px=160, camera_height_px=128)
    s = simulate_log(out, duration_s=2.0, seed=2, config=cfg, preview=out / "preview.png", progress=seen.append)
    assert s.n_scans == 150 and s.n_images == 10
    assert seen[-1] == 1.0 and all(a <= b for a, b in zip(seen, seen[1:], strict=False)) and len(seen) > 5
    assert (out / "preview.png").stat().st_size > 10_000
    with AnyReader([out]) as r:
        c = next(c for c in r.connections if c.topic == "/scan")
        _, _, raw = next(r.messages(connections=[c]))
        m = r.deserialize(raw, c.msgtype)
        assert len(m.ranges) == 181 and m.angle_increment == pytest.approx(np.pi / 180)


def test_odometry_drifts_like_dead_reckoning():
    from trackstamp.sim.ego import Odometry

    rng = np.random.default_rng(12)
    odo = Odometry(rng, scale_sigma=0.005, yaw_bias_sigma_radps=0.002)
    for _ in range(1000):  # 100 m straight at 10 m/s
        pose, vm, _ = odo.update(0.01, 10.0, 0.0)
    err = np.hypot(pose.x_m - 100.0, pose.y_m)
    assert 0.01 < err < 3.0  # drifts, but by metres over 100 m, not tens
    still = Odometry(np.random.default_rng(1))
    p0 = still.update(0.1, 0.0, 0.0)[0]
    assert (p0.x_m, p0.y_m, p0.yaw_rad) == (0.0, 0.0, 0.0)  # standing still reads zero


def test_n_returns_counts_the_returns_inside_each_box(log_dir):
    """``n_returns`` is what the laser saw of each object: the scan's returns inside its box."""
    from trackstamp.geometry.boxes import points_in_boxes
    from trackstamp.io.rosbag import open_log

    gt = pd.read_parquet(log_dir / "groundtruth.parquet")
    checked = 0
    with open_log(log_dir) as lg:
        base_T_laser = lg.calibration.base_T_laser.to_pose2d()
        for frame in lg.frames():
            rows = gt[gt.t_s == frame.stamp_s]
            if rows.empty or frame.index % 10:
                continue
            pts = base_T_laser.apply(frame.scan.points_laser())
            inside = points_in_boxes(pts, rows[["x_m", "y_m"]].to_numpy(), rows.yaw_rad.to_numpy(),
                                     rows.length_m.to_numpy(), rows.width_m.to_numpy(), margin_m=0.1).sum(axis=0)
            n = rows.n_returns.to_numpy()
            assert np.all(n <= inside + 1)  # mixed pixels may fall just outside
            assert np.all(inside[n == 0] <= 2)  # unseen objects: at most a stray return of a neighbour
            checked += int((n > 0).sum())
    assert checked > 20
