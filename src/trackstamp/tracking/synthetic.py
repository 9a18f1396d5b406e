"""Synthetic tracking scenes: known trajectories -> laser segments with ground truth.

A small stand-alone scene generator for the tracker's tests and benchmark (the full simulator,
``trackstamp.sim``, writes whole logs; the tracker must not depend on it). Targets move in the
odom frame: cars and bikes are boxes, pedestrians are two swinging legs (circles). A 2D laser
on the (possibly moving) ego vehicle ray-casts them together with static walls and bushes, so
segments are the *near sides* of boxes and legs, with occlusion, range noise and dropped
returns. Segments are cut where consecutive returns are more than ``gap_m`` apart (single
linkage on an ordered scan). The motion detector is stood in for by per-segment P(dynamic):
a moving target's segment is flagged dynamic with probability ``p_flag_moving``, a static
one with ``p_flag_static`` (``p_flag_noisy`` for the designated noisy bushes).

Truth: a Contract-2 ground-truth table (box centres in base_link) for every target that got at
least one return in the scan, and each segment's majority object id (-1 = static world).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from trackstamp.records import Pose2D, Segment

_SIZES = {"car": (4.4, 1.8), "bike": (1.8, 0.6)}
_MAX_TURN = {"pedestrian": 1.5, "bike": 0.8, "car": 0.5}
_SPEEDS = {"pedestrian": (0.8, 1.8), "bike": (3.0, 6.0), "car": (5.0, 10.0)}


@dataclass(frozen=True)
class SyntheticScan:
    """One scan: its segments (base_link), ego pose, and each segment's true object id."""

    stamp_s: float
    odom_T_base: Pose2D
    segments: list[Segment]
    segment_object_ids: np.ndarray


@dataclass(frozen=True)
class SyntheticScene:
    scans: list[SyntheticScan]
    groundtruth: pd.DataFrame
    """Contract 2 columns plus ``moving`` (bool) and ``n_returns``."""


