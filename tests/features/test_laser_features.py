"""Laser features on shapes whose answers are known."""

import numpy as np
import pytest

from trackstamp.features.laser import (
    EXTENSION_FEATURE_NAMES,
    FEATURE_NAMES,
    N_FEATURES,
    N_PAPER_FEATURES,
    PAPER_FEATURE_NAMES,
    laser_features,
    laser_features_batch,
    running_max_speed,
)

F = {name: i for i, name in enumerate(FEATURE_NAMES)}
SENSOR = np.zeros(2)


def test_names_and_order():
    assert len(set(FEATURE_NAMES)) == N_FEATURES
    assert FEATURE_NAMES[:N_PAPER_FEATURES] == PAPER_FEATURE_NAMES and N_PAPER_FEATURES == 11
    assert FEATURE_NAMES[0] == "n_points" and PAPER_FEATURE_NAMES[-2:] == ("speed", "max_speed")
    assert FEATURE_NAMES[N_PAPER_FEATURES:] == EXTENSION_FEATURE_NAMES


def test_straight_line():
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(-1.0, 1.0, 20))
    ang = 0.7
    pts = np.column_stack([10 + t * np.cos(ang), 2 + t * np.sin(ang)])
    f = laser_features(pts, SENSOR, 1.5, 2.5)
    assert f[F["n_points"]] == 20
    assert f[F["linear_error"]] == pytest.approx(0.0, abs=1e-9)
    assert f[F["quad_error"]] == pytest.approx(0.0, abs=1e-9)
    assert f[F["curvature"]] == pytest.approx(0.0, abs=1e-7)
    assert f[F["l_shape_error"]] == pytest.approx(0.0, abs=1e-9)
    assert f[F["cross_section"]] == pytest.approx(t[-1] - t[0])
    c = pts.mean(axis=0)
    assert f[F["range"]] == pytest.approx(np.hypot(*c))
    np.testing.assert_allclose(f[[F["norm_cov_x"], F["norm_cov_y"]]], pts.var(axis=0))
    assert f[F["speed"]] == 1.5 and f[F["max_speed"]] == 2.5


def test_parabola_gives_its_coefficient():
    # v = 0.4 u² in a frame whose minor axis points away from the sensor, rotated and shifted.
    u = np.linspace(-1.0, 1.0, 41)
    v = 0.4 * u**2
    ang = 0.3
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    # Local x = u (tangent), local y = v; the sensor sits at local (0, -10): v points away.
    local = np.column_stack([u, v])
    pts = local @ rot.T + rot @ np.array([0.0, 10.0])
    f = laser_features(pts, SENSOR, 0.0, 0.0)
    assert f[F["curvature"]] == pytest.approx(0.4, rel=1e-6)
    assert f[F["quad_error"]] == pytest.approx(0.0, abs=1e-9)
    assert f[F["linear_error"]] > 0.05


def test_circle_arc_curvature_and_sign():
    radius = 2.0
    phi = np.linspace(-0.5, 0.5, 60)
    centre = np.array([12.0, 0.0])
    # The arc facing the sensor at the origin (convex towards it): curvature ≈ +1/(2R).
    pts = centre + radius * np.column_stack([-np.cos(phi), np.sin(phi)])
    f = laser_features(pts, SENSOR, 0.0, 0.0)
    # Exact reference: the least-squares parabola through the arc in its own frame.
    ref = np.polyfit(radius * np.sin(phi), radius * (1 - np.cos(phi)), 2)[0]
    assert f[F["curvature"]] == pytest.approx(ref, rel=1e-6)
    assert f[F["curvature"]] == pytest.approx(1.0 / (2 * radius), rel=0.1)
    assert f[F["quad_error"]] < 5e-3
    # The far side (concave towards the sensor) has the opposite sign.
    back = centre + radius * np.column_stack([np.cos(phi), np.sin(phi)])
    assert laser_features(back, SENSOR, 0.0, 0.0)[F["curvature"]] == pytest.approx(-ref, rel=1e-6)


def test_l_shape():
    a = np.column_stack([np.linspace(10.0, 14.0, 30), np.full(30, 3.0)])  # side of a car
    b = np.column_stack([np.full(15, 10.0), np.linspace(2.9, 1.2, 15)])  # its rear
    pts = np.vstack([a[::-1], b])  # beam order: one side then the other, meeting at the corner
    f = laser_features(pts, SENSOR, 0.0, 0.0)
    assert f[F["l_shape_error"]] == pytest.approx(0.0, abs=1e-9)
    assert f[F["linear_error"]] > 0.2
    # Rotated L: still exact.
    ang = 1.1
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    f2 = laser_features(pts @ rot.T, SENSOR, 0.0, 0.0)
    assert f2[F["l_shape_error"]] == pytest.approx(0.0, abs=1e-9)


