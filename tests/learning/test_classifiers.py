"""The paper's classifiers by name, LIBSVM-style SVM probabilities, and storage round trips."""

import json
import zipfile

import numpy as np
import pytest
from sklearn.svm import SVC
from sklearn.utils.estimator_checks import parametrize_with_checks

from trackstamp.errors import InputError
from trackstamp.learning.classifiers import (
    CLASSIFIER_NAMES,
    PairwiseCoupledSVC,
    SymLogMinMaxScaler,
    couple_pairwise,
    load_model,
    make_classifier,
    save_model,
)
from trackstamp.learning.logitboost import LogitBoostClassifier


def blobs(seed: int, n: int = 150, d: int = 11):
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=2.0, size=(3, d))
    y = np.repeat(np.array(["bike", "car", "pedestrian"]), n)
    X = centres[np.repeat(np.arange(3), n)] + rng.normal(size=(3 * n, d))
    return X, y


@parametrize_with_checks([PairwiseCoupledSVC(gamma="scale", random_state=0), SymLogMinMaxScaler()])
def test_svc_sklearn_compatible(estimator, check):
    check(estimator)


@pytest.mark.parametrize("gamma", [0.7, "auto"])
def test_shared_gram_matrix_gives_the_same_svm(gamma):
    """The held-out fits on one precomputed Gram matrix and the fits that evaluate their own
    RBF kernel make the same sigmoids and probabilities (up to rounding)."""
    X, y = blobs(23, n=120, d=40)
    shared = PairwiseCoupledSVC(gamma=gamma, random_state=0).fit(X, y)
    own = PairwiseCoupledSVC(gamma=gamma, random_state=0, gram_max_samples=0).fit(X, y)
    np.testing.assert_allclose(shared.sigmoid_ab_, own.sigmoid_ab_, rtol=1e-5, atol=1e-6)
    Xt, _ = blobs(24, n=50, d=40)
    np.testing.assert_allclose(shared.predict_proba(Xt), own.predict_proba(Xt), atol=1e-6)
    g = shared._gram(X[:5])
    g_ref = np.exp(-shared._gamma_value(X[:5]) * ((X[:5, None, :] - X[None, :5, :]) ** 2).sum(-1))
    np.testing.assert_allclose(g, g_ref, rtol=1e-10)


@pytest.mark.parametrize("name", CLASSIFIER_NAMES)
def test_factory_fits_and_gives_probabilities(name):
    X, y = blobs(20)
    est = make_classifier(name, random_state=0).fit(X, y)
    p = est.predict_proba(X)
    assert p.shape == (450, 3)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-9)
    Xt, yt = blobs(20)  # same centres (same seed), fresh noise from the same law
    assert est.score(Xt, yt) > 0.9


def test_factory_parameters_are_the_papers():
    svm = make_classifier("svm")
    assert svm.named_steps["svm"].C == 1.0 and svm.named_steps["svm"].gamma == 1.0
    assert make_classifier("logitboost").n_estimators == 40
    with pytest.raises(ValueError, match="unknown classifier"):
        make_classifier("forest")


def test_pairwise_coupling_recovers_known_probabilities():
    # Consistent pairwise probabilities r_ij = p_i / (p_i + p_j) must give p back exactly.
    rng = np.random.default_rng(21)
    p = rng.dirichlet(np.ones(4), size=50)
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    r = np.column_stack([p[:, i] / (p[:, i] + p[:, j]) for i, j in pairs])
    np.testing.assert_allclose(couple_pairwise(r, 4), p, atol=1e-10)


@pytest.mark.filterwarnings("ignore:The `probability` parameter was deprecated:FutureWarning")
def test_svm_probabilities_match_libsvm():
    # LIBSVM's own Platt + pairwise coupling (SVC(probability=True), deprecated in sklearn 1.9)
    # is the reference; ours differs only by the random CV folds of the sigmoid fits.
    rng = np.random.default_rng(22)
    n = 600
    X = np.r_[rng.normal(-1, 1, (n, 1)), rng.normal(1, 1, (n, 1)), rng.normal(8, 1, (n, 1))]
    y = np.repeat([0, 1, 2], n)
    ours = PairwiseCoupledSVC(C=1.0, gamma=0.5, random_state=0).fit(X, y)
    ref = SVC(C=1.0, gamma=0.5, probability=True, random_state=0).fit(X, y)
    xs = np.linspace(-3.0, 10.0, 27)[:, None]
    np.testing.assert_allclose(ours.predict_proba(xs), ref.predict_proba(xs), atol=0.03)
    p = ours.predict_proba(np.linspace(-1, 1, 9)[:, None])
    assert np.all(np.diff(p[:, 0]) < 0) and np.all(p[:, 2] < 0.05)


@pytest.mark.parametrize("name", CLASSIFIER_NAMES)
def test_save_load_round_trip_identical(tmp_path, name):
    X, y = blobs(23)
    est = make_classifier(name, random_state=0).fit(X, y)
    path = save_model(est, tmp_path / f"{name}.skops")
    back = load_model(path)
    np.testing.assert_array_equal(back.predict_proba(X), est.predict_proba(X))
    np.testing.assert_array_equal(back.predict(X), est.predict(X))


