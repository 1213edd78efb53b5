"""Throughput of a Monte Carlo campaign over the pipe mission, against the same runs one by one.

Prints, for the packaged ``pipe`` campaign (1 kHz physics, 500 Hz control, every parameter of
``campaigns/data/pipe.toml`` varied; by default the issue's 40 runs of 20 s) and one controller:

* **the whole command** ``blfquad sweep pipe --runs N --controllers C --workers W --duration D``
  run as a subprocess (interpreter start, imports, designing the mission, worker start-up,
  flying, summary and figures, exit), ``--repeats`` times: its physics steps per wall second
  against W × the engine's own single-process per-step rate (the engine's CPU time per physics
  step in the same flights, measured in this process before and after the commands: the
  smaller), the share of its wall time spent before the first flight ended ("start-up"; a
  chunk's runs fly together, so with its first chunk) and before the flying began
  ("planning": imports and the design), the same ratio for its flying alone, and the CPU time
  it used (on a loaded machine it gets less than its cores' worth of wall time); with
  ``--compare-with SRC`` the same command with another checkout's ``src`` (e.g. the main
  branch), interleaved, so before and after come from one run; when the 50 % target is out of
  reach it says which fixed cost forbids it and from how many runs it would not, down to Numba's
  own floor (import Numba, load one cached function, call it) with the flights beside it;
* ``--series K`` campaigns of the mission one after another in one fresh interpreter (as
  ``blfquad reproduce`` flies its map and comparisons), each one's wall time and first flight,
  for this checkout and ``--compare-with``'s, interleaved;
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
  a few runs;
* with ``--chunks`` (only this): a worker's chunk (``Flyer.fly_chunk``: its runs set up, flown
  together in one ``simulate_many`` call on one thread, and measured) against the same runs
  flown one by one (``Flyer.fly``), and the chunk forced into a structure-of-arrays block
  whatever its size, by chunk size (4 to 32 runs), rows checked equal.

The rows of the campaign and of the one-by-one flights are checked to be the same runs (equal
outcomes and peak ratios).  Usage::

    python bench/bench_campaign.py [--runs 40] [--duration 20] [--controller rsb] [--workers 2]
        [--repeats 3] [--compare-with /path/to/other/src] [--command-only] [--chunks]
"""

from __future__ import annotations

import argparse
import math
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))
from bare_loop import bare_seconds_per_step, plant_seconds_per_step  # noqa: E402
from bench_realtime import numba_floor  # noqa: E402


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


#: Runs ``blfquad``'s own entry point (``blfquad.cli.main``, as the console script does) and
#: reports the campaign's own clock (``CampaignReport.wall_s``, ``first_s``) on one extra line;
#: the wrapping happens inside the sweep, after the command's own start-up, so the command's
#: behaviour (its imports, its BLAS set-up, its workers) is the same as ``blfquad sweep``'s.
WRAPPER = r"""
import sys
import blfquad.campaigns.cli as C
from blfquad.cli import main
_sweep = C.run_sweep
def run_sweep(args):
    import blfquad.campaigns.runner as R
    _run = R.run_campaign
    def run_campaign(*a, **k):
        rep = _run(*a, **k)
        print(f"BENCH flying_s={rep.wall_s!r} first_s={rep.first_s!r}", flush=True)
        return rep
    R.run_campaign = run_campaign
    return _sweep(args)
C.run_sweep = run_sweep
sys.exit(main())
"""


def run_command(src: Path, args, out: str) -> dict:
    """``blfquad sweep pipe ...`` (the importable ``src`` on the path) in a fresh interpreter:
    its wall time, physics steps and the moments its phases ended (s after the start)."""
    import pyarrow.parquet as pq

    cmd = [sys.executable, "-c", WRAPPER, "sweep", "pipe", "--runs", str(args.runs),
           "--controllers", args.controller, "--workers", str(args.workers), "--out", out,
           "--no-progress", "--restart"]
    if args.duration is not None:
        cmd += ["--duration", f"{args.duration:g}"]
    env = dict(os.environ, PYTHONPATH=str(src), PYTHONUNBUFFERED="1")
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    planned = flying = first = None
    assert proc.stdout is not None
    for line in proc.stdout:
        now = time.perf_counter() - t0
        if line.startswith("campaign pipe:"):  # printed once the campaign is loaded (designed)
            planned = now
        m = re.match(r"BENCH flying_s=(\S+) first_s=(\S+)", line)
        if m:
            flying, first = float(m.group(1)), float(m.group(2))
            flown_end = now
    err = proc.stderr.read() if proc.stderr else ""
    code = proc.wait()
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the command and its reaped workers
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    if code != 0 or planned is None or flying is None:
        raise RuntimeError(f"{' '.join(cmd[3:])} with {src}: exit code {code}\n{err[-2000:]}")
    steps = int(sum(pq.read_table(Path(out) / "runs.parquet",
                                  columns=["physics_steps"]).column(0).to_pylist()))
    start = flown_end - flying  # when run_campaign began
    return dict(wall=wall, steps=steps, planned=planned, flying=flying,
                first_end=start + first, after=wall - flown_end, cpu=cpu)