def _ray_boxes(origin: np.ndarray, dirs: np.ndarray, centers: np.ndarray, yaws: np.ndarray,
               sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B,) nearest hit range over boxes and (B,) index of the box hit (-1)."""
    b = dirs.shape[0]
    if centers.shape[0] == 0:
        return np.full(b, np.inf), np.full(b, -1)
    hl, hw = sizes[:, 0] / 2, sizes[:, 1] / 2
    corners_local = np.stack([np.stack([hl, hw], -1), np.stack([-hl, hw], -1),
                              np.stack([-hl, -hw], -1), np.stack([hl, -hw], -1)], 1)  # (N,4,2)
    c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
    cx = centers[:, None, 0] + c * corners_local[..., 0] - s * corners_local[..., 1]
    cy = centers[:, None, 1] + s * corners_local[..., 0] + c * corners_local[..., 1]
    a = np.stack([cx, cy], -1)
    bb = np.roll(a, -1, axis=1)
    a = a.reshape(-1, 2)
    e = bb.reshape(-1, 2) - a
    owner = np.repeat(np.arange(centers.shape[0]), 4)
    return _ray_segments(origin, dirs, a, e, owner)


def _ray_segments(origin, dirs, a, e, owner):
    # origin + t d = a + u e ; solve for t, u
    w = a - origin  # (E,2)
    den = dirs[:, None, 0] * (-e[None, :, 1]) - dirs[:, None, 1] * (-e[None, :, 0])  # d x (-e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * (-e[None, :, 1]) - w[None, :, 1] * (-e[None, :, 0])) / den
        u = (dirs[:, None, 0] * w[None, :, 1] - dirs[:, None, 1] * w[None, :, 0]) / den
    ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    t = np.where(ok, t, np.inf)
    k = np.argmin(t, axis=1)
    r = t[np.arange(dirs.shape[0]), k]
    return r, np.where(np.isfinite(r), owner[k], -1)


def _ray_circles(origin, dirs, centers, radii):
    b = dirs.shape[0]
    if centers.shape[0] == 0:
        return np.full(b, np.inf), np.full(b, -1)
    w = centers - origin
    proj = dirs @ w.T  # (B,C)
    d2 = (w ** 2).sum(-1)[None] - proj ** 2
    disc = radii[None] ** 2 - d2
    with np.errstate(invalid="ignore"):
        t = proj - np.sqrt(disc)
    t = np.where((disc >= 0) & (t > 0), t, np.inf)
    k = np.argmin(t, axis=1)
    r = t[np.arange(b), k]
    return r, np.where(np.isfinite(r), k, -1)


def make_scene(
    n_targets: int = 20,
    duration_s: float = 10.0,
    rate_hz: float = 37.5,
    seed: int = 0,
    classes: tuple[str, ...] = ("pedestrian", "bike", "car"),
    class_weights: tuple[float, ...] = (0.5, 0.2, 0.3),
    area_x_m: tuple[float, float] = (3.0, 28.0),
    area_y_m: tuple[float, float] = (-18.0, 18.0),
    ego_speed_mps: float = 0.0,
    n_beams: int = 361,
    range_sigma_m: float = 0.015,
    p_drop_return: float = 0.02,
    p_miss_segment: float = 0.03,
    p_flag_moving: float = 0.85,
    p_flag_static: float = 0.002,
    n_bushes: int = 6,
    n_noisy_bushes: int = 2,
    p_flag_noisy: float = 0.08,
    gap_m: float = 0.3,
    stop_fraction: float = 0.0,
    trajectories: list[dict] | None = None,
) -> SyntheticScene:
    """Simulate ``duration_s`` of scans. Targets wander with piecewise-constant turn rates and
    steer back (bounded turn rate per class) into the area (odom frame, x relative to the ego); ``stop_fraction`` of the targets stand
    still for the middle third of the run. ``trajectories`` overrides the random targets: each
    a dict with ``label``, ``xy0`` (2,), ``vel`` (2,) (straight lines, no bouncing)."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    n_steps = int(round(duration_s * rate_hz))
    if trajectories is not None:
        labels = [tr["label"] for tr in trajectories]
        pos = np.array([tr["xy0"] for tr in trajectories], dtype=float)
        vel = np.array([tr["vel"] for tr in trajectories], dtype=float)
        bounce = False
    else:
        labels = list(rng.choice(classes, size=n_targets, p=np.asarray(class_weights) / np.sum(class_weights)))
        pos = np.column_stack([rng.uniform(*area_x_m, n_targets), rng.uniform(*area_y_m, n_targets)])
        sp = np.array([rng.uniform(*_SPEEDS[lab]) for lab in labels])
        hd = rng.uniform(-np.pi, np.pi, n_targets)
        vel = np.column_stack([sp * np.cos(hd), sp * np.sin(hd)])
        bounce = True
    n = len(labels)
    is_ped = np.array([lab == "pedestrian" for lab in labels], dtype=bool)
    sizes = np.array([_SIZES.get(lab, (0.5, 0.5)) for lab in labels])
    turn = np.zeros(n)
    max_turn = np.array([_MAX_TURN[lab] for lab in labels])
    stops = rng.random(n) < stop_fraction
    phase = rng.uniform(0, 2 * np.pi, n)
    # static world: two walls far away and bushes
    walls_a = np.array([[area_x_m[1] + 6.0, area_y_m[0] - 10], [area_x_m[0] - 2, area_y_m[1] + 6.0]])
    walls_e = np.array([[0.0, area_y_m[1] - area_y_m[0] + 20], [area_x_m[1] - area_x_m[0] + 60, 0.0]])
    bush_c = np.column_stack([rng.uniform(*area_x_m, n_bushes), rng.uniform(*area_y_m, n_bushes)])
    bush_r = rng.uniform(0.25, 0.6, n_bushes)
    bush_noisy = np.arange(n_bushes) < n_noisy_bushes
    angles = np.linspace(-np.pi / 2, np.pi / 2, n_beams)

    scans: list[SyntheticScan] = []
    gt_rows: list[tuple] = []
    for k in range(n_steps):  # time steps of the simulated world
        t_s = k * dt
        ego = Pose2D(ego_speed_mps * t_s, 0.0, 0.0)
        moving = ~(stops & (k > n_steps / 3) & (k < 2 * n_steps / 3))
        if k:
            if bounce:
                # wander: piecewise-constant turn rates; steer back smoothly (bounded turn rate)
                # towards the area's centre when outside it, as a driver or walker would
                change = rng.random(n) < dt / 3.0
                turn = np.where(change, rng.normal(0, 0.15, n), turn)
                centre = np.array([np.mean(area_x_m) + ego.x_m, np.mean(area_y_m)])
                lo = np.array([area_x_m[0] + ego.x_m, area_y_m[0]])
                hi = np.array([area_x_m[1] + ego.x_m, area_y_m[1]])
                outside = np.any((pos < lo) | (pos > hi), axis=1)
                hd = np.arctan2(vel[:, 1], vel[:, 0])
                to_c = np.arctan2(centre[1] - pos[:, 1], centre[0] - pos[:, 0])
                err = (to_c - hd + np.pi) % (2 * np.pi) - np.pi
                w = np.where(outside, np.clip(2.0 * err, -max_turn, max_turn), np.clip(turn, -max_turn, max_turn))
                c, s = np.cos(w * dt), np.sin(w * dt)
                vel = np.column_stack([c * vel[:, 0] - s * vel[:, 1], s * vel[:, 0] + c * vel[:, 1]])
            pos = pos + vel * dt * moving[:, None]
        yaw = np.arctan2(vel[:, 1], vel[:, 0])
        phase = phase + moving * np.hypot(vel[:, 0], vel[:, 1]) * dt / 0.7 * np.pi
        origin = np.array([ego.x_m, ego.y_m])
        dirs = np.column_stack([np.cos(angles + ego.yaw_rad), np.sin(angles + ego.yaw_rad)])
        # boxes (non-pedestrians)
        box = ~is_ped
        r_box, i_box = _ray_boxes(origin, dirs, pos[box], yaw[box], sizes[box])
        box_ids = np.flatnonzero(box)
        # legs
        ped_ids = np.flatnonzero(is_ped)
        hd = yaw[ped_ids]
        fwd = np.column_stack([np.cos(hd), np.sin(hd)])
        lat = np.column_stack([-np.sin(hd), np.cos(hd)])
        swing = 0.25 * np.sin(phase[ped_ids])[:, None] * moving[ped_ids, None]
        legs = np.concatenate([pos[ped_ids] + 0.1 * lat + swing * fwd, pos[ped_ids] - 0.1 * lat - swing * fwd])
        leg_owner = np.concatenate([ped_ids, ped_ids])
        r_leg, i_leg = _ray_circles(origin, dirs, legs, np.full(legs.shape[0], 0.07))
        r_bush, i_bush = _ray_circles(origin, dirs, bush_c, bush_r)
        r_wall, _ = _ray_segments(origin, dirs, walls_a, walls_e, np.arange(2))
        allr = np.stack([r_box, r_leg, r_bush, r_wall])
        which = np.argmin(allr, axis=0)
        rng_m = allr[which, np.arange(n_beams)]
        obj = np.full(n_beams, -1)
        if box_ids.size:
            obj[which == 0] = box_ids[np.maximum(i_box[which == 0], 0)]
        if leg_owner.size:
            obj[which == 1] = leg_owner[np.maximum(i_leg[which == 1], 0)]
        bush_hit = np.where(which == 2, i_bush, -1)
        valid = np.isfinite(rng_m) & (rng_m < 80.0) & (rng.random(n_beams) >= p_drop_return)
        rng_m = rng_m + range_sigma_m * rng.standard_normal(n_beams)
        pts_odom = origin + rng_m[:, None] * dirs
        idx = np.flatnonzero(valid)
        segments: list[Segment] = []
        seg_obj: list[int] = []
        if idx.size:
            p = pts_odom[idx]
            cut = np.flatnonzero(np.hypot(*(p[1:] - p[:-1]).T) > gap_m) + 1
            base_pts = ego.inverse().apply(p)
            for g in np.split(np.arange(idx.size), cut):  # segments of one scan
                ids = obj[idx[g]]
                vals, cnt = np.unique(ids, return_counts=True)
                oid = int(vals[np.argmax(cnt)])
                if rng.random() < p_miss_segment:
                    continue
                if oid >= 0 and moving[oid]:
                    flag = rng.random() < p_flag_moving
                else:
                    bh = bush_hit[idx[g]]
                    noisy = bool(n_bushes) and bool(np.any((bh >= 0) & bush_noisy[np.maximum(bh, 0)]))
                    flag = rng.random() < (p_flag_noisy if noisy else p_flag_static)
                lo, hi = (0.7, 0.95) if flag else (0.05, 0.4)
                pd_ = np.clip(rng.uniform(lo, hi) + 0.03 * rng.standard_normal(g.size), 0, 1)
                segments.append(Segment(stamp_s=t_s, points_base_m=base_pts[g], beam_indices=idx[g],
                                        p_dynamic=pd_))
                seg_obj.append(oid)
        scans.append(SyntheticScan(t_s, ego, segments, np.array(seg_obj, dtype=np.int64)))
        counts = np.bincount(obj[valid & (obj >= 0)], minlength=n)
        inv = ego.inverse()
        cb = inv.apply(pos)
        for i in np.flatnonzero(counts > 0):
            gt_rows.append((t_s, int(i), labels[i], cb[i, 0], cb[i, 1], float(yaw[i] - ego.yaw_rad),
                            float(sizes[i, 0]), float(sizes[i, 1]),
                            float(np.hypot(*vel[i]) * moving[i]), bool(moving[i]), int(counts[i])))
    gt = pd.DataFrame(gt_rows, columns=["t_s", "object_id", "label", "x_m", "y_m", "yaw_rad", "length_m",
                                        "width_m", "speed_mps", "moving", "n_returns"])
    return SyntheticScene(scans, gt)


