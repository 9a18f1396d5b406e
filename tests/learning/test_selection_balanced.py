"""The balanced-accuracy subset rule: per-class leave-one-log-out scores are exact, and on a
constructed table where overall accuracy and balanced accuracy disagree (the minority class
is lost by the subset overall accuracy prefers) each rule picks its own subset."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from trackstamp.learning.profile import learn_profile
from trackstamp.learning.selection import (
    balanced_standard_error,
    best_balanced_subset_within_se,
    best_subset,
    best_subset_within_se,
    transfer_scores,
    transfer_search,
)
from trackstamp.records import LABELS
from trackstamp.stamps.synthetic import synthetic_feature_table

A = np.array([[0.99, 0.01], [0.02, 0.98]])
N = {"bike": 40, "pedestrian": 400, "car": 400}


def _table() -> pd.DataFrame:
    """Hits per class (bike, pedestrian, car) of four subsets on 40 / 400 / 400 tracks:
    max_asp_ratio loses half the bikes but is the most accurate single feature overall;
    max_speed finds the bikes at some cost on the two large classes."""
    hits = {("max_asp_ratio",): (20, 392, 396), ("max_speed",): (37, 380, 388),
            ("min_compact",): (30, 300, 300), ("max_asp_ratio", "max_speed"): (37, 384, 392)}
    rows = []
    for s, h in hits.items():
        rec = {f"recall_{c}": h[i] / N[c] for i, c in enumerate(LABELS)}
        acc = sum(h) / sum(N.values())
        rows.append({"subset": s, "n_features": len(s), "method": "anchored_em", "covariates": (),
                     "accuracy": acc, "error": 1 - acc, **rec,
                     "balanced_accuracy": float(np.mean(list(rec.values()))),
                     "worst_recall": min(rec.values()), **{f"n_{c}": N[c] for c in LABELS}})
    return pd.DataFrame(rows)


def test_overall_and_balanced_rules_disagree_on_a_minority_class() -> None:
    tab = _table()
    acc = dict(zip(tab["subset"], tab["accuracy"], strict=True))
    bal = dict(zip(tab["subset"], tab["balanced_accuracy"], strict=True))
    # overall accuracy prefers max_asp_ratio to max_speed, balanced accuracy the reverse
    assert acc[("max_asp_ratio",)] > acc[("max_speed",)] and bal[("max_speed",)] > bal[("max_asp_ratio",)]
    # old rule: best 813/840 = 0.9679, se 0.0061: only max_asp_ratio (0.9619) among single features is within
    assert best_subset_within_se(tab, "anchored_em", 840)[0] == ("max_asp_ratio",)
    # balanced: best 0.955, se sqrt(.925*.075/40 + .96*.04/400 + .98*.02/400)/3 = 0.01445; max_speed 0.9483 is within
    top = tab.iloc[3]
    assert balanced_standard_error(top) == pytest.approx(np.sqrt(.925 * .075 / 40 + .96 * .04 / 400
                                                                 + .98 * .02 / 400) / 3)
    s, b = best_balanced_subset_within_se(tab)
    assert s == ("max_speed",) and b == pytest.approx((37 / 40 + 380 / 400 + 388 / 400) / 3)
    assert best_subset(tab, "anchored_em")[0] == ("max_asp_ratio", "max_speed")
    # with ten times the tracks the se shrinks below the gap: only the best is within
    big = tab.assign(**{f"n_{c}": 10 * N[c] for c in LABELS})
    assert best_balanced_subset_within_se(big)[0] == ("max_asp_ratio", "max_speed")
    with pytest.raises(ValueError, match="lacks"):
        best_balanced_subset_within_se(tab.drop(columns="recall_bike"))
    with pytest.raises(KeyError):
        best_balanced_subset_within_se(tab, "em")


def test_learn_profile_follows_the_rule() -> None:
    seed = 5
    print("seed", seed)
    feats, labels = synthetic_feature_table({"bike": 10, "pedestrian": 20, "car": 20}, seed=seed, n_scans=20)[:2]
    groups = np.arange(len(labels)) % 2
    kw = {"selection": "transfer", "groups": groups, "search_table": _table(), "log_features": ()}
    old = learn_profile(feats, labels, A, subset_rule="one_se", **kw)
    new = learn_profile(feats, labels, A, subset_rule="balanced_one_se", **kw)
    assert old.feature_subset == ("max_asp_ratio",) and new.feature_subset == ("max_speed",)
    assert new.selection["subset_rule"] == "balanced_one_se"
    assert new.selection["accuracy"] == pytest.approx(805 / 840)  # pooled accuracy of the pick
    assert new.selection["transfer_scores"]["recall_bike"] == pytest.approx(37 / 40)
    assert new.selection["best_balanced_accuracy"] == pytest.approx(_table()["balanced_accuracy"].max())
    with pytest.raises(ValueError, match="needs selection='transfer'"):
        learn_profile(feats, labels, A, selection="insample", subset_rule="balanced_one_se",
                      search_table=_table().assign(method="em"))


def test_transfer_scores_are_exact() -> None:
    y = np.array(["bike", "bike", "pedestrian", "pedestrian", "car", "car", None], dtype=object)
    g = np.array([0, 1, 0, 1, 0, 1, 0])
    # class indices in LABELS order; -1: not scored
    pred = np.array([[0, 1, 1, 1, 2, 2, -1],
                     [0, 0, 1, 2, 2, -1, -1]], dtype=np.int8)
    assert LABELS == ("bike", "pedestrian", "car")
    sc = transfer_scores(pred, y, g)
    np.testing.assert_allclose(sc["accuracy"], [5 / 6, 4 / 5])
    np.testing.assert_allclose(sc["recall_bike"], [0.5, 1.0])
    np.testing.assert_allclose(sc["recall_pedestrian"], [1.0, 0.5])
    np.testing.assert_allclose(sc["recall_car"], [1.0, 1.0])
    np.testing.assert_allclose(sc["balanced_accuracy"], [2.5 / 3, 2.5 / 3])
    np.testing.assert_allclose(sc["worst_recall"], [0.5, 0.5])
    # per log: subset 0 log 0 all right, log 1 misses the bike; subset 1 log 1 has no scored car
    np.testing.assert_allclose(sc["log_balanced"], [[1.0, 2 / 3], [1.0, np.nan]])


def test_transfer_search_reports_per_class_scores() -> None:
    seed = 8
    print("seed", seed)
    feats, labels = synthetic_feature_table({"bike": 9, "pedestrian": 18, "car": 18}, seed=seed, n_scans=20)[:2]
    groups = np.arange(len(labels)) % 3
    rng = np.random.default_rng(seed)
    feats = feats.assign(median_range=rng.uniform(5.0, 25.0, len(labels)))
    names = ("max_asp_ratio", "max_speed", "median_range")
    tab, pred = transfer_search(feats, labels, groups, names=names, log_features=(), n_jobs=1,
                                return_predictions=True)
    assert pred.shape == (3, len(labels)) and pred.dtype == np.int8
    y = np.asarray(labels, dtype=object)
    for i, row in tab.iterrows():
        p = np.asarray(LABELS, dtype=object)[pred[i]]
        assert row["accuracy"] == pytest.approx(np.mean(p == y))
        rec = [np.mean(p[y == c] == c) for c in LABELS]
        assert row["balanced_accuracy"] == pytest.approx(np.mean(rec))
        assert row["n_bike"] == 9 and len(row["log_balanced"]) == 3
    assert tab.loc[tab["subset"] == ("max_speed",), "recall_bike"].iloc[0] > 0.5
    # the covariate is appended to the pick, and the pick's scores are recorded
    prof = learn_profile(feats, labels, A, selection="transfer", groups=groups, search_table=tab,
                         feature_names=names, subset_rule="balanced_one_se", log_features=())
    assert prof.feature_subset[-1] == "median_range" and prof.covariate_features == ("median_range",)
    pick = tab[tab["subset"] == prof.feature_subset[:-1]].iloc[0]
    assert prof.selection["transfer_scores"]["balanced_accuracy"] == pytest.approx(pick["balanced_accuracy"])
