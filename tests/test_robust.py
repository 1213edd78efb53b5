"""The chapter-3 robust laws: attitude Euler–Lagrange model, RSB and its SMC twin."""

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers import robust as robust_module
from blfquad.controllers.attitude import (
    attitude_el_model,
    attitude_error,
    attitude_error_rate,
    attitude_error_rate_scaled,
    attitude_error_scaled,
    euler_rate_matrix,
    euler_rates,
)
from blfquad.controllers.robust import (
    BLFNominalController,
    RobustGains,
    RSBController,
    SMCController,
    command_filter_transition,
)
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
    k = np.r_[RobustGains().position_bound, RobustGains().attitude_bound]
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
    wide = dict(position_bound=(1e6,) * 3, attitude_bound=(1e6,) * 3)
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
    with pytest.raises(ValueError, match="attitude_bound"):
        RobustGains(attitude_bound=(0.5, -0.5, 0.25))
    with pytest.raises(TypeError, match="unknown"):
        RSBController(gain=3)


# --- the (φ_d, θ_d) command filter: exact zero-order-hold discretisation -----------------------
def _step_response(w, z, t):
    """Unit step response (y, ẏ) from rest of ÿ = ω²(1 − y) − 2ζω ẏ, analytic."""
    t = np.asarray(t, float)
    if z < 1:
        wd = w * np.sqrt(1 - z * z)
        ex = np.exp(-z * w * t)
        return (1 - ex * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t)),
                w / np.sqrt(1 - z * z) * ex * np.sin(wd * t))
    if z == 1:
        return 1 - np.exp(-w * t) * (1 + w * t), w * w * t * np.exp(-w * t)
    l1, l2 = -z * w + w * np.sqrt(z * z - 1), -z * w - w * np.sqrt(z * z - 1)
    return (1 + (l2 * np.exp(l1 * t) - l1 * np.exp(l2 * t)) / (l1 - l2),
            l1 * l2 * (np.exp(l1 * t) - np.exp(l2 * t)) / (l1 - l2))


@pytest.mark.parametrize("rate", [60, 100, 500])
@pytest.mark.parametrize("zeta", [0.4, 1.0, 2.5])
def test_command_filter_is_stable_and_exact_at_the_samples(rate, zeta):
    w, dt = 50.0, 1.0 / rate
    Phi = np.empty((2, 2))
    command_filter_transition(w, zeta, dt, Phi)
    radius = np.max(np.abs(np.linalg.eigvals(Phi)))
    # exp(A dt) has eigenvalues exp(λ dt): modulus e^{−ζω dt} for ζ ≤ 1, e^{(−ζ+√(ζ²−1))ω dt} above
    expected = np.exp((-zeta + (np.sqrt(zeta**2 - 1) if zeta > 1 else 0.0)) * w * dt)
    assert radius == pytest.approx(expected, rel=1e-6)  # ζ = 1 is a Jordan block: eig to √eps
    assert radius < 1.0
    assert np.linalg.det(Phi) == pytest.approx(np.exp(-2 * zeta * w * dt), rel=1e-12)  # e^{tr A dt}
    # a unit step held from t = 0 (ZOH): the samples equal the continuous response
    n = int(round(2.0 * rate))
    x = np.array([0.0, 0.0])
    xs = [x]
    for _ in range(n):
        x = np.array([1.0, 0.0]) + Phi @ (x - np.array([1.0, 0.0]))
        xs.append(x)
    xs = np.array(xs)
    y, yd = _step_response(w, zeta, np.arange(n + 1) * dt)
    assert_allclose(xs[:, 0], y, atol=1e-12)
    assert_allclose(xs[:, 1], yd, atol=1e-10 * w)


def test_semi_implicit_euler_was_unstable_at_60_hz():
    """The map the law used before: x2 += dt·(ω²(u − x1) − 2ζω x2); x1 += dt·x2."""
    w, z, dt = 50.0, 1.0, 1.0 / 60
    M = np.array([[1 - dt * dt * w * w, dt * (1 - 2 * z * w * dt)],
                  [-dt * w * w, 1 - 2 * z * w * dt]])
    assert np.max(np.abs(np.linalg.eigvals(M))) == pytest.approx(1.0168, abs=1e-4)


