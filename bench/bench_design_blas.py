"""The design rule's BLAS threads: designing a mission from Python with one BLAS thread per
library (``background.one_blas_thread``, as shipped) against the pools' default sizes.

Each round designs the mission once in each of two fresh processes, interleaved, both with
``OPENBLAS_NUM_THREADS`` unset (the Python API's case: the caller owns the environment), the
design's compiled kernels warm in Numba's cache.  The only difference: in the second process
``one_blas_thread`` is made a no-op before blfquad's design modules import it.  Prints each
variant's wall and CPU time (min / median) and their ratios from the same run.  ``--busy`` keeps
one core busy meanwhile (a spinning process: a campaign worker, another job), where a BLAS pool's
second thread competes with it for the cores.

Usage: ``python bench/bench_design_blas.py [--mission pipe] [--rounds 3] [--busy]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

DESIGN = r"""
import contextlib, sys, time
if sys.argv[2] == "default":  # the variant without the scope: a decorator that does nothing
    import blfquad.background as B

    class NoScope(contextlib.ContextDecorator):
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

    B.one_blas_thread = NoScope
from blfquad.studies.design import design_mission
from blfquad.studies.missions import load_mission
mission = load_mission(sys.argv[1])
t0, c0 = time.perf_counter(), time.process_time()
design_mission(mission)
print(time.perf_counter() - t0, time.process_time() - c0)
"""
VARIANTS = ("one thread", "default")


def _design(mission: str, variant: str) -> tuple[float, float]:
    env = dict(os.environ)
    env.pop("OPENBLAS_NUM_THREADS", None)
    env.pop("MKL_NUM_THREADS", None)
    out = subprocess.run([sys.executable, "-c", DESIGN, mission, variant], env=env,
                         capture_output=True, text=True, check=True)
    wall, cpu = out.stdout.split()[-2:]
    return float(wall), float(cpu)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mission", default="pipe")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--busy", action="store_true", help="keep one core busy meanwhile")
    args = ap.parse_args()
    _design(args.mission, VARIANTS[0])  # the design's kernels into Numba's cache
    hog = (subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy else None)
    try:
        res: dict[str, list[tuple[float, float]]] = {v: [] for v in VARIANTS}
        for _ in range(args.rounds):
            for v in VARIANTS:
                res[v].append(_design(args.mission, v))
    finally:
        if hog is not None:
            hog.kill()
    load = os.getloadavg()[0]
    print(f"design_mission({args.mission!r}) from Python, every robust law, {args.rounds} rounds, "
          f"{'one core busy' if args.busy else 'nothing else running'} (load {load:.1f}):")
    med = {}
    for v, rows in res.items():
        wall, cpu = [r[0] for r in rows], [r[1] for r in rows]
        med[v] = statistics.median(wall), statistics.median(cpu)
        print(f"  {v:10s}: wall {min(wall):.2f} / {med[v][0]:.2f} s, CPU {min(cpu):.2f} / "
              f"{med[v][1]:.2f} s (min / median)")
    a, b = med[VARIANTS[1]], med[VARIANTS[0]]
    print(f"  default pools against one thread (medians): wall {a[0] / b[0]:.2f}x, "
          f"CPU {a[1] / b[1]:.2f}x")


if __name__ == "__main__":
    main()
