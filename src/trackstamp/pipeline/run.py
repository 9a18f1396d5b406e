"""``trackstamp run``: the whole method on one log, in the paper's order.

1. Stream the log: track moving objects, keep per-track segments until the track ends, then
   build its stamp (persistent tracks only); take samples (segment + ROI) at camera frames.
2. Label the persistent tracks without supervision: EM on the profile's stamp-feature subset,
   clusters named by the profile's prototypes.
3. Train the laser SVM and the vision LogitBoost on the samples of the self-labelled tracks
   (or load trained models with ``model_dir``).
4. Classify every sample, persistent or not (the paper's general samples), fuse laser and
   vision by Bayesian averaging, and combine each track's samples into its label.
5. Write Contract 3 (tables, config, models; metrics with ground truth; the report through
   ``reporter``), all inside a temporary folder renamed into place at the end.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.config import TrackstampConfig
from trackstamp.errors import InputError
from trackstamp.features.laser import FEATURE_NAMES as LASER_FEATURES
from trackstamp.features.laser import N_FEATURES as N_LASER_FEATURES
from trackstamp.features.laser import laser_features_batch
from trackstamp.io.atomic import atomic_dir, check_output_dir
from trackstamp.io.groundtruth import read_groundtruth
from trackstamp.io.outputs import P_COLUMNS, write_json, write_table
from trackstamp.io.rosbag import open_log
from trackstamp.learning.profile import DesignProfile
from trackstamp.learning.unsupervised import label_tracks
from trackstamp.pipeline.build import make_front_end
from trackstamp.pipeline.classify import SupervisedModels, combine_track_posteriors
from trackstamp.pipeline.frontend import FrameResult
from trackstamp.pipeline.identity import continued_ids, merge_tracks, relabel_rows
from trackstamp.pipeline.labelling import StampCollector
from trackstamp.pipeline.tables import ObservationRows, SampleRows
from trackstamp.records import LABELS
from trackstamp.tracking.tracker import TrackSummary

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StreamResult:
    """What the streaming pass leaves: tables of rows, the stamps, and the calibration."""

    observations: pd.DataFrame
    samples: SampleRows
    collector: StampCollector
    sensor_xy_base_m: np.ndarray
    base_T_laser_2d: tuple[float, float, float]
    laser_fov_deg: float
    n_frames: int
    n_images: int
    pose_source: str
    backfilled: pd.DataFrame | None = None
    """Observations found later at stamps before their tracks' births (the tracker's backfill;
    the columns of ``observations``): ``finish_tables`` adds them to the written table."""
    continued: dict[int, int] = field(default_factory=dict)
    """The tracker's hand-overs (``Tracker.handovers``): a piece's id -> the id of its object's first
    piece; ``finish_tables`` writes each object once (``pipeline/identity.py``)."""


@dataclass
class RunSummary:
    out_dir: Path
    n_frames: int
    n_tracks: int
    n_persistent: int
    n_samples: int
    n_samples_with_roi: int
    label_counts: dict[str, int]
    timings_s: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    metrics: dict | None = None
    stamp_examples: list = field(default_factory=list)


@dataclass
class LiveStream:
    """The rows and stamps gathered so far while a log streams (what ``on_frame`` hooks see)."""

    collector: StampCollector
    observations: ObservationRows
    samples: SampleRows
    sensor_xy_base_m: np.ndarray
    backfilled: ObservationRows = field(default_factory=ObservationRows)


def stream_log(log_path: Path, config: TrackstampConfig, transition_matrix: np.ndarray, *,
               use_camera: bool = True, progress: Callable[[float], None] | None = None,
               on_frame: Callable[[FrameResult, LiveStream, int], None] | None = None,
               on_track_end: Callable[[TrackSummary, bool], None] | None = None,
               keep_examples: int = 6) -> StreamResult:
    """Step 1: the front end over the whole log, bounded memory. ``transition_matrix``: the
    HMM's A (2, 2), from the design profile. ``on_frame(result, live, first_new_sample)`` runs
    after each frame's rows are added; ``on_track_end(summary, has_stamp)`` after each ended
    track's stamp is built (the online trainer's hooks)."""
    live = None

    def track_end(summary: TrackSummary, buffer) -> None:
        before = len(live.collector.features)
        live.collector(summary, buffer)
        if on_track_end is not None:
            on_track_end(summary, len(live.collector.features) > before)

    with open_log(log_path, config.reader) as lg:
        sensor = lg.calibration.base_T_laser.matrix[:2, 3].copy()
        live = LiveStream(StampCollector(config.stamp, keep_examples=keep_examples), ObservationRows(), SampleRows(),
                          sensor)
        fe = make_front_end(config, lg.calibration, transition_matrix, has_pose=lg.has_pose,
                            use_camera=use_camera and lg.roles.image is not None, on_track_end=track_end)
        total = max(1, int(lg.roles.laser.msgcount))
        n_frames = n_images = 0
        fov_deg = 360.0
        for frame in lg.frames():
            if n_frames == 0:
                sc = frame.scan
                fov_deg = min(360.0, float(np.degrees(abs(sc.angle_increment_rad) * sc.n_beams)))
            result = fe.process(frame)
            first = len(live.samples)
            live.observations.add(result)
            live.backfilled.extend(result.backfilled, False)
            live.samples.add(result)
            if on_frame is not None:
                on_frame(result, live, first)
            n_frames += 1
            n_images += frame.image is not None
            if progress is not None and n_frames % 200 == 0:
                progress(min(1.0, n_frames / total))
        fe.finish()
        if fe.n_pose_gaps:
            log.warning("%d scans had no pose (gaps in the pose topic): last pose held", fe.n_pose_gaps)
        mount = tuple(float(v) for v in lg.calibration.base_T_laser.to_pose2d().as_array())
        pose_source = lg.roles.pose_kind if lg.has_pose else "scan registration"
    return StreamResult(live.observations.frame(), live.samples, live.collector, sensor, mount, fov_deg, n_frames,
                        n_images, pose_source, live.backfilled.frame(), dict(getattr(fe.tracker, "handovers", {})))


def finish_tables(stream: StreamResult, tracks: pd.DataFrame, features: pd.DataFrame, ul: pd.Series,
                  samples: pd.DataFrame, prior: np.ndarray) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Step 4's end: the tracks table (``tracks``, the collector's summaries, joined with the
    stamp features, UL and the label combined from the samples' fused ``p_*``), the observations
    carrying their track's label, and the samples; each object once under one id
    (``stream.continued``, ``pipeline/identity.py``)."""
    obs = with_backfilled(stream, tracks.loc[tracks["persistent"].astype(bool), "track_id"].to_numpy())
    tracks = tracks.merge(features.reset_index(), on="track_id", how="left")
    tracks["label_unsupervised"] = ul.reindex(tracks["track_id"]).to_numpy(dtype=object)
    if stream.continued:
        tracks = merge_tracks(tracks, stream.continued, [*features.columns, "label_unsupervised"])
        obs = relabel_rows(obs, stream.continued)
        samples = samples.assign(track_id=continued_ids(samples["track_id"].to_numpy(), stream.continued))
        if "persistent" in samples.columns:
            pers = tracks.set_index("track_id")["persistent"]
            samples["persistent"] = pers.reindex(samples["track_id"]).fillna(False).to_numpy(dtype=bool)
    p_tracks = combine_track_posteriors(samples["track_id"].to_numpy(), samples[list(P_COLUMNS)].to_numpy(),
                                        tracks["track_id"].to_numpy(), prior)
    for j, col in enumerate(P_COLUMNS):
        tracks[col] = p_tracks[:, j]
    tracks["label"] = np.array(LABELS, dtype=object)[np.argmax(p_tracks, axis=1)] if len(tracks) else []
    by_track = tracks.set_index("track_id")
    for col in ("label", *P_COLUMNS):
        obs[col] = by_track[col].reindex(obs["track_id"]).to_numpy()
    return tracks, obs, samples


