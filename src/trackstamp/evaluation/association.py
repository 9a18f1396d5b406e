"""Which ground-truth object a segment belongs to (Contract 2).

Rule: a segment belongs to the object whose box, grown by 0.3 m, holds most of its returns at
that time. "Most" is read as a strict majority: the object holding the largest number of the
segment's returns, and more than ``min_fraction`` (default one half) of them. Segments no box
holds in that way belong to nothing (background, vegetation, clutter). When two grown boxes
overlap and both hold a majority, the one holding more returns wins, then the one whose centre
is nearer to the segment centroid.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from trackstamp.geometry.boxes import points_in_boxes
from trackstamp.records import Segment

__all__ = ["associate_segments", "associate_point_sets", "associate_point_sets_to_boxes"]


def associate_point_sets(point_sets_base_m: Sequence[np.ndarray], groundtruth_rows: pd.DataFrame,
                         margin_m: float = 0.3, min_fraction: float = 0.5) -> list[object | None]:
    """For each (n_i, 2) point set in base_link, the ``object_id`` it belongs to, or None.

    ``groundtruth_rows``: the Contract 2 rows of the same scan (``object_id, x_m, y_m,
    yaw_rad, length_m, width_m``).
    """
    gt = groundtruth_rows
    if len(point_sets_base_m) == 0:
        return []
    if len(gt) == 0:
        return [None] * len(point_sets_base_m)
    return associate_point_sets_to_boxes(point_sets_base_m, gt[["x_m", "y_m"]].to_numpy(dtype=np.float64),
                                         gt["yaw_rad"].to_numpy(), gt["length_m"].to_numpy(),
                                         gt["width_m"].to_numpy(), gt["object_id"].tolist(),
                                         margin_m=margin_m, min_fraction=min_fraction)


def associate_point_sets_to_boxes(point_sets_base_m: Sequence[np.ndarray], centers_m: np.ndarray,
                                  yaw_rad: np.ndarray, length_m: np.ndarray, width_m: np.ndarray,
                                  ids: list, margin_m: float = 0.3, min_fraction: float = 0.5) -> list[object | None]:
    """:func:`associate_point_sets` on plain arrays of the scan's boxes ((G, 2) centres, (G,)
    yaw, length, width) and their ``ids`` (what a caller looping over many scans passes)."""
    n_sets = len(point_sets_base_m)
    if n_sets == 0:
        return []
    if len(ids) == 0:
        return [None] * n_sets
    centers = centers_m
    sizes = np.array([np.asarray(p).reshape(-1, 2).shape[0] for p in point_sets_base_m])
    pts = np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in point_sets_base_m])
    owner = np.repeat(np.arange(n_sets), sizes)
    inside = points_in_boxes(pts, centers, yaw_rad, length_m, width_m, margin_m=margin_m)
    counts = np.zeros((n_sets, len(ids)), dtype=np.int64)
    np.add.at(counts, owner, inside.astype(np.int64))
    # Tie-break by centre distance: subtract a fraction < 1 so it never beats a count difference.
    centroids = np.zeros((n_sets, 2))
    np.add.at(centroids, owner, pts)
    centroids /= np.maximum(sizes, 1)[:, None]
    dist = np.linalg.norm(centroids[:, None, :] - centers[None, :, :], axis=-1)
    score = counts - 0.5 * dist / (1.0 + dist)
    best = np.argmax(score, axis=1)
    best_count = counts[np.arange(n_sets), best]
    ok = (sizes > 0) & (best_count > min_fraction * sizes)
    return [ids[b] if k else None for b, k in zip(best.tolist(), ok.tolist(), strict=True)]


def associate_segments(segments: Sequence[Segment], groundtruth_rows: pd.DataFrame,
                       margin_m: float = 0.3, min_fraction: float = 0.5) -> list[object | None]:
    """The ``object_id`` each segment of one scan belongs to (None: no object), Contract 2 rule."""
    return associate_point_sets([s.points_base_m for s in segments], groundtruth_rows,
                                margin_m=margin_m, min_fraction=min_fraction)
