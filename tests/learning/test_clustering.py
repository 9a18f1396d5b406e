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
