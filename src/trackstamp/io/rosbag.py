"""Reading robot logs (Contract 1) on ``rosbags.highlevel.AnyReader``, as a stream of Frames.

ROS 1 bags, ROS 2 bags (MCAP or SQLite storage) and single ``.mcap`` files. Messages are read
once, in log order; a scan is held back only until a pose at or after its stamp has arrived,
so memory stays bounded whatever the log's length. Every contract violation raises
``InputError`` naming the file, the topic and the message index.

The two messages of every scan, ``sensor_msgs/msg/LaserScan`` and ``nav_msgs/msg/Odometry``,
are decoded by hand in ROS 2 logs (little-endian CDR, the mirror of the simulator's writer):
rosbags' generic deserialiser builds a nested message object per message and took about
13 µs per scan and 15 µs per odometry message, a tenth of the whole front end's budget; the
hand decoder reads only the fields used, in about 2 µs. Anything else (ROS 1, big-endian or
XCDR encapsulation, a payload too short for its declared lengths) goes through rosbags, so
corrupt messages still raise the same errors; the decoded values are the same either way
(compared on the simulated logs and in the tests). The ranges are cleaned (beyond range_max or
exactly 0 -> +inf, a no-return; NaN, -inf, negative or below range_min -> NaN, no measurement:
``LaserScan``) in one compiled pass (``_clean_ranges``) instead of six numpy calls. Session 24
(helper NEG14): those below range_min were +inf too, but a Hokuyo's error codes (6-15 mm on
leg_tracker's ``negative_2.bag``, 5-6 % of its beams, against 13-21 % at 0, its no-return) mark
a beam that measured nothing, so the motion detector took a surface that returned only part of
the time for one that moved (see ``perception/motion.py``).
Session 14 (helper SPEEDO): the scan record is made without ``LaserScan``'s checks where the
decoder made them already (``LaserScan.trusted``), frames without their frozen ``__init__``,
pose samples as named tuples and ``PoseInterpolator.at`` in one pass: ``frames()`` alone on the
bench's crowded log 31.5 -> 22 us a scan (loaded machine), the same frames
(``tests/perception/test_speedo_exact.py``).
"""

from __future__ import annotations

import logging
import math
import struct
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from trackstamp.config import ReaderConfig
from trackstamp.errors import InputError
from trackstamp.io.images import COMPRESSED_FORMATS, RAW_ENCODINGS, compressed_format
from trackstamp.io.logsource import open_any_reader
from trackstamp.io.tf import TransformTree
from trackstamp.records import (
    Calibration,
    CameraImage,
    CameraModel,
    Frame,
    LaserScan,
    Pose2D,
    Transform3D,
)

log = logging.getLogger(__name__)

LASER_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
TF_TYPE = "tf2_msgs/msg/TFMessage"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPE = "sensor_msgs/msg/Image"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"


