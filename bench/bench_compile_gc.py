"""Python's garbage collector during a cold compile: as blfquad sets it, and as Python does.

Each round runs two fresh processes with an empty Numba cache, one after the other, in turn
(``BLFQUAD_BACKGROUND=0``: everything compiles in the measured process): one with blfquad's
young-generation threshold while Numba holds its compiler lock
(``blfquad._cache.COMPILE_GC_YOUNG``), one with Python's own
(``lighten_gc_while_compiling(None)``).  Each compiles the RSB's step, the quadrotor's
derivative and the engine's ``run_loop`` (what a cold RSB flight compiles, but the small roles)
and prints its CPU time, the collector's time and collections by generation (``gc.callbacks``)
and its peak memory.  The bench prints both ways' least and median and their ratio, from this
one run.

Usage: ``python bench/bench_compile_gc.py [--rounds N]`` (default 3)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

CHILD = """
import gc, json, resource, sys, time
from blfquad._cache import lighten_gc_while_compiling
import blfquad.sim.engine as E
from blfquad.controllers.robust import RSBController
from blfquad.models.quadrotor import QuadrotorPlant
if sys.argv[1] == "python":
    lighten_gc_while_compiling(None)
plant = QuadrotorPlant("pelican")
law = RSBController(mass=plant.config.total_mass(), inertia=plant.config.inertia,
                    E_p=0.1, E_q=0.1)
gen = {0: [0, 0.0], 1: [0, 0.0], 2: [0, 0.0]}
began = [0.0]
def watch(phase, info):
    if phase == "start":
        began[0] = time.process_time()
    else:
        gen[info["generation"]][0] += 1
        gen[info["generation"]][1] += time.process_time() - began[0]
gc.callbacks.append(watch)
c0 = time.process_time()
law.step_fn.compile(E.ROLE_SIGNATURES["ctrl"])
plant.deriv.compile(E.ROLE_SIGNATURES["deriv"])
E.compiled_loop()
cpu = time.process_time() - c0
gc.callbacks.remove(watch)
print(json.dumps(dict(cpu=cpu, gen=gen, rss_mb=resource.getrusage(
    resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def _one(way: str) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, BLFQUAD_BACKGROUND="0")
        out = subprocess.run([sys.executable, "-c", CHILD, way], env=env, check=True,
                             capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    runs: dict[str, list[dict]] = {"blfquad": [], "python": []}
    for _ in range(args.rounds):
        for way in runs:
            runs[way].append(_one(way))
    from blfquad._cache import COMPILE_GC_YOUNG

    print(f"cold compile of the RSB's step, the plant's derivative and run_loop, "
          f"{args.rounds} interleaved rounds (load {os.getloadavg()[0]:.1f}):")
    best = {}
    for way, rs in runs.items():
        cpu = [r["cpu"] for r in rs]
        best[way] = min(cpu)
        gcs = "; ".join(
            f"gen {g}: {statistics.median(r['gen'][g][0] for r in rs):.0f} collections "
            f"{statistics.median(r['gen'][g][1] for r in rs):.2f} s" for g in ("0", "1", "2"))
        young = COMPILE_GC_YOUNG if way == "blfquad" else 700
        print(f"  {way:8s} (young threshold {young}): CPU {min(cpu):.2f} / "
              f"{statistics.median(cpu):.2f} s (least / median); collector, median: {gcs}; "
              f"peak memory {max(r['rss_mb'] for r in rs):.0f} MB")
    print(f"  Python's default / blfquad's, least: {best['python'] / best['blfquad']:.2f}x")


if __name__ == "__main__":
    main()
