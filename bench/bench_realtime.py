"""Per-step cost and real-time factor of the Pelican plant (60 s circle, 1 kHz RK4).

Prints, from one run of this script:

* the per-step CPU time of ``simulate``'s defaults (1 kHz physics and control, 100 Hz
  recording) under the geometric controller and the RSB, as ratios to the bare reference RK4
  loop (``bare_loop.py``) measured in the same process (targets: geometric <= 3x, RSB <= 5x),
* the cold start of each law (a fresh process with an empty Numba cache: import + compile + one
  60 s flight), with the engine compiled in a second process (the default: it also takes on
  the roles and the law's helpers the first has not started, ``engine.compile_roles``) and
  without, and its floor on two cores: the CPU time of both processes of that run shared
  evenly (no run on two cores is shorter), and the same with this process's time before the
  second one starts taken alone (it cannot be shared),
* the warm start (a fresh process reusing that cache, best of 3) and, for scale, Numba's own
  floor (import Numba, load one cached function, call it),
* the real-time factor after warm-up, i.e. simulated seconds per CPU second, with the
  controller at 1 kHz and at 100 Hz, recording at every step (``"full"``) and at 100 Hz,
* a batch of runs (the parallel batch kernel) against the same runs one by one.

All timings are process CPU time (best of several; the per-step costs in rounds that call the
bare loop and each flight in turn, with the ratio taken within each round), so other jobs on the
machine change them less than wall time; the ratios are what to compare between machines.

Usage: ``python bench/bench_realtime.py`` (``--starts``: only the cold and warm starts;
``--steps``: only the per-step costs, the first block)
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(__file__))
from bare_loop import bare_run, cpu_best, cpu_rounds  # noqa: E402

FLIGHT = """
import sys, time, numpy as np
t0 = time.perf_counter()
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.controllers.geometric import GeometricController
from blfquad.controllers.robust import RSBController
from blfquad.references.quadrotor import CircleReference
from blfquad.sim.simulate import simulate
from blfquad.sim import engine
started = []  # whether the engine's compile went to a second process (only if a core is idle)
forked = []  # wall and CPU seconds of this process when it did (nothing before can be shared)
begin = engine.compile_in_background
def watch(*args, **kwargs):
    begin(*args, **kwargs)
    started.append(engine._BACKGROUND is not None)
    forked.append((time.perf_counter() - t0, time.process_time()))
engine.compile_in_background = watch
if sys.argv[1] == "pipe":  # the pipe mission (its checks before flight, then the rsb's flight)
    from blfquad.studies import load_mission
    from blfquad.studies.flights import build_controllers, flight_kwargs
    mission = load_mission("pipe")  # the printed gains: the flight may end at a bound
    kw = flight_kwargs(mission, build_controllers(mission, ["rsb"])["rsb"])
    fly = lambda: simulate(**kw)
else:
    plant = QuadrotorPlant("pelican")
    cfg = plant.config
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    r0 = ref.evaluate(0.0)
    x0 = plant.hover_state(r0[:3]); x0[3:6] = r0[3:6]
    law = (GeometricController() if sys.argv[1] == "geometric" else
           RSBController(mass=cfg.total_mass(), inertia=cfg.inertia, E_p=0.1, E_q=0.1))
    fly = lambda: simulate(plant, law, ref, x0, 60.0)
res = fly()
total = time.perf_counter() - t0
assert sys.argv[1] == "pipe" or res.outcome.ok, res.outcome
engine.finish_background()  # the second process stays for more work: let it leave, and count it
import resource  # CPU seconds of this process and of the child it waited for
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = (time.process_time(), kids.ru_utime + kids.ru_stime, *(forked[0] if forked else (0.0, 0.0)))
t1 = time.perf_counter()
fly()  # the same flight again: what it costs without the start
print(time.perf_counter() - t1)
print("two processes" if any(started) else "one process (no idle core)")
print(*cpu)
print(total)
"""

# the floor of any Numba program: import Numba, load one cached function and call it
FLOOR = """
import time
t0 = time.perf_counter()
from numba import njit
f = njit(cache=True)(lambda x: x + 1.0)
f(1.0)
print(time.perf_counter() - t0)
"""


#: Set in this machine's environment: Python then writes no bytecode cache, and until the
#: package's ``__pycache__`` holds its bytecode every start compiles its modules from source
#: (0.1 s here; site-packages keep the bytecode pip wrote when it installed them).  A user's
#: second run has that cache, so the warm starts are run without the variable (the first writes
#: the bytecode if it is missing; once written, Python reads it with or without the variable).
NO_BYTECODE = "PYTHONDONTWRITEBYTECODE"


def _fresh_process(cache_dir: str, law: str = "geometric", script: str = FLIGHT,
                   bytecode: bool = False, **env) -> float:
    """Seconds from the first import to the end of the first flight, in a new interpreter
    (``bytecode``: Python writes its bytecode cache even where the environment says not to,
    :data:`NO_BYTECODE`)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, **env)
    if bytecode:
        env.pop(NO_BYTECODE, None)
    # The script is kept at one path per cache: Numba finds a cached function by its source
    # file's path, and FLOOR's lambda lives in the script (in a new folder each time, it was
    # compiled afresh on every run instead of loaded).
    path = os.path.join(cache_dir, "scripts", "first_flight.py")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write(script)
    out = subprocess.run([sys.executable, path, law], env=env, check=True,
                         capture_output=True, text=True)
    lines = out.stdout.strip().splitlines()
    _fresh_process.lines = lines  # type: ignore[attr-defined]  # FLIGHT's: own flight, how, CPU, time
    _fresh_process.said = lines[-3] if len(lines) > 2 else ""  # type: ignore[attr-defined]
    return float(lines[-1])