def stamp_to_s(stamp: object) -> float:
    """A ``builtin_interfaces/Time`` (sec, nanosec) as float seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def frame_name(frame_id: str) -> str:
    return frame_id.lstrip("/")


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@dataclass(frozen=True)
class TopicRoles:
    """Which connections of the log fill which role of Contract 1 (None: absent)."""

    laser: object
    pose: object | None
    pose_kind: str  # "odometry" | "pose" | "tf" | "none"
    tf: object | None
    tf_static: list
    image: object | None
    camera_info: object | None


def _wrap(angle_rad: float) -> float:
    """``records.wrap_angle`` of one float (the same value: Python's float ``%`` is numpy's),
    without the numpy scalar round trip."""
    return (float(angle_rad) + math.pi) % (2.0 * math.pi) - math.pi


class _PoseSample(NamedTuple):
    """One pose sample (a named tuple: made twice a scan, ~0.4 us fewer than a frozen dataclass)."""

    stamp_s: float
    pose: Pose2D


class PoseInterpolator:
    """Linear interpolation of (x, y) and shortest-arc yaw between pose samples."""

    def __init__(self, max_gap_s: float) -> None:
        self.max_gap_s = max_gap_s
        self._samples: deque[_PoseSample] = deque()

    def add(self, stamp_s: float, pose: Pose2D) -> None:
        if self._samples and stamp_s == self._samples[-1].stamp_s:
            self._samples[-1] = _PoseSample(stamp_s, pose)
            return
        self._samples.append(_PoseSample(stamp_s, pose))

    @property
    def latest_s(self) -> float:
        return self._samples[-1].stamp_s if self._samples else -math.inf

    def covers(self, stamp_s: float) -> bool:
        return bool(self._samples) and self._samples[-1].stamp_s >= stamp_s

    def at(self, stamp_s: float) -> Pose2D | None:
        """The pose at ``stamp_s``; None when the nearest samples are farther than max_gap_s."""
        s = self._samples
        if not s:
            return None
        while len(s) >= 3 and s[1].stamp_s <= stamp_s:
            s.popleft()
        if stamp_s <= s[0].stamp_s:
            return s[0].pose if s[0].stamp_s - stamp_s <= self.max_gap_s else None
        # after: the first sample at or after stamp_s; before: the last one at or before it, in the
        # run from the start up to the first sample after it (one pass for both)
        after = None
        before = s[0]
        scanning = True
        for b in s:
            t = b.stamp_s
            if after is None and t >= stamp_s:
                after = b
            if scanning:
                if t <= stamp_s:
                    before = b
                else:
                    scanning = False
            if after is not None and not scanning:
                break
        if after is None:
            # Past the last sample: extrapolate at constant velocity over a short gap.
            if stamp_s - before.stamp_s > self.max_gap_s:
                return None
            if len(s) < 2:
                return before.pose
            before, after = s[-2], s[-1]
        elif after.stamp_s - before.stamp_s > 2 * self.max_gap_s:
            return None
        if after.stamp_s == before.stamp_s:
            return after.pose
        a = (stamp_s - before.stamp_s) / (after.stamp_s - before.stamp_s)
        p, q = before.pose, after.pose
        dyaw = _wrap(q.yaw_rad - p.yaw_rad)
        return Pose2D(p.x_m + a * (q.x_m - p.x_m), p.y_m + a * (q.y_m - p.y_m), _wrap(p.yaw_rad + a * dyaw))


class LogReader:
    """A log opened for reading. Use as a context manager; ``frames()`` streams Frames."""

    def __init__(self, path: Path | str, config: ReaderConfig | None = None) -> None:
        self.path = Path(path)
        self.config = config or ReaderConfig()
        self._reader = None
        self.roles: TopicRoles | None = None
        self.calibration: Calibration | None = None

    # -- opening -------------------------------------------------------------------------
    def __enter__(self) -> LogReader:
        self._reader = open_any_reader(self.path)
        try:
            self.roles = self._resolve_roles()
            self.calibration = self._read_calibration()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._reader is not None:
            try:
                self._reader.close()
            finally:
                self._reader = None

    @property
    def reader(self):
        if self._reader is None:
            raise RuntimeError("LogReader used outside its context")
        return self._reader

    def connections_on(self, topic: str) -> list:
        return [c for c in self.reader.connections if c.topic == topic]

    def _single(self, topic: str, types: tuple[str, ...], role: str, required: bool):
        conns = self.connections_on(topic)
        if not conns:
            if required:
                lasers = sorted({c.topic for c in self.reader.connections if c.msgtype == LASER_TYPE})
                hint = f"; LaserScan topics here: {', '.join(lasers)} (choose one with --scan-topic)" if lasers else \
                    "; the log has no sensor_msgs/msg/LaserScan topic"
                raise InputError(f"no {role} topic{hint}", path=self.path, topic=topic)
            return None
        bad = [c for c in conns if c.msgtype not in types]
        if bad:
            raise InputError(f"{role} topic has type {bad[0].msgtype}, expected {' or '.join(types)}",
                             path=self.path, topic=topic)
        return conns[0]

    def _resolve_roles(self) -> TopicRoles:
        t = self.config.topics
        laser = self._single(t.scan, (LASER_TYPE,), "laser", required=True)
        pose = self._single(t.pose, (ODOM_TYPE, POSE_TYPE), "ego pose", required=False)
        tf = self._single(t.tf, (TF_TYPE,), "tf", required=False)
        tf_static = [c for c in self.connections_on(t.tf_static) if c.msgtype == TF_TYPE]
        pose_kind = "none"
        if pose is not None:
            pose_kind = "odometry" if pose.msgtype == ODOM_TYPE else "pose"
        elif tf is not None:
            pose_kind = "tf"
        image = None
        if self.config.decode_images:
            image = self._single(t.image, (COMPRESSED_TYPE, IMAGE_TYPE), "image", required=False)
            if image is None:
                image = self._single(t.image_raw, (COMPRESSED_TYPE, IMAGE_TYPE), "image", required=False)
        info = self._single(t.camera_info, (CAMERA_INFO_TYPE,), "camera info", required=False)
        return TopicRoles(laser, pose, pose_kind, tf, tf_static, image, info)

    def _read_calibration(self) -> Calibration:
        roles = self.roles
        tree = TransformTree()
        for conn in roles.tf_static:
            for i, (_, _, raw) in enumerate(self.reader.messages(connections=[conn])):
                msg = self._deserialize(raw, conn, i)
                for tr in msg.transforms:
                    tree.add(frame_name(tr.header.frame_id), frame_name(tr.child_frame_id),
                             _transform_from_msg(tr.transform, self.path, conn.topic, i))
        laser_frame = self._first_frame_id(roles.laser) or "laser"
        base = self.config.topics.base_frame
        base_T_laser = tree.lookup(base, laser_frame)
        camera = None
        base_T_camera = None
        if roles.camera_info is not None:
            for i, (_, _, raw) in enumerate(self.reader.messages(connections=[roles.camera_info])):
                camera = _camera_model(self._deserialize(raw, roles.camera_info, i), self.path,
                                       roles.camera_info.topic, i)
                break
            if camera is not None:
                base_T_camera = tree.lookup(base, camera.frame_id) or tree.lookup(
                    base, self.config.topics.camera_frame)
        return Calibration(
            base_T_laser=base_T_laser or Transform3D.identity(),
            base_T_camera=base_T_camera,
            camera=camera,
            laser_mount_known=base_T_laser is not None,
        )

    def _first_frame_id(self, conn) -> str | None:
        for i, (_, _, raw) in enumerate(self.reader.messages(connections=[conn])):
            return frame_name(self._deserialize(raw, conn, i).header.frame_id)
        return None

    def _deserialize(self, raw: bytes, conn, index: int):
        try:
            return self.reader.deserialize(raw, conn.msgtype)
        except Exception as e:  # rosbags raises assorted errors for corrupt payloads
            raise InputError(f"cannot decode {conn.msgtype} ({type(e).__name__})",
                             path=self.path, topic=conn.topic, index=index) from None

    # -- streaming -----------------------------------------------------------------------
    @property
    def has_pose(self) -> bool:
        return self.roles is not None and self.roles.pose_kind != "none"

    def frames(self) -> Iterator[Frame]:
        """Frames in scan-stamp order; see the module docstring for the buffering rule."""
        roles = self.roles
        conns = [roles.laser]
        if roles.pose is not None:
            conns.append(roles.pose)
        elif roles.tf is not None:
            conns.append(roles.tf)
        if roles.image is not None:
            conns.append(roles.image)
        poses = PoseInterpolator(self.config.pose_max_gap_s)
        pending: deque[tuple[int, LaserScan, float]] = deque()
        images: deque[CameraImage] = deque()
        counters = {id(c): 0 for c in conns}
        last_scan_s = -math.inf
        last_pose_s = -math.inf
        tf_pose_seen = False
        t = self.config.topics
        cdr = bool(getattr(self.reader, "is2", False))  # ROS 2 payloads are CDR: hand decoding allowed

        has_pose = self.has_pose
        max_gap_s = self.config.pose_max_gap_s
        new = object.__new__

        def emit(index: int, scan: LaserScan) -> Frame:
            image = None
            while images and images[0].stamp_s <= scan.stamp_s:
                image = images.popleft()
            frame = new(Frame)  # Frame(...) without its frozen __init__ (it checks nothing)
            frame.__dict__.update(index=index, scan=scan, odom_T_base=poses.at(scan.stamp_s) if has_pose else None,
                                  image=image)
            return frame

        messages = self.reader.messages(connections=conns)
        while True:
            try:
                item = next(messages)
            except StopIteration:
                break
            except Exception as e:
                raise InputError(f"log is truncated or corrupt ({type(e).__name__}: {e})",
                                 path=self.path) from None
            conn, log_time_ns, raw = item
            i = counters[id(conn)]
            counters[id(conn)] = i + 1
            log_s = log_time_ns * 1e-9
            fast = None
            if cdr and conn is roles.laser:
                fast = _laser_scan_cdr(raw, self.path, conn.topic, i)
            elif cdr and conn is roles.pose and roles.pose_kind == "odometry":
                fast = _odometry_cdr(raw, self.path, conn.topic, i)
            msg = self._deserialize(raw, conn, i) if fast is None else None
            if conn is roles.laser:
                scan = fast if fast is not None else _laser_scan(msg, self.path, conn.topic, i)
                if scan.stamp_s <= last_scan_s:
                    what = "repeated" if scan.stamp_s == last_scan_s else "going backwards"
                    raise InputError(f"scan stamp {what} ({scan.stamp_s:.6f} s after {last_scan_s:.6f} s)",
                                     path=self.path, topic=conn.topic, index=i)
                last_scan_s = scan.stamp_s
                pending.append((i, scan, log_s))
            elif conn is roles.image:
                img = _camera_image(msg, conn, self.path, i)
                if img is not None:
                    images.append(img)
            else:
                for stamp_s, pose in (fast if fast is not None else
                                      _poses_from(msg, roles.pose_kind, t.odom_frame, t.base_frame,
                                                  self.path, conn.topic, i)):
                    if stamp_s < last_pose_s:
                        raise InputError(f"pose stamp going backwards ({stamp_s:.6f} s after "
                                         f"{last_pose_s:.6f} s)", path=self.path, topic=conn.topic, index=i)
                    last_pose_s = stamp_s
                    tf_pose_seen = True
                    poses.add(stamp_s, pose)
            # Release scans the pose stream has caught up with (or given up on).
            while pending:
                idx, scan, scan_log_s = pending[0]
                if has_pose and not poses.covers(scan.stamp_s) and log_s - scan_log_s <= max_gap_s:
                    break
                pending.popleft()
                yield emit(idx, scan)
        while pending:
            idx, scan, _ = pending.popleft()
            yield emit(idx, scan)
        if roles.pose_kind == "tf" and not tf_pose_seen:
            log.warning("%s: no %s->%s transform on %s: poses unavailable", self.path,
                        t.odom_frame, t.base_frame, t.tf)


def open_log(path: Path | str, config: ReaderConfig | None = None) -> LogReader:
    """Open a log (see LogReader); use ``with open_log(p) as log: for f in log.frames(): ...``."""
    return LogReader(path, config)


# -- message conversion ------------------------------------------------------------------------
def _laser_scan(msg, path: Path, topic: str, index: int) -> LaserScan:
    return _make_scan(stamp_to_s(msg.header.stamp), msg.header.frame_id, msg.angle_min, msg.angle_increment,
                      msg.ranges, msg.range_min, msg.range_max, path, topic, index)


def _cdr_string_end(raw, rel: int) -> tuple[int, int] | None:
    """(start, end) of the CDR string at payload offset ``rel`` (4-aligned first), as offsets
    into ``raw`` without the terminating NUL; None if it does not fit."""
    rel += (-rel) % 4
    if 4 + rel + 4 > len(raw):
        return None
    (n,) = struct.unpack_from("<I", raw, 4 + rel)
    start = 4 + rel + 4
    if n == 0 or start + n > len(raw):
        return None
    return start, start + n - 1


def _cdr_header(raw) -> tuple[float, tuple[int, int]] | None:
    """(stamp s, frame_id byte span) of a std_msgs/Header at the start of little-endian CDR
    ``raw``; None when the payload is not plain CDR_LE or is too short."""
    if len(raw) < 16 or raw[0] != 0 or raw[1] != 1:
        return None
    sec, nanosec = struct.unpack_from("<iI", raw, 4)
    fid = _cdr_string_end(raw, 8)
    if fid is None:
        return None
    return float(sec) + 1e-9 * float(nanosec), fid


def _laser_scan_cdr(raw, path: Path, topic: str, index: int) -> LaserScan | None:
    """A LaserScan decoded from little-endian CDR ``raw`` (see the module docstring); None when
    the payload is not plain CDR_LE or is too short (then rosbags decodes it)."""
    head = _cdr_header(raw)
    if head is None:
        return None
    stamp_s, fid = head
    rel = fid[1] + 1 - 4
    rel += (-rel) % 4
    o = 4 + rel
    if o + 32 > len(raw):
        return None
    ang_min, _, inc, _, _, rmin, rmax, count = struct.unpack_from("<7fI", raw, o)
    end = o + 32 + 4 * count  # then the intensities: a count and its floats must fit too
    if end + 4 > len(raw) or end + 4 + 4 * struct.unpack_from("<I", raw, end)[0] > len(raw):
        return None
    ranges = np.frombuffer(raw, dtype="<f4", count=count, offset=o + 32)
    frame_id = bytes(raw[fid[0]:fid[1]]).decode()
    return _make_scan(stamp_s, frame_id, ang_min, inc, ranges, rmin, rmax,
                      path, topic, index)


def _odometry_cdr(raw, path: Path, topic: str, index: int) -> list[tuple[float, Pose2D]] | None:
    """[(stamp, pose)] of a nav_msgs/Odometry decoded from little-endian CDR ``raw``; None when
    not plain CDR_LE or too short (then rosbags decodes it)."""
    head = _cdr_header(raw)
    if head is None:
        return None
    stamp_s, fid = head
    child = _cdr_string_end(raw, fid[1] + 1 - 4)
    if child is None:
        return None
    rel = child[1] + 1 - 4
    rel += (-rel) % 8
    if 4 + rel + 56 > len(raw):
        return None
    x, y, _, qx, qy, qz, qw = struct.unpack_from("<7d", raw, 4 + rel)
    return [(stamp_s, _pose2d_values(x, y, qx, qy, qz, qw, path, topic, index))]


def _make_scan(stamp: float, frame_id: str, angle_min, angle_increment, ranges_raw, range_min, range_max,
               path: Path, topic: str, index: int) -> LaserScan:
    ang_min, inc = float(angle_min), float(angle_increment)
    if not (math.isfinite(stamp) and math.isfinite(ang_min) and math.isfinite(inc)) or inc == 0:
        raise InputError("scan has non-finite stamp or angles, or zero angle increment",
                         path=path, topic=topic, index=index)
    rmin = float(range_min) if math.isfinite(range_min) else 0.0
    rmax = float(range_max) if math.isfinite(range_max) and range_max > 0 else math.inf
    # good: positive, within [rmin, rmax] (NaN compares False; +inf, kept only when rmax is
    # infinite, is a no-return anyway); the rest +inf. Always a copy: the message's buffer stays
    # untouched. One compiled pass for the float32 arrays of both decoders (the same values as
    # the numpy expression, which serves anything else).
    if isinstance(ranges_raw, np.ndarray) and ranges_raw.dtype == np.float32 and ranges_raw.ndim == 1:
        # the kernel's array is 1-D float64 and the stamp and angles were checked above: the
        # record is made without LaserScan's checks (the same fields)
        return LaserScan.trusted(stamp, ang_min, inc, _clean_ranges(ranges_raw, rmin, rmax), rmin, rmax,
                                 frame_name(frame_id) or "laser")
    ranges = np.array(ranges_raw, dtype=np.float64)
    good = (ranges > 0) & (ranges >= rmin) & (ranges <= rmax)
    no_return = (ranges > rmax) | (ranges == 0)  # never good
    ranges[~good & ~no_return] = np.nan
    ranges[no_return] = np.inf
    return LaserScan(stamp, ang_min, inc, ranges, rmin, rmax, frame_name(frame_id) or "laser")


@njit(cache=True, error_model="numpy")
def _clean_ranges(raw, rmin, rmax):  # pragma: no cover - compiled
    """``raw`` (float32) as float64: a range in (0, rmax] and >= rmin kept; beyond rmax (+inf
    included) or exactly 0 +inf (no return); the rest NaN (no measurement: NaN, -inf, below
    ``rmin``, negative): ``_make_scan``'s numpy expression in one pass."""
    out = np.empty(raw.shape[0])
    for i in range(raw.shape[0]):
        v = np.float64(raw[i])
        if v > 0 and v >= rmin and v <= rmax:
            out[i] = v
        elif v > rmax or v == 0:
            out[i] = np.inf
        else:
            out[i] = np.nan
    return out


