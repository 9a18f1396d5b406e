"""Particle motion model: coordinated turn with random accelerations, in the fixed odom frame.

State per particle, last axis of every particle array (index constants below):
``(x_m, y_m, heading_rad, speed_mps, turn_rate_radps)``. Arrays may carry any leading axes,
typically ``(T, P, 5)`` for T tracks of P particles, so one call predicts every particle of
every track (no loop over tracks or particles).

Prediction over ``dt_s``: speed and turn rate take a random-walk step (continuous white-noise
linear and angular accelerations: over an interval dt the speed changes by
``N(0, accel_sigma_mps2^2 * dt)`` and the turn rate by ``N(0, turn_accel_sigma_radps2^2 * dt)``,
so the diffusion per second does not depend on the scan rate), then the particle follows the exact coordinated-turn arc with the interval's mean
speed and turn rate; a small isotropic position jitter ``position_sigma_mps * sqrt(dt)`` keeps
particles diverse after resampling (roughening). Negative speeds are reflected into a reversed
heading, and speed and turn rate are clipped to physical limits.

Compiled (numba, ``cache=True``): :func:`predict` draws its noise with the generator as before
(one (4, ...) standard-normal array: the same random stream) and runs the arithmetic in one
loop over the particles; :func:`weighted_mean_state` likewise. Both do the numpy version's
operations in its order and give its values bit for bit (``tests/tracking/test_kernels_compiled.py``).
With ~23 tracks of 200 particles the prediction costs ~0.4 ms per scan, about 60 % of it the
normal draws themselves (numba's generator draws the same numbers no faster). Session 8: the
draws are already one call for all tracks (11 ns a number, numpy's and numba's generators
alike: 57 of the 105 us of 6 tracks; the compiled pass 41 us, its sin and sincos per particle).
Session 9, measured and not landed: numpy's PCG64 step and ziggurat rewritten in numba, the
generator's state read and written back (bit-equal draws and state over 10 million draws):
the draws 23 -> 28 % cheaper at 9-23 tracks, ``predict`` 7 % on the crowded 5 replay, the whole
scan within noise (0.519 vs 0.512 ms), at the price of numba's private ziggurat tables and an
llvmlite 128-bit intrinsic; a preallocated ``standard_normal(out=...)`` buffer gives the same
stream and saves nothing. Around the draws and the kernel, ``predict`` spends ~3 us in Python.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

X, Y, HEADING, SPEED, TURN_RATE = range(5)
STATE_DIM = 5


def predict(
    particles: np.ndarray,
    dt_s: float,
    rng: np.random.Generator,
    accel_sigma_mps2: float = 2.0,
    turn_accel_sigma_radps2: float = 1.0,
    position_sigma_mps: float = 0.1,
    max_speed_mps: float = 20.0,
    max_turn_rate_radps: float = 2.0,
) -> np.ndarray:
    """(..., 5) particles at t -> (..., 5) particles at t + dt_s (new array).

    ``dt_s <= 0`` (a repeated stamp) returns an unchanged copy. The noise is drawn here, as one
    (4, ...) standard-normal array (the random stream of the numpy version before it (``tests/tracking/test_kernels_compiled.py``)); the arithmetic
    is one compiled pass over the particles (``_predict_kernel``).
    """
    p = np.asarray(particles, dtype=np.float64)
    if not dt_s > 0:
        return p.copy()
    shape = p.shape[:-1]
    noise = rng.standard_normal((4, *shape))
    sq = math.sqrt(dt_s)  # correctly rounded, as np.sqrt
    if p.ndim == 3 and p.flags.c_contiguous:  # the tracker's (T, P, 5): no reshapes (session 9)
        return _predict3_kernel(p, noise, float(dt_s), accel_sigma_mps2 * sq, turn_accel_sigma_radps2 * sq,
                                position_sigma_mps * sq, float(max_speed_mps), float(max_turn_rate_radps))
    n = math.prod(shape)
    out = np.empty(p.shape)
    _predict_kernel(np.ascontiguousarray(p).reshape(n, STATE_DIM), noise.reshape(4, n), out.reshape(n, STATE_DIM),
                    float(dt_s), accel_sigma_mps2 * sq, turn_accel_sigma_radps2 * sq, position_sigma_mps * sq,
                    float(max_speed_mps), float(max_turn_rate_radps))
    return out


@njit(cache=True, error_model="numpy")
def _predict3_kernel(p, noise, dt_s, accel_step, turn_step, jitter, max_speed, max_turn):  # pragma: no cover
    """``_predict_kernel`` on (T, P, 5) particles and their (4, T, P) noise, into a new array."""
    t, q = p.shape[0], p.shape[1]
    out = np.empty(p.shape)
    _predict_kernel(p.reshape(t * q, STATE_DIM), noise.reshape(4, t * q), out.reshape(t * q, STATE_DIM), dt_s,
                    accel_step, turn_step, jitter, max_speed, max_turn)
    return out


@njit(cache=True, error_model="numpy")
def _predict_kernel(p, noise, out, dt_s, accel_step, turn_step, jitter, max_speed, max_turn):  # pragma: no cover
    """Per particle, the operations of the numpy version before it (``tests/tracking/test_kernels_compiled.py``) in its order (the same rounding:
    no fused or reordered arithmetic), so the result is the same bit for bit."""
    two_pi = 2.0 * np.pi
    for i in range(p.shape[0]):
        h0 = p[i, 2]
        v0 = p[i, 3]
        w0 = p[i, 4]
        v1 = noise[0, i] * accel_step + v0
        w1 = noise[1, i] * turn_step + w0
        w1 = min(max(w1, -max_turn), max_turn)
        if v1 < 0:
            h0 = h0 + np.pi
        v1 = min(abs(v1), max_speed)
        v = (abs(v0) + v1) * 0.5
        dh = ((w0 + w1) * 0.5) * dt_s
        h1 = h0 + dh
        hm = 0.5 * dh + h0
        y = dh / two_pi
        if y == 0:
            y = 1.0e-20
        y = y * np.pi
        chord = (math.sin(y) / y) * (v * dt_s)
        out[i, 0] = (math.cos(hm) * chord + p[i, 0]) + noise[2, i] * jitter
        out[i, 1] = (math.sin(hm) * chord + p[i, 1]) + noise[3, i] * jitter
        h1 = h1 + np.pi
        if h1 < 0.0 or h1 >= two_pi:  # np.remainder (Python's float modulo) on those that crossed +-pi
            h1 = h1 % two_pi
        out[i, 2] = h1 - np.pi
        out[i, 3] = v1
        out[i, 4] = w1


class CoordinatedTurnModel:
    """The tracker's motion-model collaborator: :func:`predict` with stored noise parameters."""

    def __init__(self, accel_sigma_mps2: float = 2.0, turn_accel_sigma_radps2: float = 1.0,
                 position_sigma_mps: float = 0.1, max_speed_mps: float = 20.0,
                 max_turn_rate_radps: float = 2.0) -> None:
        self.accel_sigma_mps2 = accel_sigma_mps2
        self.turn_accel_sigma_radps2 = turn_accel_sigma_radps2
        self.position_sigma_mps = position_sigma_mps
        self.max_speed_mps = max_speed_mps
        self.max_turn_rate_radps = max_turn_rate_radps

    def predict(self, particles: np.ndarray, dt_s: float, rng: np.random.Generator) -> np.ndarray:
        return predict(particles, dt_s, rng, accel_sigma_mps2=self.accel_sigma_mps2,
                       turn_accel_sigma_radps2=self.turn_accel_sigma_radps2,
                       position_sigma_mps=self.position_sigma_mps,
                       max_speed_mps=self.max_speed_mps,
                       max_turn_rate_radps=self.max_turn_rate_radps)


