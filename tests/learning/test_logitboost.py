"""LogitBoost: the scikit-learn estimator checks, and recovery of known decision rules."""

import numpy as np
import pytest
from sklearn.datasets import make_classification
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.utils.estimator_checks import parametrize_with_checks

from trackstamp.learning.logitboost import LogitBoostClassifier


@parametrize_with_checks([LogitBoostClassifier(n_estimators=10)])
def test_sklearn_compatible(estimator, check):
    check(estimator)


def test_recovers_a_threshold_rule():
    # Class is decided by feature 3 alone (three intervals); other features are noise.
    rng = np.random.default_rng(10)
    X = rng.normal(size=(600, 8))
    y = np.digitize(X[:, 3], [-0.5, 0.7])
    clf = LogitBoostClassifier(n_estimators=40).fit(X, y)
    assert np.all(clf.stump_feature_[:5] == 3)
    assert clf.score(X, y) > 0.99
    Xt = rng.normal(size=(400, 8))
    assert clf.score(Xt, np.digitize(Xt[:, 3], [-0.5, 0.7])) > 0.97
    p = clf.predict_proba(Xt)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert p.shape == (400, 3) and np.all(p > 0)


def test_first_iteration_matches_the_algorithm_by_hand():
    # One iteration from p = 1/J: w = p(1-p), z = (y* - p)/w; stump = weighted means of z.
    rng = np.random.default_rng(11)
    X = rng.normal(size=(200, 1))
    y = (X[:, 0] > 0.2).astype(int) + (X[:, 0] > 1.0).astype(int)
    clf = LogitBoostClassifier(n_estimators=1).fit(X, y)
    J = 3
    p = 1 / J
    thr = clf.stump_threshold_[0]
    for j in range(J):
        z = np.clip(((y == j) - p) / (p * (1 - p)), -4, 4)
        left = X[:, 0] <= thr[j]
        assert clf.stump_left_[0, j] == pytest.approx(z[left].mean())
        assert clf.stump_right_[0, j] == pytest.approx(z[~left].mean())
    fm = np.where(X[:, [0, 0, 0]] <= thr, clf.stump_left_[0], clf.stump_right_[0])
    F = (J - 1) / J * (fm - fm.mean(axis=1, keepdims=True))
    np.testing.assert_allclose(clf.decision_function(X), F)


def test_exhaustive_stump_is_optimal():
    # Compare the vectorised search with brute force over every threshold of every feature.
    rng = np.random.default_rng(12)
    X = rng.normal(size=(80, 5)).round(1)
    y = rng.integers(0, 3, 80)
    clf = LogitBoostClassifier(n_estimators=1).fit(X, y)
    p = 1 / 3
    for j in range(3):
        z = np.clip(((y == j) - p) / (p * (1 - p)), -4, 4)
        best = np.inf
        for f in range(5):
            for t in np.unique(X[:, f])[:-1]:
                left = X[:, f] <= t
                sse = ((z[left] - z[left].mean()) ** 2).sum() + ((z[~left] - z[~left].mean()) ** 2).sum()
                best = min(best, sse)
        left = X[:, clf.stump_feature_[0, j]] <= clf.stump_threshold_[0, j]
        got = ((z[left] - z[left].mean()) ** 2).sum() + ((z[~left] - z[~left].mean()) ** 2).sum()
        assert got == pytest.approx(best, rel=1e-9)


def test_high_dimensional_binned_accuracy():
    X, y = make_classification(n_samples=1500, n_features=200, n_informative=20, n_classes=3,
                               random_state=13)
    clf = LogitBoostClassifier(n_estimators=40, max_bins=32).fit(X[:1000], y[:1000])
    ref = HistGradientBoostingClassifier(max_depth=1, max_iter=40).fit(X[:1000], y[:1000])
    # Stumps on this data reach ~0.65 (chance is 0.33); ours must match the library's boosting.
    assert clf.score(X[1000:], y[1000:]) > 0.55
    assert clf.score(X[1000:], y[1000:]) > ref.score(X[1000:], y[1000:]) - 0.05
