"""The held-out evaluation set of the experiments: simulated logs, streamed once, cached.

Every experiment (Fig. 6, Tables 2–8, Fig. 8) reads one ``EvalDataset``:

- logs of the ``campus`` scenario with seeds that are not design seeds (the design profile
  comes from the ``design`` preset only), simulated with ``trackstamp.sim.simulate_log``;
- each log streamed once through the front end (``pipeline.run.stream_log``);
- per sample: the log, the track (``track_uid`` = log index × 1 000 000 + track id, unique
  across logs), persistent flag, whether it has a camera ROI, its true label (the Contract 2
  rule: ``evaluation.truth.observation_truth`` at the sample's scan and track), its track's
  true label and moving flag (``track_truth``), the laser features (``features.laser.FEATURE_NAMES``), and the 943 vision
  features of its ROI (``features.vision``: 940 of the crop, 3 of its box's size), clean and corrupted (Fig. 8; the
  corruption changes the crop, not its box);
- per track: persistent flag, true label, purity, moving flag, the 9 stamp features and the 2 motion extents
  (NaN without a stamp).

Vision features: ``VisionFeatures`` is fitted **once on all clean ROIs of the set**. Its only
learned part is the SIFT bag-of-words vocabulary (k-means on descriptors), which uses no
labels; a per-fold vocabulary would mean re-extracting every ROI five times for a label-free
quantity, and the paper, too, extracts its 940 features once per ROI before the
cross-validation. The corrupted features (Fig. 8) are extracted with the same vocabulary from
every ROI corrupted once, at camera resolution before the pipeline's resize and JPEG storage
(``corruption.corrupt_native_roi``: a second pass over the log's images, decoding only the
frames that have an ROI); each corruption level then mixes clean and corrupted rows.

The camera frames between the samples (``DatasetSpec.fig8_every_frame``, on by default; ``EvalDataset.extra``):
the stream samples a track at most every ``samples.min_interval_s`` (0.5 s) while the camera runs at 5 Hz, so it
drops about 3 of every 5 ROIs of a track. Fig. 8's retraining learns from those too (``experiments.cv``): the log
is streamed once with every camera frame sampled and split by the sampling rule (``sampled_rows``) into the
samples (the rows every table and test set uses, as a stream at ``min_interval_s`` gives them: same rows, ROIs,
vision features and corrupted features bit for bit, the vocabulary fitted on their ROIs only and their noise drawn
as before; the laser features agree within 1e-9, not bit for bit: one feature's sums run in another order
with the sampling, which moved Table 2's laser LD on campus 3201/3202 from 95.20/95.09 to 95.10/95.10 TL/UL, every
other figure of the fast CV unchanged) and the extra ROI rows, whose noise comes from a seed of their own. Campus 3201/3202 | 3401/3402:
11,082 | 10,440 samples (5,376 | 5,223 with an ROI), 8,719 | 8,526 extra ROIs (5,540 | 5,855 on persistent tracks).

The cache is ``samples.parquet``, ``tracks.parquet``, ``arrays.npz`` and ``dataset.json`` in
the work folder; ``build_dataset`` reuses it when the recorded key matches: the spec, the
configuration sections the stream reads (``STREAM_SECTIONS``; a classifier or clustering option
keeps the set), the profile's HMM transition matrix and a hash of the package's source outside
``experiments`` and ``learning`` (``stream_key``), so a changed front end or simulator is never read from a stale
cache. The simulated logs are kept too (``logs/``), each with the hash of the simulator's
source and settings beside it (``<log>.key``); a log is re-simulated only when that changes.

Cost: simulating and streaming the logs is most of ``reproduce``'s time; the logs of a set run in
parallel (``n_jobs`` processes, BLAS and OpenCV limited to one thread each, the simulator's
camera rendered in-process so two logs do not start four render processes on two cores).
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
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
CACHE_VERSION = 11  # 3: tracks carry the motion extents; 4: and the median range; 5: vision low-pass block;
# 6: tracks carry their majority ground-truth object (gt_object_id); 7: vision box_size block (943 columns);
# 8: tracks carry the viewing-quality features (stamps.features.VIEW_FEATURE_NAMES); 9: and occluded_frac;
# 10: the laser features gain occluded_frac (17 columns) and max_speed is the held max; 11: the extra camera
# frames of Fig. 8's retraining (EvalDataset.extra)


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
    fig8_every_frame: bool = True
    """Keep the camera frames between the samples (``EvalDataset.extra``) for Fig. 8's retraining."""

    def as_dict(self) -> dict:
        return {"seeds": list(self.seeds), "duration_s": float(self.duration_s), "scenario": self.scenario,
                "camera_width_px": int(self.camera_width_px), "camera_height_px": int(self.camera_height_px),
                "corrupt": bool(self.corrupt), "camera": bool(self.camera),
                "fig8_every_frame": bool(self.fig8_every_frame), "version": CACHE_VERSION}


