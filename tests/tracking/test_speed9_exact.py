"""Session-22 speed work (helper SPEED9) that must not change a value, bit for bit:

- ``chains._vacated_kernel`` decides a return's "in front of the spot" tests by cheap bounds where
  they are sure (squared range beyond ``front^2 (1 + _SURE_REL)``, angle off the spot's bearing
  wider than ``half + _SURE_RAD`` by dot and cross products) and runs ``hypot`` / ``arctan2`` /
  the wrap only elsewhere: the same booleans as ``_vacated_kernel_reference`` (the kernel before)
  and the numpy ``vacated_reference``, on random scenes built to hit the bounds' edges, and over a
  crowded log (every ``MotionChains.moving`` verdict, and the whole front end's outputs with the
  reference kernel in the step-by-step path);
- ``association._lbar_in_order`` adds four pairs' sums side by side: each sum in particle order,
  so ``_lbar_in_order_reference``'s values, on random rows and on every association call of a
  crowded log.
"""

from __future__ import annotations

import numpy as np
import pytest

import trackstamp.tracking.association as asc
import trackstamp.tracking.centroid_noise as cnz
import trackstamp.tracking.chains as chains
from trackstamp.tracking.tracker import Tracker


@pytest.fixture(scope="module")
def crowded_log(tmp_path_factory):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path_factory.mktemp("speed9") / "crowded"
    write_crowded_log(log, 4.0, seed=22, n_targets=24)
    return log


def _scene(rng: np.random.Generator, n_pts: int, n_spots: int) -> tuple[np.ndarray, np.ndarray]:
    """Returns around the origin and spots among them, on them, behind them, exactly at their range
    minus the radius, at the origin, NaN: the bounds' edge cases."""
    pts = rng.normal(0, 12, (n_pts, 2))
    pts[rng.random(n_pts) < 0.05] = 0.0  # returns at the origin
    k = rng.integers(0, n_pts, n_spots)
    scale = rng.choice([0.5, 0.97, 1.0, 1.03, 2.0], n_spots)
    spots = pts[k] * scale[:, None] + rng.normal(0, 0.05, (n_spots, 2)) * (rng.random((n_spots, 1)) < 0.5)
    extra = np.array([[0.0, 0.0], [np.nan, 1.0], [1.0, np.nan], [1e-9, 0.0], [0.2, 0.1], [-5.0, 1e-12]])
    return pts, np.concatenate([spots, extra])


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("radius", [0.0, 0.05, 0.3, 2.0, 40.0])
def test_vacated_kernel_is_the_reference(seed, radius):
    rng = np.random.default_rng(900 + seed)
    for _ in range(20):
        pts, spots = _scene(rng, int(rng.integers(1, 300)), int(rng.integers(1, 12)))
        # returns placed exactly at a spot's range minus the radius and on its cone's edges
        with np.errstate(all="ignore"):
            r_s = np.hypot(*spots[:3].T)
            a_s = np.arctan2(spots[:3, 1], spots[:3, 0])
            half = np.maximum(np.radians(0.5), radius / np.maximum(r_s, radius))
            edge_r = np.where(np.isfinite(r_s), r_s - radius, 1.0)
            for da in (0.0, 1.0, -1.0, 1.0 + 1e-7, 1.0 - 1e-7):
                a = a_s + da * half
                pts = np.concatenate([pts, np.column_stack([edge_r * np.cos(a), edge_r * np.sin(a)]),
                                      np.column_stack([0.5 * edge_r * np.cos(a), 0.5 * edge_r * np.sin(a)])])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        got = np.empty(spots.shape[0], dtype=bool)
        want = np.empty(spots.shape[0], dtype=bool)
        chains._vacated_kernel(spots, pts, float(radius), got)
        chains._vacated_kernel_reference(spots, pts, float(radius), want)
        assert got.tolist() == want.tolist()
        fin = np.all(np.isfinite(spots), axis=1)
        with np.errstate(all="ignore"):
            assert got[fin].tolist() == chains.vacated_reference(spots[fin], pts, radius).tolist()


