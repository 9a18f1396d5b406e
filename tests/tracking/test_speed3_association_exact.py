"""Session 8's compiled association gives the values of the path it replaced, bit for bit: the
enumeration of clusters of three or more tracks (``_enumerate_kernel`` + ``_marginals_kernel``
against the numpy :func:`_enumerate_cluster`), ``solve_clusters`` against the loop of
``solve_cluster``, and ``SampleJPDA.associate`` (fewer compiled calls) against the previous
sequence of kernels and numpy calls, kept here; then the whole tracker on a seeded crowd."""

import numpy as np
import pytest

import trackstamp.tracking.association as asc
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.tracking.association import (
    AssociationResult,
    SampleJPDA,
    _closed_form_kernel,
    _enumerate_cluster,
    _enumerate_kernel,
    _marginals_kernel,
    joint_association_probabilities,
    solve_cluster,
)
from trackstamp.tracking.synthetic import make_scene
from trackstamp.tracking.tracker import Tracker


def _bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _loop_of_solve_cluster(g, track_label, seg_label, rest, b, max_events, beta, beta0, exact):
    """``solve_clusters`` before session 8: each cluster by the numpy ``solve_cluster``."""
    for c in rest:
        solve_cluster(g, track_label == c, seg_label == c, b, max_events, beta, beta0, exact)


def joint_previous(mean_likelihood, gated, p_detection, clutter_density_per_m2, max_events=20000):
    """``joint_association_probabilities`` before session 8 (the same closed forms, then the
    clusters left one by one by the numpy ``solve_cluster``)."""
    compiled = asc.solve_clusters
    asc.solve_clusters = _loop_of_solve_cluster
    try:
        return joint_association_probabilities(mean_likelihood, gated, p_detection, clutter_density_per_m2,
                                               max_events)
    finally:
        asc.solve_clusters = compiled


def associate_previous(self: SampleJPDA, particles, weights, centroids_m, rng) -> AssociationResult:
    """``SampleJPDA.associate`` before session 8 (its kernels one by one, numpy in between)."""
    particles = np.ascontiguousarray(particles, dtype=np.float64)
    weights = np.ascontiguousarray(weights, dtype=np.float64)
    centroids_m = np.ascontiguousarray(centroids_m, dtype=np.float64).reshape(-1, 2)
    t, p = weights.shape
    m = centroids_m.shape[0]
    pos, d2 = asc._mean_and_sq_dist_kernel(particles, weights)
    spread = np.sqrt(np.einsum("tp,tp->t", weights, d2))
    gated = asc._gate_kernel(pos, spread, centroids_m, self.gate_m, self.gate_spread_factor)
    ti, sj = np.nonzero(gated)
    mean_l = np.zeros((t, m))
    lik = lbar = None
    if ti.size:
        sig2 = self.measurement_sigma_m ** 2
        lik = asc._likelihoods_kernel(particles, centroids_m, ti, sj, sig2, 2.0 * np.pi * sig2)
        ti, sj, lik, lbar = asc.drop_underflow(gated, ti, sj, lik, np.einsum("kp,kp->k", weights[ti], lik))
        mean_l[ti, sj] = lbar
    beta, beta0, exact = joint_previous(mean_l, gated, self.p_detection, self.clutter_density_per_m2,
                                        self.max_events)
    if lik is None:
        lik, lbar = np.zeros((0, p)), np.zeros(0)
    new_w, mask = asc._reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, self.ess_fraction * p)
    if mask.any():
        r = int(np.count_nonzero(mask))
        particles = asc._resample_kernel(particles, new_w, mask, rng.random((r, 1)))
        new_w[mask] = 1.0 / p
    return AssociationResult(beta, beta0, exact, gated, particles, new_w)


def _compiled_cluster(g, b, max_events):
    """The compiled enumeration of the whole (n, m) ``g`` as one cluster: None when it gives up."""
    n, m = g.shape
    logg = asc.log_libm(np.where(g > 0, g, 1.0))  # (session 16: libm's, as _enumerate_cluster takes them)
    status, shifted, parents, options, sizes = _enumerate_kernel(
        g, logg, asc._log_b(b), np.arange(n), np.arange(m), max_events)
    if status == 1:
        return None
    assert status == 0
    beta, beta0 = np.full((n, m), -1.0), np.full(n, -1.0)  # every entry must be written
    _marginals_kernel(asc.exp_libm(shifted), parents, options, sizes, np.arange(n), np.arange(m), beta, beta0)
    return beta, beta0


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_enumeration_equals_numpy(seed):
    """Clusters of 2-8 tracks, 1-12 segments, sparse to dense gates, factors over many orders of
    magnitude, b = 0 (every track detected) too, event limits from 5 to 20000: the compiled
    enumeration gives up exactly when the numpy one does (the lower bound's skip included) and
    otherwise gives its marginals bit for bit."""
    rng = np.random.default_rng(seed)
    n_solved = n_none = 0
    for _ in range(700):
        n, m = int(rng.integers(2, 9)), int(rng.integers(1, 13))
        gated = rng.random((n, m)) < rng.uniform(0.15, 0.9)
        g = np.where(gated, rng.lognormal(0.0, 3.0, (n, m)), 0.0)
        b = float(rng.choice([0.1, 0.5, 0.0]))
        max_events = int(rng.choice([5, 30, 200, 20000]))
        with np.errstate(invalid="ignore"):  # b = 0 and no gated track: -inf - -inf, in both
            want = _enumerate_cluster(g, b, max_events)
            got = _compiled_cluster(g, b, max_events)
        assert (got is None) == (want is None)
        if want is not None:
            assert _bits(got[0], want[0]) and _bits(got[1], want[1])
            n_solved += 1
        else:
            n_none += 1
    assert n_solved > 150 and n_none > 150


