"""Attitude estimation on a gyro and an accelerometer (+ optional motion-capture heading):
Mahony's explicit complementary filter with gyro-bias estimation.

Reference: R. Mahony, T. Hamel, J.-M. Pflimlin, "Nonlinear complementary filters on the special
orthogonal group", IEEE Trans. Automatic Control 53(5), 2008, eqs. (32)–(33) ("explicit
complementary filter with bias correction").  With known inertial directions ``v0_i`` measured
in the body frame as ``v_i`` and predicted as ``v̂_i = R̂ᵀ v0_i``::

    ω_mes = Σ k_i v_i × v̂_i
    q̂̇    = ½ q̂ ⊗ (ω_m − b̂ + k_P ω_mes),      b̂̇ = −k_I ω_mes

Directions used here (world ENU, body FLU): gravity ``v0 = e3`` measured by the normalised
specific force (exact only when the vehicle does not accelerate: a quadrotor's accelerometer
sees mostly its thrust, so this is a *slow* correction, and centripetal accelerations of the
chapter-4 circle, 0.03 m/s², tilt it by 0.2°); heading ``v0 = e1`` measured by the motion
capture attitude, ``v = R_mᵀ e1`` (makes yaw and the yaw-gyro bias observable).

Filter state (a slice of 7 floats of any array): ``q̂`` (w, x, y, z; body → world) then ``b̂``
(rad/s).  The update is integrated exactly for a constant rate over the step,
``q̂ ← q̂ ⊗ exp(½ ω dt)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L

#: state of the attitude filter
ATTITUDE_STATE = L.Layout("attitude.state", "state of the Mahony attitude filter", [
    L.Field("q", 4, "", "attitude estimate, quaternion (w, x, y, z)"),
    L.Field("b", 3, "rad/s", "gyro bias estimate"),
])
ATT_Q, ATT_B, ATT_N = ATTITUDE_STATE.offset("q"), ATTITUDE_STATE.offset("b"), ATTITUDE_STATE.n


@njit(cache=True, inline="always")
def _rotate_t(q, off, v0, v1, v2):
    """``R(q)ᵀ v``: a world vector in body axes."""
    qw, qx, qy, qz = q[off], q[off + 1], q[off + 2], q[off + 3]
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    return (r00 * v0 + r10 * v1 + r20 * v2, r01 * v0 + r11 * v1 + r21 * v2,
            r02 * v0 + r12 * v1 + r22 * v2)


@njit(cache=True)
def mahony_update(s, off, gyro, acc, q_head, use_head, dt, k_p, k_i, k_acc, k_head):
    """One step of the filter whose state is ``s[off:off + 7]`` (module docstring).

    ``gyro`` rad/s and ``acc`` m/s² (body); ``q_head`` a measured attitude quaternion (4,)
    whose heading corrects yaw when ``use_head``; ``dt`` s; gains ``k_p`` (rad/s per unit
    error), ``k_i`` (rad/s² per unit error), weights ``k_acc``, ``k_head``.
    """
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    an = np.sqrt(acc[0] ** 2 + acc[1] ** 2 + acc[2] ** 2)
    if an > 1e-6 and k_acc > 0.0:
        v0, v1, v2 = acc[0] / an, acc[1] / an, acc[2] / an
        h0, h1, h2 = _rotate_t(s, off, 0.0, 0.0, 1.0)
        w0 += k_acc * (v1 * h2 - v2 * h1)
        w1 += k_acc * (v2 * h0 - v0 * h2)
        w2 += k_acc * (v0 * h1 - v1 * h0)
    if use_head and k_head > 0.0:
        v0, v1, v2 = _rotate_t(q_head, 0, 1.0, 0.0, 0.0)
        h0, h1, h2 = _rotate_t(s, off, 1.0, 0.0, 0.0)
        w0 += k_head * (v1 * h2 - v2 * h1)
        w1 += k_head * (v2 * h0 - v0 * h2)
        w2 += k_head * (v0 * h1 - v1 * h0)
    b = off + ATT_B
    s[b] -= k_i * w0 * dt
    s[b + 1] -= k_i * w1 * dt
    s[b + 2] -= k_i * w2 * dt
    ox = gyro[0] - s[b] + k_p * w0
    oy = gyro[1] - s[b + 1] + k_p * w1
    oz = gyro[2] - s[b + 2] + k_p * w2
    # q ⊗ exp(½ ω dt)
    ang = np.sqrt(ox * ox + oy * oy + oz * oz) * dt
    if ang > 1e-12:
        c = np.cos(0.5 * ang)
        sn = np.sin(0.5 * ang) / (ang / dt)
    else:
        c = 1.0
        sn = 0.5 * dt
    dw, dx, dy, dz = c, ox * sn, oy * sn, oz * sn
    qw, qx, qy, qz = s[off], s[off + 1], s[off + 2], s[off + 3]
    nw = qw * dw - qx * dx - qy * dy - qz * dz
    nx = qw * dx + qx * dw + qy * dz - qz * dy
    ny = qw * dy - qx * dz + qy * dw + qz * dx
    nz = qw * dz + qx * dy - qy * dx + qz * dw
    n = 1.0 / np.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    s[off], s[off + 1], s[off + 2], s[off + 3] = nw * n, nx * n, ny * n, nz * n


class MahonyFilter:
    """Python door to :func:`mahony_update` (the compiled step flown by the engine).

    Parameters
    ----------
    k_p : float
        Proportional gain, rad/s (the filter's cross-over: attitude from the gyro above about
        ``k_p`` rad/s, from the reference directions below).
    k_i : float
        Bias-estimation gain, rad/s².
    k_acc, k_head : float
        Weights of the gravity and the motion-capture heading directions.
    q0 : (4,), optional
        Initial attitude (default level, heading x).
    """

    def __init__(self, k_p: float = 1.0, k_i: float = 0.05, k_acc: float = 1.0,
                 k_head: float = 1.0, q0=None):
        for k, v in dict(k_p=k_p, k_i=k_i, k_acc=k_acc, k_head=k_head).items():
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"MahonyFilter.{k} must be >= 0, got {v!r}")
        self.k_p, self.k_i, self.k_acc, self.k_head = map(float, (k_p, k_i, k_acc, k_head))
        self.state = np.zeros(ATT_N)
        self.state[ATT_Q:ATT_Q + 4] = (1.0, 0.0, 0.0, 0.0) if q0 is None else np.asarray(q0, float)

    @property
    def quaternion(self) -> np.ndarray:
        return self.state[ATT_Q:ATT_Q + 4].copy()

    @property
    def bias(self) -> np.ndarray:
        """Estimated gyro bias, rad/s."""
        return self.state[ATT_B:ATT_B + 3].copy()

    def update(self, gyro, acc, dt: float, q_head=None) -> np.ndarray:
        """Advance by ``dt`` s on one gyro/accelerometer sample; returns the attitude."""
        qh = np.zeros(4) if q_head is None else np.ascontiguousarray(q_head, float)
        mahony_update(self.state, 0, np.ascontiguousarray(gyro, float),
                      np.ascontiguousarray(acc, float), qh, q_head is not None, float(dt),
                      self.k_p, self.k_i, self.k_acc, self.k_head)
        return self.quaternion
