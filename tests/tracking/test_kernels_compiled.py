"""The tracker's compiled kernels against their numpy versions, bit for bit, on random inputs.

The compiled prediction, weighted means and association must give exactly the numpy result
(same random stream, same roundings, sums in numpy's order), so that a fixed seed gives the
same tracks with either; a kernel that reorders a sum or drops a term fails here.
"""

import numpy as np
import pytest

from tests.tracking.numpy_reference import (
    gate_clusters,
    gate_segments,
    particle_likelihoods,
    systematic_resample,
    two_track_marginals,
)
from trackstamp.tracking.association import (
    NUMPY_EXP_LOG_EXACT,
    AssociationResult,
    SampleJPDA,
    _pairwise_sum,
    drop_underflow,
    joint_association_probabilities,
    solve_cluster,
)
from trackstamp.tracking.motion_model import (
    HEADING,
    SPEED,
    TURN_RATE,
    X,
    Y,
    predict,
    weighted_mean_state,
)


def _particles(rng: np.random.Generator, t: int, p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, P, 5) particles around T random centres (spreads 5 cm to 1 m), skewed normalised
    weights, the centres."""
    centres = rng.uniform(-20, 20, (t, 2))
    parts = np.zeros((t, p, 5))
    parts[..., :2] = centres[:, None] + rng.normal(0, rng.uniform(0.05, 1.0, (t, 1, 1)), (t, p, 2))
    parts[..., 2] = rng.uniform(-np.pi, np.pi, (t, p))
    parts[..., 3] = rng.normal(0, 5, (t, p))  # negative speeds too: the reflection branch
    parts[..., 4] = rng.normal(0, 2, (t, p))  # beyond the turn-rate clip too
    w = rng.random((t, p)) ** 3
    w /= w.sum(axis=1, keepdims=True)
    return parts, w, centres


@pytest.mark.parametrize("dt_s", [0.0, 0.0267, 0.4, 3.0])
def test_predict_matches_numpy(dt_s):
    rng = np.random.default_rng(11)
    for t, p in [(1, 10), (7, 37), (23, 200)]:
        parts, _, _ = _particles(rng, t, p)
        a = predict(parts, dt_s, np.random.default_rng(3))
        b = predict_numpy(parts, dt_s, np.random.default_rng(3))
        assert np.array_equal(a, b)
        assert np.all((a[..., 2] >= -np.pi) & (a[..., 2] < np.pi))
    # leading axes other than (T, P): a flat set of particles
    parts = _particles(rng, 1, 50)[0][0]
    assert np.array_equal(predict(parts, 0.1, np.random.default_rng(4)),
                          predict_numpy(parts, 0.1, np.random.default_rng(4)))


def test_predict_wraps_headings_like_numpy():
    """Headings just below +pi turning left cross it: both versions wrap them the same."""
    parts = np.zeros((2, 64, 5))
    parts[..., 2] = np.pi - 1e-3
    parts[..., 3] = 3.0
    parts[..., 4] = 1.5
    a = predict(parts, 0.2, np.random.default_rng(0))
    assert np.array_equal(a, predict_numpy(parts, 0.2, np.random.default_rng(0)))
    assert (a[..., 2] < 0).mean() > 0.5  # most crossed +pi


def test_weighted_mean_state_matches_numpy():
    rng = np.random.default_rng(12)
    for t, p in [(0, 200), (1, 10), (30, 200)]:
        parts, w, _ = _particles(rng, t, p)
        for x, y in zip(weighted_mean_state(parts, w), weighted_mean_state_numpy(parts, w), strict=True):
            assert x.shape == (t, 2) and np.array_equal(x, y)


def test_pairwise_sum_is_numpys():
    rng = np.random.default_rng(13)
    for n in [*range(0, 140), 200, 255, 256, 257, 1000, 4099]:
        x = rng.random(n) * rng.choice([1e-12, 1.0, 1e6], size=n)  # magnitudes that expose the order
        assert _pairwise_sum(x, n) == x.sum()


def _same(x: np.ndarray, y: np.ndarray, field: str) -> bool:
    """Bit for bit where the compiled ``exp`` / ``log`` are numpy's (``NUMPY_EXP_LOG_EXACT``; the numpy
    versions here take numpy's ``exp`` for the likelihoods); on CPUs whose
    numpy takes SIMD loops (AVX-512) they differ in the last bit, so the probabilities and weights
    agree to 1e-12 there, and the discrete outputs (gates, exact flags, resampled particles) still exactly."""
    if NUMPY_EXP_LOG_EXACT or field not in ("beta", "beta0", "weights"):
        return bool(np.array_equal(x, y))
    return bool(np.allclose(x, y, rtol=1e-12, atol=0.0))


@pytest.mark.parametrize("p", [10, 37, 200])
def test_associate_matches_numpy(p):
    """Gate, likelihoods, JPDA marginals, weight update and resampling: every output equal,
    over random scenes with near and far segments and with none."""
    rng = np.random.default_rng(14 + p)
    assoc = SampleJPDA()
    n_resampled = 0
    for trial in range(40):
        t, m = int(rng.integers(1, 30)), int(rng.integers(0, 40))
        parts, w, centres = _particles(rng, t, p)
        near = centres[rng.integers(0, t, m // 2)] + rng.normal(0, 0.5, (m // 2, 2))
        cents = np.concatenate([near, rng.uniform(-20, 20, (m - m // 2, 2))])
        a = assoc.associate(parts, w, cents, np.random.default_rng(trial))
        b = associate_numpy(assoc, parts, w, cents, np.random.default_rng(trial))
        for f in ("beta", "beta0", "exact", "gated", "particles", "weights"):
            x, y = getattr(a, f), getattr(b, f)
            assert x.shape == y.shape and _same(x, y, f), f
        n_resampled += int(np.sum(np.all(a.weights == 1.0 / p, axis=1)))
    assert n_resampled > 0  # the resampling kernel was exercised


def test_joint_association_probabilities_matches_numpy():
    """Random gate graphs from sparse to dense (one-, two- and many-track clusters, the
    enumeration's event limit hit too), detection probabilities below and at 1."""
    rng = np.random.default_rng(15)
    n_clusters = {1: 0, 2: 0, 3: 0}
    for _ in range(600):
        t, m = int(rng.integers(0, 25)), int(rng.integers(0, 30))
        gated = rng.random((t, m)) < rng.choice([0.03, 0.1, 0.3])
        lik = rng.random((t, m)) * rng.choice([1e-6, 1.0, 100.0])
        p_d, max_events = float(rng.choice([0.5, 0.9, 1.0])), int(rng.choice([3, 50, 20000]))
        with np.errstate(invalid="ignore", divide="ignore"):  # p_d = 1 with ungated tracks: 0 / 0
            a = joint_association_probabilities(lik, gated, p_d, 0.01, max_events)
            b = joint_association_probabilities_numpy(lik, gated, p_d, 0.01, max_events)
        for x, y in zip(a, b, strict=True):
            assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True)
        if t and m:
            n, labels, _ = gate_clusters(gated)
            sizes = np.bincount(labels, minlength=n)
            for k in (1, 2):
                n_clusters[k] += int(np.sum(sizes == k))
            n_clusters[3] += int(np.sum(sizes >= 3))
    assert min(n_clusters.values()) > 20