@pytest.mark.parametrize("rate", [60, 500])
def test_the_law_runs_its_command_filter_with_the_exact_discretisation(pelican, rate):
    """Vehicle held at the reference; from the second command on the reference asks for
    p̈_d = (0.5, 0, 0), so θ_d steps to atan(0.5/g) (errors are zero, Δν = 0).  The filter state
    the law keeps is the continuous step response, one interval late (the input is held)."""
    ctrl = RSBController(mass=1.3)
    y = pelican.hover_state((0.0, 0.0, 1.0))[:13]
    r = np.zeros(L.QR_N)
    r[2] = 1.0
    dt = 1.0 / rate
    ctrl.update(0.0, y, r)
    assert_allclose(ctrl.command_filter_state(), 0.0, atol=1e-15)
    r[6] = 0.5
    amp = np.arctan(0.5 / 9.81)
    w, z = ctrl.gains.filter_frequency, ctrl.gains.filter_damping
    for k in range(1, int(0.3 * rate)):
        ctrl.update(k * dt, y, r)
        f = ctrl.command_filter_state()
        th, thd = _step_response(w, z, (k - 1) * dt)
        assert_allclose(f[2:], amp * np.array([th, thd]), atol=1e-12)
        assert_allclose(f[:2], 0.0, atol=1e-12)


def test_filter_parameters_are_validated():
    with pytest.raises(ValueError, match="filter_damping"):
        RobustGains(filter_damping=0.0)


# --- the attitude error: the thesis's (no ½) by default, Mellinger's ½ as an option -----------
@settings(max_examples=30, deadline=None, derandomize=True)
@given(qa=st.tuples(*[st.floats(-0.6, 0.6)] * 3), qb=st.tuples(*[st.floats(-0.6, 0.6)] * 3),
       w=st.tuples(*[st.floats(-2, 2)] * 3))
def test_thesis_attitude_error_is_twice_mellingers_and_its_rate_is_its_derivative(qa, qb, w):
    R = quat_to_rot_np(euler_to_quat_np(*qa))
    Rd = quat_to_rot_np(euler_to_quat_np(*qb))
    full, half = np.empty(3), np.empty(3)
    attitude_error_scaled(Rd, R, 1.0, full)
    attitude_error(Rd, R, half)
    assert_allclose(full, 2 * half, atol=1e-15)
    S = Rd.T @ R - R.T @ Rd  # the thesis's eq. (z_q), vee of the skew matrix
    assert_allclose(full, [S[2, 1], S[0, 2], S[1, 0]], atol=1e-15)
    # d/dt of the c = 1 error for R(t) = R exp(t[ω]×), R_d fixed
    om = np.asarray(w)

    def err(t):
        a = om * t
        n = np.linalg.norm(a)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        E = np.eye(3) + (np.sin(n) / n) * K + ((1 - np.cos(n)) / n**2) * K @ K if n else np.eye(3)
        out = np.empty(3)
        attitude_error_scaled(Rd, R @ E, 1.0, out)
        return out

    rate = np.empty(3)
    attitude_error_rate_scaled(Rd, R, om, 1.0, rate)
    h = 1e-5
    assert_allclose(rate, (err(h) - err(-h)) / (2 * h), atol=1e-8)


