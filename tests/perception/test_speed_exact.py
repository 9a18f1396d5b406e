"""Speed work that must not change a value: the fused motion-detector evidence and the compiled
heading extents against the step-by-step versions they replace, bit for bit, and the front end
on a simulated log giving the same observations whichever path computes them.

- ``MotionDetector._compiled_evidence`` (forward test, ``ndtr``, then free space, vacated gaps,
  receding test, mixed pixels and pooling in one compiled call) against the sequence of
  ``_forward_evidence``, ``vacated_gaps``, ``receding_log_odds`` on the returns with enough
  vacated fronts, the mixed-pixel reset and ``pool_chains`` (the detector's path before);
- ``features.laser.heading_extents_packed`` (compiled spans) against the numpy expression it replaced;
- ``FrontEnd`` over a few seconds of the benchmark's crowded scene: the observations,
  velocities, headings and histories are the same with the step-by-step detector, the numpy
  extents and the numpy versions of the front end's kernels (velocity lookup, headings,
  running maxima) patched in.
"""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.features import laser
from trackstamp.perception import motion
from trackstamp.perception.motion import MotionDetector
from trackstamp.records import LaserScan, Pose2D

_RECEDING_CANDIDATES: list[int] = []
"""Per scan of the step-by-step path: returns with enough vacated fronts (the receding test ran)."""


def _stepwise_evidence(self, scan, beams, points, refs, prev_T_curs, margins, tables, log_odds, prior,
                       cur_window_min, mixed_beam):
    """The detector's log-odds computed as before the fused kernel (one step per call)."""
    prev_scans = [p.scan for p in refs]
    test, total = motion._forward_evidence(points, prev_T_curs, prev_scans, margins, tables, self.range_sigma_m,
                                           self.range_sigma_fraction, log_odds, prior)
    lags = np.array([scan.stamp_s - p.scan.stamp_s for p in refs])
    gaps = motion.vacated_gaps(scan, beams, prev_T_curs, [p.points_laser_m for p in refs],
                               [p.front_ok for p in refs], free_margin_m=self.free_margin_m,
                               neighbour_beams=self.neighbour_beams, no_return_range_m=self.no_return_range_m,
                               cur_window_min_m=cur_window_min)
    cols = np.flatnonzero(np.isfinite(gaps).sum(axis=0) >= self.min_receding_scans)
    _RECEDING_CANDIDATES.append(cols.size)
    if cols.size:
        seen, _, p_same, p_occl, _ = test
        total[cols] += motion.receding_log_odds(
            gaps[:, cols], lags, seen[:, cols], p_occl[:, cols], p_same[:, cols],
            log_odds_recede=motion._logit(self.p_recede), max_object_speed_mps=self.max_object_speed_mps,
            free_margin_m=self.free_margin_m, recede_tolerance_m=self.recede_tolerance_m,
            recede_tolerance_fraction=self.recede_tolerance_fraction, min_receding_scans=self.min_receding_scans)
    total[mixed_beam[beams]] = prior
    return motion.pool_chains(points, total, k=self.pool_k, gap_m=self.pool_gap_m,
                              min_log_odds=motion._logit(self.pool_min_p))


