"""Motion detection: simulate known moving and static things, recover which returns move."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import expit, logit

from tests.perception.perception_scenes import box_outline, cast, room
from trackstamp.config import TrackstampConfig
from trackstamp.perception.motion import (
    MotionDetector,
    free_space_log_odds,
    mixed_pixels,
    pool_chains,
    receding_log_odds,
    vacated_gaps,
    valid_returns,
)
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


def _flickering_wall(dropout: float, seed: int, n: int = 40, walker: bool = False):
    """A robot driving at 0.7 m/s past a wall 4 m away (7.5 Hz, 270 deg, 11 m reach, as leg_tracker's
    negative_2.bag) whose stretch x in [-1, 2] m returns only part of the time: per scan, each run
    of 4 beams on it reads ``dropout`` (NaN: a driver's error code, or +inf: a no-return) with
    probability 0.45. With ``walker``, a walker crosses at 1.2 m/s in front of that stretch.
    Per scan: (P(dynamic), the returns in odom, on the stretch, on the walker)."""
    rng = np.random.default_rng(seed)
    hz = 7.5
    det = MotionDetector.from_config(TrackstampConfig().motion)
    wall = np.array([[-20.0, 4.0, 20.0, 4.0]])
    out = []
    for k in range(n):
        pose = Pose2D(-3.0 + 0.7 * k / hz, 0.0, 0.0)
        walker_x = -2.0 + 1.2 * k / hz
        discs = np.array([[walker_x, 2.5, 0.2]]) if walker else np.zeros((0, 3))
        scan = cast(pose, wall, discs, stamp_s=k / hz, n_beams=541, fov_rad=np.deg2rad(270), range_max_m=11.0,
                    noise_m=0.01, rng=rng)
        r = scan.ranges_m.copy()
        a = scan.angle_min_rad + scan.angle_increment_rad * np.arange(r.size)
        with np.errstate(invalid="ignore"):
            on_wall = np.isfinite(r) & (np.abs(r * np.sin(a) - 4.0) < 0.05)
        stretch = on_wall & (np.abs(pose.x_m + r * np.cos(a) - 0.5) < 1.5)
        run = np.arange(r.size) // 4
        r[stretch & (rng.random(run[-1] + 1) < 0.45)[run]] = dropout
        scan = LaserScan(scan.stamp_s, scan.angle_min_rad, scan.angle_increment_rad, r, 0.05, 11.0)
        p = det.update(scan, pose)
        pts, beams = valid_returns(scan)
        po = pose.apply(pts)
        out.append((p, po, stretch[beams], np.hypot(po[:, 0] - walker_x, po[:, 1] - 2.5) < 0.3))
    return out


@pytest.mark.parametrize("seed", [1, 2])
def test_a_surface_returning_part_of_the_time_is_not_motion(seed):
    """Session 24 (issue 4, negative_2.bag): a beam reading an error code measured nothing, so an
    earlier scan whose beam there did so gives no evidence (NaN); read as a no-return (+inf, as
    the reader did before) the returns of the flickering stretch look like something appearing
    in free space, and chain pooling spreads them over the wall."""
    flagged = {}
    for name, dropout in (("no-return", np.inf), ("no measurement", np.nan)):
        out = _flickering_wall(dropout, seed)[5:]
        on = np.concatenate([p[s] for p, _, s, _ in out])
        rest = np.concatenate([p[~s] for p, _, s, _ in out])
        assert on.size > 500
        flagged[name] = (np.mean(on > 0.6), np.mean(rest > 0.6))
    assert flagged["no-return"][0] > 0.15 and flagged["no-return"][1] > 0.01
    assert flagged["no measurement"] == (0.0, 0.0)


@pytest.mark.parametrize("seed", [1, 2])
def test_a_walker_in_front_of_a_flickering_surface_is_still_motion(seed):
    """The walker crossing in front of the flickering stretch stays dynamic (mean P of its returns
    > 0.6) in at least 90 % of the scans: the earlier scans in which the wall behind it returned
    saw it free. Those whose earlier beams there all read error codes give it nothing (2 of 35
    scans here; with +inf there, none)."""
    out = _flickering_wall(np.nan, seed, walker=True)[5:]
    means = np.array([p[w].mean() for p, _, _, w in out if w.sum() >= 3])
    assert means.size >= 30
    assert np.mean(means > 0.6) >= 0.9 and np.median(means) > 0.85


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

    p_off, on = run(MotionDetector(max_object_speed_mps=0.0))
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


def _street_with_lead_car(det, seed, n=40, v_ego=8.0, v_lead=10.0):
    """The ego drives down a street between two long walls (seen at grazing incidence ahead)
    behind a car driving away in its lane; returns P and masks (car, walls) of the last scan."""
    rng = np.random.default_rng(seed)
    walls = np.array([[-50.0, 6.0, 200.0, 6.0], [-50.0, -5.0, 200.0, -5.0]])
    for k in range(n):
        t = k / RATE_HZ
        pose = Pose2D(v_ego * t, 0.3 * np.sin(t), 0.02 * np.sin(2 * t))
        car_x = 12.2 + v_lead * t
        scan = cast(pose, np.vstack([walls, box_outline(car_x, 0.0, 0.0, 4.4, 1.8)]), np.zeros((0, 3)),
                    stamp_s=t, noise_m=0.015, rng=rng)
        p = det.update(scan, pose)
    pts = pose.apply(valid_returns(scan)[0])
    on_car = (np.abs(pts[:, 1]) < 1.0) & (pts[:, 0] > car_x - 2.4)
    return p, on_car, ~on_car


@pytest.mark.parametrize("seed", [31, 32])
def test_lead_car_receding_is_flagged_grazing_walls_are_not(seed):
    p_off, car, _ = _street_with_lead_car(MotionDetector(max_object_speed_mps=0.0), seed)
    assert car.sum() >= 10
    assert np.median(p_off[car]) < 0.55  # the free-space test alone cannot see it
    p, car, walls = _street_with_lead_car(MotionDetector.from_config(TrackstampConfig().motion), seed)  # default
    assert np.median(p[car]) > 0.8
    assert walls.sum() > 200 and np.mean(p[walls] > 0.6) < 0.005


@pytest.mark.parametrize("speed_mps", [1.5, 2.5])
def test_pedestrian_walking_straight_away_is_flagged(speed_mps):
    seed = 7
    rng = np.random.default_rng(seed)
    pose = Pose2D(0.0, 0.0, 0.0)

    def run(det):
        for k in range(40):
            c = 4.0 + speed_mps * k / RATE_HZ
            scan = cast(pose, room(20.0), np.array([[c, 0.5, 0.25]]), stamp_s=k / RATE_HZ, noise_m=0.015, rng=rng)
            p = det.update(scan, pose)
        pts, _ = valid_returns(scan)
        return p, np.hypot(pts[:, 0] - c, pts[:, 1] - 0.5) < 0.4

    p_off, on = run(MotionDetector(max_object_speed_mps=0.0))
    assert on.sum() >= 5 and np.median(p_off[on]) < 0.5
    p, on = run(MotionDetector(max_object_speed_mps=15.0))
    assert np.median(p[on]) > 0.7
    assert np.mean(p[~on] > 0.6) == 0.0


@pytest.mark.parametrize("seed", [41, 42])
def test_background_revealed_behind_crossing_pedestrians_is_not_receding(seed):
    """Pedestrians crossing 1 m in front of a wall: the wall they uncover lies behind earlier
    returns that are now vacated, within any speed bound, but the gap does not grow with the
    earlier scan's age. One-scan evidence calls it receding; the trail fit does not."""
    rng = np.random.default_rng(seed)
    wall = np.array([[12.0, -20.0, 12.0, 20.0]])
    dets = {"fit": MotionDetector(max_object_speed_mps=15.0),
            "one_scan": MotionDetector(max_object_speed_mps=15.0, min_receding_scans=1, recede_tolerance_m=1e3)}
    on_wall = {k: [] for k in dets}
    for k in range(45):
        t = k / RATE_HZ
        pose = Pose2D(2.0 * t, 0.0, 0.0)
        peds = np.array([[11.0, -3 + 1.5 * t, 0.25], [10.5, 4 - 1.4 * t, 0.25], [11.2, 1.0 + 1.2 * t, 0.3]])
        scan = cast(pose, wall, peds, stamp_s=t, noise_m=0.015, rng=rng)
        wall_pts = pose.apply(valid_returns(scan)[0])[:, 0] > 11.8
        for name, det in dets.items():
            p = det.update(scan, pose)
            if k > 20:
                on_wall[name].append(p[wall_pts])
    frac = {k: np.mean(np.concatenate(v) > 0.6) for k, v in on_wall.items()}
    assert frac["one_scan"] > 0.04
    assert frac["fit"] < 0.01


def test_mixed_pixel_is_never_a_vacated_front():
    """An earlier scan's mixed pixel (between a pillar's edge and the wall) is gone in the
    current scan: counted as vacated it would put the wall behind it 'receding'."""
    prev = cast(Pose2D.identity(), np.array([[12.0, -20.0, 12.0, 20.0]]), np.array([[6.0, 1.0, 0.3]]),
                stamp_s=0.0)
    r = prev.ranges_m.copy()
    edge = int(np.flatnonzero(r < 8.0).max()) + 1
    r[edge] = 0.5 * (r[edge - 1] + r[edge + 1])
    prev = LaserScan(0.0, prev.angle_min_rad, prev.angle_increment_rad, r, prev.range_min_m, prev.range_max_m)
    cur = cast(Pose2D.identity(), np.array([[12.0, -20.0, 12.0, 20.0]]), np.array([[6.0, 1.0, 0.3]]),
               stamp_s=0.1)
    pts, beams = valid_returns(cur)
    prev_pts, _ = valid_returns(prev)
    kw = dict(free_margin_m=0.3, neighbour_beams=0)
    all_ok = vacated_gaps(cur, beams, [Pose2D.identity()], [prev_pts], [np.ones(len(prev_pts), bool)], **kw)
    i = int(np.flatnonzero(beams == edge)[0])
    assert np.isfinite(all_ok[0, i]) and all_ok[0, i] > 2.0
    assert np.isfinite(all_ok[0]).sum() == 1
    front_ok = ~mixed_pixels(prev, 0.3)
    assert not front_ok[int(np.flatnonzero(valid_returns(prev)[1] == edge)[0])]
    assert np.all(np.isinf(vacated_gaps(cur, beams, [Pose2D.identity()], [prev_pts], [front_ok], **kw)))


def test_receding_log_odds_needs_a_trail_of_one_speed():
    lags = np.array([0.15, 0.3, 0.45])
    v = 4.0
    gaps = np.column_stack([
        v * lags,  # a receding object: every earlier scan, one speed
        [0.8, 0.8, 0.8],  # revealed background: the same gap at every age
        [np.inf, np.inf, v * 0.45],  # one earlier scan only
        [np.inf, 1.5 * 0.3, 1.5 * 0.45],  # slow walker: the last scan too recent to clear the margin
        v * lags,  # receding, but the oldest scan saw the spot occupied at this range
        [0.6, 1.2, 9.0],  # the oldest gap beyond max_object_speed * lag: two consistent scans remain
    ])
    seen = np.ones(gaps.shape, bool)
    p_occl = np.where(np.isfinite(gaps), 1.0, 0.0)
    p_same = np.zeros(gaps.shape)
    p_same[0, 3] = 0.9
    p_same[2, 4] = 0.9
    lo = receding_log_odds(gaps, lags, seen, p_occl, p_same, log_odds_recede=1.0, max_object_speed_mps=15.0,
                           free_margin_m=0.3, recede_tolerance_m=0.1, recede_tolerance_fraction=0.05)
    np.testing.assert_allclose(lo, [3.0, 0.0, 0.0, 2.0, 0.0, 2.0])


def _window_reference(scan: LaserScan, w: int, reach: float, pad_off_field: float):
    """Per beam, by the definition: min range over the beam and its w neighbours on each side
    (wrapping on a full circle, else off-field neighbours count as ``pad_off_field`` or are left
    out when it is None), no-returns at ``reach``; and whether all of them are no-returns."""
    r = scan.ranges_m
    n = r.size
    full = n * abs(scan.angle_increment_rad) >= 2 * np.pi - 0.5 * abs(scan.angle_increment_rad)
    nr = ~(np.isfinite(r) & (r > 0))
    rr = np.where(nr, reach, r)
    mins, alls = np.empty(n), np.empty(n, bool)
    for i in range(n):
        vals, flags = [], []
        for k in range(i - w, i + w + 1):
            if full:
                vals.append(rr[k % n])
                flags.append(nr[k % n])
            elif 0 <= k < n:
                vals.append(rr[k])
                flags.append(nr[k])
            elif pad_off_field is not None:
                vals.append(pad_off_field)
        mins[i], alls[i] = min(vals), all(flags)
    return mins, alls


@pytest.mark.parametrize("seed", [3, 4])
def test_window_ranges_match_their_definition_on_partial_and_full_scans(seed):
    from trackstamp.perception.motion import window_ranges

    rng = np.random.default_rng(seed)
    for n, fov, w in [(361, np.pi, 1), (360, 2 * np.pi, 1), (360, 2 * np.pi, 3), (5, np.pi, 2), (4, 2 * np.pi, 3),
                      (181, np.pi, 0)]:
        r = rng.uniform(0.5, 20.0, n)
        r[rng.random(n) < 0.2] = np.inf
        inc = fov / (n - 1) if fov < 2 * np.pi else 2 * np.pi / n
        scan = LaserScan(0.0, -0.5 * fov, inc, r, 0.05, 30.0)
        got = window_ranges(scan, w, 30.0)
        ref = _window_reference(scan, w, 30.0, None)
        np.testing.assert_array_equal(got[0], ref[0])
        np.testing.assert_array_equal(got[1], ref[1])


def _vacated_reference(cur: LaserScan, cur_beams, prev_T_curs, prev_pts, w, margin):
    """vacated_gaps by its definition, one earlier return at a time."""
    n = cur.n_beams
    full = n * abs(cur.angle_increment_rad) >= 2 * np.pi - 0.5 * abs(cur.angle_increment_rad)
    wmin, _ = _window_reference(cur, w, cur.range_max_m, 0.0)
    gap = np.full((len(prev_T_curs), cur_beams.size), np.inf)
    for r_i, (pose, pts) in enumerate(zip(prev_T_curs, prev_pts, strict=True)):
        front = np.full(n, -np.inf)
        for q in pose.inverse().apply(pts):
            rng_e = float(np.hypot(*q))
            ang = (np.arctan2(q[1], q[0]) - (cur.angle_min_rad + cur.angle_increment_rad * 0.5 * (n - 1)) + np.pi) \
                % (2 * np.pi) - np.pi
            b = int(np.rint(0.5 * (n - 1) + ang / cur.angle_increment_rad))
            if not full and not 0 <= b < n:
                continue
            b %= n
            if wmin[b] > rng_e + margin:
                for k in range(b - w, b + w + 1):
                    if full or 0 <= k < n:
                        front[k % n] = max(front[k % n], rng_e)
        for j, beam in enumerate(cur_beams):
            if np.isfinite(front[beam]) and front[beam] < cur.ranges_m[beam]:
                gap[r_i, j] = cur.ranges_m[beam] - front[beam]
    return gap


@pytest.mark.parametrize("fov", [np.pi, 2 * np.pi])
def test_vacated_gaps_match_their_definition(fov):
    """Walkers in a room seen by three earlier scans from moving poses: the vectorised gaps (fronts
    gathered per centre beam, then spread) equal the one-return-at-a-time definition, also
    across the seam of a full-circle scan."""
    rng = np.random.default_rng(21)
    n = 181 if fov < 2 * np.pi else 180
    poses = [Pose2D(0.3 * k, 0.1 * k, 0.05 * k) for k in range(4)]
    walkers = rng.uniform(-6, 6, (12, 2))
    vel = rng.normal(0, 8.0, (12, 2))
    scans = []
    for k, pose in enumerate(poses):
        discs = np.column_stack([walkers + vel * 0.1 * k, np.full(12, 0.3)])
        scans.append(cast(pose, room(), discs, stamp_s=0.1 * k, n_beams=n, fov_rad=fov, noise_m=0.01, rng=rng))
    cur, cur_pose = scans[-1], poses[-1]
    _, beams = valid_returns(cur)
    prev_T_curs = [p.inverse().compose(cur_pose) for p in poses[:-1]]
    prev_pts = [valid_returns(s)[0] for s in scans[:-1]]
    for w in (0, 1, 2):
        got = vacated_gaps(cur, beams, prev_T_curs, prev_pts, [None] * 3, free_margin_m=0.3, neighbour_beams=w)
        ref = _vacated_reference(cur, beams, prev_T_curs, prev_pts, w, 0.3)
        np.testing.assert_array_equal(got, ref)
        assert np.isfinite(got).sum() > 5  # the walkers left vacated fronts


def test_motion_detector_flags_a_walker_crossing_the_seam_of_a_full_circle_scan():
    """A 360° scan: a pedestrian walking across the beams at the back (bearing ±180°, where the
    beam indices wrap around) is flagged; the room's walls are not."""
    det = MotionDetector()
    n = 40
    poses = [Pose2D(0.0, 0.0, 0.0)] * n
    scenes = [(room(), np.array([[-4.0, -1.5 + 1.5 * k / RATE_HZ, 0.25]])) for k in range(n)]
    p, pts = _run(det, poses, scenes, n_beams=720, fov_rad=2 * np.pi)
    on_ped = np.hypot(pts[:, 0] + 4.0, pts[:, 1] - (-1.5 + 1.5 * (n - 1) / RATE_HZ)) < 0.35
    on_wall = np.max(np.abs(pts), axis=1) > 9.8
    assert on_ped.sum() >= 3
    assert np.sort(p[on_ped])[-3:].min() > 0.8
    assert np.mean(p[on_wall] > 0.6) < 0.01


def _pool_reference(points, lo, k, gap, min_lo):
    """Straightforward version of ``pool_chains``: loop over chains."""
    out = lo.copy()
    start = 0
    n = len(lo)
    for i in range(1, n + 1):
        if i == n or np.hypot(*(points[i] - points[i - 1])) >= gap:
            if i - start >= k:
                kth = np.sort(lo[start:i])[::-1][k - 1]
                if kth > min_lo:
                    out[start:i] = np.maximum(out[start:i], kth)
            start = i
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pool_chains_matches_its_definition(seed):
    rng = np.random.default_rng(seed)
    n = 300
    steps = np.where(rng.random(n) < 0.15, rng.uniform(0.3, 2.0, n), rng.uniform(0.0, 0.29, n))
    ang = rng.uniform(0, 2 * np.pi, n)
    points = np.cumsum(np.column_stack([steps * np.cos(ang), steps * np.sin(ang)]), axis=0)
    lo = rng.normal(0.0, 1.5, n)
    for k in (1, 2, 3, 5):
        got = pool_chains(points, lo, k=k, gap_m=0.3, min_log_odds=0.4)
        np.testing.assert_array_equal(got, _pool_reference(points, lo, k, 0.3, 0.4))
    np.testing.assert_array_equal(pool_chains(points, lo, k=0, gap_m=0.3, min_log_odds=0.4), lo)


def _car_beside_ego(det, seed, n=40, v=5.0, dx=2.5, parked=False):
    """The ego drives along a street (a wall on its left); a car drives beside it in the next
    lane at the ego's speed (``dx`` ahead, so its right side and rear face are in view), or is
    parked in that lane (``parked``: centred ``dx + 6.5`` m; the ego drives up beside it,
    seeing its rear face, then its side, from changing angles). Returns the last scan's P and
    masks (car, rest)."""
    rng = np.random.default_rng(seed)
    wall = np.array([[-50.0, 8.0, 200.0, 8.0]])
    for k in range(n):
        t = k / RATE_HZ
        pose = Pose2D(v * t, 0.0, 0.0)
        car_x = (dx + v * t) if not parked else dx + 6.5
        scan = cast(pose, np.vstack([wall, box_outline(car_x, -3.0, 0.0, 4.4, 1.8)]), np.zeros((0, 3)),
                    stamp_s=t, noise_m=0.015, rng=rng)
        p = det.update(scan, pose)
    pts = pose.apply(valid_returns(scan)[0])
    on_car = (np.abs(pts[:, 1] + 3.0) < 1.0) & (np.abs(pts[:, 0] - car_x) < 2.3)
    return p, on_car, ~on_car


@pytest.mark.parametrize("seed", [41, 42])
def test_car_beside_the_ego_at_its_speed_is_dynamic_with_chain_pooling(seed):
    """Its long side moves along itself (static evidence); its rear face recedes. Pooling the
    rigid chain makes the whole car dynamic; the wall stays static."""
    p_off, car, rest = _car_beside_ego(MotionDetector(pool_k=0), seed)
    assert car.sum() >= 15
    assert np.mean(p_off[car] > 0.6) < 0.5  # the side looks still to the free-space test
    p, car, rest = _car_beside_ego(MotionDetector(pool_k=3), seed)
    assert np.mean(p[car] > 0.6) > 0.95
    assert rest.sum() > 100 and np.mean(p[rest] > 0.6) == 0.0


@pytest.mark.parametrize("seed", [43, 44])
def test_parked_car_after_the_ego_passes_is_not_dynamic(seed):
    p, car, rest = _car_beside_ego(MotionDetector(pool_k=3), seed, n=60, parked=True)
    assert car.sum() >= 15
    assert np.mean(p[car] > 0.6) == 0.0
    assert np.mean(p[rest] > 0.6) == 0.0


def _slow_car(det, seed, v=0.5, n=60):
    """A static ego watches a car crossing 8 m ahead at ``v`` m/s in front of a far wall, beside a
    parked car. Returns the last scan's P and masks (moving car, parked car, rest)."""
    rng = np.random.default_rng(seed)
    wall = np.array([[-30.0, 20.0, 30.0, 20.0]])
    pose = Pose2D(0.0, 0.0, np.pi / 2)
    for k in range(n):
        t = k / RATE_HZ
        segs = np.vstack([wall, box_outline(-1.0 + v * t, 8.0, 0.0, 4.4, 1.8),
                          box_outline(-6.0, 8.0, 0.0, 4.4, 1.8)])
        scan = cast(pose, segs, np.zeros((0, 3)), stamp_s=t, noise_m=0.015, rng=rng)
        p = det.update(scan, pose)
    pts = pose.apply(valid_returns(scan)[0])
    cx = -1.0 + v * (n - 1) / RATE_HZ
    near = np.abs(pts[:, 1] - 8.0) < 1.2
    moving = near & (np.abs(pts[:, 0] - cx) < 2.5)
    parked = near & (np.abs(pts[:, 0] + 6.0) < 2.5)
    return p, moving, parked, ~(moving | parked)


@pytest.mark.parametrize("seed", [61, 62])
def test_slow_car_needs_a_longer_lag(seed):
    """At 0.5 m/s a car moves less than the 0.3 m free margin within the default lags (0.15-0.45 s):
    its leading face looks static. An earlier scan 0.9 s old saw that face's spot free."""
    p, moving, parked, rest = _slow_car(MotionDetector(), seed)
    assert moving.sum() >= 10 and parked.sum() >= 5
    assert np.mean(p[moving] > 0.6) < 0.3
    p2, moving, parked, rest = _slow_car(MotionDetector(long_lags_s=(0.9,)), seed)
    assert np.mean(p2[moving] > 0.6) > 0.9  # the leading face, then the chain
    assert np.mean(p2[parked] > 0.6) == 0.0
    assert np.mean(p2[rest] > 0.6) == 0.0


def _turning_with_sliding_odometry(det, seed, n=45, omega=0.6, speed=4.0, axle_m=1.4):
    """The ego turns on a circle; its laser sits where the vehicle's centre follows the path
    with its heading tangent there, so the laser point slides sideways by ``omega * axle_m``
    while the odometry integrates it as a unicycle (no sideways motion): a pose error that grows
    with the rotation, not the range. A room with pillars, all static. Returns the flagged share."""
    rng = np.random.default_rng(seed)
    radius = speed / omega
    pillars = np.array([[4.0, 6.0, 0.3], [-3.0, 5.0, 0.4], [6.0, -4.0, 0.3], [-6.0, -6.0, 0.5]])
    odom = np.zeros(3)
    prev = None
    flagged, total = 0, 0
    for k in range(n):
        t = k / RATE_HZ
        h = omega * t
        cx, cy = radius * np.sin(h) - 5.0, radius * (1.0 - np.cos(h)) - 5.0
        true = Pose2D(cx - axle_m * np.cos(h), cy - axle_m * np.sin(h), h)
        if prev is not None:
            rel = prev.inverse().compose(true)
            mid = odom[2] + 0.5 * rel.yaw_rad
            odom = odom + np.array([rel.x_m * np.cos(mid), rel.x_m * np.sin(mid), rel.yaw_rad])
        prev = true
        scan = cast(true, room(12.0), pillars, stamp_s=t, noise_m=0.015, rng=rng)
        p = det.update(scan, Pose2D(*odom))
        if k >= n - 10:
            flagged += int(np.sum(p > 0.6))
            total += p.size
    return flagged / total


@pytest.mark.parametrize("seed", [71, 72])
def test_margin_per_radian_absorbs_odometry_error_while_turning(seed):
    plain = _turning_with_sliding_odometry(MotionDetector(long_lags_s=(0.9,), margin_per_rad_m=0.0), seed)
    adapted = _turning_with_sliding_odometry(MotionDetector(long_lags_s=(0.9,), margin_per_rad_m=1.5), seed)
    assert plain > 0.3
    assert adapted < 0.1 * plain
    off = _turning_with_sliding_odometry(MotionDetector(margin_per_rad_m=0.0), seed)
    assert off > 0.1
    assert _turning_with_sliding_odometry(MotionDetector(), seed) < 0.25 * off  # on by default (0.5 m/rad)


def test_max_parallax_leaves_spots_seen_from_another_direction_without_evidence():
    """Two scans 0.15 s apart, the laser moved 3 m sideways. A walker appears 2.2 m from the second
    pose (seen 37 deg off from the first pose's direction to it) and another 15 m away (~10 deg):
    the earlier beams passed through both spots. With ``max_parallax_rad`` 0.35 the near one gets
    no evidence (the prior), the far one keeps it."""
    a, b = Pose2D(0.0, 0.0, np.pi / 2), Pose2D(3.0, 0.0, np.pi / 2)
    near, far = np.array([4.0, 2.0, 0.25]), np.array([6.0, 15.0, 0.25])

    def run(**kw):
        det = MotionDetector(n_previous_scans=1, max_object_speed_mps=0.0, pool_k=0, **kw)
        det.update(cast(a, room(20.0), np.zeros((0, 3)), stamp_s=0.0), a)
        scan = cast(b, room(20.0), np.vstack([near, far]), stamp_s=0.15)
        p = det.update(scan, b)
        pts = b.apply(valid_returns(scan)[0])
        on = [np.hypot(*(pts - d[:2]).T) < d[2] + 0.05 for d in (near, far)]
        return p, on

    p, (on_near, on_far) = run()
    assert on_near.sum() >= 5 and on_far.sum() >= 1
    assert np.all(p[on_near] > 0.7) and np.all(p[on_far] > 0.7)
    p, (on_near, on_far) = run(max_parallax_rad=0.35)
    np.testing.assert_allclose(p[on_near], 0.5)
    assert np.all(p[on_far] > 0.7)


def test_lag_options_from_config_and_reference_choice():
    cfg = TrackstampConfig().updated({"motion": {"n_previous_scans": 1, "long_lags_s": [0.45, 0.9],
                                                 "margin_per_rad_m": 1.5, "max_parallax_rad": 0.35}})
    det = MotionDetector.from_config(cfg.motion)
    assert det.long_lags_s == (0.45, 0.9) and det.margin_per_rad_m == 1.5 and det.max_parallax_rad == 0.35
    pose = Pose2D(0.0, 0.0, 0.0)
    for k in range(60):  # 1.6 s at 37.5 Hz: the buffer keeps what the oldest lag needs, no more
        det.update(cast(pose, room(), np.zeros((0, 3)), stamp_s=k / RATE_HZ), pose)
    stamp = 60 / RATE_HZ
    ages = sorted(stamp - p.scan.stamp_s for p in det._references(stamp))
    np.testing.assert_allclose(ages, [0.16, 0.453, 0.907], atol=0.01)
    assert stamp - det._buffer[0].scan.stamp_s < 0.9 + 0.2
    with pytest.raises(ValueError):
        MotionDetector(long_lags_s=(1.5,))  # beyond max_age_s
    np.testing.assert_allclose(det._margins([(1.0, 0.0, 0.2), (2.0, 0.0, -0.1)]).ravel(),
                               [det.free_margin_m + 0.3, det.free_margin_m + 0.15])
