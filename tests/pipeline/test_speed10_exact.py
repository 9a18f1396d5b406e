"""Session-23 speed work (helper SPEED10) that must not change a value, bit for bit:
``FrontEnd._buffer_rows`` appends each observation's points to its track's buffer as a view of the
scan's one array of odom points (``FrontEnd.point_views``) instead of a copy of its rows. Over a
crowded log, with and without track revival: every observation, frame and sample, and every ended
buffer (stamps, points, sensor origins, speeds, flags, history, heading) are those of the copies'
path and of the step-by-step calls; the views share one array a scan, which no later scan
writes into."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def crowded_log(tmp_path_factory):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path_factory.mktemp("speed10") / "crowded"
    write_crowded_log(log, 4.0, seed=23, n_targets=24)
    return log


def _stream(log, views: bool, mode: str = "fast", revive_s: float = 0.0) -> tuple[list, list]:
    """(every output of the front end over ``log``, the ended buffers' point arrays themselves)."""
    from trackstamp.config import TrackstampConfig

    from .rows_modes import front_end_in_mode, samples_digest

    ended, arrays = [], []

    def on_end(summary, buf):
        ended.append((repr(summary), None if buf is None else (
            buf.track_id, list(buf.stamps_s), [p.tobytes() for p in buf.points_odom_m],
            [p.shape for p in buf.points_odom_m], [p.dtype.str for p in buf.points_odom_m],
            [p.tobytes() for p in buf.sensor_odom_m], list(buf.speeds_mps), buf.max_speed_mps,
            list(buf.edge_occluded), buf.history.tobytes(), {type(x) for x in buf.stamps_s + buf.speeds_mps},
            None if buf.heading_odom is None else buf.heading_odom.tobytes(), buf.occluded_share())))
        if buf is not None:
            arrays.append(list(buf.points_odom_m))

    cfg = TrackstampConfig().updated({"tracker": {"revive_s": revive_s}})
    out = []
    with front_end_in_mode(log, cfg, mode, on_end) as (lg, fe):
        fe.point_views = views
        for fr in lg.frames():
            r = fe.process(fr)
            out.append([(o.track_id, o.segment.points_base_m.tobytes(), o.speed_mps, o.redetected, o.persistency)
                        for o in r.observations])
            out.append(None if r.velocities_base_mps is None else r.velocities_base_mps.tobytes())
            out.append(samples_digest(r.samples))
        fe.finish()
    return out + ended, arrays


@pytest.mark.parametrize("revive_s", [0.0, 1.0])
def test_point_views_are_the_copies(crowded_log, revive_s):
    views, v_arrays = _stream(crowded_log, True, revive_s=revive_s)
    copies, c_arrays = _stream(crowded_log, False, revive_s=revive_s)
    assert sum(len(x) for x in views[:-1:3] if isinstance(x, list)) > 500  # observations were made
    assert views == copies
    assert views == _stream(crowded_log, True, "stepwise", revive_s)[0]
    shared = [p for ps in v_arrays for p in ps if p.base is not None]
    assert len(shared) > 0.9 * sum(map(len, v_arrays))  # the fast path's rows are views
    assert all(p.base is None for ps in c_arrays for p in ps)  # the copies own their rows
    assert all(p.flags.c_contiguous and p.flags.writeable for ps in v_arrays for p in ps)
    # one array a scan: the views of a base do not overlap (each track's rows are its own)
    by_base: dict[int, list] = {}
    for p in shared:
        by_base.setdefault(id(p.base), []).append(p.__array_interface__["data"][0])
    assert all(len(set(a)) == len(a) for a in by_base.values())
    assert max(map(len, by_base.values())) > 5


def test_point_views_mixed_with_the_step_by_step_calls(crowded_log):
    """The fast path declining every third scan (its buffers then get the step-by-step copies)."""
    assert _stream(crowded_log, True, "mixed")[0] == _stream(crowded_log, False, "stepwise")[0]
