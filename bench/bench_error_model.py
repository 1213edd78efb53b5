"""What Numba's default error model costs a whole batch flight: every compiled function at
``error_model="python"`` (the default: a ``ZeroDivisionError`` test before each float
division) against ``error_model="numpy"`` (IEEE inf/nan instead), an experiment (issue #29).

The two builds run in child processes, interleaved, ``--rounds`` times each: the default one
from the usual Numba cache, the other with the default error model switched to ``numpy`` for
every function it compiles (``numba.core.cpu.CPUTargetOptions``) and its own temporary cache
(compiled once, in its first child, before that child's timing).  Each child flies
``bench_batch.py``'s crazyflow set-up (B = 1000 Pelicans, 10 s, 1 kHz physics, 100 Hz
geometric control, 100 Hz recording) through ``simulate_batch`` once after a warm-up and
prints its CPU time per vehicle-step; the parent prints min / median per build, the ratio, and
whether the recorded states of the two builds are identical.  Not a change to blfquad: the
library keeps Numba's default.

Usage: ``python bench/bench_error_model.py [--rounds 3] [--vehicles 1000] [--duration 10]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _child(mode: str, B: int, D: float, out: str) -> None:
    os.environ["BLFQUAD_BACKGROUND"] = "0"  # compile in this process, with this error model
    if mode == "numpy":
        import numba.core.cpu as cpu

        finalize = cpu.CPUTargetOptions.finalize

        def numpy_finalize(self, flags, options):
            flags.inherit_if_not_set("error_model", default="numpy")
            return finalize(self, flags, options)

        cpu.CPUTargetOptions.finalize = numpy_finalize
    sys.path.insert(0, os.path.dirname(__file__))
    from bench_batch import _runs

    from blfquad.sim.simulate import simulate_batch

    simulate_batch(_runs(2, 0.01, 100))  # compile or load
    runs = _runs(B, D, 100)
    t = time.process_time()
    res = simulate_batch(runs)
    cpu_s = time.process_time() - t
    assert all(o.ok for o in res.outcomes), res.outcomes[0]
    np.save(out, res.x)
    print(cpu_s / (B * int(round(D * 1000))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--vehicles", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--child", choices=("python", "numpy"), help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return _child(args.child, args.vehicles, args.duration, args.out)
    with open("/proc/loadavg") as f:
        print(f"load average {' '.join(f.read().split()[:3])}")
    times: dict[str, list[float]] = {"python": [], "numpy": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for mode in times:
                env = dict(os.environ)
                if mode == "numpy":
                    env["NUMBA_CACHE_DIR"] = os.path.join(tmp, "cache")
                cmd = [sys.executable, __file__, "--child", mode, "--out",
                       os.path.join(tmp, f"{mode}.npy"), "--vehicles", str(args.vehicles),
                       "--duration", str(args.duration)]
                out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
                times[mode].append(float(out.stdout.split()[-1]))
        same = np.array_equal(np.load(os.path.join(tmp, "python.npy")),
                              np.load(os.path.join(tmp, "numpy.npy")), equal_nan=True)
    print(f"B = {args.vehicles}, {args.duration:g} s, 1 kHz physics, 100 Hz control; CPU time per "
          f"vehicle-step, min / median of {args.rounds} interleaved rounds:")
    for mode, ts in times.items():
        print(f"  every function error_model={mode!r:<9s}: {min(ts) * 1e9:.1f} / "
              f"{np.median(ts) * 1e9:.1f} ns")
    print(f"  default / numpy: {min(times['python']) / min(times['numpy']):.3f}x (min/min); "
          f"recorded states {'bit-identical' if same else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
