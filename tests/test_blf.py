"""Control facts of the BLF controllers and the matched PID on the 2-DoF manipulator."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from blfquad.controllers.blf import AsymmetricBLF, SymmetricBLF
from blfquad.controllers.pid import ComputedTorquePID
from blfquad.models.manipulator import ManipulatorConfig, ManipulatorPlant
from blfquad.references.euler_lagrange import SinusoidReference
from blfquad.sim.result import OutcomeKind
from blfquad.sim.simulate import simulate

PLANT = ManipulatorPlant()  # the thesis's arm, disturbance and friction included
IDEAL = ManipulatorConfig(friction=(0.0, 0.0), disturbance_amplitude=(0.0, 0.0))
IDEAL_PLANT = ManipulatorPlant(IDEAL)  # exactly the controllers' model
SYM_REF = SinusoidReference(0.0, 1.0, 1.0)
ASYM_REF = SinusoidReference(-0.02, 1.0, 1.0)


def _x0(ref, z0, zd0):
    r0 = ref.evaluate(0.0)
    return np.concatenate([r0[:2] + np.asarray(z0), r0[2:4] + np.asarray(zd0)])


def _desired_acceleration(ctrl, y, r, tau):
    """Invert τ = M̄ u + H̄ with the plant's own doors: u = M̄⁻¹ (τ - H̄)."""
    terms = ManipulatorPlant(ctrl.nominal).terms(y[:2], y[2:])
    return np.linalg.solve(terms["M"], tau - terms["Cqd"] - terms["g"] - terms["f"])


# --- the guarantee ---------------------------------------------------------------------------
fractions = st.floats(-0.9, 0.9)
rates = st.floats(-1.0, 1.0)
gain_scale = st.sampled_from([0.1, 0.3, 1.0, 3.0])


@settings(max_examples=15, deadline=None)
@given(f1=fractions, f2=fractions, v1=rates, v2=rates, s=gain_scale)
def test_symmetric_blf_keeps_errors_inside(f1, f2, v1, v2, s):
    """Starts |z1(0)| <= 0.9 k_b, |ż1(0)| <= 1 rad/s, with disturbance and friction, at 1 kHz.

    The velocity range is limited on purpose: the guarantee is a continuous-time one, and at
    1 kHz initial velocity errors of ~3 rad/s toward a bound 6 mrad away can cross it within one
    control period (see the note in :mod:`blfquad.controllers.blf`).
    """
    kb = 0.06
    ctrl = SymmetricBLF(kb=kb, K1=4500 * s, K2=16 * s)
    res = simulate(PLANT, ctrl, SYM_REF, _x0(SYM_REF, [f1 * kb, f2 * kb], [v1, v2]), 3.0)
    assert res.outcome.kind is OutcomeKind.COMPLETED, str(res.outcome)
    assert np.all(np.abs(res.e) < kb)
    assert np.all(res.time_outside == 0.0)
    assert np.all(res.peak_ratio < 1.0)


@settings(max_examples=15, deadline=None)
@given(f1=fractions, f2=fractions, v1=rates, v2=rates, s=gain_scale)
def test_asymmetric_blf_keeps_errors_inside(f1, f2, v1, v2, s):
    ka, kb = 0.06, 0.1
    z0 = [f * (kb if f > 0 else ka) for f in (f1, f2)]
    ctrl = AsymmetricBLF(ka=ka, kb=kb, K1=4500 * s, K2=16 * s)
    res = simulate(PLANT, ctrl, ASYM_REF, _x0(ASYM_REF, z0, [v1, v2]), 3.0)
    assert res.outcome.kind is OutcomeKind.COMPLETED, str(res.outcome)
    assert np.all(res.e < kb) and np.all(res.e > -ka)
    assert np.all(res.peak_ratio < 1.0)


def test_lyapunov_function_decreases_as_in_the_proof():
    """Exact model, no disturbance: V̇ = -K1 z1² - K2 z2² (this fails if α̇ were wrong)."""
    ka, kb, K1, K2 = 0.06, 0.1, 2000.0, 8.0
    ctrl = AsymmetricBLF(ka=ka, kb=kb, K1=K1, K2=K2, nominal=IDEAL)
    # 10 kHz: the zero-order hold adds an O(Δt) error to the identity (1.5 % of V(0) at 1 kHz)
    res = simulate(IDEAL_PLANT, ctrl, ASYM_REF, _x0(ASYM_REF, [0.07, -0.04], [-0.5, 0.8]), 2.0,
                   physics_rate=10_000)
    assert res.outcome.ok
    z1 = res.e
    k = np.where(z1 > 0, kb, ka)
    alpha = -K1 * (k**2 - z1**2) * z1 + res.r[:, 2:4]
    z2 = res.x[:, 2:] - alpha
    V = (0.5 * np.log(k**2 / (k**2 - z1**2)) + 0.5 * z2**2).sum(axis=1)
    rate = -(K1 * z1**2 + K2 * z2**2).sum(axis=1)
    predicted = V[0] + np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1])
                                                         * np.diff(res.t))])
    # strictly decreasing until it reaches the zero-order hold's floor (V ~ 1e-6: the held
    # feed-forward lags the reference by half a control period)
    assert np.all(np.diff(V)[V[:-1] > 1e-4] < 0.0)
    assert_allclose(V, predicted, atol=3e-3 * V[0])
    assert V[-1] < 0.01 * V[0]


