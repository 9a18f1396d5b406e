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
    v1 = v0 + accel_sigma_mps2 * sq * noise[0]
    w1 = np.clip(w0 + turn_accel_sigma_radps2 * sq * noise[1], -max_turn_rate_radps, max_turn_rate_radps)
    # a negative speed is the same motion with the heading reversed
    neg = v1 < 0
    v1 = np.minimum(np.abs(v1), max_speed_mps)
    h0 = np.where(neg, h0 + np.pi, h0)
    v = 0.5 * (np.abs(v0) + v1)  # mean speed over the interval
    w = 0.5 * (w0 + w1)
    dh = w * dt_s
    h1 = h0 + dh
    # exact arc: v / w (sin h1 - sin h0, cos h0 - cos h1) = v dt sinc(dh / 2) (cos, sin)(h0 + dh / 2),
    # which is also its limit for w -> 0 (the straight line); 3 trigonometric calls instead of 6
    hm = h0 + 0.5 * dh
    chord = v * dt_s * np.sinc(dh / (2.0 * np.pi))  # numpy's sinc(x) = sin(pi x) / (pi x)
    dx = chord * np.cos(hm)
    dy = chord * np.sin(hm)
    jitter = position_sigma_mps * sq
    out[..., X] = p[..., X] + dx + jitter * noise[2]
    out[..., Y] = p[..., Y] + dy + jitter * noise[3]
    out[..., HEADING] = (h1 + np.pi) % (2.0 * np.pi) - np.pi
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
    vel = np.stack([particles[..., SPEED] * np.cos(particles[..., HEADING]),
                    particles[..., SPEED] * np.sin(particles[..., HEADING])], axis=-1)
    return pos, np.einsum("tp,tpk->tk", weights, vel)
