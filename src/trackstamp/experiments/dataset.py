"""The held-out evaluation set of the experiments: simulated logs, streamed once, cached.

Every experiment (Fig. 6, Tables 2–8, Fig. 8) reads one ``EvalDataset``:

- logs of the ``campus`` scenario with seeds that are not design seeds (the design profile
  comes from the ``design`` preset only), simulated with ``trackstamp.sim.simulate_log``;
- each log streamed once through the front end (``pipeline.run.stream_log``);
- per sample: the log, the track (``track_uid`` = log index × 1 000 000 + track id, unique
  across logs), persistent flag, whether it has a camera ROI, its true label (the Contract 2
  rule: ``evaluation.truth.observation_truth`` at the sample's scan and track), its track's
  true label and moving flag (``track_truth``), the 11 laser features, and the 940 vision
  features of its ROI, clean and corrupted (Fig. 8);
- per track: persistent flag, true label, purity, moving flag, and the 9 stamp features
  (NaN without a stamp).

Vision features: ``VisionFeatures`` is fitted **once on all clean ROIs of the set**. Its only
learned part is the SIFT bag-of-words vocabulary (k-means on descriptors), which uses no
labels; a per-fold vocabulary would mean re-extracting every ROI five times for a label-free
quantity, and the paper, too, extracts its 940 features once per ROI before the
cross-validation. The corrupted features (Fig. 8) are extracted with the same vocabulary from
every ROI corrupted once (``corruption.corrupt_rois``); each corruption level then mixes clean
and corrupted rows.

The cache is ``samples.parquet``, ``tracks.parquet``, ``arrays.npz`` and ``dataset.json`` in
the work folder; ``build_dataset`` reuses it when the recorded settings match.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.config import TrackstampConfig
from trackstamp.records import LABELS

log = logging.getLogger(__name__)

UID_BASE = 1_000_000
CORRUPTION_SEED = 8_000
CACHE_VERSION = 1


@dataclass(frozen=True)
class DatasetSpec:
    """Which logs make the set. Seeds must not be design seeds (scenario ``design``)."""

    seeds: tuple[int, ...] = (3001, 3002)
    duration_s: float = 600.0
    scenario: str = "campus"
    camera_width_px: int = 640
    camera_height_px: int = 512
    corrupt: bool = True
    camera: bool = True

    def as_dict(self) -> dict:
        return {"seeds": list(self.seeds), "duration_s": float(self.duration_s), "scenario": self.scenario,
                "camera_width_px": int(self.camera_width_px), "camera_height_px": int(self.camera_height_px),
                "corrupt": bool(self.corrupt), "camera": bool(self.camera), "version": CACHE_VERSION}


@dataclass
class EvalDataset:
    """Per-sample arrays (rows aligned) and the per-track table; see the module docstring.

    ``samples`` columns: log, t_s, track_id, track_uid, persistent, has_stamp, has_roi,
    gt_label (None: the segment is on no labelled object), track_gt_label, track_gt_moving.
    ``X_laser`` (n, 11); ``X_vision`` / ``X_vision_corrupt`` (n, 940) float32, NaN rows
    without ROI (``X_vision_corrupt`` None when not built). ``tracks`` columns: track_uid,
    log, track_id, n_scans, persistent, has_stamp, gt_label, gt_purity, gt_moving and the 9
    stamp features.
    """

    samples: pd.DataFrame
    X_laser: np.ndarray
    X_vision: np.ndarray
    X_vision_corrupt: np.ndarray | None
    tracks: pd.DataFrame
    info: dict = field(default_factory=dict)

    @property
    def stamp_features(self) -> pd.DataFrame:
        """(persistent tracks with a stamp, 9) indexed by track_uid."""
        from trackstamp.stamps.features import FEATURE_NAMES

        t = self.tracks[self.tracks["has_stamp"]]
        return t.set_index("track_uid")[list(FEATURE_NAMES)]

    # -- cache ---------------------------------------------------------------------------
    def save(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.samples.to_parquet(folder / "samples.parquet", index=False)
        self.tracks.to_parquet(folder / "tracks.parquet", index=False)
        arrays = {"X_laser": self.X_laser, "X_vision": self.X_vision.astype(np.float32)}
        if self.X_vision_corrupt is not None:
            arrays["X_vision_corrupt"] = self.X_vision_corrupt.astype(np.float32)
        np.savez(folder / "arrays.npz", **arrays)
        (folder / "dataset.json").write_text(json.dumps(self.info, indent=2, default=float))

    @classmethod
    def load(cls, folder: Path) -> EvalDataset:
        info = json.loads((folder / "dataset.json").read_text())
        with np.load(folder / "arrays.npz", allow_pickle=False) as z:
            X_laser = z["X_laser"]
            X_vision = z["X_vision"]
            X_corrupt = z["X_vision_corrupt"] if "X_vision_corrupt" in z.files else None
        samples = pd.read_parquet(folder / "samples.parquet")
        tracks = pd.read_parquet(folder / "tracks.parquet")
        for df, col in ((samples, "gt_label"), (samples, "track_gt_label"), (tracks, "gt_label")):
            df[col] = df[col].astype(object).where(df[col].notna(), None)
        return cls(samples, X_laser, X_vision, X_corrupt, tracks, info)


@dataclass
class LogPart:
    """What one log contributes (before the vision features)."""

    samples: pd.DataFrame
    X_laser: np.ndarray
    rois: list[np.ndarray]
    tracks: pd.DataFrame
    info: dict
    stamp_examples: list = field(default_factory=list)


def assemble_log(log_index: int, stream, groundtruth: pd.DataFrame) -> LogPart:
    """One streamed log (a ``pipeline.run.StreamResult``) and its ground truth → a LogPart."""
    from trackstamp.evaluation.truth import observation_truth, track_truth
    from trackstamp.pipeline.run import sample_table
    from trackstamp.stamps.features import FEATURE_NAMES

    summary = stream.collector.summary_frame()
    feats = stream.collector.feature_frame()
    samples, X_laser = sample_table(stream, summary)
    obs = stream.observations
    obs_truth = observation_truth(obs, groundtruth)
    ttruth = track_truth(obs, obs_truth).set_index("track_id")
    key = pd.DataFrame({"t_s": obs["t_s"].to_numpy(), "track_id": obs["track_id"].to_numpy(),
                        "gt_label": obs_truth["gt_label"].to_numpy(dtype=object)})
    key = key.drop_duplicates(["t_s", "track_id"])
    s = samples[["t_s", "track_id", "persistent", "has_roi"]].merge(key, on=["t_s", "track_id"], how="left")
    s["gt_label"] = s["gt_label"].astype(object).where(s["gt_label"].notna(), None)
    tids = s["track_id"].to_numpy()
    s.insert(0, "log", np.int64(log_index))
    s.insert(3, "track_uid", (log_index * UID_BASE + tids).astype(np.int64))
    s["has_stamp"] = np.isin(tids, feats.index.to_numpy())
    tl = ttruth["gt_label"].reindex(tids).to_numpy(dtype=object)
    s["track_gt_label"] = pd.Series(tl, dtype=object).where(pd.notna(tl), None).to_numpy()
    s["track_gt_moving"] = ttruth["gt_moving"].reindex(tids).fillna(False).to_numpy(dtype=bool)
    idx = np.flatnonzero(s["has_roi"].to_numpy())
    rois = stream.samples.rois(idx)

    tr = summary[["track_id", "n_scans", "persistent"]].copy()
    tr.insert(0, "log", np.int64(log_index))
    tr.insert(0, "track_uid", (log_index * UID_BASE + tr["track_id"].to_numpy()).astype(np.int64))
    tt = ttruth.reindex(tr["track_id"].to_numpy())
    tr["has_stamp"] = tr["track_id"].isin(feats.index).to_numpy()
    glab = tt["gt_label"].to_numpy(dtype=object)
    tr["gt_label"] = pd.Series(glab, dtype=object).where(pd.notna(glab), None).to_numpy()
    tr["gt_purity"] = tt["gt_purity"].to_numpy(dtype=np.float64)
    tr["gt_moving"] = tt["gt_moving"].fillna(False).to_numpy(dtype=bool)
    f = feats.reindex(tr["track_id"].to_numpy())
    for name in FEATURE_NAMES:
        tr[name] = f[name].to_numpy(dtype=np.float64)
    info = {"n_frames": int(stream.n_frames), "n_images": int(stream.n_images), "n_tracks": int(len(tr)),
            "n_persistent": int(tr["persistent"].sum()), "n_stamps": int(tr["has_stamp"].sum()),
            "n_samples": int(len(s)), "n_samples_roi": int(len(idx))}
    return LogPart(s, X_laser, rois, tr, info, list(stream.collector.examples))


def _simulate_and_stream(log_index: int, seed: int, spec: DatasetSpec, work: Path, config: TrackstampConfig,
                         profile) -> LogPart:
    """Worker: simulate one log (unless cached on disk), stream it, assemble its part."""
    import cv2
    from threadpoolctl import threadpool_limits

    from trackstamp.io.groundtruth import read_groundtruth
    from trackstamp.pipeline.run import stream_log
    from trackstamp.sim import simulate_log

    cv2.setNumThreads(1)
    with threadpool_limits(1):
        log_dir = work / "logs" / f"{spec.scenario}_{seed}_{int(spec.duration_s)}s{'' if spec.camera else '_nocam'}"
        timings = {}
        t0 = time.perf_counter()
        if not (log_dir / "groundtruth.parquet").is_file():
            sim_cfg = config.sim.model_copy(update={"camera_width_px": spec.camera_width_px,
                                                    "camera_height_px": spec.camera_height_px})
            simulate_log(log_dir, scenario=spec.scenario, duration_s=spec.duration_s, seed=seed, config=sim_cfg,
                         camera=spec.camera)
        timings["simulate_s"] = time.perf_counter() - t0
        t = time.perf_counter()
        stream = stream_log(log_dir, config, profile.transition_array())
        timings["stream_s"] = time.perf_counter() - t
        part = assemble_log(log_index, stream, read_groundtruth(log_dir / "groundtruth.parquet"))
        part.info.update(timings, seed=int(seed), log=str(log_dir))
        return part


def build_dataset(work_dir: Path, spec: DatasetSpec, *, config: TrackstampConfig, profile,
                  n_jobs: int = 2, progress: Callable[[str], None] | None = None,
                  reuse: bool = True) -> tuple[EvalDataset, list]:
    """Simulate, stream and assemble the evaluation set (or load it from ``work_dir/dataset``).

    Returns the dataset and the stamp examples of the logs as (track_uid, TrackSummary,
    StampResult) (empty when loaded from cache: the pictures made from them then exist).
    """
    from joblib import Parallel, delayed

    folder = Path(work_dir) / "dataset"
    if reuse and (folder / "dataset.json").is_file():
        try:
            ds = EvalDataset.load(folder)
            if ds.info.get("spec") == spec.as_dict():
                log.info("evaluation set loaded from %s", folder)
                return ds, []
        except (OSError, ValueError, KeyError) as e:
            log.warning("cached evaluation set unreadable (%s): rebuilding", e)
    if progress:
        progress(f"simulating and streaming {len(spec.seeds)} logs of {spec.duration_s:.0f} s")
    t0 = time.perf_counter()
    parts: Sequence[LogPart] = Parallel(n_jobs=min(n_jobs, len(spec.seeds)))(
        delayed(_simulate_and_stream)(i, seed, spec, Path(work_dir), config, profile)
        for i, seed in enumerate(spec.seeds))
    t_logs = time.perf_counter() - t0
    if progress:
        progress("vision features")
    ds = combine_parts(parts, config, corrupt=spec.corrupt)
    ds.info.update(spec=spec.as_dict(), logs_wall_s=t_logs)
    ds.save(folder)
    examples = [(i * UID_BASE + int(summ.track_id), summ, res) for i, p in enumerate(parts)
                for summ, res in p.stamp_examples]
    return ds, examples


def combine_parts(parts: Sequence[LogPart], config: TrackstampConfig, *, corrupt: bool = True) -> EvalDataset:
    """Stack the logs' parts and add the vision features (see the module docstring)."""
    from trackstamp.experiments.corruption import corrupt_rois
    from trackstamp.features.vision import VisionFeatures

    samples = pd.concat([p.samples for p in parts], ignore_index=True)
    tracks = pd.concat([p.tracks for p in parts], ignore_index=True)
    X_laser = np.vstack([p.X_laser for p in parts]) if parts else np.zeros((0, 11))
    rois = [r for p in parts for r in p.rois]
    has_roi = samples["has_roi"].to_numpy(dtype=bool)
    vf = VisionFeatures.from_config(config.samples, random_state=config.classifier.random_state)
    n_vis = vf.n_features_out
    X_vision = np.full((len(samples), n_vis), np.nan, dtype=np.float32)
    X_corrupt = np.full((len(samples), n_vis), np.nan, dtype=np.float32) if corrupt else None
    timings: dict[str, float] = {}
    if rois:
        t = time.perf_counter()
        vf.fit(rois)
        timings["vision_fit_s"] = time.perf_counter() - t
        t = time.perf_counter()
        X_vision[has_roi] = vf.transform(rois)
        timings["vision_transform_s"] = time.perf_counter() - t
        timings["vision_per_roi_s"] = timings["vision_transform_s"] / len(rois)
        if corrupt:
            t = time.perf_counter()
            X_corrupt[has_roi] = vf.transform(corrupt_rois(rois, CORRUPTION_SEED))
            timings["vision_corrupt_s"] = time.perf_counter() - t
    info = {"logs": [p.info for p in parts], "timings_s": timings, "n_samples": int(len(samples)),
            "n_samples_roi": int(has_roi.sum()), "n_tracks": int(len(tracks)),
            "n_persistent": int(tracks["persistent"].sum()), "n_stamps": int(tracks["has_stamp"].sum()),
            "class_counts_samples": {c: int((samples["gt_label"] == c).sum()) for c in LABELS}}
    return EvalDataset(samples, X_laser, X_vision, X_corrupt, tracks, info)
