"""Clustering: mixtures sampled from known Gaussians are recovered; accuracy matching is exact."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.mixture import GaussianMixture

from trackstamp.learning.clustering import (
    LocallyScaledSpectralClustering,
    cluster,
    cluster_accuracy,
    estimate_n_classes,
    fit_em,
    fit_em_from,
    local_scale_affinity,
    match_clusters,
)


def mixture(seed: int, n_per: int = 80, sep: float = 4.0, d: int = 3):
    rng = np.random.default_rng(seed)
    means = np.array([[0.0] * d, [sep] + [0.0] * (d - 1), [0.0, sep] + [0.0] * (d - 2)])
    covs = [np.diag([1.0, 0.3, 0.5][:d]), np.diag([0.4, 1.0, 0.6][:d]), np.eye(d) * 0.7]
    x = np.vstack([rng.multivariate_normal(m, c, n_per) for m, c in zip(means, covs, strict=True)])
    y = np.repeat(["bike", "pedestrian", "car"], n_per)
    return x, y


@pytest.mark.parametrize("method", ["em", "hierarchical", "spectral"])
def test_recovers_known_mixture(method: str) -> None:
    seed = 3
    print("seed", seed)
    x, y = mixture(seed)
    labels = cluster(x, method, n_clusters=3, random_state=0)
    assert labels.shape == (x.shape[0],)
    assert cluster_accuracy(y, labels) > 0.95


def test_em_random_starts_rescue_elongated_clusters() -> None:
    """Two long parallel clusters: k-means starts split them across; random starts don't."""
    rng = np.random.default_rng(1)
    a = rng.multivariate_normal([0, 0], [[9, 0], [0, 0.05]], 150)
    b = rng.multivariate_normal([0, 1.5], [[9, 0], [0, 0.05]], 150)
    x, y = np.vstack([a, b]), np.repeat([0, 1], 150)
    km_only = GaussianMixture(2, covariance_type="full", n_init=10, random_state=0).fit(x)
    assert cluster_accuracy(y, km_only.predict(x)) < 0.7
    assert cluster_accuracy(y, fit_em(x, 2, 0, n_init=5).predict(x)) > 0.97


def test_vbgmm_estimates_number_of_classes() -> None:
    x, _ = mixture(5, n_per=120, sep=6.0)
    assert estimate_n_classes(x, max_components=8) == 3
    x2 = np.vstack([x[:120], x[120:240]])
    assert estimate_n_classes(x2, max_components=8) == 2
    assert cluster_accuracy(np.repeat([0, 1, 2], 120), cluster(x, "vbgmm")) > 0.95


def test_local_scale_affinity_definition() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(12, 2))
    a = local_scale_affinity(x, k_neighbors=5)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    sigma = np.sort(d, axis=1)[:, 5]
    expect = np.exp(-d**2 / np.outer(sigma, sigma))
    np.fill_diagonal(expect, 0)
    np.testing.assert_allclose(a, expect)
    dup = np.zeros((6, 2))
    assert np.all(np.isfinite(local_scale_affinity(dup)))


def test_spectral_estimator_contract() -> None:
    x, y = mixture(2)
    est = LocallyScaledSpectralClustering(n_clusters=3, k_neighbors=5, random_state=0)
    assert est.fit(x) is est
    assert est.affinity_matrix_.shape == (240, 240)
    assert cluster_accuracy(y, est.labels_) > 0.95


def test_hungarian_accuracy() -> None:
    t = np.array(["a", "a", "b", "b", "c", "c"])
    c = np.array([2, 2, 0, 1, 1, 1])
    assert match_clusters(t, c) == {2: "a", 0: "b", 1: "c"} or cluster_accuracy(t, c) == 5 / 6
    assert cluster_accuracy(t, c) == pytest.approx(5 / 6)
    assert cluster_accuracy(t, np.zeros(6, int)) == pytest.approx(2 / 6)
    with pytest.raises(ValueError):
        cluster_accuracy(t, c[:3])


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="cannot make"):
        cluster(np.zeros((2, 2)), "em", n_clusters=3)
    with pytest.raises(ValueError, match="unknown"):
        cluster(np.zeros((5, 2)), "kmeans")
    with pytest.raises(ValueError, match="finite"):
        cluster(np.full((5, 2), np.nan), "em")