EXTRA_COLUMNS: tuple[str, ...] = ("log", "t_s", "track_id", "track_uid", "has_stamp", "gt_label")


@dataclass
class ExtraRois:
    """The ROIs of the camera frames between a set's samples (module docstring), one row each:
    ``samples`` columns ``EXTRA_COLUMNS`` (as ``EvalDataset.samples``'), ``X_vision`` / ``X_vision_corrupt``
    (m, 943) float32 (the latter None when the set has no corrupted features)."""

    samples: pd.DataFrame
    X_vision: np.ndarray
    X_vision_corrupt: np.ndarray | None


@dataclass
class EvalDataset:
    """Per-sample arrays (rows aligned) and the per-track table; see the module docstring.

    ``samples`` columns: log, t_s, track_id, track_uid, persistent, has_roi, gt_label (None:
    the segment is on no labelled object), has_stamp, track_gt_label, track_gt_moving,
    roi_w_px, roi_h_px (the ROI box in the full image, before the resize; 0 without ROI).
    ``X_laser`` (n, ``features.laser.N_FEATURES``); ``X_vision`` / ``X_vision_corrupt`` (n, 943) float32, NaN rows
    without ROI (``X_vision_corrupt`` None when not built). ``tracks`` columns: track_uid,
    log, track_id, n_scans, persistent, has_stamp, gt_label, gt_purity, gt_moving, gt_object_id (the
    track's majority ground-truth object as a string, None: on no object; several tracks of one
    object share it, ``cv.fold_groups``), the 9 stamp features, the 2 motion extents and the
    median range (``ALL_FEATURE_NAMES``).
    """

    samples: pd.DataFrame
    X_laser: np.ndarray
    X_vision: np.ndarray
    X_vision_corrupt: np.ndarray | None
    tracks: pd.DataFrame
    info: dict = field(default_factory=dict)
    extra: ExtraRois | None = None
    """The ROIs between the samples, for Fig. 8's retraining (None: not kept)."""

    @property
    def stamp_features(self) -> pd.DataFrame:
        """(persistent tracks with a stamp, 15: the paper's 9, the 2 motion extents, the median range, the 3
        viewing-quality features; 12 in sets cached before version 8) by track_uid."""
        from trackstamp.stamps.features import ALL_FEATURE_NAMES, VIEW_FEATURE_NAMES

        t = self.tracks[self.tracks["has_stamp"]]
        return t.set_index("track_uid")[[n for n in ALL_FEATURE_NAMES + VIEW_FEATURE_NAMES if n in t.columns]]

    # -- cache ---------------------------------------------------------------------------
    def save(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.samples.to_parquet(folder / "samples.parquet", index=False)
        self.tracks.to_parquet(folder / "tracks.parquet", index=False)
        arrays = {"X_laser": self.X_laser, "X_vision": self.X_vision.astype(np.float32)}
        if self.X_vision_corrupt is not None:
            arrays["X_vision_corrupt"] = self.X_vision_corrupt.astype(np.float32)
        if self.extra is not None:
            self.extra.samples.to_parquet(folder / "extra.parquet", index=False)
            arrays["extra_X_vision"] = self.extra.X_vision.astype(np.float32)
            if self.extra.X_vision_corrupt is not None:
                arrays["extra_X_vision_corrupt"] = self.extra.X_vision_corrupt.astype(np.float32)
        np.savez(folder / "arrays.npz", **arrays)
        (folder / "dataset.json").write_text(json.dumps(self.info, indent=2, default=float))

    @classmethod
    def load(cls, folder: Path) -> EvalDataset:
        info = json.loads((folder / "dataset.json").read_text())
        with np.load(folder / "arrays.npz", allow_pickle=False) as z:
            X_laser = z["X_laser"]
            X_vision = z["X_vision"]
            X_corrupt = z["X_vision_corrupt"] if "X_vision_corrupt" in z.files else None
            extra = None
            if "extra_X_vision" in z.files and (folder / "extra.parquet").is_file():
                es = pd.read_parquet(folder / "extra.parquet")
                es["gt_label"] = es["gt_label"].astype(object).where(es["gt_label"].notna(), None)
                extra = ExtraRois(es, z["extra_X_vision"], z["extra_X_vision_corrupt"]
                                  if "extra_X_vision_corrupt" in z.files else None)
        samples = pd.read_parquet(folder / "samples.parquet")
        tracks = pd.read_parquet(folder / "tracks.parquet")
        for df, col in ((samples, "gt_label"), (samples, "track_gt_label"), (tracks, "gt_label"),
                        (tracks, "gt_object_id")):
            if col in df:  # gt_object_id: not in sets cached before version 6
                df[col] = df[col].astype(object).where(df[col].notna(), None)
        return cls(samples, X_laser, X_vision, X_corrupt, tracks, info, extra)


@dataclass
class LogPart:
    """What one log contributes (before the vision features)."""

    samples: pd.DataFrame
    X_laser: np.ndarray
    rois: list[np.ndarray]
    tracks: pd.DataFrame
    info: dict
    stamp_examples: list = field(default_factory=list)
    roi_t_s: np.ndarray | None = None
    """(n_roi,) the stamps of the ROIs (``rois`` order)."""
    roi_boxes: np.ndarray | None = None
    """(n_roi, 4) their boxes in the camera image, x0, y0, x1, y1 in pixels."""
    rois_corrupt: list[np.ndarray] | None = None
    """The same ROIs corrupted at camera resolution (``native_corrupted_rois``), or None."""
    extra_samples: pd.DataFrame | None = None
    """The ROI rows between the samples (``EXTRA_COLUMNS``), or None (``split_every_frame``)."""
    extra_rois: list[np.ndarray] | None = None
    extra_boxes: np.ndarray | None = None
    extra_rois_corrupt: list[np.ndarray] | None = None


def sampled_rows(track_uid: np.ndarray, t_s: np.ndarray, min_interval_s: float, eps_s: float = 1e-6) -> np.ndarray:
    """(n,) bool: the rows a stream sampling each track at most every ``min_interval_s`` keeps, from the rows
    of one sampling every camera frame: per track, the first row, then the first at least
    ``min_interval_s − eps_s`` after the last kept one (``pipeline.frontend``'s rule, same ε)."""
    track_uid, t_s = np.asarray(track_uid), np.asarray(t_s, dtype=np.float64)
    keep = np.zeros(len(t_s), dtype=bool)
    order = np.lexsort((t_s, track_uid))
    u, t = track_uid[order], t_s[order]
    starts = np.flatnonzero(np.r_[True, u[1:] != u[:-1]])
    ends = np.r_[starts[1:], len(u)]
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):  # one step per kept row (a greedy rule)
        i = a
        while i < b:
            keep[order[i]] = True
            i = max(i + 1, a + int(np.searchsorted(t[a:b], t[i] + min_interval_s - eps_s, side="left")))
    return keep


