"""Session 12 (helper TRKGLUE): the tracker's and the front end's glue between compiled steps.

Bit for bit against the code they replace (kept here or as ``*_reference`` methods): the
prediction written in place, the particles' buffer with spare rows (new tracks after the kept
rows, deletions moved up in place), the car-sized chain test, the missed-track check, the
observations' records built in one loop, the association's result record; and the whole tracker
with the buffer against the tracker without it (every observation, particle and summary).
"""

import copy
import dataclasses

import numpy as np
import pytest

from tests.tracking.test_speed2_exact import _bits
from tests.tracking.test_speed4_exact import (
    _run,  # observations, particles, weights, P per scan; the tracks
)
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, SegmentBatch, TrackObservation
from trackstamp.tracking import association as asc
from trackstamp.tracking import motion_model as mm
from trackstamp.tracking import tracker as trk
from trackstamp.tracking.synthetic import make_scene
from trackstamp.tracking.tracker import Tracker


def _particles(rng, t, p=200):
    parts = np.zeros((t, p, 5))
    parts[..., :2] = rng.normal(size=(t, p, 2)) * 5
    parts[..., 2] = rng.uniform(-np.pi, np.pi, (t, p))
    parts[..., 3] = rng.uniform(-0.5, 4, (t, p))  # some negative: the reflection
    parts[..., 4] = rng.normal(size=(t, p)) * rng.choice([0.3, 3.0])  # some beyond the turn clip
    return mm.with_trig(parts)


@pytest.mark.parametrize("dt_s", [1 / 37.5, 0.5, 0.0, -0.1])
def test_prediction_in_place_equals_a_new_array(dt_s):
    """``predict_fast(p, out=p)`` gives the values and the generator state of ``predict_fast(p)``
    (7 columns in place; 5 columns into ``out``); a wrong ``out`` is refused."""
    rng = np.random.default_rng(11)
    for t in (1, 3, 24):
        p = _particles(rng, t)
        s1, s2 = mm.generator_state(t), mm.generator_state(t)
        want = mm.predict_fast(p, dt_s, s1)
        got = p.copy()
        res = mm.predict_fast(got, dt_s, s2, out=got)
        assert res is got and _bits(got, want) and s1 == s2
        p5 = np.ascontiguousarray(p[..., :5])
        out5 = np.empty_like(p5)
        assert _bits(mm.predict_fast(p5, dt_s, s2, out=out5), mm.predict_fast(p5, dt_s, s1)) and s1 == s2
    with pytest.raises(ValueError, match="out must be"):
        mm.predict_fast(p, 0.1, s1, out=np.empty((1, 200, 7)))


def test_compact_rows_kernel_equals_fancy_indexing():
    rng = np.random.default_rng(12)
    for _ in range(200):
        n = int(rng.integers(1, 40))
        a = rng.normal(size=(n, int(rng.integers(1, 9))))
        keep = rng.random(n) < rng.choice([0.1, 0.5, 0.95])
        want = a[keep]
        trk._compact_rows_kernel(a, keep)
        assert _bits(a[:want.shape[0]], want)


def test_large_chain_test_equals_the_reference():
    """Radii on both sides of the chains' limit and NaN, speeds and P(dynamic) at their floors."""
    rng = np.random.default_rng(13)
    tr = Tracker.from_config(TrackerConfig(), PersistencyConfig())
    for _ in range(300):
        t, m = int(rng.integers(1, 30)), int(rng.integers(1, 8))
        radius = rng.choice([0.1, tr.chains.max_radius_m, tr.chains.max_radius_m + 0.01, 2.0, np.nan], t)
        updated, redetected = rng.random(t) < 0.7, rng.random(t) < 0.3
        speed = rng.choice([0.0, tr.redetect_min_speed_mps, 1.0, np.nan], t)
        mean_pdyn = rng.choice([0.0, tr.chain_large_min_p_dynamic, 0.9, np.nan], m)
        best = rng.integers(0, m, t)
        chain_test = rng.random(t) < 0.5
        want = tr._large_chain_test_reference(radius, updated, redetected, speed, mean_pdyn, best, chain_test.copy())
        got = tr._large_chain_test(radius, updated, redetected, speed, mean_pdyn, best, chain_test)
        assert _bits(got, want)


def test_oldest_missed_kernel_equals_numpy():
    rng = np.random.default_rng(14)
    for _ in range(500):
        t = rng.choice([0.0, 1.0, 9.5, 10.0, np.inf, -np.inf, np.nan], int(rng.integers(1, 12)))
        stamp, max_missed = 10.0, float(rng.choice([0.0, 0.5, 1.0]))
        assert trk._oldest_missed_kernel(t, stamp, max_missed) == bool(stamp - t.min() > max_missed)


