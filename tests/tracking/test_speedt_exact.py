"""Session 9's fused step phases (helper SPEEDT) give the values of the code they replace, bit for
bit: the per-measurement values, the best segments and means, the HMM step with its bookkeeping,
the deleter's rules (b)-(e), the factor/reweight fusion of the association, the reshape-free
prediction and the grouping's new order. Each phase's previous code is kept as the tracker's
``*_reference`` method (``Tracker._compiled = False`` runs them all), and the whole tracker with
them gives every observation, particle, weight and track of the compiled one."""

import numpy as np
import pytest

from tests.tracking.test_speed2_exact import _bits
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D, SegmentBatch, TrackObservation
from trackstamp.tracking import association as asc
from trackstamp.tracking import measurements
from trackstamp.tracking import motion_model as mm
from trackstamp.tracking import tracker as trk
from trackstamp.tracking.deleter import PersistencyDeleter
from trackstamp.tracking.initiator import DynamicSegmentInitiator
from trackstamp.tracking.persistency import HMMPersistency, forward_update, forward_update_kernel
from trackstamp.tracking.synthetic import make_scene
from trackstamp.tracking.tracker import Tracker


def _batch(rng, m_max=30, empty=False):
    counts = rng.integers(0 if empty else 1, 12, size=int(rng.integers(0, m_max)))
    bounds = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    n = int(bounds[-1])
    pts = rng.uniform(-20, 20, size=(n, 2))
    pdyn = rng.random(n)
    if rng.random() < 0.3:
        pdyn[rng.random(n) < 0.1] = np.nan
    beams = np.arange(n, dtype=np.int64) * 2
    return SegmentBatch(1.0, pts, beams, pdyn, bounds)


def _tracker(**over):
    return Tracker.from_config(TrackerConfig(**over), PersistencyConfig())


def test_segment_values_equal_the_reference():
    rng = np.random.default_rng(1)
    for _ in range(400):
        tr = _tracker(redetect_kth_p_dynamic=float(rng.choice([0.7, 1.0])), redetect_kth=int(rng.integers(1, 5)))
        batch = _batch(rng)
        pose = Pose2D(*rng.normal(size=3) * 5)
        got = tr._segment_values(batch, pose)
        want = tr._segment_values_reference(batch, pose)
        for g, w in zip(got, want, strict=True):
            assert _bits(g, w)


def test_group_batch_new_order_equals_the_numpy_path():
    """The consecutive rule's kernel now runs first, also where the batch needs no merging (all
    blocks non-empty and one block, or ``group_m <= 0``): the same bounds as before."""
    rng = np.random.default_rng(2)
    for _ in range(400):
        batch = _batch(rng, m_max=8, empty=bool(rng.random() < 0.5))
        g = float(rng.choice([0.0, 0.5, 3.0]))
        got = trk.group_batch(batch, g)
        want = measurements._group_numpy(batch, g)
        assert _bits(got.bounds, want.bounds)
        assert _bits(got.points_base_m, want.points_base_m)


def _particles(rng, t, p=200):
    parts = np.empty((t, p, 5))
    parts[..., :2] = rng.normal(size=(t, 1, 2)) * 10 + rng.normal(size=(t, p, 2)) * 0.3
    parts[..., 2] = rng.uniform(-np.pi, np.pi, (t, p))
    parts[..., 3] = rng.uniform(0, 3, (t, p))
    parts[..., 4] = rng.normal(size=(t, p)) * 0.3
    w = rng.random((t, p))
    return parts, w / w.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("seed", [0, 1])
def test_best_segments_equal_the_reference(seed):
    """Betas of 1 to 40 tracks over 0 to 6 segments (one column: numpy sums it pairwise, several:
    row after row), ties, exact zeros and NaN rows."""
    rng = np.random.default_rng(seed)
    for _ in range(300):
        t, m = int(rng.integers(1, 41)), int(rng.choice([0, 1, 1, 2, 3, 6]))
        tr = _tracker()
        tr._particles, tr._weights = _particles(rng, t)
        beta = rng.random((t, m)) ** 4 * rng.choice([1.0, 1e-9], size=(t, m))
        if m and rng.random() < 0.3:
            beta[rng.integers(t), :] = 0.0
            beta[rng.integers(t)] = beta[rng.integers(t), 0]  # a tie
        if m and rng.random() < 0.1:
            beta[rng.integers(t), rng.integers(m)] = np.nan
        dynamic = rng.random(m) < 0.5
        mean_pdyn = rng.random(m)
        cent = rng.normal(size=(m, 2))
        radius = rng.random(m)
        got = tr._best_segments(beta, dynamic, mean_pdyn, cent, radius)
        want = tr._best_segments_reference(beta, dynamic, mean_pdyn, cent, radius)
        for g, w in zip(got, want, strict=True):
            assert _bits(g, w)


