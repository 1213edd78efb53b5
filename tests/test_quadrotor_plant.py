"""Physics facts of the quadrotor plant, the integrator and the rotor allocation."""

import dataclasses

import numpy as np
import pytest
from numba import njit
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.models.quadrotor import Payload, QuadrotorPlant
from blfquad.models.rotors import RotorAllocator
from blfquad.references.quadrotor import HoverReference
from blfquad.rotations import quat_to_rot_np
from blfquad.sim.engine import rk4_step
from blfquad.sim.simulate import Event, simulate


def test_hover_is_an_equilibrium(pelican):
    x = pelican.hover_state(position=(1.0, -2.0, 3.0), yaw=0.7)
    assert_allclose(pelican.derivative(0.0, x, x[L.QX_ROTOR]), 0.0, atol=1e-12)
    # and in closed loop through the allocator: a hover thrust command holds the vehicle still
    hover = ConstantWrench([pelican.config.total_mass() * pelican.config.gravity, 0, 0, 0])
    res = simulate(pelican, hover, HoverReference((1.0, -2.0, 3.0)), x, 2.0)
    assert res.outcome.ok
    assert_allclose(res.x[-1], x, atol=1e-9)


def test_allocation_round_trip_and_clipping(pelican, rng):
    alloc = RotorAllocator(pelican.config)
    hover_w = pelican.config.hover_rotor_speed()
    for _ in range(20):
        w = rng.uniform(0.5, 1.3, 4) * hover_w  # inside (0, w_max)
        wrench = alloc.wrench(w)
        w_back, clipped = alloc.rotor_speeds(wrench)
        assert not clipped
        assert_allclose(w_back, w, rtol=1e-12)
    # a thrust beyond four rotors at w_max is clipped and reported
    w_back, clipped = alloc.rotor_speeds([1e3, 0, 0, 0])
    assert clipped
    assert_allclose(w_back, pelican.config.max_rot_velocity)


def test_plus_layout_moments_have_the_right_signs(pelican):
    alloc = RotorAllocator(pelican.config)
    w = np.full(4, 500.0)
    base = alloc.wrench(w)
    front, left, back = 0, 1, 2  # rotor order of the plus layout (right = 3)
    w_left = w.copy()
    w_left[left] += 10
    w_front = w.copy()
    w_front[front] += 10
    w_cw = w.copy()
    w_cw[[front, back]] += 10  # front/back spin clockwise
    assert alloc.wrench(w_left)[1] - base[1] > 0  # left rotor faster: roll right-side down (+x)
    assert alloc.wrench(w_front)[2] - base[2] < 0  # front faster: nose up (−y moment)
    assert alloc.wrench(w_cw)[3] - base[3] > 0  # CW rotors faster: reaction yaws body CCW


def _torque_free(pelican, payload=None):
    cfg = dataclasses.replace(pelican.config, gravity=0.0, inertia=(0.01, 0.015, 0.02))
    if payload is not None:
        cfg = cfg.with_payload(payload)
    plant = QuadrotorPlant(cfg)
    x0 = plant.hover_state()
    x0[L.QX_ROTOR] = 0.0
    x0[L.QX_OMEGA] = (2.0, -3.0, 5.0)
    x0[L.QX_VEL] = (0.3, 0.0, -0.1)
    return plant, x0


@pytest.mark.parametrize("payload", [None, Payload(0.3, com=(0.04, -0.02, -0.08),
                                                   inertia=(1e-3, 2e-3, 1e-3))])
def test_torque_free_rotation_conserves_momentum_and_energy(pelican, payload):
    plant, x0 = _torque_free(pelican, payload)
    res = simulate(plant, ConstantWrench(), HoverReference(), x0, 5.0, record_rate=10)
    assert res.outcome.ok
    cfg = plant.config
    inertia, c = cfg.inertia_about_com(), cfg.com()
    R = quat_to_rot_np(res.x[:, L.QX_QUAT])
    w = res.x[:, L.QX_OMEGA]
    h_world = np.einsum("nij,jk,nk->ni", R, inertia, w)
    energy = 0.5 * np.einsum("ni,ij,nj->n", w, inertia, w)
    assert_allclose(h_world, np.broadcast_to(h_world[0], h_world.shape), rtol=0,
                    atol=1e-9 * np.linalg.norm(h_world[0]))
    assert_allclose(energy, np.full_like(energy, energy[0]), rtol=1e-9)
    # the COM moves in a straight line at constant speed even though O wobbles around it
    p_com = res.x[:, L.QX_POS] + np.einsum("nij,j->ni", R, c)
    v_com = x0[L.QX_VEL] + R[0] @ np.cross(x0[L.QX_OMEGA], c)
    assert_allclose(p_com, p_com[0] + np.outer(res.t, v_com), atol=1e-9)


