"""Session 11 (helper TRKFAST): the tracker's cheaper paths.

Bit for bit: the compiled :func:`vacated` and :func:`withheld_fragments` give their array
references' values, and the tracker with them gives the tables it gave with the references.
The fused prediction (``fast_predict``) is another tracker (its own random stream, the heading's
cosine and sine carried): its generator draws N(0, 1), its noise-free arithmetic is
:func:`predict`'s to rounding, its carried cosines and sines stay those of the headings, and a
seeded run repeats itself.
"""

import numpy as np
import pytest
from scipy import stats

from tests.tracking.test_speed2_exact import _bits
from tests.tracking.test_speed4_exact import (
    _run,  # observations, particles, weights, P per scan; the tracks
)
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.tracking import chains, measurements
from trackstamp.tracking import motion_model as mm
from trackstamp.tracking import tracker as trk
from trackstamp.tracking.synthetic import make_scene
from trackstamp.tracking.tracker import Tracker


def test_vacated_kernel_equals_the_reference():
    """Spots on, near and far from the scan's returns, radii from 1 mm to 5 m, spots behind and
    in front of returns (hidden or not), a NaN return: the same booleans."""
    rng = np.random.default_rng(0)
    n_true = n_false = 0
    for _ in range(1500):
        n, k = int(rng.integers(1, 300)), int(rng.integers(1, 4))
        pts = rng.uniform(-30, 30, (n, 2)) * rng.choice([1.0, 0.1])
        if rng.random() < 0.05:
            pts[rng.integers(n)] = np.nan
        spots = pts[rng.integers(n, size=k)] * rng.choice([1.0, 1.2, 0.8]) + rng.normal(size=(k, 2)) * rng.choice(
            [0.05, 0.3, 3.0])
        r = float(rng.choice([0.3, 0.25, 1e-3, 5.0]))
        got = chains.vacated(spots, pts, r)
        assert _bits(got, chains.vacated_reference(spots, pts, r))
        n_true += int(got.sum())
        n_false += int((~got).sum())
    assert n_true > 300 and n_false > 300
    assert _bits(chains.vacated(np.zeros((0, 2)), pts, 0.3), chains.vacated_reference(np.zeros((0, 2)), pts, 0.3))


def test_withheld_kernel_equals_the_reference():
    """Runs that start, go on, end and pass ``after_s``: the same flags and the same state arrays."""
    rng = np.random.default_rng(1)
    n_withheld = 0
    for _ in range(300):
        t, m = int(rng.integers(1, 30)), int(rng.integers(1, 8))
        since = np.where(rng.random(t) < 0.5, np.nan, rng.uniform(0, 1, t))
        run = rng.uniform(0, 2, t)
        extent = rng.uniform(0, 2, t)
        args = (rng.random(t) < 0.7, rng.integers(0, m, t).astype(np.int64), rng.random(m) < 0.4,
                rng.uniform(0, 1.5, t), extent)
        s1, r1, s2, r2 = since.copy(), run.copy(), since.copy(), run.copy()
        stamp = float(rng.uniform(0.5, 1.5))
        got = measurements.withheld_fragments(*args, s1, r1, stamp, 0.5, 0.15, 0.2)
        want = measurements.withheld_fragments_reference(*args, s2, r2, stamp, 0.5, 0.15, 0.2)
        assert _bits(got, want) and _bits(s1, s2) and _bits(r1, r2)
        n_withheld += int(got.sum())
    assert n_withheld > 50


@pytest.mark.parametrize("fast", [False, True])
def test_tracker_with_the_kernels_equals_it_with_the_references(monkeypatch, fast):
    """A crowd on a moving ego (withheld fragments and the chains' vacated test on): every
    observation, particle, weight and track as with the array references."""
    scene = make_scene(n_targets=14, duration_s=4.0, seed=909, ego_speed_mps=1.0)
    cfg = TrackerConfig(fast_predict=fast)
    new = _run(scene, cfg)
    monkeypatch.setattr(chains, "vacated", chains.vacated_reference)
    monkeypatch.setattr(trk, "withheld_fragments", measurements.withheld_fragments_reference)
    old = _run(scene, cfg)
    assert sum(len(o) - 3 for o in new[0]) > 100
    assert new == old


def test_fast_normals_are_standard_normal():
    """Mean, variance, skew, kurtosis, the tails beyond the ziggurat's base (r = 3.44) and a KS
    test on 2 million draws; draws are reproducible from the seed and differ between seeds."""
    x = mm.standard_normal_fast(mm.generator_state(3), 2_000_000)
    assert abs(x.mean()) < 0.003 and abs(x.var() - 1) < 0.004
    assert abs(stats.skew(x)) < 0.008 and abs(stats.kurtosis(x)) < 0.02
    for q in (1.0, 2.0, 3.0, 3.44, 4.0):
        want = 2 * stats.norm.sf(q) * x.size
        assert abs((np.abs(x) > q).sum() - want) < 5 * np.sqrt(want) + 5
    assert stats.kstest(x, "norm").pvalue > 1e-3
    assert _bits(mm.standard_normal_fast(mm.generator_state(3), 1000), x[:1000])
    assert not np.array_equal(mm.standard_normal_fast(mm.generator_state(4), 1000), x[:1000])


