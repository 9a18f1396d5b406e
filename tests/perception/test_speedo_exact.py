"""Session-14 speed work on reading, motion detection and segmentation (helper SPEEDO) that must
not change a value, bit for bit:

- scipy's ``ndtr`` saturates (exactly 1.0 from ``NDTR_ONE_FROM`` up, 0.0 from ``NDTR_ZERO_TO``
  down), so the detector's kernel skips the call there (``_ndtr_saturated``);
- the detector with three earlier scans put side by side in the kernel (``_update3_kernel``)
  against the ``np.concatenate`` path and the step-by-step path; the earlier scans' kept
  cos / sin and geometry (``_Past.inv_cs``, ``geometry``) against records without them;
- the segmentation's counting sort of the cell keys (``_cell_order``) against numpy's stable
  argsort; the clusters against scipy on both sides of its size switch; ``segment_batch``'s
  fast path against the converted one;
- the reader: ``LaserScan.trusted`` against the checked constructor, the scan made from float32
  ranges against the generic path, ``PoseInterpolator.at`` (one pass) against the two-pass
  version it replaced, the frames of a log with the hand decoders against rosbags' decoding.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.special import ndtr

from tests.perception.test_speedp_exact import _same, _scans, _state
from trackstamp.io import rosbag
from trackstamp.perception import motion, segmentation, special
from trackstamp.perception.motion import MotionDetector
from trackstamp.records import LaserScan, Pose2D

needs_special = pytest.mark.skipif(not special.AVAILABLE, reason="scipy exports no ndtr/expit for kernels")


def test_ndtr_saturates_where_the_kernel_skips_it():
    rng = np.random.default_rng(14)
    hi = np.concatenate([np.linspace(motion.NDTR_ONE_FROM, 60.0, 500_001), rng.uniform(10, 1e6, 200_000),
                         10.0 ** rng.uniform(1, 308, 50_000), [np.inf, np.nextafter(motion.NDTR_ONE_FROM, 11.0)]])
    lo = -np.concatenate([np.linspace(-motion.NDTR_ZERO_TO, 300.0, 500_001), rng.uniform(38.5, 1e6, 200_000),
                          10.0 ** rng.uniform(np.log10(38.5), 308, 50_000), [np.inf]])
    assert np.all(ndtr(hi) == 1.0)
    lo_p = ndtr(lo)
    assert np.all(lo_p == 0.0) and not np.signbit(lo_p).any()
    # the margins: just inside them scipy is not saturated yet (the thresholds are not loose by much)
    assert ndtr(8.0) < 1.0 and ndtr(-37.0) > 0.0


@njit(cache=True)
def _saturated_values(x):  # pragma: no cover - compiled
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = motion._ndtr_saturated(x[i])
    return out


@needs_special
def test_saturated_ndtr_is_scipys():
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.normal(0, s, 100_000) for s in (1.0, 5.0, 20.0, 60.0)]
                       + [np.array([10.0, np.nextafter(10.0, 0), -38.5, np.nextafter(-38.5, 0), np.inf, -np.inf,
                                    np.nan, 0.0, -0.0, 8.29, -37.7])])
    assert np.array_equal(_saturated_values(x), ndtr(x), equal_nan=True)


def _runs(scans, poses, modes, **kw):
    """Per mode ("three": the default, "concat": ``fused_three`` off, "stepwise": ``fused`` off,
    "bare": the earlier scans' records stripped of their kept cos / sin and geometry before every
    update): per scan P and the detector's state."""
    out = {}
    for mode in modes:
        det = MotionDetector(**kw)
        det.fused = mode != "stepwise"
        det.fused_three = mode != "concat"
        runs = []
        for sc, p in zip(scans, poses, strict=True):
            if mode == "bare":
                for q in det._buffer:
                    q.__dict__.update(inv_cs=None, geometry=None)
            runs.append((det.update(sc, p), _state(det)))
        out[mode] = runs
    return out


@needs_special
@pytest.mark.parametrize("seed", [2, 7])
@pytest.mark.parametrize("kw", [{}, {"pool_k": 0}, {"long_lags_s": (0.9,)}, {"n_previous_scans": 2},
                                {"occlusion_fallback_lags_s": (0.6, 0.9)}, {"neighbour_beams": 0}])
