"""A better host-side attitude filter: VQF (Laidig & Seel 2023, the ``vqf`` package) with gyro-bias estimation.

Chosen by measurement (``slider bench imu``, see eval/imu.py): on simulated SLIDER data with LSM6DSOX-like noise
and bias it cuts the report's complementary filter's tilt error by more than half, mainly by estimating the gyro
bias (at rest and in motion) and by trusting the accelerometer on a longer time constant while the torso
accelerates. Use it when the Pico streams raw gyro and accelerometer (the line's last six fields): the
quaternion the Pico computed is then ignored. Output convention as in filter.py: orientation of the IMU frame in
the world, Hamilton ``[w, x, y, z]``, heading drifting freely (no magnetometer), tilt absolute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import vqf

from slider_stack.hardware.imu.filter import PICO_RATE_HZ, Quat, Vec3


@dataclass(frozen=True)
class VqfConfig:
    """VQF tuning: accelerometer time constant tau_acc (s), bias estimation in motion / at rest, bias clip (deg/s)."""

    tau_acc: float = 3.0  # VQF's default; the complementary filter's equivalent is dt / (1 - c) = 0.48 s
    motion_bias: bool = True
    rest_bias: bool = True
    bias_clip_dps: float = 2.0  # LSM6DSOX zero-rate level is about +-1 deg/s; more means a fault

    def __post_init__(self) -> None:
        if not self.tau_acc > 0:
            raise ValueError(f"VqfConfig.tau_acc must be > 0 s (VQF's default is 3), got {self.tau_acc}")
        if not self.bias_clip_dps > 0:
            raise ValueError(f"VqfConfig.bias_clip_dps must be > 0 deg/s, got {self.bias_clip_dps}")


BASIC = VqfConfig(motion_bias=False, rest_bias=False)  # VQF without bias estimation, for the comparison


def _make(dt: float, config: VqfConfig) -> vqf.VQF:
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s (the Pico's period is 1/{PICO_RATE_HZ:g}), got {dt}")
    return vqf.VQF(
        float(dt),
        tauAcc=config.tau_acc,
        motionBiasEstEnabled=config.motion_bias,
        restBiasEstEnabled=config.rest_bias,
        biasClip=config.bias_clip_dps,
    )


def vqf_filter(gyro: Vec3, acc: Vec3, dt: float, config: VqfConfig = VqfConfig()) -> tuple[Quat, Vec3]:
    """Run VQF over a series sampled every dt s: gyro rad/s, acc m/s^2 (T, 3) -> q (T, 4), gyro bias rad/s (T, 3)."""
    gyro = np.ascontiguousarray(gyro, dtype=float)
    acc = np.ascontiguousarray(acc, dtype=float)
    if gyro.shape != acc.shape or gyro.ndim != 2 or gyro.shape[1] != 3:
        raise ValueError(f"gyro and acc must both be (T, 3); got {gyro.shape} and {acc.shape}")
    out = _make(dt, config).updateBatch(gyro, acc)
    return out["quat6D"], out["bias"]


class VqfStream:
    """Sample-by-sample VQF for one IMU stream at a fixed rate (the host node's online use)."""

    def __init__(self, dt: float = 1.0 / PICO_RATE_HZ, config: VqfConfig = VqfConfig()) -> None:
        self.dt = float(dt)
        self.config = config
        self._vqf = _make(self.dt, config)

    def update(self, gyro: Vec3, acc: Vec3) -> Quat:
        """Fuse one sample (rad/s, m/s^2); returns the orientation of the IMU in the world, (4,)."""
        g = np.ascontiguousarray(gyro, dtype=float)
        a = np.ascontiguousarray(acc, dtype=float)
        if g.shape != (3,) or a.shape != (3,) or not (np.all(np.isfinite(g)) and np.all(np.isfinite(a))):
            raise ValueError(f"gyro and acc must be finite (3,) arrays; got {g} and {a}")
        self._vqf.update(g, a)
        return np.asarray(self._vqf.getQuat6D())

    @property
    def bias(self) -> np.ndarray:
        """Current gyro bias estimate, rad/s (3,)."""
        return np.asarray(self._vqf.getBiasEstimate()[0])

    @property
    def resting(self) -> bool:
        """Whether VQF currently detects rest."""
        return bool(self._vqf.getRestDetected())

    def reset(self) -> None:
        """Forget the orientation and bias (e.g. after the Pico rebooted)."""
        self._vqf.resetState()
