"""Sensor models: what a controller measures of the true state.

A sensor has a compiled ``fn(t, x, sp, noise_row, y)``, a sampling rate (an integer divisor of
the physics rate; ``None`` samples it when the controller runs) and, if noisy, draws its noise up
front from the run's explicit :class:`numpy.random.Generator` so runs are reproducible from the
seed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L


def draw_scaled_normal(rng: np.random.Generator, n_samples: int, std: np.ndarray) -> np.ndarray:
    """White Gaussian noise of per-channel standard deviation ``std``, shape (n_samples, C).

    One standard-normal draw per entry in row order, scaled in place (the same products as
    ``rng.standard_normal((n, C)) * std`` without a second array); (0, C) when every ``std`` is
    zero (a noiseless sensor draws nothing).  Drawing ``a`` rows and then ``b`` more from the same
    generator gives exactly the rows of one draw of ``a + b`` (NumPy's ziggurat keeps no state
    between calls): a ``draw_noise`` built on it is marked ``prefix_consistent``, and the
    simulator may then draw a long run's noise in two parts (:func:`blfquad.sim.simulate`).

    Parameters
    ----------
    rng : numpy.random.Generator
    n_samples : int
        Number of sensor samples (rows).
    std : ndarray, shape (C,)
        Standard deviation of each channel, in the channel's unit.
    """
    std = np.asarray(std, float)
    if not np.any(std):
        return np.zeros((0, std.shape[0]))
    z = rng.standard_normal((n_samples, std.shape[0]))
    z *= std
    return z


class Sensor:
    """Base: perfect measurement of the first ``ny`` state entries (at the control rate unless
    ``rate`` is given)."""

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


_Q0, _V0, _W0 = L.QX_Q0, L.QX_V0, L.QX_W0  # state and measurement share these offsets
#: noise row of the full-state quadrotor sensor: additive on p, v, ω; a small rotation on q
STATE_NOISE = L.Layout("sensors.state_noise", "noise row of the quadrotor state sensor", [
    L.Field("pos", 3, "m", "position noise"),
    L.Field("vel", 3, "m/s", "velocity noise"),
    L.Field("att", 3, "rad", "small body rotation applied to the attitude"),
    L.Field("omega", 3, "rad/s", "body-rate noise"),
])
_NZ_V, _NZ_A, _NZ_W = STATE_NOISE.offsets("vel", "att", "omega")


@njit(cache=True, inline="always")
def perturbed_quaternion(x, d0, d1, d2):
    """The state's attitude turned by the small body rotation ``d`` (rad):
    ``q ⊗ (1, d/2)``, renormalised."""
    qw, qx, qy, qz = x[_Q0], x[_Q0 + 1], x[_Q0 + 2], x[_Q0 + 3]
    dx, dy, dz = 0.5 * d0, 0.5 * d1, 0.5 * d2
    mw = qw - qx * dx - qy * dy - qz * dz
    mx = qx + qw * dx + qy * dz - qz * dy
    my = qy + qw * dy + qz * dx - qx * dz
    mz = qz + qw * dz + qx * dy - qy * dx
    n = 1.0 / np.sqrt(mw * mw + mx * mx + my * my + mz * mz)
    return mw * n, mx * n, my * n, mz * n


@njit(cache=True)
def _quadrotor_sense(t, x, sp, nz, y):
    # position, velocity, body rates: additive; attitude: small rotation δ (body) applied on the
    # right, q_meas = q ⊗ exp(δ/2) to first order, then renormalised.
    for i in range(3):
        y[i] = x[i] + nz[i]
        y[_V0 + i] = x[_V0 + i] + nz[_NZ_V + i]
        y[_W0 + i] = x[_W0 + i] + nz[_NZ_W + i]
    y[_Q0], y[_Q0 + 1], y[_Q0 + 2], y[_Q0 + 3] = perturbed_quaternion(
        x, nz[_NZ_A], nz[_NZ_A + 1], nz[_NZ_A + 2])


@njit(cache=True, inline="always")
def in_dropout(t, sp, at):
    """True while ``t`` (s) lies in one of the dropout windows stored at ``sp[at]`` (count)
    then ``sp[at + 1 + 2 j], sp[at + 2 + 2 j]`` (start, end: ``start <= t < end``)."""
    for j in range(int(sp[at])):
        if sp[at + 1 + 2 * j] - 1e-9 <= t < sp[at + 2 + 2 * j] - 1e-9:
            return True
    return False


def dropout_windows(dropouts, owner: str) -> np.ndarray:
    """The packed windows of ``dropouts`` (``(start, end)`` s pairs): count, then the pairs."""
    out = [float(len(dropouts))]
    for start, end in dropouts:
        if not (np.isfinite(start) and np.isfinite(end) and 0 <= start < end):
            raise ValueError(f"{owner}.dropouts: each must be (start, end) s with "
                             f"0 <= start < end, got {(start, end)!r}")
        out += [float(start), float(end)]
    return np.array(out)


#: state of the holding quadrotor sensor (fresh per run): held-sample flag, sample, windows
HOLD_STATE = L.Layout("sensors.hold", "parameters / state of the quadrotor sensor with dropouts", [
    L.Field("have", (), "flag", "1 once a sample is held"),
    L.Field("y", L.QY_N, "", "the held sample (layout quadrotor.measurement)"),
    L.Field("dropouts", L.REST, "s", "dropout windows: count, then start/end pairs"),
])
_QS_HAVE, _QS_Y, _QS_DROP = HOLD_STATE.offsets("have", "y", "dropouts")


@njit(cache=True)
def _quadrotor_sense_hold(t, x, sp, nz, y):
    # a dropout delivers the last sample taken before it (a link that goes quiet)
    if sp[_QS_HAVE] > 0.0 and in_dropout(t, sp, _QS_DROP):
        for i in range(y.shape[0]):
            y[i] = sp[_QS_Y + i]
        return
    _quadrotor_sense(t, x, sp, nz, y)
    for i in range(y.shape[0]):
        sp[_QS_Y + i] = y[i]
    sp[_QS_HAVE] = 1.0


class QuadrotorSensor(Sensor):
    """Pose, velocity and body-rate measurement of a quadrotor (layout ``QY``).

    Parameters
    ----------
    rate : int, optional
        Sampling rate, Hz (an integer divisor of the physics rate); default the control rate.
    std_position, std_velocity, std_attitude, std_rate : float
        Standard deviations of white Gaussian noise: m, m/s, rad (rotation angle per axis),
        rad/s.  All zero (default) gives a perfect sensor.
    dropouts : sequence of (start, end), s
        Windows in which no new sample arrives: the sensor delivers the last sample taken
        before (a motion-capture dropout fault).
    """

    n_noise = STATE_NOISE.n

    def __init__(self, rate=None, std_position=0.0, std_velocity=0.0, std_attitude=0.0,
                 std_rate=0.0, dropouts=()):
        super().__init__(L.QY_N, rate)
        self.dropouts = dropout_windows(dropouts, "QuadrotorSensor")
        stds = dict(std_position=std_position, std_velocity=std_velocity,
                    std_attitude=std_attitude, std_rate=std_rate)
        for k, v in stds.items():
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"QuadrotorSensor.{k} must be >= 0, got {v}")
        self.std = np.repeat([std_position, std_velocity, std_attitude, std_rate], 3)

    @property
    def fn(self):
        return _quadrotor_sense_hold if self.dropouts[0] > 0 else _quadrotor_sense

    def params(self) -> np.ndarray:
        if self.dropouts[0] == 0:
            return np.zeros(1)
        return np.r_[np.zeros(_QS_DROP), self.dropouts]

    def draw_noise(self, rng, n_samples):
        return draw_scaled_normal(rng, n_samples, self.std)

    draw_noise.prefix_consistent = True  # type: ignore[attr-defined]  # see draw_scaled_normal


# --- motion capture ----------------------------------------------------------------------------
#: a pose as motion capture delivers it
POSE = L.Layout("sensors.pose", "a motion-capture pose", [
    L.Field("pos", 3, "m", "position"),
    L.Field("quat", 4, "", "attitude quaternion (w, x, y, z)"),
])
_PQ, _POSE_N = POSE.offset("quat"), POSE.n
#: parameter/state vector of the mocap sensor (fresh per run: the engine copies params())
MOCAP_STATE = L.Layout("sensors.mocap", "parameters / state of the motion-capture sensor", [
    L.Field("dt", (), "s", "capture interval"),
    L.Field("latency", (), "", "captures between capture and delivery"),
    L.Field("alpha_v", (), "", "velocity low-pass coefficient per capture"),
    L.Field("alpha_w", (), "", "body-rate low-pass coefficient per capture"),
    L.Field("init", (), "flag", "1 once the first capture filled the FIFO"),
    L.Field("head", (), "", "FIFO head"),
    L.Field("prev", POSE.n, "m, -", "previous delivered pose (layout sensors.pose)"),
    L.Field("v", 3, "m/s", "filtered velocity estimate"),
    L.Field("w", 3, "rad/s", "filtered body-rate estimate"),
    L.Field("gyro", (), "flag", "1: body rates from the onboard gyro, 0: from mocap differences"),
    L.Field("decimation", (), "", "sensor calls per capture"),
    L.Field("count", (), "", "calls so far"),
    L.Field("anchor", (), "flag", "1: a dropout ended, the next pose re-anchors the differences"),
    L.Field("drops", (), "", "index in sp of the dropout windows (count, then start/end pairs)"),
    L.Field("fifo", L.REST, "m, -", "(latency + 1) poses, then the dropout windows"),
])
_MC_DT, _MC_LAT = MOCAP_STATE.offsets("dt", "latency")
_MC_AV, _MC_AW = MOCAP_STATE.offsets("alpha_v", "alpha_w")
_MC_INIT, _MC_HEAD = MOCAP_STATE.offsets("init", "head")
_MC_PREV, _MC_V, _MC_W = MOCAP_STATE.offsets("prev", "v", "w")
_MC_GYRO = MOCAP_STATE.offset("gyro")
_MC_DEC, _MC_CNT = MOCAP_STATE.offsets("decimation", "count")
_MC_ANCHOR, _MC_DROPS = MOCAP_STATE.offsets("anchor", "drops")
_MC_FIFO = MOCAP_STATE.offset("fifo")
#: noise row of the mocap sensor
MOCAP_NOISE = L.Layout("sensors.mocap_noise", "noise row of the motion-capture sensor", [
    L.Field("pos", 3, "m", "position noise"),
    L.Field("att", 3, "rad", "small body rotation of the attitude"),
    L.Field("gyro", 3, "rad/s", "gyro noise"),
])
_MZ_A, _MZ_G = MOCAP_NOISE.offsets("att", "gyro")


@njit(cache=True)
def _mocap_capture(x, sp, nz, deliver):
    """One camera sample: push the noisy pose, deliver the one ``lat`` samples old, update the
    finite-difference velocity and rate estimates.  Without ``deliver`` (a dropout) nothing
    reaches the controller: the delivered pose and the estimates are held, and the first pose
    delivered after re-anchors the differences instead of differencing across the gap."""
    dt = sp[_MC_DT]
    depth = int(sp[_MC_LAT]) + 1
    mw, mx, my, mz = perturbed_quaternion(x, nz[_MZ_A], nz[_MZ_A + 1], nz[_MZ_A + 2])
    head = int(sp[_MC_HEAD])
    first = sp[_MC_INIT] == 0.0
    for j in range(depth if first else 1):  # the first sample fills the FIFO: at rest before
        if not first:
            head = (head + 1) % depth
        b = _MC_FIFO + _POSE_N * (j if first else head)
        for i in range(3):
            sp[b + i] = x[i] + nz[i]
        sp[b + _PQ], sp[b + _PQ + 1], sp[b + _PQ + 2], sp[b + _PQ + 3] = mw, mx, my, mz
    sp[_MC_HEAD] = head
    out = _MC_FIFO + _POSE_N * ((head + 1) % depth)
    if first:
        for i in range(_POSE_N):
            sp[_MC_PREV + i] = sp[out + i]
        for i in range(6):  # v and w
            sp[_MC_V + i] = 0.0
        sp[_MC_INIT] = 1.0
    if not deliver:
        sp[_MC_ANCHOR] = 1.0
        return
    if sp[_MC_ANCHOR] > 0.0:
        sp[_MC_ANCHOR] = 0.0
        for i in range(_POSE_N):
            sp[_MC_PREV + i] = sp[out + i]
        return
    pq, oq = _MC_PREV + _PQ, out + _PQ
    pw, px, py, pz = sp[pq], sp[pq + 1], sp[pq + 2], sp[pq + 3]
    cw, cx, cy, cz = sp[oq], sp[oq + 1], sp[oq + 2], sp[oq + 3]
    if pw * cw + px * cx + py * cy + pz * cz < 0.0:  # same hemisphere as the previous sample
        cw, cx, cy, cz = -cw, -cx, -cy, -cz
    # δq = q_prev* ⊗ q_now ≈ (1, ω dt / 2) in body axes
    ew = pw * cw + px * cx + py * cy + pz * cz
    ex = pw * cx - px * cw - py * cz + pz * cy
    ey = pw * cy + px * cz - py * cw - pz * cx
    ez = pw * cz - px * cy + py * cx - pz * cw
    s = 2.0 / dt if ew >= 0.0 else -2.0 / dt
    w_raw = (ex * s, ey * s, ez * s)
    for i in range(3):
        v_raw = (sp[out + i] - sp[_MC_PREV + i]) / dt
        sp[_MC_V + i] += sp[_MC_AV] * (v_raw - sp[_MC_V + i])
        sp[_MC_W + i] += sp[_MC_AW] * (w_raw[i] - sp[_MC_W + i])
        sp[_MC_PREV + i] = sp[out + i]
    sp[pq], sp[pq + 1], sp[pq + 2], sp[pq + 3] = cw, cx, cy, cz


@njit(cache=True)
def _mocap_sense(t, x, sp, nz, y):
    if int(sp[_MC_CNT]) % int(sp[_MC_DEC]) == 0:
        _mocap_capture(x, sp, nz, not in_dropout(t, sp, int(sp[_MC_DROPS])))
    sp[_MC_CNT] += 1.0
    gyro = sp[_MC_GYRO] > 0.0
    for i in range(3):
        y[i] = sp[_MC_PREV + i]
        y[_V0 + i] = sp[_MC_V + i]
        # body rates: the onboard gyro (now, at every call) or the mocap finite difference
        y[_W0 + i] = x[_W0 + i] + nz[_MZ_G + i] if gyro else sp[_MC_W + i]
    for i in range(4):
        y[_Q0 + i] = sp[_MC_PREV + _PQ + i]


class MotionCaptureSensor(Sensor):
    """Motion capture (pose only) at a low rate with latency and noise, plus an onboard gyro, as
    an indoor flight stack sees the vehicle.

    Each capture the cameras measure position (white noise ``std_position``, m) and attitude (a
    random small rotation of ``std_attitude`` rad per axis); the sample reaches the controller
    ``latency_samples`` captures later and is held until the next.  Velocity is not measured: it
    is estimated from successive delivered samples by finite differences through a first-order
    low-pass filter of cut-off ``velocity_cutoff`` (Hz), with the lag and noise that brings.
    Body rates come, as on a real flight controller, from the onboard gyro at every call (no
    latency, white noise ``std_gyro`` rad/s); with ``gyro=False`` they are finite differences of
    the mocap attitude, low-passed at ``rate_cutoff`` Hz (at 60 Hz and 2 mrad attitude noise
    that estimate carries about 0.3 rad/s of noise).

    Parameters
    ----------
    rate : int
        Capture rate, Hz.
    call_rate : int, optional
        Rate at which the sensor is read (the controller's rate, a multiple of ``rate``);
        default ``rate``.  The gyro is read at every call, the cameras every
        ``call_rate / rate`` calls.
    latency_samples : int
        Whole captures between capture and delivery (1 at 60 Hz: 16.7 ms, typical of camera
        processing plus a wireless link).
    std_position, std_attitude : float
        m, rad.
    velocity_cutoff, rate_cutoff : float
        Hz.
    gyro : bool
        Body rates from the gyro (default) or from mocap differences.
    std_gyro : float
        Gyro noise, rad/s.
    dropouts : sequence of (start, end), s
        Motion-capture dropout windows: no pose is delivered, the last one (and the velocity
        estimate) is held; the gyro keeps reading.
    """

    n_noise = MOCAP_NOISE.n

    def __init__(self, rate=60, latency_samples=1, std_position=5e-4, std_attitude=2e-3,
                 velocity_cutoff=8.0, rate_cutoff=15.0, gyro=True, std_gyro=3e-3,
                 call_rate=None, dropouts=()):
        call_rate = rate if call_rate is None else call_rate
        self.dropouts = dropout_windows(dropouts, "MotionCaptureSensor")
        super().__init__(L.QY_N, call_rate)
        for k, v in dict(rate=rate, call_rate=call_rate).items():
            if v is None or int(v) != v or v <= 0:
                raise ValueError(f"MotionCaptureSensor.{k} must be a positive integer (Hz), "
                                 f"got {v!r}")
        if call_rate % rate:
            raise ValueError(f"MotionCaptureSensor.call_rate {call_rate} Hz must be a multiple of "
                             f"the capture rate {rate} Hz")
        if int(latency_samples) != latency_samples or latency_samples < 0:
            raise ValueError(f"MotionCaptureSensor.latency_samples must be an integer >= 0, got "
                             f"{latency_samples!r}")
        for k, v in dict(std_position=std_position, std_attitude=std_attitude,
                         std_gyro=std_gyro).items():
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"MotionCaptureSensor.{k} must be >= 0, got {v!r}")
        for k, v in dict(velocity_cutoff=velocity_cutoff, rate_cutoff=rate_cutoff).items():
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"MotionCaptureSensor.{k} must be > 0 Hz, got {v!r}")
        self.capture_rate = int(rate)
        self.latency_samples = int(latency_samples)
        self.gyro = bool(gyro)
        self.std = np.array([std_position] * 3 + [std_attitude] * 3 + [std_gyro] * 3, float)
        self.velocity_cutoff, self.rate_cutoff = float(velocity_cutoff), float(rate_cutoff)

    @property
    def latency(self) -> float:
        """Delivery delay of a capture, s."""
        return self.latency_samples / self.capture_rate

    @property
    def fn(self):
        return _mocap_sense

    def params(self) -> np.ndarray:
        dt = 1.0 / self.capture_rate
        n = _MC_FIFO + _POSE_N * (self.latency_samples + 1)
        sp = np.zeros(n + self.dropouts.shape[0])
        sp[_MC_DROPS] = n
        sp[n:] = self.dropouts
        sp[_MC_DT] = dt
        sp[_MC_LAT] = self.latency_samples
        sp[_MC_AV] = 1.0 - np.exp(-2.0 * np.pi * self.velocity_cutoff * dt)
        sp[_MC_AW] = 1.0 - np.exp(-2.0 * np.pi * self.rate_cutoff * dt)
        sp[_MC_GYRO] = 1.0 if self.gyro else 0.0
        if self.rate is None:  # __init__ sets the call rate; None only if reassigned since
            raise ValueError("MotionCaptureSensor.rate (the call rate, Hz) must be set, got None")
        sp[_MC_DEC] = self.rate // self.capture_rate
        return sp

    def draw_noise(self, rng, n_samples):
        return draw_scaled_normal(rng, n_samples, self.std)

    draw_noise.prefix_consistent = True  # type: ignore[attr-defined]  # see draw_scaled_normal
