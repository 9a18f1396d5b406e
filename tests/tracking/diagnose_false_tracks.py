"""Experiment helper (not a test module): where the front end's false tracks come from.

Extends ``diagnose_misses.py`` the other way round. The simulated log is replayed (same
scenario and seed: the simulator is deterministic) to recover what every beam truly hit
(agent id, static primitive and its kind, mixed pixel), checked against the log's ranges.
Then the front end runs as ``trackstamp run`` does (laser only), and

1. every observation of a confirmed (persistent) track in the evaluated region (within 30 m,
   in the laser's 180 deg) that is not within 1 m of a moving ground-truth box (what the
   evaluation counts as a false positive, up to its one-to-one matching) is put in a category
   by what most of its segment's beams hit: ``moving_offset`` (a moving agent, but the
   centroid is > 1 m from its box), ``second_track_on_moving`` (within 1 m of moving boxes
   but left out of the scan's one-to-one matching of observations to boxes: the evaluation
   matches one track per object), ``static_agent`` (a stopped car, pedestrian, bike), ``building`` / ``wall`` /
   ``parked`` / ``trunk`` / ``pole`` / ``bush`` (scenery; parked cars are scenery, not ground
   truth), ``mixed`` (mixed pixels), ``none``;
   each with the share of its returns at grazing incidence (the beam meets the surface more
   than ``--grazing-deg`` off its normal, from the neighbour beams' ranges), median range,
   and how many of its segment's returns were flagged dynamic (P > the return threshold);
2. for every segment of >= 3 returns within 30 m (tracker-independent), the share flagged
   dynamic (the segment rule of the config) by the same truth categories, moving agents split
   by whether they recede along the beams (radial speed away from the laser > 60 % of the
   speed) or not.

Run: ``/work/venv/bin/python tests/tracking/diagnose_false_tracks.py LOG [LOG ...] [--set JSON]``
(the scenario and seed come from the log's folder name, e.g. ``campus12``, or ``--scenario``
and ``--seed`` for a single log). Writes /tmp/falsetracks_<log>.parquet (the categorised
observations) and /tmp/segments_<log>.parquet.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
import pandas as pd
from diagnose_misses import stream_recording  # sibling script (run from this folder's path)
from frontend_harness import log_arguments  # sibling script
from scipy.optimize import linear_sum_assignment

from trackstamp.config import SimConfig, TrackstampConfig
from trackstamp.evaluation.truth import MOVING_SPEED_MPS
from trackstamp.geometry.boxes import distance_points_to_boxes
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.perception.motion import segment_dynamic_score
from trackstamp.sim import laser as sim_laser
from trackstamp.sim import simulate as sim
from trackstamp.sim.agents import interpolate
from trackstamp.sim.scene import K_BUILDING, K_BUSH, K_PARKED, K_POLE, K_TRUNK, K_WALL

KIND_NAME = {K_BUILDING: "building", K_WALL: "wall", K_PARKED: "parked", K_TRUNK: "trunk", K_POLE: "pole",
             K_BUSH: "bush"}


def replay(scenario: str, seed: int, duration_s: float, cfg: SimConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(measured ranges (S, n), hit ids (S, n), world_T_base (S, 3)) of the simulator's scans,
    made exactly as ``simulate_log`` makes them without a camera (same windows, same RNG use)."""
    world, _ = sim.make_world(scenario, duration_s, seed, cfg)
    spec, traffic = world.spec, world.traffic
    n_scans = int(np.floor(duration_s * spec.rate_hz - 1e-9)) + 1
    scan_ns = sim.T0_NS + np.round(np.arange(n_scans) * 1e9 / spec.rate_hz).astype(np.int64)
    window_steps = max(1, int(round(0.6 / sim.SIM_DT_S)))
    ranges, hits, poses = [], [], []
    prev = traffic.snapshot()
    ev = 0
    while ev < n_scans:
        snaps, bases = [], []
        for _ in range(window_steps):
            traffic.step()
            cur = traffic.snapshot()
            while ev < n_scans and (scan_ns[ev] - sim.T0_NS) * 1e-9 < cur.t_s - 1e-12:
                snap = interpolate(prev, cur, (scan_ns[ev] - sim.T0_NS) * 1e-9)
                snaps.append(snap)
                bases.append(sim.ego_base_pose(snap, traffic))
                ev += 1
            prev = cur
            if ev >= n_scans:
                break
        if snaps:
            res = sim.make_scans(world, snaps, bases)
            ranges.append(res.ranges_m)
            hits.append(res.hit_id)
            poses.extend([(b.x_m, b.y_m, b.yaw_rad) for b in bases])
    return np.vstack(ranges), np.vstack(hits), np.array(poses)


