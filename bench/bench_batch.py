"""Batch throughput of blfquad's parallel batch kernel, and the peers if they are installed.

Prints, from one run of this script (process CPU time and wall time; 2 cores shared here):

* vehicle-steps per second (1 kHz RK4 physics; the least CPU time of ``--repeats`` interleaved
  rounds) of B Pelicans under the geometric controller
  at 100 Hz control (crazyflow's set-up) and at 1 kHz, recording at 100 Hz, through
  ``simulate_batch``: its default, one call of the block kernel (``run_blocks``: the plant
  integrated across structure-of-arrays blocks of vehicles, ``prange`` over blocks), and with
  ``blocks=False`` the batch kernel that flies one vehicle at a time (``run_batch``); the two
  kernels' recordings are checked equal bit for bit;
* the same runs flown one engine call each on a thread pool (the path before the kernel);
* the ratio to the bare reference RK4 loop (``bare_loop.py``, one vehicle at a time) times the
  cores; the cost of blfquad's own plant under the engine's RK4 with nothing else, one vehicle
  at a time (``plant_seconds_per_step``: the ceiling of any flight of it in ``run_batch``) and
  as one block (``block_plant_seconds_per_step``: the ceiling of a block flight);
* memory held per flight-second at the default recording, and the peak resident memory of a
  1000 x 60 s batch flown at ``simulate``'s defaults (1 kHz physics and control, 100 Hz
  recording) in a fresh process (``--no-memory`` skips it: about 40 s on 2 cores);
* crazyflow (JAX) on the same number of vehicles, physics and control rates, and the ratio, when
  it is importable; otherwise how to install it, and the comparison is skipped (RotorPy's
  batched simulator: ``bench_rotorpy.py``).

With ``--default-rule`` (only this): small batches on this machine's cores, blocks against one
vehicle at a time by batch size, wall time, and which the default (``simulate.block_min_runs``)
takes.

Usage: ``python bench/bench_batch.py [--vehicles 1000] [--duration 10] [--repeats 3]
[--no-memory] [--default-rule]``
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import time

# crazyflow needs scipy's array API, which must be chosen before scipy is first imported
os.environ.setdefault("SCIPY_ARRAY_API", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from bare_loop import (  # noqa: E402
    bare_seconds_per_step,
    block_plant_seconds_per_step,
    plant_seconds_per_step,
)

from blfquad.layout import SOA_BLOCK  # noqa: E402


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
    ap.add_argument("--repeats", type=int, default=3, help="rounds of each kernel")
    ap.add_argument("--no-memory", action="store_true",
                    help="skip the 1000 x 60 s peak-memory run")
    ap.add_argument("--default-rule", action="store_true",
                    help="only: small batches as blocks and one vehicle at a time, by size")
    ap.add_argument("--memory-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_child:
        return _memory_child()
    if args.default_rule:
        return _default_rule(args.duration, max(args.repeats, 7))
    from blfquad.sim.simulate import RunSpec, _fly, prepare, simulate_batch

    B, D = args.vehicles, args.duration
    cores = os.cpu_count() or 1
    steps = B * int(round(D * 1000))
    bare = bare_seconds_per_step()
    limit = cores / bare
    print(f"bare reference RK4 loop: {bare * 1e6:.3f} us/step -> on {cores} cores "
          f"~ {limit:.3g} vehicle-steps/s (the 'limit' below: one vehicle at a time)")
    plant_step = plant_seconds_per_step()
    print(f"blfquad's Pelican plant under the engine's RK4 alone (direct calls, nothing else): "
          f"{plant_step * 1e6:.3f} us/step = {plant_step / bare:.2f}x the bare loop -> at most "
          f"{1 / plant_step:.3g} vehicle-steps per CPU-second for any flight of this plant "
          f"one vehicle at a time")
    block_step = block_plant_seconds_per_step()
    print(f"the same plant as structure-of-arrays blocks of {SOA_BLOCK} (the block kernel's "
          f"integration alone): {block_step * 1e9:.1f} ns per vehicle-step = "
          f"{plant_step / block_step:.2f}x cheaper -> at most {1 / block_step:.3g} per CPU-second "
          f"for a block flight")
    for blocks in (True, False):  # load the kernels from the cache
        simulate_batch(_runs(2, 0.01, 100), blocks=blocks)
    ours: dict[str, float] = {}
    aos: dict[str, float] = {}
    kernels = ((None, f"structure-of-arrays blocks of {SOA_BLOCK} (simulate_batch's default, "
                      f"run_blocks)"),
               (False, "one vehicle at a time (blocks=False, run_batch)"))
    for control in (100, None):
        runs = _runs(B, D, control)
        print(f"\nB = {B}, {D:g} s, 1 kHz physics, control {control or 1000} Hz, record 100 Hz; "
              f"{args.repeats} rounds, the kernels interleaved (the first batch of a process "
              f"also pays the system's first touch of its recording)")
        times: dict = {b: [] for b, _ in kernels}
        first = None
        for _ in range(args.repeats):
            for blocks, _label in kernels:
                res, cpu, wall = _timed(lambda runs=runs, b=blocks: simulate_batch(runs,
                                                                                 blocks=b))
                assert all(o.ok for o in res.outcomes), res.outcomes[0]
                if first is None:
                    first = res
                else:  # the two kernels' recordings, bit for bit
                    assert np.array_equal(first.x, res.x) and np.array_equal(first.u, res.u)
                times[blocks].append((cpu, wall))
                del res
        for blocks, label in kernels:
            cpu, wall = min(times[blocks])
            worst = max(c for c, _ in times[blocks])
            if control == 100:  # crazyflow's set-up
                (ours if blocks is None else aos).update(wall=steps / wall, cpu=steps / cpu)
            print(f"  {label}: {steps / wall:.3g} vehicle-steps/s wall, {steps / cpu:.3g} per "
                  f"CPU-second ({wall:.2f} s wall, {cpu:.2f} s CPU, the least of the rounds; "
                  f"{steps / worst:.3g} per CPU-second in the dearest; {steps / wall / limit:.0%} "
                  f"of the limit)")
        print("  the two kernels' recorded states and commands: bit-identical")
        preps = [prepare(RunSpec(**kw)) for kw in runs]
        _, cpu1, wall1 = _timed(lambda preps=preps: _fly(preps, None))
        print(f"  one engine call per run, thread pool (engine only, no set-up): "
              f"{steps / wall1:.3g} vehicle-steps/s wall, {steps / cpu1:.3g} per CPU-second")
        # the reference is not held: each run evaluates it on demand (``SimResult.r``)
        held = sum(a.nbytes for a in (first.t, first.x, first.u, first.e))
        print(f"  recording held once: {held / (B * D) / 1e3:.2f} kB per flight-second -> "
              f"1000 x 60 s: {held / (B * D) * 60e3 / 1e9:.2f} GB")
        del first
    if not args.no_memory:
        out = subprocess.run([sys.executable, __file__, "--memory-child"], check=True,
                             capture_output=True, text=True).stdout.split()
        base, peak, wall = (float(v) for v in out[-3:])
        print(f"\n1000 x 60 s at simulate()'s defaults, fresh process: peak resident memory "
              f"{peak / 1e9:.2f} GB ({(peak - base) / 1e9:.2f} GB above the loaded process; "
              f"target 2 GB), flown in {wall:.0f} s")
    if importlib.util.find_spec("crazyflow") is None:
        print("\ncrazyflow is not installed: comparison skipped.  To compare (in a separate "
              "environment if you like): pip install crazyflow==0.4.0  "
              "(JAX; learnsyslab/crazyflow)")
    else:
        cf = _crazyflow(B, D, args.repeats)
        print(f"\ncrazyflow {cf['version']} (JAX, CPU), B = {B}, {D:g} s, first-principles "
              f"dynamics, RK4 at 1 kHz, state control at 100 Hz:")
        print(f"  {cf['wall']:.3g} drone-steps/s wall, {cf['cpu']:.3g} per CPU-second "
              f"(the least of {args.repeats} rounds; compile excluded: {cf['compile']:.1f} s)")
        print(f"  blfquad / crazyflow, same B, physics and control rates: "
              f"{ours['wall'] / cf['wall']:.2f}x wall, "
              f"{ours['cpu'] / cf['cpu']:.2f}x per CPU-second (target >= 5x per CPU-second); "
              f"one vehicle at a time {aos['cpu'] / cf['cpu']:.2f}x per CPU-second, and its "
              f"plant's RK4 alone would be {1 / plant_step / cf['cpu']:.2f}x; a block flight's "
              f"integration alone {1 / block_step / cf['cpu']:.2f}x")
    if importlib.util.find_spec("rotorpy") is None or importlib.util.find_spec("torch") is None:
        print("\nRotorPy's batched simulator needs rotorpy and torch: comparison skipped.  "
              "To compare: bench/bench_rotorpy_batch.py says how to make a peer environment")
    else:
        print("\nrotorpy and torch are installed: bench/bench_rotorpy_batch.py times RotorPy's "
              "batched simulator side by side")


def _default_rule(duration: float, rounds: int) -> None:
    """Batches of 8 to 128 geometric runs through ``simulate_batch`` on the machine's cores as
    blocks and one vehicle at a time (wall time, medians of ``rounds`` interleaved calls), and
    the kernel ``simulate.block_min_runs`` chooses for each."""
    from blfquad.sim.simulate import block_min_runs, simulate_batch

    cores = os.cpu_count() or 1
    least = block_min_runs()
    print(f"{duration:g} s geometric runs, control 1 kHz, on {cores} cores: wall ms, medians of "
          f"{rounds} interleaved calls (load {os.getloadavg()[0]:.1f}); the default flies blocks "
          f"from {least} runs")
    for n in (8, 16, 32, 48, 64, 128):
        runs = _runs(n, duration, None)
        times: dict[bool, list[float]] = {True: [], False: []}
        for blocks in times:
            simulate_batch(runs, blocks=blocks)
        for _ in range(rounds):
            for blocks in times:
                fly = lambda b=blocks, r=runs: simulate_batch(r, blocks=b)  # noqa: E731
                times[blocks].append(_timed(fly)[2])
        blk, veh = (float(np.median(times[b])) for b in (True, False))
        takes = "blocks" if n >= least else "one at a time"
        right = (n >= least) == (blk < veh)
        print(f"  {n:4d} runs: blocks {blk * 1e3:7.1f}, one vehicle at a time {veh * 1e3:7.1f} "
              f"= blocks {veh / blk:.2f}x as fast; the default takes {takes}"
              f"{'' if right else ' (the slower here)'}")


def _memory_child() -> None:
    """Print the resident memory (bytes) before and at the peak of a 1000 x 60 s batch at
    ``simulate``'s defaults, and its wall time (s)."""
    import resource

    from blfquad.sim.simulate import simulate_batch

    simulate_batch(_runs(2, 0.01, None))  # load the kernels
    with open("/proc/self/statm") as f:
        base = int(f.read().split()[1]) * resource.getpagesize()
    runs = _runs(1000, 60.0, None)
    for kw in runs:
        del kw["record_rate"]  # the default (100 Hz)
    t = time.perf_counter()
    res = simulate_batch(runs)
    wall = time.perf_counter() - t
    assert all(o.ok for o in res.outcomes), res.outcomes[0]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # kB on Linux
    print(base, peak, wall)


