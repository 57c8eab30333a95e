"""Sensor model of the simulated hopper (ROS-free): which coordinates are measured, Gaussian
noise and encoder quantization, seeded for reproducibility."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hopper_description.parameters import HopperParams

SENSOR_SETS = {
    # name: (positions measured, velocities measured) for (z_b, y, delta)
    "full": ((True, True, True), (True, True, True)),
    "no_spring": ((True, True, False), (True, True, False)),  # the predecessor robot
    "positions": ((True, True, True), (False, False, False)),
}


@dataclass
class SensorConfig:
    sensor_set: str = "full"
    pos_noise: tuple[float, float, float] = (2e-5, 2e-6, 2e-5)  # [m] std
    vel_noise: tuple[float, float, float] = (2e-3, 2e-4, 2e-3)  # [m/s] std
    quantize: bool = True
    seed: int = 0


class SensorModel:
    def __init__(self, params: HopperParams, config: SensorConfig | None = None):
        self.cfg = cfg = config or SensorConfig()
        if cfg.sensor_set not in SENSOR_SETS:
            raise ValueError(f"sensor_set {cfg.sensor_set!r} not in {sorted(SENSOR_SETS)}")
        self.measured_pos, self.measured_vel = SENSOR_SETS[cfg.sensor_set]
        self.resolution = np.array(
            [params.enc_body_resolution, params.enc_mover_resolution, params.enc_spring_resolution]
        )
        self.rng = np.random.default_rng(cfg.seed)
        self._std = np.array([*cfg.pos_noise, *cfg.vel_noise])
        self._noise = np.zeros((0, 6))
        self._next = 0
        self._pos_off = ~np.array(self.measured_pos)
        self._vel_off = ~np.array(self.measured_vel)

    def measure(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Measured positions and velocities (NaN where not measured) of the true state x."""
        if self._next >= len(self._noise):  # noise drawn in blocks: one draw per 1024 samples
            self._noise = self.rng.normal(0.0, self._std, size=(1024, 6))
            self._next = 0
        y = np.asarray(x, float)[:6] + self._noise[self._next]
        self._next += 1
        pos, vel = y[:3], y[3:]
        if self.cfg.quantize:
            pos = np.round(pos / self.resolution) * self.resolution
        pos[self._pos_off] = np.nan
        vel[self._vel_off] = np.nan
        return pos, vel
