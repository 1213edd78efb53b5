"""Rotation helpers shared by plants, controllers and analysis (quaternions scalar first).

Compiled functions take and fill preallocated arrays; the ``*_np`` functions are vectorised
NumPy versions for analysis of recorded runs.  Euler angles are ZYX (yaw ψ, pitch θ, roll φ):
``R = Rz(ψ) Ry(θ) Rx(φ)``, the thesis's eq. for ``R_B^W``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def quat_to_rot_scalars(qw, qx, qy, qz):
    """Rotation matrix entries ``(r00, r01, ..., r22)`` (row-major, body -> world) of a
    quaternion, normalised first; returns scalars so hot loops allocate nothing."""
    n = 1.0 / np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw * n, qx * n, qy * n, qz * n
    return (1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
            2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx),
            2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))


@njit(cache=True, inline="always")
def quat_to_rot(q, R):
    """Rotation matrix (body -> world) of quaternion ``q = (w, x, y, z)`` into ``R`` (3, 3)."""
    n = 1.0 / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    qw, qx, qy, qz = q[0] * n, q[1] * n, q[2] * n, q[3] * n
    R[0, 0] = 1.0 - 2.0 * (qy * qy + qz * qz)
    R[0, 1] = 2.0 * (qx * qy - qw * qz)
    R[0, 2] = 2.0 * (qx * qz + qw * qy)
    R[1, 0] = 2.0 * (qx * qy + qw * qz)
    R[1, 1] = 1.0 - 2.0 * (qx * qx + qz * qz)
    R[1, 2] = 2.0 * (qy * qz - qw * qx)
    R[2, 0] = 2.0 * (qx * qz - qw * qy)
    R[2, 1] = 2.0 * (qy * qz + qw * qx)
    R[2, 2] = 1.0 - 2.0 * (qx * qx + qy * qy)


@njit(cache=True, inline="always")
def rot_to_euler(R, out):
    """ZYX Euler angles ``(φ, θ, ψ)`` of ``R`` into ``out`` (3,), rad."""
    s = -R[2, 0]
    s = min(1.0, max(-1.0, s))
    out[0] = np.arctan2(R[2, 1], R[2, 2])
    out[1] = np.arcsin(s)
    out[2] = np.arctan2(R[1, 0], R[0, 0])


@njit(cache=True, inline="always")
def euler_to_rot(phi, theta, psi, R):
    """``R = Rz(ψ) Ry(θ) Rx(φ)`` into ``R`` (3, 3) — the thesis's ``R_B^W``."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    R[0, 0] = cp * ct
    R[0, 1] = cp * st * sf - sp * cf
    R[0, 2] = cp * st * cf + sp * sf
    R[1, 0] = sp * ct
    R[1, 1] = sp * st * sf + cp * cf
    R[1, 2] = sp * st * cf - cp * sf
    R[2, 0] = -st
    R[2, 1] = sf * ct
    R[2, 2] = ct * cf


def quat_to_rot_np(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternions, shape (..., 4) -> (..., 3, 3)."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def quat_to_euler_np(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``(φ, θ, ψ)`` of quaternions, shape (..., 4) -> (..., 3), rad."""
    R = quat_to_rot_np(q)
    return np.stack(
        [
            np.arctan2(R[..., 2, 1], R[..., 2, 2]),
            np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0)),
            np.arctan2(R[..., 1, 0], R[..., 0, 0]),
        ],
        axis=-1,
    )


def euler_to_quat_np(phi: float, theta: float, psi: float) -> np.ndarray:
    """Quaternion ``(w, x, y, z)`` of ZYX Euler angles, shape (4,)."""
    cf, sf = np.cos(phi / 2), np.sin(phi / 2)
    ct, st = np.cos(theta / 2), np.sin(theta / 2)
    cp, sp = np.cos(psi / 2), np.sin(psi / 2)
    return np.array(
        [
            cf * ct * cp + sf * st * sp,
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp,
        ]
    )
