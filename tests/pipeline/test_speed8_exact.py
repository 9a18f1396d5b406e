"""Session-21 speed work (helper SPEED8) that must not change a value, bit for bit: the tracker hands
the scan's observations over as arrays too (``Tracker.last_observed``: track ids, segment indices, the
batch, the pose) and ``FrontEnd._track_rows`` takes its points, beams, counts and buffer slots from
them (``FrontEnd._track_arrays``, which also records the edge-occlusion flags in its one loop) instead
of reading every record; against the records' path
(``arrays_from_tracker`` False) and the step-by-step calls, also alternating scan by scan, over a
crowded log (every observation, sample, frame and ended buffer), with and without track revival.
"""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def crowded_log(tmp_path_factory):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path_factory.mktemp("speed8") / "crowded"
    write_crowded_log(log, 4.0, seed=21, n_targets=24)
    return log


def _stream(log, mode: str = "arrays", revive_s: float = 0.0, first_id: int = 0) -> tuple[list, int]:
    """Every output of the front end over ``log`` and the number of scans the arrays path handled:
    ``mode`` "arrays" (as shipped), "records" (``arrays_from_tracker`` False), "alternate" (the two
    by turns, scan by scan) or "stepwise" (``_track_rows`` declines: the step-by-step calls);
    ``first_id``: the tracker's first track id."""
    from trackstamp.config import TrackstampConfig

    from .rows_modes import front_end_in_mode, samples_digest

    ended = []

    def on_end(summary, buf):
        ended.append((repr(summary), None if buf is None else (
            buf.track_id, list(buf.stamps_s), [p.tobytes() for p in buf.points_odom_m],
            [p.tobytes() for p in buf.sensor_odom_m], list(buf.speeds_mps), buf.max_speed_mps,
            list(buf.edge_occluded), buf.history.tobytes(), {type(x) for x in buf.stamps_s + buf.speeds_mps},
            {type(x) for x in buf.edge_occluded}, None if buf.heading_odom is None else
            buf.heading_odom.tobytes(), buf.occluded_share())))

    cfg = TrackstampConfig().updated({"tracker": {"revive_s": revive_s}})
    out = []
    n_arrays = [0]
    with front_end_in_mode(log, cfg, "stepwise" if mode == "stepwise" else "fast", on_end) as (lg, fe):
        arrays = fe._track_arrays

        def track_arrays(*a):
            rows = arrays(*a)
            n_arrays[0] += rows is not None
            return rows

        fe._track_arrays = track_arrays
        fe.arrays_from_tracker = mode != "records"
        fe.tracker._next_id = first_id
        for k, fr in enumerate(lg.frames()):
            if mode == "alternate":
                fe.arrays_from_tracker = k % 2 == 0
            r = fe.process(fr)
            last = fe.tracker.last_observed
            assert last[0] is r.observations
            assert last[1].tolist() == [o.track_id for o in r.observations]
            for o, j in zip(r.observations, last[2].tolist(), strict=True):  # each record's segment is j's
                assert o.segment.points_base_m.tobytes() == last[3].segment(j).points_base_m.tobytes()
                assert o.odom_T_base is last[4]
            out.append([(o.track_id, o.segment.points_base_m.tobytes(), o.segment.beam_indices.tobytes(),
                         o.segment.p_dynamic.tobytes(), o.speed_mps, o.redetected, o.persistency)
                        for o in r.observations])
            out.append(None if r.velocities_base_mps is None else r.velocities_base_mps.tobytes())
            out.append(samples_digest(r.samples))
        fe.finish()
    return out + ended, n_arrays[0]


@pytest.mark.parametrize("revive_s", [0.0, 1.0])
def test_arrays_path_is_the_records_path(crowded_log, revive_s):
    arrays, n = _stream(crowded_log, "arrays", revive_s)
    records, n_rec = _stream(crowded_log, "records", revive_s)
    assert n > 50 and n_rec == 0
    assert sum(len(x) for x in arrays[:-1:3] if isinstance(x, list)) > 500  # observations were made
    assert arrays == records
    assert arrays == _stream(crowded_log, "stepwise", revive_s)[0]


def test_arrays_and_records_alternating(crowded_log):
    alt, n = _stream(crowded_log, "alternate")
    assert n > 25
    assert alt == _stream(crowded_log, "records")[0]


def test_gather_kernel_is_the_concatenation():
    from trackstamp.pipeline.frontend import _gather_kernel

    rng = np.random.default_rng(21)
    counts = rng.integers(1, 9, 30)
    bounds = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    pts = rng.normal(0, 10, (bounds[-1], 2))
    beams = rng.integers(0, 361, bounds[-1])
    seg = rng.permutation(30)[:17].astype(np.int64)
    got_pts, got_beams, got_counts, got_ends, empty = _gather_kernel(pts, beams, bounds, seg)
    assert not empty
    assert got_pts.tobytes() == np.concatenate([pts[bounds[j]:bounds[j + 1]] for j in seg]).tobytes()
    assert got_beams.tobytes() == np.concatenate([beams[bounds[j]:bounds[j + 1]] for j in seg]).tobytes()
    assert got_counts.tolist() == counts[seg].tolist()
    assert got_ends.tolist() == np.cumsum(counts[seg]).tolist()
    bounds[3] = bounds[4]  # segment 3 empty
    assert _gather_kernel(pts, beams, bounds, np.array([1, 3], dtype=np.int64))[4]


