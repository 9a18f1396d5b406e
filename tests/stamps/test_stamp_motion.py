"""Motion alignment: a few-return pedestrian gets a compact stamp; "sharpest" keeps ICP on a car."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.stamps.build import build_stamp
from trackstamp.stamps.motion import local_linear_fit, motion_alignment
from trackstamp.stamps.synthetic import synthetic_track


def test_local_linear_fit_recovers_a_line_and_a_constant() -> None:
    seed = 5
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 10, 200))
    v = np.column_stack([3.0 + 1.5 * t, -2.0 * t])
    fit, slope = local_linear_fit(t, v, window_s=1.0)
    np.testing.assert_allclose(fit, v, atol=1e-9)
    np.testing.assert_allclose(slope, np.tile([1.5, -2.0], (200, 1)), atol=1e-8)
    fit1, slope1 = local_linear_fit(np.array([2.0]), np.array([[1.0, 4.0]]), window_s=1.0)
    np.testing.assert_allclose(fit1, [[1.0, 4.0]])
    np.testing.assert_allclose(slope1, 0.0)
    with pytest.raises(ValueError):
        local_linear_fit(t, v, window_s=0.0)


def _few_return_walker(seed: int, n: int = 300, dt: float = 1 / 37.5):
    """A pedestrian-sized object (0.25 m radius) on a slow arc, 1-2 returns per scan, some
    scans empty; returns (segments, origins, stamps, true centres)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    yaw = 0.3 + 0.1 * t
    centre = np.column_stack([8.0 + np.cumsum(1.4 * np.cos(yaw) * dt), 5.0 + np.cumsum(1.4 * np.sin(yaw) * dt)])
    segs = []
    for k in range(n):
        m = int(rng.integers(0, 3))
        ang = rng.uniform(0, 2 * np.pi, m)
        segs.append(centre[k] + 0.25 * np.column_stack([np.cos(ang), np.sin(ang)]))
    return segs, np.zeros((n, 2)), t, centre


def test_motion_alignment_keeps_a_few_return_walker_compact() -> None:
    seed = 11
    print("seed", seed)
    segs, origins, t, centre = _few_return_walker(seed)
    poses = motion_alignment(segs, t, window_s=1.0)
    assert all((p is None) == (len(s) == 0) for p, s in zip(poses, segs, strict=True))
    pts = np.vstack([p.apply(s) for p, s in zip(poses, segs, strict=True) if p is not None])
    # every return lands within the body radius (+ the smoothing error) of the frame origin
    assert np.percentile(np.hypot(pts[:, 0], pts[:, 1]), 95) < 0.4
    res = build_stamp(segs, origins, 1.4, 7, stamps_s=t, alignment="motion")
    assert res.ok and res.n_used == sum(len(s) > 0 for s in segs)
    assert res.stamp.levels[0].sum() <= 25  # a 0.5 m disc is ~12 cells of 0.15 m
    icp = build_stamp(segs, origins, 1.4, 7, stamps_s=t, alignment="icp")
    assert not icp.ok  # no segment has the 3 returns ICP needs
    best = build_stamp(segs, origins, 1.4, 7, stamps_s=t, alignment="sharpest")
    assert best.ok and best.n_used == res.n_used


@pytest.mark.parametrize("seed", [0, 1])
def test_sharpest_keeps_icp_on_a_car(seed: int) -> None:
    print("seed", seed)
    tr = synthetic_track("car", np.random.default_rng(seed), n_scans=60, dt_s=0.1)
    res = build_stamp(tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps, 3,
                      stamps_s=tr.stamps_s, alignment="sharpest")
    icp = build_stamp(tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps, 3,
                      stamps_s=tr.stamps_s, alignment="icp")
    assert res.ok and any(r is not None for r in res.icp_results)  # the ICP alignment won
    np.testing.assert_array_equal(res.stamp.levels[0], icp.stamp.levels[0])


