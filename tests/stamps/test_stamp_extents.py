"""Motion-frame extents (stamps.features.motion_extents): simulate objects of known size seen
end-on and side-on, recover their width across and length along the motion."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.stamps.features import (
    ALL_FEATURE_NAMES,
    COVARIATE_NAMES,
    EXTRA_FEATURE_NAMES,
    FEATURE_NAMES,
    motion_extents,
    track_range,
)
from trackstamp.stamps.synthetic import BOX_SIZE_M, synthetic_track


def _end_on(rng, width_m, n_returns, speed_mps=6.0, heading=0.7, n=80, dt=1 / 37.5, noise=0.01):
    """Returns on the rear face (a ``width_m`` line across the motion) of an object receding
    along ``heading``: what the laser sees of a car or a bike driving away from it."""
    u = np.array([np.cos(heading), np.sin(heading)])
    left = np.array([-u[1], u[0]])
    t = np.arange(n) * dt
    segs = [10.0 * u + speed_mps * tk * u + np.outer(np.linspace(-width_m / 2, width_m / 2, n_returns), left)
            + rng.normal(0.0, noise, (n_returns, 2)) for tk in t]
    return segs, t


def test_end_on_car_and_bike_are_told_apart_by_width_across_motion() -> None:
    seed = 31
    print("seed", seed)
    rng = np.random.default_rng(seed)
    segs, t = _end_on(rng, 1.8, 7)
    across, along = motion_extents(segs, t)
    assert across == pytest.approx(1.8, abs=0.06)
    assert along < 0.1
    segs, t = _end_on(rng, 0.3, 3)
    across_b, along_b = motion_extents(segs, t)
    assert across_b == pytest.approx(0.3, abs=0.06)
    assert along_b < 0.1


def test_side_on_lengths_recovered_from_synthetic_tracks() -> None:
    seed = 21
    print("seed", seed)
    rng = np.random.default_rng(seed)
    for kind, (lo, hi) in {"car": (3.2, BOX_SIZE_M["car"][0] + 0.1), "bike": (1.4, BOX_SIZE_M["bike"][0] + 0.1),
                           "pedestrian": (0.1, 0.6)}.items():
        for _ in range(3):
            tr = synthetic_track(kind, rng, n_scans=60)
            across, along = motion_extents(tr.segments_odom, tr.stamps_s)
            assert lo <= along <= hi, (kind, along)
            if kind != "car":  # a car passing beside the laser shows its rear too
                assert across < 0.45, (kind, across)


def test_invariant_to_the_fixed_frame() -> None:
    seed = 32
    print("seed", seed)
    rng = np.random.default_rng(seed)
    tr = synthetic_track("car", rng, n_scans=50)
    ref = motion_extents(tr.segments_odom, tr.stamps_s)
    c, s = np.cos(2.1), np.sin(2.1)
    rot = np.array([[c, -s], [s, c]])
    moved = [seg @ rot.T + np.array([-40.0, 17.0]) for seg in tr.segments_odom]
    assert motion_extents(moved, tr.stamps_s) == pytest.approx(ref, abs=1e-9)


def test_static_track_uses_segment_axes_and_degenerate_input() -> None:
    t = np.arange(30) * 0.05
    line = np.column_stack([np.linspace(0.0, 2.0, 9), np.zeros(9)])
    rot = np.array([[0.6, -0.8], [0.8, 0.6]])
    across, along = motion_extents([line @ rot.T + 5.0] * 30, t)  # never moves: principal axis
    assert along == pytest.approx(2.0) and across == pytest.approx(0.0, abs=1e-9)
    # single returns only: no extent can be measured
    assert motion_extents([np.array([[float(k), 0.0]]) for k in range(10)], np.arange(10.0)) == (0.0, 0.0)
    # slow segments take the heading of the last fast one (here: +x, then a stop)
    segs = [np.array([[0.2 * k, -0.5], [0.2 * k, 0.5]]) for k in range(20)] + \
           [np.array([[3.8, -0.5], [3.8, 0.5]])] * 20
    across, along = motion_extents(segs, np.arange(40) * 0.1)
    assert across == pytest.approx(1.0) and along == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError):
        motion_extents([line], np.arange(2.0))
    with pytest.raises(ValueError):
        motion_extents([line, line], np.arange(2.0), along_quantile=1.5)
    with pytest.raises(ValueError):
        motion_extents([line, line], np.arange(2.0), min_points=1)


def test_feature_name_lists() -> None:
    assert ALL_FEATURE_NAMES[:9] == FEATURE_NAMES and len(FEATURE_NAMES) == 9
    assert ALL_FEATURE_NAMES[9:] == EXTRA_FEATURE_NAMES == ("across_extent", "along_extent", "median_range")
    assert set(COVARIATE_NAMES) <= set(EXTRA_FEATURE_NAMES)


def test_track_range_is_the_median_centroid_distance() -> None:
    """Segments at known distances from a moving laser: the median of those distances."""
    rng = np.random.default_rng(31)
    sensor = np.column_stack([np.arange(7.0), np.zeros(7)])
    dist = np.array([5.0, 6.0, 7.0, 30.0, 8.0, 9.0, 10.0])  # one far outlier: the median ignores it
    segs = []
    for s, d in zip(sensor, dist, strict=True):
        pts = rng.normal(size=(4, 2)) * 0.2
        pts -= pts.mean(axis=0)
        segs.append(pts + s + np.array([0.0, d]))
    segs.insert(3, np.empty((0, 2)))  # an empty segment is ignored
    sensor = np.insert(sensor, 3, [100.0, 100.0], axis=0)
    assert track_range(segs, sensor) == pytest.approx(8.0)
    assert np.isnan(track_range([np.empty((0, 2))], np.zeros((1, 2))))
    with pytest.raises(ValueError):
        track_range(segs, sensor[:-1])
