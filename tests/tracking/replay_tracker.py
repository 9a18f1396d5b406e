"""Experiment helper (not a test module): the tracker alone, replayed on recorded tracker input.

The first run over a log records what the pipeline's tracker receives each scan (stamp, the
segmenter's SegmentBatch, odom_T_base) to ``/tmp/trk_cache/<log>.pkl``, streaming the log as
``trackstamp run`` does (laser only, :func:`trackstamp.pipeline.run.stream_log`). Later runs
replay only ``Tracker.step`` on that input and score it exactly as ``eval_frontend.py`` does
(confirmed tracks on moving objects within 30 m, box distance, 1 m), so a tracker change is
measured in seconds and independently of changes to the motion detector upstream. Re-record
(``--record``) after a change upstream of the tracker (motion detection, segmentation).

Run: ``/work/venv/bin/python tests/tracking/replay_tracker.py LOG [LOG ...] [--set JSON] [--record]``
"""

from __future__ import annotations

import argparse
import os
import pickle
import time
from pathlib import Path

import numpy as np
import pandas as pd
from frontend_harness import instrumented_stream, log_arguments  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.evaluation.metrics import evaluate_tracking
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.records import Pose2D, SegmentBatch
from trackstamp.tracking.tracker import Tracker

CACHE = Path(os.environ.get("TRK_CACHE", "/tmp/trk_cache"))
"""Where recordings go (``--cache DIR`` or the environment's ``TRK_CACHE`` to keep one's own)."""


def record(log: Path, config: TrackstampConfig, a: np.ndarray) -> dict:
    """Stream the log and keep every scan's tracker input."""
    scans: list[tuple] = []

    def instrument(fe) -> None:
        step = fe.tracker.step

        def rec(stamp_s, segments, odom_T_base):
            b = segments
            scans.append((float(stamp_s), b.points_base_m, b.beam_indices, b.p_dynamic, b.bounds,
                          odom_T_base.as_array()))
            return step(stamp_s, segments, odom_T_base)

        fe.tracker.step = rec

    stream = instrumented_stream(log, config, a, instrument)
    data = {"scans": scans, "sensor": np.asarray(stream.sensor_xy_base_m, dtype=np.float64),
            "base_T_laser": tuple(stream.base_T_laser_2d)}
    CACHE.mkdir(parents=True, exist_ok=True)
    with open(CACHE / f"{log.name}.pkl", "wb") as f:
        pickle.dump(data, f, protocol=pickle.HIGHEST_PROTOCOL)
    return data


def load(log: Path, config: TrackstampConfig, a: np.ndarray, force: bool = False) -> dict:
    path = CACHE / f"{log.name}.pkl"
    if force or not path.exists():
        return record(log, config, a)
    with open(path, "rb") as f:
        return pickle.load(f)


def replay(data: dict, config: TrackstampConfig, a: np.ndarray) -> tuple[pd.DataFrame, pd.DataFrame, float]:
    """(observations t_s, track_id, x_m, y_m (base_link centroid), redetected, backfilled (the
    tracker's ``last_backfilled`` rows, after the others); tracks table; tracker CPU ms per scan)."""
    tracker = Tracker.from_config(config.tracker, config.persistency, a)
    rows_t, rows_id, rows_x, rows_y, rows_r = [], [], [], [], []
    rows_b: list[tuple] = []
    cpu = 0.0
    for stamp, pts, beams, pdyn, bounds, pose in data["scans"]:
        batch = SegmentBatch(stamp, pts, beams, pdyn, bounds)
        t0 = time.process_time()
        obs = tracker.step(stamp, batch, Pose2D(*pose))
        cpu += time.process_time() - t0
        for o in obs:
            c = o.segment.points_base_m.mean(axis=0)
            rows_t.append(o.stamp_s)
            rows_id.append(o.track_id)
            rows_x.append(float(c[0]))
            rows_y.append(float(c[1]))
            rows_r.append(bool(o.redetected))
        for o in tracker.last_backfilled:  # observations from before their tracks' births
            c = o.segment.points_base_m.mean(axis=0)
            rows_b.append((o.stamp_s, o.track_id, float(c[0]), float(c[1])))
    summaries = tracker.finish()
    n = len(rows_t)
    if rows_b:
        b = np.array(rows_b)
        rows_t.extend(b[:, 0].tolist())
        rows_id.extend(b[:, 1].astype(np.int64).tolist())
        rows_x.extend(b[:, 2].tolist())
        rows_y.extend(b[:, 3].tolist())
        rows_r.extend([False] * len(rows_b))
    obs_df = pd.DataFrame({"t_s": np.asarray(rows_t, dtype=np.float64), "track_id": np.asarray(rows_id, np.int64),
                           "x_m": rows_x, "y_m": rows_y, "redetected": rows_r,
                           "backfilled": np.arange(len(rows_t)) >= n})
    tracks = pd.DataFrame({"track_id": [s.track_id for s in summaries],
                           "persistent": np.array([s.persistent for s in summaries], dtype=bool),
                           "n_scans": [s.n_scans for s in summaries],
                           "t_start_s": [s.t_start_s for s in summaries],
                           "t_end_s": [s.t_end_s for s in summaries]})
    return obs_df, tracks, 1000 * cpu / max(len(data["scans"]), 1)