def split_every_frame(part: LogPart, min_interval_s: float) -> LogPart:
    """A part streamed with every camera frame sampled → the part the sampling rule keeps
    (``sampled_rows``), with the other rows' ROIs as ``extra_*``."""
    s = part.samples
    keep = sampled_rows(s["track_uid"].to_numpy(), s["t_s"].to_numpy(), min_interval_s)
    roi = s["has_roi"].to_numpy(dtype=bool)
    k_roi = keep[roi]  # over the part's ROIs, which are in row order
    rois = part.rois
    extra = s[~keep & roi]
    out = LogPart(s[keep].reset_index(drop=True), part.X_laser[keep], [r for r, k in zip(rois, k_roi, strict=True) if k],
                  part.tracks, dict(part.info), part.stamp_examples,
                  roi_t_s=part.roi_t_s[k_roi], roi_boxes=part.roi_boxes[k_roi],
                  extra_samples=extra[list(EXTRA_COLUMNS)].reset_index(drop=True),
                  extra_rois=[r for r, k in zip(rois, k_roi, strict=True) if not k], extra_boxes=part.roi_boxes[~k_roi])
    out.info.update(n_samples=int(keep.sum()), n_samples_roi=int(k_roi.sum()), n_extra_rois=int((~k_roi).sum()))
    return out


