"""Experiment helper (not a test module): the pipeline's front end on simulated logs, scored.

Streams each log through :func:`trackstamp.pipeline.run.stream_log` (the very front end that
``trackstamp run`` uses, laser only) and scores moving objects within 30 m in the laser's
field of view with :func:`trackstamp.evaluation.metrics.evaluate_tracking` as ``trackstamp
run`` does (box distance, 1 m, fully occluded rows don't-care), for confirmed (persistent)
tracks and for all tracks. CPU time per scan of each stage (motion detection, segmentation,
tracker, the whole ``FrontEnd.process`` and, inside it, the stamp collector called when tracks
end) is measured by wrapping the front end's collaborators.

Run: ``/work/venv/bin/python tests/tracking/eval_frontend.py LOG [LOG ...] [--set JSON]``
(JSON: config overrides, e.g. ``'{"tracker": {"max_missed_s": 2}}'``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from frontend_harness import instrumented_stream, log_arguments  # sibling script

from trackstamp.config import TrackstampConfig
from trackstamp.evaluation.metrics import evaluate_tracking
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.records import Pose2D


class _Timer:
    """Wraps a callable and accumulates its CPU time."""

    def __init__(self, fn):
        self.fn = fn
        self.cpu_s = 0.0
        self.n = 0

    def __call__(self, *a, **k):
        t0 = time.process_time()
        out = self.fn(*a, **k)
        self.cpu_s += time.process_time() - t0
        self.n += 1
        return out


def evaluate_log(log: Path, config: TrackstampConfig, transition_matrix: np.ndarray) -> dict:
    timers: dict[str, _Timer] = {}

    def instrument(fe) -> None:
        timers["motion"] = _Timer(fe.motion_detector.update)
        fe.motion_detector.update = timers["motion"]
        timers["segment"] = _Timer(fe.segmenter)
        fe.segmenter = timers["segment"]
        timers["tracker"] = _Timer(fe.tracker.step)
        fe.tracker.step = timers["tracker"]
        timers["process"] = _Timer(fe.process)
        fe.process = timers["process"]
        if fe.on_track_end is not None:  # the stamp collector (back end), called inside process
            timers["track_end"] = _Timer(fe.on_track_end)
            fe.on_track_end = timers["track_end"]

    t0 = time.process_time()
    stream = instrumented_stream(log, config, transition_matrix, instrument)
    total = time.process_time() - t0
    n = max(stream.n_frames, 1)
    tracks = stream.collector.summary_frame()
    gt = read_groundtruth(log / "groundtruth.parquet")
    kw = dict(max_range_m=30.0, fov_deg=180.5, base_T_sensor=Pose2D(*stream.base_T_laser_2d),
              tracks=tracks[["track_id", "persistent"]])
    hyp = stream.observations[["t_s", "track_id", "x_m", "y_m"]]
    conf = evaluate_tracking(hyp, gt, persistent_only=True, **kw)
    allt = evaluate_tracking(hyp, gt, **kw)
    mv, ma = conf["moving"], allt["moving"]
    return {
        "log": str(log), "n_scans": stream.n_frames,
        "mota_confirmed": mv["mota"], "idf1_confirmed": mv["idf1"],
        "mota_all": ma["mota"], "idf1_all": ma["idf1"],
        "misses": mv["num_misses"], "fp": mv["num_false_positives"], "switches": mv["num_switches"],
        "matches": mv["num_matches"], "objects": mv["num_objects"],
        "fp_all": ma["num_false_positives"],
        "persistency": conf["persistency"],
        "ms_per_scan_cpu": {k: 1000 * v.cpu_s / n for k, v in timers.items()},
        "stream_total_ms_per_scan_cpu": 1000 * total / n,
        "n_tracks": len(tracks), "n_persistent": int(tracks["persistent"].sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--transition", default=None,
                    help="HMM A as JSON [[a, b], [c, d]] (default: the shipped design profile's)")
    args, cfg, a = log_arguments(ap)
    if args.transition is not None:
        a = np.array(json.loads(args.transition), dtype=np.float64)
    print(f"A = {a.tolist()}", flush=True)
    for log in args.logs:
        r = evaluate_log(log, cfg, a)
        p = r["persistency"] or {}
        ms = r["ms_per_scan_cpu"]
        print(f"{log.name}: MOTA {r['mota_confirmed']:.3f} IDF1 {r['idf1_confirmed']:.3f} | all tracks "
              f"MOTA {r['mota_all']:.3f} IDF1 {r['idf1_all']:.3f} | miss {r['misses']} fp {r['fp']} "
              f"(all {r['fp_all']}) sw {r['switches']} match {r['matches']}/{r['objects']} | pers "
              f"mov {p.get('fraction_moving_persistent', float('nan')):.3f} "
              f"stat {p.get('fraction_static_persistent', float('nan')):.3f} "
              f"prec {p.get('precision') or float('nan'):.3f} | ms/scan motion {ms['motion']:.2f} "
              f"seg {ms['segment']:.2f} track {ms['tracker']:.2f} process {ms['process']:.2f} "
              f"(of which stamps {ms.get('track_end', 0.0):.2f}) "
              f"stream {r['stream_total_ms_per_scan_cpu']:.2f} | tracks {r['n_tracks']} pers {r['n_persistent']}",
              flush=True)


if __name__ == "__main__":
    main()