def test_initial_error_outside_bounds_is_an_infeasible_start_naming_the_joint():
    ctrl = SymmetricBLF(kb=0.06)
    res = simulate(PLANT, ctrl, SYM_REF, _x0(SYM_REF, [0.0, 0.07], [0.0, 0.0]), 1.0)
    assert res.outcome.kind is OutcomeKind.INFEASIBLE_START
    assert "q2" in res.outcome.message and "0.07" in res.outcome.message
    asym = AsymmetricBLF(ka=0.06, kb=0.1)
    # -0.07 is outside (-0.06, 0.1) although |-0.07| < k_b: k_a applies on the negative side
    res = simulate(PLANT, asym, ASYM_REF, _x0(ASYM_REF, [-0.07, 0.0], [0.0, 0.0]), 1.0)
    assert res.outcome.kind is OutcomeKind.INFEASIBLE_START
    assert "q1" in res.outcome.message


# --- the asymmetric barrier gain ---------------------------------------------------------------
def test_asymmetric_law_uses_ka_below_zero_and_kb_above():
    """Hand-computed: z1 = (+0.05, -0.05), ż1 = 0, q̈_d = 0, K1 = 1000, K2 = 10.

    u_i = α̇_i - K2 z2,i - D_i z1,i with α̇ = 0 and z2 = K1 (k² - z²) z:
      joint 1, k = k_b = 0.1:  k² - z² = 0.0075 -> u1 = -3.75 - 6.666667 = -10.416667
      joint 2, k = k_a = 0.06: k² - z² = 0.0011 -> u2 = +0.55 + 45.454545 = 46.004545
    (the misprinted D_2 with k_b on both sides would give u2 = +10.416667).
    """
    ctrl = AsymmetricBLF(ka=0.06, kb=0.1, K1=1000.0, K2=10.0)
    q_d = np.array([0.3, -0.2])
    qd_d = np.array([0.7, 0.4])
    y = np.concatenate([q_d + [0.05, -0.05], qd_d])
    r = np.concatenate([q_d, qd_d, [0.0, 0.0]])
    cmd = ctrl.update(0.0, y, r)
    assert_allclose(cmd.error, [0.05, -0.05], rtol=1e-12)
    u = _desired_acceleration(ctrl, y, r, cmd.values)
    assert_allclose(u, [-10.416667, 46.004545], rtol=1e-6)
    assert_allclose(ctrl.barrier_gain([0.05, -0.05]), [1 / 0.0075, 1 / 0.0011], rtol=1e-12)


def test_analytic_alpha_dot_with_moving_error():
    """ż1 ≠ 0, q̈_d ≠ 0: α̇ = -K1 (k² - 3 z²) ż1 + q̈_d, checked against hand numbers."""
    ctrl = SymmetricBLF(kb=0.06, K1=1000.0, K2=10.0)
    z, zd, qdd_d = 0.03, -0.2, 1.5
    y = np.array([0.03, 0.0, 1.0 + zd, 1.0])
    r = np.array([0.0, 0.0, 1.0, 1.0, qdd_d, 0.0])
    u = _desired_acceleration(ctrl, y, r, ctrl.update(0.0, y, r).values)
    gap = 0.06**2 - z**2  # 0.0027
    alpha = -1000 * gap * z + 1.0
    alpha_dot = -1000 * (0.06**2 - 3 * z**2) * zd + qdd_d  # = 0.18 + 1.5
    expected = alpha_dot - 10 * ((1.0 + zd) - alpha) - z / gap
    assert_allclose(u[0], expected, rtol=1e-9)
    assert_allclose(u[0], 1.68 - 10 * (0.8 - 0.919) - 11.111111, rtol=1e-6)
    assert_allclose(u[1], 0.0, atol=1e-9)  # joint 2 on its reference


def test_update_outside_bounds_raises_naming_the_joint():
    ctrl = SymmetricBLF(kb=0.06)
    with pytest.raises(ValueError, match="q2"):
        ctrl.update(0.0, [0.0, 0.061, 0.0, 0.0], np.zeros(6))


