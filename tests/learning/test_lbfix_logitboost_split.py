"""LogitBoost split search: side sums stay exact enough once samples are fitted, and shrinkage ν.

Before the fix the right side's float32 weight was total − left, which rounds to exactly 0 next to
valid splits once the fitted samples' weights reach the floor (1e-12); the inf/NaN gain won the
argmax and the step fell back to a constant (threshold inf): 9 of the 120 stumps below."""

import numpy as np
import pytest

from trackstamp.learning.logitboost import LogitBoostClassifier


def _separable(n=600, d=30, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, d))
    y = np.array(["a", "b", "c"])[(X[:, 0] > 0).astype(int) + (X[:, 1] > 0.5).astype(int)]
    return X, y


def test_no_constant_steps_while_features_can_split():
    X, y = _separable()
    lb = LogitBoostClassifier(n_estimators=40).fit(X, y)
    assert np.all(np.isfinite(lb.stump_threshold_))
    assert np.mean(lb.predict(X) == y) == 1.0


def test_every_step_splits_on_the_best_double_precision_threshold_of_its_feature():
    """Replays the fit in double precision: each chosen stump is a real split whose two values are the
    weighted means of z on its sides, and no other threshold of the chosen feature gains more."""
    X, y = _separable(n=250, d=4, seed=1)  # <= max_bins values: the search is exact
    lb = LogitBoostClassifier(n_estimators=25).fit(X, y)
    J = 3
    yi = np.searchsorted(lb.classes_, y)
    ystar = np.eye(J)[yi]
    F = np.zeros((len(y), J))
    for m in range(lb.n_iter_):
        p = np.exp(F - F.max(axis=1, keepdims=True))
        p /= p.sum(axis=1, keepdims=True)
        w = np.maximum(p * (1 - p), 1e-12)
        z = np.clip((ystar - p) / w, -lb.max_z, lb.max_z)
        fm = np.empty_like(F)
        for j in range(J):
            f, t = lb.stump_feature_[m, j], lb.stump_threshold_[m, j]
            assert np.isfinite(t), (m, j)
            left = X[:, f] <= t
            assert 0 < left.sum() < len(y)
            wl, wr = w[left, j].sum(), w[~left, j].sum()
            sl, sr = (w * z)[left, j].sum(), (w * z)[~left, j].sum()
            assert lb.stump_left_[m, j] == pytest.approx(sl / wl, rel=1e-9, abs=1e-12)
            assert lb.stump_right_[m, j] == pytest.approx(sr / wr, rel=1e-9, abs=1e-12)
            xs = np.unique(X[:, f])
            gains = []
            for c in 0.5 * (xs[:-1] + xs[1:]):
                lm = X[:, f] <= c
                gains.append((w * z)[lm, j].sum() ** 2 / w[lm, j].sum() + (w * z)[~lm, j].sum() ** 2 / w[~lm, j].sum())
            gain = sl * sl / wl + sr * sr / wr
            no_split = (w * z)[:, j].sum() ** 2 / w[:, j].sum()
            # float32 search: the chosen split's improvement over no split is within 1e-3 of the best
            assert gain - no_split >= (1 - 1e-3) * (max(gains) - no_split) - 1e-9 * w[:, j].sum()
            fm[:, j] = np.where(left, lb.stump_left_[m, j], lb.stump_right_[m, j])
        F += (J - 1) / J * (fm - fm.mean(axis=1, keepdims=True))
    np.testing.assert_allclose(lb.predict_proba(X), np.exp(F) / np.exp(F).sum(axis=1, keepdims=True), rtol=1e-9)


def test_shrinkage_scales_every_step():
    X, y = _separable(n=200, d=5, seed=2)
    full = LogitBoostClassifier(n_estimators=1).fit(X, y)
    half = LogitBoostClassifier(n_estimators=1, learning_rate=0.5).fit(X, y)
    np.testing.assert_array_equal(half.stump_feature_, full.stump_feature_)
    np.testing.assert_array_equal(half.stump_threshold_, full.stump_threshold_)
    np.testing.assert_allclose(half.stump_left_, 0.5 * full.stump_left_, rtol=1e-12)
    np.testing.assert_allclose(half.decision_function(X), 0.5 * full.decision_function(X), rtol=1e-12, atol=1e-15)
    # smaller steps: after the same number of iterations the training fit is less extreme
    p_full = LogitBoostClassifier(n_estimators=20).fit(X, y).predict_proba(X).max(axis=1).mean()
    p_half = LogitBoostClassifier(n_estimators=20, learning_rate=0.3).fit(X, y).predict_proba(X).max(axis=1).mean()
    assert p_half < p_full


@pytest.mark.parametrize("nu", [0.0, -0.1, 1.5])
def test_learning_rate_out_of_range_is_rejected(nu):
    X, y = _separable(n=50, d=2)
    with pytest.raises(ValueError, match="learning_rate"):
        LogitBoostClassifier(learning_rate=nu).fit(X, y)


def test_config_shrinkage_reaches_the_estimator():
    from trackstamp.config import TrackstampConfig
    from trackstamp.learning.classifiers import classifier_from_config

    cfg = TrackstampConfig().classifier.model_copy(update={"logitboost_learning_rate_vision": 0.3})
    assert classifier_from_config("logitboost", cfg, "vision").learning_rate == 0.3
    assert classifier_from_config("logitboost", cfg, "laser").learning_rate == 1.0
