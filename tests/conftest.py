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
