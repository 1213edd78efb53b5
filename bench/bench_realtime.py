"""Real-time factor of the Pelican plant under the geometric controller (60 s circle, 1 kHz).

Prints, from one run of this script:

* the cold start (a fresh process with an empty Numba cache: import + compile + one flight),
* the warm start (a fresh process reusing that cache),
* the real-time factor after warm-up, i.e. simulated seconds per wall-clock second, with the
  controller at 1 kHz and at 100 Hz, recording at 1 kHz and at 100 Hz,
* a batch of runs on all cores against the same runs one by one.

Usage: ``python bench/bench_realtime.py``
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

FLIGHT = """
import time, numpy as np
t0 = time.perf_counter()
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.controllers.geometric import GeometricController
from blfquad.references.quadrotor import CircleReference
from blfquad.sim.simulate import simulate
plant = QuadrotorPlant("pelican")
ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=1.0)
r0 = ref.evaluate(0.0)
x0 = plant.hover_state(r0[:3]); x0[3:6] = r0[3:6]
res = simulate(plant, GeometricController(), ref, x0, 60.0)
assert res.outcome.ok, res.outcome
print(time.perf_counter() - t0)
"""


def _fresh_process(cache_dir: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", FLIGHT], env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        cold = _fresh_process(cache)
        warm = _fresh_process(cache)
    print(f"first run in a fresh process, empty cache (import + compile + 60 s flight): {cold:.2f} s")
    print(f"first run in a fresh process, warm cache:                                 {warm:.2f} s")

    import numpy as np

    from blfquad.controllers.geometric import GeometricController
    from blfquad.models.quadrotor import QuadrotorPlant
    from blfquad.references.quadrotor import CircleReference
    from blfquad.sim.simulate import simulate, simulate_batch

    plant = QuadrotorPlant("pelican")
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=1.0)
    r0 = ref.evaluate(0.0)
    x0 = plant.hover_state(r0[:3])
    x0[3:6] = r0[3:6]
    duration = 60.0

    def best_of(fn, n=5):
        fn()
        times = []
        for _ in range(n):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return min(times)

    print("\nreal-time factor (simulated s / wall s, best of 5, one core), 1 kHz physics RK4:")
    for control, record in [(None, None), (None, 100), (100, 100)]:
        wall = best_of(lambda control=control, record=record: simulate(
            plant, GeometricController(), ref, x0, duration, control_rate=control,
            record_rate=record))
        print(f"  control {control or 1000:>4} Hz, record {record or 1000:>4} Hz: "
              f"{duration / wall:8.0f}x real time ({wall * 1e3:.1f} ms per 60 s flight)")

    runs = [dict(plant=plant, controller=GeometricController(), reference=ref,
                 x0=x0 + np.r_[0.05 * i, np.zeros(16)], duration=duration, record_rate=100)
            for i in range(8)]
    seq = best_of(lambda: [simulate(**kw) for kw in runs], n=3)
    bat = best_of(lambda: simulate_batch(runs), n=3)
    print(f"\nbatch of {len(runs)} flights on {os.cpu_count()} cores: {seq / bat:.2f}x faster than one by one "
          f"({len(runs) * duration / bat:.0f}x real time in aggregate)")


if __name__ == "__main__":
    main()