def test_slots_by_id_follow_the_buffers(crowded_log):
    """``_slots_by_id`` holds each live buffer's heading row and extents slot, -1 for ended tracks."""
    from trackstamp.config import TrackstampConfig

    from .rows_modes import front_end_in_mode

    with front_end_in_mode(crowded_log, TrackstampConfig(), "fast", lambda s, b: None) as (lg, fe):
        seen = set()
        for fr in lg.frames():
            fe.process(fr)
            by_id = fe._slots_by_id
            for tid, buf in fe.buffers.items():
                assert by_id[tid].tolist() == [buf.heading_slot, buf.extents_slot]
            seen |= set(fe.buffers)
            for tid in seen - set(fe.buffers):
                assert by_id[tid].tolist() == [-1, -1]
        assert len(seen) > 20


def test_travel_kernel_is_the_numpy_expression():
    from trackstamp.tracking.tracker import _travel_kernel

    rng = np.random.default_rng(2121)
    for t in (1, 5, 40):
        updated = rng.random(t) < 0.6
        z = rng.normal(0, 20, (t, 2))
        first = rng.normal(0, 20, (t, 2))
        travel = rng.random(t) * 30
        travel[rng.random(t) < 0.2] = np.nan  # NaN wins, as np.maximum's
        z[rng.random(t) < 0.1, 0] = np.nan
        want = travel.copy()
        k = updated.nonzero()[0]
        want[k] = np.maximum(want[k], np.hypot(*(z[k] - first[k]).T))
        _travel_kernel(updated, z, first, travel)
        assert travel.tobytes() == want.tobytes()


def test_tracker_step_travel_compiled_is_the_reference(crowded_log):
    """The whole stream with the tracker's phases as their numpy references (``_compiled`` False)
    gives every track summary (``travel_min_m``'s verdicts) as the compiled step."""
    from trackstamp.config import TrackstampConfig

    from .rows_modes import front_end_in_mode

    got = {}
    for compiled in (True, False):
        ended = got[compiled] = []
        with front_end_in_mode(crowded_log, TrackstampConfig(), "fast", lambda s, b, e=ended: e.append(repr(s))) as (
                lg, fe):
            fe.tracker._compiled = compiled
            for fr in lg.frames():
                fe.process(fr)
            fe.finish()
    assert len(got[True]) > 20 and got[True] == got[False]


def _chain_states(log, reference: bool) -> list:
    """Per scan every chain array's bytes (``MotionChains``), with the chains' new rows and deletions
    written into their buffers (as shipped) or, ``reference``, concatenated and indexed."""
    from trackstamp.config import TrackstampConfig
    from trackstamp.tracking.chains import _CHAIN_ARRAYS

    from .rows_modes import front_end_in_mode

    out = []
    with front_end_in_mode(log, TrackstampConfig(), "fast", lambda s, b: None) as (lg, fe):
        ch = fe.tracker.chains
        if reference:
            ch._new = ch._new_reference

            def keep(k, ch=ch):
                for name in _CHAIN_ARRAYS:
                    setattr(ch, name, getattr(ch, name)[k])

            ch._keep = keep
        for fr in lg.frames():
            r = fe.process(fr)
            out.append([(o.track_id, o.redetected, o.persistency) for o in r.observations])
            out.append([(name, getattr(ch, name).dtype.str, getattr(ch, name).shape, getattr(ch, name).tobytes())
                        for name in _CHAIN_ARRAYS])
        fe.finish()
        out.append([repr(s) for s in fe.tracker.finished_tracks()])
    return out


def test_chains_in_their_buffers_are_the_concatenated_ones(crowded_log):
    got, want = _chain_states(crowded_log, False), _chain_states(crowded_log, True)
    assert max(st[0][2][0] for st in got[1:-1:2]) > 10  # chains were made (the owners' rows)
    assert got == want


def test_chains_keep_and_new_by_turns():
    """Random new chains and deletions: the buffered arrays equal the concatenated and indexed ones."""
    from trackstamp.tracking.chains import _CHAIN_ARRAYS, MotionChains

    rng = np.random.default_rng(212)
    a, b = MotionChains(), MotionChains()
    next_id = 0
    for step in range(200):
        if rng.random() < 0.6:
            n = int(rng.integers(1, 4))
            xy, rad = rng.normal(0, 5, (n, 2)), rng.random(n)
            ids = np.arange(next_id, next_id + n, dtype=np.int64)
            next_id += n
            a._new(float(step), xy, rad, ids)
            b._new_reference(float(step), xy, rad, ids)
        if len(a) and rng.random() < 0.4:
            keep = rng.random(len(a)) < 0.7
            a._keep(keep)
            for name in _CHAIN_ARRAYS:
                setattr(b, name, getattr(b, name)[keep])
        a.t[:, -1] += 0.0  # written in place through the views, as the kernels do
        for name in _CHAIN_ARRAYS:
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name


def test_arrays_path_with_ids_beyond_the_slot_rows(crowded_log):
    """Track ids too large for ``_slots_by_id`` (not kept there): the arrays path finds the buffers by id."""
    from trackstamp.pipeline.frontend import _MAX_SLOT_IDS

    arrays, n = _stream(crowded_log, "arrays", first_id=_MAX_SLOT_IDS - 5)
    assert n > 50
    assert arrays == _stream(crowded_log, "records", first_id=_MAX_SLOT_IDS - 5)[0]
