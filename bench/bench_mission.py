"""Wall time of one full mission flight per controller, after compilation.

For each packaged mission (pipe 64 s, ring 124 s, tray 76 s) and controller, prints the best of
five wall times of one `simulate` call (footprint clearance checked every physics step), the
real-time factor, and the cost of the world check (same flight without it).

Usage: ``python bench/bench_mission.py``
"""

from __future__ import annotations

import time

from blfquad.studies import load_mission as load_scenario
from blfquad.studies import load_mission as load_tray
from blfquad.sim.simulate import simulate


def best_of(fn, n=5):
    fn()
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out)


def bench_flight(mission, name: str) -> None:
    """Time one mission flown by controller ``name``, with and without the world; print a row."""
    ctrl = mission.controller(name)
    kw = dict(events=mission.events, bounds=mission.bounds_for(ctrl),
              sensor=mission.sensor(), seed=0, **mission.rates())

    def run(world):
        return simulate(mission.plant, ctrl, mission.reference, mission.x0(),
                        mission.spec.duration, world=world, **kw)

    res = run(mission.world)
    wall = best_of(lambda: run(mission.world))
    bare = best_of(lambda: run(None))
    flown = float(res.t[-1]) if res.n else 0.0
    print(f"{mission.name:8s} {name:10s} {flown:9.1f} {wall * 1e3:10.1f} "
          f"{flown / wall:12.0f} {bare * 1e3:19.1f}  {res.outcome.kind.value}")


def main() -> None:
    print(f"{'mission':8s} {'controller':10s} {'flown [s]':>9s} {'wall [ms]':>10s} "
          f"{'x real time':>12s} {'without world [ms]':>19s}  outcome")
    for mission, names in ((load_scenario("pipe", {"gains": {"rsb": {"mass": 1.33}}}),
                            ("rsb", "smc", "geometric")),
                           (load_scenario("ring", {"gains": {"rsb": {"mass": 1.33}}}),
                            ("rsb", "smc", "geometric")),
                           (load_tray("tray"), ("fsblf", "smc"))):
        for name in names:
            bench_flight(mission, name)


if __name__ == "__main__":
    main()
