"""Fig. 8's retraining on every camera frame (session 20, FIG10): the set keeps the ROIs between the
samples (``dataset.ExtraRois``), the samples stay those of a stream sampling every 0.5 s, and only the
retrainings read the extra rows, of the training fold's persistent tracks."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests.experiments.synthetic_set import nearest_prototype_labeller, synthetic_dataset
from trackstamp.config import TrackstampConfig
from trackstamp.experiments import cv
from trackstamp.experiments.dataset import EXTRA_COLUMNS, ExtraRois, sampled_rows


def test_sampled_rows_replays_the_front_ends_interval_rule():
    # 5 Hz frames, 0.5 s: every third frame; a gap restarts the count at the next frame seen
    t = np.round(np.arange(12) * 0.2, 6)
    uid = np.zeros(12, dtype=np.int64)
    assert np.flatnonzero(sampled_rows(uid, t, 0.5)).tolist() == [0, 3, 6, 9]
    t2 = np.array([0.0, 0.2, 0.4, 1.2, 1.4, 1.6, 1.8])
    u = np.r_[uid, np.ones(7, dtype=np.int64)]
    tt = np.r_[t, t2]
    perm = np.random.default_rng(0).permutation(len(tt))  # row order does not matter
    keep = sampled_rows(u[perm], tt[perm], 0.5)
    assert sorted(tt[perm][keep & (u[perm] == 1)].tolist()) == [0.0, 1.2, 1.8]
    assert keep.sum() == 4 + 3
    assert sampled_rows(uid, t, 0.0).all()


@pytest.fixture(scope="module")
def every_frame_parts(tmp_path_factory):
    """One short campus log streamed both ways (the samples' path at 0.5 s, and every frame then split)."""
    from trackstamp.experiments.dataset import DatasetSpec, _simulate_and_stream
    from trackstamp.learning.profile import load_default_profile

    work = tmp_path_factory.mktemp("fig10")
    cfg = TrackstampConfig()
    prof = load_default_profile()
    kw = dict(seeds=(3205,), duration_s=24.0, camera_width_px=320, camera_height_px=256)
    old = _simulate_and_stream(0, 3205, DatasetSpec(**kw, fig8_every_frame=False), work, cfg, prof, render_workers=0)
    new = _simulate_and_stream(0, 3205, DatasetSpec(**kw, fig8_every_frame=True), work, cfg, prof, render_workers=0)
    return old, new


def test_every_frame_stream_keeps_the_samples_bit_for_bit(every_frame_parts):
    """The exactness check of the split: rows, truth, ROIs (clean and corrupted) and boxes equal
    bit for bit to a stream sampling every 0.5 s; the laser features within 1e-9 (one feature's
    sums run in another order); the extra rows are the other camera frames of the same tracks."""
    old, new = every_frame_parts
    assert len(old.samples) > 50 and old.samples["has_roi"].sum() > 20
    pd.testing.assert_frame_equal(old.samples, new.samples)
    pd.testing.assert_frame_equal(old.tracks, new.tracks)
    assert np.allclose(old.X_laser, new.X_laser, rtol=0, atol=1e-9, equal_nan=True)
    assert len(old.rois) == len(new.rois) and all(np.array_equal(a, b) for a, b in zip(old.rois, new.rois, strict=True))
    assert all(np.array_equal(a, b) for a, b in zip(old.rois_corrupt, new.rois_corrupt, strict=True))
    np.testing.assert_array_equal(old.roi_boxes, new.roi_boxes)
    es = new.extra_samples
    assert old.extra_samples is None and list(es.columns) == list(EXTRA_COLUMNS)
    assert len(es) == len(new.extra_rois) == len(new.extra_rois_corrupt) == len(new.extra_boxes) > len(new.rois) // 2
    key = set(zip(new.samples["track_uid"], new.samples["t_s"], strict=True))
    assert not key & set(zip(es["track_uid"], es["t_s"], strict=True))
    assert set(es["track_uid"]) <= set(new.samples["track_uid"])


def _with_extra(seed: int, flip: bool):
    """The synthetic set with a copy of every sample ROI as an 'extra' frame (its features nudged);
    ``flip``: the extra rows of every track carry the wrong class's features, to see them used."""
    ds = synthetic_dataset(seed=seed)
    s = ds.samples
    r = s["has_roi"].to_numpy()
    rng = np.random.default_rng(seed)
    es = s.loc[r, list(EXTRA_COLUMNS)].reset_index(drop=True)
    es["t_s"] = es["t_s"] + 0.2
    Xe = ds.X_vision[r] + rng.normal(scale=0.3, size=(int(r.sum()), ds.X_vision.shape[1])).astype(np.float32)
    if flip:
        Xe = -Xe
    ds.extra = ExtraRois(es, Xe, Xe + rng.normal(scale=3.0, size=Xe.shape).astype(np.float32))
    return ds


def _run(ds, every: bool):
    settings = cv.CVSettings(shares=(0.0, 1.0), classifiers=("ld",), n_jobs=1, fig8_every_frame=every)
    cfg = TrackstampConfig().updated({"classifier": {"vision_model": "logitboost"}})
    return cv.run_cv(ds, config=cfg, settings=settings, labeller=nearest_prototype_labeller, weights=(0.5, 0.5))


def test_extra_rows_only_in_the_retrainings_and_only_of_training_tracks():
    plain = _run(synthetic_dataset(seed=31), True)
    off = _run(_with_extra(31, flip=True), False)
    on = _run(_with_extra(31, flip=True), True)
    # switched off, a set with extra rows gives the figures of a set without them
    for k in ("self_supervised", "supervised", "retrained_true_labels_diagnostic"):
        assert off.fig8(k) == plain.fig8(k)
    assert off.folds[0].accuracy == plain.folds[0].accuracy
    # on: the tables and the supervised curve do not move, the retrainings learn the flipped rows
    assert on.folds[0].accuracy == plain.folds[0].accuracy
    assert on.fig8("supervised") == plain.fig8("supervised")
    assert on.fig8("self_supervised")[0][0] < plain.fig8("self_supervised")[0][0] - 3.0
    assert on.fig8("retrained_true_labels_diagnostic")[0][0] < plain.fig8("retrained_true_labels_diagnostic")[0][0]
    for f in on.folds:
        assert 0 < f.counts["fig8_train_ul_extra"] < f.counts["fig8_train_ul"]


def test_fig8_extra_rows_are_the_training_folds_persistent_tracks():
    ds = _with_extra(32, flip=False)
    s = ds.samples
    tr = np.flatnonzero(s["track_uid"].to_numpy() % 3 != 0)
    te = np.flatnonzero(s["track_uid"].to_numpy() % 3 == 0)
    ctx = cv._fold_context(0, tr, te, s, ds.stamp_features, ds.tracks.set_index("track_uid")["gt_label"],
                           nearest_prototype_labeller)
    m_ul, ul, m_tl, gt, order = cv._fig8_extra_rows(ctx, ds.extra, cv.CVSettings())
    uid = ds.extra.samples["track_uid"].to_numpy()
    stamped = ds.extra.samples["has_stamp"].to_numpy()
    assert m_ul.any() and np.all(uid[m_ul] % 3 != 0) and stamped[m_ul].all()
    assert not (m_ul & (uid % 3 == 0)).any() and not (m_ul & ~stamped).any()
    lab = ctx.ul_tracks
    assert all(ul[i] == lab[uid[i]] for i in np.flatnonzero(m_ul))
    assert np.array_equal(np.sort(order), np.arange(len(uid)))
    assert cv._fig8_extra_rows(ctx, ds.extra, cv.CVSettings(fig8_every_frame=False)) is None
