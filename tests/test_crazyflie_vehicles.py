"""The Crazyflie vehicles (``cf2x_L250``, ``cf21B_500``): their files load and hover, a controller
flies them, and the plant reproduces drone-models' ``first_principles`` dynamics.

drone-models (PyPI ``drone-models``, the extra ``blfquad[crazyflie]``) is the source of the files'
numbers; the comparison tests skip when it is not installed.  drone-models states rotor speeds in
RPM and numbers the motors M1 front-right .. M4 front-left; blfquad uses rad/s and the X order
front-left, back-left, back-right, front-right, so blfquad's rotors ``[0, 1, 2, 3]`` are
drone-models' ``[M4, M3, M2, M1]`` (:func:`_to_dm`).
"""

import dataclasses
import importlib
import os

import numpy as np
import pytest
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers.geometric import GeometricController
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.models.quadrotor import QuadrotorPlant, load_vehicle, quadrotor_post_step
from blfquad.models.rotors import RotorAllocator
from blfquad.references.quadrotor import HoverReference
from blfquad.sim.engine import rk4_step
from blfquad.sim.simulate import simulate

CRAZYFLIES = ("cf2x_L250", "cf21B_500")
RPM = 60.0 / (2.0 * np.pi)  # RPM per rad/s


def _drone_models():
    """drone-models, or None.  It asks SciPy's array-API mode, which SciPy reads once at its
    import: SciPy is imported first (so every other test keeps SciPy's default mode) and the
    environment variable is set only while drone-models is imported (no subprocess inherits it)."""
    import scipy  # noqa: F401

    old = os.environ.get("SCIPY_ARRAY_API")
    os.environ["SCIPY_ARRAY_API"] = "1"
    try:
        return importlib.import_module("drone_models")
    except ImportError:
        return None
    finally:
        if old is None:
            del os.environ["SCIPY_ARRAY_API"]
        else:
            os.environ["SCIPY_ARRAY_API"] = old


DM = _drone_models()
needs_dm = pytest.mark.skipif(DM is None, reason="drone-models is not installed "
                              "(pip install 'blfquad[crazyflie]'): the comparison with its "
                              "first_principles model is skipped")


def _dm(name, **override):
    """drone-models' first_principles dynamics with its own parameters for ``name``."""
    from drone_models.first_principles import dynamics

    fn = DM.parametrize(dynamics, drone_model=name)
    return lambda *a: fn(*a, **override)


def _dm_params(name):
    from drone_models.core import load_params

    return {k: np.asarray(v, float) for k, v in load_params("first_principles", name).items()}


def _to_dm(x, w_cmd):
    """Our state (layout ``QX_*``) and rotor commands (rad/s) as drone-models' arguments."""
    q = x[L.QX_QUAT]
    return (x[L.QX_POS], np.r_[q[1:], q[0]], x[L.QX_VEL], x[L.QX_OMEGA],
            np.asarray(w_cmd)[::-1] * RPM, x[L.QX_ROTOR][::-1] * RPM)


def _random_state(cfg, rng):
    x = np.zeros(L.QX_N)
    x[L.QX_POS] = rng.normal(size=3)
    x[L.QX_VEL] = rng.normal(size=3) * 2.0
    q = rng.normal(size=4)
    x[L.QX_QUAT] = q / np.linalg.norm(q) * np.sign(q[0])
    x[L.QX_OMEGA] = rng.normal(size=3) * 3.0
    x[L.QX_ROTOR] = rng.uniform(cfg.min_rot_velocity, cfg.max_rot_velocity, 4)
    return x


def _fly_rk4(cfg, x0, w_cmd, h, duration):
    """Our plant integrated by the engine's RK4 step and post-step, constant rotor commands."""
    plant = QuadrotorPlant(cfg)
    pp = plant.pack(cfg)
    x = np.array(x0, float)
    u = np.asarray(w_cmd, float)
    bufs = [np.empty(L.QX_N) for _ in range(5)]
    for k in range(int(round(duration / h))):
        rk4_step(plant.deriv, k * h, h, x, u, pp, *bufs)
        quadrotor_post_step(x, pp)
    return x