# --- the PID baseline --------------------------------------------------------------------------
def test_matched_pid_gains_are_the_linearisation():
    blf = AsymmetricBLF(ka=0.06, kb=0.1, K1=4500.0, K2=16.0)
    pid = ComputedTorquePID.matched_to(blf)
    k = 0.06  # the tighter side
    assert_allclose(pid.kd, 4500 * k**2 + 16)
    assert_allclose(pid.kp, 4500 * 16 * k**2 + 1 / k**2)
    assert_allclose(pid.ki, 0.0)
    kp_up, kd_up = blf.linearisation("upper")
    assert_allclose(kp_up, 4500 * 16 * 0.01 + 100)
    assert_allclose(kd_up, 45 + 16)


def test_matched_pid_agrees_with_blf_for_tiny_errors_only():
    """Linearisation fact: BLF ≡ PID to first order in z1/k_b, and differ near the bound."""
    kb = 0.06
    blf = SymmetricBLF(kb=kb, nominal=IDEAL)
    pid = ComputedTorquePID.matched_to(blf)
    diffs = {}
    for z0 in (1e-4, 0.04):
        x0 = _x0(SYM_REF, [z0, -z0], [0.0, 0.0])
        e_blf = simulate(IDEAL_PLANT, blf, SYM_REF, x0, 1.0).e
        e_pid = simulate(IDEAL_PLANT, pid, SYM_REF, x0, 1.0, bounds=blf.error_bounds()).e
        diffs[z0] = np.abs(e_blf - e_pid).max() / z0
    assert diffs[1e-4] < 1e-4  # relative difference ~ (z/k_b)² ~ 3e-6
    assert diffs[0.04] > 0.02  # the barrier is felt at 2/3 of the bound


def test_pid_integrates_with_the_time_between_calls():
    pid = ComputedTorquePID(kp=1e-6, kd=1e-6, ki=2.0)
    q_d = np.array([0.1, 0.2])
    y = np.concatenate([q_d + [0.01, -0.02], [0.0, 0.0]])
    r = np.concatenate([q_d, [0.0, 0.0, 0.0, 0.0]])
    for t in (0.0, 0.1, 0.3):
        cmd = pid.update(t, y, r)
    u = _desired_acceleration(pid, y, r, cmd.values)
    # ζ = z Δt summed = z * 0.3; u = -Kp z - Ki ζ
    z = np.array([0.01, -0.02])
    assert_allclose(u, -1e-6 * z - 2.0 * 0.3 * z, rtol=1e-6)
    pid.reset()
    u0 = _desired_acceleration(pid, y, r, pid.update(5.0, y, r).values)
    assert_allclose(u0, -1e-6 * z, rtol=1e-6)  # fresh memory: nothing integrated yet


def test_pid_leaves_bounds_without_stopping():
    """With soft gains the matched PID crosses the bound; it is measured, the run goes on."""
    blf = SymmetricBLF(kb=0.06, K1=450.0, K2=1.6)
    pid = ComputedTorquePID.matched_to(blf)
    res = simulate(PLANT, pid, SYM_REF, PLANT.rest_state(), 5.0, bounds=blf.error_bounds())
    assert res.outcome.kind is OutcomeKind.BOUND_VIOLATED
    assert res.t[-1] == pytest.approx(5.0)
    assert res.time_outside.max() > 0.0 and res.peak_ratio.max() > 1.0


# --- input validation --------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, field", [
    (dict(kb=0.0), "kb"), (dict(kb=-0.06), "kb"), (dict(kb=[0.06, 0.06, 0.06]), "kb"),
    (dict(kb=0.06, K1=-1.0), "K1"), (dict(kb=0.06, K2=0.0), "K2"),
    (dict(kb=0.06, K1=[[1.0, 2.0], [0.0, 1.0]]), "K1"), (dict(kb=float("inf")), "kb"),
])
def test_symmetric_rejects_bad_input(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SymmetricBLF(**kwargs)


def test_asymmetric_rejects_bad_ka_and_nominal():
    with pytest.raises(ValueError, match=r"ka.*-0\.06"):
        AsymmetricBLF(ka=-0.06, kb=0.1)
    with pytest.raises(ValueError, match="nominal"):
        AsymmetricBLF(ka=0.06, kb=0.1, nominal="thesis")
    with pytest.raises(ValueError, match="kd"):
        ComputedTorquePID(kp=1.0, kd=-1.0)


def test_gain_matrices_accepted_as_diagonals():
    a = SymmetricBLF(kb=0.06, K1=np.diag([100.0, 200.0]), K2=[3.0, 4.0])
    assert_allclose(a.K1, [100.0, 200.0])
    assert_allclose(a.K2, [3.0, 4.0])
    lo, hi = AsymmetricBLF(ka=[0.05, 0.06], kb=0.1).error_bounds()
    assert_allclose(lo, [-0.05, -0.06])
    assert_allclose(hi, [0.1, 0.1])
