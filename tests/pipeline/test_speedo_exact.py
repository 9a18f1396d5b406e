"""Session-14 speed work on the front end's own per-scan work (helper SPEEDO) that must not change
a value, bit for bit:

- ``FrontEnd._track_rows`` (velocities, buffers and running statistics of a scan's observations in
  one compiled call, ``_tracks_kernel``, held headings in ``_heading_pool``) against the
  step-by-step calls it replaces (``velocities``, ``_buffer``, ``_history``), over a crowded log:
  observations, velocities, samples, the buffers handed over at every track's end;
  also with the two paths alternating scan by scan (the heading pool kept by both);
- ``FrontEnd._laser_pose`` against ``Pose2D.compose``;
- the frame result built without its frozen ``__init__`` against the constructor.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import trackstamp.pipeline.frontend as fem
from trackstamp.pipeline.frontend import FrameResult, FrontEnd
from trackstamp.records import Calibration, Pose2D, Transform3D


def _same(a, b) -> bool:
    """Equal, arrays bit for bit (NaN included), floats by value and type."""
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.shape == b.shape and a.dtype == b.dtype
                and np.array_equal(a, b, equal_nan=True))
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


@pytest.fixture(scope="module")
def crowded_log(tmp_path_factory):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path_factory.mktemp("speedo") / "crowded"
    write_crowded_log(log, 4.0, seed=11, n_targets=24)
    return log


def _run(log, mode: str, calls: dict | None = None) -> list:
    """Every output of the front end over ``log``: ``mode`` "fast" (``_track_rows``), "stepwise"
    (it always declines) or "mixed" (it declines every third scan)."""
    from trackstamp.config import TrackstampConfig

    from .rows_modes import front_end_in_mode

    ended = []

    def on_end(summary, buf):
        ended.append((summary.track_id, summary.persistent, summary.n_scans, None if buf is None else (
            [p.copy() for p in buf.points_odom_m], [s.copy() for s in buf.sensor_odom_m], list(buf.stamps_s),
            buf.max_speed_mps, None if buf.heading_odom is None else buf.heading_odom.copy(), buf.history.copy())))

    cfg = TrackstampConfig()
    out = []
    with front_end_in_mode(log, cfg, mode, on_end, calls) as (lg, fe):
        for fr in lg.frames():
            r = fe.process(fr)
            out.append((r.frame_index, r.stamp_s, repr(r.odom_T_base), r.has_image, r.pose_estimated,
                        [(o.track_id, o.segment.points_base_m.copy(), o.segment.p_dynamic.copy(), o.speed_mps,
                          o.redetected, o.persistency) for o in r.observations],
                        r.velocities_base_mps.copy(),
                        [(s.track_id, s.points_base_m.copy(), s.speed_mps, s.max_speed_mps, s.velocity_base_mps.copy(),
                          s.heading_base.copy(), s.history.copy()) for s in r.samples]))
        fe.finish()
    return out + ended


def test_track_rows_match_the_stepwise_calls(crowded_log):
    calls: dict = {}
    fast = _run(crowded_log, "fast", calls)
    ref = _run(crowded_log, "stepwise")
    n_obs = sum(len(f[5]) for f in fast[:150])
    assert n_obs > 1000 and calls["fast"] > 100  # tracks were observed, by the new path
    assert sum(len(f[7]) for f in fast[:150]) > 50  # and sampled
    assert any(e[3] is not None and e[3][4] is not None for e in fast[150:])  # headings were held
    assert _same(fast, ref)


def test_track_rows_alternating_with_the_stepwise_calls(crowded_log):
    """The heading pool is kept by both paths: alternating them gives the same values."""
    assert _same(_run(crowded_log, "mixed"), _run(crowded_log, "stepwise"))


def test_laser_pose_is_compose():
    rng = np.random.default_rng(14)
    yaws = np.concatenate([rng.uniform(-4, 4, 3000), [0.0, -0.0, np.pi, -np.pi, np.nextafter(np.pi, 0),
                                                       -np.nextafter(np.pi, 0), 2 * np.pi, 1e-17, -1e-17]])
    for mount_yaw in (0.0, -0.0, 0.3, np.pi, -2.9):
        cal = Calibration(Transform3D.from_translation_quaternion(
            (0.42, -0.07, 0.3), (0.0, 0.0, math.sin(mount_yaw / 2), math.cos(mount_yaw / 2))))
        fe = FrontEnd(cal, None, None, None)
        for k, yaw in enumerate(yaws):
            base = Pose2D(float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50)), float(yaw))
            if k % 2:
                base = Pose2D(np.float64(base.x_m), np.float64(base.y_m), np.float64(base.yaw_rad))
            got, want = fe._laser_pose(base), base.compose(fe.base_T_laser)
            for a, b in ((got.x_m, want.x_m), (got.y_m, want.y_m), (got.yaw_rad, want.yaw_rad)):
                assert np.float64(a).tobytes() == np.float64(b).tobytes()


def test_frame_result_without_init_equals_the_constructor(crowded_log):
    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    cfg = TrackstampConfig()
    with open_log(crowded_log, cfg.reader) as lg:
        fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(), has_pose=True,
                            use_camera=False)
        for k, fr in enumerate(lg.frames()):
            r = fe.process(fr)
            ref = FrameResult(r.frame_index, r.stamp_s, r.odom_T_base, r.observations, r.samples, r.has_image,
                              r.pose_estimated, r.velocities_base_mps, r.backfilled)
            assert type(r) is FrameResult and vars(r).keys() == vars(ref).keys()
            assert all(getattr(r, n) is getattr(ref, n) for n in vars(ref))
            if k > 20:
                break
    assert fem.FrontEnd.fused_history  # the new path is the default
