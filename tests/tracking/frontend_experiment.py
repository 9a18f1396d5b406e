"""Experiment helper (not a test module): the whole front end on a simulated log.

simulate_log -> open_log -> MotionDetector -> segment_scan -> Tracker -> evaluate_tracking.
Run: ``/work/venv/bin/python tests/tracking/frontend_experiment.py OUT_DIR campus 60 SEED [JSON]``
(JSON: config overrides, e.g. ``'{"tracker": {"max_unpersistent_s": 5}}'``). Prints CLEAR MOT of
moving objects within 30 m against all ground truth, within the laser's 180 deg, and against
the rows whose box (grown 0.3 m) holds at least one return of the scan ("visible").
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.config import TrackstampConfig
from trackstamp.tracking.tracker import Tracker


def run_frontend(log: Path, cfg: TrackstampConfig | None = None) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    from trackstamp.io.rosbag import open_log
    from trackstamp.perception.motion import MotionDetector
    from trackstamp.perception.segmentation import segment_scan
    from trackstamp.records import Pose2D

    cfg = cfg or TrackstampConfig()
    tracker = Tracker.from_config(cfg.tracker, cfg.persistency)
    motion = MotionDetector.from_config(cfg.motion)
    rows = []
    scans_base: dict[int, np.ndarray] = {}
    t_track = 0.0
    n = 0
    with open_log(log) as reader:
        base_T_laser = reader.calibration.base_T_laser.to_pose2d()
        for frame in reader.frames():
            pose = frame.odom_T_base or Pose2D.identity()
            odom_T_laser = pose.compose(base_T_laser)
            pdyn = motion.update(frame.scan, odom_T_laser)
            pts = frame.scan.points_laser()
            scans_base[int(round(frame.stamp_s * 1e6))] = base_T_laser.apply(pts)
            beams = np.flatnonzero(frame.scan.valid)
            segs = segment_scan(pts, beams, pdyn, frame.stamp_s, cfg.segmentation.distance_threshold_m,
                                cfg.segmentation.min_points, base_T_laser=base_T_laser)
            t0 = time.perf_counter()
            obs = tracker.step(frame.stamp_s, segs, pose)
            t_track += time.perf_counter() - t0
            n += 1
            for o in obs:
                c = o.segment.centroid_base_m
                rows.append((o.stamp_s, o.track_id, c[0], c[1], o.segment.n_points, o.persistency))
    summ = tracker.finish()
    tracks = pd.DataFrame([s.__dict__ for s in summ])
    obs = pd.DataFrame(rows, columns=["t_s", "track_id", "x_m", "y_m", "n_points", "persistency_k"])
    pers = dict(zip(tracks.track_id, tracks.persistent, strict=True)) if len(tracks) else {}
    obs["persistent"] = obs.track_id.map(pers).fillna(False).astype(bool)
    return obs, tracks, {"tracker_ms_per_scan": 1000 * t_track / max(n, 1), "n_scans": n,
                         "scans_base": scans_base}


def visible_returns(gt: pd.DataFrame, scans_base: dict[int, np.ndarray], grow_m: float = 0.3) -> np.ndarray:
    """(len(gt),) number of the scan's returns inside each ground-truth box grown by grow_m."""
    out = np.zeros(len(gt), dtype=np.int64)
    keys = np.round(gt["t_s"].to_numpy() * 1e6).astype(np.int64)
    for key, idx in pd.Series(np.arange(len(gt))).groupby(keys):  # one group per scan
        pts = scans_base.get(int(key))
        if pts is None or not len(pts):
            continue
        g = gt.iloc[idx.to_numpy()]
        c, s_ = np.cos(g.yaw_rad.to_numpy()), np.sin(g.yaw_rad.to_numpy())
        dx = pts[None, :, 0] - g.x_m.to_numpy()[:, None]
        dy = pts[None, :, 1] - g.y_m.to_numpy()[:, None]
        lx = np.abs(c[:, None] * dx + s_[:, None] * dy) <= g.length_m.to_numpy()[:, None] / 2 + grow_m
        ly = np.abs(-s_[:, None] * dx + c[:, None] * dy) <= g.width_m.to_numpy()[:, None] / 2 + grow_m
        out[idx.to_numpy()] = (lx & ly).sum(1)
    return out


def main(out: str, scenario: str, duration_s: float, seed: int, overrides: dict | None = None) -> dict:
    from trackstamp.evaluation.metrics import evaluate_tracking
    from trackstamp.io.groundtruth import read_groundtruth
    from trackstamp.sim.simulate import simulate_log

    log = Path(out) / f"{scenario}_{seed}"
    if not log.exists():
        simulate_log(log, scenario=scenario, duration_s=duration_s, seed=seed, camera=False)
    obs, tracks, info = run_frontend(log, TrackstampConfig().updated(overrides or {}))
    gt = read_groundtruth(log / "groundtruth.parquet")
    vis = visible_returns(gt, info.pop("scans_base"))
    res = {"info": info}
    res["all_obs"] = evaluate_tracking(obs, gt, max_range_m=30.0, tracks=tracks)
    res["persistent_obs"] = evaluate_tracking(obs[obs.persistent], gt, max_range_m=30.0, tracks=tracks)
    res["persistent_obs_fov180"] = evaluate_tracking(obs[obs.persistent], gt, max_range_m=30.0, fov_deg=180.0,
                                                     tracks=tracks)
    res["persistent_obs_visible"] = evaluate_tracking(obs[obs.persistent], gt[vis >= 1], max_range_m=30.0,
                                                      tracks=tracks)
    res["all_obs_visible"] = evaluate_tracking(obs, gt[vis >= 1], max_range_m=30.0, tracks=tracks)
    g30 = (np.hypot(gt.x_m, gt.y_m) <= 30) & (gt.speed_mps > 0.3)
    res["info"]["moving_rows_30m"] = int(g30.sum())
    res["info"]["moving_rows_30m_visible"] = int((g30 & (vis >= 1)).sum())
    return res


if __name__ == "__main__":
    r = main(sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4]),
             json.loads(sys.argv[5]) if len(sys.argv) > 5 else None)
    short = {"info": r["info"]}
    keep = ("mota", "idf1", "precision", "recall", "num_switches", "num_false_positives", "num_misses")
    for k in ("all_obs", "persistent_obs", "persistent_obs_fov180", "persistent_obs_visible", "all_obs_visible"):
        short[k] = {m: round(float(r[k]["moving"][m]), 3) for m in keep}
    short["persistency"] = r["all_obs"]["persistency"]
    print(json.dumps(short, indent=1, default=str))
