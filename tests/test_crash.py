"""Impossible flights end: ground crashes, leaving the world's box, the speed and rate envelope.

Most runs here are free falls with the rotors stopped (zero thrust, zero minimum rotor speed), so
the only force is gravity and the crash times are analytic; RK4 integrates a constant
acceleration exactly, so a crash must be reported at the first physics step past that time.
"""

import math

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.controllers.geometric import GeometricController
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.references.quadrotor import CircleReference, HoverReference
from blfquad.scenarios.world import Footprint, Ground, Pipe, World
from blfquad.sim.result import OutcomeKind
from blfquad.sim.simulate import Event, Limits, simulate

DT = 1e-3  # the default physics step, s


def _dropped(plant, z0):
    """A level vehicle at rest at height ``z0`` with its rotors stopped."""
    x0 = plant.hover_state((0.0, 0.0, z0))
    x0[L.QX_ROTOR] = 0.0
    return x0


def _fall(plant, z0, duration, **kw):
    return simulate(plant, ConstantWrench(), HoverReference((0, 0, z0)), _dropped(plant, z0),
                    duration, **{"record_rate": "full", **kw})


def test_a_free_fall_onto_the_ground_crashes_at_the_analytic_time(pelican):
    g = pelican.config.gravity
    assert pelican.config.min_rot_velocity == 0.0  # stopped rotors stay stopped: no thrust
    ground_z, z0 = 0.5, 2.0
    bottom = Footprint.of(pelican).bottom  # the footprint's lowest point below O when level
    t_hit = math.sqrt(2.0 * (z0 + bottom - ground_z) / g)  # the footprint reaches the ground
    res = _fall(pelican, z0, 2.0, world=World((Ground(ground_z),)))
    oc = res.outcome
    assert oc.kind is OutcomeKind.CRASHED and oc.cause == "ground"
    assert t_hit < oc.time <= t_hit + DT  # the first physics step inside the ground
    # where and how fast, as fields and in the message
    z_hit = z0 - 0.5 * g * oc.time**2
    np.testing.assert_allclose(oc.position, (0.0, 0.0, z_hit), atol=1e-9)
    assert oc.position[2] + bottom < ground_z
    assert oc.speed == pytest.approx(g * oc.time, rel=1e-9)
    assert f"t = {oc.time:.3f} s" in oc.message and "ground" in oc.message
    assert f"{z_hit:.2f}) m" in oc.message and f"{oc.speed:.3g} m/s" in oc.message
    # recording stops at the crash: nothing after it, nothing below the ground
    assert res.n == round(oc.time / DT) and res.t[-1] < oc.time  # samples 0 .. crash step - 1
    assert np.all(res.x[:, 2] + bottom >= ground_z)
    assert res.clearance["ground"] < 0.0


def test_a_ground_that_does_not_end_flights_is_recorded_and_flown_through(pelican):
    res = _fall(pelican, 2.0, 1.0, world=World((Ground(0.5, ends_flight=False),)))
    assert res.outcome.kind is OutcomeKind.COLLIDED and res.outcome.cause == "ground"
    assert res.t[-1] == pytest.approx(1.0)
    assert res.x[-1, 2] < 0.5  # fell through: the old policy, now asked for


def test_a_start_inside_the_ground_is_a_crash_at_the_start(pelican):
    res = _fall(pelican, 0.05, 1.0, world=World((Ground(),)))  # footprint 5 cm below ground
    assert res.outcome.kind is OutcomeKind.CRASHED and res.outcome.time == 0.0
    assert res.n == 0


def test_resting_on_the_ground_is_a_contact_not_a_crash(pelican):
    # the footprint's bottom exactly on the ground, the controller lifting off to 1 m
    z0 = -Footprint.of(pelican).bottom
    res = simulate(pelican, GeometricController(), HoverReference((0, 0, 1.0)),
                   pelican.hover_state((0, 0, z0)), 2.0, world=World((Ground(),)))
    assert res.outcome.kind is OutcomeKind.COLLIDED and res.outcome.time == 0.0
    assert res.t[-1] == pytest.approx(2.0) and res.x[-1, 2] > 0.5


def test_brushing_a_pipe_is_recorded_and_the_flight_goes_on(pelican):
    # a 1 m circle at 0.8 rad/s; a thin vertical pipe whose outside (radius 0.15 m) is
    # 0.45 m from the circle's point (0, 1, 1): the 0.338 m footprint overlaps it by ~4 cm
    pipe = Pipe("pipe", (0.0, 1.45, 0.0), (0, 0, 1), 2.0, 0.2, wall_thickness=0.05)
    world = World((Ground(), pipe))
    ref = CircleReference((0, 0, 1), 1.0, 0.8, phase=0.0)
    res = simulate(pelican, GeometricController(), ref, pelican.hover_state((1, 0, 1)), 4.0,
                   world=world)
    oc = res.outcome
    assert oc.kind is OutcomeKind.COLLIDED and oc.cause == "pipe", oc
    assert 1.0 < oc.time < math.pi / 2 / 0.8  # touched before passing the closest point
    assert res.t[-1] == pytest.approx(4.0)  # and flew on to the end
    assert np.linalg.norm(np.subtract(oc.position, (0, 1, 1))) < 0.3
    assert oc.speed == pytest.approx(0.8, abs=0.1)
    assert res.clearance["pipe"] < 0.0 < res.clearance["ground"]


