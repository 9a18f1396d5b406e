"""Motion detection: simulate known moving and static things, recover which returns move."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import expit, logit

from tests.perception.perception_scenes import cast, room
from trackstamp.perception.motion import MotionDetector, free_space_log_odds, valid_returns
from trackstamp.records import LaserScan, Pose2D

RATE_HZ = 37.5


def _run(detector, poses, scenes, **cast_kw):
    """Feed scans; return the last scan's P(dynamic) and its points in odom."""
    out = None
    for k, (pose, (segs, discs)) in enumerate(zip(poses, scenes, strict=True)):
        scan = cast(pose, segs, discs, stamp_s=k / RATE_HZ, **cast_kw)
        p = detector.update(scan, pose)
        pts, _ = valid_returns(scan)
        out = (p, pose.apply(pts))
    return out


def _moving_robot(n: int, v: float = 2.0, w: float = 0.3) -> list[Pose2D]:
    t = np.arange(n) / RATE_HZ
    return [Pose2D(-5.0 + v * tk, -1.0, w * tk) for tk in t]


@pytest.mark.parametrize("seed", [11, 12])
def test_moving_pedestrian_flagged_static_world_not_with_ego_motion(seed):
    rng = np.random.default_rng(seed)
    n = 40
    poses = _moving_robot(n)
    pillars = np.array([[3.0, 4.0, 0.3], [6.0, -3.0, 0.4], [-2.0, 5.0, 0.25]])
    scenes = []
    for k in range(n):
        ped = np.array([[2.0 + 1.5 * k / RATE_HZ, 2.0, 0.25]])  # walking across at 1.5 m/s
        scenes.append((room(), np.vstack([pillars, ped])))
    det = MotionDetector()
    p, pts = _run(det, poses, scenes, noise_m=0.02, rng=rng)
    assert det.last_n_references == 3
    ped_now = scenes[-1][1][-1]
    on_ped = np.hypot(*(pts - ped_now[:2]).T) < ped_now[2] + 0.1
    assert on_ped.sum() >= 5
    # The leading side lies where earlier beams reached the far wall: strongly dynamic. The
    # trailing side overlaps the pedestrian's own earlier position (occupied or occluded then),
    # so it gets little or static evidence; the segment as a whole is dynamic.
    assert np.sort(p[on_ped])[-3:].min() > 0.8
    assert p[on_ped].mean() > 0.6
    static = ~on_ped
    assert np.mean(p[static] > 0.6) < 0.01
    assert np.median(p[static]) < 0.4

    # Without ego-motion compensation the static world would look like it moves.
    det_wrong = MotionDetector()
    p_wrong = None
    for k, (pose, (segs, discs)) in enumerate(zip(poses, scenes, strict=True)):
        scan = cast(pose, segs, discs, stamp_s=k / RATE_HZ, noise_m=0.02, rng=rng)
        p_wrong = det_wrong.update(scan, Pose2D.identity())
    assert np.mean(p_wrong > 0.6) > 5 * np.mean(p > 0.6)


def test_occlusion_boundary_gets_no_evidence():
    """Robot slides past a pillar: wall returns that earlier scans saw only through the pillar
    (occluded) keep the prior, the pillar's own edge returns are not dynamic."""
    n = 30
    poses = [Pose2D(0.0, -1.5 + 2.0 * k / RATE_HZ, 0.0) for k in range(n)]
    wall = np.array([[8.0, -10.0, 8.0, 10.0]])
    pillar = np.array([[3.0, 0.0, 0.5]])
    scenes = [(wall, pillar)] * n
    det = MotionDetector()
    p, pts = _run(det, poses, scenes)
    assert np.all(p < 0.6)
    # wall returns in the pillar's shadow from every pose a reference scan can come from
    in_shadow = pts[:, 0] > 7.5
    age = (n - 1 - np.arange(n - 1)) / RATE_HZ  # the detector's choice: ages nearest k * 0.15 s
    refs = {int(np.argmin(np.abs(age - k * det.scan_interval_s))) for k in (1, 2, 3)}
    for ref in (poses[j] for j in refs):
        rel = pts - np.array([ref.x_m, ref.y_m])
        c = pillar[0, :2] - np.array([ref.x_m, ref.y_m])
        half = np.arcsin(pillar[0, 2] / np.hypot(*c))
        in_shadow &= np.abs(np.arctan2(rel[:, 1], rel[:, 0]) - np.arctan2(c[1], c[0])) < half - 0.005
    assert in_shadow.sum() >= 2
    np.testing.assert_allclose(p[in_shadow], 0.5, atol=0.02)


