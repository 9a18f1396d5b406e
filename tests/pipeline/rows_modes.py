"""The front end over a log with ``FrontEnd._track_rows`` (the scan's rows in one compiled call) in
one of three modes, for the exactness tests of that fast path against the step-by-step calls it
replaces: "fast" (as shipped), "stepwise" (it always declines, so the step-by-step calls run) or
"mixed" (it declines every third scan)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def front_end_in_mode(log: Path, cfg, mode: str, on_track_end: Callable, calls: dict | None = None) -> Iterator:
    """``(log, front end)`` of ``log`` without camera, ``_track_rows`` in ``mode``;
    ``calls["fast"]`` counts the scans the fast path handled."""
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    assert mode in ("fast", "stepwise", "mixed"), mode
    with open_log(log, cfg.reader) as lg:
        fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(), has_pose=lg.has_pose,
                            use_camera=False, on_track_end=on_track_end)
        fast = fe._track_rows
        k = [0]

        def track_rows(*a):
            k[0] += 1
            if mode == "stepwise" or (mode == "mixed" and k[0] % 3 == 0):
                return None
            rows = fast(*a)
            if calls is not None:
                calls["fast"] = calls.get("fast", 0) + (rows is not None)
            return rows

        fe._track_rows = track_rows
        yield lg, fe


def samples_digest(samples) -> list[tuple]:
    """A frame's samples as comparable values (bytes of every array they carry), for the exactness tests."""
    return [(s.track_id, s.points_base_m.tobytes(), s.speed_mps, s.max_speed_mps, s.occluded_frac,
             s.history.tobytes(), s.heading_base.tobytes(), s.velocity_base_mps.tobytes()) for s in samples]
