"""Subset search: on synthetic stamp features of 3 classes, the search finds discriminative
subsets; table layout, curves and helpers are exact."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from trackstamp.learning.selection import (
    DESIGN_EM,
    all_subsets,
    best_subset,
    best_subsets,
    class_gaussian_accuracy,
    sorted_error_curves,
    standardise,
    subset_accuracy,
    subset_search,
    summary,
)
from trackstamp.stamps.features import FEATURE_NAMES
from trackstamp.stamps.synthetic import synthetic_feature_table


@pytest.fixture(scope="module")
def design():
    seed = 11
    print("seed", seed)
    return synthetic_feature_table({"bike": 12, "pedestrian": 20, "car": 20}, seed=seed,
                                   n_scans=30)


def test_all_subsets() -> None:
    s = all_subsets()
    assert len(s) == 511 and len(set(s)) == 511
    assert s[0] == ("min_asp_ratio",) and s[-1] == FEATURE_NAMES
    assert [len(x) for x in s] == sorted(len(x) for x in s)


def test_standardise() -> None:
    x = np.array([[1.0, 5.0], [3.0, 5.0]])
    z, m, sc = standardise(x)
    np.testing.assert_allclose(z, [[-1, 0], [1, 0]])
    np.testing.assert_allclose(m, [2, 5])
    np.testing.assert_allclose(sc, [1, 1])


def test_search_on_four_features(design) -> None:
    feats, labels = design
    names = ("max_asp_ratio", "max_compact", "min_num_cells", "max_speed")
    tab = subset_search(feats, labels, names=names, n_jobs=2)
    assert len(tab) == 15 * 3
    assert list(tab.columns) == ["subset", "n_features", "method", "accuracy", "error"]
    assert set(tab["method"]) == {"em", "hierarchical", "spectral"}
    np.testing.assert_allclose(tab["accuracy"] + tab["error"], 1.0)
    s, acc = best_subset(tab, "em")
    assert acc > 0.9
    assert set(s) <= set(names)
    assert subset_accuracy(tab, ("max_speed",), "em") <= acc
    curves = sorted_error_curves(tab)
    for m, c in curves.items():
        assert len(c) == 15 and np.all(np.diff(c) >= 0), m
    top = best_subsets(tab, "em", 3)
    assert len(top) == 3 and top["accuracy"].is_monotonic_decreasing
    summ = summary(tab)
    assert set(summ["method"]) == {"em", "hierarchical", "spectral"}
    # same input, same result: the search is reproducible
    tab2 = subset_search(feats, labels, names=names, n_jobs=1)
    np.testing.assert_array_equal(tab["accuracy"].to_numpy(), tab2["accuracy"].to_numpy())


def test_subset_accuracy_is_order_free() -> None:
    tab = pd.DataFrame({"subset": [("a",), ("a", "b")], "n_features": [1, 2],
                        "method": ["em", "em"], "accuracy": [0.5, 0.9], "error": [0.5, 0.1]})
    assert subset_accuracy(tab, ("b", "a")) == 0.9
    with pytest.raises(KeyError):
        subset_accuracy(tab, ("c",))


def test_bad_input(design) -> None:
    feats, labels = design
    with pytest.raises(ValueError, match="single class"):
        subset_search(feats, np.full(len(labels), "car"), names=("max_speed",))
    with pytest.raises(ValueError, match="fewer than"):
        subset_search(feats.iloc[:2], labels[:2], names=("max_speed",))
    bad = feats.copy()
    bad.iloc[0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        subset_search(bad, labels, names=("min_asp_ratio",))
    with pytest.raises(ValueError, match="missing"):
        subset_search(feats.drop(columns="max_speed"), labels)


@pytest.mark.slow
def test_full_search_511_subsets(design) -> None:
    feats, labels = design
    tab = subset_search(feats, labels)
    assert len(tab) == 1533
    assert best_subset(tab, "em")[1] > 0.9


def test_transfer_search_prefers_features_that_carry_over() -> None:
    """Three 'logs': feature f0 separates the classes in every log; f1 separates them too but
    its class means swap from log to log (it does not transfer); f2 is noise."""
    from trackstamp.learning.selection import transfer_search

    seed = 17
    print("seed", seed)
    rng = np.random.default_rng(seed)
    rows, ys, gs = [], [], []
    classes = ("bike", "pedestrian", "car")
    for g in range(3):
        perm = np.roll(np.arange(3), g)
        for c in range(3):
            n = 8 if c == 0 else 25
            f0 = 3.0 * c + rng.normal(0, 0.4, n)
            f1 = 3.0 * perm[c] + rng.normal(0, 0.4, n)
            rows.append(np.column_stack([f0, f1, rng.normal(0, 1, n)]))
            ys += [classes[c]] * n
            gs += [g] * n
        rows.append(rng.normal(10, 0.5, (5, 3)))  # tracks on no moving object
        ys += [None] * 5
        gs += [g] * 5
    names = ("min_asp_ratio", "max_asp_ratio", "min_compact")
    feats = pd.DataFrame(np.vstack(rows), columns=list(names))
    table = transfer_search(feats, np.array(ys, dtype=object), np.array(gs), names=names,
                            log_features=(), n_jobs=1, prior_strength=50.0)
    assert len(table) == 7 and set(table["method"]) == {"anchored_em"}
    best = table.sort_values("accuracy", ascending=False).iloc[0]
    assert best["subset"] == ("min_asp_ratio",) and best["accuracy"] > 0.95
    only_f1 = table[table["subset"] == ("max_asp_ratio",)]["accuracy"].iloc[0]
    assert only_f1 < 0.6
    with pytest.raises(ValueError, match="two logs"):
        transfer_search(feats, np.array(ys, dtype=object), np.zeros(len(ys)), names=names, n_jobs=1)
    no_bike = np.array([None if v == "bike" else v for v in ys], dtype=object)
    with pytest.raises(ValueError, match="no track of class"):
        transfer_search(feats, no_bike, np.array(gs), names=names, n_jobs=1)


def test_log_columns() -> None:
    from trackstamp.learning.selection import log_columns

    x = np.array([[0.0, 3.0], [np.e - 1, 4.0]])
    out = log_columns(x, ("a", "b"), ("a",))
    np.testing.assert_allclose(out, [[0.0, 3.0], [1.0, 4.0]])
    assert x[1, 0] == np.e - 1  # the input is not changed


def test_one_standard_error_rule() -> None:
    from trackstamp.learning.selection import best_subset_within_se

    subsets = [("a",), ("a", "b"), ("c", "d"), ("a", "b", "c")]
    tab = pd.DataFrame({"subset": subsets, "n_features": [1, 2, 2, 3], "method": "x",
                        "accuracy": [0.80, 0.895, 0.91, 0.92], "error": 0.0})
    # se at 0.92 on 400 tracks = 0.01357: 0.91 and 0.92 qualify, the smaller subset wins
    assert best_subset_within_se(tab, "x", 400) == (("c", "d"), 0.91)
    # on 40 000 tracks the se is 0.00136: only the best qualifies
    assert best_subset_within_se(tab, "x", 40_000) == (("a", "b", "c"), 0.92)
    # on 5 tracks (se 0.121) the one-feature subset is close enough
    assert best_subset_within_se(tab, "x", 5)[0] == ("a",)
    assert best_subset(tab, "x") == (("a", "b", "c"), 0.92)
    with pytest.raises(KeyError):
        best_subset_within_se(tab, "em", 10)
    with pytest.raises(ValueError):
        best_subset_within_se(tab, "x", 0)


def test_design_start_em_in_the_search(design) -> None:
    """With design class Gaussians (from another synthetic sample, in raw units) the search
    adds "em_design": one row per subset, as accurate as free EM on discriminative subsets, and
    the Gaussians are mapped through the search's standardisation (a design set equal to the
    searched one gives its own partition back)."""
    feats, labels = design
    seed = 12
    print("seed", seed)
    dfeats, dlabels = synthetic_feature_table({"bike": 10, "pedestrian": 15, "car": 15}, seed=seed, n_scans=30)
    names = ("max_asp_ratio", "min_num_cells", "max_speed")
    classes = ("bike", "pedestrian", "car")

    def gaussians(f, lab):
        x = f.loc[:, list(names)].to_numpy(float)
        return (np.array([x[lab == c].mean(axis=0) for c in classes]),
                np.array([np.cov(x[lab == c].T) for c in classes]),
                np.array([np.mean(lab == c) for c in classes]))

    tab = subset_search(feats, labels, names=names, n_jobs=1, methods=("em", DESIGN_EM),
                        design_gaussians=gaussians(dfeats, dlabels))
    assert set(tab["method"]) == {"em", DESIGN_EM} and len(tab) == 7 * 2
    s, acc = best_subset(tab, DESIGN_EM)
    assert acc > 0.9 and acc >= best_subset(tab, "em")[1] - 0.05
    own = subset_search(feats, labels, names=names, n_jobs=1, methods=(DESIGN_EM,),
                        design_gaussians=gaussians(feats, labels))
    assert subset_accuracy(own, names, DESIGN_EM) > 0.95
    with pytest.raises(ValueError, match="design_gaussians"):
        subset_search(feats, labels, names=names, n_jobs=1, methods=(DESIGN_EM,))
    mu, cov, w = gaussians(dfeats, dlabels)
    with pytest.raises(ValueError, match="design_gaussians must be"):
        subset_search(feats, labels, names=names, n_jobs=1, methods=(DESIGN_EM,),
                      design_gaussians=(mu[:, :2], cov, w))


def test_class_gaussian_reference(design) -> None:
    """The true-label class Gaussians classify the synthetic tracks at least as well as the
    clusterings on discriminative subsets, one row per subset; an uninformative column alone
    stays near the majority share."""
    feats, labels = design
    names = ("max_asp_ratio", "min_num_cells", "max_speed")
    ref = class_gaussian_accuracy(feats, labels, names=names)
    assert len(ref) == 7 and list(ref.columns) == ["subset", "n_features", "accuracy"]
    tab = subset_search(feats, labels, names=names, n_jobs=1, methods=("em",))
    assert ref["accuracy"].max() >= best_subset(tab, "em")[1] - 0.02
    rng = np.random.default_rng(13)
    noise = feats.assign(max_speed=rng.normal(size=len(feats)))
    one = class_gaussian_accuracy(noise, labels, names=("max_speed",))
    majority = max(np.mean(labels == c) for c in np.unique(labels))
    assert one["accuracy"].iloc[0] < majority + 0.15
