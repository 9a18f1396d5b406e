"""Fig. 6 in reproduce on trackstamp's feature set, the paper's 9 beside it.

The options of each feature set follow the config; a search with the range as a covariate
reports it, the labeller's design subset and the conditioned reference; the report section,
the two-panel figure, extras.json and results.json hold both searches, each named."""

from __future__ import annotations

import numpy as np
import pytest

from tests.experiments.synthetic_set import nearest_prototype_labeller, synthetic_dataset
from trackstamp.config import ClusteringConfig, TrackstampConfig
from trackstamp.experiments.fig6 import (
    feature_set_title,
    fig6_options,
    fig6_section,
    fig6_tracks,
    run_fig6,
)
from trackstamp.learning.clustering import class_gaussians
from trackstamp.learning.selection import DESIGN_PRIOR_EM, subset_accuracy
from trackstamp.records import LABELS
from trackstamp.stamps.features import ALL_FEATURE_NAMES, COVARIATE_NAMES, FEATURE_NAMES

OURS = ("max_speed", "across_extent", "along_extent")
PAPERISH = ("max_asp_ratio", "min_num_cells", "max_speed")


class StubProfile:
    """The two things Fig. 6 reads from a profile: its subset and the design class Gaussians."""

    feature_subset = ("across_extent", "along_extent", "median_range")
    covariate_features = ("median_range",)

    def __init__(self, tracks):
        feats, y = fig6_tracks(tracks, ALL_FEATURE_NAMES)
        self.feats, self.y = feats, y

    def design_class_gaussians(self, names, log_features=()):
        assert not log_features
        return class_gaussians(self.feats[list(names)].to_numpy(), self.y, LABELS)


def test_feature_set_options_follow_the_config() -> None:
    c = ClusteringConfig()
    assert c.fig6_feature_set == "ours"
    prof = object()
    ours = fig6_options(c, prof, "ours")
    assert ours["names"] == tuple(n for n in ALL_FEATURE_NAMES if n not in COVARIATE_NAMES)
    assert len(ours["names"]) == 11 and ours["covariates"] == ("median_range",)
    assert set(ours["log_features"]) == set(c.log_features)  # counts, speed, extents and range as log(1 + x)
    assert ours["profile"] is prof and ours["prior_strength"] == c.fig6_prior_strength
    paper = fig6_options(c, prof, "paper")
    assert "names" not in paper and paper["log_features"] == ("min_num_cells", "max_num_cells", "max_speed")
    with pytest.raises(ValueError, match="feature_set"):
        fig6_options(c, prof, "all")
    with pytest.raises(ValueError):
        ClusteringConfig(fig6_feature_set="all")


def test_the_shipped_profile_gives_the_design_gaussians_of_our_set() -> None:
    from trackstamp.learning.profile import load_default_profile

    o = fig6_options(ClusteringConfig(), load_default_profile(), "ours")
    mu, cov, w = o["profile"].design_class_gaussians(o["names"] + o["covariates"], o["log_features"])
    assert mu.shape == (3, 12) and cov.shape == (3, 12, 12) and np.isclose(w.sum(), 1.0)


@pytest.fixture(scope="module")
def runs():
    design = synthetic_dataset(seed=5, n_tracks=90)
    ds = synthetic_dataset(seed=6, n_tracks=90)
    prof = StubProfile(design.tracks)
    ours = run_fig6(ds.tracks, n_jobs=1, n_init=1, names=OURS, covariates=("median_range",), profile=prof,
                    prior_strength=100.0)
    paper = run_fig6(ds.tracks, n_jobs=1, n_init=1, names=PAPERISH, profile=prof, prior_strength=100.0)
    return ds, ours, paper


def test_run_fig6_with_a_covariate_reports_it_and_the_design_subset(runs) -> None:
    _, ours, paper = runs
    assert ours["covariates"] == ["median_range"] and ours["features"] == list(OURS)
    assert ours["n_subsets"] == 7  # the covariate is not searched
    assert ours["em_method"] == DESIGN_PRIOR_EM
    assert ours["design_subset"] == ["across_extent", "along_extent"]
    assert ours["design_subset_accuracy"] == pytest.approx(
        100.0 * subset_accuracy(ours["table"], ("across_extent", "along_extent"), DESIGN_PRIOR_EM))
    assert ours["em_best_accuracy"] >= ours["design_subset_accuracy"]
    assert "conditioned" in ours["curve_descriptions"][DESIGN_PRIOR_EM]
    assert "not used" in ours["curve_descriptions"]["hierarchical"]
    # the profile's subset is not among these features: no design-subset figure
    assert paper["design_subset"] is None and paper["design_subset_accuracy"] is None and paper["covariates"] == []


def test_report_section_names_both_feature_sets(runs, tmp_path) -> None:
    from trackstamp.experiments.fig6 import plot_fig6_panels

    _, ours, paper = runs
    assert feature_set_title({"features": list(FEATURE_NAMES)}) == "the paper's 9 features"
    assert feature_set_title(ours) == "trackstamp's 3 features (+ median_range as covariate)"
    text = "\n".join(fig6_section(ours, paper, 95.9))
    assert "results.json `fig6` is the search on **trackstamp's 3 features" in text
    assert "extras.json `fig6_paper_features`" in text
    assert "in sample" in text and "95.90 %" in text and "{across_extent, along_extent}" in text
    assert text.count("ceiling: class Gaussians of the TRUE labels") == 1
    assert "### Fig. 6 on trackstamp's 3 features" in text and "### Fig. 6 on trackstamp's 3 features (+" in text
    alone = "\n".join(fig6_section(ours))
    assert "fig6_paper_features" not in alone
    png = plot_fig6_panels([(ours["curves"], "ours"), (paper["curves"], "paper")], tmp_path / "fig6.png")
    assert png.is_file() and png.stat().st_size > 1000


def test_reproduce_writes_both_searches(runs, tmp_path) -> None:
    from trackstamp.experiments.cv import CVSettings, run_cv
    from trackstamp.experiments.reproduce import DEFAULT_PLAN, _extras, build_results, write_report

    ds, ours, paper = runs
    cv = run_cv(ds, config=TrackstampConfig(), settings=CVSettings(n_folds=3, shares=(0.0, 1.0), n_jobs=1),
                labeller=nearest_prototype_labeller, weights=(0.6, 0.4))
    res = build_results(ours, cv, {"total_s": 1.0})
    assert res["fig6"]["em_best_accuracy"] == ours["em_best_accuracy"]
    extras = _extras(ds, ours, cv, None, DEFAULT_PLAN, False, paper)
    assert extras["fig6"]["features"] == list(OURS)
    assert extras["fig6_paper_features"]["features"] == list(PAPERISH)
    assert "table" not in extras["fig6_paper_features"] and "curves" not in extras["fig6_paper_features"]
    (tmp_path / "figures").mkdir()
    write_report(tmp_path, res, extras, ds, ours, cv, None, [], DEFAULT_PLAN, False, [], paper)
    report = (tmp_path / "report.md").read_text()
    assert "## Fig. 6: stamp-feature subset selection" in report and "fig6_paper_features" in report
    assert (tmp_path / "figures" / "fig6.png").is_file()
    assert _extras(ds, ours, cv, None, DEFAULT_PLAN, False)["fig6_paper_features"] is None
