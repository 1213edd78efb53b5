"""Quadrotor references with analytic derivatives (layout ``QR_*``)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L
from .base import Reference


@njit(cache=True)
def _hover_ref(t, rp, r):
    for i in range(L.QR_N):
        r[i] = 0.0
    r[0], r[1], r[2] = rp[0], rp[1], rp[2]
    r[L.QR_YAW] = rp[3]


class HoverReference(Reference):
    """Hold a point ``position`` (m) at heading ``yaw`` (rad)."""

    plant_kind = "quadrotor"
    size = L.QR_N

    def __init__(self, position=(0.0, 0.0, 1.0), yaw: float = 0.0):
        self.position = np.asarray(position, float)
        if self.position.shape != (3,) or not np.all(np.isfinite(self.position)):
            raise ValueError(f"HoverReference.position must be 3 finite numbers, got {position!r}")
        self.yaw = float(yaw)

    @property
    def fn(self):
        return _hover_ref

    def params(self):
        return np.array([*self.position, self.yaw])


@njit(cache=True)
def _circle_ref(t, rp, r):
    cx, cy, cz, rad, w, ph, yaw = rp[0], rp[1], rp[2], rp[3], rp[4], rp[5], rp[6]
    a = w * t + ph
    c, s = np.cos(a), np.sin(a)
    # p = c0 + rad (cos a, sin a, 0); the k-th derivative multiplies by w^k and turns 90°
    wk = 1.0
    vals_c = (c, -s, -c, s, c)
    vals_s = (s, c, -s, -c, s)
    for k in range(5):
        r[3 * k] = rad * wk * vals_c[k]
        r[3 * k + 1] = rad * wk * vals_s[k]
        r[3 * k + 2] = 0.0
        wk *= w
    r[0] += cx
    r[1] += cy
    r[2] = cz
    r[L.QR_YAW] = yaw
    r[L.QR_YAW_RATE] = 0.0
    r[L.QR_YAW_ACC] = 0.0


class CircleReference(Reference):
    """Horizontal circle at constant speed and constant yaw.

    Parameters
    ----------
    center : array_like of 3
        m; the circle lies in the plane ``z = center[2]``.
    radius : float
        m, > 0.
    angular_rate : float
        rad/s (positive: counter-clockwise seen from above); speed = radius · |rate|.
    phase : float
        Angle at t = 0, rad.
    yaw : float
        Constant heading, rad.
    """

    plant_kind = "quadrotor"
    size = L.QR_N

    def __init__(self, center=(0.0, 0.0, 1.0), radius: float = 1.0, angular_rate: float = 0.5,
                 phase: float = 0.0, yaw: float = 0.0):
        self.center = np.asarray(center, float)
        if self.center.shape != (3,) or not np.all(np.isfinite(self.center)):
            raise ValueError(f"CircleReference.center must be 3 finite numbers, got {center!r}")
        if not np.isfinite(radius) or radius <= 0:
            raise ValueError(f"CircleReference.radius must be > 0 m, got {radius}")
        if not np.isfinite(angular_rate):
            raise ValueError(f"CircleReference.angular_rate must be finite, got {angular_rate}")
        self.radius, self.angular_rate = float(radius), float(angular_rate)
        self.phase, self.yaw = float(phase), float(yaw)

    @property
    def fn(self):
        return _circle_ref

    def params(self):
        return np.array([*self.center, self.radius, self.angular_rate, self.phase, self.yaw])
