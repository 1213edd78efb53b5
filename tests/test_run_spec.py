"""The typed hand-off into the engine: a frozen RunSpec (checked once) -> prepare() -> a frozen
Run."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from blfquad.controllers.geometric import GeometricController
from blfquad.references.quadrotor import HoverReference
from blfquad.sim import engine as E
from blfquad.sim.simulate import Run, RunSpec, prepare, simulate, simulate_batch, simulate_many


def _spec(pelican, **kw) -> RunSpec:
    return RunSpec(pelican, GeometricController(), HoverReference((0, 0, 1)),
                   pelican.hover_state((0.05, 0, 1)), 0.05, **kw)


def test_a_spec_is_frozen_and_derives_its_clock(pelican):
    spec = _spec(pelican, control_rate=500, record_rate="full", seed=3)
    assert (spec.n_steps, spec.ctrl_every, spec.sens_every, spec.rec_every) == (50, 2, 2, 1)
    assert spec.rates == dict(physics=1000, control=500, sensor=500, record=1000)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.duration = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        spec.x0[0] = 1.0  # read-only: prepare() hands the engine its own copy
    faster = dataclasses.replace(spec, physics_rate=2000)  # the derived fields follow
    assert (faster.n_steps, faster.ctrl_every) == (100, 4)


@pytest.mark.parametrize("change, error, match", [
    (dict(control_rate=300), ValueError, "control_rate 300 Hz does not divide the physics rate"),
    (dict(record_rate=7), ValueError, "record_rate 7 Hz does not divide"),
    (dict(physics_rate=0), ValueError, "physics_rate must be a positive integer"),
    (dict(duration=0.0105), ValueError, "not a whole number of physics steps"),
    (dict(x0=np.zeros(3)), ValueError, r"x0 must have shape \(17,\)"),
    (dict(seed=-1), ValueError, "seed must be a non-negative integer, got -1"),
    (dict(seed=np.random.default_rng(0)), TypeError, "pass an integer seed"),
    (dict(limits=dict(speed=-1.0)), ValueError, "Limits.speed must be a number > 0"),
])
def test_a_bad_input_is_refused_when_the_spec_is_made_naming_it(pelican, change, error, match):
    kw = dict(plant=pelican, controller=GeometricController(),
              reference=HoverReference((0, 0, 1)), x0=pelican.hover_state((0, 0, 1)),
              duration=0.05)
    with pytest.raises(error, match=match):
        RunSpec(**{**kw, **change})


def test_dicts_are_converted_at_the_door_and_fly_as_specs(pelican):
    spec = _spec(pelican, record_rate="full")
    as_dict = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec) if f.init}
    a, b = simulate_many([spec, as_dict])
    c = simulate(**as_dict)
    for res in (b, c):
        assert res.x.tobytes() == a.x.tobytes() and res.outcome == a.outcome
    with pytest.raises(TypeError, match=r"unknown simulate\(\) options: \['physics_hz'\]"):
        RunSpec.of({**as_dict, "physics_hz": 500})
    with pytest.raises(TypeError, match="a run is a RunSpec or a mapping"):
        RunSpec.of([spec])


def test_a_run_holds_the_engine_records_by_name_and_no_loose_dict(pelican):
    run = prepare(_spec(pelican, record_rate="full"))
    assert isinstance(run, Run)
    assert tuple(type(r) for r in run.args) == E.RECORDS
    assert not any(isinstance(getattr(run, f.name), dict) for f in dataclasses.fields(run))
    assert run.python_step is None and run.noise_rest is None
    assert run.buffers.t.shape == (run.spec.n_steps + 1,)
    assert run.plant.x0.flags.writeable and run.plant.x0 is not run.spec.x0
    with pytest.raises(dataclasses.FrozenInstanceError):
        run.buffers = None  # type: ignore[misc]


@pytest.mark.parametrize("workers", [0, -1, 2.5, True, "2"])
def test_a_bad_thread_count_is_refused_naming_workers(pelican, workers):
    """simulate_many and simulate_batch refuse a thread count that is not a whole number >= 1,
    before flying, in a message that names ``workers`` and the value."""
    ref = HoverReference((0, 0, 1))
    one = dict(plant=pelican, controller=GeometricController(), reference=ref,
               x0=pelican.hover_state((0.05, 0, 1)), duration=0.01)
    for fly in (simulate_many, simulate_batch):
        with pytest.raises(ValueError, match=f"workers must be .* got {re.escape(repr(workers))}"):
            fly([one] * 2, workers=workers)
    assert len(simulate_many([one] * 2, workers=np.int64(1))) == 2  # NumPy's integers are whole
