"""A small synthetic EvalDataset with known classes, for the experiment tests (no simulator)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from trackstamp.experiments.dataset import EvalDataset
from trackstamp.features.laser import N_FEATURES as N_LASER_FEATURES
from trackstamp.records import LABELS
from trackstamp.stamps.features import ALL_FEATURE_NAMES


def synthetic_dataset(seed: int, n_tracks: int = 45, per_track: int = 8, n_vision: int = 12,
                      p_persistent: float = 0.8) -> EvalDataset:
    """Tracks of the three classes; laser, vision and stamp features shifted by class, so that a
    classifier can recover the class; about 1 in 5 tracks unpersistent (no stamp)."""
    rng = np.random.default_rng(seed)
    cls = np.array([LABELS[i % 3] for i in range(n_tracks)], dtype=object)
    persistent = rng.random(n_tracks) < p_persistent
    persistent[:6] = True
    uid = np.arange(n_tracks, dtype=np.int64) + 1_000_000 * (np.arange(n_tracks) % 2)
    rows = []
    for k in range(n_tracks):
        for j in range(per_track):
            rows.append((k % 2, 0.5 * j + k, k, uid[k], bool(persistent[k]), bool(persistent[k]), j % 4 != 3,
                         cls[k] if j % 7 != 6 else None, cls[k], True))
    s = pd.DataFrame(rows, columns=["log", "t_s", "track_id", "track_uid", "persistent", "has_stamp", "has_roi",
                                    "gt_label", "track_gt_label", "track_gt_moving"])
    s["gt_label"] = s["gt_label"].astype(object)
    code = np.array([LABELS.index(c) for c in s["track_gt_label"]])
    X_laser = rng.normal(size=(len(s), 11)) + 3.0 * code[:, None]
    # the laser feature extensions from their own stream, so the draws below stay as they were
    extra = np.random.default_rng([seed, 1]).normal(size=(len(s), N_LASER_FEATURES - 11)) + 3.0 * code[:, None]
    X_laser = np.hstack([X_laser, extra])
    X_vision = rng.normal(size=(len(s), n_vision)) + 2.0 * code[:, None] * (np.arange(n_vision) < 3)
    X_vision[~s["has_roi"].to_numpy()] = np.nan
    X_corrupt = X_vision + rng.normal(scale=3.0, size=X_vision.shape)
    tcode = np.array([LABELS.index(c) for c in cls])
    stamp = rng.normal(size=(n_tracks, len(ALL_FEATURE_NAMES))) * 0.3 + 3.0 * tcode[:, None]
    tracks = pd.DataFrame({"track_uid": uid, "log": np.arange(n_tracks) % 2, "track_id": np.arange(n_tracks),
                           "n_scans": 50, "persistent": persistent, "has_stamp": persistent,
                           "gt_label": pd.Series(cls, dtype=object), "gt_purity": 1.0, "gt_moving": True})
    for i, name in enumerate(ALL_FEATURE_NAMES):
        tracks[name] = np.where(persistent, stamp[:, i], np.nan)
    return EvalDataset(s, X_laser, X_vision.astype(np.float32), X_corrupt.astype(np.float32), tracks, {})


def nearest_prototype_labeller(features: pd.DataFrame) -> np.ndarray:
    """A stand-in for EM + prototype naming: the class whose prototype (0, 3, 6 on every
    feature) is nearest to the track's mean stamp feature."""
    m = features.to_numpy(dtype=np.float64).mean(axis=1)
    return np.array(LABELS, dtype=object)[np.clip(np.rint(m / 3.0).astype(int), 0, 2)]