def test_no_return_background_is_weaker_evidence():
    """In the open (no returns behind), a moving object gets the weaker no-return evidence."""
    n = 30
    poses = [Pose2D(0.0, 0.0, 0.0)] * n
    scenes = [(np.zeros((0, 4)), np.array([[10.0, -3.0 + 4.0 * k / RATE_HZ, 0.2]])) for k in range(n)]
    det = MotionDetector(p_hit=0.75, p_no_return=0.6)
    p, pts = _run(det, poses, scenes)
    assert det.last_n_references == 3
    expected = expit(3 * logit(0.6))
    assert p.size >= 3
    np.testing.assert_allclose(np.median(p), expected, atol=0.02)
    assert expected < expit(3 * logit(0.75))


def test_off_field_points_stay_at_prior():
    """After a quarter turn, returns outside every earlier 90-degree field get no evidence."""
    n = 25
    poses = [Pose2D(0.0, 0.0, min(k, 12) * (np.pi / 2) / 12) for k in range(n)]
    scenes = [(room(), np.zeros((0, 3)))] * n
    det = MotionDetector(prior=0.5)
    p = None
    for k in range(n):
        scan = cast(poses[k], *scenes[k], stamp_s=k / RATE_HZ, fov_rad=np.pi / 2, n_beams=91)
        p = det.update(scan, poses[k])
        if k == 13:  # first scan at the new heading: references at 0, 15, 52.5 degrees
            pts, _ = valid_returns(scan)
            bearing = np.arctan2(pts[:, 1], pts[:, 0])  # in the current laser frame
            unseen = bearing > np.deg2rad(9.0)  # beyond 97.5 deg in odom: no earlier field reached it
            assert unseen.sum() > 10
            np.testing.assert_allclose(p[unseen], 0.5, atol=1e-9)
    assert np.all(p < 0.6)


def test_vegetation_jitter_is_not_flagged():
    """A bush whose surface jitters by +-0.12 m from scan to scan stays mostly static."""
    seed = 5
    rng = np.random.default_rng(seed)
    n = 30
    pose = Pose2D(0.0, 0.0, 0.0)
    det = MotionDetector()
    for k in range(n):
        scan = cast(pose, room(), np.array([[6.0, 1.0, 1.0]]), stamp_s=k / RATE_HZ)
        r = scan.ranges_m.copy()
        bush = (r < 7.5) & np.isfinite(r)
        r[bush] += rng.uniform(-0.12, 0.12, bush.sum())
        scan = LaserScan(scan.stamp_s, scan.angle_min_rad, scan.angle_increment_rad, r,
                         scan.range_min_m, scan.range_max_m)
        p = det.update(scan, pose)
    on_bush = np.isfinite(r) & (r < 7.5)
    assert np.mean(p[on_bush[np.isfinite(r)]] > 0.6) < 0.05


def test_free_space_log_odds_cases():
    """One earlier beam, three cases: passed through, ended at the point, ended before it."""
    prev = LaserScan(0.0, -0.1, 0.1, np.array([10.0, 10.0, 10.0]), 0.05, 30.0)
    kw = dict(log_odds_hit=1.0, log_odds_static=-0.5, log_odds_no_return=0.3, free_margin_m=0.3,
              range_sigma_m=0.02, range_sigma_fraction=0.0)
    pts = np.array([[5.0, 0.0], [10.0, 0.0], [12.0, 0.0], [0.0, 5.0]])
    lo = free_space_log_odds(pts, Pose2D.identity(), prev, **kw)
    np.testing.assert_allclose(lo, [1.0, -0.5, 0.0, 0.0], atol=1e-6)
    prev_nr = LaserScan(0.0, -0.1, 0.1, np.array([np.inf, np.inf, np.inf]), 0.05, 30.0)
    lo_nr = free_space_log_odds(pts[:2], Pose2D.identity(), prev_nr, **kw)
    np.testing.assert_allclose(lo_nr, [0.3, 0.3], atol=1e-6)
    # a neighbour beam that hit at the point's range vetoes the free evidence (edge case)
    prev_edge = LaserScan(0.0, -0.1, 0.1, np.array([10.0, 10.0, 5.0]), 0.05, 30.0)
    assert free_space_log_odds(pts[:1], Pose2D.identity(), prev_edge, **kw)[0] < 0


