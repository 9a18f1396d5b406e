"""Ego-motion for logs without a pose: register each scan against a local map of recent scans.

The local map is the union of the last ``n_reference_scans`` keyframes (scans kept when the
laser has moved ``keyframe_distance_m`` or turned ``keyframe_angle_rad`` since the last one),
in the odometry frame, with dynamic returns left out. Each new scan is aligned onto it in two
stages, started from a constant-velocity prediction (after a gap longer than ``gap_s`` also
from "no motion", keeping the better fit):

1. coarse: point-to-line refinement (``refine_point_to_line``, below) with a wide
   correspondence gate (``coarse_correspondence_m``); if it fails, point-to-point ICP
   (``trackstamp.geometry.icp.icp_2d``), whose basin is wider;
2. fine: the same refinement with the gate ``max_correspondence_m``.

Why a hand-written point-to-line stage instead of ``icp_2d`` alone: point-to-point ICP
"sticks" on surfaces sampled by a scanning laser. Beams at the same angles hit a wall
parallel to the motion at the same places in the sensor frame, so matching returns to the
nearest earlier *return* rewards zero motion along the wall. On a corridor test (two long
walls, two short cross walls, 0.12 m step) ``icp_2d`` found 0.007 m, the refinement 0.115 m;
on a simulated street, scan-to-previous-scan odometry with ``icp_2d`` underestimated the
distance driven by ~60 %. The refinement weighs each residual by ``W = n nᵀ`` on
surfaces (``n`` the normal of the chord between a map return's neighbours in beam order) and
``W = I`` on isolated returns, corners and poles, i.e. point-to-line ICP (Censi 2008) with a
point-to-point fallback.

Moving objects are kept out three times: their returns are dropped when the motion detector's
P(dynamic) is given; correspondences farther than the gate are rejected (plus a Huber weight
inside it); and the map is kept consistent with the rays of each registered scan (the
free-space test of ``perception.motion`` run the other way round, margin
``map_free_margin_m``): map points the scan sees through are dropped, and the scan's returns
behind them (on those beams) are left out and the fine stage is run again without them.
The motion detector cannot flag what moves along its own beams or along itself -- a lead car
pulling away, the long side of a passing bus -- and a keyframe keeps such an object where it
was; with the map test its old returns leave the map as soon as it has moved on. On a
simulated campus drive (seed 12) a lead car starting from a stop while the ego crept after it
had turned the estimate by 1.9 deg within a second; that heading error alone then drifts
the position by 3.3 % of every metre driven after it.

A registration that does not converge, keeps too few inliers or leaves a large residual is a
failure: the pose is then the prediction, ``last_converged`` is False, and the scan does not
enter the map. Failures feed on themselves: the motion detector, given the predicted pose,
then flags static returns as dynamic, leaving fewer to register. So a failed registration is
tried again with all returns (``retry_all_returns``). Most failures were not failures at all:
Gauss-Newton ended in a 2-cycle (one correspondence flipping, the pose alternating between two
states 0.01-0.3 mm apart) and hit ``max_iterations``; that now counts as converged (32 -> 2
failures in 2250 scans of a simulated ``design`` drive). Registering against keyframes rather
than the previous scan keeps drift from growing with the scan rate: error accumulates once
per keyframe.

A tighter Huber threshold (0.03 m, about 1.4 x the residual noise) halved the pose jitter on
simulated drives, but from a standstill in a street (walls along the motion, few cross
structures) the estimate then stayed at "no motion" while the car drove off: the isolated
returns, matched point to point, reward zero motion (as above) and the surfaces across the
motion, whose residuals grow, are capped. It is left at 0.1 m.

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
from trackstamp.perception.motion import (
    beam_lookup,
    free_space_log_odds,
    valid_returns,
)
from trackstamp.records import LaserScan, Pose2D, wrap_angle

__all__ = ["ScanOdometry", "OdometryEstimate", "voxel_downsample", "surface_weights",
           "refine_point_to_line"]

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


def _voxel_indices(points_m: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices of the first point in each ``voxel_m`` square cell, ascending."""
    if voxel_m <= 0 or points_m.shape[0] == 0:
        return np.arange(points_m.shape[0])
    cells = np.floor(points_m / voxel_m).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return np.sort(first)


def voxel_downsample(points_m: np.ndarray, voxel_m: float) -> np.ndarray:
    """One point (the first) per ``voxel_m`` square cell; order kept. ``voxel_m <= 0``: unchanged."""
    return points_m[_voxel_indices(points_m, voxel_m)]


