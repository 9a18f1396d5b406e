"""Factories: the configuration tree and a log's calibration in, the stages out (KISS-ICP style)."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from trackstamp.config import TrackstampConfig
from trackstamp.geometry.camera import crop_roi, segment_roi
from trackstamp.perception.motion import MotionDetector
from trackstamp.perception.segmentation import segment_batch
from trackstamp.perception.self_returns import SelfReturnMask
from trackstamp.pipeline.frontend import FrontEnd
from trackstamp.records import Calibration
from trackstamp.tracking.tracker import Tracker


def make_roi_cutter(calibration: Calibration, config: TrackstampConfig) -> Callable | None:
    """``cut(points_base_m, image_rgb) -> (crop (s, s, 3), box) | None``; None without a camera."""
    if calibration.camera is None or calibration.base_T_camera is None:
        return None
    s = config.samples
    laser_z = float(calibration.base_T_laser.matrix[2, 3])

    def cut(points_base_m: np.ndarray, image_rgb: np.ndarray):
        roi = segment_roi(points_base_m, laser_z, calibration.base_T_camera, calibration.camera,
                          height_prior_m=s.object_height_prior_m, margin=s.roi_margin,
                          min_size_px=s.roi_min_px, min_width_m=s.object_min_width_m,
                          min_inside_share=s.roi_min_inside_share)
        if roi is None:
            return None
        return crop_roi(image_rgb, roi, out_size_px=s.roi_size_px), roi.as_tuple()

    return cut


def make_odometry(config: TrackstampConfig):
    from trackstamp.perception.egomotion import ScanOdometry

    return ScanOdometry.from_config(config.egomotion)


def make_front_end(config: TrackstampConfig, calibration: Calibration, transition_matrix: np.ndarray,
                   *, has_pose: bool, use_camera: bool, on_track_end=None) -> FrontEnd:
    seg = config.segmentation
    laser = calibration.base_T_laser.to_pose2d()
    segmenter = partial(_segment, distance_threshold_m=seg.distance_threshold_m, min_points=seg.min_points,
                        max_range_m=seg.max_range_m, origin_base_m=np.array([laser.x_m, laser.y_m]))
    tracker = Tracker.from_config(config.tracker, config.persistency, transition_matrix)
    return FrontEnd(
        calibration,
        MotionDetector.from_config(config.motion),
        segmenter,
        tracker,
        odometry=None if has_pose else make_odometry(config),
        roi_cutter=make_roi_cutter(calibration, config) if use_camera else None,
        laser_sample_interval_s=config.samples.laser_sample_interval_s,
        sample_min_interval_s=config.samples.min_interval_s,
        extent_statistic=config.samples.extent_statistic,
        speed_estimator=config.samples.speed_estimator,
        speed_window_s=config.samples.speed_window_s,
        speed_consistency_tol_m=config.samples.speed_consistency_tol_m,
        max_speed_hold_s=config.samples.max_speed_hold_s,
        on_track_end=on_track_end,
        self_returns=SelfReturnMask.from_config(config.self_returns),
    )


def _segment(points_base_m, beam_indices, p_dynamic, stamp_s, *, distance_threshold_m, min_points,
             max_range_m, origin_base_m):
    """The scan's segments as a SegmentBatch (records made only for the segments tracks use)."""
    return segment_batch(points_base_m, beam_indices, p_dynamic, stamp_s,
                         distance_threshold_m=distance_threshold_m, min_points=min_points,
                         max_range_m=max_range_m, origin_base_m=origin_base_m)
