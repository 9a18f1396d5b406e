"""Occlusion fallback of the motion detector (``occlusion_fallback_lags_s``, ``occlusion_bracket``):
a spot that every regular earlier scan saw only through a passing occluder gets the evidence of
an older scan that saw it, moving or static as that scan says."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logit

from tests.perception.perception_scenes import cast
from trackstamp.config import TrackstampConfig
from trackstamp.perception.motion import (
    MotionDetector,
    _beside_nearer,
    _fallback_kernel,
    valid_returns,
)
from trackstamp.records import Pose2D

RATE_HZ = 37.5
N_SCANS = 40  # 1.04 s: the older scans at 0.6 / 0.9 s exist at the last scan
WALL = np.array([[15.0, -10.0, 15.0, 10.0]])


def _scenes(target_moves: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    """A target disc ending at (10, 0) (walking across at 1.3 m/s, or standing there), and a
    nearer disc crossing the line of sight at 5 m: in front of the target's spot 0.15-0.45 s
    before the last scan, clear of it now and 0.6 s before."""
    t_end = (N_SCANS - 1) / RATE_HZ
    out = []
    for k in range(N_SCANS):
        t = k / RATE_HZ
        y_t = 1.3 * (t - t_end) if target_moves else 0.0
        occluder = [5.0, 2.5 * (t - (t_end - 0.3)), 0.55]
        out.append((WALL, np.array([[10.0, y_t, 0.25], occluder])))
    return out


def _last(det: MotionDetector, scenes, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pose = Pose2D(0.0, 0.0, 0.0)
    p = pts = None
    for k, (segs, discs) in enumerate(scenes):
        scan = cast(pose, segs, discs, stamp_s=k / RATE_HZ, noise_m=0.01, rng=rng)
        p = det.update(scan, pose)
        pts = valid_returns(scan)[0]
    return p, pts


def _detector(fused: bool = True, **kw) -> MotionDetector:
    det = MotionDetector.from_config(TrackstampConfig().motion.model_copy(update=kw))
    det.fused = fused
    return det


@pytest.mark.parametrize("seed", [3, 4])
def test_walker_seen_only_through_a_passing_occluder_becomes_dynamic(seed):
    scenes = _scenes(target_moves=True)
    p_off, pts = _last(_detector(), scenes, seed)
    p_on, _ = _last(_detector(occlusion_fallback_lags_s=[0.6, 0.9]), scenes, seed)
    on_target = np.hypot(pts[:, 0] - 10.0, pts[:, 1]) < 0.35
    assert on_target.sum() >= 5
    no_evidence = np.abs(p_off - 0.5) < 0.02  # the occluder was in front in every regular scan
    blind = on_target & no_evidence
    assert blind.sum() >= 3
    # 0.6 s ago the beam through the spot reached the wall: one scan's "passed" evidence.
    assert np.all(p_on[blind] > 0.6)
    # The wall in the occluder's shadow: the older scans saw it where it is now (static); the
    # wall returns beside the target (a nearer surface) are skipped and keep the prior.
    shadow = no_evidence & ~on_target
    assert shadow.sum() >= 3
    assert np.all(p_on[shadow] <= 0.5) and np.mean(p_on[shadow] < 0.45) >= 0.5
    # Returns the regular scans saw are untouched; the wall does not become dynamic.
    np.testing.assert_array_equal(p_on[~no_evidence], p_off[~no_evidence])
    assert np.all(p_on[pts[:, 0] > 14.0] < 0.6)  # the wall (the occluder itself moves)


@pytest.mark.parametrize("seed", [3, 4])
def test_standing_object_behind_a_passing_occluder_gets_static_evidence(seed):
    scenes = _scenes(target_moves=False)
    p_off, pts = _last(_detector(), scenes, seed)
    det = _detector(occlusion_fallback_lags_s=[0.6, 0.9], occlusion_bracket=True)
    p_on, _ = _last(det, scenes, seed)
    on_target = np.hypot(pts[:, 0] - 10.0, pts[:, 1]) < 0.35
    blind = on_target & (np.abs(p_off - 0.5) < 0.02)
    assert blind.sum() >= 3
    # The older scan saw the spot occupied: static evidence, below the prior.
    assert np.all(p_on[blind] < 0.45)
    assert np.all(p_on[on_target | (pts[:, 0] > 14.0)] < 0.6)  # the target, the wall (not the occluder)


@pytest.mark.parametrize("kw", [{"occlusion_fallback_lags_s": [0.6, 0.9]}, {"occlusion_bracket": True},
                                {"occlusion_fallback_lags_s": [0.9, 0.45], "occlusion_bracket": True}])
def test_one_call_path_equals_step_by_step_path(kw):
    for moves in (True, False):
        scenes = _scenes(moves)
        p_fused, _ = _last(_detector(True, **kw), scenes, 7)
        p_step, _ = _last(_detector(False, **kw), scenes, 7)
        np.testing.assert_array_equal(p_fused, p_step)


def test_off_by_default_and_bad_lags_named():
    cfg = TrackstampConfig().motion
    assert cfg.occlusion_fallback_lags_s == [] and cfg.occlusion_bracket is False
    with pytest.raises(ValueError, match="occlusion_fallback_lags_s"):
        MotionDetector(occlusion_fallback_lags_s=(1.5,), max_age_s=1.0)
    with pytest.raises(ValueError, match="occlusion_fallback_lags_s"):
        MotionDetector(occlusion_fallback_lags_s=(-0.3,))


def _kernel_case(ranges: np.ndarray, beam_pos: float, bracket: bool, p_occl_regular: float = 0.9,
                 skip: bool = False) -> float:
    """``_fallback_kernel`` on one return at 10 m and fractional beam position ``beam_pos`` of one
    older scan (identity pose) with per-beam ``ranges``: its log-odds."""
    n_b, a0, inc = ranges.size, -0.5 * np.pi, np.pi / (ranges.size - 1)
    sig = 0.03 + 0.003 * ranges
    if bracket:
        values = np.stack([ranges, sig])
    else:  # the window table: minimum over the beam and its neighbours
        win = np.minimum(np.minimum(ranges, np.r_[np.inf, ranges[:-1]]), np.r_[ranges[1:], np.inf])
        values = np.stack([win, 0.03 + 0.003 * win])
    a = a0 + inc * beam_pos
    point = np.array([[10.0 * np.cos(a), 10.0 * np.sin(a)]])
    out = _fallback_kernel(point, np.ones((1, 1), bool), np.full((1, 1), p_occl_regular),
                           np.array([[1.0, 0.0, 0.0, 0.0]]), np.array([0.2]), np.ascontiguousarray(values),
                           np.zeros(n_b, bool), np.array([0.1]), np.array([bracket]), np.array([skip]), a0, inc,
                           n_b, False,
                           0.03, 0.003, float(logit(0.75)), float(logit(0.4)), float(logit(0.6)))
    return float(out[0])


def test_bracket_uses_the_two_beams_overlapping_the_spot():
    ranges = np.full(181, 20.0)
    ranges[89] = 5.0  # a nearer thing one beam beyond the spot's far side (spot at beam 90.3)
    assert _kernel_case(ranges, 90.3, bracket=False) == 0.0  # the 3-beam window: occluded
    assert _kernel_case(ranges, 90.3, bracket=True) == pytest.approx(logit(0.75), abs=1e-6)  # passed
    assert _kernel_case(ranges, 89.7, bracket=True) == 0.0  # now beam 89 overlaps the spot: occluded
    ranges[89] = 10.0  # the older beam ended at the spot: static evidence
    assert _kernel_case(ranges, 89.7, bracket=True) == pytest.approx(logit(0.4), abs=0.02)
    # A return the regular scans saw gets nothing from the fallback, nor one beside a nearer surface.
    assert _kernel_case(np.full(181, 20.0), 90.3, bracket=True, p_occl_regular=0.1) == 0.0
    assert _kernel_case(np.full(181, 20.0), 90.3, bracket=True, skip=True) == 0.0


def test_returns_just_behind_an_occlusion_boundary_are_skipped():
    r = np.array([10.0, 10.1, 5.0, 10.0, np.inf, 10.0, 9.8, 9.9])
    got = _beside_nearer(r, np.array([0, 1, 2, 3, 5, 6, 7]), 0.3)
    # beams 1 and 3 lie beside the nearer beam 2; a no-return neighbour never counts as nearer
    np.testing.assert_array_equal(got, [False, True, False, True, False, False, False])
