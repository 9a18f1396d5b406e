"""Censored cells (``censored``): an extent of a track seen only in part is a lower bound. The
anchored EM scores such a cell by the class's conditional survival P(x' >= x | shown columns) and
learns the class Gaussians from the other rows; the labeller censors both extents of tracks whose
segments' edges are mostly occluded (``occluded_frac``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from tests.learning.profile_tracks import COVS, MEANS, _agm, _mixture, profile_tracks
from trackstamp.learning.clustering import AnchoredGaussianMixture
from trackstamp.learning.unsupervised import censored_cells, label_tracks


def test_no_censored_cell_is_the_em_without_censoring_bit_for_bit() -> None:
    x, _ = _mixture(seed=11)
    hid = np.zeros(x.shape, dtype=bool)
    hid[::4, 1] = True
    none = np.zeros(x.shape, dtype=bool)
    for h in (None, hid):
        a = _agm().fit(x, hidden=h)
        b = _agm().fit(x, hidden=h, censored=none)
        np.testing.assert_array_equal(a.means_, b.means_)
        np.testing.assert_array_equal(a.covariances_, b.covariances_)
        np.testing.assert_array_equal(a.weights_, b.weights_)
        np.testing.assert_array_equal(a.predict_proba(x, hidden=h), b.predict_proba(x, hidden=h, censored=none))


def test_a_censored_cell_scores_the_conditional_survival() -> None:
    x, _ = _mixture(seed=12)
    gm = _agm(covariates=(0,)).fit(x)
    cen = np.zeros(x.shape, dtype=bool)
    cen[0, 2] = True
    p = gm.predict_proba(x[:1], censored=cen[:1])[0]
    # by hand: N(x_01 | x_00) * P(x'_02 >= x_02 | x_00, x_01), each class's conditionals
    dens = []
    for c in range(3):
        m, s = gm.means_[c], gm.covariances_[c]
        mu1 = m[1] + s[1, 0] / s[0, 0] * (x[0, 0] - m[0])
        v1 = s[1, 1] - s[1, 0] ** 2 / s[0, 0]
        vis = [0, 1]
        w = np.linalg.solve(s[np.ix_(vis, vis)], s[vis, 2])
        mu2 = m[2] + (x[0, vis] - m[vis]) @ w
        v2 = s[2, 2] - s[vis, 2] @ w
        dens.append(gm.weights_[c] * norm(mu1, np.sqrt(v1)).pdf(x[0, 1]) * norm(mu2, np.sqrt(v2)).sf(x[0, 2]))
    dens = np.array(dens)
    np.testing.assert_allclose(p, dens / dens.sum(), rtol=1e-9)


def test_a_small_censored_extent_no_longer_votes_against_the_large_class() -> None:
    # class 1 is large in column 2 (3), class 2 small (-3): a cut-off value of -3 shown votes for
    # class 2; censored (the object is at least that large) it says nothing against class 1
    x, _ = _mixture(seed=13)
    gm = _agm().fit(x)
    row = np.array([[1.5, 1.5, -3.0]])
    cen = np.array([[False, False, True]])
    shown = gm.predict_proba(row)[0]
    censored = gm.predict_proba(row, censored=cen)[0]
    assert shown[2] > 0.9
    assert censored[1] > shown[1] + 0.4


def test_censoring_cut_off_extents_recovers_the_classes() -> None:
    # a third of class 1's rows show a column-2 value cut short by an occluder (uniform below its
    # true value): taken as shown they look like class 0 or 2, taken as lower bounds they do not
    x, y = _mixture(n=900, seed=14)
    rng = np.random.default_rng(15)
    cut = (y == 1) & (rng.random(y.size) < 0.33)
    x[cut, 2] = x[cut, 2] - rng.uniform(2.0, 6.0, size=cut.sum())
    cen = np.zeros(x.shape, dtype=bool)
    cen[cut, 2] = True
    occl = np.zeros(x.shape, dtype=bool)
    occl[(rng.random(y.size) < 0.1) & ~cut, 2] = True  # some whole rows marked too: harmless
    cen |= occl
    plain = _agm().fit(x).predict(x)
    masked = _agm().fit(x, censored=cen).predict(x, censored=cen)
    assert np.mean(masked[cut] == 1) > np.mean(plain[cut] == 1) + 0.2
    assert np.mean(masked == y) > 0.95


def test_bad_censored_masks_raise() -> None:
    x, _ = _mixture(n=30)
    gm = AnchoredGaussianMixture(MEANS, COVS, covariates=(2,))
    with pytest.raises(ValueError, match="censored"):
        gm.fit(x, censored=np.zeros((30, 2), dtype=bool))
    cen = np.zeros(x.shape, dtype=bool)
    cen[0, 2] = True
    with pytest.raises(ValueError, match="covariate"):
        gm.fit(x, censored=cen)


def test_a_cell_both_hidden_and_censored_is_hidden() -> None:
    x, _ = _mixture(seed=16)
    hid = np.zeros(x.shape, dtype=bool)
    hid[::5, 2] = True
    gm = _agm().fit(x, hidden=hid)
    np.testing.assert_array_equal(gm.predict_proba(x, hidden=hid), gm.predict_proba(x, hidden=hid, censored=hid))


# -- the labeller's rule, on tracks drawn from the shipped profile's class Gaussians --------------
@pytest.fixture(scope="module")
def tracks():
    return profile_tracks(17)


def test_cars_seen_in_part_are_found_when_their_extents_are_censored(tracks) -> None:
    prof, f, truth = tracks
    f = f.copy()
    cars = np.flatnonzero(truth == "car")[:40]  # behind a parked car: 0.3 m of the rear in view
    f.loc[cars, "across_extent"] = 0.3
    f.loc[cars, "along_extent"] = 0.2
    f["occluded_frac"] = np.where(np.isin(np.arange(len(f)), cars), 1.0, 0.1)
    plain, _ = label_tracks(f, prof, prior_share=0.45)
    cens, _ = label_tracks(f, prof, prior_share=0.45, censor_extents_min_occluded=0.9)
    assert np.mean(cens[cars] == "car") >= np.mean(plain[cars] == "car") + 0.3
    rest = np.setdiff1d(np.arange(len(f)), cars)
    assert np.mean(cens[rest] == truth[rest]) >= np.mean(plain[rest] == truth[rest]) - 0.01


def test_the_rule_censors_only_the_extents_of_occluded_tracks(tracks) -> None:
    prof, f, _ = tracks
    f = f.iloc[:5].copy()
    f["occluded_frac"] = [1.0, 0.95, 0.5, np.nan, 0.9]
    c = censored_cells(f, prof, censor_extents_min_occluded=0.9)
    j_ac, j_al = prof.feature_subset.index("across_extent"), prof.feature_subset.index("along_extent")
    for j in (j_ac, j_al):
        assert c[:, j].tolist() == [True, True, False, False, True]
    others = [j for j in range(len(prof.feature_subset)) if j not in (j_ac, j_al)]
    assert not c[:, others].any()  # never the speed, never the covariate
    assert not censored_cells(f, prof).any()  # rule off
    assert not censored_cells(f.drop(columns="occluded_frac"), prof, censor_extents_min_occluded=0.9).any()


def test_without_occlusion_flags_the_labels_are_unchanged(tracks) -> None:
    from trackstamp.config import TrackstampConfig

    prof, f, _ = tracks
    kw = TrackstampConfig().clustering.label_kwargs()
    assert "censor_extents_min_occluded" in kw
    a, pa = label_tracks(f, prof, **{**kw, "censor_extents_min_occluded": None})
    b, pb = label_tracks(f.assign(occluded_frac=np.nan), prof, **kw)  # a front end without the flags
    assert (a == b).all()
    np.testing.assert_array_equal(pa, pb)
