"""The ego vehicle's sensor mounts and its wheel odometry (with drift and noise).

The ego's true motion comes from the traffic model (agent 0, agents.py: its rear axle, base_link,
follows the route with the route's tangent heading, so it never slips sideways); here it is
turned into what a real car reports: odometry integrated from measured speed and yaw rate, with
a per-log scale error, a slowly wandering yaw-rate bias and white noise, so ``/odom`` drifts
from the truth the way dead reckoning does (and only that way: without noise it is exact).
Ground truth always uses the true pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackstamp.records import Pose2D, Transform3D

REAR_AXLE_TO_CENTRE_M = 1.4  # base_link (rear axle) is this far behind the centre of the 4.6 m car
LASER_X_M = 3.55  # front bumper, from base_link at the rear axle
CAMERA_X_M, CAMERA_Y_M, CAMERA_Z_M = 3.45, -0.25, 0.95
CAMERA_PITCH_RAD = np.deg2rad(2.0)  # looking slightly down


def base_T_laser(height_m: float = 0.7) -> Transform3D:
    m = np.eye(4)
    m[:3, 3] = [LASER_X_M, 0.0, height_m]
    return Transform3D(m)


def base_T_camera() -> Transform3D:
    """camera_optical: x right, y down, z forward; pitched down by CAMERA_PITCH_RAD."""
    # columns: optical axes expressed in base_link
    r0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cp, sp = np.cos(CAMERA_PITCH_RAD), np.sin(CAMERA_PITCH_RAD)
    pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])  # about base y: nose down
    m = np.eye(4)
    m[:3, :3] = pitch @ r0
    m[:3, 3] = [CAMERA_X_M, CAMERA_Y_M, CAMERA_Z_M]
    return Transform3D(m)


def wheel_motion(prev: Pose2D, cur: Pose2D, dt_s: float) -> tuple[float, float]:
    """Forward speed and yaw rate that carry base_link from ``prev`` to ``cur`` in ``dt_s`` on
    a circular arc (what wheel encoders and a yaw-rate gyro read); (0, 0) when ``dt_s <= 0``."""
    if dt_s <= 0:
        return 0.0, 0.0
    rel = prev.inverse().compose(cur)
    dyaw = rel.yaw_rad
    chord = float(np.hypot(rel.x_m, rel.y_m))
    return float(np.copysign(chord / _sinc_half(dyaw), rel.x_m)) / dt_s, dyaw / dt_s


def _sinc_half(a: float) -> float:
    """chord / arc length of a circular arc turning by ``a`` radians: sin(a/2) / (a/2)."""
    return float(np.sinc(a / (2.0 * np.pi)))


@dataclass
class Odometry:
    """Dead reckoning from noisy speed and yaw rate; starts at the identity of ``odom``."""

    rng: np.random.Generator
    scale_sigma: float = 0.005
    yaw_bias_sigma_radps: float = 0.002
    speed_noise_mps: float = 0.03
    yaw_rate_noise_radps: float = 0.004

    def __post_init__(self) -> None:
        self.scale = 1.0 + self.rng.normal(0.0, self.scale_sigma)
        self.bias = self.rng.normal(0.0, self.yaw_bias_sigma_radps)
        self.pose = np.zeros(3)
        self.var = np.zeros(3)

    def update(self, dt_s: float, v_mps: float, w_radps: float) -> tuple[Pose2D, float, float]:
        """Integrate one interval of true speed ``v_mps`` and yaw rate ``w_radps``;
        returns (odom_T_base, measured speed, measured yaw rate)."""
        moving = v_mps > 0.02
        self.bias += self.rng.normal(0.0, self.yaw_bias_sigma_radps * 0.01 * np.sqrt(max(dt_s, 0.0)))
        if moving:
            vm = v_mps * self.scale + self.rng.normal(0.0, self.speed_noise_mps)
            wm = w_radps + self.bias + self.rng.normal(0.0, self.yaw_rate_noise_radps)
        else:  # encoders read exactly zero at standstill
            vm, wm = 0.0, 0.0
        x, y, th = self.pose
        mid = th + 0.5 * wm * dt_s
        chord = vm * dt_s * _sinc_half(wm * dt_s)  # exact on a circular arc
        self.pose = np.array([x + chord * np.cos(mid), y + chord * np.sin(mid),
                              (th + wm * dt_s + np.pi) % (2 * np.pi) - np.pi])
        self.var += np.array([(0.01 * vm * dt_s) ** 2, (0.01 * vm * dt_s) ** 2,
                              (self.yaw_rate_noise_radps * dt_s) ** 2 + (self.yaw_bias_sigma_radps * dt_s) ** 2])
        return Pose2D(*map(float, self.pose)), float(vm), float(wm)
