"""The ego moves as a car: its rear axle (base_link) goes along its heading, never sideways, so
noiseless dead reckoning from forward speed and yaw rate reproduces the true pose, also in turns."""

import numpy as np
import pytest

from trackstamp.config import SimConfig
from trackstamp.io.rosbag import open_log
from trackstamp.sim import ego as ego_mod
from trackstamp.sim import simulate as sim_mod
from trackstamp.sim import simulate_log
from trackstamp.sim.agents import interpolate

RATE_HZ = 37.5
NOISELESS = SimConfig(odom_scale_sigma=0.0, odom_yaw_bias_sigma_radps=0.0, odom_speed_noise_mps=0.0,
                      odom_yaw_rate_noise_radps=0.0)


def _true_base_poses(scenario: str, duration_s: float, seed: int, stamps_s: np.ndarray):
    """base_link at ``stamps_s`` (s from the log start), made as ``simulate_log`` makes it;
    also the ego's body centre at every traffic step with the base pose there."""
    world, _ = sim_mod.make_world(scenario, duration_s, seed, SimConfig())
    tr = world.traffic
    prev, out, centres, k = tr.snapshot(), [], [], 0
    while k < stamps_s.size:
        tr.step()
        cur = tr.snapshot()
        e = int(np.flatnonzero(cur.ids == 0)[0])
        centres.append((np.array([cur.x_m[e], cur.y_m[e], cur.yaw_rad[e]]), sim_mod.ego_base_pose(cur, tr)))
        while k < stamps_s.size and stamps_s[k] < cur.t_s - 1e-12:
            out.append(sim_mod.ego_base_pose(interpolate(prev, cur, float(stamps_s[k])), tr))
            k += 1
        prev = cur
    return out, centres


@pytest.fixture(scope="module")
def drive():
    """20 s of campus seed 5 at the scan rate: the ego turns left by 90 degrees at 10-14 s."""
    stamps = np.arange(int(20 * RATE_HZ)) / RATE_HZ
    poses, centres = _true_base_poses("campus", 20.0, 5, stamps)
    return stamps, poses, centres


def _steps(poses):
    rel = [a.inverse().compose(b) for a, b in zip(poses, poses[1:], strict=False)]
    return (np.array([r.x_m for r in rel]), np.array([r.y_m for r in rel]), np.array([r.yaw_rad for r in rel]))


def test_rear_axle_never_slips_sideways(drive):
    _, poses, _ = drive
    dx, dy, dyaw = _steps(poses)
    assert np.rad2deg(np.abs(dyaw).sum()) > 80  # the stretch really turns
    assert np.abs(dyaw).max() * RATE_HZ > 0.5  # at a car's yaw rates (rad/s)
    # velocity across the mean heading of each scan interval (a circular arc has none)
    lateral_mps = (-np.sin(dyaw / 2) * dx + np.cos(dyaw / 2) * dy) * RATE_HZ
    forward_mps = np.hypot(dx, dy) * RATE_HZ
    assert forward_mps.max() > 5.0
    assert np.abs(lateral_mps).max() < 0.02  # was up to 1.4 m/s: yaw rate x rear axle to centre


def test_body_centre_is_ahead_of_the_rear_axle(drive):
    """The traffic model's ego (what other agents see) and base_link are one rigid car."""
    _, _, centres = drive
    for c, base in centres:
        h = base.yaw_rad
        expect = [base.x_m + ego_mod.REAR_AXLE_TO_CENTRE_M * np.cos(h), base.y_m + ego_mod.REAR_AXLE_TO_CENTRE_M * np.sin(h)]
        np.testing.assert_allclose(c[:2], expect, atol=1e-9)
        assert c[2] == pytest.approx(h, abs=1e-9)


def test_noiseless_dead_reckoning_is_exact_through_turns(drive):
    _, poses, _ = drive
    dt = 1.0 / RATE_HZ
    for i0, i1 in ((int(6 * RATE_HZ), int(19 * RATE_HZ)), (int(10 * RATE_HZ), int(15 * RATE_HZ))):
        odo = ego_mod.Odometry(np.random.default_rng(0), 0.0, 0.0, 0.0, 0.0)
        for i in range(i0 + 1, i1 + 1):
            v, w = ego_mod.wheel_motion(poses[i - 1], poses[i], dt)
            est, _, _ = odo.update(dt, v, w)
        true = poses[i0].inverse().compose(poses[i1])
        assert abs(true.yaw_rad) > np.deg2rad(80)
        assert np.hypot(true.x_m, true.y_m) > 12
        assert np.hypot(est.x_m - true.x_m, est.y_m - true.y_m) < 0.01  # was ~2 m per turn
        assert abs(est.yaw_rad - true.yaw_rad) < 1e-6


def test_written_odometry_without_noise_is_the_true_pose(tmp_path):
    """End to end: /odom of a log simulated with noiseless odometry follows base_link (the
    frame that the scans, the laser mount and the ground truth are in) through a turn."""
    out = tmp_path / "log"
    simulate_log(out, scenario="campus", duration_s=20.0, seed=5, config=NOISELESS, camera=False)
    with open_log(out) as lg:
        frames = [(f.stamp_s, f.odom_T_base) for f in lg.frames()]
    stamps = np.array([t for t, _ in frames]) - sim_mod.T0_NS * 1e-9
    truth, _ = _true_base_poses("campus", 20.0, 5, stamps)
    t0, o0 = truth[0], frames[0][1]
    err = []
    for (_, odom), true in zip(frames, truth, strict=True):
        a, b = o0.inverse().compose(odom), t0.inverse().compose(true)
        err.append(np.hypot(a.x_m - b.x_m, a.y_m - b.y_m))
    turned = t0.inverse().compose(truth[-1]).yaw_rad
    assert abs(turned) > np.deg2rad(80)
    assert max(err) < 0.02  # the standstill dead band of the encoders aside, exact (was metres)
