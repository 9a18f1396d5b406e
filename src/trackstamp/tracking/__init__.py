"""Tracking stage (paper §4.1.2-4.1.3): sample-based JPDA tracker and HMM persistency.

- ``tracker.Tracker.from_config(TrackerConfig, PersistencyConfig, transition_matrix)`` and
  ``Tracker.step(stamp_s, segments, odom_T_base) -> list[TrackObservation]``;
  ``Tracker.finish()`` / ``finished_tracks()`` -> ``TrackSummary`` per track.
- ``association``: gating, clusters, JPDA marginals, particle update (pure functions).
- ``motion_model``: vectorised coordinated-turn particle prediction.
- ``persistency``: eq. (1) forward filter, learning A by counting.
- ``synthetic``: a small scene generator for the tracker's tests and benchmark.
"""
