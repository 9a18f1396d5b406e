"""Online retraining (paper §6.2): ``trackstamp run --online``.

The batch run (``pipeline.run.run_log``) learns its labels after the stream. Online, the
self-supervised loop runs *while* the log streams:

- as persistent tracks end, their stamps are kept (``StampCollector``);
- on a schedule (every ``every_n_tracks`` new persistent tracks with a stamp, or every
  ``every_s`` seconds of log time) an ``OnlineTrainer`` fits, in a background thread, EM on
  the stamp features of all persistent tracks so far (clusters named by the profile's
  prototypes), and trains the laser SVM and vision LogitBoost on those tracks' samples
  (optionally only the samples of the last ``window_s`` seconds, so that after the camera
  changes the models follow it);
- the finished models are swapped in by replacing one reference (a ``(version, models)``
  tuple; assignment is atomic in CPython), so the front end never waits for a fit and never
  sees half-updated models; a trigger that comes while a fit runs is skipped (the next one
  after it finishes picks up the new data);
- every sample is classified on arrival with the models current at that moment, and its
  ``model_version`` is recorded (0: no model yet, label prior).

The vision feature extractor (its SIFT vocabulary) is fitted at the first training on the
ROIs seen so far and then kept: vision features are computed once per ROI, on arrival.

A thread, not a process: the fits spend their time in numpy / libsvm, which release the GIL,
and a thread shares the samples without copying them; the front-end loop keeps running.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.config import TrackstampConfig
from trackstamp.records import LABELS

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RetrainRecord:
    version: int
    trigger_t_s: float
    n_tracks: int
    n_samples: int
    fit_wall_s: float
    ok: bool
    message: str = ""


class OnlineTrainer:
    """Retrain on a schedule in the background; swap the models in atomically.

    ``fit(data) -> models`` is called in a worker thread with whatever ``snapshot()`` returned
    in the caller's thread at the trigger (keep it cheap: references and copies of small
    arrays). ``current`` is a ``(version, models)`` tuple, replaced whole when a fit finishes;
    read it once per use. A fit that raises keeps the old models (the error is recorded).
    """

    def __init__(self, fit: Callable[[object], object], *, every_n_tracks: int = 20, every_s: float = 60.0,
                 min_tracks: int = 6, executor: ThreadPoolExecutor | None = None) -> None:
        self.fit = fit
        self.every_n_tracks = int(every_n_tracks)
        self.every_s = float(every_s)
        self.min_tracks = int(min_tracks)
        self._executor = executor or ThreadPoolExecutor(max_workers=1, thread_name_prefix="trackstamp-online")
        self._own_executor = executor is None
        self._current: tuple[int, object | None] = (0, None)
        self._future: Future | None = None
        self._n_tracks = 0
        self._n_at_last = 0
        self._t_last = -np.inf
        self._frozen = False
        self._lock = threading.Lock()  # guards history only; never taken by the reader
        self.history: list[RetrainRecord] = []
        self.n_skipped_busy = 0

    @property
    def current(self) -> tuple[int, object | None]:
        return self._current

    @property
    def busy(self) -> bool:
        f = self._future
        return f is not None and not f.done()

    def track_finished(self, n: int = 1) -> None:
        self._n_tracks += int(n)

    def freeze(self) -> None:
        """No more retraining (the models current now stay)."""
        self._frozen = True

    def due(self, t_s: float) -> bool:
        if self._frozen or self._n_tracks < self.min_tracks:
            return False
        first = self._current[0] == 0 and not self.history
        return first or (self._n_tracks - self._n_at_last >= self.every_n_tracks and self._n_tracks > self._n_at_last) \
            or (t_s - self._t_last >= self.every_s and self._n_tracks > self._n_at_last)

    def maybe_retrain(self, t_s: float, snapshot: Callable[[], object]) -> bool:
        """Start a background fit if one is due and none is running; never waits."""
        if not self.due(t_s):
            return False
        if self.busy:
            self.n_skipped_busy += 1
            return False
        return self.retrain(t_s, snapshot())

    def retrain(self, t_s: float, data: object) -> bool:
        """Start a background fit on ``data`` now (unless one is running)."""
        if self.busy:
            return False
        self._n_at_last = self._n_tracks
        self._t_last = t_s
        n_tracks = self._n_tracks
        self._future = self._executor.submit(self._job, data, float(t_s), n_tracks)
        return True

    def _job(self, data: object, t_s: float, n_tracks: int) -> None:
        t0 = time.perf_counter()
        try:
            models = self.fit(data)
        except Exception as e:  # noqa: BLE001 - a failed fit must not stop the run
            log.warning("online retraining at t = %.1f s failed (%s: %s); old models kept", t_s, type(e).__name__, e)
            with self._lock:
                self.history.append(RetrainRecord(self._current[0], t_s, n_tracks, _n_samples(data),
                                                  time.perf_counter() - t0, False, f"{type(e).__name__}: {e}"))
            return
        version = self._current[0] + 1
        self._current = (version, models)  # the atomic swap
        with self._lock:
            self.history.append(RetrainRecord(version, t_s, n_tracks, _n_samples(data), time.perf_counter() - t0, True))
        log.info("online: models v%d from %d tracks (t = %.1f s, %.2f s)", version, n_tracks, t_s,
                 time.perf_counter() - t0)

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the running fit (if any); True when none is left running."""
        f = self._future
        if f is None:
            return True
        try:
            f.result(timeout=timeout)
        except TimeoutError:
            return False
        return True

    def close(self) -> None:
        self.wait()
        if self._own_executor:
            self._executor.shutdown(wait=True)


