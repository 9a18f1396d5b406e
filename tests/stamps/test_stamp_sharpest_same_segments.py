""""sharpest" compares the two alignments on the same segments: an ICP alignment that left most
segments out must not win by holding fewer cells (stamps/build.py ``_icp_is_sharper``)."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.stamps.build import build_stamp
from trackstamp.stamps.synthetic import synthetic_track


def _sparse_walker(seed: int, every: int, n_scans: int = 120) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """A 0.4 m body walking at 1.4 m/s along x, 8 m from the laser (at the origin): 2 returns a
    scan on its near side, 4 returns every ``every``-th scan (the only ones ICP can align)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_scans) / 37.5
    segs = []
    for k, tk in enumerate(t):
        c = np.array([-3.0 + 1.4 * tk, 8.0])
        n = 4 if k % every == 0 else 2
        ang = -np.pi / 2 + rng.uniform(-0.9, 0.9, n)  # the side facing the laser
        segs.append(c + 0.2 * np.column_stack([np.cos(ang), np.sin(ang)]) + rng.normal(0, 0.01, (n, 2)))
    return segs, np.zeros((n_scans, 2)), t


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_icp_of_the_reference_alone_never_wins(seed: int) -> None:
    segs, origins, t = _sparse_walker(seed, every=10**6)  # only the first scan has 4 returns
    icp = build_stamp(segs, origins, 1.4, stamps_s=t, alignment="icp")
    assert icp.n_used == 1  # ICP cannot align 2-return segments
    best = build_stamp(segs, origins, 1.4, stamps_s=t, alignment="sharpest")
    assert best.n_used == len(segs)  # the motion alignment of every segment is kept
    assert best.stamp.levels[0].sum() > icp.stamp.levels[0].sum()


@pytest.mark.parametrize("seed", [0, 1])
def test_sharpest_judges_icp_on_its_own_segments(seed: int) -> None:
    """ICP aligns one scan in ten, so its stamp has fewer cells than the motion stamp of all
    scans whatever its quality: it may be kept only by being sharper than the motion alignment
    on those same scans."""
    segs, origins, t = _sparse_walker(seed, every=10)
    icp = build_stamp(segs, origins, 1.4, stamps_s=t, alignment="icp")
    mot = build_stamp(segs, origins, 1.4, stamps_s=t, alignment="motion")
    assert icp.n_used < len(segs) // 5 and mot.n_used == len(segs)
    best = build_stamp(segs, origins, 1.4, stamps_s=t, alignment="sharpest")
    sel = np.asarray(icp.used)
    if best.n_used == icp.n_used:  # ICP kept: it must be sharper than motion on its own scans
        pts_icp = np.concatenate([a for a, u in zip(icp.aligned_ref, sel, strict=True) if u])
        pts_mot = np.concatenate([a for a, u in zip(mot.aligned_ref, sel, strict=True) if u])
        cells = [np.unique(np.floor(p / 0.15).astype(int), axis=0).shape[0] for p in (pts_icp, pts_mot)]
        assert cells[0] < cells[1]
    else:
        assert best.n_used == len(segs)


@pytest.mark.parametrize("seed", [3, 4])
def test_sharpest_still_keeps_icp_on_a_car(seed: int) -> None:
    tr = synthetic_track("car", np.random.default_rng(seed), n_scans=60)
    icp = build_stamp(tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps, stamps_s=tr.stamps_s,
                      alignment="icp")
    best = build_stamp(tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps, stamps_s=tr.stamps_s,
                       alignment="sharpest")
    assert best.n_used == icp.n_used == len(tr.segments_odom)
    assert np.array_equal(best.stamp.levels[0], icp.stamp.levels[0])
