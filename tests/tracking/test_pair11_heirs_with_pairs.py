"""Session-21 switch (helper PAIR11, ``centre_inherit_with_pairs``): ``centre_inherit`` also with the
pairs' cut (``pair_span_m``) on. Why: with the pair switches on (centre rule 0.4, explained 0.3,
``centre_inherit``, ``pair_span_m`` 0.55) only a cut run's track could inherit its walker's verdict
(``Tracker._centre_heirs_on`` was off with the cut on), so a second walker whose returns are a
measurement of their own (a beam between the two hits the background: ~35 % of the tuning replays'
``pers_taken`` rows, ``tests/tracking/miss_decompose.py``) got a track from the centre rule that had
to earn its verdict alone."""

from tests.tracking.segment_blocks import SCAN_DT_S as _DT
from tests.tracking.segment_blocks import body_returns as _body
from tests.tracking.segment_blocks import walker_with_companion
from trackstamp.config import PersistencyConfig, TrackerConfig


def _run(with_pairs: bool, seed: int, second_every: int = 4, offset_m: float = 0.6):
    """A walker along x at 1.2 m/s 8 m ahead, alone for 2 s; from scan 75 a second walker
    ``offset_m`` beside it as a measurement of its own (a background return between them in beam
    order), flagged dynamic in one scan of ``second_every``. The pair switches on; returns the
    summaries of the second walker's tracks and of all."""
    cfg = TrackerConfig(init_centre_exclusion_m=0.4, init_explained_beta=0.3, centre_inherit=True,
                        pair_span_m=0.55, centre_inherit_with_pairs=with_pairs, random_state=seed)
    summaries, first = walker_with_companion(cfg, lambda x: _body(x, offset_m), 260, 1.2, second_every)
    by_id = {s.track_id: s for s in summaries}
    second = [by_id[i] for i, (_, c) in first.items() if abs(c[1] - offset_m) < 0.05 and by_id[i].t_start_s > 74 * _DT]
    return second, summaries


def test_the_second_walker_inherits_with_the_pairs_cut_on():
    """With the switch the second walker's track takes the first walker's P maximum (the same value,
    persistent); without it (the cut on, so no centre heirs) it earns its own, which stays below the
    threshold (its measurement flagged in one scan of four). Same tracker seeds both ways."""
    thr = PersistencyConfig().threshold
    for seed in (0, 1, 2):
        heirs, with_rule = _run(True, seed)
        alone, _ = _run(False, seed)
        assert heirs and alone, seed
        parent = max(s.persistency for s in with_rule if s not in heirs)
        assert parent >= thr, seed
        assert any(s.persistent and abs(s.persistency - parent) < 1e-12 for s in heirs), seed
        assert max(s.persistency for s in alone) < thr, seed


def test_the_switch_is_off_by_default_and_inert_without_centre_inherit():
    """Off in the shipped config; without ``centre_inherit`` it changes nothing (same tracks, same
    verdicts, bit for bit)."""
    assert TrackerConfig().centre_inherit_with_pairs is False
    runs = []
    for on in (False, True):
        cfg = TrackerConfig(init_centre_exclusion_m=0.4, init_explained_beta=0.3, pair_span_m=0.55,
                            centre_inherit_with_pairs=on, random_state=3)
        summaries, first = walker_with_companion(cfg, lambda x: _body(x, 0.6), 200, 1.2, 2)
        runs.append(([(s.track_id, s.persistency, s.persistent, s.n_scans) for s in summaries],
                     {k: (t, c.tolist()) for k, (t, c) in first.items()}))
    assert runs[0] == runs[1]