def with_backfilled(stream: StreamResult, persistent_ids: np.ndarray) -> pd.DataFrame:
    """The stream's observations and the backfilled ones of the tracks that ended persistent
    (``persistent_ids``) in one table by time (column ``backfilled``); the tracker's own rows keep
    their order. Why only those: a track's history before its birth is worth reporting once the
    track is confirmed; the others are mostly scenery (walls whose visible stretch slides)."""
    obs = stream.observations.assign(backfilled=False)
    extra = stream.backfilled
    if extra is not None and len(extra):
        extra = extra[extra["track_id"].isin(persistent_ids)]
    if extra is None or not len(extra):
        return obs
    both = pd.concat([obs, extra.assign(backfilled=True)], ignore_index=True)
    return both.sort_values("t_s", kind="stable", ignore_index=True)


def unsupervised_track_labels(features: pd.DataFrame, profile: DesignProfile,
                              config: TrackstampConfig) -> pd.Series:
    """Step 2: label_unsupervised per persistent track with a stamp (index track_id)."""
    try:
        labels, _ = label_tracks(features, profile, **config.clustering.label_kwargs())
    except InputError as e:
        log.warning("no unsupervised labels: %s", e)
        return pd.Series(dtype=object, name="label_unsupervised")
    return pd.Series(np.asarray(labels, dtype=object), index=features.index, name="label_unsupervised")


