"""Fig. 6 "EM (design prior)": MAP EM anchored to the design class Gaussians on each subset.

Synthetic tracks on which ML EM from the design start drifts: the cars are two blobs, one of
them next to the (tight, rare) bikes, so the bike component's density beats the broad car
component's on that blob and ML EM hands it the blob. A strong prior keeps the design classes;
a zero prior is ML EM again."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from trackstamp.experiments.fig6 import fig6_markdown, run_fig6
from trackstamp.learning.clustering import _log_normal, class_gaussians
from trackstamp.learning.profile import learn_profile
from trackstamp.learning.selection import (
    DESIGN_EM,
    DESIGN_PRIOR_EM,
    class_gaussian_accuracy,
    subset_accuracy,
    subset_search,
)
from trackstamp.stamps.synthetic import synthetic_feature_table

CLASSES = ("bike", "car", "pedestrian")
N = ("a", "b")


def draw(seed: int, n: int = 400) -> tuple[pd.DataFrame, np.ndarray]:
    rng = np.random.default_rng(seed)
    nb, npd = int(0.08 * n), int(0.32 * n)
    nc = n - nb - npd
    car = np.vstack([rng.normal([4, -3], 0.4, (nc // 2, 2)), rng.normal([4, 3], 0.4, (nc - nc // 2, 2))])
    ped = rng.normal([0, 0], 0.6, (npd, 2))
    bike = rng.normal([2.5, 3], 0.4, (nb, 2))
    y = np.array(["bike"] * nb + ["car"] * nc + ["pedestrian"] * npd, dtype=object)
    return pd.DataFrame(np.vstack([bike, car, ped]), columns=list(N)), y


def prior_accuracy(feats, y, design, tau: float) -> float:
    t = subset_search(feats, y, names=N, n_jobs=1, methods=(DESIGN_PRIOR_EM,), design_gaussians=design,
                      design_prior_strength=tau)
    return subset_accuracy(t, N, DESIGN_PRIOR_EM)


@pytest.mark.parametrize("seed", [2, 3])
def test_design_prior_keeps_the_classes_ml_em_loses(seed: int) -> None:
    print("seed", seed)
    dfeats, dy = draw(1)
    design = class_gaussians(dfeats.to_numpy(), dy, CLASSES, reg=1e-3)
    feats, y = draw(seed)
    ceiling = class_gaussian_accuracy(feats, y, names=N)["accuracy"].max()
    ml = subset_accuracy(subset_search(feats, y, names=N, n_jobs=1, methods=(DESIGN_EM,), design_gaussians=design),
                         N, DESIGN_EM)
    strong = prior_accuracy(feats, y, design, 1e4)
    assert ml < 0.8  # the bike component took a car blob
    assert strong >= ceiling - 0.01 and strong > ml + 0.2
    assert prior_accuracy(feats, y, design, 100.0) >= ceiling - 0.01
    # no prior: MAP EM is ML EM from the same start, and drifts the same way
    assert prior_accuracy(feats, y, design, 0.0) == pytest.approx(ml, abs=0.01)


def test_strong_prior_gives_the_prior_partition() -> None:
    dfeats, dy = draw(1)
    mu, cov, w = class_gaussians(dfeats.to_numpy(), dy, CLASSES, reg=1e-3)
    feats, _ = draw(2)
    # the partition of the prior's own Bayes rule (in the search's standardised units, which
    # are an affine map: the rule is the same in raw units)
    x = feats.to_numpy()
    lj = np.column_stack([np.log(w[k]) + _log_normal(x, mu[k], cov[k]) for k in range(3)])
    prior_part = np.array(CLASSES, dtype=object)[np.argmax(lj, axis=1)]
    assert prior_accuracy(feats, prior_part, (mu, cov, w), 1e6) >= 0.99
    assert prior_accuracy(feats, prior_part, (mu, cov, w), 0.0) < 0.8


def test_design_prior_strength_checked() -> None:
    feats, y = draw(2)
    design = class_gaussians(feats.to_numpy(), y, CLASSES)
    with pytest.raises(ValueError, match="design_prior_strength"):
        subset_search(feats, y, names=N, n_jobs=1, methods=(DESIGN_PRIOR_EM,), design_gaussians=design,
                      design_prior_strength=-1.0)
    with pytest.raises(ValueError, match="needs design_gaussians"):
        subset_search(feats, y, names=N, n_jobs=1, methods=(DESIGN_PRIOR_EM,))


def test_run_fig6_reports_the_design_prior_em() -> None:
    seed = 41
    names = ("max_asp_ratio", "min_num_cells", "max_speed")
    a = np.array([[0.95, 0.05], [0.3, 0.7]])
    dfeats, dlab = synthetic_feature_table({"bike": 8, "pedestrian": 12, "car": 12}, seed=seed, n_scans=30)
    prof = learn_profile(dfeats, dlab, a, search_table=subset_search(dfeats, dlab, names=names, n_jobs=1))
    feats, lab = synthetic_feature_table({"bike": 8, "pedestrian": 14, "car": 14}, seed=seed + 1, n_scans=30)
    tracks = feats.assign(track_uid=[f"0:{i}" for i in range(len(lab))], has_stamp=True, gt_moving=True,
                          gt_label=lab)
    f6 = run_fig6(tracks, n_jobs=1, n_init=2, names=names, profile=prof, prior_strength=100.0)
    assert f6["em_method"] == DESIGN_PRIOR_EM and f6["em_design_prior_strength"] == 100.0
    assert f6["em_best_accuracy"] == f6["em_design_prior_best_accuracy"] > 85.0
    assert f6["em_design_best_accuracy"] is not None  # the ML design-start curve stays
    assert set(f6["curves"]) == {"em", DESIGN_EM, DESIGN_PRIOR_EM, "hierarchical", "spectral"}
    text = "\n".join(fig6_markdown(f6))
    assert "EM (design prior, 100 tracks)" in text and "EM (design start)" in text and "EM (free)" in text
    # without a strength: no design-prior curve, the design-start EM is the figure's EM
    f6_ml = run_fig6(tracks, n_jobs=1, n_init=2, names=names, profile=prof, prior_strength=None)
    assert f6_ml["em_method"] == DESIGN_EM and f6_ml["em_design_prior_best_accuracy"] is None
    assert DESIGN_PRIOR_EM not in f6_ml["curves"] and "design prior" not in "\n".join(fig6_markdown(f6_ml))
