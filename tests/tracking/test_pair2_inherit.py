"""Session-14 tracker options of :func:`~trackstamp.tracking.tracker.split_pairs` (helper PAIR2):
``pair_max_cos``, the runs cut only abreast of a moving claiming track. The inheritance
(``pair_inherit_persistency``) is tested in ``test_pair3_heirs.py``: since session 15 (helper PAIR3)
a cut run's track takes its parent's P maximum at its first update from ``min_age_s`` on, beside
its parent, no longer before that age (this file's two tests of that timing were dropped)."""

import numpy as np

from tests.tracking.segment_blocks import block_batch as _batch


def test_split_pairs_cuts_only_runs_abreast_of_a_moving_claiming_track():
    """The same block (two runs of 6 returns, centroids 0.55 m apart along y) claimed by a track
    at its centroid: cut when the track moves along x (the runs abreast of it) or slower than
    dir_min_speed_mps; kept when it moves along y (one walker's legs apart in mid-stride, seen
    from the side), or at 45 degrees with max_cos 0.7 (|cos| 0.71)."""
    from trackstamp.tracking.tracker import split_pairs

    ys = np.concatenate([np.linspace(-0.15, 0.15, 6) - 0.275, np.linspace(-0.15, 0.15, 6) + 0.275])
    batch = _batch([(np.column_stack([np.full(12, 8.0), ys]), 0.9)], 0.0)
    cut = dict(claim_m=0.5, min_span_m=0.55, max_span_m=1.2, min_sep_m=0.4, part_max_span_m=0.6, max_cos=0.7,
               dir_min_speed_mps=0.5)
    pos, ok = np.array([[8.0, 0.0]]), np.array([True])
    for vel, n_blocks in (([1.2, 0.0], 2), ([0.3, 0.3], 2), ([0.0, 1.2], 1), ([0.85, 0.85], 1), ([0.0, -1.2], 1)):
        out, _ = split_pairs(batch, pos, ok, track_vel_base_mps=np.array([vel]), **cut)
        assert len(out) == n_blocks, (vel, len(out))
    out, _ = split_pairs(batch, pos, ok, **{**cut, "max_cos": 1.0}, track_vel_base_mps=np.array([[0.0, 1.2]]))
    assert len(out) == 2  # not checked