def numba_floor(n: int = 3) -> float:
    """:data:`FLOOR`'s seconds in fresh interpreters (best of ``n``, after one run that writes
    its cached function)."""
    with tempfile.TemporaryDirectory() as cache:
        _fresh_process(cache, script=FLOOR)
        return min(_fresh_process(cache, script=FLOOR) for _ in range(n))


#: issue #29's "now" column: Numba's floor, and the min cold / warm start of each law (s)
ISSUE_FLOOR_S = 0.69
ISSUE_STARTS = {"geometric": (7.44, 0.89), "rsb": (13.28, 0.89)}


def start_times() -> None:
    """Cold and warm first flights of both laws, with and without the engine compiled in a
    second process, and Numba's own floor (its runs interleaved with the warm ones, whose
    seconds it is compared with)."""
    print("\nfirst 60 s flight in a fresh process (from the first import, wall time):")
    seen = {}
    floors: list[float] = []
    with tempfile.TemporaryDirectory() as floor_cache:
        _fresh_process(floor_cache, script=FLOOR)  # writes its cached function
        for law in ("geometric", "rsb"):
            with tempfile.TemporaryDirectory() as cache:
                cold = _fresh_process(cache, law)
                how = _fresh_process.said  # type: ignore[attr-defined]
                cpu = [float(v) for v in _fresh_process.lines[-2].split()]  # type: ignore[attr-defined]
                warm, own = [], []
                for _ in range(3):
                    floors.append(_fresh_process(floor_cache, script=FLOOR))
                    warm.append(_fresh_process(cache, law, bytecode=True))
                    own.append(float(_fresh_process.lines[-4]))  # type: ignore[attr-defined]
            with tempfile.TemporaryDirectory() as cache:
                serial = _fresh_process(cache, law, BLFQUAD_BACKGROUND="0")
            print(f"  {law:9s}: empty cache {cold:.2f} s ({how}, load "
                  f"{os.getloadavg()[0]:.1f}; target <= 5 s; {serial:.2f} s with the "
                  f"engine compiled in this process, BLFQUAD_BACKGROUND=0); "
                  f"warm cache {min(warm):.2f} s (target <= 0.8 s)")
            seen[law] = (cold, min(warm), min(own))
            if cpu[1] == 0.0:  # no idle core: one process, whose CPU no run of it beats
                print(f"  {'':9s}  floor in one process: the empty-cache run's CPU "
                      f"{cpu[0]:.2f} s")
                continue
            # no two-core run is shorter than its two processes' CPU time shared evenly; nor
            # than this process's time before the second one starts plus the rest shared evenly
            floor = (cpu[0] + cpu[1]) / 2
            at_fork, cpu_at_fork = cpu[2], cpu[3]
            after = at_fork + (cpu[0] - cpu_at_fork + cpu[1]) / 2
            # the verdict on the tighter of the two floors: no schedule beats it
            verdict = ("above the 5 s target: with these compiles no schedule on two cores "
                       "meets it, they must shrink" if after > 5.0 else
                       "below the 5 s target" + ("" if cold <= 5.0 else
                                                 f"; the run lost {cold - after:.2f} s to its "
                                                 f"schedule or the machine's other jobs"))
            print(f"  {'':9s}  floor on two cores: the empty-cache run's CPU (this process "
                  f"{cpu[0]:.2f} s + the second {cpu[1]:.2f} s) / 2 = {floor:.2f} s; counting "
                  f"this process's first {at_fork:.2f} s alone (before the second process "
                  f"starts, {cpu_at_fork:.2f} s of CPU): {after:.2f} s, {verdict}")
    floor = min(floors)
    print(f"  Numba's floor: import Numba, load one cached function and call it: {floor:.2f} s "
          f"(least of {len(floors)}, run in turn with the warm starts)")
    # The machine's own speed moves these seconds (Numba's floor was 0.36 s on a quiet day and
    # 0.65 s on a slow one), so seconds mislead: a quiet hour's 5.27 s for the RSB's first
    # flight looked near the 5 s target, while in this run's floors it was 10.5 against the
    # target's 7.2, and against the issue's own tree flown beside this one 0.56-0.62 against
    # 0.38 (cold_starts.py --against-issue, whose verdicts these are).  Floors compare roughly
    # across days, and with the issue's own figures, taken where the floor was 0.69 s.
    print(f"  in units of this run's Numba floor (the issue's were taken at a floor of "
          f"{ISSUE_FLOOR_S} s, its targets 5 s and 0.8 s being {5.0 / ISSUE_FLOOR_S:.1f} and "
          f"{0.8 / ISSUE_FLOOR_S:.2f} floors there):")
    for law, (cold, warm, _) in seen.items():
        print(f"  {law:9s}: empty cache {cold / floor:.1f}, warm {warm / floor:.2f} "
              f"(issue: {ISSUE_STARTS[law][0] / ISSUE_FLOOR_S:.1f}, "
              f"{ISSUE_STARTS[law][1] / ISSUE_FLOOR_S:.2f})")
    print("  (floors compare only roughly across hours: for verdicts against the issue's own "
          "tree flown in the same run, python bench/cold_starts.py --against-issue)")
    # a warm start is at least Numba's floor and the flight itself; the rest is ours (blfquad's
    # and pydantic's imports, the set-up, loading the flight's compiled functions)
    for law, (_, warm, own) in seen.items():
        print(f"  {law:9s}: warm floor: Numba's floor + the 60 s flight itself (flown again in "
              f"that process, least {own:.3f} s) = {floor + own:.2f} s; the rest of the warm "
              f"start {warm - floor - own:.2f} s (the target leaves {0.8 - floor - own:.2f} s "
              f"for it at this floor; each figure is a least of three, so the rest is only "
              f"known to a few hundredths)")


