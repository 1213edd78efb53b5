"""Wall time of one full mission flight per controller, after compilation.

For each packaged mission (pipe 64 s, ring 124 s, tray 76 s) and controller, prints the best of
five wall times of one `simulate` call (footprint clearance checked every physics step), the
real-time factor, and the cost of the world check (same flight without it).

Usage: ``python bench/bench_mission.py``
"""

from __future__ import annotations

import time

from blfquad.sim.simulate import simulate
from blfquad.studies import build_controller, flight_kwargs, load_mission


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
    kw = flight_kwargs(mission, build_controller(mission, name))

    def run(world):
        return simulate(**{**kw, "world": world})

    res = run(mission.world)
    wall = best_of(lambda: run(mission.world))
    bare = best_of(lambda: run(None))
    flown = float(res.t[-1]) if res.n else 0.0
    print(f"{mission.name:8s} {name:10s} {flown:9.1f} {wall * 1e3:10.1f} "
          f"{flown / wall:12.0f} {bare * 1e3:19.1f}  {res.outcome.kind.value}")


def main() -> None:
    print(f"{'mission':8s} {'controller':10s} {'flown [s]':>9s} {'wall [ms]':>10s} "
          f"{'x real time':>12s} {'without world [ms]':>19s}  outcome")
    tuned = {"nominal": {"mass": 1.345}, "gains": {"rsb": {"eps_p": 0.5}}}
    for mission, names in ((load_mission("pipe", tuned), ("rsb", "smc", "geometric")),
                           (load_mission("ring", tuned), ("rsb", "smc", "geometric")),
                           (load_mission("tray"), ("fsblf", "smc"))):
        for name in names:
            bench_flight(mission, name)


if __name__ == "__main__":
    main()
