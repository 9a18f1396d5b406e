"""Synthetic laser tracks of a car, a pedestrian and a bike, with known shape, pose and speed.

A tiny ray caster for the stamp stage's own tests, benchmarks and pictures (generate, then
recover): it is not the project simulator (``trackstamp.sim``), which writes whole logs. Objects
are outlines (a box for a car or a bike, two leg discs for a pedestrian) moving on a gentle arc
past a laser; each scan casts the beams that can reach the object and keeps the first hits,
with Gaussian range noise. Segments come out in the fixed (odom) frame with the laser origin of
each scan, exactly what ``build_stamp`` takes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackstamp.records import Pose2D

#: (length_m, width_m) of the box outlines; pedestrians are two leg discs instead.
BOX_SIZE_M = {"car": (4.5, 1.8), "bike": (1.8, 0.35)}
#: typical speeds (m/s) drawn uniformly for each kind
SPEED_RANGE_MPS = {"car": (5.0, 11.0), "bike": (3.0, 6.0), "pedestrian": (0.8, 1.8)}
LEG_RADIUS_M = 0.07
LEG_STRIDE_M = 0.35


@dataclass(frozen=True)
class SyntheticTrack:
    """One object's track: ``segments_odom[k]`` (N_k, 2) first hits at scan k, laser origin
    ``sensor_origins_odom[k]``, object pose ``odom_T_object[k]``, ground speed ``speed_mps``."""

    kind: str
    segments_odom: list[np.ndarray]
    sensor_origins_odom: np.ndarray
    odom_T_object: list[Pose2D]
    speed_mps: float
    stamps_s: np.ndarray


def _ray_box_ranges(origin: np.ndarray, dirs: np.ndarray, pose: Pose2D, length: float,
                    width: float) -> np.ndarray:
    """(B,) range to the first hit of each unit ray on the box (inf if none): slab method."""
    c, s = np.cos(pose.yaw_rad), np.sin(pose.yaw_rad)
    rot_t = np.array([[c, s], [-s, c]])
    o = rot_t @ (origin - np.array([pose.x_m, pose.y_m]))
    d = dirs @ rot_t.T
    half = np.array([length / 2, width / 2])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (-half - o) * inv
        t2 = (half - o) * inv
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tmax >= tmin) & (tmin > 0)
    return np.where(hit, tmin, np.inf)


def _ray_disc_ranges(origin: np.ndarray, dirs: np.ndarray, centres: np.ndarray,
                     radius: float) -> np.ndarray:
    """(B,) range to the first hit of each unit ray on any of the (C, 2) discs."""
    oc = origin[None, :] - centres  # (C, 2)
    b = dirs @ oc.T  # (B, C)
    cc = np.sum(oc * oc, axis=1) - radius**2  # (C,)
    disc = b * b - cc[None, :]
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    t = np.where((disc >= 0) & (t > 0), t, np.inf)
    return t.min(axis=1)


def synthetic_track(kind: str, rng: np.random.Generator, *, n_scans: int = 40,
                    dt_s: float = 0.1, speed_mps: float | None = None,
                    range_to_path_m: float | None = None, angle_res_rad: float = np.deg2rad(0.5),
                    range_noise_m: float = 0.01, sensor_speed_mps: float = 0.0) -> SyntheticTrack:
    """Simulate ``n_scans`` scans of one object of ``kind`` (car, pedestrian, bike).

    The object starts beside the laser at a lateral offset ``range_to_path_m`` (random 4-12 m),
    heads roughly across the field of view on an arc, and moves at ``speed_mps`` (random in
    ``SPEED_RANGE_MPS``); the laser moves forward at ``sensor_speed_mps``. Scans where no beam
    hits are dropped, so the track may have fewer than ``n_scans`` segments.
    """
    if kind not in SPEED_RANGE_MPS:
        raise ValueError(f"unknown kind {kind!r}")
    v = float(rng.uniform(*SPEED_RANGE_MPS[kind])) if speed_mps is None else float(speed_mps)
    lat = float(rng.uniform(4.0, 12.0)) if range_to_path_m is None else float(range_to_path_m)
    heading = float(rng.uniform(-0.4, 0.4)) + (0.0 if rng.random() < 0.5 else np.pi)
    turn = float(rng.uniform(-0.1, 0.1))  # rad/s
    span = v * n_scans * dt_s
    start_along = -np.cos(heading) * span / 2
    x0 = np.array([start_along, lat if rng.random() < 0.5 else -lat])
    phase0 = rng.uniform(0, 2 * np.pi)
    segs: list[np.ndarray] = []
    origins: list[np.ndarray] = []
    poses: list[Pose2D] = []
    stamps: list[float] = []
    pos = x0.copy()
    yaw = heading
    for k in range(n_scans):
        t = k * dt_s
        origin = np.array([sensor_speed_mps * t, 0.0])
        pose = Pose2D(float(pos[0]), float(pos[1]), float(yaw))
        rel = np.array([pose.x_m, pose.y_m]) - origin
        dist = float(np.hypot(*rel))
        bearing = float(np.arctan2(rel[1], rel[0]))
        reach = np.arcsin(min(1.0, 3.0 / max(dist, 3.0)))
        m = int(np.ceil(reach / angle_res_rad))
        fan = np.round(bearing / angle_res_rad) * angle_res_rad + angle_res_rad * np.arange(-m, m + 1)
        dirs = np.column_stack([np.cos(fan), np.sin(fan)])
        if kind == "pedestrian":
            swing = LEG_STRIDE_M / 2 * np.sin(phase0 + 2 * np.pi * 0.9 * v * t / 1.0)
            fwd = np.array([np.cos(yaw), np.sin(yaw)])
            left = np.array([-np.sin(yaw), np.cos(yaw)])
            centres = np.vstack([pos + swing * fwd + 0.12 * left, pos - swing * fwd - 0.12 * left])
            r = _ray_disc_ranges(origin, dirs, centres, LEG_RADIUS_M)
        else:
            length, width = BOX_SIZE_M[kind]
            r = _ray_box_ranges(origin, dirs, pose, length, width)
        hit = np.isfinite(r)
        if hit.any():
            rr = r[hit] + rng.normal(0.0, range_noise_m, int(hit.sum()))
            segs.append(origin + dirs[hit] * rr[:, None])
            origins.append(origin)
            poses.append(pose)
            stamps.append(t)
        pos = pos + v * dt_s * np.array([np.cos(yaw), np.sin(yaw)])
        yaw = yaw + turn * dt_s
    return SyntheticTrack(kind, segs, np.array(origins).reshape(-1, 2), poses, v,
                          np.array(stamps))


def synthetic_feature_table(n_per_class: int | dict[str, int], seed: int = 0, *,
                            n_scans: int = 40, dt_s: float = 0.1):
    """(features DataFrame with the 9 ``FEATURE_NAMES`` columns, labels (n,) str) of stamps
    built from synthetic tracks: ``n_per_class`` tracks of each of car, pedestrian, bike (or a
    dict kind -> count), in a shuffled order, seeded."""
    import pandas as pd

    from trackstamp.stamps.build import build_stamp
    from trackstamp.stamps.features import FEATURE_NAMES, stamp_features

    rng = np.random.default_rng(seed)
    counts = (n_per_class if isinstance(n_per_class, dict)
              else dict.fromkeys(("bike", "pedestrian", "car"), n_per_class))
    kinds = [k for k, n in counts.items() for _ in range(n)]
    kinds = [kinds[i] for i in rng.permutation(len(kinds))]
    rows, labels = [], []
    for kind in kinds:
        tr = synthetic_track(kind, rng, n_scans=n_scans, dt_s=dt_s)
        res = build_stamp(tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps,
                          stamps_s=tr.stamps_s)
        if not res.ok:
            continue
        rows.append(stamp_features(res.stamp))
        labels.append(kind)
    return pd.DataFrame(np.array(rows).reshape(-1, len(FEATURE_NAMES)),
                        columns=list(FEATURE_NAMES)), np.array(labels)
