"""Session-9 speed work on the front end that must not change a value (bit for bit):

- the motion detector's one-call path (``MotionDetector._fused_update``: ``_update_kernel`` with
  scipy's own ``ndtr`` / ``expit`` called from the kernel) against the step-by-step path
  (``fused = False``), on simulated scans with bad input mixed in, on a simulated campus log and
  on the real datmo / leg_tracker bags: P(dynamic), the returns and the scans it remembers;
- the beam walk (``_walk_beam``, cross products instead of ``atan2``) against ``_centre_beam``'s
  arithmetic, and the vacated test's cheap range (decides only far from the test's edge);
- the reference choice (``_choose_references``) against the ``min(..., key=...)`` it replaced;
- scipy's functions as the kernels call them against the ufuncs;
- ``segment_batch`` (finiteness checked in the kernel, the batch made without its checks)
  against the checked construction it replaced;
- the reader's range cleaning (``io.rosbag._clean_ranges``) against its numpy expression;
- the whole front end over a simulated campus log with every new path against every old one.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from scipy.special import expit, ndtr

from trackstamp.io import rosbag
from trackstamp.perception import motion, segmentation, special
from trackstamp.perception.motion import MotionDetector
from trackstamp.records import LaserScan, Pose2D, SegmentBatch

needs_special = pytest.mark.skipif(not special.AVAILABLE, reason="scipy exports no ndtr/expit for kernels")
"""Without them the detector has no one-call path (its tests would compare the old path with itself)."""


@njit(cache=True)
def _special_values(x):  # pragma: no cover - compiled
    out = np.empty((2, x.shape[0]))
    for i in range(x.shape[0]):
        out[0, i] = special.ndtr(x[i], 0)
        out[1, i] = special.expit(x[i], 0)
    return out


@needs_special
def test_special_functions_are_scipys():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, s, 200_000) for s in (0.3, 1.0, 3.0, 10.0, 40.0, 800.0)]
                       + [np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 8.29, -37.7, 1e-300, -1e-300])])
    got = _special_values(x)
    assert np.array_equal(got[0], ndtr(x), equal_nan=True)
    assert np.array_equal(got[1], expit(x), equal_nan=True)


def _references_before(det: MotionDetector, stamp_s: float) -> list:
    """``MotionDetector._references`` as it was (``min`` with a key per target)."""
    buf = det._buffer
    if not buf:
        return []
    half, max_age = 0.5 * det.scan_interval_s, det.max_age_s
    ages = [stamp_s - p.scan.stamp_s for p in buf]
    cand = [j for j, a in enumerate(ages) if a >= half and a > 0 and a <= max_age]
    if not cand:
        return []
    chosen: list[int] = []
    targets = [k * det.scan_interval_s for k in range(1, det.n_previous_scans + 1)] + list(det.long_lags_s)
    for target in targets:
        j = min(cand, key=lambda i: abs(ages[i] - target))
        if j not in chosen:
            chosen.append(j)
    return [buf[j] for j in chosen]


@pytest.mark.parametrize("kw", [{}, {"n_previous_scans": 1}, {"long_lags_s": (0.45, 0.9)},
                                {"scan_interval_s": 0.0, "n_previous_scans": 4}])
def test_reference_choice_matches_min_with_key(kw):
    rng = np.random.default_rng(4)
    det = MotionDetector(**kw)
    n_checked = 0
    for trial in range(300):
        det.reset()
        t = 0.0
        for _ in range(int(rng.integers(1, 40))):  # irregular rates, repeated stamps, exact ties
            t += float(rng.choice([0.0, 1 / 37.5, 0.075, 0.15, rng.uniform(0, 0.3)]))
            sc = LaserScan(t, -1.0, 0.5, np.ones(5))
            det._remember(sc, Pose2D.identity(), np.zeros((0, 2)), (np.ones(5), np.zeros(5, bool)))
        for now in (t, t + 0.15, t + float(rng.uniform(0, 1.2)), t + 0.0375 * trial % 1.0):
            got = det._references(now)
            assert [id(p) for p in got] == [id(p) for p in _references_before(det, now)]
            n_checked += len(got) > 0
    assert n_checked > 100


@pytest.mark.parametrize("a0, inc, n", [(-np.pi / 2, np.pi / 360, 361), (-2.35, 0.0065, 721), (0.3, 0.0175, 300),
                                         (-np.pi, 2 * np.pi / 361, 360), (-np.pi, 2 * np.pi / 360, 360),
                                         (1.0, -0.01, 100), (-0.7, 0.7, 3)])
def test_beam_walk_gives_centre_beam(a0, inc, n):
    """Where the walk finds a beam it is ``_centre_beam``'s (the arithmetic the detector had),
    for directions anywhere, on the wedges' edges and a hair beside them; it finds most."""
    rng = np.random.default_rng(9)
    edges = motion.beam_edges(a0, inc, n)
    ang = np.concatenate([rng.uniform(-4, 4, 20_000), a0 + (np.arange(-1, n + 2) - 0.5) * inc])
    ang = np.concatenate([ang + off for off in (0.0, 1e-13, -1e-13, 1e-10, -1e-10, 2e-9, -2e-9, 1e-6)])
    rng_m = rng.uniform(0.01, 120, ang.size)
    qx, qy = rng_m * np.cos(ang), rng_m * np.sin(ang)
    centre = a0 + inc * 0.5 * (n - 1)
    found = 0
    for k in range(ang.size):
        exact = motion._beam_of(qx[k], qy[k], centre, inc, n)
        for guess in (exact, exact + 3, int(rng.integers(-2, n + 2))):
            b = motion._walk_beam(qx[k], qy[k], edges, guess)
            if b >= 0:
                assert b == exact and 0 <= b < n
                found += 1
    if edges.shape[0]:
        assert found > 0.3 * ang.size
    else:  # decreasing increment, coarse or full-circle field: no walk
        assert found == 0


