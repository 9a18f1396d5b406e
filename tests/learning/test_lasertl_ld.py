"""The laser LD's log compression (``SymLogTransformer``, ``ld_transform``): what it computes, that
it is the laser's only, and that it recovers skewed classes the raw-feature LD confuses."""

import numpy as np
import pytest
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils.estimator_checks import parametrize_with_checks

from trackstamp.config import TrackstampConfig
from trackstamp.learning.classifiers import (
    SymLogTransformer,
    classifier_from_config,
    load_model,
    make_classifier,
    save_model,
)

SEED = 1607


@parametrize_with_checks([SymLogTransformer()])
def test_symlog_transformer_sklearn_compatible(estimator, check):
    check(estimator)


def test_symlog_scale_is_the_percentile_of_the_nonzero_magnitudes():
    rng = np.random.default_rng(SEED)
    print("seed", SEED)
    a = rng.lognormal(0.0, 2.0, 400)
    X = np.column_stack([np.where(rng.random(400) < 0.3, 0.0, a),  # many exact zeros (single returns)
                         -a,  # signed
                         np.zeros(400)])  # all zero
    t = SymLogTransformer(quantile=5.0).fit(X)
    col0 = X[:, 0][X[:, 0] > 0]
    assert t.scale_[0] == pytest.approx(np.percentile(col0, 5.0))
    assert t.scale_[1] == pytest.approx(np.percentile(a, 5.0))
    assert t.scale_[2] == 1.0
    Z = t.transform(X)
    np.testing.assert_array_equal(Z[X == 0], 0.0)
    np.testing.assert_array_equal(np.sign(Z), np.sign(X))
    np.testing.assert_allclose(Z[:, 1], -np.log1p(a / t.scale_[1]))
    order = np.argsort(X[:, 0])
    assert np.all(np.diff(Z[order, 0]) >= 0)  # monotone
    with pytest.raises(ValueError, match="quantile"):
        SymLogTransformer(quantile=150).fit(X)


def test_laser_ld_gets_the_transform_and_vision_ld_does_not():
    cfg = TrackstampConfig().classifier
    assert cfg.ld_transform_laser == "symlog"
    laser = classifier_from_config("ld", cfg, "laser")
    vision = classifier_from_config("ld", cfg, "vision")
    assert isinstance(laser.steps[0][1], SymLogTransformer)
    assert [type(s) for _, s in vision.steps] == [StandardScaler, LinearDiscriminantAnalysis]
    plain = classifier_from_config("ld", cfg.model_copy(update={"ld_transform_laser": "standard"}), "laser")
    assert [type(s) for _, s in plain.steps] == [StandardScaler, LinearDiscriminantAnalysis]
    with pytest.raises(ValueError, match="ld transform"):
        make_classifier("ld", ld_transform="log2")


def skewed_classes(seed: int, n: int = 600):
    """Three classes that are Gaussian with one shared covariance in log space (LD's assumption
    there), positive and skewed over orders of magnitude in the raw space, like the laser's
    n_points, range and fit errors; one column is 0 for a third of the samples."""
    rng = np.random.default_rng(seed)
    means = np.array([[0.0, 2.0, -3.0, 1.0], [1.2, 2.8, -2.0, 1.0], [2.4, 2.0, -2.6, 2.0]])
    y = np.repeat(np.array(["bike", "car", "pedestrian"]), n)
    L = means[np.repeat(np.arange(3), n)] + rng.normal(scale=0.7, size=(3 * n, 4))
    X = np.exp(L)
    X[rng.random(3 * n) < 0.33, 2] = 0.0
    return X, y


def test_symlog_ld_recovers_skewed_classes_the_raw_ld_confuses():
    """Generate then recover: on classes Gaussian in log space the compressed LD is near the
    log-space LD (the right model) and clearly better than the raw-feature LD."""
    print("seed", SEED)
    X, y = skewed_classes(SEED)
    Xt, yt = skewed_classes(SEED + 1)
    symlog = make_classifier("ld", ld_transform="symlog").fit(X, y).score(Xt, yt)
    raw = make_classifier("ld", ld_transform="standard").fit(X, y).score(Xt, yt)
    logged = make_pipeline(StandardScaler(), LinearDiscriminantAnalysis()).fit(np.log1p(X * 1e3), y).score(
        np.log1p(Xt * 1e3), yt)
    print(f"raw {raw:.3f} symlog {symlog:.3f} log-space {logged:.3f}")
    assert symlog > raw + 0.05
    assert symlog > logged - 0.02


def test_symlog_ld_saves_and_loads(tmp_path):
    X, y = skewed_classes(SEED, n=100)
    est = classifier_from_config("ld", TrackstampConfig().classifier, "laser").fit(X, y)
    back = load_model(save_model(est, tmp_path / "ld.skops"))
    np.testing.assert_array_equal(back.predict_proba(X), est.predict_proba(X))
