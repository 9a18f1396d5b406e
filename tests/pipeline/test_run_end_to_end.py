"""``trackstamp run`` end to end on a short simulated log: Contract 3 outputs, --model reuse,
bad input. Uses a profile learned here from a short design log (never the evaluation seed)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from trackstamp.config import TrackstampConfig
from trackstamp.io.outputs import P_COLUMNS
from trackstamp.records import LABELS

SMALL_CAMERA = "sim:\n  camera_width_px: 320\n  camera_height_px: 256\n"


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "trackstamp", "-q", *args], capture_output=True, text=True,
                          timeout=900)


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("e2e")
    cfg = base / "small.yaml"
    cfg.write_text(SMALL_CAMERA)
    log = base / "log"
    res = cli("simulate", "--out", str(log), "--duration-s", "40", "--seed", "4242", "--config", str(cfg))
    assert res.returncode == 0, res.stderr
    return log, cfg


@pytest.fixture(scope="module")
def run_dir(sim_log) -> Path:
    log, cfg = sim_log
    out = log.parent / "run"
    res = cli("run", str(log), "--out", str(out), "--config", str(cfg))
    assert res.returncode == 0, res.stderr
    return out


def test_contract_3_outputs(run_dir):
    for name in ("tracks.parquet", "observations.parquet", "samples.parquet", "config.yaml", "metrics.json",
                 "report.md"):
        assert (run_dir / name).is_file(), name
    assert (run_dir / "model" / "models.json").is_file()
    tracks = pd.read_parquet(run_dir / "tracks.parquet")
    obs = pd.read_parquet(run_dir / "observations.parquet")
    samples = pd.read_parquet(run_dir / "samples.parquet")
    assert len(tracks) > 0 and len(obs) > len(tracks) and len(samples) > 0
    for df in (tracks, obs, samples):
        assert set(df["label"]) <= set(LABELS)
        np.testing.assert_allclose(df[list(P_COLUMNS)].sum(axis=1), 1.0, atol=1e-6)
    # every observation belongs to a track of the table, and agrees with its label
    assert set(obs["track_id"]) <= set(tracks["track_id"])
    merged = obs.merge(tracks[["track_id", "label"]], on="track_id", suffixes=("", "_track"))
    assert (merged["label"] == merged["label_track"]).all()
    # stamp features only for persistent tracks; unsupervised labels only there too
    assert tracks.loc[~tracks["persistent"], "max_asp_ratio"].isna().all()
    assert tracks.loc[~tracks["persistent"], "label_unsupervised"].isna().all()
    # the resolved config is the one given
    cfg = TrackstampConfig.model_validate(__import__("yaml").safe_load((run_dir / "config.yaml").read_text()))
    assert cfg.sim.camera_width_px == 320
    with_roi = samples["has_roi"].to_numpy()
    assert with_roi.any()
    assert samples.loc[~with_roi, "p_vision_car"].isna().all()
    import json

    models = json.loads((run_dir / "model" / "models.json").read_text())
    if models["vision"]:
        assert samples.loc[with_roi, "p_vision_car"].notna().all()
    else:  # too few self-labelled ROIs in a short log: said so, and the fused posterior is the laser's
        assert any(n.startswith("vision:") for n in models["notes"])
        laser = samples[[f"p_laser_{c}" for c in LABELS]].to_numpy()
        np.testing.assert_allclose(samples[list(P_COLUMNS)].to_numpy(), laser, atol=1e-9)


def test_backfilled_observations(run_dir):
    """The rows found for tracks before their births: only of tracks that end persistent, each
    at most ``backfill_s`` before an update of its track (its piece's birth: an id that continues
    an ended track, ``pipeline/identity.py``, has its later pieces' rows between its pieces), at
    most one per track and stamp, the table in time order."""
    tracks = pd.read_parquet(run_dir / "tracks.parquet").set_index("track_id")
    obs = pd.read_parquet(run_dir / "observations.parquet")
    back = obs[obs["backfilled"]]
    assert len(back) and obs["t_s"].is_monotonic_increasing
    assert tracks.loc[back["track_id"].unique(), "persistent"].all()
    window_s = TrackstampConfig().tracker.backfill_s
    own = obs[~obs["backfilled"]]
    for tid, rows in back.groupby("track_id"):
        t_own = np.sort(own.loc[own["track_id"] == tid, "t_s"].to_numpy())
        nxt = np.searchsorted(t_own, rows["t_s"].to_numpy())
        assert (nxt < t_own.size).all(), f"track {tid}: a backfilled row after its last update"
        assert (t_own[nxt] - rows["t_s"].to_numpy() <= window_s + 1e-6).all(), f"track {tid}"
    assert (back["t_s"].to_numpy() < tracks.loc[back["track_id"], "t_end_s"].to_numpy()).all()
    assert not obs.duplicated(["t_s", "track_id"]).any()
    assert back["speed_mps"].isna().all() and not back["redetected"].any() and not back["has_image"].any()


def test_model_reuse_gives_same_sample_posteriors(run_dir, sim_log):
    log, cfg = sim_log
    out2 = run_dir.parent / "run_again"
    res = cli("run", str(log), "--out", str(out2), "--config", str(cfg), "--model", str(run_dir / "model"))
    assert res.returncode == 0, res.stderr
    a = pd.read_parquet(run_dir / "samples.parquet")
    b = pd.read_parquet(out2 / "samples.parquet")
    np.testing.assert_allclose(a[list(P_COLUMNS)].to_numpy(), b[list(P_COLUMNS)].to_numpy(), atol=1e-9)


def test_existing_output_is_refused_and_kept(run_dir, sim_log):
    log, cfg = sim_log
    before = sorted(p.name for p in run_dir.iterdir())
    res = cli("run", str(log), "--out", str(run_dir), "--config", str(cfg))
    assert res.returncode == 2 and "not empty" in res.stderr and "Traceback" not in res.stderr
    assert sorted(p.name for p in run_dir.iterdir()) == before


def test_evaluate_command_writes_metrics(run_dir, sim_log):
    log, _ = sim_log
    (run_dir / "metrics.json").unlink()
    res = cli("evaluate", str(run_dir), "--groundtruth", str(log / "groundtruth.parquet"), "--max-range-m", "30")
    assert res.returncode == 0, res.stderr
    import json

    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["settings"]["max_range_m"] == 30
    assert {"tracking", "labels", "samples", "tracks"} <= set(m)
    assert 0.0 <= m["samples"]["general"]["fused"]["accuracy"] <= 1.0
