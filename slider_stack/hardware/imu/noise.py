"""The IMU's measurement errors (LSM6DSOX-like): white noise, a constant gyro bias with a slow random walk, and
a small accelerometer bias. One model for the twin's emulated Pico and the filter evaluation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ImuNoise:
    """Measurement errors: white noise std per sample, gyro bias bound and random walk, accelerometer bias std."""

    gyro_noise: float = 0.003  # rad/s; sensor (3.8 mdps/sqrt(Hz) -> 7e-4) plus motor/structure vibration
    acc_noise: float = 0.05  # m/s^2; sensor (70 ug/sqrt(Hz) -> 7e-3) plus vibration
    gyro_bias_max: float = math.radians(1.0)  # rad/s, each axis uniform in +-this (LSM6DSOX zero-rate level)
    gyro_bias_walk: float = 2e-4  # rad/s/sqrt(s), bias instability
    acc_bias: float = 0.01  # m/s^2 std per axis: residual after levelling (uncalibrated parts reach 0.2)

    def __post_init__(self) -> None:
        for name in ("gyro_noise", "acc_noise", "gyro_bias_max", "gyro_bias_walk", "acc_bias"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"ImuNoise.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class SensorBias:
    """One IMU's constant errors: gyro bias rad/s (3,), accelerometer bias m/s^2 (3,)."""

    gyro: np.ndarray
    acc: np.ndarray


def draw_bias(noise: ImuNoise, rng: np.random.Generator) -> SensorBias:
    """Draw a sensor's constant biases from the noise model."""
    return SensorBias(rng.uniform(-noise.gyro_bias_max, noise.gyro_bias_max, 3), rng.normal(0.0, noise.acc_bias, 3))


def measure(gyro: np.ndarray, acc: np.ndarray, dt: float, noise: ImuNoise, bias: SensorBias,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Measured gyro and acc (T, 3) from true ones sampled every ``dt`` s: truth plus constant bias, gyro bias
    random walk and white noise."""
    n = gyro.shape[0]
    walk = np.cumsum(rng.normal(0.0, noise.gyro_bias_walk * math.sqrt(dt), (n, 3)), axis=0)
    return (gyro + bias.gyro + walk + rng.normal(0.0, noise.gyro_noise, (n, 3)),
            acc + bias.acc + rng.normal(0.0, noise.acc_noise, (n, 3)))
