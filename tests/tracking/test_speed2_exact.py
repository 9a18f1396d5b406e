"""Session 7's faster tracker paths give the values of the numpy versions they replace, bit for
bit: the per-segment reductions (``segment_stats``), the duplicate rule's kernel, batch segments
built without re-validation, and the means ``step`` keeps for ``state_estimates`` (the front
end's velocities). The references live in ``numpy_reference.py``."""

import numpy as np
import pytest

import tests.tracking.numpy_reference as ref
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Segment, SegmentBatch
from trackstamp.tracking import tracker as trk
from trackstamp.tracking.deleter import PersistencyDeleter
from trackstamp.tracking.measurements import group_batch, segment_stats
from trackstamp.tracking.motion_model import weighted_mean_state
from trackstamp.tracking.synthetic import make_scene
from trackstamp.tracking.tracker import Tracker


def _bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_segment_stats_equal_the_numpy_reductions(seed):
    """Segments of 1 to ~700 returns: below 8, up to 128 and above 128 returns numpy's pairwise
    summation takes three different paths, each must be reproduced (a plain running sum differs
    in the last bits from the 9th return on)."""
    rng = np.random.default_rng(seed)
    for _ in range(300):
        m = int(rng.integers(1, 30))
        counts = rng.integers(1, rng.choice([4, 12, 40, 300, 700]), size=m)
        bounds = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        pts = rng.normal(size=(bounds[-1], 2)) * rng.choice([0.1, 10.0]) + rng.normal(size=2) * 20
        pdyn = rng.random(bounds[-1])
        for got, want in zip(segment_stats(pts, pdyn, bounds), ref.segment_stats(pts, pdyn, bounds), strict=True):
            assert _bits(got, want)


def test_duplicates_kernel_equals_numpy():
    """Random tracks on a small patch (many close pairs), ties in start time, NaN extents."""
    rng = np.random.default_rng(7)
    for k in range(400):
        d = PersistencyDeleter(duplicate_m=float(rng.choice([0.35, 0.5])), duplicate_speed_mps=float(rng.choice([0.5, 1.0])))
        t = int(rng.integers(0, 25))
        pos = rng.uniform(0, 3, size=(t, 2))
        vel = rng.normal(size=(t, 2))
        t_start = rng.integers(0, 5, size=t).astype(float)
        ext = rng.uniform(0, 1.5, size=t)
        if k % 5 == 0 and t:
            ext[rng.integers(0, t)] = np.nan
        got = d.duplicates(pos, vel, t_start, ext)
        want = ref.duplicates(d, pos, vel, t_start, ext)
        assert _bits(got, want)
        assert _bits(d.duplicates(pos, vel, t_start), ref.duplicates(d, pos, vel, t_start))
    assert want.dtype == bool


def test_batch_segment_equals_the_checked_record():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(20, 2))
    batch = SegmentBatch(1.25, pts, np.arange(20), rng.random(20), np.array([0, 5, 5, 12, 20]))
    for j in range(len(batch)):
        got, want = batch.segment(j), ref.segment_record(batch, j)
        assert type(got) is Segment and got.stamp_s == want.stamp_s
        for name in ("points_base_m", "beam_indices", "p_dynamic"):
            assert _bits(getattr(got, name), getattr(want, name))
            assert np.shares_memory(getattr(got, name), getattr(batch, name)) or getattr(got, name).size == 0
        assert got.n_points == want.n_points


def _random_batch(rng) -> SegmentBatch:
    """Blocks of 0-8 returns on a short stretch (close neighbours), beams rising inside each; the
    blocks in first-beam order or shuffled, some empty."""
    m = int(rng.integers(0, 14))
    counts = rng.integers(0, 9, size=m) * (rng.random(m) > rng.choice([0.0, 0.2]))
    first = np.sort(rng.choice(600, size=m, replace=False)) if m else np.zeros(0, dtype=np.int64)
    if rng.random() < 0.3:
        first = rng.permutation(first)
    beams = np.concatenate([f + np.arange(c) for f, c in zip(first, counts, strict=True)] + [np.zeros(0, np.int64)])
    pts = np.cumsum(rng.normal(scale=0.2, size=(beams.size, 2)), axis=0)
    return SegmentBatch(0.5, pts, beams, rng.random(beams.size), np.concatenate([[0], np.cumsum(counts)]))


def test_group_batch_equals_numpy():
    """The bounds kernel (blocks in order) and the numpy path (out of order) give the batch of the
    numpy version: same returns, same bounds, with and without linking."""
    rng = np.random.default_rng(11)
    n_kernel = 0
    for _ in range(600):
        batch = _random_batch(rng)
        for group_m in (0.0, 0.3, 0.6):
            got, want = group_batch(batch, group_m), ref.group_consecutive(batch, group_m)
            for name in ("points_base_m", "beam_indices", "p_dynamic", "bounds"):
                assert _bits(getattr(got, name), getattr(want, name)), name
            assert got.stamp_s == want.stamp_s
            n_kernel += got.points_base_m is batch.points_base_m and got is not batch
    assert n_kernel > 100  # the kernel's path is taken


def _observations(scene, cfg):
    tr = Tracker.from_config(cfg, PersistencyConfig())
    out = []
    for s in scene.scans:
        obs = tr.step(s.stamp_s, s.segments, s.odom_T_base)
        pos, vel = tr.state_estimates()
        full = weighted_mean_state(tr._particles, tr._weights)
        assert _bits(pos, full[0]) and _bits(vel, full[1])  # the kept means are the current ones
        out.append([(o.track_id, o.segment.points_base_m.tobytes(), o.speed_mps, o.redetected, o.persistency)
                    for o in obs] + [vel.tobytes()])
    return out, [(s.track_id, s.t_end_s, s.n_scans, s.persistency, s.max_speed_mps) for s in tr.finish()]


@pytest.mark.parametrize("over", [{}, {"revive_s": 2.0}])
def test_tracker_outputs_equal_the_numpy_paths(monkeypatch, over):
    """The whole tracker on a crowd (with revivals of lost tracks, whose means are recomputed):
    every observation, every scan's state estimates and every summary equal those with all
    session-7 paths replaced by their numpy references."""
    scene = make_scene(n_targets=14, duration_s=4.0, seed=707)
    cfg = TrackerConfig(**over)
    assert cfg.group_lag == 1
    new = _observations(scene, cfg)
    monkeypatch.setattr(trk, "segment_stats", ref.segment_stats)
    monkeypatch.setattr(trk, "group_batch", lambda b, g, lag=1, lag_m=None: ref.group_consecutive(b, g))
    monkeypatch.setattr(PersistencyDeleter, "duplicates", ref.duplicates)
    monkeypatch.setattr(SegmentBatch, "segment", ref.segment_record)
    monkeypatch.setattr(Tracker, "_keep_means", lambda self, pos, vel, rows: None)
    old = _observations(scene, cfg)
    assert sum(len(o) - 1 for o in new[0]) > 100
    assert new == old
