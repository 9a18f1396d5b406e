"""The laser feature extensions (extents along / across the heading, running maxima) on shapes
whose answers are known."""

import numpy as np
import pytest

from trackstamp.features.laser import (
    FEATURE_NAMES,
    HISTORY_NAMES,
    SPEED_FEATURES,
    RunningExtents,
    heading_extents_batch,
    laser_features,
    laser_features_batch,
)

F = {name: i for i, name in enumerate(FEATURE_NAMES)}
SENSOR = np.zeros(2)


def _rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def _l_car(length: float = 4.2, width: float = 1.8) -> np.ndarray:
    """Side and rear of a car heading +x, seen from behind-left: an L of the car's size."""
    side = np.column_stack([np.linspace(0.0, length, 40), np.full(40, width)])
    rear = np.column_stack([np.zeros(15), np.linspace(width, 0.0, 15)])
    return np.vstack([side[::-1], rear]) + [8.0, 3.0]


def test_extents_of_a_car_along_and_across_its_heading():
    pts = _l_car()
    ext = heading_extents_batch([pts, pts], np.array([[2.0, 0.0], [0.0, -5.0]]))  # any length
    np.testing.assert_allclose(ext[0], [4.2, 1.8], atol=1e-12)
    np.testing.assert_allclose(ext[1], [1.8, 4.2], atol=1e-12)  # heading across the car: swapped


def test_extents_turn_with_the_heading_and_ignore_the_sensor_frame():
    rng = np.random.default_rng(11)
    pts = _l_car()
    for a in rng.uniform(-np.pi, np.pi, 5):
        r = _rot(a)
        ext = heading_extents_batch([pts @ r.T], (r @ [1.0, 0.0])[None, :])
        np.testing.assert_allclose(ext[0], [4.2, 1.8], atol=1e-9)


def test_no_heading_falls_back_on_the_principal_axis():
    t = np.linspace(-0.8, 0.8, 20)
    ang = 0.6
    line = np.column_stack([5 + t * np.cos(ang), 1 + t * np.sin(ang)])
    ext = heading_extents_batch([line, line, line[:1]], np.array([[np.nan, np.nan], [0.0, 0.0], [1.0, 0.0]]))
    np.testing.assert_allclose(ext[0], [1.6, 0.0], atol=1e-9)
    np.testing.assert_allclose(ext[1], [1.6, 0.0], atol=1e-9)
    np.testing.assert_allclose(ext[2], [0.0, 0.0])  # one return: no extent


def test_features_carry_the_extents_and_running_maxima():
    pts = _l_car()
    f = laser_features(pts, SENSOR, 3.0, 4.0, np.array([1.0, 0.0]))
    assert f[F["along_extent"]] == pytest.approx(4.2) and f[F["across_extent"]] == pytest.approx(1.8)
    # without history the maxima are this segment's own values
    assert f[F["max_along_extent"]] == pytest.approx(4.2) and f[F["max_across_extent"]] == pytest.approx(1.8)
    assert f[F["max_n_points"]] == pts.shape[0] == f[F["n_points"]]
    # a history (the front end's running statistics, this scan included) is taken as given
    g = laser_features(pts, SENSOR, 3.0, 4.0, np.array([1.0, 0.0]), np.array([5.0, 1.0, 80.0]))
    np.testing.assert_allclose(g[[F[n] for n in HISTORY_NAMES]], [5.0, 1.0, 80.0])
    # the paper's 11 features do not depend on heading or history
    np.testing.assert_array_equal(f[:11], laser_features(pts, SENSOR, 3.0, 4.0)[:11])


def test_running_maxima_over_a_track_seen_from_behind_then_from_the_side():
    """A car driving past: first its rear only (narrow along the heading), then its side."""
    rear = np.column_stack([np.zeros(15), np.linspace(1.8, 0.0, 15)]) + [10.0, 0.0]
    side = np.column_stack([np.linspace(0.0, 4.2, 40), np.zeros(40)]) + [0.0, 3.0]
    heading = np.array([[1.0, 0.0]])
    state = RunningExtents("max")  # the front end's running state (extent_statistic="max")
    rows = []
    for seg in (rear, rear, side, rear):
        e = heading_extents_batch([seg], heading)[0]
        hist = np.array(state.update(e[0], e[1], seg.shape[0]))[None, :]
        rows.append(laser_features_batch([seg], SENSOR, [5.0], [5.0], heading, hist)[0])
    rows = np.array(rows)
    np.testing.assert_allclose(rows[:, F["along_extent"]], [0.0, 0.0, 4.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(rows[:, F["max_along_extent"]], [0.0, 0.0, 4.2, 4.2], atol=1e-12)
    np.testing.assert_allclose(rows[:, F["max_across_extent"]], [1.8, 1.8, 1.8, 1.8], atol=1e-12)
    np.testing.assert_allclose(rows[:, F["max_n_points"]], [15, 15, 40, 40])


def test_heading_features_count_as_speed_derived():
    assert {"speed", "max_speed"} <= set(SPEED_FEATURES) <= set(FEATURE_NAMES)
    assert {"along_extent", "across_extent", "max_along_extent", "max_across_extent"} <= set(SPEED_FEATURES)
    assert "max_n_points" not in SPEED_FEATURES


def test_bad_shapes():
    with pytest.raises(ValueError):
        laser_features_batch([np.zeros((2, 2))], SENSOR, [0.0], [0.0], np.zeros((2, 2)))
    with pytest.raises(ValueError):
        laser_features_batch([np.zeros((2, 2))], SENSOR, [0.0], [0.0], None, np.zeros((1, 2)))
    with pytest.raises(ValueError):
        heading_extents_batch([np.zeros((0, 2))], np.ones((1, 2)))
