"""Session-20 speed work on the front end's and the tracker's glue (helper SPEED7) that must not
change a value, bit for bit:

- ``FrontEnd._record_occlusion`` fed by ``_track_rows``' buffers, beam indices and counts against
  its own gathering of them (the edge-occlusion flags of every ended buffer, over a crowded log;
  also with the two paths alternating scan by scan);
- ``Tracker._pose_cs`` / ``Tracker._inverse_of`` against numpy's cos / sin and ``Pose2D.inverse``
  (random poses, signed zeros, the wrap's edges), and a whole front-end stream with the tracker's
  ``_inverse_of`` replaced by ``Pose2D.inverse`` and ``_pose_cs`` recomputed at every call.
"""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.records import Pose2D
from trackstamp.tracking.tracker import Tracker


@pytest.fixture(scope="module")
def crowded_log(tmp_path_factory):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path_factory.mktemp("speed7") / "crowded"
    write_crowded_log(log, 4.0, seed=13, n_targets=24)
    return log


def _stream(log, *, rows_mode: str = "fast", reference_pose: bool = False) -> list:
    """Every output of the front end over ``log``, the ended buffers' occlusion flags included:
    ``rows_mode`` "fast" (``_track_rows`` hands its gathering to ``_record_occlusion``),
    "stepwise" (``_track_rows`` declines: ``_record_occlusion`` gathers its own) or "mixed"
    (it declines every third scan); ``reference_pose``: the tracker's pose trig and inverse by
    numpy and ``Pose2D.inverse`` at every call."""
    from trackstamp.config import TrackstampConfig

    from .rows_modes import front_end_in_mode

    ended = []

    def on_end(summary, buf):
        ended.append((summary, None if buf is None else (
            list(buf.edge_occluded), list(buf.stamps_s), [p.tobytes() for p in buf.points_odom_m],
            buf.history.tobytes(), buf.occluded_share())))

    cfg = TrackstampConfig()
    out = []
    calls = {"fast": 0}
    with front_end_in_mode(log, cfg, rows_mode, on_end, calls) as (lg, fe):
        if reference_pose:
            tr = fe.tracker
            tr._inverse_of = lambda pose: pose.inverse()
            tr._pose_cs = lambda pose: (np.cos(pose.yaw_rad), np.sin(pose.yaw_rad))
        for fr in lg.frames():
            r = fe.process(fr)
            out.append([(o.track_id, o.segment.points_base_m.tobytes(), o.segment.beam_indices.tobytes(),
                         o.segment.p_dynamic.tobytes(), o.speed_mps, o.redetected, o.persistency)
                        for o in r.observations])
            out.append([(s.track_id, s.occluded_frac, s.history.tobytes(), s.max_speed_mps) for s in r.samples])
        fe.finish()
    assert rows_mode == "stepwise" or calls["fast"] > 50
    return out + ended


def test_occlusion_from_track_rows_matches_its_own_gathering(crowded_log):
    fast = _stream(crowded_log)
    ref = _stream(crowded_log, rows_mode="stepwise")
    flags = [f for e in fast if isinstance(e, tuple) and e[1] is not None for f in e[1][0]]
    assert len(flags) > 500 and 0 < sum(flags) < len(flags)  # flags were recorded, both values
    assert fast == ref


def test_occlusion_paths_alternating(crowded_log):
    assert _stream(crowded_log, rows_mode="mixed") == _stream(crowded_log, rows_mode="stepwise")


def test_pose_trig_and_inverse_are_numpys_and_pose_inverse():
    rng = np.random.default_rng(20)
    yaws = np.concatenate([rng.uniform(-4, 4, 2000), [0.0, -0.0, np.pi, -np.pi, np.nextafter(np.pi, 0), 1e-17]])
    tr = object.__new__(Tracker)
    tr._last_pose_cs = None
    for k, yaw in enumerate(yaws):
        x, y = float(rng.uniform(-80, 80)), float(rng.uniform(-80, 80))
        pose = Pose2D(x, y, float(yaw)) if k % 2 else Pose2D(np.float64(x), np.float64(y), np.float64(yaw))
        for _ in range(2):  # the second call: the kept values
            c, s = tr._pose_cs(pose)
            assert c.tobytes() == np.cos(pose.yaw_rad).tobytes() and s.tobytes() == np.sin(pose.yaw_rad).tobytes()
            got, want = tr._inverse_of(pose), pose.inverse()
            for a, b in ((got.x_m, want.x_m), (got.y_m, want.y_m), (got.yaw_rad, want.yaw_rad)):
                assert type(a) is type(b) and np.float64(a).tobytes() == np.float64(b).tobytes()
    twin = Pose2D(1.0, 2.0, 0.5)
    first = tr._inverse_of(twin)
    assert tr._inverse_of(Pose2D(1.0, 2.0, -0.5)) != first  # a new pose object: computed anew