def _scans(seed: int, n_scans: int = 60, n: int = 361) -> tuple[list[LaserScan], list[Pose2D]]:
    """A wall with no-return holes, a walker crossing the beams, one receding along a beam,
    a bush of range jitter, the ego driving and turning."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(4, 25, n)
    base[rng.random(n) < 0.1] = np.inf
    scans, poses = [], []
    for k in range(n_scans):
        r = base.copy()
        lo = 60 + 2 * k
        r[lo:lo + 8] = 6.0 - 0.02 * k  # crossing
        r[250:256] = 3.0 + 0.05 * k  # receding: its earlier returns are vacated in front of it
        r[300:320] = 9.0 + rng.normal(0, 0.15, 20)  # vegetation
        r[rng.random(n) < 0.03] = np.inf
        scans.append(LaserScan(k / 37.5, -np.pi / 2, np.pi / (n - 1), r, range_min_m=0.05, range_max_m=30.0))
        poses.append(Pose2D(0.02 * k, 0.01 * k, 0.004 * k))
    return scans, poses


@pytest.mark.parametrize("seed", [3, 8])
@pytest.mark.parametrize("kw", [{}, {"pool_k": 0}, {"n_previous_scans": 1, "min_receding_scans": 1},
                                {"margin_per_rad_m": 0.0, "long_lags_s": (0.9,)}])
def test_fused_evidence_matches_stepwise(monkeypatch, seed, kw):
    monkeypatch.setattr(MotionDetector, "fused", False)  # _compiled_evidence's path (the one-call path:
    scans, poses = _scans(seed)                           # test_speedp_exact.py)

    def run() -> list[np.ndarray]:
        det = MotionDetector(**kw)
        return [det.update(sc, p) for sc, p in zip(scans, poses, strict=True)]

    fused = run()
    monkeypatch.setattr(MotionDetector, "_compiled_evidence", _stepwise_evidence)
    _RECEDING_CANDIDATES.clear()
    reference = run()
    assert all(np.array_equal(a, b) for a, b in zip(fused, reference, strict=True))
    assert sum(_RECEDING_CANDIDATES) > 0  # the receding test had returns to judge
    flagged = np.concatenate(fused[10:])
    assert flagged.max() > 0.7 and flagged.min() < 0.45  # motion found, the wall static (p_static 0.4)


def _extents_numpy(pts: np.ndarray, counts: np.ndarray, headings: np.ndarray) -> np.ndarray:
    """The numpy spans the compiled kernel replaced (principal axis for bad headings)."""
    n = len(counts)
    out = np.zeros((n, 2))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    seg = np.repeat(np.arange(n), counts)
    h = np.asarray(headings, dtype=np.float64).reshape(n, 2).copy()
    norm = np.hypot(h[:, 0], h[:, 1])
    bad = ~(np.isfinite(norm) & (norm > 0))
    if np.any(bad):
        c = np.add.reduceat(pts, starts, axis=0) / counts[:, None]
        d = pts - c[seg]
        theta = laser._major_angle(np.add.reduceat(d[:, 0] ** 2, starts), np.add.reduceat(d[:, 0] * d[:, 1], starts),
                                   np.add.reduceat(d[:, 1] ** 2, starts))
        h[bad] = np.column_stack([np.cos(theta), np.sin(theta)])[bad]
        norm[bad] = 1.0
    h /= norm[:, None]
    a = np.einsum("ij,ij->i", pts, h[seg])
    b = pts[:, 1] * h[seg, 0] - pts[:, 0] * h[seg, 1]
    out[:, 0] = np.maximum.reduceat(a, starts) - np.minimum.reduceat(a, starts)
    out[:, 1] = np.maximum.reduceat(b, starts) - np.minimum.reduceat(b, starts)
    return out


def test_heading_extents_kernel_matches_numpy():
    rng = np.random.default_rng(11)
    for _ in range(400):
        n = int(rng.integers(1, 25))
        counts = rng.integers(1, 40, n)
        pts = rng.normal(0, 1, (int(counts.sum()), 2)) * rng.uniform(0.01, 30) + rng.normal(0, 20, 2)
        h = rng.normal(0, 1, (n, 2))
        h[rng.random(n) < 0.2] = np.nan  # no heading yet: principal axis
        h[rng.random(n) < 0.1] = 0.0
        got = laser.heading_extents_packed(pts, counts, h)
        assert np.array_equal(got, _extents_numpy(pts, counts, h))
        assert np.all(got >= 0)


def _headings_numpy(held, vel, speed, c, s, min_speed, headings, unit, fresh):
    """``pipeline.frontend._headings_kernel`` as the numpy expressions it replaced."""
    held_base = np.column_stack([c * held[:, 0] + s * held[:, 1], -s * held[:, 0] + c * held[:, 1]])
    f = speed >= min_speed
    fresh[:] = f
    headings[:] = np.where(f[:, None], vel, held_base)
    v_odom = np.column_stack([c * vel[:, 0] - s * vel[:, 1], s * vel[:, 0] + c * vel[:, 1]])
    unit[:] = 0.0
    unit[f] = v_odom[f] / speed[f, None]


def _velocities_numpy(ids, want, vel_odom, c, s, out):
    """``pipeline.frontend._velocities_kernel`` as the numpy lookup it replaced."""
    order = np.argsort(ids)
    pos = np.minimum(np.searchsorted(ids[order], want), ids.size - 1)
    found = ids[order][pos] == want
    v = vel_odom[order[pos[found]]]
    out[found] = np.column_stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]])


def _frontend_outputs(tmp_path, monkeypatch, stepwise: bool):
    from trackstamp.bench.frontend import write_crowded_log
    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    log = tmp_path / "crowded"
    if not log.exists():
        write_crowded_log(log, 4.0, seed=9, n_targets=20)
    with monkeypatch.context() as m:
        if stepwise:
            m.setattr(MotionDetector, "fused", False)
            m.setattr(MotionDetector, "_compiled_evidence", _stepwise_evidence)
            m.setattr(laser, "_extents_kernel", None)  # must not be reached
            import trackstamp.pipeline.frontend as fem
            m.setattr(fem, "heading_extents_packed", _extents_numpy)
            m.setattr(fem.FrontEnd, "fused_history", False)  # the step-by-step calls patched here
            m.setattr(fem, "_headings_kernel", _headings_numpy)
            m.setattr(fem, "_velocities_kernel", _velocities_numpy)
            m.setattr(fem, "_maximum_kernel", lambda a, b, out: np.maximum(a, b, out=out))
        cfg = TrackstampConfig()
        out = []
        with open_log(log, cfg.reader) as lg:
            fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(),
                                has_pose=lg.has_pose, use_camera=False)
            for fr in lg.frames():
                r = fe.process(fr)
                hist = [fe.buffers[o.track_id].history.copy() for o in r.observations if o.track_id in fe.buffers]
                out.append((r.stamp_s, [(o.track_id, o.segment.points_base_m.copy(), o.speed_mps, o.redetected,
                                         o.persistency) for o in r.observations],
                            r.velocities_base_mps.copy(), hist,
                            [(s.track_id, s.heading_base.copy(), s.history.copy()) for s in r.samples]))
            fe.finish()
    return out


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def test_frontend_same_outputs_as_stepwise(tmp_path, monkeypatch):
    fast = _frontend_outputs(tmp_path, monkeypatch, stepwise=False)
    ref = _frontend_outputs(tmp_path, monkeypatch, stepwise=True)
    assert sum(len(f[1]) for f in fast) > 100  # tracks were observed
    assert sum(len(f[4]) for f in fast) > 10  # and sampled
    assert _same(fast, ref)
