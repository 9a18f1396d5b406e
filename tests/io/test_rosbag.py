"""Contract 1: reading ROS 1 / ROS 2 (MCAP, SQLite) / single MCAP logs as a stream of Frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from tests.io.bags import standard_messages, write_ros1, write_ros2
from trackstamp.config import ReaderConfig, TopicsConfig
from trackstamp.errors import InputError
from trackstamp.io.rosbag import PoseInterpolator, open_log
from trackstamp.records import Pose2D


def _frames(path: Path, **topics):
    cfg = ReaderConfig(topics=TopicsConfig(**topics)) if topics else None
    with open_log(path, cfg) as lg:
        return lg.calibration, list(lg.frames())


@pytest.mark.parametrize("kind", ["mcap", "sqlite3", "ros1", "single_mcap"])
def test_every_log_kind_gives_the_same_frames(tmp_path, kind):
    msgs = standard_messages(n_scans=15)
    if kind == "ros1":
        path = write_ros1(tmp_path / "log.bag", msgs)
    else:
        path = write_ros2(tmp_path / "log", msgs, storage="mcap" if kind != "sqlite3" else "sqlite3")
        if kind == "single_mcap":
            path = next(path.glob("*.mcap"))
    cal, frames = _frames(path)
    assert [f.index for f in frames] == list(range(15))
    stamps = np.array([f.stamp_s for f in frames])
    assert np.all(np.diff(stamps) > 0)
    # odometry is x = 2 t: interpolated to each scan stamp
    xs = np.array([f.odom_T_base.x_m for f in frames])
    np.testing.assert_allclose(xs, 2.0 * stamps, atol=1e-6)
    np.testing.assert_allclose(cal.base_T_laser.matrix[:3, 3], [1.5, 0.0, 0.7])
    assert cal.laser_mount_known
    assert cal.camera is not None and cal.camera.width_px == 64
    # camera_optical z axis (forward) is base x
    np.testing.assert_allclose(cal.base_T_camera.matrix[:3, 2], [1, 0, 0], atol=1e-9)
    with_image = [f for f in frames if f.image is not None]
    assert len(with_image) == 8
    for f in with_image:
        assert f.image.stamp_s <= f.stamp_s
    rgb = with_image[1].image.decode()
    assert rgb.shape == (48, 64, 3)
    assert rgb[20, 30, 0] > 150 and rgb[20, 30, 1] < 80  # the red patch, in RGB order


@pytest.mark.parametrize("encoding", ["png", "rgb8", "bgr8", "mono8"])
def test_image_encodings_decode_to_rgb(tmp_path, encoding):
    path = write_ros2(tmp_path / "log", standard_messages(n_scans=4, images=encoding))
    cfg = ReaderConfig(topics=TopicsConfig(image="/camera/image" if encoding != "png" else "/camera/image/compressed"))
    with open_log(path, cfg) as lg:
        frames = [f for f in lg.frames() if f.image is not None]
    rgb = frames[0].image.decode()
    assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8
    if encoding == "mono8":
        assert rgb[20, 30, 0] == rgb[20, 30, 1] == rgb[20, 30, 2]
    else:
        assert tuple(rgb[20, 30]) == (200, 30, 30)


def test_images_are_not_read_when_not_asked(tmp_path):
    path = write_ros2(tmp_path / "log", standard_messages(n_scans=6))
    with open_log(path, ReaderConfig(decode_images=False)) as lg:
        assert all(f.image is None for f in lg.frames())


def test_no_returns_and_no_measurements(tmp_path):
    """+inf, beyond range_max and exactly 0 (pre-REP 117 drivers' no-return) read as +inf;
    NaN, -inf, negative and below range_min (a driver's error codes) as NaN: no measurement."""
    def breaks(k, r):
        r = r.copy()
        r[:3] = [np.nan, np.inf, -np.inf]
        r[3] = 0.0
        r[4] = 500.0  # beyond range_max
        r[5] = 0.02  # below range_min (0.05)
        r[6] = -1.0
        r[7] = 0.05  # exactly range_min and range_max: kept
        r[8] = 80.0
        return r

    _, frames = _frames(write_ros2(tmp_path / "log", standard_messages(n_scans=3, ranges_fn=breaks)))
    r = frames[0].scan.ranges_m
    assert np.isposinf(r[[1, 3, 4]]).all()
    assert np.isnan(r[[0, 2, 5, 6]]).all()
    assert np.isfinite(r[7:]).all()
    np.testing.assert_allclose(r[7:9], [0.05, 80.0], rtol=1e-6)
    assert frames[0].scan.points_laser().shape == (r.size - 7, 2)


def test_range_cleaning_paths_agree():
    """The compiled pass (float32 messages) and the numpy expression (anything else) give the same ranges."""
    from trackstamp.io.rosbag import _make_scan
    raw = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 500.0, 0.02, -1.0, 0.05, 80.0, 3.0, 0.006], dtype=np.float32)
    out = []
    for rmin, rmax in ((0.05, 80.0), (0.0, np.inf), (0.05, np.inf)):
        a = _make_scan(1.0, "l", -1.0, 0.1, raw, rmin, rmax, Path("x"), "/scan", 0).ranges_m
        b = _make_scan(1.0, "l", -1.0, 0.1, raw.tolist(), rmin, rmax, Path("x"), "/scan", 0).ranges_m
        np.testing.assert_array_equal(a, b)
        out.append(a)
    assert np.isposinf(out[0][[1, 3, 4, 5]]).all() and np.isnan(out[0][[0, 2, 6, 7, 11]]).all()
    assert np.isfinite(out[1][[5, 6, 11]]).all() and np.isnan(out[1][[0, 2, 7]]).all()  # no range_min