def test_stream_with_the_reference_pose_calls(crowded_log):
    assert _stream(crowded_log, reference_pose=True) == _stream(crowded_log)


def _garbage(shape, dtype, rng):
    """An output array full of values the kernel must overwrite (NaN-heavy floats, random ints and bools)."""
    if dtype == np.bool_:
        return rng.random(shape) < 0.5
    if dtype == np.int64:
        return rng.integers(-9, 9, shape)
    a = rng.normal(0, 1e3, shape)
    a[rng.random(shape) < 0.5] = np.nan
    return a


@pytest.mark.parametrize("m", [0, 1, 2, 7])
def test_best_segments_into_the_callers_arrays_is_the_kernel(m):
    from trackstamp.tracking.tracker import _best_segments_into, _best_segments_kernel

    rng = np.random.default_rng(200 + m)
    for t in (1, 3, 24):
        beta = rng.random((t, m)) * (rng.random((t, m)) < 0.6)
        if m > 1 and t > 2:
            beta[1, 1] = np.nan  # a NaN first maximum
            beta[2, :] = 0.5  # ties: the first
        parts = rng.normal(0, 3, (t, 50, 7))
        w = rng.random((t, 50))
        w /= w.sum(axis=1, keepdims=True)
        args = (beta, parts, w, rng.random(m) < 0.5, rng.random(m), rng.normal(0, 5, (m, 2)), rng.random(m),
                0.3, 0.25, 0.35)
        want = _best_segments_kernel(*args)
        got = tuple(_garbage(a.shape, a.dtype.type, rng) for a in want)
        _best_segments_into(*args, *got)
        for a, b in zip(want, got, strict=True):
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_hmm_step_into_the_callers_arrays_is_the_kernel():
    from trackstamp.tracking.persistency import DEFAULT_TRANSITION_MATRIX, observation_matrix
    from trackstamp.tracking.tracker import _hmm_step_into, _hmm_step_kernel

    rng = np.random.default_rng(201)
    for t in (1, 5, 30):
        for has_m in (False, True):
            state = [rng.random(t), rng.uniform(0, 5, t), rng.integers(1, 40, t), rng.uniform(0, 9, t),
                     rng.random(t), np.where(rng.random(t) < 0.5, np.nan, rng.uniform(0, 9, t)), rng.uniform(0, 9, t),
                     rng.integers(1, 40, t), rng.uniform(0, 4, t), rng.uniform(0, 3, t)]
            state[8][0] = np.nan  # a NaN extent
            flags = [rng.random(t) < 0.6, rng.uniform(0, 1, t), rng.uniform(0, 2, t), rng.random(t) < 0.5]
            head = (9.5, 0.25, DEFAULT_TRANSITION_MATRIX, observation_matrix(0.8, 0.6), 0.76, 0.1, 0.5, has_m)
            a_state, b_state = [x.copy() for x in state], [x.copy() for x in state]
            a_flags, b_flags = [x.copy() for x in flags], [x.copy() for x in flags]
            want = _hmm_step_kernel(*head, *a_flags, *a_state, 0.5, 1.8)
            got = (_garbage(t, np.float64, rng), _garbage(t, np.bool_, rng), _garbage(t, np.float64, rng),
                   _garbage(t, np.bool_, rng))
            _hmm_step_into(*head, *b_flags, *b_state, 0.5, 1.8, *got)
            for a, b in zip([*want, *a_state, *a_flags], [*got, *b_state, *b_flags], strict=True):
                assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
