"""Tracking benchmark: our sample-based JPDA against Stone Soup's particle filter + JPDA.

Both trackers see the same detections of one synthetic scene
(:func:`trackstamp.tracking.synthetic.make_scene`: 20 targets, 37.5 Hz, 361 beams, walls and
bushes): the scan's segments merged into measurements as our tracker does
(:func:`trackstamp.tracking.tracker.group_segments`), their centroids in odom, and the motion
detector's flag for initiation. Stone Soup is built from its own components: ``ParticlePredictor``
with a constant-velocity model, ``ParticleUpdater``, ``PDAHypothesiser`` + ``JPDAwithEHM``
(plain ``JPDA`` enumerates the product over all tracks and does not finish with 20), the
particle posterior of each track mixed over its association hypotheses, ``ESSResampler``,
``GaussianParticleInitiator`` on unexplained dynamic detections, deletion after 1 s unobserved,
200 particles per track like ours. Measured: wall time per scan of the tracker alone, and MOTA
(CLEAR MOT, box distance, 1 m) of every observation each tracker emits, in the same run. Ours is
timed on its second pass over the scene (the same seeded tracks): in the first, loading the
compiled kernels from numba's cache took ~1.5 ms of CPU per scan of 225 (session 8), start-up
that ``frontend.first_scans`` measures, not the tracker's work per scan.
"""

from __future__ import annotations

import logging
import time
from datetime import datetime, timedelta

import numpy as np
import pandas as pd

from trackstamp.bench.core import BenchResult, register
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.tracking.measurements import group_segments
from trackstamp.tracking.synthetic import SyntheticScene, clear_mot, make_scene
from trackstamp.tracking.tracker import Tracker

logger = logging.getLogger(__name__)


def _run_ours(scene: SyntheticScene, cfg: TrackerConfig) -> tuple[float, pd.DataFrame, set[int]]:
    tr = Tracker.from_config(cfg, PersistencyConfig())
    rows = []
    elapsed = 0.0
    for s in scene.scans:
        t0 = time.perf_counter()
        obs = tr.step(s.stamp_s, s.segments, s.odom_T_base)
        elapsed += time.perf_counter() - t0
        for o in obs:
            c = o.segment.centroid_base_m
            rows.append((o.stamp_s, o.track_id, c[0], c[1]))
    persistent = {t.track_id for t in tr.finish() if t.persistent}
    return elapsed / len(scene.scans), pd.DataFrame(rows, columns=["t_s", "track_id", "x_m", "y_m"]), persistent