# ---------------------------------------------------------------------------------------------
# the files (no drone-models needed)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CRAZYFLIES)
def test_vehicle_file_loads_and_hovers(name):
    plant = QuadrotorPlant(name)
    cfg = plant.config
    assert cfg is load_vehicle(name) and cfg.layout == "x"
    w_h = cfg.hover_rotor_speed()
    # four rotors at the hover speed carry the weight, through the thrust polynomial
    assert_allclose(4 * cfg.rotor_thrust(w_h), cfg.total_mass() * cfg.gravity, rtol=1e-14)
    assert cfg.min_rot_velocity < w_h < cfg.max_rot_velocity
    x = plant.hover_state(position=(0.2, -0.1, 0.5), yaw=0.4)
    d = plant.derivative(0.0, x, x[L.QX_ROTOR])
    # accelerations at hover are zero to rounding of g (9.81 m/s²) and of a yaw moment
    # ~5e-4 N·m per rotor summed to zero on an inertia ~3e-5 kg m²
    assert_allclose(d[L.QX_VEL], 0.0, atol=1e-13)
    assert_allclose(d[L.QX_OMEGA], 0.0, atol=1e-10)
    assert_allclose(d[L.QX_ROTOR], 0.0, atol=0.0)
    # the allocator gives back the hover speed for the weight, inverting the polynomial
    w, clipped = RotorAllocator(cfg).rotor_speeds([cfg.total_mass() * cfg.gravity, 0, 0, 0])
    assert not clipped
    assert_allclose(w, w_h, rtol=1e-12)
    # and a hover thrust command holds it still in the closed loop
    hover = ConstantWrench([cfg.total_mass() * cfg.gravity, 0, 0, 0])
    res = simulate(plant, hover, HoverReference((0.2, -0.1, 0.5)), x, 2.0)
    assert res.outcome.ok
    assert_allclose(res.x[-1, L.QX_POS], x[L.QX_POS], atol=1e-9)


@pytest.mark.parametrize("name", CRAZYFLIES)
def test_rotor_order_and_spins_are_the_firmwares(name):
    """blfquad rotor i is Crazyflie motor M(4 - i): M1 front-right spins CCW (the firmware's
    power distribution lowers M1 for a +z yaw torque), M2 back-right CW, M3 back-left CCW."""
    cfg = load_vehicle(name)
    r = cfg.rotor_positions()
    m1, m2, m3, m4 = 3, 2, 1, 0
    assert r[m1, 0] > 0 > r[m1, 1] and r[m2, 0] < 0 and r[m2, 1] < 0
    assert r[m3, 0] < 0 < r[m3, 1] and r[m4, 0] > 0 and r[m4, 1] > 0
    assert [cfg.directions[i] for i in (m1, m2, m3, m4)] == [1, -1, 1, -1]
    # the allocator's mixing is the firmware's powerDistributionForceTorque: per-motor force
    # T/4 -+ Mx/(4 a) -+ My/(4 a) -+ Mz/(4 k_m), a = arm_length / sqrt(2)
    alloc = RotorAllocator(cfg)
    a = cfg.arm_length / np.sqrt(2.0)
    T, mx, my, mz = 0.3, 1e-4, -2e-4, 3e-5
    w, _ = alloc.rotor_speeds([T, mx, my, mz])
    f = cfg.rotor_thrust(w)
    t, rp, pp, yp = T / 4, mx / (4 * a), my / (4 * a), mz / (4 * cfg.moment_constant)
    firmware = {m1: t - rp - pp - yp, m2: t - rp + pp + yp, m3: t + rp + pp - yp,
                m4: t + rp - pp + yp}
    assert_allclose([f[i] for i in (m1, m2, m3, m4)], [firmware[i] for i in (m1, m2, m3, m4)],
                    rtol=1e-12)


@pytest.mark.parametrize("name", CRAZYFLIES)
def test_geometric_controller_hovers_it(name):
    """The firmware's Lee-controller gains (controller_lee.c: K_p 7, K_v 4 per unit mass,
    K_R (0.007, 0.007, 0.008), K_Ω (0.00115, 0.00115, 0.002)) in blfquad's geometric law bring
    the vehicle from a 10 cm, 0.3 rad offset to the hover point."""
    plant = QuadrotorPlant(name)
    m = plant.config.mass
    ctrl = GeometricController(name, position_gain=(7 * m,) * 3, velocity_gain=(4 * m,) * 3,
                               attitude_gain=(0.007, 0.007, 0.008),
                               rate_gain=(0.00115, 0.00115, 0.002))
    x0 = plant.hover_state((0.1, -0.05, 0.9), yaw=0.3)
    res = simulate(plant, ctrl, HoverReference((0, 0, 1), yaw=0.0), x0, 10.0, record_rate=100)
    assert res.outcome.ok
    assert np.linalg.norm(res.e[-1, :3]) < 1e-3
    assert np.max(np.abs(res.e[-1, 3:])) < 1e-3


