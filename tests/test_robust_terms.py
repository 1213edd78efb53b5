"""The robust gains ρ_p, ρ_q term by term (thesis eqs. rho_p_chap_3, rho_q_chap_3), the bounds
they rest on (Assumption 2), and that the compiled law uses exactly them."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers.attitude import (
    attitude_el_model,
    euler_rate_matrix,
    sym3_eig_bounds,
)
from blfquad.controllers.robust import (
    BLFNominalController,
    FullStateBLFController,
    FullStateBLFNominalController,
    RobustGains,
    RSBController,
)
from blfquad.rotations import euler_to_quat_np, quat_to_euler_np, quat_to_rot_np

G = 9.81
JBAR = (0.02, 0.02, 0.04)


# --- ρ_p -------------------------------------------------------------------------------------
def test_rho_p_thesis_form_counts_the_gravity_mismatch_and_the_force_bound():
    g = RobustGains(mass=1.33, E_p=0.3, disturbance_p=0.5)
    # (E_p ‖ν̄‖ + E_p g + (1 + E_p) ‖d_p‖ / m̄) / (1 − E_p) with ‖ν̄‖ = 2 m/s²
    hand = (0.3 * 2.0 + 0.3 * 9.81 + 1.3 * 0.5 / 1.33) / 0.7
    assert g.rho_p(2.0) == pytest.approx(hand, rel=1e-14)
    assert hand == pytest.approx(5.759602, abs=1e-6)
    # at ν̄ = 0 it is E_p g/(1 − E_p) + ... = 4.2043 + 0.6981 m/s², not 0.714 as the lumped form
    assert g.rho_p(0.0) == pytest.approx((0.3 * 9.81 + 1.3 * 0.5 / 1.33) / 0.7, rel=1e-14)


def test_rho_p_lumped_form_is_the_old_reading():
    g = RobustGains(mass=1.33, E_p=0.3, disturbance_p=0.5, rho_form="lumped")
    assert g.rho_p(2.0) == pytest.approx((0.3 * 2.0 + 0.5) / 0.7, rel=1e-14)
    assert RobustGains(mass=7.0, rho_form="lumped").rho_p(0.0) == pytest.approx(0.5 / 0.7)


def test_rho_p_dominates_the_outer_uncertainty_of_any_plant_allowed_by_assumption_2(rng):
    """η_p = (m̄/m − 1) ν_p + m⁻¹(ḡ − g − d_p), ν_p = ν̄_p − ρ_p s with ‖s‖ ≤ 1: for every true
    mass with |m̄/m − 1| ≤ E_p and every ‖d_p‖ ≤ d̄_p, ‖η_p‖ ≤ ρ_p (the proof's requirement)."""
    gains = RobustGains(mass=1.5, E_p=0.3, disturbance_p=0.5)
    for _ in range(2000):
        ratio = rng.uniform(1 - gains.E_p, 1 + gains.E_p)  # m̄/m
        m = gains.mass / ratio
        nu_bar = rng.normal(size=3) * rng.uniform(0, 20)
        rho = gains.rho_p(np.linalg.norm(nu_bar))
        s = rng.normal(size=3)
        s *= rng.uniform(0, 1) / np.linalg.norm(s)
        d = rng.normal(size=3)
        d *= gains.disturbance_p * rng.uniform(0, 1) / np.linalg.norm(d)
        nu = nu_bar - rho * s
        eta = (ratio - 1) * nu + ((gains.mass - m) * G * np.array([0, 0, 1.0]) - d) / m
        assert np.linalg.norm(eta) <= rho * (1 + 1e-12)
    # and the old lumped reading does not: m̄/m = 1.3 at hover leaves 0.3 g = 2.94 m/s² unbounded
    lumped = RobustGains(mass=1.5, E_p=0.3, disturbance_p=0.5, rho_form="lumped")
    eta_hover = (1.3 - 1) * G  # ν̄ = 0, s = 0, d = 0: ‖η‖ = |m̄ − m| g / m
    assert eta_hover > lumped.rho_p(0.0)


# --- ρ_q -------------------------------------------------------------------------------------
def test_rho_q_factors_at_hover_by_hand():
    """At φ = θ = 0, J̄ = diag(Ī) so ‖J̄⁻¹‖ = 1/0.02; with only a yaw rate r the Christoffel
    matrix is C = (r/2)(I1 + I2 − I3) [[0, −1, 0], [1, 0, 0], [0, 0, 0]] (worked out from
    ∂J/∂φ, ∂J/∂θ at zero), so ‖C_k‖ = |r|/2 for each unit inertia and
    ‖ΔC‖ ≤ (|r|/2) Σ_k E_q Ī_k / (1 − E_q)."""
    g = RobustGains(inertia=JBAR, E_q=0.3, disturbance_q=np.linalg.norm([0.01, 0.01, 0.02]))
    r = 2.0
    t = g.rho_q_terms(0.0, 0.0, [0.0, 0.0, r])
    assert t["inv_Jbar_norm"] == pytest.approx(50.0, rel=1e-12)
    assert t["inv_J_bound"] == pytest.approx(1.3 * 50.0, rel=1e-12)
    dC = (r / 2) * 0.3 / 0.7 * (0.02 + 0.02 + 0.04)
    assert t["delta_C_bound"] == pytest.approx(dC, rel=1e-12)
    assert dC == pytest.approx(0.0342857, abs=1e-7)
    # ρ_q = (E_q ‖ν̄‖ + ‖J⁻¹‖(‖ΔC‖ ‖q̇‖ + ‖d_q‖)) / (1 − E_q), ‖ν̄_q‖ = 10 rad/s²
    hand = (0.3 * 10.0 + 65.0 * (dC * r + 0.0244949)) / 0.7
    assert g.rho_q(10.0, 0.0, 0.0, [0.0, 0.0, r]) == pytest.approx(hand, rel=1e-6)
    # the C matrix of the docstring, for one unit inertia
    J, C = np.empty((3, 3)), np.empty((3, 3))
    attitude_el_model(0.0, 0.0, np.array([0.0, 0.0, r]), np.array([0.3, 0.5, 0.2]), J, C)
    assert_allclose(C, (r / 2) * (0.3 + 0.5 - 0.2) * np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]]),
                    atol=1e-15)