def native_corrupted_rois(log_dir: Path, t_s: np.ndarray, boxes: np.ndarray, config: TrackstampConfig,
                          seed: int) -> list[np.ndarray]:
    """The ROIs (``t_s`` (n,) sample stamps = scan stamps, ``boxes`` (n, 4) x0, y0, x1, y1 in
    pixels, in stream order) cut again from the log's camera images with the noise of Fig. 8
    added at camera resolution (``corrupt_native_roi``); reproducible from ``seed``."""
    from trackstamp.experiments.corruption import corrupt_native_roi
    from trackstamp.io.rosbag import open_log

    t_s = np.asarray(t_s, dtype=np.float64)
    boxes = np.asarray(boxes, dtype=np.int64).reshape(-1, 4)
    want: dict[float, list[int]] = {}
    for i, t in enumerate(t_s.tolist()):
        want.setdefault(t, []).append(i)
    out: list[np.ndarray | None] = [None] * len(t_s)
    rng = np.random.default_rng(seed)
    size = config.samples.roi_size_px
    with open_log(log_dir, config.reader) as lg:
        for frame in lg.frames():
            rows = want.get(frame.scan.stamp_s)
            if rows is None or frame.image is None:
                continue
            img = frame.image.decode()
            for i in rows:
                out[i] = corrupt_native_roi(img, tuple(boxes[i]), size, rng)
    missing = [i for i, r in enumerate(out) if r is None]
    if missing:
        raise RuntimeError(f"{len(missing)} ROIs not found again in {log_dir} (first at t = {t_s[missing[0]]})")
    return out


def assemble_log(log_index: int, stream, groundtruth: pd.DataFrame) -> LogPart:
    """One streamed log (a ``pipeline.run.StreamResult``) and its ground truth → a LogPart."""
    from trackstamp.evaluation.truth import observation_truth, track_truth
    from trackstamp.pipeline.run import sample_table
    from trackstamp.stamps.features import ALL_FEATURE_NAMES, VIEW_FEATURE_NAMES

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
    if len(s) != len(samples):
        raise RuntimeError("sample rows duplicated by the truth merge")
    s["gt_label"] = s["gt_label"].astype(object).where(s["gt_label"].notna(), None)
    tids = s["track_id"].to_numpy()
    s.insert(0, "log", np.int64(log_index))
    s.insert(3, "track_uid", (log_index * UID_BASE + tids).astype(np.int64))
    s["has_stamp"] = np.isin(tids, feats.index.to_numpy())
    tl = ttruth["gt_label"].reindex(tids).to_numpy(dtype=object)
    s["track_gt_label"] = pd.Series(tl, dtype=object).where(pd.notna(tl), None).to_numpy()
    s["track_gt_moving"] = ttruth["gt_moving"].reindex(tids).fillna(False).to_numpy(dtype=bool)
    roi = s["has_roi"].to_numpy(dtype=bool)
    s["roi_w_px"] = np.where(roi, samples["roi_x1"].to_numpy() - samples["roi_x0"].to_numpy(), 0).astype(np.int64)
    s["roi_h_px"] = np.where(roi, samples["roi_y1"].to_numpy() - samples["roi_y0"].to_numpy(), 0).astype(np.int64)
    idx = np.flatnonzero(s["has_roi"].to_numpy())
    rois = stream.samples.rois(idx)
    boxes = samples[["roi_x0", "roi_y0", "roi_x1", "roi_y1"]].to_numpy()[idx]

    tr = summary[["track_id", "n_scans", "persistent"]].copy()
    tr.insert(0, "log", np.int64(log_index))
    tr.insert(0, "track_uid", (log_index * UID_BASE + tr["track_id"].to_numpy()).astype(np.int64))
    tt = ttruth.reindex(tr["track_id"].to_numpy())
    tr["has_stamp"] = tr["track_id"].isin(feats.index).to_numpy()
    glab = tt["gt_label"].to_numpy(dtype=object)
    tr["gt_label"] = pd.Series(glab, dtype=object).where(pd.notna(glab), None).to_numpy()
    tr["gt_purity"] = tt["gt_purity"].to_numpy(dtype=np.float64)
    tr["gt_moving"] = tt["gt_moving"].fillna(False).to_numpy(dtype=bool)
    oid = tt["gt_object_id"].to_numpy(dtype=object)
    tr["gt_object_id"] = pd.Series([None if o is None or (isinstance(o, float) and np.isnan(o)) else str(o)
                                    for o in oid], dtype=object).to_numpy()
    f = feats.reindex(tr["track_id"].to_numpy())
    for name in ALL_FEATURE_NAMES + VIEW_FEATURE_NAMES:
        tr[name] = f[name].to_numpy(dtype=np.float64)
    info = {"n_frames": int(stream.n_frames), "n_images": int(stream.n_images), "n_tracks": int(len(tr)),
            "n_persistent": int(tr["persistent"].sum()), "n_stamps": int(tr["has_stamp"].sum()),
            "n_samples": int(len(s)), "n_samples_roi": int(len(idx))}
    return LogPart(s, X_laser, rois, tr, info, list(stream.collector.examples), roi_t_s=s["t_s"].to_numpy()[idx],
                   roi_boxes=boxes)


