"""Track labelling without supervision (paper §4.2–4.4): stamps of persistent tracks, their 9
features (plus the two motion-frame extents, ``stamps.features.motion_extents``, and the median
range, ``stamps.features.track_range``), and EM clusters named by the design profile's prototypes."""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd

from trackstamp.config import StampConfig
from trackstamp.pipeline.frontend import TrackBuffer
from trackstamp.stamps.build import StampResult, build_stamp
from trackstamp.stamps.features import (
    ALL_FEATURE_NAMES,
    VIEW_FEATURE_NAMES,
    motion_extents,
    occluded_fraction,
    stamp_features,
    track_range,
    view_features,
)
from trackstamp.stamps.speed import robust_max_speed
from trackstamp.tracking.tracker import TrackSummary

log = logging.getLogger(__name__)


class StampCollector:
    """Called when a track ends: keeps its summary and, if persistent, its stamp features
    (``ALL_FEATURE_NAMES``: the paper's 9, then the extents across and along the motion and the
    median range; then the viewing-quality features ``VIEW_FEATURE_NAMES``, which the labeller
    uses to hide features a track cannot show or to take its extents as lower bounds;
    ``occluded_frac`` from the buffer's per-observation ``edge_occluded`` flags, NaN when the front
    end keeps none).

    The per-scan points of the track are dropped afterwards; only ``keep_examples`` full
    StampResults are kept (the longest tracks), for the report's pictures.
    """

    def __init__(self, stamp_config: StampConfig, keep_examples: int = 6) -> None:
        self.cfg = stamp_config
        self.keep_examples = keep_examples
        self.summaries: list[TrackSummary] = []
        self.features: dict[int, np.ndarray] = {}
        self.n_stamp_failures = 0
        self.examples: list[tuple[TrackSummary, StampResult]] = []

    def __call__(self, summary: TrackSummary, buffer: TrackBuffer | None) -> None:
        self.summaries.append(summary)
        if not summary.persistent or buffer is None or not buffer.points_odom_m:
            return
        result = build_stamp(buffer.points_odom_m, np.asarray(buffer.sensor_odom_m), self.max_speed(summary, buffer),
                             summary.track_id, stamps_s=np.asarray(buffer.stamps_s), **self.cfg.build_kwargs())
        if not result.ok:
            self.n_stamp_failures += 1
            log.debug("track %d: no stamp (%s)", summary.track_id, result.reason)
            return
        extents = motion_extents(buffer.points_odom_m, np.asarray(buffer.stamps_s), window_s=self.cfg.motion_window_s)
        rng = track_range(buffer.points_odom_m, np.asarray(buffer.sensor_odom_m))
        view = view_features(buffer.points_odom_m, np.asarray(buffer.stamps_s), np.asarray(buffer.sensor_odom_m),
                             window_s=self.cfg.motion_window_s)
        occ = occluded_fraction(buffer.points_odom_m, getattr(buffer, "edge_occluded", None))
        self.features[summary.track_id] = np.concatenate([stamp_features(result.stamp), extents, [rng], view, [occ]])
        self._keep(summary, result)

    def max_speed(self, summary: TrackSummary, buffer: TrackBuffer) -> float:
        """The 9th stamp feature, "max speed of the track" (§4.3). With ``max_speed_source``
        "robust" (default): a high percentile of the speeds of the track's own segment
        centroids over ``speed_window_s`` spans (``stamps.speed.robust_max_speed``); the
        tracker's per-update maximum reached 14 m/s on pedestrians walking at 1.4 m/s.
        "tracker": the tracker's largest per-update speed estimate."""
        if self.cfg.max_speed_source == "tracker":
            return float(summary.max_speed_mps)
        return robust_max_speed(buffer.points_odom_m, np.asarray(buffer.stamps_s), **self.cfg.speed_kwargs())

    def _keep(self, summary: TrackSummary, result: StampResult) -> None:
        self.examples.append((summary, result))
        self.examples.sort(key=lambda e: -e[1].n_used)
        del self.examples[self.keep_examples:]

    def feature_frame(self) -> pd.DataFrame:
        """(n persistent tracks with a stamp, 16: ``ALL_FEATURE_NAMES``, ``VIEW_FEATURE_NAMES``) indexed by track_id."""
        ids = sorted(self.features)
        names = ALL_FEATURE_NAMES + VIEW_FEATURE_NAMES
        return pd.DataFrame(np.array([self.features[i] for i in ids]).reshape(-1, len(names)),
                            columns=list(names), index=pd.Index(ids, name="track_id"))

    def summary_frame(self) -> pd.DataFrame:
        s = sorted(self.summaries, key=lambda t: t.track_id)
        return pd.DataFrame({
            "track_id": np.array([t.track_id for t in s], dtype=np.int64),
            "t_start_s": np.array([t.t_start_s for t in s]),
            "t_end_s": np.array([t.t_end_s for t in s]),
            "n_scans": np.array([t.n_scans for t in s], dtype=np.int64),
            "persistency": np.array([t.persistency for t in s]),
            "persistent": np.array([t.persistent for t in s], dtype=bool),
            "max_speed_mps": np.array([t.max_speed_mps for t in s]),
        })