def test_solve_clusters_equals_the_loop_of_solve_cluster():
    """Random gate graphs (clusters of every size, fallbacks, b = 0 too) and one cluster of more
    than 63 segments (the numpy matrix form): ``joint_association_probabilities`` equals the
    version that solved each cluster with the numpy ``solve_cluster``."""
    rng = np.random.default_rng(21)
    n_rest = 0
    for _ in range(500):
        t, m = int(rng.integers(0, 22)), int(rng.integers(0, 30))
        gated = rng.random((t, m)) < rng.choice([0.05, 0.15, 0.35])
        lik = rng.random((t, m)) * rng.choice([1e-6, 1.0, 100.0])
        p_d, max_events = float(rng.choice([0.5, 0.9, 1.0])), int(rng.choice([3, 50, 20000]))
        with np.errstate(invalid="ignore", divide="ignore"):
            got = joint_association_probabilities(lik, gated, p_d, 0.01, max_events)
            want = joint_previous(lik, gated, p_d, 0.01, max_events)
        for x, y in zip(got, want, strict=True):
            assert _bits(x, y)
        if t and m:
            g = np.where(gated, p_d * lik / 0.01, 0.0)
            n_rest += _closed_form_kernel(g, gated, 1.0 - p_d, max_events)[4].size
    assert n_rest > 200
    # 3 tracks sharing segments among 70: the bitmask cannot hold them
    gated = np.zeros((3, 70), dtype=bool)
    gated[0, [0, 65]] = gated[1, [65, 69]] = gated[2, [69, 3]] = True
    lik = np.linspace(0.1, 2.0, 210).reshape(3, 70)
    for x, y in zip(joint_association_probabilities(lik, gated, 0.9, 0.05),
                    joint_previous(lik, gated, 0.9, 0.05), strict=True):
        assert _bits(x, y)


def _track_cloud(rng, t, p):
    centres = rng.uniform(-6, 6, (t, 2))  # close together: multi-track clusters
    parts = np.zeros((t, p, 5))
    parts[..., :2] = centres[:, None] + rng.normal(0, rng.uniform(0.05, 0.8, (t, 1, 1)), (t, p, 2))
    parts[..., 2] = rng.uniform(-np.pi, np.pi, (t, p))
    parts[..., 3] = rng.normal(0, 3, (t, p))
    w = rng.random((t, p)) ** 3
    w /= w.sum(axis=1, keepdims=True)
    return parts, w, centres


