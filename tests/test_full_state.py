"""Chapter 4: the full-state BLF, motion capture with latency, the robot-tracking reference."""

import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.controllers.robust import FullStateBLFController, RobustGains
from blfquad.models.quadrotor import QuadrotorPlant, load_vehicle
from blfquad.references.quadrotor import HoverReference
from blfquad.references.tracking import MocapTrackedReference, RobotCircle
from blfquad.rotations import euler_to_quat_np
from blfquad.sensors.state import MotionCaptureSensor
from blfquad.sim.result import OutcomeKind
from blfquad.sim.simulate import simulate

CH4 = RobustGains.chapter4()
# "Exact model": the law's model has instantaneous torques and no aerodynamics, so the plant
# gets near-instant motors (1 ms) and no rotor drag; with the x450's 12.5/25 ms motor lag the
# stiff barrier terms can destabilise the attitude loop (see the tray study).
_CFG = dataclasses.replace(load_vehicle("x450"), rotor_drag_coefficient=0.0,
                           rolling_moment_coefficient=0.0, time_constant_up=1e-3,
                           time_constant_down=1e-3)
PLANT = QuadrotorPlant(_CFG)
EXACT = RobustGains(**{**CH4.__dict__, **dict(mass=_CFG.total_mass(), inertia=_CFG.inertia,
                                             E_p=0.0, E_q=0.0, disturbance_p=0.0,
                                             disturbance_q=0.0)})


@settings(max_examples=15, deadline=None, derandomize=True)
@given(p=st.tuples(*[st.floats(-0.5, 0.5)] * 3), v=st.tuples(*[st.floats(-0.3, 0.3)] * 3),
       q=st.tuples(*[st.floats(-0.05, 0.05)] * 3), w=st.tuples(*[st.floats(-0.1, 0.1)] * 3))
def test_full_state_blf_keeps_all_twelve_errors_inside_with_the_exact_model(p, v, q, w):
    """Random starts (fractions of the bounds); those the law accepts stay inside all twelve
    barriered errors — z_p, z_q (k) and z_2p, z_2q (k_2 = k̇ + Λ1 k) — on the plant with the
    controller's nominal values equal to the true ones and no disturbance."""
    ctrl = FullStateBLFController(EXACT)
    x0 = PLANT.hover_state((0.0, 0.0, 1.2))
    x0[L.QX_POS] += np.array(p) * np.asarray(CH4.position_bound)
    x0[L.QX_VEL] = np.array(v) * np.asarray(CH4.velocity_bound)
    x0[L.QX_QUAT] = euler_to_quat_np(*q)
    x0[L.QX_OMEGA] = w
    res = simulate(PLANT, ctrl, HoverReference((0, 0, 1.2)), x0, 3.0, physics_rate=2400,
                   record_rate=100)
    assume(res.outcome.kind is not OutcomeKind.INFEASIBLE_START)
    assert res.outcome.ok, res.outcome
    assert np.all(res.peak_ratio < 1.0)


def test_a_start_outside_the_twelve_bounds_is_refused_naming_the_state():
    x0 = PLANT.hover_state((0.0, 0.0, 1.2))
    x0[L.QX_VEL] = (0.0, 0.0, 4.0)  # z_2z = 4 m/s > k_2z = 0.7 + 0.5 * 0.2 = 0.8 m/s
    res = simulate(PLANT, FullStateBLFController(EXACT), HoverReference((0, 0, 1.2)), x0, 1.0,
                   physics_rate=1200)
    assert res.outcome.kind is OutcomeKind.INFEASIBLE_START
    assert "z2_z" in res.outcome.message and "0.8" in res.outcome.message


@settings(max_examples=200, deadline=None, derandomize=True)
@given(z=st.floats(-0.9999, 0.9999), zd=st.floats(-0.9999, 0.9999),
       k=st.floats(0.01, 2.0), kd=st.floats(0.01, 2.0), lam=st.floats(0.01, 30.0))
def test_z2_bound_follows_from_the_position_and_velocity_bounds(z, zd, k, kd, lam):
    """|z| < k and |ż| < k̇ imply |z_2| = |ż + Λ1 z| < k_2 = k̇ + Λ1 k (thesis eq. 'new');
    the converse does not hold: |z_2| < k_2 allows |ż| up to k̇ + 2 Λ1 k."""
    z2 = zd * kd + lam * z * k
    assert abs(z2) < kd + lam * k
    # a counterexample to the converse: z = −k/2·sign, ż beyond k̇ but z_2 inside k_2
    zdot = kd + 0.5 * lam * k
    assert abs(zdot + lam * (-0.5 * k)) < kd + lam * k and zdot > kd