def test_rho_q_lumped_form_is_the_old_reading():
    g = RobustGains(E_q=0.3, disturbance_q=0.0245, rho_form="lumped")
    assert g.rho_q(10.0, 0.3, -0.2, [1.0, 2.0, 3.0]) == pytest.approx((3.0 + 0.0245) / 0.7)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(phi=st.floats(-1.0, 1.0), theta=st.floats(-1.0, 1.0),
       qd=st.tuples(*[st.floats(-5, 5)] * 3), u=st.tuples(*[st.floats(0, 1)] * 3))
def test_the_inverse_inertia_and_coriolis_bounds_hold_for_every_inertia_assumption_2_allows(
        phi, theta, qd, u):
    """Any diagonal true inertia I with |Ī_k/I_k − 1| ≤ E_q satisfies ‖J⁻¹(q)‖ ≤ (1 + E_q)‖J̄⁻¹(q)‖
    and ‖C(q, q̇; I) − C(q, q̇; Ī)‖ ≤ the ΔC bound.  (That set of I is implied by Assumption 2
    — see the next test — and may be larger, so the bounds are conservative, not optimistic.)"""
    gains = RobustGains(inertia=JBAR, E_q=0.3)
    Ib = np.asarray(JBAR)
    lo, hi = Ib / (1 + gains.E_q), Ib / (1 - gains.E_q)  # I_k range from |Ī_k/I_k − 1| ≤ E_q
    inertia = lo + np.asarray(u) * (hi - lo)
    qd = np.asarray(qd, float)
    J, C, Jb, Cb = (np.empty((3, 3)) for _ in range(4))
    attitude_el_model(phi, theta, qd, inertia, J, C)
    attitude_el_model(phi, theta, qd, Ib, Jb, Cb)
    t = gains.rho_q_terms(phi, theta, qd)
    assert np.linalg.norm(np.linalg.inv(J), 2) <= t["inv_J_bound"] * (1 + 1e-9)
    assert np.linalg.norm(C - Cb, 2) <= t["delta_C_bound"] * (1 + 1e-9) + 1e-15