def test_forward_update_kernel_equals_numpy():
    rng = np.random.default_rng(3)
    hmm = HMMPersistency(np.array([[0.9926, 0.0074], [0.0026, 0.9974]]))
    for _ in range(200):
        p = rng.random(int(rng.integers(0, 30)))
        y = rng.random(p.size) < 0.5
        out = np.empty(p.size)
        forward_update_kernel(p, y, hmm.transition_matrix, hmm.observation_model, out)
        assert _bits(out, forward_update(p, y, hmm.transition_matrix, hmm.observation_model))


def _state(rng, tr, t):
    stamp = 10.0
    tr._p = rng.choice([0.01, 0.04, 0.05, 0.3, 0.6, 0.95], t)
    tr._t_start = stamp - rng.choice([0.5, 0.76, 1.56, 3.0, 9.0], t)
    tr._n_steps = rng.integers(0, 50, t)
    tr._t_last_step = rng.uniform(0, 10, t)
    tr._p_max = rng.choice([0.0, 0.4, 0.5, 0.9], t)
    tr._low_since = np.where(rng.random(t) < 0.5, np.nan, stamp - rng.choice([0.5, 1.0, 6.0], t))
    tr._t_last_update = rng.uniform(0, 10, t)
    tr._n_scans = rng.integers(0, 50, t)
    tr._extent = rng.choice([0.1, 0.7, 1.0, 2.0, 5.0], t)
    tr._max_speed = rng.uniform(0, 3, t)
    return stamp


def _state_arrays(tr):
    return [getattr(tr, n).copy() for n in ("_p", "_t_start", "_n_steps", "_t_last_step", "_p_max", "_low_since",
                                            "_t_last_update", "_n_scans", "_extent", "_max_speed")]


def test_hmm_step_equals_the_reference():
    rng = np.random.default_rng(4)
    for _ in range(300):
        t = int(rng.integers(1, 25))
        a, b = _tracker(), _tracker()
        stamp = _state(rng, a, t)
        for n in ("_p", "_t_start", "_n_steps", "_t_last_step", "_p_max", "_low_since", "_t_last_update",
                  "_n_scans", "_extent", "_max_speed"):
            setattr(b, n, getattr(a, n).copy())
        updated = rng.random(t) < 0.6
        rb = rng.uniform(0, 1.5, t)
        speed = rng.choice([0.0, 0.3, 1.0, 2.5, 4.0], t)
        red = rng.random(t) < 0.5
        has_m = bool(rng.random() < 0.9)
        ra, rb_ = red.copy(), red.copy()
        got = a._hmm_step(stamp, has_m, updated, rb, speed, ra)
        want = b._hmm_step_reference(stamp, has_m, updated, rb, speed, rb_)
        assert _bits(ra, rb_)
        for g, w in zip(got, want, strict=True):
            assert _bits(g, w)
        for g, w in zip(_state_arrays(a), _state_arrays(b), strict=True):
            assert _bits(g, w)


def test_rules_equal_the_three_methods():
    """Rules (b)-(e) with every option, lost tracks, tied first stamps, NaN extents."""
    rng = np.random.default_rng(5)
    n_gone = 0
    for _ in range(600):
        d = PersistencyDeleter(p_delete=0.05, min_age_s=float(rng.choice([1.56, 8.0])),
                               max_unpersistent_s=1.0, static_speed_mps=float(rng.choice([0.0, 0.5])),
                               max_unpersistent_moving_s=5.0, min_age_static_s=float(rng.choice([1.56, 3.0])),
                               min_age_max_extent_m=float(rng.choice([1.0, np.inf])),
                               duplicate_m=float(rng.choice([0.5, 2.0])), duplicate_speed_mps=1.0,
                               shadow_m=float(rng.choice([0.0, 0.0, 1.5])))
        t = int(rng.integers(0, 16))
        stamp = 10.0
        t_start = stamp - rng.choice([0.5, 1.56, 3.0, 9.0], t)
        p = rng.choice([0.01, 0.05, 0.5], t)
        est = rng.random(t) < 0.5
        low = np.where(rng.random(t) < 0.3, np.nan, stamp - rng.choice([0.5, 1.0, 6.0], t))
        speed = rng.choice([0.0, 0.5, 2.0], t)
        ext = rng.choice([0.3, 1.0, 2.0, 4.0], t)
        if t and rng.random() < 0.1:
            ext[rng.integers(t)] = np.nan
        pos = rng.uniform(0, 3, (t, 2))
        vel = rng.normal(size=(t, 2))
        lost = rng.random(t) < (0.3 if rng.random() < 0.5 else 0.0)
        got = d.rules(stamp, t_start, p, est, low, speed, ext, pos, vel, lost)
        want = d.rules_reference(stamp, t_start, p, est, low, speed, ext, pos, vel, lost)
        assert _bits(got, want)
        n_gone += int(got.sum())
    assert n_gone > 300