def _scans(seed: int, n_scans: int = 80, n: int = 361) -> tuple[list[LaserScan], list[Pose2D]]:
    """A wall with no-return holes, a walker crossing, one receding along a beam, a bush, the
    ego driving and turning; and bad input: NaN / negative ranges, an all-no-return scan, a scan
    of another length, one of length 0, a gap over 1 s, a stamp going backwards."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(4, 25, n)
    base[rng.random(n) < 0.1] = np.inf
    scans, poses = [], []
    t = 0.0
    for k in range(n_scans):
        r = base.copy()
        r[60 + 2 * k:68 + 2 * k] = 6.0 - 0.02 * k
        r[250:256] = 3.0 + 0.05 * k
        r[300:320] = 9.0 + rng.normal(0, 0.15, 20)
        r[rng.random(n) < 0.03] = np.inf
        r[rng.random(n) < 0.01] = np.nan
        r[rng.random(n) < 0.01] = -1.0
        if k == 20:
            r[:] = np.inf
        if k == 30:
            r = r[:181]
        if k == 40:
            r = r[:0]
        t += 1.5 if k == 50 else (-0.1 if k == 65 else 1 / 37.5)
        scans.append(LaserScan(t, -np.pi / 2 if k != 30 else -np.pi / 4, np.pi / (n - 1), r,
                               range_min_m=0.05, range_max_m=30.0))
        poses.append(Pose2D(0.02 * k, 0.01 * k, 0.004 * k))
    return scans, poses


def _state(det: MotionDetector) -> list:
    out = [det.last_points_laser_m, det.last_beam_indices, det.last_n_references]
    for p in det._buffer:
        out += [p.scan.stamp_s, p.windows[0], p.windows[1], p.points_laser_m, p.table.values, p.table.nr_win,
                p.laser_T_odom]
    return out


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and a.dtype == b.dtype and \
            np.array_equal(a, b, equal_nan=True)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def _detector_runs(scans, poses, **kw) -> tuple[list, list]:
    """(per scan: P and the detector's state) with the one-call path, then with the step-by-step one."""
    runs = []
    for fused in (True, False):
        det = MotionDetector(**kw)
        det.fused = fused
        runs.append([(det.update(sc, p), _state(det)) for sc, p in zip(scans, poses, strict=True)])
    return runs[0], runs[1]


@pytest.mark.parametrize("seed", [3, 8])
@pytest.mark.parametrize("kw", [{}, {"pool_k": 0}, {"n_previous_scans": 1, "min_receding_scans": 1},
                                {"margin_per_rad_m": 0.0, "long_lags_s": (0.9,)}, {"mixed_pixel_jump_m": 0.0},
                                {"neighbour_beams": 0}])
@needs_special
def test_fused_detector_matches_stepwise(seed, kw):
    scans, poses = _scans(seed)
    fused, ref = _detector_runs(scans, poses, **kw)
    assert _same(fused, ref)
    p = np.concatenate([f[0] for f in fused[10:]])
    assert p.max() > 0.7 and p.min() < 0.45  # motion found, the wall static


@needs_special
def test_fused_detector_keeps_state_for_the_stepwise_path():
    """Scans alternating between the paths (as when options or geometries change) give the
    step-by-step values throughout: the one-call path remembers what the other reads."""
    scans, poses = _scans(5)
    det, ref = MotionDetector(), MotionDetector()
    ref.fused = False
    for k, (sc, p) in enumerate(zip(scans, poses, strict=True)):
        det.fused = k % 3 != 0
        assert _same(det.update(sc, p), ref.update(sc, p))
        assert _same(_state(det), _state(ref))


@pytest.fixture(scope="module")
def campus_log(tmp_path_factory):
    from trackstamp.sim.simulate import simulate_log

    out = tmp_path_factory.mktemp("speedp") / "campus"
    simulate_log(out, scenario="campus", duration_s=8.0, seed=12, camera=False)
    return out


def _log_scans(path, max_scans: int = 100_000) -> tuple[list[LaserScan], list[Pose2D]]:
    scans, poses = [], []
    with rosbag.open_log(path) as lg:
        base_T_laser = lg.calibration.base_T_laser.to_pose2d()
        for fr in lg.frames():
            scans.append(fr.scan)
            poses.append(base_T_laser if fr.odom_T_base is None else fr.odom_T_base.compose(base_T_laser))
            if len(scans) >= max_scans:
                break
    return scans, poses


@needs_special
def test_fused_detector_matches_stepwise_on_simulated_campus(campus_log):
    scans, poses = _log_scans(campus_log)
    fused, ref = _detector_runs(scans, poses)
    assert len(fused) > 250
    assert _same(fused, ref)
    assert sum(int((f[0] > 0.6).sum()) for f in fused) > 500  # moving things were flagged


@needs_special
@pytest.mark.shared_data
@pytest.mark.parametrize("bag", ["datmo/overtakes.bag", "leg_tracker/demo_stationary_simple_environment.bag"])
def test_fused_detector_matches_stepwise_on_real_bags(shared_data, bag):
    path = shared_data / "real" / bag
    if not path.is_file():
        pytest.skip(f"{path} missing")
    scans, poses = _log_scans(path, max_scans=1500)
    fused, ref = _detector_runs(scans, poses)
    assert len(fused) > 300
    assert _same(fused, ref)


def _segment_batch_before(points_m, beam_indices, p_dynamic, stamp_s, distance_threshold_m=0.3, min_points=1,
                          base_T_laser=None, max_range_m=np.inf, origin_base_m=None) -> SegmentBatch:
    """``segment_batch`` as it was: numpy checks, then the batch's checked constructor."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    n = p.shape[0]
    bi = np.asarray(beam_indices, dtype=np.int64).reshape(-1)
    pd = np.full(n, 0.5) if p_dynamic is None else np.asarray(p_dynamic, dtype=np.float64).reshape(-1)
    if n == 0:
        return SegmentBatch(float(stamp_s), np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0),
                            np.zeros(1, np.int64))
    if origin_base_m is None:
        origin_base_m = np.zeros(2) if base_T_laser is None else np.array([base_T_laser.x_m, base_T_laser.y_m])
    if base_T_laser is not None:
        p = base_T_laser.apply(p)
    ps, bs, ds, bounds = segmentation._segments(segmentation._checked(p, distance_threshold_m), bi, pd,
                                                float(distance_threshold_m), int(min_points), float(max_range_m),
                                                float(origin_base_m[0]), float(origin_base_m[1]))
    return SegmentBatch(float(stamp_s), ps, bs, ds, bounds)


def test_segment_batch_matches_checked_construction(campus_log):
    scans, _ = _log_scans(campus_log, max_scans=150)
    rng = np.random.default_rng(2)
    mount = Pose2D(0.3, -0.1, 0.05)
    n_segments = 0
    for sc in scans:
        pts, beams = motion.valid_returns(sc)
        pd = rng.random(beams.size)
        for kw in ({}, {"min_points": 3, "max_range_m": 12.0, "origin_base_m": np.array([0.2, 0.0])},
                   {"base_T_laser": mount, "max_range_m": 20.0}, {"distance_threshold_m": 0.7}):
            got = segmentation.segment_batch(pts, beams, pd, sc.stamp_s, **kw)
            want = _segment_batch_before(pts, beams, pd, sc.stamp_s, **kw)
            assert got.stamp_s == want.stamp_s
            for f in ("points_base_m", "beam_indices", "p_dynamic", "bounds"):
                assert _same(getattr(got, f), getattr(want, f))
            n_segments += len(got)
    assert n_segments > 1000
    bad = np.ones((4, 2))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        segmentation.segment_batch(bad, np.arange(4), None, 0.0)
    with pytest.raises(ValueError, match="distance_threshold_m"):
        segmentation.segment_batch(np.ones((4, 2)), np.arange(4), None, 0.0, distance_threshold_m=0.0)


def test_clean_ranges_matches_numpy():
    rng = np.random.default_rng(6)
    raw = rng.uniform(-5, 90, 50_000).astype(np.float32)
    raw[rng.random(raw.size) < 0.05] = np.nan
    raw[rng.random(raw.size) < 0.05] = np.inf
    raw[rng.random(raw.size) < 0.05] = -np.inf
    raw[rng.random(raw.size) < 0.05] = 0.0
    raw[:4] = [0.05, 80.0, np.float32(0.05), np.nextafter(np.float32(80.0), np.float32(0))]
    for rmin, rmax in ((0.05, 80.0), (0.0, np.inf), (2.0, 30.0)):
        want = np.array(raw, dtype=np.float64)
        good = (want > 0) & (want >= rmin) & (want <= rmax)
        no_return = ~good & ((want > rmax) | (want == 0))  # +inf (beyond range_max) and 0: no return
        want[~good & ~no_return] = np.nan  # NaN, -inf, negative, below range_min: no measurement
        want[no_return] = np.inf
        got = rosbag._clean_ranges(raw, rmin, rmax)
        assert _same(got, want)


def _frontend_run(log, old: bool, monkeypatch) -> list:
    from trackstamp.config import TrackstampConfig
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline import frontend as fem
    from trackstamp.pipeline.build import make_front_end

    with monkeypatch.context() as m:
        if old:
            m.setattr(MotionDetector, "fused", False)
            m.setattr(fem.FrontEnd, "_returns_base",
                      lambda self, scan: (lambda pb: (self.base_T_laser.apply(pb[0]), pb[1]))(self._returns(scan)))
            m.setattr(segmentation, "segment_batch", _segment_batch_before)
            import trackstamp.pipeline.build as build

            m.setattr(build, "segment_batch", _segment_batch_before)
            m.setattr(rosbag, "_clean_ranges", None)  # must not be reached: patched below
            orig = rosbag._make_scan

            def make_scan(stamp, frame_id, a0, inc, raw, rmin, rmax, path, topic, index):
                return orig(stamp, frame_id, a0, inc, list(map(float, raw)), rmin, rmax, path, topic, index)

            m.setattr(rosbag, "_make_scan", make_scan)
        cfg = TrackstampConfig()
        out = []
        with rosbag.open_log(log, cfg.reader) as lg:
            fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(),
                                has_pose=lg.has_pose, use_camera=False)
            for fr in lg.frames():
                r = fe.process(fr)
                out.append((r.stamp_s, fr.scan.ranges_m, [(o.track_id, o.segment.points_base_m, o.segment.beam_indices,
                                                           o.segment.p_dynamic, o.speed_mps, o.redetected,
                                                           o.persistency) for o in r.observations],
                            r.velocities_base_mps, [(s.track_id, s.heading_base, s.history) for s in r.samples]))
            fe.finish()
    return out


def test_frontend_same_outputs_as_before(campus_log, monkeypatch):
    new = _frontend_run(campus_log, False, monkeypatch)
    old = _frontend_run(campus_log, True, monkeypatch)
    assert sum(len(f[2]) for f in new) > 100  # tracks were observed
    assert _same(new, old)
