"""The experiments' caches: a simulated log is reused only with the same simulator settings
and source; the evaluation set's key changes with the configuration."""

from __future__ import annotations

from trackstamp.config import SimConfig, TrackstampConfig
from trackstamp.experiments.dataset import DatasetSpec, simulated_log, source_hash, stream_key
from trackstamp.learning.profile import load_default_profile


def test_simulated_log_is_reused_and_redone_when_its_key_changes(tmp_path):
    cfg = SimConfig()
    kw = dict(scenario="campus", seed=5, duration_s=3.0, camera=False)
    d = simulated_log(tmp_path, sim_cfg=cfg, **kw)
    gt = d / "groundtruth.parquet"
    assert gt.is_file()
    stamp = gt.stat().st_mtime_ns
    # other rendering workers write the same bytes: reused
    assert simulated_log(tmp_path, sim_cfg=cfg.model_copy(update={"render_workers": 0}), **kw) == d
    assert gt.stat().st_mtime_ns == stamp
    key_file = d.with_name(d.name + ".key")
    key_file.write_text("a key from older simulator code")
    assert simulated_log(tmp_path, sim_cfg=cfg, **kw) == d
    assert gt.stat().st_mtime_ns != stamp  # simulated again
    assert key_file.read_text() != "a key from older simulator code"


def test_stream_key_follows_spec_config_and_code():
    prof = load_default_profile()
    spec = DatasetSpec(seeds=(1,), duration_s=10.0)
    cfg = TrackstampConfig()
    k = stream_key(spec, cfg, prof)
    assert k == stream_key(spec, TrackstampConfig(), prof)
    assert k != stream_key(DatasetSpec(seeds=(2,), duration_s=10.0), cfg, prof)
    seg = cfg.segmentation.model_copy(update={"distance_threshold_m": 0.5})
    assert k != stream_key(spec, cfg.model_copy(update={"segmentation": seg}), prof)
    # the classifiers and the clustering work on the cached set: changing them keeps the set
    clf = cfg.classifier.model_copy(update={"svm_c": 4.0, "vision_model": "logitboost"})
    clu = cfg.clustering.model_copy(update={"min_posterior": 0.5})
    assert k == stream_key(spec, cfg.model_copy(update={"classifier": clf, "clustering": clu}), prof)
    # but the vision vocabulary's seed is part of the set
    seeded = cfg.classifier.model_copy(update={"random_state": 7})
    assert k != stream_key(spec, cfg.model_copy(update={"classifier": seeded}), prof)
    assert source_hash("sim") != source_hash("tracking")


def test_native_corrupted_rois_are_cut_again_from_the_right_frames(tmp_path):
    """ROIs of two camera frames of a short simulated log, cut again with noise at camera
    resolution: the noisy crops follow the clean crops' brightness; a stamp the log does not
    have is an error, not a silent gap."""
    import numpy as np
    import pytest

    from trackstamp.experiments.dataset import native_corrupted_rois
    from trackstamp.geometry.camera import RoiBox, crop_roi
    from trackstamp.io.rosbag import open_log

    cfg = TrackstampConfig()
    sim = cfg.sim.model_copy(update={"camera_width_px": 160, "camera_height_px": 128, "render_workers": 0})
    d = simulated_log(tmp_path, scenario="campus", seed=6, duration_s=2.0, sim_cfg=sim)
    boxes = [(0, 0, 160, 64), (0, 64, 160, 128), (40, 20, 100, 110)]
    t_s, clean = [], []
    with open_log(d, cfg.reader) as lg:
        for frame in lg.frames():
            if frame.image is not None and len(t_s) < 6:
                img = frame.image.decode()
                for b in boxes:
                    t_s.append(frame.scan.stamp_s)
                    clean.append(crop_roi(img, RoiBox(*b), out_size_px=64))
    all_boxes = np.array(boxes * (len(t_s) // len(boxes)))
    noisy = native_corrupted_rois(d, np.array(t_s), all_boxes, cfg, seed=1)
    assert len(noisy) == len(clean) == 6 and all(r.shape == (64, 64, 3) for r in noisy)
    a = np.array([c.mean() for c in clean])
    b = np.array([n.mean() for n in noisy])
    assert np.corrcoef(a, b)[0, 1] > 0.8 and np.all(np.abs(a - b) < 60)
    with pytest.raises(RuntimeError, match="not found"):
        native_corrupted_rois(d, np.array([t_s[0] + 1e-3]), all_boxes[:1], cfg, seed=1)
