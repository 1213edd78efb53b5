"""A MEMS inertial measurement unit: gyroscope and accelerometer at their own rate.

Body frame FLU, world ENU (z up), SI units.  The gyro measures the body rate, the
accelerometer the specific force ``f = Rᵀ(v̇ + g e3)`` (m/s², about ``+g e3`` at rest), both with
white noise, a constant initial bias and a bias random walk::

    ω_m = ω + b_g + n_g,      b_g(k+1) = b_g(k) + w_g,   n_g ~ N(0, σ_g²), w_g ~ N(0, σ_bg²)
    f_m = f + b_a + n_a,      b_a(k+1) = b_a(k) + w_a

with per-sample standard deviations from the continuous densities at the sample rate ``f_s``:
``σ = N √f_s`` (white noise) and ``σ_b = K / √f_s`` (random walk).  The specific force is the
mean over the last sample interval, ``Rᵀ((v_k − v_{k−1}) f_s + g e3)``: what an IMU's
delta-velocity output reports (the accelerometer's internal low-pass is not modelled).

Default parameters: TDK InvenSense **ICM-20602** datasheet (DS-000176 rev. 1.0), section 3.1/3.2:

* gyro rate-noise spectral density 0.004 °/s/√Hz → 6.98e-5 rad/s/√Hz; zero-rate-output initial
  tolerance ±1 °/s → bias drawn per axis uniformly in ±0.0175 rad/s;
* accelerometer noise spectral density 100 µg/√Hz → 9.81e-4 m/s²/√Hz; zero-g initial tolerance
  ±25 mg → bias drawn uniformly in ±0.245 m/s².

The datasheet gives no bias random walk (it gives temperature drift); the defaults
(gyro 1e-5 rad/s²/√Hz, accelerometer 1e-4 m/s³/√Hz) are of the order Allan-variance
identifications report for this class of part, and are ours.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L
from ..constants import GRAVITY
from ..rotations import quat_to_rot_scalars

#: ICM-20602 datasheet values (SI): noise densities and initial-bias half-ranges.
ICM20602 = dict(gyro_noise_density=0.004 * np.pi / 180.0,     # rad/s/√Hz
                accel_noise_density=100e-6 * GRAVITY,          # m/s²/√Hz
                gyro_bias_range=1.0 * np.pi / 180.0,           # rad/s (±)
                accel_bias_range=25e-3 * GRAVITY,              # m/s² (±)
                gyro_bias_walk=1e-5,                           # rad/s²/√Hz (ours, see above)
                accel_bias_walk=1e-4)                          # m/s³/√Hz (ours, see above)

#: columns of an IMU noise row (see ImuModel.draw)
IMU_NOISE_ROW = L.Layout("imu.noise", "noise row of an IMU sample", [
    L.Field("gyro_noise", 3, "rad/s", "white gyro noise"),
    L.Field("accel_noise", 3, "m/s^2", "white accelerometer noise"),
    L.Field("gyro_bias", 3, "rad/s", "gyro bias (initial value plus random walk)"),
    L.Field("accel_bias", 3, "m/s^2", "accelerometer bias (initial value plus random walk)"),
])
IMU_NG, IMU_NA = IMU_NOISE_ROW.offsets("gyro_noise", "accel_noise")
IMU_BG, IMU_BA = IMU_NOISE_ROW.offsets("gyro_bias", "accel_bias")
IMU_NOISE = IMU_NOISE_ROW.n
#: one IMU reading (a row of ImuModel.sample)
IMU_READING = L.Layout("imu.reading", "one IMU reading", [
    L.Field("gyro", 3, "rad/s", "body rate"),
    L.Field("accel", 3, "m/s^2", "specific force, body axes"),
])
_RG, _RA = IMU_READING.offsets("gyro", "accel")
_Q0, _V0, _W0 = L.QX_Q0, L.QX_V0, L.QX_W0


@njit(cache=True, inline="always")
def imu_measure(x, v_prev, rate, nz, off, gyro, acc):
    """One IMU sample of the plant state ``x`` (layout ``QX``): body rate ``gyro`` (rad/s) and
    specific force ``acc`` (m/s², body axes) over the interval since the velocity ``v_prev``
    (world, m/s) was recorded ``1/rate`` s ago; noise and bias from ``nz[off:off + 12]``
    (white gyro, white accel, gyro bias, accel bias).  ``v_prev`` is set to the current
    velocity."""
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = quat_to_rot_scalars(
        x[_Q0], x[_Q0 + 1], x[_Q0 + 2], x[_Q0 + 3])
    a0 = (x[_V0] - v_prev[0]) * rate
    a1 = (x[_V0 + 1] - v_prev[1]) * rate
    a2 = (x[_V0 + 2] - v_prev[2]) * rate + GRAVITY
    for i in range(3):
        v_prev[i] = x[_V0 + i]
    acc[0] = R00 * a0 + R10 * a1 + R20 * a2
    acc[1] = R01 * a0 + R11 * a1 + R21 * a2
    acc[2] = R02 * a0 + R12 * a1 + R22 * a2
    for i in range(3):
        gyro[i] = x[_W0 + i] + nz[off + IMU_NG + i] + nz[off + IMU_BG + i]
        acc[i] += nz[off + IMU_NA + i] + nz[off + IMU_BA + i]


@njit(cache=True)
def imu_series(xs, rate, noise, out):
    """IMU samples of the states ``xs`` (S, 17) taken at ``rate`` Hz into ``out`` (S, 6):
    gyro then accelerometer.  The first sample treats the vehicle as unaccelerated before."""
    v_prev = xs[0, _V0:_V0 + 3].copy()
    g = np.empty(3)
    a = np.empty(3)
    zero = np.zeros(IMU_NOISE)
    for k in range(xs.shape[0]):
        if noise.shape[0] > k:
            imu_measure(xs[k], v_prev, rate, noise[k], 0, g, a)
        else:
            imu_measure(xs[k], v_prev, rate, zero, 0, g, a)
        for i in range(3):
            out[k, _RG + i] = g[i]
            out[k, _RA + i] = a[i]


class ImuModel:
    """The noise and bias of a MEMS IMU sampled at ``rate`` Hz (module docstring).

    Parameters
    ----------
    rate : int
        Sample rate, Hz.
    gyro_noise_density, accel_noise_density : float
        rad/s/√Hz, m/s²/√Hz.
    gyro_bias_walk, accel_bias_walk : float
        Bias random-walk densities, rad/s²/√Hz, m/s³/√Hz.
    gyro_bias, accel_bias : (3,) or None
        Initial biases, rad/s, m/s²; ``None`` draws them uniformly within
        ``±gyro_bias_range``/``±accel_bias_range`` from the run's generator.
    gyro_bias_range, accel_bias_range : float
        Datasheet initial-tolerance half-ranges, rad/s, m/s².
    bias_jumps : sequence of (time s, "gyro" or "accel", (3,) vector)
        Bias jump faults: from the sample at ``time`` on (sample ``k`` is taken at ``k / rate``
        s) the gyro's (rad/s) or accelerometer's (m/s²) bias is higher by the vector.

    Defaults: :data:`ICM20602`.
    """

    def __init__(self, rate: int = 600, gyro_noise_density=ICM20602["gyro_noise_density"],
                 accel_noise_density=ICM20602["accel_noise_density"],
                 gyro_bias_walk=ICM20602["gyro_bias_walk"],
                 accel_bias_walk=ICM20602["accel_bias_walk"],
                 gyro_bias=None, accel_bias=None,
                 gyro_bias_range=ICM20602["gyro_bias_range"],
                 accel_bias_range=ICM20602["accel_bias_range"], bias_jumps=()):
        if int(rate) != rate or rate <= 0:
            raise ValueError(f"ImuModel.rate must be a positive integer (Hz), got {rate!r}")
        vals = dict(gyro_noise_density=gyro_noise_density, accel_noise_density=accel_noise_density,
                    gyro_bias_walk=gyro_bias_walk, accel_bias_walk=accel_bias_walk,
                    gyro_bias_range=gyro_bias_range, accel_bias_range=accel_bias_range)
        for k, v in vals.items():
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"ImuModel.{k} must be >= 0, got {v!r}")
        self.rate = int(rate)
        jumps = []
        for jump in bias_jumps:
            try:
                time, which, vec = jump
                v = np.asarray(vec, float)
            except (TypeError, ValueError):
                raise ValueError(f"ImuModel.bias_jumps: each must be (time, 'gyro'|'accel', "
                                 f"vector), got {jump!r}") from None
            if (which not in ("gyro", "accel") or v.shape != (3,) or not np.all(np.isfinite(v))
                    or not np.isfinite(time) or time < 0):
                raise ValueError(f"ImuModel.bias_jumps: each must be (time >= 0 s, "
                                 f"'gyro'|'accel', 3 finite numbers), got {jump!r}")
            jumps.append((float(time), which, v))
        self.bias_jumps = tuple(jumps)
        self.gyro_noise_density = float(gyro_noise_density)
        self.accel_noise_density = float(accel_noise_density)
        self.gyro_bias_walk, self.accel_bias_walk = float(gyro_bias_walk), float(accel_bias_walk)
        self.gyro_bias_range = float(gyro_bias_range)
        self.accel_bias_range = float(accel_bias_range)
        self.gyro_bias = None if gyro_bias is None else np.broadcast_to(
            np.asarray(gyro_bias, float), (3,)).copy()
        self.accel_bias = None if accel_bias is None else np.broadcast_to(
            np.asarray(accel_bias, float), (3,)).copy()

    @property
    def std_gyro(self) -> float:
        """White gyro noise per sample, rad/s."""
        return self.gyro_noise_density * np.sqrt(self.rate)

    @property
    def std_accel(self) -> float:
        """White accelerometer noise per sample, m/s²."""
        return self.accel_noise_density * np.sqrt(self.rate)

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Noise rows for ``n`` samples, (n, 12): white gyro, white accel, gyro bias, accel
        bias (the bias columns are the biases' paths: initial value plus random walk)."""
        out = np.empty((n, IMU_NOISE))
        out[:, IMU_NG:IMU_NG + 3] = rng.standard_normal((n, 3)) * self.std_gyro
        out[:, IMU_NA:IMU_NA + 3] = rng.standard_normal((n, 3)) * self.std_accel
        bg = (self.gyro_bias if self.gyro_bias is not None
              else rng.uniform(-self.gyro_bias_range, self.gyro_bias_range, 3))
        ba = (self.accel_bias if self.accel_bias is not None
              else rng.uniform(-self.accel_bias_range, self.accel_bias_range, 3))
        sq = 1.0 / np.sqrt(self.rate)
        wg = rng.standard_normal((n, 3)) * self.gyro_bias_walk * sq
        wa = rng.standard_normal((n, 3)) * self.accel_bias_walk * sq
        wg[0] = wa[0] = 0.0
        out[:, IMU_BG:IMU_BG + 3] = bg + np.cumsum(wg, axis=0)
        out[:, IMU_BA:IMU_BA + 3] = ba + np.cumsum(wa, axis=0)
        self._add_jumps(out)
        return out

    def _add_jumps(self, noise: np.ndarray) -> None:
        for time, which, v in self.bias_jumps:
            k = int(np.ceil(time * self.rate - 1e-9))
            col = IMU_BG if which == "gyro" else IMU_BA
            noise[k:, col:col + 3] += v

    def sample(self, xs: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """IMU readings (S, 6) — gyro rad/s, accelerometer m/s² — of the plant states ``xs``
        (S, 17) sampled at :attr:`rate`; noiseless (biases included if given) without ``rng``."""
        xs = np.ascontiguousarray(xs, float)
        if rng is not None:
            noise = self.draw(rng, xs.shape[0])
        else:
            noise = np.zeros((xs.shape[0], IMU_NOISE))
            if self.gyro_bias is not None:
                noise[:, IMU_BG:IMU_BG + 3] = self.gyro_bias
            if self.accel_bias is not None:
                noise[:, IMU_BA:IMU_BA + 3] = self.accel_bias
            self._add_jumps(noise)
        out = np.empty((xs.shape[0], IMU_READING.n))
        imu_series(xs, float(self.rate), noise, out)
        return out
