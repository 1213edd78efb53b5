"""The simulator's contract: outcomes, multi-rate timing, rate checks, batches."""

import numpy as np
import pytest
from numba import njit
from numpy.testing import assert_array_equal

from blfquad import layout as L
from blfquad.controllers.base import Controller
from blfquad.controllers.geometric import GeometricController
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.models.actuators import DirectTorque
from blfquad.models.base import Plant
from blfquad.references.base import Reference
from blfquad.references.quadrotor import CircleReference, HoverReference
from blfquad.sensors.state import QuadrotorSensor, Sensor
from blfquad.sim.result import OutcomeKind
from blfquad.sim.simulate import simulate, simulate_batch


# --- a scalar plant x' = x² + u that escapes to infinity at t = 1/x0 ----------------------
@njit(cache=True)
def _blowup(t, x, u, pp, out):
    out[0] = x[0] * x[0] + u[0]


@njit(cache=True)
def _noop(x, pp):
    pass


@njit(cache=True)
def _zero_ref(t, rp, r):
    r[0] = 0.0


@njit(cache=True)
def _zero_ctrl(t, y, r, cp, mem, u, e):
    u[0] = 0.0
    e[0] = y[0] - r[0]


class _Scalar(Plant):
    name, kind, nx, n_input, config = "blowup", "scalar", 1, 1, None
    deriv = property(lambda self: _blowup)
    post_step = property(lambda self: _noop)

    def pack(self, cfg):
        return np.zeros(1)

    def default_sensor(self):
        return Sensor(1)

    def default_actuator(self):
        return DirectTorque(1)


class _ZeroRef(Reference):
    plant_kind, size = "scalar", 1
    fn = property(lambda self: _zero_ref)

    def params(self):
        return np.zeros(1)


class _Zero(Controller):
    name, plant_kind, command_level, n_command, n_error = "zero", "scalar", "joint_torque", 1, 1
    step_fn = property(lambda self: _zero_ctrl)

    def params(self):
        return np.zeros(1)


def test_a_diverging_run_ends_as_diverged_not_nan():
    res = simulate(_Scalar(), _Zero(), _ZeroRef(), np.array([1.0]), 2.0, physics_rate=100)
    assert res.outcome.kind is OutcomeKind.DIVERGED
    assert 0.9 < res.outcome.time <= 1.05  # the exact solution 1/(1 - t) escapes at t = 1
    assert np.all(np.isfinite(res.x))  # nothing non-finite is handed to the user
    assert "non-finite" in res.outcome.message


def test_a_start_outside_the_bounds_is_refused_with_the_numbers(pelican):
    x0 = pelican.hover_state((0.5, 0.0, 1.0))
    res = simulate(pelican, GeometricController(), HoverReference((0, 0, 1)), x0, 1.0,
                   bounds=(-0.3, 0.3))
    assert res.outcome.kind is OutcomeKind.INFEASIBLE_START
    assert "x error 0.5" in res.outcome.message and "(-0.3, 0.3)" in res.outcome.message
    assert res.n == 0


@pytest.mark.parametrize("kw, numbers", [
    (dict(control_rate=300), ["300", "1000"]),
    (dict(record_rate=7), ["7", "1000"]),
    (dict(sensor=QuadrotorSensor(rate=600)), ["600", "1000"]),
    (dict(control_rate=0), ["0"]),
])
def test_rates_that_do_not_divide_raise_naming_the_numbers(pelican, kw, numbers):
    x0 = pelican.hover_state()
    with pytest.raises(ValueError) as err:
        simulate(pelican, GeometricController(), HoverReference(), x0, 1.0, **kw)
    for n in numbers:
        assert n in str(err.value)