# --- the numpy versions the kernels replaced (the straightforward array code, kept as references) ---


def predict_numpy(particles: np.ndarray, dt_s: float, rng: np.random.Generator, accel_sigma_mps2: float = 2.0,
                  turn_accel_sigma_radps2: float = 1.0, position_sigma_mps: float = 0.1,
                  max_speed_mps: float = 20.0, max_turn_rate_radps: float = 2.0) -> np.ndarray:
    """``motion_model.predict`` in numpy array operations (the version before the compiled
    kernel)."""
    p = np.asarray(particles, dtype=np.float64)
    if not dt_s > 0:
        return p.copy()
    out = np.empty_like(p)
    shape = p.shape[:-1]
    h0 = p[..., HEADING]
    v0 = p[..., SPEED]
    w0 = p[..., TURN_RATE]
    noise = rng.standard_normal((4, *shape))
    sq = np.sqrt(dt_s)
    # in place, in the noise rows and a few temporaries: the same operations in the same order
    # as the plain formulas in the comments (bit for bit), without an array per intermediate
    v1 = noise[0]
    v1 *= accel_sigma_mps2 * sq
    v1 += v0  # v1 = v0 + accel_sigma * sqrt(dt) * n0
    w1 = noise[1]
    w1 *= turn_accel_sigma_radps2 * sq
    w1 += w0
    np.clip(w1, -max_turn_rate_radps, max_turn_rate_radps, out=w1)
    # a negative speed is the same motion with the heading reversed
    neg = v1 < 0
    np.abs(v1, out=v1)
    np.minimum(v1, max_speed_mps, out=v1)
    h0 = h0.copy()
    h0[neg] += np.pi
    v = np.abs(v0)
    v += v1
    v *= 0.5  # mean speed over the interval
    dh = w0 + w1
    dh *= 0.5
    dh *= dt_s  # dh = (mean turn rate) * dt
    h1 = h0 + dh
    # exact arc: v / w (sin h1 - sin h0, cos h0 - cos h1) = v dt sinc(dh / 2) (cos, sin)(h0 + dh / 2),
    # which is also its limit for w -> 0 (the straight line); 3 trigonometric calls instead of 6
    hm = 0.5 * dh
    hm += h0
    # chord = v dt sinc(dh / (2 pi)) with numpy's sinc(x) = sin(pi x) / (pi x), written out as np.sinc is
    y = dh / (2.0 * np.pi)
    y[y == 0] = 1.0e-20
    y *= np.pi
    chord = np.sin(y)
    chord /= y
    v *= dt_s
    chord *= v
    jitter = position_sigma_mps * sq
    dx = np.cos(hm)
    dx *= chord
    dx += p[..., X]
    noise[2] *= jitter
    dx += noise[2]
    out[..., X] = dx  # x + chord cos(hm) + jitter n2
    dy = np.sin(hm, out=hm)
    dy *= chord
    dy += p[..., Y]
    noise[3] *= jitter
    dy += noise[3]
    out[..., Y] = dy
    h1 += np.pi
    # (h1 + pi) % 2 pi - pi: the remainder is the identity on [0, 2 pi) (fmod is exact there),
    # so only the headings that crossed +-pi are reduced
    wrap = (h1 < 0.0) | (h1 >= 2.0 * np.pi)
    h1[wrap] = np.remainder(h1[wrap], 2.0 * np.pi)
    h1 -= np.pi
    out[..., HEADING] = h1
    out[..., SPEED] = v1
    out[..., TURN_RATE] = w1
    return out


