"""Attitude helpers shared by every quadrotor controller (defined once, here).

* :func:`desired_attitude` — the desired rotation from the position loop's force and the
  desired yaw (Mellinger & Kumar 2011, the thesis's eq. for ``z_B, y_A, x_B, y_B``).
* :func:`attitude_error_scaled` — ``c (R_dᵀ R − Rᵀ R_d)^∨``, and its rate
  :func:`attitude_error_rate_scaled`.  The thesis prints the error with ``c = 1`` (eq. z_q,
  "no ½"), which for small errors is *twice* the rotation angle about each body axis; Mellinger
  & Kumar 2011, Lee et al. 2010 and RotorS use ``c = ½``, the rotation angle itself.  The robust
  laws choose with ``RobustGains.attitude_error_half`` (default: the ½ form, which the thesis's
  own tables fit; ``RobustGains.thesis_chapter3()`` and ``chapter4()`` fly the printed one).
* :func:`attitude_error`, :func:`attitude_error_rate` — the ``c = ½`` forms (the geometric
  controller's).
* :func:`vee` of a skew matrix.
"""

from __future__ import annotations

import numpy as np
from numba import carray, njit

from ..sim.scratch import stack_f64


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
def attitude_error_scaled(Rd, R, c, out):
    """``out = c (R_dᵀ R − Rᵀ R_d)^∨`` (3,): ``c = 1`` the thesis's eq. (z_q), ``c = ½``
    Mellinger's.

    For ``R = R_d exp([δ]×)`` it is ``2c sin(|δ|) δ/|δ|``, i.e. ``≈ 2c δ`` (rad) for small ``δ``.
    """
    # (R_dᵀ R)_ij = Σ_k Rd[k,i] R[k,j]; the vee of its skew part: out[n] = c (P_ij − P_ji) with
    # (i, j) = (2, 1), (0, 2), (1, 0) for n = 0, 1, 2 (a loop: a third of the code to compile)
    for n in range(3):
        i, j = (n + 2) % 3, (n + 1) % 3
        p = Rd[0, i] * R[0, j] + Rd[1, i] * R[1, j] + Rd[2, i] * R[2, j]
        m = Rd[0, j] * R[0, i] + Rd[1, j] * R[1, i] + Rd[2, j] * R[2, i]
        out[n] = c * (p - m)


@njit(cache=True, inline="always")  # its callers call attitude_error_scaled: one compile fewer
def attitude_error(Rd, R, out):
    """``out = ½ (R_dᵀ R − Rᵀ R_d)^∨`` (3,), rad for small errors (Mellinger's / Lee's form)."""
    attitude_error_scaled(Rd, R, 0.5, out)


# ---------------------------------------------------------------------------------------------
# Euler–Lagrange attitude model (ZYX angles q = (φ, θ, ψ))
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def euler_rate_matrix(phi, theta, W):
    """``W`` (3, 3) with body rates ``ω = W q̇``: [[1,0,−sθ],[0,cφ,sφcθ],[0,−sφ,cφcθ]]."""
    euler_rate_matrix_sc(np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta), W)


@njit(cache=True, inline="always")
def euler_rate_matrix_sc(sf, cf, st, ct, W):
    """:func:`euler_rate_matrix` from ``sin φ, cos φ, sin θ, cos θ``, for a caller that has them."""
    W[0, 0], W[0, 1], W[0, 2] = 1.0, 0.0, -st
    W[1, 0], W[1, 1], W[1, 2] = 0.0, cf, sf * ct
    W[2, 0], W[2, 1], W[2, 2] = 0.0, -sf, cf * ct


@njit(cache=True, inline="always")
def euler_rates(phi, theta, w, out):
    """Euler rates ``q̇ = W⁻¹ ω`` (3,) from body rates ``w``, rad/s (singular at θ = ±π/2)."""
    euler_rates_sc(np.sin(phi), np.cos(phi), np.tan(theta), np.cos(theta), w, out)


@njit(cache=True, inline="always")
def euler_rates_sc(sf, cf, tt, ct, w, out):
    """:func:`euler_rates` from ``sin φ, cos φ, tan θ, cos θ``, for a caller that has them."""
    out[0] = w[0] + sf * tt * w[1] + cf * tt * w[2]
    out[1] = cf * w[1] - sf * w[2]
    out[2] = (sf * w[1] + cf * w[2]) / ct


@njit(cache=True, inline="always")
def inv3(A, out):
    """Inverse of a 3 x 3 matrix by cofactors into ``out`` (no LAPACK in the hot loop).

    ``out[j, i] = C_ij / det`` with the cofactor ``C_ij = A[i+1, j+1] A[i+2, j+2] −
    A[i+1, j+2] A[i+2, j+1]`` (indices mod 3) and ``det = Σ_j A[0, j] C_0j``.  Loops rather
    than nine unrolled lines: the function is inlined into its callers, and Numba's compile
    time grows with the number of operations it types and lowers (the numbers are the same:
    a product's two factors commute exactly)."""
    det = A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
    for j in range(1, 3):
        det += A[0, j] * (A[1, (j + 1) % 3] * A[2, (j + 2) % 3]
                          - A[1, (j + 2) % 3] * A[2, (j + 1) % 3])
    d = 1.0 / det
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            out[j, i] = (A[i1, j1] * A[i2, j2] - A[i1, j2] * A[i2, j1]) * d