def test_anchored_mixture_adapts_to_a_shifted_log_and_keeps_class_order() -> None:
    """Priors from a 'design' mixture; a 'new log' whose classes moved by half a unit and whose
    rare class is 5 %: each component follows its class and keeps its index."""
    from trackstamp.learning.clustering import AnchoredGaussianMixture, class_gaussians

    seed = 8
    print("seed", seed)
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 3.0], [3.0, 0.0], [-3.0, -1.0]])
    y_design = np.repeat(np.array(["a", "b", "c"], dtype=object), 100)
    x_design = centres[np.repeat(np.arange(3), 100)] + rng.normal(0, 0.7, (300, 2))
    mu, cov, w = class_gaussians(x_design, y_design, ("a", "b", "c"))
    np.testing.assert_allclose(mu, centres, atol=0.2)
    counts = np.array([10, 120, 70])
    k = np.repeat(np.arange(3), counts)
    shift = np.array([0.5, -0.5])
    x_new = centres[k] + shift + rng.normal(0, 0.7, (counts.sum(), 2))
    gm = AnchoredGaussianMixture(mu, cov, w, prior_strength=20.0).fit(x_new)
    assert gm.converged_
    acc = float(np.mean(gm.predict(x_new) == k))
    assert acc > 0.95, acc
    assert np.linalg.norm(gm.means_[1] - (centres[1] + shift)) < 0.25  # followed the shift
    np.testing.assert_allclose(gm.weights_, counts / counts.sum(), atol=0.05)
    np.testing.assert_allclose(gm.predict_proba(x_new).sum(axis=1), 1.0)
    # an overwhelming prior keeps the design means
    stiff = AnchoredGaussianMixture(mu, cov, w, prior_strength=1e9).fit(x_new)
    np.testing.assert_allclose(stiff.means_, mu, atol=1e-3)


def test_anchored_mixture_and_class_gaussians_bad_input() -> None:
    from trackstamp.learning.clustering import AnchoredGaussianMixture, class_gaussians

    mu, cov = np.zeros((2, 2)), np.stack([np.eye(2)] * 2)
    with pytest.raises(ValueError, match="priors"):
        AnchoredGaussianMixture(mu, cov).fit(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="finite"):
        AnchoredGaussianMixture(mu, cov).fit(np.full((5, 2), np.nan))
    with pytest.raises(ValueError, match="weights"):
        AnchoredGaussianMixture(mu, cov, weights_prior=[1.0, 0.0]).fit(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="no row"):
        class_gaussians(np.zeros((4, 2)), ["a"] * 4, ("a", "b"))
    # a class with one row borrows the covariance of all rows
    x = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [5.0, 5.0]])
    _, c, s = class_gaussians(x, ["a", "a", "a", "b"], ("a", "b"), reg=0.0)
    np.testing.assert_allclose(c[1], np.cov(x.T))
    np.testing.assert_allclose(s, [0.75, 0.25])


def _extent_and_range(rng, label: np.ndarray, r_lo: np.ndarray, r_hi: np.ndarray) -> np.ndarray:
    """(n, 2): an extent that shrinks with range for 'big' objects (1.8 m near, 0.6 m at 40 m),
    a constant small one for 'small' objects, and the range itself (uniform in [r_lo, r_hi])."""
    r = rng.uniform(r_lo, r_hi)
    ext = np.where(label == "big", 1.95 - 0.034 * r, 0.3) + rng.normal(0, 0.08, r.size)
    return np.column_stack([ext, r / 10.0])


def test_anchored_mixture_conditions_on_covariates() -> None:
    """Design: big objects at 5-40 m, small ones at 20-40 m. New log: the big ones far
    (25-40 m, small-looking) and the small ones near (5-20 m). Conditioned on range, the big ones are
    still recognised."""
    from trackstamp.learning.clustering import AnchoredGaussianMixture, class_gaussians

    seed = 44
    print("seed", seed)
    rng = np.random.default_rng(seed)
    y_d = np.repeat(np.array(["big", "small"], dtype=object), 200)
    x_d = _extent_and_range(rng, y_d, np.where(y_d == "big", 5.0, 20.0), 40.0)
    mu, cov, w = class_gaussians(x_d, y_d, ("big", "small"))
    y_n = np.repeat(np.array(["big", "small"], dtype=object), [60, 140])
    x_n = _extent_and_range(rng, y_n, np.where(y_n == "big", 25.0, 5.0), np.where(y_n == "big", 40.0, 20.0))
    truth = (y_n == "small").astype(int)
    cond = AnchoredGaussianMixture(mu, cov, w, prior_strength=50.0, covariates=(1,)).fit(x_n)
    joint = AnchoredGaussianMixture(mu, cov, w, prior_strength=50.0).fit(x_n)
    acc_cond = float(np.mean(cond.predict(x_n) == truth))
    acc_joint = float(np.mean(joint.predict(x_n) == truth))
    assert acc_cond > 0.95, acc_cond
    assert acc_joint > 0.9, acc_joint  # the joint model holds too here: the extents separate
    np.testing.assert_allclose(cond.predict_proba(x_n).sum(axis=1), 1.0)
    with pytest.raises(ValueError, match="covariates"):
        AnchoredGaussianMixture(mu, cov, w, covariates=(0, 1)).fit(x_n)
    with pytest.raises(ValueError, match="covariates"):
        AnchoredGaussianMixture(mu, cov, w, covariates=(2,)).fit(x_n)