def test_batch_observations_equal_the_records_constructors():
    """Field for field, types included (Python scalars), views of the batch's rows."""
    rng = np.random.default_rng(15)
    counts = rng.integers(1, 9, 12)
    bounds = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    n = int(bounds[-1])
    batch = SegmentBatch(2.5, rng.normal(size=(n, 2)), np.arange(n, dtype=np.int64), rng.random(n), bounds)
    pose = Pose2D(1.0, -2.0, 0.3)
    t = 7
    rows = [0, 2, 3, 6]
    seg_of = rng.integers(0, 12, t).tolist()
    ids, speeds = rng.integers(0, 99, t).tolist(), rng.random(t).tolist()
    red, pers = (rng.random(t) < 0.5).tolist(), rng.random(t).tolist()
    got = batch.observations(rows, seg_of, 2.5, ids, pose, speeds, red, pers)
    assert len(got) == len(rows)
    for o, i in zip(got, rows, strict=True):
        want = TrackObservation(2.5, ids[i], batch.segment(seg_of[i]), pose, speeds[i], red[i], pers[i])
        assert type(o) is TrackObservation and type(o.segment) is type(want.segment)
        assert list(vars(o)) == list(vars(want)) and list(vars(o.segment)) == list(vars(want.segment))
        for f in dataclasses.fields(TrackObservation):
            if f.name != "segment":
                a, b = getattr(o, f.name), getattr(want, f.name)
                assert type(a) is type(b) and (a is b or a == b)
        for f in dataclasses.fields(type(want.segment)):
            a, b = getattr(o.segment, f.name), getattr(want.segment, f.name)
            assert type(a) is type(b)
            if isinstance(a, np.ndarray):
                assert _bits(a, b) and np.shares_memory(a, b)
            else:
                assert a == b


def test_association_result_record_equals_the_constructor():
    arrays = [np.arange(k, dtype=float) for k in range(6)]
    got, want = asc._result(*arrays), asc.AssociationResult(*arrays)
    assert type(got) is asc.AssociationResult and list(vars(got)) == list(vars(want))
    assert all(getattr(got, f.name) is getattr(want, f.name) for f in dataclasses.fields(asc.AssociationResult))


def _concatenating(self, parts):
    """The session-11 way: a new array of the old rows and the new ones (no spare rows)."""
    self._particles = np.concatenate([self._particles, parts])


@pytest.mark.parametrize("over", [{}, {"revive_s": 2.0}, {"fast_predict": False}])
def test_tracker_with_the_particle_buffer_equals_the_tracker_without(monkeypatch, over):
    """A crowd on a moving ego (new tracks, deletions, resampling; with revivals; the numpy
    prediction): every observation, particle, weight, P and summary equal those of the tracker
    whose particles are a new array per scan, per new track and per deletion."""
    scene = make_scene(n_targets=14, duration_s=4.0, seed=1212, ego_speed_mps=1.0)
    cfg = TrackerConfig(**over)
    new = _run(scene, cfg)
    monkeypatch.setattr(Tracker, "_append_particles", _concatenating)  # _particles_view stays None
    old = _run(scene, cfg)
    assert sum(len(o) - 3 for o in new[0]) > 100 and len(new[1]) > 10
    assert new == old


def test_a_copied_tracker_goes_on_as_the_original():
    """A deep copy mid-run (its particles an array of their own, no longer the buffer's view)
    gives the original's observations, particles and summaries from there on."""
    scene = make_scene(n_targets=10, duration_s=3.0, seed=77, ego_speed_mps=1.0)
    tr = Tracker.from_config(TrackerConfig(), PersistencyConfig())
    half = len(scene.scans) // 2
    for s in scene.scans[:half]:
        tr.step(s.stamp_s, s.segments, s.odom_T_base)
    cp = copy.deepcopy(tr)
    assert tr._particles is tr._particles_view and cp._particles.base is None
    n_obs = 0
    for s in scene.scans[half:]:
        a = tr.step(s.stamp_s, s.segments, s.odom_T_base)
        b = cp.step(s.stamp_s, s.segments, s.odom_T_base)
        assert [(o.track_id, o.segment.points_base_m.tobytes(), o.speed_mps, o.redetected, o.persistency) for o in a] \
            == [(o.track_id, o.segment.points_base_m.tobytes(), o.speed_mps, o.redetected, o.persistency) for o in b]
        assert _bits(tr._particles, cp._particles) and _bits(tr._weights, cp._weights)
        n_obs += len(a)
    assert n_obs > 50 and tr.finish() == cp.finish()
