"""The chapter-3 robust laws: attitude Euler–Lagrange model, RSB and its SMC twin."""

import numpy as np
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers.attitude import (attitude_el_model, attitude_error,
                                          attitude_error_rate, euler_rate_matrix, euler_rates)
from blfquad.controllers.robust import RobustGains, RSBController, SMCController
from blfquad.references.quadrotor import CircleReference, HoverReference
from blfquad.rotations import euler_to_quat_np, quat_to_rot_np
from blfquad.sim.result import OutcomeKind
from blfquad.sim.simulate import simulate

INERTIA = np.array([0.011, 0.013, 0.021])


def _model(q, qd):
    J, C = np.empty((3, 3)), np.empty((3, 3))
    attitude_el_model(q[0], q[1], qd, INERTIA, J, C)
    return J, C


def _W(q):
    W = np.empty((3, 3))
    euler_rate_matrix(q[0], q[1], W)
    return W


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_euler_lagrange_attitude_model_matches_the_rigid_body(seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform([-1.2, -1.2, -3], [1.2, 1.2, 3])
    qd, qdd = rng.normal(size=3) * 2, rng.normal(size=3) * 5
    J, C = _model(q, qd)
    W = _W(q)
    w = W @ qd
    h = 1e-6  # Ẇ by central differences along the motion
    Wdot = (_W(q + h * qd) - _W(q - h * qd)) / (2 * h)
    wdot = W @ qdd + Wdot @ qd
    rhs = W.T @ (INERTIA * wdot + np.cross(w, INERTIA * w))
    assert_allclose(J @ qdd + C @ qd, rhs, rtol=1e-7, atol=1e-9)
    assert_allclose(J, W.T @ np.diag(INERTIA) @ W, atol=1e-15)
    # J̇ − 2C is skew-symmetric (the property the BLF proof uses)
    Jdot = (_model(q + h * qd, qd)[0] - _model(q - h * qd, qd)[0]) / (2 * h)
    S = Jdot - 2 * C
    assert_allclose(S, -S.T, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_attitude_error_rate_is_the_time_derivative_of_the_error(seed):
    rng = np.random.default_rng(seed)
    qa, qb = rng.uniform(-0.6, 0.6, 3), rng.uniform(-0.6, 0.6, 3)
    w, wd = rng.normal(size=3), rng.normal(size=3)

    def rot(q0, omega, t):  # R(t) = R0 exp(t [ω]×), body-fixed rate
        R0 = quat_to_rot_np(euler_to_quat_np(*q0))
        a = omega * t
        n = np.linalg.norm(a)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        E = np.eye(3) + (np.sin(n) / n) * K + ((1 - np.cos(n)) / n**2) * K @ K if n else np.eye(3)
        return R0 @ E

    def err(t):
        out = np.empty(3)
        attitude_error(rot(qb, wd, t), rot(qa, w, t), out)
        return out

    R, Rd = rot(qa, w, 0.0), rot(qb, wd, 0.0)
    e_om = w - R.T @ Rd @ wd
    rate = np.empty(3)
    attitude_error_rate(Rd, R, e_om, rate)
    h = 1e-5
    assert_allclose(rate, (err(h) - err(-h)) / (2 * h), atol=1e-8)


def test_euler_rates_invert_W(rng):
    for _ in range(10):
        q = rng.uniform(-1.2, 1.2, 3)
        w = rng.normal(size=3)
        out = np.empty(3)
        euler_rates(q[0], q[1], w, out)
        assert_allclose(_W(q) @ out, w, atol=1e-12)


def _exact(pelican, **kw):
    """RSB/SMC given the plant's true mass and inertia: nothing left for the robust term."""
    cfg = pelican.config
    return dict(mass=cfg.total_mass(), inertia=cfg.inertia, E_p=0.0, E_q=0.0,
                disturbance_p=0.0, disturbance_q=0.0, **kw)


def test_rsb_with_the_exact_model_converges_from_small_errors(pelican):
    x0 = pelican.hover_state((0.08, -0.06, 0.95))
    x0[L.QX_QUAT] = euler_to_quat_np(0.05, -0.04, 0.03)
    res = simulate(pelican, RSBController(**_exact(pelican)), HoverReference((0, 0, 1)), x0, 10.0,
                   record_rate=100)
    assert res.outcome.ok, res.outcome
    assert np.all(np.abs(res.e[-1]) < 1e-3)
    k = np.r_[RobustGains().k_p, RobustGains().k_q]
    assert np.all(np.abs(res.e) < k)  # and never left the bounds on the way


def test_rsb_keeps_a_circle_inside_the_bounds_with_the_exact_model(pelican):
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    r0 = ref.evaluate(0.0)
    x0 = pelican.hover_state(r0[:3])
    x0[L.QX_VEL] = r0[3:6]
    res = simulate(pelican, RSBController(**_exact(pelican)), ref, x0, 20.0, record_rate=100)
    assert res.outcome.ok, res.outcome
    assert np.max(res.peak_ratio) < 1.0


def test_rsb_barrier_is_the_only_difference_from_smc(pelican, rng):
    """With bounds so wide that D ≈ 1/k² → 0, RSB's command equals SMC's."""
    wide = dict(k_p=(1e6,) * 3, k_q=(1e6,) * 3)
    rsb, smc = RSBController(**wide), SMCController(**wide)
    tight_rsb = RSBController()
    for _ in range(5):
        y = pelican.hover_state(rng.uniform(-0.1, 0.1, 3) + (0, 0, 1))[:13]
        y[L.QX_VEL] = rng.uniform(-0.2, 0.2, 3)
        y[L.QX_QUAT] = euler_to_quat_np(*rng.uniform(-0.1, 0.1, 3))
        y[L.QX_OMEGA] = rng.uniform(-0.3, 0.3, 3)
        r = np.zeros(L.QR_N)
        r[2] = 1.0
        for c in (rsb, smc, tight_rsb):
            c.reset()
        a, b = rsb.update(0.0, y, r), smc.update(0.0, y, r)
        assert_allclose(a.values, b.values, rtol=1e-9, atol=1e-9)
        assert_allclose(a.error, b.error)
        assert not np.allclose(tight_rsb.update(0.0, y, r).values, b.values)


def test_rsb_refuses_a_start_outside_its_bounds(pelican):
    x0 = pelican.hover_state((0.0, 0.0, 1.2))  # z error 0.2 m > k_p,z = 0.16 m
    res = simulate(pelican, RSBController(), HoverReference((0, 0, 1)), x0, 1.0)
    assert res.outcome.kind is OutcomeKind.INFEASIBLE_START
    assert "z error" in res.outcome.message and "0.16" in res.outcome.message


def test_robust_gains_validation_names_the_field():
    import pytest
    with pytest.raises(ValueError, match="E_p"):
        RobustGains(E_p=1.0)
    with pytest.raises(ValueError, match="k_q"):
        RobustGains(k_q=(0.5, -0.5, 0.25))
    with pytest.raises(TypeError, match="unknown"):
        RSBController(gain=3)
