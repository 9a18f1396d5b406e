"""The Stone Soup peer of the tracking benchmark is reproducible from its seed."""

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("stonesoup")

from trackstamp.bench.tracking import _run_stonesoup  # noqa: E402
from trackstamp.config import TrackerConfig  # noqa: E402
from trackstamp.tracking.synthetic import make_scene  # noqa: E402


def test_same_seed_same_tracks_and_global_generator_untouched():
    scene = make_scene(n_targets=6, duration_s=0.6, seed=3)
    np.random.seed(11)
    before = np.random.get_state()[1].copy()
    _, a = _run_stonesoup(scene, TrackerConfig(), seed=5)
    assert np.array_equal(np.random.get_state()[1], before)
    _, b = _run_stonesoup(scene, TrackerConfig(), seed=5)
    assert len(a) > 0 and a.track_id.nunique() >= 3
    pd.testing.assert_frame_equal(a, b)