def test_assumption_2_bounds_each_principal_inertia_ratio():
    """J⁻¹J̄ − I = W⁻¹(diag(Ī/I) − I)W is similar to diag(Ī/I) − I, and a matrix norm is at least
    the spectral radius: ‖J⁻¹J̄ − I‖ ≤ E_q forces |Ī_k/I_k − 1| ≤ E_q (the step of ρ_q's ΔC
    bound)."""
    inertia = np.array([0.01, 0.012, 0.02])
    Ib = np.array(JBAR)
    W = np.empty((3, 3))
    euler_rate_matrix(0.4, -0.3, W)
    M = np.linalg.solve(W.T @ np.diag(inertia) @ W, W.T @ np.diag(Ib) @ W) - np.eye(3)
    assert_allclose(np.sort(np.linalg.eigvals(M).real), np.sort(Ib / inertia - 1), atol=1e-12)
    assert np.linalg.norm(M, 2) >= np.max(np.abs(Ib / inertia - 1)) - 1e-12


def _eig(S, which):
    """λ_min (``which`` 0.0) or λ_max (1.0) of one symmetric 3 x 3 ``S``, solved alone."""
    out = np.empty(1)
    sym3_eig_bounds(np.ascontiguousarray(S)[None], np.array([which]), 1, out)
    return out[0]


def test_closed_form_symmetric_eigenvalues_and_spectral_norm(rng):
    for _ in range(500):
        A = rng.normal(size=(3, 3))
        S = A + A.T
        ev = np.linalg.eigvalsh(S)
        assert_allclose((_eig(S, 0.0), _eig(S, 1.0)), (ev[0], ev[-1]),
                        atol=1e-12 * np.abs(ev).max())
        # ‖A‖₂ = √λ_max(AᵀA), as the robust step takes ‖C_k‖₂
        assert np.sqrt(_eig(A.T @ A, 1.0)) == pytest.approx(np.linalg.norm(A, 2), rel=1e-10)
    D = np.diag([0.02, 0.02, 0.04])
    assert_allclose((_eig(D, 0.0), _eig(D, 1.0)), (0.02, 0.04), rtol=1e-15)
    assert _eig(np.zeros((3, 3)), 0.0) == _eig(np.zeros((3, 3)), 1.0) == 0.0


def test_staged_eigen_solves_are_the_one_by_one_numbers(rng):
    """``sym3_eig_bounds`` stages up to four solves together (the robust step's four); each
    number is the one its matrix gives solved alone, to the bit, for counts below, at and above
    the chunk of four, with zero and diagonal matrices (the solves that end early) among the
    others, and the entries past ``n`` are left alone."""
    mats = np.array([A + A.T for A in rng.normal(size=(9, 3, 3))])
    mats[2] = 0.0
    mats[5] = np.diag([0.02, 0.02, 0.04])
    which = rng.integers(0, 2, 9).astype(float)
    for n in range(1, 10):
        out = np.full(9, -7.0)
        sym3_eig_bounds(mats, which, n, out)
        assert [out[k] for k in range(n)] == [_eig(mats[k], which[k]) for k in range(n)]
        assert np.all(out[n:] == -7.0)


def test_rho_form_is_validated_and_packed():
    with pytest.raises(ValueError, match="rho_form"):
        RobustGains(rho_form="lumpy")
    assert RobustGains().rho_form == "thesis"
    assert RobustGains.chapter4().rho_form == "thesis"


# --- the nominal laws (issue #18) differ from the robust ones exactly by Δν ---------------------
def _sat(z, eps):
    n = np.linalg.norm(z)
    return z / n if n >= eps else z / eps


def _barrier(mode, z, z2, k, kdot, lam1):
    b = 1.0 / (k * k - z * z)
    return b * ((kdot + lam1 * k) ** 2 - z2 * z2) if mode == 2 else b