def test_identified_options_are_off_for_the_other_vehicles():
    for name in ("pelican", "x450"):
        cfg = load_vehicle(name)
        assert not cfg.has_thrust_polynomial() and cfg.reaction_torque is None
        assert cfg.speed_coupling == (0.0, 0.0) and cfg.linear_drag == (0.0, 0.0, 0.0)
        assert cfg.rotor_inertia == 0.0


def test_gyroscopic_moment_does_no_work_and_keeps_angular_momentum():
    """Rotors at fixed, unequal speeds (net rotor momentum h = J_r Σ s_i w_i ≠ 0) with no thrust
    moments, no reaction torque, no gravity and no drag: only ω × (Iω + h e3) acts, so the
    body's kinetic energy ½ ωᵀIω and the world angular momentum R (Iω + h e3) stay constant."""
    cfg = dataclasses.replace(load_vehicle("cf2x_L250"), gravity=0.0, reaction_torque=(0, 0, 0),
                              linear_drag=(0.0, 0.0, 0.0))
    w_a, w_b = 1000.0, 2200.0  # rotors [a, b, a, b]: equal diagonals, no roll/pitch moment
    x0 = np.zeros(L.QX_N)
    x0[L.QX_QUAT] = (1.0, 0.0, 0.0, 0.0)
    x0[L.QX_OMEGA] = (3.0, -2.0, 1.0)
    x0[L.QX_ROTOR] = (w_a, w_b, w_a, w_b)
    h = cfg.rotor_inertia * float(np.dot(cfg.directions, x0[L.QX_ROTOR]))
    inertia = np.diag(cfg.inertia)
    from blfquad.rotations import quat_to_rot_np

    def invariants(x, rotors=h):
        w = x[L.QX_OMEGA]
        return 0.5 * w @ inertia @ w, quat_to_rot_np(x[L.QX_QUAT]) @ (inertia @ w + [0, 0, rotors])

    e0, h0 = invariants(x0)
    x = _fly_rk4(cfg, x0, x0[L.QX_ROTOR], 1e-4, 0.5)
    assert_allclose(x[L.QX_ROTOR], x0[L.QX_ROTOR], rtol=0, atol=0)
    e1, h1 = invariants(x)
    assert_allclose(e1, e0, rtol=1e-10)
    assert_allclose(h1, h0, rtol=0, atol=1e-10 * np.linalg.norm(h0))
    # without the rotors' share the body's own momentum is not kept: the term matters here
    assert np.linalg.norm(invariants(x, 0.0)[1] - invariants(x0, 0.0)[1]) > 0.1 * abs(h)


