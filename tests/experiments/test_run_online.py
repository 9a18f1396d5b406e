"""``run_online`` end to end on a tiny simulated log: models retrained while streaming."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from trackstamp.config import TrackstampConfig
from trackstamp.learning.profile import DesignProfile
from trackstamp.pipeline.online import run_online
from trackstamp.sim import simulate_log


def _profile() -> DesignProfile:
    """A hand-made profile: cars big and fast, pedestrians small and slow, bikes in between."""
    return DesignProfile(
        feature_subset=("max_num_cells", "max_speed"), scaler_mean=(28.0, 6.0), scaler_scale=(40.0, 4.0),
        prototypes={"bike": (-0.4, 0.1), "pedestrian": (-0.35, -0.4), "car": (0.8, 0.8)},
        transition_matrix=((0.98, 0.02), (0.003, 0.997)), fusion_weights={"laser": 0.6, "vision": 0.4})


@pytest.fixture(scope="module")
def tiny_log(tmp_path_factory):
    seed = 3101
    print("simulator seed", seed)
    d = tmp_path_factory.mktemp("online") / "log"
    simulate_log(d, scenario="campus", duration_s=30.0, seed=seed, camera=False)
    return d


@pytest.mark.slow
def test_run_online_retrains_while_streaming_and_writes_contract3(tiny_log, tmp_path):
    cfg = TrackstampConfig().updated({"online": {"every_n_tracks": 2, "every_s": 5.0, "min_tracks": 3}})
    out = tmp_path / "run"
    summary = run_online(tiny_log, out, config=cfg, profile=_profile(), groundtruth=tiny_log / "groundtruth.parquet")
    for name in ("tracks.parquet", "observations.parquet", "samples.parquet", "config.yaml", "online.json"):
        assert (out / name).is_file(), name
    s = pd.read_parquet(out / "samples.parquet")
    assert len(s) == summary["n_samples"] > 0
    p = s[["p_bike", "p_pedestrian", "p_car"]].to_numpy()
    assert np.allclose(p.sum(axis=1), 1.0)
    assert summary["retrains"], "no retraining happened"
    assert summary["final_version"] >= 1
    v = s.sort_values("t_s", kind="stable")["model_version"].to_numpy()
    assert np.all(np.diff(v) >= 0)  # versions only move forward in log time
    assert v[0] == 0 and v[-1] >= 1  # the first samples came before any model
    versions = [r["version"] for r in summary["retrains"] if r["ok"]]
    assert versions == sorted(versions)
    # every sample's version existed when it was classified
    assert set(np.unique(v)) <= {0, *versions}
    on = json.loads((out / "online.json").read_text())
    assert on["frame_time_no_fit"]["n"] + on["frame_time_fit_running"]["n"] == summary["n_frames"]
    assert "metrics" in summary