def test_the_law_reports_the_attitude_error_form_it_flies(pelican, rng):
    thesis, mellinger = RSBController(attitude_error_half=False), RSBController()
    assert thesis.attitude_error_form == "thesis (no 1/2)"
    assert mellinger.attitude_error_form == "Mellinger (1/2)"
    # the default is the ½ form (the one the thesis's tables fit); the printed values fly c = 1
    assert RobustGains().attitude_error_half is True
    assert RobustGains.thesis_chapter3().attitude_error_half is False
    assert RobustGains.chapter4().attitude_error_half is False
    for _ in range(5):
        y = pelican.hover_state(rng.uniform(-0.05, 0.05, 3) + (0, 0, 1))[:13]
        y[L.QX_QUAT] = euler_to_quat_np(*rng.uniform(-0.1, 0.1, 3))
        y[L.QX_OMEGA] = rng.uniform(-0.3, 0.3, 3)
        r = np.zeros(L.QR_N)
        r[2] = 1.0
        thesis.reset()
        mellinger.reset()
        a, b = thesis.update(0.0, y, r), mellinger.update(0.0, y, r)
        assert_allclose(a.error[:3], b.error[:3])  # same outer loop, same R_d
        assert_allclose(a.error[3:], 2 * b.error[3:], rtol=1e-12, atol=1e-15)
        assert not np.allclose(a.values[1:], b.values[1:])  # and a different moment command
    with pytest.raises(ValueError, match="attitude_error_half"):
        RobustGains(attitude_error_half="yes")


# --- the non-robust chapter-3 law (issue #18) ---------------------------------------------------
def test_nominal_blf_keeps_a_circle_inside_the_bounds_with_the_exact_model(pelican):
    """No robust input, nominal mass and inertia = the plant's, no wind: the barrier and the
    surfaces alone keep every error inside its bound (and well inside)."""
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    r0 = ref.evaluate(0.0)
    x0 = pelican.hover_state(r0[:3])
    x0[L.QX_VEL] = r0[3:6]
    cfg = pelican.config
    ctrl = BLFNominalController(mass=cfg.total_mass(), inertia=cfg.inertia)
    res = simulate(pelican, ctrl, ref, x0, 20.0, record_rate=100)
    assert res.outcome.ok, res.outcome
    assert np.max(res.peak_ratio) < 0.5
    assert ctrl.name == "blf-nominal"
    assert ctrl.error_bounds()[1][0] == RobustGains().position_bound[0]


def test_nominal_laws_are_registered():
    from blfquad.controllers.registry import DESCRIPTIONS, QUADROTOR_CONTROLLERS
    from blfquad.controllers.robust import FullStateBLFNominalController
    from blfquad.studies import build_controller, load_mission

    assert QUADROTOR_CONTROLLERS["blf-nominal"] is BLFNominalController
    assert QUADROTOR_CONTROLLERS["fsblf-nominal"] is FullStateBLFNominalController
    assert set(DESCRIPTIONS) == set(QUADROTOR_CONTROLLERS)

    mission = load_mission("pipe", {"bounds": {"position": [0.2, 0.2, 0.1],
                                               "attitude": [0.3, 0.3, 0.2]}})
    c = build_controller(mission, "blf-nominal")  # the one factory: the mission's bounds
    assert c.gains.position_bound == (0.2, 0.2, 0.1) and c.gains.attitude_bound == (0.3, 0.3, 0.2)
    assert not c.robust and RSBController.robust


def test_old_bound_names_say_what_they_became():
    """The bounds were renamed from the thesis's symbols (k_p is a proportional gain elsewhere)."""
    with pytest.raises(TypeError, match="k_p is now position_bound"):
        RSBController(k_p=(0.3, 0.3, 0.16))
    from blfquad.config import ConfigError
    from blfquad.studies import build_controller, load_mission
    mission = load_mission("pipe")
    with pytest.raises(ConfigError, match="k_q_rate is now attitude_rate_bound"):
        build_controller(mission, "fsblf", {"k_q_rate": (0.4, 0.4, 0.2)})


STEP_HELPERS_CHECK = """
import sys
from blfquad.controllers import robust as R
from blfquad.sim.engine import CTRL_SIG
step, helpers = ((R.robust_step, R.STEP_HELPERS) if sys.argv[1] == "full" else
                 (R.static_robust_step, R.STATIC_STEP_HELPERS))
for fn, args in helpers:
    fn.compile(args)
step.compile(CTRL_SIG.args)
for fn, args in R.STEP_HELPERS:
    print(fn.__name__, len(fn.signatures), bool(fn.signatures) and
          list(fn.signatures[0]) == list(args))
"""