# ---------------------------------------------------------------------------------------------
# against drone-models
# ---------------------------------------------------------------------------------------------
@needs_dm
@pytest.mark.parametrize("name", CRAZYFLIES)
def test_files_carry_drone_models_parameters(name):
    """Every number of the file is drone-models' (converted from RPM to rad/s)."""
    p = _dm_params(name)
    cfg = load_vehicle(name)
    assert cfg.mass == p["mass"]
    assert_allclose(np.diag(cfg.inertia), p["J"], rtol=0, atol=0)
    assert_allclose(cfg.rotor_positions()[:, :2], [[1, 1], [-1, 1], [-1, -1], [1, -1]] * p["L"],
                    rtol=1e-15)
    k0, k1, k2 = p["rpm2thrust"]
    assert_allclose([cfg.thrust_offset, cfg.thrust_linear, cfg.motor_constant],
                    [k0, k1 * RPM, k2 * RPM ** 2], rtol=1e-15)
    c0, c1, c2 = p["rpm2torque"]
    assert_allclose(cfg.reaction_torque, [c0, c1 * RPM, c2 * RPM ** 2], rtol=1e-15)
    assert cfg.moment_constant == p["thrust2torque"]
    # rotor dynamics w' = a (c - w) + b (c² - w²), recovered from the plant's τ, κ, w_ref
    tau = np.array([cfg.time_constant_up, cfg.time_constant_down])
    kap = np.array(cfg.speed_coupling)
    a = (1.0 - 2.0 * kap * cfg.reference_speed) / tau
    b = kap / tau
    r = p["rotor_dyn_coef"]
    assert_allclose(a, [r[0], r[2]], rtol=1e-13, atol=1e-13)
    assert_allclose(b, [r[1] * RPM, r[3] * RPM], rtol=1e-13)
    assert_allclose(cfg.linear_drag, -np.diag(p["drag_matrix"]), rtol=0, atol=0)
    assert cfg.rotor_inertia == p["prop_inertia"]
    assert_allclose(cfg.gravity, -p["gravity_vec"][2])
    # rotor-speed limits: drone-models' per-motor thrust limits
    assert_allclose(cfg.rotor_thrust([cfg.min_rot_velocity, cfg.max_rot_velocity]),
                    [p["thrust_min"], p["thrust_max"]], rtol=1e-13)
    # the mixing matrix: roll/pitch rows from the hub positions, yaw row from the spins
    mix = p["mixing_matrix"]
    r_dm = cfg.rotor_positions()[::-1]  # M1..M4
    assert_allclose(mix[0], np.sign(r_dm[:, 1]))       # roll moment +y f
    assert_allclose(mix[1], -np.sign(r_dm[:, 0]))      # pitch moment -x f
    assert_allclose(mix[2], -np.asarray(cfg.directions)[::-1])  # CCW (+1): reaction -z


@needs_dm
@pytest.mark.parametrize("name", CRAZYFLIES)
def test_hover_thrust_equals_weight_at_drone_models_hover_speed(name):
    p = _dm_params(name)
    k0, k1, k2 = p["rpm2thrust"]
    rpm = (-k1 + np.sqrt(k1 ** 2 + 4 * k2 * (p["mass"] * 9.81 / 4 - k0))) / (2 * k2)
    cfg = load_vehicle(name)
    assert_allclose(cfg.hover_rotor_speed() * RPM, rpm, rtol=1e-14)
    x = QuadrotorPlant(cfg).hover_state()
    _, _, vel_dot, ang_dot, rot_dot = _dm(name)(*_to_dm(x, x[L.QX_ROTOR]))
    assert_allclose(vel_dot, 0.0, atol=1e-13)  # drone-models' own: thrust = weight there
    assert_allclose(ang_dot, 0.0, atol=1e-10)
    assert_allclose(rot_dot, 0.0, atol=0)


@needs_dm
@pytest.mark.parametrize("name", CRAZYFLIES)
def test_accelerations_match_drone_models(name):
    """For 300 random states and rotor commands, the derivatives agree to 1e-12 relative (float64
    rounding in a different order of operations is ~1e-15; a missing or different term would
    show at 1e-3 or more).  The one difference, with rotor inertia J_r: drone-models' gyroscopic
    roll moment is ``-J_r ω_y Σ m_z Ω`` where ``(J_r Σ s_i w_i e3) × ω`` — the moment of the
    rotors' momentum, which does no work — has ``+J_r ω_y Σ m_z Ω`` (its pitch moment agrees), so
    ours exceeds it by exactly ``-2 ω_y h`` with ``h = J_r Σ s_i w_i``."""
    rng = np.random.default_rng(25)
    cfg = load_vehicle(name)
    plant = QuadrotorPlant(cfg)
    bare = QuadrotorPlant(dataclasses.replace(cfg, rotor_inertia=0.0))
    dm, dm_bare = _dm(name), _dm(name, prop_inertia=0.0)
    inertia = np.array(cfg.inertia)
    for _ in range(300):
        x = _random_state(cfg, rng)
        u = rng.uniform(cfg.min_rot_velocity, cfg.max_rot_velocity, 4)
        for ours, theirs in ((plant, dm), (bare, dm_bare)):
            d = ours.derivative(0.0, x, u)
            _, _, vel_dot, ang_dot, rot_dot = theirs(*_to_dm(x, u))
            assert_allclose(d[L.QX_POS], x[L.QX_VEL], rtol=0, atol=0)
            assert_allclose(d[L.QX_VEL], vel_dot, rtol=1e-12, atol=1e-12 * np.abs(vel_dot).max())
            assert_allclose(d[L.QX_ROTOR], rot_dot[::-1] / RPM, rtol=1e-12)
            h = ours.config.rotor_inertia * float(np.dot(cfg.directions, x[L.QX_ROTOR]))
            gyro = np.array([-2.0 * x[L.QX_OMEGA][1] * h, 0.0, 0.0]) / inertia
            assert_allclose(d[L.QX_OMEGA], ang_dot + gyro, rtol=1e-12,
                            atol=1e-12 * np.abs(ang_dot).max())


