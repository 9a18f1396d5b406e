"""The vehicle's own returns (perception/self_returns.py): found while the vehicle moves, never on
a moving or static world thing, and left out of the front end's segments."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.config import TrackstampConfig
from trackstamp.perception.self_returns import SelfReturnMask
from trackstamp.records import LaserScan, Pose2D

N_BEAMS = 181
BODY = np.arange(0, 6)  # the beams that see the vehicle's bumper


def _scan(k: int, ranges: np.ndarray) -> LaserScan:
    return LaserScan(0.1 * k, -np.pi / 2, np.pi / (N_BEAMS - 1), ranges, 0.05, 30.0)


def _ranges(rng, k: int, x_m: float) -> np.ndarray:
    """A wall 20 m ahead that the vehicle drives towards (``x_m`` travelled), the bumper at 0.4 m
    on ``BODY`` (1 cm noise, a glimpse past it in 10 % of the scans, dropouts in 5 %)."""
    ang = -np.pi / 2 + np.arange(N_BEAMS) * np.pi / (N_BEAMS - 1)
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(ang) > 0.05, (20.0 - x_m) / np.cos(ang), np.inf)
    r[r > 30] = np.inf
    body = 0.4 + 0.01 * rng.standard_normal(BODY.size)
    past = rng.random(BODY.size) < 0.1
    body[past] = 5.0
    body[rng.random(BODY.size) < 0.05] = np.inf
    r[BODY] = body
    return r


def test_bumper_found_while_driving_and_nothing_else(rng):
    mask = SelfReturnMask()
    found = []
    for k in range(100):
        x = 0.1 * k
        r = _ranges(rng, k, x)
        own = mask.update(_scan(k, r), Pose2D(x, 0.0, 0.0))
        own = np.zeros(N_BEAMS, bool) if own is None else own.copy()
        assert not own[BODY.size:].any(), f"scan {k}: a wall return taken for the vehicle"
        assert not own[r > 1.0].any(), f"scan {k}: a glimpse past the bumper taken for it"
        if k == 0:
            assert not own.any(), "found before anything was learned"
        found.append(own[BODY] | ~(r[BODY] <= 1.0))
    # after ~2.4 m of travel (memory 4 m, share 0.4 of returns 90 % on the bumper) every one is found
    assert np.all(found[60:]), "bumper returns missed after 6 m of travel"


def test_still_vehicle_learns_nothing(rng):
    mask = SelfReturnMask()
    for k in range(200):
        r = _ranges(rng, k, 0.0)
        r[50] = 0.6 + 0.005 * rng.standard_normal()  # someone standing beside the still vehicle
        assert mask.update(_scan(k, r), Pose2D(3.0, 1.0, 0.2)) is None


def test_walker_alongside_is_not_the_vehicle(rng):
    """A walker keeping pace 0.7 m beside the laser: the legs swing, the range does not hold."""
    mask = SelfReturnMask()
    for k in range(150):
        x = 0.14 * k
        r = _ranges(rng, k, 0.0)
        r[40:43] = 0.7 + 0.3 * np.sin(2 * np.pi * 0.9 * 0.1 * k)  # a leg's range through the gait
        own = mask.update(_scan(k, r), Pose2D(x, 0.0, 0.0))
        if own is not None:
            assert not own[40:43].any(), f"scan {k}: the walker taken for the vehicle"


def test_something_stepping_in_front_of_the_bumper_is_kept(rng):
    mask = SelfReturnMask()
    for k in range(80):
        mask.update(_scan(k, _ranges(rng, k, 0.1 * k)), Pose2D(0.1 * k, 0.0, 0.0))
    r = _ranges(rng, 80, 8.0)
    r[BODY] = 0.4
    r[2] = 0.15  # a hand in front of the bumper
    own = mask.update(_scan(80, r), Pose2D(8.0, 0.0, 0.0))
    assert own is not None and own[[0, 1, 3, 4, 5]].all() and not own[2]


def test_a_scan_of_another_length_starts_anew(rng):
    mask = SelfReturnMask()
    for k in range(80):
        mask.update(_scan(k, _ranges(rng, k, 0.1 * k)), Pose2D(0.1 * k, 0.0, 0.0))
    assert mask.n_own_last > 0
    short = LaserScan(8.0, -np.pi / 2, np.pi / 90, np.full(91, 0.4), 0.05, 30.0)
    assert mask.update(short, Pose2D(8.1, 0.0, 0.0)) is None


@pytest.mark.parametrize("bad", [{"max_range_m": 0.0}, {"bin_m": np.nan}, {"min_share": 1.5},
                                 {"memory_m": -1.0}])
def test_bad_parameters(bad):
    with pytest.raises(ValueError):
        SelfReturnMask(**bad)


def test_off_by_config():
    cfg = TrackstampConfig().updated({"self_returns": {"enabled": False}})
    assert SelfReturnMask.from_config(cfg.self_returns) is None
    assert isinstance(SelfReturnMask.from_config(TrackstampConfig().self_returns), SelfReturnMask)


def test_negative_2_edge_beams_are_the_robot(shared_data):
    """leg_tracker's negative_2.bag: three 270 deg lasers on a robot driving among no people; the
    beams at the edges of each field see the robot (0.12-0.88 m on nearly every scan). With a
    stand-in motion (the bag has no pose; 0.09 m a scan, the robot's ~0.67 m/s at 7.5 Hz) the mask
    finds most of those returns and none in the middle of the field."""
    from trackstamp.io.rosbag import open_log

    bag = shared_data / "real" / "leg_tracker" / "negative_2.bag"
    for topic in ("/left_scan", "/rear_scan", "/right_scan"):
        cfg = TrackstampConfig().updated({"reader": {"topics": {"scan": topic}}})
        mask = SelfReturnMask.from_config(cfg.self_returns)
        edge_near = edge_own = middle_near = middle_own = 0
        with open_log(bag, cfg.reader) as lg:
            for k, fr in enumerate(lg.frames()):
                own = mask.update(fr.scan, Pose2D(0.09 * k, 0.0, 0.0))
                r = fr.scan.ranges_m
                edge = np.zeros(r.size, bool)
                edge[:40] = edge[-40:] = True  # ~14 deg each side
                if k >= 40:
                    near = np.isfinite(r) & (r <= 1.0) & edge
                    edge_near += near.sum()
                    middle_near += (np.isfinite(r) & (r <= 1.0) & ~edge).sum()
                    if own is not None:
                        edge_own += (own & near).sum()
                        middle_own += (own & ~edge).sum()
        print(topic, "edge", edge_own, "/", edge_near, "middle", middle_own, "/", middle_near)
        # the stand-in motion goes on where the robot stood: a few near world returns then
        assert middle_own <= 0.01 * middle_near, topic
        assert edge_own >= 0.8 * edge_near, (topic, edge_own, edge_near)


@pytest.mark.parametrize("bag", ["overtakes", "parallel", "overtake_ego", "overtake_red", "intersection"])
def test_datmo_car_beside_the_laser_is_not_the_ego(shared_data, bag):
    """The datmo scale car drives 0.3-0.7 m beside the laser (from the start on parallel.bag): with
    the ego's motion-capture pose, none of its returns, nor any other, is taken for the ego's own."""
    from trackstamp.config import ReaderConfig, TopicsConfig
    from trackstamp.io.rosbag import open_log

    mask = SelfReturnMask.from_config(TrackstampConfig().self_returns)
    fired = 0
    with open_log(shared_data / "real" / "datmo" / f"{bag}.bag", ReaderConfig(topics=TopicsConfig(pose="/ego_pose"))) as lg:
        base_T_laser = lg.calibration.base_T_laser.to_pose2d()
        for fr in lg.frames():
            mask.update(fr.scan, fr.odom_T_base.compose(base_T_laser))
            fired += mask.n_own_last
    assert fired == 0


@pytest.mark.slow
def test_negative_2_front_end_tracks_no_robot_part(shared_data):
    """The front end on negative_2's left laser (no pose: scan odometry), with and without the mask:
    once the robot has driven a few metres (after 10 s), its own parts 0.12 m from the laser give
    (almost) no observation any more, and fewer tracks end persistent (session 23: 248 -> 9 rows
    within 0.3 m, 23 -> 19 persistent tracks)."""
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.run import stream_log

    bag = shared_data / "real" / "leg_tracker" / "negative_2.bag"
    a = load_default_profile().transition_array()
    near, persistent = {}, {}
    for enabled in (False, True):
        cfg = TrackstampConfig().updated({"reader": {"topics": {"scan": "/left_scan"}},
                                          "self_returns": {"enabled": enabled}})
        res = stream_log(bag, cfg, a, use_camera=False)
        obs = res.observations
        late = obs["t_s"].to_numpy() - obs["t_s"].min() > 10.0
        near[enabled] = int((late & (np.hypot(obs["x_m"], obs["y_m"]).to_numpy() < 0.3)).sum())
        persistent[enabled] = sum(t.persistent for t in res.collector.summaries)
    print("rows within 0.3 m after 10 s", near, "persistent tracks", persistent)
    assert near[False] >= 100
    assert near[True] <= 0.1 * near[False]
    assert persistent[True] < persistent[False]
