"""Fig. 6 with the design-start EM: synthetic design and evaluation tracks; both EM curves, the
class-Gaussian reference and the report lines say what each figure is."""

from __future__ import annotations

import numpy as np
import pandas as pd

from trackstamp.experiments.fig6 import fig6_markdown, run_fig6
from trackstamp.learning.profile import learn_profile
from trackstamp.learning.selection import subset_search
from trackstamp.stamps.synthetic import synthetic_feature_table

NAMES = ("max_asp_ratio", "min_num_cells", "max_speed")
A = np.array([[0.95, 0.05], [0.3, 0.7]])


def test_run_fig6_with_design_start() -> None:
    seed = 41
    print("seed", seed)
    dfeats, dlab = synthetic_feature_table({"bike": 8, "pedestrian": 12, "car": 12}, seed=seed, n_scans=30)
    prof = learn_profile(dfeats, dlab, A, search_table=subset_search(dfeats, dlab, names=NAMES, n_jobs=1))
    feats, lab = synthetic_feature_table({"bike": 8, "pedestrian": 14, "car": 14}, seed=seed + 1, n_scans=30)
    n = len(lab)
    tracks = feats.assign(track_uid=[f"0:{i}" for i in range(n)], has_stamp=True, gt_moving=True, gt_label=lab)
    # a static and an unlabelled track are not Fig. 6 tracks
    extra = tracks.iloc[:2].assign(track_uid=["0:x", "0:y"], gt_moving=[False, True], gt_label=["car", None])
    tracks = pd.concat([tracks, extra], ignore_index=True)
    f6 = run_fig6(tracks, n_jobs=1, n_init=2, names=NAMES, profile=prof)
    assert f6["n_tracks"] == n and f6["n_subsets"] == 7
    assert f6["em_method"] == "em_design"
    assert f6["em_best_accuracy"] == f6["em_design_best_accuracy"] > 85.0
    assert set(f6["curves"]) == {"em", "em_design", "hierarchical", "spectral"}
    assert all(len(c) == 7 for c in f6["curves"].values())
    assert f6["class_gaussian_accuracy"] >= f6["em_best_accuracy"] - 5.0
    text = "\n".join(fig6_markdown(f6))
    for title in ("EM (free)", "EM (design start)", "Hierarchical", "Spectral", "TRUE labels"):
        assert title in text
    # a profile without per-class statistics of all features: free EM only, said so
    old = prof.with_updates(design_class_stats={})
    f6_free = run_fig6(tracks, n_jobs=1, n_init=2, names=NAMES, profile=old)
    assert f6_free["em_method"] == "em" and f6_free["em_design_best_accuracy"] is None
    assert f6_free["em_best_accuracy"] == f6_free["em_free_best_accuracy"] == f6["em_free_best_accuracy"]
    assert "EM (design start)" not in "\n".join(fig6_markdown(f6_free))


def test_fig6_options_follow_the_config() -> None:
    from trackstamp.config import ClusteringConfig
    from trackstamp.experiments.fig6 import fig6_options

    prof = object()
    c = ClusteringConfig()
    # default: design start, the config's log features among the paper's 9
    assert fig6_options(c, prof) == {"profile": prof,
                                     "log_features": ("min_num_cells", "max_num_cells", "max_speed"),
                                     "prior_strength": 100.0, "weight_prior_strength": 100.0}
    c2 = c.model_copy(update={"fig6_design_start": False, "fig6_log_features": False, "fig6_prior_strength": None,
                              "fig6_weight_prior_strength": 0.0})
    assert fig6_options(c2, prof) == {"profile": None, "log_features": (), "prior_strength": None,
                                      "weight_prior_strength": 0.0}