@pytest.mark.slow
@pytest.mark.parametrize("step", ["full", "static"])
def test_the_step_helpers_are_listed_with_the_types_the_step_calls_them_with(tmp_path, step):
    """``STEP_HELPERS`` (what a first flight compiles in two processes before the step) names
    each helper with the exact types ``robust_body`` calls it with: compiled first for those
    types, none of them gets another specialisation when the step compiles.  The static step
    compiles exactly ``STATIC_STEP_HELPERS`` of them: not the funnel's and the adaptive gain's
    (pruned before typing)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), BLFQUAD_BACKGROUND="0")
    out = subprocess.run([sys.executable, "-c", STEP_HELPERS_CHECK, step], env=env, check=True,
                         capture_output=True, text=True).stdout.split("\n")
    rows = [line.split() for line in out if line]
    assert len(rows) == len(robust_module.STEP_HELPERS)
    listed = {fn.__name__ for fn, _ in (robust_module.STEP_HELPERS if step == "full" else
                                        robust_module.STATIC_STEP_HELPERS)}
    assert 0 < len(listed) and (step == "full") == (len(listed) == len(rows))
    for name, count, exact in rows:
        assert (count, exact) == (("1", "True") if name in listed else ("0", "False")), rows


STATIC_LAWS = ("rsb", "smc", "fsblf", "blf-nominal", "fsblf-nominal")


@pytest.mark.parametrize("name", STATIC_LAWS)
def test_the_static_step_is_the_full_step_to_the_bit(name, rng):
    """A static law (no funnel, no adaptation) flies ``static_robust_body`` (the body of
    ``static_robust_step``): on random measurements and references, with the memory carried
    over 30 steps, its commands, errors and memory are ``robust_step``'s bit for bit (the
    pruned blocks' "off" values are written in, the same operations), and so are the static
    wrapper's."""
    from blfquad.controllers.registry import QUADROTOR_CONTROLLERS
    law = QUADROTOR_CONTROLLERS[name](E_p=0.2, E_q=0.2)
    assert law.static and law.step_fn is robust_module.static_robust_body
    cp = law.params()
    steps = (robust_module.robust_step, robust_module.static_robust_step, law.step_fn)
    mems = [law.initial_memory() for _ in steps]
    ref = CircleReference(center=(0, 0, 1.0), radius=0.5, angular_rate=0.8)
    for k in range(30):
        t = 0.01 * k
        r = ref.evaluate(t)
        y = np.zeros(L.QX_N)
        y[:3] = r[:3] + rng.normal(0.0, 0.03, 3)
        y[3:6] = r[3:6] + rng.normal(0.0, 0.1, 3)
        q = np.r_[1.0, rng.normal(0.0, 0.05, 3)]
        y[L.QX_Q0:L.QX_Q0 + 4] = q / np.linalg.norm(q)
        y[L.QX_W0:L.QX_W0 + 3] = rng.normal(0.0, 0.3, 3)
        out = []
        for fn, mem in zip(steps, mems):
            u, e = np.zeros(law.n_command), np.zeros(law.n_error)
            fn(t, y, r, cp, mem, u, e)
            out.append(np.r_[u, e, mem])
        assert np.isfinite(out[0]).all()
        assert all(np.array_equal(out[0], o, equal_nan=True) for o in out[1:])


@pytest.mark.parametrize("name", ["rsb-adaptive", "rsb-funnel", "fsblf-adaptive"])
def test_the_funnel_and_adaptive_laws_fly_the_full_step_and_the_static_one_refuses_them(name):
    from blfquad.controllers.registry import QUADROTOR_CONTROLLERS
    law = QUADROTOR_CONTROLLERS[name]()
    assert not law.static and law.step_fn is robust_module.robust_body
    assert law.step_helpers == robust_module.STEP_HELPERS
    u, e = np.zeros(law.n_command), np.zeros(law.n_error)
    y = np.zeros(L.QX_N)
    y[L.QX_Q0] = 1.0
    for static_step in (robust_module.static_robust_step, robust_module.static_robust_body):
        with pytest.raises(ValueError, match="funnel or adapt flag"):
            static_step(0.0, y, np.zeros(L.QR_N), law.params(), law.initial_memory(), u, e)
