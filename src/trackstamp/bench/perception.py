"""Perception benchmarks: per-scan cost of segmentation (against scipy's hierarchical
clustering, the peer), motion detection and scan odometry, on 361-beam 0.5° scans.

The scans are ray-cast here from a small street-like world (walls, parked-car boxes, poles,
walkers) seen from a car driving at 8 m/s, 37.5 Hz: the scan rate and beam count of the
paper's SICK LMS291 in its 0.5° mode. Times are CPU seconds per scan (``process_time``, one
BLAS thread), so that other work on the machine does not inflate them.

Targets: the issue asks for the whole front end (reading, detection, segmentation, tracking,
HMM) at >= 50x real time on one core, i.e. <= 1 / (37.5 * 50) s = 0.53 ms per scan. We budget
0.1 ms of it to segmentation and 0.15 ms to motion detection. Scan odometry (logs without a
pose) is outside that target; its target is real time (26.7 ms per scan).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from threadpoolctl import threadpool_limits

from trackstamp.bench.core import BenchResult, register
from trackstamp.perception.egomotion import ScanOdometry
from trackstamp.perception.motion import MotionDetector, valid_returns
from trackstamp.perception.segmentation import segment_batch, segment_scan, single_linkage_labels
from trackstamp.records import LaserScan, Pose2D

RATE_HZ = 37.5
N_BEAMS = 361
FRONT_END_BUDGET_MS = 1e3 / (RATE_HZ * 50.0)
SEGMENTATION_TARGET_MS = 0.1
MOTION_TARGET_MS = 0.15
ODOMETRY_TARGET_MS = 1e3 / RATE_HZ


def _world(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Segments (S, 4) and discs (D, 3) of a 200 m street with parked cars, poles, trees."""
    segs = [[-20.0, 8.0, 200.0, 8.0], [-20.0, -8.0, 200.0, -8.0]]
    for x in np.arange(0.0, 200.0, 9.0):  # parked cars as boxes on both kerbs
        for y0, side in ((4.5, 1.0), (-4.5, -1.0)):
            if rng.random() < 0.6:
                x0, x1, y1 = x, x + 4.4, y0 + side * 1.8
                segs += [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]
    poles = np.column_stack([rng.uniform(0, 200, 40), rng.choice([-6.5, 6.5], 40), rng.uniform(0.1, 0.5, 40)])
    return np.array(segs), poles


def _cast(pose: Pose2D, segs: np.ndarray, discs: np.ndarray, stamp_s: float,
          rng: np.random.Generator) -> LaserScan:
    a = pose.yaw_rad + np.deg2rad(np.linspace(-90.0, 90.0, N_BEAMS))
    o = np.array([pose.x_m, pose.y_m])
    d = np.column_stack([np.cos(a), np.sin(a)])
    p0, e = segs[:, :2], segs[:, 2:] - segs[:, :2]
    w = p0 - o
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / den
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / den
    best = np.where((np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1), t, np.inf).min(axis=1)
    c = discs[:, :2] - o
    b = d @ c.T
    disc2 = b * b - (np.sum(c * c, axis=1)[None, :] - discs[None, :, 2] ** 2)
    with np.errstate(invalid="ignore"):
        tc = b - np.sqrt(disc2)
    best = np.minimum(best, np.where((disc2 >= 0) & (tc > 0), tc, np.inf).min(axis=1))
    best = best + rng.normal(0.0, 0.01, N_BEAMS)
    best = np.where(best <= 80.0, best, np.inf)
    return LaserScan(stamp_s, -np.pi / 2, np.pi / (N_BEAMS - 1), best, 0.05, 80.0)


def _sequence(n_scans: int, seed: int = 7) -> tuple[list[LaserScan], list[Pose2D]]:
    rng = np.random.default_rng(seed)
    segs, poles = _world(rng)
    walkers0 = np.column_stack([rng.uniform(0, 200, 20), rng.uniform(-7, 7, 20)])
    walkers_v = rng.normal(0, 1.2, (20, 2))
    scans, poses = [], []
    for k in range(n_scans):
        t = k / RATE_HZ
        pose = Pose2D(8.0 * t, -2.0 + 0.3 * np.sin(0.2 * t), 0.06 * np.cos(0.2 * t))
        walkers = np.column_stack([walkers0 + walkers_v * t, np.full(20, 0.25)])
        scans.append(_cast(pose, segs, np.vstack([poles, walkers]), t, rng))
        poses.append(pose)
    return scans, poses


def _cpu_per_item_ms(fn, items) -> float:
    t0 = time.process_time()
    for it in items:
        fn(it)
    return 1e3 * (time.process_time() - t0) / max(len(items), 1)