def _n_samples(data: object) -> int:
    return int(getattr(data, "n_samples", 0) or 0)


# -- the online run --------------------------------------------------------------------------
@dataclass
class _Snapshot:
    features: pd.DataFrame
    track_id: np.ndarray
    t_s: np.ndarray
    has_roi: np.ndarray
    X_laser: np.ndarray
    n_samples: int


@dataclass
class _OnlineState:
    """Per-sample rows accumulated while streaming (the ROIs live in SampleRows)."""

    X_laser: list[np.ndarray] = field(default_factory=list)
    p_laser: list[np.ndarray] = field(default_factory=list)
    p_vision: list[np.ndarray] = field(default_factory=list)
    p: list[np.ndarray] = field(default_factory=list)
    version: list[int] = field(default_factory=list)
    vision_rows: dict[int, np.ndarray] = field(default_factory=dict)
    vf: object | None = None


class _Fitter:
    """The background fit: labels from EM on all stamps so far, then the supervised models."""

    def __init__(self, samples, state: _OnlineState, profile, config: TrackstampConfig,
                 window_s: float | None) -> None:
        self.samples = samples
        self.state = state
        self.profile = profile
        self.config = config
        self.window_s = window_s
        self.labels_: pd.Series | None = None

    def __call__(self, snap: _Snapshot):
        from trackstamp.features.vision import RoiCrops, VisionFeatures
        from trackstamp.pipeline.classify import SupervisedModels
        from trackstamp.pipeline.run import laser_columns, unsupervised_track_labels

        cfg = self.config
        ul = unsupervised_track_labels(snap.features, self.profile, cfg)
        self.labels_ = ul
        y = ul.reindex(snap.track_id).to_numpy(dtype=object)
        train = pd.notna(y)
        if self.window_s is not None and snap.n_samples:
            train &= snap.t_s >= snap.t_s.max() - self.window_s
        weights = dict(self.profile.fusion_weights) if getattr(self.profile, "fusion_weights", None) \
            else {"laser": 0.5, "vision": 0.5}
        c = cfg.classifier
        models = SupervisedModels(laser_name=c.laser_model, vision_name=c.vision_model, weights=weights,
                                  laser_columns=laser_columns(cfg))
        st = self.state
        roi_rows = np.flatnonzero(snap.has_roi & train)
        vf = st.vf
        if vf is None and roi_rows.size:
            vf = VisionFeatures.from_config(cfg.samples, random_state=c.random_state).set_params(n_jobs=1)
            vf.fit(RoiCrops.from_samples(self.samples, roi_rows))
        Xv = yv = None
        if vf is not None and roi_rows.size:
            missing = [i for i in roi_rows.tolist() if i not in st.vision_rows]
            if missing:
                X_new = vf.transform(RoiCrops.from_samples(self.samples, np.asarray(missing)))
                for i, row in zip(missing, X_new, strict=True):
                    st.vision_rows.setdefault(i, row)
            Xv = np.vstack([st.vision_rows[i] for i in roi_rows.tolist()])
            yv = y[roi_rows]
        models.fit(snap.X_laser[train], y[train], Xv, yv, cfg.classifier, vision_features=vf)
        if st.vf is None and vf is not None:
            st.vf = vf
        return models


