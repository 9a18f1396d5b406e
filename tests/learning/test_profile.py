"""Design profile: learned from synthetic annotated tracks, JSON round trip, bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from trackstamp.errors import InputError
from trackstamp.learning.profile import DesignProfile, learn_profile, load_default_profile
from trackstamp.learning.selection import subset_search
from trackstamp.stamps.features import ALL_FEATURE_NAMES, FEATURE_NAMES
from trackstamp.stamps.synthetic import synthetic_feature_table

A = np.array([[0.95, 0.05], [0.3, 0.7]])
NAMES = ("max_asp_ratio", "min_num_cells", "max_num_cells", "max_speed")


@pytest.fixture(scope="module")
def design():
    seed = 21
    print("seed", seed)
    feats, labels = synthetic_feature_table({"bike": 10, "pedestrian": 15, "car": 15}, seed=seed,
                                            n_scans=30)
    table = subset_search(feats, labels, names=NAMES, n_jobs=1)
    return feats, labels, table


def test_learn_profile(design) -> None:
    feats, labels, table = design
    prof = learn_profile(feats, labels, A, search_table=table,
                         provenance={"scenario": "synthetic", "seed": 21})
    assert set(prof.feature_subset) <= set(NAMES)
    assert prof.selection["accuracy"] > 0.9
    assert prof.labels == ("bike", "pedestrian", "car")
    z = prof.transform(feats)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-9)
    for c in prof.labels:
        np.testing.assert_allclose(prof.prototypes[c], z[labels == c].mean(axis=0))
    # cars have more cells than pedestrians in any subset holding a cell count
    np.testing.assert_allclose(prof.transition_array(), A)
    assert prof.provenance["scenario"] == "synthetic" and prof.provenance["n_tracks"] == 40
    assert sum(prof.class_fractions.values()) == pytest.approx(1.0)


def test_json_round_trip(design, tmp_path) -> None:
    feats, labels, table = design
    prof = learn_profile(feats, labels, A, search_table=table, fusion_weights={"laser": 0.6})
    p = prof.to_json(tmp_path / "sub" / "profile.json")
    assert p.is_file() and not list(p.parent.glob(".*.tmp"))
    back = DesignProfile.from_json(p)
    assert back == prof
    assert back.fusion_weights == {"laser": 0.6}
    upd = back.with_updates(fusion_weights={"laser": 0.5, "vision": 0.5})
    assert upd.fusion_weights["vision"] == 0.5 and back.fusion_weights == {"laser": 0.6}


def test_learn_profile_runs_its_own_search(design) -> None:
    feats, labels, _ = design
    small = feats.loc[:, list(FEATURE_NAMES)]
    prof = learn_profile(small, labels, A, methods=("em",), n_jobs=1)
    assert prof.selection["n_subsets"] == 511


def test_missing_class_is_an_error(design) -> None:
    feats, labels, table = design
    keep = labels != "bike"
    with pytest.raises(ValueError, match="bike"):
        learn_profile(feats[keep].reset_index(drop=True), labels[keep], A, search_table=table)


def test_bad_files(tmp_path, design) -> None:
    with pytest.raises(InputError, match="not found"):
        DesignProfile.from_json(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match="JSON"):
        DesignProfile.from_json(bad)
    feats, labels, table = design
    d = learn_profile(feats, labels, A, search_table=table).to_dict()
    d["transition_matrix"] = [[0.5, 0.6], [0.1, 0.9]]
    bad.write_text(json.dumps(d))
    with pytest.raises(InputError, match="row-stochastic"):
        DesignProfile.from_json(bad)
    d["transition_matrix"] = A.tolist()
    d["feature_subset"] = ["nope"]
    bad.write_text(json.dumps(d))
    with pytest.raises(InputError, match="feature_subset"):
        DesignProfile.from_json(bad)


def test_default_profile_loads_or_says_it_is_missing() -> None:
    try:
        prof = load_default_profile()
    except InputError as e:
        assert "missing" in str(e)
    else:
        assert set(prof.feature_subset) <= set(ALL_FEATURE_NAMES)


def test_transfer_profile_with_log_features_and_covariances(design, tmp_path) -> None:
    """Three synthetic 'logs': the transfer search picks a subset, the profile stores the class
    covariances and applies log(1 + x) to its count/speed features, and survives JSON."""
    feats, labels, _ = design
    groups = np.arange(len(labels)) % 3
    names = ("max_asp_ratio", "min_num_cells", "max_speed")
    from trackstamp.learning.selection import transfer_search

    table = transfer_search(feats, labels, groups, names=names, n_jobs=1)
    prof = learn_profile(feats, labels, A, selection="transfer", groups=groups, search_table=table,
                         log_features=("min_num_cells", "max_speed"))
    assert prof.selection["method"] == "anchored_em" and prof.has_class_covariances
    assert set(prof.log_features) <= set(prof.feature_subset)
    cov = prof.covariance_array()
    assert cov.shape == (3, len(prof.feature_subset), len(prof.feature_subset))
    z = prof.transform(feats)
    x = feats.loc[:, list(prof.feature_subset)].to_numpy(dtype=float)
    for j, n in enumerate(prof.feature_subset):
        raw = np.log1p(x[:, j]) if n in prof.log_features else x[:, j]
        np.testing.assert_allclose(z[:, j], (raw - prof.scaler_mean[j]) / prof.scaler_scale[j])
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-9)
    back = DesignProfile.from_json(prof.to_json(tmp_path / "p.json"))
    assert back == prof
    with pytest.raises(ValueError, match="groups|group"):
        learn_profile(feats, labels, A, selection="transfer")


def test_bad_covariances_and_log_features(design) -> None:
    feats, labels, table = design
    prof = learn_profile(feats, labels, A, search_table=table)
    k = len(prof.feature_subset)
    bad = {c: (-np.eye(k)).tolist() for c in prof.labels}
    with pytest.raises(ValueError, match="positive definite"):
        prof.with_updates(class_covariances=bad)
    with pytest.raises(ValueError, match="symmetric"):
        prof.with_updates(class_covariances={"car": np.ones((k + 1, k + 1)).tolist()})
    with pytest.raises(ValueError, match="log_features"):
        prof.with_updates(log_features=("not_a_feature",))


def test_profile_on_the_extra_extent_features_with_the_one_se_rule(design) -> None:
    """The design search may use the motion-frame extents (``ALL_FEATURE_NAMES``); with the
    one-standard-error rule the chosen subset is the smallest within one se of the best."""
    from trackstamp.learning.selection import best_subset, transfer_search

    feats, labels, _ = design
    seed = 22
    print("seed", seed)
    rng = np.random.default_rng(seed)
    f = feats.copy()
    width = {"car": 1.8, "bike": 0.3, "pedestrian": 0.3}
    length = {"car": 4.5, "bike": 1.7, "pedestrian": 0.3}
    f["across_extent"] = [width[c] + rng.normal(0, 0.05) for c in labels]
    f["along_extent"] = [length[c] + rng.normal(0, 0.1) for c in labels]
    groups = np.arange(len(labels)) % 3
    names = ("max_asp_ratio", "max_speed", "across_extent", "along_extent")
    table = transfer_search(f, labels, groups, names=names, n_jobs=1)
    prof = learn_profile(f, labels, A, selection="transfer", groups=groups, search_table=table,
                         feature_names=names, subset_rule="one_se", log_features=("across_extent",))
    best = best_subset(table, "anchored_em")[1]
    se = np.sqrt(best * (1 - best) / len(labels))
    assert prof.selection["accuracy"] >= best - se - 1e-12
    assert prof.selection["subset_rule"] == "one_se" and prof.selection["best_accuracy"] == best
    assert set(prof.feature_subset) & {"across_extent", "along_extent"}
    assert len(prof.feature_subset) <= len(best_subset(table, "anchored_em")[0])
    assert DesignProfile.from_dict(prof.to_dict()) == prof
    with pytest.raises(ValueError, match="subset_rule"):
        learn_profile(f, labels, A, selection="transfer", groups=groups, search_table=table,
                      feature_names=names, subset_rule="worst")
    with pytest.raises(ValueError, match="feature_subset"):
        prof.with_updates(feature_subset=("max_speed", "not_a_feature"), scaler_mean=(0.0, 0.0),
                          scaler_scale=(1.0, 1.0))


def test_profile_with_the_range_covariate(design, tmp_path) -> None:
    """A viewing-condition feature (``COVARIATE_NAMES``) among the searched names is appended
    to every subset, not searched; the profile records it as a covariate, the anchored labels
    condition on it and free EM leaves it out; a bad covariate list is refused."""
    from trackstamp.learning.selection import transfer_search
    from trackstamp.learning.unsupervised import label_tracks

    feats, labels, _ = design
    seed = 23
    print("seed", seed)
    rng = np.random.default_rng(seed)
    f = feats.copy()
    r = rng.uniform(5.0, 40.0, len(labels))
    width = np.array([{"car": 1.9, "bike": 0.3, "pedestrian": 0.3}[c] for c in labels])
    f["median_range"] = r
    f["across_extent"] = np.where(width > 1, width - 0.03 * r, width) + rng.normal(0, 0.05, len(labels))
    groups = np.arange(len(labels)) % 3
    names = ("max_speed", "across_extent", "median_range")
    table = transfer_search(f, labels, groups, names=names, n_jobs=1)
    assert len(table) == 3 and all(tuple(c) == ("median_range",) for c in table["covariates"])
    assert not any("median_range" in s for s in table["subset"])
    prof = learn_profile(f, labels, A, selection="transfer", groups=groups, search_table=table,
                         feature_names=names, log_features=("median_range",))
    assert prof.covariate_features == ("median_range",) and prof.feature_subset[-1] == "median_range"
    assert prof.covariate_indices == (len(prof.feature_subset) - 1,)
    assert DesignProfile.from_json(prof.to_json(tmp_path / "cov.json")) == prof
    lab, post = label_tracks(f, prof, init="anchored")
    assert float(np.mean(lab == labels)) > 0.85
    np.testing.assert_allclose(post.sum(axis=1), 1.0)
    lab_free, _ = label_tracks(f, prof, init="free")
    assert lab_free.shape == lab.shape
    with pytest.raises(ValueError, match="covariate"):
        prof.with_updates(covariate_features=("not_in_subset",))
    with pytest.raises(ValueError, match="covariate"):
        prof.with_updates(covariate_features=prof.feature_subset)


def test_design_class_stats_cover_all_features(design, tmp_path) -> None:
    """The profile keeps each class's mean and covariance over every feature it was given (not
    only the subset), raw and with log features, and hands out any subset's Gaussians."""
    feats, labels, table = design
    prof = learn_profile(feats, labels, A, search_table=table, log_features=("min_num_cells", "max_speed"))
    st = prof.design_class_stats
    assert st["names"] == list(FEATURE_NAMES) and st["log"]["log_features"] == ["min_num_cells", "max_speed"]
    names = ("max_speed", "min_asp_ratio")
    mu, cov, w = prof.design_class_gaussians(names)
    x = feats.loc[:, list(names)].to_numpy(float)
    for i, c in enumerate(prof.labels):
        np.testing.assert_allclose(mu[i], x[labels == c].mean(axis=0))
        np.testing.assert_allclose(cov[i], np.cov(x[labels == c].T))
        assert w[i] == pytest.approx(np.mean(labels == c))
    mu_l, _, _ = prof.design_class_gaussians(names, log_features=("min_num_cells", "max_speed"))
    for i, c in enumerate(prof.labels):
        assert mu_l[i, 0] == pytest.approx(np.log1p(x[labels == c, 0]).mean())
        assert mu_l[i, 1] == pytest.approx(mu[i, 1])
    with pytest.raises(KeyError, match="log features"):
        prof.design_class_gaussians(names, log_features=("min_asp_ratio",))
    with pytest.raises(KeyError, match="lack"):
        prof.design_class_gaussians(("across_extent",))
    back = DesignProfile.from_json(prof.to_json(tmp_path / "p.json"))
    assert back == prof
    old = prof.with_updates(design_class_stats={})
    with pytest.raises(KeyError, match="design_class_stats"):
        old.design_class_gaussians(names)
    bad = json.loads(json.dumps(st))
    bad["raw"]["covariances"]["car"][0][0] = -5.0
    with pytest.raises(ValueError, match="design_class_stats"):
        prof.with_updates(design_class_stats=bad)
    del bad["raw"]
    with pytest.raises(ValueError, match="malformed"):
        prof.with_updates(design_class_stats=bad)
