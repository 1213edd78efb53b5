"""Kalman filters: position/velocity from IMU acceleration and delayed motion-capture
position, and a constant-acceleration filter for a tracked target.

**Position/velocity filter** (one decoupled filter per world axis, ENU)::

    x = (p, v, b),  x⁺ = F x + G a,   F = [[1, T, −T²/2], [0, 1, −T], [0, 0, 1]],  G = (T²/2, T, 0)
    Q = σ_a² G Gᵀ + diag(0, 0, σ_b²)   (a = R̂ f_m − g e3: the IMU's world acceleration, σ_a its
                                        white error, b its bias, a random walk of σ_b per step)
    z = p + n,   R = σ_p²              (motion capture)

The bias is carried in world axes (exact for a constant heading, as on the chapter-4 mission,
ψ = 0; a body-frame bias would couple the axes through R̂).  With ``σ_b = 0`` and a zero initial
bias variance it is the plain ``(p, v)`` filter.

Prediction runs at the IMU rate.  A motion-capture sample arrives ``L`` IMU steps after it was
taken; the filter keeps the last ``L + 1`` prior states and their inputs (a ring buffer),
applies the measurement to the state *at the time it was taken* and re-propagates to now with
the stored accelerations (the standard "buffer and re-propagate" out-of-sequence update; e.g.
Larsen et al., "Incorporation of time delayed measurements in a discrete-time Kalman filter",
CDC 1998, its exact-recalculation variant).  With ``L = 0`` it is the ordinary filter.

Filter state (a slice of any array): per axis ``(p, v, b, P00, P01, P02, P11, P12, P22)`` —
:data:`KF_N` = 27 floats; the ring buffer :func:`kf_buffer_size` floats more.

**Constant-acceleration filter** (:func:`ca_kalman_track`): ``x = (p, v, a)`` per axis, white
jerk of density ``q`` (m²/s⁵), position measurements at a fixed rate — the target's velocity
and acceleration without double finite differences (Bar-Shalom, Li & Kirubarajan, *Estimation
with Applications to Tracking and Navigation*, 2001, §6.3.3, "Wiener process acceleration").
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L

#: the filter of one world axis: its state (p, v, b) and the upper triangle of its covariance
KF_AXIS_STATE = L.Layout("kalman.axis", "position/velocity/bias filter of one world axis", [
    L.Field("p", (), "m", "position"),
    L.Field("v", (), "m/s", "velocity"),
    L.Field("b", (), "m/s^2", "acceleration bias"),
    L.Field("P00", (), "m^2", "covariance of (p, v, b), upper triangle, row by row"),
    L.Field("P01", (), "m^2/s", ""),
    L.Field("P02", (), "m^2/s^2", ""),
    L.Field("P11", (), "m^2/s^2", ""),
    L.Field("P12", (), "m^2/s^3", ""),
    L.Field("P22", (), "m^2/s^4", ""),
])
_XP, _XV, _XB = KF_AXIS_STATE.offsets("p", "v", "b")
_P00, _P01, _P02 = KF_AXIS_STATE.offsets("P00", "P01", "P02")
_P11, _P12, _P22 = KF_AXIS_STATE.offsets("P11", "P12", "P22")
KF_AXIS = KF_AXIS_STATE.n
KF_P, KF_V = _XP, _XV  # for the filter's readers
KF_N = 3 * KF_AXIS  # x, y, z
#: a buffered prior of the delayed-measurement ring: the filter and the acceleration that led to it
KF_ENTRY = L.Layout("kalman.entry", "one prior in the filter's ring buffer", [
    L.Field("filter", KF_N, "", "the three axes' filters (kalman.axis each)"),
    L.Field("accel", 3, "m/s^2", "the acceleration input that led to it"),
])
_ACC = KF_ENTRY.offset("accel")
_ENTRY = KF_ENTRY.n


def kf_buffer_size(delay_steps: int) -> int:
    """Floats of the ring buffer for a measurement delay of ``delay_steps`` prediction steps."""
    return (int(delay_steps) + 1) * _ENTRY


@njit(cache=True)
def kf_init(s, off, p, v, std_p, std_v, std_b):
    """Set the filter at ``s[off:off + KF_N]`` to position ``p``, velocity ``v`` (3,), bias 0
    with standard deviations ``std_p`` (m), ``std_v`` (m/s), ``std_b`` (m/s²), uncorrelated.
    ``std_b = 0`` with no bias walk keeps the bias at 0: the plain (p, v) filter."""
    for ax in range(3):
        b = off + KF_AXIS * ax
        s[b] = p[ax]
        s[b + _XV] = v[ax]
        s[b + _XB] = 0.0
        for i in range(6):
            s[b + _P00 + i] = 0.0
        s[b + _P00] = std_p * std_p
        s[b + _P11] = std_v * std_v
        s[b + _P22] = std_b * std_b


@njit(cache=True)
def kf_store(s, off, buf, boff, n, delay):
    """Store the filter as the prior of step ``n`` (no input) in the ring buffer: the start of
    a filter initialised at step ``n`` rather than propagated to it."""
    e = boff + _ENTRY * (n % (delay + 1))
    for i in range(KF_N):
        buf[e + i] = s[off + i]
    for i in range(3):
        buf[e + _ACC + i] = 0.0


@njit(cache=True, inline="always")
def kf_predict(s, off, a0, a1, a2, T, std_a, std_bw):
    """Propagate over ``T`` s with the measured world acceleration ``(a0, a1, a2)`` (m/s²) of
    white error ``std_a`` (m/s², per step) and bias ``b`` (the state's, random walk ``std_bw``
    m/s² per step): ``p += vT + (a − b)T²/2``, ``v += (a − b)T``."""
    q = std_a * std_a
    g0 = 0.5 * T * T
    c = -g0
    d = -T
    for ax in range(3):
        am = a0 if ax == 0 else (a1 if ax == 1 else a2)
        o = off + KF_AXIS * ax
        p, v, bb = s[o], s[o + _XV], s[o + _XB]
        ac = am - bb
        s[o] = p + T * v + g0 * ac
        s[o + _XV] = v + T * ac
        Pa, Pb, Pe = s[o + _P00], s[o + _P01], s[o + _P02]
        Pf, Pg, Ph = s[o + _P11], s[o + _P12], s[o + _P22]
        r00 = Pa + T * Pb + c * Pe
        r01 = Pb + T * Pf + c * Pg
        r02 = Pe + T * Pg + c * Ph
        r11 = Pf + d * Pg
        r12 = Pg + d * Ph
        s[o + _P00] = r00 + T * r01 + c * r02 + q * g0 * g0
        s[o + _P01] = r01 + d * r02 + q * g0 * T
        s[o + _P02] = r02
        s[o + _P11] = r11 + d * r12 + q * T * T
        s[o + _P12] = r12
        s[o + _P22] = Ph + std_bw * std_bw


@njit(cache=True, inline="always")
def kf_update(s, off, z0, z1, z2, std_p):
    """Measurement update with position ``z`` (m) of noise ``std_p`` (m)."""
    r = std_p * std_p
    for ax in range(3):
        z = z0 if ax == 0 else (z1 if ax == 1 else z2)
        o = off + KF_AXIS * ax
        P0, P1, P2 = s[o + _P00], s[o + _P01], s[o + _P02]
        S = P0 + r
        y = z - s[o]
        s[o] += P0 / S * y
        s[o + _XV] += P1 / S * y
        s[o + _XB] += P2 / S * y
        s[o + _P00] -= P0 * P0 / S
        s[o + _P01] -= P0 * P1 / S
        s[o + _P02] -= P0 * P2 / S
        s[o + _P11] -= P1 * P1 / S
        s[o + _P12] -= P1 * P2 / S
        s[o + _P22] -= P2 * P2 / S


@njit(cache=True)
def kf_step(s, off, buf, boff, n, delay, a, T, std_a, std_bw, has_z, z, std_p):
    """Prediction step ``n`` (0, 1, ...) of the delayed-measurement filter.

    Propagates the filter at ``s[off:]`` with the acceleration ``a`` (3,), stores the prior in
    the ring ``buf[boff:]`` (sized by :func:`kf_buffer_size` for ``delay``), and when ``has_z``
    applies the position ``z`` (3,) taken ``delay`` steps ago at that step and re-propagates to
    step ``n`` with the stored accelerations."""
    H = delay + 1
    kf_predict(s, off, a[0], a[1], a[2], T, std_a, std_bw)
    e = boff + _ENTRY * (n % H)
    for i in range(KF_N):
        buf[e + i] = s[off + i]
    for i in range(3):
        buf[e + _ACC + i] = a[i]
    if not has_z:
        return
    m = n - delay
    if m < 0:
        m = 0
    e = boff + _ENTRY * (m % H)
    for i in range(KF_N):
        s[off + i] = buf[e + i]
    kf_update(s, off, z[0], z[1], z[2], std_p)
    for i in range(KF_N):  # the corrected prior of step m, for later measurements
        buf[e + i] = s[off + i]
    for j in range(m + 1, n + 1):
        e = boff + _ENTRY * (j % H)
        kf_predict(s, off, buf[e + _ACC], buf[e + _ACC + 1], buf[e + _ACC + 2], T, std_a,
                   std_bw)
        for i in range(KF_N):
            buf[e + i] = s[off + i]


class PositionVelocityKF:
    """Python door to the compiled position/velocity filter (module docstring).

    Parameters
    ----------
    dt : float
        Prediction step (the IMU period), s.
    std_accel : float
        Standard deviation of the acceleration input's error per step, m/s².
    std_position : float
        Motion-capture position noise, m.
    delay_steps : int
        Prediction steps between a measurement's capture and its arrival.
    std_bias_walk : float
        Random walk of the acceleration bias per step, m/s² (0 with ``std_b0 = 0``: no bias
        state, the plain position/velocity filter).
    """

    def __init__(self, dt: float, std_accel: float, std_position: float, delay_steps: int = 0,
                 p0=(0.0, 0.0, 0.0), v0=(0.0, 0.0, 0.0), std_p0: float = 1.0,
                 std_v0: float = 1.0, std_bias_walk: float = 0.0, std_b0: float = 0.0):
        if not dt > 0 or std_accel < 0 or std_position < 0:
            raise ValueError(f"PositionVelocityKF needs dt > 0 and stds >= 0, got dt={dt!r}, "
                             f"std_accel={std_accel!r}, std_position={std_position!r}")
        if int(delay_steps) != delay_steps or delay_steps < 0:
            raise ValueError(f"PositionVelocityKF.delay_steps must be an integer >= 0, got "
                             f"{delay_steps!r}")
        self.dt, self.std_accel = float(dt), float(std_accel)
        self.std_position = float(std_position)
        self.delay = int(delay_steps)
        self.std_bias_walk = float(std_bias_walk)
        self.state = np.zeros(KF_N)
        self.buffer = np.zeros(kf_buffer_size(self.delay))
        kf_init(self.state, 0, np.asarray(p0, float), np.asarray(v0, float), std_p0, std_v0,
                std_b0)
        self.n = 0

    def step(self, accel, z=None) -> np.ndarray:
        """One prediction with ``accel`` (3,), m/s², and the delayed position ``z`` if one
        arrived; returns ``(p, v)`` now, (6,)."""
        zz = np.zeros(3) if z is None else np.ascontiguousarray(z, float)
        kf_step(self.state, 0, self.buffer, 0, self.n, self.delay,
                np.ascontiguousarray(accel, float), self.dt, self.std_accel, self.std_bias_walk,
                z is not None, zz, self.std_position)
        self.n += 1
        return self.estimate

    @property
    def estimate(self) -> np.ndarray:
        """``(p, v)`` now, (6,)."""
        s = self.state.reshape(3, KF_AXIS)
        return np.r_[s[:, _XP], s[:, _XV]]

    @property
    def bias(self) -> np.ndarray:
        """Estimated acceleration bias (world axes), m/s²."""
        return self.state.reshape(3, KF_AXIS)[:, _XB].copy()

    def covariance(self, axis: int = 0) -> np.ndarray:
        """The 3x3 covariance of ``(p, v, b)`` on ``axis``."""
        P0, P1, P2, P11, P12, P22 = self.state[KF_AXIS * axis + _P00:KF_AXIS * (axis + 1)]
        return np.array([[P0, P1, P2], [P1, P11, P12], [P2, P12, P22]])


def ca_kalman_track(z: np.ndarray, rate: float, q: float, std: float) -> np.ndarray:
    """Constant-acceleration (white-jerk) Kalman filter over position samples ``z`` (n, d)
    taken at ``rate`` Hz; returns the filtered ``(p, v, a)`` at each sample, (n, 3, d).

    ``q`` is the jerk's power spectral density (m²/s⁵), ``std`` the measurement noise (m; a
    floor of 1e-6 m keeps the filter defined for noiseless data).  Causal: row ``k`` uses
    samples ``0..k`` only.  Starts at the first sample at rest.
    """
    z = np.asarray(z, float)
    if z.ndim == 1:
        z = z[:, None]
    T = 1.0 / float(rate)
    F = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    Q = q * np.array([[T**5 / 20, T**4 / 8, T**3 / 6], [T**4 / 8, T**3 / 3, T**2 / 2],
                      [T**3 / 6, T**2 / 2, T]])
    r = max(float(std), 1e-6) ** 2
    n, d = z.shape
    out = np.empty((n, 3, d))
    x = np.zeros((3, d))
    x[0] = z[0]
    P = np.diag([r, 1e-4, 1e-4])
    for k in range(n):
        if k:
            x = F @ x
            P = F @ P @ F.T + Q
        S = P[0, 0] + r
        K = P[:, 0] / S
        x = x + np.outer(K, z[k] - x[0])
        P = P - np.outer(K, P[0])
        out[k] = x
    return out
