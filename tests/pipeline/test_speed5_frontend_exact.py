"""Session-15 speed work on the front end's own per-scan work (helper SPEED) that must not change a
value, bit for bit:

- ``FrontEnd._track_rows``'s split path (``_tracks_head_kernel``, numpy's ``hypot`` / ``arctan2`` /
  ``cos`` / ``sin``, ``_tracks_tail_kernel``: where ``features.laser.AXIS_EXTENTS_EXACT`` is False,
  as on AVX-512 CPUs, the step-by-step calls ran every scan until now) against the step-by-step
  calls (``velocities``, ``_buffer``, ``_history`` with ``heading_extents_reference``) over a
  crowded log, ``tracker.pair_span_m`` 0 and 0.55: observations, velocities, samples, the buffers
  handed over at every track's end with their held headings; the two paths also alternating;
  and against the one-kernel path where this CPU has it;
- the held headings in one store (``HeadingStore``), which ``TrackBuffer.heading_odom`` reads.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import trackstamp.pipeline.frontend as fem
from trackstamp.pipeline.frontend import HeadingStore, TrackBuffer


def _same(a, b) -> bool:
    """Equal, arrays bit for bit (NaN included), floats by value and type."""
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.shape == b.shape and a.dtype == b.dtype
                and a.tobytes() == b.tobytes())
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float):
        return isinstance(b, float) and (np.float64(a).tobytes() == np.float64(b).tobytes())
    return a == b


@pytest.fixture(scope="module")
def crowded_log(tmp_path_factory):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path_factory.mktemp("speed5") / "crowded"
    write_crowded_log(log, 4.0, seed=23, n_targets=26)
    return log


def _run(log, mode: str, pair_span_m: float, monkeypatch, exact: bool | None = False,
         calls: dict | None = None) -> list:
    """Every output of the front end over ``log``: ``mode`` "fast" (``_track_rows``), "stepwise"
    (it always declines) or "mixed" (it declines every third scan); ``exact``: the value of
    ``AXIS_EXTENTS_EXACT`` the front end sees (False: the split path; None: this CPU's)."""
    from trackstamp.config import TrackstampConfig

    from .rows_modes import front_end_in_mode

    if exact is not None:
        monkeypatch.setattr(fem._laser, "AXIS_EXTENTS_EXACT", exact)
    ended = []

    def on_end(summary, buf):
        ended.append((summary.track_id, summary.persistent, summary.n_scans, None if buf is None else (
            [p.copy() for p in buf.points_odom_m], [s.copy() for s in buf.sensor_odom_m], list(buf.stamps_s),
            buf.max_speed_mps, None if buf.heading_odom is None else buf.heading_odom.copy(), buf.history.copy())))

    cfg = TrackstampConfig().updated({"tracker": {"pair_span_m": pair_span_m}})
    out = []
    with front_end_in_mode(log, cfg, mode, on_end, calls) as (lg, fe):
        for fr in lg.frames():
            r = fe.process(fr)
            out.append((r.frame_index, r.stamp_s, [(o.track_id, o.segment.points_base_m.copy(), o.speed_mps,
                                                    o.redetected, o.persistency) for o in r.observations],
                        r.velocities_base_mps.copy(),
                        [(s.track_id, s.points_base_m.copy(), s.speed_mps, s.max_speed_mps, s.velocity_base_mps.copy(),
                          s.heading_base.copy(), s.history.copy()) for s in r.samples],
                        sorted((tid, None if b.heading_odom is None else b.heading_odom.copy())
                               for tid, b in fe.buffers.items())))
        fe.finish()
    return out + ended


@pytest.mark.parametrize("pair_span_m", [0.0, 0.55])
def test_split_path_matches_the_stepwise_calls(crowded_log, monkeypatch, pair_span_m):
    calls: dict = {}
    fast = _run(crowded_log, "fast", pair_span_m, monkeypatch, calls=calls)
    ref = _run(crowded_log, "stepwise", pair_span_m, monkeypatch)
    frames = [f for f in fast if isinstance(f[0], int) and len(f) == 6]
    assert sum(len(f[2]) for f in frames) > 1000 and calls["fast"] > 100  # observed, by the split path
    samples = [s for f in frames for s in f[4]]
    assert len(samples) > 50
    assert any(np.isnan(s[5]).all() for s in samples)  # segments without a heading: the principal axis
    assert any(np.isfinite(s[5]).all() for s in samples)  # and with one
    assert any(e[3] is not None and e[3][4] is not None for e in fast[len(frames):])  # headings were held
    assert _same(fast, ref)


def test_split_path_alternating_with_the_stepwise_calls(crowded_log, monkeypatch):
    """Both paths read and write the one heading store: alternating them gives the same values."""
    assert _same(_run(crowded_log, "mixed", 0.0, monkeypatch), _run(crowded_log, "stepwise", 0.0, monkeypatch))


def test_split_path_matches_the_one_kernel_path(crowded_log, monkeypatch):
    """Where this CPU's libm gives numpy's values, the one-kernel path runs by default: the split
    path gives its values too."""
    from trackstamp.features import laser

    if not laser.AXIS_EXTENTS_EXACT:
        pytest.skip("this CPU's numpy hypot / arctan2 differ from libm's: the one-kernel path never runs here")
    assert _same(_run(crowded_log, "fast", 0.0, monkeypatch), _run(crowded_log, "fast", 0.0, monkeypatch, exact=None))


def test_heading_store_rows():
    store = HeadingStore(capacity=2)
    slots = [store.acquire() for _ in range(5)]  # grown twice
    assert sorted(slots) == list(range(5)) and store.rows.shape[0] >= 5
    assert all(store.get(s) is None for s in slots)
    store.rows[slots[3]] = (0.6, -0.8)
    got = store.get(slots[3])
    assert _same(got, np.array([0.6, -0.8]))
    got[0] = 9.0  # a copy: the store keeps its row
    assert store.rows[slots[3], 0] == 0.6
    held = store.release(slots[3])
    assert _same(held, np.array([0.6, -0.8])) and store.get(slots[3]) is None
    assert store.acquire() == slots[3]  # the freed row is used again, NaN


def test_track_buffer_reads_the_store():
    store = HeadingStore()
    buf = TrackBuffer(7)
    assert buf.heading_odom is None
    buf.heading_odom = np.array([1.0, 0.0])  # a buffer of no front end holds its own value
    assert _same(buf.heading_odom, np.array([1.0, 0.0]))
    buf = TrackBuffer(8, store=store, heading_slot=store.acquire())
    assert buf.heading_odom is None
    store.rows[buf.heading_slot] = (math.sqrt(0.5), math.sqrt(0.5))
    assert _same(buf.heading_odom, np.array([math.sqrt(0.5), math.sqrt(0.5)]))
    buf.heading_odom = np.array([0.0, -1.0])  # written through to the store
    assert _same(store.rows[buf.heading_slot], np.array([0.0, -1.0]))
    assert "store" not in repr(buf)
