"""Session 13 (helper SPEEDF), bit for bit: the association with its clusters of three or more
tracks solved inside the one compiled call (``association._associate_solved_kernel``) against the
two-call path (``SampleJPDA._solve_compiled = False``; the tracker over a crowd:
test_speed3_association_exact.py), the split prediction
(``motion_model._predict_split_kernel``: a block's draws first, then its arithmetic vectorised)
against the scalar ``_predict_trig_kernel``, the resampling's element-wise copy against fancy
indexing, and the extents pool's compiled ``reserve`` against its numpy expression."""

import math

import numpy as np
import pytest

import trackstamp.tracking.association as asc
import trackstamp.tracking.motion_model as mm
from trackstamp.features.laser import RunningExtentsPool, _reserve_need_kernel
from trackstamp.tracking.association import SampleJPDA
from trackstamp.tracking.centroid_noise import TrackSigmaJPDA

_FIELDS = ("beta", "beta0", "exact", "gated", "particles", "weights")


def _bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _crowd(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """2-14 tracks of 200 particles (trig layout) packed within a few metres, weighted or uniform,
    and 0-20 centroids among them: clusters of three and more tracks in most draws."""
    t, m = int(rng.integers(2, 15)), int(rng.choice([0, 1, 4, 9, 20]))
    centres = rng.uniform(-2.0, 2.0, (t, 2)) * float(rng.choice([0.5, 1.0, 3.0]))
    parts = np.zeros((t, 200, 5))
    parts[..., :2] = centres[:, None] + float(rng.choice([0.05, 0.2, 0.5])) * rng.normal(size=(t, 200, 2))
    parts[..., 2] = rng.uniform(-np.pi, np.pi, (t, 200))
    parts[..., 3] = rng.uniform(0.0, 2.0, (t, 200))
    w = rng.random((t, 200)) ** 4 if rng.random() < 0.5 else np.ones((t, 200))
    w /= w.sum(axis=1, keepdims=True)
    cents = centres[rng.integers(t, size=m)] + 0.3 * rng.normal(size=(m, 2))
    return mm.with_trig(parts), w, cents


@pytest.mark.parametrize("per_track_sigma", [False, True])
def test_clusters_solved_in_the_call_equal_the_two_calls(per_track_sigma):
    """Random crowds (cheap-JPDA fallbacks included, by a small ``max_events`` in some): every field
    of the association, bit for bit, in place and into a copy; the fused path is taken in most."""
    rng = np.random.default_rng(1313)
    seen = {"fused clusters": 0, "fallback": 0, "resampled": 0}
    for k in range(160):
        parts, w, cents = _crowd(rng)
        cls = TrackSigmaJPDA if per_track_sigma else SampleJPDA
        kw = dict(p_detection=0.9, clutter_density_per_m2=0.01, measurement_sigma_m=0.25,
                  max_events=int(rng.choice([20000, 20000, 40])))
        new, old = cls(**kw), cls(**kw)
        old._solve_compiled = False
        if per_track_sigma:
            sig = rng.uniform(0.1, 0.25, w.shape[0])
            new.sigma_rows = old.sigma_rows = sig
        overwrite = bool(k % 2)
        seed = int(rng.integers(1 << 30))
        p_new, p_old = parts.copy(), parts.copy()
        got = new.associate(p_new, w.copy(), cents, np.random.default_rng(seed), overwrite_particles=overwrite)
        want = old.associate(p_old, w.copy(), cents, np.random.default_rng(seed), overwrite_particles=overwrite)
        for name in _FIELDS:
            assert _bits(getattr(got, name), getattr(want, name)), (k, name)
        sig2 = (new.sigma_rows if per_track_sigma else np.full(w.shape[0], 0.25)) ** 2
        out = asc._associate_solved_kernel(parts, w, cents, new.gate_m, new.gate_spread_factor, sig2,
                                           2.0 * np.pi * sig2, 0.9, 0.01, 0.1, kw["max_events"], 100.0, True)
        rest = asc._associate_rows_kernel(parts, w, cents, new.gate_m, new.gate_spread_factor, sig2,
                                          2.0 * np.pi * sig2, 0.9, 0.01, 0.1, kw["max_events"], 100.0, True)[10]
        seen["fused clusters"] += bool(out[0]) and rest.size > 0
        seen["fallback"] += not out[0]
        seen["resampled"] += not np.array_equal(got.particles, parts)
    assert min(seen.values()) > 5, seen


@pytest.mark.parametrize("dt_s", [1.0 / 37.5, 0.05, 0.098])
def test_split_prediction_equals_the_scalar_pass(dt_s):
    """Headings anywhere in [-pi, pi) (wraps both ways), speeds near 0 (reversals), turn rates up to
    the limit: the particles and the generator state of ``_predict_trig_kernel``, bit for bit, in
    place, into ``out`` and into a new array, for 1 to 700 particles (partial blocks)."""
    rng = np.random.default_rng(77)
    for n in (1, 3, 255, 256, 257, 700):
        p = np.zeros((n, 5))
        p[:, :2] = rng.uniform(-20, 20, (n, 2))
        p[:, 2] = rng.uniform(-np.pi, np.pi, n)
        p[:, 2][: n // 4] = np.pi - rng.uniform(0, 1e-3, n // 4)
        p[:, 3] = rng.choice([0.0, 0.01, 1.5, 19.9], n)
        p[:, 4] = rng.uniform(-2.0, 2.0, n)
        p = mm.with_trig(p)
        s1, s2, s3, s4 = (mm.generator_state(n) for _ in range(4))
        sq = math.sqrt(dt_s)
        want = np.empty_like(p)
        mm._predict_trig_kernel(p, want, s1, dt_s, 2.0 * sq, 1.0 * sq, 0.1 * sq, 20.0, 2.0)
        got = p.copy()
        assert mm._predict_split_kernel(got, s2, dt_s, 2.0 * sq, 1.0 * sq, 0.1 * sq, 20.0, 2.0)
        assert _bits(got, want) and s1[0] == s2[0]
        assert _bits(mm.predict_fast(p, dt_s, s3), want) and s3[0] == s1[0]
        out = np.empty_like(p)
        assert mm.predict_fast(p, dt_s, s4, out=out) is out and _bits(out, want) and s4[0] == s1[0]


@pytest.mark.parametrize("case", ["long gap", "turn above the limit", "heading outside", "nan"])
def test_split_prediction_refuses_outside_its_bound(case):
    """Where the bound fails the split kernel writes and draws nothing, and ``predict_fast`` gives
    the scalar pass's values."""
    rng = np.random.default_rng(3)
    p = np.zeros((300, 5))
    p[:, 2] = rng.uniform(-np.pi, np.pi, 300)
    p[:, 3] = 1.0
    p[:, 4] = rng.uniform(-1.0, 1.0, 300)
    dt_s = 0.5 if case == "long gap" else 0.03
    if case == "turn above the limit":
        p[7, 4] = 2.5
    elif case == "heading outside":
        p[7, 2] = 4.0
    elif case == "nan":
        p[7, 4] = np.nan
    p = mm.with_trig(p)
    sq = math.sqrt(dt_s)
    s1, s2 = mm.generator_state(5), mm.generator_state(5)
    got = p.copy()
    assert not mm._predict_split_kernel(got, s2, dt_s, 2.0 * sq, 1.0 * sq, 0.1 * sq, 20.0, 2.0)
    assert _bits(got, p) and s2[0] == s1[0]
    want = np.empty_like(p)
    mm._predict_trig_kernel(p, want, s1, dt_s, 2.0 * sq, 1.0 * sq, 0.1 * sq, 20.0, 2.0)
    assert _bits(mm.predict_fast(p, dt_s, s2), want) and s2[0] == s1[0]


def test_resampling_copies_the_rows_fancy_indexing_picks():
    """The resampled rows are the source rows at the searched indices (as ``src[idx]``), the others
    untouched, the resampled rows' weights 1 / P."""
    rng = np.random.default_rng(8)
    parts = rng.normal(size=(6, 200, 7))
    w = rng.random((6, 200)) ** 6
    w /= w.sum(axis=1, keepdims=True)
    mask = np.array([True, False, True, True, False, True])
    u0 = rng.random((4, 1))
    got_w = w.copy()
    got = asc._resample_kernel(parts, got_w, mask, u0)
    want = parts.copy()
    rows = np.flatnonzero(mask)
    cum = np.concatenate([np.r_[np.cumsum(w[i])[:-1], 1.0] + k for k, i in enumerate(rows)])
    for k, i in enumerate(rows):
        lo = np.searchsorted(cum, (u0[k, 0] + np.arange(200.0)) / 200 + k, side="right")
        want[i] = parts[i][np.clip(lo - k * 200, 0, 199)]
    assert _bits(got, want)
    assert np.all(got_w[mask] == 1.0 / 200) and _bits(got_w[~mask], w[~mask])


def test_extents_reserve_need_equals_numpy():
    rng = np.random.default_rng(4)
    count = rng.integers(0, 500, 40)
    for n in (1, 2, 7, 40):
        slots = rng.permutation(40)[:n].astype(np.int64)
        assert _reserve_need_kernel(count, slots) == int(count[slots].max()) + n
    assert _reserve_need_kernel(count, np.zeros(0, dtype=np.int64)) == 0
    pool = RunningExtentsPool(slots=4, capacity=8)
    pool._count[:] = [3, 9, 0, 1]
    pool.reserve(np.array([0, 1], dtype=np.int64))
    assert pool._along.shape == (4, 16) and pool._across.shape == (4, 16)