def sample_rows_features(rows: SampleRows | Sequence, sensor_xy_m: np.ndarray) -> np.ndarray:
    """(n, ``N_FEATURES``) laser features of sample rows (a ``SampleRows``) or of a frame's
    ``SampleCandidate`` list: the one call of the batch pipeline and of online retraining."""
    if isinstance(rows, SampleRows):
        pts, speed, max_speed, head, hist, occ = (rows.points_base_m, rows.speed_mps, rows.max_speed_mps,
                                                  rows.heading_base, rows.history, rows.occluded_frac)
    else:
        pts = [r.points_base_m for r in rows]
        speed, max_speed = [r.speed_mps for r in rows], [r.max_speed_mps for r in rows]
        head, hist = [r.heading_base for r in rows], [r.history for r in rows]
        occ = [r.occluded_frac for r in rows]
    if not len(pts):
        return np.zeros((0, N_LASER_FEATURES))
    return laser_features_batch(pts, sensor_xy_m, np.asarray(speed, dtype=np.float64),
                                np.asarray(max_speed, dtype=np.float64), np.asarray(head, dtype=np.float64),
                                np.asarray(hist, dtype=np.float64), np.asarray(occ, dtype=np.float64))


def sample_table(stream: StreamResult, tracks: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray]:
    """The samples' identity columns and their (n, ``N_FEATURES``) laser features."""
    s = stream.samples
    df = s.frame()
    X = sample_rows_features(s, stream.sensor_xy_base_m)
    pers = tracks.set_index("track_id")["persistent"]
    df.insert(2, "persistent", pers.reindex(df["track_id"]).fillna(False).to_numpy(dtype=bool))
    return df, X


def laser_columns(config: TrackstampConfig) -> list[int]:
    """The laser features the classifier uses: all ``FEATURE_NAMES``, or without the
    speed-derived ones (``SPEED_FEATURES``: speed, max speed and the heading extents; the
    paper's Table 8 variant) when ``classifier.use_speed_features`` is off."""
    from trackstamp.features.laser import SPEED_FEATURES

    if config.classifier.use_speed_features:
        return list(range(len(LASER_FEATURES)))
    return [i for i, n in enumerate(LASER_FEATURES) if n not in SPEED_FEATURES]


def train_models(samples: pd.DataFrame, X_laser: np.ndarray, stream: StreamResult, ul: pd.Series,
                 profile: DesignProfile, config: TrackstampConfig) -> tuple[SupervisedModels, np.ndarray | None]:
    """Step 3: laser and vision classifiers on the self-labelled samples. Returns the models and
    the vision features of every sample with an ROI (rows of ``samples`` where has_roi)."""
    from trackstamp.features.vision import RoiCrops, VisionFeatures

    y = ul.reindex(samples["track_id"]).to_numpy(dtype=object)
    train = samples["persistent"].to_numpy() & pd.notna(y)
    has_roi = samples["has_roi"].to_numpy()
    weights = dict(profile.fusion_weights) if profile.fusion_weights else {"laser": 0.5, "vision": 0.5}
    c = config.classifier
    models = SupervisedModels(laser_name=c.laser_model, vision_name=c.vision_model, weights=weights,
                              laser_columns=laser_columns(config))
    X_vision_all = None
    vf = None
    roi_idx = np.flatnonzero(has_roi)
    if roi_idx.size:
        fit_idx = np.flatnonzero(has_roi & train)
        vf = VisionFeatures.from_config(config.samples, random_state=c.random_state)
        vf.fit(RoiCrops.from_samples(stream.samples, fit_idx if fit_idx.size else roi_idx))
        X_vision_all = vf.transform(RoiCrops.from_samples(stream.samples, roi_idx))
    Xv_train = yv_train = None
    if X_vision_all is not None:
        pos = np.searchsorted(roi_idx, np.flatnonzero(has_roi & train))
        Xv_train, yv_train = X_vision_all[pos], y[has_roi & train]
    models.fit(X_laser[train], y[train], Xv_train, yv_train, config.classifier, vision_features=vf)
    return models, X_vision_all


def classify_samples(samples: pd.DataFrame, X_laser: np.ndarray, X_vision_roi: np.ndarray | None,
                     models: SupervisedModels) -> pd.DataFrame:
    """Step 4: p_laser_*, p_vision_* (NaN without ROI), fused p_*, label per sample."""
    n = len(samples)
    p_laser = models.predict_laser(X_laser) if n else None
    p_vision_full = None
    if models.vision_ is not None and X_vision_roi is not None:
        p_vision_full = np.full((n, len(LABELS)), np.nan)
        p_vision_full[samples["has_roi"].to_numpy()] = models.predict_vision(X_vision_roi)
    fused = models.fuse(p_laser, p_vision_full, n)
    out = samples.copy()
    for j, c in enumerate(LABELS):
        out[f"p_laser_{c}"] = p_laser[:, j] if p_laser is not None else np.nan
        out[f"p_vision_{c}"] = p_vision_full[:, j] if p_vision_full is not None else np.nan
    for j, col in enumerate(P_COLUMNS):
        out[col] = fused[:, j]
    out["label"] = np.array(LABELS, dtype=object)[np.argmax(fused, axis=1)] if n else np.array([], dtype=object)
    return out