def test_bad_input_scans():
    det = MotionDetector()
    pose = Pose2D.identity()
    empty = LaserScan(0.0, -1.0, 0.01, np.zeros(0))
    assert det.update(empty, pose).shape == (0,)
    nan_scan = LaserScan(0.2, -1.0, 0.01, np.array([np.nan, 1.0, -1.0, np.inf, 2.0]))
    p = det.update(nan_scan, pose)
    assert p.shape == (2,)
    all_inf = LaserScan(0.4, -1.0, 0.01, np.full(50, np.inf))
    assert det.update(all_inf, pose).shape == (0,)
    # changing length, repeated stamp, then time going backwards: no crash, right shapes
    longer = LaserScan(0.6, -1.0, 0.005, np.full(400, 3.0))
    assert det.update(longer, pose).shape == (400,)
    assert det.update(longer, pose).shape == (400,)
    back = LaserScan(0.1, -1.0, 0.01, np.full(200, 3.0))
    np.testing.assert_allclose(det.update(back, pose), 0.5)
    with pytest.raises(ValueError):
        MotionDetector(p_hit=1.0)


def test_receding_object_needs_the_receding_test():
    """A disc driving straight away: invisible to the free-space test, found by the receding one."""
    n = 30
    pose = Pose2D(0.0, 0.0, 0.0)

    def run(det):
        for k in range(n):
            scan = cast(pose, room(20.0), np.array([[5.0 + 2.0 * k / RATE_HZ, 0.0, 0.5]]), stamp_s=k / RATE_HZ)
            p = det.update(scan, pose)
        pts, _ = valid_returns(scan)
        return p, np.hypot(pts[:, 0] - (5.0 + 2.0 * (n - 1) / RATE_HZ), pts[:, 1]) < 0.6

    p_off, on = run(MotionDetector())
    assert on.sum() > 5
    assert np.all(p_off[on] <= 0.5 + 1e-9) and np.median(p_off[on]) > 0.45  # no evidence
    p_on, on = run(MotionDetector(max_object_speed_mps=12.0))
    assert np.median(p_on[on]) > 0.8
    assert np.all(p_on[~on] <= 0.5 + 1e-9)


def test_segment_dynamic_score():
    from trackstamp.perception.motion import segment_dynamic_score

    assert segment_dynamic_score(np.array([0.1, 0.9, 0.2, 0.8, 0.75])) == pytest.approx(0.75)
    assert segment_dynamic_score(np.array([0.3, 0.9])) == pytest.approx(0.3)
    assert segment_dynamic_score(np.zeros(0)) == 0.0


def test_mixed_pixels_get_no_evidence():
    """A beam straddling a pillar's edge returns a range between the pillar and the wall behind
    (a mixed pixel), at random scans: the free-space test alone calls it dynamic."""
    from trackstamp.perception.motion import mixed_pixels

    seed = 21
    rng = np.random.default_rng(seed)
    n = 60
    poses = [Pose2D(0.0, 0.0, 0.0)] * n
    wall = np.array([[12.0, -20.0, 12.0, 20.0]])
    pillar = np.array([[6.0, 1.0, 0.3]])
    # neighbour_beams=0: from a still sensor the +-1 beam guard would hide the edge; from a
    # moving one (the logs) the edge's bearing shifts between the scans compared
    det = MotionDetector(prior=0.5, neighbour_beams=0)
    det_off = MotionDetector(prior=0.5, neighbour_beams=0, mixed_pixel_jump_m=0.0)
    flagged_on = flagged_off = 0
    for k in range(n):
        scan = cast(poses[k], wall, pillar, stamp_s=k / RATE_HZ, noise_m=0.01, rng=rng)
        r = scan.ranges_m.copy()
        mixed_now = k % 4 == 3  # (the earlier scans compared, ~6, 11, 17 scans back, have none)
        if mixed_now:  # a mixed pixel beside the pillar, part way to the wall
            edge = int(np.flatnonzero(r < 8.0).max()) + 1
            w = rng.uniform(0.3, 0.7)
            r[edge] = w * r[edge - 1] + (1 - w) * r[edge + 1]
        scan = LaserScan(scan.stamp_s, scan.angle_min_rad, scan.angle_increment_rad, r,
                         scan.range_min_m, scan.range_max_m)
        p_on, p_off = det.update(scan, poses[k]), det_off.update(scan, poses[k])
        if mixed_now and k > 17:
            _, beams = valid_returns(scan)
            mp = mixed_pixels(scan, 0.3)
            i = int(np.flatnonzero(beams == edge)[0])
            near_pillar = np.abs(beams - edge) <= 10
            assert mp[i] and mp[near_pillar].sum() == 1  # (the grazing ends of the wall are flagged too)
            flagged_on += int(p_on[i] > 0.6)
            flagged_off += int(p_off[i] > 0.6)
            assert np.all(p_on < 0.6)
    assert flagged_off >= 8 and flagged_on == 0
