"""The shipped free-space noise model at range (helper WALK, session 12): a far return gets clear
evidence from one earlier scan, moving or static, instead of the prior."""

from __future__ import annotations

import numpy as np
from scipy.special import logit

from trackstamp.config import MotionConfig
from trackstamp.perception.motion import free_space_log_odds
from trackstamp.records import LaserScan, Pose2D


def _one_beam_log_odds(range_m: float, earlier_range_m: float, cfg: MotionConfig) -> float:
    """Log-odds one earlier scan gives a return at ``range_m`` straight ahead when the earlier
    beams there (the beam and its neighbours) ended at ``earlier_range_m``."""
    prev = LaserScan(0.0, -0.01, 0.01, np.full(3, earlier_range_m), 0.05, 80.0)
    return float(free_space_log_odds(
        np.array([[range_m, 0.0]]), Pose2D.identity(), prev, log_odds_hit=float(logit(cfg.p_hit)),
        log_odds_static=float(logit(cfg.p_static)), log_odds_no_return=float(logit(cfg.p_no_return)),
        free_margin_m=cfg.free_margin_m, range_sigma_m=cfg.range_sigma_m,
        range_sigma_fraction=cfg.range_sigma_fraction, neighbour_beams=cfg.neighbour_beams)[0])


def test_far_return_gets_clear_evidence_both_ways():
    """At 27 m a walker's spot that an earlier beam passed 0.6 m beyond counts (nearly) as a full
    pass, and a spot the earlier beam ended at counts as static: with the earlier 1 % of range in
    the noise model (sigma 0.42 m there against the simulator's 1.5 cm) both gave ~ the prior's
    nothing, so far walkers and far clutter alike sat at P(dynamic) 0.5."""
    cfg = MotionConfig()
    lo_hit, lo_static = float(logit(cfg.p_hit)), float(logit(cfg.p_static))
    for r in (5.0, 15.0, 27.0):
        assert _one_beam_log_odds(r, r + 0.6, cfg) > 0.9 * lo_hit
        assert _one_beam_log_odds(r, r, cfg) < 0.4 * lo_static
    old = cfg.model_copy(update={"range_sigma_fraction": 0.01, "free_margin_m": 0.3})
    assert _one_beam_log_odds(27.0, 27.6, old) < 0.7 * lo_hit  # what the old model gave
    assert _one_beam_log_odds(27.0, 27.0, old) > 0.0


def test_small_displacement_within_margin_is_not_motion():
    """Range jitter and a leaf's sway (under the free margin) stay static evidence at any range."""
    cfg = MotionConfig()
    for r in (5.0, 27.0):
        assert _one_beam_log_odds(r, r + 0.25 * cfg.free_margin_m, cfg) < 0.0