def test_three_scans_side_by_side_in_the_kernel(monkeypatch, seed, kw):
    calls = {"three": 0}
    three = motion._update3_kernel

    def counted(*a):
        calls["three"] += 1
        return three(*a)

    monkeypatch.setattr(motion, "_update3_kernel", counted)
    scans, poses = _scans(seed)
    runs = _runs(scans, poses, ("three", "concat", "stepwise", "bare"), **kw)
    assert _same(runs["three"], runs["stepwise"])
    assert _same(runs["concat"], runs["stepwise"])
    assert _same(runs["bare"], runs["stepwise"])
    if "n_previous_scans" not in kw and "long_lags_s" not in kw:
        assert calls["three"] > 20  # the three-scan kernel served the steady state
    elif "n_previous_scans" in kw:
        assert calls["three"] == 0
    p = np.concatenate([r[0] for r in runs["three"][10:]])
    assert p.max() > 0.7 and p.min() < 0.45


def test_cell_order_is_the_stable_argsort():
    rng = np.random.default_rng(3)
    for trial in range(400):
        n = int(rng.integers(1, 400))
        nx, ny = int(rng.integers(1, 60)), int(rng.integers(3, 60))
        cx = rng.integers(0, nx, n).astype(np.int64)
        cy = rng.integers(0, ny - 2, n).astype(np.int64)
        if trial % 4 == 0:  # many points per cell
            cx //= 8
            cy //= 8
        keys = cx * ny + cy
        assert np.array_equal(segmentation._cell_order(cx, cy, nx, ny), np.argsort(keys, kind="mergesort"))


def _scipy_labels(p, d):
    if p.shape[0] == 1:
        return np.zeros(1, dtype=np.int64)
    lab = fcluster(linkage(p, method="single"), t=d, criterion="distance")
    _, first = np.unique(lab, return_index=True)  # number clusters by their first point
    rank = np.empty(lab.max() + 1, dtype=np.int64)
    rank[lab[np.sort(first)]] = np.arange(first.size)
    return rank[lab]


