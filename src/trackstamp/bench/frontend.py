"""Front-end benchmark: the whole streaming front end per scan on a crowded log, against the
issue's speed target (>= 50x real time on one core for the 37.5 Hz, 361-beam laser with >= 15
moving objects in view, i.e. <= 1 / (37.5 * 50) s = 0.533 ms of CPU per scan).

Measured: reading the log (``io.rosbag.open_log``: messages, deserialisation, pose
interpolation), then the pipeline's own front end (``pipeline.build.make_front_end``, as
``trackstamp run`` builds it, laser only): motion detection, 0.3 m segmentation, SMC-JPDA
tracking with the HMM persistency filter, and the front end's own per-scan work ("other").
Stamps (built when a track ends) belong to the back end and are left out (no ``on_track_end``).
Times are CPU seconds (``process_time``, one BLAS thread), best of the repeats, divided by the
scans. The end of the log (``FrontEnd.finish``: every live track ended) is its own stage,
"finish" (until session 14 it was counted in "reading", ~0.002-0.007 ms a scan). The stage
timers' own calls (~1 us each, eight a scan) are in "other" and "reading", and in the total; a
second pass without them gives the total alone ("the stages not timed").

The log: the trackstamp simulator's ``crowded`` scenario has only about 4 moving objects with
returns per scan (measured on 120 s, seed 12), well below the issue's 15, so the scene comes
from ``tracking.synthetic.make_scene``: 32 targets (pedestrians as two swinging legs, bikes and
cars as boxes) wandering in the laser's 180° view 3-28 m ahead, two walls and bushes, the ego
driving at 0.5 m/s (the scene's walls are fixed: faster, it would reach them within the log).
Its returns are put back into 361-beam 0.5° scans and written, with the odometry and the laser
mount, as a ROS 2 bag (MCAP) by the simulator's writer, so reading is measured on a real log
file. The moving objects with returns per scan are counted from the scene's ground truth and
reported (mean over the scans, in the result names).

Start-up (``frontend.first_scans``): the front end's kernels are compiled by numba on first
use and cached on disk (``cache=True``, next to the modules), so a ``trackstamp run`` pays the
compilation once per installation, later runs only load the cache. Measured in a fresh process
(CPU seconds): the first scans of a 2 s crowded log, from the cache and with an empty cache
(``NUMBA_CACHE_DIR`` an empty folder: everything compiles), against the same scans warm.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from trackstamp.bench.core import BenchResult, register
from trackstamp.config import TrackstampConfig
from trackstamp.io.rosbag import open_log
from trackstamp.learning.profile import load_default_profile
from trackstamp.pipeline.build import make_front_end
from trackstamp.records import Transform3D
from trackstamp.sim.writer import BagWriter
from trackstamp.tracking.synthetic import make_scene

RATE_HZ = 37.5
N_BEAMS = 361
TARGET_REALTIME_X = 50.0
TARGET_MS = 1e3 / (RATE_HZ * TARGET_REALTIME_X)
_T0_NS = 1_700_000_000 * 1_000_000_000


def write_crowded_log(path: Path, duration_s: float, seed: int = 5, n_targets: int = 32,
                      ego_speed_mps: float = 0.5) -> float:
    """Write the benchmark's crowded log at ``path``; returns the mean number of moving objects
    with returns per scan."""
    scene = make_scene(n_targets=n_targets, duration_s=duration_s, rate_hz=RATE_HZ, seed=seed,
                       ego_speed_mps=ego_speed_mps, n_beams=N_BEAMS, p_miss_segment=0.0)
    angle_min, inc = -np.pi / 2, np.pi / (N_BEAMS - 1)
    with BagWriter(path, camera=False) as w:
        w.write_tf_static(_T0_NS, Transform3D.identity(), None)
        for k, sc in enumerate(scene.scans):
            ranges = np.full(N_BEAMS, np.inf)
            for seg in sc.segments:  # laser at the base origin: a return's range is its norm
                ranges[seg.beam_indices] = np.hypot(seg.points_base_m[:, 0], seg.points_base_m[:, 1])
            stamp_ns = _T0_NS + int(round(k * 1e9 / RATE_HZ))
            w.write_odom(stamp_ns, sc.odom_T_base, ego_speed_mps, 0.0, (1e-4, 1e-4, 1e-5), (1e-3, 1e-4))
            w.write_scan(stamp_ns, ranges, angle_min, inc, 1.0 / RATE_HZ, 0.05, 80.0)
    gt = scene.groundtruth
    moving = gt[gt["moving"] & (gt["n_returns"] > 0)].groupby("t_s").size()
    return float(moving.reindex([s.stamp_s for s in scene.scans], fill_value=0).mean())


class _CpuTimer:
    """Wraps a callable and accumulates its CPU time."""

    def __init__(self, fn) -> None:
        self.fn = fn
        self.cpu_s = 0.0

    def __call__(self, *a, **k):
        t0 = time.process_time()
        out = self.fn(*a, **k)
        self.cpu_s += time.process_time() - t0
        return out


def stream_front_end(path: Path, config: TrackstampConfig | None = None, *, timed_stages: bool = True
                     ) -> dict[str, float]:
    """Read ``path`` and run the front end over it: CPU ms per scan, total and per stage
    (``timed_stages`` False: the total only, without the stage timers' own cost)."""
    cfg = config or TrackstampConfig()
    a = load_default_profile().transition_array()
    with open_log(path, cfg.reader) as lg:
        fe = make_front_end(cfg, lg.calibration, a, has_pose=lg.has_pose, use_camera=False)
        if not timed_stages:
            n = 0
            t0 = time.process_time()
            for frame in lg.frames():
                fe.process(frame)
                n += 1
            fe.finish()
            return {"total": 1e3 * (time.process_time() - t0) / max(n, 1), "n_scans": float(n)}
        stages = {"motion": _CpuTimer(fe.motion_detector.update), "segmentation": _CpuTimer(fe.segmenter),
                  "tracking": _CpuTimer(fe.tracker.step), "process": _CpuTimer(fe.process)}
        fe.motion_detector.update = stages["motion"]
        fe.segmenter = stages["segmentation"]
        fe.tracker.step = stages["tracking"]
        n = 0
        t0 = time.process_time()  # per scan: opening the log and building the stages are left out
        for frame in lg.frames():
            stages["process"](frame)
            n += 1
        stages["finish"] = _CpuTimer(fe.finish)
        stages["finish"]()
    total = time.process_time() - t0
    n = max(n, 1)
    ms = {k: 1e3 * v.cpu_s / n for k, v in stages.items()}
    ms["total"] = 1e3 * total / n
    ms["reading"] = ms["total"] - ms["process"] - ms["finish"]
    ms["other"] = ms["process"] - ms["motion"] - ms["segmentation"] - ms["tracking"]
    ms["n_scans"] = float(n)
    return ms


@register("frontend.stream")
def bench_frontend(quick: bool) -> list[BenchResult]:
    duration, repeats = (8.0, 1) if quick else (20.0, 2)
    with tempfile.TemporaryDirectory() as tmp:
        log_path = Path(tmp) / "crowded"
        n_moving = write_crowded_log(log_path, duration)
        with threadpool_limits(1):
            runs = [stream_front_end(log_path) for _ in range(repeats)]
            untimed = min(stream_front_end(log_path, timed_stages=False)["total"] for _ in range(repeats))
    ms = min(runs, key=lambda r: r["total"])
    name = f"front end, {N_BEAMS}-beam scans, {n_moving:.1f} moving objects in view"
    out = [
        BenchResult(name, "CPU per scan (reading + motion + segmentation + tracking/HMM)", "ms", ms["total"],
                    target=TARGET_MS, lower_is_better=True),
        BenchResult(name, f"real-time factor at {RATE_HZ:g} Hz", "x real time", 1e3 / RATE_HZ / ms["total"],
                    target=TARGET_REALTIME_X),
        BenchResult(name, "CPU per scan, the stages not timed (no timer calls)", "ms", untimed,
                    target=TARGET_MS, lower_is_better=True),
    ]
    for stage in ("reading", "motion", "segmentation", "tracking", "other", "finish"):
        out.append(BenchResult(f"front end stage: {stage}", "CPU per scan", "ms", ms[stage]))
    return out



_FIRST_SCANS = """
import sys, time
from pathlib import Path
from trackstamp.bench.frontend import stream_front_end
c0 = time.process_time()
first = stream_front_end(Path(sys.argv[1]))
c1 = time.process_time()
warm = stream_front_end(Path(sys.argv[1]))
print(c1 - c0, warm["total"] * warm["n_scans"] / 1e3, warm["n_scans"])
"""


def first_scans_cpu_s(log_path: Path, cache_dir: str | None = None) -> tuple[float, float, int]:
    """In a fresh process: (CPU s of the first pass over ``log_path`` (building the front end
    included), CPU s of a second pass, number of scans); with ``cache_dir`` numba's cache is
    there (an empty folder: every kernel compiles)."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", _FIRST_SCANS, str(log_path)], capture_output=True, text=True,
                         check=True, env=env, timeout=900)
    first, warm, n = out.stdout.split()[-3:]
    return float(first), float(warm), int(float(n))


@register("frontend.first_scans")
def bench_first_scans(quick: bool) -> list[BenchResult]:
    with tempfile.TemporaryDirectory() as tmp:
        log_path = Path(tmp) / "crowded"
        write_crowded_log(log_path, 2.0)
        first_scans_cpu_s(log_path)  # the package's own cache is filled (compiled once if it was not)
        cached, warm, n = first_scans_cpu_s(log_path)
        name = f"front end start-up, first {n} scans, fresh process"
        out = [BenchResult(name, "CPU, compiled kernels loaded from the disk cache", "s", cached,
                           lower_is_better=True),
               BenchResult(name, "CPU, the same scans warm (second pass)", "s", warm, lower_is_better=True)]
        if not quick:
            with tempfile.TemporaryDirectory() as empty:
                out.append(BenchResult(name, "CPU, empty cache (every kernel compiles)", "s",
                                       first_scans_cpu_s(log_path, empty)[0], lower_is_better=True))
    return out
