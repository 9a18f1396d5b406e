"""One object, one id in the written tables: the tracker's hand-overs applied to its pieces.

The tracker decides, as it streams, that a new track continues an ended persistent one
(``tracking/handover.py``, ``Tracker.handovers``: piece id -> the id of the object's first
piece). Everything upstream of the tables (stamps, unsupervised labels, training samples) stays
per piece: a stamp is built when its piece ends, and the pieces' samples trained the classifiers
as they came. This module only writes each object once:

- ``tracks``: one row per id: ``t_start_s`` of the first piece, ``t_end_s`` of the last,
  ``n_scans`` summed, ``max_speed_mps`` the largest, ``persistency`` the last piece's,
  ``persistent`` when a piece is; the stamp features and ``label_unsupervised`` of the longest
  piece that has a stamp (one aligned stamp per row, the best-seen one);
- ``observations`` and ``samples``: the pieces' rows under the id (a backfilled row at a stamp the
  id already has is dropped: the tracker's own row stays); a sample's ``persistent`` is its id's.

The track's ``p_*`` and ``label`` are then combined over all the id's samples
(``pipeline.run.finish_tables``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

_SUMMED = ("n_scans",)
_FIRST = ("t_start_s",)
_MAX = ("t_end_s", "max_speed_mps")
_LAST = ("persistency",)
_ANY = ("persistent",)


def continued_ids(track_ids: np.ndarray, continued: dict[int, int]) -> np.ndarray:
    """(n,) each id's object id: the id it continues, else itself."""
    if not continued:
        return np.asarray(track_ids, dtype=np.int64)
    return np.array([continued.get(int(t), int(t)) for t in np.asarray(track_ids).tolist()], dtype=np.int64)


def merge_tracks(tracks: pd.DataFrame, continued: dict[int, int], stamp_columns: list[str]) -> pd.DataFrame:
    """``tracks`` (one row per piece) with each object's pieces in one row (module docstring);
    ``stamp_columns``: the columns that come from a stamp (taken from one piece together)."""
    if not continued or not len(tracks):
        return tracks
    root = continued_ids(tracks["track_id"].to_numpy(), continued)
    multi = pd.Series(root).duplicated(keep=False).to_numpy()
    if not multi.any():
        return tracks.assign(track_id=root)
    single = tracks[~multi].assign(track_id=root[~multi])
    pieces = tracks[multi].assign(track_id=root[multi]).sort_values(["track_id", "t_start_s"], kind="stable")
    g = pieces.groupby("track_id", sort=True)
    out = g.nth(0).set_index("track_id")  # the first piece's columns, then the merged ones
    for col in _SUMMED:
        out[col] = g[col].sum()
    for col in _FIRST:
        out[col] = g[col].min()
    for col in _MAX:
        out[col] = g[col].max()
    last = g.nth(-1).set_index("track_id")
    for col in _LAST:
        out[col] = last[col]
    for col in _ANY:
        out[col] = g[col].any()
    cols = [c for c in stamp_columns if c in pieces.columns]
    if cols:
        has = pieces[cols].notna().any(axis=1).to_numpy()
        if has.any():
            best = pieces[has].sort_values(["track_id", "n_scans"], ascending=[True, False], kind="stable")
            best = best.drop_duplicates("track_id").set_index("track_id")
            out.loc[:, cols] = best[cols].reindex(out.index)
    merged = out.reset_index()[tracks.columns]
    both = pd.concat([single, merged], ignore_index=True)
    return both.sort_values("track_id", kind="stable", ignore_index=True).astype(tracks.dtypes.to_dict())


def relabel_rows(rows: pd.DataFrame, continued: dict[int, int]) -> pd.DataFrame:
    """``rows`` (observations, in time order) under their objects' ids; a second row of one id at
    one stamp (a backfilled one, after the tracker's own) is dropped."""
    if not continued or not len(rows):
        return rows
    out = rows.assign(track_id=continued_ids(rows["track_id"].to_numpy(), continued))
    if "t_s" in out.columns:
        out = out.drop_duplicates(["t_s", "track_id"], keep="first", ignore_index=True)
    return out
