"""The parallel batch kernel (engine.run_batch) flies each run exactly as simulate() does."""
from __future__ import annotations

import pytest
from numpy.testing import assert_array_equal

from blfquad.controllers.geometric import GeometricController
from blfquad.controllers.robust import RSBController
from blfquad.models.quadrotor import Payload, QuadrotorPlant
from blfquad.references.quadrotor import CircleReference
from blfquad.sensors.state import QuadrotorSensor
from blfquad.sim import engine as E
from blfquad.sim.simulate import Event, simulate, simulate_batch, simulate_many


def _runs(pelican, rng, n=4):
    box = Payload(0.2, com=(0.0, 0.0, -0.1), name="B1")
    plant = QuadrotorPlant(pelican.config.with_payload(box))
    cfg = plant.config
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    r0 = ref.evaluate(0.0)
    runs = []
    for i in range(n):
        x0 = plant.hover_state(r0[:3] + rng.uniform(-0.03, 0.03, 3))
        x0[3:6] = r0[3:6]
        ctrl = (RSBController(mass=cfg.total_mass(), inertia=cfg.inertia, E_p=0.1, E_q=0.1)
                if i % 2 else GeometricController(nominal=cfg))
        runs.append(dict(plant=plant, controller=ctrl, reference=ref, x0=x0, duration=1.5,
                         control_rate=500, record_rate=100,
                         sensor=QuadrotorSensor(std_position=0.005, std_rate=0.01),
                         events=[Event(0.7, lambda c: c.without_payload("B1"), "drop B1",
                                       kind="drop", payload="B1")],
                         seed=int(rng.integers(1 << 31))))
    return runs


@pytest.mark.parametrize("law", ["geometric", "rsb"])
def test_the_kernel_flies_each_run_as_simulate_does(pelican, rng, monkeypatch, law):
    runs = [kw for i, kw in enumerate(_runs(pelican, rng, 6)) if (i % 2 == 1) == (law == "rsb")]
    calls = []
    kernel = E.compiled_batch()
    monkeypatch.setattr(E, "compiled_batch", lambda: calls.append(1) or kernel)
    batch = simulate_batch(runs, workers=2)
    many = simulate_many(runs, workers=2)
    # both went through the kernel, not the thread pool, and so did the flights again with
    # the whole noise (each run outlives its first part)
    assert len(calls) == 4
    for b, kw in enumerate(runs):
        one = simulate(**kw)
        for res in (batch.runs[b], many[b]):
            for field in ("t", "x", "r", "u", "e", "time_outside", "peak_ratio", "event_states"):
                assert_array_equal(getattr(res, field), getattr(one, field))
            assert res.outcome == one.outcome and res.saturation == one.saturation
        assert_array_equal(batch.x[b, :one.n], one.x)


def test_runs_of_different_set_ups_still_fly_together(pelican, rng):
    runs = _runs(pelican, rng, 4)  # geometric and RSB mixed: different memories and functions
    for res, kw in zip(simulate_many(runs), runs):
        assert_array_equal(res.x, simulate(**kw).x)


def test_a_few_runs_fly_on_threads_until_the_kernel_is_compiled_or_cached(pelican, rng,
                                                                          monkeypatch):
    """Fewer than KERNEL_MIN_RUNS runs do not compile the parallel kernel (a first run would
    spend 7 s of CPU on it for three flights): they fly on the thread pool, the same runs bit
    for bit, and use the kernel once it is compiled or cached; more runs compile it."""
    from blfquad.sim.simulate import KERNEL_MIN_RUNS

    runs = [kw for i, kw in enumerate(_runs(pelican, rng, 6)) if i % 2 == 0]
    kernel = E.compiled_batch()
    calls = []
    monkeypatch.setattr(E, "compiled_batch", lambda: calls.append(1) or kernel)
    monkeypatch.setattr(E, "_BATCH_LOADED", False)  # as in a fresh installation's process
    monkeypatch.setattr(E, "_kernel_on_disk", lambda kernel: False)
    few = simulate_many(runs, workers=2)
    assert calls == []
    for res, kw in zip(few, runs):
        assert_array_equal(res.x, simulate(**kw).x)
    simulate_many(runs * 3, workers=2, blocks=False)  # 9 >= KERNEL_MIN_RUNS: compiles it
    assert len(runs) < KERNEL_MIN_RUNS <= 3 * len(runs) and calls
    monkeypatch.setattr(E, "_BATCH_LOADED", True)
    calls.clear()
    assert_array_equal(simulate_many(runs, workers=2)[1].x, few[1].x)
    assert calls
