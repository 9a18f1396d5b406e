"""Tiny logs written for tests: standard messages, with knobs to break the contract."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


def _time(t_s: float):
    sec = int(np.floor(t_s))
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t_s - sec) * 1e9)))


def _header(t_s: float, frame: str):
    return T["std_msgs/msg/Header"](stamp=_time(t_s), frame_id=frame)


def _quat(yaw: float):
    return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))


def laser_msg(t_s: float, ranges: np.ndarray, frame: str = "laser"):
    n = len(ranges)
    return T["sensor_msgs/msg/LaserScan"](
        header=_header(t_s, frame), angle_min=float(-np.pi / 2), angle_max=float(np.pi / 2),
        angle_increment=float(np.pi / (n - 1)), time_increment=0.0, scan_time=0.0267,
        range_min=0.05, range_max=80.0, ranges=np.asarray(ranges, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32))


def odom_msg(t_s: float, x: float, y: float, yaw: float):
    Pose, Point = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"]
    pwc = T["geometry_msgs/msg/PoseWithCovariance"](pose=Pose(position=Point(x=x, y=y, z=0.0), orientation=_quat(yaw)),
                                                      covariance=np.zeros(36))
    V3 = T["geometry_msgs/msg/Vector3"]
    twc = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0)),
        covariance=np.zeros(36))
    return T["nav_msgs/msg/Odometry"](header=_header(t_s, "odom"), child_frame_id="base_link", pose=pwc, twist=twc)


def tf_msg(t_s: float, parent: str, child: str, xyz: tuple[float, float, float], q_xyzw=(0.0, 0.0, 0.0, 1.0)):
    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    tr = T["geometry_msgs/msg/TransformStamped"](
        header=_header(t_s, parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](translation=V3(x=xyz[0], y=xyz[1], z=xyz[2]),
                                                    rotation=Q(x=q_xyzw[0], y=q_xyzw[1], z=q_xyzw[2], w=q_xyzw[3])))
    return T["tf2_msgs/msg/TFMessage"](transforms=[tr])


def jpeg_msg(t_s: float, rgb: np.ndarray, fmt: str = "jpeg"):
    ext = ".png" if fmt == "png" else ".jpg"
    ok, buf = cv2.imencode(ext, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return T["sensor_msgs/msg/CompressedImage"](header=_header(t_s, "camera_optical"), format=fmt,
                                                 data=np.frombuffer(buf.tobytes(), dtype=np.uint8))


def raw_image_msg(t_s: float, rgb: np.ndarray, encoding: str = "rgb8"):
    if encoding == "bgr8":
        data = rgb[:, :, ::-1]
    elif encoding == "mono8":
        data = rgb[:, :, :1]
    else:
        data = rgb
    h, w = rgb.shape[:2]
    ch = data.shape[2]
    return T["sensor_msgs/msg/Image"](header=_header(t_s, "camera_optical"), height=h, width=w, encoding=encoding,
                                       is_bigendian=0, step=w * ch,
                                       data=np.ascontiguousarray(data).reshape(-1).astype(np.uint8))


def camera_info_msg(t_s: float, w: int, h: int, f: float):
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    k = np.array([f, 0, w / 2, 0, f, h / 2, 0, 0, 1], dtype=np.float64)
    return T["sensor_msgs/msg/CameraInfo"](
        header=_header(t_s, "camera_optical"), height=h, width=w, distortion_model="plumb_bob",
        d=np.zeros(5), k=k, r=np.eye(3).ravel(), p=np.concatenate([k.reshape(3, 3), np.zeros((3, 1))], 1).ravel(),
        binning_x=0, binning_y=0, roi=roi)


def standard_messages(n_scans: int = 20, *, rate_hz: float = 10.0, n_beams: int = 181,
                      images: str | None = "jpeg", ranges_fn=None, pose_fn=None, scan_stamps=None):
    """(topic, msgtype, t_s, message) in time order: a vehicle driving at 2 m/s past a wall."""
    msgs = [("/tf_static", "tf2_msgs/msg/TFMessage", 0.0, tf_msg(0.0, "base_link", "laser", (1.5, 0.0, 0.7))),
            ("/tf_static", "tf2_msgs/msg/TFMessage", 0.0,
             tf_msg(0.0, "base_link", "camera_optical", (1.4, 0.3, 1.2), (-0.5, 0.5, -0.5, 0.5)))]
    if images:
        msgs.append(("/camera/camera_info", "sensor_msgs/msg/CameraInfo", 0.0, camera_info_msg(0.0, 64, 48, 50.0)))
    rng = np.random.default_rng(7)
    dt = 1.0 / rate_hz
    for k in range(4 * n_scans):
        t = 0.001 + k * dt / 4
        x, y, yaw = (2.0 * t, 0.0, 0.0) if pose_fn is None else pose_fn(k, t)
        msgs.append(("/odom", "nav_msgs/msg/Odometry", t, odom_msg(t, x, y, yaw)))
    for k in range(n_scans):
        t = (k + 1) * dt if scan_stamps is None else scan_stamps[k]
        r = np.full(n_beams, 10.0) + rng.normal(0, 0.01, n_beams)
        if ranges_fn is not None:
            r = ranges_fn(k, r)
        msgs.append(("/scan", "sensor_msgs/msg/LaserScan", (k + 1) * dt, laser_msg(t, r)))
        if images and k % 2 == 0:
            img = np.zeros((48, 64, 3), np.uint8)
            img[:, :, 0] = 40 * (k % 6)
            img[10:30, 20:40] = (200, 30, 30)
            if images in ("jpeg", "png"):
                m = jpeg_msg((k + 1) * dt, img, images)
                typ = "sensor_msgs/msg/CompressedImage"
            else:
                m = raw_image_msg((k + 1) * dt, img, images)
                typ = "sensor_msgs/msg/Image"
            msgs.append(("/camera/image/compressed" if typ.endswith("CompressedImage") else "/camera/image",
                         typ, (k + 1) * dt, m))
    msgs.sort(key=lambda m: m[2])
    return msgs


def write_ros2(path: Path, messages, storage: str = "mcap") -> Path:
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Ros2Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, typ, t_s, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS)
            w.write(conns[topic], int(t_s * 1e9) + 1, TS.serialize_cdr(msg, typ))
    return path


def write_ros1(path: Path, messages) -> Path:
    with Ros1Writer(path) as w:
        conns = {}
        for topic, typ, t_s, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS)
            w.write(conns[topic], int(t_s * 1e9) + 1, TS.serialize_ros1(msg, typ))
    return path
