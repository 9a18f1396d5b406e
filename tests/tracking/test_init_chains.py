"""Motion chains (tracker.MotionChains) and chain_redetect_all built on them: a track's chain of
measurements moving steadily passes the motion test, static, zigzagging, sliding or large things do
not; the shipped defaults reach the tracker and confirm a walker the motion detector rarely flags."""

import numpy as np

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D
from trackstamp.tracking.chains import MotionChains
from trackstamp.tracking.tracker import Tracker

RATE_HZ = 37.5
IDENTITY = Pose2D(0.0, 0.0, 0.0)


def _blob(centre, n=4, spread=0.1):
    """n returns on a short line across ``centre`` (a walker-sized segment)."""
    off = np.linspace(-spread, spread, n)
    return np.column_stack([np.full(n, centre[0]), centre[1] + off])


def _follow(chains, path, radius=0.15, background=None):
    """One track's chain updated along ``path`` (K, 2), one scan each; the motion test at every scan."""
    out = []
    track = np.array([7])
    for k, xy in enumerate(path):
        stamp = k / RATE_HZ
        chains.tick(1.0 / RATE_HZ)
        rows = chains.follow(stamp, track, np.array([True]), xy[None], np.array([radius]))
        assert rows[0] == 0 and len(chains) == 1  # the track keeps its one chain
        pts = _blob(xy) if background is None else np.vstack([_blob(xy), background])
        out.append(bool(chains.moving(stamp, rows, pts, IDENTITY)[0]))
    return out


def test_steady_walker_moves_and_static_clutter_does_not():
    rng = np.random.default_rng(0)
    k = np.arange(int(3 * RATE_HZ))
    walker = np.column_stack([10 + 1.2 * k / RATE_HZ, np.full(k.size, 3.0)]) + rng.normal(0, 0.02, (k.size, 2))
    res = _follow(MotionChains(), walker)
    assert not any(res[: int(0.9 * RATE_HZ)])  # younger than the window
    assert np.mean(res[int(1.2 * RATE_HZ):]) > 0.9
    clutter = np.array([8.0, -2.0]) + rng.normal(0, 0.05, (k.size, 2))
    assert not any(_follow(MotionChains(), clutter))


def test_zigzag_and_sliding_onto_a_seen_place_fail():
    k = np.arange(int(3 * RATE_HZ))
    t = k / RATE_HZ
    zig = np.column_stack([10 + 1.0 * t, 3.0 + 0.4 * np.sign(np.sin(2 * np.pi * t))])
    assert not any(_follow(MotionChains(), zig))
    # a small thing whose old place still returns the laser (a wall's visible end sliding)
    slide = np.column_stack([10 + 1.0 * t, np.full(k.size, 3.0)])
    wall = np.column_stack([np.linspace(5, 14, 200), np.full(200, 3.0)])
    assert not any(_follow(MotionChains(), slide, background=wall))


def test_measurement_larger_than_max_radius_never_moves_and_gone_tracks_release_chains():
    k = np.arange(int(3 * RATE_HZ))
    path = np.column_stack([20 + 1.0 * k / RATE_HZ, np.full(k.size, 5.0)])
    assert np.mean(_follow(MotionChains(max_radius_m=0.5), path, radius=0.45)[int(1.2 * RATE_HZ):]) > 0.9
    assert not any(_follow(MotionChains(max_radius_m=0.5), path, radius=0.6))  # a car-sized segment
    chains = MotionChains()
    ids = np.array([3, 5, 9])
    rows = chains.follow(0.0, ids, np.array([True, False, True]), np.zeros((3, 2)), np.full(3, 0.1))
    assert rows.tolist() == [0, -1, 1]  # a chain only for the updated tracks
    chains.release(np.array([9]))
    assert chains.owner.tolist() == [9]
    assert chains.follow(0.1, ids, np.ones(3, bool), np.zeros((3, 2)), np.full(3, 0.1)).tolist() == [1, 2, 0]


def test_shipped_chain_defaults_reach_the_tracker():
    """chain_redetect_all is the shipped default (measured in its description)."""
    cfg = TrackerConfig()
    assert cfg.chain_redetect_all
    tr = Tracker.from_config(cfg, PersistencyConfig())
    assert tr.chain_redetect_all
    assert tr.chain_min_p_dynamic == cfg.chain_min_p_dynamic
    c = tr.chains
    assert (c.window_s, c.min_displacement_m, c.line_tol_m, c.min_fill, c.vacated_m, c.max_radius_m) == (
        cfg.chain_window_s, cfg.chain_min_displacement_m, cfg.chain_line_tol_m, cfg.chain_min_fill,
        cfg.chain_vacated_m, cfg.chain_max_radius_m)


def test_shipped_chain_redetected_confirms_a_walker_flagged_at_a_third_and_not_a_post():
    """The walker heading away from the laser, flagged at 35 % of the scans (below the > 61 % the
    paper's B needs), ends persistent by its chain with the shipped defaults and not without;
    the static post beside it, flagged as often, stays unpersistent either way."""
    from tests.tracking.test_tracker import _walkers

    out = {}
    for chains in (False, True):
        tr = Tracker.from_config(TrackerConfig(chain_redetect_all=chains), PersistencyConfig())
        for t, segs, pose in _walkers(511, 0.35):
            tr.step(t, segs, pose)
        s = tr.finish()
        walker = [x for x in s if x.max_speed_mps > 0.8 and x.n_scans > 50]
        post = [x for x in s if x.n_scans > 20 and x.max_speed_mps < 0.8]
        out[chains] = (any(x.persistent for x in walker), any(x.persistent for x in post))
    assert out[True] == (True, False) and out[False] == (False, False), out
