"""Attitude helpers shared by every quadrotor controller (defined once, here).

* :func:`desired_attitude` — the desired rotation from the position loop's force and the
  desired yaw (Mellinger & Kumar 2011, the thesis's eq. for ``z_B, y_A, x_B, y_B``).
* :func:`attitude_error` — ``½ (R_dᵀ R − Rᵀ R_d)^∨``.  We keep the ½ (Lee et al. 2010,
  RotorS), so for small errors each component is the rotation angle about that body axis, rad.
  The thesis writes the error without the ½; controllers that follow it scale by 2 themselves.
* :func:`vee` of a skew matrix.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def desired_attitude(fx, fy, fz, psi_d, Rd):
    """Desired rotation ``R_d`` (3, 3) whose z axis is along the force ``(fx, fy, fz)``.

    ``y_A = (−sin ψ_d, cos ψ_d, 0)``, ``x_B = y_A × z_B / ‖y_A × z_B‖``, ``y_B = z_B × x_B``;
    columns of ``R_d`` are ``x_B, y_B, z_B``.  The heading of ``R_d`` is then ψ_d exactly (its
    ZYX yaw).  A zero force falls back to ``z_B = e3`` (free fall is not steerable).
    Returns ``‖F‖``.
    """
    n = np.sqrt(fx * fx + fy * fy + fz * fz)
    if n < 1e-9:
        zx, zy, zz = 0.0, 0.0, 1.0
    else:
        zx, zy, zz = fx / n, fy / n, fz / n
    ax, ay = -np.sin(psi_d), np.cos(psi_d)
    # x_B = y_A × z_B, y_A = (ax, ay, 0)
    xx = ay * zz
    xy = -ax * zz
    xz = ax * zy - ay * zx
    xn = np.sqrt(xx * xx + xy * xy + xz * xz)
    xx /= xn
    xy /= xn
    xz /= xn
    # y_B = z_B × x_B
    yx = zy * xz - zz * xy
    yy = zz * xx - zx * xz
    yz = zx * xy - zy * xx
    Rd[0, 0], Rd[1, 0], Rd[2, 0] = xx, xy, xz
    Rd[0, 1], Rd[1, 1], Rd[2, 1] = yx, yy, yz
    Rd[0, 2], Rd[1, 2], Rd[2, 2] = zx, zy, zz
    return n


@njit(cache=True, inline="always")
def vee(S, out):
    """``out = S^∨`` for a skew matrix ``S`` (3, 3): ``(S[2,1], S[0,2], S[1,0])``."""
    out[0] = S[2, 1]
    out[1] = S[0, 2]
    out[2] = S[1, 0]


@njit(cache=True)
def attitude_error(Rd, R, out):
    """``out = ½ (R_dᵀ R − Rᵀ R_d)^∨`` (3,), rad for small errors."""
    # (R_dᵀ R)_ij = Σ_k Rd[k,i] R[k,j]; the skew part's vee needs entries (2,1), (0,2), (1,0)
    a21 = Rd[0, 2] * R[0, 1] + Rd[1, 2] * R[1, 1] + Rd[2, 2] * R[2, 1]
    a12 = Rd[0, 1] * R[0, 2] + Rd[1, 1] * R[1, 2] + Rd[2, 1] * R[2, 2]
    a02 = Rd[0, 0] * R[0, 2] + Rd[1, 0] * R[1, 2] + Rd[2, 0] * R[2, 2]
    a20 = Rd[0, 2] * R[0, 0] + Rd[1, 2] * R[1, 0] + Rd[2, 2] * R[2, 0]
    a10 = Rd[0, 1] * R[0, 0] + Rd[1, 1] * R[1, 0] + Rd[2, 1] * R[2, 0]
    a01 = Rd[0, 0] * R[0, 1] + Rd[1, 0] * R[1, 1] + Rd[2, 0] * R[2, 1]
    out[0] = 0.5 * (a21 - a12)
    out[1] = 0.5 * (a02 - a20)
    out[2] = 0.5 * (a10 - a01)
