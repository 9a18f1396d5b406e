"""A tiny 2D ray caster for perception tests: walls (segments) and discs, seen from a laser pose."""

from __future__ import annotations

import numpy as np

from trackstamp.records import LaserScan, Pose2D


def cast(odom_T_laser: Pose2D, segments: np.ndarray, discs: np.ndarray, *, stamp_s: float,
         n_beams: int = 361, fov_rad: float = np.pi, range_max_m: float = 30.0,
         noise_m: float = 0.0, rng: np.random.Generator | None = None) -> LaserScan:
    """Scan of walls ``segments`` (S, 4: x0 y0 x1 y1) and ``discs`` (D, 3: x y radius), in odom.

    Beams that hit nothing within ``range_max_m`` are +inf (no return).
    """
    angle_min = -0.5 * fov_rad
    inc = fov_rad / (n_beams - 1) if fov_rad < 2 * np.pi else 2 * np.pi / n_beams
    a = odom_T_laser.yaw_rad + angle_min + inc * np.arange(n_beams)
    o = np.array([odom_T_laser.x_m, odom_T_laser.y_m])
    d = np.column_stack([np.cos(a), np.sin(a)])  # (B, 2)
    best = np.full(n_beams, np.inf)
    seg = np.asarray(segments, float).reshape(-1, 4)
    if seg.size:
        p0, p1 = seg[:, :2], seg[:, 2:]
        e = p1 - p0  # (S, 2)
        w = p0 - o  # (S, 2)
        den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (B, S)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / den
            u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / den
        ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
    dsc = np.asarray(discs, float).reshape(-1, 3)
    if dsc.size:
        c = dsc[:, :2] - o  # (D, 2)
        b = d @ c.T  # (B, D)
        disc2 = b * b - (np.sum(c * c, axis=1)[None, :] - dsc[None, :, 2] ** 2)
        with np.errstate(invalid="ignore"):
            t = b - np.sqrt(disc2)
        ok = (disc2 >= 0) & (t > 0)
        best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
    if noise_m and rng is not None:
        best = best + rng.normal(0, noise_m, n_beams)
    best = np.where(best <= range_max_m, best, np.inf)
    return LaserScan(stamp_s=stamp_s, angle_min_rad=angle_min, angle_increment_rad=inc, ranges_m=best,
                     range_min_m=0.05, range_max_m=range_max_m)


def room(half_size_m: float = 10.0) -> np.ndarray:
    h = half_size_m
    return np.array([[-h, -h, h, -h], [h, -h, h, h], [h, h, -h, h], [-h, h, -h, -h]], float)


def box_outline(cx: float, cy: float, yaw: float, length: float, width: float) -> np.ndarray:
    """The four sides (4, 4: x0 y0 x1 y1) of a ``length`` x ``width`` box centred at (cx, cy)."""
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]]) * np.array([length, width])
    corners = local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])
    return np.hstack([corners, np.roll(corners, -1, axis=0)])
