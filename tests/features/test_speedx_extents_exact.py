"""SPEEDX: the front end's compiled laser extents against the paths they replaced, bit for bit.

- ``features.laser._axis_extents_kernel`` (the heading extents with the principal axis in
  ``np.add.reduceat``'s order) against ``heading_extents_reference`` (numpy calls);
- ``_reduceat_sum`` against ``np.add.reduceat`` itself;
- ``RunningExtentsPool`` (one compiled update per scan) against one ``RunningExtents`` per track;
- the whole front end on a seeded crowded log: ``FrontEnd._history_kernel`` (one call) and the
  pooled median step by step against one ``RunningExtents`` per track and the numpy extents.
"""

from __future__ import annotations

import numpy as np
import pytest

import trackstamp.features.laser as laser
import trackstamp.pipeline.frontend as fem
from trackstamp.features.laser import RunningExtents, RunningExtentsPool


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def test_reduceat_sum_is_numpys_order():
    rng = np.random.default_rng(3)
    for trial in range(300):
        counts = rng.integers(1, 400 if trial % 3 == 0 else 40, size=int(rng.integers(1, 30)))
        x = rng.normal(size=int(counts.sum())) * 10.0 ** rng.uniform(-4, 4, size=int(counts.sum()))
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        ends = np.cumsum(counts)
        got = np.array([laser._reduceat_sum(x, int(a), int(b)) for a, b in zip(starts, ends, strict=True)])
        assert _same(got, np.add.reduceat(x, starts))
        # a plain left-to-right loop differs somewhere on these sizes: the test can tell orders apart
    for x in (np.array([-0.0, -0.0, -0.0]), np.array([-0.0] * 9), np.array([-0.0])):  # signed zeros kept
        assert _same([laser._reduceat_sum(x, 0, x.size)], np.add.reduceat(x, [0]))
    x = np.array([1.0] + [1e-16] * 200)
    assert laser._reduceat_sum(x, 0, x.size) == np.add.reduceat(x, [0])[0] != sum(x.tolist())


_NOT_EXACT = pytest.mark.skipif(not laser.AXIS_EXTENTS_EXACT, reason="compiled hypot/arctan2 differ from numpy's "
                                "SIMD loops on this CPU: the front end runs the split path (test_speed5_frontend_exact)")


@_NOT_EXACT
def test_axis_extents_kernel_matches_reference():
    rng = np.random.default_rng(17)
    for trial in range(400):
        n = int(rng.integers(1, 25))
        counts = rng.integers(1, 300 if trial % 4 == 0 else 40, n)
        m = int(counts.sum())
        pts = rng.normal(0, 1, (m, 2)) * rng.uniform(0.001, 30) + rng.normal(0, 20, 2)
        if trial % 5 == 0:  # collinear, duplicated and signed-zero returns
            pts[: m // 2, 1] = pts[0, 1]
            pts[m // 2:: 3] = pts[m // 2]
            pts[::7] = -0.0
        h = rng.normal(0, 1, (n, 2))
        h[rng.random(n) < 0.4] = np.nan  # no heading yet: principal axis
        h[rng.random(n) < 0.2] = 0.0
        h[rng.random(n) < 0.05] = np.inf
        out = np.empty((n, 2))
        laser._axis_extents_kernel(pts, counts.astype(np.int64), h, out)
        ref = laser.heading_extents_reference(pts, counts, h)
        assert _same(out, ref)
        assert _same(laser.heading_extents_packed(pts, counts, h), ref)
        assert np.all(ref >= 0)


def test_pool_matches_running_extents_per_track():
    rng = np.random.default_rng(5)
    pool = RunningExtentsPool(slots=2, capacity=4)  # both grow below
    live: dict[int, tuple[int, RunningExtents]] = {}
    next_id = 0
    for _ in range(600):
        for tid in [t for t in live if rng.random() < 0.03]:  # tracks end
            pool.release(live.pop(tid)[0])
        while len(live) < int(rng.integers(1, 9)):  # and start
            live[next_id] = (pool.acquire(), RunningExtents("median"))
            next_id += 1
        ids = [t for t in live if rng.random() < 0.8]
        if not ids:
            continue
        cur = np.column_stack([np.round(rng.random((len(ids), 2)) * 3, 1),  # ties
                               rng.integers(1, 6, len(ids)).astype(np.float64)])  # 1: below min_points
        cur[rng.random(len(ids)) < 0.05, :2] = 0.0
        out = np.empty((len(ids), 3))
        pool.update(np.array([live[t][0] for t in ids], dtype=np.int64), cur, out)
        ref = np.array([live[t][1].update(*row) for t, row in zip(ids, cur.tolist(), strict=True)])
        assert _same(out, ref)
    assert pool._along.shape[0] > 2 and pool._along.shape[1] > 4


def _frontend_outputs(log, monkeypatch, fused: bool, reference: bool):
    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    with monkeypatch.context() as m:
        calls = []
        if fused:  # the one-call path is the one taken (since session 14 mostly within FrontEnd._track_rows)
            inner = fem.FrontEnd._history_fused
            m.setattr(fem.FrontEnd, "_history_fused", lambda self, *a: calls.append(1) or inner(self, *a))
            rows = fem.FrontEnd._track_rows

            def counted_rows(self, *a):
                out = rows(self, *a)
                if out is not None:
                    calls.append(1)
                return out

            m.setattr(fem.FrontEnd, "_track_rows", counted_rows)
        else:
            m.setattr(fem.FrontEnd, "fused_history", False)
            m.setattr(fem, "_history_kernel", None)  # must not be reached
        if reference:
            m.setattr(fem.FrontEnd, "pooled_extents", False)
            m.setattr(laser, "_axis_extents_kernel", None)  # must not be reached
            m.setattr(fem, "heading_extents_packed", laser.heading_extents_reference)
        cfg = TrackstampConfig()
        assert cfg.samples.extent_statistic == "median"
        out = []
        with open_log(log, cfg.reader) as lg:
            fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(),
                                has_pose=lg.has_pose, use_camera=False)
            for fr in lg.frames():
                r = fe.process(fr)
                hist = np.array([fe.buffers[o.track_id].history for o in r.observations if o.track_id in fe.buffers])
                out.append((hist.tobytes(), [(s.track_id, s.history.tobytes(), s.heading_base.tobytes())
                                             for s in r.samples]))
            fe.finish()
        assert (len(calls) > 100) == fused
        return out


@_NOT_EXACT
def test_front_end_fused_extents_match_reference(tmp_path, monkeypatch):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path / "crowded"
    write_crowded_log(log, 4.0, seed=9, n_targets=20)
    fused = _frontend_outputs(log, monkeypatch, fused=True, reference=False)
    pooled = _frontend_outputs(log, monkeypatch, fused=False, reference=False)
    ref = _frontend_outputs(log, monkeypatch, fused=False, reference=True)
    assert sum(len(s) for _, s in fused) > 50
    assert fused == ref
    assert pooled == ref