#: ``--series K``: K campaigns of the same mission (seeds differ) one after another in one
#: fresh interpreter, as ``blfquad reproduce`` flies its map and comparisons; prints each one's
#: wall time (``run_campaign`` only: the mission is loaded and designed once, before) and the
#: moment its first flight ended.  Only API that every checkout has, so ``--compare-with``
#: runs it too.
SERIES = r"""
import json, sys, tempfile, time
def main():
    from blfquad.campaigns import LocalExecutor, load_campaign, run_campaign
    runs, dur, ctrl, workers, k = sys.argv[1:6]
    over = {"duration": float(dur)} if float(dur) > 0 else {}
    c = load_campaign("pipe", changes={"runs": int(runs), "controllers": [ctrl]}, overrides=over)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(int(k)):
            ci = c.with_changes(seed=c.spec.seed + i)
            t = time.perf_counter()
            r = run_campaign(ci, f"{tmp}/{i}", executor=LocalExecutor(int(workers)),
                             progress=False)
            out.append(dict(wall=time.perf_counter() - t, first=r.first_s, steps=r.physics_steps))
    print("SERIES " + json.dumps(out), flush=True)
if __name__ == "__main__":
    main()
"""


def run_series(src: Path, args) -> list[dict]:
    """:data:`SERIES` with ``src`` on the path: one dict per campaign."""
    import json

    cmd = [sys.executable, "-c", SERIES, str(args.runs), f"{args.duration or 0:g}",
           args.controller, str(args.workers), str(args.series)]
    # one BLAS thread for both sources: only the untimed design before the campaigns uses it
    env = dict(os.environ, PYTHONPATH=str(src),
               OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    for line in res.stdout.splitlines():
        if line.startswith("SERIES "):
            return json.loads(line[len("SERIES "):])
    raise RuntimeError(f"campaign series with {src}: exit code {res.returncode}\n"
                       f"{res.stderr[-2000:]}")


def series_section(args, sources: dict, ideal: float) -> None:
    """Campaigns one after another in one process (see :data:`SERIES`), every source, the
    sources interleaved ``--repeats`` times; min / median per position in the series."""
    results: dict[str, list[list[dict]]] = {k: [] for k in sources}
    loads = [os.getloadavg()[0]]
    for _ in range(args.repeats):
        for label, src in sources.items():
            results[label].append(run_series(src, args))
            loads.append(os.getloadavg()[0])
    print(f"\n{args.series} campaigns one after another in one process (as `reproduce` flies "
          f"its map and comparisons; run_campaign only), {args.repeats} interleaved repeat(s), "
          f"load average {min(loads):.2f}-{max(loads):.2f}; min / median:")
    for label, reps in results.items():
        print(f"  {label}:")
        for i in range(args.series):
            rs = [rep[i] for rep in reps]
            walls = [r["wall"] for r in rs]
            firsts = [r["first"] for r in rs]
            rate = [r["steps"] / r["wall"] / ideal * 100 for r in rs]
            print(f"    campaign {i + 1}: {min(walls):.2f} / {statistics.median(walls):.2f} s, "
                  f"first flight ended {min(firsts):.2f} / {statistics.median(firsts):.2f} s in, "
                  f"{min(rate):.1f} / {statistics.median(rate):.1f} % of {args.workers} x the "
                  f"engine's rate")


def engine_per_step(engine, flyer, setups, controller: str) -> float:
    """The compiled engine's CPU time per physics step over ``setups`` flown one by one in this
    process (engine calls only: set-up, measuring and the result excluded)."""
    from blfquad.sim.simulate import simulate

    with EngineClock(engine) as clock:
        for s in setups:
            simulate(controller=flyer.controller(controller, s), **s.kwargs)
    return clock.per_step


#: ``ready_floor``: a fresh interpreter's least work before the first flight of the command's
#: campaign can begin, whoever flies it: the imports, loading and designing the mission, and
#: loading the compiled flight from Numba's cache (``warm_up``: run 0 for two steps, as a block
#: too where a chunk will fly as one)
READY = """
import sys
from blfquad.campaigns.runner import balance_tasks, plan_tasks, warm_up
from blfquad.campaigns.spec import load_campaign
runs, ctrl, workers, duration = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4]
overrides = {} if duration == "None" else {"duration": float(duration)}
c = load_campaign("pipe", changes={"runs": runs, "controllers": [ctrl]}, overrides=overrides)
warm_up(c, balance_tasks(plan_tasks(c, set()), workers))
print("ready", flush=True)
"""


def ready_floor(src: Path, args, n: int = 3) -> float:
    """Wall time (s, best of ``n``) from starting a fresh interpreter to the end of its
    :data:`READY` with the command's campaign (its exit not counted), its BLAS pools sized as
    the command sizes them (one thread): the least time before any flight of the command can
    begin on this machine, whatever starts the workers and whenever (each worker needs the
    imports and the compiled code too, and a flight needs the design)."""
    env = dict(os.environ, PYTHONPATH=str(src))
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    best = float("inf")
    for _ in range(n):
        t = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-c", READY, str(args.runs), args.controller,
                                 str(args.workers), str(args.duration)], env=env,
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        if proc.stdout.readline().strip() == "ready":
            best = min(best, time.perf_counter() - t)
        if proc.wait() != 0:
            raise RuntimeError(f"the ready floor's interpreter failed (exit code "
                               f"{proc.returncode})")
    return best


