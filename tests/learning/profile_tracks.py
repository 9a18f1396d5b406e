"""Test helper (not a test module) for the labeller's rule tests (hidden and censored cells): a known
three-class mixture and its anchored EM, and per-track stamp features drawn from the shipped profile's
class Gaussians."""

from __future__ import annotations

import numpy as np
import pandas as pd

from trackstamp.learning.clustering import AnchoredGaussianMixture
from trackstamp.learning.profile import load_default_profile

COUNTS = {"bike": 40, "pedestrian": 200, "car": 200}
MEANS = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 3.0], [0.0, 3.0, -3.0]])
COVS = np.array([np.eye(3) * 0.5] * 3)


def _mixture(n=300, seed=0):
    """(n, 3) samples of the known mixture (``MEANS``, ``COVS``) and their classes."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 3, size=n)
    return MEANS[y] + rng.normal(scale=np.sqrt(0.5), size=(n, 3)), y


def _agm(**kw):
    """The anchored EM on the known mixture's classes."""
    return AnchoredGaussianMixture(MEANS, COVS, prior_strength=20.0, **kw)


def profile_tracks(seed: int):
    """(profile, features frame in the profile's subset, true class per row): ``COUNTS`` tracks a class."""
    prof = load_default_profile()
    rng = np.random.default_rng(seed)
    z = np.vstack([rng.multivariate_normal(prof.prototypes[c], prof.class_covariances[c], size=n)
                   for c, n in COUNTS.items()])
    x = np.expm1(z * np.array(prof.scaler_scale) + np.array(prof.scaler_mean))  # all four are log features
    f = pd.DataFrame(x, columns=list(prof.feature_subset))
    return prof, f, np.repeat(list(COUNTS), list(COUNTS.values()))
