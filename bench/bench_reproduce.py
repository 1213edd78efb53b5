"""A warm ``blfquad reproduce`` (every study, the default readings): its wall time against the
10 s target of issue #29, the CPU of both its processes, and the floor that CPU sets on this
machine's cores.

Prints, from one run of this script (after one ``reproduce`` that fills the caches: Numba's,
the bytecode and the kept designs, the last in a folder of its own):

* ``--runs`` warm runs of the command as a user runs it (where a core is idle, a second
  process, started before the command's imports, computes the designed readings and then draws
  the missions' figures it takes from its queue before the command does): wall time and CPU
  time (user + system of the command and its second process), least and median, with the
  load;
* the same command in one process (``BLFQUAD_BACKGROUND=0``), as many runs, interleaved with
  those: its CPU is the work itself, and what the two-process runs use beyond it is what the
  second process costs (its own imports and warm-ups, and two busy cores slowing each other);
* the same command as run with no kept results (``BLFQUAD_RESULT_CACHE=0``: the three
  missions' designs computed again, as a warm run did before designs were kept, and as a run
  whose mission, overrides or code changed does), as many runs, interleaved with those;
* the floor: no two-process run is shorter than its CPU shared evenly over the cores it may
  use, nor a one-process run shorter than its CPU; the verdict against 10 s;
* where the one-process CPU goes: matplotlib's ``Figure.savefig`` (drawing and encoding every
  PNG; building the axes and plotting come before it and are not in it), timed in one more
  one-process run in a script that wraps it;
* Numba's floor for scale (``bench_realtime.py``'s: import Numba, load one cached function,
  call it), least of the runs made in turn with the commands: the issue measured 15.8 / 16.3 s
  where that floor was 0.69 s.

Usage: ``python bench/bench_reproduce.py [--runs 3]``
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(__file__))
from bench_realtime import FLOOR, ISSUE_FLOOR_S, _fresh_process  # noqa: E402

TARGET_S = 10.0
#: issue #29's warm ``reproduce`` (min / median, s), at Numba's floor of ISSUE_FLOOR_S
ISSUE_S = (15.8, 16.3)

#: one reproduce in this process, the CPU inside ``Figure.savefig`` summed (last line printed)
SAVEFIG = """
import sys, time
from matplotlib.figure import Figure
spent = [0.0]
save = Figure.savefig
def timed(self, *a, **k):
    t = time.process_time()
    try:
        return save(self, *a, **k)
    finally:
        spent[0] += time.process_time() - t
Figure.savefig = timed
from blfquad.cli import main
if __name__ == "__main__":
    try:
        main(["reproduce", "--out", sys.argv[1], "--no-progress"])
    except SystemExit:
        pass
    print(spent[0])
"""


def _command(out: str, one_process: bool = False, script: str | None = None,
             kept: str = "0") -> tuple[float, float, str]:
    """Wall and CPU seconds (this child and every process it waited for) of one
    ``blfquad reproduce --out out`` keeping results in ``kept`` (``"0"``: none), and its
    standard output."""
    env = dict(os.environ, BLFQUAD_RESULT_CACHE=kept)
    if one_process:
        env["BLFQUAD_BACKGROUND"] = "0"
    argv = ([sys.executable, "-m", "blfquad", "reproduce", "--out", out, "--no-progress"]
            if script is None else [sys.executable, script, out])
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    run = subprocess.run(argv, env=env, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, run.stdout


def _line(name: str, runs: list[tuple[float, float]]) -> str:
    walls, cpus = [w for w, _ in runs], [c for _, c in runs]
    return (f"  {name}: wall {min(walls):.2f} / {statistics.median(walls):.2f} s, CPU "
            f"{min(cpus):.2f} / {statistics.median(cpus):.2f} s (least / median of {len(runs)})")


def main(n_runs: int = 3) -> None:
    from blfquad.background import cores

    n_cores = min(2, cores())
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "reproduce")
        floor_cache = os.path.join(tmp, "floor")
        _fresh_process(floor_cache, script=FLOOR)  # writes its cached function
        kept = os.path.join(tmp, "kept")
        first = _command(out, kept=kept)  # fills the caches that are empty
        two, one, afresh, floors, loads = [], [], [], [], []
        for _ in range(n_runs):
            floors.append(_fresh_process(floor_cache, script=FLOOR))
            loads.append(os.getloadavg()[0])
            two.append(_command(out, kept=kept)[:2])
            one.append(_command(out, one_process=True, kept=kept)[:2])
            afresh.append(_command(out)[:2])
        script = os.path.join(tmp, "savefig.py")
        with open(script, "w") as f:
            f.write(SAVEFIG)
        wall_s, cpu_s, said = _command(out, one_process=True, script=script, kept=kept)
        in_savefig = float(said.strip().splitlines()[-1])

    floor = min(floors)
    print(f"warm `blfquad reproduce` on {cores()} core(s), load {min(loads):.1f}-{max(loads):.1f}; "
          f"the first run, filling the caches: {first[0]:.2f} s")
    print(_line("as run (a second process beside)", two))
    print(_line("in one process (BLFQUAD_BACKGROUND=0)", one))
    print(_line("as run, the designs computed (BLFQUAD_RESULT_CACHE=0)", afresh))
    work = statistics.median(c for _, c in one)
    both = statistics.median(c for _, c in two)
    print(f"  the second process costs {both - work:.2f} s of CPU beyond the one-process work "
          f"(medians: its imports and warm-ups, and two busy cores slowing each other)")
    floor2 = min(c for _, c in two) / n_cores
    verdict = ("above the 10 s target: at this CPU the machine's cores forbid it; the work "
               "(or what the second process adds to it) must shrink" if floor2 > TARGET_S
               else "below the 10 s target: what is left is how the work is shared")
    print(f"  floor: the least two-process CPU over {n_cores} core(s) = {floor2:.2f} s, "
          f"{verdict}; the one-process floor is its CPU, {min(c for _, c in one):.2f} s")
    print(f"  of one more one-process run's {cpu_s:.2f} s of CPU ({wall_s:.2f} s wall), "
          f"Figure.savefig (drawing and encoding every PNG) took {in_savefig:.2f} s "
          f"({in_savefig / cpu_s:.0%})")
    least = min(w for w, _ in two)
    print(f"  Numba's floor: {floor:.2f} s (least of {len(floors)}; the issue's "
          f"{ISSUE_S[0]} / {ISSUE_S[1]} s were taken at {ISSUE_FLOOR_S} s); in floors: as run "
          f"{least / floor:.1f}, the issue {ISSUE_S[0] / ISSUE_FLOOR_S:.1f}, "
          f"the target {TARGET_S / ISSUE_FLOOR_S:.1f}")
    met = [what for what, ok in (("in seconds", least <= TARGET_S),
                                 ("in floors", least / floor <= TARGET_S / ISSUE_FLOOR_S)) if ok]
    print(f"  target (<= {TARGET_S:g} s as run, least of {len(two)}): "
          + (f"met {' and '.join(met)}" if met else "NOT met, in seconds or in floors"))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="warm runs of each kind (default 3)")
    main(ap.parse_args().runs)
