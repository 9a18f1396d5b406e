"""Where the front end's CPU goes in the stream, function by function (a diagnostic, not a test).

Usage (the bench's crowded log, or any log ``trackstamp run`` reads)::

    PYTHONPATH=src python tests/pipeline/frontend_probe.py LOG [--rounds 3] [--warm]

Each round builds a fresh front end (laser only, as ``trackstamp bench --only frontend.stream``)
and runs it over the log's frames (read once, before timing), with every listed method and
compiled kernel wrapped by a ``thread_time_ns`` timer: microseconds of CPU a scan, inclusive,
printed per round (the first round loads the compiled kernels from numba's cache). ``--warm``
also re-runs the motion kernel at each scan on the previous scan's inputs and again on its own
(its code and data then warm) and prints the three per-call figures (the motion stage's and its
kernel's figures then hold the re-calls too): on this 2-core AVX-512
machine (session 23, load 4-5) 120-188 us in the stream, 95-117 on the previous scan's inputs,
85-105 on its own, so the kernels run 1.3-1.8x their warm time in the stream (the per-scan work
between two calls evicts their code and data). Session 23's in-stream figures (load ~4,
thread CPU, us a scan): process 639-657, tracker step 392-403, motion 108-111 (its kernel
~100), segmentation 34, ``_track_rows`` 71-73 (the gather kernel 8, the split rows kernel 12.5,
``_buffer_rows`` 21.5), ``_samples`` 8, ``_flush_finished`` 5.5. The wrappers' own cost (~0.3 us
a call) is in the figures.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

PT = time.thread_time_ns


def _wrap(obj, name: str, acc: dict, key: str | None = None) -> None:
    f = getattr(obj, name)
    key = key or name
    acc[key] = 0

    def timed(*a, **k):
        t0 = PT()
        out = f(*a, **k)
        acc[key] += PT() - t0
        return out

    setattr(obj, name, timed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--warm", action="store_true", help="the motion kernel in the stream against warm re-calls")
    args = ap.parse_args()

    from threadpoolctl import threadpool_limits

    import trackstamp.perception.motion as motion
    import trackstamp.perception.segmentation as segmentation
    import trackstamp.pipeline.frontend as frontend
    import trackstamp.tracking.motion_model as motion_model
    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    cfg = TrackstampConfig()
    transitions = load_default_profile().transition_array()
    with open_log(args.log, cfg.reader) as lg:
        frames = list(lg.frames())
        calib, has_pose = lg.calibration, lg.has_pose
    kernels = {}
    # only kernels called from Python: one another compiled kernel calls (motion's _update_kernel,
    # the front end's _tracks_tail_kernel) cannot be replaced by a Python timer (numba TypingError)
    for mod, names in ((motion, ("_update3_kernel", "_choose_references")),
                       (segmentation, ("_segments_checked",)),
                       (motion_model, ("_predict_split_kernel",)),
                       (frontend, ("_gather_slots_kernel", "_tracks_split_into"))):
        for n in names:
            if hasattr(mod, n):
                _wrap(mod, n, kernels)
    warm = [0, 0, 0, 0]
    if args.warm:
        kernel = motion._update3_kernel
        prev = [None]

        def rerun(*a):
            t0 = PT()
            out = kernel(*a)
            warm[0] += PT() - t0
            if prev[0] is not None:
                t1 = PT()
                kernel(*prev[0])
                t2 = PT()
                kernel(*a)
                warm[1] += t2 - t1
                warm[2] += PT() - t2
            warm[3] += 1
            prev[0] = a
            return out

        motion._update3_kernel = rerun
    with threadpool_limits(1):
        for r in range(args.rounds):
            fe = make_front_end(cfg, calib, transitions, has_pose=has_pose, use_camera=False)
            acc: dict[str, int] = {}
            for n in ("process", "_track_rows", "_track_arrays", "_rows_kernels", "_buffer_rows", "_samples",
                      "_flush_finished", "_returns_base"):
                _wrap(fe, n, acc)
            _wrap(fe.tracker, "step", acc, "tracker.step")
            _wrap(fe.motion_detector, "update", acc, "motion.update")
            _wrap(fe.motion_detector, "_references", acc, "motion._references")
            _wrap(fe.motion_detector, "_remember", acc, "motion._remember")
            _wrap(fe, "segmenter", acc)
            for k in kernels:
                kernels[k] = 0
            warm[:] = [0, 0, 0, 0]
            for fr in frames:
                fe.process(fr)
            n = max(len(frames), 1)
            print(f"round {r}:", {k: round(v / n / 1e3, 1) for k, v in {**acc, **kernels}.items()}, flush=True)
            if args.warm and warm[3]:
                print(f"  motion kernel us a call: in the stream {warm[0] / warm[3] / 1e3:.1f}, on the previous "
                      f"scan's inputs {warm[1] / warm[3] / 1e3:.1f}, again on its own {warm[2] / warm[3] / 1e3:.1f}")


if __name__ == "__main__":
    main()
