"""Session-18 rules for ``centre_inherit``'s heirs (helper TRKQ8). On campus 3401/3402 (session 17's
re-stream with the rule on) the EM labeller got wrong, among others, several extra tracks on one
bike seen end-on (a small track, so the centre rule let its fragments along its way start tracks,
and they inherited the bike's verdict) and short heirs of a walker that jumped onto other objects.
Hence ``init_centre_max_cos`` (the centre rule only abreast of a moving small track),
``centre_heir_walkers`` (no verdict for an heir when it or its parent was ever fast) and
``centre_heir_min_age_s`` (the heir settles later)."""

from tests.tracking.segment_blocks import SCAN_DT_S as _DT
from tests.tracking.segment_blocks import body_returns as _body
from tests.tracking.segment_blocks import walker_with_companion
from trackstamp.config import PersistencyConfig, TrackerConfig


def _run(seed, along, max_cos=1.0, speed_mps=1.2, second_every=1, n_scans=200, **kw):
    """A small body moving along x at ``speed_mps`` 8 m ahead, alone for 2 s; from scan 75 a second
    body 0.6 m from it, ahead along its way (``along``) or beside it, its own measurement (a
    background return between them in beam order), flagged dynamic in one scan of ``second_every``.
    Returns the summaries and, per track, (stamp, centroid) of its first observation."""
    cfg = TrackerConfig(init_centre_exclusion_m=0.4, init_explained_beta=0.3, centre_inherit=True,
                        init_centre_max_cos=max_cos, random_state=seed, **kw)
    second = (lambda x: _body(x + 0.6, 0.0, n=3)) if along else (lambda x: _body(x, 0.6))
    return walker_with_companion(cfg, second, n_scans, speed_mps, second_every)


def _second_tracks(first, along):
    """Ids of the tracks started at the second body's place after it appeared."""
    out = []
    for tid, (t, c) in first.items():
        rel_x = c[0] - (8.0 + 1.2 * t)
        if t > 74 * _DT and (abs(rel_x - 0.6) < 0.1 and abs(c[1]) < 0.1 if along else abs(c[1] - 0.6) < 0.05):
            out.append(tid)
    return out


def test_the_centre_rule_starts_no_track_along_a_moving_small_track():
    """A fragment 0.6 m ahead of a moving small track (a bike seen end-on) starts a track under the
    centre rule alone, none with ``init_centre_max_cos`` 0.7; a body 0.6 m beside it (a companion)
    starts one either way."""
    for seed in (0, 1):
        _, first = _run(seed, along=True)
        assert _second_tracks(first, True), seed
        _, first = _run(seed, along=True, max_cos=0.7)
        assert not _second_tracks(first, True), seed
        _, first = _run(seed, along=False, max_cos=0.7)
        assert _second_tracks(first, False), seed


def _heir_persistency(seed, speed_mps, walkers):
    summ, first = _run(seed, along=False, speed_mps=speed_mps, second_every=4, centre_heir_walkers=walkers)
    by_id = {s.track_id: s for s in summ}
    heirs = [by_id[i] for i, (t, c) in first.items() if t > 74 * _DT and abs(c[1] - 0.6) < 0.05]
    parent = max(s.persistency for s in summ if s not in heirs)
    return heirs, parent


def test_an_heir_of_a_fast_parent_earns_its_verdict_alone():
    """At 1.2 m/s (walkers) the heir takes its parent's P maximum with or without
    ``centre_heir_walkers``; at 4 m/s (faster than ``peel_max_speed_mps``: a bike) it does only
    without it, and with it stays below (its body flagged in one scan of four)."""
    thr = PersistencyConfig().threshold
    for seed in (0, 1):
        for walkers in (False, True):
            heirs, parent = _heir_persistency(seed, 1.2, walkers)
            assert any(abs(s.persistency - parent) < 1e-12 and s.persistent for s in heirs), (seed, walkers)
        heirs, parent = _heir_persistency(seed, 4.0, False)
        assert any(abs(s.persistency - parent) < 1e-12 for s in heirs), seed
        heirs, parent = _heir_persistency(seed, 4.0, True)
        assert heirs and all(s.persistency < thr for s in heirs), seed


def test_off_by_default():
    cfg = TrackerConfig()
    assert cfg.init_centre_max_cos == 1.0 and not cfg.centre_heir_walkers and cfg.centre_heir_min_age_s == 0.0