def score(log: Path, data: dict, obs: pd.DataFrame, tracks: pd.DataFrame) -> dict:
    gt = read_groundtruth(log / "groundtruth.parquet")
    kw = dict(max_range_m=30.0, fov_deg=180.5, base_T_sensor=Pose2D(*data["base_T_laser"]),
              tracks=tracks[["track_id", "persistent"]])
    hyp = obs[[c for c in ("t_s", "track_id", "x_m", "y_m", "backfilled") if c in obs.columns]]
    conf = evaluate_tracking(hyp, gt, persistent_only=True, **kw)
    return conf


def moving_events(log: Path, data: dict, obs: pd.DataFrame, tracks: pd.DataFrame) -> tuple:
    """(ground truth, the evaluation's inputs, its pairs, the moving subset's CLEAR MOT events as a
    flat table), scored as :func:`score` scores: the experiment scripts' common start."""
    from trackstamp.evaluation import metrics as M

    gt = read_groundtruth(log / "groundtruth.parquet")
    inp = M._inputs(obs, gt, max_range_m=30.0, fov_deg=180.5, moving_speed_mps=0.3,
                    tracks=tracks[["track_id", "persistent"]], base_T_sensor=Pose2D(*data["base_T_laser"]),
                    min_returns=1, persistent_only=True)
    pairs = M._all_pairs(inp)
    ev = M._subset_events(inp.masks["moving"], inp.hyp_ok["moving"][pairs.obs], True, pairs, 1.0)
    return gt, inp, pairs, ev.reset_index()


def replay_job(job: tuple[str, int, str]) -> tuple[Path, dict, pd.DataFrame, pd.DataFrame]:
    """One (log, tracker seed, JSON overrides) job of :func:`over_seeds`: (log, recorded input,
    observations, tracks), one thread."""
    import json

    from threadpoolctl import threadpool_limits

    from trackstamp.learning.profile import load_default_profile

    log, seed, overrides = job
    with threadpool_limits(1):
        a = load_default_profile().transition_array()
        cfg = TrackstampConfig().updated(json.loads(overrides)).updated({"tracker": {"random_state": seed}})
        data = load(Path(log), TrackstampConfig(), a)
        obs, tracks, _ = replay(data, cfg, a)
    return Path(log), data, obs, tracks


def seeded_tracker(log: Path, seed: int, overrides: dict) -> tuple[dict, TrackstampConfig, Tracker, dict]:
    """(recorded input, config, a fresh tracker of that seed and those overrides, the ground truth's
    rows by stamp key ``round(t_s * 1e6)``): the step-by-step experiment scripts' common start."""
    from trackstamp.learning.profile import load_default_profile

    a = load_default_profile().transition_array()
    cfg = TrackstampConfig().updated(overrides).updated({"tracker": {"random_state": seed}})
    data = load(log, TrackstampConfig(), a)
    gt = read_groundtruth(log / "groundtruth.parquet")
    gt["key"] = np.round(gt["t_s"] * 1e6).astype(np.int64)
    return data, cfg, Tracker.from_config(cfg.tracker, cfg.persistency, a), dict(tuple(gt.groupby("key")))


def seeded_parser(seeds: int, out_help: str) -> argparse.ArgumentParser:
    """The experiment scripts' arguments: logs, ``--set JSON``, ``--seeds``, ``--seed-start``,
    ``--workers``, ``--out PARQUET``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--set", default="{}")
    ap.add_argument("--seeds", type=int, default=seeds)
    ap.add_argument("--seed-start", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help=out_help)
    return ap


def over_seeds(one, args: argparse.Namespace) -> list:
    """``one((log, seed, overrides))`` for every log and tracker seed, in ``args.workers`` processes."""
    from concurrent.futures import ProcessPoolExecutor

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    jobs = [(str(lg), s, args.set) for lg in args.logs for s in range(args.seed_start, args.seed_start + args.seeds)]
    with ProcessPoolExecutor(args.workers) as ex:
        return list(ex.map(one, jobs))


def main() -> None:
    global CACHE
    ap = argparse.ArgumentParser()
    ap.add_argument("--record", action="store_true", help="re-record the tracker input")
    ap.add_argument("--cache", type=Path, default=None, help=f"recordings folder (default {CACHE})")
    args, cfg, a = log_arguments(ap)
    if args.cache is not None:
        CACHE = args.cache
    tot = []
    for log in args.logs:
        data = load(log, TrackstampConfig(), a, args.record)
        obs, tracks, ms = replay(data, cfg, a)
        conf = score(log, data, obs, tracks)
        mv, p = conf["moving"], conf["persistency"] or {}
        tot.append((mv["mota"], mv["idf1"]))
        print(f"{log.name:10s} MOTA {mv['mota']:.3f} IDF1 {mv['idf1']:.3f} miss {mv['num_misses']} "
              f"fp {mv['num_false_positives']} sw {mv['num_switches']} of {mv['num_objects']} | pers mov "
              f"{p.get('fraction_moving_persistent', float('nan')):.3f} stat "
              f"{p.get('fraction_static_persistent', float('nan')):.3f} | track {ms:.2f} ms/scan | "
              f"tracks {len(tracks)} pers {int(tracks['persistent'].sum())}", flush=True)
    if len(tot) > 1:
        m = np.mean(tot, axis=0)
        print(f"mean       MOTA {m[0]:.3f} IDF1 {m[1]:.3f}")


if __name__ == "__main__":
    main()
