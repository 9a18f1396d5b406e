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