def _particles(rng, t, p=200):
    parts = np.empty((t, p, 5))
    parts[..., :2] = rng.normal(size=(t, 1, 2)) * 10 + rng.normal(size=(t, p, 2)) * 0.3
    parts[..., 2] = rng.uniform(-np.pi, np.pi, (t, p))
    parts[..., 3] = rng.uniform(-0.5, 3, (t, p))  # some negative: reflected into a reversed heading
    parts[..., 4] = rng.normal(size=(t, p)) * 0.8
    return parts


@pytest.mark.parametrize("dt_s", [1 / 37.5, 0.2, 1.5])
def test_fused_prediction_is_the_model_to_rounding(dt_s):
    """With the noise off, both layouts give :func:`predict`'s particles within 1e-12 (a scan's
    half turn by its series, a long gap's by libm), the 7-column layout's cosines and sines
    those of the new headings; with the noise on, each state's one-step mean and spread are
    those numpy's noise gives."""
    rng = np.random.default_rng(5)
    parts = _particles(rng, 6)
    want = mm.predict(parts, dt_s, rng, 0.0, 0.0, 0.0)
    for layout in (parts, mm.with_trig(parts)):
        got = mm.predict_fast(layout, dt_s, mm.generator_state(0), 0.0, 0.0, 0.0)
        assert got.shape == layout.shape
        assert np.allclose(got[..., :5], want, rtol=0, atol=1e-12)
    assert np.allclose(got[..., 5], np.cos(got[..., 2]), rtol=0, atol=1e-13)
    assert np.allclose(got[..., 6], np.sin(got[..., 2]), rtol=0, atol=1e-13)
    still = np.zeros((1, 100_000, 5))
    still[..., 3] = 5.0
    moved = mm.predict_fast(mm.with_trig(still), dt_s, mm.generator_state(1))
    ref = mm.predict(still, dt_s, rng)
    for k in range(5):  # the same spread and mean as numpy's noise gives (reflections and clips included)
        assert abs(moved[..., k].std() / ref[..., k].std() - 1) < 0.02
        assert abs(moved[..., k].mean() - ref[..., k].mean()) < 0.02 * ref[..., k].std() + 1e-9
    assert mm.predict_fast(mm.with_trig(still), 0.0, mm.generator_state(1)).tobytes() == mm.with_trig(still).tobytes()


def test_fast_tracker_carries_the_headings_and_repeats_itself():
    """``fast_predict``: (T, P, 7) particles whose cosines and sines stay within 1e-12 of their
    headings' over a crowded run (resampling, deletions, new tracks), means equal to the
    5-column ones to rounding; the same seed gives the same run, another seed another."""
    scene = make_scene(n_targets=14, duration_s=4.0, seed=909, ego_speed_mps=1.0)
    cfg = TrackerConfig(fast_predict=True)
    tr = Tracker.from_config(cfg, PersistencyConfig())
    worst = 0.0
    for s in scene.scans:
        tr.step(s.stamp_s, s.segments, s.odom_T_base)
        p = tr._particles
        assert p.shape[2] == mm.TRIG_DIM
        if p.shape[0]:
            worst = max(worst, np.abs(p[..., 5] - np.cos(p[..., 2])).max(), np.abs(p[..., 6] - np.sin(p[..., 2])).max())
    assert tr.n_tracks > 5 and worst < 1e-12
    pos, vel = tr.state_estimates()
    pos5, vel5 = mm.weighted_mean_state(tr._particles[..., :5], tr._weights)
    assert np.allclose(pos, pos5, rtol=0, atol=1e-12) and np.allclose(vel, vel5, rtol=0, atol=1e-12)
    a, b = _run(scene, cfg), _run(scene, cfg)
    assert a == b
    c = _run(scene, TrackerConfig(fast_predict=True, random_state=1))
    assert c[0] != a[0]


def test_batch_segments_equal_batch_segment():
    """The observations' records (``SegmentBatch.segments``): ``segment``'s, field for field (views of the same rows)."""
    rng = np.random.default_rng(2)
    counts = rng.integers(1, 9, 12)
    bounds = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    n = int(bounds[-1])
    batch = trk.SegmentBatch(2.5, rng.normal(size=(n, 2)), np.arange(n, dtype=np.int64), rng.random(n), bounds)
    order = [5, 0, 11, 5, 3]
    for j, got in zip(order, batch.segments(order), strict=True):
        want = batch.segment(j)
        assert type(got) is type(want) and vars(got).keys() == vars(want).keys()
        for k in vars(want):
            g, w = getattr(got, k), getattr(want, k)
            assert _bits(np.asarray(g), np.asarray(w))
        assert np.shares_memory(got.points_base_m, batch.points_base_m)


def test_resampling_in_place_equals_the_copy():
    """``overwrite_particles``: the resampled rows of ``_resample_kernel``'s copy, written into the
    array itself (5 and 7 columns), the other rows untouched, the weights alike."""
    from trackstamp.tracking import association as asc
    rng = np.random.default_rng(3)
    for d in (5, 7):
        for _ in range(50):
            t = int(rng.integers(1, 12))
            parts = rng.normal(size=(t, 200, d))
            w = rng.random((t, 200)) ** 6
            w /= w.sum(axis=1, keepdims=True)
            mask = rng.random(t) < 0.6
            u0 = rng.random((int(mask.sum()), 1))
            w1, w2 = w.copy(), w.copy()
            want = asc._resample_kernel(parts, w1, mask, u0)
            mine = parts.copy()
            got = asc._resample_inplace_kernel(mine, w2, mask, u0)
            assert got is mine and _bits(got, want) and _bits(w1, w2)
