"""Cost per physics step of the cable-payload plant (models.slung) against the plain quadrotor.

Two measurements, each the best of five interleaved rounds in this process (after a warm-up that
compiles), so the ratios come from one run:

1. the plant alone: a compiled loop of RK4 steps plus the post-step (the engine's inner step,
   without controller, sensor or recording), at hover (the payload hanging on the taut cable:
   the dearest phase, the tension computed in every derivative and once more in the post-step)
   and with the payload detached (resting on the ground);
2. the closed loop through the engine (``sim.simulate``, a constant hover wrench, 1 kHz physics,
   500 Hz control, 50 Hz recording) for both plants.

Run: ``PYTHONPATH=src python bench/bench_slung.py`` (prints seconds per step and the ratios).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from numba import njit

from blfquad import layout as L
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.models.slung import Cable, SlungQuadrotorPlant
from blfquad.references.quadrotor import HoverReference
from blfquad.sim.engine import rk4_step
from blfquad.sim.simulate import simulate


@njit
def _steps(deriv, post_step, x, u, pp, n, dt):
    nx = x.shape[0]
    k1, k2, k3, k4, xt = np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx)
    for k in range(n):
        rk4_step(deriv, k * dt, dt, x, u, pp, k1, k2, k3, k4, xt)
        post_step(x, pp)


def _plant_run(plant, x0, n, dt):
    pp = plant.params()
    u = np.ascontiguousarray(x0[L.QX_ROTOR])
    x = x0.copy()
    t = time.perf_counter()
    _steps(plant.deriv, plant.post_step, x, u, pp, n, dt)
    return (time.perf_counter() - t) / n


def _loop_run(plant, x0, thrust, duration):
    ctrl = ConstantWrench([thrust, 0.0, 0.0, 0.0])
    t = time.perf_counter()
    res = simulate(plant, ctrl, HoverReference(tuple(x0[L.QX_POS])), x0, duration)
    elapsed = time.perf_counter() - t
    assert res.outcome.ok, res.outcome
    return elapsed / (duration * 1000)


def best_of(cases, run, repeats=5):
    """The smallest time of each case over ``repeats`` rounds, the cases interleaved within a
    round (so a load that changes during the bench weighs on every case alike)."""
    for args in cases.values():  # compile / load
        run(*args, warm=True)
    best = dict.fromkeys(cases, np.inf)
    for _ in range(repeats):
        for name, args in cases.items():
            best[name] = min(best[name], run(*args))
    return best


def main() -> None:
    plain = QuadrotorPlant("pelican")
    cfg = plain.config
    slung = SlungQuadrotorPlant(cfg, Cable(1.0, 0.3))
    detached = SlungQuadrotorPlant(cfg, dataclasses.replace(slung.cable, attached=False))
    x_plain = plain.hover_state((0.0, 0.0, 2.0))
    x_taut = slung.hover_state((0.0, 0.0, 2.0))
    x_free = detached.hover_state((0.0, 0.0, 2.0))

    def plant_run(plant, x0, warm=False):
        return _plant_run(plant, x0, 10 if warm else 100_000, 1e-3)

    cases = {"plain quadrotor (17 states)": (plain, x_plain),
             "slung, payload hanging taut (25)": (slung, x_taut),
             "slung, payload detached on the ground": (detached, x_free)}
    rows = best_of(cases, plant_run)
    print("plant alone: RK4 step + post-step, 1 kHz (best of 5 interleaved rounds)")
    base = rows["plain quadrotor (17 states)"]
    for name, sec in rows.items():
        print(f"  {name:40s} {sec * 1e9:8.0f} ns/step   x{sec / base:5.2f}")
    g = cfg.gravity

    def loop_run(plant, x0, thrust, warm=False):
        return _loop_run(plant, x0, thrust, 0.1 if warm else 10.0)

    loops = {"plain quadrotor": (plain, x_plain, cfg.total_mass() * g),
             "slung, payload hanging taut": (slung, x_taut, (cfg.total_mass() + 0.3) * g)}
    rows = best_of(loops, loop_run)
    print("closed loop through the engine (constant hover wrench, 500 Hz control, 50 Hz record)")
    base = rows["plain quadrotor"]
    for name, sec in rows.items():
        print(f"  {name:40s} {sec * 1e9:8.0f} ns/step   x{sec / base:5.2f}")


if __name__ == "__main__":
    main()