_EIG_CHUNK = 4  # solves staged together by sym3_eig_bounds (the robust step has four)


@njit(cache=True)
def sym3_eig_bounds(A, which, n, out):
    """Smallest or largest eigenvalue of each of ``n`` symmetric 3 x 3 matrices (closed form).

    Trigonometric solution of the characteristic cubic (Smith 1961), so the hot loop needs no
    LAPACK: ``A/sc`` (``sc`` its largest entry, so tiny or huge matrices neither under- nor
    overflow) has the eigenvalues ``q + 2p cos(θ + 2πj/3)``, ``cos 3θ = r = det((A/sc −
    qI)/p)/2``.  The solves are done stage by stage, up to four at a time (every cubic, then
    every ``arccos``, then every root): one solve is a chain of dependent divisions, a square
    root, an ``arccos`` and a ``cos``, and staged, the chains of several overlap in the
    processor (the robust step's four, λ_min of ``J̄(q)`` and the three ``‖C_k‖₂``, cost about
    a third less than one after another; ``bench/bench_robust_step.py``).  Each number is the
    one a solve alone gives.

    Parameters
    ----------
    A : ndarray, shape (m, 3, 3), m ≥ n
        Symmetric matrices.
    which : ndarray, shape (m,)
        0.0 for λ_min, 1.0 for λ_max, per matrix.
    n : int
        How many to solve.
    out : ndarray, shape (m,)
        Out: the eigenvalues (``out[n:]`` untouched).
    """
    # per solve: sc, q, p, r (then arccos(r)/3); 16 = _EIG_CHUNK x 4, a literal for stack_f64
    S = carray(stack_f64(16), (_EIG_CHUNK, 4))
    for k0 in range(0, n, _EIG_CHUNK):
        m = min(_EIG_CHUNK, n - k0)
        for j in range(m):
            i = k0 + j
            sc = 0.0
            for a in range(3):
                for b in range(3):
                    sc = max(sc, abs(A[i, a, b]))
            S[j, 0] = sc  # set to 0 where the solve ends here (a zero or diagonal matrix)
            if sc == 0.0:
                out[i] = 0.0
                continue
            a00, a11, a22 = A[i, 0, 0] / sc, A[i, 1, 1] / sc, A[i, 2, 2] / sc
            a01, a02, a12 = A[i, 0, 1] / sc, A[i, 0, 2] / sc, A[i, 1, 2] / sc
            p1 = a01 * a01 + a02 * a02 + a12 * a12
            if p1 <= 1e-30:
                out[i] = (min(a00, min(a11, a22)) if which[i] == 0.0
                          else max(a00, max(a11, a22))) * sc
                S[j, 0] = 0.0
                continue
            q = (a00 + a11 + a22) / 3.0
            b00, b11, b22 = a00 - q, a11 - q, a22 - q
            p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0)
            det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
                   + a02 * (a01 * a12 - b11 * a02))
            r = det / (2.0 * p * p * p)
            S[j, 1], S[j, 2], S[j, 3] = q, p, min(1.0, max(-1.0, r))
        for j in range(m):
            if S[j, 0] != 0.0:
                S[j, 3] = np.arccos(S[j, 3]) / 3.0
        for j in range(m):
            if S[j, 0] != 0.0:
                ang = S[j, 3] if which[k0 + j] != 0.0 else S[j, 3] + 2.0 * np.pi / 3.0
                out[k0 + j] = (S[j, 1] + 2.0 * S[j, 2] * np.cos(ang)) * S[j, 0]


@njit(cache=True)
def attitude_el_model(phi, theta, qd, inertia, J, C):
    """Inertia ``J(q) = Wᵀ I W`` and Coriolis ``C(q, q̇)`` (Christoffel symbols of ``J``).

    Parameters
    ----------
    phi, theta : float
        Roll and pitch, rad (``J`` does not depend on yaw).
    qd : ndarray, shape (3,)
        Euler rates, rad/s.
    inertia : ndarray, shape (3,)
        Principal inertia ``I`` (body axes), kg·m².
    J, C : ndarray, shape (3, 3)
        Out.  ``C_kj = Σ_i ½ (∂J_kj/∂q_i + ∂J_ki/∂q_j − ∂J_ij/∂q_k) q̇_i``, so that
        ``J q̈ + C q̇ = Wᵀ (I ω̇ + ω × I ω)`` and ``J̇ − 2C`` is skew-symmetric.
    """
    attitude_el_model_sc(np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta), qd, inertia,
                         J, C)


@njit(cache=True, inline="always")
def _christoffel(dJ, qd, C):
    """``C[k, j] = Σ_i ½ (∂_i J_kj + ∂_j J_ki − ∂_k J_ij) q̇_i`` (Christoffel symbols of the
    first kind) from ``dJ[i] = ∂J/∂q_i`` (3, 3, 3)."""
    for k in range(3):
        for j in range(3):
            s = 0.0
            for i in range(3):
                s += 0.5 * (dJ[i, k, j] + dJ[j, k, i] - dJ[k, i, j]) * qd[i]
            C[k, j] = s


