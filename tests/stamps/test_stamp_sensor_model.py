"""The stamp's default laser sensor model (config ``stamp.p_occupied`` / ``p_free``): a cell
crossed by beams in as many scans as it holds returns is free, so a return misplaced in front
of the object's outline by an alignment error is carved away while the outline stays."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.config import StampConfig
from trackstamp.geometry.grid import occupancy_grid
from trackstamp.stamps.build import build_stamp
from trackstamp.stamps.synthetic import synthetic_track


def test_a_cell_crossed_as_often_as_hit_is_free() -> None:
    cfg = StampConfig()
    # scan 0: a return at x = 2.05; scan 1: its beam passes that cell to a return at x = 3.05
    hits = np.array([[2.05, 0.02], [3.05, 0.02]])
    occ, lo = occupancy_grid(hits, np.array([0, 1]), np.zeros((2, 2)), 0.15, 80,
                             p_occupied=cfg.p_occupied, p_free=cfg.p_free, threshold=cfg.threshold)
    i_near, i_far = int(np.floor(2.05 / 0.15 + 40)), int(np.floor(3.05 / 0.15 + 40))
    assert not occ[i_near, 40] and occ[i_far, 40]
    # hit in two scans, crossed in one: occupied
    hits = np.array([[2.05, 0.02], [2.06, 0.03], [3.05, 0.02]])
    occ, _ = occupancy_grid(hits, np.array([0, 1, 2]), np.zeros((3, 2)), 0.15, 80,
                            p_occupied=cfg.p_occupied, p_free=cfg.p_free, threshold=cfg.threshold)
    assert occ[i_near, 40]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_default_sensor_model_keeps_a_car_outline(seed: int) -> None:
    """A car pass with 5 cm of alignment jitter added to every segment: the default model gives
    a stamp with fewer occupied cells than the milder one (p_free 0.4), as long within 2 cells."""
    rng = np.random.default_rng(seed)
    tr = synthetic_track("car", rng, n_scans=60)
    segs = [s + rng.normal(0, 0.05, 2) for s in tr.segments_odom]
    kw = StampConfig().build_kwargs()
    new = build_stamp(segs, tr.sensor_origins_odom, tr.speed_mps, stamps_s=tr.stamps_s, **kw)
    old = build_stamp(segs, tr.sensor_origins_odom, tr.speed_mps, stamps_s=tr.stamps_s, **{**kw, "p_free": 0.4})
    assert int(new.stamp.levels[0].sum()) < int(old.stamp.levels[0].sum())

    def length_cells(grid: np.ndarray) -> int:
        ii = np.flatnonzero(grid.any(axis=1))
        return int(ii.max() - ii.min() + 1)

    assert length_cells(new.stamp.levels[0]) >= length_cells(old.stamp.levels[0]) - 2
