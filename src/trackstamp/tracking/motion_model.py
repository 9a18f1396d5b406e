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
Session 11: :func:`predict_fast` (the tracker's ``fast_predict``, the default) draws its normals
inside the compiled pass from its own seeded generator (SplitMix64, a 128-layer ziggurat whose
sign comes with the abscissa: no branch on it) and, on the (..., 7) layout (:data:`TRIG_DIM`),
carries each heading's cosine and sine, rotated by the turn: 24 tracks of 200 particles 0.40 ->
0.12 ms (busy machine). Another random stream: a different tracker, checked on the replays.
Session 13 (helper SPEEDF; bit for bit: tests/tracking/test_speedf_exact.py): the fused pass was
one scalar loop (~13 ns of draws and ~14 ns of arithmetic a particle, the bench's crowded log);
:func:`_predict_split_kernel` draws a block's normals first (the same stream, in the same order),
then runs its arithmetic with the branches as selects and the half turn's series unconditionally,
which LLVM vectorises (~7 ns a particle). Its bound is checked first (every |turn rate| within
the limit and ``max_turn * dt < 0.198``: the half turn below the series' 0.1; |heading| <= 3.5:
one wrap at most, Python's modulo exactly a subtraction or an addition there); where it fails
(a long gap, a NaN) the scalar pass runs. The recorded predictions of the bench's crowded log
(~5000 particles a call, load ~8 on 2 cores): 150 -> 121-126 us a call. A block's loop must run
from 0 over its own view: ``range(lo, hi)`` over the whole array is not vectorised. Tried, not
landed (another stream): two normals from each 64-bit draw (7 layer bits and a signed 25-bit
abscissa each): 143 -> 125 us a call with the scalar arithmetic (moments of 4e6 draws: mean
-0.0002, variance 0.9998, kurtosis 2.996); the draws' SplitMix64 outputs computed per position (the
state is a counter) in a loop for LLVM to vectorise, then walked with the rare path (the same
stream): not vectorised on AVX2 (no 64-bit multiply, no int64 -> double), 3.1 -> 6.9 ns a draw.
Session 23 (helper SPEED10), measured on this AVX-512 machine (Zen 5), none kept: the counter-based
SplitMix64 outputs and their ziggurat layers in an 8-lane loop (``vpmullq``, ``vcvtqq2pd``, two
gathers: LLVM vectorises it now), then the ordered walk with the rare path: the same draws and
state bit for bit (2 million draws), but 1.4-2.7 ns a draw for the vectorised pass alone and
3.1-4.9 for both against 2.6-3.5 for the scalar draw; two normals from each 64-bit output (as
above; moments of 4e6 draws 0.9999 / 3.000): 3.07-3.12 -> 2.81-2.97 ns a draw (-7 %, ~4 us a
scan: not worth another stream); the split kernel's bound checked block by block just before
each block's draws (no pass of its own over the ~270 KB of particles; the same values): +3.4 to
+4.0 us a call (the median of the differences, 746 recorded calls of the bench's crowded log,
six rounds, order alternated per call): the separate sequential pass is cheaper than the check
inside the block loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

X, Y, HEADING, SPEED, TURN_RATE = range(5)
STATE_DIM = 5
COS_HEADING, SIN_HEADING = 5, 6
TRIG_DIM = 7
"""The fused prediction's layout (the tracker's ``fast_predict``): the state and the heading's
cosine and sine, carried from scan to scan (rotated by each turn) instead of computed from it."""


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

    def predict_fast(self, particles: np.ndarray, dt_s: float, state: np.ndarray,
                     out: np.ndarray | None = None) -> np.ndarray:
        """:func:`predict_fast`: the same model, the noise of the generator ``state`` (the tracker's
        ``fast_predict``); ``out``: where to write (may be ``particles`` itself)."""
        return predict_fast(particles, dt_s, state, accel_sigma_mps2=self.accel_sigma_mps2,
                            turn_accel_sigma_radps2=self.turn_accel_sigma_radps2,
                            position_sigma_mps=self.position_sigma_mps, max_speed_mps=self.max_speed_mps,
                            max_turn_rate_radps=self.max_turn_rate_radps, out=out)


def weighted_mean_state(particles: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per track: (T, 2) weighted mean position and (T, 2) weighted mean velocity (m/s) from
    (T, P, 5) particles and (T, P) normalised weights.

    One compiled pass (``_weighted_mean_kernel``); the sums run over the particles in order,
    as ``np.einsum("tp,tpk->tk", ...)`` does, so the values are those of
    the numpy version (``tests/tracking/test_kernels_compiled.py``) bit for bit.
    """
    w = np.asarray(weights, dtype=np.float64)
    lead = w.shape[:-1]
    d = np.shape(particles)[-1]  # 7: the fused prediction's layout, its cosines and sines
    p = np.ascontiguousarray(particles, dtype=np.float64).reshape(-1, w.shape[-1], d)
    pos = np.empty((p.shape[0], 2))
    vel = np.empty((p.shape[0], 2))
    _weighted_mean_kernel(p, np.ascontiguousarray(w).reshape(p.shape[:2]), pos, vel)
    return pos.reshape(*lead, 2), vel.reshape(*lead, 2)


@njit(cache=True, error_model="numpy")
def _weighted_mean_kernel(p, w, pos, vel):  # pragma: no cover - compiled
    """Weighted mean positions and velocities; on the (T, P, 7) layout from its carried cosines and sines."""
    trig = p.shape[2] == TRIG_DIM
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
            if trig:
                c, sn = p[t, i, 5], p[t, i, 6]
            else:
                c, sn = math.cos(p[t, i, 2]), math.sin(p[t, i, 2])
            avx += wi * (s * c)
            avy += wi * (s * sn)
        pos[t, 0] = ax
        pos[t, 1] = ay
        vel[t, 0] = avx
        vel[t, 1] = avy


# --- the fused prediction (session 11): its own generator, no noise array, cheaper sines -------
# A new random stream and last-bit differences in the chord: a different tracker from
# :func:`predict` (the tracker's ``fast_predict``), checked on the tracker replays instead of bit for bit.

_ZIG_LAYERS = 128
_ZIG_R = 3.442619855899  # the base layer's right edge for 128 layers of equal area (Marsaglia & Tsang 2000)
_ZIG_V = 9.91256303526217e-3  # the area of every layer, f(x) = exp(-x^2 / 2)


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray]:
    """(edge (129,), height (129,)) of the ziggurat for the half-normal f(x) = exp(-x^2 / 2):
    layer i spans x in [0, edge[i]) between heights height[i] and height[i + 1]; layer 0 is the
    base strip (its width v / f(r), beyond r the tail), edge[128] = 0 at the top (height 1)."""
    edge = np.zeros(_ZIG_LAYERS + 1)
    edge[0] = _ZIG_V / math.exp(-0.5 * _ZIG_R * _ZIG_R)
    edge[1] = _ZIG_R
    for i in range(1, _ZIG_LAYERS - 1):
        edge[i + 1] = math.sqrt(-2.0 * math.log(_ZIG_V / edge[i] + math.exp(-0.5 * edge[i] * edge[i])))
    height = np.exp(-0.5 * edge * edge)
    height[0] = math.exp(-0.5 * _ZIG_R * _ZIG_R)
    return edge, height


_ZIG_EDGE, _ZIG_HEIGHT = _ziggurat_tables()
_ZIG_SCALE = _ZIG_EDGE * 2.0 ** -53  # x = 53-bit integer times this
_U53 = 2.0 ** -53


def generator_state(seed: int | None) -> np.ndarray:
    """(1,) uint64 state of the fused prediction's generator (SplitMix64), from ``seed`` through
    numpy's SeedSequence (None: fresh entropy), so that a seeded tracker is reproducible."""
    return np.random.SeedSequence(seed, spawn_key=(7411,)).generate_state(1, np.uint64)


@njit(inline="always")
def _splitmix(s):  # pragma: no cover - compiled
    """SplitMix64 (Steele, Lea & Flood 2014): (next state, 64 random bits)."""
    s = s + np.uint64(0x9E3779B97F4A7C15)
    z = s
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return s, z ^ (z >> np.uint64(31))


@njit(inline="always")
def _uniform(s):  # pragma: no cover - compiled
    """(next state, a uniform in (0, 1]) from the top 53 bits."""
    s, z = _splitmix(s)
    return s, (float(z >> np.uint64(11)) + 1.0) * _U53


@njit
def _normal_slow(s, i, x):  # pragma: no cover - compiled
    """The ziggurat's rare path (~1.2 % of draws) for a point ``x`` of layer ``i`` outside its
    inner rectangle: the tail beyond r for the base layer, the wedge test for the others, else a
    fresh draw; (next state, N(0, 1))."""
    while True:
        if i == 0:  # the tail (Marsaglia 1964): r + e, e exponential of rate r kept with prob. exp(-e^2 / 2)
            while True:
                s, u1 = _uniform(s)
                s, u2 = _uniform(s)
                e = -math.log(u1) / _ZIG_R
                if -2.0 * math.log(u2) >= e * e:
                    break
            return s, -(_ZIG_R + e) if x < 0 else _ZIG_R + e
        s, u = _uniform(s)
        if _ZIG_HEIGHT[i] + u * (_ZIG_HEIGHT[i + 1] - _ZIG_HEIGHT[i]) < math.exp(-0.5 * x * x):
            return s, x
        s, z = _splitmix(s)
        i, x = _layer_point(z)
        if abs(x) < _ZIG_EDGE[i + 1]:
            return s, x


@njit(inline="always")
def _layer_point(z):  # pragma: no cover - compiled
    """64 random bits -> (layer: the low 7 bits, a signed abscissa from the top 54 bits: sign and
    53 bits of magnitude, uniform on (-edge, edge) of the layer)."""
    return np.int64(z & np.uint64(_ZIG_LAYERS - 1)), float(np.int64(z) >> 10) * _ZIG_SCALE[
        np.int64(z & np.uint64(_ZIG_LAYERS - 1))]


@njit(inline="always")
def _normal(s):  # pragma: no cover - compiled
    """(next state, N(0, 1)) by the ziggurat (128 layers): 7 bits pick the layer, 54 give a
    signed point across it; inside the layer's inner rectangle (~98.8 %) that is the draw
    (no branch on the sign: ~2.5 ns a draw against ~9 ns with one)."""
    s, z = _splitmix(s)
    i, x = _layer_point(z)
    if abs(x) < _ZIG_EDGE[i + 1]:
        return s, x
    return _normal_slow(s, i, x)


@njit(cache=True)
def standard_normal_fast(state, n):  # pragma: no cover - compiled
    """(n,) N(0, 1) draws of the fused prediction's generator, ``state`` (1,) uint64 advanced in
    place (for its tests)."""
    out = np.empty(n)
    s = state[0]
    for k in range(n):
        s, out[k] = _normal(s)
    state[0] = s
    return out


@njit(inline="always")
def _sinc(y):  # pragma: no cover - compiled
    """sin(y) / y: the series to y^8 for |y| < 0.1 (a scan's half turn; truncation < 3e-18), else the division."""
    if abs(y) < 0.1:
        y2 = y * y
        return 1.0 + y2 * (-1.0 / 6 + y2 * (1.0 / 120 + y2 * (-1.0 / 5040 + y2 * (1.0 / 362880))))
    return math.sin(y) / y


def predict_fast(particles: np.ndarray, dt_s: float, state: np.ndarray, accel_sigma_mps2: float = 2.0,
                 turn_accel_sigma_radps2: float = 1.0, position_sigma_mps: float = 0.1,
                 max_speed_mps: float = 20.0, max_turn_rate_radps: float = 2.0,
                 out: np.ndarray | None = None) -> np.ndarray:
    """:func:`predict`'s model in one compiled pass that draws its own noise (``state``: (1,)
    uint64, :func:`generator_state`, advanced in place): (..., 5) or (..., 7) particles
    (:data:`TRIG_DIM`: with their headings' cosines and sines, carried) -> a new array alike, or
    ``out`` (C-contiguous float64 of their shape; may be ``particles`` itself: the kernel reads
    each particle before it writes it, so in place gives the same values; the tracker's own
    array, session 12: no (T, P, 7) allocation per scan).

    Why: numpy's normal draws (4 per particle) cost as much as the arithmetic, and their (4, T, P)
    array another pass; SplitMix64 + a 128-layer ziggurat inline draw them for ~2.5 ns each.
    The chord's sin(y) / y is its series (:func:`_sinc`: one libm sine fewer per particle).
    Measured, not kept (session 15): SplitMix64's outputs made in vectorised batches (its k-th
    output depends on k alone; AVX-512), then the ziggurat's pass in order: the same draws, but
    1.9 -> 3.7-4.0 ns a draw (the layer tables' gathers: 6.7 ns an output, 1.6 without them)."""
    p = np.ascontiguousarray(particles, dtype=np.float64)
    d = p.shape[-1]
    if d not in (STATE_DIM, TRIG_DIM):
        raise ValueError(f"predict_fast: particles' last axis is {d}, not {STATE_DIM} or {TRIG_DIM}")
    if out is not None and (out.shape != p.shape or out.dtype != np.float64 or not out.flags.c_contiguous
                            or not out.flags.writeable):
        raise ValueError(f"predict_fast: out must be a writeable C-contiguous float64 array of shape {p.shape}")
    if not dt_s > 0 or d == STATE_DIM:
        if not dt_s > 0:
            res = p.copy()
        else:  # the state alone: through the (..., 7) layout
            res = predict_fast(with_trig(p), dt_s, state, accel_sigma_mps2, turn_accel_sigma_radps2,
                               position_sigma_mps, max_speed_mps, max_turn_rate_radps)[..., :STATE_DIM].copy()
        if out is None:
            return res
        out[...] = res
        return out
    sq = math.sqrt(dt_s)
    args = (state, float(dt_s), accel_sigma_mps2 * sq, turn_accel_sigma_radps2 * sq, position_sigma_mps * sq,
            float(max_speed_mps), float(max_turn_rate_radps))
    if out is None:
        out = p.copy()
    elif out is not p:
        np.copyto(out, p)
    flat = out.reshape(-1, d)  # holds the input now: predicted in place (each particle read before written)
    if not _predict_split_kernel(flat, *args):  # vectorised arithmetic (session 13), else the scalar pass
        _predict_trig_kernel(flat, flat, *args)
    return out


def with_trig(particles: np.ndarray) -> np.ndarray:
    """(..., 5) particles -> (..., 7): the state with its heading's cosine and sine (:data:`TRIG_DIM`)."""
    h = particles[..., HEADING]
    return np.concatenate([particles, np.cos(h)[..., None], np.sin(h)[..., None]], axis=-1)


@njit(inline="always")
def _small_cos_sin(x):  # pragma: no cover - compiled
    """(cos x, sin x): their series to x^8 / x^9 for |x| < 0.1 (a scan's half turn; truncation
    < 3e-17), else libm's."""
    if abs(x) < 0.1:
        x2 = x * x
        c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24 + x2 * (-1.0 / 720 + x2 * (1.0 / 40320))))
        s = x * (1.0 + x2 * (-1.0 / 6 + x2 * (1.0 / 120 + x2 * (-1.0 / 5040 + x2 * (1.0 / 362880)))))
        return c, s
    return math.cos(x), math.sin(x)


@njit(cache=True, error_model="numpy")
def _predict_trig_kernel(p, out, state, dt_s, accel_step, turn_step, jitter, max_speed,
                         max_turn):  # pragma: no cover - compiled
    """:func:`_predict_kernel`'s model on the (N, 7) layout, its four normals drawn inline (speed,
    turn rate, x, y): the heading's cosine and sine rotated by half the turn give the chord's
    direction, by the other half the new heading's (no libm sine or cosine for a scan's turn); the
    angle itself is advanced and wrapped as before."""
    two_pi = 2.0 * np.pi
    s = state[0]
    for i in range(p.shape[0]):
        s, n0 = _normal(s)
        s, n1 = _normal(s)
        s, n2 = _normal(s)
        s, n3 = _normal(s)
        h0 = p[i, 2]
        v0 = p[i, 3]
        w0 = p[i, 4]
        c0 = p[i, 5]
        s0 = p[i, 6]
        v1 = n0 * accel_step + v0
        w1 = n1 * turn_step + w0
        w1 = min(max(w1, -max_turn), max_turn)
        if v1 < 0:
            h0 = h0 + np.pi
            c0 = -c0
            s0 = -s0
        v1 = min(abs(v1), max_speed)
        v = (abs(v0) + v1) * 0.5
        dh = ((w0 + w1) * 0.5) * dt_s
        half = 0.5 * dh
        ch, sh = _small_cos_sin(half)
        cm = c0 * ch - s0 * sh
        sm = s0 * ch + c0 * sh
        chord = _sinc(half) * (v * dt_s)
        out[i, 0] = (cm * chord + p[i, 0]) + n2 * jitter
        out[i, 1] = (sm * chord + p[i, 1]) + n3 * jitter
        h1 = h0 + dh + np.pi
        if h1 < 0.0 or h1 >= two_pi:
            h1 = h1 % two_pi
        out[i, 2] = h1 - np.pi
        out[i, 3] = v1
        out[i, 4] = w1
        out[i, 5] = cm * ch - sm * sh
        out[i, 6] = sm * ch + cm * sh
    state[0] = s


# --- the split prediction (session 13): the draws of a block first, then its arithmetic vectorised ---
# The same draws in the same order and the same operations per particle as ``_predict_trig_kernel``
# (bit for bit: tests/tracking/test_speedf_exact.py), where a bound checked first guarantees that
# its branches go one way: the half turn within the series' range, the heading within one wrap.

_SPLIT_BLOCK = 256
"""Particles per block of the split prediction: 1024 normals (8 KiB) drawn, then their arithmetic."""
_SPLIT_MAX_HEADING = 3.5
"""The split prediction's bound on |heading| (rad; the state keeps it in [-pi, pi))."""


@njit(cache=True, error_model="numpy")
def _predict_split_kernel(a, state, dt_s, accel_step, turn_step, jitter, max_speed,
                          max_turn):  # pragma: no cover - compiled
    """:func:`_predict_trig_kernel` in place on ``a`` (N, 7) C-contiguous, for every particle at
    once when its branches are known to go one way: every |turn rate| <= ``max_turn`` (so after
    the clip |half turn| <= max_turn dt / 2 < 0.099: the series, never libm) and every |heading|
    <= 3.5 (so the new heading + pi lies in [-2 pi, 4 pi): Python's float modulo is the one
    subtraction or addition, exactly: Sterbenz for the first, the same rounding for the second);
    returns False, nothing drawn or written, when the bound fails (a long gap, a NaN, an odd
    input: the caller runs ``_predict_trig_kernel``). Per block of ``_SPLIT_BLOCK`` particles the
    normals are drawn first (the same stream, the same order: four per particle), then the
    arithmetic runs without branches (selects), which LLVM vectorises (AVX2: 4 lanes):
    ~14 -> ~7 ns a particle for the arithmetic, the draws unchanged (~13 ns). The draws are
    stored by kind (speed, turn, x, y: four rows of the block) rather than particle by particle,
    so the vectorised arithmetic reads them contiguously instead of gathering them at stride 4
    (session 18; the same draws in the same order, the same operations: on the 746 recorded calls
    of the bench's crowded log, ~4,900 particles each, 86-87 -> 74-76 us a call against the
    session-17 kernel in the same process, warm inputs, order alternated, fastest of 6, three rounds).
    Of what is left, ~52 us are the 4 normals a particle (~2.6 ns a draw)."""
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
    n0, n1, n2, n3 = (nz[:_SPLIT_BLOCK], nz[_SPLIT_BLOCK:2 * _SPLIT_BLOCK], nz[2 * _SPLIT_BLOCK:3 * _SPLIT_BLOCK],
                      nz[3 * _SPLIT_BLOCK:])
    s = state[0]
    for lo in range(0, n, _SPLIT_BLOCK):
        hi = min(n, lo + _SPLIT_BLOCK)
        for i in range(hi - lo):  # the same draws in the same order, stored by kind (session 18)
            s, n0[i] = _normal(s)
            s, n1[i] = _normal(s)
            s, n2[i] = _normal(s)
            s, n3[i] = _normal(s)
        _split_arithmetic(flat[TRIG_DIM * lo:TRIG_DIM * hi], n0, n1, n2, n3, hi - lo, dt_s, accel_step, turn_step,
                          jitter, max_speed, max_turn)
    state[0] = s
    return True


@njit(inline="always", error_model="numpy")
def _split_arithmetic(a, n0, n1, n2, n3, n, dt_s, accel_step, turn_step, jitter, max_speed,
                      max_turn):  # pragma: no cover - compiled
    """``n`` particles of the flat (n * 7,) ``a`` in place with their normals ``n0`` .. ``n3`` (speed,
    turn rate, x, y; one row each): :func:`_predict_trig_kernel`'s operations, the branches as selects and the series
    of :func:`_small_cos_sin` and :func:`_sinc` (the caller checked their range). A loop from 0
    over a block's own view: from an offset (``range(lo, hi)``) LLVM does not vectorise it."""
    two_pi = 2.0 * np.pi
    for i in range(n):
        b = TRIG_DIM * i
        h0 = a[b + 2]
        v0 = a[b + 3]
        w0 = a[b + 4]
        c0 = a[b + 5]
        s0 = a[b + 6]
        v1 = n0[i] * accel_step + v0
        w1 = n1[i] * turn_step + w0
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
        a[b] = (cm * chord + a[b]) + n2[i] * jitter
        a[b + 1] = (sm * chord + a[b + 1]) + n3[i] * jitter
        h1 = h0 + dh + np.pi
        h1 = h1 + two_pi if h1 < 0.0 else (h1 - two_pi if h1 >= two_pi else h1)
        a[b + 2] = h1 - np.pi
        a[b + 3] = v1
        a[b + 4] = w1
        a[b + 5] = cm * ch - sm * sh
        a[b + 6] = sm * ch + cm * sh
