"""Records passed between stages: frozen dataclasses with units and shapes in their names.

Every stage boundary of the pipeline carries one of these. They validate their own shapes in
``__post_init__`` so that a wrong array is caught where it is made, not three stages later.
Transforms are named by frames, destination first: ``odom_T_base`` maps base_link
coordinates into odom.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

LABELS: tuple[str, ...] = ("bike", "pedestrian", "car")
"""The classes, in the order used by every probability column (``p_bike, p_pedestrian, p_car``)."""

Label = Literal["bike", "pedestrian", "car"]


def _as_float_array(value: object, shape_tail: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        raise ValueError(f"{name}: expected shape (N, {', '.join(map(str, shape_tail))}), got {arr.shape}")
    return arr


@dataclass(frozen=True)
class Pose2D:
    """A rigid 2D transform ``dst_T_src``: rotate by ``yaw_rad`` then translate by (x_m, y_m)."""

    x_m: float
    y_m: float
    yaw_rad: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.x_m) and math.isfinite(self.y_m) and math.isfinite(self.yaw_rad)):
            raise ValueError(f"non-finite pose ({self.x_m}, {self.y_m}, {self.yaw_rad})")

    @staticmethod
    def identity() -> Pose2D:
        return Pose2D(0.0, 0.0, 0.0)

    @staticmethod
    def from_matrix(m: np.ndarray) -> Pose2D:
        """From a (3, 3) homogeneous matrix."""
        return Pose2D(float(m[0, 2]), float(m[1, 2]), float(np.arctan2(m[1, 0], m[0, 0])))

    def as_matrix(self) -> np.ndarray:
        """The (3, 3) homogeneous matrix."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return np.array([[c, -s, self.x_m], [s, c, self.y_m], [0.0, 0.0, 1.0]])

    def compose(self, other: Pose2D) -> Pose2D:
        """``self ∘ other``: with self = a_T_b and other = b_T_c, returns a_T_c."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return Pose2D(
            self.x_m + c * other.x_m - s * other.y_m,
            self.y_m + s * other.x_m + c * other.y_m,
            float(wrap_angle(self.yaw_rad + other.yaw_rad)),
        )

    def inverse(self) -> Pose2D:
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return Pose2D(-c * self.x_m - s * self.y_m, s * self.x_m - c * self.y_m, -self.yaw_rad)

    def apply(self, points_xy: np.ndarray) -> np.ndarray:
        """Map (N, 2) points from the source frame into the destination frame."""
        p = np.asarray(points_xy, dtype=np.float64)
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        out = np.empty_like(p)
        out[:, 0] = c * p[:, 0] - s * p[:, 1] + self.x_m
        out[:, 1] = s * p[:, 0] + c * p[:, 1] + self.y_m
        return out

    def as_array(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.yaw_rad])


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """Wrap to [-pi, pi)."""
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Transform3D:
    """A rigid 3D transform ``dst_T_src`` as a (4, 4) homogeneous matrix."""

    matrix: np.ndarray

    def __post_init__(self) -> None:
        m = np.asarray(self.matrix, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError(f"Transform3D needs a finite (4, 4) matrix, got shape {m.shape}")
        object.__setattr__(self, "matrix", m)

    @staticmethod
    def identity() -> Transform3D:
        return Transform3D(np.eye(4))

    @staticmethod
    def from_translation_quaternion(
        t_xyz_m: tuple[float, float, float], q_xyzw: tuple[float, float, float, float]
    ) -> Transform3D:
        x, y, z, w = q_xyzw
        n = np.sqrt(x * x + y * y + z * z + w * w)
        if not np.isfinite(n) or n < 1e-9:
            raise ValueError(f"invalid quaternion {q_xyzw}")
        x, y, z, w = x / n, y / n, z / n, w / n
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        m = np.eye(4)
        m[:3, :3] = r
        m[:3, 3] = t_xyz_m
        return Transform3D(m)

    def as_translation_quaternion(self) -> tuple[np.ndarray, np.ndarray]:
        """(t_xyz_m (3,), q_xyzw (4,))."""
        r = self.matrix[:3, :3]
        tr = np.trace(r)
        if tr > 0:
            s = np.sqrt(tr + 1.0) * 2
            q = np.array([(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s])
        else:
            i = int(np.argmax(np.diag(r)))
            j, k = (i + 1) % 3, (i + 2) % 3
            s = np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) * 2
            q = np.empty(4)
            q[i] = 0.25 * s
            q[j] = (r[j, i] + r[i, j]) / s
            q[k] = (r[k, i] + r[i, k]) / s
            q[3] = (r[k, j] - r[j, k]) / s
        return self.matrix[:3, 3].copy(), q / np.linalg.norm(q)

    def compose(self, other: Transform3D) -> Transform3D:
        return Transform3D(self.matrix @ other.matrix)

    def inverse(self) -> Transform3D:
        r = self.matrix[:3, :3]
        m = np.eye(4)
        m[:3, :3] = r.T
        m[:3, 3] = -r.T @ self.matrix[:3, 3]
        return Transform3D(m)

    def apply(self, points_xyz: np.ndarray) -> np.ndarray:
        """Map (N, 3) points from the source frame into the destination frame."""
        p = np.asarray(points_xyz, dtype=np.float64)
        return p @ self.matrix[:3, :3].T + self.matrix[:3, 3]

    def to_pose2d(self) -> Pose2D:
        """The planar part (x, y, yaw about z)."""
        return Pose2D(float(self.matrix[0, 3]), float(self.matrix[1, 3]),
                      float(np.arctan2(self.matrix[1, 0], self.matrix[0, 0])))


@dataclass(frozen=True)
class LaserScan:
    """One 2D laser scan in the laser frame. ``ranges_m`` (N,) float64; +inf means no return,
    NaN no measurement.

    The reader keeps readings in [range_min, range_max]; beyond range_max and exactly 0 (the
    no-return of drivers predating REP 117, e.g. hokuyo_node) become +inf (the beam saw nothing:
    free space as far as it reaches); the rest (NaN, -inf, below range_min: a driver's error
    codes) NaN, which the motion detector takes as no evidence either way. Every stage can
    treat ``np.isfinite(ranges_m)`` as "this beam hit something".
    """

    stamp_s: float
    angle_min_rad: float
    angle_increment_rad: float
    ranges_m: np.ndarray
    range_min_m: float = 0.0
    range_max_m: float = np.inf
    frame_id: str = "laser"

    def __post_init__(self) -> None:
        r = np.asarray(self.ranges_m, dtype=np.float64)
        if r.ndim != 1:
            raise ValueError(f"ranges_m must be 1-D, got shape {r.shape}")
        if not (np.isfinite(self.stamp_s) and np.isfinite(self.angle_min_rad) and np.isfinite(self.angle_increment_rad)):
            raise ValueError("LaserScan stamp and angles must be finite")
        object.__setattr__(self, "ranges_m", r)

    @classmethod
    def trusted(cls, stamp_s: float, angle_min_rad: float, angle_increment_rad: float, ranges_m: np.ndarray,
                range_min_m: float, range_max_m: float, frame_id: str) -> LaserScan:
        """A scan without ``__post_init__``'s checks, for a reader that made them already (finite
        stamp and angles; ``ranges_m`` a 1-D float64 array, kept as given): equal field for field
        to ``LaserScan(...)`` of the same values (``io.rosbag``, every scan: ~2 us fewer)."""
        scan = object.__new__(cls)
        scan.__dict__.update(stamp_s=stamp_s, angle_min_rad=angle_min_rad, angle_increment_rad=angle_increment_rad,
                             ranges_m=ranges_m, range_min_m=range_min_m, range_max_m=range_max_m, frame_id=frame_id)
        return scan

    @property
    def n_beams(self) -> int:
        return int(self.ranges_m.shape[0])

    @property
    def angles_rad(self) -> np.ndarray:
        """(N,) beam angles in the laser frame."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.n_beams)

    @property
    def valid(self) -> np.ndarray:
        """(N,) bool: the beam returned."""
        return np.isfinite(self.ranges_m)

    def points_laser(self) -> np.ndarray:
        """(M, 2) returns of the valid beams, in the laser frame, in beam order."""
        v = self.valid
        a = self.angles_rad[v]
        r = self.ranges_m[v]
        return np.column_stack([r * np.cos(a), r * np.sin(a)])


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera (sensor_msgs/CameraInfo): ``K_px`` (3, 3), ``D`` distortion coefficients."""

    width_px: int
    height_px: int
    K_px: np.ndarray
    D: np.ndarray = field(default_factory=lambda: np.zeros(5))
    distortion_model: str = "plumb_bob"
    frame_id: str = "camera_optical"

    def __post_init__(self) -> None:
        k = np.asarray(self.K_px, dtype=np.float64).reshape(3, 3)
        if not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise ValueError("CameraModel: K must be finite with positive focal lengths")
        if self.width_px <= 0 or self.height_px <= 0:
            raise ValueError("CameraModel: image size must be positive")
        object.__setattr__(self, "K_px", k)
        object.__setattr__(self, "D", np.asarray(self.D, dtype=np.float64).ravel())


@dataclass(frozen=True)
class CameraImage:
    """One camera image, kept encoded until ``decode`` is asked for (decoding is the costly part).

    ``encoding`` is ``jpeg``/``png`` for compressed data, or ``rgb8``/``bgr8``/``mono8`` raw with
    ``width_px``, ``height_px`` and ``step``.
    """

    stamp_s: float
    encoding: str
    data: bytes
    width_px: int = 0
    height_px: int = 0
    step: int = 0
    frame_id: str = "camera_optical"
    source: str = ""

    def decode(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB. Raises ValueError naming ``source`` if the data cannot be decoded."""
        from trackstamp.io.images import decode_image

        return decode_image(self)


