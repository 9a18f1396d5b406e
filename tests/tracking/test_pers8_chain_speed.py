"""The chains' line speed (``MotionChains.line_speed``, ``tracker.chain_speed_min_span_s``): the
speed of a least-squares line through a track's measured centroids, which reads a walker's pace
where the particle filter's speed of a sparse far walker collapses (session 17: 0.1-0.3 m/s while
it walks 1.0-1.5), and stays low for a blob jittering in place."""

import numpy as np

from trackstamp.config import TrackerConfig
from trackstamp.tracking.chains import MotionChains

RATE_HZ = 37.5


def _speeds(centroids: np.ndarray, min_span_s: float, updated_every: int = 1) -> np.ndarray:
    """(K,) line speed at every scan of one track updated (every ``updated_every``-th scan) by
    ``centroids``."""
    cfg = TrackerConfig()
    chains = MotionChains(cfg.chain_window_s, cfg.chain_min_displacement_m, cfg.chain_line_tol_m,
                          cfg.chain_min_fill, cfg.chain_vacated_m, cfg.chain_max_radius_m)
    track = np.array([3])
    out = np.zeros(len(centroids))
    for k, c in enumerate(centroids):
        chains.tick(1.0 / RATE_HZ)
        upd = np.array([k % updated_every == 0])
        rows = chains.follow(k / RATE_HZ, track, upd, c[None], np.array([0.2]))
        out[k] = chains.line_speed(rows, min_span_s)[0]
    return out


def test_walker_reads_its_pace_once_the_span_is_there():
    for seed in range(5):
        rng = np.random.default_rng(seed)
        k_max = int(2.5 * RATE_HZ)
        t = np.arange(k_max) / RATE_HZ
        # heading along the beam at 25 m, the centroid swinging 0.12 m along it (one leg, then the other)
        walk = np.column_stack([25.0 + 1.2 * t + rng.normal(0, 0.12, k_max), rng.normal(0, 0.03, k_max)])
        s = _speeds(walk, 0.4)
        assert np.all(s[t < 0.4 - 1e-9] == 0)  # too short a span: no reading
        late = s[t >= 1.0]
        assert np.all(np.abs(late - 1.2) < 0.45), (seed, late.min(), late.max())
        assert abs(np.median(late) - 1.2) < 0.15


def test_post_jittering_in_place_reads_slow():
    cfg = TrackerConfig()
    for seed in range(5):
        rng = np.random.default_rng(10 + seed)
        k_max = int(4 * RATE_HZ)
        post = np.array([12.0, 3.0]) + rng.normal(0, 0.05, (k_max, 2))
        s = _speeds(post, 0.4)
        # a short span's slope is noisy (0.4 s: the odd scan above 0.3 m/s), a full chain's is not
        assert np.mean(s >= cfg.redetect_min_speed_mps) < 0.05, seed
        assert np.median(s[s > 0]) < 0.15
        assert _speeds(post, 0.7).max() < cfg.redetect_min_speed_mps, seed


def test_coasting_track_keeps_its_last_line_speed():
    # rule (b) runs on coasting scans too: the line through the updates so far, not 0
    rng = np.random.default_rng(1)
    k_max = int(2 * RATE_HZ)
    t = np.arange(k_max) / RATE_HZ
    walk = np.column_stack([10.0 + 1.0 * t, rng.normal(0, 0.02, k_max)])
    s = _speeds(walk, 0.4, updated_every=2)
    assert np.array_equal(s[1::2], s[::2][: s[1::2].size])  # a coasting scan reads the update before it
    assert np.all(np.abs(s[::2][t[::2] >= 0.9] - 1.0) < 0.1)