def command_section(args, engine, flyer, setups) -> None:
    """The whole command against the engine's own rate (see the module docstring)."""
    import blfquad

    ours = Path(blfquad.__file__).resolve().parents[1]
    sources = {"this checkout": ours}
    if args.compare_with:
        sources[f"--compare-with {args.compare_with}"] = Path(args.compare_with).resolve()
    per_step = [engine_per_step(engine, flyer, setups, args.controller)]
    results: dict[str, list[dict]] = {k: [] for k in sources}
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):  # interleaved: each repeat runs every source once
            for label, src in sources.items():
                results[label].append(run_command(src, args, f"{tmp}/{i}-{len(results)}"))
                loads.append(os.getloadavg()[0])
    per_step.append(engine_per_step(engine, flyer, setups, args.controller))
    eng = min(per_step)  # the less disturbed of the two (a first pass also pays first touches)
    ideal = args.workers / eng
    dur = f" --duration {args.duration:g}" if args.duration is not None else ""
    print(f"\nthe whole command `blfquad sweep pipe --runs {args.runs} --controllers "
          f"{args.controller} --workers {args.workers}{dur}`, {args.repeats} interleaved "
          f"repeat(s); load average {min(loads):.2f}-{max(loads):.2f} "
          f"(/proc/loadavg: {open('/proc/loadavg').read().split()[:3]})")
    print(f"  the engine's own rate, this process, same flights: {eng * 1e6:.3f} us per physics "
          f"step, the smaller of {', '.join(f'{p * 1e6:.3f}' for p in per_step)} (before / after "
          f"the commands) -> "
          f"{args.workers} x {1 / eng:,.0f} = {ideal:,.0f} steps/s on {args.workers} cores")

    def mm(xs, fmt="{:.2f}"):
        return f"{fmt.format(min(xs))} / {fmt.format(statistics.median(xs))}"

    for label, rs in results.items():
        steps = rs[0]["steps"]
        rate = [r["steps"] / r["wall"] for r in rs]
        fly = [r["steps"] / r["flying"] for r in rs]
        print(f"  {label} ({steps:,} physics steps), min / median:")
        print(f"    whole command: wall {mm([r['wall'] for r in rs])} s -> "
              f"{mm(rate, '{:,.0f}')} steps/s = {mm([x / ideal * 100 for x in rate], '{:.1f}')} % "
              f"of {args.workers} x the engine's rate (target >= 50 %)")
        print(f"    start-up share (before the first flight ended): "
              f"{mm([r['first_end'] / r['wall'] * 100 for r in rs], '{:.0f}')} %, "
              f"{mm([r['first_end'] for r in rs])} s; of which planning (interpreter, imports, "
              f"loading and designing the mission) {mm([r['planned'] for r in rs])} s")
        print(f"    flying alone (run_campaign: workers, warm-up, flights, chunks): "
              f"{mm([r['flying'] for r in rs])} s -> {mm(fly, '{:,.0f}')} steps/s = "
              f"{mm([x / ideal * 100 for x in fly], '{:.1f}')} %; after it (summary, figures, "
              f"exit) {mm([r['after'] for r in rs])} s")
        print(f"    CPU time of the command and its workers: {mm([r['cpu'] for r in rs])} s = "
              f"{mm([r['cpu'] / (args.workers * r['wall']) * 100 for r in rs], '{:.0f}')} % of "
              f"{args.workers} cores over its wall time (the rest went to the machine's other "
              f"jobs or sat idle)")
    rs = results["this checkout"]
    best = min(rs, key=lambda r: r["wall"])
    if best["steps"] / best["wall"] < 0.5 * ideal:
        fixed = best["wall"] - best["flying"]
        budget = best["steps"] / (0.5 * ideal)
        steady = best["steps"] / best["flying"]
        why = (f"  50 % not reached: at 50 % this campaign's {best['steps']:,} steps would take "
               f"{budget:.2f} s in all, but the command spends {fixed:.2f} s outside the flying "
               f"({best['planned']:.2f} s before it: the interpreter, imports and designing the "
               f"mission; {best['after']:.2f} s after it: summary, figures, exit)")
        if steady > 0.5 * ideal:
            need = 0.5 * ideal * fixed / (1 - 0.5 * ideal / steady)
            runs = need / (best["steps"] / args.runs)
            why += (f"; at the flying's own {steady / ideal * 100:.0f} % the command reaches "
                    f"50 % from about {need:,.0f} physics steps ({runs:,.0f} such runs)")
        else:
            why += (f"; the flying itself reaches only {steady / ideal * 100:.0f} % (its own "
                    f"start-up: workers' missions, warm-up, cache; the per-flight work outside "
                    f"the engine; the cores' time other jobs took)")
        floor = ready_floor(ours, args)
        flying = best["steps"] / ideal  # the flights at 2 x the engine's rate, nothing else
        why += (f"; no flight can begin before a fresh interpreter has imported what flying "
                f"needs, loaded and designed the mission and loaded the compiled flight "
                f"({floor:.2f} s here, best of 3), and the flights take {flying:.2f} s at "
                f"{args.workers} x the engine's rate: "
                + (f"{floor + flying:.2f} s, so on this machine no command flying this few "
                   f"steps can reach 50 % (it can from about "
                   f"{floor / (best['steps'] / args.runs / ideal):,.0f} such runs, where the "
                   f"flying takes as long as that start)"
                   if floor + flying > budget else
                   f"{(floor + flying) / budget * 100:.0f} % of that budget"))
        numba = numba_floor()
        # 50 % leaves the command flying's own time (at 2 x the engine's rate) for the rest
        spare = budget - flying - numba
        why += (f"; Numba's own floor (import Numba, load one cached function and call it) is "
                f"{numba:.2f} s, and with the flights {numba + flying:.2f} s, "
                f"{(numba + flying) / budget * 100:.0f} % of that 50 % budget: "
                + ("even a command that only imported Numba and flew could not reach it"
                   if spare < 0.0 else f"it leaves {spare:.2f} s for everything else"))
        share = best["cpu"] / (args.workers * best["wall"])
        if share < 0.9:
            why += (f"; and the command got {share * 100:.0f} % of the {args.workers} cores' "
                    f"time over its wall time (load {min(loads):.1f}-{max(loads):.1f})")
        print(why)
    if args.series:
        series_section(args, sources, ideal)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--duration", type=float, default=20.0,
                    help="s; 0 for the mission's own (64 s)")
    ap.add_argument("--controller", default="rsb")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--naive-runs", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3, help="of the whole command")
    ap.add_argument("--compare-with", default=None,
                    help="another checkout's src folder: its command too, interleaved")
    ap.add_argument("--series", type=int, default=3,
                    help="campaigns one after another in one process (0: none)")
    ap.add_argument("--command-only", action="store_true",
                    help="only the whole command against the engine's rate")
    ap.add_argument("--chunks", action="store_true",
                    help="only a worker's chunk flown together (blocks) against run by run")
    args = ap.parse_args()
    args.duration = args.duration or None

    import numpy as np

    from blfquad.campaigns import LocalExecutor, load_campaign, run_campaign, run_seed
    from blfquad.campaigns.flight import Flyer
    from blfquad.campaigns.runner import stop_workers, warm_up
    from blfquad.sim import engine
    from blfquad.sim.simulate import simulate, simulate_many
    from blfquad.studies import load_mission as load_scenario
    from blfquad.studies.controllers import build_controller

    overrides = {} if args.duration is None else {"duration": args.duration}  # as --duration
    campaign = load_campaign("pipe", changes={"runs": args.runs,
                                              "controllers": [args.controller]},
                             overrides=overrides)
    warm_up(campaign)  # compile once (or load Numba's cache) before anything is timed
    m = campaign.mission
    executor = LocalExecutor(args.workers)
    print(f"pipe campaign: {args.runs} runs of {args.controller}, {m.spec.duration:g} s mission at "
          f"{m.spec.rates.physics} Hz physics / {m.spec.rates.control} Hz control, "
          f"{len(campaign.spec.vary)} varied parameters; {executor.description} on "
          f"{os.cpu_count()} cores (load average before: {os.getloadavg()[0]:.2f})")
    flyer = Flyer(campaign)
    if args.chunks:
        chunk_section(args, flyer)
        return
    setups = [flyer.setup(run_seed(campaign.spec.seed, i)) for i in range(args.runs)]
    command_section(args, engine, flyer, setups)
    if args.command_only:
        return

    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as out:
        report = run_campaign(campaign, out, executor=executor, progress=False)
    stop_workers()  # the workers outlive a campaign: stop and reap them to read their CPU time
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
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
          f"imports, mission, Numba cache: the first campaign of this process); after it: "
          f"{steps / steady:,.0f} vehicle-steps/s")
    print(f"  the workers used {worker_cpu:.1f} CPU-s for it ({steps / worker_cpu:,.0f} "
          f"vehicle-steps per CPU-second, start-up included); on {executor.workers} otherwise "
          f"idle cores that is {executor.workers * steps / worker_cpu:,.0f} vehicle-steps/s")
    full = 2000 * m.spec.duration * m.spec.rates.physics
    print(f"  2000 full-length runs ({full:,.0f} steps) at this rate: {full / rate / 60:.1f} min "
          f"(runs that stop at a violation are shorter, so this is an upper bound)")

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