def test_l_never_worse_than_line_on_noise():
    rng = np.random.default_rng(3)
    segs = [rng.normal(size=(int(rng.integers(1, 40)), 2)) * 0.3 + [8, 0] for _ in range(50)]
    f = laser_features_batch(segs, SENSOR, np.zeros(50), np.zeros(50))
    # Squared-cost optimum of the L is at most the line's; mean |d| can differ slightly, so
    # compare with the line's RMS, which bounds it: use a loose margin.
    assert np.all(f[:, F["l_shape_error"]] <= f[:, F["linear_error"]] * 1.5 + 1e-12)
    assert np.all(np.isfinite(f))


def test_single_point_and_pair_are_defined():
    f1 = laser_features(np.array([[3.0, 4.0]]), SENSOR, 0.2, 0.3)
    assert np.all(np.isfinite(f1))
    assert f1[F["n_points"]] == 1 and f1[F["range"]] == pytest.approx(5.0)
    assert np.all(f1[[F["norm_cov_x"], F["norm_cov_y"], F["cross_section"], F["linear_error"],
                      F["quad_error"], F["curvature"], F["l_shape_error"]]] == 0.0)
    f2 = laser_features(np.array([[3.0, 4.0], [3.0, 4.0]]), SENSOR, 0.0, 0.0)
    assert np.all(np.isfinite(f2))


def test_batch_equals_one_by_one_and_range_uses_sensor():
    rng = np.random.default_rng(4)
    segs = [rng.normal(size=(int(rng.integers(1, 25)), 2)) * 0.5 + rng.uniform(-10, 10, 2) for _ in range(30)]
    sp, mx = rng.uniform(0, 5, 30), rng.uniform(5, 10, 30)
    sensor = np.array([1.2, -0.3])
    batch = laser_features_batch(segs, sensor, sp, mx)
    single = np.array([laser_features(s, sensor, a, b) for s, a, b in zip(segs, sp, mx, strict=True)])
    np.testing.assert_allclose(batch, single, atol=1e-9)
    c = np.array([s.mean(axis=0) for s in segs])
    np.testing.assert_allclose(batch[:, F["range"]], np.hypot(*(c - sensor).T))


def test_bad_input():
    with pytest.raises(ValueError):
        laser_features_batch([np.zeros((0, 2))], SENSOR, [0.0], [0.0])
    with pytest.raises(ValueError):
        laser_features_batch([np.zeros((3, 2))], SENSOR, [0.0, 1.0], [0.0])
    with pytest.raises(ValueError):
        laser_features_batch([np.array([[np.nan, 0.0]])], SENSOR, [0.0], [0.0])
    assert laser_features_batch([], SENSOR, [], []).shape == (0, N_FEATURES)


def test_running_max_speed_per_track():
    ids = np.array([1, 2, 1, 1, 2, 3, 2])
    sp = np.array([1.0, 5.0, 3.0, 2.0, 4.0, 0.5, 6.0])
    np.testing.assert_array_equal(running_max_speed(ids, sp), [1, 5, 3, 3, 5, 0.5, 6])


def test_features_separate_simulated_classes_without_speed():
    # Simulated car / pedestrian / bike tracks: the 9 geometric features alone must tell them
    # apart on held-out tracks (folds by track).
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    from trackstamp.stamps.synthetic import synthetic_track

    rng = np.random.default_rng(5)
    X, y, g = [], [], []
    for t in range(60):
        kind = ("car", "pedestrian", "bike")[t % 3]
        tr = synthetic_track(kind, rng, n_scans=12)
        segs = [s - o for s, o in zip(tr.segments_odom, tr.sensor_origins_odom, strict=True)]
        f = laser_features_batch(segs, SENSOR, np.full(len(segs), tr.speed_mps), np.full(len(segs), tr.speed_mps))
        X.append(f[:, :9])
        y += [kind] * len(segs)
        g += [t] * len(segs)
    X, y, g = np.vstack(X), np.array(y), np.array(g)
    assert np.all(np.isfinite(X))
    fold = (g // 3) % 3  # whole tracks per fold, every class in every fold
    acc = [LinearDiscriminantAnalysis().fit(X[fold != k], y[fold != k]).score(X[fold == k], y[fold == k])
           for k in range(3)]
    assert np.mean(acc) > 0.9
