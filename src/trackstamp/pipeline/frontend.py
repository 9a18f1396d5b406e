"""The streaming front end (paper §4.1): one Frame in, tracks, observations and samples out.

Per scan: ego pose (from the log, or registered scans) → motion detection → 0.3 m
segmentation → SMC-JPDA tracking with HMM persistency. Per camera frame (or at the laser-only
sample rate): a sample of every tracked segment, with its ROI cut from the image when the
segment is in view. Finished tracks are handed to ``on_track_end`` at once, so their per-scan
points are dropped and memory stays bounded by the number of live tracks.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from trackstamp.records import Calibration, Frame, Pose2D, TrackObservation
from trackstamp.tracking.tracker import TrackSummary

log = logging.getLogger(__name__)
_STAMP_EPS_S = 1e-6


@dataclass
class TrackBuffer:
    """What the back end needs of a live track: its segments in odom, sensor origins, speeds."""

    track_id: int
    points_odom_m: list[np.ndarray] = field(default_factory=list)
    sensor_odom_m: list[np.ndarray] = field(default_factory=list)
    stamps_s: list[float] = field(default_factory=list)
    max_speed_mps: float = 0.0

    def add(self, obs: TrackObservation, odom_T_laser: Pose2D, points_odom_m: np.ndarray | None = None,
            sensor_odom_m: np.ndarray | None = None) -> None:
        """Append one observation; ``points_odom_m`` / ``sensor_odom_m``: its points and the
        sensor origin already in odom (the front end maps a whole scan's at once), else mapped here."""
        self.stamps_s.append(float(obs.stamp_s))
        self.points_odom_m.append(obs.odom_T_base.apply(obs.segment.points_base_m) if points_odom_m is None
                                  else points_odom_m)
        self.sensor_odom_m.append(np.array([odom_T_laser.x_m, odom_T_laser.y_m]) if sensor_odom_m is None
                                  else sensor_odom_m)
        self.max_speed_mps = max(self.max_speed_mps, float(obs.speed_mps))


@dataclass(frozen=True)
class SampleCandidate:
    """A tracked segment at a sample instant: its laser part, and its ROI crop if in view."""

    stamp_s: float
    track_id: int
    points_base_m: np.ndarray
    speed_mps: float
    max_speed_mps: float
    roi_rgb: np.ndarray | None
    roi_box: tuple[int, int, int, int] | None


@dataclass(frozen=True)
class FrameResult:
    frame_index: int
    stamp_s: float
    odom_T_base: Pose2D
    observations: list[TrackObservation]
    samples: list[SampleCandidate]
    has_image: bool
    pose_estimated: bool


class FrontEnd:
    """Stone Soup style: the detector, segmenter, tracker and ROI cutter are handed in.

    ``segmenter(points_base_m, beam_indices, p_dynamic, stamp_s) -> SegmentBatch | list[Segment]``
    (whatever ``tracker.step`` takes);
    ``roi_cutter(points_base_m, image_rgb) -> (crop, box) | None``; ``odometry`` (used only
    when a frame has no pose) has ``update(scan, p_dynamic) -> odom_T_laser``.
    """

    def __init__(self, calibration: Calibration, motion_detector, segmenter: Callable, tracker,
                 *, odometry=None, roi_cutter: Callable | None = None,
                 laser_sample_interval_s: float = 0.2, sample_min_interval_s: float = 0.0,
                 on_track_end: Callable[[TrackSummary, TrackBuffer | None], None] | None = None) -> None:
        self.calibration = calibration
        self.base_T_laser = calibration.base_T_laser.to_pose2d()
        self.laser_T_base = self.base_T_laser.inverse()
        self.motion_detector = motion_detector
        self.segmenter = segmenter
        self.tracker = tracker
        self.odometry = odometry
        self.roi_cutter = roi_cutter
        self.laser_sample_interval_s = laser_sample_interval_s
        self.sample_min_interval_s = sample_min_interval_s
        self.on_track_end = on_track_end
        self.buffers: dict[int, TrackBuffer] = {}
        self._last_laser_sample_s = -np.inf
        self._last_sample_s: dict[int, float] = {}
        self._last_odom_T_base = Pose2D.identity()
        self.n_pose_gaps = 0

    def _pose(self, frame: Frame) -> tuple[Pose2D, bool]:
        """The log's pose; else the odometry's prediction; else (a gap in the log's poses) the
        last pose held."""
        if frame.odom_T_base is not None:
            self._last_odom_T_base = frame.odom_T_base
            return frame.odom_T_base, False
        if self.odometry is None:
            self.n_pose_gaps += 1
            return self._last_odom_T_base, False
        return self.odometry.predict(frame.scan.stamp_s).compose(self.laser_T_base), True

    def process(self, frame: Frame) -> FrameResult:
        scan = frame.scan
        odom_T_base, estimated = self._pose(frame)
        odom_T_laser = odom_T_base.compose(self.base_T_laser)
        p_dynamic = self.motion_detector.update(scan, odom_T_laser)
        if estimated:
            odom_T_laser = self.odometry.update(scan, p_dynamic)
            self.motion_detector.set_last_pose(odom_T_laser)
            odom_T_base = odom_T_laser.compose(self.laser_T_base)
        points_laser, beams = self._returns(scan)
        points_base = self.base_T_laser.apply(points_laser)
        segments = self.segmenter(points_base, beams, p_dynamic, scan.stamp_s)
        observations = self.tracker.step(scan.stamp_s, segments, odom_T_base)
        self._buffer(observations, odom_T_laser)
        samples = self._samples(frame, observations)
        self._flush_finished()
        return FrameResult(frame.index, scan.stamp_s, odom_T_base, observations, samples,
                           frame.image is not None, estimated)

    def _returns(self, scan) -> tuple[np.ndarray, np.ndarray]:
        """(points (M, 2) laser frame, beam indices (M,)) of the scan's returns: the motion
        detector's own (``last_points_laser_m``, ``last_beam_indices``) when it has them for
        this scan, else projected here."""
        valid = scan.valid
        beams = getattr(self.motion_detector, "last_beam_indices", None)
        points = getattr(self.motion_detector, "last_points_laser_m", None)
        if beams is not None and points is not None and beams.shape[0] == points.shape[0] \
                and beams.shape[0] == np.count_nonzero(valid) and (beams.shape[0] == 0 or valid[beams].all()):
            return points, beams
        return scan.points_laser(), np.flatnonzero(valid)

    def _buffer(self, observations: list[TrackObservation], odom_T_laser: Pose2D) -> None:
        """Add the scan's observations to their tracks' buffers; their points are mapped into
        odom in one call when they share the scan's pose (they do: the tracker passes it on).
        Each buffer gets its own copy of its points; the sensor origin (never written) is shared."""
        if not observations:
            return
        pose = observations[0].odom_T_base
        shared = all(o.odom_T_base is pose for o in observations)
        if shared:
            sensor = np.array([odom_T_laser.x_m, odom_T_laser.y_m])
            sizes = [o.segment.points_base_m.shape[0] for o in observations]
            odom_pts = pose.apply(np.concatenate([o.segment.points_base_m for o in observations]))
            ends = np.cumsum(sizes).tolist()
        a = 0
        for k, obs in enumerate(observations):
            buf = self.buffers.get(obs.track_id)
            if buf is None:
                buf = self.buffers[obs.track_id] = TrackBuffer(obs.track_id)
            if shared:
                buf.add(obs, odom_T_laser, odom_pts[a:ends[k]].copy(), sensor)
                a = ends[k]
            else:
                buf.add(obs, odom_T_laser)

    def _samples(self, frame: Frame, observations: list[TrackObservation]) -> list[SampleCandidate]:
        """At a camera frame (or, laser-only, every ``laser_sample_interval_s``) one sample per
        tracked segment; a track is sampled at most every ``sample_min_interval_s``."""
        t = frame.scan.stamp_s
        if self.roi_cutter is not None:
            if frame.image is None:
                return []
        elif t - self._last_laser_sample_s < self.laser_sample_interval_s - _STAMP_EPS_S:
            return []
        else:
            self._last_laser_sample_s = t
        chosen = [o for o in observations
                  if t - self._last_sample_s.get(o.track_id, -np.inf) >= self.sample_min_interval_s - _STAMP_EPS_S]
        if not chosen:
            return []
        image_rgb = None
        if self.roi_cutter is not None and frame.image is not None:
            try:
                image_rgb = frame.image.decode()
            except ValueError as e:
                log.warning("%s: image skipped", e)
        out = []
        for o in chosen:
            self._last_sample_s[o.track_id] = t
            crop = box = None
            if image_rgb is not None:
                cut = self.roi_cutter(o.segment.points_base_m, image_rgb)
                if cut is not None:
                    crop, box = cut
            out.append(SampleCandidate(t, o.track_id, o.segment.points_base_m, float(o.speed_mps),
                                       self.buffers[o.track_id].max_speed_mps, crop, box))
        return out

    def _flush_finished(self) -> None:
        for summary in self.tracker.pop_finished():
            self._end(summary)

    def finish(self) -> None:
        """End of log: end every live track."""
        self.tracker.finish()
        self._flush_finished()

    def _end(self, summary: TrackSummary) -> None:
        buf = self.buffers.pop(summary.track_id, None)
        self._last_sample_s.pop(summary.track_id, None)
        if self.on_track_end is not None:
            self.on_track_end(summary, buf)
