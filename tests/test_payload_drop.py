"""Ballistic payload drops: closed-form landings, targets, release from a run, moving trays."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers.geometric import GeometricController
from blfquad.models.quadrotor import Payload, QuadrotorPlant
from blfquad.references.quadrotor import HoverReference
from blfquad.rotations import euler_to_quat_np
from blfquad.scenarios.payload_drop import (
    DropTarget,
    MovingDropTarget,
    ballistic_landing,
    ballistic_state,
    drop_outcome,
    landing_on_moving_surface,
    payload_release_state,
)
from blfquad.sim.simulate import Event, simulate

G = 9.81


def test_a_drop_at_rest_falls_for_the_free_fall_time():
    land = ballistic_landing((1.0, 2.0, 1.5), (0, 0, 0), 0.3, gravity=G, t0=10.0)
    tau = math.sqrt(2 * 1.2 / G)  # h = ½ g τ²
    assert land.flight_time == pytest.approx(tau, rel=1e-14)
    assert land.time == pytest.approx(10.0 + tau, rel=1e-14)
    assert_allclose(land.point, (1.0, 2.0, 0.3), atol=1e-15)
    assert_allclose(land.velocity, (0, 0, -G * tau), rtol=1e-14)


@pytest.mark.parametrize("vz", [1.5, -2.0])
def test_a_thrown_payload_lands_where_the_closed_form_says(vz):
    # z0 + v_z τ − ½ g τ² = z_s solved by the quadratic formula, later root
    p0, v0, zs = np.array([0.0, 0.0, 2.0]), np.array([1.2, -0.4, vz]), 0.5
    tau = (vz + math.sqrt(vz ** 2 + 2 * G * (p0[2] - zs))) / G
    land = ballistic_landing(p0, v0, zs, gravity=G)
    assert land.flight_time == pytest.approx(tau, rel=1e-13)
    assert_allclose(land.point, (1.2 * tau, -0.4 * tau, zs), rtol=1e-13)
    assert_allclose(land.velocity, (1.2, -0.4, vz - G * tau), rtol=1e-13)
    # energy: the vertical speed at touchdown is √(v_z² + 2 g h)
    assert -land.velocity[2] == pytest.approx(math.sqrt(vz ** 2 + 2 * G * 1.5), rel=1e-13)
    p, v = ballistic_state(p0, v0, tau, G)
    assert_allclose(p, land.point, atol=1e-12)


def test_a_release_below_the_surface_is_refused_with_the_numbers():
    with pytest.raises(ValueError, match="0.2 m below the landing surface"):
        ballistic_landing((0, 0, 0.3), (0, 0, 1.0), 0.5)


def test_drop_targets_measure_horizontal_miss_and_hit():
    disc = DropTarget("B1", (2.0, 1.0, 0.4), radius=0.15)
    assert disc.miss_distance((2.3, 1.4, 0.4)) == pytest.approx(0.5)  # 3-4-5
    assert_allclose(disc.miss_vector((2.3, 1.4, 0.4)), (0.3, 0.4), atol=1e-15)
    assert disc.hit((2.09, 0.89, 0.4)) and not disc.hit((2.12, 1.1, 0.4))  # 0.142, 0.156
    tray = DropTarget("tray", (0, 0, 0.3), half_size=(0.2, 0.1))
    assert tray.hit((0.19, -0.09, 0.3)) and not tray.hit((0.0, 0.11, 0.3))
    with pytest.raises(ValueError, match="exactly one of radius and half_size"):
        DropTarget("bad", (0, 0, 0), radius=0.1, half_size=(0.1, 0.1))
    with pytest.raises(ValueError, match="DropTarget.radius must be > 0 m, got -1"):
        DropTarget("bad", (0, 0, 0), radius=-1)


def test_release_state_includes_the_lever_arm_of_the_body_rate():
    # yaw 90°, spinning at 1 rad/s about body z, payload 0.1 m forward and 0.2 m below O:
    # R c_p = (0, 0.1, −0.2); ω × c_p = (0, 0.1, 0) in body axes, (−0.1, 0, 0) in the world
    x = np.zeros(L.QX_N)
    x[L.QX_POS] = (1.0, 2.0, 3.0)
    x[L.QX_VEL] = (0.5, 0.0, 0.0)
    x[L.QX_QUAT] = euler_to_quat_np(0.0, 0.0, math.pi / 2)
    x[L.QX_OMEGA] = (0.0, 0.0, 1.0)
    p, v = payload_release_state(x, (0.1, 0.0, -0.2))
    assert_allclose(p, (1.0, 2.1, 2.8), atol=1e-15)
    assert_allclose(v, (0.4, 0.0, 0.0), atol=1e-15)


def _fake_run(x, t=5.0, label="drop B1"):
    return SimpleNamespace(events=[(t, label)], event_states=np.array([x]))


def test_drop_outcome_from_a_run_state_against_the_closed_form():
    x = np.zeros(L.QX_N)
    x[L.QX_POS] = (0.0, 0.0, 2.0)
    x[L.QX_VEL] = (1.0, 0.0, 0.0)
    x[L.QX_QUAT] = (1.0, 0.0, 0.0, 0.0)
    box = Payload(0.4, com=(0.02, 0.0, -0.1), name="B1")
    target = DropTarget("B1", (0.8, 0.0, 0.0), radius=0.1)
    d = drop_outcome(_fake_run(x), box, target, gravity=G, com_above_base=0.05)
    # COM released at (0.02, 0, 1.9) with (1, 0, 0) m/s, lands when at 0.05 m: h = 1.85 m
    tau = math.sqrt(2 * 1.85 / G)
    assert d.release_time == 5.0 and d.landing.time == pytest.approx(5.0 + tau)
    assert_allclose(d.landing.point, (0.02 + tau, 0.0, 0.05), atol=1e-12)
    assert d.miss_distance == pytest.approx(abs(0.02 + tau - 0.8), abs=1e-12)
    assert d.hit is (abs(0.02 + tau - 0.8) <= 0.1)
    assert_allclose(d.relative_point, d.landing.point - (0.8, 0, 0), atol=1e-15)


def test_drop_outcome_names_the_events_when_it_cannot_tell():
    x = np.zeros(L.QX_N)
    x[L.QX_QUAT] = (1.0, 0.0, 0.0, 0.0)
    run = SimpleNamespace(events=[(1.0, "pick B1"), (2.0, "drop B1")],
                          event_states=np.array([x, x]))
    with pytest.raises(ValueError, match="'pick B1', 'drop B1'"):
        drop_outcome(run, (0, 0, 0), DropTarget("B1", (0, 0, -1), radius=0.1))
    ended = SimpleNamespace(events=[(9.0, "drop B1")], event_states=np.full((1, L.QX_N), np.nan))
    with pytest.raises(ValueError, match="ended before the release"):
        drop_outcome(ended, (0, 0, 0), DropTarget("B1", (0, 0, -1), radius=0.1))


def test_a_tray_moving_at_constant_velocity():
    # tray floor at 0.3 m moving at (0.5, 0.2, 0) m/s from (1, 0) at t = 0; payload released at
    # t0 = 2 s from (2.0, 0.5, 1.5) at rest: τ = √(2·1.2/g); tray centre then at
    # (1 + 0.5 (t0 + τ), 0.2 (t0 + τ)); the payload lands at (2.0, 0.5)
    def surface(t):
        return np.array([1.0 + 0.5 * t, 0.2 * t, 0.3]), np.array([0.5, 0.2, 0.0])

    tau = math.sqrt(2 * 1.2 / G)
    land, centre, cvel = landing_on_moving_surface((2.0, 0.5, 1.5), (0, 0, 0), surface, t0=2.0,
                                                   gravity=G)
    assert land.flight_time == pytest.approx(tau, abs=1e-10)  # bisection to 1e-12 s
    t = 2.0 + tau
    assert_allclose(centre, (1.0 + 0.5 * t, 0.2 * t, 0.3), atol=1e-10)
    rel = land.point - centre
    assert_allclose(rel[:2], (1.0 - 0.5 * t, 0.5 - 0.2 * t), atol=1e-10)
    assert_allclose(land.velocity - cvel, (-0.5, -0.2, -G * tau), atol=1e-9)


def test_a_rising_tray_is_met_earlier():
    # floor height 0.2 + 0.4 t (a lift): 1.5 + 0.5 τ − ½ g τ² = 0.2 + 0.4 (t0 + τ) with t0 = 0.5
    # → ½ g τ² − 0.1 τ − 1.1 = 0
    def surface(t):
        return np.array([0.0, 0.0, 0.2 + 0.4 * t]), np.array([0.0, 0.0, 0.4])

    tau = (0.1 + math.sqrt(0.01 + 2 * G * 1.1)) / G
    land, centre, _ = landing_on_moving_surface((0, 0, 1.5), (0.3, 0, 0.5), surface, t0=0.5,
                                                gravity=G)
    assert land.flight_time == pytest.approx(tau, abs=1e-10)
    assert land.point[2] == pytest.approx(centre[2], abs=1e-9)
    fixed = ballistic_landing((0, 0, 1.5), (0.3, 0, 0.5), 0.2 + 0.4 * 0.5, gravity=G)
    assert land.flight_time < fixed.flight_time


def test_a_moving_target_scores_relative_to_its_centre_at_landing():
    def surface(t):
        return np.array([0.3 * t, 0.0, 0.25]), np.array([0.3, 0.0, 0.0])

    tray = MovingDropTarget("tray", surface, half_size=(0.2, 0.15))
    x = np.zeros(L.QX_N)
    x[L.QX_POS] = (1.0, 0.05, 1.25)
    x[L.QX_VEL] = (0.3, 0.0, 0.0)  # flying along with the robot
    x[L.QX_QUAT] = (1.0, 0.0, 0.0, 0.0)
    d = drop_outcome(_fake_run(x, t=3.0), (0.0, 0.0, 0.0), tray, gravity=G)
    # the payload keeps the robot's speed: it lands where the tray centre is, offset by the
    # release offset (1.0 − 0.9, 0.05) = (0.1, 0.05), inside the ±(0.2, 0.15) tray
    assert_allclose(d.relative_point[:2], (0.1, 0.05), atol=1e-9)
    assert d.miss_distance == pytest.approx(math.hypot(0.1, 0.05), abs=1e-9)
    assert d.hit
    assert_allclose(d.relative_velocity[:2], (0.0, 0.0), atol=1e-12)


def test_drop_outcome_of_a_simulated_release(pelican):
    # hover at 1.5 m with a 0.4 kg box 0.15 m under O, released at t = 0.3 s; the controller
    # knows the load, so the vehicle is near rest at the release and the box drops from ≈ 1.35 m
    box = Payload(0.4, com=(0.0, 0.0, -0.15), name="B1")
    plant = QuadrotorPlant(pelican.config.with_payload(box))
    x0 = plant.hover_state((0, 0, 1.5))
    res = simulate(plant, GeometricController(nominal=plant.config),
                   HoverReference((0, 0, 1.5)), x0, 0.5,
                   events=[Event(0.3, lambda c: c.without_payload("B1"), "drop B1")])
    d = drop_outcome(res, box, DropTarget("B1", (0.0, 0.0, 0.0), radius=0.05), event="drop B1")
    p0, v0 = payload_release_state(res.event_states[0], box.com)
    assert d.release_time == 0.3
    assert_allclose(d.release_position, p0)
    assert_allclose(d.release_velocity, v0)
    closed = ballistic_landing(p0, v0, 0.0, gravity=plant.config.gravity, t0=0.3)
    assert d.landing.time == pytest.approx(closed.time, rel=1e-14)
    assert_allclose(d.landing.point, closed.point, atol=1e-12)
    # near rest at release: free fall from the COM height, and no drift
    assert p0[2] == pytest.approx(1.35, abs=1e-3)
    assert d.landing.flight_time == pytest.approx(math.sqrt(2 * 1.35 / G), rel=1e-3)
    assert d.miss_distance < 1e-3 and d.hit
