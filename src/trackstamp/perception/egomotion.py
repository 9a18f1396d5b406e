"""Ego-motion for logs without a pose: register each scan against a local map of recent scans.

The local map is the union of the last ``n_reference_scans`` keyframes (scans kept when the
laser has moved ``keyframe_distance_m`` or turned ``keyframe_angle_rad`` since the last one),
in the odometry frame, with dynamic returns left out. Each new scan is aligned onto it by
point-to-point ICP (``trackstamp.geometry.icp.icp_2d``) started from a constant-velocity
prediction; moving objects are kept out twice: their returns are dropped when the motion
detector's P(dynamic) is given, and ICP rejects correspondences farther than
``max_correspondence_m``. Registration runs coarse (``coarse_correspondence_m``) then fine.
A registration that does not converge, keeps too few inliers or leaves a large residual is a
failure: the pose is then the prediction, ``last_converged`` is False, and the scan does not
enter the map.

Registering against keyframes rather than the previous scan keeps drift from growing with the
scan rate: error accumulates once per keyframe, not once per scan.

Typical use without a pose source, so that motion detection can use the predicted pose::

    pred = odo.predict(scan.stamp_s)              # odom_T_laser guess
    p_dyn = detector.update(scan, pred)
    odom_T_laser = odo.update(scan, p_dyn)        # refined, or the prediction on failure
    detector.set_last_pose(odom_T_laser)
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from trackstamp.geometry.icp import IcpResult, icp_2d
from trackstamp.perception.motion import valid_returns
from trackstamp.records import LaserScan, Pose2D, wrap_angle

__all__ = ["ScanOdometry", "OdometryEstimate", "voxel_downsample"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class OdometryEstimate:
    """One scan's pose estimate. ``converged`` False: registration failed, pose is predicted."""

    stamp_s: float
    odom_T_laser: Pose2D
    converged: bool
    n_inliers: int = 0
    inlier_fraction: float = 0.0
    rmse_m: float = math.inf
    reason: str = ""


def voxel_downsample(points_m: np.ndarray, voxel_m: float) -> np.ndarray:
    """One point (the first) per ``voxel_m`` square cell; order kept. ``voxel_m <= 0``: unchanged."""
    if voxel_m <= 0 or points_m.shape[0] == 0:
        return points_m
    cells = np.floor(points_m / voxel_m).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return points_m[np.sort(first)]