def _walker_tracks(span_s: float, seed: int) -> list:
    """A walker at 0.9 m/s, 3 returns never flagged dynamic after its first scan, tracked by
    particles that cannot go faster than 0.45 m/s (the collapsed estimate of a sparse far walker:
    under the deleter's static_speed_mps), chain Redetected off (chain_min_p_dynamic above its
    P): its tracks' summaries after 3 s."""
    from trackstamp.config import PersistencyConfig
    from trackstamp.records import Pose2D, Segment
    from trackstamp.tracking.tracker import Tracker

    rng = np.random.default_rng(seed)
    cfg = TrackerConfig(max_speed_mps=0.45, chain_min_p_dynamic=0.9, chain_speed_min_span_s=span_s)
    tr = Tracker.from_config(cfg, PersistencyConfig())
    pose = Pose2D.identity()
    for k in range(int(3 * RATE_HZ)):
        t = k / RATE_HZ
        walker = np.array([[8.0 + 0.9 * t, 1.0]]) + rng.normal(0, 0.03, (3, 2))
        tr.step(t, [Segment(t, walker, np.arange(3), np.full(3, 0.9 if k == 0 else 0.5))], pose)
    return tr.finished_tracks(include_live=True)


def test_deleter_reads_the_line_speed_of_a_walker_with_a_slow_estimate():
    """Rule (b): with the particles' speed alone the walker's track goes at min_age_static_s
    (1.56 s, and a new one does not start: its segments are not dynamic); with the chain's line
    speed it gets the walkers' age and lives on."""
    min_static = TrackerConfig().delete_min_age_static_s
    for seed in (0, 1):
        off = _walker_tracks(0.0, seed)
        on = _walker_tracks(0.4, seed)
        assert len(off) == 1 and off[0].t_end_s - off[0].t_start_s < min_static + 0.05, off
        assert len(on) == 1 and on[0].t_end_s - on[0].t_start_s > 2.9, on


def test_speed_gate_kernel_equals_the_array_work():
    """``MotionChains.speed_gate`` (the tracker's compiled path) against the numpy expressions of
    ``Tracker._compiled = False``, on chains of random walks and random track inputs."""
    rng = np.random.default_rng(7)
    cfg = TrackerConfig()
    for _ in range(20):
        chains = MotionChains(cfg.chain_window_s, cfg.chain_min_displacement_m, cfg.chain_line_tol_m,
                              cfg.chain_min_fill, cfg.chain_vacated_m, cfg.chain_max_radius_m)
        n = int(rng.integers(1, 9))
        ids = np.arange(n, dtype=np.int64)
        xy = rng.normal(0, 5, (n, 2))
        v = rng.normal(0, 1.0, (n, 2))
        for k in range(int(rng.integers(1, 50))):
            upd = rng.random(n) < 0.8
            rows = chains.follow(k / RATE_HZ, ids, upd, xy + v * k / RATE_HZ + rng.normal(0, 0.1, (n, 2)),
                                 rng.uniform(0.05, 1.0, n))
            chains.tick(1.0 / RATE_HZ)
        rows = np.where(rng.random(n) < 0.9, rows, -1)
        speed = rng.uniform(0, 1.0, n)
        speed[rng.random(n) < 0.1] = np.nan
        radius = rng.uniform(0.05, 1.0, n)
        updated, redetected = rng.random(n) < 0.7, rng.random(n) < 0.3
        m = int(rng.integers(1, 6))
        mean_pdyn, best = rng.uniform(0, 1, m), rng.integers(0, m, n)
        ct = rng.random(n) < 0.2
        want_ct = ct | ((radius <= chains.max_radius_m) & updated & ~redetected
                        & (np.maximum(speed, chains.line_speed(rows, 0.4)) >= cfg.redetect_min_speed_mps)
                        & (mean_pdyn[best] >= cfg.chain_min_p_dynamic))
        want = np.maximum(speed, chains.line_speed(rows, 0.4))
        got_ct = ct.copy()
        got = chains.speed_gate(rows, 0.4, speed, radius, updated, redetected, mean_pdyn, best,
                                cfg.redetect_min_speed_mps, cfg.chain_min_p_dynamic, got_ct)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got_ct, want_ct)
