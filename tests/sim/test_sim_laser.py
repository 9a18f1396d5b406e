"""Ray casting against analytic cases, and the sensor model's statistics."""

import numpy as np
import pytest

from trackstamp.sim.laser import (
    MIXED,
    NO_HIT,
    LaserSpec,
    apply_sensor_model,
    cast_rays,
    cast_rays_batch,
)

SPEC = LaserSpec()
E2 = np.zeros((0, 2))
E1 = np.zeros(0)
EI = np.zeros(0, dtype=np.int64)


def test_wall_at_known_distance():
    # an infinite-looking wall x = 10 m across the whole field ahead
    p0, p1 = np.array([[10.0, -200.0]]), np.array([[10.0, 200.0]])
    r, hit = cast_rays(SPEC, p0, p1, np.array([7]), E2, E1, EI)
    a = SPEC.angles_rad
    inside = np.abs(np.cos(a)) > 10.0 / 80.0  # within max range
    np.testing.assert_allclose(r[inside], 10.0 / np.cos(a[inside]), rtol=1e-12)
    assert np.all(hit[inside] == 7)
    assert np.all(np.isinf(r[~inside])) and np.all(hit[~inside] == NO_HIT)
    assert r[180] == pytest.approx(10.0)


def test_circle_and_occlusion():
    # a circle of radius 0.5 at 5 m straight ahead hides a wall at 20 m behind it
    c = np.array([[5.0, 0.0]])
    p0, p1 = np.array([[20.0, -3.0]]), np.array([[20.0, 3.0]])
    r, hit = cast_rays(SPEC, p0, p1, np.array([1]), c, np.array([0.5]), np.array([2]))
    assert r[180] == pytest.approx(4.5)
    assert hit[180] == 2
    a = SPEC.angles_rad
    # exact chord distance where the circle is hit
    on = hit == 2
    d = 5.0
    cross = d * np.sin(a[on])
    expect = d * np.cos(a[on]) - np.sqrt(0.25 - cross ** 2)
    np.testing.assert_allclose(r[on], expect, rtol=1e-12)
    # the circle subtends 2 asin(0.1) = 11.5 deg: 23 beams at 0.5 deg
    assert on.sum() == 23
    # wall beams outside the shadow see the wall at 20 / cos
    wall = hit == 1
    np.testing.assert_allclose(r[wall], 20.0 / np.cos(a[wall]))
    assert wall.sum() > 0 and not np.any(wall & on)


def test_beyond_max_range_and_behind():
    p0, p1 = np.array([[90.0, -5.0], [-10.0, -5.0]]), np.array([[90.0, 5.0], [-10.0, 5.0]])
    r, hit = cast_rays(SPEC, p0, p1, np.array([1, 2]), np.array([[-3.0, 0.0]]), np.array([1.0]),
                       np.array([3]))
    assert np.all(np.isinf(r)) and np.all(hit == NO_HIT)


def test_batch_equals_single():
    rng = np.random.default_rng(5)
    p0 = rng.uniform(-30, 30, (40, 2))
    p1 = p0 + rng.uniform(-5, 5, (40, 2))
    cc = rng.uniform(-30, 30, (30, 2))
    cr = rng.uniform(0.05, 1.0, 30)
    sid, cid = np.arange(40), 100 + np.arange(30)
    r1, h1 = cast_rays(SPEC, p0, p1, sid, cc, cr, cid)
    r2, h2 = cast_rays(SPEC, p0 * 0.5, p1 * 0.5, sid, cc * 0.5, cr * 0.5, cid)
    rb, hb = cast_rays_batch(SPEC, 2, np.vstack([p0, p0 * 0.5]), np.vstack([p1, p1 * 0.5]),
                             np.r_[sid, sid], np.repeat([0, 1], 40), np.vstack([cc, cc * 0.5]),
                             np.r_[cr, cr * 0.5], np.r_[cid, cid], np.repeat([0, 1], 30))
    np.testing.assert_array_equal(rb[0], r1)
    np.testing.assert_array_equal(rb[1], r2)
    np.testing.assert_array_equal(hb[0], h1)
    np.testing.assert_array_equal(hb[1], h2)


def test_brute_force_agreement():
    """Against a dense (beams x primitives) reference with no angular culling."""
    rng = np.random.default_rng(11)
    p0 = rng.uniform(-40, 40, (60, 2))
    p1 = p0 + rng.uniform(-8, 8, (60, 2))
    r, _ = cast_rays(SPEC, p0, p1, np.arange(60), E2, E1, EI)
    a = SPEC.angles_rad
    u = np.column_stack([np.cos(a), np.sin(a)])
    e = p1 - p0
    den = u[:, None, 0] * e[None, :, 1] - u[:, None, 1] * e[None, :, 0]
    t = (p0[None, :, 0] * e[None, :, 1] - p0[None, :, 1] * e[None, :, 0]) / den
    s = (u[:, None, 1] * p0[None, :, 0] - u[:, None, 0] * p0[None, :, 1]) / den
    ok = (t > 0) & (s >= 0) & (s <= 1) & (t <= 80)
    ref = np.where(ok, t, np.inf).min(axis=1)
    np.testing.assert_allclose(r, ref, rtol=1e-9)