def test_scans_without_pose_source_have_no_pose(tmp_path):
    msgs = [m for m in standard_messages(n_scans=5, images=None) if m[0] != "/odom"]
    cal, frames = _frames(write_ros2(tmp_path / "log", msgs))
    assert len(frames) == 5 and all(f.odom_T_base is None for f in frames)


@pytest.mark.parametrize("stamps, word", [([0.1, 0.2, 0.15, 0.3], "backwards"), ([0.1, 0.2, 0.2, 0.3], "repeated")])
def test_scan_stamps_going_backwards_or_repeated(tmp_path, stamps, word):
    path = write_ros2(tmp_path / "log", standard_messages(n_scans=4, images=None, scan_stamps=stamps))
    with pytest.raises(InputError, match=word) as e:
        _frames(path)
    assert "topic /scan" in str(e.value) and "message 2" in str(e.value) and str(path) in str(e.value)


def test_non_finite_pose(tmp_path):
    def pose(k, t):
        return (np.nan if k == 9 else 2 * t, 0.0, 0.0)

    path = write_ros2(tmp_path / "log", standard_messages(n_scans=5, images=None, pose_fn=pose))
    with pytest.raises(InputError, match="non-finite pose") as e:
        _frames(path)
    assert "topic /odom" in str(e.value) and "message 9" in str(e.value)


def test_missing_laser_topic_names_the_alternatives(tmp_path):
    path = write_ros2(tmp_path / "log", standard_messages(n_scans=3, images=None))
    with pytest.raises(InputError, match="LaserScan topics here: /scan"):
        _frames(path, scan="/front_scan")


def test_laser_topic_of_wrong_type(tmp_path):
    path = write_ros2(tmp_path / "log", standard_messages(n_scans=3, images=None))
    with pytest.raises(InputError, match="type nav_msgs/msg/Odometry"):
        _frames(path, scan="/odom")


