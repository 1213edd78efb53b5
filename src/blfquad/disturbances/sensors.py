"""Sensor models: what a controller measures of the true state.

A sensor has a compiled ``fn(t, x, sp, noise_row, y)``, a sampling rate (an integer divisor of
the physics rate; ``None`` samples every physics step) and, if noisy, draws its noise up front
from the run's explicit :class:`numpy.random.Generator` so runs are reproducible from the seed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L


class Sensor:
    """Base: perfect measurement of the first ``ny`` state entries at every physics step."""

    n_noise = 0

    def __init__(self, ny: int, rate: int | None = None):
        self.ny = int(ny)
        self.rate = rate

    @property
    def fn(self):
        return _prefix_sense

    def params(self) -> np.ndarray:
        return np.zeros(1)

    def draw_noise(self, rng: np.random.Generator, n_samples: int) -> np.ndarray:
        """Noise for ``n_samples`` samples, shape (S, n_noise); S = 0 for a noiseless sensor."""
        return np.zeros((0, max(self.n_noise, 1)))


@njit(cache=True)
def _prefix_sense(t, x, sp, noise_row, y):
    for i in range(y.shape[0]):
        y[i] = x[i]


@njit(cache=True)
def _quadrotor_sense(t, x, sp, nz, y):
    # position, velocity, body rates: additive; attitude: small rotation δ (body) applied on the
    # right, q_meas = q ⊗ exp(δ/2) to first order, then renormalised.
    for i in range(3):
        y[i] = x[i] + nz[i]
        y[3 + i] = x[3 + i] + nz[3 + i]
        y[10 + i] = x[10 + i] + nz[9 + i]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    dx, dy, dz = 0.5 * nz[6], 0.5 * nz[7], 0.5 * nz[8]
    mw = qw - qx * dx - qy * dy - qz * dz
    mx = qx + qw * dx + qy * dz - qz * dy
    my = qy + qw * dy + qz * dx - qx * dz
    mz = qz + qw * dz + qx * dy - qy * dx
    n = 1.0 / np.sqrt(mw * mw + mx * mx + my * my + mz * mz)
    y[6] = mw * n
    y[7] = mx * n
    y[8] = my * n
    y[9] = mz * n


class QuadrotorSensor(Sensor):
    """Pose, velocity and body-rate measurement of a quadrotor (layout ``QY``).

    Parameters
    ----------
    rate : int, optional
        Sampling rate, Hz (an integer divisor of the physics rate); default every step.
    std_position, std_velocity, std_attitude, std_rate : float
        Standard deviations of white Gaussian noise: m, m/s, rad (rotation angle per axis),
        rad/s.  All zero (default) gives a perfect sensor.
    """

    n_noise = 12

    def __init__(self, rate=None, std_position=0.0, std_velocity=0.0, std_attitude=0.0,
                 std_rate=0.0):
        super().__init__(L.QY_N, rate)
        stds = dict(std_position=std_position, std_velocity=std_velocity,
                    std_attitude=std_attitude, std_rate=std_rate)
        for k, v in stds.items():
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"QuadrotorSensor.{k} must be >= 0, got {v}")
        self.std = np.repeat([std_position, std_velocity, std_attitude, std_rate], 3)

    @property
    def fn(self):
        return _quadrotor_sense

    def draw_noise(self, rng, n_samples):
        if not np.any(self.std):
            return np.zeros((0, self.n_noise))
        return rng.standard_normal((n_samples, self.n_noise)) * self.std
