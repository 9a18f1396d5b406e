"""Session-15 rule on a cut run's heir (helper PAIR3, ``pair_inherit_persistency``): the track started
on a cut run takes its established parent's P maximum only at its first update from the
persistency's ``min_age_s`` on, and only while it still walks beside that parent (means within
``pair_parent_m``). Why: on the tuning pairs 3201/3202 and 3401/3402 (tracker seeds 0-2) 27 of the 30
wrongly labelled heirs were tracks mostly off their walker (purity <= 0.5: a run on a thing the walker
passed, or a track that slid onto scenery) that kept the inherited verdict."""


from tests.tracking.segment_blocks import SCAN_DT_S as _DT
from tests.tracking.segment_blocks import block_batch as _batch
from tests.tracking.segment_blocks import body_returns as _body
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D
from trackstamp.tracking.tracker import Tracker


def _tracker(seed=3, **over):
    cfg = TrackerConfig(pair_span_m=0.55, pair_inherit_persistency=True, random_state=seed, **over)
    return Tracker.from_config(cfg, PersistencyConfig())


def _run(second, n_scans=200, seed=3, speed_mps=1.2, **over):
    """A walker at ``speed_mps`` along x 8 m ahead at y = -0.275, alone for 2 s (its track is
    established); from scan 75 a second body at y = +0.275 in the same measurement: ``second(t, x)``
    -> (its x, its P(dynamic)) or None. Returns the summaries and per track its first observation's
    centroid (x, y)."""
    tr = _tracker(seed, **over)
    pose, first = Pose2D(0.0, 0.0, 0.0), {}
    for k in range(n_scans):
        t = k * _DT
        x = 8.0 + speed_mps * t
        blocks = [(_body(x, -0.275), 0.9)]
        s = second(t, x) if k >= 75 else None
        if s is not None:
            blocks.append((_body(s[0], 0.275), s[1]))
        for o in tr.step(t, _batch(blocks, t), pose):
            first.setdefault(o.track_id, o.segment.points_base_m.mean(axis=0))
    return tr.finish(), first


def _near(first, y, x=None):
    return [i for i, c in first.items() if abs(c[1] - y) < 0.05 and (x is None or abs(c[0] - x) < 0.3)]


def test_two_walkers_abreast_end_with_two_persistent_tracks():
    """Both walkers of a pair abreast (one measurement, cut) end with a persistent track each: the
    second walker's (its first observation on y = +0.275) through the inherited verdict (tracker seeds
    where the run's track survives its first scans: with a new track's velocity unknown it does not
    always)."""
    for seed in (4, 6):
        summaries, first = _run(lambda t, x: (x, 0.9), seed=seed)
        by_id = {s.track_id: s for s in summaries}
        heirs = [i for i in _near(first, 0.275) if by_id[i].t_start_s > 75 * _DT - 1e-9]
        assert heirs, seed
        assert any(by_id[i].persistent for i in heirs), seed
        assert sum(s.persistent for s in summaries) >= 2, seed


def test_a_run_on_a_thing_the_walker_passes_inherits_nothing():
    """A pole at x = 10 m beside the walker's path (walking at 1.8 m/s), flagged dynamic while the
    walker is beside it (the motion detector's evidence spilling over): its run is cut and starts a
    track with Redetected observations, but the walker has moved on by min_age_s, so the pole's track
    ends not persistent (before session 15 it inherited the walker's verdict within 4 scans). Tracker
    seed 4: with others the walker's track is lost at ~3.6 s and the pole's track takes over the
    walker, earning its verdict there."""
    pole_x = 8.0 + 1.8 * 75 * _DT

    def pole(t, x):
        return pole_x, (0.9 if abs(x - pole_x) < 0.5 else 0.1)

    for seed in (4,):
        summaries, first = _run(pole, seed=seed, speed_mps=1.8)
        by_id = {s.track_id: s for s in summaries}
        on_pole = _near(first, 0.275, pole_x)
        assert on_pole, seed  # the cut happened and the run started a track
        assert not any(by_id[i].persistent for i in on_pole), seed
        walker = [i for i in _near(first, -0.275) if by_id[i].t_start_s < 1e-9]
        assert walker and by_id[walker[0]].persistent, seed


def test_an_heir_inherits_no_earlier_than_min_age():
    """While younger than the persistency's min_age_s no track started on the second walker's run
    holds a P maximum (the verdict's age holds for heirs too); after it, one does."""
    tr = _tracker()
    pose = Pose2D(0.0, 0.0, 0.0)
    young_best, old_best = 0.0, 0.0
    for k in range(200):
        t = k * _DT
        x = 8.0 + 1.2 * t
        blocks = [(_body(x, -0.275), 0.9)] + ([(_body(x, 0.275), 0.9)] if k >= 75 else [])
        tr.step(t, _batch(blocks, t), pose)
        age = t - tr._t_start
        late = tr._t_start > 75 * _DT - 1e-9
        if (late & (age < 0.76)).any():
            young_best = max(young_best, float(tr._p_max[late & (age < 0.76)].max()))
        if (late & (age >= 0.76)).any():
            old_best = max(old_best, float(tr._p_max[late & (age >= 0.76)].max()))
    assert young_best == 0.0
    assert old_best >= 0.5


def test_an_heir_lost_before_min_age_ends_as_it_would_alone():
    """Tracker seed 3: the second walker's first track is lost after 4 scans (before the verdict's
    age): it ends not persistent (before session 15 it held the inherited verdict), and the walker's
    next track, tracked on, does end persistent."""
    summaries, first = _run(lambda t, x: (x, 0.9), seed=3)
    heirs = sorted((s for s in summaries if s.track_id in _near(first, 0.275)), key=lambda s: s.t_start_s)
    assert heirs[0].n_scans < 0.76 / _DT and not heirs[0].persistent
    assert any(s.persistent for s in heirs[1:])
