"""Cross-validation by track: disjoint folds, labels learned inside the folds, the tables' figures."""

from __future__ import annotations

import numpy as np
import pytest

from tests.experiments.synthetic_set import nearest_prototype_labeller, synthetic_dataset
from trackstamp.config import TrackstampConfig
from trackstamp.experiments.cv import CVSettings, run_cv, track_folds


@pytest.mark.parametrize("seed", [3, 4])
def test_folds_never_share_a_track(seed):
    rng = np.random.default_rng(seed)
    print("seed", seed)
    uid = rng.integers(0, 40, size=600)
    strata = np.array(["bike", "pedestrian", "car"])[uid % 3]
    folds = track_folds(uid, strata, n_folds=5, random_state=seed)
    assert len(folds) == 5
    seen = np.zeros(len(uid), dtype=int)
    for tr, te in folds:
        assert set(uid[tr]).isdisjoint(set(uid[te]))
        assert len(tr) + len(te) == len(uid)
        seen[te] += 1
    assert np.all(seen == 1)  # every row tested exactly once


def test_track_folds_refuses_too_few_tracks():
    with pytest.raises(ValueError, match="tracks"):
        track_folds(np.array([1, 1, 2, 2]), np.array(["a"] * 4), n_folds=5)


def test_unsupervised_labels_are_learned_inside_each_fold():
    ds = synthetic_dataset(seed=11)
    calls: list[set] = []

    def labeller(features):
        calls.append(set(features.index.tolist()))
        return nearest_prototype_labeller(features)

    settings = CVSettings(n_folds=5, random_state=0, shares=(0.0, 1.0), classifiers=("ld", "logitboost", "svm"),
                          n_jobs=1)
    res = run_cv(ds, config=TrackstampConfig(), settings=settings, labeller=labeller, weights=(0.5, 0.5))
    assert len(calls) == 5
    stamped = set(ds.tracks.loc[ds.tracks["has_stamp"], "track_uid"].tolist())
    for fold, got in zip(res.folds, calls, strict=True):
        train = set(fold.train_tracks.tolist())
        test = set(fold.test_tracks.tolist())
        assert got <= train and got.isdisjoint(test)  # training-fold tracks only
        assert got == train & stamped  # ... all the persistent ones with a stamp
    # the stand-in labels are right, so UL and TL training agree and accuracy is high
    assert res.mean_sd("clustering")[0] == pytest.approx(100.0)
    for key in ("svm_laser_UL", "logitboost_vision_UL", "combined_UL", "combined_general",
                "no_speed_combined_general"):
        mean, sd = res.mean_sd(key)
        assert mean > 90.0, key
        assert sd >= 0.0
    cm = res.confusion("combined_UL")
    assert cm.shape == (3, 3) and cm.sum() == sum(f.counts["test_persistent"] for f in res.folds)
    sup = res.fig8("supervised")
    assert len(sup) == 2 and sup[0][0] > 80.0 > sup[1][0]  # clean works; corrupted hurts


def test_accuracy_is_against_true_labels_not_the_unsupervised_ones():
    """A labeller that swaps two classes: the classifiers learn the swap, and their accuracy,
    measured against the true labels, collapses for those classes, while TL stays high."""
    ds = synthetic_dataset(seed=12)

    def swapped(features):
        lab = nearest_prototype_labeller(features)
        return np.where(lab == "bike", "car", np.where(lab == "car", "bike", lab)).astype(object)

    settings = CVSettings(n_folds=5, shares=(0.0,), classifiers=("ld",), n_jobs=1)
    res = run_cv(ds, config=TrackstampConfig(), settings=settings, labeller=swapped, weights=(0.5, 0.5))
    assert res.mean_sd("clustering")[0] < 50.0
    assert res.mean_sd("ld_laser_UL")[0] < 50.0
    assert res.mean_sd("ld_laser_TL")[0] > 90.0


def test_parallel_fold_parts_give_the_sequential_result_and_the_diagnostic_curve():
    """Folds split into Tables / Fig. 8 tasks on two workers: same figures as one process;
    the true-label retraining diagnostic equals the supervised model on clean data (share 0)."""
    ds = synthetic_dataset(seed=13)
    kw = dict(config=TrackstampConfig(), labeller=nearest_prototype_labeller, weights=(0.5, 0.5))
    one = run_cv(ds, settings=CVSettings(shares=(0.0, 1.0), classifiers=("ld",), n_jobs=1), **kw)
    two = run_cv(ds, settings=CVSettings(shares=(0.0, 1.0), classifiers=("ld",), n_jobs=2), **kw)
    for key in ("clustering", "ld_vision_UL", "combined_UL", "combined_general", "no_speed_combined_general"):
        assert one.mean_sd(key) == pytest.approx(two.mean_sd(key)), key
    for curve in ("supervised", "self_supervised", "retrained_true_labels_diagnostic"):
        assert np.allclose(one.fig8(curve), two.fig8(curve)), curve
    diag, sup = two.fig8("retrained_true_labels_diagnostic"), two.fig8("supervised")
    assert np.allclose(diag[0], sup[0])  # share 0: the same model on the same data
    assert diag[1][0] < diag[0][0]  # the corrupted features carry less


@pytest.mark.parametrize("vision_model", ["ld", "logitboost"])
def test_the_fusion_uses_the_configured_vision_model(vision_model):
    """With all the weight on vision, the combined figure on persistent samples is exactly the
    configured vision model's Table 2 figure (same rows, same posteriors)."""
    ds = synthetic_dataset(seed=14)
    cfg = TrackstampConfig()
    cfg = cfg.model_copy(update={"classifier": cfg.classifier.model_copy(update={"vision_model": vision_model})})
    settings = CVSettings(shares=(0.0,), classifiers=("ld", "logitboost"), n_jobs=1)
    res = run_cv(ds, config=cfg, settings=settings, labeller=nearest_prototype_labeller, weights=(0.0, 1.0))
    assert res.fusion_vision_model == vision_model
    for f in res.folds:
        assert f.accuracy["combined_UL"] == pytest.approx(f.accuracy[f"{vision_model}_vision_UL"])
    assert np.isfinite(res.mean_sd("fused_vision_UL_general")[0])
    assert np.isfinite(res.mean_sd("logitboost_vision_UL_general")[0])
    other = "ld" if vision_model == "logitboost" else "logitboost"
    assert res.other_fusion_models() == [other]
    for f in res.folds:  # the alternative fusion row is the other model's figure, same rows
        assert f.accuracy[f"combined_UL_with_{other}_vision"] == pytest.approx(f.accuracy[f"{other}_vision_UL"])
        assert f"combined_UL_with_{vision_model}_vision" not in f.accuracy