def surface_weights(points_m: np.ndarray, max_step_m: float = 3.0, max_turn_rad: float = 0.25,
                    tangent_weight: float = 0.0) -> np.ndarray:
    """(M, 2, 2) residual weights for the returns of one scan, in beam order.

    A return lies on a surface when the steps to its previous and next returns are both
    shorter than ``max_step_m`` and turn by less than ``max_turn_rad``; its weight is then
    ``n nᵀ + tangent_weight I`` with ``n`` the normal of the chord from the previous to the
    next return. Elsewhere (isolated returns, poles, corners, depth jumps) it is ``I``.
    Beam order rather than a radius search, because a scanning laser samples far or
    grazing surfaces metres apart: a fixed radius would call those samples isolated.
    """
    m = points_m.shape[0]
    w = np.broadcast_to(np.eye(2), (m, 2, 2)).copy()
    if m < 3:
        return w
    back = points_m[1:-1] - points_m[:-2]
    fwd = points_m[2:] - points_m[1:-1]
    lb, lf = np.hypot(back[:, 0], back[:, 1]), np.hypot(fwd[:, 0], fwd[:, 1])
    cross = back[:, 0] * fwd[:, 1] - back[:, 1] * fwd[:, 0]
    dot = np.einsum("ki,ki->k", back, fwd)
    turn = np.abs(np.arctan2(cross, dot))
    line = (lb > 0) & (lf > 0) & (lb <= max_step_m) & (lf <= max_step_m) & (turn <= max_turn_rad)
    chord = points_m[2:] - points_m[:-2]
    n = np.column_stack([-chord[:, 1], chord[:, 0]])
    n /= np.maximum(np.hypot(n[:, 0], n[:, 1]), 1e-12)[:, None]
    wl = np.einsum("ki,kj->kij", n, n) + tangent_weight * np.eye(2)[None]
    inner = w[1:-1]
    inner[line] = wl[line]
    return w


def refine_point_to_line(source_xy: np.ndarray, target_xy: np.ndarray, target_tree: cKDTree,
                         target_weights: np.ndarray, initial: Pose2D, *, max_iterations: int = 30,
                         max_correspondence_m: float = 0.3, tolerance: float = 1e-5,
                         min_inliers: int = 10, huber_m: float = 0.1) -> IcpResult:
    """Gauss-Newton on sum of Huber(eᵀ W e), e = target_T_source(p) - nearest target point.

    Each iteration re-finds correspondences (within ``max_correspondence_m``) and solves the
    3x3 normal equations of a small rotation about the moved points' centroid plus a
    translation. Converged when the step is below ``tolerance`` (m and rad), or when the pose
    comes back to within ``tolerance`` of the one two iterations before (a correspondence
    flipping back and forth). Returns the same
    outcome record as point-to-point ICP; its ``rmse_m`` is sqrt(mean eᵀWe) over the inliers
    (the distance along the normal on surfaces).
    """
    src = np.asarray(source_xy, dtype=np.float64)
    n_src = src.shape[0]
    pose = initial
    before: Pose2D | None = None
    n_in, rmse = 0, math.inf
    for it in range(1, max_iterations + 1):
        moved = pose.apply(src)
        dist, j = target_tree.query(moved, distance_upper_bound=max_correspondence_m)
        ok = np.isfinite(dist)
        n_in = int(ok.sum())
        if n_in < max(min_inliers, 3):
            return IcpResult(pose, False, math.inf, it, n_in, n_in / max(n_src, 1),
                                f"too few inliers ({n_in}) within {max_correspondence_m} m")
        mv = moved[ok]
        e = mv - target_xy[j[ok]]
        w = target_weights[j[ok]]
        c = mv.mean(axis=0)
        r = mv - c
        q = np.einsum("ki,kij,kj->k", e, w, e)
        rmse = float(np.sqrt(q.mean()))
        a = np.sqrt(np.maximum(q, 1e-30))
        rob = np.where(a <= huber_m, 1.0, huber_m / a)  # Huber weight on the whitened residual
        jac = np.zeros((mv.shape[0], 2, 3))
        jac[:, 0, 0] = 1.0
        jac[:, 1, 1] = 1.0
        jac[:, 0, 2] = -r[:, 1]
        jac[:, 1, 2] = r[:, 0]
        wj = np.einsum("kij,kjl->kil", w, jac) * rob[:, None, None]
        h = np.einsum("kia,kib->ab", jac, wj)
        g = np.einsum("kia,ki->a", wj, e)
        try:
            delta = -np.linalg.solve(h + 1e-6 * np.eye(3), g)
        except np.linalg.LinAlgError:
            return IcpResult(pose, False, rmse, it, n_in, n_in / n_src, "singular normal equations")
        tx, ty, th = (float(v) for v in delta)
        cs, sn = math.cos(th), math.sin(th)
        # new point = R (p - c) + c + t: the left increment as a Pose2D
        inc = Pose2D(c[0] - (cs * c[0] - sn * c[1]) + tx, c[1] - (sn * c[0] + cs * c[1]) + ty, th)
        two_ago, before, pose = before, pose, inc.compose(pose)
        if abs(tx) < tolerance and abs(ty) < tolerance and abs(th) < tolerance:
            return IcpResult(pose, True, rmse, it, n_in, n_in / n_src)
        if two_ago is not None:
            # a 2-cycle: one correspondence flips back and forth and the pose alternates between
            # two states (a fraction of a millimetre apart); the fit is as good as it gets
            d = two_ago.inverse().compose(pose)
            if abs(d.x_m) < tolerance and abs(d.y_m) < tolerance and abs(d.yaw_rad) < tolerance:
                return IcpResult(pose, True, rmse, it, n_in, n_in / n_src)
    return IcpResult(pose, False, rmse, max_iterations, n_in, n_in / max(n_src, 1),
                        f"no convergence within {max_iterations} iterations")


