"""pipeline/identity.py: the tracker's hand-overs applied to the written tables (each object once)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from trackstamp.pipeline.identity import merge_tracks, relabel_rows


def _tracks() -> pd.DataFrame:
    # object 3: pieces 3 (stamped, 40 scans), 9 (not persistent, no stamp), 12 (stamped, 90 scans)
    return pd.DataFrame({
        "track_id": np.array([3, 5, 9, 12], dtype=np.int64),
        "t_start_s": [1.0, 2.0, 10.0, 20.0], "t_end_s": [5.0, 30.0, 12.0, 40.0],
        "n_scans": np.array([40, 200, 10, 90], dtype=np.int64), "persistency": [0.9, 0.8, 0.3, 0.2],
        "persistent": [True, True, False, False], "max_speed_mps": [1.4, 9.0, 2.5, 1.5],
        "feat": [0.1, 0.5, np.nan, 0.7], "label_unsupervised": ["pedestrian", "car", None, "bike"],
    })


def test_pieces_become_one_row():
    out = merge_tracks(_tracks(), {9: 3, 12: 3}, ["feat", "label_unsupervised"])
    assert out["track_id"].tolist() == [3, 5]
    r = out.set_index("track_id").loc[3]
    assert (r.t_start_s, r.t_end_s, r.n_scans, r.max_speed_mps) == (1.0, 40.0, 140, 2.5)
    assert r.persistency == 0.2 and bool(r.persistent)  # the last piece's value; persistent when a piece is
    assert (r.feat, r.label_unsupervised) == (0.7, "bike")  # the longest stamped piece's stamp
    assert out.set_index("track_id").loc[5].tolist() == _tracks().set_index("track_id").loc[5].tolist()
    assert out.dtypes.to_dict() == _tracks().dtypes.to_dict()


def test_no_handover_no_change():
    t = _tracks()
    pd.testing.assert_frame_equal(merge_tracks(t, {}, ["feat"]), t)
    obs = pd.DataFrame({"t_s": [1.0, 2.0], "track_id": [3, 5]})
    pd.testing.assert_frame_equal(relabel_rows(obs, {}), obs)


def test_rows_relabelled_and_a_backfilled_duplicate_dropped():
    obs = pd.DataFrame({"t_s": [1.0, 1.0, 2.0, 2.0, 3.0], "track_id": [3, 5, 3, 12, 12],
                        "backfilled": [False, False, False, True, False]})
    out = relabel_rows(obs, {12: 3})
    assert out[["t_s", "track_id"]].values.tolist() == [[1.0, 3], [1.0, 5], [2.0, 3], [3.0, 3]]
    assert not out["backfilled"].any()  # the tracker's own row at t 2.0 stays
