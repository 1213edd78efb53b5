"""References measured by motion capture: following a moving ground robot.

The thesis's chapter-4 quadrotor takes its x–y set-point from the motion-capture position of a
ground robot.  :class:`MocapTrackedReference` reproduces that signal path: the robot's true
path is sampled at the capture rate, noise is added, each sample arrives ``latency_samples``
samples late, and the set-point's velocity and acceleration are estimated by a least-squares
quadratic fit over the last ``window`` samples (a fixed linear filter; ``estimator="lsq"``,
the default) or by a constant-acceleration Kalman filter (``estimator="kf"``,
:func:`blfquad.estimation.kalman.ca_kalman_track`), which also predicts the delivered estimate
forward over the latency — not taken from the robot's true motion, which the flight computer
never sees.  Altitude and yaw are constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import layout as L
from ..estimation.kalman import ca_kalman_track
from .base import Reference

#: parameters of the least-squares mocap reference
LSQ_PARAMS = L.Layout("references.mocap_lsq", "parameters of the mocap-tracked reference (lsq)", [
    L.Field("rate", (), "Hz", "capture rate"),
    L.Field("latency", (), "", "delivery delay in samples"),
    L.Field("window", (), "", "samples in the least-squares fit"),
    L.Field("z_d", (), "m", "constant altitude"),
    L.Field("n_samples", (), "", "number of samples"),
    L.Field("data", L.REST, "m", "3 x window filter weights (p, v, a), then the samples (n, 2)"),
])
_RATE, _LAT, _WIN = LSQ_PARAMS.offsets("rate", "latency", "window")
_ZD, _NS, _W0 = LSQ_PARAMS.offsets("z_d", "n_samples", "data")
#: position, velocity and acceleration blocks of the reference, x and y only
_RP, _RV, _RA, _RZ = L.QR_P0, L.QR_V0, L.QR_A0, L.QR_P0 + 2


@dataclass(frozen=True)
class RobotCircle:
    """A ground robot driving ``rounds`` rounds of a circle at constant speed between smooth
    (quintic) speed ramps.

    Parameters
    ----------
    center : (float, float)
        m.
    radius : float
        m.
    period : float
        Time of one round at cruise speed, s.
    rounds : float
        Number of rounds.
    start : float
        When it starts moving, s (at rest before, at the angle 0 point).
    ramp : float
        Duration of each speed ramp, s.
    """

    center: tuple = (0.0, 0.0)
    radius: float = 1.0
    period: float = 35.0
    rounds: float = 2.0
    start: float = 2.0
    ramp: float = 3.0

    def __post_init__(self):
        for name in ("radius", "period", "rounds", "ramp"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"RobotCircle.{name} must be > 0, got {v!r}")
        if not np.isfinite(self.start) or self.start < 0:
            raise ValueError(f"RobotCircle.start must be >= 0 s, got {self.start!r}")

    @property
    def end(self) -> float:
        """When the robot stops, s (the ramps take as long as cruising half their length)."""
        return self.start + self.rounds * self.period + self.ramp

    def _angle(self, t):
        # angular rate w0·s(t) with quintic ramps up on [start, start+ramp] and down before end;
        # each ramp covers half the angle of cruising over its duration, so the total is
        # rounds · 2π exactly.
        w0 = 2 * np.pi / self.period
        t = np.asarray(t, float)
        a, b = self.start, self.start + self.ramp
        c = self.end - self.ramp
        u1 = np.clip((t - a) / self.ramp, 0, 1)
        u2 = np.clip((t - c) / self.ramp, 0, 1)
        # the integral of the ramp 10u³ − 15u⁴ + 6u⁵ is 2.5u⁴ − 3u⁵ + u⁶ (= 1/2 at u = 1)
        F = lambda u: 2.5 * u**4 - 3 * u**5 + u**6  # noqa: E731
        angle = w0 * self.ramp * F(u1)
        angle += w0 * np.clip(t - b, 0, c - b)
        angle += w0 * self.ramp * (u2 - F(u2))
        return angle

    def position(self, t) -> np.ndarray:
        """Robot position, shape (..., 2), m."""
        th = self._angle(t)
        return np.stack([self.center[0] + self.radius * np.cos(th),
                         self.center[1] + self.radius * np.sin(th)], axis=-1)

    def velocity(self, t, h: float = 1e-4) -> np.ndarray:
        """Robot velocity, shape (..., 2), m/s (central difference of the exact path)."""
        t = np.asarray(t, float)
        return (self.position(t + h) - self.position(t - h)) / (2 * h)


def _lsq_weights(window: int, dt: float) -> np.ndarray:
    """Rows: weights giving the fitted value, slope and 2 x curvature at the newest sample."""
    tau = -dt * np.arange(window)  # newest first
    V = np.stack([np.ones(window), tau, tau**2], axis=1)
    P = np.linalg.pinv(V)
    return np.stack([P[0], P[1], 2 * P[2]])


@njit(cache=True)
def _mocap_ref(t, rp, r):
    for i in range(L.QR_N):
        r[i] = 0.0
    rate = rp[_RATE]
    lat = int(rp[_LAT])
    win = int(rp[_WIN])
    ns = int(rp[_NS])
    k = int(np.floor(t * rate + 1e-9)) - lat  # newest delivered sample
    if k < 0:
        k = 0
    if k > ns - 1:
        k = ns - 1
    s0 = _W0 + 3 * win
    for ax in range(2):
        acc0 = 0.0
        acc1 = 0.0
        acc2 = 0.0
        for j in range(win):
            idx = k - j
            if idx < 0:
                idx = 0
            v = rp[s0 + 2 * idx + ax]
            acc0 += rp[_W0 + j] * v
            acc1 += rp[_W0 + win + j] * v
            acc2 += rp[_W0 + 2 * win + j] * v
        r[_RP + ax] = acc0
        r[_RV + ax] = acc1
        r[_RA + ax] = acc2
    r[_RZ] = rp[_ZD]


#: parameters of the Kalman mocap reference
KF_PARAMS = L.Layout("references.mocap_kf", "parameters of the mocap-tracked reference (kf)", [
    L.Field("rate", (), "Hz", "capture rate"),
    L.Field("latency", (), "", "delivery delay in samples"),
    L.Field("z_d", (), "m", "constant altitude"),
    L.Field("n_samples", (), "", "number of samples"),
    L.Field("estimates", L.REST, "m, m/s, m/s^2", "(n, 3, 2): p, v, a (x, y) per sample"),
])
_KF_RATE, _KF_LAT, _KF_ZD = KF_PARAMS.offsets("rate", "latency", "z_d")
_KF_NS, _KF_S0 = KF_PARAMS.offsets("n_samples", "estimates")
#: one sample of the Kalman estimates in KF_PARAMS' tail
KF_SAMPLE = L.Layout("references.mocap_kf_sample", "one estimate of the Kalman mocap reference", [
    L.Field("p", 2, "m", "position x, y"),
    L.Field("v", 2, "m/s", "velocity x, y"),
    L.Field("a", 2, "m/s^2", "acceleration x, y"),
])
_KS_P, _KS_V, _KS_A = KF_SAMPLE.offsets("p", "v", "a")
_KF_SAMPLE = KF_SAMPLE.n


@njit(cache=True)
def _mocap_ref_kf(t, rp, r):
    """The CA-Kalman estimate of the newest delivered sample, predicted over the latency
    (held between samples, like the samples themselves)."""
    for i in range(L.QR_N):
        r[i] = 0.0
    rate = rp[_KF_RATE]
    lat = int(rp[_KF_LAT])
    ns = int(rp[_KF_NS])
    k = int(np.floor(t * rate + 1e-9)) - lat
    tau = lat / rate
    if k < 0:
        k = 0
        tau = 0.0
    if k > ns - 1:
        k = ns - 1
    b = _KF_S0 + _KF_SAMPLE * k
    for ax in range(2):
        p, v, a = rp[b + _KS_P + ax], rp[b + _KS_V + ax], rp[b + _KS_A + ax]
        r[_RP + ax] = p + v * tau + 0.5 * a * tau * tau
        r[_RV + ax] = v + a * tau
        r[_RA + ax] = a
    r[_RZ] = rp[_KF_ZD]


class MocapTrackedReference(Reference):
    """Set-point = a ground robot's position as motion capture reports it (see module docs).

    Parameters
    ----------
    robot : RobotCircle
    altitude : float
        Constant ``z_d``, m.
    duration : float
        Horizon to sample, s.
    rate : int
        Capture rate, Hz.
    latency_samples : int
        Delivery delay in samples.
    std_position : float
        Capture noise per axis, m.
    window : int
        Samples in the least-squares fit for the set-point's velocity and acceleration.
    seed : int
        Seed of the capture noise (recorded; the same seed gives the same signal).
    estimator : {"lsq", "kf"}
        Least-squares window fit (default) or constant-acceleration Kalman filter.
    jerk_density : float
        The Kalman filter's white-jerk power spectral density, m²/s⁵.
    """

    plant_kind = "quadrotor"
    size = L.QR_N

    def __init__(self, robot: RobotCircle, altitude: float = 1.2, duration: float = 80.0,
                 rate: int = 60, latency_samples: int = 1, std_position: float = 5e-4,
                 window: int = 9, seed: int = 0, estimator: str = "lsq",
                 jerk_density: float = 0.05):
        if estimator not in ("lsq", "kf"):
            raise ValueError(f"MocapTrackedReference.estimator must be 'lsq' or 'kf', got "
                             f"{estimator!r}")
        if not np.isfinite(jerk_density) or jerk_density <= 0:
            raise ValueError(f"MocapTrackedReference.jerk_density must be > 0, got "
                             f"{jerk_density!r}")
        self.estimator, self.jerk_density = estimator, float(jerk_density)
        if int(window) != window or window < 3:
            raise ValueError(f"MocapTrackedReference.window must be an integer >= 3, got "
                             f"{window!r}")
        if int(rate) != rate or rate <= 0:
            raise ValueError(f"MocapTrackedReference.rate must be a positive integer, got {rate!r}")
        self.robot, self.altitude, self.rate = robot, float(altitude), int(rate)
        self.latency_samples, self.window, self.seed = int(latency_samples), int(window), int(seed)
        self.std_position = float(std_position)
        n = int(np.ceil(duration * rate)) + 2
        t = np.arange(n) / rate
        rng = np.random.default_rng(np.random.SeedSequence(self.seed))
        self.samples = robot.position(t) + rng.standard_normal((n, 2)) * self.std_position
        self._rp = np.r_[rate, self.latency_samples, self.window, self.altitude, n,
                         _lsq_weights(self.window, 1.0 / rate).ravel(), self.samples.ravel()]
        if estimator == "kf":
            est = ca_kalman_track(self.samples, rate, self.jerk_density, self.std_position)
            self._rp = np.r_[rate, self.latency_samples, self.altitude, n, est.ravel()]

    @property
    def fn(self):
        return _mocap_ref_kf if self.estimator == "kf" else _mocap_ref

    def params(self) -> np.ndarray:
        return self._rp.copy()