def test_noise_and_quantisation_statistics():
    rng = np.random.default_rng(3)
    spec = LaserSpec(range_sigma_m=0.015, range_quantum_m=0.01, dropout_prob=0.0, mixed_pixel_prob=0.0)
    exact = np.full((400, 361), 12.3456)
    ids = np.zeros((400, 361), dtype=np.int64)
    r, _ = apply_sensor_model(exact, ids, spec, rng)
    # 1 cm quantisation: every reading a multiple of 0.01 m
    np.testing.assert_allclose(np.round(r * 100), r * 100, atol=1e-9)
    err = r - exact
    assert abs(err.mean()) < 0.002
    # quantisation adds q^2/12 to the variance
    assert np.sqrt(0.015 ** 2 + 0.01 ** 2 / 12) == pytest.approx(err.std(), rel=0.05)


def test_dropouts_and_max_range():
    rng = np.random.default_rng(4)
    spec = LaserSpec(dropout_prob=0.01, mixed_pixel_prob=0.0)
    exact = np.full((500, 361), 40.0)
    r, ids = apply_sensor_model(exact, np.zeros_like(exact, dtype=np.int64), spec, rng)
    frac = np.isinf(r).mean()
    assert frac == pytest.approx(0.01 * (1 + 4 * 0.25), rel=0.15)
    assert np.all(ids[np.isinf(r)] == NO_HIT)


def test_mixed_pixels_between_edges():
    rng = np.random.default_rng(8)
    spec = LaserSpec(mixed_pixel_prob=1.0, dropout_prob=0.0, range_sigma_m=0.0, range_quantum_m=0.0)
    exact = np.r_[np.full(100, 5.0), np.full(100, 15.0)][None]
    ids = np.r_[np.full(100, 1), np.full(100, 2)][None]
    r, out_ids = apply_sensor_model(exact, ids, spec, rng)
    assert out_ids[0, 100] == MIXED and 5.0 < r[0, 100] < 15.0
    assert np.all(r[0, :100] == 5.0) and np.all(r[0, 101:] == 15.0)


def test_one_degree_mode():
    spec = LaserSpec.for_mode("1deg")
    assert spec.n_beams == 181 and spec.rate_hz == 75.0
    assert spec.angles_rad[-1] == pytest.approx(np.pi / 2)
    with pytest.raises(ValueError):
        LaserSpec.for_mode("2deg")


def test_back_face_culling_is_exact():
    """Closed counter-clockwise outlines seen from outside: skipping back faces changes nothing."""
    from trackstamp.sim.scene import car_outlines

    rng = np.random.default_rng(21)
    n = 30
    cx, cy = rng.uniform(2, 40, n), rng.uniform(-30, 30, n)
    o = car_outlines(cx, cy, rng.uniform(-np.pi, np.pi, n), rng.uniform(1, 6, n), rng.uniform(0.5, 2.5, n))
    p0 = o.reshape(-1, 2)
    p1 = np.roll(o, -1, axis=1).reshape(-1, 2)
    ids = np.repeat(np.arange(n), 8)
    scan = np.zeros(len(p0), dtype=np.int64)
    full = cast_rays_batch(SPEC, 1, p0, p1, ids, scan, E2, E1, EI, EI)
    culled = cast_rays_batch(SPEC, 1, p0, p1, ids, scan, E2, E1, EI, EI, np.ones(len(p0), dtype=bool))
    np.testing.assert_array_equal(full[0], culled[0])
    np.testing.assert_array_equal(full[1], culled[1])
    assert np.isfinite(full[0]).sum() > 50


def test_fast_laserscan_serialisation_matches_rosbags():
    from rosbags.typesys import Stores, get_typestore

    from trackstamp.sim.writer import laserscan_cdr

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    rng = np.random.default_rng(2)
    for frame, n in (("laser", 361), ("l", 181), ("base_laser_x", 7)):
        r = rng.uniform(0, 80, n).astype(np.float32)
        r[::5] = np.inf
        msg = T["sensor_msgs/msg/LaserScan"](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1700000001, nanosec=26666667),
                                            frame_id=frame),
            angle_min=-1.5, angle_max=1.5, angle_increment=0.01, time_increment=0.0, scan_time=0.0266,
            range_min=0.1, range_max=80.0, ranges=r, intensities=np.zeros(0, dtype=np.float32))
        ref = ts.serialize_cdr(msg, "sensor_msgs/msg/LaserScan")
        ours = laserscan_cdr(1700000001, 26666667, frame, -1.5, 1.5, 0.01, 0.0, 0.0266, 0.1, 80.0, r)
        assert bytes(ref) == ours


def test_fast_odometry_serialisation_matches_rosbags():
    from rosbags.typesys import Stores, get_typestore

    from trackstamp.sim.writer import odometry_cdr

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    rng = np.random.default_rng(9)
    for frame, child in (("odom", "base_link"), ("o", "b"), ("map_frame", "base")):
        cov, tcov = rng.normal(size=36), rng.normal(size=36)
        pos, q, lin, ang = rng.normal(size=3), rng.normal(size=4), rng.normal(size=3), rng.normal(size=3)
        v3 = T["geometry_msgs/msg/Vector3"]
        msg = T["nav_msgs/msg/Odometry"](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1700000002, nanosec=5),
                                            frame_id=frame),
            child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=pos[0], y=pos[1], z=pos[2]),
                                                 orientation=T["geometry_msgs/msg/Quaternion"](
                                                     x=q[0], y=q[1], z=q[2], w=q[3])),
                covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=v3(x=lin[0], y=lin[1], z=lin[2]),
                                                   angular=v3(x=ang[0], y=ang[1], z=ang[2])),
                covariance=tcov))
        ref = bytes(ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
        assert ref == odometry_cdr(1700000002, 5, frame, child, pos, q, cov, lin, ang, tcov)
