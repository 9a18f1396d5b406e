"""Test helper (not a test module): per-track stamp features drawn from the shipped profile's class
Gaussians, for the labeller's rule tests (hidden and censored cells)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from trackstamp.learning.profile import load_default_profile

COUNTS = {"bike": 40, "pedestrian": 200, "car": 200}


def profile_tracks(seed: int):
    """(profile, features frame in the profile's subset, true class per row): ``COUNTS`` tracks a class."""
    prof = load_default_profile()
    rng = np.random.default_rng(seed)
    z = np.vstack([rng.multivariate_normal(prof.prototypes[c], prof.class_covariances[c], size=n)
                   for c, n in COUNTS.items()])
    x = np.expm1(z * np.array(prof.scaler_scale) + np.array(prof.scaler_mean))  # all four are log features
    f = pd.DataFrame(x, columns=list(prof.feature_subset))
    return prof, f, np.repeat(list(COUNTS), list(COUNTS.values()))