def weighted_mean_state(particles: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per track: (T, 2) weighted mean position and (T, 2) weighted mean velocity (m/s) from
    (T, P, 5) particles and (T, P) normalised weights.

    One compiled pass (``_weighted_mean_kernel``); the sums run over the particles in order,
    as ``np.einsum("tp,tpk->tk", ...)`` does, so the values are those of
    the numpy version (``tests/tracking/test_kernels_compiled.py``) bit for bit.
    """
    w = np.asarray(weights, dtype=np.float64)
    lead = w.shape[:-1]
    p = np.ascontiguousarray(particles, dtype=np.float64).reshape(-1, w.shape[-1], STATE_DIM)
    pos = np.empty((p.shape[0], 2))
    vel = np.empty((p.shape[0], 2))
    _weighted_mean_kernel(p, np.ascontiguousarray(w).reshape(p.shape[:2]), pos, vel)
    return pos.reshape(*lead, 2), vel.reshape(*lead, 2)


@njit(cache=True, error_model="numpy")
def _weighted_mean_kernel(p, w, pos, vel):  # pragma: no cover - compiled
    for t in range(p.shape[0]):
        ax = 0.0
        ay = 0.0
        avx = 0.0
        avy = 0.0
        for i in range(p.shape[1]):
            wi = w[t, i]
            ax += wi * p[t, i, 0]
            ay += wi * p[t, i, 1]
            s = p[t, i, 3]
            avx += wi * (s * math.cos(p[t, i, 2]))
            avy += wi * (s * math.sin(p[t, i, 2]))
        pos[t, 0] = ax
        pos[t, 1] = ay
        vel[t, 0] = avx
        vel[t, 1] = avy
