"""Accumulating the run's rows while the log streams: observations and samples.

Rows are appended to column lists (cheap) and turned into DataFrames once at the end. ROI
crops are kept JPEG-encoded (a few kB each), so a long log costs its tables, not its images.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
import pandas as pd

from trackstamp.pipeline.frontend import FrameResult
from trackstamp.records import TrackObservation


@dataclass
class ObservationRows:
    t_s: list[float] = field(default_factory=list)
    track_id: list[int] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    y_m: list[float] = field(default_factory=list)
    x_odom_m: list[float] = field(default_factory=list)
    y_odom_m: list[float] = field(default_factory=list)
    n_points: list[int] = field(default_factory=list)
    speed_mps: list[float] = field(default_factory=list)
    persistency: list[float] = field(default_factory=list)
    redetected: list[bool] = field(default_factory=list)
    has_image: list[bool] = field(default_factory=list)
    points_x_m: list[np.ndarray] = field(default_factory=list)
    points_y_m: list[np.ndarray] = field(default_factory=list)

    def add(self, result: FrameResult) -> None:
        """The frame's observations."""
        self.extend(result.observations, result.has_image)

    def extend(self, obs: Sequence[TrackObservation], has_image: bool) -> None:
        """Observations, each at its own stamp and pose (a frame's, or backfilled ones)."""
        if not obs:
            return
        c = np.array([o.segment.points_base_m.mean(axis=0) for o in obs])
        pose = obs[0].odom_T_base
        if all(o.odom_T_base is pose for o in obs):  # the tracker passes the scan's pose on
            c_odom = pose.apply(c)
        else:
            c_odom = np.array([o.odom_T_base.apply(ci[None, :])[0] for o, ci in zip(obs, c, strict=True)])
        self.t_s.extend(o.stamp_s for o in obs)
        self.track_id.extend(o.track_id for o in obs)
        self.x_m.extend(c[:, 0].tolist())
        self.y_m.extend(c[:, 1].tolist())
        self.x_odom_m.extend(c_odom[:, 0].tolist())
        self.y_odom_m.extend(c_odom[:, 1].tolist())
        for o in obs:
            p = o.segment.points_base_m
            self.n_points.append(int(p.shape[0]))
            self.speed_mps.append(float(o.speed_mps))
            self.persistency.append(float(o.persistency))
            self.redetected.append(bool(o.redetected))
            self.has_image.append(has_image)
            self.points_x_m.append(p[:, 0].astype(np.float32))
            self.points_y_m.append(p[:, 1].astype(np.float32))

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame({
            "t_s": np.asarray(self.t_s, dtype=np.float64),
            "track_id": np.asarray(self.track_id, dtype=np.int64),
            "x_m": np.asarray(self.x_m), "y_m": np.asarray(self.y_m),
            "x_odom_m": np.asarray(self.x_odom_m), "y_odom_m": np.asarray(self.y_odom_m),
            "n_points": np.asarray(self.n_points, dtype=np.int64),
            "speed_mps": np.asarray(self.speed_mps), "persistency": np.asarray(self.persistency),
            "redetected": np.asarray(self.redetected, dtype=bool),
            "has_image": np.asarray(self.has_image, dtype=bool),
            "points_x_m": pd.Series(self.points_x_m, dtype=object),
            "points_y_m": pd.Series(self.points_y_m, dtype=object),
        })


@dataclass
class SampleRows:
    """One row per sample; ``laser_points`` kept for the laser features, ROIs as JPEG bytes."""

    t_s: list[float] = field(default_factory=list)
    track_id: list[int] = field(default_factory=list)
    speed_mps: list[float] = field(default_factory=list)
    max_speed_mps: list[float] = field(default_factory=list)
    points_base_m: list[np.ndarray] = field(default_factory=list)
    velocity_base_mps: list[np.ndarray] = field(default_factory=list)
    heading_base: list[np.ndarray] = field(default_factory=list)
    history: list[np.ndarray] = field(default_factory=list)
    occluded_frac: list[float] = field(default_factory=list)
    roi_jpeg: list[bytes | None] = field(default_factory=list)
    roi_box: list[tuple[int, int, int, int] | None] = field(default_factory=list)

    def add(self, result: FrameResult) -> None:
        for s in result.samples:
            self.t_s.append(s.stamp_s)
            self.track_id.append(s.track_id)
            self.speed_mps.append(s.speed_mps)
            self.max_speed_mps.append(s.max_speed_mps)
            self.points_base_m.append(s.points_base_m.astype(np.float32))
            self.velocity_base_mps.append(s.velocity_base_mps)
            self.heading_base.append(s.heading_base)
            self.history.append(s.history)
            self.occluded_frac.append(s.occluded_frac)
            if s.roi_rgb is not None:
                ok, buf = cv2.imencode(".jpg", cv2.cvtColor(s.roi_rgb, cv2.COLOR_RGB2BGR),
                                       [cv2.IMWRITE_JPEG_QUALITY, 95])
                self.roi_jpeg.append(buf.tobytes() if ok else None)
            else:
                self.roi_jpeg.append(None)
            self.roi_box.append(s.roi_box)

    def __len__(self) -> int:
        return len(self.t_s)

    def rois(self, index: np.ndarray) -> list[np.ndarray]:
        """Decoded RGB crops of the given samples (which must have one)."""
        out = []
        for i in index:
            bgr = cv2.imdecode(np.frombuffer(self.roi_jpeg[i], np.uint8), cv2.IMREAD_COLOR)
            out.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        return out

    def frame(self) -> pd.DataFrame:
        boxes = np.array([b if b is not None else (-1, -1, -1, -1) for b in self.roi_box], dtype=np.int64)
        boxes = boxes.reshape(-1, 4)
        return pd.DataFrame({
            "t_s": np.asarray(self.t_s, dtype=np.float64),
            "track_id": np.asarray(self.track_id, dtype=np.int64),
            "speed_mps": np.asarray(self.speed_mps), "max_speed_mps": np.asarray(self.max_speed_mps),
            "has_roi": np.array([r is not None for r in self.roi_jpeg], dtype=bool),
            "roi_x0": boxes[:, 0], "roi_y0": boxes[:, 1], "roi_x1": boxes[:, 2], "roi_y1": boxes[:, 3],
        })
