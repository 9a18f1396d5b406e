"""Shared fixtures: where the real logs are, and a seeded RNG whose seed is printed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` beside the repository; the test is skipped when it is absent."""
    if not (SHARED_DATA / "real").is_dir():
        pytest.skip(f"shared data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture
def rng(request) -> np.random.Generator:
    seed = abs(hash(request.node.nodeid)) % (2**31)
    print(f"rng seed {seed}")
    return np.random.default_rng(seed)


@pytest.fixture(scope="session")
def crowded_log_at(tmp_path_factory):
    """A factory of the bench's crowded laser log: ``crowded_log_at(seed, n_targets, duration_s=4.0)``
    writes it once per session under a fresh folder and returns its path (the front-end exactness tests)."""
    from trackstamp.bench.frontend import write_crowded_log

    made: dict = {}

    def make(seed: int, n_targets: int, duration_s: float = 4.0) -> Path:
        key = (seed, n_targets, duration_s)
        if key not in made:
            made[key] = tmp_path_factory.mktemp(f"crowded{seed}") / "crowded"
            write_crowded_log(made[key], duration_s, seed=seed, n_targets=n_targets)
        return made[key]

    return make
