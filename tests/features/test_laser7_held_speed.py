"""The held maximum speed (features/laser_speed.py HeldSpeedMax): the laser feature max_speed
with samples.max_speed_hold_s > 0."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.features.laser_speed import HeldSpeedMax


def _reference(t, v, hold_s):
    """Per scan e: max over e' <= e of min(v[k] for t[e'] - hold_s <= t[k] <= t[e'])."""
    lows = [min(v[k] for k in range(e + 1) if t[k] >= t[e] - hold_s) for e in range(len(v))]
    return np.maximum.accumulate(lows)


@pytest.mark.parametrize("hold_s", [0.0, 0.1, 0.5, 2.0])
def test_matches_the_definition_fed_in_pieces(hold_s):
    """Fed a growing track a few scans at a time (as the samples are), with uneven scan gaps, it
    gives the brute-force definition at every length; hold 0 is the running max."""
    rng = np.random.default_rng(23)
    t = list(np.cumsum(rng.uniform(0.02, 0.04, 300)))
    v = list(rng.exponential(1.3, 300))
    want = _reference(t, v, hold_s)
    h = HeldSpeedMax()
    n = 0
    while n < len(v):
        n = min(len(v), n + int(rng.integers(1, 9)))
        assert h.update(t[:n], v[:n], hold_s) == want[n - 1]
    if hold_s == 0.0:
        np.testing.assert_array_equal(want, np.maximum.accumulate(v))
    assert len(h) == 300


def test_short_spike_does_not_set_it():
    """A walker at 1.4 m/s whose tracker speed jumps to 6 m/s for 5 scans (0.13 s) and to 3 m/s
    for 10: the running max keeps 6, the held max (0.5 s) stays at 1.4; a bike that keeps 4 m/s
    for a second gets 4."""
    t = list(np.arange(200) / 37.5)
    walker = [1.4] * 200
    walker[50:55] = [6.0] * 5
    walker[120:130] = [3.0] * 10
    assert HeldSpeedMax().update(t, walker, 0.0) == 6.0
    assert HeldSpeedMax().update(t, walker, 0.5) == 1.4
    bike = [1.0] * 200
    bike[80:118] = [4.0] * 38
    assert HeldSpeedMax().update(t, bike, 0.5) == 4.0


def test_empty_and_bad_input():
    h = HeldSpeedMax()
    assert h.update([], [], 0.5) == 0.0
    with pytest.raises(ValueError):
        h.update([0.0], [1.0, 2.0], 0.5)
    with pytest.raises(ValueError):
        h.update([0.0], [1.0], -1.0)
    h.update([0.0, 0.1], [1.0, 2.0], 0.5)
    with pytest.raises(ValueError):
        h.update([0.0], [1.0], 0.5)  # fewer scans than seen: not the same track