@register("perception.segmentation")
def bench_segmentation(quick: bool) -> list[BenchResult]:
    scans, _ = _sequence(60 if quick else 400)
    returns = [valid_returns(s) for s in scans]
    pts = [r[0] for r in returns]
    with threadpool_limits(1):
        single_linkage_labels(pts[0], 0.3)  # load (or compile) the compiled kernel outside the timing
        ours = _cpu_per_item_ms(lambda p: single_linkage_labels(p, 0.3), pts)
        peer = _cpu_per_item_ms(lambda p: fcluster(linkage(p, method="single"), t=0.3, criterion="distance"), pts)
        records = _cpu_per_item_ms(lambda r: segment_scan(r[0], r[1], None, 0.0), returns)
        batch = _cpu_per_item_ms(lambda r: segment_batch(r[0], r[1], None, 0.0), returns)
    n_pts = float(np.mean([p.shape[0] for p in pts]))
    n_seg = float(np.mean([len(segment_scan(r[0], r[1], None, 0.0)) for r in returns[:20]]))
    peer_name = "scipy.cluster.hierarchy linkage(single) + fcluster(0.3, distance)"
    return [
        BenchResult(f"single-linkage labels, {N_BEAMS}-beam scans ({n_pts:.0f} returns)", "time per scan",
                    "ms", ours, peer_name, peer, target=SEGMENTATION_TARGET_MS, lower_is_better=True),
        BenchResult(f"segment_scan with Segment records ({n_seg:.0f} per scan)", "time per scan", "ms",
                    records, None, None, target=SEGMENTATION_TARGET_MS, lower_is_better=True),
        BenchResult("segment_batch (the front end's segmenter: arrays, records on demand)", "time per scan",
                    "ms", batch, "segment_scan with records", records, target=SEGMENTATION_TARGET_MS,
                    lower_is_better=True),
    ]


def _walker_tracks(seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """(start positions (20, 2), velocities (20, 2)) of ``_sequence``'s walkers (same draws)."""
    rng = np.random.default_rng(seed)
    _world(rng)
    walkers0 = np.column_stack([rng.uniform(0, 200, 20), rng.uniform(-7, 7, 20)])
    return walkers0, rng.normal(0, 1.2, (20, 2))


@register("perception.motion")
def bench_motion(quick: bool) -> list[BenchResult]:
    """CPU per scan, and per-return precision / recall of ``P(dynamic) > 0.6`` for "on a walker
    moving faster than 0.3 m/s" (returns within 0.1 m of its disc; the first scans, without a
    full history, are left out)."""
    scans, poses = _sequence(80 if quick else 400)
    det = MotionDetector()
    probs = []
    with threadpool_limits(1):
        t0 = time.process_time()
        for s, p in zip(scans, poses, strict=True):
            probs.append(det.update(s, p))
        ms = 1e3 * (time.process_time() - t0) / len(scans)
    w0, wv = _walker_tracks()
    moving = np.hypot(*wv.T) > 0.3
    flagged, on = [], []
    for k in range(20, len(scans)):
        pts = poses[k].apply(valid_returns(scans[k])[0])
        w = w0 + wv * scans[k].stamp_s
        d = np.hypot(pts[:, None, 0] - w[None, :, 0], pts[:, None, 1] - w[None, :, 1])
        on.append((d[:, moving] < 0.35).any(axis=1))
        flagged.append(probs[k] > 0.6)
    on_a, fl_a = np.concatenate(on), np.concatenate(flagged)
    precision = 100.0 * float((on_a & fl_a).sum()) / max(int(fl_a.sum()), 1)
    recall = 100.0 * float((on_a & fl_a).sum()) / max(int(on_a.sum()), 1)
    name = f"motion detection, {det.n_previous_scans} earlier scans, {N_BEAMS} beams"
    return [BenchResult(name, "time per scan", "ms", ms, None, None, target=MOTION_TARGET_MS, lower_is_better=True),
            BenchResult(f"{name}: returns on moving walkers", "precision of P > 0.6", "%", precision, None, None,
                        target=None, lower_is_better=False),
            BenchResult(f"{name}: returns on moving walkers", "recall of P > 0.6", "%", recall, None, None,
                        target=None, lower_is_better=False)]


@register("perception.egomotion")
def bench_egomotion(quick: bool) -> list[BenchResult]:
    scans, poses = _sequence(80 if quick else 400)
    odo, det = ScanOdometry(), MotionDetector()
    est = []
    with threadpool_limits(1):
        t0 = time.process_time()
        for s in scans:
            pred = odo.predict(s.stamp_s)
            p_dyn = det.update(s, pred)
            e = odo.update(s, p_dyn)
            det.set_last_pose(e)
            est.append(e)
        ms = 1e3 * (time.process_time() - t0) / len(scans)
    g0, e0 = poses[0], est[0]
    true_end = g0.inverse().compose(poses[-1])
    est_end = e0.inverse().compose(est[-1])
    dist = float(np.sum(np.hypot(*np.diff([[p.x_m, p.y_m] for p in poses], axis=0).T)))
    drift = float(np.hypot(true_end.x_m - est_end.x_m, true_end.y_m - est_end.y_m)) / dist
    return [
        BenchResult("scan odometry + motion detection (no pose in the log)", "time per scan", "ms", ms,
                    None, None, target=ODOMETRY_TARGET_MS, lower_is_better=True),
        BenchResult(f"scan odometry drift over {dist:.0f} m", "end error / distance", "%", 100.0 * drift,
                    None, None, target=1.0, lower_is_better=True),
    ]