def _crazyflow(B: int, D: float, repeats: int) -> dict:
    """Drone-steps per second of crazyflow's batched simulator at our batch's set-up: ``B``
    worlds of one drone, first-principles dynamics, RK4 at 1 kHz, its state controller at
    100 Hz commanded to hover (its cost does not depend on the set-point), ``D`` s; the least
    CPU time of ``repeats`` rounds."""
    from importlib.metadata import version

    from crazyflow import Control, Sim
    from crazyflow.dynamics import Dynamics
    from crazyflow.sim.integration import Integrator

    sim = Sim(n_worlds=B, n_drones=1, dynamics=Dynamics.first_principles, control=Control.state,
              integrator=Integrator.rk4, freq=1000, state_freq=100, attitude_freq=1000,
              body_rate_freq=1000, force_torque_freq=1000)
    cmd = np.zeros((B, 1, 16))
    cmd[..., 2] = 1.0
    cmd[..., 12] = 1.0  # quaternion (x, y, z, w): level
    n_ctrl = int(round(D * 100))

    def fly(n):
        for _ in range(n):
            sim.state_control(cmd)
            sim.step(10)
        np.asarray(sim.data.states.pos)  # wait for JAX's asynchronous dispatch

    _, _, compile_s = _timed(lambda: fly(2))
    rounds = []
    for _ in range(repeats):  # the least of the rounds, as ours
        sim.reset()
        rounds.append(_timed(lambda: fly(n_ctrl))[1:])
    cpu, wall = min(rounds)
    steps = B * n_ctrl * 10
    return dict(version=version("crazyflow"), wall=steps / wall, cpu=steps / cpu,
                compile=compile_s)

if __name__ == "__main__":
    main()
