"""Session-22 deleter option ``tracker.duplicate_abreast_m`` (helper GROUP12): two tracks 0.3-0.5 m apart
abreast of their common velocity are two walkers of a group, not one walker tracked twice (rule (d))."""

import numpy as np

from tests.tracking.segment_blocks import SCAN_DT_S, block_batch
from trackstamp.config import TrackstampConfig
from trackstamp.records import Pose2D
from trackstamp.tracking.deleter import PersistencyDeleter
from trackstamp.tracking.synthetic import make_scene
from trackstamp.tracking.tracker import Tracker

_SWITCHES = {"pair_span_m": 0.55, "init_centre_exclusion_m": 0.4, "init_explained_beta": 0.3, "centre_inherit": True,
             "centre_inherit_with_pairs": True, "centre_heir_walkers": True, "init_centre_max_cos": 0.7}
"""The walkers' switches (session 21's best set, all off by default) the option was measured with."""


def _dup(pos, vel, ext=None, abreast_m=0.3):
    d = PersistencyDeleter(duplicate_m=0.5, duplicate_speed_mps=1.0, duplicate_abreast_m=abreast_m)
    return d.duplicates(np.array(pos, float), np.array(vel, float), np.array([0.0, 1.0]),
                        None if ext is None else np.array(ext, float))


def test_walkers_abreast_are_no_duplicates_but_one_walker_tracked_twice_is():
    """Younger track (second) at 0.45 m beside the older one, both walking along x at 1.2 m/s: kept
    with the option, deleted without; deleted with it when the offset lies along the way (one walker's
    two tracks, or one behind the other), when closer than 0.3 m, when too slow for a heading, and
    when two tracks on a car's sides lie farther than duplicate_m within the extents' radius."""
    walk = [[1.2, 0.0], [1.2, 0.1]]
    assert not _dup([[8.0, 0.0], [8.0, 0.45]], walk).any()
    np.testing.assert_array_equal(_dup([[8.0, 0.0], [8.0, 0.45]], walk, abreast_m=0.0), [False, True])
    np.testing.assert_array_equal(_dup([[8.0, 0.0], [8.45, 0.0]], walk), [False, True])
    np.testing.assert_array_equal(_dup([[8.0, 0.0], [8.0, 0.2]], walk), [False, True])
    np.testing.assert_array_equal(_dup([[8.0, 0.0], [8.0, 0.45]], [[0.2, 0.0], [0.2, 0.0]]), [False, True])
    np.testing.assert_array_equal(_dup([[8.0, 0.0], [8.0, 0.9]], [[5.0, 0.0], [5.0, 0.0]], ext=[1.0, 1.0]),
                                  [False, True])


def test_rules_kernel_equals_its_reference_with_the_option():
    """The compiled rules and the three methods give the same verdicts with ``duplicate_abreast_m``
    set (random walking tracks on a small patch: many close pairs, abreast and not)."""
    rng = np.random.default_rng(3)
    n_kept = 0
    for _ in range(300):
        d = PersistencyDeleter(duplicate_m=0.5, duplicate_abreast_m=float(rng.choice([0.25, 0.3])),
                               min_age_s=1.0, static_speed_mps=0.5)
        t = int(rng.integers(2, 12))
        pos = rng.uniform(0, 1.5, size=(t, 2))
        vel = np.array([1.2, 0.0]) + 0.3 * rng.normal(size=(t, 2))
        args = (5.0, rng.uniform(0, 5, t), rng.uniform(0, 1, t), rng.random(t) < 0.5, np.full(t, np.nan),
                np.hypot(*vel.T), rng.uniform(0, 0.6, t), pos, vel, np.zeros(t, bool))
        got, want = d.rules(*args), d.rules_reference(*args)
        np.testing.assert_array_equal(got, want)
        off = PersistencyDeleter(duplicate_m=0.5, min_age_s=1.0, static_speed_mps=0.5).rules(*args)
        assert not (got & ~off).any()  # the option only keeps tracks
        n_kept += int((off & ~got).sum())
    assert n_kept > 0


