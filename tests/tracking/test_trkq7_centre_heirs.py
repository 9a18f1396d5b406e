"""Session-17 rule (helper TRKQ, ``centre_inherit``): a track the initiator's centre rule starts
beside a small track updated that scan (a second walker abreast, its own measurement) is an heir of
that walker, as a cut run's track is (``pair_inherit_persistency``'s rule). Why: on the tuning replays
(campus 12/77/31, crowded 5/12, tracker seeds 0-1) 46 % of the confirmed moving misses were a walker
of a pair whose companion's track reported for both (``tests/tracking/trkq7_budget.py``,
``hyp_taken``), and the centre rule alone gave the second walkers tracks that mostly ended not
persistent."""


from tests.tracking.segment_blocks import SCAN_DT_S as _DT
from tests.tracking.segment_blocks import block_batch as _batch
from tests.tracking.segment_blocks import body_returns as _body
from tests.tracking.segment_blocks import walker_with_companion
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D
from trackstamp.tracking.tracker import Tracker


def _run(inherit, seed, second_every=1, n_scans=260, speed_mps=1.2, offset_m=0.6):
    """A walker at ``speed_mps`` along x 8 m ahead at y = 0, alone for 2 s (its track established);
    from scan 75 a second walker ``offset_m`` beside it, its own measurement (a background return
    between them in beam order, as a beam passing between two walkers makes), flagged dynamic
    (P 0.9) in one scan of ``second_every``, else P 0.2. Returns the summaries and, per track, its
    first observation's centroid."""
    cfg = TrackerConfig(init_centre_exclusion_m=0.4, init_explained_beta=0.3, centre_inherit=inherit,
                        random_state=seed)
    summaries, first = walker_with_companion(cfg, lambda x: _body(x, offset_m), n_scans, speed_mps, second_every)
    return summaries, {tid: c for tid, (_, c) in first.items()}


def _second(first, summaries, offset_m=0.6):
    by_id = {s.track_id: s for s in summaries}
    return [by_id[i] for i, c in first.items() if abs(c[1] - offset_m) < 0.05 and by_id[i].t_start_s > 74 * _DT]


def test_the_second_walker_inherits_the_first_ones_verdict():
    """With the rule the second walker's track takes the first walker's P maximum (the same value,
    at least the threshold); without it the track earns its own, which stays below (its measurement
    flagged in one scan of four: too rarely to reach the verdict alone). Same tracker seed both ways."""
    thr = PersistencyConfig().threshold
    for seed in (0, 1, 2):
        with_rule, first_w = _run(True, seed, second_every=4)
        without, first_wo = _run(False, seed, second_every=4)
        heirs, alone = _second(first_w, with_rule), _second(first_wo, without)
        assert heirs and alone, seed
        parent = max(s.persistency for s in with_rule if s not in heirs)
        assert any(s.persistent and abs(s.persistency - parent) < 1e-12 for s in heirs), seed
        assert max(s.persistency for s in alone) < max(s.persistency for s in heirs), seed
        assert max(s.persistency for s in heirs) >= thr, seed


def test_off_by_default_and_inert_without_the_centre_rule():
    """The shipped config has the rule off; with the centre rule off (init_centre_exclusion_m 0) the
    switch changes nothing (the return rule starts no second track to inherit)."""
    assert TrackerConfig().centre_inherit is False
    runs = []
    for inherit in (False, True):
        cfg = TrackerConfig(centre_inherit=inherit, random_state=0)
        tr = Tracker.from_config(cfg, PersistencyConfig())
        out = []
        for k in range(120):
            t = k * _DT
            x = 8.0 + 1.2 * t
            blocks = [(_body(x, 0.0), 0.9), (_body(x + 6.0, 0.3, n=2), 0.0), (_body(x, 0.6), 0.9)]
            out += [(o.track_id, o.segment.points_base_m.mean(axis=0).round(9).tolist())
                    for o in tr.step(t, _batch(blocks, t), Pose2D(0.0, 0.0, 0.0))]
        runs.append((out, [(s.track_id, s.persistency, s.persistent) for s in tr.finish()]))
    assert runs[0] == runs[1]
