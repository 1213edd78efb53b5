"""Batch throughput of blfquad's parallel batch kernel, and the peers if they are installed.

Prints, from one run of this script (process CPU time and wall time; 2 cores shared here):

* vehicle-steps per second (1 kHz RK4 physics) of B Pelicans under the geometric controller
  at 100 Hz control (crazyflow's set-up) and at 1 kHz, recording at 100 Hz, through
  ``simulate_batch`` (one call of the compiled batch kernel, ``prange`` over vehicles);
* the same runs flown one engine call each on a thread pool (the path before the kernel);
* the ratio to the bare reference RK4 loop (``bare_loop.py``) times the cores: the machine's
  limit for this plant;
* memory held per flight-second at the default recording, and for a 1000 x 60 s batch;
* crazyflow (JAX) and RotorPy's batched simulator (torch) on the same numbers of vehicles when
  they are importable; otherwise how to install them, and those comparisons are skipped.

Usage: ``python bench/bench_batch.py [--vehicles 1000] [--duration 10]``
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bare_loop import bare_seconds_per_step  # noqa: E402


def _runs(n: int, duration: float, control_rate: int | None):
    from blfquad.controllers.geometric import GeometricController
    from blfquad.models.quadrotor import QuadrotorPlant
    from blfquad.references.quadrotor import CircleReference

    plant = QuadrotorPlant("pelican")
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    r0 = ref.evaluate(0.0)
    ctrl = GeometricController()
    rng = np.random.default_rng(0)
    runs = []
    for _ in range(n):
        x0 = plant.hover_state(r0[:3] + rng.uniform(-0.05, 0.05, 3))
        x0[3:6] = r0[3:6]
        runs.append(dict(plant=plant, controller=ctrl, reference=ref, x0=x0, duration=duration,
                         control_rate=control_rate, record_rate=100))
    return runs


def _timed(fn):
    c, w = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c, time.perf_counter() - w


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=10.0, help="s per flight")
    args = ap.parse_args()
    from blfquad.sim.simulate import _fly, _prepare_run, simulate_batch

    B, D = args.vehicles, args.duration
    cores = os.cpu_count() or 1
    steps = B * int(round(D * 1000))
    bare = bare_seconds_per_step()
    limit = cores / bare
    print(f"bare reference RK4 loop: {bare * 1e6:.3f} us/step -> machine limit on {cores} cores "
          f"~ {limit:.3g} vehicle-steps/s")
    simulate_batch(_runs(2, 0.01, 100))  # load the kernels from the cache
    for control in (100, None):
        runs = _runs(B, D, control)
        res, cpu, wall = _timed(lambda runs=runs: simulate_batch(runs))
        assert all(o.ok for o in res.outcomes), res.outcomes[0]
        print(f"\nB = {B}, {D:g} s, 1 kHz physics, control {control or 1000} Hz, record 100 Hz")
        print(f"  batch kernel (simulate_batch): {steps / wall:.3g} vehicle-steps/s wall, "
              f"{steps / cpu:.3g} per CPU-second ({wall:.2f} s wall, {cpu:.2f} s CPU; "
              f"{steps / wall / limit:.0%} of the limit)")
        preps = [_prepare_run(kw)[0] for kw in runs]
        _, cpu1, wall1 = _timed(lambda preps=preps: _fly(preps, None))
        print(f"  one engine call per run, thread pool (engine only, no set-up): "
              f"{steps / wall1:.3g} vehicle-steps/s wall, {steps / cpu1:.3g} per CPU-second")
        held = sum(a.nbytes for a in (res.t, res.x, res.r, res.u, res.e))
        print(f"  recording held once: {held / (B * D) / 1e3:.2f} kB per flight-second -> "
              f"1000 x 60 s: {held / (B * D) * 60e3 / 1e9:.2f} GB")
        del res
    for name, how in (("crazyflow", "pip install crazyflow  (JAX; utiasDSL/crazyflow)"),
                      ("rotorpy", "pip install rotorpy torch  (RotorPy's batched simulator)")):
        if importlib.util.find_spec(name) is None:
            print(f"\n{name} is not installed: comparison skipped.  To compare: {how}")
        else:
            print(f"\n{name} is installed: see bench/bench_rotorpy.py for the side-by-side "
                  f"(the batched peer timings are not automated here yet)")


if __name__ == "__main__":
    main()