def source_hash(*subpackages: str, exclude: tuple[str, ...] = ()) -> str:
    """sha256 of the package's ``.py`` files under ``subpackages`` (all when none), minus
    ``exclude`` (relative folder names): the code a cached result was made with."""
    import trackstamp

    root = Path(trackstamp.__file__).resolve().parent
    files = sorted(f for sub in (subpackages or ("",)) for f in (root / sub).rglob("*.py")
                   if not any(f.relative_to(root).parts[0] == e for e in exclude))
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


#: the configuration sections that making the set reads (the stream, the simulator, the vision
#: vocabulary's seed); clustering, the classifiers, online and evaluation work on the cached set
STREAM_SECTIONS = ("reader", "sim", "motion", "segmentation", "egomotion", "tracker", "persistency", "stamp",
                   "samples")


def stream_key(spec: DatasetSpec, config: TrackstampConfig, profile) -> str:
    """What the evaluation set depends on: spec, the stream's configuration sections, HMM A and the code."""
    h = hashlib.sha256(json.dumps(spec.as_dict(), sort_keys=True).encode())
    h.update(config.model_dump_json(include=set(STREAM_SECTIONS)).encode())
    h.update(json.dumps({"vision_random_state": int(config.classifier.random_state)}).encode())
    h.update(np.asarray(profile.transition_array(), dtype=np.float64).tobytes())
    # learning/ works on the streamed set (the stream reads only the profile's A, hashed above)
    h.update(source_hash(exclude=("experiments", "bench", "cli.py", "learning")).encode())
    for f in ("dataset.py", "corruption.py"):  # the experiments' code that makes the set
        h.update((Path(__file__).resolve().parent / f).read_bytes())
    return h.hexdigest()


