"""Session-16 speed work on the front end's split path (helper SPEED2) that must not change a value,
bit for bit: where numpy's ``arctan2`` differs from libm's but its ``hypot`` does not (this project's
AVX-512 machine: ``features.laser.AXIS_EXTENTS_EXACT`` False, ``frontend._HYPOT_EXACT`` True),
``FrontEnd._track_rows`` runs ``_tracks_split_kernel`` (one call; numpy's ``arctan2`` and the tail
after it only when a row needs the principal axis) instead of three calls with numpy's ``hypot``
between them. Over a crowded log, ``tracker.pair_span_m`` 0 and 0.55: every output (observations,
velocities, samples, held headings, the buffers handed over at each track's end) equals the
three-call path's and the step-by-step calls' (``heading_extents_reference``).
"""

from __future__ import annotations

import numpy as np
import pytest

import trackstamp.pipeline.frontend as fem
from tests.pipeline.test_speed5_frontend_exact import _run, _same

pytestmark = pytest.mark.skipif(not fem._HYPOT_EXACT, reason="the compiled hypot differs from numpy's here: "
                                "the one-call split path never runs")


@pytest.fixture(scope="module")
def crowded_log(crowded_log_at):
    return crowded_log_at(31, 26)


def _counted(monkeypatch) -> dict:
    """Counts of ``_tracks_split_kernel``'s calls (since session 20 through ``_tracks_split_into``) and of
    those that needed numpy's ``arctan2``."""
    calls = {"one": 0, "axis": 0}
    kernel = fem._tracks_split_into

    def counted(*a):
        out = kernel(*a)
        calls["one"] += 1
        calls["axis"] += not out
        return out

    monkeypatch.setattr(fem, "_tracks_split_into", counted)
    return calls


@pytest.mark.parametrize("pair_span_m", [0.0, 0.55])
def test_one_call_split_path_matches_the_three_calls_and_the_stepwise_calls(crowded_log, monkeypatch, pair_span_m):
    with monkeypatch.context() as mp:
        calls = _counted(mp)
        one = _run(crowded_log, "fast", pair_span_m, mp)
    assert calls["one"] > 100 and 0 < calls["axis"] < calls["one"]  # both branches ran
    frames = [f for f in one if isinstance(f[0], int) and len(f) == 6]
    samples = [s for f in frames for s in f[4]]
    assert sum(len(f[2]) for f in frames) > 1000 and len(samples) > 50
    assert any(np.isnan(s[5]).all() for s in samples) and any(np.isfinite(s[5]).all() for s in samples)
    with monkeypatch.context() as mp:
        mp.setattr(fem.FrontEnd, "split_one_call", False)
        three = _run(crowded_log, "fast", pair_span_m, mp)
    assert _same(one, three)
    assert _same(one, _run(crowded_log, "stepwise", pair_span_m, monkeypatch))


def test_one_call_split_path_alternating_with_the_stepwise_calls(crowded_log, monkeypatch):
    """Both read and write the one heading store and extents pool: alternating gives the same values."""
    assert _same(_run(crowded_log, "mixed", 0.0, monkeypatch), _run(crowded_log, "stepwise", 0.0, monkeypatch))


def test_hypot_check_sees_a_differing_hypot(monkeypatch):
    """The import-time check is a real comparison: a compiled hypot off by one ulp fails it."""
    def off(x, y, out):
        out[:] = np.nextafter(np.hypot(x, y), np.inf)

    monkeypatch.setattr(fem, "_hypot_rows", off)
    assert not fem._hypot_exact()
