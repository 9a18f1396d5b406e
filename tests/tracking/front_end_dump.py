"""Test helper (not a test module): every per-scan output of the front end over a log, as bytes, for the
bit-for-bit tests of a tracker kernel against its reference (old path monkeypatched in, same log)."""

from __future__ import annotations


def front_end_dump(log, pair_span_m: float) -> list:
    """Per scan: each observation (track, returns, speed, Redetected, P), the velocities, the tracker's
    particles and weights; then the finished tracks' summaries. Laser only, ``tracker.pair_span_m`` as given."""
    from trackstamp.config import TrackstampConfig
    from trackstamp.io.rosbag import open_log
    from trackstamp.learning.profile import load_default_profile
    from trackstamp.pipeline.build import make_front_end

    cfg = TrackstampConfig().updated({"tracker": {"pair_span_m": pair_span_m}})
    out = []
    with open_log(log, cfg.reader) as lg:
        fe = make_front_end(cfg, lg.calibration, load_default_profile().transition_array(), has_pose=lg.has_pose,
                            use_camera=False)
        for fr in lg.frames():
            r = fe.process(fr)
            out.append([(o.track_id, o.segment.points_base_m.tobytes(), o.speed_mps, o.redetected, o.persistency)
                        for o in r.observations] + [r.velocities_base_mps.tobytes(), fe.tracker._particles.tobytes(),
                                                    fe.tracker._weights.tobytes()])
        fe.finish()
        out.append([repr(s) for s in fe.tracker.finished_tracks()])
    return out
