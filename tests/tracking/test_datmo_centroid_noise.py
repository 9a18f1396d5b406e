"""Per-track centroid noise (tracking/centroid_noise.py): the line-fit jitter, the per-track
association, and a small car seen from one side beside a static post (the datmo bags' scene),
tracked from known truth."""

from __future__ import annotations

import numpy as np
import pytest

from tests.perception.perception_scenes import box_outline, cast
from trackstamp.config import TrackstampConfig
from trackstamp.records import Pose2D, SegmentBatch
from trackstamp.tracking.association import SampleJPDA
from trackstamp.tracking.centroid_noise import CentroidJitter, TrackSigmaJPDA
from trackstamp.tracking.tracker import Tracker


def _line_track(noise_m: float, n: int, rate_hz: float = 12.8, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = 100.0 + np.arange(n) / rate_hz
    xy = np.column_stack([0.9 * (t - 100.0), 0.3 * (t - 100.0)]) + noise_m * rng.standard_normal((n, 2))
    return t, xy


@pytest.mark.parametrize("noise_m", [0.01, 0.03, 0.06])
def test_jitter_is_the_centroid_noise(noise_m):
    """Centroids on a straight line plus white noise: the sigma is gain x that noise (within the
    estimate's spread over ~8 samples), clipped to [floor, ceiling]."""
    est = []
    for seed in range(40):
        jit = CentroidJitter(window_s=0.6, min_samples=5, gain=1.0, floor_m=1e-6, ceiling_m=1.0, extent_gain=0.0,
                             min_speed_mps=0.0)
        t, xy = _line_track(noise_m, 20, seed=seed)
        for k in range(t.size):
            jit.observe(t[k], np.array([7]), np.array([True]), xy[k:k + 1])
        est.append(jit.sigma(t[-1] + 0.08, np.array([7]), np.array([0.3]))[0])
    assert np.median(est) == pytest.approx(noise_m, rel=0.25)


def test_sigma_rules():
    jit = CentroidJitter(window_s=0.6, min_samples=5, gain=3.0, floor_m=0.1, ceiling_m=0.25, extent_gain=0.25)
    t, xy = _line_track(0.0, 10)
    ids = np.array([3, 5])
    assert np.all(jit.sigma(t[0], ids, np.zeros(2)) == 0.25)  # nothing seen yet
    for k in range(t.size):
        jit.observe(t[k], ids, np.array([True, k < 3]), np.stack([xy[k], xy[k] + 5.0]))
    sig = jit.sigma(t[-1] + 0.08, ids, np.array([0.2, 0.2]))
    assert sig[0] == pytest.approx(0.1)  # a perfect line: the floor
    assert sig[1] == 0.25  # three samples only
    assert jit.sigma(t[-1] + 0.08, ids, np.array([0.8, 0.2]))[0] == pytest.approx(0.2)  # 0.25 x extent
    # an ended track's row goes, a new id starts empty, a kept one keeps its samples
    sig = jit.sigma(t[-1] + 0.08, np.array([3, 9]), np.array([0.2, 0.2]))
    assert sig[0] == pytest.approx(0.1) and sig[1] == 0.25
    with pytest.raises(ValueError, match="CentroidJitter"):
        CentroidJitter(floor_m=0.3, ceiling_m=0.25)


def test_track_sigma_jpda_equals_parent_at_the_configured_sigma_and_tightens():
    rng = np.random.default_rng(1)
    parts = np.zeros((2, 200, 5))
    parts[0, :, :2] = rng.normal([0.0, 0.0], 0.2, (200, 2))
    parts[1, :, :2] = rng.normal([5.0, 0.0], 0.2, (200, 2))
    w = np.full((2, 200), 1 / 200)
    cents = np.array([[0.1, 0.0], [-0.45, 0.2], [5.0, 0.1]])
    kw = dict(p_detection=0.9, clutter_density_per_m2=0.01, measurement_sigma_m=0.25)
    ref = SampleJPDA(**kw).associate(parts.copy(), w.copy(), cents, np.random.default_rng(0))
    mine = TrackSigmaJPDA(**kw)
    mine.sigma_rows = np.array([0.25, 0.25])
    same = mine.associate(parts.copy(), w.copy(), cents, np.random.default_rng(0))
    assert np.array_equal(ref.beta, same.beta) and np.array_equal(ref.particles, same.particles)
    mine.sigma_rows = np.array([0.1, 0.25])
    tight = mine.associate(parts.copy(), w.copy(), cents, np.random.default_rng(0))
    # the track with the tight sigma gives the far candidate less weight; the other is unchanged
    assert tight.beta[0, 1] < 0.5 * ref.beta[0, 1]
    assert tight.beta[0, 0] > ref.beta[0, 0]
    assert tight.beta[1, 2] == pytest.approx(ref.beta[1, 2], abs=1e-9)


# --- a 0.5 m x 0.22 m car driving past a still laser, a static post beside its path ------------
CAR_L, CAR_W, SPEED, RATE = 0.5, 0.22, 0.9, 12.8
POST = np.array([0.0, 1.25])  # a 0.08 m post, ~0.45 m beside the car's far side


def _scene(k: int) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Scan k: stamp, returns (N, 2), beams (N,), P(dynamic) (N,), the car's true centre."""
    t = k / RATE
    yaw = 0.15 * np.sin(0.8 * t)  # the car weaves a little: its visible sides change
    centre = np.array([-1.4 + SPEED * t, 0.75 + 0.1 * np.sin(0.8 * t)])
    laser = Pose2D(0.0, 0.0, 0.5 * np.pi)  # beams 0-180 deg, 1 deg apart
    no_discs = np.zeros((0, 3))
    r_car = cast(laser, box_outline(*centre, yaw, CAR_L, CAR_W), no_discs, stamp_s=t, n_beams=181).ranges_m
    r_post = cast(laser, box_outline(*POST, 0.0, 0.08, 0.08), no_discs, stamp_s=t, n_beams=181).ranges_m
    angles = np.deg2rad(np.arange(181.0))
    r = np.minimum(r_car, r_post)
    keep = np.isfinite(r)
    pts = r[keep, None] * np.column_stack([np.cos(angles[keep]), np.sin(angles[keep])])
    pdyn = np.where(r_car[keep] <= r_post[keep], 0.95, 0.25)
    return 100.0 + t, pts, np.flatnonzero(keep), pdyn, centre


def _batch(stamp, pts, beams, pdyn) -> SegmentBatch:
    """Segments: breaks where consecutive returns lie more than 0.1 m apart."""
    cut = np.flatnonzero(np.hypot(*np.diff(pts, axis=0).T) > 0.1) + 1
    bounds = np.concatenate([[0], cut, [len(pts)]]).astype(np.int64)
    return SegmentBatch(stamp, pts, beams.astype(np.int64), pdyn, bounds)


def _run(seed: int, centroid_noise: bool) -> tuple[np.ndarray, float, float]:
    """(distance of each reported centroid of the car's track to the car's box, RMS error of
    its velocity estimate over its last half, mean error of its speed along the path there)."""
    cfg = TrackstampConfig().updated({"tracker": {"random_state": seed, "centroid_noise": centroid_noise}})
    trk = Tracker.from_config(cfg.tracker, cfg.persistency)
    dist, verr, lag = [], [], []
    n = int(2.8 * RATE)
    car_id = None
    for k in range(n):
        stamp, pts, beams, pdyn, centre = _scene(k)
        obs = trk.step(stamp, _batch(stamp, pts, beams, pdyn), Pose2D.identity())
        for o in obs:
            c = o.segment.points_base_m.mean(axis=0)
            if car_id is None and np.hypot(*(c - centre)) < 0.3:
                car_id = o.track_id
            if o.track_id == car_id:
                u = c - centre
                dist.append(np.hypot(max(0.0, abs(u[0]) - CAR_L / 2), max(0.0, abs(u[1]) - CAR_W / 2)))
        if car_id is not None and k > n // 2 and car_id in trk.track_ids:
            _, vel = trk.state_estimates()
            v = vel[list(trk.track_ids).index(car_id)]
            verr.append(np.hypot(v[0] - SPEED, v[1] - 0.08 * np.cos(0.8 * k / RATE)))
            lag.append(v[0] - SPEED)
    return np.array(dist), float(np.sqrt(np.mean(np.square(verr)))) if verr else np.inf, float(np.mean(lag)) if lag else np.nan


def test_small_car_beside_a_post_is_tracked_on_the_car():
    """Over 8 tracker seeds the car's track reports the car, not the post (every reported
    centroid within 5 cm of the car's box), and its velocity over the second half is right:
    median RMS error below 0.35 m/s, mean lag along the car's path under 0.30 m/s. Measured
    (seeds 0-7): with the per-track sigma median 0.33 m/s, lag 0.26 m/s; with 0.25 m for every
    track (centroid_noise off) 0.41 m/s, lag 0.36 m/s (the datmo cars' lag: a track 0.1-0.15 m
    behind the car, the fragments beside it half as likely as the car's segment)."""
    verr, lag = [], []
    for seed in range(8):
        dist, v, lg = _run(seed, centroid_noise=True)
        assert dist.size > 20
        assert np.max(dist) < 0.05, (seed, np.round(dist, 2))
        verr.append(v)
        lag.append(lg)
    assert np.median(verr) < 0.35
    assert np.mean(lag) > -0.30