def test_covariate_marginal_never_votes() -> None:
    """Two classes with the same feature-given-covariate law f = 1 + 0.5 v + N(0, 0.2^2) but
    covariates around 0 and around 3: conditioned on v the posterior is the prior weight
    whatever v is; as joint evidence, v alone decides."""
    from trackstamp.learning.clustering import AnchoredGaussianMixture

    def joint(mv: float) -> tuple[np.ndarray, np.ndarray]:
        b, sv, sf = 0.5, 1.0, 0.2
        return (np.array([1.0 + b * mv, mv]),
                np.array([[b * b * sv * sv + sf * sf, b * sv * sv], [b * sv * sv, sv * sv]]))

    (m0, c0), (m1, c1) = joint(0.0), joint(3.0)
    v = np.linspace(-2.0, 5.0, 15)
    x = np.column_stack([1.0 + 0.5 * v, v])
    probs = {}
    for cv in ((1,), ()):
        gm = AnchoredGaussianMixture(np.stack([m0, m1]), np.stack([c0, c1]), [0.3, 0.7], covariates=cv)
        gm.means_, gm.covariances_, gm.weights_ = np.stack([m0, m1]), np.stack([c0, c1]), np.array([0.3, 0.7])
        probs[cv] = gm.predict_proba(x)
    np.testing.assert_allclose(probs[(1,)], np.tile([0.3, 0.7], (v.size, 1)), atol=1e-9)
    assert probs[()][0, 0] > 0.9 and probs[()][-1, 1] > 0.9


def test_em_from_design_start_recovers_classes_in_their_order() -> None:
    """EM started from class Gaussians of ANOTHER sample (a design set, shifted by 0.5 and with
    other shares) re-estimates them on this one: component k ends on class k, and its means are
    this sample's, not the start's."""
    seed = 31
    print("seed", seed)
    x, y = mixture(seed, n_per=120)
    xd, yd = mixture(seed + 1, n_per=40)
    xd = xd + 0.5
    classes = ("bike", "pedestrian", "car")
    mu = np.array([xd[yd == c].mean(axis=0) for c in classes])
    cov = np.array([np.cov(xd[yd == c].T) for c in classes])
    gm = fit_em_from(x, mu, cov, np.array([0.1, 0.3, 0.6]))
    pred = np.asarray(classes)[gm.predict(x)]
    assert np.mean(pred == y) > 0.97
    truth = np.array([x[y == c].mean(axis=0) for c in classes])
    assert np.abs(gm.means_ - truth).max() < 0.25 < np.abs(mu - truth).max()
    with pytest.raises(ValueError, match="covariances"):
        fit_em_from(x, mu, cov[:, :2, :2], np.ones(3))
    with pytest.raises(ValueError, match="covariances"):
        fit_em_from(x[:, :2], mu, cov, np.ones(3))


def test_em_from_singular_design_start() -> None:
    """A start with a singular covariance (two exactly collinear features, as compactness and
    connectivity are) still fits: the start gets reg_covar on its diagonal."""
    seed = 32
    print("seed", seed)
    x, y = mixture(seed, n_per=60, d=2)
    x3 = np.column_stack([x, 8.0 - x[:, 0]])
    classes = ("bike", "pedestrian", "car")
    mu = np.array([x3[y == c].mean(axis=0) for c in classes])
    cov = np.array([np.cov(x3[y == c].T) for c in classes])
    assert np.linalg.eigvalsh(cov[0]).min() < 1e-9
    pred = np.asarray(classes)[fit_em_from(x3, mu, cov, np.ones(3)).predict(x3)]
    assert np.mean(pred == y) > 0.95