def _random_state(pelican, rng, att=0.1):
    y = pelican.hover_state(rng.uniform(-0.1, 0.1, 3) + (0, 0, 1))[:13]
    y[L.QX_VEL] = rng.uniform(-0.2, 0.2, 3)
    y[L.QX_QUAT] = euler_to_quat_np(*rng.uniform(-att, att, 3))
    y[L.QX_OMEGA] = rng.uniform(-0.3, 0.3, 3)
    r = np.zeros(L.QR_N)
    r[:3] = (0.02, -0.03, 1.0)
    r[3:6] = rng.uniform(-0.2, 0.2, 3)
    r[6:9] = rng.uniform(-0.5, 0.5, 3)
    r[L.QR_YAW], r[L.QR_YAW_RATE] = 0.05, 0.1
    return y, r


@pytest.mark.parametrize("robust_cls, nominal_cls, mode", [
    (RSBController, BLFNominalController, 1),
    (FullStateBLFController, FullStateBLFNominalController, 2)])
def test_the_nominal_law_is_the_robust_law_without_delta_nu(pelican, rng, robust_cls,
                                                            nominal_cls, mode):
    """Thrust: u1_rob − u1_nom = m̄ Δν_p · R e3 with Δν_p = −ρ_p sat(z_2p, ε_p) (eq. delta_nu_p)
    and ρ_p of eq. (rho_p_chap_3).  Moments: where z_2p = 0 (so Δν_p = 0 and both laws build the
    same R_d), τ_rob − τ_nom = W⁻ᵀ J̄(q) Δν_q with Δν_q = −ρ_q sat(z_2q, ε_q), ν̄_q read back from
    the nominal command (τ_q = J̄ ν̄_q + C̄ q̇)."""
    gains = robust_cls().gains
    mbar, lam1p, lam2p = gains.mass, np.array(gains.lambda1_p), np.array(gains.lambda2_p)
    kp, kpd = np.array(gains.position_bound), np.array(gains.velocity_bound)
    for trial in range(12):
        y, r = _random_state(pelican, rng, att=0.05)
        if trial % 2:  # z_2p = 0: the outer robust input vanishes
            y[L.QX_VEL] = r[3:6] - lam1p * (y[:3] - r[:3])
        rob, nom = robust_cls(), nominal_cls()
        a, b = rob.update(0.0, y, r), nom.update(0.0, y, r)
        zp, zpd = y[:3] - r[:3], y[3:6] - r[3:6]
        z2p = zpd + lam1p * zp
        bar = np.array([_barrier(mode, zp[i], z2p[i], kp[i], kpd[i], lam1p[i]) for i in range(3)])
        nu_p = -lam1p * zpd + r[6:9] - bar * zp - lam2p * z2p
        dnu_p = -gains.rho_p(np.linalg.norm(nu_p)) * _sat(z2p, gains.eps_p)
        R = quat_to_rot_np(y[L.QX_QUAT])
        assert a.values[0] - b.values[0] == pytest.approx(mbar * dnu_p @ R[:, 2], abs=1e-9)
        if not trial % 2:
            assert abs(mbar * dnu_p @ R[:, 2]) > 0.1  # ρ_p ≥ E_p g/(1 − E_p) = 4.2 m/s²
        if trial % 2:
            assert np.linalg.norm(dnu_p) < 1e-12
            assert_allclose(a.error, b.error, atol=1e-14)
            phi, theta, _ = quat_to_euler_np(y[L.QX_QUAT])
            W, Jb, Cb = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
            euler_rate_matrix(phi, theta, W)
            qdot = np.linalg.solve(W, y[L.QX_OMEGA])
            attitude_el_model(phi, theta, qdot, np.asarray(gains.inertia), Jb, Cb)
            nu_q = np.linalg.solve(Jb, W.T @ b.values[1:] - Cb @ qdot)
            zq = a.error[3:6]
            qd_dot = np.array([0.0, 0.0, r[L.QR_YAW_RATE]])  # the filter starts at rest
            z2q = qdot + np.array(gains.lambda1_q) * zq - qd_dot
            if mode == 2:
                assert_allclose(a.error[9:12], z2q, atol=1e-12)
            dnu_q = -gains.rho_q(np.linalg.norm(nu_q), phi, theta, qdot) * _sat(z2q, gains.eps_q)
            assert np.linalg.norm(dnu_q) > 0.1  # a real difference, not a vanishing one
            assert_allclose(a.values[1:] - b.values[1:], np.linalg.solve(W.T, Jb @ dnu_q),
                            rtol=1e-9, atol=1e-12)