def test_the_controller_sees_stale_motion_capture_samples():
    """60 Hz capture, one sample of latency, read at 240 Hz: in free fall the position the
    controller sees is the true one captured one capture period earlier and held for 4 reads."""
    sensor = MotionCaptureSensor(rate=60, latency_samples=1, std_position=0.0, std_attitude=0.0,
                                 std_gyro=0.0, call_rate=240)
    plant = QuadrotorPlant(_CFG)
    x0 = plant.hover_state((0.0, 0.0, 2.0))
    res = simulate(plant, ConstantWrench(), HoverReference((0, 0, 0)), x0, 0.5,
                   physics_rate=1200, control_rate=240, sensor=sensor, record_rate="full")
    k = np.arange(res.n)  # physics steps (record every step)
    capture = (k // 20) * 20  # last capture step (1200 / 60 = 20)
    seen = np.maximum(capture - 20, 0)  # delivered one capture later
    assert_allclose(res.e[:, 2], res.x[seen, 2], atol=1e-12)
    assert sensor.latency == pytest.approx(1 / 60)


def test_mocap_velocity_estimate_lags_and_converges():
    """Finite-difference velocity through the low-pass: exact for constant velocity after the
    filter's transient, and zero at the start (the estimator assumes rest)."""
    sensor = MotionCaptureSensor(rate=60, latency_samples=0, std_position=0.0,
                                 std_attitude=0.0, std_gyro=0.0)
    plant = QuadrotorPlant(dataclasses.replace(_CFG, gravity=0.0))
    x0 = plant.hover_state((0.0, 0.0, 1.0))
    x0[L.QX_ROTOR] = 0.0
    x0[L.QX_VEL] = (0.5, 0.0, 0.0)  # coasting at 0.5 m/s in zero gravity
    y = np.empty(L.QY_N)
    sp = sensor.params()
    noise = np.zeros(sensor.n_noise)
    from blfquad.sensors.state import _mocap_sense

    for i in range(40):
        x = x0.copy()
        x[0] += 0.5 * i / 60
        _mocap_sense(i / 60, x, sp, noise, y)
        if i == 0:
            assert y[3] == 0.0
    assert_allclose(y[3], 0.5, rtol=1e-6)


def test_robot_tracking_reference_is_the_sampled_robot_with_estimated_derivatives():
    robot = RobotCircle(radius=1.0, period=35.0, rounds=2.0, start=2.0, ramp=3.0)
    ref = MocapTrackedReference(robot, altitude=1.2, duration=80.0, rate=60, latency_samples=1,
                                std_position=0.0, window=9, seed=0)
    t = 20.0
    r = ref.evaluate(t)
    k_delivered = int(np.floor(t * 60)) - 1
    t_k = k_delivered / 60
    # a quadratic least-squares fit over 9 samples (0.13 s) of a circle at 0.18 rad/s: the cubic
    # term it cannot represent is R ω³ τ³ / 6 ≈ 2e-6 m
    assert_allclose(r[:2], robot.position(t_k), atol=1e-5)
    assert_allclose(r[3:5], robot.velocity(t_k), atol=2e-4)  # LS slope of a circle at 0.18 m/s
    assert r[2] == 1.2
    # two full rounds end where they started, at rest
    assert_allclose(robot.position(robot.end + 1.0), robot.position(0.0), atol=1e-9)
    assert_allclose(robot.velocity(robot.end + 1.0), 0.0, atol=1e-6)


def test_a_tray_start_with_a_velocity_error_beyond_its_bound_is_refused():
    from blfquad.config import ConfigError
    from blfquad.studies import load_mission as load_tray

    mission = load_tray("tray")
    x0 = mission.x0()
    x0[L.QX_VEL] = (0.0, 0.0, 0.75)  # k̇_z = 0.7 m/s
    mission.x0 = lambda: x0
    with pytest.raises(ConfigError, match=r"initial vz error \+0.75 is outside its bound ±0.7"):
        mission.check_start()


def test_nominal_full_state_blf_keeps_all_twelve_errors_inside_with_the_exact_model():
    """Issue #18: the chapter-4 law without Δν (ρ = 0), exact model and near-instant motors, on
    a smooth circle (the robot-tracking radius and speed) from a start at rest on it."""
    from blfquad.controllers.robust import FullStateBLFNominalController
    from blfquad.references.quadrotor import CircleReference

    ref = CircleReference(center=(0, 0, 1.2), radius=1.0, angular_rate=2 * np.pi / 35)
    r0 = ref.evaluate(0.0)
    x0 = PLANT.hover_state(r0[:3])
    x0[L.QX_VEL] = r0[3:6]
    ctrl = FullStateBLFNominalController(EXACT)
    res = simulate(PLANT, ctrl, ref, x0, 20.0, physics_rate=2400, record_rate=100)
    assert res.outcome.ok, res.outcome
    assert np.all(res.peak_ratio < 1.0)
    assert ctrl.name == "fsblf-nominal" and ctrl.n_error == 12
