"""Fig. 6 on trackstamp's features: the design EMs of ``subset_search`` conditioned on a covariate.

A sampled model in which every class's extents shrink with range (far away a car shows as
little as a near pedestrian): on the extents alone the classes overlap, conditioned on the
range they separate. The covariate must change the anchored EM's fit and recover the classes;
the other methods must not see it; the class-Gaussian reference is conditioned the same way."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from trackstamp.learning.clustering import class_gaussians
from trackstamp.learning.selection import (
    DESIGN_EM,
    DESIGN_PRIOR_EM,
    class_gaussian_accuracy,
    subset_accuracy,
    subset_search,
)
from trackstamp.records import LABELS

CLASSES = LABELS
NAMES = ("across", "along")
COV = ("median_range",)
#: extents (across, along) of each class seen at 0 m; they shrink by 2.2 % per metre of range
NEAR = {"bike": (0.5, 1.6), "car": (1.8, 4.0), "pedestrian": (0.6, 0.6)}
SHARES = {"bike": 0.15, "car": 0.45, "pedestrian": 0.4}


def draw(seed: int, n: int = 400) -> tuple[pd.DataFrame, np.ndarray]:
    rng = np.random.default_rng(seed)
    y = rng.choice(np.array(CLASSES, dtype=object), size=n, p=[SHARES[c] for c in CLASSES])
    r = rng.uniform(3.0, 40.0, n)
    near = np.array([NEAR[c] for c in y])
    ext = near * (1.0 - 0.022 * r)[:, None] + rng.normal(0.0, 0.1, (n, 2))
    return pd.DataFrame({"across": ext[:, 0], "along": ext[:, 1], "median_range": r}), y


def design_gaussians(seed: int = 1):
    f, y = draw(seed)
    return class_gaussians(f[list(NAMES + COV)].to_numpy(), y, CLASSES, reg=1e-3)


@pytest.mark.parametrize("seed", [2, 3])
def test_the_covariate_conditions_the_anchored_em_and_recovers_the_classes(seed: int) -> None:
    print("seed", seed)
    mu, cov, w = design_gaussians()
    feats, y = draw(seed)
    with_cov = subset_search(feats, y, names=NAMES, covariates=COV, n_jobs=1, methods=(DESIGN_PRIOR_EM, DESIGN_EM),
                             design_gaussians=(mu, cov, w))
    # the same EM on the extents alone, its prior the design classes' marginal Gaussians
    without = subset_search(feats, y, names=NAMES, n_jobs=1, methods=(DESIGN_PRIOR_EM,),
                            design_gaussians=(mu[:, :2], cov[:, :2, :2], w))
    a_with = subset_accuracy(with_cov, NAMES, DESIGN_PRIOR_EM)
    a_without = subset_accuracy(without, NAMES, DESIGN_PRIOR_EM)
    assert a_with >= 0.95
    assert a_with > a_without + 0.05  # measured: 0.973 / 0.990 vs 0.880 / 0.890
    assert subset_accuracy(with_cov, NAMES, DESIGN_EM) >= 0.95  # ML EM (no prior) conditioned the same way
    assert set(with_cov["covariates"]) == {COV}
    # the true-class Gaussians' rule, conditioned on the range, is the matching reference
    ceil_with = class_gaussian_accuracy(feats, y, names=NAMES, covariates=COV)
    ceil_without = class_gaussian_accuracy(feats, y, names=NAMES)
    top_with = float(ceil_with.loc[ceil_with["subset"] == NAMES, "accuracy"].iloc[0])
    top_without = float(ceil_without.loc[ceil_without["subset"] == NAMES, "accuracy"].iloc[0])
    assert top_with >= a_with - 0.02 and top_with > top_without + 0.05
    assert len(ceil_with) == 3  # the covariate is not a searched feature


def test_the_covariate_is_not_searched_and_only_the_design_ems_see_it() -> None:
    mu, cov, w = design_gaussians()
    feats, y = draw(2)
    t = subset_search(feats, y, names=NAMES, covariates=COV, n_jobs=1, n_init=1,
                      methods=("em", "hierarchical", DESIGN_PRIOR_EM), design_gaussians=(mu, cov, w))
    assert sorted(set(t["subset"])) == sorted([("across",), ("along",), NAMES])
    assert all(c == () for c in t.loc[t["method"] != DESIGN_PRIOR_EM, "covariates"])
    # the methods without a covariate give what they give on the subset alone
    plain = subset_search(feats, y, names=NAMES, n_jobs=1, n_init=1, methods=("em", "hierarchical"))
    for m in ("em", "hierarchical"):
        assert subset_accuracy(t, NAMES, m) == subset_accuracy(plain, NAMES, m)
    assert "covariates" not in plain.columns  # tables without covariates keep their columns
    # ML EM with a covariate is the anchored mixture with no prior
    t0 = subset_search(feats, y, names=NAMES, covariates=COV, n_jobs=1, methods=(DESIGN_EM, DESIGN_PRIOR_EM),
                       design_gaussians=(mu, cov, w), design_prior_strength=0.0)
    for s in (("across",), NAMES):
        assert subset_accuracy(t0, s, DESIGN_EM) == subset_accuracy(t0, s, DESIGN_PRIOR_EM)


def test_subset_limit_and_bad_covariates() -> None:
    mu, cov, w = design_gaussians()
    feats, y = draw(2)
    t = subset_search(feats, y, names=NAMES, covariates=COV, n_jobs=1, methods=(DESIGN_PRIOR_EM,),
                      design_gaussians=(mu, cov, w), max_subset_size=1)
    assert sorted(t["subset"]) == [("across",), ("along",)]
    assert len(class_gaussian_accuracy(feats, y, names=NAMES, covariates=COV, max_subset_size=1)) == 2
    with pytest.raises(ValueError, match="both searched and covariates"):
        subset_search(feats, y, names=NAMES + COV, covariates=COV, n_jobs=1)
    with pytest.raises(ValueError, match="missing feature columns"):
        subset_search(feats, y, names=NAMES, covariates=("speed",), n_jobs=1)
    with pytest.raises(ValueError, match="over the names and covariates"):
        subset_search(feats, y, names=NAMES, covariates=COV, n_jobs=1, methods=(DESIGN_PRIOR_EM,),
                      design_gaussians=(mu[:, :2], cov[:, :2, :2], w))
    with pytest.raises(ValueError, match="max_subset_size"):
        subset_search(feats, y, names=NAMES, n_jobs=1, max_subset_size=0)