def _transform_from_msg(tr, path: Path, topic: str, index: int) -> Transform3D:
    t = (tr.translation.x, tr.translation.y, tr.translation.z)
    q = (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w)
    if not all(math.isfinite(v) for v in (*t, *q)):
        raise InputError("non-finite transform", path=path, topic=topic, index=index)
    try:
        return Transform3D.from_translation_quaternion(t, q)
    except ValueError as e:
        raise InputError(str(e), path=path, topic=topic, index=index) from None


def _pose2d(position, orientation, path: Path, topic: str, index: int) -> Pose2D:
    return _pose2d_values(position.x, position.y, orientation.x, orientation.y, orientation.z, orientation.w,
                          path, topic, index)


def _pose2d_values(x, y, qx, qy, qz, qw, path: Path, topic: str, index: int) -> Pose2D:
    isfinite = math.isfinite
    if not (isfinite(x) and isfinite(y) and isfinite(qx) and isfinite(qy) and isfinite(qz) and isfinite(qw)):
        raise InputError("non-finite pose", path=path, topic=topic, index=index)
    return Pose2D(float(x), float(y), yaw_from_quaternion(qx, qy, qz, qw))


def _poses_from(msg, kind: str, odom_frame: str, base_frame: str, path: Path, topic: str,
                index: int) -> list[tuple[float, Pose2D]]:
    if kind == "odometry":
        return [(stamp_to_s(msg.header.stamp), _pose2d(msg.pose.pose.position, msg.pose.pose.orientation,
                                                        path, topic, index))]
    if kind == "pose":
        return [(stamp_to_s(msg.header.stamp), _pose2d(msg.pose.position, msg.pose.orientation,
                                                        path, topic, index))]
    out = []
    for tr in msg.transforms:
        if frame_name(tr.header.frame_id) == odom_frame and frame_name(tr.child_frame_id) == base_frame:
            out.append((stamp_to_s(tr.header.stamp),
                        _pose2d(tr.transform.translation, tr.transform.rotation, path, topic, index)))
    return out