def test_factor_reweight_fusion_equals_the_two_kernels():
    rng = np.random.default_rng(6)
    for _ in range(200):
        t, m = int(rng.integers(1, 12)), int(rng.integers(1, 8))
        parts, w = _particles(rng, t)
        cent = parts[rng.integers(t, size=m), 0, :2] + rng.normal(size=(m, 2)) * 0.5
        jpda = asc.SampleJPDA(measurement_sigma_m=0.25)
        pos, d2 = asc._mean_and_sq_dist_kernel(parts, w)
        gated, ti, sj, lik, w_pairs = asc._gate_likelihoods_kernel(
            parts, w, pos, np.einsum("tp,tp->t", w, d2), cent, 1.5, 2.0, 0.0625, 2.0 * np.pi * 0.0625)
        lbar = np.einsum("kp,kp->k", w_pairs, lik)
        args = (ti, sj, lik, lbar, jpda.p_detection, jpda.clutter_density_per_m2, 0.1, 20000)
        fused = asc._factors_reweight_kernel(gated.copy(), *args, w, 100.0)
        plain = asc._factors_closed_form_kernel(gated.copy(), *args)
        for g, x in zip(fused[:10], plain, strict=True):
            assert _bits(g, x)
        if plain[-1].size == 0:
            new_w, mask = asc._reweight_kernel(w, plain[5], plain[6], *plain[:4], 100.0)
            assert _bits(fused[10], new_w) and _bits(fused[11], mask) and fused[12] == mask.sum()
        else:
            assert fused[10].size == 0 and fused[12] == 0


def test_einsum_rows_equal_numpy():
    """The compiled dot products take numpy's order (rows of any length, mixed magnitudes and
    signs, unaligned rows); the fused association is used only where they do."""
    assert asc.EINSUM_DOT_EXACT
    rng = np.random.default_rng(10)
    for _ in range(2000):
        k, p = int(rng.integers(0, 30)), int(rng.choice([1, 2, 3, 5, 8, 9, 16, 17, 64, 100, 199, 200, 201, 1000]))
        x = (rng.random((k, p)) - float(rng.choice([0.0, 0.5]))) * rng.choice([1.0, 1e-5, 1e5], size=(k, p))
        y = rng.random((k, p)) ** 3
        if rng.random() < 0.3:  # an unaligned operand
            buf = np.empty(k * p + 1)
            buf[1:] = x.ravel()
            x = buf[1:].reshape(k, p)
        out = np.empty(k)
        asc._einsum_rows(np.ascontiguousarray(x), y, out)
        assert _bits(out, np.einsum("kp,kp->k", x, y))


@pytest.mark.parametrize("seed", [0, 1])
def test_associate_equals_the_session8_calls(seed):
    """Tracks crowded together (clusters of one, two and more tracks: closed forms and the
    enumeration), far apart, without segments; resampling draws included."""
    rng = np.random.default_rng(seed)
    jpda = asc.SampleJPDA(measurement_sigma_m=0.25)
    n_rest = 0
    for _ in range(150):
        t, m = int(rng.integers(1, 14)), int(rng.choice([0, 1, 3, 8, 15]))
        parts, w = _particles(rng, t)
        parts[..., :2] *= float(rng.choice([0.05, 0.3, 1.0]))
        cent = parts[rng.integers(t, size=m), 0, :2] + rng.normal(size=(m, 2)) * 0.4
        if rng.random() < 0.5:
            w = np.full_like(w, 1.0 / w.shape[1])
        seed_draws = int(rng.integers(1 << 30))
        got = jpda.associate(parts, w, cent, np.random.default_rng(seed_draws))
        want = jpda._associate_reference(parts, w, cent, np.random.default_rng(seed_draws))
        for name in ("beta", "beta0", "exact", "gated", "particles", "weights"):
            assert _bits(getattr(got, name), getattr(want, name)), name
        if m:
            n_rest += asc._associate_kernel(parts, w, cent, 1.5, 2.0, 0.0625, 2.0 * np.pi * 0.0625, 0.9, 0.01,
                                            0.1, 20000, 100.0)[10].size > 0
    assert n_rest > 10  # clusters enumerated


