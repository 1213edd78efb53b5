"""Cost of the pipe mission's world check per call, through the engine's function pointer and
called directly (issue #29).

The engine receives the world check as a first-class function (``FunctionType(WORLD_SIG)``,
role ``world``) and calls it once per physics step.  This bench times, in one process, two
compiled loops over the same ``M`` states recorded along the pipe mission (the designed RSB's
flight, every physics step): one calls ``world_clearance`` directly, one through a
``FunctionType`` argument as ``run_loop`` does.  Repeats are interleaved; the min and median over
rounds of the ns per call are printed, and the ratio of the two from the same run.

Usage: ``python bench/bench_world_check.py [--rounds N]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit
from numba.core.types import FunctionType

from blfquad.scenarios.world import world_clearance
from blfquad.sim.engine import WORLD_SIG, role_address
from blfquad.sim.scratch import borrowed


@njit(cache=True)
def _direct(xs, wp, clearance, reps):
    acc = 0
    for _ in range(reps):
        for k in range(xs.shape[0]):
            acc += world_clearance(0.0, xs[k], wp, clearance)
    return acc


@njit(cache=True)
def _pointer(fn, xs, wp, clearance, reps):
    """``fn`` arrives and is called as the engine's role is (a first-class function of
    ``WORLD_SIG``, its arrays borrowed: ``run_loop``)."""
    acc = 0
    for _ in range(reps):
        for k in range(xs.shape[0]):
            acc += fn(0.0, borrowed(xs[k]), borrowed(wp), borrowed(clearance))
    return acc


class _Pointer:
    """The engine's role object typed as its record field is: ``FunctionType(WORLD_SIG)``."""

    _numba_type_ = FunctionType(WORLD_SIG)

    def __init__(self, role):
        self.role = role

    def __wrapper_address__(self) -> int:
        return self.role.__wrapper_address__()


def _states():
    """States along the pipe mission's reference (level, at rest in attitude), one per physics
    step, and its packed world."""
    from blfquad import layout as L
    from blfquad.studies import load_mission

    mission = load_mission("pipe")
    ts = np.arange(0.0, mission.spec.duration, 1.0 / mission.spec.rates.physics)
    xs = np.zeros((ts.size, L.QX_N))
    for k, t in enumerate(ts):
        xs[k, :3] = mission.reference.evaluate(t)[:3]
    xs[:, L.QX_Q0] = 1.0
    return xs, mission.world.params(mission.vehicle), len(mission.world.obstacles)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    xs, wp, n_obs = _states()
    clearance = np.full(n_obs, np.inf)
    _direct(xs[:10], wp, clearance, 1)
    fn = _Pointer(role_address(world_clearance, "world"))  # as the engine's records hold it
    _pointer(fn, xs[:10], wp, clearance, 1)
    reps = 1  # one pass, clearances from +inf: the running minimum as a flight builds it
    times: dict[str, list[float]] = {"direct": [], "pointer": []}
    for _ in range(args.rounds):
        for name in times:
            clearance[:] = np.inf
            t0 = time.process_time_ns()
            if name == "direct":
                _direct(xs, wp, clearance, reps)
            else:
                _pointer(fn, xs, wp, clearance, reps)
            times[name].append((time.process_time_ns() - t0) / (reps * xs.shape[0]))
    print(f"pipe world check over {xs.shape[0]} recorded states, {args.rounds} interleaved rounds "
          f"(CPU ns per call, min / median):")
    for name, ts in times.items():
        print(f"  {name:8s}: {min(ts):6.1f} / {statistics.median(ts):6.1f} ns")
    print(f"  pointer / direct: {min(times['pointer']) / min(times['direct']):.2f}x (min), "
          f"{statistics.median(times['pointer']) / statistics.median(times['direct']):.2f}x "
          f"(median)")


if __name__ == "__main__":
    main()