def run_online(log_path: Path | str, out_dir: Path | str, *, config: TrackstampConfig, profile,
               progress: Callable[[float], None] | None = None, window_s: float | None = None,
               freeze_after_s: float | None = None, use_camera: bool = True, overwrite: bool = False,
               groundtruth: Path | str | None = None) -> dict:
    """Stream a log, retraining in the background (see the module docstring); write Contract 3.

    ``window_s``: train on the last ``window_s`` seconds of samples only (default: the
    config's ``online.window_s``); ``freeze_after_s``: no retraining after this log time
    (the "trained once" baseline of the online experiment). Returns a summary dict (also
    written as ``online.json``): the retraining history, the per-frame front-end times with
    and without a fit running, counts and timings.
    """
    from trackstamp.errors import InputError
    from trackstamp.features.laser import FEATURE_NAMES as LASER_FEATURES
    from trackstamp.io.atomic import atomic_dir, check_output_dir
    from trackstamp.io.outputs import P_COLUMNS, write_json
    from trackstamp.pipeline.run import (
        finish_tables,
        sample_rows_features,
        sample_table,
        stream_log,
        unsupervised_track_labels,
        write_run_tables,
    )

    log_path, out_dir = Path(log_path), Path(out_dir)
    check_output_dir(out_dir, overwrite=overwrite)
    oc = config.online
    window_s = window_s if window_s is not None else getattr(oc, "window_s", None)
    gt = None
    if groundtruth is not None:
        from trackstamp.io.groundtruth import read_groundtruth

        gt = read_groundtruth(groundtruth)
    t0 = time.perf_counter()
    uniform = np.full(len(LABELS), 1.0 / len(LABELS))
    state = _OnlineState()
    holder: dict = {}
    frame_s_busy, frame_s_idle = [], []
    clock = {"last": time.perf_counter(), "busy": False}

    def on_track_end(summary, has_stamp: bool) -> None:
        if has_stamp and "trainer" in holder:
            holder["trainer"].track_finished()

    def on_frame(result, live, first: int) -> None:
        if "trainer" not in holder:  # built at the first frame: the fitter reads the live rows
            holder["trainer"] = OnlineTrainer(_Fitter(live.samples, state, profile, config, window_s),
                                              every_n_tracks=oc.every_n_tracks, every_s=oc.every_s,
                                              min_tracks=getattr(oc, "min_tracks", 6))
        trainer = holder["trainer"]
        if result.samples:
            _classify_new(result.samples, first, live.sensor_xy_base_m, live.samples, state, trainer.current,
                          uniform, sample_rows_features)
        if freeze_after_s is not None and result.stamp_s >= freeze_after_s:
            trainer.freeze()

        def snapshot() -> _Snapshot:
            n = len(live.samples)
            return _Snapshot(live.collector.feature_frame(), np.asarray(live.samples.track_id[:n], dtype=np.int64),
                             np.asarray(live.samples.t_s[:n], dtype=np.float64),
                             np.array([r is not None for r in live.samples.roi_jpeg[:n]], dtype=bool),
                             np.vstack(state.X_laser[:n]) if n else np.zeros((0, len(LASER_FEATURES))), n)

        trainer.maybe_retrain(result.stamp_s, snapshot)
        now = time.perf_counter()
        (frame_s_busy if clock["busy"] else frame_s_idle).append(now - clock["last"])
        clock["last"], clock["busy"] = now, trainer.busy

    try:
        stream = stream_log(log_path, config, profile.transition_array(), use_camera=use_camera, progress=progress,
                            on_frame=on_frame, on_track_end=on_track_end)
        if "trainer" in holder:
            holder["trainer"].wait()
    finally:
        if "trainer" in holder:
            holder["trainer"].close()
    t_stream = time.perf_counter() - t0
    if "trainer" not in holder:
        raise InputError("log has no laser scans", path=log_path)
    trainer = holder["trainer"]
    n_frames, n_images = stream.n_frames, stream.n_images

    features = stream.collector.feature_frame()
    ul = unsupervised_track_labels(features, profile, config)
    summaries = stream.collector.summary_frame()
    table, X_laser = sample_table(stream, summaries)
    n = len(table)
    for j, c in enumerate(LABELS):
        table[f"p_laser_{c}"] = np.array([r[j] for r in state.p_laser]) if n else np.zeros(0)
        table[f"p_vision_{c}"] = np.array([r[j] for r in state.p_vision]) if n else np.zeros(0)
    fused = np.vstack(state.p) if n else np.zeros((0, len(LABELS)))
    for j, col in enumerate(P_COLUMNS):
        table[col] = fused[:, j]
    table["label"] = np.array(LABELS, dtype=object)[np.argmax(fused, axis=1)] if n else np.array([], dtype=object)
    table["model_version"] = np.asarray(state.version, dtype=np.int64)
    for j, name in enumerate(LASER_FEATURES):
        table[name] = X_laser[:, j]
    version, models = trainer.current
    prior = models.prior_ if models is not None else uniform
    tracks, observations, table = finish_tables(stream, summaries, features, ul, table, prior)

    def stats(v: list[float]) -> dict:
        a = np.asarray(v, dtype=np.float64)
        return {"n": int(a.size), "mean_s": float(a.mean()) if a.size else None,
                "p99_s": float(np.percentile(a, 99)) if a.size else None, "max_s": float(a.max()) if a.size else None}

    summary = {
        "n_frames": n_frames, "n_images": n_images, "n_tracks": int(len(tracks)),
        "n_persistent": int(tracks["persistent"].sum()) if len(tracks) else 0, "n_stamps": int(len(features)),
        "n_samples": int(n), "final_version": int(version), "window_s": window_s, "freeze_after_s": freeze_after_s,
        "every_n_tracks": oc.every_n_tracks, "every_s": oc.every_s, "n_skipped_busy": trainer.n_skipped_busy,
        "retrains": [r.__dict__ for r in trainer.history],
        "frame_time_fit_running": stats(frame_s_busy), "frame_time_no_fit": stats(frame_s_idle),
        "stream_s": t_stream,
    }
    with atomic_dir(out_dir, replace=overwrite) as tmp:
        write_run_tables(tmp, tracks, observations, table, config, profile, models)
        if gt is not None:
            from trackstamp.evaluation.run_metrics import evaluate_run_dir

            summary["metrics"] = evaluate_run_dir(tmp, gt, config)
            write_json(summary["metrics"], tmp / "metrics.json")
        summary["total_s"] = time.perf_counter() - t0
        write_json(summary, tmp / "online.json")
    return summary