def _run_stonesoup(scene: SyntheticScene, cfg: TrackerConfig, max_scans: int | None = None, seed: int = 0
                   ) -> tuple[float, pd.DataFrame]:
    """Stone Soup on the scene's detections: (wall s per scan, its observations).

    Reproducible from ``seed``: Stone Soup draws from numpy's global generator (seeded here and
    restored after), and every container it iterates is ordered (tracks by creation, detections
    by segment, one initiation call per detection), since a ``set`` of its objects iterates in
    memory order, which changes from run to run and so would the draws' assignment to tracks."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        return _stonesoup_pass(scene, cfg, max_scans)
    finally:
        np.random.set_state(state)


def _stonesoup_pass(scene: SyntheticScene, cfg: TrackerConfig, max_scans: int | None
                    ) -> tuple[float, pd.DataFrame]:
    from scipy.special import logsumexp
    from stonesoup.dataassociator.probability import JPDAwithEHM
    from stonesoup.hypothesiser.probability import PDAHypothesiser
    from stonesoup.initiator.simple import GaussianParticleInitiator, SimpleMeasurementInitiator
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        ConstantVelocity,
    )
    from stonesoup.predictor.particle import ParticlePredictor
    from stonesoup.resampler.particle import ESSResampler, SystematicResampler
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import GaussianState
    from stonesoup.types.update import ParticleStateUpdate
    from stonesoup.updater.particle import ParticleUpdater

    q = cfg.accel_sigma_mps2 ** 2
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(q), ConstantVelocity(q)])
    mmodel = LinearGaussian(ndim_state=4, mapping=(0, 2),
                            noise_covar=np.eye(2) * cfg.measurement_sigma_m ** 2)
    predictor = ParticlePredictor(transition)
    updater = ParticleUpdater(mmodel)
    resampler = ESSResampler(threshold=cfg.ess_fraction * cfg.n_particles, resampler=SystematicResampler())
    hyp = PDAHypothesiser(predictor=predictor, updater=updater,
                          clutter_spatial_density=cfg.clutter_density_per_m2,
                          prob_detect=cfg.p_detection, prob_gate=0.99)
    assoc = JPDAwithEHM(hyp)
    prior = GaussianState(np.zeros((4, 1)), np.diag([0.0, 3.0 ** 2, 0.0, 3.0 ** 2]))
    initiator = GaussianParticleInitiator(SimpleMeasurementInitiator(prior, mmodel),
                                          number_particles=cfg.n_particles)
    t_ref = datetime(2026, 1, 1)
    tracks: list = []
    last_obs: dict = {}
    ids: dict = {}
    rows = []
    elapsed = 0.0
    scans = scene.scans if max_scans is None else scene.scans[:max_scans]
    for s in scans:
        segs = group_segments(s.segments, cfg.group_m)
        ts = t_ref + timedelta(seconds=float(s.stamp_s))
        t0 = time.perf_counter()
        dets = []
        for j, sg in enumerate(segs):
            c = s.odom_T_base.apply(sg.centroid_base_m[None])[0]
            dets.append(Detection(c.reshape(2, 1), timestamp=ts, measurement_model=mmodel,
                                  metadata={"j": j, "dyn": sg.mean_p_dynamic >= cfg.init_p_dynamic
                                            and sg.n_points >= cfg.init_min_points}))
        hyps = assoc.associate(tracks, dets, ts) if tracks else {}
        explained = set()
        for track in tracks:
            mh = hyps[track]
            pred = mh[0].prediction
            parts, logp = [], []
            best_p, best_det = 0.0, None
            for h in mh:
                p = float(h.probability)
                if p <= 0:
                    continue
                if h.measurement:
                    post = updater.update(h)
                    parts.append(np.asarray(post.log_weight, dtype=float))
                    if p > best_p:
                        best_p, best_det = p, h.measurement
                    if p > cfg.init_explained_beta:
                        explained.add(h.measurement)
                else:
                    lw = np.asarray(pred.log_weight, dtype=float)
                    parts.append(lw - logsumexp(lw))
                logp.append(np.log(p))
            lw = logsumexp(np.stack(parts) + np.array(logp)[:, None], axis=0)
            lw -= logsumexp(lw)
            upd = ParticleStateUpdate(pred.state_vector, log_weight=lw, hypothesis=mh, timestamp=ts)
            track.append(resampler.resample(upd))
            if best_det is not None and best_p >= cfg.assoc_min_beta:
                last_obs[track] = s.stamp_s
                sg = segs[best_det.metadata["j"]]
                c = sg.centroid_base_m
                rows.append((s.stamp_s, ids[track], c[0], c[1]))
        tracks = [t for t in tracks if s.stamp_s - last_obs[t] <= cfg.max_missed_s]
        for d in dets:
            if not d.metadata["dyn"] or d in explained:
                continue
            for t in initiator.initiate({d}, ts):
                ids[t] = len(ids)
                last_obs[t] = s.stamp_s
                tracks.append(t)
                c = segs[d.metadata["j"]].centroid_base_m
                rows.append((s.stamp_s, ids[t], c[0], c[1]))
        elapsed += time.perf_counter() - t0
    return elapsed / len(scans), pd.DataFrame(rows, columns=["t_s", "track_id", "x_m", "y_m"])


def compare(n_targets: int = 20, duration_s: float = 6.0, seed: int = 7, stonesoup_scans: int | None = None,
            cfg: TrackerConfig | None = None) -> dict:
    """Run both trackers on one scene; times per scan (s) and CLEAR MOT of moving objects."""
    cfg = cfg or TrackerConfig()
    scene = make_scene(n_targets=n_targets, duration_s=duration_s, seed=seed)
    gt = scene.groundtruth[scene.groundtruth.moving]
    _run_ours(scene, cfg)  # untimed: numba loads the kernels from its cache (start-up: frontend.first_scans)
    ours_t, ours_obs, persistent = _run_ours(scene, cfg)
    ss_t, ss_obs = _run_stonesoup(scene, cfg, stonesoup_scans, seed=seed)
    t_end = scene.scans[(stonesoup_scans or len(scene.scans)) - 1].stamp_s
    gt_ss = gt[gt.t_s <= t_end]
    return {
        "ours_s_per_scan": ours_t, "stonesoup_s_per_scan": ss_t,
        "ours": clear_mot(ours_obs, gt),
        "ours_same_span": clear_mot(ours_obs[ours_obs.t_s <= t_end], gt_ss),
        "ours_persistent": clear_mot(ours_obs[ours_obs.track_id.isin(persistent)], gt),
        "stonesoup": clear_mot(ss_obs, gt_ss),
        "n_scans": len(scene.scans), "stonesoup_scans": stonesoup_scans or len(scene.scans),
    }


@register("tracking.jpda_vs_stonesoup")
def bench_tracking(quick: bool) -> list[BenchResult]:
    """20 targets, 200 particles: ms per scan and MOTA, ours against Stone Soup."""
    r = compare(duration_s=1.5 if quick else 6.0, stonesoup_scans=15 if quick else 120)
    peer = "stonesoup JPDAwithEHM + particle filter"
    return [
        BenchResult("tracking.time_per_scan_20_targets", "time per scan", "ms",
                    1000 * r["ours_s_per_scan"], peer, 1000 * r["stonesoup_s_per_scan"], 10.0, True),
        BenchResult("tracking.mota_20_targets", "MOTA (same span, all observations)", "",
                    r["ours_same_span"]["mota"], peer, r["stonesoup"]["mota"], None, False),
        BenchResult("tracking.mota_20_targets_persistent", "MOTA (whole run, persistent tracks)", "",
                    r["ours_persistent"]["mota"], None, None, None, False),
    ]
