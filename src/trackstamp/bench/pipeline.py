"""The whole pipeline on a simulated log: real-time factor and peak memory, short vs long log.

Each run is a child process (``trackstamp run``), so its peak RSS is its own; memory growth
per simulated minute shows that the streaming front end keeps only its tables, not the log.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from trackstamp.bench.core import BenchResult, register
from trackstamp.config import SimConfig
from trackstamp.sim import simulate_log

_CHILD = """
import resource, sys
from trackstamp.cli import app
try:
    app(sys.argv[1:])
except SystemExit as e:
    if e.code:
        raise
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _run_child(log: Path, out: Path) -> tuple[float, float, dict]:
    """(wall s, peak RSS MB, run.json) of ``trackstamp run`` in a fresh child process."""
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", _CHILD, "-q", "run", str(log), "--out", str(out)],
                         check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    peak_mb = int(res.stdout.strip().splitlines()[-1]) / 1024.0
    info = json.loads((out / "run.json").read_text())
    return wall, peak_mb, info


@register("pipeline.run")
def bench_pipeline(quick: bool) -> list[BenchResult]:
    short_s, long_s = (20.0, 40.0) if quick else (60.0, 180.0)
    cfg = SimConfig(camera_width_px=640, camera_height_px=512)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        peaks = {}
        for dur in (short_s, long_s):
            log = Path(tmp) / f"log_{int(dur)}"
            simulate_log(log, scenario="campus", duration_s=dur, seed=21, config=cfg)
            wall, peak_mb, info = _run_child(log, Path(tmp) / f"run_{int(dur)}")
            peaks[dur] = peak_mb
            fe = info["timings_s"]["front_end_s"]
            out.append(BenchResult(f"pipeline.run.{int(dur)}s", "front end time per scan", "ms/scan",
                                   1000.0 * fe / info["n_frames"], target=2.0, lower_is_better=True))
            out.append(BenchResult(f"pipeline.run.{int(dur)}s", "whole run, log seconds per wall second",
                                   "x real time", dur / wall, target=600.0 / 135.0))
        growth = (peaks[long_s] - peaks[short_s]) / ((long_s - short_s) / 60.0)
        out.append(BenchResult("pipeline.run", "peak RSS of the longer run", "MB", peaks[long_s]))
        out.append(BenchResult("pipeline.run", "peak RSS growth per simulated minute", "MB/min", growth,
                               target=50.0, lower_is_better=True))
    return out
