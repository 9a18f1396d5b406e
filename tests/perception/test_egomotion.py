"""Scan odometry: drive a known path through a known world, recover the path from the scans."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tests.perception.perception_scenes import cast, room
from trackstamp.perception.egomotion import (
    ScanOdometry,
    refine_point_to_line,
    surface_weights,
    voxel_downsample,
)
from trackstamp.perception.motion import MotionDetector
from trackstamp.records import LaserScan, Pose2D, wrap_angle

RATE_HZ = 37.5


def _world(rng):
    walls = np.vstack([room(25.0), [[-10.0, 8.0, 12.0, 8.0], [5.0, -20.0, 5.0, -9.0]]])
    pillars = np.column_stack([rng.uniform(-20, 20, 25), rng.uniform(-20, 20, 25), rng.uniform(0.1, 0.4, 25)])
    return walls, pillars


def _drive(odo, det, poses, walls, pillars, rng, walkers=None):
    est = []
    for k, pose in enumerate(poses):
        discs = pillars if walkers is None else np.vstack([pillars, walkers(k / RATE_HZ)])
        scan = cast(pose, walls, discs, stamp_s=k / RATE_HZ, noise_m=0.01, rng=rng)
        pred = odo.predict(scan.stamp_s)
        p = det.update(scan, pred)
        e = odo.update(scan, p)
        det.set_last_pose(e)
        est.append(e)
    return est


def _errors(est, poses):
    e0, g0 = est[0], poses[0]
    pe = np.array([e0.inverse().compose(e).as_array() for e in est])
    pg = np.array([g0.inverse().compose(g).as_array() for g in poses])
    path = np.hypot(*np.diff(pg[:, :2], axis=0).T).sum()
    return path, np.hypot(*(pe[-1, :2] - pg[-1, :2])), abs(float(wrap_angle(pe[-1, 2] - pg[-1, 2])))


@pytest.mark.parametrize("seed", [21, 22])
def test_drift_below_one_percent_among_walkers(seed):
    rng = np.random.default_rng(seed)
    walls, pillars = _world(rng)
    n = 300  # 8 s at 3 m/s on an arc
    t = np.arange(n) / RATE_HZ
    w = 0.15
    poses = [Pose2D(-15.0 + 3.0 * np.sin(w * tk) / w, -15.0 + 3.0 * (1 - np.cos(w * tk)) / w, w * tk) for tk in t]
    starts = rng.uniform(-15, 5, (8, 2))
    vel = rng.normal(0, 1.3, (8, 2))

    def walkers(tk):
        return np.column_stack([starts + vel * tk, np.full(8, 0.25)])

    odo = ScanOdometry()
    est = _drive(odo, MotionDetector(), poses, walls, pillars, rng, walkers)
    path, end_err, yaw_err = _errors(est, poses)
    assert path > 20
    assert odo.n_failures <= 3
    assert end_err / path < 0.01
    assert np.rad2deg(yaw_err) / path < 0.05


def test_registration_failure_is_flagged_and_pose_predicted():
    rng = np.random.default_rng(3)
    walls, pillars = _world(rng)
    odo = ScanOdometry()
    det = MotionDetector()
    poses = [Pose2D(-15.0 + 0.08 * k, -15.0, 0.0) for k in range(12)]
    _drive(odo, det, poses, walls, pillars, rng)
    assert odo.last_converged
    blind = LaserScan(12 / RATE_HZ, -np.pi / 2, np.pi / 360, np.full(361, np.inf), 0.05, 30.0)
    pose = odo.update(blind, None)
    assert not odo.last_converged and "too few" in odo.last_estimate.reason
    # the prediction continues the constant velocity (0.08 m per scan)
    np.testing.assert_allclose(pose.x_m - odo._before_last[1].x_m, 0.08, atol=0.01)
    with pytest.raises(ValueError):
        odo.update(blind, np.zeros(3))


def test_point_to_line_refinement_does_not_stick_on_a_corridor():
    """Two long parallel walls and two short cross walls: after a 0.12 m step the same beams
    sample the long walls at the same places in the sensor frame, so point-to-point ICP is
    pulled back towards zero motion; matching along the surface normals is not."""
    from trackstamp.geometry.icp import icp_2d
    from trackstamp.perception.motion import valid_returns

    walls = np.array([[-50.0, 3.0, 80.0, 3.0], [-50.0, -3.0, 80.0, -3.0],
                      [15.0, 1.0, 15.0, 2.5], [25.0, -2.5, 25.0, -1.0]])
    a = cast(Pose2D(0.0, 0.0, 0.0), walls, np.zeros((0, 3)), stamp_s=0.0)
    b = cast(Pose2D(0.12, 0.0, 0.0), walls, np.zeros((0, 3)), stamp_s=0.1)
    pa, _ = valid_returns(a)
    pb, _ = valid_returns(b)
    tree = cKDTree(pa)
    res = refine_point_to_line(pb, pa, tree, surface_weights(pa), Pose2D(0.05, 0.0, 0.0),
                               max_correspondence_m=0.5)
    assert res.converged
    assert res.target_T_source.x_m == pytest.approx(0.12, abs=0.01)
    p2p = icp_2d(pb, pa, Pose2D(0.05, 0.0, 0.0), max_correspondence_m=0.5)
    assert abs(p2p.target_T_source.x_m - 0.12) > 3 * abs(res.target_T_source.x_m - 0.12)


def test_voxel_downsample_keeps_order():
    pts = np.array([[0.0, 0.0], [0.01, 0.0], [1.0, 1.0], [0.02, 0.01], [2.0, 0.0]])
    np.testing.assert_array_equal(voxel_downsample(pts, 0.05), pts[[0, 2, 4]])


def _run_without_pose(frames, base_T_laser: Pose2D):
    odo, det = ScanOdometry(), MotionDetector()
    est = []
    for f in frames:
        pred = odo.predict(f.stamp_s)
        p = det.update(f.scan, pred)
        e = odo.update(f.scan, p)
        det.set_last_pose(e)
        est.append(e)
    truth = [f.odom_T_base.compose(base_T_laser) for f in frames]
    return odo, est, truth


@pytest.mark.shared_data
@pytest.mark.parametrize("bag, max_end_frac, max_yaw_deg_per_m", [("overtakes", 0.02, 0.5), ("intersection", 0.10, 0.5)])
def test_datmo_against_motion_capture(shared_data, bag, max_end_frac, max_yaw_deg_per_m):
    """Scan odometry vs the motion-capture /ego_pose (laser mount unknown: identity). The
    datmo laser reads ranges ~5 % short of the motion capture (est./true path 0.95-0.98 on
    straight runs), which bounds the translation figures; yaw is unaffected."""
    from trackstamp.config import ReaderConfig, TopicsConfig
    from trackstamp.io.rosbag import open_log

    path = shared_data / "real" / "datmo" / f"{bag}.bag"
    if not path.is_file():
        pytest.skip(f"{path} missing")
    with open_log(path, ReaderConfig(topics=TopicsConfig(pose="/ego_pose"))) as log:
        frames = list(log.frames())
    odo, est, truth = _run_without_pose(frames, Pose2D.identity())
    dist, end_err, yaw_err = _errors(est, truth)
    assert odo.n_failures <= 0.05 * len(frames)
    assert end_err / dist < max_end_frac
    assert np.rad2deg(yaw_err) / dist < max_yaw_deg_per_m


@pytest.mark.slow
def test_simulated_log_with_odom_withheld(tmp_path):
    """Simulated campus drive, /odom not used. Truth: objects standing still in the ground
    truth (speed 0) give the true ego motion between the first and last scan of their stop
    (their box pose in base_link at both times); then the simulator's true path over the
    whole drive (103 m). Measured: stretches of 4.8 and 16.4 m 0.76 and 0.29 % (1.33 and
    0.31 % before the map was kept consistent with the rays), the whole drive 0.25 %."""
    sim = pytest.importorskip("trackstamp.sim", reason="simulator not available")
    import pandas as pd

    from trackstamp.config import SimConfig
    from trackstamp.io.rosbag import open_log

    seed = 123
    quiet = SimConfig(odom_scale_sigma=0.0, odom_yaw_bias_sigma_radps=0.0, odom_speed_noise_mps=0.0,
                      odom_yaw_rate_noise_radps=0.0)
    out = tmp_path / "log"
    sim.simulate_log(out, scenario="campus", duration_s=30.0, seed=seed, camera=False, config=quiet)
    with open_log(out) as log:
        b_T_l = log.calibration.base_T_laser.to_pose2d()
        frames = list(log.frames())
    odo, est, _ = _run_without_pose(frames, b_T_l)
    gt = pd.read_parquet(out / "groundtruth.parquet")
    index = {int(round(f.stamp_s * 1e6)): i for i, f in enumerate(frames)}
    checks = []
    for _, g in gt.sort_values("t_s").groupby("object_id"):
        still = np.flatnonzero(g.speed_mps.to_numpy() == 0.0)
        for run in np.split(still, np.flatnonzero(np.diff(still) != 1) + 1):
            if run.size < 20:
                continue
            a, b = g.iloc[run[0]], g.iloc[run[-1]]
            ka, kb = index.get(int(round(a.t_s * 1e6))), index.get(int(round(b.t_s * 1e6)))
            if ka is None or kb is None:
                continue
            base_a_T_base_b = Pose2D(a.x_m, a.y_m, a.yaw_rad).compose(Pose2D(b.x_m, b.y_m, b.yaw_rad).inverse())
            true = b_T_l.inverse().compose(base_a_T_base_b).compose(b_T_l)
            ours = est[ka].inverse().compose(est[kb])
            dist = np.hypot(true.x_m, true.y_m)
            if dist > 3.0:
                checks.append((dist, np.hypot(ours.x_m - true.x_m, ours.y_m - true.y_m),
                               abs(float(wrap_angle(ours.yaw_rad - true.yaw_rad)))))
    if not checks:
        pytest.skip(f"seed {seed}: no object stood still while the ego drove > 3 m")
    c = np.array(checks)
    assert odo.n_failures <= 0.02 * len(frames)
    assert np.all(c[:, 1] / c[:, 0] < 0.01)
    assert np.all(np.rad2deg(c[:, 2]) < 0.5)

    # the whole drive against the true path (the traffic model replayed; /odom is no truth:
    # it is integrated from the true motion and still ends some % off)
    truth = [p.compose(b_T_l) for p in _true_base_poses("campus", 30.0, seed, quiet,
                                                      [f.stamp_s for f in frames])]
    path, end_err, yaw_err = _errors(est, truth)
    step = np.hypot(*np.diff(np.array([[t.x_m, t.y_m] for t in truth]), axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(step)])
    windows = []
    for i in range(len(frames)):  # every stretch of 50 m: error / length
        j = int(np.searchsorted(cum, cum[i] + 50.0))
        if j >= len(frames):
            break
        ours, true = est[i].inverse().compose(est[j]), truth[i].inverse().compose(truth[j])
        windows.append(np.hypot(ours.x_m - true.x_m, ours.y_m - true.y_m) / (cum[j] - cum[i]))
    assert path > 80
    assert end_err / path < 0.005  # measured 0.25 % over 103 m
    assert np.rad2deg(yaw_err) < 1.0
    assert max(windows) < 0.01


def _true_base_poses(scenario, duration_s, seed, cfg, stamps_s):
    """The ego's true base_link poses at ``stamps_s``: the simulator's traffic replayed (it is
    deterministic in its seed) and interpolated exactly as ``simulate_log`` does."""
    from trackstamp.sim import simulate as sim_mod
    from trackstamp.sim.agents import interpolate

    world, _ = sim_mod.make_world(scenario, duration_s, seed, cfg)
    traffic = world.traffic
    rel = np.asarray(stamps_s) - sim_mod.T0_NS * 1e-9
    prev, out, k = traffic.snapshot(), [], 0
    while k < rel.size:
        traffic.step()
        cur = traffic.snapshot()
        while k < rel.size and rel[k] < cur.t_s - 1e-12:
            out.append(sim_mod.ego_base_pose(interpolate(prev, cur, float(rel[k])), traffic))
            k += 1
        prev = cur
    return out


def test_bad_scans_repeated_stamps_and_gaps():
    rng = np.random.default_rng(8)
    walls, pillars = _world(rng)
    odo = ScanOdometry()
    poses = [Pose2D(-15.0 + 0.08 * k, -15.0, 0.0) for k in range(10)]
    scans = [cast(p, walls, pillars, stamp_s=k / RATE_HZ) for k, p in enumerate(poses)]
    for s in scans[:6]:
        odo.update(s, None)
    again = odo.update(scans[5], None)  # repeated stamp: same pose, velocity kept
    assert odo.last_converged
    assert again.x_m - poses[5].x_m + poses[0].x_m == pytest.approx(0.0, abs=0.02)
    empty = LaserScan(scans[6].stamp_s, -1.0, 0.01, np.zeros(0))
    odo.update(empty, None)
    assert not odo.last_converged
    # a 5 s gap: the prediction stops after max_prediction_s, registration still recovers
    late = cast(poses[9], walls, pillars, stamp_s=5.0)
    pose = odo.update(late, None)
    assert odo.last_converged
    assert pose.x_m == pytest.approx(poses[9].x_m - poses[0].x_m, abs=0.05)  # odom = first laser frame

