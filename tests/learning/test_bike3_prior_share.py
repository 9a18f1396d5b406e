"""Anchored unsupervised labels with ``prior_share``: the design prior counts as a share of the
tracks clustered (at least ``prior_strength``), so labelling the same tracks twice over gives the
same posteriors, while a fixed ``prior_strength`` loosens the anchor as tracks are added."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from trackstamp.config import TrackstampConfig
from trackstamp.learning.profile import DesignProfile, learn_profile
from trackstamp.learning.unsupervised import label_tracks
from trackstamp.stamps.synthetic import synthetic_feature_table

A = np.array([[0.9, 0.1], [0.2, 0.8]])


@pytest.fixture(scope="module")
def profile() -> DesignProfile:
    """A profile as the shipped one is made: subset by leave-one-log-out transfer (two "logs")."""
    seed = 61
    print("design seed", seed)
    feats, labels = synthetic_feature_table({"bike": 10, "pedestrian": 15, "car": 15}, seed=seed, n_scans=30)
    return learn_profile(feats, labels, A, selection="transfer", groups=np.arange(len(labels)) % 2, n_jobs=1,
                         feature_names=("max_compact", "min_num_cells", "max_speed"))


@pytest.fixture(scope="module")
def held_out() -> pd.DataFrame:
    seed = 62
    print("held-out seed", seed)
    feats, _ = synthetic_feature_table({"bike": 12, "pedestrian": 30, "car": 30}, seed=seed, n_scans=30)
    return feats


def test_none_and_floor_are_prior_strength(profile, held_out) -> None:
    n = len(held_out)
    ref_lab, ref_post = label_tracks(held_out, profile, prior_strength=40.0)
    for share in (None, 0.0, 39.0 / n):  # share * n below the floor: prior_strength counts
        lab, post = label_tracks(held_out, profile, prior_strength=40.0, prior_share=share)
        np.testing.assert_array_equal(lab, ref_lab)
        np.testing.assert_allclose(post, ref_post)
    # above the floor the share sets the strength: the same as prior_strength = share * n
    lab, post = label_tracks(held_out, profile, prior_strength=1.0, prior_share=0.5)
    lab2, post2 = label_tracks(held_out, profile, prior_strength=0.5 * n)
    np.testing.assert_allclose(post, post2)


def test_share_keeps_the_anchor_when_tracks_are_added(profile, held_out) -> None:
    twice = pd.concat([held_out, held_out], ignore_index=True)
    n = len(held_out)
    _, post1 = label_tracks(held_out, profile, prior_strength=1.0, prior_share=0.5)
    _, post2 = label_tracks(twice, profile, prior_strength=1.0, prior_share=0.5)
    np.testing.assert_allclose(post2[:n], post1, atol=1e-6)
    np.testing.assert_allclose(post2[n:], post1, atol=1e-6)
    # a fixed strength weighs the same prior half as much against twice the tracks
    _, fix1 = label_tracks(held_out, profile, prior_strength=0.5 * n)
    _, fix2 = label_tracks(twice, profile, prior_strength=0.5 * n)
    assert np.abs(fix2[:n] - fix1).max() > 1e-3


def test_prior_share_checked_and_configured(profile, held_out) -> None:
    with pytest.raises(ValueError, match="prior_share"):
        label_tracks(held_out, profile, prior_share=-0.1)
    kw = TrackstampConfig().clustering.label_kwargs()
    assert kw["prior_share"] == TrackstampConfig().clustering.prior_share
    off = TrackstampConfig().clustering.model_copy(update={"prior_share": None}).label_kwargs()
    lab, _ = label_tracks(held_out, profile, **off)
    ref, _ = label_tracks(held_out, profile, prior_strength=off["prior_strength"])
    np.testing.assert_array_equal(lab, ref)
