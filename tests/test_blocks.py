"""The block kernel (engine.run_blocks: the plant integrated across structure-of-arrays blocks of
vehicles) flies every run bit for bit as the one-vehicle kernel (run_batch) and simulate() do."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from blfquad import layout as L
from blfquad.controllers.geometric import GeometricController
from blfquad.controllers.robust import RSBController, RSBFunnelController
from blfquad.models import quadrotor as Q
from blfquad.models.quadrotor import Payload, QuadrotorPlant
from blfquad.models.turbulence import Dryden, append_turbulence, turbulence_rng
from blfquad.references.quadrotor import CircleReference
from blfquad.references.schedules import ExponentialSchedule
from blfquad.scenarios.world import Box, Ground, World
from blfquad.sensors.state import QuadrotorSensor
from blfquad.sim import engine as E
from blfquad.sim.engage import Engage
from blfquad.sim.result import OutcomeKind
from blfquad.sim.simulate import BLOCK_MIN_RUNS, Event, block_min_runs, simulate, simulate_batch

NB = L.SOA_BLOCK
REF = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)


def _soa(rows: np.ndarray) -> np.ndarray:
    """(NB, m) rows -> one flat block, component i of lane b at i * NB + b."""
    return np.ascontiguousarray(rows.T).ravel()


def _plants(pelican, rng, n):
    """n Pelicans that differ: payload mass and offset, mean wind, a weak and a stuck rotor."""
    out = []
    for i in range(n):
        cfg = pelican.config.with_payload(Payload(rng.uniform(0.0, 0.3),
                                                  com=tuple(rng.uniform(-0.03, 0.03, 3)),
                                                  name="box"))
        cfg = cfg.with_wind(tuple(rng.uniform(-3, 3, 3)))
        if i % 5 == 1:
            cfg = cfg.with_rotor_efficiency(i % 4, 0.8)
        if i % 11 == 3:
            cfg = cfg.with_rotor_stuck(i % 4, 300.0)
        out.append(QuadrotorPlant(cfg))
    return out


def _assert_same(runs, **batch_kw):
    """Fly ``runs`` as blocks, one vehicle at a time and one by one; all three bit-identical."""
    blocks = simulate_batch(runs, blocks=True, **batch_kw)
    one_at_a_time = simulate_batch(runs, blocks=False, **batch_kw)
    for field in ("x", "u", "e", "time_outside", "peak_ratio"):
        assert_array_equal(getattr(blocks, field), getattr(one_at_a_time, field))
    assert blocks.outcomes == one_at_a_time.outcomes
    for b in (0, len(runs) - 1):  # one run from each end (the last one in a padded block)
        one = simulate(**runs[b])
        res = blocks.runs[b]
        for field in ("t", "x", "r", "u", "e", "time_outside", "peak_ratio"):
            assert_array_equal(getattr(res, field), getattr(one, field))
        assert res.outcome == one.outcome and res.saturation == one.saturation
        assert res.clearance == one.clearance
    return blocks


def test_the_block_derivative_is_the_plants_lane_by_lane(pelican, rng):
    """quadrotor_block_deriv and quadrotor_block_post_step against the scalar body, to the bit,
    on a block of differing vehicles in random states, some with a turbulence table."""
    plants = _plants(pelican, rng, NB)
    X = np.stack([p.hover_state(rng.uniform(-1, 1, 3)) for p in plants])
    X += rng.normal(0.0, 0.2, X.shape)
    W = rng.uniform(200.0, 800.0, (NB, 4))
    for turbulent in (False, True):
        P = np.stack([p.params() for p in plants])
        if turbulent:  # a table on every other lane (the others' start index 0: none)
            d = Dryden.of_intensity("moderate", altitude=2.0, airspeed=3.0)
            P = np.stack([append_turbulence(P[b], d.table(turbulence_rng(b), 2.0), d.rate,
                                            0.0) for b in range(NB)])
            P[1::2, L.QP_TURB_START] = 0.0
        ref = np.empty_like(X)
        for b in range(NB):
            Q.quadrotor_deriv(0.37, X[b].copy(), W[b].copy(), P[b].copy(), ref[b])
        out = np.empty(X.size)
        Q.quadrotor_block_deriv(0.37, _soa(X), _soa(W), _soa(P), out)
        assert_array_equal(out.reshape(-1, NB).T, ref)
        if turbulent:  # the tables were used: the turbulent lanes differ from their mean wind
            calm = P.copy()
            calm[:, L.QP_TURB_START] = 0.0
            still = np.empty(X.size)
            Q.quadrotor_block_deriv(0.37, _soa(X), _soa(W), _soa(calm), still)
            moved = (still.reshape(-1, NB).T != ref).any(axis=1)
            assert moved[0::2].all() and not moved[1::2].any()
    xs = _soa(X)
    Q.quadrotor_block_post_step(xs, _soa(P))
    for b in range(NB):
        Q.quadrotor_post_step(X[b], P[b])
    assert_array_equal(xs.reshape(-1, NB).T, X)


@pytest.mark.parametrize("law", ["geometric", "rsb"])
def test_blocks_fly_each_run_as_the_one_vehicle_kernel_does(pelican, rng, law):
    """Two blocks (the second padded: 37 runs), every way a run ends: contacts, crashes (the
    ground, the envelope), bounds violated (and an infeasible start), noise, stuck rotors."""
    # a crate on every fourth run's circle (the others fly a wider one)
    world = World((Ground(), Box("crate", (0.75, 0.66, 1.5), (0.1, 0.1, 0.1))))
    runs = []
    for i, plant in enumerate(_plants(pelican, rng, NB + 5)):
        ref = CircleReference(center=(0, 0, 1.5), radius=1.0 if i % 4 == 0 else 1.6,
                              angular_rate=0.6)
        r0 = ref.evaluate(0.0)
        x0 = plant.hover_state(r0[:3] + rng.uniform(-0.05, 0.05, 3))
        x0[3:6] = r0[3:6]
        cfg = plant.config
        wide = 1.0 if i % 7 else 0.06  # every 7th run's position bound is too tight
        if i == 9:
            x0[2] += 1.2  # starts outside its bounds
        ctrl = (GeometricController(nominal=cfg) if law == "geometric" else
                RSBController(mass=cfg.total_mass(), inertia=cfg.inertia, E_p=0.1, E_q=0.1,
                              position_bound=(wide,) * 3))
        runs.append(dict(plant=plant, controller=ctrl, reference=ref, x0=x0, duration=2.0,
                         control_rate=250, record_rate=50,
                         sensor=QuadrotorSensor(std_position=0.002 * (1 + i % 3),
                                                std_rate=0.005 * (1 + i % 3)),
                         bounds=(np.r_[np.full(3, -wide), np.full(3, -0.5)],
                                 np.r_[np.full(3, wide), np.full(3, 0.5)]),
                         world=world, limits=dict(speed=3.0 if i % 6 else 0.9),
                         seed=int(rng.integers(1 << 31))))
    res = _assert_same(runs)
    kinds = {o.kind for o in res.outcomes}
    assert {OutcomeKind.COMPLETED, OutcomeKind.INFEASIBLE_START, OutcomeKind.COLLIDED,
            OutcomeKind.CRASHED} <= kinds, kinds
    # and bounds left mid-flight (the headline may be a contact)
    assert any(o.kind is not OutcomeKind.INFEASIBLE_START and r.time_outside.any()
               for o, r in zip(res.outcomes, res.runs))


def test_blocks_keep_turbulence_engage_and_funnel_bounds(pelican, rng):
    """Runs with turbulence tables, an engage blend and funnel bounds (time-varying tables)."""
    d = Dryden.of_intensity("light", altitude=2.0, airspeed=2.0)
    runs = []
    for plant in _plants(pelican, rng, NB + 1):
        plant = QuadrotorPlant(plant.config, turbulence=d)
        x0 = plant.hover_state(REF.evaluate(0.0)[:3] + rng.uniform(-0.2, 0.2, 3))
        cfg = plant.config
        ctrl = RSBFunnelController(mass=cfg.total_mass(), inertia=cfg.inertia,
                                   position_schedule=ExponentialSchedule(3.0, 1.0))
        runs.append(dict(plant=plant, controller=ctrl, reference=REF, x0=x0, duration=1.5,
                         control_rate=250, record_rate=50, engage=Engage(1.0),
                         seed=int(rng.integers(1 << 31))))
    _assert_same(runs)


def test_blocks_split_each_lanes_steps_at_its_own_events(pelican, rng):
    """Payloads picked up and dropped, a gust and a rotor fault at times of each run's own: on
    the grid and between its points, at the start, two in one step, in a step where other
    lanes have none, and after a lane has ended."""
    box = Payload(0.25, com=(0.01, -0.02, -0.03), name="box")
    dt = 1e-3
    runs = []
    r0 = REF.evaluate(0.0)
    for i, plant in enumerate(_plants(pelican, rng, NB + 3)):
        x0 = plant.hover_state(r0[:3] + rng.uniform(-0.05, 0.05, 3))
        x0[3:6] = r0[3:6]
        pick = [0.0, 0.2, 0.2 + dt / 3][i % 3] + (i // 3) * 7 * dt  # start, grid, mid-step
        drop = pick + [0.3, dt / 4, 0.31 + dt / 2][i % 3]  # later, the same step, mid-step
        events = [Event(pick, lambda c: c.with_payload(box), "pick", kind="pick",
                        payload="box"),
                  Event(drop, lambda c: c.without_payload("box"), "drop", kind="drop",
                        payload="box"),
                  Event(0.5 + 0.01 * i + (dt / 2 if i % 2 else 0.0),
                        lambda c: c.with_wind((2.0, -1.0, 0.0)), "gust", kind="gust"),
                  Event(0.6 + 0.013 * i, lambda c, k=i % 4: c.with_rotor_efficiency(k, 0.7),
                        "weak rotor", kind="fault")]
        ctrl = RSBController(mass=pelican.config.total_mass(), inertia=pelican.config.inertia,
                             E_p=0.2, E_q=0.2, position_bound=(1.0 if i % 9 else 0.02,) * 3)
        runs.append(dict(plant=plant, controller=ctrl, reference=REF, x0=x0, duration=1.0,
                         control_rate=250, record_rate=50, events=events,
                         seed=int(rng.integers(1 << 31))))
    res = _assert_same(runs)
    kinds = [o.kind for o in res.outcomes]  # and a lane ends before its events (tight bounds)
    assert kinds.count(OutcomeKind.COMPLETED) > NB // 2 and len(set(kinds)) > 1, kinds
    for b in (0, 1, 2, len(runs) - 1):  # the states kept at the events (run 0's: at the start)
        assert_array_equal(res.runs[b].event_states, simulate(**runs[b]).event_states)


def test_the_default_takes_blocks_from_block_min_runs(pelican, rng, monkeypatch):
    """simulate_batch's default: blocks for a batch of at least block_min_runs(workers) runs
    of a plant with block roles (BLOCK_MIN_RUNS on one thread, one whole block per thread on
    more); one vehicle at a time otherwise (on one worker: no batch kernel, run by run);
    blocks=True says why not."""
    used = []
    blocks, batch = E.compiled_blocks(), E.compiled_batch()
    monkeypatch.setattr(E, "compiled_blocks", lambda: used.append("blocks") or blocks)
    monkeypatch.setattr(E, "compiled_batch", lambda: used.append("batch") or batch)
    x0 = pelican.hover_state(REF.evaluate(0.0)[:3])
    one = dict(plant=pelican, controller=GeometricController(), reference=REF, x0=x0,
               duration=0.01)
    loop = E.compiled_loop()
    monkeypatch.setattr(E, "compiled_loop", lambda: used.append("loop") or loop)
    assert block_min_runs(1) == BLOCK_MIN_RUNS
    assert block_min_runs(2) == 2 * NB and block_min_runs(3) == 3 * NB
    monkeypatch.setattr("os.cpu_count", lambda: 2)  # the default's threads: the cores
    assert block_min_runs() == 2 * NB
    few = 2 * NB
    simulate_batch([one] * few)
    simulate_batch([one] * (few - 1))
    drop = dict(one, events=[Event(0.005, lambda c: c, "nothing", kind="custom")])
    simulate_batch([drop] * few)
    simulate_batch([one] * few, blocks=False)
    assert used == ["blocks", "batch", "blocks", "batch"]
    used.clear()
    simulate_batch([one] * BLOCK_MIN_RUNS, workers=1)
    simulate_batch([one] * (BLOCK_MIN_RUNS - 1), workers=1)
    assert used == ["blocks", "loop"]
    for workers in (None, 1):
        with pytest.raises(ValueError, match="blocks=True.*no block roles"):
            simulate_batch([dict(one, plant=_no_block_roles(pelican))] * 2, blocks=True,
                           workers=workers)
    simulate_batch([one] * 2, blocks=True)  # a small batch when asked: one padded block
    assert used[-1] == "blocks"


class _NoBlockRoles(QuadrotorPlant):
    block_deriv = None  # as a plant that declares none


def _no_block_roles(pelican):
    return _NoBlockRoles(pelican.config)


def test_a_first_batch_of_blocks_compiles_the_block_kernel_beside_it(pelican, monkeypatch):
    """simulate_batch tells the background compile that the batch will fly as blocks (its
    child then compiles fly_block, not the engines it will not use)."""
    told = []
    # (each run's prepare() calls it too, without ``blocks``: a single run's engine)
    monkeypatch.setattr(E, "compile_in_background",
                        lambda **kw: "blocks" in kw and told.append(kw["blocks"]))
    x0 = pelican.hover_state(REF.evaluate(0.0)[:3])
    one = dict(plant=pelican, controller=GeometricController(), reference=REF, x0=x0,
               duration=0.02)
    simulate_batch([one] * NB, workers=1)
    simulate_batch([one] * 3, workers=1)
    simulate_batch([one] * NB, blocks=False)
    simulate_batch([one] * NB, workers=2)  # fewer than one block per thread
    assert told[0] is True and told[1:] == [False, False, False]
    done = []
    for name in ("compiled_blocks", "compiled_loop", "compiled_batch"):
        monkeypatch.setattr(E, name, lambda name=name: done.append(name))
    for kernel in ("blocks", "batch", "loop"):
        E._compile_kernel(kernel)
    assert done == ["compiled_blocks", "compiled_loop", "compiled_batch", "compiled_loop"]
