"""features/laser_speed.py: the causal windowed centroid speed and its running max."""

import numpy as np
import pytest

from trackstamp.features.laser_speed import CentroidSpeeds, segment_centroids, window_speeds

RATE_HZ = 37.5  # the simulated laser's scan rate


def _track(rng, speed_mps, duration_s, *, noise_m=0.05, spike_at=None, spike_m=(0.8, 0.4), n_points=6):
    """Stamps and segments (odom) of a walker-sized object moving at a constant velocity; one
    scan's segment shifted by ``spike_m`` (a neighbour merged for one scan) at ``spike_at``."""
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    heading = np.array([np.cos(0.7), np.sin(0.7)])
    centres = 3.0 + t[:, None] * speed_mps * heading + rng.normal(0.0, noise_m, (t.size, 2))
    if spike_at is not None:
        centres[spike_at] += spike_m
    segs = [c + rng.normal(0.0, 0.1, (n_points, 2)) for c in centres]
    return t, segs


def _feed(est, track_id, t, segs, every):
    """The (speed, max) answered at every ``every``-th scan (a sample), the buffer growing."""
    return np.array([est.update(track_id, list(t[:k + 1]), segs[:k + 1]) for k in range(0, t.size, every)])


def test_spike_does_not_set_the_max():
    rng = np.random.default_rng(11)
    t, segs = _track(rng, 1.4, 8.0, spike_at=150)
    out = _feed(CentroidSpeeds(window_s=1.0), 1, t, segs, every=19)
    assert abs(out[-1, 1] - 1.4) < 0.3
    assert np.all(np.abs(out[5:, 0] - 1.4) < 0.3)
    # the plain running max of the per-scan displacement speed is far off
    _, c = segment_centroids(segs)
    raw = np.linalg.norm(np.diff(c, axis=0), axis=1) * RATE_HZ
    assert raw.max() > 1.4 + 5.0


def test_matches_a_brute_force_window_fit():
    rng = np.random.default_rng(3)
    t, segs = _track(rng, 4.0, 4.0, noise_m=0.1)
    t = t + rng.uniform(0, 0.004, t.size).cumsum()  # uneven scan times
    segs[20] = np.zeros((0, 2))  # an empty segment is skipped
    keep, c = segment_centroids(segs)
    tk = t[keep]
    ref = []
    for e in range(tk.size):
        m = (tk >= tk[e] - 0.5 - 1e-9) & (tk <= tk[e])
        ref.append(0.0 if m.sum() < 2 else np.hypot(np.polyfit(tk[m], c[m, 0], 1)[0], np.polyfit(tk[m], c[m, 1], 1)[0]))
    ref = np.array(ref)
    speed, span, straight = window_speeds(tk, c, np.arange(tk.size), 0.5)
    np.testing.assert_allclose(speed, ref, rtol=1e-7, atol=1e-9)
    assert straight.all() and span[0] == 0.0 and np.all(span <= 0.5 + 1e-9)
    # the estimator's running max is the max of the windows spanning >= half the window, fed in chunks
    est = CentroidSpeeds(window_s=0.5, min_span_share=0.5)
    out = _feed(est, 7, t, segs, every=13)
    last = np.flatnonzero(keep[: (t.size - 1) // 13 * 13 + 1]).size
    counted = span[:last] >= 0.25 - 1e-9
    assert out[-1, 1] == pytest.approx(ref[:last][counted].max(), rel=1e-9)
    assert out[-1, 0] == pytest.approx(ref[last - 1], rel=1e-9)


def test_causal_and_chunking_free():
    rng = np.random.default_rng(5)
    t, segs = _track(rng, 2.0, 3.0, spike_at=60)
    a = _feed(CentroidSpeeds(), 1, t, segs, every=1)
    b = _feed(CentroidSpeeds(), 1, t, segs, every=10)
    np.testing.assert_allclose(a[::10], b, rtol=1e-9)
    assert np.all(np.diff(a[int(RATE_HZ):, 1]) >= 0)  # a running max once a window counts


def test_newborn_and_stationary():
    rng = np.random.default_rng(8)
    est = CentroidSpeeds(window_s=1.0)
    t, segs = _track(rng, 0.0, 5.0)
    assert est.update(2, t[:1].tolist(), segs[:1]) == (0.0, 0.0)
    s, m = est.update(2, t[:5].tolist(), segs[:5])
    assert s == m  # before a window of half a second: the current speed
    out = _feed(est, 4, t, segs, every=20)
    assert out[-1, 1] < 0.4 and np.all(out[3:, 0] < 0.3)
    assert est.update(3, [], []) == (0.0, 0.0)
    for k in (2, 3, 4):
        est.release(k)
    assert len(est) == 0


def test_consistency_drops_a_hop():
    rng = np.random.default_rng(2)
    t, segs = _track(rng, 1.2, 6.0, noise_m=0.03)
    for k in range(100, t.size):  # the track hops 3 m onto a neighbour and stays there
        segs[k] = segs[k] + np.array([3.0, 0.0])
    plain = _feed(CentroidSpeeds(window_s=1.0), 1, t, segs, every=19)[-1, 1]
    straight = _feed(CentroidSpeeds(window_s=1.0, consistency_tol_m=0.15), 1, t, segs, every=19)[-1, 1]
    assert plain > 2.0 and abs(straight - 1.2) < 0.3


def test_bad_input():
    with pytest.raises(ValueError):
        CentroidSpeeds(window_s=0.0)
    with pytest.raises(ValueError):
        CentroidSpeeds(consistency_tol_m=-1.0)
    est = CentroidSpeeds()
    with pytest.raises(ValueError):
        est.update(1, [0.0, 0.1], [np.zeros((1, 2))])


def test_config_choices():
    from trackstamp.config import TrackstampConfig
    from trackstamp.errors import InputError
    from trackstamp.features.laser_speed import SPEED_ESTIMATORS

    cfg = TrackstampConfig()
    assert cfg.samples.speed_estimator == "tracker"  # the paper's, the default
    for name in SPEED_ESTIMATORS:
        assert cfg.updated({"samples": {"speed_estimator": name}}).samples.speed_estimator == name
    with pytest.raises(InputError):
        cfg.updated({"samples": {"speed_estimator": "kalman"}})
    with pytest.raises(InputError):
        cfg.updated({"samples": {"speed_window_s": 0.0}})