def _scenery_kind(hit: np.ndarray, world_scene) -> np.ndarray:
    """Names of what beam hits are: 'agent', a scenery kind, 'mixed', 'none'."""
    n_seg = len(world_scene.seg_p0_m)
    out = np.full(hit.shape, "none", dtype=object)
    out[hit == sim_laser.MIXED] = "mixed"
    ag = (hit >= 0) & (hit < sim.STATIC_ID0)
    out[ag] = "agent"
    st = hit >= sim.STATIC_ID0
    j = hit[st] - sim.STATIC_ID0
    kind = np.where(j < n_seg, world_scene.seg_kind[np.minimum(j, n_seg - 1)],
                    world_scene.circ_kind[np.clip(j - n_seg, 0, len(world_scene.circ_kind) - 1)])
    out[st] = [KIND_NAME.get(int(k), "other") for k in kind]
    return out


def grazing(ranges: np.ndarray, inc_rad: float, deg: float) -> np.ndarray:
    """(n,) bool: the beam meets the surface more than ``deg`` off its normal, from the range
    slope over the neighbour beams (the smaller of the two one-sided slopes, so that a depth
    edge on one side does not count)."""
    r = np.where(np.isfinite(ranges), ranges, np.nan)
    d_lo = np.abs(np.diff(r, prepend=np.nan))
    d_hi = np.abs(np.diff(r, append=np.nan))
    slope = np.fmin(d_lo, d_hi) / np.maximum(r * inc_rad, 1e-6)
    return np.nan_to_num(slope, nan=0.0) > np.tan(np.radians(deg))