class ScanOdometry:
    """Scan-to-local-map odometry; ``update`` returns ``odom_T_laser`` for each scan in order.

    The odometry frame is the first scan's laser frame composed with ``initial_odom_T_laser``.
    ``map_free_margin_m`` (0: off), ``range_sigma_m``, ``range_sigma_fraction`` and
    ``neighbour_beams`` parametrise the map's free-space test (as in ``MotionDetector``);
    ``huber_m`` is the refinement's Huber threshold; ``retry_all_returns`` retries a failed
    registration with the returns flagged dynamic too (module docstring).
    """

    def __init__(self, n_reference_scans: int = 5, max_iterations: int = 60,
                 max_correspondence_m: float = 0.3, coarse_correspondence_m: float = 1.0,
                 tolerance: float = 1e-5, dynamic_threshold: float = 0.6,
                 keyframe_distance_m: float = 0.5, keyframe_angle_rad: float = 0.1,
                 min_inlier_fraction: float = 0.4, min_inliers: int = 20, max_rmse_m: float = 0.15,
                 voxel_m: float = 0.05, max_prediction_s: float = 1.0, gap_s: float = 0.25,
                 huber_m: float = 0.1, map_free_margin_m: float = 0.3, range_sigma_m: float = 0.03,
                 range_sigma_fraction: float = 0.01, neighbour_beams: int = 1, retry_all_returns: bool = True,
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
        self.gap_s = gap_s
        self.map_free_margin_m = map_free_margin_m
        self.huber_m = huber_m
        self.range_sigma_m = range_sigma_m
        self.range_sigma_fraction = range_sigma_fraction
        self.neighbour_beams = neighbour_beams
        self.retry_all_returns = retry_all_returns
        self.initial_odom_T_laser = initial_odom_T_laser or Pose2D.identity()
        self.reset()

    @classmethod
    def from_config(cls, cfg) -> ScanOdometry:
        """From an ``EgomotionConfig`` section."""
        return cls(**cfg.model_dump())

    def reset(self) -> None:
        self._keyframes: deque[tuple[Pose2D, np.ndarray, np.ndarray]] = deque(maxlen=self.n_reference_scans)
        self._target: np.ndarray | None = None
        self._tree: cKDTree | None = None
        self._weights: np.ndarray | None = None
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
        pts, beams = valid_returns(scan)
        if p_dynamic is not None:
            p_dynamic = np.asarray(p_dynamic, dtype=np.float64).reshape(-1)
            if p_dynamic.shape[0] != pts.shape[0]:
                raise ValueError(f"p_dynamic has {p_dynamic.shape[0]} entries for {pts.shape[0]} returns")
        every = _voxel_indices(pts, self.voxel_m)
        use = np.arange(pts.shape[0]) if p_dynamic is None else np.flatnonzero(p_dynamic <= self.dynamic_threshold)
        use = use[_voxel_indices(pts[use], self.voxel_m)]
        pts_all, beams_all = pts[every], beams[every]
        pts, beams = pts[use], beams[use]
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
        if self._last is not None and scan.stamp_s - self._last[0] > self.gap_s:
            # after a gap constant velocity is a poor guess (the vehicle may have stopped):
            # also try "no motion since the last scan" and keep the better fit
            still = self._register(scan.stamp_s, pts, self._last[1])
            if (still.converged, still.inlier_fraction, -still.rmse_m) > (est.converged, est.inlier_fraction, -est.rmse_m):
                est = still
        if not est.converged and self.retry_all_returns and pts_all.shape[0] > pts.shape[0]:
            # when the pose went wrong, the motion detector (fed the prediction) flags static
            # returns too, and fewer returns make the next failure likelier: retry with them all
            retry = self._register(scan.stamp_s, pts_all, predicted)
            if retry.converged:
                est, pts, beams = retry, pts_all, beams_all
        if est.converged and self.map_free_margin_m > 0:
            behind = self._vacate(scan, est.odom_T_laser, beams)
            if behind.any():
                # returns behind map points that this scan sees through: something left them
                # (a receding car) or they were hidden; neither has a counterpart in the map
                pts = pts[~behind]
                again = self._register(scan.stamp_s, pts, est.odom_T_laser, coarse=False)
                if again.converged:
                    est = again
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

    def _vacate(self, scan: LaserScan, odom_T_laser: Pose2D, beams: np.ndarray) -> np.ndarray:
        """Drop the map points that ``scan`` (at ``odom_T_laser``) sees through, and return (M,)
        bool over ``beams`` (the beams of the returns registered): those returns lie behind one."""
        laser_T_odom = odom_T_laser.inverse()
        hit = np.zeros(scan.n_beams, dtype=bool)
        changed = False
        for i, (pose, pts, w) in enumerate(self._keyframes):
            q = laser_T_odom.apply(pts)
            p_pass = free_space_log_odds(q, Pose2D.identity(), scan, log_odds_hit=1.0, log_odds_static=0.0,
                                         log_odds_no_return=1.0, free_margin_m=self.map_free_margin_m,
                                         range_sigma_m=self.range_sigma_m,
                                         range_sigma_fraction=self.range_sigma_fraction,
                                         neighbour_beams=self.neighbour_beams)
            gone = p_pass > 0.5
            if gone.any():
                in_field, win, win_ok = beam_lookup(np.arctan2(q[gone, 1], q[gone, 0]), scan.angle_min_rad,
                                                    scan.angle_increment_rad, scan.n_beams, self.neighbour_beams)
                hit[win[in_field[:, None] & win_ok]] = True
                self._keyframes[i] = (pose, pts[~gone], w[~gone])
                changed = True
        if changed:
            self._rebuild_map()
        return hit[beams]

    def _register(self, stamp_s: float, pts: np.ndarray, predicted: Pose2D, coarse: bool = True) -> OdometryEstimate:
        if pts.shape[0] < self.min_inliers:
            return OdometryEstimate(stamp_s, predicted, False, reason=f"too few static returns ({pts.shape[0]})")
        kw = dict(max_iterations=self.max_iterations, tolerance=self.tolerance, min_inliers=self.min_inliers)
        start = predicted
        if coarse:
            res: IcpResult = refine_point_to_line(
                pts, self._target, self._tree, self._weights, predicted,
                max_correspondence_m=self.coarse_correspondence_m, huber_m=self.huber_m, **kw)
            if not res.converged:
                # the point-to-line basin is narrower: fall back on point-to-point for the coarse step
                res = icp_2d(pts, self._target, predicted, max_correspondence_m=self.coarse_correspondence_m,
                             target_tree=self._tree, **kw)
            start = res.target_T_source if res.converged else predicted
        res = refine_point_to_line(pts, self._target, self._tree, self._weights, start,
                                   max_iterations=self.max_iterations,
                                   max_correspondence_m=self.max_correspondence_m,
                                   tolerance=self.tolerance, min_inliers=self.min_inliers, huber_m=self.huber_m)
        ok = (res.converged and res.inlier_fraction >= self.min_inlier_fraction
              and res.rmse_m <= self.max_rmse_m)
        reason = res.reason
        if res.converged and not ok:
            reason = (f"weak alignment (inlier fraction {res.inlier_fraction:.2f}, "
                      f"rmse {res.rmse_m:.3f} m)")
        pose = res.target_T_source if ok else predicted
        return OdometryEstimate(stamp_s, pose, ok, res.n_inliers, res.inlier_fraction, res.rmse_m, reason)

    def _add_keyframe(self, odom_T_laser: Pose2D, pts_laser: np.ndarray) -> None:
        """Keep a keyframe: its returns in odom with their surface weights (from beam order)."""
        pts = odom_T_laser.apply(pts_laser)
        self._keyframes.append((odom_T_laser, pts, surface_weights(pts)))
        self._rebuild_map()

    def _rebuild_map(self) -> None:
        self._target = np.concatenate([k[1] for k in self._keyframes])
        self._weights = np.concatenate([k[2] for k in self._keyframes])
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