def _classify_new(new_samples, first: int, sensor_xy_m: np.ndarray, samples, state: _OnlineState,
                  current: tuple[int, object | None], uniform: np.ndarray, laser_features) -> None:
    """Laser features (``laser_features(new_samples, sensor_xy_m)``: ``pipeline.run.sample_rows_features``,
    the batch pipeline's), vision features and posteriors of one frame's new samples, with the
    models current now (read once: a swap in the middle cannot mix two versions)."""
    version, models = current
    X = laser_features(new_samples, sensor_xy_m)
    k = len(new_samples)
    nan = np.full((k, len(LABELS)), np.nan)
    p_laser, p_vision = nan.copy(), nan.copy()
    if models is not None:
        pl = models.predict_laser(X)
        if pl is not None:
            p_laser = pl
        vf = getattr(models, "vision_features_", None)
        roi = [i for i, s in enumerate(new_samples) if s.roi_rgb is not None]
        if vf is not None and roi:
            from trackstamp.features.vision import RoiCrops

            Xv = vf.transform(RoiCrops([new_samples[i].roi_rgb for i in roi], [new_samples[i].roi_box for i in roi]))
            for i, row in zip(roi, Xv, strict=True):
                state.vision_rows[first + i] = row
            pv = models.predict_vision(Xv)
            if pv is not None:
                p_vision[roi] = pv
        fused = models.fuse(p_laser if models.laser_ is not None else None,
                            p_vision if models.vision_ is not None else None, k)
    else:
        fused = np.tile(uniform, (k, 1))
    for i in range(k):
        state.X_laser.append(X[i])
        state.p_laser.append(p_laser[i])
        state.p_vision.append(p_vision[i])
        state.p.append(fused[i])
        state.version.append(int(version))
