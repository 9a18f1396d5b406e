"""The front end records, per observation, whether its segment has an occluded edge
(``TrackBuffer.edge_occluded``, ``stamps.features.occluded_edges``), one flag per buffered segment,
so the labeller's ``occluded_frac`` is known for every stamped track; recording them changes no
other output of the front end."""

from __future__ import annotations

import numpy as np
import pytest

import trackstamp.pipeline.frontend as fem
from trackstamp.stamps.features import occluded_edges


@pytest.fixture(scope="module")
def crowded_log(crowded_log_at):
    return crowded_log_at(11, 24)


def _ended(log, record: bool):
    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    out, expected = [], {}

    def on_end(summary, buf):
        out.append((summary, None if buf is None else ([p.copy() for p in buf.points_odom_m], list(buf.stamps_s),
                                                        list(buf.edge_occluded))))

    cfg = TrackstampConfig()
    with open_log(log, cfg.reader) as lg:
        fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(), has_pose=lg.has_pose,
                            use_camera=False, on_track_end=on_end)
        if not record:
            fe._record_occlusion = lambda scan, observations, packed=None: None
        for frame in lg.frames():
            res = fe.process(frame)
            for o in res.observations:  # the numpy reference on this scan's ranges and the segment's beams
                b = o.segment.beam_indices
                expected.setdefault(o.track_id, []).append(
                    bool(occluded_edges(frame.scan.ranges_m, [b.min()], [b.max()])[0]) if b.size else False)
        fe.finish()
    return out, expected


def test_one_flag_per_segment_and_nothing_else_changes(crowded_log) -> None:
    on, expected = _ended(crowded_log, True)
    off, _ = _ended(crowded_log, False)
    assert len(on) == len(off) > 0
    flags = []
    for (s1, b1), (s2, b2) in zip(on, off, strict=True):
        assert s1 == s2
        if b1 is None:
            assert b2 is None
            continue
        pts1, t1, f1 = b1
        pts2, t2, f2 = b2
        assert t1 == t2 and all(np.array_equal(p, q) for p, q in zip(pts1, pts2, strict=True))
        assert len(f1) == len(pts1) and f2 == []
        assert f1 == expected[s1.track_id]  # each flag is its own scan's, in order
        flags += f1
    assert 0 < np.mean(flags) < 1  # a crowd hides some edges, not all


def test_the_flags_are_occluded_edges_of_the_scan() -> None:
    r = np.full(20, 10.0)
    r[5:8] = 6.0
    r[4] = 3.0
    assert fem.occluded_edges_packed(r, np.array([7, 5, 6]), np.array([3])).tolist() == [True]
