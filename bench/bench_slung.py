"""Cost per physics step of the cable-payload plant (models.slung) against the plain quadrotor.

Two measurements, each the best of three runs in this process (after a warm-up that compiles):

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


def plant_seconds_per_step(plant, x0, n=200_000, dt=1e-3) -> float:
    """Seconds per RK4 step + post-step of ``plant`` from ``x0`` (rotor commands held)."""
    pp = plant.params()
    u = np.ascontiguousarray(x0[L.QX_ROTOR])
    _steps(plant.deriv, plant.post_step, x0.copy(), u, pp, 10, dt)  # compile
    best = np.inf
    for _ in range(3):  # the best of three: the machine is shared
        x = x0.copy()
        t = time.perf_counter()
        _steps(plant.deriv, plant.post_step, x, u, pp, n, dt)
        best = min(best, (time.perf_counter() - t) / n)
    return best


def loop_seconds_per_step(plant, x0, thrust, duration=20.0) -> float:
    """Seconds per physics step of a closed-loop flight through the engine."""
    ctrl = ConstantWrench([thrust, 0.0, 0.0, 0.0])
    simulate(plant, ctrl, HoverReference(tuple(x0[L.QX_POS])), x0, 0.1)  # compile / load
    best = np.inf
    for _ in range(3):  # the best of three: the machine is shared
        t = time.perf_counter()
        res = simulate(plant, ctrl, HoverReference(tuple(x0[L.QX_POS])), x0, duration)
        best = min(best, time.perf_counter() - t)
        assert res.outcome.ok, res.outcome
    return best / (duration * 1000)


def main() -> None:
    plain = QuadrotorPlant("pelican")
    cfg = plain.config
    slung = SlungQuadrotorPlant(cfg, Cable(1.0, 0.3))
    detached = SlungQuadrotorPlant(cfg, dataclasses.replace(slung.cable, attached=False))
    x_plain = plain.hover_state((0.0, 0.0, 2.0))
    x_taut = slung.hover_state((0.0, 0.0, 2.0))
    x_free = detached.hover_state((0.0, 0.0, 2.0))
    rows = [("plain quadrotor (17 states)", plant_seconds_per_step(plain, x_plain)),
            ("slung, payload hanging taut (25)", plant_seconds_per_step(slung, x_taut)),
            ("slung, payload detached on the ground", plant_seconds_per_step(detached, x_free))]
    print("plant alone: RK4 step + post-step, 1 kHz")
    base = rows[0][1]
    for name, s in rows:
        print(f"  {name:40s} {s * 1e9:8.0f} ns/step   x{s / base:5.2f}")
    g = cfg.gravity
    loops = [("plain quadrotor", loop_seconds_per_step(plain, x_plain, cfg.total_mass() * g)),
             ("slung, payload hanging taut",
              loop_seconds_per_step(slung, x_taut, (cfg.total_mass() + 0.3) * g))]
    print("closed loop through the engine (constant hover wrench, 500 Hz control, 50 Hz record)")
    base = loops[0][1]
    for name, s in loops:
        print(f"  {name:40s} {s * 1e9:8.0f} ns/step   x{s / base:5.2f}")


if __name__ == "__main__":
    main()