@pytest.mark.parametrize("extent_m", [3.0, 60.0, 5e4])  # the last beyond the counting sort's size switch
def test_clusters_match_scipy_on_both_sides_of_the_sort_switch(extent_m):
    rng = np.random.default_rng(int(extent_m))
    for _ in range(40):
        n = int(rng.integers(1, 250))
        centres = rng.uniform(-extent_m / 2, extent_m / 2, (max(1, n // 8), 2))
        p = centres[rng.integers(0, centres.shape[0], n)] + rng.normal(0, 0.15, (n, 2))
        p[: n // 10] = np.round(p[: n // 10], 1)  # exact distances at the threshold too
        got = segmentation.single_linkage_labels(p, 0.3)
        assert np.array_equal(got, _scipy_labels(p, 0.3))


def test_segment_batch_fast_path_equals_the_converted_one():
    rng = np.random.default_rng(8)
    for _ in range(50):
        n = int(rng.integers(0, 300))
        p = np.cumsum(rng.normal(0, 0.12, (n, 2)), axis=0) + 5.0
        beams = np.sort(rng.choice(361, n, replace=False)).astype(np.int64)
        pd = rng.uniform(0, 1, n)
        a = segmentation.segment_batch(p, beams, pd, 1.5, min_points=2, max_range_m=8.0,
                                       origin_base_m=np.array([0.1, 0.0]))
        b = segmentation.segment_batch(p.tolist(), beams.tolist(), pd.tolist(), 1.5, min_points=2,
                                       max_range_m=8.0, origin_base_m=np.array([0.1, 0.0]))
        for name in ("stamp_s", "points_base_m", "beam_indices", "p_dynamic", "bounds"):
            assert _same(getattr(a, name), getattr(b, name))


def _scan_fields(s: LaserScan) -> list:
    return [s.stamp_s, s.angle_min_rad, s.angle_increment_rad, s.ranges_m, s.range_min_m, s.range_max_m,
            s.frame_id, type(s.stamp_s), type(s.range_max_m)]


def test_scan_from_float32_ranges_equals_the_checked_path():
    rng = np.random.default_rng(1)
    for k in range(200):
        r = rng.uniform(-1, 40, 361).astype(np.float32)
        r[rng.random(361) < 0.1] = np.nan
        r[rng.random(361) < 0.05] = np.inf
        rmin, rmax = (0.05, 30.0) if k % 2 else (float("nan"), float("inf"))
        fast = rosbag._make_scan(12.5 + k, "/laser", -1.57, 0.0087, r, rmin, rmax, None, "/scan", k)
        ref = rosbag._make_scan(12.5 + k, "/laser", -1.57, 0.0087, r.tolist(), rmin, rmax, None, "/scan", k)
        made = LaserScan(fast.stamp_s, fast.angle_min_rad, fast.angle_increment_rad, fast.ranges_m,
                         fast.range_min_m, fast.range_max_m, fast.frame_id)
        assert type(fast) is LaserScan and vars(fast).keys() == vars(ref).keys()
        assert _same(_scan_fields(fast), _scan_fields(ref)) and _same(_scan_fields(made), _scan_fields(fast))


def _at_before(samples: list, max_gap_s: float, stamp_s: float):
    """``PoseInterpolator.at`` as it was (a generator for the sample after, a loop for the one before)."""
    s = samples
    if not s:
        return None
    while len(s) >= 3 and s[1][0] <= stamp_s:
        s.pop(0)
    if stamp_s <= s[0][0]:
        return s[0][1] if s[0][0] - stamp_s <= max_gap_s else None
    after = next((b for b in s if b[0] >= stamp_s), None)
    before = s[0]
    for b in s:
        if b[0] <= stamp_s:
            before = b
        else:
            break
    if after is None:
        if stamp_s - before[0] > max_gap_s:
            return None
        if len(s) < 2:
            return before[1]
        before, after = s[-2], s[-1]
    elif after[0] - before[0] > 2 * max_gap_s:
        return None
    if after[0] == before[0]:
        return after[1]
    a = (stamp_s - before[0]) / (after[0] - before[0])
    p, q = before[1], after[1]
    dyaw = rosbag._wrap(q.yaw_rad - p.yaw_rad)
    return Pose2D(p.x_m + a * (q.x_m - p.x_m), p.y_m + a * (q.y_m - p.y_m), rosbag._wrap(p.yaw_rad + a * dyaw))


def test_pose_interpolation_one_pass_equals_the_two_pass_version():
    rng = np.random.default_rng(6)
    n_poses = 0
    for _ in range(300):
        gap = float(rng.choice([0.05, 0.2, 1.0]))
        interp, ref = rosbag.PoseInterpolator(gap), []
        t = 0.0
        for _ in range(int(rng.integers(1, 30))):
            if rng.random() < 0.6 or not ref:  # samples, sometimes repeated stamps, unsorted now and then
                t += float(rng.choice([0.0, 0.01, 0.02, rng.uniform(0, 0.5)])) * (-1 if rng.random() < 0.05 else 1)
                pose = Pose2D(float(rng.normal()), float(rng.normal()), float(rng.uniform(-np.pi, np.pi)))
                interp.add(t, pose)
                if ref and ref[-1][0] == t:
                    ref[-1] = (t, pose)
                else:
                    ref.append((t, pose))
            else:
                q = t + float(rng.uniform(-0.3, 0.6))
                got, want = interp.at(q), _at_before(ref, gap, q)
                assert (got is None) == (want is None)
                if got is not None:
                    assert (got.x_m, got.y_m, got.yaw_rad) == (want.x_m, want.y_m, want.yaw_rad)
                    n_poses += 1
                assert [(b.stamp_s, b.pose) for b in interp._samples] == ref
    assert n_poses > 500


def test_frames_with_hand_decoders_equal_rosbags_decoding(tmp_path, monkeypatch):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path / "crowded"
    write_crowded_log(log, 1.5, seed=4, n_targets=10)

    def frames():
        out = []
        with rosbag.open_log(log) as lg:
            for fr in lg.frames():
                p = fr.odom_T_base
                out.append([fr.index, fr.image, type(fr), p.x_m, p.y_m, p.yaw_rad, *_scan_fields(fr.scan)])
        return out

    fast = frames()
    monkeypatch.setattr(rosbag, "_laser_scan_cdr", lambda *a: None)
    monkeypatch.setattr(rosbag, "_odometry_cdr", lambda *a: None)
    assert len(fast) > 50 and _same(fast, frames())