def test_vacated_kernel_decides_both_ways():
    """The scenes above make both verdicts, and the cheap bounds decide most returns (the reason)."""
    rng = np.random.default_rng(99)
    pts, spots = _scene(rng, 300, 40)
    got = np.empty(spots.shape[0], dtype=bool)
    chains._vacated_kernel(spots, pts, 0.3, got)
    assert 0 < got.sum() < got.size


def _stream(log, reference: bool, one_call: bool = True, calls: list | None = None) -> list:
    """Every observation and ended track of the front end over ``log``; ``reference``: the chains'
    motion test step by step (``fused_moving`` False) with the reference vacated kernel;
    ``one_call``: the tracker's ``_chain_tests_one_call`` (``calls`` counts the scans it served)."""
    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    out = []
    cfg = TrackstampConfig()
    with open_log(log, cfg.reader) as lg, pytest.MonkeyPatch.context() as mp:
        fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(), has_pose=lg.has_pose,
                            use_camera=False, on_track_end=lambda s, b: out.append(repr(s)))
        if reference:
            mp.setattr(fe.tracker.chains, "fused_moving", False)
            mp.setattr(chains, "_vacated_kernel", chains._vacated_kernel_reference)
        mp.setattr(fe.tracker, "_chain_tests_one_call", one_call)
        if calls is not None:  # (the one call, the two calls after the follow's general path) per scan
            ch = fe.tracker.chains
            one, two = ch.follow_gate_moving, ch.speed_gate_moving

            def counted_one(*a):
                out = one(*a)
                calls.append(("one", out is not None))
                return out

            def counted_two(*a):
                out = two(*a)
                calls.append(("two", out is not None))
                return out

            mp.setattr(ch, "follow_gate_moving", counted_one)
            mp.setattr(ch, "speed_gate_moving", counted_two)
        for fr in lg.frames():
            r = fe.process(fr)
            out.append([(o.track_id, o.segment.points_base_m.tobytes(), o.speed_mps, o.redetected, o.persistency)
                        for o in r.observations])
        fe.finish()
    return out


def test_stream_with_the_reference_vacated_kernel(crowded_log):
    calls = []
    got, want = _stream(crowded_log, False, calls=calls), _stream(crowded_log, True)
    assert sum(len(x) for x in got if isinstance(x, list)) > 500  # observations were made
    assert calls.count(("one", True)) > 100  # the one-call chain tests served most scans
    assert calls.count(("two", True)) > 5  # and the two after the follow's general path (new chains)
    assert got == want
    assert got == _stream(crowded_log, False, one_call=False)