class ScanOdometry:
    """Scan-to-local-map odometry; ``update`` returns ``odom_T_laser`` for each scan in order.

    The odometry frame is the first scan's laser frame composed with ``initial_odom_T_laser``.
    """

    def __init__(self, n_reference_scans: int = 5, max_iterations: int = 30,
                 max_correspondence_m: float = 0.3, coarse_correspondence_m: float = 1.0,
                 tolerance: float = 1e-5, dynamic_threshold: float = 0.6,
                 keyframe_distance_m: float = 0.5, keyframe_angle_rad: float = 0.1,
                 min_inlier_fraction: float = 0.4, min_inliers: int = 20, max_rmse_m: float = 0.15,
                 voxel_m: float = 0.05, max_prediction_s: float = 1.0,
                 initial_odom_T_laser: Pose2D | None = None) -> None:
        if n_reference_scans < 1:
            raise ValueError("n_reference_scans must be >= 1")
        self.n_reference_scans = n_reference_scans
        self.max_iterations = max_iterations
        self.max_correspondence_m = max_correspondence_m
        self.coarse_correspondence_m = coarse_correspondence_m
        self.tolerance = tolerance
        self.dynamic_threshold = dynamic_threshold
        self.keyframe_distance_m = keyframe_distance_m
        self.keyframe_angle_rad = keyframe_angle_rad
        self.min_inlier_fraction = min_inlier_fraction
        self.min_inliers = min_inliers
        self.max_rmse_m = max_rmse_m
        self.voxel_m = voxel_m
        self.max_prediction_s = max_prediction_s
        self.initial_odom_T_laser = initial_odom_T_laser or Pose2D.identity()
        self.reset()

    @classmethod
    def from_config(cls, cfg) -> ScanOdometry:
        """From an ``EgomotionConfig`` section."""
        return cls(**cfg.model_dump())

    def reset(self) -> None:
        self._keyframes: deque[tuple[Pose2D, np.ndarray]] = deque(maxlen=self.n_reference_scans)
        self._target: np.ndarray | None = None
        self._tree: cKDTree | None = None
        self._last: tuple[float, Pose2D] | None = None
        self._before_last: tuple[float, Pose2D] | None = None
        self.last_estimate: OdometryEstimate | None = None
        self.n_failures = 0
        self.n_updates = 0

    @property
    def last_converged(self) -> bool:
        return self.last_estimate is not None and self.last_estimate.converged

    def predict(self, stamp_s: float) -> Pose2D:
        """Constant-velocity ``odom_T_laser`` at ``stamp_s`` from the last two estimates."""
        if self._last is None:
            return self.initial_odom_T_laser
        t1, p1 = self._last
        if self._before_last is None:
            return p1
        t0, p0 = self._before_last
        dt_prev = t1 - t0
        dt = min(stamp_s - t1, self.max_prediction_s)
        if dt_prev <= 0 or dt <= 0:
            return p1
        step = p0.inverse().compose(p1).as_array() * (dt / dt_prev)
        return p1.compose(Pose2D(float(step[0]), float(step[1]), float(wrap_angle(step[2]))))

    def update(self, scan: LaserScan, p_dynamic: np.ndarray | None = None) -> Pose2D:
        """Register ``scan`` (valid returns; those with P(dynamic) > threshold left out)."""
        pts, _ = valid_returns(scan)
        if p_dynamic is not None:
            p_dynamic = np.asarray(p_dynamic, dtype=np.float64).reshape(-1)
            if p_dynamic.shape[0] != pts.shape[0]:
                raise ValueError(f"p_dynamic has {p_dynamic.shape[0]} entries for {pts.shape[0]} returns")
            pts = pts[p_dynamic <= self.dynamic_threshold]
        pts = voxel_downsample(pts, self.voxel_m)
        self.n_updates += 1
        predicted = self.predict(scan.stamp_s)

        if self._target is None:
            # The first scan with returns defines the map; nothing to register against yet.
            est = OdometryEstimate(scan.stamp_s, predicted, pts.shape[0] >= self.min_inliers,
                                   reason="" if pts.shape[0] >= self.min_inliers else "too few returns")
            if est.converged:
                self._add_keyframe(predicted, pts)
            return self._finish(scan.stamp_s, est)

        est = self._register(scan.stamp_s, pts, predicted)
        if est.converged:
            kf_pose = self._keyframes[-1][0]
            rel = kf_pose.inverse().compose(est.odom_T_laser)
            if (math.hypot(rel.x_m, rel.y_m) >= self.keyframe_distance_m
                    or abs(rel.yaw_rad) >= self.keyframe_angle_rad):
                self._add_keyframe(est.odom_T_laser, pts)
        else:
            self.n_failures += 1
            log.debug("scan %.3f s: registration failed (%s); using the prediction", scan.stamp_s, est.reason)
        return self._finish(scan.stamp_s, est)

    def _register(self, stamp_s: float, pts: np.ndarray, predicted: Pose2D) -> OdometryEstimate:
        if pts.shape[0] < self.min_inliers:
            return OdometryEstimate(stamp_s, predicted, False, reason=f"too few static returns ({pts.shape[0]})")
        res: IcpResult = icp_2d(pts, self._target, predicted, max_iterations=self.max_iterations,
                                max_correspondence_m=self.coarse_correspondence_m,
                                tolerance=self.tolerance, min_inliers=self.min_inliers,
                                target_tree=self._tree)
        start = res.target_T_source if res.converged else predicted
        res = icp_2d(pts, self._target, start, max_iterations=self.max_iterations,
                     max_correspondence_m=self.max_correspondence_m, tolerance=self.tolerance,
                     min_inliers=self.min_inliers, target_tree=self._tree)
        ok = (res.converged and res.inlier_fraction >= self.min_inlier_fraction
              and res.rmse_m <= self.max_rmse_m)
        reason = res.reason
        if res.converged and not ok:
            reason = (f"weak alignment (inlier fraction {res.inlier_fraction:.2f}, "
                      f"rmse {res.rmse_m:.3f} m)")
        pose = res.target_T_source if ok else predicted
        return OdometryEstimate(stamp_s, pose, ok, res.n_inliers, res.inlier_fraction, res.rmse_m, reason)

    def _add_keyframe(self, odom_T_laser: Pose2D, pts_laser: np.ndarray) -> None:
        self._keyframes.append((odom_T_laser, odom_T_laser.apply(pts_laser)))
        self._target = voxel_downsample(np.concatenate([k[1] for k in self._keyframes]), 0.5 * self.voxel_m)
        self._tree = cKDTree(self._target)

    def _finish(self, stamp_s: float, est: OdometryEstimate) -> Pose2D:
        if self._last is not None and stamp_s <= self._last[0]:
            # repeated stamp: keep the velocity estimate as it was
            self._last = (self._last[0], est.odom_T_laser)
        else:
            self._before_last = self._last
            self._last = (stamp_s, est.odom_T_laser)
        self.last_estimate = est
        return est.odom_T_laser