@dataclass(frozen=True)
class Calibration:
    """Static transforms and camera model of a log; missing pieces are None."""

    base_T_laser: Transform3D
    base_T_camera: Transform3D | None = None
    camera: CameraModel | None = None
    laser_mount_known: bool = False


@dataclass(frozen=True)
class Frame:
    """One laser scan with the ego pose at its stamp, and an image if one arrived for it.

    ``odom_T_base`` is None when the log has no pose source (ego-motion is then estimated).
    ``image`` is the camera image whose stamp falls in (previous scan, this scan]; at most one
    per frame, the latest of them.
    """

    index: int
    scan: LaserScan
    odom_T_base: Pose2D | None = None
    image: CameraImage | None = None

    @property
    def stamp_s(self) -> float:
        return self.scan.stamp_s


@dataclass(frozen=True)
class Segment:
    """A cluster of returns of one scan. ``points_base_m`` (N, 2) in base_link, beam order.

    ``beam_indices`` (N,) index the returns in the scan; ``p_dynamic`` (N,) the motion
    detector's probability per return (all 0.5 when unknown).
    """

    stamp_s: float
    points_base_m: np.ndarray
    beam_indices: np.ndarray
    p_dynamic: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "points_base_m", _as_float_array(self.points_base_m, (2,), "points_base_m"))
        n = self.points_base_m.shape[0]
        bi = np.asarray(self.beam_indices, dtype=np.int64)
        pd = np.asarray(self.p_dynamic, dtype=np.float64)
        if bi.shape != (n,) or pd.shape != (n,):
            raise ValueError("Segment: beam_indices and p_dynamic must have one entry per point")
        object.__setattr__(self, "beam_indices", bi)
        object.__setattr__(self, "p_dynamic", pd)

    @property
    def n_points(self) -> int:
        return int(self.points_base_m.shape[0])

    @property
    def centroid_base_m(self) -> np.ndarray:
        return self.points_base_m.mean(axis=0)

    @property
    def mean_p_dynamic(self) -> float:
        return float(self.p_dynamic.mean()) if self.n_points else 0.0