def _companion_run(overrides: dict, seed: int, sep_m: float = 0.45) -> list[tuple[int, bool, int, float]]:
    """Two walkers sep_m abreast at 1.2 m/s, 8 m ahead, each a block of its own (a background return
    between them), 4 s: per track (id, persistent, updates, share of them on the +y walker)."""
    cfg = TrackstampConfig().updated({"tracker": {**_SWITCHES, **overrides, "random_state": seed}})
    tr = Tracker.from_config(cfg.tracker, cfg.persistency)
    pose, side = Pose2D(0.0, 0.0, 0.0), {}
    wall = np.array([[25.0, 0.0], [25.0, 0.05]])
    for k in range(150):
        t = k * SCAN_DT_S
        x = 8.0 + 1.2 * t
        blocks = [(np.column_stack([np.full(5, x), y + np.linspace(-0.12, 0.12, 5)]), p)
                  for y, p in ((-sep_m / 2, 0.9), (sep_m / 2, 0.9))]
        for o in tr.step(t, block_batch([blocks[0], (wall, 0.1), blocks[1]], t), pose):
            side.setdefault(o.track_id, []).append(float(o.segment.points_base_m[:, 1].mean()) > 0)
    return [(s.track_id, s.persistent, len(side.get(s.track_id, [])), float(np.mean(side.get(s.track_id, [0.0]))))
            for s in tr.finish()]


def test_the_companion_keeps_one_track_instead_of_fragments():
    """Without the option the second walker's track is deleted as a duplicate when pair_grace_s ends
    (~30 scans) and started again, five fragments in 4 s; with it each walker has one track for the
    whole run (seeds 0, 1)."""
    for seed in (0, 1):
        off = [r for r in _companion_run({}, seed) if r[3] > 0.5]
        assert len(off) >= 3 and max(r[2] for r in off) <= 40
        on = _companion_run({"duplicate_abreast_m": 0.3}, seed)
        assert len(on) == 2
        assert sorted(round(r[3]) for r in on) == [0, 1]
        assert all(r[1] and r[2] >= 130 for r in on)


def _group_with_bike(overrides: dict, seed: int) -> tuple[dict, list[tuple[int, int, float, int]]]:
    """Three walkers 0.55 m abreast walking away at 1.2 m/s and a bike at 4 m/s 3 m beside them
    (``make_scene``, 6 s): per persistent track (id, majority object, its share, updates)."""
    trajs = [dict(label="pedestrian", xy0=(6.0, 0.55 * (k - 1)), vel=(1.2, 0.0)) for k in range(3)]
    trajs.append(dict(label="bike", xy0=(4.0, 3.0), vel=(4.0, 0.0)))
    scene = make_scene(duration_s=6.0, seed=seed, trajectories=trajs, n_bushes=0, n_noisy_bushes=0)
    cfg = TrackstampConfig().updated({"tracker": {**_SWITCHES, **overrides, "random_state": seed}})
    tr = Tracker.from_config(cfg.tracker, cfg.persistency)
    gt = {t: g for t, g in scene.groundtruth.groupby("t_s")}
    owner: dict[int, list[int]] = {}
    for scan in scene.scans:
        g = gt[scan.stamp_s]
        for o in tr.step(scan.stamp_s, scan.segments, scan.odom_T_base):
            c = o.segment.points_base_m.mean(axis=0)
            owner.setdefault(o.track_id, []).append(int(g.object_id.to_numpy()[np.argmin(np.hypot(g.x_m - c[0],
                                                                                                  g.y_m - c[1]))]))
    rows = []
    for s in tr.finish():
        if s.persistent and s.track_id in owner:
            v, n = np.unique(owner[s.track_id], return_counts=True)
            rows.append((s.track_id, int(v[np.argmax(n)]), float(n.max() / n.sum()), int(n.sum())))
    return scene, rows


def test_a_group_of_three_keeps_a_track_per_walker_and_the_bike_one_track():
    """Each of the three walkers is the majority object of a persistent track, and their longest
    persistent tracks together cover more of the run with the option than without (fewer, longer
    fragments: 6-7 persistent walker tracks instead of 7-13 at seeds 0-3); the bike beside them
    stays one persistent track of its own (seeds 0, 1)."""
    for seed in (0, 1):
        longest = {}
        for name, ov in (("off", {}), ("on", {"duplicate_abreast_m": 0.3})):
            _, rows = _group_with_bike(ov, seed)
            bike = [r for r in rows if r[1] == 3]
            assert len(bike) == 1 and bike[0][2] >= 0.95 and bike[0][3] >= 200
            walkers = [r for r in rows if r[1] != 3]
            if name == "on":
                assert {r[1] for r in walkers} == {0, 1, 2}
            longest[name] = sum(max((r[3] for r in walkers if r[1] == w), default=0) for w in range(3))
        assert longest["on"] > longest["off"]
        assert longest["on"] >= 0.6 * 3 * 225