@njit(cache=True)
def _oscillator(t, x, u, pp, out):
    out[0] = x[1]
    out[1] = -pp[0] * x[0]


def test_rk4_is_fourth_order():
    errors = []
    for h in (0.1, 0.05, 0.025):
        x = np.array([1.0, 0.0])
        bufs = [np.empty(2) for _ in range(5)]
        n = int(round(2.0 / h))
        for k in range(n):
            rk4_step(_oscillator, k * h, h, x, np.zeros(1), np.array([4.0]), *bufs)
        errors.append(abs(x[0] - np.cos(2.0 * 2.0)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert_allclose(orders, 4.0, atol=0.15)


def test_rk4_order_on_the_rigid_body(pelican):
    plant, x0 = _torque_free(pelican, Payload(0.3, com=(0.04, -0.02, -0.08)))
    def final(rate):
        return simulate(plant, ConstantWrench(), HoverReference(), x0, 1.0,
                        physics_rate=rate, record_rate=10).x[-1]
    ref = final(8000)
    err = [np.linalg.norm(final(r) - ref) for r in (100, 200, 400)]
    orders = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert np.all(orders > 3.7), orders


def test_payload_event_takes_effect_at_its_exact_time(pelican):
    """Attach at a time between physics steps: the fall after it is z0 − ½ a (t − te)²."""
    cfg = pelican.config
    x0 = pelican.hover_state((0, 0, 1.0))
    hover = ConstantWrench([cfg.total_mass() * cfg.gravity, 0, 0, 0])
    box = Payload(0.4)  # at O: no torque, pure vertical motion
    te = 0.5004
    res = simulate(pelican, hover, HoverReference(), x0, 1.0,
                   events=[Event(te, lambda c: c.with_payload(box), "pick B1")])
    a = cfg.gravity * box.mass / (cfg.total_mass() + box.mass)
    expected = 1.0 - 0.5 * a * np.clip(res.t - te, 0, None) ** 2
    assert_allclose(res.x[:, 2], expected, atol=1e-12)


def test_com_offset_creates_a_gravity_torque(pelican):
    cx = 0.02
    cfg = pelican.config.with_payload(Payload(0.4, com=(cx, 0.0, 0.0)))
    plant = QuadrotorPlant(cfg)
    x = plant.hover_state()
    thrust = cfg.total_mass() * cfg.gravity
    c = cfg.com()
    dx = plant.derivative(0.0, x, x[L.QX_ROTOR])
    # moment of the thrust about the shifted COM: −c × T e3 = (0, c_x T, 0): nose pitches down
    wdot = np.linalg.solve(cfg.inertia_about_com(), np.array([0.0, c[0] * thrust, 0.0]))
    assert_allclose(dx[L.QX_OMEGA], wdot, rtol=1e-12)
    assert wdot[1] > 0


def test_wind_acts_through_rotor_drag(pelican):
    cfg = pelican.config.with_wind((3.0, -1.0, 0.0))
    plant = QuadrotorPlant(cfg)
    x = plant.hover_state()
    dx = plant.derivative(0.0, x, x[L.QX_ROTOR])
    w = cfg.hover_rotor_speed()
    expected = 4 * w * cfg.rotor_drag_coefficient * np.array([3.0, -1.0]) / cfg.total_mass()
    assert_allclose(dx[3:5], expected, rtol=1e-12)
    assert abs(dx[5]) < 1e-12


def test_motor_lag_uses_separate_up_and_down_time_constants(pelican):
    cfg = pelican.config
    x = pelican.hover_state()
    w0 = x[L.QX_ROTOR][0]
    up = pelican.derivative(0.0, x, np.full(4, w0 + 10.0))[L.QX_ROTOR]
    down = pelican.derivative(0.0, x, np.full(4, w0 - 10.0))[L.QX_ROTOR]
    assert_allclose(up, 10.0 / cfg.time_constant_up)
    assert_allclose(down, -10.0 / cfg.time_constant_down)
    # commands beyond the speed limit are clipped by the motor
    over = pelican.derivative(0.0, x, np.full(4, 5000.0))[L.QX_ROTOR]
    assert_allclose(over, (cfg.max_rot_velocity - w0) / cfg.time_constant_up)