def write_run_tables(folder: Path, tracks: pd.DataFrame, observations: pd.DataFrame, samples: pd.DataFrame,
                     config: TrackstampConfig, profile: DesignProfile, models: SupervisedModels | None) -> None:
    """Contract 3's tables, the resolved config, the profile used and the models, into ``folder``."""
    write_table(tracks, folder / "tracks.parquet")
    write_table(observations, folder / "observations.parquet")
    write_table(samples, folder / "samples.parquet")
    (folder / "config.yaml").write_text(config.to_yaml())
    profile.to_json(folder / "profile.json")
    if models is not None:
        models.save(folder / "model")


def run_log(log_path: Path | str, out_dir: Path | str, *, config: TrackstampConfig, profile: DesignProfile,
            groundtruth: Path | str | None = None, model_dir: Path | str | None = None,
            use_camera: bool = True, progress: Callable[[float], None] | None = None,
            reporter: Callable[[Path, RunSummary], None] | None = None,
            evaluator: Callable[[Path, pd.DataFrame, TrackstampConfig], dict] | None = None,
            overwrite: bool = False) -> RunSummary:
    """The whole pipeline on one log (see the module docstring)."""
    log_path, out_dir = Path(log_path), Path(out_dir)
    check_output_dir(out_dir, overwrite=overwrite)
    gt = read_groundtruth(groundtruth) if groundtruth is not None else None
    loaded = SupervisedModels.load(Path(model_dir)) if model_dir is not None else None
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    stream = stream_log(log_path, config, profile.transition_array(), use_camera=use_camera, progress=progress)
    timings["front_end_s"] = time.perf_counter() - t0

    t = time.perf_counter()
    tracks = stream.collector.summary_frame()
    features = stream.collector.feature_frame()
    ul = unsupervised_track_labels(features, profile, config)
    timings["unsupervised_labels_s"] = time.perf_counter() - t

    t = time.perf_counter()
    samples, X_laser = sample_table(stream, tracks)
    if loaded is None:
        models, X_vision = train_models(samples, X_laser, stream, ul, profile, config)
    else:
        models = loaded
        X_vision = None
        roi_idx = np.flatnonzero(samples["has_roi"].to_numpy())
        if models.vision_features_ is not None and roi_idx.size:
            from trackstamp.features.vision import RoiCrops

            X_vision = models.vision_features_.transform(RoiCrops.from_samples(stream.samples, roi_idx))
    timings["train_s"] = time.perf_counter() - t

    t = time.perf_counter()
    samples = classify_samples(samples, X_laser, X_vision, models)
    for j, name in enumerate(LASER_FEATURES):
        samples[name] = X_laser[:, j]
    tracks, obs, samples = finish_tables(stream, tracks, features, ul, samples, models.prior_)
    timings["classify_s"] = time.perf_counter() - t

    summary = RunSummary(
        out_dir=out_dir, n_frames=stream.n_frames, n_tracks=len(tracks), n_persistent=int(tracks["persistent"].sum()),
        n_samples=len(samples), n_samples_with_roi=int(samples["has_roi"].sum()) if len(samples) else 0,
        label_counts={c: int((tracks["label"] == c).sum()) for c in LABELS}, timings_s=timings,
        notes=list(models.notes_) + [f"pose source: {stream.pose_source}"],
        stamp_examples=list(stream.collector.examples),
    )
    with atomic_dir(out_dir, replace=overwrite) as tmp:
        write_run_tables(tmp, tracks, obs, samples, config, profile, models)
        summary.timings_s["total_s"] = time.perf_counter() - t0
        write_json({"timings_s": summary.timings_s, "notes": summary.notes,
                    "n_frames": summary.n_frames, "n_images": stream.n_images,
                    "base_T_laser_2d": list(stream.base_T_laser_2d), "laser_fov_deg": stream.laser_fov_deg},
                   tmp / "run.json")
        if gt is not None and evaluator is not None:
            summary.metrics = evaluator(tmp, gt, config)
            write_json(summary.metrics, tmp / "metrics.json")
        if reporter is not None:
            reporter(tmp, summary)
    return summary
