"""Features a track cannot show (``hidden``): the anchored EM classifies such a row on its shown
columns and learns the class Gaussians from the other rows; the labeller's rules hide the along
extent of end-on tracks with few returns or no length in view, and the speed of short tracks."""

from __future__ import annotations

import numpy as np
import pytest

from tests.learning.profile_tracks import COVS, MEANS, _agm, _mixture, profile_tracks
from trackstamp.learning.clustering import AnchoredGaussianMixture
from trackstamp.learning.unsupervised import hidden_cells, label_tracks


def test_no_hidden_cell_is_the_plain_em_bit_for_bit() -> None:
    x, _ = _mixture()
    a = _agm().fit(x)
    b = _agm().fit(x, hidden=np.zeros(x.shape, dtype=bool))
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.covariances_, b.covariances_)
    np.testing.assert_array_equal(a.predict_proba(x), b.predict_proba(x, hidden=np.zeros(x.shape, dtype=bool)))


def test_hidden_cells_do_not_matter_and_their_rows_are_classified_on_the_marginal() -> None:
    x, _ = _mixture(seed=1)
    hid = np.zeros(x.shape, dtype=bool)
    hid[::3, 2] = True
    a = _agm().fit(x, hidden=hid)
    y = x.copy()
    y[hid] = 1e3  # whatever a hidden cell holds
    b = _agm().fit(y, hidden=hid)
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.predict_proba(x, hidden=hid), b.predict_proba(y, hidden=hid))
    # a hidden row's responsibilities: the fitted mixture's marginal over columns 0 and 1
    from scipy.stats import multivariate_normal
    dens = np.array([a.weights_[c] * multivariate_normal(a.means_[c, :2], a.covariances_[c, :2, :2]).pdf(x[0, :2])
                     for c in range(3)])
    np.testing.assert_allclose(a.predict_proba(x, hidden=hid)[0], dens / dens.sum(), rtol=1e-9)


def test_rows_hiding_a_cell_stay_out_of_the_class_gaussians() -> None:
    # outliers in the shown columns, hidden elsewhere: they are labelled but move no class mean
    x, _ = _mixture(n=300, seed=6)
    out = np.random.default_rng(7).normal(loc=[8.0, 8.0, 0.0], scale=0.3, size=(60, 3))
    xx = np.vstack([x, out])
    hid = np.zeros(xx.shape, dtype=bool)
    hid[300:, 2] = True
    a = _agm().fit(xx, hidden=hid)
    b = _agm().fit(xx)
    assert np.abs(a.means_[:, :2]).max() < 3.6  # near the classes (0 or 3)
    assert np.abs(b.means_[:, :2]).max() > 4.0  # the plain EM is pulled towards them


def test_hiding_corrupted_cells_recovers_the_classes() -> None:
    # a third of the rows show a value of another class in column 2 (an extent the view cannot show)
    x, y = _mixture(n=600, seed=2)
    rng = np.random.default_rng(3)
    bad = rng.random(x.shape[0]) < 0.33
    x[bad, 2] = MEANS[(y[bad] + 1) % 3, 2] + rng.normal(scale=0.3, size=bad.sum())
    hid = np.zeros(x.shape, dtype=bool)
    hid[bad, 2] = True
    plain = _agm().fit(x).predict(x)
    masked = _agm().fit(x, hidden=hid).predict(x, hidden=hid)
    assert np.mean(masked[bad] == y[bad]) > np.mean(plain[bad] == y[bad]) + 0.2
    assert np.mean(masked == y) > 0.95


def test_bad_masks_raise() -> None:
    x, _ = _mixture(n=30)
    gm = AnchoredGaussianMixture(MEANS, COVS, covariates=(2,))
    with pytest.raises(ValueError, match="hidden"):
        gm.fit(x, hidden=np.zeros((30, 2), dtype=bool))
    hid = np.zeros(x.shape, dtype=bool)
    hid[0, 2] = True
    with pytest.raises(ValueError, match="covariate"):
        gm.fit(x, hidden=hid)
    hid = np.zeros(x.shape, dtype=bool)
    hid[0, :2] = True
    with pytest.raises(ValueError, match="all of a row"):
        gm.fit(x, hidden=hid)


# -- the labeller's rules, on tracks drawn from the shipped profile's class Gaussians --------------
@pytest.fixture(scope="module")
def tracks():
    return profile_tracks(7)


def test_far_end_on_bikes_with_a_walkers_length_are_found_when_their_length_is_hidden(tracks) -> None:
    prof, f, truth = tracks
    f = f.copy()
    bikes = np.flatnonzero(truth == "bike")[:15]  # seen end-on, one return a scan: a walker's length
    f.loc[bikes, "along_extent"] = 0.2
    f["median_returns"] = np.where(np.isin(np.arange(len(f)), bikes), 1.0, 6.0)
    f["end_on_cos"] = 0.99
    f["span_s"] = 5.0
    plain, _ = label_tracks(f, prof, prior_share=0.45)
    hidden, _ = label_tracks(f, prof, prior_share=0.45, hide_along_max_returns=2.5)
    assert np.mean(hidden[bikes] == "bike") >= np.mean(plain[bikes] == "bike") + 0.3
    rest = np.setdiff1d(np.arange(len(f)), bikes)
    assert np.mean(hidden[rest] == truth[rest]) >= np.mean(plain[rest] == truth[rest]) - 0.01


def test_rules_hide_only_what_they_name(tracks) -> None:
    prof, f, _ = tracks
    f = f.iloc[:6].copy()
    f["median_returns"] = [1.0, 1.0, 3.0, 1.0, 1.0, 8.0]
    f["end_on_cos"] = [0.99, 0.5, 0.99, np.nan, 0.95, 0.99]
    f["span_s"] = [5.0, 5.0, 0.4, 5.0, 0.9, 5.0]
    h = hidden_cells(f, prof, hide_along_max_returns=2.5, hide_along_min_cos=0.9, hide_speed_max_span_s=1.0)
    j_al, j_sp = prof.feature_subset.index("along_extent"), prof.feature_subset.index("max_speed")
    assert h[:, j_al].tolist() == [True, False, False, False, True, False]
    assert h[:, j_sp].tolist() == [False, False, True, False, True, False]
    assert not h[:, list(prof.covariate_indices)].any()
    assert not hidden_cells(f, prof).any()  # rules off


def test_without_view_columns_the_labels_are_unchanged(tracks) -> None:
    prof, f, _ = tracks
    a, pa = label_tracks(f, prof, prior_share=0.45)
    b, pb = label_tracks(f, prof, prior_share=0.45, hide_along_max_returns=2.5, hide_speed_max_span_s=1.0)
    assert (a == b).all()
    np.testing.assert_array_equal(pa, pb)


def test_config_passes_the_rules_to_the_labeller(tracks) -> None:
    from trackstamp.config import TrackstampConfig

    prof, f, _ = tracks
    kw = TrackstampConfig().clustering.label_kwargs()
    assert {"hide_along_max_returns", "hide_along_min_cos", "hide_along_max_m", "hide_speed_max_span_s"} <= set(kw)
    f = f.assign(median_returns=1.0, end_on_cos=0.99, span_s=5.0)
    on, _ = label_tracks(f, prof, **kw)
    off_kw = {**kw, "hide_along_max_returns": None, "hide_along_max_m": None, "hide_speed_max_span_s": None}
    off, _ = label_tracks(f, prof, **off_kw)
    if kw["hide_along_max_returns"] is not None:
        assert (on != off).any()  # every track end-on with one return: the along extent is out
