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
"""

from __future__ import annotations

import numpy as np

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

    ``dt_s <= 0`` (a repeated stamp) returns an unchanged copy.
    """
    p = np.asarray(particles, dtype=np.float64)
    if not dt_s > 0:
        return p.copy()
    out = np.empty_like(p)
    shape = p.shape[:-1]
    h0 = p[..., HEADING]
    v0 = p[..., SPEED]
    w0 = p[..., TURN_RATE]
    noise = rng.standard_normal((4, *shape))
    sq = np.sqrt(dt_s)
    # in place, in the noise rows and a few temporaries: the same operations in the same order
    # as the plain formulas in the comments (bit for bit), without an array per intermediate
    v1 = noise[0]
    v1 *= accel_sigma_mps2 * sq
    v1 += v0  # v1 = v0 + accel_sigma * sqrt(dt) * n0
    w1 = noise[1]
    w1 *= turn_accel_sigma_radps2 * sq
    w1 += w0
    np.clip(w1, -max_turn_rate_radps, max_turn_rate_radps, out=w1)
    # a negative speed is the same motion with the heading reversed
    neg = v1 < 0
    np.abs(v1, out=v1)
    np.minimum(v1, max_speed_mps, out=v1)
    h0 = h0.copy()
    h0[neg] += np.pi
    v = np.abs(v0)
    v += v1
    v *= 0.5  # mean speed over the interval
    dh = w0 + w1
    dh *= 0.5
    dh *= dt_s  # dh = (mean turn rate) * dt
    h1 = h0 + dh
    # exact arc: v / w (sin h1 - sin h0, cos h0 - cos h1) = v dt sinc(dh / 2) (cos, sin)(h0 + dh / 2),
    # which is also its limit for w -> 0 (the straight line); 3 trigonometric calls instead of 6
    hm = 0.5 * dh
    hm += h0
    # chord = v dt sinc(dh / (2 pi)) with numpy's sinc(x) = sin(pi x) / (pi x), written out as np.sinc is
    y = dh / (2.0 * np.pi)
    y[y == 0] = 1.0e-20
    y *= np.pi
    chord = np.sin(y)
    chord /= y
    v *= dt_s
    chord *= v
    jitter = position_sigma_mps * sq
    dx = np.cos(hm)
    dx *= chord
    dx += p[..., X]
    noise[2] *= jitter
    dx += noise[2]
    out[..., X] = dx  # x + chord cos(hm) + jitter n2
    dy = np.sin(hm, out=hm)
    dy *= chord
    dy += p[..., Y]
    noise[3] *= jitter
    dy += noise[3]
    out[..., Y] = dy
    h1 += np.pi
    # (h1 + pi) % 2 pi - pi: the remainder is the identity on [0, 2 pi) (fmod is exact there),
    # so only the headings that crossed +-pi are reduced
    wrap = (h1 < 0.0) | (h1 >= 2.0 * np.pi)
    h1[wrap] = np.remainder(h1[wrap], 2.0 * np.pi)
    h1 -= np.pi
    out[..., HEADING] = h1
    out[..., SPEED] = v1
    out[..., TURN_RATE] = w1
    return out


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
    (T, P, 5) particles and (T, P) normalised weights."""
    pos = np.einsum("tp,tpk->tk", weights, particles[..., :2])
    h = particles[..., HEADING]
    s = particles[..., SPEED]
    vel = np.empty((*h.shape, 2))
    np.multiply(s, np.cos(h), out=vel[..., 0])
    np.multiply(s, np.sin(h), out=vel[..., 1])
    return pos, np.einsum("tp,tpk->tk", weights, vel)
