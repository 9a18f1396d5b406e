"""Fig. 6's design-prior EM with a Dirichlet prior on its mixing weights (``fig6_weight_prior_strength``).

Max speed alone: bikes and cars have the same speeds, so the likelihood is flat along how the fast
tracks are shared between those two components, and free weights wander along that ridge with
the sample (on the tuning pairs the car weight came out 0.08 / 0.11 for a 0.43 / 0.44 share).
The weight prior pins them to the design shares."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from trackstamp.learning.clustering import (
    AnchoredGaussianMixture,
    class_gaussians,
    cluster_accuracy,
)
from trackstamp.learning.selection import (
    DESIGN_PRIOR_EM,
    standardise,
    subset_accuracy,
    subset_search,
)

CLASSES = ("bike", "car", "pedestrian")
SHARES = (0.08, 0.47, 0.45)


def draw(seed: int, n: int = 600) -> tuple[np.ndarray, np.ndarray]:
    """One feature: walkers slow, bikes and cars equally fast (cars a little more spread)."""
    rng = np.random.default_rng(seed)
    nb, nc = int(SHARES[0] * n), int(SHARES[1] * n)
    npd = n - nb - nc
    x = np.concatenate([rng.normal(1.0, 0.3, nb), rng.normal(1.0, 0.35, nc), rng.normal(-1.0, 0.3, npd)])
    y = np.array(["bike"] * nb + ["car"] * nc + ["pedestrian"] * npd, dtype=object)
    return x[:, None], y


def fitted_weights(seed: int, weight_tau: float) -> np.ndarray:
    design = class_gaussians(*draw(1), CLASSES, reg=1e-3)
    x, _ = draw(seed)
    z, zm, zs = standardise(x)
    mu, cov, w = design
    gm = AnchoredGaussianMixture((mu - zm) / zs, cov / np.outer(zs, zs)[None], w, prior_strength=100.0,
                                 weight_prior_strength=weight_tau).fit(z)
    return gm.weights_


@pytest.mark.parametrize("seed", [2, 3, 4, 5])
def test_weight_prior_keeps_the_design_shares_on_a_flat_ridge(seed: int) -> None:
    print("seed", seed)
    pinned = fitted_weights(seed, 100.0)
    assert np.abs(pinned - np.array(SHARES)).max() < 0.05, pinned
    # the walkers' weight is identified by the data with or without the prior
    assert fitted_weights(seed, 0.0)[2] == pytest.approx(pinned[2], abs=0.03)


def test_free_weights_wander_along_the_ridge() -> None:
    free = np.array([fitted_weights(s, 0.0) for s in (2, 3, 4, 5)])
    pinned = np.array([fitted_weights(s, 100.0) for s in (2, 3, 4, 5)])
    # the bike / car split moves far more over samples without the prior than with it
    assert np.ptp(free[:, 0]) > 3 * np.ptp(pinned[:, 0])


def test_the_search_passes_the_weight_prior_to_the_mixture() -> None:
    mu, cov, _ = class_gaussians(*draw(1), CLASSES, reg=1e-3)
    design = (mu, cov, np.array([0.3, 0.25, 0.45]))  # wrong bike / car shares, which a strong prior imposes
    x, y = draw(3)
    feats = pd.DataFrame(x, columns=["s"])
    z, zm, zs = standardise(x)
    got = []
    for tau_w in (0.0, 1e5):
        t = subset_search(feats, y, names=("s",), n_jobs=1, methods=(DESIGN_PRIOR_EM,), design_gaussians=design,
                          design_prior_strength=100.0, design_weight_prior_strength=tau_w)
        gm = AnchoredGaussianMixture((mu - zm) / zs, cov / np.outer(zs, zs)[None], design[2], prior_strength=100.0,
                                     weight_prior_strength=tau_w).fit(z)
        got.append(subset_accuracy(t, ("s",), DESIGN_PRIOR_EM))
        assert got[-1] == cluster_accuracy(y, gm.predict(z))
    assert got[1] < got[0] - 0.05, got  # 30 % of the tracks forced into the bike component
    with pytest.raises(ValueError, match="design_weight_prior_strength"):
        subset_search(feats, y, names=("s",), n_jobs=1, methods=(DESIGN_PRIOR_EM,), design_gaussians=design,
                      design_weight_prior_strength=-1.0)
