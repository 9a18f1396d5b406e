"""Motion chains of car-sized measurements (MotionChains' ``large_max_radius_m``): a car driving
off part of its old outline moves; a wall's or a parked car's visible part sliding along it, whose
old outline still returns the laser, does not; off by default, and the options reach the tracker."""

import numpy as np

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D
from trackstamp.tracking.chains import MotionChains
from trackstamp.tracking.tracker import Tracker

RATE_HZ = 37.5
IDENTITY = Pose2D(0.0, 0.0, 0.0)


def _edge(a, b, step=0.1):
    n = max(int(np.hypot(*(np.subtract(b, a))) / step), 2)
    return np.linspace(a, b, n)


def _car(x_rear, y_near=1.1, length=4.4, width=1.8):
    """The returns of a car seen from the origin behind-right of it: its rear face (x = x_rear)
    and its near side (y = y_near), in beam order."""
    rear = _edge((x_rear, y_near + width), (x_rear, y_near))
    side = _edge((x_rear, y_near), (x_rear + length, y_near))[1:]
    return np.vstack([rear, side])


def _follow(chains, measurements, scans, radius=2.0):
    """One track's chain updated by ``measurements[k]`` (its returns, odom = base_link) in scans
    ``scans[k]`` (every return of the scan); the motion test at every scan."""
    out = []
    track = np.array([3])
    for k, (seg, scan) in enumerate(zip(measurements, scans, strict=True)):
        stamp = k / RATE_HZ
        chains.tick(1.0 / RATE_HZ)
        rows = chains.follow(stamp, track, np.array([True]), seg.mean(axis=0)[None], np.array([radius]))
        chains.keep_outlines(stamp, rows, seg, np.array([0, len(seg)]), np.array([0]))
        out.append(bool(chains.moving(stamp, rows, scan, IDENTITY)[0]))
    return out


def _scans(k_max, speed_mps):
    return [_car(8.0 + speed_mps * k / RATE_HZ) for k in range(k_max)]


def test_slow_car_moves_by_its_outline_only_when_large_chains_are_on():
    k = int(3 * RATE_HZ)
    cars = _scans(k, 0.8)
    res = _follow(MotionChains(large_max_radius_m=3.0), cars, cars)
    assert not any(res[: int(0.9 * RATE_HZ)])  # younger than the window
    assert np.mean(res[int(1.2 * RATE_HZ):]) > 0.9  # its old rear face is seen empty
    assert not any(_follow(MotionChains(), cars, cars))  # off (the shipped default): too large
    # its old centroid lies inside the car, hidden behind its rear face: the small test says no
    assert not any(_follow(MotionChains(max_radius_m=3.0), cars, cars))
    # too slow to leave its old outline behind within the window
    crawl = _scans(k, 0.2)
    assert not any(_follow(MotionChains(large_max_radius_m=3.0), crawl, crawl))


def test_sliding_visible_part_of_a_wall_or_parked_car_does_not_move():
    k = int(3 * RATE_HZ)
    t = np.arange(k) / RATE_HZ
    wall = _edge((-5.0, 4.0), (25.0, 4.0))
    # the visible stretch slides along the wall at 1 m/s (an occluder passing): the wall stays
    visible = [wall[(wall[:, 0] >= 5 + v) & (wall[:, 0] <= 9 + v)] for v in t]
    assert not any(_follow(MotionChains(large_max_radius_m=3.0), visible, [wall] * k))
    blind = {"large_max_radius_m": 3.0, "outline_min_vacated": 0.0, "outline_min_count": 0}
    assert any(_follow(MotionChains(**blind), visible, [wall] * k))  # the line test alone lets it through
    # a parked car whose visible part of its side grows as the ego drives by
    car = _car(8.0)
    seen = [car[: 19 + int(30 * min(v, 1.0))] for v in t / 2.5]
    assert not any(_follow(MotionChains(large_max_radius_m=3.0), seen, [car] * k))
    assert any(_follow(MotionChains(**blind), seen, [car] * k))


def test_large_chain_options_reach_the_tracker():
    cfg = TrackerConfig()
    assert cfg.chain_large_max_radius_m == 0  # measured and not kept (config.py)
    assert not Tracker.from_config(cfg, PersistencyConfig()).chains.large
    cfg = cfg.model_copy(update={"chain_large_max_radius_m": 3.0, "chain_outline_min_vacated": 0.4,
                                 "chain_large_min_p_dynamic": 0.1})
    tracker = Tracker.from_config(cfg, PersistencyConfig())
    assert tracker.chains.large and tracker.chains.large_max_radius_m == 3.0
    assert tracker.chains.outline_min_vacated == 0.4 and tracker.chain_large_min_p_dynamic == 0.1
