"""The block kernel (``sim.engine.run_blocks``): what its parts cost, and its first compile.

``bench_batch.py`` times whole block batches against ``run_batch`` and crazyflow; this bench
isolates the figures ``docs/batch.md`` and ``docs/compile_time.md`` quote:

* ``parts``: CPU time per vehicle-step of the block plant's RK4 alone (``quadrotor_block_deriv``
  under the engine's ``rk4_step``, one block of ``SOA_BLOCK`` lanes after another) as shipped,
  with the wind looked up lane by lane in every block (``quadrotor_wind`` per lane: what the
  mean-wind loop replaced), and with no wind at all (the floor of the lookup); then
  ``fly_block`` on a 1024-run batch (geometric, 10 s, 100 Hz control) as shipped and with its
  per-step check loop (world, envelope) removed, one thread (copies of the source with one
  statement replaced: timing only);
* ``touch``: the same batch through ``simulate_batch`` six times in one process, user and
  system CPU time of each: the first pays the system's first touch of its recording;
* ``cold``: a first batch of 64 runs as blocks and one vehicle at a time, each in a fresh
  process with an empty Numba cache, interleaved (``--repeats``); then each part's compile in
  one process (``BLFQUAD_BACKGROUND=0``).

Usage: ``python bench/bench_blocks.py {parts,touch,cold} [--repeats 2]``
"""

from __future__ import annotations

import argparse
import inspect
import os
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

N_LANE_BLOCKS = 32  # blocks in the plant timing
WIND_N = 3 * 32  # 3 * layout.SOA_BLOCK (checked below): stack_f64 takes a literal


def _plant_parts() -> None:
    from numba import carray, njit

    from blfquad import layout as L
    from blfquad.models import quadrotor as Q
    from blfquad.sim.engine import rk4_step
    from blfquad.sim.scratch import lane, stack_f64

    nb, nx = L.SOA_BLOCK, L.QX_N
    assert WIND_N == 3 * nb
    opts = dict(error_model="numpy")
    # inlined, as quadrotor_block_deriv has it (the scalar role calls it compiled on its own)
    in_wind = njit(inline="always")(Q.quadrotor_deriv_in_wind.py_func)

    @njit(**opts)
    def per_lane_wind(t, x, w_cmd, pp, out):
        npp = pp.shape[0] // nb
        wind = carray(stack_f64(WIND_N), (3, nb))
        for b in range(nb):
            wind[0, b], wind[1, b], wind[2, b] = Q.quadrotor_wind(t, lane(pp, b, nb, npp))
        for b in range(nb):
            in_wind(lane(x, b, nb, nx), lane(w_cmd, b, nb, 4), lane(pp, b, nb, npp),
                    lane(out, b, nb, nx), wind[0, b], wind[1, b], wind[2, b])

    @njit(**opts)
    def no_wind(t, x, w_cmd, pp, out):
        npp = pp.shape[0] // nb
        for b in range(nb):
            in_wind(lane(x, b, nb, nx), lane(w_cmd, b, nb, 4), lane(pp, b, nb, npp),
                    lane(out, b, nb, nx), 0.0, 0.0, 0.0)

    def make(deriv):
        @njit
        def run(X, W, P, n, dt):
            m = X.shape[1]
            k1, k2, k3, k4, xt = (np.empty(m), np.empty(m), np.empty(m), np.empty(m),
                                  np.empty(m))
            for c in range(X.shape[0]):
                x, w, p = X[c], W[c], P[c]
                for s in range(n):
                    rk4_step(deriv, s * dt, dt, x, w, p, k1, k2, k3, k4, xt)
            return X[0, 0]
        return run

    plant = Q.QuadrotorPlant("pelican")
    rng = np.random.default_rng(0)
    B = nb * N_LANE_BLOCKS
    X = np.repeat(plant.hover_state((0, 0, 1))[None], B, 0)
    X[:, :3] += rng.normal(0, 0.05, (B, 3))
    W = X[:, 13:17] + 1.0
    P = np.repeat(plant.params()[None], B, 0)

    def blocks(A):
        return np.ascontiguousarray(A.reshape(N_LANE_BLOCKS, nb, -1).transpose(0, 2, 1)).reshape(
            N_LANE_BLOCKS, -1)

    Xb, Wb, Pb = blocks(X), blocks(W), blocks(P)
    n = 1000
    print(f"the block plant's RK4 alone, {N_LANE_BLOCKS} blocks of {nb} lanes, {n} steps, CPU "
          f"per vehicle-step (least of 3):")
    for name, deriv in (("as shipped (the mean winds, a lookup only in turbulent blocks)",
                         Q.quadrotor_block_deriv),
                        ("the wind looked up lane by lane in every block", per_lane_wind),
                        ("no wind at all (the lookup's floor)", no_wind)):
        run = make(deriv)
        run(Xb.copy(), Wb, Pb, 1, 1e-3)
        best = min(_cpu(lambda run=run: run(Xb.copy(), Wb, Pb, n, 1e-3)) for _ in range(3))
        print(f"  {name:<66s} {best / (n * B) * 1e9:6.1f} ns")


