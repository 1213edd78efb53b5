"""A run's set-up made cheaper without changing a result (#14).

Sensor noise drawn in two parts: the same rows as one draw, the same flights.

:func:`blfquad.sim.simulate` draws only the first ``FIRST_NOISE_SAMPLES`` samples of a run's
noise; a run that outlives them is flown again with the whole noise.  These tests check that
this never changes a result: against the one-draw path (the first part made longer than the
run), for runs that end inside the first part, outlive it, or carry no noise at all.

The packed world vector kept per (world object, footprint): the same vector as a fresh packing,
a copy for each caller.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from blfquad.controllers.geometric import GeometricController
from blfquad.controllers.robust import RSBController
from blfquad.estimation.onboard import OnboardEstimator
from blfquad.references.quadrotor import CircleReference
from blfquad.scenarios.world import Footprint, Ground, Pipe, Ring, World
from blfquad.sensors.state import (
    MotionCaptureSensor,
    QuadrotorSensor,
    Sensor,
    draw_scaled_normal,
)
from blfquad.sim import simulate as S
from blfquad.sim.result import OutcomeKind


@settings(max_examples=30, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**63), a=st.integers(0, 300), b=st.integers(0, 300),
       std=st.lists(st.sampled_from([0.0, 1e-3, 0.02, 1.0]), min_size=1, max_size=12))
def test_two_draws_give_the_rows_of_one(seed, a, b, std):
    one = draw_scaled_normal(np.random.default_rng(seed), a + b, np.array(std))
    rng = np.random.default_rng(seed)
    two = np.concatenate([draw_scaled_normal(rng, a, np.array(std)),
                          draw_scaled_normal(rng, b, np.array(std))])
    assert one.tobytes() == two.tobytes()  # bit for bit, signed zeros included
    # the in-place scaling gives the products of the obvious formula
    if any(std):
        ref = np.random.default_rng(seed).standard_normal((a + b, len(std))) * np.array(std)
        assert one.tobytes() == ref.tobytes()
    else:
        assert one.shape == (0, len(std))


def test_only_draws_that_can_be_continued_are_marked():
    assert QuadrotorSensor.draw_noise.prefix_consistent
    assert MotionCaptureSensor.draw_noise.prefix_consistent
    # several draws one after another (the onboard estimator) or a base sensor: one draw only
    assert not getattr(OnboardEstimator.draw_noise, "prefix_consistent", False)
    assert not getattr(Sensor.draw_noise, "prefix_consistent", False)


def _run(pelican, law, duration, sensor, seed=7):
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    r0 = ref.evaluate(0.0)
    x0 = pelican.hover_state(r0[:3] + np.array([0.02, -0.01, 0.01]))
    x0[3:6] = r0[3:6]
    cfg = pelican.config
    ctrl = (RSBController(mass=cfg.total_mass(), inertia=cfg.inertia, E_p=0.1, E_q=0.1)
            if law == "rsb" else GeometricController(nominal=cfg))
    return dict(plant=pelican, controller=ctrl, reference=ref, x0=x0, duration=duration,
                control_rate=500, record_rate=100, sensor=sensor, seed=seed)


def _same(a, b):
    for f in ("t", "x", "r", "u", "e", "peak_ratio", "time_outside", "controller_memory"):
        assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.outcome == b.outcome
    assert a.clearance == b.clearance


@pytest.mark.parametrize("first", [1, 5, 100])
@pytest.mark.parametrize("sensor", [
    QuadrotorSensor(std_position=0.004, std_velocity=0.01, std_attitude=2e-3, std_rate=0.02),
    MotionCaptureSensor(rate=100, call_rate=500, std_position=1e-3),
], ids=["quadrotor", "mocap"])
def test_a_flight_is_the_same_with_its_noise_drawn_in_two_parts(pelican, monkeypatch, first,
                                                                 sensor):
    kw = _run(pelican, "geometric", 0.6, sensor)  # 301 sensor calls: outlives every first part
    monkeypatch.setattr(S, "FIRST_NOISE_SAMPLES", 10**9)  # one draw of everything
    whole = S.simulate(**kw)
    monkeypatch.setattr(S, "FIRST_NOISE_SAMPLES", first)
    parts = S.simulate(**kw)
    assert whole.outcome.kind is OutcomeKind.COMPLETED
    _same(whole, parts)
    # the noise mattered: a noiseless flight differs
    quiet = S.simulate(**{**kw, "sensor": QuadrotorSensor()})
    assert not np.array_equal(quiet.x, whole.x)


def test_a_run_ending_inside_the_first_part_is_not_flown_again(pelican, monkeypatch):
    # an RSB whose position bound (E_p = 0.1 m) the start already nearly fills, with noisy
    # sensing: it leaves its bound early; the first part covers the whole run
    sensor = QuadrotorSensor(std_position=0.03)
    kw = _run(pelican, "rsb", 2.0, sensor)
    kw["x0"] = kw["x0"] + np.r_[0.08, 0.0, 0.0, np.zeros(14)]
    monkeypatch.setattr(S, "FIRST_NOISE_SAMPLES", 10**9)
    whole = S.simulate(**kw)
    assert whole.outcome.kind in (OutcomeKind.BOUND_VIOLATED, OutcomeKind.INFEASIBLE_START)
    ended = whole.outcome.time
    assert ended is not None and ended < 1.0
    n_used = int(ended * 500) + 1
    flights = []
    loop = S.E.compiled_loop()
    monkeypatch.setattr(S.E, "compiled_loop", lambda: flights.append(1) or loop)
    monkeypatch.setattr(S, "FIRST_NOISE_SAMPLES", n_used + 5)
    parts = S.simulate(**kw)
    assert len(flights) == 1  # it ended before its noise did: one flight
    _same(whole, parts)
    flights.clear()
    monkeypatch.setattr(S, "FIRST_NOISE_SAMPLES", 3)
    _same(whole, S.simulate(**kw))
    assert len(flights) == 2  # flown again with the whole noise


def test_a_noiseless_run_is_flown_once(pelican, monkeypatch):
    flights = []
    loop = S.E.compiled_loop()
    monkeypatch.setattr(S.E, "compiled_loop", lambda: flights.append(1) or loop)
    monkeypatch.setattr(S, "FIRST_NOISE_SAMPLES", 2)
    res = S.simulate(**_run(pelican, "geometric", 0.2, QuadrotorSensor()))
    assert res.outcome.kind is OutcomeKind.COMPLETED
    assert len(flights) == 1


def test_the_packed_world_is_kept_per_world_object_and_footprint(pelican):
    w = World((Ground(), Pipe("p", (0, 0, 0.5), (0, 0, 1), 2.0, 1.5),
               Ring("r", (3.0, 0.0, 1.5), (1, 0, 0), 1.2, 0.05)))
    fresh = World(w.obstacles).params(pelican)  # an equal world, another object: packed anew
    a = w.params(pelican)
    assert a.tobytes() == fresh.tobytes()
    a[:] = -1.0  # each caller gets its own copy: writing into one leaves the kept one intact
    assert w.params(pelican).tobytes() == fresh.tobytes()
    small = Footprint(0.2, -0.05, 0.05)  # another footprint: packed for it
    c = w.params(small)
    assert c.tobytes() == World(w.obstacles).params(small).tobytes()
    assert c.tobytes() != fresh.tobytes()
    # and the clearances read from it are the footprint's own
    x = pelican.hover_state((0.0, 0.0, 1.5))
    assert w.clearances(x, small)["p"] == pytest.approx(0.75 - 0.2)
    assert w.clearances(x, pelican)["p"] == pytest.approx(0.75 - 0.338, abs=1e-3)
