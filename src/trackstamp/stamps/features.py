"""Stamp features (paper §4.3, eq. 6-9): four per level, min and max over levels, + max speed.

Exact definitions, for one level's occupancy grid with ``A`` occupied cells (cells off the grid
count as free; all values are in cell units, so they do not depend on the level's cell size):

* ``num_cells`` = A.
* ``connect`` (8-connectivity) = the mean, over occupied cells, of the number of occupied cells
  among their 8 neighbours ("counting the n neighbours for each of the cells, adding the count
  and normalising", §4.3). In [0, 8].
* ``compact`` (eq. 7, perimeter / area) = P / A with the perimeter P the number of
  (occupied cell, free 8-neighbour) pairs and the area A the number of occupied cells. Hence
  ``compact = 8 - connect`` exactly; this is what Table 1 shows (each row's compactness and
  connectivity add up to 8), and why the paper finds the two interchangeable (Comb1/Comb2).
* ``asp_ratio`` (eq. 6, minor / major axis) = MinorAxisLength / MajorAxisLength of the ellipse
  with the same second moments as the occupied cells taken as unit squares (Matlab's
  ``regionprops`` convention): with the cell-centre covariance ``C`` of the occupied cells and
  ``M = C + I/12``, ``asp_ratio = sqrt(lambda_min(M) / lambda_max(M))``. A filled a x b
  rectangle gives exactly b/a, a straight line of n cells 1/n, a disc about 1, one cell 1.

An empty level (no occupied cell) gives NaN for all four: such a stamp carries no shape.

The stamp feature vector (eq. 8-9), in the order of ``FEATURE_NAMES``: min and max over the
levels of asp_ratio, compact, connect, num_cells, then the track's max speed (m/s).
"""

from __future__ import annotations

import numpy as np

from trackstamp.records import Stamp

FEATURE_NAMES: tuple[str, ...] = (
    "min_asp_ratio", "max_asp_ratio", "min_compact", "max_compact",
    "min_connect", "max_connect", "min_num_cells", "max_num_cells", "max_speed",
)
"""The 9 stamp features of eq. (9), in this fixed order (columns of tracks.parquet)."""

LEVEL_FEATURE_NAMES: tuple[str, ...] = ("asp_ratio", "compact", "connect", "num_cells")


def occupied_neighbours(grid: np.ndarray) -> np.ndarray:
    """(n, m) int: for each cell, how many of its 8 neighbours are occupied (off-grid = free)."""
    g = np.asarray(grid, dtype=bool)
    p = np.pad(g, 1).astype(np.int16)
    n, m = g.shape
    total = np.zeros((n, m), dtype=np.int16)
    for di in (0, 1, 2):
        for dj in (0, 1, 2):
            if di == 1 and dj == 1:
                continue
            total += p[di:di + n, dj:dj + m]
    return total


def level_features(grid: np.ndarray) -> dict[str, float]:
    """The four per-level features of one (n, m) bool grid (definitions in the module doc)."""
    g = np.asarray(grid, dtype=bool)
    if g.ndim != 2:
        raise ValueError(f"level_features needs a 2-D grid, got shape {g.shape}")
    ii, jj = np.nonzero(g)
    a = ii.size
    if a == 0:
        return dict.fromkeys(LEVEL_FEATURE_NAMES, float("nan"))
    connect = float(occupied_neighbours(g)[ii, jj].sum()) / a
    x = np.column_stack([ii, jj]).astype(np.float64)
    x -= x.mean(axis=0)
    m = x.T @ x / a + np.eye(2) / 12.0
    lam = np.linalg.eigvalsh(m)
    return {
        "asp_ratio": float(np.sqrt(lam[0] / lam[1])),
        "compact": 8.0 - connect,
        "connect": connect,
        "num_cells": float(a),
    }


def level_feature_table(stamp: Stamp) -> np.ndarray:
    """(L, 4) per-level features (rows: levels fine to coarse; columns: LEVEL_FEATURE_NAMES),
    i.e. the paper's Table 1 for one stamp."""
    return np.array([[level_features(lv)[k] for k in LEVEL_FEATURE_NAMES] for lv in stamp.levels])


def stamp_features(stamp: Stamp) -> np.ndarray:
    """(9,) stamp feature vector of eq. (9), ordered as ``FEATURE_NAMES``."""
    t = level_feature_table(stamp)
    out = np.empty(9)
    out[0:8:2] = t.min(axis=0)
    out[1:8:2] = t.max(axis=0)
    out[8] = stamp.max_speed_mps
    return out


def stamp_features_dict(stamp: Stamp) -> dict[str, float]:
    """``stamp_features`` keyed by ``FEATURE_NAMES``."""
    return dict(zip(FEATURE_NAMES, stamp_features(stamp).tolist(), strict=True))