def diagnose(log: Path, scenario: str, seed: int, config: TrackstampConfig, a: np.ndarray,
             grazing_deg: float) -> tuple[pd.DataFrame, pd.DataFrame]:
    gt_all = read_groundtruth(log / "groundtruth.parquet")
    t0 = gt_all["t_s"].min()
    duration = float(gt_all["t_s"].max() - t0) + 1.0 / 37.5
    scfg = config.sim if hasattr(config, "sim") else SimConfig()
    ranges, hits, poses = replay(scenario, seed, round(duration, 1), scfg)
    world_scene = sim.make_world(scenario, 1.0, seed, scfg)[0].scene

    scans: dict[float, tuple[int, np.ndarray]] = {}
    counter = {"k": 0}

    def checked(det):
        def upd(scan, pose):
            k = counter["k"]
            counter["k"] += 1
            if k < len(ranges) and not np.allclose(np.where(np.isfinite(scan.ranges_m), scan.ranges_m, -1),
                                                   np.where(np.isfinite(ranges[k]), ranges[k], -1), atol=2e-3):
                raise RuntimeError(f"replay differs from the log at scan {k}: wrong scenario/seed?")
            scans[round(float(scan.stamp_s), 6)] = (k, scan.ranges_m)
            return det(scan, pose)
        return upd

    stream, batches = stream_recording(log, config, a, wrap_detector=checked)
    sx, sy = stream.sensor_xy_base_m
    tracks = stream.collector.summary_frame().set_index("track_id")["persistent"]
    obs = stream.observations
    obs = obs.assign(pers=tracks.reindex(obs["track_id"]).fillna(False).to_numpy(bool), key=obs["t_s"].round(6))
    gt_all = gt_all.assign(key=gt_all["t_s"].round(6))
    gt_by = dict(tuple(gt_all.groupby("key")))
    gt_keys = np.array(sorted(gt_by))
    scan_keys = np.array(sorted(scans))
    batch_keys = np.array(sorted(batches))

    def nearest(keys: np.ndarray, t: float) -> float:
        i = int(np.clip(np.searchsorted(keys, t), 1, len(keys) - 1))
        return float(keys[i - 1] if t - keys[i - 1] < keys[i] - t else keys[i])
    thr, k_seg, seg_thr = (config.motion.dynamic_threshold, config.motion.segment_score_k,
                           config.motion.segment_dynamic_threshold)
    inc = np.pi / 360

    # 1. false observations of confirmed tracks
    o = obs[obs["pers"]]
    rr = np.hypot(o["x_m"] - sx, o["y_m"] - sy)
    ang = np.degrees(np.arctan2(o["y_m"] - sy, o["x_m"] - sx))
    o = o[(rr <= 30) & (np.abs(ang) <= 90)]
    rows = []
    for key, g in o.groupby("key"):
        k, scan_r = scans[nearest(scan_keys, key)]
        b = batches[nearest(batch_keys, key)]
        gtk = gt_by.get(nearest(gt_keys, key))
        pts = g[["x_m", "y_m"]].to_numpy()
        if gtk is not None and len(gtk):
            box = (gtk[["x_m", "y_m"]].to_numpy(), gtk["yaw_rad"].to_numpy(), gtk["length_m"].to_numpy(),
                   gtk["width_m"].to_numpy())
            d = distance_points_to_boxes(pts, *box)  # (O, G)
            moving = gtk["speed_mps"].to_numpy() > MOVING_SPEED_MPS
            dm = np.where(moving[None, :], d, np.inf)
            d_mov = dm.min(axis=1)
            # a second track on a moving object: within 1 m of moving boxes but left out of
            # the one-to-one matching of this scan (the evaluation matches one track per object)
            cost = np.where(dm <= 1.0, dm, 1e6)
            oi, bi_ = linear_sum_assignment(cost)
            matched = np.zeros(len(g), dtype=bool)
            matched[oi[cost[oi, bi_] <= 1.0]] = True
            dup = (d_mov <= 1.0) & ~matched
        else:
            d_mov = np.full(len(g), np.inf)
            dup = np.zeros(len(g), dtype=bool)
        graz = grazing(scan_r, inc, grazing_deg)
        kinds = _scenery_kind(hits[k], world_scene)
        gt_ids = gtk.set_index("object_id")["speed_mps"] if gtk is not None else pd.Series(dtype=float)
        # the observation's segment: the batch segment whose centroid is the observation's point
        n_seg = len(b.bounds) - 1
        sid = np.repeat(np.arange(n_seg), np.diff(b.bounds))
        cnt = np.maximum(np.bincount(sid, None, n_seg), 1)
        cen = np.column_stack([np.bincount(sid, b.points_base_m[:, 0], n_seg) / cnt,
                               np.bincount(sid, b.points_base_m[:, 1], n_seg) / cnt])
        for i in range(len(g)):
            if d_mov[i] <= 1.0 and not dup[i]:
                continue
            j = int(np.argmin(np.hypot(*(cen - pts[i]).T)))
            bi = b.beam_indices[b.bounds[j]:b.bounds[j + 1]]
            pd_ = b.p_dynamic[b.bounds[j]:b.bounds[j + 1]]
            kk = kinds[bi]
            vals, counts = np.unique(kk, return_counts=True)
            main = str(vals[np.argmax(counts)])
            if dup[i]:
                main = "second_track_on_moving"
            elif main == "agent":
                h = hits[k][bi]
                h = h[(h >= 0) & (h < sim.STATIC_ID0)]
                ids, c = np.unique(h, return_counts=True)
                aid = int(ids[np.argmax(c)])
                sp = float(gt_ids.get(aid, 0.0))
                main = "moving_offset" if sp > MOVING_SPEED_MPS else "static_agent"
            rows.append((key, int(g["track_id"].iloc[i]), main, len(bi), float(np.median(scan_r[bi])),
                         float(graz[bi].mean()), float((pd_ > thr).mean()),
                         bool(segment_dynamic_score(pd_, k_seg) > seg_thr)))
    false_obs = pd.DataFrame(rows, columns=["key", "track_id", "category", "n_returns", "range_m",
                                            "grazing_share", "dynamic_share", "segment_dynamic"])

    # 2. every segment of >= 3 returns within 30 m: flagged share by truth
    seg_rows = []
    for key, b in batches.items():
        k, scan_r = scans[nearest(scan_keys, key)]
        n_seg = len(b.bounds) - 1
        if n_seg == 0:
            continue
        kinds = _scenery_kind(hits[k], world_scene)
        graz = grazing(scan_r, inc, grazing_deg)
        gtk = gt_by.get(nearest(gt_keys, key))
        radial = {}
        if gtk is not None:
            gx, gy = gtk["x_m"].to_numpy() - sx, gtk["y_m"].to_numpy() - sy
            ux, uy = gx / np.hypot(gx, gy), gy / np.hypot(gx, gy)
            vx = gtk["speed_mps"].to_numpy() * np.cos(gtk["yaw_rad"].to_numpy())
            vy = gtk["speed_mps"].to_numpy() * np.sin(gtk["yaw_rad"].to_numpy())
            # (relative to the ground; the ego's own motion does not change what the beams see of it)
            radial = dict(zip(gtk["object_id"].tolist(), (ux * vx + uy * vy).tolist(), strict=True))
            speed = dict(zip(gtk["object_id"].tolist(), gtk["speed_mps"].tolist(), strict=True))
        sizes = np.diff(b.bounds)
        for j in np.flatnonzero(sizes >= 3):
            bi = b.beam_indices[b.bounds[j]:b.bounds[j + 1]]
            r_med = float(np.median(scan_r[bi]))
            if r_med > 30:
                continue
            kk = kinds[bi]
            vals, counts = np.unique(kk, return_counts=True)
            main = str(vals[np.argmax(counts)])
            if main == "agent":
                h = hits[k][bi]
                h = h[(h >= 0) & (h < sim.STATIC_ID0)]
                ids, c = np.unique(h, return_counts=True)
                aid = int(ids[np.argmax(c)])
                sp = speed.get(aid, 0.0) if gtk is not None else 0.0
                if sp > MOVING_SPEED_MPS:
                    main = "moving_receding" if radial.get(aid, 0.0) > 0.6 * sp else "moving_other"
                else:
                    main = "static_agent"
            pd_ = b.p_dynamic[b.bounds[j]:b.bounds[j + 1]]
            seg_rows.append((key, main, len(bi), r_med, float(graz[bi].mean()),
                             bool(segment_dynamic_score(pd_, k_seg) > seg_thr)))
    segs = pd.DataFrame(seg_rows, columns=["key", "category", "n_returns", "range_m", "grazing_share",
                                           "segment_dynamic"])
    return false_obs, segs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=None)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--grazing-deg", type=float, default=70.0)
    args, cfg, a = log_arguments(ap)
    pd.set_option("display.width", 200)
    for log in args.logs:
        m = re.fullmatch(r"([a-z]+?)(\d+)", log.name)
        scenario = args.scenario or (m.group(1) if m else "campus")
        seed = args.seed if args.seed is not None else int(m.group(2))
        fo, segs = diagnose(log, scenario, seed, cfg, a, args.grazing_deg)
        print(f"== {log.name} ({scenario}, seed {seed}): {len(fo)} false observations of confirmed tracks, "
              f"{fo['track_id'].nunique()} tracks")
        if len(fo):
            print(fo.groupby("category").agg(obs=("key", "size"), tracks=("track_id", "nunique"),
                                             returns=("n_returns", "median"), range_m=("range_m", "median"),
                                             grazing=("grazing_share", "mean"), dyn_share=("dynamic_share", "mean"),
                                             seg_dynamic=("segment_dynamic", "mean"))
                  .sort_values("obs", ascending=False).round(2).to_string())
        print("segments (>= 3 returns, <= 30 m) flagged dynamic, by truth:")
        print(segs.groupby("category").agg(n=("key", "size"), flagged=("segment_dynamic", "mean"),
                                           grazing=("grazing_share", "mean"), range_m=("range_m", "median"))
              .round(3).to_string())
        fo.to_parquet(Path("/tmp") / f"falsetracks_{log.name}.parquet")
        segs.to_parquet(Path("/tmp") / f"segments_{log.name}.parquet")


if __name__ == "__main__":
    main()