def _cpu(fn) -> float:
    t = time.process_time()
    fn()
    return time.process_time() - t


def _glue_parts() -> None:
    from bench_batch import _runs
    from numba import njit

    from blfquad.sim import engine as E
    from blfquad.sim.simulate import RunSpec, _block_roles, _prepare_all, _stack_for_kernel

    B, D = 1024, 10.0
    prep = _prepare_all([RunSpec.of(r) for r in _runs(B, D, 100)])
    args, _ = _stack_for_kernel(prep)
    roles = _block_roles(prep, True)
    src = textwrap.dedent(inspect.getsource(E.fly_block.py_func))
    src = src[src.index("def fly_block"):]
    check = ("        for b in range(lanes):\n            if alive[b]:\n"
             "                i = first + b\n")
    assert src.count(check) == 1
    print(f"\nfly_block, {B} runs of {D:g} s (geometric, 100 Hz control), one thread, CPU per "
          f"vehicle-step (least of 3):")
    for name, swap in (("as shipped", None),
                       ("without the per-step check loop (world, envelope)",
                        (check, check.replace("range(lanes)", "range(0)")))):
        ns = dict(vars(E))
        exec(src if swap is None else src.replace(*swap), ns)
        fly = njit(ns["fly_block"])
        written = np.zeros(B, np.int64)

        def run(fly=fly, written=written):
            for first in range(0, B, E.NB):
                fly(first, *args, written, roles)

        run()
        best = min(_cpu(run) for _ in range(3))
        print(f"  {name:<66s} {best / (B * D * 1000) * 1e9:6.1f} ns")


def _touch() -> None:
    from bench_batch import _runs

    from blfquad.sim.simulate import simulate_batch

    B, D = 1000, 10.0
    simulate_batch(_runs(40, 0.05, 100))
    runs = _runs(B, D, 100)
    print(f"{B} runs of {D:g} s as blocks, six batches in one process:")
    for k in range(6):
        t0, w = os.times(), time.perf_counter()
        simulate_batch(runs)
        t1 = os.times()
        user, system = t1.user - t0.user, t1.system - t0.system
        print(f"  batch {k + 1}: {B * D * 1000 / (user + system) / 1e6:.2f} million vehicle-steps "
              f"per CPU-second (user {user:.2f} s, system {system:.2f} s, wall "
              f"{time.perf_counter() - w:.2f} s)")


_COLD = """
import sys, time
t0 = time.perf_counter()
sys.path.insert(0, {bench!r})
from bench_batch import _runs
from blfquad.sim.simulate import simulate_batch
simulate_batch(_runs(64, 1.0, 100), blocks={blocks})
print(time.perf_counter() - t0)
"""

_PARTS = """
import time
from blfquad.sim import engine as E
from blfquad.models import quadrotor as Q
def timed(label, fn):
    t = time.perf_counter(); fn(); print(f"  {label:<40s} {time.perf_counter() - t:5.2f} s")
timed("quadrotor_block_deriv", lambda: E.ensure_role(Q.quadrotor_block_deriv, "deriv"))
timed("quadrotor_block_post_step", lambda: E.ensure_role(Q.quadrotor_block_post_step, "post_step"))
timed("fly_block", E.compiled_blocks)
timed("run_loop", E.compiled_loop)
timed("run_batch (its parallel wrapper)", E.compiled_batch)
"""


def _cold(repeats: int) -> None:
    bench = os.path.dirname(os.path.abspath(__file__))
    print("a first batch of 64 runs (1 s, geometric), fresh process, empty Numba cache, wall:")
    for _ in range(repeats):
        for blocks, label in ((True, "as blocks"), (False, "one vehicle at a time")):
            with tempfile.TemporaryDirectory() as cache:
                out = subprocess.run([sys.executable, "-c", _COLD.format(bench=bench,
                                                                         blocks=blocks)],
                                     env=dict(os.environ, NUMBA_CACHE_DIR=cache), check=True,
                                     capture_output=True, text=True).stdout.split()
            print(f"  {label:<24s} {float(out[-1]):6.2f} s (load {os.getloadavg()[0]:.2f})")
    print("each part's compile in one process (BLFQUAD_BACKGROUND=0, empty cache):")
    with tempfile.TemporaryDirectory() as cache:
        out = subprocess.run([sys.executable, "-c", _PARTS], check=True, capture_output=True,
                             text=True, env=dict(os.environ, NUMBA_CACHE_DIR=cache,
                                                 BLFQUAD_BACKGROUND="0")).stdout
    print(out, end="")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["parts", "touch", "cold"])
    ap.add_argument("--repeats", type=int, default=2, help="rounds of the cold starts")
    args = ap.parse_args(argv)
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    if args.what == "parts":
        _plant_parts()
        _glue_parts()
    elif args.what == "touch":
        _touch()
    else:
        _cold(args.repeats)


if __name__ == "__main__":
    main()