def simulated_log(work: Path, *, scenario: str, seed: int, duration_s: float, sim_cfg, camera: bool = True,
                  name: str | None = None) -> Path:
    """The log folder ``work/logs/<name>``, simulated unless it exists with the same simulator
    source and settings (``<name>.key`` beside it); a stale log is replaced."""
    from trackstamp.sim import simulate_log

    name = name or f"{scenario}_{seed}_{int(duration_s)}s{'' if camera else '_nocam'}"
    log_dir = Path(work) / "logs" / name
    key_file = log_dir.with_name(name + ".key")
    # rendering workers do not change the bytes written (the simulator's contract)
    key = hashlib.sha256(json.dumps([scenario, int(seed), float(duration_s), bool(camera),
                                     sim_cfg.model_dump(exclude={"render_workers"})], sort_keys=True,
                                    default=str).encode())
    key.update(source_hash("sim").encode())
    key = key.hexdigest()
    if (log_dir / "groundtruth.parquet").is_file() and key_file.is_file() and key_file.read_text() == key:
        return log_dir
    if log_dir.exists():
        log.info("simulated log %s is stale: simulating again", log_dir)
        shutil.rmtree(log_dir)
    simulate_log(log_dir, scenario=scenario, duration_s=duration_s, seed=seed, config=sim_cfg, camera=camera)
    key_file.write_text(key)
    return log_dir


def _simulate_and_stream(log_index: int, seed: int, spec: DatasetSpec, work: Path, config: TrackstampConfig,
                         profile, render_workers: int | None = None) -> LogPart:
    """Worker: simulate one log (unless cached on disk), stream it, assemble its part."""
    import cv2
    from threadpoolctl import threadpool_limits

    from trackstamp.io.groundtruth import read_groundtruth
    from trackstamp.pipeline.run import stream_log

    cv2.setNumThreads(1)
    with threadpool_limits(1):
        timings = {}
        t0 = time.perf_counter()
        upd = {"camera_width_px": spec.camera_width_px, "camera_height_px": spec.camera_height_px}
        if render_workers is not None:
            upd["render_workers"] = int(render_workers)
        log_dir = simulated_log(work, scenario=spec.scenario, seed=seed, duration_s=spec.duration_s,
                                sim_cfg=config.sim.model_copy(update=upd), camera=spec.camera)
        timings["simulate_s"] = time.perf_counter() - t0
        t = time.perf_counter()
        every = spec.fig8_every_frame and spec.camera
        scfg = config.updated({"samples": {"min_interval_s": 0.0}}) if every else config
        stream = stream_log(log_dir, scfg, profile.transition_array())
        timings["stream_s"] = time.perf_counter() - t
        part = assemble_log(log_index, stream, read_groundtruth(log_dir / "groundtruth.parquet"))
        del stream
        if every:
            part = split_every_frame(part, config.samples.min_interval_s)
        if spec.corrupt and spec.camera:
            t = time.perf_counter()
            part.rois_corrupt = native_corrupted_rois(log_dir, part.roi_t_s, part.roi_boxes, config,
                                                      seed=CORRUPTION_SEED + 1000 * log_index)
            if every:  # the extra ROIs' noise from a seed of their own: the samples' noise stays as it was
                part.extra_rois_corrupt = native_corrupted_rois(
                    log_dir, part.extra_samples["t_s"].to_numpy(), part.extra_boxes, config,
                    seed=CORRUPTION_SEED + 1000 * log_index + 500)
            timings["corrupt_rois_s"] = time.perf_counter() - t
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
    key = stream_key(spec, config, profile)
    if reuse and (folder / "dataset.json").is_file():
        try:
            ds = EvalDataset.load(folder)
            if ds.info.get("key") == key:
                log.info("evaluation set loaded from %s", folder)
                return ds, []
        except (OSError, ValueError, KeyError) as e:
            log.warning("cached evaluation set unreadable (%s): rebuilding", e)
    if progress:
        progress(f"simulating and streaming {len(spec.seeds)} logs of {spec.duration_s:.0f} s")
    t0 = time.perf_counter()
    n_par = min(n_jobs, len(spec.seeds))
    parts: Sequence[LogPart] = Parallel(n_jobs=n_par)(
        delayed(_simulate_and_stream)(i, seed, spec, Path(work_dir), config, profile,
                                      render_workers=0 if n_par > 1 else None)
        for i, seed in enumerate(spec.seeds))
    t_logs = time.perf_counter() - t0
    if progress:
        progress("vision features")
    ds = combine_parts(parts, config, corrupt=spec.corrupt)
    ds.info.update(spec=spec.as_dict(), key=key, logs_wall_s=t_logs)
    ds.save(folder)
    examples = [(i * UID_BASE + int(summ.track_id), summ, res) for i, p in enumerate(parts)
                for summ, res in p.stamp_examples]
    return ds, examples


