"""Cost per step of the robust law in C (float32, ``csrc/blf_law.c``) against the compiled
Numba law (float64), and an estimate of its cost on the Crazyflie's STM32F405.

Prints, from one run of this script, for the crazyflie mission's RSB and the tray's full-state
law at a hover state:

* ns per step of the C law timed inside C (``blf_host_step_ns``: the law alone) and of the
  Numba law timed inside a compiled loop, and their ratio (the two measured in this process);
* the instructions one C step executes, counted by valgrind's callgrind (repeatable, whatever
  the machine's load), and from it the STM32F405 estimate: a Cortex-M4F at 168 MHz runs single
  precision add/multiply in 1 cycle and divide/sqrt in 14, loads in 2, so its cycles per
  instruction lie near 1.2–2 for this code (an estimate, not a measurement: the firmware's
  own build is ``arm-none-eabi-gcc -O3``, with its libm's ``sinf``/``cosf``/``atan2f``);
  the 1 kHz loop's budget is 1 ms.

Usage: ``python bench/bench_c_law.py`` (valgrind optional: without it the estimate is skipped)
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

from blfquad import layout as L
from blfquad.controllers import c_law
from blfquad.controllers.robust import ROBUST_MEMORY, robust_step
from blfquad.studies import build_controller, load_mission

N_MEMORY = ROBUST_MEMORY.n

STEPS = 200_000
DT = 1e-3
M4_CLOCK = 168e6  # Hz
M4_CPI = (1.2, 2.0)


@njit(cache=False)
def _numba_loop(y, r, cp, n, dt):
    mem = np.zeros(N_MEMORY)
    u = np.zeros(4)
    e = np.zeros(12)
    s = 0.0
    for i in range(n):
        robust_step(i * dt, y, r, cp, mem, u, e)
        s += u[0]
    return s


def numba_ns(y, r, cp) -> float:
    _numba_loop(y, r, cp, 10, DT)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter_ns()
        _numba_loop(y, r, cp, STEPS, DT)
        best = min(best, (time.perf_counter_ns() - t0) / STEPS)
    return float(best)


def hover_inputs():
    """A hover measurement 2 cm off the reference, with a small tilt and spin."""
    y = np.zeros(L.QY_N)
    y[L.QX_POS] = (0.02, -0.01, 1.0)
    y[L.QX_QUAT] = (0.9998, 0.01, -0.015, 0.005)
    y[L.QX_OMEGA] = (0.05, -0.02, 0.01)
    r = np.zeros(L.QR_N)
    r[L.QR_POS] = (0.0, 0.0, 1.0)
    return y, r


DRIVER = r"""
#include "blf_law.h"
int main(void) {
    blf_params_t p = {0}; blf_memory_t m; blf_measurement_t y = {0}; blf_reference_t r = {0};
    blf_command_t u; blf_error_t e;
    float *pf = (float *)&p; %(params)s
    float *yf = (float *)&y; %(meas)s
    float *rf = (float *)&r; %(ref)s
    blf_reset(&m);
    float s = 0.0f;
    for (int i = 0; i < %(n)d; i++) { blf_step(&p, &m, 0.001f, &y, &r, &u, &e); s += u.thrust; }
    return s > 1e30f;
}
"""


def instructions_per_step(cp, y, r, n=2000) -> float | None:
    """Instructions per ``blf_step`` counted by callgrind over ``n`` steps (None without
    valgrind); the start-up is removed by counting ``n`` and ``2n`` steps."""
    if shutil.which("valgrind") is None:
        return None

    def fill(name, v):
        return " ".join(f"{name}[{i}] = {float(np.float32(x))!r}f;" for i, x in enumerate(v) if x)

    counts = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, text in c_law.law_files().items():
            Path(tmp, name).write_text(text)
        for k in (n, 2 * n):
            src = DRIVER % dict(params=fill("pf", cp), meas=fill("yf", y), ref=fill("rf", r), n=k)
            Path(tmp, "drv.c").write_text(src)
            exe = Path(tmp, f"drv{k}")
            subprocess.run([c_law.compiler(), *c_law.CFLAGS, "-o", str(exe), "drv.c", "blf_law.c",
                            "-lm"], cwd=tmp, check=True)
            out = Path(tmp, f"cg{k}")
            done = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                                   str(exe)], capture_output=True, text=True)
            line = [x for x in done.stderr.splitlines() if "Collected" in x]
            counts.append(int(line[-1].split()[-1]))
    return (counts[1] - counts[0]) / n


def main() -> None:
    print(f"C law (float32, {' '.join(c_law.CFLAGS)}) vs the compiled Numba law (float64), "
          f"{STEPS} steps at a hover state; machine load {os.getloadavg()[0]:.2f}")
    for mission, name in (("crazyflie", "rsb"), ("tray", "fsblf")):
        law = build_controller(load_mission(mission), name)
        cp = law.params()
        y, r = hover_inputs()
        c_ns = min(c_law.step_ns(law, y, r, DT, STEPS) for _ in range(3))
        n_ns = numba_ns(y, r, cp)
        print(f"  {mission:9s} {name:6s} C {c_ns:7.0f} ns/step   Numba {n_ns:7.0f} ns/step   "
              f"C / Numba {c_ns / n_ns:5.2f}")
        ins = instructions_per_step(cp, y, r)
        if ins is None:
            print("            (valgrind not found: no instruction count, no STM32 estimate)")
            continue
        lo, hi = (ins * c / M4_CLOCK * 1e6 for c in M4_CPI)
        print(f"            {ins:,.0f} instructions per step (callgrind, x86-64); STM32F405 "
              f"estimate {lo:.0f}-{hi:.0f} µs per step at 168 MHz, CPI {M4_CPI[0]}-{M4_CPI[1]} "
              f"({lo / 10:.1f}-{hi / 10:.1f} % of the 1 kHz loop)")


if __name__ == "__main__":
    main()