def weighted_mean_state_numpy(particles: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per track: (T, 2) weighted mean position and (T, 2) weighted mean velocity (m/s) from
    (T, P, 5) particles and (T, P) normalised weights: :func:`weighted_mean_state` in numpy
    (the version before the compiled kernel; the same values bit for bit)."""
    pos = np.einsum("tp,tpk->tk", weights, particles[..., :2])
    h = particles[..., HEADING]
    s = particles[..., SPEED]
    vel = np.empty((*h.shape, 2))
    np.multiply(s, np.cos(h), out=vel[..., 0])
    np.multiply(s, np.sin(h), out=vel[..., 1])
    return pos, np.einsum("tp,tpk->tk", weights, vel)


def joint_association_probabilities_numpy(mean_likelihood, gated, p_detection, clutter_density_per_m2,
                                          max_events=20000):
    """``association.joint_association_probabilities`` in numpy array operations (the version
    before the compiled closed forms)."""
    t, m = gated.shape
    beta = np.zeros((t, m))
    beta0 = np.ones(t)
    exact = np.ones(t, dtype=bool)
    if t == 0 or m == 0:
        return beta, beta0, exact
    b = 1.0 - p_detection
    g = np.where(gated, p_detection * mean_likelihood / clutter_density_per_m2, 0.0)
    n, track_label, seg_label = gate_clusters(gated)
    tracks_per_cluster = np.bincount(track_label, minlength=n)
    # single-track clusters: closed form, all at once
    single = tracks_per_cluster[track_label] == 1
    if single.any():
        gs = g[single]
        denom = gs.sum(axis=1) + b
        beta[single] = gs / denom[:, None]
        beta0[single] = b / denom
    multi = tracks_per_cluster > 1
    if b > 0 and (tracks_per_cluster == 2).any():
        # two-track clusters: closed form, all at once (their events are few, never over max_events
        # unless the gates hold hundreds of segments: those stay with the enumeration)
        ta = np.flatnonzero(tracks_per_cluster[track_label] == 2)
        ta = ta[np.argsort(track_label[ta], kind="stable")].reshape(-1, 2)  # the two tracks of each
        g1, g2 = g[ta[:, 0]], g[ta[:, 1]]
        d1, d2 = gated[ta[:, 0]].sum(axis=1), gated[ta[:, 1]].sum(axis=1)
        n_events = (1 + d1) * (1 + d2) - (gated[ta[:, 0]] & gated[ta[:, 1]]).sum(axis=1)
        ok = n_events <= max_events
        ta, g1, g2 = ta[ok], g1[ok], g2[ok]
        b1, b2, b10, b20 = two_track_marginals(g1, g2, b)
        beta[ta[:, 0]], beta[ta[:, 1]] = b1, b2
        beta0[ta[:, 0]], beta0[ta[:, 1]] = b10, b20
        multi[track_label[ta[:, 0]]] = False
    for c in np.flatnonzero(multi):  # loop over the other multi-track clusters
        solve_cluster(g, track_label == c, seg_label == c, b, max_events, beta, beta0, exact)
    return beta, beta0, exact


def associate_numpy(self: SampleJPDA, particles: np.ndarray, weights: np.ndarray, centroids_m: np.ndarray,
              rng: np.random.Generator) -> AssociationResult:
    """``SampleJPDA.associate`` in numpy array operations (the version before the compiled
    kernels)."""
    t, p = weights.shape
    m = centroids_m.shape[0]
    pos = np.einsum("tp,tpk->tk", weights, particles[..., :2])
    dx = particles[..., 0] - pos[:, 0:1]
    dy = particles[..., 1] - pos[:, 1:2]
    d2 = dx * dx  # squared distance to the mean, dx^2 + dy^2
    d2 += dy * dy
    spread = np.sqrt(np.einsum("tp,tp->t", weights, d2))
    gated = gate_segments(pos, spread, centroids_m, self.gate_m, self.gate_spread_factor)
    ti, sj = np.nonzero(gated)
    mean_l = np.zeros((t, m))
    if ti.size:
        lik = particle_likelihoods(particles[..., :2], centroids_m, ti, sj, self.measurement_sigma_m)
        ti, sj, lik, lbar = drop_underflow(gated, ti, sj, lik, np.einsum("kp,kp->k", weights[ti], lik))
        mean_l[ti, sj] = lbar
    beta, beta0, exact = joint_association_probabilities(
        mean_l, gated, self.p_detection, self.clutter_density_per_m2, self.max_events)
    factor = np.repeat(beta0[:, None], p, axis=1)
    if ti.size:
        np.add.at(factor, ti, beta[ti, sj][:, None] * lik / lbar[:, None])
    new_w = weights * factor
    new_w /= new_w.sum(axis=1, keepdims=True)
    parts, new_w, _ = systematic_resample(particles, new_w, rng, self.ess_fraction)
    return AssociationResult(beta, beta0, exact, gated, parts, new_w)