def test_the_controller_sees_only_the_latest_sensor_sample(pelican):
    """With a 20 Hz sensor, the error a 1 kHz controller computes is held between samples."""
    x0 = pelican.hover_state((0, 0, 1.0))
    res = simulate(pelican, ConstantWrench(), HoverReference((0, 0, 0)), x0, 0.5,
                   sensor=QuadrotorSensor(rate=20), record_rate="full")  # no thrust: free fall
    k = np.arange(res.n)
    sample = (k // 50) * 50  # index of the last sensor sample (every 50 physics steps)
    assert_array_equal(res.e[:, 2], res.x[sample, 2])
    assert res.rates == dict(physics=1000, control=1000, sensor=20, record=1000)


def test_zero_order_hold_of_the_command(pelican):
    ref = CircleReference(radius=0.5, angular_rate=1.0)
    x0 = pelican.hover_state(ref.evaluate(0.0)[:3])
    res = simulate(pelican, GeometricController(), ref, x0, 1.0, control_rate=100,
                   record_rate="full")
    held = res.u[:1000].reshape(100, 10, 4)  # row k holds the command of step 10 * (k // 10)
    assert np.all(held == held[:, :1, :])  # constant within each 10 ms control period
    assert not np.all(held[1:, 0] == held[:-1, 0])


def test_batch_equals_runs_one_by_one(pelican, rng):
    ref = CircleReference(radius=1.0, angular_rate=0.8)
    runs = []
    for _ in range(3):
        x0 = pelican.hover_state(ref.evaluate(0.0)[:3] + rng.uniform(-0.1, 0.1, 3))
        runs.append(dict(plant=pelican, controller=GeometricController(), reference=ref,
                         x0=x0, duration=2.0, record_rate=100,
                         sensor=QuadrotorSensor(std_position=0.01),
                         seed=int(rng.integers(1 << 31))))
    batch = simulate_batch(runs, workers=2)
    assert batch.x.shape == (3, 201, L.QX_N)
    for b, kw in enumerate(runs):
        single = simulate(**kw)
        assert_array_equal(batch.x[b], single.x)
        assert_array_equal(batch.u[b], single.u)
    one = simulate_batch(runs[:1])
    assert one.x.shape == (1, 201, L.QX_N)


def test_unknown_batch_options_raise(pelican):
    with pytest.raises(TypeError, match="unknown simulate"):
        simulate_batch([dict(plant=pelican, controller=GeometricController(),
                             reference=HoverReference(), x0=pelican.hover_state(),
                             duration=1.0, physics_hz=500)])


def test_the_engine_signature_is_its_records_and_a_misfit_array_is_refused(pelican):
    """The compiled signature is derived from the record declarations; a record holding an
    array of the wrong layout finds no compiled signature instead of being misread."""
    from blfquad.sim import engine as E
    from blfquad.sim.simulate import RunSpec, prepare

    assert E.RUN_LOOP_SIG.args == tuple(rec.numba_type for rec in E.RECORDS)
    with pytest.raises(TypeError):
        E.Timing(t0=0.0, dt=1e-3)  # a missing field cannot go unnoticed
    run = prepare(RunSpec(pelican, GeometricController(), HoverReference((0, 0, 1)),
                          pelican.hover_state((0, 0, 1)), 0.01, record_rate="full", seed=0))
    timing, plant, *rest = run.args
    strided = np.repeat(plant.x0, 2)[::2]  # same values, not contiguous
    with pytest.raises(TypeError, match="No matching definition"):
        E.compiled_loop()(timing, plant._replace(x0=strided), *rest)
    assert E.compiled_loop()(timing, plant, *rest) == 11  # 10 steps + the start


def test_events_carry_their_kind_and_payload_into_the_result(pelican):
    from blfquad.sim.simulate import Event

    events = [Event(0.02, lambda c: c.with_wind((1.0, 0.0, 0.0)), "gust on", kind="gust"),
              Event(0.01, lambda c: c, "marker")]  # kind defaults to "custom"
    res = simulate(pelican, GeometricController(), HoverReference((0, 0, 1)),
                   pelican.hover_state((0, 0, 1)), 0.05, events=events)
    assert [(t, label) for t, label in res.events] == [(0.01, "marker"), (0.02, "gust on")]
    assert [(e.kind, e.payload) for e in res.events] == [("custom", None), ("gust", None)]
    assert res.events[1].time == 0.02 and res.events[1].label == "gust on"
    with pytest.raises(ValueError, match="'wind'"):
        Event(1.0, lambda c: c, "gust", kind="wind")


def test_recording_is_decimated_by_default_and_full_on_request(pelican):
    """The default record rate is the largest divisor of the physics rate up to 100 Hz; the
    engine's own counts (peak ratio) are the same whatever is recorded."""
    from blfquad.sim.simulate import default_record_rate
    assert [default_record_rate(r) for r in (1000, 1200, 500, 120, 7)] == [100, 100, 100, 60, 7]
    ref = CircleReference(radius=0.5, angular_rate=1.0)
    x0 = pelican.hover_state(ref.evaluate(0.0)[:3])
    dec = simulate(pelican, GeometricController(), ref, x0, 1.0)
    full = simulate(pelican, GeometricController(), ref, x0, 1.0, record_rate="full")
    assert dec.rates["record"] == 100 and dec.n == 101 and full.n == 1001
    assert_array_equal(dec.x, full.x[::10])
    assert_array_equal(dec.peak_ratio, full.peak_ratio)