def test_load_refuses_bad_files(tmp_path):
    X, y = blobs(24)
    est = LogitBoostClassifier(n_estimators=5).fit(X, y)
    path = save_model(est, tmp_path / "lb.skops")
    with pytest.raises(InputError, match="not found"):
        load_model(tmp_path / "nope.skops")
    # Another format version.
    meta = json.loads(path.with_suffix(".json").read_text())
    path.with_suffix(".json").write_text(json.dumps({**meta, "format_version": 0}))
    with pytest.raises(InputError, match="format version"):
        load_model(path)
    path.with_suffix(".json").write_text(json.dumps(meta))
    # Not a zip at all.
    broken = tmp_path / "broken.skops"
    broken.write_bytes(b"garbage")
    broken.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(InputError):
        load_model(broken)
    # A type outside the allow-list (as a tampered file would carry) is refused.
    with zipfile.ZipFile(path) as z:
        schema = json.loads(z.read("schema.json"))
    schema["__module__"] = "os"
    schema["__class__"] = "system"
    tampered = tmp_path / "tampered.skops"
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(tampered, "w") as zout:
        for item in zin.namelist():
            data = json.dumps(schema).encode() if item == "schema.json" else zin.read(item)
            zout.writestr(item, data)
    tampered.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="untrusted|corrupt"):
        load_model(tampered)
    assert load_model(path).n_estimators == 5


def test_from_config_section():
    from trackstamp.config import TrackstampConfig
    from trackstamp.learning.classifiers import classifier_from_config

    cfg = TrackstampConfig().updated({"classifier": {"svm_gamma": 0.5, "logitboost_iterations": 7,
                                                     "svm_scaling": "standard"}}).classifier
    assert classifier_from_config("svm", cfg).named_steps["svm"].gamma == 0.5
    assert type(classifier_from_config("svm", cfg).named_steps["scale"]).__name__ == "StandardScaler"
    assert classifier_from_config("svm", cfg, "vision").named_steps["svm"].gamma == "auto"
    cfg_v = TrackstampConfig().updated({"classifier": {"svm_gamma_vision": 0.01}}).classifier
    assert classifier_from_config("svm", cfg_v, "vision").named_steps["svm"].gamma == 0.01
    with pytest.raises(ValueError, match="sensor"):
        classifier_from_config("svm", cfg, "radar")
    assert classifier_from_config("logitboost", cfg).n_estimators == 7


def test_vision_gamma_default_is_not_degenerate():
    # 3 classes in 300 dimensions, each feature carrying a little: gamma = 1 makes every kernel
    # value ~0 between distinct samples (majority vote); gamma = 1 / n_features separates them.
    from trackstamp.config import TrackstampConfig
    from trackstamp.learning.classifiers import classifier_from_config

    rng = np.random.default_rng(27)
    d, n = 300, 120
    centres = rng.normal(scale=0.5, size=(3, d))
    y = np.repeat(np.array(["bike", "car", "pedestrian"]), [n // 2, 2 * n, n])
    idx = np.repeat(np.arange(3), [n // 2, 2 * n, n])
    X, Xt = (centres[idx] + rng.normal(size=(idx.size, d)) for _ in range(2))
    cfg = TrackstampConfig().classifier
    paper = make_classifier("svm", random_state=0, svm_gamma=1.0).fit(X, y)
    assert np.mean(paper.predict(Xt) == "car") > 0.95  # degenerate: the majority class
    ours = classifier_from_config("svm", cfg, "vision").fit(X, y)
    assert ours.score(Xt, y) > 0.9


def test_vision_vocabulary_round_trip(tmp_path):
    from trackstamp.features.vision import RoiCrops, VisionFeatures

    rng = np.random.default_rng(25)
    rois = [rng.integers(0, 255, (40, 30, 3), dtype=np.uint8) for _ in range(8)]
    vf = VisionFeatures(n_words=20, random_state=0).fit(RoiCrops.native(rois))
    back = load_model(save_model(vf, tmp_path / "vision.skops"))
    np.testing.assert_array_equal(back.transform(RoiCrops.native(rois)), vf.transform(RoiCrops.native(rois)))


def test_symlog_minmax_known_values():
    # column 0: |x| 75th percentile of (0, 1, 3) is 2 -> z = ln(1 + x / 2), then to [-1, 1];
    # column 1: all zero -> 0; column 2: signed, symmetric; log=False is LIBSVM's svm-scale.
    X = np.array([[0.0, 0.0, -4.0], [1.0, 0.0, 0.0], [3.0, 0.0, 4.0]])
    sc = SymLogMinMaxScaler().fit(X)
    z = np.log1p(np.array([0.0, 1.0, 3.0]) / 2.0)
    np.testing.assert_allclose(sc.scale_, [2.0, 1.0, 4.0])
    np.testing.assert_allclose(sc.transform(X)[:, 0], 2.0 * z / z[-1] - 1.0)
    np.testing.assert_array_equal(sc.transform(X)[:, 1], 0.0)
    np.testing.assert_allclose(sc.transform(X)[:, 2], [-1.0, 0.0, 1.0])
    lin = SymLogMinMaxScaler(log=False).fit(X)
    np.testing.assert_allclose(lin.transform(np.array([[2.0, 5.0, 2.0]])), [[1.0 / 3.0, 0.0, 0.5]])


def test_default_svm_scaling_recovers_log_scaled_classes():
    # Classes that differ by a factor in size (log-normal features, as segment extents are)
    # with gamma = 1 on 11 features: separable once the tails are compressed.
    rng = np.random.default_rng(26)
    n, d = 200, 11
    y = np.repeat(np.array(["bike", "car", "pedestrian"]), n)
    scale = np.repeat(np.array([1.0, 4.0, 0.25]), n)[:, None]
    X = scale * rng.lognormal(0.0, 0.35, size=(3 * n, d))
    Xt = scale * rng.lognormal(0.0, 0.35, size=(3 * n, d))
    est = make_classifier("svm", random_state=0).fit(X, y)
    assert isinstance(est.named_steps["scale"], SymLogMinMaxScaler)
    assert est.score(Xt, y) > 0.97
    with pytest.raises(ValueError, match="unknown svm scaling"):
        make_classifier("svm", svm_scaling="zscore")