def test_associate_equals_the_previous_path():
    """Random tracks and centroids (no tracks, no segments, far centroids whose likelihood
    underflows, crowds that fall back to cheap JPDA, P_D = 1): every field of the result and the
    generator's state afterwards equal the previous path's; the input arrays are left as they
    were."""
    rng = np.random.default_rng(5)
    seen = {"resampled": 0, "fallback": 0, "empty": 0}
    for trial in range(300):
        t, m, p = int(rng.integers(0, 16)), int(rng.integers(0, 25)), int(rng.choice([20, 200]))
        parts, w, centres = _track_cloud(rng, t, p)
        near = centres[rng.integers(0, t, m // 2)] + rng.normal(0, 0.4, (m // 2, 2)) if t else np.zeros((0, 2))
        cents = np.concatenate([near, rng.uniform(-8, 8, (m - near.shape[0], 2))])
        if trial % 7 == 0 and t:  # a track whose gate is wide but whose particles are far from a centroid
            parts[0, :, :2] = centres[0] + rng.normal(0, 0.01, (p, 2))
            parts[0, 0, :2] += 12.0
            cents = np.concatenate([cents, centres[:1] + [9.0, 0.0]])
        a = SampleJPDA(p_detection=float(rng.choice([0.9, 1.0])), max_events=int(rng.choice([50, 20000])),
                       measurement_sigma_m=float(rng.choice([0.05, 0.25])))
        keep = parts.copy(), w.copy()
        r1, r2 = np.random.default_rng(trial), np.random.default_rng(trial)
        with np.errstate(invalid="ignore", divide="ignore"):
            got = a.associate(parts, w, cents, r1)
            want = associate_previous(a, parts, w, cents, r2)
        for f in ("beta", "beta0", "exact", "gated", "particles", "weights"):
            assert _bits(getattr(got, f), getattr(want, f)), f
        assert r1.bit_generator.state == r2.bit_generator.state
        assert _bits(parts, keep[0]) and _bits(w, keep[1])
        seen["resampled"] += got.particles is not parts
        seen["fallback"] += int((~got.exact).any())
        seen["empty"] += t == 0 or cents.shape[0] == 0
    assert min(seen.values()) > 5


def test_tracker_on_a_crowd_equals_the_previous_association(monkeypatch):
    """The tracker over a seeded crowd (clusters of three and more tracks every few scans):
    every observation, the particles and weights after every scan and the track summaries are
    those of the previous association path."""
    scene = make_scene(n_targets=20, duration_s=4.0, seed=808)
    n_clusters = [0]
    compiled = asc._enumerate_kernel  # counted in the previous path (the new one enumerates inside one compiled call)

    def counted(*args):
        n_clusters[0] += 1
        return compiled(*args)

    def run():
        tr = Tracker.from_config(TrackerConfig(), PersistencyConfig())
        out = []
        for s in scene.scans:
            obs = tr.step(s.stamp_s, s.segments, s.odom_T_base)
            out.append([(o.track_id, o.segment.points_base_m.tobytes(), o.speed_mps, o.redetected, o.persistency)
                        for o in obs] + [tr._particles.tobytes(), tr._weights.tobytes()])
        return out, [(s.track_id, s.t_end_s, s.n_scans, s.persistency, s.max_speed_mps) for s in tr.finish()]

    new = run()
    monkeypatch.setattr(SampleJPDA, "associate", associate_previous)
    monkeypatch.setattr(SampleJPDA, "_solve_compiled", False)  # the per-track sigmas' path: clusters between calls
    monkeypatch.setattr(asc, "_enumerate_kernel", counted)
    monkeypatch.setattr(asc, "solve_clusters", asc.solve_clusters_loop)  # one cluster at a time (session 15)
    old = run()
    assert n_clusters[0] > 20
    assert sum(len(o) - 2 for o in new[0]) > 300
    assert new == old


def _resample_by_bisection(particles, weights, mask, u0):
    """The resampling before session 8, in plain Python: every draw found by a binary search over
    all the selected rows' offset cumulative weights (side "right"); rows set to 1 / P."""
    t, p = weights.shape
    rows = np.flatnonzero(mask)
    cum = np.concatenate([np.r_[np.cumsum(weights[i])[:-1], 1.0] + k for k, i in enumerate(rows)]).tolist()
    out, new_w = particles.copy(), weights.copy()
    for k, i in enumerate(rows):
        for j in range(p):
            v = (float(u0[k, 0]) + j) / p + k
            lo, hi = 0, len(cum)
            while lo < hi:
                mid = (lo + hi) // 2
                if cum[mid] <= v:
                    lo = mid + 1
                else:
                    hi = mid
            out[i, j] = particles[i, min(max(lo - k * p, 0), p - 1)]
        new_w[i] = 1.0 / p
    return out, new_w


def test_resampling_walk_equals_the_binary_search():
    """Normalised weights, sums a little above or below 1 (offset cumulative weights that do not
    ascend: the binary search is kept there), zeros, NaN, draws at 0 and just below 1: the
    particles and weights of the previous binary search, bit for bit."""
    rng = np.random.default_rng(9)
    n_descending = 0
    for trial in range(400):
        t, p = int(rng.integers(1, 8)), int(rng.choice([1, 2, 7, 40]))
        parts = rng.normal(size=(t, p, 5))
        w = rng.random((t, p)) ** float(rng.choice([1, 3, 30]))
        w[rng.random((t, p)) < 0.3 * (trial % 3 == 0)] = 0.0
        w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-300) * (rng.uniform(0.999, 1.001) if trial % 2 else 1.0)
        if trial % 17 == 0:
            w[0, rng.integers(0, p)] = np.nan
        mask = rng.random(t) < 0.7
        mask[0] = True
        u0 = rng.random((int(mask.sum()), 1))
        if trial % 11 == 0:
            u0[:] = rng.choice([0.0, np.nextafter(1.0, 0.0)])
        got_w = w.copy()
        got = asc._resample_kernel(parts, got_w, mask, u0)
        want, want_w = _resample_by_bisection(parts, w, mask, u0)
        assert _bits(got, want) and _bits(got_w, want_w)
        cum = np.concatenate([np.r_[np.cumsum(w[i])[:-1], 1.0] + k for k, i in enumerate(np.flatnonzero(mask))])
        n_descending += bool(np.any(~(cum[1:] >= cum[:-1])))
    assert 50 < n_descending < 350
