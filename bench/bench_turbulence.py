"""What Dryden turbulence costs per physics step: one mission flown with and without it.

For the pipe mission (64 s at 1 kHz physics) flown by the geometric controller (it does not stop
at a bound, so the flights cover the whole horizon), prints the best of seven wall times of one
``simulate`` call without turbulence, with a turbulence table of zeros (the same flight, bit for
bit, with all of the turbulence's work: its cost alone) and with ``[wind] kind = "dryden"``
(moderate: another trajectory), the cost per physics step of each, the ratios, and the part of
the turbulent flight spent drawing its table (``Dryden.table``, in ``prepare``).  The flights are
timed alternately in one process, so the ratios are measured in one run on one machine state.
Then the plant derivative alone (four calls per RK4 step) in a compiled loop of a million calls,
with and without the table, alternately: the part of the step that the turbulence changes,
without the controller's and sensor's costs.  Times are the calling thread's CPU time
(``time.thread_time``): on a shared machine, wall time also counts the other processes' turns.

Usage: ``python bench/bench_turbulence.py [--intensity light|moderate|severe] [--controller NAME]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from blfquad import layout as L
from blfquad.models.quadrotor import QuadrotorPlant, quadrotor_deriv
from blfquad.models.turbulence import Dryden, append_turbulence, turbulence_rng
from blfquad.sim.simulate import simulate
from blfquad.studies import build_controller, flight_kwargs, load_mission

#: the calling thread's CPU time: ``simulate`` with one worker and the compiled loop below run in
#: it, and other processes on a loaded machine do not enter it (wall time would count their turns)
_clock = time.thread_time


@njit(cache=True)
def _deriv_loop(n, dt, x, w, pp, out):
    s = 0.0
    for i in range(n):
        quadrotor_deriv(i * dt, x, w, pp, out)
        s += out[3]
    return s


def deriv_cost(plant, pp, repeats: int, n: int = 1_000_000) -> float:
    """Best wall time (ns) of one ``quadrotor_deriv`` call at hover, times advancing by 0.25 ms
    (an RK4 step's stages at 1 kHz)."""
    x = plant.hover_state((0.0, 0.0, 1.5))
    x[L.QX_VEL] = (1.0, 0.5, 0.0)
    w = x[L.QX_ROTOR].copy()
    out = np.empty(L.QX_N)
    _deriv_loop(10, 2.5e-4, x, w, pp, out)
    best = float("inf")
    for _ in range(repeats):
        t = _clock()
        _deriv_loop(n, 2.5e-4, x, w, pp, out)
        best = min(best, _clock() - t)
    return best / n * 1e9


class _Zeros(Dryden):
    """The mission's turbulence with every table row 0: the plant does all the turbulence's work
    (the branch, the interpolation, the sum) but flies the calm flight, bit for bit."""

    def table(self, rng, duration):
        return np.zeros((self.rows(duration), 3))


def _timed(kws: dict, repeats: int) -> dict:
    """Best wall time (s) of one ``simulate`` call per entry of ``kws``, timed alternately."""
    best = {name: float("inf") for name in kws}
    for _ in range(repeats):  # alternate: all see the same machine state
        for name, kw in kws.items():
            t = _clock()
            simulate(**kw)
            best[name] = min(best[name], _clock() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--intensity", default="moderate", choices=("light", "moderate", "severe"))
    ap.add_argument("--controller", default="geometric")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    calm = load_mission("pipe")
    gusty = load_mission("pipe", {"wind": {"kind": "dryden", "intensity": args.intensity}})
    kws = {name: flight_kwargs(m, build_controller(m, args.controller))
           for name, m in (("without", calm), ("with", gusty))}
    d = gusty.turbulence
    zero_plant = QuadrotorPlant(calm.vehicle, turbulence=_Zeros(d.w20, d.altitude, d.airspeed,
                                                                d.heading))
    kws["zeros"] = dict(kws["without"], plant=zero_plant)
    results = {name: simulate(**kw) for name, kw in kws.items()}  # compile, and the outcomes
    assert np.array_equal(results["zeros"].x, results["without"].x), "a zero table changed it"
    best = _timed(kws, args.repeats)
    duration = gusty.spec.duration
    d.table(turbulence_rng(0), duration)
    table = float("inf")
    for _ in range(args.repeats):
        t = _clock()
        d.table(turbulence_rng(0), duration)
        table = min(table, _clock() - t)
    rate = gusty.spec.rates.physics
    print(f"pipe, {args.controller}, {duration:g} s at {rate} Hz physics; turbulence "
          f"{args.intensity}: W20 {d.w20:.2f} m/s, sigma {tuple(round(s, 3) for s in d.sigma)} "
          f"m/s, V {d.speed:.2f} m/s, table {d.rows(duration)} rows at {d.rate} Hz "
          f"({d.rows(duration) * 3 * 8 / 1024:.0f} KiB)")
    print(f"{'flight':8s} {'steps':>7s} {'cpu [ms]':>10s} {'ns/step':>8s}  outcome")
    per = {}
    for name, res in results.items():
        steps = round((float(res.t[-1]) if res.n else 0.0) * rate)
        per[name] = best[name] / max(steps, 1) * 1e9
        print(f"{name:8s} {steps:7d} {best[name] * 1e3:10.1f} {per[name]:8.1f}  "
              f"{res.outcome.kind.value}")
    print(f"same flight, table of zeros / without (the turbulence's own cost per physics "
          f"step): {per['zeros'] / per['without']:.3f}")
    print(f"turbulent flight / without per physics step: {per['with'] / per['without']:.3f} "
          f"(another trajectory: the controller's and world's work differ too); drawing the "
          f"table: {table * 1e3:.2f} ms of the {best['with'] * 1e3:.1f} ms flight")
    plant = calm.plant
    pp = plant.params()
    pp_t = append_turbulence(pp, d.table(turbulence_rng(0), duration), d.rate, 0.0)
    cost = {"without": float("inf"), "with": float("inf")}
    for _ in range(3):  # alternate
        for name, p in (("without", pp), ("with", pp_t)):
            cost[name] = min(cost[name], deriv_cost(plant, p, max(1, args.repeats // 3)))
    print(f"plant derivative alone: {cost['without']:.1f} ns without, {cost['with']:.1f} ns "
          f"with turbulence (ratio {cost['with'] / cost['without']:.3f}); 4 calls per physics "
          f"step: {4 * (cost['with'] - cost['without']):+.1f} ns per step")


if __name__ == "__main__":
    main()