def test_speed_gate_moving_declines_where_it_must():
    """Car-sized chains, the step-by-step motion test or points not a float64 (N, 2) array: None,
    nothing written."""
    from trackstamp.records import Pose2D

    ch = chains.MotionChains(large_max_radius_m=2.0)
    args = (np.zeros(2, np.int64) - 1, 0.4, np.zeros(2), np.zeros(2), np.ones(2, bool), np.zeros(2, bool),
            np.zeros(1), np.zeros(2, np.int64), 0.5, 0.5, np.zeros(2, bool), 1.0)
    assert ch.large and ch.speed_gate_moving(*args, np.zeros((3, 2)), Pose2D.identity()) is None
    ch = chains.MotionChains()
    assert ch.speed_gate_moving(*args, np.zeros((3, 2), np.float32), Pose2D.identity()) is None
    ids, xy = np.arange(2, dtype=np.int64), np.zeros((2, 2))
    follow = (0.0, ids, np.ones(2, bool), xy, np.zeros(2), 0.4, np.zeros(2), np.zeros(2, bool), np.zeros(1),
              np.zeros(2, np.int64), 0.5, 0.5, np.zeros(2, bool))
    assert ch.follow_gate_moving(*follow, np.zeros((3, 2)), Pose2D.identity()) is None  # no chains yet
    assert len(ch) == 0  # unchanged
    twin = chains.MotionChains()
    for c in (ch, twin):
        c.follow(0.0, ids, np.ones(2, bool), xy, np.zeros(2))
    speed, pdyn, best = np.array([0.7, 0.1]), np.array([0.9]), np.zeros(2, np.int64)
    flags = [(np.zeros(2, bool), np.zeros(2, bool)) for _ in range(2)]  # (redetected, chain_test) each
    got = ch.follow_gate_moving(0.1, ids, np.ones(2, bool), xy + 0.3, np.zeros(2), 0.05, speed, flags[0][0], pdyn,
                                best, 0.5, 0.5, flags[0][1], np.zeros((3, 2)), Pose2D.identity())
    rows = twin.follow(0.1, ids, np.ones(2, bool), xy + 0.3, np.zeros(2))  # every track has its chain now
    want = twin.speed_gate_moving(rows, 0.05, speed, np.zeros(2), np.ones(2, bool), flags[1][0], pdyn, best, 0.5,
                                  0.5, flags[1][1], 0.1, np.zeros((3, 2)), Pose2D.identity())
    assert got is not None and got[0].tolist() == rows.tolist() and got[1].tobytes() == want.tobytes()
    assert [f.tolist() for f in flags[0]] == [f.tolist() for f in flags[1]]
    for name in chains._CHAIN_ARRAYS:
        assert getattr(ch, name).tobytes() == getattr(twin, name).tobytes(), name
    ch.fused_moving = False
    assert ch.speed_gate_moving(*args, np.zeros((3, 2)), Pose2D.identity()) is None
    assert ch.follow_gate_moving(*follow, np.zeros((3, 2)), Pose2D.identity()) is None


def test_stream_moving_verdicts_and_lbar(crowded_log):
    """Every chains' motion test of the stream gives the verdicts of the step-by-step path with the
    reference vacated kernel; every association call's lbar is the reference's."""
    n_checked = 0
    n_lbar = [0]
    chain_states = []
    moving = chains._moving_vacated_kernel
    solved = cnz._associate_solved_kernel

    def moving_checked(rows, stamp, old_before, min_disp, tol, min_fill, max_radius, t, xy, n_links, n_scans,
                       last_t, radius, c, s, tx, ty, pts, vacated_m):
        got = moving(rows, stamp, old_before, min_disp, tol, min_fill, max_radius, t, xy, n_links, n_scans,
                     last_t, radius, c, s, tx, ty, pts, vacated_m)
        ok = np.empty(rows.shape[0], dtype=np.bool_)
        p0 = np.empty((rows.shape[0], 2))
        chains._chain_moving_kernel(rows, stamp, old_before, min_disp, tol, min_fill, max_radius, t, xy, n_links,
                                    n_scans, last_t, radius, ok, p0)
        k = ok.nonzero()[0]
        if k.size and pts.shape[0]:
            spots = np.column_stack([c * p0[k, 0] - s * p0[k, 1] + tx, s * p0[k, 0] + c * p0[k, 1] + ty])
            free = np.empty(k.size, dtype=bool)
            chains._vacated_kernel_reference(spots, pts, vacated_m, free)
            ok[k] = free
            chain_states.append(int(k.size))
        assert got.tolist() == ok.tolist()
        return got

    def solved_checked(*a):
        rows = asc._associate_rows_kernel(*a)
        weights, ti, lik, lbar = a[1], rows[1], rows[3], rows[4]
        want = np.empty(ti.shape[0])
        asc._lbar_in_order_reference(weights, ti, lik, want)
        assert lbar.tobytes() == want.tobytes()
        n_lbar[0] += ti.shape[0] >= 4
        return solved(*a)

    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    cfg = TrackstampConfig()
    with open_log(crowded_log, cfg.reader) as lg, pytest.MonkeyPatch.context() as mp:
        mp.setattr(Tracker, "_chain_tests_one_call", False)  # the motion test through the module's kernel
        mp.setattr(chains, "_moving_vacated_kernel", moving_checked)
        mp.setattr(cnz, "_associate_solved_kernel", solved_checked)
        fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(), has_pose=lg.has_pose,
                            use_camera=False)
        for fr in lg.frames():
            fe.process(fr)
            n_checked += 1
    assert n_checked > 100
    assert len(chain_states) > 50 and sum(chain_states) > 100  # spots were tested
    assert n_lbar[0] > 50  # association calls with four pairs or more were checked