def test_leaving_the_world_box_ends_the_flight(pelican):
    g = pelican.config.gravity
    z0, z_min = 2.0, 1.0  # the box's floor is 0.9 m above the ground contact
    world = World((Ground(),), bounds=((-5, -5, z_min), (5, 5, 10)))
    res = _fall(pelican, z0, 2.0, world=world)
    oc = res.outcome
    t_out = math.sqrt(2.0 * (z0 - z_min) / g)  # O crosses the floor of the box
    assert oc.kind is OutcomeKind.CRASHED and oc.cause == "bounds"
    assert t_out < oc.time <= t_out + DT
    assert oc.position[2] < z_min <= res.x[-1, 2]
    assert "z in [1, 10]" in oc.message
    assert res.clearance["ground"] > 0.0  # it never reached the ground


@pytest.mark.parametrize("bounds", [((0, 0, 0), (1, 1)), ((0, 0, 0), (1, -1, 1)),
                                    ((0, 0, 0), (1, 1, np.inf))])
def test_malformed_world_bounds_are_refused(bounds):
    with pytest.raises(ValueError, match="World.bounds"):
        World((Ground(),), bounds=bounds)


def test_a_vehicle_spun_up_beyond_the_rate_limit_crashes(pelican):
    # a constant yaw torque about the principal axis z: ω_z = τ t / J_zz exactly
    tau = 0.2
    j_zz = pelican.params()[L.QP_INERTIA][8]
    spin = Event(0.0, lambda c: c.with_external(torque=(0.0, 0.0, tau)), "spin", kind="push")
    res = _fall(pelican, 100.0, 5.0, events=[spin])
    oc = res.outcome
    t_lim = Limits().body_rate * j_zz / tau
    assert oc.kind is OutcomeKind.CRASHED and oc.cause == "body rate"
    assert t_lim < oc.time <= t_lim + DT
    assert "rad/s" in oc.message and "°/s" in oc.message
    assert np.all(np.linalg.norm(res.x[:, L.QX_OMEGA], axis=1) <= Limits().body_rate)


def test_the_envelope_ends_a_flight_that_touches_the_world_as_one_that_does_not(pelican):
    # the spin above inside a ground that does not end flights: the world reports a contact at
    # every step, so the engine books the envelope's crash through the world's contact hook
    # (sim.engine.book_contact) instead of on its own; both must end the run alike
    spin = Event(0.0, lambda c: c.with_external(torque=(0.0, 0.0, 0.2)), "spin", kind="push")
    alone = _fall(pelican, 100.0, 5.0, events=[spin])
    touching = _fall(pelican, 100.0, 5.0, events=[spin],
                     world=World((Ground(200.0, ends_flight=False),)))
    assert touching.outcome.kind is OutcomeKind.CRASHED
    assert touching.outcome.cause == alone.outcome.cause == "body rate"
    assert touching.outcome.time == alone.outcome.time
    assert touching.clearance["ground"] < 0.0
    np.testing.assert_array_equal(touching.x, alone.x)


def test_only_a_run_without_a_world_skips_the_contact_booking():
    # no_world never reports anything, so its runs may pass the hook that books nothing (and
    # a first flight does not compile the booking); every other world gets the booking
    from blfquad.sim import engine as E

    assert E.contact_hook(E.no_world) is E.no_contact
    assert E.contact_hook(World((Ground(),)).fn) is E.book_contact
    assert E.WorldArgs._field_defaults["contact"] is E.book_contact


def test_the_speed_limit_has_a_default_and_can_be_changed(pelican):
    g = pelican.config.gravity
    res = _fall(pelican, 0.0, 6.0)  # no world: nothing to hit, falls until too fast
    assert res.outcome.kind is OutcomeKind.CRASHED and res.outcome.cause == "speed"
    assert 50.0 / g < res.outcome.time <= 50.0 / g + DT
    assert res.outcome.speed == pytest.approx(g * res.outcome.time)
    slow = _fall(pelican, 0.0, 6.0, limits=dict(speed=10.0))
    assert 10.0 / g < slow.outcome.time <= 10.0 / g + DT
    free = _fall(pelican, 0.0, 6.0, limits=Limits.unlimited())
    assert free.outcome.kind is OutcomeKind.COMPLETED and free.t[-1] == pytest.approx(6.0)
    with pytest.raises(ValueError, match="Limits.speed"):
        Limits(speed=-1.0)
    with pytest.raises(TypeError, match="unknown limits"):
        _fall(pelican, 0.0, 1.0, limits=dict(velocity=3.0))