def test_motion_alignment_bad_and_empty_input() -> None:
    with pytest.raises(ValueError, match="alignment"):
        build_stamp([np.zeros((3, 2)) + [[0, 0], [1, 0], [0, 1]]], np.zeros((1, 2)), 0.0,
                    alignment="bogus")
    res = build_stamp([np.empty((0, 2)), np.empty((0, 2))], np.zeros((2, 2)), 0.0, 1,
                      stamps_s=np.array([0.0, 0.1]), alignment="motion")
    assert not res.ok and res.reason and set(res.skipped) == {"no returns"}
    assert motion_alignment([np.empty((0, 2))], np.array([0.0])) == [None]
    # one 1-point segment: a one-cell stamp, not an error
    one = build_stamp([np.array([[4.0, 2.0]])], np.zeros((1, 2)), 0.0, 2, alignment="motion")
    assert one.ok and one.stamp.levels[0].sum() == 1


@pytest.mark.parametrize("seed", [0, 7])
def test_sharpest_stops_icp_once_it_cannot_win(seed: int) -> None:
    """Pedestrians whose motion alignment is the sharper: "sharpest" ends the ICP alignment as
    soon as its distinct cells outnumber the motion alignment's (they only grow), and keeps
    exactly the stamp the "motion" alignment builds."""
    from trackstamp.stamps import build as build_mod

    print("seed", seed)
    tr = synthetic_track("pedestrian", np.random.default_rng(seed), n_scans=80, dt_s=1 / 37.5)
    args = (tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps, 1)
    best = build_stamp(*args, stamps_s=tr.stamps_s, alignment="sharpest")
    mot = build_stamp(*args, stamps_s=tr.stamps_s, alignment="motion")
    icp = build_stamp(*args, stamps_s=tr.stamps_s, alignment="icp")
    assert best.ok and mot.ok and icp.ok
    assert all(r is None for r in best.icp_results)  # the motion alignment won
    for a, b in zip(best.stamp.levels, mot.stamp.levels, strict=True):
        np.testing.assert_array_equal(a, b)

    def cells(res) -> int:
        pts = np.vstack([a for a, u in zip(res.aligned_ref, res.used, strict=True) if u])
        return len(set(map(tuple, np.floor(pts / 0.15).astype(int).tolist())))

    assert cells(icp) > cells(mot)
    segs = tuple(np.asarray(s, dtype=float) for s in tr.segments_odom)
    sizes = np.array([len(s) for s in segs])
    cents = np.array([s.mean(axis=0) if len(s) else np.zeros(2) for s in segs])
    kw = dict(res0_m=0.15, size_cells=80, icp_max_iterations=50, icp_max_correspondence_m=0.5,
              icp_tolerance=1e-4, min_points=3, icp_fallback_previous=True)
    full = build_mod._icp_alignment(segs, tr.stamps_s, sizes, cents, **kw)
    assert full is not None and full.n_cells == cells(icp)
    assert build_mod._icp_alignment(segs, tr.stamps_s, sizes, cents, give_up_above_cells=cells(mot),
                                    **kw) is None
    assert build_mod._icp_alignment(segs, tr.stamps_s, sizes, cents, give_up_above_cells=cells(icp),
                                    **kw) is not None


def test_segment_centroids_match_per_segment_means() -> None:
    from trackstamp.stamps.motion import segment_centroids

    rng = np.random.default_rng(4)
    segs = [rng.normal(size=(n, 2)) + 10 for n in (3, 0, 1, 7, 0)]
    keep, cents = segment_centroids(segs)
    np.testing.assert_array_equal(keep, [0, 2, 3])
    np.testing.assert_allclose(cents, [segs[k].mean(axis=0) for k in keep], atol=1e-12)
    keep, cents = segment_centroids([np.empty((0, 2))])
    assert keep.size == 0 and cents.shape == (0, 2)
