"""Viewing-quality features of a track (``stamps.features.view_features``): how end-on it is seen,
its returns per segment and its time span, on tracks whose geometry fixes the answer."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.stamps.features import ALL_FEATURE_NAMES, VIEW_FEATURE_NAMES, view_features


def _track(start, velocity, n_scans=40, dt=0.1, n_points=3, spread=0.2, seed=0):
    """Segments of an object moving at ``velocity`` (m/s) from ``start``, the laser at the origin."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_scans) * dt
    c = np.asarray(start, float) + t[:, None] * np.asarray(velocity, float)
    segs = [ci + rng.normal(scale=spread, size=(n_points, 2)) * [1.0, 0.3] for ci in c]
    return segs, t, np.zeros((n_scans, 2))


def test_radial_mover_is_end_on_and_crossing_mover_is_not() -> None:
    segs, t, sen = _track((20.0, 0.0), (5.0, 0.0))  # moving away along the line of sight
    n, cos, span = view_features(segs, t, sen)
    assert cos > 0.99
    assert n == 3 and span == pytest.approx(3.9)
    segs, t, sen = _track((20.0, -2.0), (0.0, 1.0))  # crossing in front of the laser, -2 to 2 m
    _, cos, _ = view_features(segs, t, sen)
    assert cos < 0.1


def test_oblique_mover_gives_the_cosine_of_its_aspect() -> None:
    # far away and moving a short way, the line of sight barely turns: |cos| = cos(45 deg)
    segs, t, sen = _track((200.0, 0.0), (1.0, 1.0), spread=0.0)
    assert view_features(segs, t, sen)[1] == pytest.approx(np.sqrt(0.5), abs=0.01)


def test_returns_and_span_ignore_empty_segments() -> None:
    segs, t, sen = _track((10.0, 0.0), (2.0, 0.0), n_scans=10)
    segs = [s[:1] if k % 2 else s for k, s in enumerate(segs)]  # 3, 1, 3, 1, ... returns
    segs[0] = np.empty((0, 2))
    segs[-1] = np.empty((0, 2))
    n, _, span = view_features(segs, t, sen)
    assert n == 2.0  # median of 1, 3, 1, 3, 1, 3, 1, 3
    assert span == pytest.approx(t[8] - t[1])


def test_a_standing_track_has_no_direction_and_an_empty_track_no_view() -> None:
    segs, t, sen = _track((10.0, 0.0), (0.0, 0.0), spread=0.01)
    assert np.isnan(view_features(segs, t, sen)[1])
    assert view_features([np.empty((0, 2))] * 3, np.arange(3.0), np.zeros((3, 2)))[0] == 0.0


def test_bad_input_raises() -> None:
    segs, t, sen = _track((10.0, 0.0), (1.0, 0.0), n_scans=5)
    with pytest.raises(ValueError, match="segments"):
        view_features(segs, t[:4], sen)
    with pytest.raises(ValueError, match="segments"):
        view_features(segs, t, sen[:4])
    with pytest.raises(ValueError, match="window_s"):
        view_features(segs, t, sen, window_s=0.0)


def test_view_features_are_not_class_features() -> None:
    assert not set(VIEW_FEATURE_NAMES) & set(ALL_FEATURE_NAMES)
