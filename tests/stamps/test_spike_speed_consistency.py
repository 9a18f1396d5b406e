"""Robust max speed, consistency of a span's centroid path: a hop after a miss does not make a
walker fast; a bike through an occlusion and a car whose outline slides keep their speed."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.config import StampConfig
from trackstamp.stamps.speed import line_fit_rms, robust_max_speed

DT = 1 / 37.5
KW = StampConfig().speed_kwargs()


def _walk(rng, speed, t, start=(0.0, 0.0), heading=0.3, noise=0.05, n_pts=(1, 3)):
    d = np.array([np.cos(heading), np.sin(heading)])
    return [np.asarray(start) + d * speed * ti + rng.normal(0.0, noise, size=(int(rng.integers(*n_pts, endpoint=True)), 2))
            for ti in t]


def test_hop_onto_clutter_after_a_miss_does_not_set_a_walkers_speed() -> None:
    seed = 11
    print("seed", seed)
    rng = np.random.default_rng(seed)
    t1 = np.arange(0.0, 3.0, DT)
    walker = _walk(rng, 1.4, t1)
    t2 = np.arange(3.8, 6.3, DT)  # 0.8 s missed, then picked up on static clutter 6 m away
    end = walker[-1].mean(axis=0)
    clutter = [end + np.array([0.0, 6.0]) + rng.normal(0.0, 0.05, size=(1, 2)) for _ in t2]
    segs, t = walker + clutter, np.concatenate([t1, t2])
    old = robust_max_speed(segs, t, window_s=2.0, quantile=0.9)
    new = robust_max_speed(segs, t, **KW)
    assert old > 3.0  # the unchecked spans over the hop: a bike's speed
    assert new == pytest.approx(1.4, abs=0.3)


def test_bike_through_an_occlusion_keeps_its_speed() -> None:
    seed = 12
    print("seed", seed)
    rng = np.random.default_rng(seed)
    t = np.concatenate([np.arange(0.0, 2.5, DT), np.arange(3.3, 6.0, DT)])  # 0.8 s occluded
    segs = _walk(rng, 5.0, t, noise=0.04, n_pts=(3, 8))
    old = robust_max_speed(segs, t, window_s=2.0, quantile=0.9)
    assert robust_max_speed(segs, t, **KW) == pytest.approx(old, abs=0.05)
    assert old == pytest.approx(5.0, abs=0.2)


def test_car_whose_visible_outline_slides_keeps_its_speed() -> None:
    seed = 13
    print("seed", seed)
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 4.0, DT)
    d = np.array([1.0, 0.0])
    segs = []
    for ti in t:  # a 4.5 m side seen partly (parked cars in between): the visible 3 m switch ends every 0.4 s
        lo = -2.25 + 1.5 * (int(ti / 0.4) % 2)
        u = rng.uniform(lo, min(2.25, lo + 3.0), size=25)
        segs.append(d * (8.0 * ti) + np.column_stack([u, np.full_like(u, 0.9)]) + rng.normal(0.0, 0.03, (25, 2)))
    old = robust_max_speed(segs, t, window_s=2.0, quantile=0.9)
    new = robust_max_speed(segs, t, **KW)
    assert new == pytest.approx(old, rel=0.02)
    assert new == pytest.approx(8.0, abs=1.0)  # the ends switching: +-0.75 m over 2 s
    c = np.array([s.mean(axis=0) for s in segs])
    j = np.searchsorted(t, t + 2.0)
    i = np.flatnonzero(j < t.size)
    rms = line_fit_rms(c, t, i, j[i])
    size = np.median([np.linalg.norm(s.max(axis=0) - s.min(axis=0)) for s in segs])
    assert rms.min() > KW["consistency_tol_m"]  # a fixed tolerance would count none of its spans
    assert rms.max() <= KW["consistency_tol_m"] + KW["consistency_extent_share"] * size


def test_line_fit_rms_matches_a_direct_fit() -> None:
    seed = 14
    print("seed", seed)
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 10, 60)) + 1.7e9
    c = rng.normal(0, 1, (60, 2)) + np.array([300.0, -120.0]) + 2.0 * (t - t[0])[:, None]
    i, j = np.array([0, 5, 17, 40]), np.array([59, 30, 18, 41])
    got = line_fit_rms(c, t, i, j)
    for s, (a, b) in enumerate(zip(i, j, strict=True)):
        tt, cc = t[a:b + 1] - t[a], c[a:b + 1]
        A = np.column_stack([np.ones_like(tt), tt])
        res = cc - A @ np.linalg.lstsq(A, cc, rcond=None)[0]
        assert got[s] == pytest.approx(np.sqrt((res ** 2).sum(axis=1).mean()), abs=1e-6)


def test_bad_consistency_options() -> None:
    t = np.arange(0.0, 3.0, 0.1)
    segs = [np.array([[x, 0.0]]) for x in t]
    with pytest.raises(ValueError, match="consistency_tol_m"):
        robust_max_speed(segs, t, consistency_tol_m=-0.1)
    with pytest.raises(ValueError, match="consistency_extent_share"):
        robust_max_speed(segs, t, consistency_tol_m=0.3, consistency_extent_share=-1.0)
    assert robust_max_speed(segs, t, **KW) == pytest.approx(1.0)
