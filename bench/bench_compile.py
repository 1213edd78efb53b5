"""What each compiled function of a flight costs to compile (issue #14, cold start).

A cold start's compile time is the sum, over the compiled functions of a flight, of each one's
own compile (its callees already compiled: a caller types and lowers its own body, links its
callees' code and optimises the whole).  This measures that sum function by function and
steadily, which one cold start on a shared machine cannot (its total moves by a second or more
with the load): it compiles the flight's functions once, then compiles a fresh copy of each
function ``--reps`` times in the same process (its callees stay compiled; no cache) and prints
the best process CPU time of each, largest first, and their sum.  The numbers to compare are
those of two versions of the code measured the same way; the one-off start-up of Numba's own
machinery (about 1 s in the first compile of a process) is in neither.

Usage: ``python bench/bench_compile.py [geometric|rsb|fsblf|...] [--reps N]`` (default rsb, 3)
"""

from __future__ import annotations

import argparse
import time
import warnings

from numba import njit
from numba.core import event


def _compiled_tree(law: str) -> list:
    """The dispatchers a first flight of ``law`` compiles, in compile order (no duplicates)."""
    from blfquad.controllers.registry import QUADROTOR_CONTROLLERS
    from blfquad.models.quadrotor import QuadrotorPlant
    from blfquad.references.quadrotor import CircleReference
    from blfquad.sim.engine import ROLE_SIGNATURES

    seen: list = []

    class _Listener(event.Listener):
        def on_start(self, ev):
            pass

        def on_end(self, ev):
            d = ev.data["dispatcher"]
            if d not in seen and getattr(d, "py_func", None) is not None \
                    and d.py_func.__module__.startswith("blfquad"):
                seen.append(d)

    plant = QuadrotorPlant("pelican")
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    roles = [(QUADROTOR_CONTROLLERS[law]().step_fn, "ctrl"), (plant.deriv, "deriv"),
             (plant.post_step, "post_step"), (plant.default_actuator().fn, "actuate"),
             (ref.fn, "ref")]
    listener = _Listener()
    event.register("numba:compile", listener)
    try:
        for fn, role in roles:
            fn.compile(ROLE_SIGNATURES[role])
    finally:
        event.unregister("numba:compile", listener)
    return seen


def fresh_copy(dispatcher):
    """An uncompiled, uncached dispatcher of ``dispatcher``'s function with its options (its
    callees stay the compiled ones)."""
    opts = dict(dispatcher.targetoptions)
    opts.pop("cache", None)
    opts.pop("nopython", None)
    return njit(**opts)(dispatcher.py_func)


def own_compile_seconds(dispatcher, reps: int) -> float:
    """Best CPU time (s) of compiling a fresh copy of ``dispatcher`` for all its signatures."""
    best = float("inf")
    for _ in range(reps):
        copy = fresh_copy(dispatcher)
        t0 = time.process_time()
        for sig in dispatcher.signatures:
            copy.compile(sig)
        best = min(best, time.process_time() - t0)
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("law", nargs="?", default="rsb")
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # Numba's cache warnings for the uncached copies
    tree = _compiled_tree(args.law)
    if not tree or not tree[0].signatures:
        raise SystemExit("nothing was compiled: set NUMBA_CACHE_DIR to an empty directory")
    rows = sorted(((own_compile_seconds(d, args.reps), d) for d in tree), key=lambda r: -r[0])
    for sec, d in rows:
        print(f"{sec:7.3f} s  {d.py_func.__module__}.{d.py_func.__qualname__}"
              f"  ({len(d.signatures)} signature{'s' * (len(d.signatures) > 1)})")
    print(f"{sum(r[0] for r in rows):7.3f} s  sum over {len(rows)} functions ({args.law})")


if __name__ == "__main__":
    main()
