"""Cold first flights of two source trees, interleaved (issue #29, cold start).

Each run is a fresh process with an empty Numba cache flying ``bench_realtime.py``'s 60 s circle
(wall time from the first import), for each law, each mode and each tree in turn, so that the
load of the shared machine falls on both trees alike.  Modes: ``two`` (the engine's compile in a
second process, with the idle-core test forced on: on a machine whose other core is busy the
default would fall back to one process), ``one`` (``BLFQUAD_BACKGROUND=0``), ``default`` (as a
user gets it).  Prints every run with its CPU time (both processes) and the 1-minute load,
then min / median per law, mode, tree.

Usage: ``python bench/cold_starts.py --trees OLD/src NEW/src [--repeats 4] [--modes two one]
[--laws geometric rsb pipe]`` (``pipe``: the pipe mission loaded and checked, then its rsb flight)
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile

sys.path.insert(0, os.path.dirname(__file__))
import bench_realtime as B  # noqa: E402

_HEAD = "import sys, time, numpy as np\nt0 = time.perf_counter()\n"
# the idle-core test forced on (the engine module's own name for it)
FORCED = B.FLIGHT.replace(_HEAD, _HEAD + "import blfquad.sim.engine as _E\n"
                          "_E.idle_core = lambda: True\n")
assert FORCED != B.FLIGHT


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trees", nargs="+", required=True, help="src folders (PYTHONPATH)")
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--modes", nargs="+", default=["two", "one"],
                    choices=["two", "one", "default"])
    ap.add_argument("--laws", nargs="+", default=["geometric", "rsb"],
                    choices=["geometric", "rsb", "pipe"],
                    help="the 60 s circle with each law, or 'pipe': the pipe mission's checks "
                         "before flight and its rsb flight")
    args = ap.parse_args(argv)
    res: dict = {}
    for i in range(args.repeats):
        for law in args.laws:
            for mode in args.modes:
                for tree in args.trees:
                    env = dict(PYTHONPATH=tree)
                    if mode == "one":
                        env["BLFQUAD_BACKGROUND"] = "0"
                    load = os.getloadavg()[0]
                    with tempfile.TemporaryDirectory() as cache:
                        sec = B._fresh_process(cache, law, FORCED if mode == "two" else B.FLIGHT,
                                               **env)
                    # CPU seconds of the flight's process and of the second one (if it ran)
                    cpu = sum(float(v) for v in B._fresh_process.lines[-2].split()[:2])
                    res.setdefault((law, mode, tree), []).append((sec, load, cpu))
                    print(f"{i} {law:9s} {mode:7s} {tree}: {sec:.2f} s, CPU {cpu:.2f} s "
                          f"({B._fresh_process.said}, load {load:.2f})", flush=True)
    for (law, mode, tree), runs in res.items():
        secs = [s for s, _, _ in runs]
        loads = [ld for _, ld, _ in runs]
        cpus = [c for _, _, c in runs]
        print(f"{law:9s} {mode:7s} {tree}: min {min(secs):.2f} median "
              f"{statistics.median(secs):.2f} s; CPU of both processes min {min(cpus):.2f} "
              f"median {statistics.median(cpus):.2f} s (loads {min(loads):.1f}-{max(loads):.1f})")


if __name__ == "__main__":
    main()
