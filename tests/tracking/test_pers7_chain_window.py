"""The chains' motion window (``tracker.chain_window_s``) against the persistency verdict's age
(``persistency.min_age_s``): a walker heading away from the laser, which the motion detector
rarely flags, gets its chain evidence by the time the verdict's window opens (session 17: with the
old 1.0 s window the first 0.24 s of that window had none, and far walkers' tracks, median 1.6 s
long, were deleted before it had lifted them); a post jittering in place never moves."""

import numpy as np

from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D
from trackstamp.tracking.chains import MotionChains

RATE_HZ = 37.5
IDENTITY = Pose2D(0.0, 0.0, 0.0)


def _chains(cfg: TrackerConfig, window_s: float | None = None) -> MotionChains:
    return MotionChains(cfg.chain_window_s if window_s is None else window_s, cfg.chain_min_displacement_m,
                        cfg.chain_line_tol_m, cfg.chain_min_fill, cfg.chain_vacated_m, cfg.chain_max_radius_m)


def _moves(chains: MotionChains, centroids: np.ndarray, radius_m: float = 0.2) -> np.ndarray:
    """(K,) bool: the motion test at every scan of one track updated by ``centroids`` (odom =
    base_link), each scan's only returns a small blob at the centroid."""
    out = np.zeros(len(centroids), dtype=bool)
    track = np.array([7])
    for k, c in enumerate(centroids):
        chains.tick(1.0 / RATE_HZ)
        rows = chains.follow(k / RATE_HZ, track, np.array([True]), c[None], np.array([radius_m]))
        blob = c[None] + np.array([[0.0, -0.1], [0.0, 0.0], [0.0, 0.1]])
        out[k] = chains.moving(k / RATE_HZ, rows, blob, IDENTITY)[0]
    return out


def _walker_away(seed: int, k_max: int, speed_mps: float = 1.3) -> np.ndarray:
    """Centroids of a walker heading straight away from the laser at 20 m, swinging 5 cm."""
    rng = np.random.default_rng(seed)
    t = np.arange(k_max) / RATE_HZ
    return np.column_stack([20.0 + speed_mps * t + rng.normal(0, 0.05, k_max), rng.normal(0, 0.05, k_max)])


def test_walker_chain_moves_when_the_verdict_window_opens():
    cfg, min_age = TrackerConfig(), PersistencyConfig().min_age_s
    k_max = int(2 * RATE_HZ)
    for seed in range(5):
        path = _walker_away(seed, k_max)
        first = np.flatnonzero(_moves(_chains(cfg), path))[0] / RATE_HZ
        assert cfg.chain_window_s <= first <= min_age + 2 / RATE_HZ, (seed, first)
        assert _moves(_chains(cfg), path)[int(np.ceil(min_age * RATE_HZ)) + 2:].mean() > 0.9
        # the old 1.0 s window: no chain evidence in the verdict's first 0.24 s
        old_first = np.flatnonzero(_moves(_chains(cfg, 1.0), path))[0] / RATE_HZ
        assert old_first >= 1.0 > min_age + 0.2


def test_post_jittering_in_place_never_moves():
    cfg = TrackerConfig()
    rng = np.random.default_rng(3)
    k_max = int(4 * RATE_HZ)
    post = np.array([12.0, 3.0]) + rng.normal(0, 0.05, (k_max, 2))
    assert not _moves(_chains(cfg), post).any()
    slow = np.column_stack([12.0 + 0.3 * np.arange(k_max) / RATE_HZ, np.full(k_max, 3.0)])  # 0.3 m/s
    assert not _moves(_chains(cfg), slow).any()  # 0.23 m in the window: below chain_min_displacement_m
