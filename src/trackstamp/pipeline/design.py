"""``trackstamp design``: learn the design profile from a small annotated set (paper §4.1.3, §4.4).

From each annotated log: the front end's tracks, their true objects (Contract 2 rule), the
stamp features of the persistent ones. Then:

- the HMM transition matrix A, by counting transitions of "this track follows a moving object"
  along every track's observations (eq. 1);
- the stamp-feature subset (every subset of ``clustering.search_features``: by default the
  paper's 9 and the two motion-frame extents, 2047 subsets; chosen by leave-one-log-out
  transfer of the anchored mixture, ``clustering.subset_selection``, with the one-standard-error
  rule on the balanced accuracy, ``clustering.subset_rule``; "insample": the paper's best EM
  subset of EM / hierarchical / spectral; ``clustering.forced_features`` in every subset
  searched), the scaler, the class prototypes and covariances;
- the fusion weights P(M_k | f) of eq. (10), from cross-validated laser and vision posteriors
  on the design samples with their true labels (folds split by track).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.config import TrackstampConfig
from trackstamp.errors import InputError
from trackstamp.evaluation.truth import observation_truth, track_truth
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.learning.profile import DesignProfile, learn_profile
from trackstamp.pipeline.run import StreamResult, sample_table, stream_log
from trackstamp.records import LABELS
from trackstamp.tracking.persistency import learn_transition_matrix

log = logging.getLogger(__name__)


def moving_sequences(observations: pd.DataFrame, obs_truth: pd.DataFrame, moving_speed_mps: float = 0.3
                     ) -> list[np.ndarray]:
    """Per track, in time order: does the observed segment belong to a moving object?"""
    df = pd.DataFrame({"track_id": observations["track_id"].to_numpy(), "t_s": observations["t_s"].to_numpy(),
                       "moving": (obs_truth["gt_speed_mps"].fillna(0.0).to_numpy() > moving_speed_mps)})
    df = df.sort_values(["track_id", "t_s"], kind="stable")
    return [g["moving"].to_numpy(dtype=bool) for _, g in df.groupby("track_id", sort=True)]


@dataclass(frozen=True)
class DesignTracks:
    """The design logs' persistent tracks with a stamp: ``features`` (one row per track, index
    "log:track"), ``labels`` (the true class of a track on a moving object, else None),
    ``groups`` (the log's index), and what the profile's other parts need: ``sequences``
    (per track, moving or not along its observations) and ``streams`` ((stream, observation
    truth, track truth) per log)."""

    features: pd.DataFrame
    labels: np.ndarray
    groups: np.ndarray
    sequences: list
    streams: list


def design_tracks(logs: Sequence[Path], groundtruths: Sequence[Path], config: TrackstampConfig,
                  bootstrap_transition_matrix: np.ndarray, *, progress: Callable[[float], None] | None = None
                  ) -> DesignTracks:
    """Stream every annotated log through the front end and collect its tracks (``DesignTracks``)."""
    feats, labels, groups, seqs = [], [], [], []
    streams: list[tuple[StreamResult, pd.DataFrame, pd.DataFrame]] = []
    for i, (log_path, gt_path) in enumerate(zip(logs, groundtruths, strict=True)):
        gt = read_groundtruth(gt_path)
        stream = stream_log(Path(log_path), config, bootstrap_transition_matrix,
                            progress=None if progress is None else
                            (lambda f, i=i: progress((i + 0.9 * f) / len(logs))))
        obs_truth = observation_truth(stream.observations, gt)
        ttruth = track_truth(stream.observations, obs_truth).set_index("track_id")
        seqs.extend(moving_sequences(stream.observations, obs_truth))
        f = stream.collector.feature_frame()
        t = ttruth.reindex(f.index)
        # every persistent track with a stamp takes part (as on a new log); only those on a
        # moving object carry a class
        keep = t["gt_label"].notna().to_numpy() & t["gt_moving"].fillna(False).to_numpy(dtype=bool)
        f.index = pd.Index([f"{i}:{tid}" for tid in f.index], name="track_id")
        feats.append(f)
        labels.append(np.where(keep, t["gt_label"].to_numpy(dtype=object), None))
        groups.append(np.full(len(f), i))
        streams.append((stream, obs_truth, ttruth))
    return DesignTracks(features=pd.concat(feats) if feats else pd.DataFrame(),
                        labels=np.concatenate(labels) if labels else np.zeros(0, dtype=object),
                        groups=np.concatenate(groups) if groups else np.zeros(0, dtype=np.int64),
                        sequences=seqs, streams=streams)


def design_profile(logs: Sequence[Path], groundtruths: Sequence[Path], config: TrackstampConfig,
                   bootstrap_transition_matrix: np.ndarray, *, progress: Callable[[float], None] | None = None,
                   provenance: dict | None = None) -> DesignProfile:
    """Learn a profile from annotated logs. The tracker runs with ``bootstrap_transition_matrix``
    (the HMM's A before this profile exists); the A learned here replaces it."""
    tracks = design_tracks(logs, groundtruths, config, bootstrap_transition_matrix, progress=progress)
    features, y, g = tracks.features, tracks.labels, tracks.groups
    seqs, streams = tracks.sequences, tracks.streams
    missing = [c for c in LABELS if not np.any(y == c)]
    n_lab = int(np.isin(y, LABELS).sum())
    if n_lab < 3 * len(LABELS) or missing:
        raise InputError(f"design set too small: {n_lab} labelled moving persistent tracks with a stamp"
                         f"{', none of class ' + ', '.join(missing) if missing else ''}; "
                         "give longer or more annotated logs")
    A = learn_transition_matrix(seqs)
    log.info("design: %d labelled tracks of %d, A = %s", n_lab, len(features), np.round(A, 3).tolist())
    weights = fusion_weights(streams, config)
    prov = {"n_tracks": n_lab, "n_persistent_tracks_with_stamp": int(len(features)),
            "class_counts": {c: int((y == c).sum()) for c in LABELS},
            "logs": [str(p) for p in logs], **(provenance or {})}
    c = config.clustering
    selection = c.subset_selection if len(logs) >= 2 else "insample"
    if selection != c.subset_selection:
        log.warning("design: one log only, the subset is chosen in-sample (transfer needs two logs)")
    return learn_profile(features, y, transition_matrix=A, fusion_weights=weights, provenance=prov,
                         random_state=c.random_state, n_init=c.n_init, n_jobs=c.n_jobs, selection=selection,
                         groups=g, log_features=tuple(c.log_features), prior_strength=c.prior_strength,
                         feature_names=tuple(c.search_features),
                         subset_rule=c.subset_rule if selection == "transfer" else "best",
                         forced_features=tuple(c.forced_features))


def fusion_weights(streams, config: TrackstampConfig) -> dict[str, float]:
    """P(M_k | f) from out-of-fold posteriors of the laser SVM and vision LogitBoost trained on
    the design samples' true labels (3 folds by track)."""
    from trackstamp.features.vision import RoiCrops, VisionFeatures
    from trackstamp.learning.classifiers import classifier_from_config
    from trackstamp.learning.fusion import learn_model_weights
    from trackstamp.pipeline.classify import expand_proba

    Xl, y, groups, has_roi, rois = [], [], [], [], []
    for i, (stream, _obs_truth, ttruth) in enumerate(streams):
        tracks = stream.collector.summary_frame()
        samples, X_laser = sample_table(stream, tracks)
        lab = ttruth["gt_label"].reindex(samples["track_id"]).to_numpy(dtype=object)
        ok = pd.notna(lab)
        Xl.append(X_laser[ok])
        y.append(lab[ok])
        groups.append(np.array([f"{i}:{t}" for t in samples["track_id"].to_numpy()[ok]], dtype=object))
        roi = samples["has_roi"].to_numpy()[ok]
        has_roi.append(roi)
        rois.append(RoiCrops.from_samples(stream.samples, np.flatnonzero(ok)[roi]))
    if not y:
        return {"laser": 0.5, "vision": 0.5}
    Xl_a, y_a, g_a, roi_a = np.concatenate(Xl), np.concatenate(y), np.concatenate(groups), np.concatenate(has_roi)
    if len(np.unique(y_a)) < 2 or roi_a.sum() < 10:
        return {"laser": 1.0, "vision": 0.0} if roi_a.sum() < 10 else {"laser": 0.5, "vision": 0.5}
    vf = VisionFeatures.from_config(config.samples, random_state=config.classifier.random_state)
    crops = RoiCrops.concatenate(rois)
    Xv_roi = vf.fit(crops).transform(crops)
    Xv_a = np.full((len(y_a), Xv_roi.shape[1]), np.nan)
    Xv_a[roi_a] = Xv_roi
    uniq = np.unique(g_a)
    rng = np.random.default_rng(config.evaluation.random_state)
    fold_of = dict(zip(uniq.tolist(), rng.permutation(len(uniq)) % 3, strict=True))
    fold = np.array([fold_of[g] for g in g_a])
    p_laser = np.full((len(y_a), 3), np.nan)
    p_vision = np.full((len(y_a), 3), np.nan)
    for k in range(3):
        tr, te = fold != k, fold == k
        if len(np.unique(y_a[tr])) < 2 or not te.any():
            continue
        laser = classifier_from_config(config.classifier.laser_model, config.classifier)
        p_laser[te] = expand_proba(laser.fit(Xl_a[tr], y_a[tr]), Xl_a[te])
        trv, tev = tr & roi_a, te & roi_a
        if len(np.unique(y_a[trv])) >= 2 and tev.any():
            est = classifier_from_config(config.classifier.vision_model, config.classifier, "vision").fit(Xv_a[trv], y_a[trv])
            p_vision[tev] = expand_proba(est, Xv_a[tev])
    have = ~np.isnan(p_laser).any(axis=1)
    w = learn_model_weights([p_laser[have], p_vision[have]], y_a[have], method=config.classifier.fusion_weights)
    return {"laser": float(w[0]), "vision": float(w[1])}
