"""An onboard estimation stack as a sensor: IMU + motion capture in, estimated state out.

:class:`OnboardEstimator` is a sensor role of the engine (``sense(t, x, sp, noise_row, y)``)
read at the IMU rate.  Everything that has memory — the IMU's last velocity, the motion-capture
delivery FIFO, Mahony's attitude filter, the position/velocity Kalman filter and its ring
buffer, the published estimate — lives in its parameter/state array ``sp``, which the engine
copies fresh for each run and which persists across calls.  Each call (one IMU sample):

1. the IMU measures gyro and specific force (:func:`blfquad.sensors.imu.imu_measure`);
2. every ``imu_rate / mocap_rate`` calls the cameras capture the pose (noise as
   :class:`~blfquad.sensors.state.MotionCaptureSensor`), delivered ``latency_samples``
   captures later;
3. the attitude filter (:func:`blfquad.estimation.attitude.mahony_update`) steps on gyro,
   accelerometer and the delivered mocap heading;
4. the position/velocity filter (:func:`blfquad.estimation.kalman.kf_step`) predicts with the
   world acceleration ``R̂ f_m − g e3`` and, when a capture is delivered, applies it at its
   capture time and re-propagates (latency compensation);
5. the output ``y`` (layout ``QY``): position and velocity as published at ``output_rate``
   (default the mocap rate: the outer loop's rate, held in between), attitude ``q̂`` and body
   rate ``ω_m − b̂`` at every call.

A controller read at the IMU rate (or any divisor of it) with this sensor is a two-rate stack:
its position loop sees new inputs at ``output_rate`` and its attitude loop at the control rate.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L
from ..sensors.imu import GRAVITY, IMU_NOISE, ImuModel, imu_measure
from ..sensors.state import POSE, Sensor, dropout_windows, in_dropout, perturbed_quaternion
from .attitude import ATT_B, ATT_N, ATT_Q, mahony_update
from .kalman import KF_AXIS, KF_N, KF_P, KF_V, kf_buffer_size, kf_init, kf_step, kf_store

#: parameters / state of the onboard estimator (fresh per run: the engine copies params())
ONBOARD_STATE = L.Layout("onboard.state", "parameters / state of onboard_sense", [
    L.Field("rate", (), "Hz", "IMU rate (this sensor's)"),
    L.Field("dt", (), "s", "IMU period"),
    L.Field("decimation", (), "", "IMU samples per capture"),
    L.Field("latency", (), "", "captures between capture and delivery"),
    L.Field("output_every", (), "", "IMU samples per published position/velocity"),
    L.Field("count", (), "", "calls so far"),
    L.Field("std_p", (), "m", "the position filter's measurement std"),
    L.Field("std_a", (), "m/s^2", "the position filter's acceleration-error std per step"),
    L.Field("k_p", (), "", "attitude-filter gain k_p"),
    L.Field("k_i", (), "", "attitude-filter gain k_i"),
    L.Field("k_acc", (), "", "attitude-filter gain k_acc"),
    L.Field("k_head", (), "", "attitude-filter gain k_head"),
    L.Field("heading", (), "flag", "1: correct yaw with the delivered mocap heading"),
    L.Field("std_bw", (), "m/s^2", "the position filter's bias random walk per step"),
    L.Field("std_b0", (), "m/s^2", "the position filter's initial bias std"),
    L.Field("drops", (), "", "index in sp of the mocap dropout windows (count, start/end pairs)"),
    L.Field("v_prev", 3, "m/s", "velocity at the last IMU sample"),
    L.Field("att", ATT_N, "", "attitude filter (layout attitude.state)"),
    L.Field("kf", KF_N, "", "position filter (layout kalman.axis, x y z)"),
    L.Field("pub", 6, "m, m/s", "published position, velocity"),
    L.Field("fifo", L.REST, "", "(latency + 1) sensors.pose, the filter's ring, the windows"),
])
_RATE, _DT, _DEC, _LAT = ONBOARD_STATE.offsets("rate", "dt", "decimation", "latency")
_OUT, _CNT, _STDP, _STDA = ONBOARD_STATE.offsets("output_every", "count", "std_p", "std_a")
_KP, _KI, _KACC, _KHEAD, _HEAD = ONBOARD_STATE.offsets("k_p", "k_i", "k_acc", "k_head", "heading")
_STDBW, _STDB0, _DROPS = ONBOARD_STATE.offsets("std_bw", "std_b0", "drops")
_VPREV, _ATT, _KF, _PUB, _FIFO = ONBOARD_STATE.offsets("v_prev", "att", "kf", "pub", "fifo")
_PUB_V = _PUB + 3  # the published velocity
#: noise row: the mocap's columns, then the IMU's
ONBOARD_NOISE = L.Layout("onboard.noise", "noise row of onboard_sense", [
    L.Field("pos", 3, "m", "motion-capture position noise"),
    L.Field("att", 3, "rad", "motion-capture attitude (small body rotation)"),
    L.Field("imu", IMU_NOISE, "", "the IMU's row (layout imu.noise)"),
])
_NZ_ATT, _NMOCAP = ONBOARD_NOISE.offsets("att", "imu")
N_NOISE = ONBOARD_NOISE.n
_PQ, _POSE_N = POSE.offset("quat"), POSE.n
_Q0, _V0, _W0 = L.QX_Q0, L.QX_V0, L.QX_W0


@njit(cache=True)
def onboard_sense(t, x, sp, nz, y):
    n = int(sp[_CNT])
    sp[_CNT] += 1.0
    dec = int(sp[_DEC])
    lat = int(sp[_LAT])
    depth = lat + 1
    buf0 = _FIFO + _POSE_N * depth
    gyro = np.empty(3)
    acc = np.empty(3)
    if n == 0:
        for i in range(3):
            sp[_VPREV + i] = x[_V0 + i]
    imu_measure(x, sp[_VPREV:_VPREV + 3], sp[_RATE], nz, _NMOCAP, gyro, acc)
    capture = n % dec == 0
    k = n // dec  # capture index
    if capture:  # push the noisy pose; the first capture fills the FIFO (at rest before)
        mw, mx, my, mz = perturbed_quaternion(x, nz[_NZ_ATT], nz[_NZ_ATT + 1], nz[_NZ_ATT + 2])
        for j in range(depth if n == 0 else 1):
            slot = j if n == 0 else k % depth
            b = _FIFO + _POSE_N * slot
            for i in range(3):
                sp[b + i] = x[i] + nz[i]
            sp[b + _PQ], sp[b + _PQ + 1], sp[b + _PQ + 2], sp[b + _PQ + 3] = mw, mx, my, mz
    out = _FIFO + _POSE_N * ((k + 1) % depth)  # the capture taken lat captures before capture k
    if n == 0:
        for i in range(4):
            sp[_ATT + ATT_Q + i] = sp[out + _PQ + i]
        for i in range(3):
            sp[_ATT + ATT_B + i] = 0.0
        z0 = sp[out:out + 3].copy()
        v0 = np.zeros(3)
        kf_init(sp, _KF, z0, v0, sp[_STDP], 0.01, sp[_STDB0])
        kf_store(sp, _KF, sp, buf0, 0, lat * dec)
    dropped = in_dropout(t, sp, int(sp[_DROPS]))  # a mocap dropout: nothing delivered
    mahony_update(sp, _ATT, gyro, acc, sp[out + _PQ:out + _POSE_N], sp[_HEAD] > 0.0 and not dropped,
                  sp[_DT],
                  sp[_KP], sp[_KI], sp[_KACC], sp[_KHEAD])
    # world acceleration from the estimated attitude
    q0 = _ATT + ATT_Q
    qw, qx, qy, qz = sp[q0], sp[q0 + 1], sp[q0 + 2], sp[q0 + 3]
    a = np.empty(3)
    a[0] = ((1.0 - 2.0 * (qy * qy + qz * qz)) * acc[0] + 2.0 * (qx * qy - qw * qz) * acc[1]
            + 2.0 * (qx * qz + qw * qy) * acc[2])
    a[1] = (2.0 * (qx * qy + qw * qz) * acc[0] + (1.0 - 2.0 * (qx * qx + qz * qz)) * acc[1]
            + 2.0 * (qy * qz - qw * qx) * acc[2])
    a[2] = (2.0 * (qx * qz - qw * qy) * acc[0] + 2.0 * (qy * qz + qw * qx) * acc[1]
            + (1.0 - 2.0 * (qx * qx + qy * qy)) * acc[2]) - GRAVITY
    z = sp[out:out + 3].copy()
    if n > 0:
        kf_step(sp, _KF, sp, buf0, n, lat * dec, a, sp[_DT], sp[_STDA], sp[_STDBW],
                capture and not dropped, z, sp[_STDP])
    if n % int(sp[_OUT]) == 0:
        for ax in range(3):
            sp[_PUB + ax] = sp[_KF + KF_AXIS * ax + KF_P]
            sp[_PUB_V + ax] = sp[_KF + KF_AXIS * ax + KF_V]
    for i in range(3):
        y[i] = sp[_PUB + i]
        y[_V0 + i] = sp[_PUB_V + i]
    for i in range(4):
        y[_Q0 + i] = sp[_ATT + ATT_Q + i]
    for i in range(3):
        y[_W0 + i] = gyro[i] - sp[_ATT + ATT_B + i]


class OnboardEstimator(Sensor):
    """IMU + motion capture fused onboard (module docstring); the engine reads it at
    ``imu.rate``.

    Parameters
    ----------
    imu : ImuModel
        The IMU (its rate is this sensor's rate).
    mocap_rate : int
        Capture rate, Hz (divides ``imu.rate``).
    latency_samples : int
        Captures between capture and delivery.
    std_position, std_attitude : float
        Motion-capture noise, m and rad.
    output_rate : int, optional
        Rate at which position/velocity are published (divides ``imu.rate``); default
        ``mocap_rate``.
    k_p, k_i, k_acc, k_head : float
        Attitude-filter gains (:class:`~blfquad.estimation.attitude.MahonyFilter`).
    use_heading : bool
        Correct yaw with the delivered mocap heading.
    kf_std_accel : float, optional
        The position filter's acceleration-error std per IMU step, m/s² (default: the IMU's
        white noise plus 0.05 m/s² for attitude error and unmodelled bias).
    kf_std_position : float, optional
        The filter's measurement std, m (default ``max(std_position, 1e-4)``).
    estimate_accel_bias : bool
        Carry the accelerometer bias in the position filter (default): initial std the
        IMU's datasheet tolerance, random walk the IMU's.
    dropouts : sequence of (start, end), s
        Motion-capture dropout windows: no capture reaches the filters (no heading
        correction, position and velocity dead-reckoned on the IMU).
    """

    n_noise = N_NOISE

    def __init__(self, imu: ImuModel | None = None, mocap_rate: int = 60,
                 latency_samples: int = 1, std_position: float = 5e-4,
                 std_attitude: float = 2e-3, output_rate: int | None = None, k_p: float = 1.0,
                 k_i: float = 0.05, k_acc: float = 1.0, k_head: float = 1.0,
                 use_heading: bool = True, kf_std_accel: float | None = None,
                 kf_std_position: float | None = None, estimate_accel_bias: bool = True,
                 dropouts=()):
        imu = imu if imu is not None else ImuModel()
        super().__init__(L.QY_N, imu.rate)
        output_rate = mocap_rate if output_rate is None else output_rate
        for k, v in dict(mocap_rate=mocap_rate, output_rate=output_rate).items():
            if int(v) != v or v <= 0 or imu.rate % v:
                raise ValueError(f"OnboardEstimator.{k} = {v!r} Hz must be a positive integer "
                                 f"dividing the IMU rate {imu.rate} Hz")
        if int(latency_samples) != latency_samples or latency_samples < 0:
            raise ValueError(f"OnboardEstimator.latency_samples must be an integer >= 0, got "
                             f"{latency_samples!r}")
        for name, val in dict(std_position=std_position, std_attitude=std_attitude).items():
            if not np.isfinite(val) or val < 0:
                raise ValueError(f"OnboardEstimator.{name} must be >= 0, got {val!r}")
        self.dropouts = dropout_windows(dropouts, "OnboardEstimator")
        self.imu = imu
        self.mocap_rate, self.latency_samples = int(mocap_rate), int(latency_samples)
        self.output_rate = int(output_rate)
        self.std_position, self.std_attitude = float(std_position), float(std_attitude)
        self.gains = (float(k_p), float(k_i), float(k_acc), float(k_head))
        self.use_heading = bool(use_heading)
        self.kf_std_accel = (float(np.hypot(imu.std_accel, 0.05)) if kf_std_accel is None
                             else float(kf_std_accel))
        self.estimate_accel_bias = bool(estimate_accel_bias)
        self.kf_std_position = float(max(self.std_position, 1e-4) if kf_std_position is None
                                     else kf_std_position)

    @property
    def latency(self) -> float:
        """Delivery delay of a capture, s."""
        return self.latency_samples / self.mocap_rate

    @property
    def fn(self):
        return onboard_sense

    def params(self) -> np.ndarray:
        dec = self.imu.rate // self.mocap_rate
        depth = self.latency_samples + 1
        n = _FIFO + _POSE_N * depth + kf_buffer_size(self.latency_samples * dec)
        sp = np.zeros(n + self.dropouts.shape[0])
        sp[_DROPS] = n
        sp[n:] = self.dropouts
        sp[_RATE] = self.imu.rate
        sp[_DT] = 1.0 / self.imu.rate
        sp[_DEC] = dec
        sp[_LAT] = self.latency_samples
        sp[_OUT] = self.imu.rate // self.output_rate
        sp[_STDP], sp[_STDA] = self.kf_std_position, self.kf_std_accel
        sp[_KP], sp[_KI], sp[_KACC], sp[_KHEAD] = self.gains
        sp[_HEAD] = 1.0 if self.use_heading else 0.0
        if self.estimate_accel_bias:
            sp[_STDBW] = self.imu.accel_bias_walk / np.sqrt(self.imu.rate)
            sp[_STDB0] = self.imu.accel_bias_range / np.sqrt(3.0)  # uniform's std
        return sp

    def draw_noise(self, rng, n_samples):
        out = np.empty((n_samples, N_NOISE))
        std = np.r_[[self.std_position] * 3, [self.std_attitude] * 3]
        out[:, :_NMOCAP] = rng.standard_normal((n_samples, _NMOCAP)) * std
        out[:, _NMOCAP:] = self.imu.draw(rng, n_samples)
        return out
