"""Write the simulated log as a ROS 2 bag (MCAP storage) with standard messages (Contract 1).

Uses rosbags' Writer and a ROS 2 Humble typestore; nothing here reads the clock, so the same
messages give byte-identical files.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from trackstamp.records import CameraModel, Pose2D, Transform3D

SCAN_TOPIC = "/scan"
ODOM_TOPIC = "/odom"
TF_STATIC_TOPIC = "/tf_static"
IMAGE_TOPIC = "/camera/image/compressed"
CAMERA_INFO_TOPIC = "/camera/camera_info"


def laserscan_cdr(sec: int, nanosec: int, frame_id: str, angle_min: float, angle_max: float,
                  angle_increment: float, time_increment: float, scan_time: float, range_min: float,
                  range_max: float, ranges: np.ndarray) -> bytes:
    """sensor_msgs/msg/LaserScan in little-endian CDR, byte for byte what rosbags'
    ``serialize_cdr`` makes (checked in the tests), ten times faster: the scan is the
    simulator's most frequent message. Every field is 4-byte aligned, so the only padding
    follows the frame id string; ``intensities`` is empty."""
    fid = frame_id.encode() + b"\x00"
    body = struct.pack("<iII", sec, nanosec, len(fid)) + fid
    body += b"\x00" * ((-len(body)) % 4)
    body += struct.pack("<7fI", angle_min, angle_max, angle_increment, time_increment, scan_time,
                        range_min, range_max, len(ranges))
    return b"\x00\x01\x00\x00" + body + np.ascontiguousarray(ranges, dtype="<f4").tobytes() + struct.pack("<I", 0)


def _cdr_string(buf: bytearray, text: str) -> None:
    """Append a CDR string (uint32 length with the terminating NUL, bytes, NUL), 4-aligned."""
    buf.extend(b"\x00" * ((-len(buf)) % 4))
    raw = text.encode() + b"\x00"
    buf.extend(struct.pack("<I", len(raw)))
    buf.extend(raw)


def odometry_cdr(sec: int, nanosec: int, frame_id: str, child_frame_id: str, position, orientation_xyzw,
                 pose_cov: np.ndarray, linear, angular, twist_cov: np.ndarray) -> bytes:
    """nav_msgs/msg/Odometry in little-endian CDR, byte for byte rosbags' ``serialize_cdr``
    (checked in the tests); float64 fields are 8-aligned from the start of the payload."""
    buf = bytearray(struct.pack("<iI", sec, nanosec))
    _cdr_string(buf, frame_id)
    _cdr_string(buf, child_frame_id)
    buf.extend(b"\x00" * ((-len(buf)) % 8))
    buf.extend(struct.pack("<7d", *position, *orientation_xyzw))
    buf.extend(np.ascontiguousarray(pose_cov, dtype="<f8").tobytes())
    buf.extend(struct.pack("<6d", *linear, *angular))
    buf.extend(np.ascontiguousarray(twist_cov, dtype="<f8").tobytes())
    return b"\x00\x01\x00\x00" + bytes(buf)


class BagWriter:
    """A context manager writing the five topics; stamps are integer nanoseconds."""

    def __init__(self, path: Path, camera: bool) -> None:
        self.path = Path(path)
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.T = self.ts.types
        self.camera = camera
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.counts: dict[str, int] = {}

    def __enter__(self) -> BagWriter:
        self.writer.open()
        add = self.writer.add_connection
        ts = self.ts
        self.c_scan = add(SCAN_TOPIC, "sensor_msgs/msg/LaserScan", typestore=ts)
        self.c_odom = add(ODOM_TOPIC, "nav_msgs/msg/Odometry", typestore=ts)
        self.c_tf = add(TF_STATIC_TOPIC, "tf2_msgs/msg/TFMessage", typestore=ts)
        if self.camera:
            self.c_img = add(IMAGE_TOPIC, "sensor_msgs/msg/CompressedImage", typestore=ts)
            self.c_info = add(CAMERA_INFO_TOPIC, "sensor_msgs/msg/CameraInfo", typestore=ts)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.writer.close()
        else:
            self.writer.abort() if hasattr(self.writer, "abort") else None

    # ----------------------------------------------------------------------------- helpers
    def _header(self, stamp_ns: int, frame_id: str):
        T = self.T
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 1_000_000_000),
                                                  nanosec=int(stamp_ns % 1_000_000_000)),
            frame_id=frame_id)

    def _write(self, conn, stamp_ns: int, msg, topic: str) -> None:
        self.writer.write(conn, int(stamp_ns), self.ts.serialize_cdr(msg, msg.__msgtype__))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _transform(self, stamp_ns: int, parent: str, child: str, tf: Transform3D):
        T = self.T
        t, q = tf.as_translation_quaternion()
        return T["geometry_msgs/msg/TransformStamped"](
            header=self._header(stamp_ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=float(t[0]), y=float(t[1]), z=float(t[2])),
                rotation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                          w=float(q[3]))))

    # ----------------------------------------------------------------------------- messages
    def write_tf_static(self, stamp_ns: int, base_T_laser: Transform3D, base_T_camera: Transform3D | None,
                        base_frame: str = "base_link") -> None:
        tfs = [self._transform(stamp_ns, base_frame, "laser", base_T_laser)]
        if base_T_camera is not None:
            tfs.append(self._transform(stamp_ns, base_frame, "camera_optical", base_T_camera))
        self._write(self.c_tf, stamp_ns, self.T["tf2_msgs/msg/TFMessage"](transforms=tfs), TF_STATIC_TOPIC)

    def write_scan(self, stamp_ns: int, ranges_m: np.ndarray, angle_min: float, angle_inc: float,
                   scan_time_s: float, range_min: float, range_max: float) -> None:
        n = len(ranges_m)
        data = laserscan_cdr(int(stamp_ns // 1_000_000_000), int(stamp_ns % 1_000_000_000), "laser",
                             angle_min, angle_min + angle_inc * (n - 1), angle_inc, 0.0, scan_time_s,
                             range_min, range_max, np.asarray(ranges_m, dtype=np.float32))
        self.writer.write(self.c_scan, int(stamp_ns), data)
        self.counts[SCAN_TOPIC] = self.counts.get(SCAN_TOPIC, 0) + 1

    def write_odom(self, stamp_ns: int, pose: Pose2D, v_mps: float, w_radps: float,
                   pose_var: tuple[float, float, float], twist_var: tuple[float, float]) -> None:
        cov = np.zeros(36)
        cov[0], cov[7], cov[35] = pose_var
        cov[14] = cov[21] = cov[28] = 1e-6
        tcov = np.zeros(36)
        tcov[0], tcov[35] = twist_var
        tcov[7] = tcov[14] = tcov[21] = tcov[28] = 1e-6
        data = odometry_cdr(int(stamp_ns // 1_000_000_000), int(stamp_ns % 1_000_000_000), "odom", "base_link",
                            (float(pose.x_m), float(pose.y_m), 0.0),
                            (0.0, 0.0, float(np.sin(pose.yaw_rad / 2)), float(np.cos(pose.yaw_rad / 2))), cov,
                            (float(v_mps), 0.0, 0.0), (0.0, 0.0, float(w_radps)), tcov)
        self.writer.write(self.c_odom, int(stamp_ns), data)
        self.counts[ODOM_TOPIC] = self.counts.get(ODOM_TOPIC, 0) + 1

    def write_image(self, stamp_ns: int, jpeg: bytes, frame_id: str = "camera_optical") -> None:
        msg = self.T["sensor_msgs/msg/CompressedImage"](
            header=self._header(stamp_ns, frame_id), format="jpeg",
            data=np.frombuffer(jpeg, dtype=np.uint8))
        self._write(self.c_img, stamp_ns, msg, IMAGE_TOPIC)

    def write_camera_info(self, stamp_ns: int, cam: CameraModel) -> None:
        T = self.T
        k = cam.K_px
        p = np.zeros((3, 4))
        p[:, :3] = k
        d = np.zeros(5)
        d[: min(5, len(cam.D))] = cam.D[:5]
        msg = T["sensor_msgs/msg/CameraInfo"](
            header=self._header(stamp_ns, cam.frame_id), height=int(cam.height_px), width=int(cam.width_px),
            distortion_model=cam.distortion_model, d=d, k=k.ravel().astype(np.float64),
            r=np.eye(3).ravel(), p=p.ravel(), binning_x=0, binning_y=0,
            roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
        self._write(self.c_info, stamp_ns, msg, CAMERA_INFO_TOPIC)
