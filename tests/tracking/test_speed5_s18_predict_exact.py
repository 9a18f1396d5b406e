"""Session-18 speed work inside the split prediction (helper SPEED5) that must not change a value,
bit for bit: ``motion_model._predict_split_kernel`` stores a block's normals by kind (speed, turn,
x, y: one row each) instead of particle by particle (the same draws in the same order, the same
operations). Checked against the session-17 kernel (kept here as the reference) on every
prediction of a crowded front-end stream (particles and generator state), on odd particle counts
around the block size, and for the cases the kernel declines.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

import trackstamp.tracking.motion_model as mm
from trackstamp.tracking.motion_model import _SPLIT_BLOCK, _SPLIT_MAX_HEADING, TRIG_DIM, _normal


@njit(inline="always", error_model="numpy")
def _arithmetic_reference(a, nz, n, dt_s, accel_step, turn_step, jitter, max_speed,
                          max_turn):  # pragma: no cover - compiled
    """Session 17's ``_split_arithmetic``: the normals particle by particle (4 each)."""
    two_pi = 2.0 * np.pi
    for i in range(n):
        b = TRIG_DIM * i
        q = 4 * i
        h0 = a[b + 2]
        v0 = a[b + 3]
        w0 = a[b + 4]
        c0 = a[b + 5]
        s0 = a[b + 6]
        v1 = nz[q] * accel_step + v0
        w1 = nz[q + 1] * turn_step + w0
        w1 = min(max(w1, -max_turn), max_turn)
        rev = v1 < 0
        h0 = h0 + np.pi if rev else h0
        c0 = -c0 if rev else c0
        s0 = -s0 if rev else s0
        v1 = min(abs(v1), max_speed)
        v = (abs(v0) + v1) * 0.5
        dh = ((w0 + w1) * 0.5) * dt_s
        half = 0.5 * dh
        x2 = half * half
        ch = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24 + x2 * (-1.0 / 720 + x2 * (1.0 / 40320))))
        sinc = 1.0 + x2 * (-1.0 / 6 + x2 * (1.0 / 120 + x2 * (-1.0 / 5040 + x2 * (1.0 / 362880))))
        sh = half * sinc
        cm = c0 * ch - s0 * sh
        sm = s0 * ch + c0 * sh
        chord = sinc * (v * dt_s)
        a[b] = (cm * chord + a[b]) + nz[q + 2] * jitter
        a[b + 1] = (sm * chord + a[b + 1]) + nz[q + 3] * jitter
        h1 = h0 + dh + np.pi
        h1 = h1 + two_pi if h1 < 0.0 else (h1 - two_pi if h1 >= two_pi else h1)
        a[b + 2] = h1 - np.pi
        a[b + 3] = v1
        a[b + 4] = w1
        a[b + 5] = cm * ch - sm * sh
        a[b + 6] = sm * ch + cm * sh


@njit(cache=False, error_model="numpy")
def _split_reference(a, state, dt_s, accel_step, turn_step, jitter, max_speed,
                     max_turn):  # pragma: no cover - compiled
    """Session 17's ``_predict_split_kernel``."""
    n = a.shape[0]
    if not (max_turn * dt_s < 0.198 and math.isfinite(turn_step)):
        return False
    flat = a.reshape(n * TRIG_DIM)
    bad = 0
    for i in range(n):
        bad += (not abs(flat[TRIG_DIM * i + 4]) <= max_turn) | (not abs(flat[TRIG_DIM * i + 2]) <= _SPLIT_MAX_HEADING)
    if bad:
        return False
    nz = np.empty(4 * _SPLIT_BLOCK)
    s = state[0]
    for lo in range(0, n, _SPLIT_BLOCK):
        hi = min(n, lo + _SPLIT_BLOCK)
        for k in range(4 * (hi - lo)):
            s, nz[k] = _normal(s)
        _arithmetic_reference(flat[TRIG_DIM * lo:TRIG_DIM * hi], nz, hi - lo, dt_s, accel_step, turn_step, jitter,
                              max_speed, max_turn)
    state[0] = s
    return True


def _both(a: np.ndarray, state: np.ndarray, *args) -> tuple[bool, bool]:
    """Run the kernel and the reference on copies; assert equal outputs and states bit for bit."""
    a_new, a_old = a.copy(), a.copy()
    s_new, s_old = state.copy(), state.copy()
    ok_new = mm._predict_split_kernel(a_new, s_new, *args)
    ok_old = _split_reference(a_old, s_old, *args)
    assert ok_new == ok_old
    assert a_new.tobytes() == a_old.tobytes() and s_new.tobytes() == s_old.tobytes()
    return ok_new, ok_old


@pytest.fixture(scope="module")
def stream_calls(tmp_path_factory):
    """The inputs of every split prediction of the front end over a seeded crowded log."""
    from trackstamp.bench.frontend import stream_front_end, write_crowded_log

    log = tmp_path_factory.mktemp("speed5s18") / "crowded"
    write_crowded_log(log, 3.0, seed=11, n_targets=24)
    calls = []
    kernel = mm._predict_split_kernel

    def recording(*a):
        calls.append(tuple(x.copy() if isinstance(x, np.ndarray) else x for x in a))
        return kernel(*a)

    mm._predict_split_kernel = recording
    try:
        stream_front_end(log, timed_stages=False)
    finally:
        mm._predict_split_kernel = kernel
    return calls


def test_stream_predictions_bit_for_bit(stream_calls):
    assert len(stream_calls) > 50
    sizes = [a[0].shape[0] for a in stream_calls]
    assert max(sizes) > 4 * _SPLIT_BLOCK and any(s % _SPLIT_BLOCK for s in sizes)  # several blocks, a partial one
    taken = sum(_both(a[0], a[1], *a[2:])[0] for a in stream_calls)
    assert taken == len(stream_calls)  # the fast path ran on every scan of the stream


@pytest.mark.parametrize("n", [0, 1, 7, _SPLIT_BLOCK - 1, _SPLIT_BLOCK, _SPLIT_BLOCK + 1, 3 * _SPLIT_BLOCK + 5])
def test_particle_counts_bit_for_bit(n):
    rng = np.random.default_rng(1800 + n)
    parts = np.zeros((n, 5))
    parts[:, :2] = rng.normal(0.0, 10.0, (n, 2))
    parts[:, 2] = rng.uniform(-np.pi, np.pi, n)
    parts[:, 3] = rng.uniform(0.0, 3.0, n)
    parts[:, 4] = rng.uniform(-2.0, 2.0, n)
    a = np.ascontiguousarray(mm.with_trig(parts))
    state = mm.generator_state(n)
    for dt in (0.0267, 0.0533):  # one scan, and a missed one
        sq = math.sqrt(dt)
        assert _both(a, state, dt, 2.0 * sq, 1.0 * sq, 0.1 * sq, 20.0, 2.0)[0]


def test_declined_inputs_equal():
    """A turn rate beyond the bound, a NaN heading, a long gap: both decline, nothing drawn or written."""
    rng = np.random.default_rng(18)
    parts = np.zeros((300, 5))
    parts[:, 2] = rng.uniform(-np.pi, np.pi, 300)
    base = np.ascontiguousarray(mm.with_trig(parts))
    state = mm.generator_state(5)
    for k, dt in ((4, 0.0267), (2, 0.0267), (None, 1.0)):
        a = base.copy()
        if k == 4:
            a[17, 4] = 2.5
        elif k == 2:
            a[3, 2] = np.nan
        assert _both(a, state, dt, 0.3, 0.2, 0.02, 20.0, 2.0) == (False, False)