@pytest.mark.parametrize("seed", [0, 1])
def test_lbar_in_order_is_the_reference(seed):
    rng = np.random.default_rng(2200 + seed)
    for k in (0, 1, 3, 4, 5, 8, 31):
        t, p = 7, 200
        weights = rng.dirichlet(np.ones(p), t)
        ti = rng.integers(0, t, k).astype(np.int64)
        lik = rng.random((k, p)) * np.exp(-rng.random((k, 1)) * 50)
        got, want = np.empty(k), np.empty(k)
        asc._lbar_in_order(weights, ti, lik, got)
        asc._lbar_in_order_reference(weights, ti, lik, want)
        assert got.tobytes() == want.tobytes()


def test_stream_compiled_step_is_the_reference(crowded_log):
    """The tracker's phases compiled (the best segments with the travel, the chains' one call, the HMM
    step with Y's speed part and P seen: session 22) against their numpy references
    (``_compiled`` False): every observation and ended track of the stream."""
    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    got = {}
    for compiled in (True, False):
        out = got[compiled] = []
        cfg = TrackstampConfig()
        with open_log(crowded_log, cfg.reader) as lg:
            fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(),
                                has_pose=lg.has_pose, use_camera=False, on_track_end=lambda s, b, o=out: o.append(repr(s)))
            fe.tracker._compiled = compiled
            for fr in lg.frames():
                r = fe.process(fr)
                out.append([(o.track_id, o.speed_mps, o.redetected, o.persistency) for o in r.observations])
            fe.finish()
    assert sum(len(x) for x in got[True] if isinstance(x, list)) > 500
    assert got[True] == got[False]


def test_stream_centroid_rows_dropped_by_hand(crowded_log):
    """A live track without a centroid-noise row (dropped by hand every 40th scan): the HMM step's
    call records nothing and ``CentroidJitter.observe`` runs after it, as the reference does."""
    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    got = {}
    fallbacks = []
    for compiled in (True, False):
        out = got[compiled] = []
        cfg = TrackstampConfig()
        with open_log(crowded_log, cfg.reader) as lg, pytest.MonkeyPatch.context() as mp:
            fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(),
                                has_pose=lg.has_pose, use_camera=False)
            tr = fe.tracker
            tr._compiled = compiled
            cn = tr.centroid_noise
            observe = cn.observe

            def counted(*a, observe=observe, compiled=compiled, tr=tr):
                fallbacks.append((compiled, a[1] is tr._ids))  # (the whole step's record, not a new track's)
                return observe(*a)

            sigma = cn.sigma
            scan = [0]

            def sigma_then_drop(stamp_s, ids, extent, sigma=sigma, cn=cn, scan=scan):
                out = sigma(stamp_s, ids, extent)  # (which syncs the rows to the live tracks)
                if scan[0] % 40 == 39 and ids.size > 2:
                    cn._sync(ids[1:].copy())  # the first live track's row gone before the step records
                return out

            mp.setattr(cn, "observe", counted)
            mp.setattr(cn, "sigma", sigma_then_drop)
            for k, fr in enumerate(lg.frames()):
                scan[0] = k
                r = fe.process(fr)
                out.append([(o.track_id, o.speed_mps, o.redetected, o.persistency) for o in r.observations])
                out.append((cn._ids.tobytes(), cn._t.tobytes(), cn._xy.tobytes(), cn._head.tobytes()))
    assert got[True] == got[False]
    assert fallbacks.count((True, True)) >= 2  # the fused call declined where the row was missing
