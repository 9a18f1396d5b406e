"""Dev script (not a test module): per-return quality of the motion detector on simulated logs.

The simulated log is replayed (same scenario and seed; ``tests/tracking/diagnose_false_tracks.py``'s
``replay``, checked against the log's ranges) to recover what every beam hit. The motion
detector alone (no tracker) then runs over the log with the log's odometry, as the front end
runs it, and every return within ``--max-range`` m is labelled by the truth: a moving agent
(speed > ``MOVING_SPEED_MPS``, by class), a stopped agent, scenery kind, mixed pixel.

Prints, for ``P(dynamic) > threshold``: precision and recall of "moving agent" per return;
the flagged share by truth category; recall of moving agents split by class, by how they move
relative to the beam (radial share of their speed), by their speed relative to the ego, by
range; and per (scan, moving agent with >= 2 returns) the share whose returns' mean P reaches
the track-start threshold (``tracker.init_p_dynamic``), a tracker-free proxy for "a track
can start". ``--save`` keeps the per-return table (with each return's odometry-frame position) as
parquet for further digging (``flicker_runs.py``).

Run: ``/work/venv/bin/python tests/perception/motion_returns.py LOG [LOG ...] [--set JSON] [--save]``
(the scenario and seed come from the folder name, e.g. ``campus12``). The replay is cached in
/tmp/motion_returns_cache/.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tracking"))
from diagnose_false_tracks import _scenery_kind, replay  # noqa: E402  (sibling dev script)

from trackstamp.config import SimConfig, TrackstampConfig  # noqa: E402
from trackstamp.evaluation.truth import MOVING_SPEED_MPS  # noqa: E402
from trackstamp.io.groundtruth import read_groundtruth  # noqa: E402
from trackstamp.io.rosbag import open_log  # noqa: E402
from trackstamp.perception.motion import MotionDetector  # noqa: E402
from trackstamp.sim import simulate as sim  # noqa: E402

CACHE = Path("/tmp/motion_returns_cache")


def replayed(log: Path, scenario: str, seed: int, duration_s: float):
    CACHE.mkdir(exist_ok=True)
    f = CACHE / f"{log.name}.npz"
    if f.is_file():
        z = np.load(f)
        return z["ranges"], z["hits"], z["poses"]
    ranges, hits, poses = replay(scenario, seed, round(duration_s, 1), SimConfig())
    np.savez(f, ranges=ranges, hits=hits, poses=poses)
    return ranges, hits, poses


def per_return_table(log: Path, scenario: str, seed: int, config: TrackstampConfig,
                     max_range_m: float) -> tuple[pd.DataFrame, float]:
    gt = read_groundtruth(log / "groundtruth.parquet")
    t0 = gt["t_s"].min()
    duration = float(gt["t_s"].max() - t0) + 1.0 / 37.5
    ranges, hits, poses = replayed(log, scenario, seed, duration)
    world_scene = sim.make_world(scenario, 1.0, seed, SimConfig())[0].scene
    gt = gt.assign(key=np.round(gt["t_s"].to_numpy() * 1e6).astype(np.int64))
    gt_by = {k: g for k, g in gt.groupby("key")}
    gt_keys = np.array(sorted(gt_by))
    det = MotionDetector.from_config(config.motion)
    cols: dict[str, list] = {c: [] for c in ("k", "beam", "range_m", "p", "cat", "label", "aid", "speed",
                                             "radial", "rel_speed", "n_refs", "ego_speed", "x_odom_m", "y_odom_m")}
    cpu = 0.0
    with open_log(log) as lg:
        laser = lg.calibration.base_T_laser.to_pose2d()
        for k, frame in enumerate(lg.frames()):
            scan = frame.scan
            if k < len(ranges) and not np.allclose(np.where(np.isfinite(scan.ranges_m), scan.ranges_m, -1),
                                                   np.where(np.isfinite(ranges[k]), ranges[k], -1), atol=2e-3):
                raise RuntimeError(f"replay differs from the log at scan {k}")
            pose = frame.odom_T_base.compose(laser)
            c0 = time.process_time()
            p = det.update(scan, pose)
            cpu += time.process_time() - c0
            beams = det.last_beam_indices
            r = scan.ranges_m[beams]
            keep = r <= max_range_m
            beams, r, p = beams[keep], r[keep], p[keep]
            ang = scan.angle_min_rad + scan.angle_increment_rad * beams
            xy = pose.apply(np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1))
            h = hits[k][beams]
            cat = _scenery_kind(hits[k], world_scene)[beams]
            key = int(round(scan.stamp_s * 1e6))
            i = int(np.clip(np.searchsorted(gt_keys, key), 1, len(gt_keys) - 1))
            gk = gt_by[gt_keys[i - 1] if key - gt_keys[i - 1] < gt_keys[i] - key else gt_keys[i]]
            g = gk.set_index("object_id")
            wx, wy, wyaw = poses[k]
            lx = wx + np.cos(wyaw) * laser.x_m - np.sin(wyaw) * laser.y_m
            ly = wy + np.sin(wyaw) * laser.x_m + np.cos(wyaw) * laser.y_m
            kp = max(k - 1, 0)
            ego_v = (np.array(poses[k][:2]) - np.array(poses[kp][:2])) * 37.5 if k else np.zeros(2)
            is_ag = cat == "agent"
            aid = np.where(is_ag, h, -1)
            lab = np.full(beams.size, "", dtype=object)
            spd = np.zeros(beams.size)
            rad = np.zeros(beams.size)
            rel = np.zeros(beams.size)
            if is_ag.any():
                ids = aid[is_ag]
                known = np.isin(ids, g.index.to_numpy())
                sub = g.reindex(ids)
                s = np.where(known, sub["speed_mps"].to_numpy(), 0.0)
                yaw = np.nan_to_num(sub["yaw_rad"].to_numpy())
                vx, vy = s * np.cos(yaw), s * np.sin(yaw)
                dx, dy = np.nan_to_num(sub["x_m"].to_numpy()) - lx, np.nan_to_num(sub["y_m"].to_numpy()) - ly
                dn = np.maximum(np.hypot(dx, dy), 1e-6)
                spd[is_ag] = s
                rad[is_ag] = np.where(s > 0, (dx * vx + dy * vy) / dn / np.maximum(s, 1e-9), 0.0)
                rel[is_ag] = np.hypot(vx - ego_v[0], vy - ego_v[1])
                lab[is_ag] = sub["label"].fillna("").to_numpy()
                moving = s > MOVING_SPEED_MPS
                c = cat[is_ag].copy()
                c[moving] = "moving"
                c[~moving] = "static_agent"
                cat[is_ag] = c
            n = beams.size
            cols["k"].append(np.full(n, k))
            cols["beam"].append(beams)
            cols["range_m"].append(r)
            cols["p"].append(p)
            cols["cat"].append(cat)
            cols["label"].append(lab)
            cols["aid"].append(aid)
            cols["speed"].append(spd)
            cols["radial"].append(rad)
            cols["rel_speed"].append(rel)
            cols["n_refs"].append(np.full(n, det.last_n_references))
            cols["ego_speed"].append(np.full(n, float(np.hypot(*ego_v))))
            cols["x_odom_m"].append(xy[:, 0])
            cols["y_odom_m"].append(xy[:, 1])
    df = pd.DataFrame({c: np.concatenate(v) for c, v in cols.items()})
    return df, 1e3 * cpu / (k + 1)


def report(df: pd.DataFrame, thr: float, init_thr: float) -> dict:
    df = df[df["n_refs"] > 0]
    flag = df["p"] > thr
    mov = df["cat"] == "moving"
    tp = int((flag & mov).sum())
    prec = tp / max(int(flag.sum()), 1)
    rec = tp / max(int(mov.sum()), 1)
    print(f"  per return, P > {thr}: precision {prec:.3f}  recall {rec:.3f}  "
          f"(moving {int(mov.sum())}, flagged {int(flag.sum())})")
    by = df.assign(flag=flag).groupby("cat")["flag"].agg(["size", "mean"])
    print("  flagged share by truth:", ", ".join(f"{c} {m:.3f} ({n})" for c, (n, m) in by.iterrows()))
    m = df[mov].assign(flag=flag[mov])
    print("  moving recall by class:", ", ".join(f"{c} {v:.3f}" for c, v in m.groupby("label")["flag"].mean().items()))
    rb = pd.cut(m["radial"].abs(), [0, 0.3, 0.6, 0.9, 1.01], include_lowest=True)
    print("  by |radial share|:", ", ".join(f"{c} {v:.3f}" for c, v in
                                            m.groupby(rb, observed=True)["flag"].mean().items()))
    rsign = np.where(m["radial"] > 0.6, "away", np.where(m["radial"] < -0.6, "toward", "across"))
    print("  by direction:", ", ".join(f"{c} {v:.3f} ({n})" for c, (n, v) in
                                       m.groupby(rsign)["flag"].agg(["size", "mean"]).iterrows()))
    sb = pd.cut(m["rel_speed"], [0, 0.5, 1.0, 2.0, 4.0, 100], include_lowest=True)
    print("  by speed rel. to ego:", ", ".join(f"{c} {v:.3f}" for c, v in
                                               m.groupby(sb, observed=True)["flag"].mean().items()))
    gb = pd.cut(m["range_m"], [0, 5, 10, 20, 30, 100])
    print("  by range:", ", ".join(f"{c} {v:.3f}" for c, v in m.groupby(gb, observed=True)["flag"].mean().items()))
    obj = m.groupby(["k", "aid"]).agg(n=("p", "size"), mp=("p", "mean"), label=("label", "first"))
    obj = obj[obj["n"] >= 2]
    ok = obj["mp"] >= init_thr
    print(f"  (scan, moving agent) with mean P >= {init_thr}: {ok.mean():.3f} of {len(obj)}; by class: "
          + ", ".join(f"{c} {v:.3f}" for c, v in ok.groupby(obj["label"]).mean().items()))
    stat = df["cat"].isin(["building", "wall", "parked", "trunk", "pole", "static_agent"])
    veg = df["cat"] == "bush"
    return {"precision": prec, "recall": rec, "static_fa": float(flag[stat].mean()),
            "bush_fa": float(flag[veg].mean()), "object_start": float(ok.mean())}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--set", default="{}")
    ap.add_argument("--max-range", type=float, default=30.0)
    ap.add_argument("--save", action="store_true")
    args = ap.parse_args()
    cfg = TrackstampConfig().updated(json.loads(args.set))
    pd.set_option("display.width", 200)
    summary = []
    for log in args.logs:
        m = re.fullmatch(r"([a-z]+?)(\d+)", log.name)
        df, ms = per_return_table(log, m.group(1), int(m.group(2)), cfg, args.max_range)
        print(f"== {log.name}: {ms:.3f} ms/scan motion CPU")
        s = report(df, cfg.motion.dynamic_threshold, cfg.tracker.init_p_dynamic)
        summary.append((log.name, s))
        if args.save:
            df.to_parquet(CACHE / f"returns_{log.name}.parquet")
    print("summary: log precision recall static_fa bush_fa object_start")
    for name, s in summary:
        print(f"  {name} {s['precision']:.3f} {s['recall']:.3f} {s['static_fa']:.4f} {s['bush_fa']:.3f} "
              f"{s['object_start']:.3f}")
    print("  mean", " ".join(f"{np.mean([s[c] for _, s in summary]):.4f}"
                             for c in ("precision", "recall", "static_fa", "bush_fa", "object_start")))


if __name__ == "__main__":
    main()