def chunk_section(args, flyer, sizes=(4, 8, 12, 16, 25, 32), rounds: int = 3) -> None:
    """A worker's chunk (``Flyer.fly_chunk``: set-up, flights, rows) with its runs flown
    together, against the same runs flown one by one (``Flyer.fly``), by chunk size, and the
    chunk forced into a block whatever its size (the default's ``BLOCK_MIN_RUNS`` tested):
    process CPU time, the least of ``rounds`` interleaved rounds; the rows must be equal."""
    import pyarrow as pa

    from blfquad.sim import simulate

    def alone(runs):
        return pa.Table.from_pylist([flyer.fly(r, flyer.campaign.seed_of(r), args.controller)[0]
                                     for r in runs], schema=flyer.schema)

    def together(runs):
        return flyer.fly_chunk(args.controller, runs)

    def as_block(runs):
        least, simulate.BLOCK_MIN_RUNS = simulate.BLOCK_MIN_RUNS, 1
        try:
            return flyer.fly_chunk(args.controller, runs)
        finally:
            simulate.BLOCK_MIN_RUNS = least

    print(f"\na worker's chunk, CPU ms per run (least of {rounds} interleaved rounds; the "
          f"default flies blocks from {simulate.BLOCK_MIN_RUNS} runs; the default chunk is 25):")
    together(list(range(max(sizes))))  # the block kernel loaded (warm_up flew one block)
    for n in sizes:
        runs = list(range(n))
        best = {alone: math.inf, together: math.inf, as_block: math.inf}
        for _ in range(rounds):
            tables = []
            for fly in best:
                c0 = time.process_time()
                tables.append(fly(runs).to_pandas())
                best[fly] = min(best[fly], time.process_time() - c0)
            # (DataFrame.equals: NaN where NaN, the floats to the bit)
            assert all(t.equals(tables[0]) for t in tables), f"{n} runs: the rows differ"
        steps = tables[0]["physics_steps"].sum() / n
        ms = {f: best[f] / n * 1e3 for f in best}
        print(f"  {n:3d} runs ({steps / 1000:.1f} k steps each): one by one {ms[alone]:6.2f}, "
              f"together (the default) {ms[together]:6.2f} = {ms[alone] / ms[together]:.2f}x, "
              f"as a block {ms[as_block]:6.2f} = {ms[alone] / ms[as_block]:.2f}x")


if __name__ == "__main__":
    main()
