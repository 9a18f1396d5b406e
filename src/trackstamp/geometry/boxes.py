"""Oriented 2D boxes (ground-truth objects): point-in-box and point-to-box distance, vectorised.

A box is its centre (x, y), heading ``yaw_rad`` (the length axis), ``length_m`` and
``width_m``. Every function takes M boxes as arrays and N points and answers for all (N, M)
pairs at once (the ``_paired`` functions: K points and K boxes, pair by pair, for pairs
gathered over many scans without a matrix per scan). ``margin_m`` grows the box by that much
on every side (a rectangle, not a rounded one: the length becomes ``length + 2 margin``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["points_in_box_frames", "points_in_boxes", "points_in_boxes_paired", "distance_points_to_boxes",
           "distance_points_to_boxes_paired"]


def _boxes(centers_m, yaw_rad, length_m, width_m):
    c = np.asarray(centers_m, dtype=np.float64).reshape(-1, 2)
    m = c.shape[0]
    yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=np.float64).reshape(-1), (m,))
    length = np.broadcast_to(np.asarray(length_m, dtype=np.float64).reshape(-1), (m,))
    width = np.broadcast_to(np.asarray(width_m, dtype=np.float64).reshape(-1), (m,))
    return c, yaw, length, width


def points_in_box_frames(points_m: np.ndarray, centers_m: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """(N, M, 2): each point in each box's own frame (x along the length, y along the width)."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(centers_m, dtype=np.float64).reshape(-1, 2)
    yaw = np.asarray(yaw_rad, dtype=np.float64).reshape(-1)
    d = p[:, None, :] - c[None, :, :]
    cs, sn = np.cos(yaw)[None, :], np.sin(yaw)[None, :]
    return np.stack([cs * d[..., 0] + sn * d[..., 1], -sn * d[..., 0] + cs * d[..., 1]], axis=-1)


def points_in_boxes(points_m: np.ndarray, centers_m: np.ndarray, yaw_rad: np.ndarray,
                    length_m: np.ndarray, width_m: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
    """(N, M) bool: point n lies in box m grown by ``margin_m`` (boundary included)."""
    c, yaw, length, width = _boxes(centers_m, yaw_rad, length_m, width_m)
    local = points_in_box_frames(points_m, c, yaw)
    return ((np.abs(local[..., 0]) <= 0.5 * length[None, :] + margin_m)
            & (np.abs(local[..., 1]) <= 0.5 * width[None, :] + margin_m))


def points_in_boxes_paired(points_m: np.ndarray, centers_m: np.ndarray, yaw_rad: np.ndarray,
                           length_m: np.ndarray, width_m: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
    """(K,) bool: point k lies in box k grown by ``margin_m``; the answers ``points_in_boxes``
    gives for those pairs (the same operations, element by element)."""
    local_x, local_y, length, width = _paired_local(points_m, centers_m, yaw_rad, length_m, width_m)
    return (np.abs(local_x) <= 0.5 * length + margin_m) & (np.abs(local_y) <= 0.5 * width + margin_m)


def distance_points_to_boxes(points_m: np.ndarray, centers_m: np.ndarray, yaw_rad: np.ndarray,
                             length_m: np.ndarray, width_m: np.ndarray,
                             margin_m: float = 0.0) -> np.ndarray:
    """(N, M) Euclidean distance from point n to the nearest point of box m (0 inside it)."""
    c, yaw, length, width = _boxes(centers_m, yaw_rad, length_m, width_m)
    local = points_in_box_frames(points_m, c, yaw)
    return _outside_distance(local[..., 0], local[..., 1], length[None, :], width[None, :], margin_m)


def distance_points_to_boxes_paired(points_m: np.ndarray, centers_m: np.ndarray, yaw_rad: np.ndarray,
                                    length_m: np.ndarray, width_m: np.ndarray,
                                    margin_m: float = 0.0) -> np.ndarray:
    """(K,) distance from point k to box k: the same figures as ``distance_points_to_boxes``
    gives for those pairs (the same operations, element by element)."""
    local_x, local_y, length, width = _paired_local(points_m, centers_m, yaw_rad, length_m, width_m)
    return _outside_distance(local_x, local_y, length, width, margin_m)


def _paired_local(points_m, centers_m, yaw_rad, length_m, width_m):
    """Point k in box k's frame (x, y) and box k's length and width, as ``points_in_box_frames``."""
    c, yaw, length, width = _boxes(centers_m, yaw_rad, length_m, width_m)
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] != c.shape[0]:
        raise ValueError(f"boxes, paired: {p.shape[0]} points for {c.shape[0]} boxes")
    d0, d1 = p[:, 0] - c[:, 0], p[:, 1] - c[:, 1]
    cs, sn = np.cos(yaw), np.sin(yaw)
    return cs * d0 + sn * d1, -sn * d0 + cs * d1, length, width


def _outside_distance(local_x, local_y, length, width, margin_m: float) -> np.ndarray:
    """Distance to a box from a point in the box's frame (0 inside)."""
    dx = np.maximum(np.abs(local_x) - (0.5 * length + margin_m), 0.0)
    dy = np.maximum(np.abs(local_y) - (0.5 * width + margin_m), 0.0)
    return np.hypot(dx, dy)