def test_not_a_log(tmp_path):
    (tmp_path / "text.bag").write_text("hello, I am not a bag\n")
    (tmp_path / "folder").mkdir()
    with pytest.raises(InputError, match="not a ROS 1 bag"):
        _frames(tmp_path / "text.bag")
    with pytest.raises(InputError, match="not a ROS 2 bag"):
        _frames(tmp_path / "folder")
    with pytest.raises(InputError, match="not found"):
        _frames(tmp_path / "nothing_here")


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_truncated_log(tmp_path, kind):
    msgs = standard_messages(n_scans=30)
    if kind == "ros1":
        path = write_ros1(tmp_path / "log.bag", msgs)
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    else:
        bag = write_ros2(tmp_path / "log", msgs)
        mcap = next(bag.glob("*.mcap"))
        data = mcap.read_bytes()
        mcap.write_bytes(data[: len(data) // 2])
        path = bag
    with pytest.raises(InputError) as e:
        _frames(path)
    assert str(path) in str(e.value)


def test_corrupt_log_bytes(tmp_path):
    path = write_ros1(tmp_path / "log.bag", standard_messages(n_scans=30))
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(3)
    idx = rng.integers(4096, len(data) - 4096, 400)
    data[idx[0]:idx[0] + 2000] = rng.integers(0, 256, 2000, dtype=np.uint8).tobytes()
    path.write_bytes(bytes(data))
    with pytest.raises(InputError):
        _frames(path)


def test_pose_interpolation_takes_shortest_arc():
    interp = PoseInterpolator(max_gap_s=1.0)
    interp.add(0.0, Pose2D(0.0, 0.0, np.pi - 0.1))
    interp.add(1.0, Pose2D(1.0, 2.0, -np.pi + 0.1))
    p = interp.at(0.5)
    assert p.x_m == pytest.approx(0.5) and p.y_m == pytest.approx(1.0)
    assert abs(abs(p.yaw_rad) - np.pi) < 1e-9
    assert interp.at(3.0) is None  # too far past the last sample


def test_stream_holds_few_scans_in_memory(tmp_path):
    """The reader releases each scan as soon as the pose stream passes it: not the whole log."""
    path = write_ros2(tmp_path / "log", standard_messages(n_scans=200, images=None))
    with open_log(path) as lg:
        gen = lg.frames()
        first = next(gen)
        frame_locals = gen.gi_frame.f_locals
        assert first.index == 0
        assert len(frame_locals["pending"]) <= 2
        for _ in range(100):
            next(gen)
        assert len(frame_locals["pending"]) <= 2


def test_real_logs_read(shared_data):
    bags = sorted((shared_data / "real").glob("*/*.bag"))
    assert len(bags) >= 9
    for bag in bags:
        with AnyReader([bag]) as reader:
            topic_types = {c.topic: c.msgtype for c in reader.connections}
        scan = "/scan" if "/scan" in topic_types else sorted(
            t for t, m in topic_types.items() if m == "sensor_msgs/msg/LaserScan")[0]
        pose = "/ego_pose" if "/ego_pose" in topic_types else "/odom"
        _, frames = _frames(bag, scan=scan, pose=pose)
        assert len(frames) > 50 or "positive" in bag.name
        assert all(f.scan.n_beams >= 180 for f in frames)
        if pose == "/ego_pose":
            assert all(f.odom_T_base is not None for f in frames)
        else:
            assert all(f.odom_T_base is None for f in frames)


def test_datmo_laser_mount_from_tf_static(shared_data):
    cal, _ = _frames(shared_data / "real" / "datmo" / "two_robots.bag")
    assert cal.laser_mount_known
    np.testing.assert_allclose(cal.base_T_laser.matrix[:3, 3], [-0.1385, 0, 0])


def test_leg_tracker_several_lasers(shared_data):
    bag = shared_data / "real" / "leg_tracker" / "negative_2.bag"
    counts = {}
    for topic in ("/left_scan", "/rear_scan", "/right_scan"):
        _, frames = _frames(bag, scan=topic)
        counts[topic] = len(frames)
    assert counts == {"/left_scan": 435, "/rear_scan": 435, "/right_scan": 434}


def test_pose_from_tf_odom_to_base_link(tmp_path):
    """Without /odom, the ego pose comes from TF odom->base_link on /tf (other frames ignored)."""
    from tests.io.bags import tf_msg

    msgs = [m for m in standard_messages(n_scans=10, images=None) if m[0] != "/odom"]
    for k in range(40):
        t = 0.001 + k * 0.025
        yaw = 0.1 * t
        msgs.append(("/tf", "tf2_msgs/msg/TFMessage", t,
                     tf_msg(t, "odom", "base_link", (3.0 * t, 1.0, 0.0), (0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)))))
        msgs.append(("/tf", "tf2_msgs/msg/TFMessage", t, tf_msg(t, "map", "odom", (50.0, 50.0, 0.0))))
    msgs.sort(key=lambda m: m[2])
    _, frames = _frames(write_ros2(tmp_path / "log", msgs))
    stamps = np.array([f.stamp_s for f in frames])
    np.testing.assert_allclose([f.odom_T_base.x_m for f in frames], 3.0 * stamps, atol=1e-6)
    np.testing.assert_allclose([f.odom_T_base.y_m for f in frames], 1.0, atol=1e-9)
    np.testing.assert_allclose([f.odom_T_base.yaw_rad for f in frames], 0.1 * stamps, atol=1e-6)


@pytest.mark.parametrize("frame", ["l", "la", "las", "lase", "laser", "base_laser_link", ""])
def test_hand_cdr_decoding_equals_rosbags(frame):
    """The reader's hand decoders of LaserScan and Odometry give what rosbags' deserialiser
    gives, for every string padding (frame ids of 1-15 bytes), with intensities present; a
    truncated payload is left to rosbags (None)."""
    from tests.io.bags import TS, T, laser_msg, odom_msg
    from trackstamp.io.rosbag import _laser_scan, _laser_scan_cdr, _odometry_cdr, _poses_from

    rng = np.random.default_rng(5)
    ranges = rng.uniform(0.01, 90.0, 181).astype(np.float32)
    ranges[::7] = np.nan
    msg = laser_msg(12.345678901, ranges, frame=frame)
    msg = T["sensor_msgs/msg/LaserScan"](**{**{k: getattr(msg, k) for k in msg.__dataclass_fields__},
                                            "intensities": rng.uniform(0, 1, 181).astype(np.float32)})
    raw = TS.serialize_cdr(msg, msg.__msgtype__)
    ref = _laser_scan(TS.deserialize_cdr(raw, msg.__msgtype__), Path("x"), "/scan", 0)
    got = _laser_scan_cdr(raw, Path("x"), "/scan", 0)
    assert got is not None
    assert (got.stamp_s, got.angle_min_rad, got.angle_increment_rad, got.range_min_m, got.range_max_m,
            got.frame_id) == (ref.stamp_s, ref.angle_min_rad, ref.angle_increment_rad, ref.range_min_m,
                              ref.range_max_m, ref.frame_id)
    np.testing.assert_array_equal(got.ranges_m, ref.ranges_m)
    assert _laser_scan_cdr(raw[:-8], Path("x"), "/scan", 0) is None

    for child in ("b", "base_link", "base_footprint_x"):
        om = odom_msg(3.5, 1.25, -2.5, 0.7)
        om = T["nav_msgs/msg/Odometry"](header=T["std_msgs/msg/Header"](stamp=om.header.stamp, frame_id=frame),
                                        child_frame_id=child, pose=om.pose, twist=om.twist)
        raw = TS.serialize_cdr(om, om.__msgtype__)
        ref = _poses_from(TS.deserialize_cdr(raw, om.__msgtype__), "odometry", "odom", "base_link", Path("x"),
                          "/odom", 0)
        assert _odometry_cdr(raw, Path("x"), "/odom", 0) == ref
        assert _odometry_cdr(raw[:60], Path("x"), "/odom", 0) is None
