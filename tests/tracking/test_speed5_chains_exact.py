"""Session-15 speed work on the motion chains (helper SPEED) that must not change a value, bit for
bit: ``MotionChains.moving``'s small-measurement test as one compiled call
(``_moving_vacated_kernel``: the per-chain tests, ``Pose2D.apply`` of the passing chains' reference
points, ``vacated``) against the step-by-step calls (``_moving_small``, kept as the reference), on
random chains and in the front end over a crowded log with ``tracker.pair_span_m`` 0 and 0.55;
``release``'s compiled membership (``_isin_kernel``) against ``np.isin``."""

from __future__ import annotations

import numpy as np
import pytest

from tests.tracking.front_end_dump import front_end_dump
from trackstamp.records import Pose2D
from trackstamp.tracking.chains import MotionChains, _isin_kernel


def _bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("seed", [0, 1])
def test_fused_moving_equals_the_steps(seed):
    """Walking and jittering tracks; scans with returns near the old places, none at all, or many:
    every verdict of the one call equals the step-by-step calls', with and without large ones."""
    rng = np.random.default_rng(seed)
    n_true = n_checked = 0
    for case in range(30):
        large = 1.6 if case % 3 == 0 else 0.0
        ch = MotionChains(0.5, 0.3, 0.15, 0.5, 0.2, 0.8, large_max_radius_m=large)
        ids = np.arange(int(rng.integers(1, 14)))
        pos = rng.uniform(-10, 10, size=(ids.size, 2))
        vel = rng.normal(scale=1.2, size=(ids.size, 2)) * (rng.random((ids.size, 1)) < 0.7)
        stamp = 0.0
        for k in range(80):
            stamp += 1 / 37.5
            ch.tick(1 / 37.5)
            pos = pos + vel / 37.5 + rng.normal(scale=rng.choice([0.005, 0.08]), size=pos.shape)
            updated = rng.random(ids.size) < 0.85
            rows = ch.follow(stamp, ids, updated, pos, rng.uniform(0.05, 1.2, size=ids.size))
            rows = rows[updated & (rows >= 0)]
            pose = Pose2D(*rng.normal(scale=(3.0, 3.0, 1.0)))
            n_pts = int(rng.choice([0, 5, 300]))
            pts = np.concatenate([pose.apply(pos[:n_pts // 10]), rng.uniform(-15, 15, size=(n_pts - n_pts // 10, 2))])
            ch.fused_moving = True
            got = ch.moving(stamp, rows, pts, pose)
            ch.fused_moving = False
            want = ch.moving(stamp, rows, pts, pose)
            assert _bits(got, want), (case, k)
            n_true += int(got.sum())
            n_checked += got.size
    assert n_true > 50 and n_checked - n_true > 50  # both verdicts


def test_isin_kernel_is_numpy_isin():
    rng = np.random.default_rng(5)
    for _ in range(300):
        a = rng.integers(0, 40, size=int(rng.integers(0, 30)))
        b = rng.integers(0, 40, size=int(rng.integers(0, 30)))
        assert _bits(_isin_kernel(a, b), np.isin(a, b))


@pytest.fixture(scope="module")
def crowded_log(tmp_path_factory):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path_factory.mktemp("speed5m") / "crowded"
    write_crowded_log(log, 4.0, seed=37, n_targets=28)
    return log


@pytest.mark.parametrize("pair_span_m", [0.0, 0.55])
def test_front_end_equals_the_steps(crowded_log, monkeypatch, pair_span_m):
    fused = MotionChains.moving
    n = {"calls": 0, "moving": 0}

    def counted(self, stamp_s, rows, pts, pose):
        ok = fused(self, stamp_s, rows, pts, pose)
        n["calls"] += 1
        n["moving"] += int(ok.sum())
        return ok

    monkeypatch.setattr(MotionChains, "moving", counted)
    new = front_end_dump(crowded_log, pair_span_m)
    monkeypatch.setattr(MotionChains, "fused_moving", False)
    old = front_end_dump(crowded_log, pair_span_m)
    assert n["calls"] > 50 and n["moving"] > 20  # the chains' test ran, and passed, by the new path
    assert new == old
