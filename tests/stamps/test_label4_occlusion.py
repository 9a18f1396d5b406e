"""Occluded segment edges (``stamps.features.occluded_edges``) and a track's share of them
(``occluded_fraction``, the viewing-quality feature ``occluded_frac``): a segment whose neighbouring
beam hits something nearer, or that ends at the edge of the field of view, is seen only in part."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from trackstamp.config import StampConfig
from trackstamp.pipeline.labelling import StampCollector
from trackstamp.sim.laser import LaserSpec, cast_rays
from trackstamp.stamps.features import (
    VIEW_FEATURE_NAMES,
    occluded_edges,
    occluded_edges_packed,
    occluded_fraction,
)
from trackstamp.tracking.tracker import TrackSummary


def test_an_edge_is_occluded_only_by_something_nearer_or_the_field_of_view() -> None:
    r = np.full(100, 20.0)
    r[40:46] = 10.0  # the object
    r[39] = 5.0  # something nearer beside its first edge
    r[46] = 10.1  # its own background, farther: its last edge is free
    r[70:75] = 10.0
    r[69], r[75] = np.inf, np.nan  # no return beside it: nothing hides it
    r[95:] = 8.0  # at the edge of the field of view
    got = occluded_edges(r, np.array([40, 70, 95, 0]), np.array([45, 74, 99, 3]))
    assert got.tolist() == [True, False, True, True]
    r[39] = 9.8  # nearer, but within the margin (the same surface): free
    assert not occluded_edges(r, [40], [45], margin_m=0.3)[0]
    assert occluded_edges(r, [40], [45], margin_m=0.1)[0]


def test_the_packed_kernel_gives_the_same_flags(rng) -> None:
    for _ in range(50):
        r = rng.uniform(0.5, 30.0, size=181)
        r[rng.random(181) < 0.1] = np.inf
        r[rng.random(181) < 0.05] = 0.0
        n = int(rng.integers(0, 12))
        first = rng.integers(0, 181, size=n)
        last = np.minimum(first + rng.integers(0, 8, size=n), 180)
        beams = [rng.permutation(np.arange(a, b + 1)) for a, b in zip(first, last, strict=True)]
        counts = np.array([len(b) for b in beams] + [0], dtype=np.int64)  # and an empty segment
        packed = np.concatenate(beams + [np.zeros(0, dtype=np.int64)]).astype(np.int64)
        got = occluded_edges_packed(r, packed, counts)
        assert got[:-1].tolist() == occluded_edges(r, first, last).tolist()
        assert not got[-1]
    with pytest.raises(ValueError, match="counts"):
        occluded_edges_packed(np.ones(10), np.array([1, 2]), np.array([3]))


def test_bad_beams_raise() -> None:
    with pytest.raises(ValueError, match="beams"):
        occluded_edges(np.ones(10), [3], [2])
    with pytest.raises(ValueError, match="beams"):
        occluded_edges(np.ones(10), [0], [10])


def _scan(walls):
    """Exact ranges and hit ids of one simulated scan (0.5 deg over 180 deg) of wall segments
    ((x0, y0, x1, y1) in the laser frame, id = their index)."""
    w = np.asarray(walls, dtype=np.float64)
    none = np.zeros((0, 2))
    return cast_rays(LaserSpec(), w[:, :2], w[:, 2:], np.arange(len(w)), none, np.zeros(0), np.zeros(0, dtype=np.int64))


def test_a_car_behind_a_parked_car_is_occluded_in_a_simulated_scan() -> None:
    ang = LaserSpec().angles_rad
    rear = (30.0, -0.9, 30.0, 0.9)  # a car's rear, 1.8 m wide, 30 m straight ahead
    parked = (12.0, 0.0, 12.0, 1.5)  # a parked car's side at 12 m, hiding the rear's left half
    ranges, hit = _scan([rear, parked])
    beams = np.flatnonzero(hit == 0)
    assert beams.size >= 2
    assert ang[beams.max()] < np.arctan2(0.9, 30.0) - 0.01  # part of the rear is hidden
    assert occluded_edges(ranges, [beams.min()], [beams.max()])[0]
    ranges, hit = _scan([rear])
    beams = np.flatnonzero(hit == 0)
    assert not occluded_edges(ranges, [beams.min()], [beams.max()])[0]  # in full view


def test_the_share_counts_only_segments_with_returns() -> None:
    segs = [np.zeros((3, 2)), np.empty((0, 2)), np.zeros((1, 2)), np.zeros((2, 2))]
    assert occluded_fraction(segs, [True, True, False, True]) == pytest.approx(2 / 3)
    assert np.isnan(occluded_fraction(segs, None))  # a front end without flags
    assert np.isnan(occluded_fraction(segs, [True, False]))  # flags that do not match
    assert np.isnan(occluded_fraction([np.empty((0, 2))], [True]))


def _walker_buffer(flags=None):
    """A stand-in for the front end's ``TrackBuffer``: a walker's segments, with or without flags."""
    rng = np.random.default_rng(21)
    t = np.arange(40) * 0.1
    buf = SimpleNamespace(track_id=7, points_odom_m=[], sensor_odom_m=[], stamps_s=[], max_speed_mps=1.4)
    for tk in t:
        buf.points_odom_m.append(np.array([10.0 + 1.4 * tk, 5.0]) + rng.normal(scale=0.05, size=(5, 2)))
        buf.sensor_odom_m.append(np.zeros(2))
        buf.stamps_s.append(float(tk))
    if flags is not None:
        buf.edge_occluded = list(flags)
    return buf


def test_the_collector_records_the_share_and_nan_without_flags() -> None:
    summary = TrackSummary(7, 0.0, 3.9, 40, 40, 0.99, True, 1.4)
    col = StampCollector(StampConfig())
    col(summary, _walker_buffer([k % 4 == 0 for k in range(40)]))
    f = col.feature_frame()
    assert list(f.columns[-len(VIEW_FEATURE_NAMES):]) == list(VIEW_FEATURE_NAMES)
    assert f.loc[7, "occluded_frac"] == pytest.approx(0.25)
    bare = StampCollector(StampConfig())
    bare(summary, _walker_buffer())  # a front end that keeps no flags
    g = bare.feature_frame()
    assert np.isnan(g.loc[7, "occluded_frac"])
    np.testing.assert_array_equal(f.drop(columns="occluded_frac").to_numpy(), g.drop(columns="occluded_frac").to_numpy())