def combine_parts(parts: Sequence[LogPart], config: TrackstampConfig, *, corrupt: bool = True) -> EvalDataset:
    """Stack the logs' parts and add the vision features (see the module docstring)."""
    from trackstamp.experiments.corruption import corrupt_rois
    from trackstamp.features.vision import RoiCrops, VisionFeatures

    samples = pd.concat([p.samples for p in parts], ignore_index=True)
    tracks = pd.concat([p.tracks for p in parts], ignore_index=True)
    from trackstamp.features.laser import N_FEATURES as N_LASER

    X_laser = np.vstack([p.X_laser for p in parts]) if parts else np.zeros((0, N_LASER))
    rois = [r for p in parts for r in p.rois]
    if any(p.roi_boxes is None or len(p.roi_boxes) != len(p.rois) for p in parts):
        raise ValueError("combine_parts: every LogPart needs roi_boxes, one box per ROI (the box_size features)")
    boxes = np.vstack([np.asarray(p.roi_boxes, dtype=np.int64).reshape(-1, 4) for p in parts]) if parts \
        else np.zeros((0, 4), dtype=np.int64)
    has_roi = samples["has_roi"].to_numpy(dtype=bool)
    vf = VisionFeatures.from_config(config.samples, random_state=config.classifier.random_state)
    n_vis = vf.n_features_out
    X_vision = np.full((len(samples), n_vis), np.nan, dtype=np.float32)
    X_corrupt = np.full((len(samples), n_vis), np.nan, dtype=np.float32) if corrupt else None
    timings: dict[str, float] = {}
    native = False
    if rois:
        t = time.perf_counter()
        clean = RoiCrops(rois, boxes)
        vf.fit(clean)
        timings["vision_fit_s"] = time.perf_counter() - t
        t = time.perf_counter()
        X_vision[has_roi] = vf.transform(clean)
        timings["vision_transform_s"] = time.perf_counter() - t
        timings["vision_per_roi_s"] = timings["vision_transform_s"] / len(rois)
        if corrupt:
            t = time.perf_counter()
            native = all(p.rois_corrupt is not None for p in parts)
            noisy = [r for p in parts for r in p.rois_corrupt] if native else corrupt_rois(rois, CORRUPTION_SEED)
            X_corrupt[has_roi] = vf.transform(RoiCrops(noisy, boxes))
            timings["vision_corrupt_s"] = time.perf_counter() - t
    extra = None
    if parts and all(p.extra_samples is not None for p in parts):
        t = time.perf_counter()
        es = pd.concat([p.extra_samples for p in parts], ignore_index=True)
        er = [r for p in parts for r in p.extra_rois]
        eb = np.vstack([np.asarray(p.extra_boxes, dtype=np.int64).reshape(-1, 4) for p in parts])
        Xe = vf.transform(RoiCrops(er, eb)).astype(np.float32) if er else np.zeros((0, n_vis), np.float32)
        Xec = None
        if corrupt and all(p.extra_rois_corrupt is not None for p in parts):
            ec = [r for p in parts for r in p.extra_rois_corrupt]
            Xec = vf.transform(RoiCrops(ec, eb)).astype(np.float32) if ec else np.zeros((0, n_vis), np.float32)
        extra = ExtraRois(es, Xe, Xec)
        timings["vision_extra_s"] = time.perf_counter() - t

    info = {"logs": [p.info for p in parts], "timings_s": timings, "n_samples": int(len(samples)),
            "fig8_corruption": None if not corrupt else ("camera_resolution" if rois and native else "crop"),
            "n_samples_roi": int(has_roi.sum()), "n_tracks": int(len(tracks)),
            "n_persistent": int(tracks["persistent"].sum()), "n_stamps": int(tracks["has_stamp"].sum()),
            "class_counts_samples": {c: int((samples["gt_label"] == c).sum()) for c in LABELS},
            "n_extra_rois": 0 if extra is None else int(len(extra.samples))}
    return EvalDataset(samples, X_laser, X_vision, X_corrupt, tracks, info, extra)