def test_predict_without_reshapes_equals_the_general_path():
    rng = np.random.default_rng(7)
    for t in (1, 3, 17):
        parts, _ = _particles(rng, t)
        a = mm.predict(parts, 1 / 37.5, np.random.default_rng(t))
        b = mm.predict(np.asfortranarray(parts), 1 / 37.5, np.random.default_rng(t))  # not C: the general path
        assert _bits(a, b)


def test_select_kernel_equals_the_array_code(monkeypatch):
    """The initiator's shipped rules in one call select what its array code selects (with and
    without the tracker's dynamic rule, no track, tracks near candidates, merges of legs)."""
    rng = np.random.default_rng(8)
    n_new = 0
    for _ in range(400):
        init = DynamicSegmentInitiator(exclusion_m=float(rng.choice([0.3, 0.8])), min_points=int(rng.integers(1, 4)))
        batch = _batch(rng)
        batch = SegmentBatch(1.0, batch.points_base_m * 0.25, batch.beam_indices, batch.p_dynamic, batch.bounds)
        pose = Pose2D(*rng.normal(size=3))
        tr = _tracker()
        cent, _, _, dynamic, counts = tr._segment_values(batch, pose)
        m, t = counts.size, int(rng.integers(0, 4))
        tracks = cent[rng.integers(max(m, 1), size=t)] + rng.normal(size=(t, 2)) if m else rng.normal(size=(t, 2))
        args = (cent, rng.uniform(0.4, 1, m), counts, rng.uniform(0, 0.2, m), tracks, rng.uniform(0, 1, t),
                trk._Blocks(batch.points_base_m, batch.bounds, pose), dynamic if rng.random() < 0.5 else None)
        got = init.select(*args)
        monkeypatch.setattr(DynamicSegmentInitiator, "_compiled", False)
        want = init.select(*args)
        monkeypatch.setattr(DynamicSegmentInitiator, "_compiled", True)
        assert _bits(got, want)
        n_new += got.size
    assert n_new > 100


def test_fast_observation_equals_the_record():
    pose = Pose2D(1.0, 2.0, 0.5)
    a = trk._observation(1.5, 7, None, pose, 1.25, True, 0.75)
    b = TrackObservation(1.5, 7, None, pose, 1.25, True, 0.75)
    assert trk._FAST_RECORDS and type(a) is TrackObservation and a == b and vars(a) == vars(b)


# --- the whole tracker -------------------------------------------------------------------------
def _run(scene, cfg, compiled):
    tr = Tracker.from_config(cfg, PersistencyConfig())
    tr._compiled = tr.initiator._compiled = tr.associator._compiled = compiled
    out = []
    for s in scene.scans:
        obs = tr.step(s.stamp_s, s.segments, s.odom_T_base)
        out.append([(o.track_id, o.segment.points_base_m.tobytes(), o.speed_mps, o.redetected, o.persistency)
                    for o in obs] + [tr._particles.tobytes(), tr._weights.tobytes(), tr._p.tobytes(),
                                     tr._extent.tobytes(), tr._p_max.tobytes()])
    return out, tr.finish()


@pytest.mark.parametrize("over", [{}, {"revive_s": 2.0}, {"shadow_m": 1.0, "peel_m": 0.35},
                                  {"redetect_displacement_m": 0.5, "split_margin_m": 0.3, "chain_redetect_all": False}])
def test_tracker_equals_the_reference_phases(over):
    """A crowd on a moving ego (default config; with revivals; shadows and peeling; displacement
    evidence and splitting): every observation, particle, weight, P(Persistent), extent and
    track summary equal those of the reference phases."""
    scene = make_scene(n_targets=14, duration_s=4.0, seed=909, ego_speed_mps=1.0)
    cfg = TrackerConfig(**over)
    new = _run(scene, cfg, True)
    old = _run(scene, cfg, False)
    assert sum(len(o) - 5 for o in new[0]) > 100
    assert new == old