@dataclass(frozen=True)
class TrackObservation:
    """A track updated by a segment at one scan. Points in base_link at ``stamp_s``; the ego pose
    ``odom_T_base`` lets later stages put successive segments in one fixed frame."""

    stamp_s: float
    track_id: int
    segment: Segment
    odom_T_base: Pose2D
    speed_mps: float
    redetected: bool
    persistency: float


@dataclass(frozen=True)
class Stamp:
    """A track's multi-level occupancy grid. ``levels[l]`` is a (n_l, n_l) bool occupancy at cell
    size ``res0_m * 2**l``; ``log_odds[l]`` the per-cell filter state."""

    track_id: int
    levels: tuple[np.ndarray, ...]
    log_odds: tuple[np.ndarray, ...]
    res0_m: float
    max_speed_mps: float


@dataclass(frozen=True)
class SegmentBatch:
    """All segments of one scan as flat arrays (the segmenter's output, the tracker's input).

    ``points_base_m`` (N, 2) base_link, ``beam_indices`` (N,), ``p_dynamic`` (N,): the returns
    grouped by segment (beam order inside each); segment j is rows ``bounds[j]:bounds[j + 1]``
    of them, ``bounds`` (M + 1,) non-decreasing from 0 to N. Segments are ordered by their first
    return. Why: a scan has ~100 segments, most static background; building a ``Segment``
    record for each costs more than tracking them, so records are made only on demand
    (:meth:`segment`), for the few segments that update a track.
    """

    stamp_s: float
    points_base_m: np.ndarray
    beam_indices: np.ndarray
    p_dynamic: np.ndarray
    bounds: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "points_base_m", _as_float_array(self.points_base_m, (2,), "points_base_m"))
        n = self.points_base_m.shape[0]
        bi = np.asarray(self.beam_indices, dtype=np.int64)
        pd = np.asarray(self.p_dynamic, dtype=np.float64)
        b = np.asarray(self.bounds, dtype=np.int64)
        if bi.shape != (n,) or pd.shape != (n,):
            raise ValueError("SegmentBatch: beam_indices and p_dynamic must have one entry per point")
        if b.ndim != 1 or b.size < 1 or b[0] != 0 or b[-1] != n or np.any(np.diff(b) < 0):
            raise ValueError("SegmentBatch: bounds must rise from 0 to the number of points")
        object.__setattr__(self, "beam_indices", bi)
        object.__setattr__(self, "p_dynamic", pd)
        object.__setattr__(self, "bounds", b)

    def __len__(self) -> int:
        return int(self.bounds.size - 1)

    @classmethod
    def trusted(cls, stamp_s: float, points_base_m: np.ndarray, beam_indices: np.ndarray,
                p_dynamic: np.ndarray, bounds: np.ndarray) -> SegmentBatch:
        """A batch without the checks, for arrays that passed them already (another batch's, with
        new ``bounds`` (int64) that the caller derived from that batch's): the tracker's grouping,
        every scan."""
        batch = object.__new__(cls)
        batch.__dict__.update(stamp_s=stamp_s, points_base_m=points_base_m, beam_indices=beam_indices,
                              p_dynamic=p_dynamic, bounds=bounds)
        return batch

    @property
    def counts(self) -> np.ndarray:
        """(M,) returns per segment."""
        return np.diff(self.bounds)

    def segment(self, j: int) -> Segment:
        """Segment j as a record (views of the batch's arrays). Built without ``Segment``'s
        checks: the batch's arrays passed them already (its own ``__post_init__``), and a scan
        makes ~16 of these."""
        a, b = int(self.bounds[j]), int(self.bounds[j + 1])
        seg = object.__new__(Segment)
        object.__setattr__(seg, "stamp_s", self.stamp_s)
        object.__setattr__(seg, "points_base_m", self.points_base_m[a:b])
        object.__setattr__(seg, "beam_indices", self.beam_indices[a:b])
        object.__setattr__(seg, "p_dynamic", self.p_dynamic[a:b])
        return seg

    def segments(self, indices: list[int]) -> list[Segment]:
        """Segments ``indices`` as records, equal to :meth:`segment`'s: the bounds read once as
        Python ints and each record's fields set at once (~1.1 instead of ~1.6 us a record; the
        tracker's observations, every scan)."""
        bl = self.bounds.tolist()
        stamp, pts, beams, pdyn = self.stamp_s, self.points_base_m, self.beam_indices, self.p_dynamic
        out = []
        for j in indices:
            a, b = bl[j], bl[j + 1]
            seg = object.__new__(Segment)
            seg.__dict__.update(stamp_s=stamp, points_base_m=pts[a:b], beam_indices=beams[a:b], p_dynamic=pdyn[a:b])
            out.append(seg)
        return out

    def to_list(self) -> list[Segment]:
        return [self.segment(j) for j in range(len(self))]

    def observations(self, rows: list[int], segment_of: list[int], stamp_s: float, track_ids: list[int],
                     odom_T_base: Pose2D, speeds_mps: list[float], redetected: list[bool],
                     persistency: list[float]) -> list[TrackObservation]:
        """The TrackObservations of tracks ``rows`` (the other lists are per track, Python scalars,
        indexed by row; ``segment_of[i]`` the segment of track i), each with its segment's record:
        equal field for field to ``TrackObservation(stamp_s, track_ids[i], self.segment(segment_of[i]),
        odom_T_base, speeds_mps[i], redetected[i], persistency[i])``, built in one loop without the
        records' ``__init__`` (neither checks anything; the batch's arrays passed its own checks):
        the tracker's ~16 observations a scan (session 12: ~1 us a record fewer than
        :meth:`segments` and a record made field by field after it)."""
        bl = self.bounds.tolist()
        seg_stamp, pts, beams, pdyn = self.stamp_s, self.points_base_m, self.beam_indices, self.p_dynamic
        new = object.__new__
        out = []
        for i in rows:
            j = segment_of[i]
            a, b = bl[j], bl[j + 1]
            seg = new(Segment)
            seg.__dict__.update(stamp_s=seg_stamp, points_base_m=pts[a:b], beam_indices=beams[a:b], p_dynamic=pdyn[a:b])
            obs = new(TrackObservation)
            obs.__dict__.update(stamp_s=stamp_s, track_id=track_ids[i], segment=seg, odom_T_base=odom_T_base,
                                speed_mps=speeds_mps[i], redetected=redetected[i], persistency=persistency[i])
            out.append(obs)
        return out

    @classmethod
    def from_segments(cls, segments: list[Segment], stamp_s: float) -> SegmentBatch:
        """The batch of a list of Segments (in the list's order)."""
        if not segments:
            return cls(float(stamp_s), np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0), np.zeros(1, np.int64))
        counts = [s.n_points for s in segments]
        return cls(float(stamp_s), np.concatenate([s.points_base_m for s in segments]),
                   np.concatenate([s.beam_indices for s in segments]),
                   np.concatenate([s.p_dynamic for s in segments]),
                   np.concatenate([[0], np.cumsum(counts)]))
