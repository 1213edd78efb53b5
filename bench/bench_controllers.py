"""Compute per control step of every registered quadrotor controller, measured in one run.

Each controller is built for the pipe mission (its bounds and nominal model, as ``blfquad run``
builds it) and stepped on the same 2000 measurements (a geometric flight of the mission's first
seconds, sampled at its control rate).  Each step is timed alone (``perf_counter_ns``); printed are
the median and 99th percentile in µs.  Compiled controllers are called through their Numba
dispatcher from Python (≈0.3–1 µs of that is the call itself; inside the engine the step costs
less); Python-level ones (cbf, mpc) through their session's ``step`` (inside the engine their
object-mode trampoline adds a few µs more).

    PYTHONPATH=src python3 bench/bench_controllers.py
"""

from __future__ import annotations

import time

import numpy as np

from blfquad import layout as L
from blfquad.controllers import registry
from blfquad.studies import build_controller, load_mission


def samples(mission, n: int = 2000):

    rng = np.random.default_rng(0)
    ref = mission.reference
    out = []
    for k in range(n):
        t = 0.002 * k
        r = np.zeros(L.QR_N)
        ref.fn(t, np.ascontiguousarray(ref.params(), float), r)
        y = np.zeros(L.QY_N)
        y[0:3] = r[0:3] + rng.normal(0, 0.05, 3)
        y[3:6] = r[3:6] + rng.normal(0, 0.1, 3)
        q = np.r_[1.0, rng.normal(0, 0.05, 3)]
        y[6:10] = q / np.linalg.norm(q)
        y[10:13] = rng.normal(0, 0.2, 3)
        out.append((t, y, r))
    return out


def time_controller(ctrl, data) -> np.ndarray:
    u = np.zeros(ctrl.n_command)
    e = np.zeros(ctrl.n_error)
    ns = np.empty(len(data))
    if hasattr(ctrl, "python_session"):
        step = ctrl.python_session()
        step(*data[0], u, e)
        for i, (t, y, r) in enumerate(data):
            t0 = time.perf_counter_ns()
            step(t, y, r, u, e)
            ns[i] = time.perf_counter_ns() - t0
    else:
        fn, cp, mem = ctrl.step_fn, ctrl.params(), ctrl.initial_memory()
        fn(data[0][0], data[0][1], data[0][2], cp, mem, u, e)  # compile / load
        mem = ctrl.initial_memory()
        for i, (t, y, r) in enumerate(data):
            t0 = time.perf_counter_ns()
            fn(t, y, r, cp, mem, u, e)
            ns[i] = time.perf_counter_ns() - t0
    return ns / 1e3


def main() -> None:
    mission = load_mission("pipe")
    data = samples(mission)
    print(f"compute per control step, pipe mission, {len(data)} steps each (µs)")
    print(f"{'controller':<15}{'median':>10}{'p99':>10}  kind")
    for name in registry.QUADROTOR_CONTROLLERS:
        ctrl = build_controller(mission, name)
        us = time_controller(ctrl, data)
        kind = "Python-level (OSQP)" if hasattr(ctrl, "python_session") else "compiled (Numba)"
        print(f"{name:<15}{np.median(us):>10.1f}{np.percentile(us, 99):>10.1f}  {kind}")


if __name__ == "__main__":
    main()