def _camera_model(msg, path: Path, topic: str, index: int) -> CameraModel:
    try:
        return CameraModel(
            width_px=int(msg.width), height_px=int(msg.height),
            K_px=np.asarray(msg.k, dtype=np.float64).reshape(3, 3),
            D=np.asarray(msg.d, dtype=np.float64) if len(msg.d) else np.zeros(5),
            distortion_model=str(msg.distortion_model or "plumb_bob"),
            frame_id=frame_name(msg.header.frame_id) or "camera_optical",
        )
    except ValueError as e:
        raise InputError(f"bad camera info ({e})", path=path, topic=topic, index=index) from None


def _camera_image(msg, conn, path: Path, index: int) -> CameraImage | None:
    stamp = stamp_to_s(msg.header.stamp)
    source = f"{path}, topic {conn.topic}, message {index}"
    if conn.msgtype == COMPRESSED_TYPE:
        fmt = compressed_format(str(msg.format))
        if fmt not in COMPRESSED_FORMATS:
            log.warning("%s: unsupported compressed format %r, image skipped", source, msg.format)
            return None
        return CameraImage(stamp, fmt, bytes(msg.data), frame_id=frame_name(msg.header.frame_id),
                           source=source)
    enc = str(msg.encoding).lower()
    if enc not in RAW_ENCODINGS:
        log.warning("%s: unsupported image encoding %r, image skipped", source, msg.encoding)
        return None
    return CameraImage(stamp, enc, bytes(msg.data), width_px=int(msg.width), height_px=int(msg.height),
                       step=int(msg.step), frame_id=frame_name(msg.header.frame_id), source=source)
