"""Unsupervised labels: EM on the profile's subset recovers the classes of synthetic tracks,
and names clusters by the profile's prototypes even when classes are missing."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.errors import InputError
from trackstamp.learning.clustering import cluster_accuracy
from trackstamp.learning.profile import DesignProfile, learn_profile
from trackstamp.learning.selection import subset_search
from trackstamp.learning.unsupervised import label_tracks, name_components
from trackstamp.records import LABELS
from trackstamp.stamps.synthetic import synthetic_feature_table

A = np.array([[0.9, 0.1], [0.2, 0.8]])
NAMES = ("max_asp_ratio", "max_compact", "min_num_cells", "max_speed")


@pytest.fixture(scope="module")
def profile() -> DesignProfile:
    seed = 31
    print("design seed", seed)
    feats, labels = synthetic_feature_table({"bike": 10, "pedestrian": 15, "car": 15},
                                            seed=seed, n_scans=30)
    table = subset_search(feats, labels, names=NAMES, n_jobs=1, methods=("em",))
    return learn_profile(feats, labels, A, search_table=table, methods=("em",))


@pytest.fixture(scope="module")
def held_out():
    seed = 32
    print("held-out seed", seed)
    return synthetic_feature_table({"bike": 12, "pedestrian": 30, "car": 30}, seed=seed,
                                   n_scans=30)


def test_em_labels_recover_classes(profile, held_out) -> None:
    feats, truth = held_out
    labels, post = label_tracks(feats, profile)
    assert labels.shape == (len(truth),) and post.shape == (len(truth), 3)
    np.testing.assert_allclose(post.sum(axis=1), 1.0)
    acc = float(np.mean(labels == truth))
    assert acc > 0.9, acc  # the names are right, not just the partition
    assert cluster_accuracy(truth, labels) == pytest.approx(acc)
    np.testing.assert_array_equal(labels, np.array(LABELS, dtype=object)[post.argmax(axis=1)])


def test_one_class_log_gets_that_class(profile, held_out) -> None:
    feats, truth = held_out
    cars = feats[truth == "car"].reset_index(drop=True)
    labels, _ = label_tracks(cars, profile)
    assert np.mean(labels == "car") > 0.9


def test_non_finite_rows_and_too_few_tracks(profile, held_out) -> None:
    feats, _ = held_out
    f = feats.copy()
    f.loc[0, profile.feature_subset[0]] = np.nan
    labels, post = label_tracks(f, profile)
    assert labels[0] is None and np.all(np.isnan(post[0]))
    assert all(isinstance(x, str) for x in labels[1:])
    with pytest.raises(InputError, match="2 persistent tracks"):
        label_tracks(feats.iloc[:2], profile)


def test_name_components_one_to_one(profile) -> None:
    protos = profile.prototype_matrix()
    order = [2, 0, 1]
    assert name_components(protos[order] + 0.01, profile) == [profile.labels[i] for i in order]


def test_seeded_em_finds_a_rare_class() -> None:
    """Three Gaussian groups, the first 5 % of the points: EM seeded at the profile's
    prototypes recovers and names it; the free EM is the alternative, also scored."""
    seed = 41
    print("seed", seed)
    rng = np.random.default_rng(seed)
    means = np.array([[0.0, 3.0], [-2.0, -1.0], [2.0, -1.0]])
    n = np.array([8, 76, 76])
    y = np.repeat(np.array(LABELS, dtype=object), n)
    x = np.vstack([rng.normal(m, 0.6, size=(k, 2)) for m, k in zip(means, n, strict=True)])
    import pandas as pd

    feats = pd.DataFrame(x, columns=["max_asp_ratio", "max_speed"])
    prof = DesignProfile(("max_asp_ratio", "max_speed"), (0.0, 0.0), (1.0, 1.0),
                         {c: tuple(m) for c, m in zip(LABELS, means + 0.3, strict=True)}, A,
                         class_fractions={"bike": 0.05, "pedestrian": 0.475, "car": 0.475})
    labels, _ = label_tracks(feats, prof, init="prototypes")
    assert np.mean(labels == y) > 0.95
    assert np.mean(labels[y == "bike"] == "bike") > 0.8
    free, _ = label_tracks(feats, prof, init="free")
    assert free.shape == labels.shape
    with pytest.raises(ValueError, match="init"):
        label_tracks(feats, prof, init="kmeans")


def test_anchored_and_free_and_fallback(profile, held_out, caplog) -> None:
    """The default (anchored) mixture recovers the classes with component k = class k; a
    profile without covariances falls back to free EM and says so."""
    feats, truth = held_out
    assert profile.has_class_covariances
    labels, post = label_tracks(feats, profile, init="anchored")
    assert float(np.mean(labels == truth)) > 0.9
    np.testing.assert_allclose(post.sum(axis=1), 1.0)
    bare = profile.with_updates(class_covariances={})
    with caplog.at_level("WARNING", logger="trackstamp.learning.unsupervised"):
        lab2, _ = label_tracks(feats, bare, init="anchored")
    assert "free EM" in caplog.text
    assert float(np.mean(lab2 == truth)) > 0.8
    with pytest.raises(ValueError, match="init"):
        label_tracks(feats, profile, init="nonsense")


def test_min_posterior_leaves_unsure_tracks_unlabelled(profile, held_out) -> None:
    """Tracks whose largest posterior is below the threshold get no label; the others keep theirs."""
    feats, truth = held_out
    labels, post = label_tracks(feats, profile)
    f = feats.copy()
    f.iloc[0] = (f.iloc[1] + f.iloc[-1]) / 2  # a track between two classes
    lab_all, p_all = label_tracks(f, profile)
    top = np.unique(p_all.max(axis=1))
    assert len(top) >= 2
    threshold = float(top[len(top) // 2])  # some tracks below it, some at or above
    lab_sure, p_sure = label_tracks(f, profile, min_posterior=threshold)
    np.testing.assert_allclose(p_all, p_sure)
    unsure = p_all.max(axis=1) < threshold
    assert 0 < unsure.sum() < len(unsure)
    assert all(v is None for v in lab_sure[unsure])
    assert list(lab_sure[~unsure]) == list(lab_all[~unsure])
    with pytest.raises(ValueError, match="min_posterior"):
        label_tracks(feats, profile, min_posterior=1.5)