def _rotor_analytic(a, b, c, w0, t):
    """Solution of w' = a (c - w) + b (c² - w²) from w0 with constant c: e = c - w obeys
    e' = -α e + b e², α = a + 2 b c, so e(t) = α e0 / ((α - b e0) exp(α t) + b e0)."""
    e0 = c - w0
    al = a + 2 * b * c
    return c - al * e0 / ((al - b * e0) * np.exp(al * t) + b * e0)


@needs_dm
@pytest.mark.parametrize("name", CRAZYFLIES)
@pytest.mark.parametrize("step", [0.2, -0.35])
def test_rotor_step_responses_match_drone_models(name, step):
    """From hover, each rotor commanded +20 % or -35 % of the hover speed (inside its limits):
    our RK4 rotor speeds (1 kHz, the engine's default physics rate) follow the closed-form
    solution of drone-models' rotor equation (its coefficients, in RPM) within 1e-9 relative
    over 0.5 s (measured: 3.4e-12 cf2x_L250, 5.8e-11 cf21B_500: RK4's error at h α ≤ 0.03)."""
    r = _dm_params(name)["rotor_dyn_coef"]
    cfg = load_vehicle(name)
    x0 = QuadrotorPlant(cfg).hover_state()
    w0 = x0[L.QX_ROTOR][0]
    c = w0 * (1 + step)
    a, b = (r[0], r[1]) if step > 0 else (r[2], r[3])
    for t_end in (0.05, 0.2, 0.5):
        x = _fly_rk4(cfg, x0, np.full(4, c), 1e-3, t_end)
        want = _rotor_analytic(a, b, c * RPM, w0 * RPM, t_end) / RPM
        assert_allclose(x[L.QX_ROTOR], want, rtol=1e-9)
    assert abs(x[L.QX_ROTOR][0] - w0) > 0.5 * abs(c - w0)  # it has moved most of the way


def _dm_reference(name, x0, w_cmd, duration, **override):
    """drone-models' first_principles integrated by SciPy's DOP853 at rtol = atol = 1e-13,
    its attitude carried by q' = ½ q ⊗ (0, ω) from its ω (its own quat_dot is not used: the
    package warns against integrating it)."""
    from scipy.integrate import solve_ivp

    dm = _dm(name, **override)

    def f(_t, y):
        x = y.copy()
        x[L.QX_QUAT] /= np.linalg.norm(x[L.QX_QUAT])
        pos_dot, _, vel_dot, ang_dot, rot_dot = dm(*_to_dm(x, w_cmd))
        out = np.empty_like(y)
        out[L.QX_POS] = pos_dot
        out[L.QX_VEL] = vel_dot
        qw, qv, w = x[L.QX_QUAT][0], x[L.QX_QUAT][1:], x[L.QX_OMEGA]  # ½ q ⊗ (0, ω)
        out[L.QX_QUAT] = 0.5 * np.r_[-qv @ w, qw * w + np.cross(qv, w)]
        out[L.QX_OMEGA] = ang_dot
        out[L.QX_ROTOR] = rot_dot[::-1] / RPM
        return out

    sol = solve_ivp(f, (0.0, duration), x0, method="DOP853", rtol=1e-13, atol=1e-13)
    y = sol.y[:, -1]
    y[L.QX_QUAT] /= np.linalg.norm(y[L.QX_QUAT]) * np.sign(y[L.QX_QUAT][0])  # ours: w >= 0
    return y