def main(steps_only: bool = False) -> None:
    import numpy as np

    from blfquad.controllers.geometric import GeometricController
    from blfquad.controllers.robust import RSBController
    from blfquad.models.quadrotor import QuadrotorPlant
    from blfquad.references.quadrotor import CircleReference
    from blfquad.sim.simulate import simulate, simulate_batch

    plant = QuadrotorPlant("pelican")
    cfg = plant.config
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    r0 = ref.evaluate(0.0)
    x0 = plant.hover_state(r0[:3])
    x0[3:6] = r0[3:6]
    duration = 20.0
    n = int(duration * 1000)
    # the RSB with the vehicle's mass and inertia and a 10 % uncertainty (its robust term and
    # the thesis's rho_q factors run at every step; the chapter-3 nominal 2 kg leaves the bounds)
    laws = dict(geometric=GeometricController(),
                rsb=RSBController(mass=cfg.total_mass(), inertia=cfg.inertia, E_p=0.1, E_q=0.1))
    for law in laws.values():
        assert simulate(plant, law, ref, x0, duration).outcome.ok
    rounds = 7
    times = cpu_rounds({"bare": bare_run(n), **{
        name: (lambda law=law: simulate(plant, law, ref, x0, duration))
        for name, law in laws.items()}}, rounds)
    bare = min(times["bare"]) / n
    print("per physics step, simulate() defaults (1 kHz physics and control, 100 Hz recording), "
          f"{duration:g} s circle, CPU time, {rounds} rounds each calling the bare loop and "
          f"each flight in turn (load {os.getloadavg()[0]:.1f}):")
    print(f"  bare reference RK4 loop (bench/bare_loop.py): {bare * 1e6:.3f} us (least)")
    targets = dict(geometric=3.0, rsb=5.0)
    for name in laws:
        step = min(times[name]) / n
        ratios = sorted(t / b for t, b in zip(times[name], times["bare"]))
        print(f"  {name:9s}: {step * 1e6:.3f} us, {ratios[0]:.2f}x / {ratios[rounds // 2]:.2f}x "
              f"the bare loop of its round (least / median; target <= {targets[name]:g}x), "
              f"{1 / (step * 1000):.0f}x real time")
    if steps_only:
        return

    start_times()

    duration = 60.0
    print("\nreal-time factor (simulated s / CPU s, best of 5, one core), 1 kHz physics RK4:")
    for name, law in laws.items():
        for control, record in [(None, "full"), (None, 100), (100, 100)]:
            if name == "rsb" and control == 100:
                continue  # this RSB leaves its bounds at 100 Hz control
            cpu = cpu_best(lambda law=law, control=control, record=record: simulate(
                plant, law, ref, x0, duration, control_rate=control, record_rate=record))
            print(f"  {name:9s} control {control or 1000:>4} Hz, record {record:>4} Hz: "
                  f"{duration / cpu:8.0f}x real time ({cpu * 1e3:.1f} ms per 60 s flight)")

    runs = [dict(plant=plant, controller=GeometricController(), reference=ref,
                 x0=x0 + np.r_[0.05 * i, np.zeros(16)], duration=duration, record_rate=100)
            for i in range(8)]
    best_wall = _best_wall
    seq = best_wall(lambda: [simulate(**kw) for kw in runs])
    bat = best_wall(lambda: simulate_batch(runs))
    print(f"\nbatch of {len(runs)} flights on {os.cpu_count()} cores (wall time): {seq / bat:.2f}x "
          f"faster than one by one ({len(runs) * duration / bat:.0f}x real time in aggregate)")


def _best_wall(fn, n: int = 3) -> float:
    fn()
    best = float("inf")
    for _ in range(n):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


if __name__ == "__main__":
    if "--starts" in sys.argv[1:]:
        start_times()
    else:
        main(steps_only="--steps" in sys.argv[1:])