@njit(cache=True)
def attitude_el_model_sc(sf, cf, st, ct, qd, inertia, J, C):
    """:func:`attitude_el_model` from the sines and cosines of roll and pitch, for callers that
    have them already (the same numbers: :func:`euler_rate_matrix`'s ``W`` is built from them
    as it builds it)."""
    W = carray(stack_f64(9), (3, 3))
    W[0, 0], W[0, 1], W[0, 2] = 1.0, 0.0, -st
    W[1, 0], W[1, 1], W[1, 2] = 0.0, cf, sf * ct
    W[2, 0], W[2, 1], W[2, 2] = 0.0, -sf, cf * ct
    # ∂W/∂φ and ∂W/∂θ (∂W/∂ψ = 0)
    dW = carray(stack_f64(27), (3, 3, 3))
    dW[:] = 0.0
    dW[0, 1, 1], dW[0, 1, 2] = -sf, cf * ct
    dW[0, 2, 1], dW[0, 2, 2] = -cf, -sf * ct
    dW[1, 0, 2] = -ct
    dW[1, 1, 2] = -sf * st
    dW[1, 2, 2] = -cf * st
    for a in range(3):
        for b in range(3):
            s = 0.0
            for k in range(3):
                s += W[k, a] * inertia[k] * W[k, b]
            J[a, b] = s
    # dJ[i] = ∂J/∂q_i = dWᵢᵀ I W + Wᵀ I dWᵢ
    dJ = carray(stack_f64(27), (3, 3, 3))
    dJ[:] = 0.0
    for i in range(2):
        for a in range(3):
            for b in range(3):
                s = 0.0
                for k in range(3):
                    s += inertia[k] * (dW[i, k, a] * W[k, b] + W[k, a] * dW[i, k, b])
                dJ[i, a, b] = s
    _christoffel(dJ, qd, C)


@njit(cache=True)
def unit_coriolis_sc(sf, cf, st, ct, qd, k, C):
    """``C_k(q, q̇)``: the Coriolis matrix of :func:`attitude_el_model_sc` for the unit inertia on
    body axis ``k`` (``inertia = e_k``), without the inertia matrix nobody reads.  The same
    numbers as the general model with ``inertia = e_k``: there, every ``∂J`` entry is a sum of
    the ``k`` term (times 1.0) and the other two times 0.0 over finite ``W, ∂W``, which adds
    exactly nothing."""
    # W's row k and ∂W/∂φ, ∂W/∂θ's rows k (see attitude_el_model_sc)
    W = carray(stack_f64(3), (3,))
    d0 = carray(stack_f64(3), (3,))
    d1 = carray(stack_f64(3), (3,))
    d0[0], d0[1], d0[2] = 0.0, 0.0, 0.0
    d1[0], d1[1], d1[2] = 0.0, 0.0, 0.0
    if k == 0:
        W[0], W[1], W[2] = 1.0, 0.0, -st
        d1[2] = -ct
    elif k == 1:
        W[0], W[1], W[2] = 0.0, cf, sf * ct
        d0[1], d0[2] = -sf, cf * ct
        d1[2] = -sf * st
    else:
        W[0], W[1], W[2] = 0.0, -sf, cf * ct
        d0[1], d0[2] = -cf, -sf * ct
        d1[2] = -cf * st
    dJ = carray(stack_f64(27), (3, 3, 3))
    for a in range(3):
        for b in range(3):
            dJ[0, a, b] = 0.0 + (d0[a] * W[b] + W[a] * d0[b])
            dJ[1, a, b] = 0.0 + (d1[a] * W[b] + W[a] * d1[b])
            dJ[2, a, b] = 0.0
    _christoffel(dJ, qd, C)


@njit(cache=True)
def attitude_error_rate_scaled(Rd, R, e_omega, c, out):
    """Time derivative of :func:`attitude_error_scaled`: ``c (tr(RᵀR_d) I − RᵀR_d) e_Ω``.

    ``e_Ω = ω − RᵀR_d ω_d`` (body, rad/s).  (Lee, Leok & McClamroch 2010, Prop. 1, there with
    ``c = ½``.)
    """
    P = carray(stack_f64(9), (3, 3))
    for a in range(3):
        for b in range(3):
            P[a, b] = R[0, a] * Rd[0, b] + R[1, a] * Rd[1, b] + R[2, a] * Rd[2, b]
    tr = P[0, 0] + P[1, 1] + P[2, 2]
    for a in range(3):
        s = 0.0
        for b in range(3):
            s += ((tr if a == b else 0.0) - P[a, b]) * e_omega[b]
        out[a] = c * s


@njit(cache=True)
def attitude_error_rate(Rd, R, e_omega, out):
    """Time derivative of :func:`attitude_error` (the ``½`` form)."""
    attitude_error_rate_scaled(Rd, R, e_omega, 0.5, out)
