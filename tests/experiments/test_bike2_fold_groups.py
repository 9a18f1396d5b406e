"""CV folds by ground-truth object (experiments.cv.fold_groups): the tracks of one object (the
tracker lost it and started again) must land in one fold, so no fold tests on an object it trained on."""

import numpy as np
import pandas as pd
import pytest

from trackstamp.experiments.cv import fold_groups, track_folds


def _tables(seed: int = 0):
    rng = np.random.default_rng(seed)
    rows, tracks = [], []
    for lg in (0, 1):
        for t in range(60):
            uid = lg * 1_000_000 + t
            obj = None if t % 10 == 9 else str(t // 3)  # three tracks per object; some on no object
            label = ("bike", "pedestrian", "car")[(t // 3) % 3]
            tracks.append((uid, lg, obj, label))
            rows += [(lg, uid, label)] * int(rng.integers(2, 8))
    s = pd.DataFrame(rows, columns=["log", "track_uid", "track_gt_label"])
    tr = pd.DataFrame(tracks, columns=["track_uid", "log", "gt_object_id", "gt_label"])
    tr["gt_object_id"] = tr["gt_object_id"].astype(object).where(tr["gt_object_id"].notna(), None)
    return s, tr


def test_object_folds_keep_each_object_on_one_side():
    s, tr = _tables()
    g = fold_groups(s, tr, "object")
    folds = track_folds(g, s["track_gt_label"].to_numpy(), 5, random_state=0)
    obj = tr.set_index("track_uid")["gt_object_id"].reindex(s["track_uid"]).to_numpy(dtype=object)
    key = np.array([f"{lg}/{o}" for lg, o in zip(s["log"], obj, strict=True)], dtype=object)
    on_obj = np.array([o is not None for o in obj])
    for tr_rows, te_rows in folds:
        assert not set(key[tr_rows][on_obj[tr_rows]]) & set(key[te_rows][on_obj[te_rows]])
    # the same object id in another log is another object; a track on no object is its own group
    assert g[s["track_uid"].to_numpy() == 0][0] != g[s["track_uid"].to_numpy() == 1_000_000][0]
    lone = s["track_uid"].to_numpy() == 9
    assert len(set(g[lone])) == 1 and not (g[~lone] == g[lone][0]).any()


def test_track_folds_split_objects_that_object_folds_keep():
    s, tr = _tables()
    strata = s["track_gt_label"].to_numpy()
    by_track = track_folds(fold_groups(s, tr, "track"), strata, 5, random_state=0)
    np.testing.assert_array_equal(fold_groups(s, tr, "track"), s["track_uid"].to_numpy())
    obj = tr.set_index("track_uid")["gt_object_id"].reindex(s["track_uid"]).to_numpy(dtype=object)
    key = np.array([f"{lg}/{o}" for lg, o in zip(s["log"], obj, strict=True)], dtype=object)
    split = sum(len(set(key[a]) & set(key[b]) - {f"{lg}/None" for lg in (0, 1)}) for a, b in by_track)
    assert split > 0  # by track, some object's tracks sit on both sides of a fold


def test_bad_grouping_and_old_cache():
    s, tr = _tables()
    with pytest.raises(ValueError, match="by must be"):
        fold_groups(s, tr, "log")
    with pytest.raises(ValueError, match="gt_object_id"):
        fold_groups(s, tr.drop(columns="gt_object_id"), "object")
