"""Sample-based JPDA: marginals against brute-force enumeration, normalisation, resampling."""

from itertools import permutations

import numpy as np
import pytest

from tests.tracking.numpy_reference import gate_clusters, systematic_resample, two_track_marginals
from trackstamp.tracking.association import (
    SampleJPDA,
    cheap_jpda,
    joint_association_probabilities,
)
from trackstamp.tracking.motion_model import predict


def _brute_marginals(g: np.ndarray, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Enumerate every feasible joint event of one cluster by permutation."""
    n, m = g.shape
    beta = np.zeros((n, m))
    beta0 = np.zeros(n)
    total = 0.0
    options = list(range(-1, m))
    seen = set()
    for combo in permutations(options * n, n):
        if combo in seen:
            continue
        seen.add(combo)
        used = [j for j in combo if j >= 0]
        if len(used) != len(set(used)):
            continue
        if any(j >= 0 and g[t, j] <= 0 for t, j in enumerate(combo)):
            continue
        w = np.prod([g[t, j] if j >= 0 else b for t, j in enumerate(combo)])
        total += w
        for t, j in enumerate(combo):
            if j >= 0:
                beta[t, j] += w
            else:
                beta0[t] += w
    return beta / total, beta0 / total


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_marginals_equal_brute_force_and_sum_to_one(seed):
    rng = np.random.default_rng(seed)
    t, m = 3, 4
    lik = rng.uniform(0.05, 3.0, (t, m))
    gated = rng.random((t, m)) < 0.7
    gated[:, 0] = True  # one segment shared by all tracks: one cluster
    pd_, lam = 0.9, 0.05
    beta, beta0, exact = joint_association_probabilities(lik, gated, pd_, lam)
    assert exact.all()
    g = np.where(gated, pd_ * lik / lam, 0.0)
    bb, bb0 = _brute_marginals(g, 1 - pd_)
    np.testing.assert_allclose(beta, bb, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(beta0, bb0, rtol=1e-10)
    np.testing.assert_allclose(beta.sum(1) + beta0, 1.0)
    assert np.all(beta[~gated] == 0)


def test_clusters_are_independent_and_fallback_is_normalised():
    gated = np.array([[1, 1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], dtype=bool)
    n, tl, sl = gate_clusters(gated)
    assert tl[0] == tl[1] != tl[2] and sl[3] not in tl
    lik = np.ones((3, 4))
    beta, beta0, exact = joint_association_probabilities(lik, gated, 0.9, 0.1, max_events=2)
    assert not exact[0] and not exact[1] and exact[2]  # cluster {0,1} too big for 2 events
    np.testing.assert_allclose(beta.sum(1) + beta0, 1.0)
    b, b0 = cheap_jpda(np.array([[9.0, 9.0], [0.0, 9.0]]), 0.1)
    np.testing.assert_allclose(b.sum(1) + b0, 1.0)
    assert b[0, 0] > b[0, 1]  # track 0 yields the contested segment to track 1


def test_systematic_resample_rows_independent():
    rng = np.random.default_rng(11)
    t, p = 4, 1000
    parts = np.zeros((t, p, 5))
    parts[..., 0] = np.arange(p)[None, :] + 1000 * np.arange(t)[:, None]
    w = np.full((t, p), 1e-9)
    w[:, 7] = 1.0
    w[2] = 1.0  # this track has a perfect ESS: not resampled
    w /= w.sum(1, keepdims=True)
    new, nw, mask = systematic_resample(parts, w, rng)
    np.testing.assert_array_equal(mask, [True, True, False, True])
    for r in (0, 1, 3):
        assert np.all(new[r, :, 0] == 1000 * r + 7)
    np.testing.assert_array_equal(new[2], parts[2])
    np.testing.assert_allclose(nw.sum(1), 1.0)


def test_particle_update_moves_cloud_to_measurement():
    rng = np.random.default_rng(12)
    parts = np.zeros((2, 500, 5))
    parts[0, :, :2] = rng.normal([0, 0], 0.5, (500, 2))
    parts[1, :, :2] = rng.normal([10, 0], 0.5, (500, 2))
    w = np.full((2, 500), 1 / 500)
    z = np.array([[0.3, 0.2], [10.0, -0.4], [50.0, 50.0]])
    res = SampleJPDA(measurement_sigma_m=0.2).associate(parts, w, z, rng)
    mean = np.einsum("tp,tpk->tk", res.weights, res.particles[..., :2])
    assert np.hypot(*(mean[0] - z[0])) < 0.15 and np.hypot(*(mean[1] - z[1])) < 0.15
    assert res.beta[0, 0] > 0.9 and res.beta[1, 1] > 0.9 and np.all(res.beta[:, 2] == 0)
    np.testing.assert_allclose(res.beta.sum(1) + res.beta0, 1.0)


def test_predict_vectorised_coordinated_turn():
    rng = np.random.default_rng(13)
    p = np.zeros((3, 4, 5))
    p[..., 3] = 2.0  # 2 m/s heading 0
    p[1, :, 4] = 0.5  # turning
    out = predict(p, 1.0, rng, accel_sigma_mps2=0, turn_accel_sigma_radps2=0, position_sigma_mps=0)
    np.testing.assert_allclose(out[0, :, 0], 2.0)
    r = 2.0 / 0.5
    np.testing.assert_allclose(out[1, :, 0], r * np.sin(0.5))
    np.testing.assert_allclose(out[1, :, 1], r * (1 - np.cos(0.5)))
    np.testing.assert_allclose(predict(p, 0.0, rng), p)


@pytest.mark.parametrize("seed", [21, 22, 23])
def test_gate_clusters_match_scipy_connected_components(seed):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(seed)
    t, m = 15, 30
    gated = rng.random((t, m)) < 0.06
    n, tl, sl = gate_clusters(gated)
    ti, sj = np.nonzero(gated)
    g = coo_matrix((np.ones(ti.size), (ti, t + sj)), shape=(t + m, t + m))
    n_ref, ref = connected_components(g, directed=False)
    assert n == n_ref
    ours = np.concatenate([tl, sl])
    # same partition: labels map one to one
    pairs = set(zip(ours.tolist(), ref.tolist(), strict=True))
    assert len(pairs) == n == len({a for a, _ in pairs}) == len({b for _, b in pairs})


def _count_matchings(gated: np.ndarray) -> int:
    """Joint events (matchings of the gate graph, the empty one included), by recursion."""
    def rec(t: int, used: frozenset) -> int:
        if t == gated.shape[0]:
            return 1
        return rec(t + 1, used) + sum(rec(t + 1, used | {j}) for j in np.flatnonzero(gated[t]) if j not in used)
    return rec(0, frozenset())


@pytest.mark.parametrize("seed", [11, 12])
def test_enumeration_bitmask_form_equals_matrix_form_bit_for_bit(seed):
    """The parent-pointer enumeration gives exactly (==) the marginals of the (events x tracks)
    matrix form, and gives up (None) exactly when the events exceed max_events, also when the
    lower bound on the event count skips the enumeration."""
    from trackstamp.tracking.association import (
        _enumerate_cluster,
        _enumerate_cluster_matrix,
        _surely_too_many_events,
    )
    rng = np.random.default_rng(seed)
    n_skipped = 0
    for _ in range(150):
        n, m = int(rng.integers(2, 7)), int(rng.integers(1, 9))
        gated = rng.random((n, m)) < rng.uniform(0.2, 0.9)
        g = np.where(gated, rng.lognormal(0.0, 2.0, (n, m)), 0.0)
        max_events = int(rng.choice([5, 30, 200, 20000]))
        a = _enumerate_cluster(g, 0.1, max_events)
        b = _enumerate_cluster_matrix(g, 0.1, max_events)
        count = _count_matchings(gated)
        assert (a is None) == (b is None) == (count > max_events)
        if _surely_too_many_events(gated, max_events):
            assert count > max_events
            n_skipped += 1
        if a is not None:
            assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert n_skipped > 0
    # more than 63 segments: the matrix form is used (no bitmask)
    g = np.zeros((2, 70))
    g[0, [0, 65]] = 1.0
    g[1, [65, 69]] = 2.0
    a, b = _enumerate_cluster(g, 0.1, 100), _enumerate_cluster_matrix(g, 0.1, 100)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def _predict_plain(p, dt, rng, a_sigma, w_sigma, pos_sigma, v_max, w_max):
    """The motion model written as plain array formulas (the reference of the in-place form)."""
    noise = rng.standard_normal((4, *p.shape[:-1]))
    sq = np.sqrt(dt)
    h0, v0, w0 = p[..., 2], p[..., 3], p[..., 4]
    v1 = v0 + a_sigma * sq * noise[0]
    w1 = np.clip(w0 + w_sigma * sq * noise[1], -w_max, w_max)
    neg = v1 < 0
    v1 = np.minimum(np.abs(v1), v_max)
    h0 = np.where(neg, h0 + np.pi, h0)
    v, w = 0.5 * (np.abs(v0) + v1), 0.5 * (w0 + w1)
    dh = w * dt
    chord = v * dt * np.sinc(dh / (2.0 * np.pi))
    hm = h0 + 0.5 * dh
    out = np.empty_like(p)
    out[..., 0] = p[..., 0] + chord * np.cos(hm) + pos_sigma * sq * noise[2]
    out[..., 1] = p[..., 1] + chord * np.sin(hm) + pos_sigma * sq * noise[3]
    out[..., 2] = (h0 + dh + np.pi) % (2.0 * np.pi) - np.pi
    out[..., 3], out[..., 4] = v1, w1
    return out


@pytest.mark.parametrize("dt", [0.0267, 1.5])
def test_predict_in_place_equals_plain_formulas_bit_for_bit(dt):
    rng = np.random.default_rng(31)
    p = np.zeros((7, 50, 5))
    p[..., :2] = rng.normal(0, 30, (7, 50, 2))
    p[..., 2] = rng.uniform(-np.pi, np.pi, (7, 50))
    p[..., 3] = rng.uniform(-1.0, 25.0, (7, 50))  # negative and over-limit speeds
    p[..., 4] = rng.normal(0, 2.5, (7, 50))  # turn rates beyond the limit
    p[0, :5, 4] = 0.0  # straight lines (the sinc at 0)
    args = (2.0, 1.0, 0.1, 20.0, 2.0)
    got = predict(p, dt, np.random.default_rng(5), *args)
    assert np.array_equal(got, _predict_plain(p, dt, np.random.default_rng(5), *args))


def test_two_track_closed_form_equals_enumeration():
    """Clusters of two tracks are solved in closed form; the marginals agree with the event
    enumeration (and the brute force) to rounding, inside joint_association_probabilities too."""
    from trackstamp.tracking.association import _enumerate_cluster
    rng = np.random.default_rng(41)
    for _ in range(200):
        m = int(rng.integers(1, 7))
        gated = rng.random((2, m)) < 0.7
        gated[:, 0] = True  # one shared segment: one cluster
        g = np.where(gated, rng.lognormal(0.0, 2.0, (2, m)), 0.0)
        want = _enumerate_cluster(g, 0.1, 20000)
        b1, b2, b10, b20 = two_track_marginals(g[:1], g[1:], 0.1)
        np.testing.assert_allclose(np.vstack([b1, b2]), want[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(np.r_[b10, b20], want[1], rtol=1e-12)
    lik = rng.uniform(0.05, 3.0, (2, 3))
    gated = np.array([[1, 1, 0], [0, 1, 1]], dtype=bool)
    beta, beta0, exact = joint_association_probabilities(lik, gated, 0.9, 0.05)
    bb, bb0 = _brute_marginals(np.where(gated, 0.9 * lik / 0.05, 0.0), 0.1)
    assert exact.all()
    np.testing.assert_allclose(beta, bb, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(beta0, bb0, rtol=1e-10)