@needs_dm
@pytest.mark.parametrize("name", CRAZYFLIES)
def test_open_loop_flight_matches_drone_models_to_integrator_precision(name):
    """From a tilted, spinning, moving state with constant unequal rotor commands, 0.5 s of our
    plant (RK4, quaternion renormalised each step) against drone-models' equations integrated
    to 1e-13: the difference is RK4's own truncation error — it shrinks 16-fold (fourth order)
    when the step is halved, which a difference in the equations would not do — and at the
    engine's 1 kHz it is below 1e-9 m in position and 1e-8 in the quaternion.  (Rotor inertia
    is 0 on both sides here: drone-models' gyroscopic roll moment differs in sign, see
    test_accelerations_match_drone_models.)"""
    rng = np.random.default_rng(7)
    cfg = dataclasses.replace(load_vehicle(name), rotor_inertia=0.0)
    x0 = QuadrotorPlant(cfg).hover_state((0.0, 0.0, 1.0))
    x0[L.QX_VEL] = (0.5, -0.3, 0.2)
    q = np.array([1.0, 0.15, -0.1, 0.3])
    x0[L.QX_QUAT] = q / np.linalg.norm(q)
    x0[L.QX_OMEGA] = (1.0, -0.5, 2.0)
    w_cmd = x0[L.QX_ROTOR] * rng.uniform(0.9, 1.15, 4)
    T = 0.5
    ref = _dm_reference(name, x0, w_cmd, T, prop_inertia=0.0)
    errs = []
    for h in (2e-3, 1e-3, 5e-4):
        x = _fly_rk4(cfg, x0, w_cmd, h, T)
        errs.append(np.abs(x - ref))
    assert np.linalg.norm(ref[L.QX_POS] - x0[L.QX_POS]) > 0.1  # it has flown somewhere
    # measured: 2.3e-11 m and 3.9e-10 (cf2x_L250), 3.4e-11 m and 5.5e-10 (cf21B_500)
    assert errs[1][L.QX_POS].max() < 1e-9 and errs[1][L.QX_QUAT].max() < 1e-8
    for coarse, fine in ((errs[0], errs[1]), (errs[1], errs[2])):
        ratio = np.max(coarse[:L.QX_ROTOR.start]) / np.max(fine[:L.QX_ROTOR.start])
        assert 12.0 < ratio < 20.0, ratio


def _edited(tmp_path, old, new):
    from importlib import resources

    text = (resources.files("blfquad.models") / "vehicles" / "cf2x_L250.toml").read_text()
    assert old in text
    path = tmp_path / "edited.toml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


def test_bad_identified_options_are_refused_with_the_field_named(tmp_path):
    from blfquad.config import ConfigError

    both = _edited(tmp_path, "speed_rate_up = [", "time_constant_up = 0.1\nspeed_rate_up = [")
    with pytest.raises(ConfigError, match="time_constant_up.*speed_rate_up.*both"):
        load_vehicle(both)
    neither = _edited(tmp_path, "speed_rate_down = [", "# speed_rate_down = [")
    with pytest.raises(ConfigError, match="time_constant_down.*speed_rate_down.*neither"):
        load_vehicle(neither)
    negative = _edited(tmp_path, "speed_rate_up = [7.355623702172756, 0.0]",
                       "speed_rate_up = [-1.0, 0.0]")
    with pytest.raises(ConfigError, match=r"speed_rate_up.*\[-1.0, 0.0\]"):
        load_vehicle(negative)
    # a thrust that falls with the speed at min_rot_velocity (k_1 < -2 k_f w_min) has no
    # well-defined rotor speed for a thrust: refused, with the numbers
    falling = _edited(tmp_path, "thrust_linear = -5.139618793500024e-06", "thrust_linear = -1e-4")
    with pytest.raises(ConfigError, match="edited.toml.*thrust.*rising from min_rot_velocity"):
        load_vehicle(falling)
    drag = _edited(tmp_path, "linear_drag = [0.01471782", "linear_drag = [-0.01471782")
    with pytest.raises(ConfigError, match="linear_drag"):
        load_vehicle(drag)


@needs_dm
@pytest.mark.parametrize("name", CRAZYFLIES)
def test_thrust_limits_read_through_the_polynomial(name):
    """What the CBF filter and the pre-flight check take as the collective-thrust range is four
    times drone-models' per-motor limits (k_f w_max² alone would overstate the L250's by 10 %)."""
    from blfquad.analysis.feasibility import RotorLimits
    from blfquad.controllers.cbf import thrust_limits

    p = _dm_params(name)
    cfg = load_vehicle(name)
    want = (4 * float(p["thrust_min"]), 4 * float(p["thrust_max"]))
    assert_allclose(thrust_limits(cfg), want, rtol=1e-13)
    assert_allclose(RotorLimits.of(cfg).max_thrust(), want[1], rtol=1e-13)
