"""The online trainer: fits in the background, never blocks the caller, swaps models whole."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import pytest

from trackstamp.pipeline.online import OnlineTrainer


@dataclass(frozen=True)
class _Model:
    version_tag: int
    n_seen: int


class _SlowFit:
    """A stand-in estimator fit: waits until released (or sleeps), then returns a model."""

    def __init__(self, gate: threading.Event | None = None, sleep_s: float = 0.0, fail_on: int | None = None):
        self.gate = gate
        self.sleep_s = sleep_s
        self.fail_on = fail_on
        self.calls = 0
        self.started = threading.Event()

    def __call__(self, data):
        self.calls += 1
        self.started.set()
        if self.gate is not None:
            assert self.gate.wait(timeout=20.0)
        time.sleep(self.sleep_s)
        if self.fail_on == self.calls:
            raise RuntimeError("stand-in failure")
        return _Model(self.calls, data)


def test_front_end_loop_keeps_going_while_a_slow_fit_runs():
    gate = threading.Event()
    fit = _SlowFit(gate)
    tr = OnlineTrainer(fit, every_n_tracks=2, every_s=1e9, min_tracks=2)
    try:
        tr.track_finished(2)
        assert tr.maybe_retrain(0.0, lambda: 2)
        assert fit.started.wait(5.0)
        # the fit is blocked on the gate: the loop must run on, seeing the old models
        n_loops = 0
        for k in range(200):
            tr.track_finished()
            tr.maybe_retrain(0.1 * k, lambda k=k: k)  # due, but busy: skipped, not queued
            v, m = tr.current
            assert (v, m) == (0, None)
            n_loops += 1
        assert n_loops == 200 and tr.busy and tr.n_skipped_busy > 0
        assert fit.calls == 1
        gate.set()
        assert tr.wait(10.0)
        v, m = tr.current
        assert v == 1 and m == _Model(1, 2)
        # the next due trigger starts the next fit
        assert tr.maybe_retrain(100.0, lambda: 99)
        assert tr.wait(10.0)
        assert tr.current == (2, _Model(2, 99))
        assert [r.version for r in tr.history] == [1, 2]
    finally:
        gate.set()
        tr.close()


def test_readers_never_see_a_half_swapped_model():
    """Many swaps while a reader thread checks that version and model always belong together."""
    fit = _SlowFit(sleep_s=0.001)
    tr = OnlineTrainer(fit, every_n_tracks=1, every_s=1e9, min_tracks=1)
    bad = []
    stop = threading.Event()

    def reader():
        while not stop.is_set():
            v, m = tr.current
            if m is not None and m.version_tag != v:
                bad.append((v, m))

    th = threading.Thread(target=reader)
    th.start()
    try:
        for k in range(30):
            tr.track_finished()
            tr.maybe_retrain(float(k), lambda k=k: k)
            tr.wait(5.0)
    finally:
        stop.set()
        th.join()
        tr.close()
    assert not bad
    assert tr.current[0] == 30


def test_schedule_by_tracks_and_by_log_time():
    fit = _SlowFit()
    tr = OnlineTrainer(fit, every_n_tracks=5, every_s=30.0, min_tracks=3)
    try:
        tr.track_finished(2)
        assert not tr.maybe_retrain(0.0, lambda: 0)  # fewer than min_tracks
        tr.track_finished(1)
        assert tr.maybe_retrain(1.0, lambda: 1)  # first training as soon as min_tracks
        tr.wait()
        tr.track_finished(1)
        assert not tr.maybe_retrain(2.0, lambda: 2)  # 1 new track, 1 s: not due
        assert tr.maybe_retrain(31.5, lambda: 3)  # 30 s of log time since the last one
        tr.wait()
        tr.track_finished(5)
        assert tr.maybe_retrain(32.0, lambda: 4)  # 5 new tracks
        tr.wait()
        assert not tr.maybe_retrain(100.0, lambda: 5)  # time passed but no new track
        tr.track_finished(5)
        tr.freeze()
        assert not tr.maybe_retrain(200.0, lambda: 6)
        assert tr.current[0] == 3
    finally:
        tr.close()


def test_a_failed_fit_keeps_the_old_models():
    fit = _SlowFit(fail_on=2)
    tr = OnlineTrainer(fit, every_n_tracks=1, every_s=1e9, min_tracks=1)
    try:
        tr.track_finished()
        tr.maybe_retrain(0.0, lambda: 0)
        tr.wait()
        tr.track_finished()
        tr.maybe_retrain(1.0, lambda: 1)
        tr.wait()
        assert tr.current == (1, _Model(1, 0))
        assert [r.ok for r in tr.history] == [True, False]
    finally:
        tr.close()


@pytest.mark.parametrize("sleep_s", [0.3])
def test_maybe_retrain_returns_before_the_fit_ends(sleep_s):
    fit = _SlowFit(sleep_s=sleep_s)
    tr = OnlineTrainer(fit, every_n_tracks=1, every_s=1e9, min_tracks=1)
    try:
        tr.track_finished()
        t = time.perf_counter()
        assert tr.maybe_retrain(0.0, lambda: 0)
        returned_after = time.perf_counter() - t
        assert tr.current[0] == 0  # the call did not wait for the swap
        tr.wait()
        assert tr.current[0] == 1
        assert returned_after < tr.history[0].fit_wall_s
    finally:
        tr.close()
