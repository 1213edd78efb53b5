"""Quadrotor references with analytic derivatives (layout ``QR_*``)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L
from .base import Reference

#: parameters of :class:`HoverReference`
HOVER_PARAMS = L.Layout("references.hover", "parameters of the hover reference", [
    L.Field("position", 3, "m", "the point held"),
    L.Field("yaw", (), "rad", "heading"),
])
_H_POS, _H_YAW = HOVER_PARAMS.offsets("position", "yaw")


@njit(cache=True)
def _hover_ref(t, rp, r):
    for i in range(L.QR_N):
        r[i] = 0.0
    for i in range(3):
        r[L.QR_P0 + i] = rp[_H_POS + i]
    r[L.QR_YAW] = rp[_H_YAW]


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


#: parameters of :class:`CircleReference`
CIRCLE_PARAMS = L.Layout("references.circle", "parameters of the circle reference", [
    L.Field("center", 3, "m", "centre (the circle lies in z = center[2])"),
    L.Field("radius", (), "m", "radius"),
    L.Field("rate", (), "rad/s", "angular rate"),
    L.Field("phase", (), "rad", "angle at t = 0"),
    L.Field("yaw", (), "rad", "constant heading"),
])
_C_C, _C_RAD = CIRCLE_PARAMS.offsets("center", "radius")
_C_W, _C_PH, _C_YAW = CIRCLE_PARAMS.offsets("rate", "phase", "yaw")
#: first index of derivative k of the position in the reference (p, v, a, j, s are consecutive)
_R_DERIV = L.QR_P0
_R_STRIDE = L.QR_V0 - L.QR_P0


@njit(cache=True)
def _circle_ref(t, rp, r):
    cx, cy, cz = rp[_C_C], rp[_C_C + 1], rp[_C_C + 2]
    rad, w, ph, yaw = rp[_C_RAD], rp[_C_W], rp[_C_PH], rp[_C_YAW]
    a = w * t + ph
    c, s = np.cos(a), np.sin(a)
    # p = c0 + rad (cos a, sin a, 0); the k-th derivative multiplies by w^k and turns 90°
    wk = 1.0
    vals_c = (c, -s, -c, s, c)
    vals_s = (s, c, -s, -c, s)
    for k in range(5):
        o = _R_DERIV + _R_STRIDE * k
        r[o] = rad * wk * vals_c[k]
        r[o + 1] = rad * wk * vals_s[k]
        r[o + 2] = 0.0
        wk *= w
    r[L.QR_P0] += cx
    r[L.QR_P0 + 1] += cy
    r[L.QR_P0 + 2] = cz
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
