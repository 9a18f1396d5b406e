"""Stamp features on shapes with known answers (filled rectangle, disc, line, 2x2 block)."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.records import Stamp
from trackstamp.stamps.features import (
    FEATURE_NAMES,
    level_features,
    occupied_neighbours,
    stamp_features,
    stamp_features_dict,
)


def grid_with(shape: tuple[int, int], block: tuple[slice, slice]) -> np.ndarray:
    g = np.zeros(shape, dtype=bool)
    g[block] = True
    return g


def test_filled_rectangle() -> None:
    a, b = 12, 4
    f = level_features(grid_with((40, 40), (slice(10, 10 + a), slice(5, 5 + b))))
    assert f["num_cells"] == a * b
    assert f["asp_ratio"] == pytest.approx(b / a)
    # 8-neighbour counts: 4 corners x 3, 2(a-2)+2(b-2) edge cells x 5, interior x 8
    expect = (4 * 3 + (2 * (a - 2) + 2 * (b - 2)) * 5 + (a - 2) * (b - 2) * 8) / (a * b)
    assert f["connect"] == pytest.approx(expect)
    assert f["compact"] == pytest.approx(8 - expect)


def test_rectangle_rotation_invariant_aspect() -> None:
    g = grid_with((30, 30), (slice(3, 9), slice(10, 13)))
    assert level_features(g)["asp_ratio"] == pytest.approx(level_features(g.T)["asp_ratio"])


def test_line() -> None:
    n = 20
    f = level_features(grid_with((40, 40), (slice(5, 5 + n), slice(7, 8))))
    assert f["asp_ratio"] == pytest.approx(1 / n)
    assert f["connect"] == pytest.approx((2 * 1 + (n - 2) * 2) / n)
    assert f["num_cells"] == n
    diag = np.eye(15, dtype=bool)
    fd = level_features(diag)
    assert fd["connect"] == pytest.approx((2 + 13 * 2) / 15)
    assert fd["asp_ratio"] < 0.1


def test_disc() -> None:
    i, j = np.mgrid[0:81, 0:81]
    disc = (i - 40) ** 2 + (j - 40) ** 2 <= 30**2
    f = level_features(disc)
    assert f["asp_ratio"] == pytest.approx(1.0, abs=1e-9)
    assert f["num_cells"] == disc.sum()
    # compactness ~ perimeter/area: boundary pairs grow like the circumference, ~ 2 pi r * c / (pi r^2)
    assert 0.1 < f["compact"] < 0.6
    big = (i - 40) ** 2 + (j - 40) ** 2 <= 38**2
    assert level_features(big)["compact"] < f["compact"]


def test_block_and_single_cell_match_table1_pattern() -> None:
    # the paper's pedestrian at l = 3: 4 cells, aspect 1, compactness 5, connectivity 3
    f = level_features(grid_with((20, 20), (slice(9, 11), slice(9, 11))))
    assert (f["asp_ratio"], f["compact"], f["connect"], f["num_cells"]) == pytest.approx((1, 5, 3, 4))
    one = level_features(grid_with((20, 20), (slice(0, 1), slice(0, 1))))
    assert (one["asp_ratio"], one["compact"], one["connect"]) == pytest.approx((1, 8, 0))


def test_empty_level_is_nan() -> None:
    f = level_features(np.zeros((5, 5), dtype=bool))
    assert all(np.isnan(v) for v in f.values())


def test_neighbour_counts_at_border() -> None:
    g = np.ones((3, 3), dtype=bool)
    np.testing.assert_array_equal(occupied_neighbours(g), [[3, 5, 3], [5, 8, 5], [3, 5, 3]])


def test_stamp_vector_min_max_over_levels() -> None:
    l0 = grid_with((80, 80), (slice(10, 40), slice(10, 12)))  # 30x2
    l1 = grid_with((40, 40), (slice(5, 20), slice(5, 6)))  # 15x1
    l2 = grid_with((20, 20), (slice(2, 10), slice(2, 4)))  # 8x2
    s = Stamp(7, (l0, l1, l2), (l0 * 1.0, l1 * 1.0, l2 * 1.0), 0.15, 4.2)
    v = stamp_features(s)
    assert v.shape == (9,)
    per = [level_features(g) for g in (l0, l1, l2)]
    for k, name in enumerate(("asp_ratio", "compact", "connect", "num_cells")):
        vals = [p[name] for p in per]
        assert v[2 * k] == pytest.approx(min(vals))
        assert v[2 * k + 1] == pytest.approx(max(vals))
    assert v[8] == 4.2
    assert v[6] == 15 and v[7] == 60
    assert list(stamp_features_dict(s)) == list(FEATURE_NAMES)
