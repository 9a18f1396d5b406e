"""Robust track max speed: recovered from noisy segment centroids, immune to one jump."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.stamps.speed import robust_max_speed


def _track(rng, speed, n=150, dt=1 / 37.5, noise=0.08, n_pts=(1, 4)):
    t = np.arange(n) * dt
    heading = rng.uniform(-np.pi, np.pi)
    centre = np.column_stack([np.cos(heading), np.sin(heading)]) * speed * t[:, None]
    segs = [c + rng.normal(0.0, noise, size=(int(rng.integers(*n_pts, endpoint=True)), 2))
            for c in centre]
    return segs, t


def test_recovers_walking_speed_where_scan_to_scan_max_explodes() -> None:
    seed = 5
    print("seed", seed)
    rng = np.random.default_rng(seed)
    segs, t = _track(rng, 1.4)
    c = np.array([s.mean(axis=0) for s in segs])
    naive = np.max(np.linalg.norm(np.diff(c, axis=0), axis=1) / np.diff(t))
    assert naive > 5.0  # scan-to-scan: the tracker's kind of maximum
    v = robust_max_speed(segs, t, window_s=2.0, quantile=0.9)
    assert v == pytest.approx(1.4, abs=0.15)


def test_one_jump_to_a_neighbour_does_not_set_the_maximum() -> None:
    seed = 6
    print("seed", seed)
    rng = np.random.default_rng(seed)
    segs, t = _track(rng, 4.0, n=300, noise=0.02)
    segs[150] = segs[150] + np.array([3.0, 0.0])  # one segment on another object
    assert robust_max_speed(segs, t, window_s=2.0, quantile=0.9) == pytest.approx(4.0, abs=0.2)


def test_short_empty_and_bad_input() -> None:
    t = np.array([0.0, 0.5, 1.0])
    segs = [np.array([[0.0, 0.0]]), np.empty((0, 2)), np.array([[2.0, 0.0]])]
    assert robust_max_speed(segs, t, window_s=2.0) == pytest.approx(2.0)  # whole-span mean
    assert robust_max_speed(segs[:1], t[:1]) == 0.0
    assert robust_max_speed([np.zeros((1, 2))] * 2, np.zeros(2)) == 0.0
    with pytest.raises(ValueError, match="segments but"):
        robust_max_speed(segs, t[:2])
    with pytest.raises(ValueError, match="window_s"):
        robust_max_speed(segs, t, window_s=0.0)
