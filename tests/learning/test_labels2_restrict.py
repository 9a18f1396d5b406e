"""``restrict_profile`` (issue 5, session 14): a profile re-made for another labelling subset from
its own ``design_class_stats``. Re-made for its own subset it labels a new log exactly as the
profile ``learn_profile`` made (the anchored EM does not see the small scaler change); re-made for a
subset with the speed, its prototypes and covariances are the design classes' statistics of that
subset, and a new log whose bikes are seen end-on is labelled better with the speed than without;
the shipped profile is such a restriction (with max_speed) and is a fixed point of it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from trackstamp.learning.profile import learn_profile, load_default_profile, restrict_profile
from trackstamp.learning.selection import log_columns
from trackstamp.learning.unsupervised import label_tracks

A = np.array([[0.99, 0.01], [0.02, 0.98]])
LOGF = ("max_speed", "across_extent", "along_extent", "median_range")
#: per class, (mean, sd) of: max speed (m/s), across, along (m) at 10 m; extents shrink with range
CLASSES = {"bike": ((4.5, 0.9), (0.22, 0.04), (1.3, 0.2)),
           "pedestrian": ((1.4, 0.3), (0.35, 0.06), (0.30, 0.06)),
           "car": ((6.0, 2.0), (1.7, 0.2), (3.5, 0.6))}


def _log(counts: dict[str, int], seed: int, end_on_bikes: float = 0.0) -> tuple[pd.DataFrame, np.ndarray]:
    rng = np.random.default_rng(seed)
    rows, y = [], []
    for c, n in counts.items():
        (sm, ss), (am, asd), (lm, lsd) = CLASSES[c]
        r = rng.uniform(4.0, 35.0, n)
        shrink = 1.2 - r / 50.0
        along = rng.normal(lm, lsd, n)
        if c == "bike":
            end_on = np.arange(n) < end_on_bikes * n
            along = np.where(end_on, rng.normal(0.30, 0.06, n), along)
        rows.append(pd.DataFrame({"max_asp_ratio": rng.uniform(0.1, 0.9, n),
                                  "max_speed": np.maximum(rng.normal(sm, ss, n), 0.05),
                                  "across_extent": np.maximum(rng.normal(am, asd, n) * shrink, 0.02),
                                  "along_extent": np.maximum(along * shrink, 0.02), "median_range": r}))
        y += [c] * n
    return pd.concat(rows, ignore_index=True), np.array(y, dtype=object)


@pytest.fixture(scope="module")
def design():
    parts = [_log({"bike": 20, "pedestrian": 70, "car": 60}, seed) for seed in (1, 2, 3)]
    # and persistent tracks on no moving object (clutter: static, small): unlabelled
    rng = np.random.default_rng(9)
    clutter = pd.DataFrame({"max_asp_ratio": rng.uniform(0.2, 1.0, 30), "max_speed": rng.uniform(0.0, 0.3, 30),
                            "across_extent": rng.uniform(0.05, 0.5, 30), "along_extent": rng.uniform(0.05, 0.5, 30),
                            "median_range": rng.uniform(4.0, 35.0, 30)})
    parts = [(pd.concat([p[0], clutter.iloc[10 * i:10 * i + 10]], ignore_index=True),
              np.concatenate([p[1], np.full(10, None, dtype=object)])) for i, p in enumerate(parts)]
    f = pd.concat([p[0] for p in parts], ignore_index=True)
    y = np.concatenate([p[1] for p in parts])
    g = np.concatenate([np.full(len(p[1]), i) for i, p in enumerate(parts)])
    kw = dict(selection="transfer", groups=g, log_features=LOGF, subset_rule="balanced_one_se", n_jobs=1,
              feature_names=("max_asp_ratio", "max_speed", "across_extent", "along_extent", "median_range"))
    no_speed = learn_profile(f, y, A, forced_features=("across_extent", "along_extent", "max_asp_ratio"), **kw)
    return f, y, g, kw, no_speed


def test_restricted_to_its_own_subset_it_labels_as_the_learned_profile(design) -> None:
    f, y, _, kw, prof = design
    same = restrict_profile(prof, prof.feature_subset)
    assert same.feature_subset == prof.feature_subset and same.log_features == prof.log_features
    assert same.covariate_features == ("median_range",) and same.transition_matrix == prof.transition_matrix
    # the scaler of the labelled tracks, but for the classes' ddof-1 covariances
    assert np.allclose(same.scaler_mean, prof.scaler_mean) and np.allclose(same.scaler_scale, prof.scaler_scale, rtol=0.01)
    assert not np.allclose(same.scaler_scale, prof.scaler_scale, rtol=1e-6)
    new_f, _ = _log({"bike": 30, "pedestrian": 120, "car": 100}, seed=41, end_on_bikes=0.3)
    a, pa = label_tracks(new_f, prof, prior_share=0.45)
    b, pb = label_tracks(new_f, same, prior_share=0.45)
    assert np.array_equal(a, b)  # ... the same labels
    assert np.abs(pa - pb).max() < 0.02


def test_restricted_prototypes_and_covariances_are_the_design_classes_statistics(design) -> None:
    f, y, _, _, prof = design
    sub = ("max_speed", "across_extent", "along_extent")
    r = restrict_profile(prof, sub, note="test")
    assert r.feature_subset == sub + ("median_range",) and set(r.log_features) == set(r.feature_subset)
    assert r.selection["restricted_from"] == list(prof.feature_subset) and r.selection["note"] == "test"
    lab = np.isin(y, r.labels)
    f, y = f[lab], y[lab]
    x = log_columns(f.loc[:, list(r.feature_subset)].to_numpy(dtype=float), r.feature_subset, r.log_features)
    z = (x - np.array(r.scaler_mean)) / np.array(r.scaler_scale)
    w = np.array([np.mean(y == c) for c in r.labels])
    for c in r.labels:
        m = y == c
        assert np.allclose(r.prototypes[c], z[m].mean(axis=0))
        assert np.allclose(np.array(r.class_covariances[c]), np.cov(z[m].T) + 1e-3 * np.eye(4))
    # the scaler standardises the class-share mixture of the labelled design tracks (class
    # covariances with ddof 1: the spread is 1 up to (n - 1) / n within classes)
    assert np.allclose(w @ r.prototype_matrix(), 0.0, atol=1e-9) and np.allclose(z.mean(axis=0), 0.0, atol=1e-9)
    assert np.allclose(z.std(axis=0), 1.0, atol=0.01)


def test_the_speed_restriction_finds_end_on_bikes_the_speed_free_profile_calls_walkers(design) -> None:
    _, _, _, _, prof = design
    assert "max_speed" not in prof.feature_subset
    fast = restrict_profile(prof, ("max_speed", "across_extent", "along_extent"))
    new_f, new_y = _log({"bike": 40, "pedestrian": 150, "car": 110}, seed=77, end_on_bikes=0.5)
    end_on = np.zeros(len(new_y), dtype=bool)
    end_on[:20] = True
    res = {}
    for name, p in (("plain", prof), ("fast", fast)):
        lab, _ = label_tracks(new_f, p, prior_share=0.45)
        res[name] = (np.mean(lab[end_on] == "bike"), np.mean(lab == new_y))
    assert res["plain"][0] < 0.2 and res["fast"][0] > 0.7
    assert res["fast"][1] > res["plain"][1] + 0.03


def test_bad_subsets_and_profiles_without_statistics(design) -> None:
    _, _, _, _, prof = design
    with pytest.raises(ValueError, match="restrict_profile"):
        restrict_profile(prof, ())
    with pytest.raises(ValueError, match="restrict_profile"):
        restrict_profile(prof, ("median_range",))  # only the covariate
    with pytest.raises(ValueError, match="restrict_profile"):
        restrict_profile(prof, ("max_speed", "wheel_count"))
    with pytest.raises(KeyError, match="design_class_stats"):
        restrict_profile(prof.with_updates(design_class_stats={}), ("max_speed",))


def test_the_shipped_profile_labels_with_the_speed_and_is_its_own_restriction() -> None:
    shipped = load_default_profile()
    assert shipped.feature_subset == ("max_speed", "across_extent", "along_extent", "median_range")
    assert shipped.covariate_features == ("median_range",)
    again = restrict_profile(shipped, shipped.feature_subset)
    assert np.allclose(again.scaler_mean, shipped.scaler_mean) and np.allclose(again.scaler_scale, shipped.scaler_scale)
    assert np.allclose(again.prototype_matrix(), shipped.prototype_matrix())
    assert np.allclose(again.covariance_array(), shipped.covariance_array())