def box_distance_m(px: np.ndarray, py: np.ndarray, gt: pd.DataFrame) -> np.ndarray:
    """(len(gt), len(px)) distance from points to the ground-truth boxes (0 inside)."""
    c, s = np.cos(gt["yaw_rad"].to_numpy()), np.sin(gt["yaw_rad"].to_numpy())
    dx = px[None, :] - gt["x_m"].to_numpy()[:, None]
    dy = py[None, :] - gt["y_m"].to_numpy()[:, None]
    lx = np.abs(c[:, None] * dx + s[:, None] * dy) - gt["length_m"].to_numpy()[:, None] / 2
    ly = np.abs(-s[:, None] * dx + c[:, None] * dy) - gt["width_m"].to_numpy()[:, None] / 2
    return np.hypot(np.maximum(lx, 0), np.maximum(ly, 0))


def clear_mot(observations: pd.DataFrame, groundtruth: pd.DataFrame, match_threshold_m: float = 1.0,
              max_range_m: float | None = 30.0) -> dict:
    """CLEAR MOT (motmetrics) of ``observations`` (t_s, track_id, x_m, y_m in base_link) against
    ``groundtruth`` (Contract 2), distance to the box (0 inside), within ``max_range_m``.

    A local stand-in for ``trackstamp.evaluation.metrics.evaluate_tracking`` so the tracker's
    tests and benchmark do not depend on the evaluation stage.
    """
    import motmetrics as mm

    acc = mm.MOTAccumulator(auto_id=False)
    gt = groundtruth
    if max_range_m is not None:
        gt = gt[np.hypot(gt["x_m"], gt["y_m"]) <= max_range_m]
    obs_by_t = {t: g for t, g in observations.groupby("t_s")} if len(observations) else {}
    gt_by_t = {t: g for t, g in gt.groupby("t_s")}
    frames = sorted(set(gt_by_t) | set(obs_by_t))
    for f, t in enumerate(frames):
        g = gt_by_t.get(t, gt.iloc[:0])
        o = obs_by_t.get(t, observations.iloc[:0])
        if max_range_m is not None and len(o):
            # observations far beyond the evaluated range are not scored (a margin for box size)
            o = o[np.hypot(o["x_m"], o["y_m"]) <= max_range_m + 3.0]
        d = box_distance_m(o["x_m"].to_numpy(), o["y_m"].to_numpy(), g) if len(g) and len(o) else \
            np.zeros((len(g), len(o)))
        d = np.where(d <= match_threshold_m, d, np.nan)
        acc.update(g["object_id"].tolist(), o["track_id"].tolist(), d, frameid=f)
    mh = mm.metrics.create()
    summ = mh.compute(acc, metrics=["mota", "motp", "idf1", "num_switches", "num_false_positives",
                                    "num_misses", "num_objects", "num_unique_objects"], name="all")
    return {k: float(v) for k, v in summ.iloc[0].items()}
