"""The reference a result evaluates on demand is the one the engine's controller held, bit for bit.

``simulate`` no longer records the reference (18 of a quadrotor row's 46 floats); the result
keeps the compiled reference function and evaluates it at each row's last control step.  These
tests fly the same runs with the engine also writing the reference it held into a buffer, and
compare, over the references the missions use (minimum snap through the pipe, the ring's
segments, the tray's motion-captured ground robot, the manipulator's sinusoids), control rates
that do and do not divide the recording rate, and a run that ends early.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from blfquad.sim import simulate as S
from blfquad.studies import load_mission
from blfquad.studies.controllers import build_controller
from blfquad.studies.flights import flight_kwargs


def _held_and_recorded(kw):
    """(result, the reference the engine wrote at each recorded row)."""
    run = S.prepare(S.RunSpec.of(kw))
    bufs = run.buffers
    recorded = np.full((bufs.t.shape[0], bufs.r.shape[1]), np.nan)
    run = replace(run, buffers=bufs._replace(r=recorded))
    (n,) = S._fly([run], 1)
    return S._finish(run, n), recorded[:n]


@pytest.mark.parametrize("mission, controller, duration, rates", [
    ("pipe", "rsb", 3.0, dict(record_rate=500)),
    ("ring", "geometric", 2.0, dict(physics_rate=1200, control_rate=300,
                                         record_rate=200)),  # rows between control steps
    ("tray", "smc", 2.0, dict(record_rate=50)),
    ("pipe", "smc", 1.0, dict(control_rate=125, record_rate=1000)),
])
def test_the_reference_evaluated_on_demand_is_the_one_flown(mission, controller, duration, rates):
    m = load_mission(mission)
    kw = flight_kwargs(m, build_controller(m, controller))
    kw.update(duration=duration, **rates)
    res, recorded = _held_and_recorded(kw)
    assert res.n == recorded.shape[0] > 10
    assert_array_equal(res.r, recorded)
    assert not np.any(np.isnan(res.r))


def test_a_run_that_ends_early_holds_its_reference_up_to_its_end(pelican):
    from blfquad.controllers.geometric import GeometricController
    from blfquad.references.quadrotor import CircleReference

    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    x0 = pelican.hover_state(np.array([1.0, 0.0, 1.5]))
    kw = dict(plant=pelican, controller=GeometricController(), reference=ref, x0=x0,
              duration=2.0, control_rate=250, record_rate=200, limits=dict(speed=0.5))
    res, recorded = _held_and_recorded(kw)
    assert res.outcome.kind.value == "crashed" and 0 < res.n < 401
    assert_array_equal(res.r, recorded)


def test_the_manipulator_reference_too():
    from blfquad.controllers.blf import SymmetricBLF
    from blfquad.models.manipulator import ManipulatorPlant
    from blfquad.references.euler_lagrange import SinusoidReference

    kw = dict(plant=ManipulatorPlant(), controller=SymmetricBLF(kb=0.06, K1=5.0, K2=5.0),
              reference=SinusoidReference(0.0, 1.0, 1.0, n=2), x0=np.zeros(4), duration=1.0,
              record_rate=500)
    res, recorded = _held_and_recorded(kw)
    assert_array_equal(res.r, recorded)
