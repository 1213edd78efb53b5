"""Throughput of a Monte Carlo campaign over the pipe mission, against the same runs one by one.

Prints, for the packaged ``pipe`` campaign (64 s mission, 1 kHz physics, 500 Hz control, every
parameter of ``campaigns/data/pipe.toml`` varied) and one controller:

* the campaign's throughput in vehicle-steps per second (physics steps actually flown, summed over
  the runs, over the wall time of :func:`blfquad.campaigns.run_campaign`, worker start-up,
  Parquet writing and all), its flights per second and what that means for 2000 runs;
* the same runs flown one by one through the single-run API (:func:`blfquad.simulate`) in this
  process, with the inputs already built (only the ``simulate`` calls are timed, so the
  comparison flatters the one-by-one loop), and the speed-up of the campaign over it;
* the compiled engine's own CPU time per physics step in those one-by-one flights (only the
  engine calls, set-up and result excluded), against the bare reference RK4 loop
  (``bare_loop.py``) measured in the same process, and the same with one thing changed at a
  time (no world check, a perfect sensor, control at 250 Hz, the geometric controller), beside
  the plant's RK4 alone and the most two cores can fly at the mission's cost;
* for scale, the naive loop that rebuilds the mission (``load_scenario``) for every run, timed on
  a few runs.

The rows of the campaign and of the one-by-one flights are checked to be the same runs (equal
outcomes and peak ratios).  Usage::

    python bench/bench_campaign.py [--runs 200] [--controller rsb] [--workers N]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(__file__))
from bare_loop import bare_seconds_per_step, plant_seconds_per_step  # noqa: E402


class EngineClock:
    """Wraps the compiled engine that :func:`blfquad.simulate` calls: sums the process CPU time
    of its calls and the physics steps they flew (a run flown again after its first noise part
    counts both flights)."""

    def __init__(self, engine):
        self.engine = engine
        self.loop = engine.compiled_loop()
        self.cpu = 0.0
        self.steps = 0

    def __enter__(self):
        self._saved = self.engine.compiled_loop
        self.engine.compiled_loop = lambda: self
        return self

    def __exit__(self, *exc):
        self.engine.compiled_loop = self._saved

    def __call__(self, *args):
        t = time.process_time()
        n = self.loop(*args)
        self.cpu += time.process_time() - t
        self.steps += int(args[-1].info[self.engine.INFO_STEP])
        return n

    @property
    def per_step(self) -> float:
        return self.cpu / max(self.steps, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--controller", default="rsb")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--naive-runs", type=int, default=5)
    args = ap.parse_args()

    import numpy as np

    from blfquad.campaigns import LocalExecutor, load_campaign, run_campaign, run_seed
    from blfquad.campaigns.flight import Flyer
    from blfquad.campaigns.runner import warm_up
    from blfquad.sim.simulate import simulate, simulate_many
    from blfquad.studies import load_mission as load_scenario
    from blfquad.studies.controllers import build_controller

    campaign = load_campaign("pipe", changes={"runs": args.runs,
                                              "controllers": [args.controller]})
    warm_up(campaign)  # compile once (or load Numba's cache) before anything is timed
    m = campaign.mission
    executor = LocalExecutor(args.workers)
    print(f"pipe campaign: {args.runs} runs of {args.controller}, {m.spec.duration:g} s mission at "
          f"{m.spec.rates.physics} Hz physics / {m.spec.rates.control} Hz control, "
          f"{len(campaign.spec.vary)} varied parameters; {executor.description} on "
          f"{os.cpu_count()} cores (load average before: {os.getloadavg()[0]:.2f})")

    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as out:
        report = run_campaign(campaign, out, executor=executor, progress=False)
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers, reaped at the end
    worker_cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    assert report.complete, report.failures
    table = report.table
    steps = report.physics_steps
    rate = report.steps_per_second
    kinds = dict(zip(*np.unique(table.column("outcome").to_pylist(), return_counts=True)))
    print(f"\ncampaign: {report.flown} flights, {steps:,} physics steps in {report.wall_s:.2f} s "
          f"-> {rate:,.0f} vehicle-steps/s, {report.flown / report.wall_s:.1f} flights/s "
          f"(outcomes: {', '.join(f'{k} {v}' for k, v in kinds.items())})")
    steady = report.wall_s - report.first_s
    print(f"  of which {report.first_s:.2f} s until the first flight was done (worker start-up: "
          f"imports, mission, Numba cache); after it: {steps / steady:,.0f} vehicle-steps/s")
    print(f"  the workers used {worker_cpu:.1f} CPU-s for it ({steps / worker_cpu:,.0f} "
          f"vehicle-steps per CPU-second, start-up included); on {executor.workers} otherwise "
          f"idle cores that is {executor.workers * steps / worker_cpu:,.0f} vehicle-steps/s")
    full = 2000 * m.spec.duration * m.spec.rates.physics
    print(f"  2000 full-length runs ({full:,.0f} steps) at this rate: {full / rate / 60:.1f} min "
          f"(runs that stop at a violation are shorter, so this is an upper bound)")

    flyer = Flyer(campaign)
    setups = [flyer.setup(run_seed(campaign.spec.seed, i)) for i in range(args.runs)]
    t = time.perf_counter()
    results = [simulate(controller=flyer.controller(args.controller, s), **s.kwargs)
               for s in setups]
    seq = time.perf_counter() - t
    same = all(r.outcome.kind.value == o and float(np.max(r.peak_ratio)) == p
               for r, o, p in zip(results, table.column("outcome").to_pylist(),
                                  table.column("max_peak_ratio").to_pylist()))
    print(f"\none by one through simulate() in one process: {seq:.2f} s -> "
          f"{steps / seq:,.0f} vehicle-steps/s (same runs as the campaign's rows: {same})")
    print(f"speed-up of the campaign over one by one: {seq / report.wall_s:.2f}x")
    from blfquad.sim import engine

    bare = bare_seconds_per_step()
    # one thing changed at a time: what each part of the flight costs per physics step
    variants = {"mission": {}, "without the world check": dict(world=None),
                "a perfect sensor": dict(sensor=None), "control at 250 Hz": dict(control_rate=250)}
    clocks = {}
    for label, change in variants.items():
        with EngineClock(engine) as clock:
            for s in setups:
                simulate(controller=flyer.controller(args.controller, s),
                         **dict(s.kwargs, **change))
        clocks[label] = clock
    with EngineClock(engine) as clock:
        for s in setups:
            simulate(controller=flyer.controller("geometric", s), **s.kwargs)
    clocks["the geometric controller"] = clock
    c, w = clocks["mission"], clocks["without the world check"]
    print(f"engine per physics step in these flights (CPU time of the engine calls only): "
          f"{c.per_step * 1e6:.3f} us = {c.per_step / bare:.2f}x the bare RK4 loop "
          f"({bare * 1e6:.3f} us, bench/bare_loop.py, same process); without the world check "
          f"{w.per_step * 1e6:.3f} us = {w.per_step / bare:.2f}x (flights without a world can "
          f"last longer: {w.steps:,} steps against {c.steps:,})")
    others = "; ".join(f"{k} {v.per_step * 1e6:.3f} us" for k, v in clocks.items()
                       if k not in ("mission", "without the world check"))
    print(f"  one change at a time: {others}; blfquad's plant under RK4 alone "
          f"{plant_seconds_per_step() * 1e6:.3f} us")
    print(f"  at the mission's cost, {executor.workers} cores fly at most "
          f"{executor.workers / c.per_step:,.0f} vehicle-steps/s (engine only, no start-up)")
    runs = [dict(controller=flyer.controller(args.controller, s), **s.kwargs)
            for s in setups]
    t = time.perf_counter()
    simulate_many(runs)
    many = time.perf_counter() - t
    print(f"the same runs through simulate_many in this process (the batch kernel where runs "
          f"share one set-up, else threads): {many:.2f} s -> {steps / many:,.0f} vehicle-steps/s")

    if args.naive_runs:
        overrides = campaign.spec.overrides
        t = time.perf_counter()
        for s in setups[:args.naive_runs]:
            mission = load_scenario("pipe", overrides)  # what a hand-written loop tends to do
            kw = dict(s.kwargs, reference=mission.reference, world=mission.world)
            simulate(controller=build_controller(mission, args.controller), **kw)
        naive = (time.perf_counter() - t) / args.naive_runs
        print(f"naive loop rebuilding the mission for every run: {naive * 1e3:.0f} ms per run "
              f"vs {seq / args.runs * 1e3:.0f} ms -> the campaign is "
              f"{naive * args.runs / report.wall_s:.2f}x faster than that")
    print("\nfor scale (figure quoted in the campaign issue): RotorPy's batched torch simulator "
          "reaches about 43,000 drone-steps/s on this machine")


if __name__ == "__main__":
    main()
